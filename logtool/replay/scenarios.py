"""Replay scenarios and the mapping of a load onto the plant.

Scenarios (times from the start of the run; ``pre_s`` of hover first so
that every controller, and ADMC's estimator, has settled):

``dropoff``
    Hover at the operating altitude; the load leaves at ``t = pre_s``
    (the seed's final experiment, section 4.5).  Indices from the release.
``pick-and-place``
    Hover unloaded; the load is picked at ``pre_s`` and placed (released)
    ``hold_s`` later (section 4.1, Figures 4.12-4.17).  Indices from the
    placing (the release), the evaluation the seed makes.
``step``, ``ramp``, ``sine``
    Reference tracking without load (Figures 3.19-3.21): a ``step_m`` step at
    ``pre_s``; a ramp of ``ramp_m_s`` for ``ramp_s`` then hold; a sine of
    amplitude ``sine_m`` and period ``sine_period_s``.  Indices from ``pre_s``.

**The load** (docs/replay.md, "The load").  When the model file has the
flight's ``release_disturbance`` response ``d``, the load is an **output
disturbance**: a release adds ``d(t - t_release)`` to the altitude, a pick
``-d(t - t_pick)`` (``plan(..., release_response=...)``), and the plant
switches to the after-release model only when the caller says it validates.
An older file with only ``before_release`` and ``after_release`` models
*switches* the plant at the release (for a pick, from after to before).
Otherwise, or with ``disturbance = "mass"``, the load is an **input step
disturbance** on the command, the seed's step disturbance (section 3.2.12):
releasing ``m_L`` leaves the thrust that held ``M + m_L`` on the vehicle of
mass ``M``, an upward acceleration ``a = m_L g / M``.  The inner loop's
position and velocity gains turn an altitude error into an acceleration
demand with stiffness ``K = PSC_POSZ_P * PSC_VELZ_P`` (1/s^2), so the
acceleration is what an altitude command offset of ``a / K`` would demand:

``d = + m_L g / (M K)``   (release; a pick is ``- m_L g / ((M + m_L) K)``)

with ``M = vehicle_mass_kg`` (0.55 kg, the simulator's vehicle) and
``K = inner_stiffness_s2`` (1.0 x 5.0 = 5 s^-2, ArduCopter's defaults),
both settable in the ``replay`` section of ``--config``.  With
``measured_disturbance: true`` the DMC-family controllers receive this
input disturbance as a measured one and feed it forward (eq. 3.87).  If the hover
throttle is known (a log's ``CTUN.ThH``), ``M`` can be given instead as
``hover_throttle * max_thrust / g - m_L``; logtool does not guess it.  The
step is held to the end of the run: the worst case, since a real inner loop's
acceleration integrator also works it off.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, fields

import numpy as np

from ..errors import ConfigError

SCENARIOS = ("dropoff", "pick-and-place", "step", "ramp", "sine")
DISTURBANCES = ("auto", "release", "mass")
#: where DMC/ADMC/smoothed ADMC take their horizons: the seed's values or the model's tuning rule
HORIZONS = ("seed", "model")
G_M_S2 = 9.80665


@dataclass(frozen=True)
class ReplayConfig:
    """Replay options (the ``replay`` section of ``--config``)."""

    pre_s: float = 10.0
    post_s: float = 20.0
    hold_s: float = 10.0
    noise_m: float | None = None
    seed: int = 0
    altitude_m: float | None = None
    vehicle_mass_kg: float = 0.55
    inner_stiffness_s2: float = 5.0
    divergence_m: float = 50.0
    step_m: float = 1.0
    ramp_m_s: float = 0.2
    ramp_s: float = 10.0
    sine_m: float = 0.5
    sine_period_s: float = 10.0
    trace_points: int = 600
    measured_disturbance: bool = False
    #: how the load enters: "auto" (the flight's release response when the model
    #: file has it, else the input step), "release" (the flight's, required), "mass"
    disturbance: str = "auto"
    #: the model-based controllers' horizons: "seed" (section 3.2.10, Table 4.2) or "model"
    #: (eq. 3.103-3.106 on the replayed model, see logtool.replay.run.resolve_horizons)
    horizons: str = "seed"

    def validate(self) -> "ReplayConfig":
        for name in ("pre_s", "post_s", "hold_s", "vehicle_mass_kg", "inner_stiffness_s2",
                     "divergence_m", "ramp_s", "sine_period_s"):
            v = getattr(self, name)
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v > 0) or not math.isfinite(v):
                raise ConfigError(f"replay {name}={v!r}: expected a positive number")
        for name in ("step_m", "ramp_m_s", "sine_m"):
            if not _is_finite_number(getattr(self, name)):
                raise ConfigError(f"replay {name}={getattr(self, name)!r}: expected a finite number")
        if self.altitude_m is not None and not _is_finite_number(self.altitude_m):
            raise ConfigError(f"replay altitude_m={self.altitude_m!r}: expected a finite altitude (m) or null")
        if self.noise_m is not None and not (_is_finite_number(self.noise_m) and self.noise_m >= 0):
            raise ConfigError(f"replay noise_m={self.noise_m!r}: expected a standard deviation >= 0 (m) or null")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError(f"replay seed={self.seed!r}: expected an integer >= 0")
        if not isinstance(self.measured_disturbance, bool):
            raise ConfigError(f"replay measured_disturbance={self.measured_disturbance!r}: expected true or false")
        if self.disturbance not in DISTURBANCES:
            raise ConfigError(f"replay disturbance={self.disturbance!r}: expected one of {', '.join(DISTURBANCES)}")
        if self.horizons not in HORIZONS:
            raise ConfigError(f"replay horizons={self.horizons!r}: expected one of {', '.join(HORIZONS)}")
        if not isinstance(self.trace_points, int) or self.trace_points < 10:
            raise ConfigError(f"replay trace_points={self.trace_points!r}: expected an integer >= 10")
        return self

    def to_dict(self) -> dict:
        return asdict(self)

    @classmethod
    def from_dict(cls, d: dict | None) -> "ReplayConfig":
        d = dict(d or {})
        known = {f.name for f in fields(cls)}
        unknown = sorted(set(d) - known)
        if unknown:
            raise ConfigError(f"unknown replay option(s) {', '.join(unknown)}: expected some of {', '.join(sorted(known))}")
        return cls(**d).validate()


def _is_finite_number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def check_scenario(name: str) -> str:
    if name not in SCENARIOS:
        raise ConfigError(f"unknown scenario {name!r}: expected one of {', '.join(SCENARIOS)}")
    return name


def release_disturbance_m(load_kg: float, cfg: ReplayConfig) -> float:
    """Equivalent command offset (m) of releasing ``load_kg`` (see the module docstring)."""
    return load_kg * G_M_S2 / (cfg.vehicle_mass_kg * cfg.inner_stiffness_s2)


def pick_disturbance_m(load_kg: float, cfg: ReplayConfig) -> float:
    """Equivalent command offset (m) of picking up ``load_kg``."""
    return -load_kg * G_M_S2 / ((cfg.vehicle_mass_kg + load_kg) * cfg.inner_stiffness_s2)


@dataclass(frozen=True)
class ScenarioPlan:
    """Everything a run needs: reference, input disturbance, plant switches, evaluation start."""

    name: str
    ts_s: float
    reference_m: np.ndarray
    disturbance_m: np.ndarray
    switches: list  # [(sample index, "before"|"after"), ...]
    start_plant: str  # "nominal" | "before" | "after"
    t_eval_s: float
    release_t_s: float | None
    load_mode: str  # "release-response" | "switch" | "input-step" | "none"
    output_disturbance_m: np.ndarray | None = None  # d added to the plant's output (release response)


def plan(name: str, ts_s: float, altitude_m: float, load_kg: float, cfg: ReplayConfig,
         switch_models: bool, release_response=None) -> ScenarioPlan:
    """The reference/disturbance/switch schedule of scenario ``name``.

    ``release_response``: a callable ``n -> d`` (the flight's release
    disturbance over ``n`` samples from the release, m): the load then enters
    as an output disturbance (a release adds ``d(t - t_release)``; a pick adds
    ``-d(t - t_pick)``, its mirror by superposition), and ``switch_models``
    says whether the plant also switches to the after-release model.
    Without it, ``switch_models`` switches the plant (older model files) or
    the load is an input step sized from ``load_kg``.
    """
    check_scenario(name)
    pre = cfg.pre_s
    if name == "pick-and-place":
        total = pre + cfg.hold_s + cfg.post_s
    elif name == "ramp":
        total = pre + max(cfg.ramp_s + 5.0, cfg.post_s)
    else:
        total = pre + cfg.post_s
    n = int(round(total / ts_s)) + 1
    t = np.arange(n) * ts_s
    k_pre = int(round(pre / ts_s))
    r = np.full(n, float(altitude_m))
    d = np.zeros(n)
    dout = None
    switches: list = []
    start = "nominal"
    release = None
    mode = "none"
    if name == "dropoff":
        release = k_pre * ts_s
        if release_response is not None:
            dout = np.zeros(n)
            dout[k_pre:] = release_response(n - k_pre)
            mode = "release-response"
            start = "before"
            if switch_models:
                switches = [(k_pre, "after")]
        elif switch_models:
            start, switches, mode = "before", [(k_pre, "after")], "switch"
        else:
            d[k_pre:] = release_disturbance_m(load_kg, cfg)
            mode = "input-step"
    elif name == "pick-and-place":
        k_place = k_pre + int(round(cfg.hold_s / ts_s))
        release = k_place * ts_s
        if release_response is not None:
            dout = np.zeros(n)
            dout[k_pre:] -= release_response(n - k_pre)
            dout[k_place:] += release_response(n - k_place)
            mode = "release-response"
            if switch_models:
                start, switches = "after", [(k_pre, "before"), (k_place, "after")]
            else:
                start = "before"
        elif switch_models:
            start, switches, mode = "after", [(k_pre, "before"), (k_place, "after")], "switch"
        else:
            d[k_pre:k_place] = pick_disturbance_m(load_kg, cfg)
            # after placing, the thrust is back to the unloaded hover: no offset left
            mode = "input-step"
    elif name == "step":
        r[k_pre:] += cfg.step_m
    elif name == "ramp":
        tr = np.clip(t - k_pre * ts_s, 0.0, cfg.ramp_s)
        r += cfg.ramp_m_s * tr
    elif name == "sine":
        ts = np.clip(t - k_pre * ts_s, 0.0, None)
        r += cfg.sine_m * np.sin(2 * np.pi * ts / cfg.sine_period_s)
    t_eval = release if release is not None else k_pre * ts_s
    return ScenarioPlan(name, ts_s, r, d, switches, start, t_eval, release, mode, dout)
