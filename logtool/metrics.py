"""The seed's evaluation indices (section 4.5.2, Figure 4.41) and the error integrals.

All indices are computed from the disturbance instant ``t0_s`` (the load
release, or the reference change) to the end of the window:

``steady_state_m`` (y_ss)
    Mean output over the last ``ss_window_s`` seconds of the window (default:
    the last quarter of the post-disturbance window, at most 2 s): the
    "steady-state measured output" of the seed.
``steady_state_error_m`` (E_SS)
    ``|r_end - y_ss|``, the difference between the reference and the
    steady-state output (Table 4.3 gives magnitudes).
``compensation_time_s`` (T_C)
    Time from ``t0_s`` until the output enters the +/-``band_m`` band
    (0.15 m, the seed's noise margin of Figure 4.38) around ``y_ss`` and stays
    inside it to the end of the window.  0 if it never leaves the band; NaN
    if it is outside the band at the last sample (never settled).
``max_error_m`` (E_M)
    Largest ``|r - y|`` from ``t0_s`` to the end of the window.  The seed
    takes it "until steady-state is reached"; for a disturbance response the
    peak comes before steady state, where the two agree, and taking the whole
    window keeps E_M meaningful when the output never leaves the band (T_C = 0)
    or never settles.
``overshoot_pct`` (O_V)
    The seed's definition, "the difference between steady-state measured
    output and the maximum measured output reached after disturbance
    application, as a percentage of the steady-state output" (section 4.5.2),
    counted beyond the band, so that it does not flip on noise:
    ``100 * max(0, max_t d (y(t) - y_ss) - band_m) / |y_ss|``.  ``d`` is the
    direction of the excursion: for a reference step (the reference moves by
    more than the band in the window, or starts more than the band away from
    the output) the sign of that move, the overshoot being past the new
    set-point; else (a disturbance) the sign of ``y - r(t0)`` at the largest
    ``|y - r(t0)|``, the direction of its peak (E_M's sample).  Both are read
    off quantities that noise does not move across a threshold (the
    reference and a step larger than the band; the disturbance's peak, which
    for any O_V > 0 lies more than the band beyond ``y_ss``), and an
    excursion inside the band (noise, or a response that never left it)
    counts 0 either way; so the measured and the filtered altitude give
    nearly the same O_V.  (logtool's first reading took ``d`` from ``y_ss - y(t0)``, the
    first sample's noise deciding it, and counted from ``y_ss`` itself:
    ``mrac_300g_s1`` scored 12.23 % measured and 0.05 % filtered.)  ``y_ss``
    is the absolute altitude, so O_V depends on the hover height, as in the
    seed's Table 4.3 (its values match altitudes of 1.5-3.5 m).  NaN when
    ``|y_ss| < 1e-9``.
``iae``, ``ise``, ``itae``
    ``sum |e| dt``, ``sum e^2 dt``, ``sum (t - t0) |e| dt`` on the sample grid
    (rectangle rule, ``dt`` the median sample spacing), ``e = r - y``.
``control_effort``
    Total variation of the command over the window, ``sum |u(k) - u(k-1)|``
    (metres of altitude command; NaN without a command).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np

from ._jsonio import dataclass_from_json
from .errors import ConfigError
from .signal import median_interval_s

#: The seed's steady-state band (section 4.5.1, Figure 4.38).
BAND_M = 0.15


@dataclass(frozen=True)
class Indices:
    """The indices of one response; see the module docstring."""

    max_error_m: float
    steady_state_error_m: float
    compensation_time_s: float
    overshoot_pct: float
    iae: float
    ise: float
    itae: float
    control_effort: float
    steady_state_m: float
    settled: bool

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict) -> "Indices":
        return dataclass_from_json(cls, d)


def compute_indices(
    t_s,
    y,
    reference,
    t0_s: float | None = None,
    u=None,
    band_m: float = BAND_M,
    ss_window_s: float | None = None,
    direction: float | None = None,
) -> Indices:
    """Indices of the output ``y`` against ``reference`` from ``t0_s`` on.

    Parameters
    ----------
    t_s, y : array_like
        Sample times (s, increasing) and output (m).
    reference : float or array_like
        Reference (m), scalar or one value per sample.
    t0_s : float, optional
        Disturbance instant (default: the first sample).
    u : array_like, optional
        Command, for the control effort.
    band_m : float
        Steady-state band half-width (m).
    ss_window_s : float, optional
        Length of the steady-state window at the end.
    direction : float, optional
        Sign of the expected excursion for the overshoot (inferred if None).
    """
    t = np.asarray(t_s, dtype=float).ravel()
    y = np.asarray(y, dtype=float).ravel()
    if t.size != y.size:
        raise ConfigError(f"t_s has {t.size} samples and y {y.size}: expected the same length")
    if t.size < 2:
        raise ConfigError(f"t_s and y have {t.size} samples: expected at least 2")
    r = np.asarray(reference, dtype=float)
    if r.ndim and r.size != y.size:
        raise ConfigError(f"reference has {r.size} samples and y {y.size}: expected a scalar or the same length")
    r = np.broadcast_to(r.ravel() if r.ndim else r, y.shape).astype(float)
    if band_m <= 0:
        raise ConfigError(f"band_m={band_m!r}: expected a positive band (m)")
    t0 = float(t[0]) if t0_s is None else float(t0_s)
    sel = t >= t0 - 1e-9
    if np.count_nonzero(sel) < 2:
        raise ConfigError(f"t0_s={t0_s!r}: expected at least 2 samples at or after it (window ends {t[-1]:.3f} s)")
    t, y, r = t[sel], y[sel], r[sel]
    if not (np.all(np.isfinite(y)) and np.all(np.isfinite(r))):
        raise ConfigError("output or reference has NaN/inf samples: expected finite values")
    dt = median_interval_s(t)
    span = t[-1] - t[0]
    win = min(2.0, 0.25 * span) if ss_window_s is None else float(ss_window_s)
    ss_sel = t >= t[-1] - win - 1e-9
    y_ss = float(np.mean(y[ss_sel]))
    e = r - y
    outside = np.abs(y - y_ss) > band_m
    if not outside.any():
        tc, settled = 0.0, True
    elif outside[-1]:
        tc, settled = math.nan, False
    else:
        k_last = int(np.flatnonzero(outside)[-1]) + 1
        tc, settled = float(t[k_last] - t0), True
    e_max = float(np.max(np.abs(e)))
    ess = abs(float(r[-1]) - y_ss)
    ov = _overshoot_pct(y, r, y_ss, band_m, direction)
    ae = np.abs(e)
    iae = float(np.sum(ae) * dt)
    ise = float(np.sum(e * e) * dt)
    itae = float(np.sum((t - t0) * ae) * dt)
    if u is None:
        effort = math.nan
    else:
        uu = np.asarray(u, dtype=float).ravel()
        if uu.size != sel.size:
            raise ConfigError(f"u has {uu.size} samples, expected {sel.size} (one per output sample)")
        # Moves made at or after t0 (the one at t0 is relative to the sample before).
        du = np.abs(np.diff(uu))
        effort = float(np.sum(du[sel[1:]]))
    return Indices(
        max_error_m=e_max,
        steady_state_error_m=ess,
        compensation_time_s=tc,
        overshoot_pct=ov,
        iae=iae,
        ise=ise,
        itae=itae,
        control_effort=effort,
        steady_state_m=y_ss,
        settled=settled,
    )


def _overshoot_pct(y: np.ndarray, r: np.ndarray, y_ss: float, band_m: float, direction: float | None) -> float:
    """O_V beyond the band (module docstring): ``100 max(0, max d (y - y_ss) - band) / |y_ss|``."""
    if abs(y_ss) < 1e-9:
        return math.nan
    r0 = float(r[0])
    if direction is not None:
        d = math.copysign(1.0, direction)
    elif abs(float(r[-1]) - r0) > band_m:
        d = math.copysign(1.0, float(r[-1]) - r0)
    elif abs(r0 - float(y[0])) > band_m:  # the reference has just moved away from the output
        d = math.copysign(1.0, r0 - float(y[0]))
    else:
        k = int(np.argmax(np.abs(y - r0)))
        d = math.copysign(1.0, float(y[k]) - r0) if y[k] != r0 else 1.0
    peak = float(np.max(d * (y - y_ss))) - band_m
    return 100.0 * max(0.0, peak) / abs(y_ss)
