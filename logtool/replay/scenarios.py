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
``input-step``
    The load as a force (section 4.1.3: "disturbance will therefore be modelled
    as a force"; the step disturbance of section 3.2.12): an input step
    disturbance on the command at ``pre_s``, sized from the vehicle (below).
``output-step``
    The load as a "change in sensor output" (section 4.1.3, Figures
    4.12-4.14): a step added to the altitude at ``pre_s``, of the size the
    input step would move the altitude by in steady state (its size times the
    plant's DC gain).  It enters at the plant's output, which the controller
    sees through the measurement.
``parameter-change``
    The load as a *combined* load: a change of the plant's dynamics (Figure
    4.2, section 4.1: "a1 and a2 change significantly") and the release's
    force together, as a real release is.  At ``pre_s`` the plant switches from
    the before-release to the after-release model identified from the same
    flight, both retrimmed to the same equilibrium, and the input step of the
    ``input-step`` scenario (the force, sized from ``load_kg`` as below) is
    applied at the same sample; so 0.3 and 0.4 kg differ (without the force
    both models hold the same equilibrium with the same DC gain, and no
    controller has anything to correct).  For the seed plants:
    the change of :func:`logtool.replay.plants.parameter_change` (poles
    ``z -> z^1.2``, DC gain kept; stable).  A model file without validated
    before/after-release models is refused for it.

For these three, ``load_direction`` (``replay`` section of ``--config``) is
``drop`` (default: the load leaves) or ``pick`` (it is picked up: the input
step of a pick, the mirror output step, the after -> before switch).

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

with ``M`` and ``K`` taken, in this order (:class:`LoadSizing`, the
record's note says which):

1. ``vehicle_mass_kg`` / ``inner_stiffness_s2`` given in the ``replay``
   section of ``--config``;
2. the flown vehicle: ``K`` = the log's ``PSC_POSZ_P x PSC_VELZ_P``
   parameters, ``M`` = the simulator sidecar's vehicle mass (a DataFlash log
   does not hold the mass; its hover throttle ``MOT_THST_HOVER`` would need
   the motors' maximum thrust, which it does not hold either);
3. for the seed plants, the seed's vehicle: ``M`` 0.55 kg (Appendix B), ``K =
   kP / M`` with eq. 2.46's ``kP`` 8.15 N/m (Table 2.1): 14.8 s^-2;
4. otherwise one set of assumptions, the bundled simulator's:
   ``M`` 0.55 kg and ``K`` = 0.4 x 4.0 = 1.6 s^-2 (its ``PSC_POSZ_P`` and
   ``PSC_VELZ_P``; ArduCopter's defaults 1.0 x 5.0 would give 5 s^-2).

With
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

SCENARIOS = ("dropoff", "pick-and-place", "input-step", "output-step", "parameter-change", "step", "ramp", "sine")
#: the scenarios that are a load change of a named kind (section 4.1.3, Figure 4.2)
LOAD_SCENARIOS = ("input-step", "output-step", "parameter-change")
LOAD_DIRECTIONS = ("drop", "pick")
#: the bundled simulator's vehicle mass (kg) and inner-loop stiffness PSC_POSZ_P x PSC_VELZ_P (s^-2)
SIM_MASS_KG = 0.55
SIM_STIFFNESS_S2 = 0.4 * 4.0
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
    #: None: from the flown vehicle, the seed's or the simulator's (see LoadSizing)
    vehicle_mass_kg: float | None = None
    inner_stiffness_s2: float | None = None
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
    #: the load scenarios' direction: "drop" (the load leaves) or "pick" (it is picked up)
    load_direction: str = "drop"
    #: the seed plants' sample time (None: 0.01 s, the seed's own)
    plant_ts_s: float | None = None
    #: measure each controller step's wall-clock time (Table 4.4); False leaves
    #: ``step_time_us`` null, so that the same inputs give the same results file
    timing: bool = True

    def validate(self) -> "ReplayConfig":
        for name in ("pre_s", "post_s", "hold_s", "vehicle_mass_kg", "inner_stiffness_s2",
                     "divergence_m", "ramp_s", "sine_period_s", "plant_ts_s"):
            v = getattr(self, name)
            if v is None and name in ("vehicle_mass_kg", "inner_stiffness_s2", "plant_ts_s"):
                continue
            if isinstance(v, bool) or not isinstance(v, (int, float)) or not (v > 0) or not math.isfinite(v):
                raise ConfigError(f"replay {name}={v!r}: expected a positive number")
        if self.load_direction not in LOAD_DIRECTIONS:
            raise ConfigError(f"replay load_direction={self.load_direction!r}: expected drop or pick")
        for name in ("step_m", "ramp_m_s", "sine_m"):
            if not _is_finite_number(getattr(self, name)):
                raise ConfigError(f"replay {name}={getattr(self, name)!r}: expected a finite number")
        if self.altitude_m is not None and not _is_finite_number(self.altitude_m):
            raise ConfigError(f"replay altitude_m={self.altitude_m!r}: expected a finite altitude (m) or null")
        if self.noise_m is not None and not (_is_finite_number(self.noise_m) and self.noise_m >= 0):
            raise ConfigError(f"replay noise_m={self.noise_m!r}: expected a standard deviation >= 0 (m) or null")
        if not isinstance(self.seed, int) or isinstance(self.seed, bool) or self.seed < 0:
            raise ConfigError(f"replay seed={self.seed!r}: expected an integer >= 0")
        if not isinstance(self.timing, bool):
            raise ConfigError(f"replay timing={self.timing!r}: expected true or false")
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


@dataclass(frozen=True)
class LoadSizing:
    """Vehicle mass ``M`` (kg) and inner-loop stiffness ``K`` (s^-2) that size an input-step load."""

    mass_kg: float = SIM_MASS_KG
    stiffness_s2: float = SIM_STIFFNESS_S2
    source: str = "the bundled simulator's vehicle (M 0.55 kg, K = PSC_POSZ_P 0.4 x PSC_VELZ_P 4.0 = 1.6 s^-2)"
    #: whether ``M`` / ``K`` are assumed (not the flown vehicle's, not given): :func:`assumptions` names them
    mass_assumed: bool = True
    stiffness_assumed: bool = True

    def with_config(self, cfg: ReplayConfig) -> "LoadSizing":
        """Values given in the ``replay`` section win."""
        m, k = cfg.vehicle_mass_kg, cfg.inner_stiffness_s2
        if m is None and k is None:
            return self
        src = "; ".join(x for x in (f"M {m:g} kg from the replay settings" if m is not None else "",
                                    f"K {k:g} s^-2 from the replay settings" if k is not None else "",
                                    f"otherwise {self.source}" if (m is None or k is None) else "") if x)
        return LoadSizing(self.mass_kg if m is None else float(m), self.stiffness_s2 if k is None else float(k), src,
                          self.mass_assumed and m is None, self.stiffness_assumed and k is None)

    def describe(self) -> str:
        return f"M {self.mass_kg:.4g} kg, K {self.stiffness_s2:.4g} s^-2: {self.source}"


def assumptions(sizing: LoadSizing | None, cfg: ReplayConfig, *, load_kg: float | None = None,
                step_m: float | None = None, noise_m: float | None = None) -> list[str]:
    """One line per quantity of a replay that is assumed, not measured nor given (the console's warnings,
    the report's note beside the replay figures).

    ``sizing``: what sized the load, when a load was sized from its mass (``step_m`` its equivalent
    command offset, m); ``noise_m``: the measurement noise used when it was a default (neither the
    ``replay`` section's ``noise_m`` nor the model file's validation residuals gave it).
    """
    out = []
    what = (f"it sizes the {load_kg:g}-kg load as a {step_m:+.3f}-m step" if load_kg is not None and step_m is not None
            else "it sizes the load")
    if sizing is not None and sizing.mass_assumed:
        out.append(f"assumed vehicle mass M {sizing.mass_kg:.4g} kg ({sizing.source}); {what}: "
                   "give replay.vehicle_mass_kg in --config")
    if sizing is not None and sizing.stiffness_assumed:
        out.append(f"assumed inner-loop stiffness K {sizing.stiffness_s2:.4g} s^-2 ({sizing.source}); {what}: "
                   "give replay.inner_stiffness_s2 in --config")
    if noise_m is not None and cfg.noise_m is None:
        out.append(f"assumed measurement noise {noise_m:g} m (standard deviation; no validation residuals to "
                   "estimate it from): give replay.noise_m in --config")
    return out


def _sizing(sizing) -> LoadSizing:
    if isinstance(sizing, ReplayConfig):
        return LoadSizing().with_config(sizing)
    return sizing if sizing is not None else LoadSizing()


def release_disturbance_m(load_kg: float, sizing: LoadSizing | ReplayConfig | None = None) -> float:
    """Equivalent command offset (m) of releasing ``load_kg``: ``m_L g / (M K)`` (module docstring)."""
    z = _sizing(sizing)
    return load_kg * G_M_S2 / (z.mass_kg * z.stiffness_s2)


def pick_disturbance_m(load_kg: float, sizing: LoadSizing | ReplayConfig | None = None) -> float:
    """Equivalent command offset (m) of picking up ``load_kg``: ``-m_L g / ((M + m_L) K)``."""
    z = _sizing(sizing)
    return -load_kg * G_M_S2 / ((z.mass_kg + load_kg) * z.stiffness_s2)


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
    #: "release-response" | "switch" | "input-step" | "output-step" | "parameter-change" | "none"
    load_mode: str
    output_disturbance_m: np.ndarray | None = None  # d added to the plant's output (release response)
    #: size of the input or output step (m), None for the other loads
    load_step_m: float | None = None
    #: the equivalent command offset of *releasing* the load (m), whatever the direction: what the
    #: supervisor's disturbance map is calibrated on (logtool.control.admc); None without a load
    release_step_m: float | None = None


def _dropoff(k_pre, n, d, load_kg, sizing, switch_models, release_response):
    """The dropoff's load (``d`` filled in place): ``(dout, mode, start, switches)``."""
    dout, start, switches = None, "nominal", []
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
        d[k_pre:] = release_disturbance_m(load_kg, sizing)
        mode = "input-step"
    return dout, mode, start, switches


def _pick_and_place(k_pre, k_place, n, d, load_kg, sizing, switch_models, release_response):
    """The pick at ``k_pre`` and the place at ``k_place`` (``d`` filled in place): ``(dout, mode, start, switches)``."""
    dout, start, switches = None, "nominal", []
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
        d[k_pre:k_place] = pick_disturbance_m(load_kg, sizing)
        # after placing, the thrust is back to the unloaded hover: no offset left
        mode = "input-step"
    return dout, mode, start, switches


def _load_scenario(name, ts_s, k_pre, r, d, load_kg, sizing, cfg, dc_gain) -> ScenarioPlan:
    """One of :data:`LOAD_SCENARIOS`: the load as an input step, an output step or a model switch."""
    release = k_pre * ts_s
    n = r.size
    drop = cfg.load_direction == "drop"
    size = release_disturbance_m(load_kg, sizing) if drop else pick_disturbance_m(load_kg, sizing)
    dout, start, switches = None, "nominal", []
    if name == "input-step":
        d[k_pre:] = size
        step = size
    elif name == "output-step":
        step = size * float(dc_gain)
        dout = np.zeros(n)
        dout[k_pre:] = step
    else:
        # the combined load: the force of the input step and the switch of the dynamics together;
        # "before" is the loaded vehicle, "after" the unloaded one (a pick goes the other way)
        d[k_pre:] = size
        step = size
        start, switches = ("before", [(k_pre, "after")]) if drop else ("after", [(k_pre, "before")])
    rel = release_disturbance_m(load_kg, sizing) if load_kg else None
    return ScenarioPlan(name, ts_s, r, d, switches, start, release, release, name, dout, step, rel)


def plan(name: str, ts_s: float, altitude_m: float, load_kg: float, cfg: ReplayConfig,
         switch_models: bool, release_response=None, sizing: LoadSizing | None = None,
         dc_gain: float = 1.0) -> ScenarioPlan:
    """The reference/disturbance/switch schedule of scenario ``name``.

    ``release_response``: a callable ``n -> d`` (the flight's release
    disturbance over ``n`` samples from the release, m): the load then enters
    as an output disturbance (a release adds ``d(t - t_release)``; a pick adds
    ``-d(t - t_pick)``, its mirror by superposition), and ``switch_models``
    says whether the plant also switches to the after-release model.
    Without it, ``switch_models`` switches the plant (older model files) or
    the load is an input step sized from ``load_kg`` by ``sizing`` (else the
    simulator's assumptions with ``cfg``'s overrides).  ``dc_gain``: the
    plant's, for the size of an output step.
    """
    check_scenario(name)
    sizing = _sizing(sizing).with_config(cfg) if sizing is not None else _sizing(cfg)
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
        dout, mode, start, switches = _dropoff(k_pre, n, d, load_kg, sizing, switch_models, release_response)
    elif name == "pick-and-place":
        k_place = k_pre + int(round(cfg.hold_s / ts_s))
        release = k_place * ts_s
        dout, mode, start, switches = _pick_and_place(k_pre, k_place, n, d, load_kg, sizing, switch_models,
                                                      release_response)
    elif name in LOAD_SCENARIOS:
        return _load_scenario(name, ts_s, k_pre, r, d, load_kg, sizing, cfg, dc_gain)
    elif name == "step":
        r[k_pre:] += cfg.step_m
    elif name == "ramp":
        tr = np.clip(t - k_pre * ts_s, 0.0, cfg.ramp_s)
        r += cfg.ramp_m_s * tr
    elif name == "sine":
        ts = np.clip(t - k_pre * ts_s, 0.0, None)
        r += cfg.sine_m * np.sin(2 * np.pi * ts / cfg.sine_period_s)
    t_eval = release if release is not None else k_pre * ts_s
    step = rel = None
    if mode == "input-step":
        step = float(d[k_pre])
        rel = release_disturbance_m(load_kg, sizing) if load_kg else None
    return ScenarioPlan(name, ts_s, r, d, switches, start, t_eval, release, mode, dout, step, rel)
