"""The constant term of an ARX model estimated per segment from the data it is scored on.

Below :mod:`logtool.sysid.arx` (it imports no model class: the model is
copied with its own :meth:`~logtool.sysid.arx.ArxModel.with_offset`), so that the output-error
refinement in ``arx`` and the scores in ``validation`` share it without an
import cycle.
"""

from __future__ import annotations

import dataclasses

import numpy as np


def estimated_offset(model, u: np.ndarray, y: np.ndarray, kind: str = "simulation") -> float:
    """Constant term for one segment, by least squares over the segment.

    MATLAB's ``compare`` estimates the initial conditions of each experiment
    from the data it scores (``InitialCondition = 'estimate'``); logtool
    treats the altitude's zero (barometric drift, take-off level) the same
    way: one constant per segment, linear in the output, so the least-squares
    value is exact.  ``kind="simulation"``: for the free run started from the
    measured first ``max_lag`` outputs; ``"prediction"``: for the one-step
    prediction.  The static baseline gets the same freedom (one ``c`` per
    segment), so that the comparison stays fair.
    """
    m = max(model.max_lag, model.na)
    if y.size <= m + 1:
        return model.offset
    base = model.with_offset(0.0)
    if kind == "prediction":
        r = (y - base.predict(u, y))[m:]
        return float(np.mean(r))
    y0 = y[:m] if m else None
    sim0 = base.simulate(u, y0=y0) if m else base.simulate(u)
    unit = dataclasses.replace(model, b=tuple(0.0 for _ in model.b), offset=1.0)
    s = unit.simulate(np.zeros(u.size), y0=np.zeros(m)) if m else unit.simulate(np.zeros(u.size))
    r = (y - sim0)[m:]
    ss = s[m:]
    den = float(ss @ ss)
    return float(r @ ss) / den if den > 0 else model.offset
