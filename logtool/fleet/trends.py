"""Per-vehicle trends over time and the drift test that flags a vehicle.

The trended figures are the rows of the fleet metric table with a threshold
(:func:`logtool.fleet.metrics.trended`, read from
:data:`logtool.fleet.metrics.FLEET_METRICS` at call time): where each comes
from (a column of ``flights``, ``models`` or ``releases``), its unit, and its
drift threshold.  :func:`trend_frames` gathers, for each metric, the points
``(vehicle, start_utc, value)``; :func:`drift_test` runs the test on one
series, :func:`drift_table` on all of them.

The drift test (documented choice): the Theil-Sen slope (median of the
pairwise slopes; ``scipy.stats.theilslopes``, robust to a few outlying
flights, such as one gusty day) with its 95 % confidence interval.  A
series is **flagged** when both

1. the 95 % confidence interval of the slope excludes zero (the trend is
   real), and
2. the change over the series' span, ``|slope| * span_days``, reaches the
   metric's threshold (the trend matters): an absolute amount
   (``kind="absolute"``, in the metric's unit) or a fraction of the fitted
   value at the first flight (``kind="relative"``).

A series needs at least :data:`MIN_POINTS` flights over at least
:data:`MIN_SPAN_DAYS` days to be tested; shorter ones are reported, not
flagged.  Condition 2 is what keeps the many series of a fleet (vehicles x
metrics, each with a 5 % chance of a significant slope by chance) from
flagging healthy vehicles: a chance slope is also a small one.

Model metrics use only models a control engineer would sign: identified,
stable, better than the static baseline on validation data, and not
``rejected`` by the identification verdict; the others are counted as
excluded, never averaged in.  Release metrics use the filtered altitude
(``releases.signal = 'filtered'``).
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass

import numpy as np
from scipy import stats

from .metrics import FleetMetric, trended

#: Least flights, and days spanned, for a series to be tested.
MIN_POINTS = 6
MIN_SPAN_DAYS = 2.0
CONFIDENCE = 0.95


#: A trended figure is a row of the fleet metric table.
Metric = FleetMetric


def metrics() -> list[FleetMetric]:
    """The trended metrics, in table order (the table as it is now)."""
    return trended()


def metric_by_name(name: str) -> FleetMetric:
    """The trended metric of column ``name``."""
    return {m.name: m for m in trended()}[name]


@dataclass(frozen=True)
class Drift:
    """The drift test of one vehicle's series of one metric (a row of ``drift.json``)."""

    vehicle: str
    metric: str
    slope_per_day: float | None
    ci_low: float | None
    ci_high: float | None
    flagged: bool
    n_points: int
    span_days: float
    start_value: float | None
    change: float | None
    threshold: float
    threshold_kind: str
    unit: str
    reason: str

    def to_dict(self) -> dict:
        d = asdict(self)
        return {k: (None if isinstance(v, float) and not math.isfinite(v) else v) for k, v in d.items()}

    @classmethod
    def from_dict(cls, d: dict) -> "Drift":
        return cls(**{k: d.get(k) for k in cls.__dataclass_fields__})


def drift_test(vehicle: str, metric: Metric, days: np.ndarray, values: np.ndarray) -> Drift:
    """The documented drift test (module docstring) on one series."""
    days = np.asarray(days, dtype=float)
    values = np.asarray(values, dtype=float)
    ok = np.isfinite(days) & np.isfinite(values)
    x, y = days[ok], values[ok]
    n = int(x.size)
    span = float(x.max() - x.min()) if n else 0.0
    base = dict(vehicle=vehicle, metric=metric.name, n_points=n, span_days=span, threshold=metric.threshold,
                threshold_kind=metric.kind, unit=metric.unit)
    if n < MIN_POINTS or span < MIN_SPAN_DAYS:
        return Drift(slope_per_day=None, ci_low=None, ci_high=None, flagged=False, start_value=None, change=None,
                     reason=f"not tested: {n} flights over {span:.1f} days (needs {MIN_POINTS} over "
                            f"{MIN_SPAN_DAYS:g})", **base)
    slope, intercept, low, high = stats.theilslopes(y, x, alpha=CONFIDENCE)
    start = float(intercept + slope * x.min())
    change = float(slope * span)
    limit = metric.threshold * abs(start) if metric.kind == "relative" else metric.threshold
    significant = bool(low > 0.0 or high < 0.0)
    large = bool(abs(change) >= limit) and limit > 0
    flagged = significant and large
    what = f"change {change:+.4g} {metric.unit} over {span:.1f} days" + (
        f" ({100 * change / start:+.1f} % of {start:.4g})" if metric.kind == "relative" and start else "")
    if flagged:
        reason = f"drift: {what}, beyond the threshold {limit:.4g} {metric.unit}; 95 % CI of the slope excludes 0"
    elif significant:
        reason = f"slope significant but small: {what}, threshold {limit:.4g} {metric.unit}"
    else:
        reason = f"no significant slope: {what}; 95 % CI of the slope includes 0"
    return Drift(slope_per_day=float(slope), ci_low=float(low), ci_high=float(high), flagged=flagged,
                 start_value=start, change=change, reason=reason, **base)


def usable_models_sql() -> str:
    """The ``models`` rows a trend uses (module docstring)."""
    return ("error IS NULL AND stable AND beats_static_baseline AND coalesce(verdict, '') <> 'rejected'")


def trend_frames(con, rows=None) -> dict:
    """``{metric name: DataFrame(vehicle, log_hash, boot, start_utc, value)}`` from a :func:`logtool.fleet.query.connect`.

    ``rows``: the fleet metric rows to gather (default the trended ones, :func:`metrics`); the
    fleet dashboard passes the whole table, to draw the metrics without a threshold too.
    """
    out = {}
    for m in metrics() if rows is None else rows:
        if m.table == "flights":
            where = "start_utc IS NOT NULL"
        elif m.table == "models":
            where = f"start_utc IS NOT NULL AND {usable_models_sql()}"
        else:  # one value per flight: the log's first release
            where = "start_utc IS NOT NULL AND signal = 'filtered' AND release_index = 0"
        out[m.name] = con.execute(
            f'SELECT vehicle, log_hash, boot, start_utc, "{m.column}" AS value FROM {m.table} '
            f'WHERE {where} AND "{m.column}" IS NOT NULL ORDER BY vehicle, start_utc, log_hash').df()
    return out


def drift_table(frames: dict) -> list[Drift]:
    """The drift test of every vehicle and metric with data, days counted from the fleet's first flight."""
    starts = [f["start_utc"].min() for f in frames.values() if len(f)]
    if not starts:
        return []
    t0 = min(starts)
    rows = []
    for m in metrics():
        f = frames.get(m.name)
        if f is None or not len(f):
            continue
        for vehicle, g in f.groupby("vehicle", sort=True):
            days = (g["start_utc"] - t0).dt.total_seconds().to_numpy(float) / 86400.0
            rows.append(drift_test(str(vehicle), m, days, g["value"].to_numpy(float)))
    return rows


def flagged_vehicles(rows: list[Drift]) -> list[str]:
    return sorted({r.vehicle for r in rows if r.flagged})
