"""Helpers on sampled signals shared by the channels, identification, replay, metrics and report.

``median_interval_s``: the typical sample interval of a time vector (robust to
a logging gap or a duplicated stamp); ``lowpass``: uniform resampling and a
zero-phase Butterworth low-pass, the filter the flight scores are computed on.
"""

from __future__ import annotations

import math

import numpy as np

#: the flight scores' low-pass cut-off (Hz), :func:`lowpass`'s default
CUTOFF_HZ = 1.0


def median_interval_s(t) -> float:
    """Median of the intervals of the time vector ``t`` (s); NaN with fewer than two samples."""
    t = np.asarray(t, dtype=float)
    if t.size < 2:
        return math.nan
    return float(np.median(np.diff(t)))


def lowpass(t: np.ndarray, y: np.ndarray, cutoff_hz: float = CUTOFF_HZ) -> tuple[np.ndarray, np.ndarray]:
    """Uniform resampling at the median interval and a zero-phase Butterworth low-pass.

    Returns ``(t, y_filtered)`` on the uniform grid; a record too short for
    ``filtfilt``'s padding comes back resampled but unfiltered.
    """
    from scipy import signal as _signal  # here: the readers import this module, scipy is slow to import

    dt = median_interval_s(t)
    tu = np.arange(t[0], t[-1] + 0.5 * dt, dt)
    yu = np.interp(tu, t, y)
    nyq = 0.5 / dt
    wn = min(cutoff_hz / nyq, 0.9)
    b, a = _signal.butter(2, wn)
    if yu.size <= 3 * max(len(a), len(b)):
        return tu, yu
    return tu, _signal.filtfilt(b, a, yu)
