"""The fleet metrics: one row of :data:`FLEET_METRICS` per figure a fleet is watched by.

A :class:`FleetMetric` row is everything logtool knows about one figure: its
dataset column (the unit in its name), the function that computes it from a
flight (``flights`` metrics), its unit and description, and its drift
threshold.  The dataset's schema (:func:`logtool.fleet.dataset.columns`), the
review (:func:`flight_figures`), the trends and drift test
(:mod:`logtool.fleet.trends`), the fleet report and the tables of
``docs/fleet.md`` (:mod:`logtool.fleet.docs`) are all built from this table:
a new metric is one new row (and its function).  Read the table as
``metrics.FLEET_METRICS`` at call time, never copied at import, so that the
row is seen everywhere.

``flights`` metrics are computed by their ``function`` from a
:class:`FlightData` (the boot's read log and its land-detector intervals),
each over the airborne intervals, None where the log lacks the message.
``models`` and ``releases`` metrics (``function`` None) trend a column that
identification and the release indices fill.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable

import numpy as np

from ..numbers import finite_or_none as num

#: ``kind`` of a drift threshold: a fraction of the fitted starting value, or an amount in the unit.
THRESHOLD_KINDS = ("relative", "absolute")


@dataclass(frozen=True)
class FlightData:
    """What a ``flights`` metric's function reads: one boot's log, its airborne and armed intervals."""

    log: object
    airborne: tuple
    armed: tuple

    @property
    def params(self) -> dict:
        return self.log.params or {}


@dataclass(frozen=True)
class FleetMetric:
    """One fleet metric (see the module docstring).

    ``threshold`` None: recorded in the dataset, not drift-tested.
    ``dtype`` ``"float64"`` or ``"int64"``.
    """

    column: str
    table: str
    function: Callable[[FlightData], float | int | None] | None
    unit: str
    threshold: float | None
    doc: str
    kind: str = "relative"
    label: str = ""
    dtype: str = "float64"
    group: str = "maintenance"

    @property
    def name(self) -> str:
        return self.column

    @property
    def title(self) -> str:
        return self.label or self.doc


def airborne_mask(t: np.ndarray, airborne) -> np.ndarray:
    m = np.zeros(t.shape, dtype=bool)
    for seg in airborne:
        m |= (t >= seg.t_start_s) & (t <= seg.t_end_s)
    return m


def median(v) -> float | None:
    v = np.asarray(v, dtype=float)
    v = v[np.isfinite(v)]
    return float(np.median(v)) if v.size else None


# ---------------------------------------------------------------------------- the functions
def hover_throttle(d: FlightData):
    """Median ``CTUN.ThH`` over the last 5 s of the last airborne interval."""
    if not d.airborne or "CTUN" not in d.log or "ThH" not in d.log["CTUN"]:
        return None
    c, last = d.log["CTUN"], d.airborne[-1]
    t = c["t"].to_numpy(float)
    return median(c["ThH"].to_numpy(float)[(t >= last.t_end_s - 5.0) & (t <= last.t_end_s)])


def mot_thst_hover(d: FlightData):
    return num(d.params.get("MOT_THST_HOVER"))


def _vibe(d: FlightData):
    if not d.airborne or "VIBE" not in d.log:
        return None
    v = d.log["VIBE"]
    return v[v["IMU"] == v["IMU"].min()] if "IMU" in v else v


def _vibe_axis(d: FlightData, axis: str):
    v = _vibe(d)
    if v is None or f"Vibe{axis}" not in v:
        return None
    return median(v[f"Vibe{axis}"].to_numpy(float)[airborne_mask(v["t"].to_numpy(float), d.airborne)])


def vibe_x(d: FlightData):
    return _vibe_axis(d, "X")


def vibe_y(d: FlightData):
    return _vibe_axis(d, "Y")


def vibe_z(d: FlightData):
    return _vibe_axis(d, "Z")


def clip_count(d: FlightData):
    """The rise of ``VIBE.Clip`` (or ``Clip0+Clip1+Clip2``) from its first to its last value."""
    v = _vibe(d)
    clips = [c for c in ("Clip", "Clip0", "Clip1", "Clip2") if v is not None and c in v]
    if not clips or not len(v):
        return None
    total = v[clips].to_numpy(float).sum(axis=1)
    return int(total[-1] - total[0])


def _bat(d: FlightData):
    if not d.airborne or "BAT" not in d.log:
        return None
    b = d.log["BAT"]
    return b[b["Inst"] == b["Inst"].min()] if "Inst" in b else b


def _bat_median(d: FlightData, column: str):
    b = _bat(d)
    if b is None or column not in b:
        return None
    return median(b[column].to_numpy(float)[airborne_mask(b["t"].to_numpy(float), d.airborne)])


def battery_res(d: FlightData):
    return _bat_median(d, "Res")


def hover_current(d: FlightData):
    return _bat_median(d, "Curr")


def voltage_sag(d: FlightData):
    """Median ``BAT.Volt`` over the 2 s before arming minus over 3-13 s into the first airborne interval."""
    b = _bat(d)
    if b is None or "Volt" not in b:
        return None
    t, volt, first = b["t"].to_numpy(float), b["Volt"].to_numpy(float), d.airborne[0]
    armed = d.armed
    rest_end = armed[0].t_start_s if armed and armed[0].t_start_s <= first.t_start_s else first.t_start_s
    rest = median(volt[(t >= rest_end - 2.0) & (t < rest_end)])
    load = median(volt[(t >= first.t_start_s + 3.0) & (t <= min(first.t_start_s + 13.0, first.t_end_s))])
    return rest - load if rest is not None and load is not None else None


def motor_channels(params: dict, columns) -> list[str]:
    """RCOU columns of the motors (``C<n>``, or ``Ch<n>`` before ArduCopter 3.5)."""
    numbers = [n for n in range(1, 17) if 33 <= (num(params.get(f"SERVO{n}_FUNCTION")) or 0) <= 40] or [1, 2, 3, 4]
    for prefix in ("C", "Ch"):
        chans = [f"{prefix}{n}" for n in numbers if f"{prefix}{n}" in columns]
        if chans:
            return chans
    return []


def motor_divergence(d: FlightData):
    if not d.airborne or "RCOU" not in d.log:
        return None
    r = d.log["RCOU"]
    chans = motor_channels(d.params, r.columns)
    m = airborne_mask(r["t"].to_numpy(float), d.airborne)
    if len(chans) < 2 or not m.any():
        return None
    means = r.loc[m, chans].to_numpy(float).mean(axis=0)
    return float(means.max() - means.min())


def esc_divergence(d: FlightData):
    if not d.airborne or "ESC" not in d.log or "RPM" not in d.log["ESC"] or "Instance" not in d.log["ESC"]:
        return None
    e = d.log["ESC"]
    m = airborne_mask(e["t"].to_numpy(float), d.airborne)
    # in float64 whatever the field's type (a float32 RPM would average in float32)
    means = e[m].astype({"RPM": np.float64}).groupby("Instance")["RPM"].mean().to_numpy(float)
    return float(means.max() - means.min()) if means.size >= 2 else None


def rate_tracking_error(d: FlightData):
    if not d.airborne or "RATE" not in d.log:
        return None
    r = d.log["RATE"]
    m = airborne_mask(r["t"].to_numpy(float), d.airborne)
    errs = [r.loc[m, a].to_numpy(float) - r.loc[m, f"{a}Des"].to_numpy(float)
            for a in ("R", "P") if a in r and f"{a}Des" in r]
    if not errs or not m.any():
        return None
    e = np.concatenate(errs)
    e = e[np.isfinite(e)]
    return float(np.sqrt(np.mean(e * e))) if e.size else None


# ---------------------------------------------------------------------------- the table
_M = FleetMetric
FLEET_METRICS: tuple[FleetMetric, ...] = (
    _M("hover_throttle_frac", "flights", hover_throttle, "fraction", 0.05,
       "CTUN.ThH at the end of the flight: its median over the last 5 s in the air, the hover throttle ArduCopter "
       "has learnt (0..1 of full throttle; after a drop-off the unloaded vehicle's)",
       label="hover throttle CTUN.ThH (end of flight)"),
    _M("mot_thst_hover", "flights", mot_thst_hover, "fraction", 0.05,
       "MOT_THST_HOVER parameter at boot (0..1; the parameter's own name)", label="MOT_THST_HOVER at boot"),
    _M("vibe_x_m_s2", "flights", vibe_x, "m/s/s", 0.25, "median VIBE.VibeX (first IMU) in the air",
       label="vibration VIBE.VibeX"),
    _M("vibe_y_m_s2", "flights", vibe_y, "m/s/s", 0.25, "median VIBE.VibeY (first IMU) in the air",
       label="vibration VIBE.VibeY"),
    _M("vibe_z_m_s2", "flights", vibe_z, "m/s/s", 0.25, "median VIBE.VibeZ (first IMU) in the air",
       label="vibration VIBE.VibeZ"),
    _M("clip_count", "flights", clip_count, "count", 10.0,
       "accelerometer clipping events in the log (rise of VIBE.Clip, or Clip0+Clip1+Clip2)", kind="absolute",
       label="accelerometer clipping events per flight", dtype="int64"),
    _M("battery_res_ohm", "flights", battery_res, "Ohm", 0.25, "median BAT.Res in the air (the monitor's estimate)",
       label="battery internal resistance BAT.Res"),
    _M("hover_current_a", "flights", hover_current, "A", None, "median BAT.Curr in the air",
       label="hover current BAT.Curr"),
    _M("voltage_sag_v", "flights", voltage_sag, "V", 0.25,
       "median BAT.Volt over the 2 s before arming minus over 3-13 s into the first airborne interval",
       label="voltage sag under the hover load"),
    _M("motor_divergence_us", "flights", motor_divergence, "us", 20.0,
       "max - min of the motors' mean RCOU outputs in the air (channels whose SERVOn_FUNCTION is 33-40, else "
       "C1-C4)", kind="absolute", label="motor output divergence (RCOU max - min)"),
    _M("esc_divergence_rpm", "flights", esc_divergence, "rpm", 200.0,
       "max - min of the ESCs' mean ESC.RPM in the air, by instance, where logged", kind="absolute",
       label="ESC RPM divergence (max - min)"),
    _M("rate_tracking_error_deg_s", "flights", rate_tracking_error, "deg/s", 0.25,
       "RMS of RATE.R - RDes and RATE.P - PDes together, in the air", label="rate-loop tracking error RMS"),
    _M("dc_gain", "models", None, "m/m", 0.10, "identified model DC gain", kind="absolute", group="model",
       label="identified model DC gain"),
    _M("foptd_tau_s", "models", None, "s", 0.25, "identified FOPTD time constant", group="model",
       label="identified FOPTD time constant"),
    _M("foptd_delay_s", "models", None, "s", 0.04, "identified FOPTD dead time (0.04 s: one 25 Hz sample)",
       kind="absolute", group="model", label="identified FOPTD dead time"),
    _M("max_error_m", "releases", None, "m", 0.25, "E_M at the first release, filtered altitude", group="model",
       label="E_M at release (filtered altitude)"),
    _M("compensation_time_s", "releases", None, "s", 1.0, "T_C at the first release, filtered altitude",
       kind="absolute", group="model", label="T_C at release (filtered altitude)"),
)


def flight_metrics() -> list[FleetMetric]:
    """The rows computed per flight (``table == "flights"``), in table order."""
    return [m for m in FLEET_METRICS if m.table == "flights"]


def trended() -> list[FleetMetric]:
    """The rows with a drift threshold, in table order."""
    return [m for m in FLEET_METRICS if m.threshold is not None]


def flight_figures(log, airborne, armed=()) -> dict:
    """``{column: value}`` of every ``flights`` metric for one boot (None where not logged)."""
    d = FlightData(log, tuple(airborne), tuple(armed))
    out = {}
    for m in flight_metrics():
        v = m.function(d)
        out[m.column] = (None if v is None else int(v)) if m.dtype == "int64" else num(v)
    return out
