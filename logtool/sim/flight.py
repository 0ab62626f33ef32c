"""One simulated load-drop flight (section 4.5), logged as ArduCopter would log it.

Timeline (defaults, duration 100 s): boot at t = 0, ALT_HOLD selected at 1.5 s, armed at 3 s,
the pilot raises the stick from 5 s, the vehicle climbs to ``hover_alt_m``
(3 m, under the rangefinder's 6 m limit), hovers with a few pilot nudges
(none in the last 7 s before the release), the load is released at
``release_t_s`` (40 s) by the RC switch, the vehicle hovers on for 46 s
(nudges again from 12 s after the release, once its response has died out,
until 3 s before the landing: about 30 s of excited hover after the release,
enough to identify the after-release model as well as the before-release
one), the pilot starts the landing at ``duration_s - 14 s`` (86 s),
touches down, and disarms.  Times are seconds since boot, the log's own time base
(``TimeUS * 1e-6``).

Rates (documented, ArduPilot-like): physics and inner loop every
``dt_s`` = 2.5 ms (400 Hz, ArduCopter's main loop), the outer-loop controller
under test every ``outer_ts_s`` = 0.04 s (25 Hz), ``CTUN`` and ``BARO`` at
25 Hz (each CTUN row is one outer-loop step: ``Alt`` the measurement it saw,
``DAlt`` the command it returned), ``RFND`` at 20 Hz, ``RCIN``/``RCOU`` at
10 Hz (ArduCopter's 10 Hz logging loop).

The outer loop (any :class:`logtool.control.base.Controller`) receives the
reference, the pilot's ALT_HOLD target (which during the hover before the
release is the hover altitude, section 4.5.1 "Reference input", and stays
there after it since the pilot leaves the stick at mid), and the measured
altitude ``CTUN.Alt``; it returns the altitude command ``CTUN.DAlt`` that the
inner loop (:mod:`logtool.sim.inner`) follows.  It is engaged once the vehicle
is airborne and disengaged at touchdown; before, the command is the
reference and the controller is held reset at the operating point.  The
pilot target is kept within 1.5 m of the altitude estimate (ArduCopter's
leash), so a climbing or landing target never runs away from the vehicle.

Maintenance messages (``maintenance_messages``, on in fleet mode
(:mod:`logtool.sim.fleet`), off by default so that the bundled sample flights
stay byte for byte what they were): ``BAT`` (:mod:`~logtool.sim.battery`),
``VIBE``, ``RATE`` and ``GPS`` (:mod:`~logtool.sim.airframe`) at the RC
logging rate (10 Hz; GPS at 5 Hz), from a random stream of their own (the
seed's second stream), so that the altitude loop's messages are the same with
and without them.  ``serial_number`` adds the vehicle's identity parameters
``BRD_SERIAL_NUM`` and ``SYSID_THISMAV``.

Figures of the release response (``SimulatedFlight.summary``, from
``CTUN.Alt``): altitude before (mean of the 2 s before the release), the
highest altitude and the rise above "before", the settling time (last exit
from the +/-0.15 m band around the reference, section 4.5.1, counted until
the nudges resume or the landing starts; ``None`` if never back inside), and
the altitude after (mean of the last 3 s of that window).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import ConfigError
from ..gpstime import gps_week_ms, parse_utc
from .airframe import Airframe, AirframeParams
from .battery import Battery, BatteryParams
from .inner import InnerLoop, InnerLoopParams
from .pilot import STICK_MID_US, THR_DZ_US, Pilot, climb_rate_from_stick, plan_nudges
from .sensors import AltitudeEstimate, SensorParams, pressure_pa, rangefinder_reading
from .vehicle import Vehicle, VehicleParams

# ArduPilot event ids (AP_Logger LogEvent)
EV_ARMED = 10
EV_DISARMED = 11
EV_LAND_COMPLETE = 18
EV_NOT_LANDED = 28
EV_GRIPPER_RELEASE = 47

MODE_STABILIZE = 0
MODE_ALT_HOLD = 2

GRIP_GRAB_US = 1900
GRIP_RELEASE_US = 1100
GRIP_RC_CHANNEL = 8       # RC8_OPTION = 19 (gripper)
GRIP_SERVO_CHANNEL = 9    # SERVO9_FUNCTION = 28 (gripper)
SWITCH_LOW_US = 1100
SWITCH_HIGH_US = 1900

FIRMWARE = "ArduCopter V4.5.0 (logtool-sim)"

LAND_MARGIN_S = 14.0
TARGET_LEASH_M = 1.5   # the pilot target stays within 1.5 m of the altitude estimate
NUDGE_QUIET_S = 7.0    # no nudge in the last 7 s before the release
NUDGE_AFTER_S = 12.0   # nudges resume 12 s after the release
MIN_HOVER_BEFORE_RELEASE_S = 12.0


@dataclass(frozen=True)
class FlightConfig:
    """Everything that defines one simulated flight (the sidecar records it).

    Times in seconds since boot.  ``controller_params`` override the
    controller's defaults (``logtool.control.config``).  ``baro_noise_m`` and
    ``rfnd_noise_m`` are the flight's sensor noise (``logtool simulate
    --baro-noise / --rfnd-noise``); they override the fields of the same name
    in ``sensors``.
    """

    load_kg: float = 0.4
    release_t_s: float = 40.0
    duration_s: float = 100.0
    seed: int = 1
    controller: str = "pid"
    controller_params: dict = field(default_factory=dict)
    gust_m_s: float = 0.3
    gust_tc_s: float = 2.0
    baro_noise_m: float = 0.10
    rfnd_noise_m: float = 0.02
    hover_alt_m: float = 3.0
    nudges: bool = True
    arm_t_s: float = 3.0
    takeoff_t_s: float = 5.0
    release_delay_s: float = 0.05
    dt_s: float = 0.0025
    outer_ts_s: float = 0.04
    ctun_hz: float = 25.0
    rc_hz: float = 10.0
    rfnd_hz: float = 20.0
    vehicle: VehicleParams = field(default_factory=VehicleParams)
    inner: InnerLoopParams = field(default_factory=InnerLoopParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    maintenance_messages: bool = False
    battery: BatteryParams = field(default_factory=BatteryParams)
    airframe: AirframeParams = field(default_factory=AirframeParams)
    utc_start: str = "2026-11-02T08:00:00Z"
    serial_number: int | None = None

    def __post_init__(self) -> None:
        def num(name, lo=None, strict=False):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
                raise ConfigError(f"{name} = {v!r}: expected a finite number")
            if lo is not None and (v < lo or (strict and v == lo)):
                rel = ">" if strict else ">="
                raise ConfigError(f"{name} = {v!r}: expected a number {rel} {lo}")

        num("load_kg", 0.0)
        num("duration_s", 40.0)
        num("release_t_s", 0.0)
        num("gust_m_s", 0.0)
        num("baro_noise_m", 0.0)
        num("rfnd_noise_m", 0.0)
        num("hover_alt_m", 1.0)
        num("dt_s", 0.0, strict=True)
        for name in ("gust_tc_s", "outer_ts_s", "ctun_hz", "rc_hz", "rfnd_hz"):  # divisors below
            num(name, 0.0, strict=True)
        parse_utc(self.utc_start)
        sn = self.serial_number
        if sn is not None and (isinstance(sn, bool) or not isinstance(sn, (int, np.integer)) or not 0 < sn < 2**31):
            raise ConfigError(f"serial_number = {sn!r}: expected a positive integer (BRD_SERIAL_NUM)")
        if not isinstance(self.seed, (int, np.integer)) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError(f"seed = {self.seed!r}: expected a non-negative integer")
        if self.duration_s > 3600.0:  # one hour: past any battery, and the benchmark's length
            raise ConfigError(f"duration {self.duration_s} s: expected at most 3600 s")
        if self.hover_alt_m > self.sensors.rfnd_max_m - 1.0:
            raise ConfigError(
                f"hover_alt_m = {self.hover_alt_m}: expected at most {self.sensors.rfnd_max_m - 1.0} m "
                "(the rangefinder's range is 6 m, section 4.4.3)"
            )
        hover = self.vehicle.hover_throttle(self.load_kg)
        if hover > 0.75 * self.inner.spin_max**2:
            raise ConfigError(
                f"load mass {self.load_kg} kg: too heavy, the vehicle would need {100 * hover:.0f} % "
                f"of its maximum thrust to hover (at most {75 * self.inner.spin_max**2:.0f} %)"
            )
        if abs(self.inner.loop_hz * self.dt_s - 1.0) > 1e-9:
            # the inner loop's acceleration filter (PSC_ACCZ_FLTE) is discretised at loop_hz
            raise ConfigError(f"dt_s = {self.dt_s}: expected 1 / inner.loop_hz = {1.0 / self.inner.loop_hz} s "
                              "(the inner loop runs every integration step)")
        ratio = self.outer_ts_s / self.dt_s
        if abs(ratio - round(ratio)) > 1e-9 or round(ratio) < 1:
            raise ConfigError(f"outer_ts_s = {self.outer_ts_s}: expected a multiple of dt_s = {self.dt_s}")
        for name in ("ctun_hz", "rc_hz", "rfnd_hz"):
            k = 1.0 / (getattr(self, name) * self.dt_s)
            if abs(k - round(k)) > 1e-9:
                raise ConfigError(f"{name} = {getattr(self, name)}: expected a rate dividing 1/dt_s")
        earliest = self.earliest_release_t_s
        if self.release_t_s > self.duration_s:
            raise ConfigError(
                f"release time {self.release_t_s} s: after the end of the flight (duration {self.duration_s} s)"
            )
        if self.release_t_s >= self.land_t_s:
            raise ConfigError(
                f"release time {self.release_t_s} s: after the landing, which starts at {self.land_t_s} s "
                f"(duration {self.duration_s} s minus {LAND_MARGIN_S} s); expected {earliest}..{self.land_t_s} s"
            )
        if self.release_t_s < earliest:
            raise ConfigError(
                f"release time {self.release_t_s} s: before the vehicle has settled in hover; "
                f"expected {earliest}..{self.land_t_s} s"
            )

    @property
    def land_t_s(self) -> float:
        """When the pilot starts the landing."""
        return self.duration_s - LAND_MARGIN_S

    @property
    def earliest_release_t_s(self) -> float:
        return self.takeoff_t_s + MIN_HOVER_BEFORE_RELEASE_S

    def replace(self, **changes) -> "FlightConfig":
        return dataclasses.replace(self, **changes)

    def to_dict(self) -> dict:
        d = {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}
        d["controller_params"] = dict(self.controller_params)
        d["vehicle"] = self.vehicle.to_dict()
        d["inner"] = self.inner.to_dict()
        d["sensors"] = self.sensors.to_dict()
        d["battery"] = self.battery.to_dict()
        d["airframe"] = self.airframe.to_dict()
        return d

    @classmethod
    def from_dict(cls, d: dict) -> "FlightConfig":
        names = {f.name for f in dataclasses.fields(cls)}
        kw = {k: v for k, v in d.items() if k in names}
        if "vehicle" in kw:
            kw["vehicle"] = VehicleParams.from_dict(kw["vehicle"])
        if "inner" in kw:
            kw["inner"] = InnerLoopParams.from_dict(kw["inner"])
        if "sensors" in kw:
            kw["sensors"] = SensorParams.from_dict(kw["sensors"])
        if "battery" in kw:
            kw["battery"] = BatteryParams.from_dict(kw["battery"])
        if "airframe" in kw:
            kw["airframe"] = AirframeParams.from_dict(kw["airframe"])
        return cls(**kw)


@dataclass(frozen=True)
class SimulatedFlight:
    """The logged series of one flight, its events, and what happened.

    ``rows`` maps a message name to its rows (tuples in column order, physical
    units as pymavlink returns them); ``summary`` holds the flight's figures
    (times of take-off, release, touchdown; altitude before/after the release,
    rise, settling time).
    """

    config: FlightConfig
    rows: dict
    summary: dict
    params: dict

    def column(self, message: str, name: str) -> np.ndarray:
        cols = MESSAGE_COLUMNS[message]
        i = cols.index(name)
        return np.array([r[i] for r in self.rows[message]], dtype=float)

    def t_s(self, message: str) -> np.ndarray:
        return self.column(message, "TimeUS") * 1e-6

    def to_dict(self) -> dict:
        return {
            "config": self.config.to_dict(),
            "summary": dict(self.summary),
            "params": {k: list(v) for k, v in self.params.items()},
            "rows": {name: [list(r) for r in rows] for name, rows in self.rows.items()},
        }

    @classmethod
    def from_dict(cls, d: dict) -> "SimulatedFlight":
        return cls(
            config=FlightConfig.from_dict(d["config"]),
            rows={name: [tuple(r) for r in rows] for name, rows in d["rows"].items()},
            summary=dict(d["summary"]),
            params={k: tuple(v) for k, v in d["params"].items()},
        )


# ----------------------------------------------------------------------------- formats
#: (type id, name, format, columns, units, multipliers), ArduCopter 4.5 definitions.
MESSAGE_FORMATS = [
    (119, "UNIT", "QbZ", "TimeUS,Id,Label", "s--", "F--"),
    (118, "FMTU", "QBNN", "TimeUS,FmtType,UnitIds,MultIds", "s---", "F---"),
    (120, "MULT", "Qbd", "TimeUS,Id,Mult", "s--", "F--"),
    (32, "PARM", "QNff", "TimeUS,Name,Value,Default", "s---", "F---"),
    (59, "MSG", "QZ", "TimeUS,Message", "s-", "F-"),
    (122, "MODE", "QMBB", "TimeUS,Mode,ModeNum,Rsn", "s---", "F---"),
    (181, "EV", "QB", "TimeUS,Id", "s-", "F-"),
    (64, "BARO", "QBfffcfIffB", "TimeUS,I,Alt,AltAMSL,Press,Temp,CRt,SMS,Offset,GndTemp,Health",
     "s#mmPOnsmO-", "F-000B0C?0-"),
    (0, "CTUN", "Qffffffefffhh", "TimeUS,ThI,ABst,ThO,ThH,DAlt,Alt,BAlt,DSAlt,SAlt,TAlt,DCRt,CRt",
     "s----mmmmmmnn", "F----00B000BB"),
    (60, "RCIN", "QHHHHHHHHHHHHHH", "TimeUS," + ",".join(f"C{i}" for i in range(1, 15)),
     "s" + "Y" * 14, "F" + "-" * 14),
    (62, "RCOU", "QHHHHHHHHHHHHHH", "TimeUS," + ",".join(f"C{i}" for i in range(1, 15)),
     "s" + "Y" * 14, "F" + "-" * 14),
    (116, "RFND", "QBCBBb", "TimeUS,Instance,Dist,Stat,Orient,Quality", "s#m--%", "F-B---"),
]
#: The maintenance messages (``FlightConfig.maintenance_messages``), ArduCopter 4.5 layouts.
MAINTENANCE_FORMATS = [
    (147, "BAT", "QBfffffcfBBB", "TimeUS,Inst,Volt,VoltR,Curr,CurrTot,EnrgTot,Temp,Res,RemPct,H,SH",
     "s#vvA?XOw%--", "F-000?0B0---"),
    (164, "VIBE", "QBfffI", "TimeUS,IMU,VibeX,VibeY,VibeZ,Clip", "s#ooo-", "F-000-"),
    (140, "RATE", "Qffffffffffff", "TimeUS,RDes,R,ROut,PDes,P,POut,YDes,Y,YOut,ADes,A,AOut",
     "skk-kk-kk-oo-", "F000000000000"),
    (130, "GPS", "QBBIHBcLLeffffB", "TimeUS,I,Status,GMS,GWk,NSats,HDop,Lat,Lng,Alt,Spd,GCrs,VZ,Yaw,U",
     "s#-s-S-DUmnhnh-", "F--C--0000000--"),
]
MESSAGE_COLUMNS = {name: cols.split(",") for _, name, _, cols, _, _ in MESSAGE_FORMATS + MAINTENANCE_FORMATS}
DATA_MESSAGES = ("MODE", "EV", "MSG", "BARO", "CTUN", "RCIN", "RCOU", "RFND")
MAINTENANCE_MESSAGES = ("BAT", "VIBE", "RATE", "GPS")


def log_params(config: FlightConfig) -> dict:
    """PARM values (name -> (value, default)) of the simulated vehicle."""
    inner, veh, sen = config.inner, config.vehicle, config.sensors
    hover0 = veh.hover_throttle(config.load_kg)  # learnt on earlier flights with this load
    return {
        "FRAME_CLASS": (1, 0), "FRAME_TYPE": (1, 1),
        "FLTMODE1": (MODE_ALT_HOLD, 7), "FLTMODE_CH": (5, 5),
        "RCMAP_THROTTLE": (3, 3), "RCMAP_ROLL": (1, 1), "RCMAP_PITCH": (2, 2), "RCMAP_YAW": (4, 4),
        "RC3_MIN": (1000, 1100), "RC3_MAX": (2000, 1900), "RC3_TRIM": (1000, 1500),
        f"RC{GRIP_RC_CHANNEL}_OPTION": (19, 0),
        f"SERVO{GRIP_SERVO_CHANNEL}_FUNCTION": (28, 0),
        f"SERVO{GRIP_SERVO_CHANNEL}_MIN": (1100, 1100), f"SERVO{GRIP_SERVO_CHANNEL}_MAX": (1900, 1900),
        "GRIP_ENABLE": (1, 0), "GRIP_TYPE": (1, 0),
        "GRIP_GRAB": (GRIP_GRAB_US, 1900), "GRIP_RELEASE": (GRIP_RELEASE_US, 1100), "GRIP_NEUTRAL": (1500, 1500),
        "THR_DZ": (THR_DZ_US, 100), "PILOT_SPEED_UP": (100 * inner.speed_up_m_s, 250),
        "PILOT_SPEED_DN": (100 * inner.speed_dn_m_s, 0), "PILOT_ACCEL_Z": (250, 250),
        "MOT_THST_HOVER": (round(hover0, 4), 0.35), "MOT_HOVER_LEARN": (2, 2),
        "MOT_THST_EXPO": (1.0, 0.65), "MOT_SPIN_ARM": (inner.spin_arm, 0.1),
        "MOT_SPIN_MIN": (inner.spin_min, 0.15), "MOT_SPIN_MAX": (inner.spin_max, 0.95),
        "MOT_PWM_MIN": (veh.pwm_min_us, 0), "MOT_PWM_MAX": (veh.pwm_max_us, 0),
        "MOT_SPOOL_TIME": (inner.spool_time_s, 0.5),
        "PSC_POSZ_P": (inner.pos_p, 1.0), "PSC_VELZ_P": (inner.vel_p, 5.0),
        "PSC_ACCZ_P": (inner.accel_p, 0.5), "PSC_ACCZ_I": (inner.accel_i, 1.0),
        "PSC_ACCZ_D": (0.0, 0.0), "PSC_ACCZ_FF": (round(flight_accel_ff(config), 4), 0.0), "PSC_ACCZ_IMAX": (inner.accel_imax, 800),
        "PSC_ACCZ_FLTE": (inner.accel_filt_hz, 20),
        "RNGFND1_TYPE": (2, 0), "RNGFND1_MIN_CM": (100 * sen.rfnd_min_m, 20),
        "RNGFND1_MAX_CM": (100 * sen.rfnd_max_m, 700), "RNGFND1_ORIENT": (25, 25),
        "RNGFND1_GNDCLEAR": (100 * sen.rfnd_mount_m, 10),
        "SCHED_LOOP_RATE": (round(1.0 / config.dt_s), 400),
        "LOG_BITMASK": (180222, 180222),
    } | ({"BRD_SERIAL_NUM": (config.serial_number, 0), "SYSID_THISMAV": (1, 1)}
         if config.serial_number is not None else {})


def _settle_figures(t, alt, t_rel, t_end, reference, band=0.15):
    before_mask = (t >= t_rel - 2.0) & (t < t_rel)
    after_mask = (t >= t_rel) & (t < t_end)
    if not before_mask.any() or not after_mask.any():
        return {}
    before = float(np.mean(alt[before_mask]))
    ta, ya = t[after_mask], alt[after_mask]
    k = int(np.argmax(ya))
    outside = np.nonzero(np.abs(ya - reference) > band)[0]
    if outside.size == 0:
        settle = 0.0
    elif outside[-1] == ya.size - 1:
        settle = None
    else:
        settle = float(ta[outside[-1] + 1] - t_rel)
    final_mask = (t >= t_end - 3.0) & (t < t_end)
    return {
        "altitude_before_release_m": before,
        "altitude_after_release_m": float(np.mean(alt[final_mask])),
        "max_altitude_after_release_m": float(ya[k]),
        "rise_m": float(ya[k] - before),
        "rise_time_s": float(ta[k] - t_rel),
        "settle_time_s": settle,
        "settle_band_m": band,
    }


@dataclass(frozen=True)
class _Rates:
    """The loop's step and the rates of its slower parts, in steps of ``dt_s``."""

    dt_s: float
    n: int            # steps after the first
    k_outer: int      # outer-loop controller
    k_ctun: int       # CTUN, BARO, slow disturbances
    k_rc: int         # RCIN, RCOU, stick tremor, maintenance messages
    k_rfnd: int       # rangefinder

    @classmethod
    def of(cls, c: FlightConfig) -> _Rates:
        dt = c.dt_s
        return cls(dt, int(round(c.duration_s / dt)), int(round(c.outer_ts_s / dt)),
                   int(round(1.0 / (c.ctun_hz * dt))), int(round(1.0 / (c.rc_hz * dt))),
                   int(round(1.0 / (c.rfnd_hz * dt))))


@dataclass(frozen=True)
class _Noise:
    """The flight's noise streams, drawn up front so that the flight is a pure function of the seed."""

    accel: np.ndarray
    baro_white: np.ndarray
    drift_w: np.ndarray
    rfnd_w: np.ndarray
    gust_w: np.ndarray
    tremor_w: np.ndarray
    motor_jit: np.ndarray
    drift0: float


@dataclass
class _Sensors:
    """Sensor errors and disturbances between the steps (barometer, rangefinder, gust, tremor)."""

    drift_a: float
    gust_a: float
    drift_b: float    # first-order (OU) innovation gains
    gust_b: float
    baro_err: float
    drift: float
    rfnd: tuple
    tremor_a: float = 0.8
    gust: float = 0.0
    tremor: float = 0.0
    baro_alt: float = 0.0
    baro_alt_prev: float = 0.0
    baro_crt: float = 0.0
    ib: int = 0       # row of the 25 Hz streams


@dataclass
class _Phase:
    """Where the flight is: mode, arming, take-off, release, landing, and the pilot's target."""

    mode_set: bool = False
    armed: bool = False
    flying: bool = False        # take-off started (ArduPilot: not land_complete)
    airborne: bool = False      # has left the ground since take-off
    released: bool = False
    load_gone: bool = False
    ground_since: float | None = None
    landed_t: float | None = None
    disarm_t: float | None = None
    target: float = 0.0         # pilot (ALT_HOLD) target, the reference


@dataclass
class _Outer:
    """The outer-loop controller under test and its last command (DAlt)."""

    controller: Any
    engaged: bool = False
    command: float = 0.0


@dataclass
class _Plant:
    """The vehicle, its inner loop, altitude estimate and pilot, and the actuator outputs."""

    vehicle: Vehicle
    inner: InnerLoop
    est: AltitudeEstimate
    pilot: Pilot
    pwm: float
    servo: int = GRIP_GRAB_US
    switch: int = SWITCH_LOW_US


@dataclass
class _Logbook:
    """The rows of every message, the summary figures and the maintenance messages' state."""

    rows: dict
    summary: dict
    maint: _Maintenance | None
    temp_c: float


def _us(t, offset=0):
    return int(round(t * 1e6)) + offset


def _draw(c: FlightConfig, rates: _Rates, sen_p) -> tuple[float, list, _Noise]:
    """Hover goal, nudges and noise streams, in the seed's order of draws."""
    inner_p = c.inner
    rng = np.random.default_rng(c.seed)
    n, k_ctun = rates.n, rates.k_ctun
    hover_goal = c.hover_alt_m + float(rng.uniform(-0.3, 0.3))
    # nudges in the hover before the release (ending NUDGE_QUIET_S before it, so that
    # the vehicle has settled at the reference) and after it (once the release
    # response has died out, until shortly before the landing)
    nudges = []
    if c.nudges:
        nudges = plan_nudges(rng, c.takeoff_t_s + 8.0, c.release_t_s - NUDGE_QUIET_S,
                             inner_p.speed_up_m_s, inner_p.speed_dn_m_s)
        nudges += plan_nudges(rng, c.release_t_s + NUDGE_AFTER_S, c.land_t_s - 3.0,
                              inner_p.speed_up_m_s, inner_p.speed_dn_m_s)
    noise = _Noise(
        accel=rng.standard_normal(n + 1) * sen_p.accel_noise_m_s2,
        baro_white=rng.standard_normal(n // k_ctun + 2) * c.baro_noise_m,
        drift_w=rng.standard_normal(n // k_ctun + 2),
        rfnd_w=rng.standard_normal(n // rates.k_rfnd + 2),
        gust_w=rng.standard_normal(n // k_ctun + 2),
        tremor_w=rng.standard_normal(n // rates.k_rc + 2),
        motor_jit=rng.standard_normal((n // rates.k_rc + 2, 4)),
        drift0=float(rng.normal(0.0, sen_p.baro_drift_m * 0.3)),
    )
    return hover_goal, nudges, noise


def _plant(c: FlightConfig, sen_p, hover_goal: float, nudges: list) -> _Plant:
    veh_p, inner_p = c.vehicle, c.inner
    vehicle = Vehicle(veh_p, c.load_kg)
    inner = InnerLoop(inner_p, veh_p.hover_throttle(c.load_kg), veh_p.pwm_min_us, veh_p.pwm_max_us,
                      accel_ff=flight_accel_ff(c))
    est = AltitudeEstimate(sen_p)
    # the pilot eases off early by the climb's tracking lag (climb rate / PSC_POSZ_P)
    climb_stick = 1700.0
    lag = climb_rate_from_stick(climb_stick, inner_p.speed_up_m_s, inner_p.speed_dn_m_s) / inner_p.pos_p
    pilot = Pilot(c.takeoff_t_s, hover_goal, c.land_t_s, nudges, climb_stick_us=climb_stick,
                  anticipation_m=0.6 * lag)
    return _Plant(vehicle, inner, est, pilot, pwm=veh_p.pwm_min_us)


def _sensors(c: FlightConfig, sen_p, drift0: float) -> _Sensors:
    drift_a = math.exp(-1.0 / (c.ctun_hz * sen_p.baro_drift_tc_s))
    gust_a = math.exp(-1.0 / (c.ctun_hz * c.gust_tc_s))
    return _Sensors(drift_a=drift_a, gust_a=gust_a,
                    drift_b=math.sqrt(1 - drift_a**2) * sen_p.baro_drift_m,
                    gust_b=math.sqrt(1 - gust_a**2) * c.gust_m_s,
                    baro_err=drift0, drift=drift0, rfnd=(sen_p.rfnd_mount_m, 2))


def _logbook(c: FlightConfig, rates: _Rates, sen_p, hover_goal: float, nudges: list) -> _Logbook:
    messages = DATA_MESSAGES + (MAINTENANCE_MESSAGES if c.maintenance_messages else ())
    rows: dict[str, list] = {m: [] for m in messages}
    maint = _Maintenance(c, rates.n // rates.k_rc + 2) if c.maintenance_messages else None
    summary: dict[str, Any] = {"hover_goal_m": hover_goal, "nudges": [x.to_dict() for x in nudges]}
    rows["MSG"].append((_us(0.05), FIRMWARE))
    rows["MSG"].append((_us(0.05, 40), "logtool simulation: not a real flight"))
    rows["MSG"].append((_us(0.05, 80), "Frame: QUAD/X"))
    rows["MODE"].append((_us(0.1), MODE_STABILIZE, MODE_STABILIZE, 1))
    return _Logbook(rows, summary, maint, temp_c=sen_p.ground_temp_c + 6.0)


def simulate(config: FlightConfig, controller: Any = None) -> SimulatedFlight:
    """Fly ``config``; ``controller`` defaults to ``make_controller(config.controller, ...)``.

    Deterministic for a given config (its ``seed`` drives every random draw).
    """
    if controller is None:
        controller = make_flight_controller(config)
    c = config
    sen_p = dataclasses.replace(c.sensors, baro_noise_m=c.baro_noise_m, rfnd_noise_m=c.rfnd_noise_m)
    rates = _Rates.of(c)
    hover_goal, nudges, noise = _draw(c, rates, sen_p)
    plant = _plant(c, sen_p, hover_goal, nudges)
    book = _logbook(c, rates, sen_p, hover_goal, nudges)
    sens = _sensors(c, sen_p, noise.drift0)
    phase, outer = _Phase(), _Outer(controller)
    for i in range(rates.n + 1):
        _step(c, sen_p, rates, noise, i, plant, sens, phase, outer, book)
    return _finish(c, book)


def _step(c, sen_p, rates, noise, i, plant, sens, phase, outer, book) -> None:
    """One step of ``dt_s``: sensors, phase of flight, controllers, logging, physics."""
    t = i * rates.dt_s
    vehicle, est = plant.vehicle, plant.est
    alt_est = vehicle.h + est.err
    climb_est = vehicle.v + est.err_rate
    _sense(c, sen_p, rates, noise, i, vehicle, sens)
    _mode_and_arming(c, t, phase, book)
    stick_read = _pilot(c, rates, noise, i, t, alt_est, plant, sens, phase, book)
    _outer_loop(c, rates, i, t, alt_est, phase, outer)
    # --- inner loop and motors (400 Hz) ----------------------------------------------
    accel_meas = vehicle.accel + noise.accel[i]
    if phase.flying:
        plant.pwm = plant.inner.update(rates.dt_s, outer.command, alt_est, climb_est, accel_meas,
                                       learn_hover=phase.airborne)
    else:
        plant.inner.accel_f = 0.0
        plant.pwm = plant.inner.idle_pwm(phase.armed)
    _log(c, sen_p, rates, noise, i, t, alt_est, climb_est, stick_read, plant, sens, phase, outer, book)
    # --- physics ---------------------------------------------------------------------
    est.update(rates.dt_s, sens.baro_err)
    vehicle.step(rates.dt_s, plant.pwm, sens.gust)
    if book.maint is not None:
        book.maint.battery.step(rates.dt_s, vehicle.thrust_n)


def _sense(c, sen_p, rates, noise, i, vehicle, s: _Sensors) -> None:
    """Slow sensors and disturbances (25 Hz), the rangefinder (20 Hz)."""
    if i % rates.k_ctun == 0:
        s.drift = s.drift_a * s.drift + s.drift_b * noise.drift_w[s.ib]
        s.gust = s.gust_a * s.gust + s.gust_b * noise.gust_w[s.ib]
        s.baro_err = s.drift + noise.baro_white[s.ib]
        s.baro_alt_prev = s.baro_alt
        s.baro_alt = vehicle.h + s.baro_err
        s.baro_crt += 0.2 * ((s.baro_alt - s.baro_alt_prev) * c.ctun_hz - s.baro_crt)
        s.ib += 1
    if i % rates.k_rfnd == 0:
        s.rfnd = rangefinder_reading(sen_p, vehicle.h, float(noise.rfnd_w[i // rates.k_rfnd]))


def _mode_and_arming(c, t, ph: _Phase, book: _Logbook) -> None:
    if not ph.mode_set and t >= 1.5:
        book.rows["MODE"].append((_us(t, 5), MODE_ALT_HOLD, MODE_ALT_HOLD, 1))
        ph.mode_set = True
    if not ph.armed and ph.disarm_t is None and t >= c.arm_t_s:
        ph.armed = True
        book.rows["EV"].append((_us(t, 7), EV_ARMED))
        book.summary["armed_t_s"] = t


def _pilot(c, rates, noise, i, t, alt_est, plant: _Plant, s: _Sensors, ph: _Phase, book: _Logbook) -> float:
    """The pilot's stick (with tremor), the release, take-off and landing; the stick as read."""
    inner_p, rows, summary = c.inner, book.rows, book.summary
    stick = plant.pilot.update(t, plant.vehicle.h, ph.landed_t is not None)
    if i % rates.k_rc == 0:
        s.tremor = s.tremor_a * s.tremor + 0.6 * 4.0 * noise.tremor_w[i // rates.k_rc]
    stick_read = stick + s.tremor
    if not ph.released and t >= c.release_t_s:
        ph.released = True
        plant.switch = SWITCH_HIGH_US
        plant.servo = GRIP_RELEASE_US
        rows["EV"].append((_us(t, 9), EV_GRIPPER_RELEASE))
        rows["MSG"].append((_us(t, 11), "Gripper load releasing"))
        summary["release_t_s"] = t
        summary["release_altitude_m"] = alt_est
        summary["reference_m"] = ph.target
    if ph.released and not ph.load_gone and t >= c.release_t_s + c.release_delay_s:
        ph.load_gone = True
        plant.vehicle.release()
        summary["load_leaves_t_s"] = t
    climb_req = climb_rate_from_stick(stick_read, inner_p.speed_up_m_s, inner_p.speed_dn_m_s)
    if ph.armed and not ph.flying and ph.landed_t is None and climb_req > 0.0:
        ph.flying = True
        plant.inner.reset_landed()
        ph.target = alt_est
        summary["takeoff_t_s"] = t
    if ph.flying:
        _fly(t, rates.dt_s, alt_est, climb_req, stick_read, plant, ph, book)
    else:
        ph.target = alt_est
    if ph.armed and ph.disarm_t is not None and t >= ph.disarm_t:
        ph.armed = False
        rows["EV"].append((_us(t, 17), EV_DISARMED))
        summary["disarmed_t_s"] = t
    return stick_read


def _fly(t, dt, alt_est, climb_req, stick_read, plant: _Plant, ph: _Phase, book: _Logbook) -> None:
    """The pilot's target while flying, lift-off and the land detector."""
    vehicle, rows, summary = plant.vehicle, book.rows, book.summary
    ph.target += climb_req * dt
    # ArduCopter keeps the target within a leash of the vehicle (no run-away target)
    if ph.target > alt_est + TARGET_LEASH_M:
        ph.target = alt_est + TARGET_LEASH_M
    elif ph.target < alt_est - TARGET_LEASH_M:
        ph.target = alt_est - TARGET_LEASH_M
    if not ph.airborne and not vehicle.on_ground and vehicle.h > 0.2:
        ph.airborne = True
        rows["EV"].append((_us(t, 13), EV_NOT_LANDED))
        summary["liftoff_t_s"] = t
    if ph.airborne and plant.pilot.hover_t_s is not None and "hover_t_s" not in summary:
        summary["hover_t_s"] = plant.pilot.hover_t_s
    # land detector: on the ground with the stick below the dead zone for 1 s
    if ph.airborne and vehicle.on_ground and stick_read < STICK_MID_US - THR_DZ_US:
        ph.ground_since = t if ph.ground_since is None else ph.ground_since
        if t - ph.ground_since >= 1.0:
            ph.flying = False
            ph.landed_t = t
            rows["EV"].append((_us(t, 15), EV_LAND_COMPLETE))
            summary["land_complete_t_s"] = t
            summary["touchdown_t_s"] = ph.ground_since
            ph.disarm_t = t + 2.5
    else:
        ph.ground_since = None


def _outer_loop(c, rates, i, t, alt_est, ph: _Phase, outer: _Outer) -> None:
    """The controller under test, engaged while airborne; otherwise the command is the reference."""
    if i % rates.k_outer != 0:
        return
    if ph.flying and ph.airborne:
        if not outer.engaged:
            outer.controller.reset(ph.target, alt_est)
            outer.engaged = True
        outer.command = float(outer.controller.step(ph.target, alt_est))
        if not math.isfinite(outer.command):
            raise ConfigError(f"controller {c.controller!r} returned a non-finite command at t = {t:.2f} s")
    else:
        outer.engaged = False
        outer.command = ph.target


def _log(c, sen_p, rates, noise, i, t, alt_est, climb_est, stick_read, plant: _Plant, s: _Sensors,
         ph: _Phase, outer: _Outer, book: _Logbook) -> None:
    """This step's rows of BARO, CTUN, RFND, RCIN, RCOU (and the maintenance messages)."""
    rows, veh_p, inner = book.rows, c.vehicle, plant.inner
    if i % rates.k_ctun == 0:
        tus = _us(t, 120)
        rows["BARO"].append((tus, 0, s.baro_alt, s.baro_alt + sen_p.field_elevation_m,
                             pressure_pa(s.baro_alt + sen_p.field_elevation_m), book.temp_c, s.baro_crt,
                             int(round(t * 1000)), 0.0, sen_p.ground_temp_c, 1))
        rows["CTUN"].append((tus + 230, inner.thr_in, 0.0, inner.thr_out, inner.thr_hover, outer.command,
                             alt_est, s.baro_alt, 0.0, s.rfnd[0], 0.0,
                             int(round(100 * inner.climb_target)) if ph.flying else 0,
                             int(round(100 * climb_est))))
    if i % rates.k_rfnd == 0:
        rows["RFND"].append((_us(t, 400), 0, s.rfnd[0], s.rfnd[1], 25, 100 if s.rfnd[1] == 4 else 0))
    if i % rates.k_rc == 0:
        j = i // rates.k_rc
        rc = [1500, 1500, int(round(stick_read)), 1500,
              1500, 1000, 1000, plant.switch, 0, 0, 0, 0, 0, 0]
        rc[2] = min(max(rc[2], 1000), 2000)
        rows["RCIN"].append((_us(t, 600), *rc))
        jit = noise.motor_jit[j] - noise.motor_jit[j].mean() if ph.flying else np.zeros(4)
        per_motor = veh_p.motor_pwm_us(plant.pwm) if ph.flying else [plant.pwm] * 4
        motors = [int(round(min(max(m + 4.0 * x, veh_p.pwm_min_us), veh_p.pwm_max_us)))
                  for m, x in zip(per_motor, jit)]
        rows["RCOU"].append((_us(t, 700), *motors, 0, 0, 0, 0, plant.servo, 0, 0, 0, 0, 0))
        if book.maint is not None:
            actuator = (plant.pwm - veh_p.pwm_min_us) / (veh_p.pwm_max_us - veh_p.pwm_min_us)
            book.maint.log(rows, j, t, _us, ph.flying, actuator, plant.vehicle, alt_est + sen_p.field_elevation_m)


def _finish(c: FlightConfig, book: _Logbook) -> SimulatedFlight:
    rows, summary = book.rows, book.summary
    if "release_t_s" in summary:
        t_ct = np.array([r[0] for r in rows["CTUN"]]) * 1e-6
        alt = np.array([r[6] for r in rows["CTUN"]])
        # the release response: from the release until the nudges resume (or the landing)
        t_end = min(c.land_t_s, summary["release_t_s"] + NUDGE_AFTER_S) if c.nudges else c.land_t_s
        summary.update(_settle_figures(t_ct, alt, summary["release_t_s"], t_end, summary["reference_m"]))
    summary["duration_s"] = c.duration_s
    summary = {k: (float(v) if isinstance(v, (float, np.floating)) else v) for k, v in summary.items()}
    return SimulatedFlight(config=c, rows=rows, summary=summary, params=log_params(c))


class _Maintenance:
    """The maintenance messages' state and their own random stream (see the module docstring)."""

    def __init__(self, c: FlightConfig, n_rows: int) -> None:
        rng = np.random.default_rng([c.seed, 1])
        self.noise = rng.standard_normal((n_rows, 9))
        self.u_clip = rng.uniform(size=n_rows)
        self.battery = Battery(c.battery)
        self.airframe = Airframe(c.airframe, c.vehicle.motor_thrust_scale, c.gust_m_s, 1.0 / c.rc_hz)
        self.week, self.ms0 = gps_week_ms(parse_utc(c.utc_start))
        self.elevation = c.sensors.field_elevation_m
        self.lat, self.lng = c.airframe.latitude_deg, c.airframe.longitude_deg

    def log(self, rows, j, t, us, flying, actuator, vehicle, alt_amsl) -> None:
        z = self.noise[j]
        rows["BAT"].append(self.battery.row(us(t, 720), z[0], z[1]))
        rows["VIBE"].append(self.airframe.vibe_row(us(t, 740), max(actuator, 0.0), flying, z[2:5], self.u_clip[j]))
        rows["RATE"].append(self.airframe.rate_row(us(t, 760), flying, z[5:9], vehicle.accel))
        if j % 2 == 0 and t >= 1.0:
            ms = self.ms0 + int(round(t * 1000.0))
            week, ms = self.week + ms // 604_800_000, ms % 604_800_000
            rows["GPS"].append((us(t, 780), 0, 3, ms, week, 12, 0.8, self.lat, self.lng, alt_amsl,
                                0.0, 0.0, -vehicle.v, 0.0, 1))


def make_flight_controller(config: FlightConfig):
    """The outer-loop controller ``config.controller`` at ``config.outer_ts_s``.

    Model-based controllers get :func:`truth_model` (the loaded vehicle) as their model; so does
    ``pid`` without gains, which is tuned for it (:mod:`logtool.control.tuning`).
    """
    from ..control.registry import make_controller, needs_model

    params = dict(config.controller_params)
    model = truth_model(config) if needs_model(config.controller, params) else None
    return make_controller(config.controller, config.outer_ts_s, model=model, **params)


def flight_accel_ff(config: FlightConfig) -> float:
    """``PSC_ACCZ_FF`` of the flight (matched to the take-off weight unless set)."""
    from .truth import accel_ff

    return accel_ff(config.vehicle, config.inner, config.vehicle.mass_kg + config.load_kg)


def truth_model(config: FlightConfig, loaded: bool = True):
    """The linear command -> altitude closed loop at ``config.outer_ts_s`` (``ArxModel``).

    ``loaded``: with the payload aboard (before the release) or without (after it).
    """
    from .truth import truth_arx

    mass = config.vehicle.mass_kg + (config.load_kg if loaded else 0.0)
    return truth_arx(config.vehicle, config.inner, mass, config.outer_ts_s, flight_accel_ff(config))
