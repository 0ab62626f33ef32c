"""Replays of the controllers on an identified model, as result records.

The model file (:class:`logtool.formats.model.ModelFile`, docs/formats.md) gives

* the controllers' model: the file's ``preferred`` model (``refined`` or
  ``arx``, :attr:`logtool.formats.model.ModelFile.preferred_section`: the one
  with the better free-run validation fit); DMC's step response, MRAC's reference
  model and ADMC's initial model all come from it;
* the plant and the load (:mod:`logtool.replay.scenarios`, docs/replay.md
  "The load"): with ``release_disturbance`` (the flight's own output
  disturbance at its release), ``y = G u + d(t - t_release)`` with ``G`` the
  ``before_release`` model (else the preferred one), switched to
  ``after_release`` at the release only when that model validates (stable
  and validation fit >= 70 %; else kept, and the record's note says why);
  an older file with only ``before_release`` / ``after_release`` switches
  the plant; otherwise, or with ``disturbance = "mass"``, the preferred
  model with the load as an input step disturbance sized from its mass;
* the operating point: every plant is retrimmed (:func:`trimmed_plants`) so
  that the command ``u = r`` holds the operating altitude; the identified
  dynamics and static gains are kept, the flight's own offsets are not (for a
  release, the change of offset across it is kept);
* the noise level: the replay's ``noise_m`` if given, else estimated from
  ``validation_data`` as ``std(diff(y_measured - y_simulated)) / sqrt(2)``
  (white measurement noise survives first differences, slow model error does
  not), else 0.02 m;
* the operating altitude: the replay's ``altitude_m`` if given, else the
  median of ``validation_data.y_measured``, else 2.0 m;
* with ``horizons = "model"``, the DMC horizons: the file's ``dmc_tuning``
  (eq. 3.103-3.106, stored by identification), see :func:`resolve_horizons`.

Every controller of a batch sees the same noise sequence
(``default_rng(seed)``) and the same plant.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..control.registry import make_controller, pid_gains, spec
from ..control.tuning import PidGains, closed_loop_spectral_radius
from ..errors import ConfigError, LogtoolError, LogtoolWarning, NumericalWarning, SchemaError
from ..formats.kinds import plant_of
from ..formats.model import ModelFile
from ..formats.results import ReplayRecord
from ..metrics import compute_indices
from ..numbers import sample_time
from ..sysid.arx import ArxModel
from ..sysid.foptd import DmcTuning, dmc_tuning, foptd_from_arx
from .loop import run_loop
from .scenarios import LOAD_SCENARIOS, LoadSizing, ReplayConfig, plan
from .stability import assess

DEFAULT_ALTITUDE_M = 2.0
DEFAULT_NOISE_M = 0.02


#: The after-release model replaces the before-release one at the release only when
#: it is stable and its validation fit is at least this (%), as identification rates it.
AFTER_MODEL_MIN_FIT = 70.0


@dataclass(frozen=True)
class ReplayModels:
    """What a replay needs from a model file.

    ``release_model``: the step-driven model of the flight's release
    disturbance (input: a unit step at the release; output: the altitude the
    load's leaving adds, m); ``release_info``: its fit and peak, for notes.
    ``after_ok`` / ``after_note``: whether the after-release model validates
    (None when the file does not say) and why.
    """

    path: str
    log: str | None
    nominal: ArxModel
    before: ArxModel | None = None
    after: ArxModel | None = None
    noise_m: float | None = None
    altitude_m: float | None = None
    release_model: ArxModel | None = None
    release_info: dict | None = None
    after_ok: bool | None = None
    after_note: str | None = None
    #: the model file's ``dmc_tuning`` (eq. 3.103-3.106 on its FOPTD), None when absent
    dmc_tuning: DmcTuning | None = None
    #: the plant's name in the records: ``identified`` (a model file) or a seed plant's name
    plant: str = "identified"
    #: the PID gains that flew the source log (its sidecar's ``kp``, ``ki``, ``kd``), for ``pid-flown``
    flown_gains: dict | None = None
    #: why there are no flown gains, or where they come from
    flown_note: str | None = None
    #: the flown vehicle's mass and inner-loop stiffness, when the log or its sidecar gives them
    sizing: LoadSizing | None = None

    def load_sizing(self) -> LoadSizing:
        """What sizes an input-step load here (scenarios module, "The load"): the flown vehicle, the
        seed's vehicle for a seed plant, else the bundled simulator's assumptions."""
        if self.sizing is not None:
            return self.sizing
        if self.plant != "identified":
            from .plants import SEED_MASS_KG, seed_stiffness_s2

            return LoadSizing(SEED_MASS_KG, seed_stiffness_s2(),
                              "the seed's vehicle (M 0.55 kg, Appendix B; K = kP / M = 8.15 / 0.55, eq. 2.46)")
        return LoadSizing()

    @property
    def can_switch(self) -> bool:
        return self.before is not None and self.after is not None

    @property
    def has_release_response(self) -> bool:
        return self.release_model is not None

    def load_mode(self, disturbance: str = "auto") -> str:
        """How the load enters for ``disturbance`` (auto, release, mass):
        ``"release-response"``, ``"switch"`` (older files) or ``"input-step"``."""
        if disturbance == "mass":
            return "input-step"
        if self.has_release_response:
            return "release-response"
        if self.can_switch:
            return "switch"
        if disturbance == "release":
            raise ConfigError(f"{self.path}: `disturbance` 'release' needs a model file with a release "
                              "(release_disturbance or before/after_release models); this one has none")
        return "input-step"

    def uses_flight_release(self, disturbance: str = "auto") -> bool:
        return self.load_mode(disturbance) in ("release-response", "switch")

    def release_response(self, n: int) -> np.ndarray:
        """The release disturbance ``d`` over ``n`` samples from the release (m)."""
        if self.release_model is None:
            return np.zeros(n)
        return self.release_model.step_response(n)


def _arx(mf: ModelFile, name: str, where: str) -> ArxModel | None:
    """Section ``name``'s replay plant, by its row of the model-kind table (:mod:`logtool.formats.kinds`)."""
    try:
        return plant_of(mf, name)
    except LogtoolError as exc:
        raise SchemaError(f"{where}: {exc}") from None


def _after_validates(after: ArxModel, section) -> tuple[bool | None, str]:
    """Whether the after-release model validates (stable, validation fit >= :data:`AFTER_MODEL_MIN_FIT`) and why."""
    vf = section.validation_fit_percent
    if vf is None:
        return None, "no validation fit in the file" + ("" if after.is_stable else "; unstable")
    ok = bool(after.is_stable and vf >= AFTER_MODEL_MIN_FIT)
    return ok, (f"{'stable' if after.is_stable else 'unstable'}, validation fit {vf:.1f}% "
                f"({'>=' if vf >= AFTER_MODEL_MIN_FIT else '<'} {AFTER_MODEL_MIN_FIT:g}%)")


def _noise_and_altitude(model: ModelFile) -> tuple[float | None, float | None]:
    """The noise level and the operating altitude from ``validation_data`` (module docstring)."""
    vd = model.validation_data
    if vd is None:
        return None, None
    ym = np.asarray([np.nan if v is None else v for v in vd.y_measured], dtype=float)
    ys = np.asarray([np.nan if v is None else v for v in vd.y_simulated], dtype=float)
    if ym.size < 10:
        return None, None
    res = ym - ys
    res = res[np.isfinite(res)]
    noise = float(np.std(np.diff(res)) / math.sqrt(2.0)) if res.size >= 10 else None
    return noise, float(np.nanmedian(ym))


def replay_models(model: ModelFile, path: str | Path, flown_gains: dict | None = None, flown_note: str | None = None,
                  sizing: LoadSizing | None = None) -> ReplayModels:
    """The replay's models from a model file ``model`` (read from ``path``).

    ``flown_gains``/``flown_note``: the PID gains that flew the source log,
    ``sizing``: the flown vehicle's load sizing (both from the files beside
    it: :func:`logtool.workflows.models.load_replay_models`).
    """
    path = Path(path)
    # the file's preferred model (ModelFile.preferred_section)
    nominal = _arx(model, model.preferred, f"{path}: {model.preferred}")
    before = after = None
    after_ok = after_note = None
    if model.before_release is not None and model.after_release is not None:
        before = _arx(model, "before_release", f"{path}: before_release")
        after = _arx(model, "after_release", f"{path}: after_release")
        after_ok, after_note = _after_validates(after, model.after_release)
    rel_model = rel_info = None
    rd = model.release_disturbance
    rm = _arx(model, "release_disturbance", f"{path}: release_disturbance.model")
    if rm is not None and rm.is_stable:
        rel_model = rm
        rel_info = {k: getattr(rd, k) for k in ("fit_percent", "peak_m", "peak_t_s", "t_release_s", "plant_model")}
    noise, alt = _noise_and_altitude(model)
    tuning = None if model.dmc_tuning is None else DmcTuning.from_dict(model.dmc_dict())
    return ReplayModels(str(path), model.source_log, nominal, before, after, noise, alt, rel_model, rel_info,
                        after_ok, after_note, tuning, flown_gains=flown_gains, flown_note=flown_note, sizing=sizing)


def plant_models(name: str, ts_s: float | None = None) -> ReplayModels:
    """A seed plant (:mod:`logtool.replay.plants`) as the replay's plant and the controllers' model."""
    from .plants import seed_plant

    return ReplayModels(name, None, seed_plant(name, ts_s), plant=name,
                        flown_note=f"{name} was not flown (no flown gains)")


def model_tuning(models: ReplayModels) -> tuple[DmcTuning | None, str]:
    """The DMC tuning of the replayed (preferred) model and where it comes from.

    The model file's ``dmc_tuning`` (eq. 3.103-3.106 on the FOPTD that
    identification fitted to the preferred model's step response) when its
    sample time is the model's; otherwise (a plain :class:`ArxModel`, e.g.
    the seed plant, or an older file) the same rule on that model's own
    FOPTD (:func:`~logtool.sysid.foptd.foptd_from_arx`, two-point,
    eq. 3.108-3.109).  ``(None, reason)`` when no FOPTD can be had (an
    unstable model): the caller keeps the seed's horizons.  The sample-time
    guidelines of eq. 3.103-3.104 are not checked here (identification
    already reported them).
    """
    ts = float(models.nominal.ts_s)
    t = models.dmc_tuning
    if t is not None and math.isclose(t.ts_s, ts, rel_tol=1e-9):
        return t, "model file dmc_tuning"
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            fo = foptd_from_arx(models.nominal)
            t = dmc_tuning(fo.K, fo.tau_s, fo.delay_s, ts)
    except LogtoolError as exc:
        return None, f"no tuning rule ({exc})"
    return t, f"eq. 3.103-3.106 on the model's FOPTD (tau {fo.tau_s:.3g} s, delay {fo.delay_s:.3g} s)"


#: with the seed's horizons, a prediction horizon whose last point sees less than this
#: fraction of the model's final step response is meaningless (dead time, a slow plant)
MIN_HORIZON_FRACTION = 0.05


def seed_horizon_check(name: str, params: dict, model: ArxModel) -> tuple[bool, str]:
    """Whether controller ``name``'s prediction horizon (its defaults with ``params``) sees the response.

    ``(True, "")`` when ``s(p)`` reaches at least :data:`MIN_HORIZON_FRACTION` of
    the final value on the controller's own grid (the seed's p 5 on its ARX221
    at 0.01 s sees 8 %); else ``(False, why)`` with the numbers.
    """
    from ..control.registry import make_config
    from ..control.dmc import dead_time_samples, resample_factor, step_coefficients

    cfg = make_config(name, **params)
    every = resample_factor(model, int(cfg.resample_settle_point)) if cfg.resample_settle_point else 1
    s = step_coefficients(model, cfg.n_model, cfg.p, every)
    final = float(model.dc_gain) if math.isfinite(model.dc_gain) and model.dc_gain else float(s[-1])
    seen = float(s[min(cfg.p, s.size) - 1]) / final
    if seen >= MIN_HORIZON_FRACTION:
        return True, ""
    d = dead_time_samples(s)
    return False, (f"p {cfg.p} ({cfg.p * every * model.ts_s:.3g} s) sees {100 * seen:.1f}% of the step response "
                   f"(delay {d} samples, {d * every * model.ts_s:.3g} s; expected at least "
                   f"{100 * MIN_HORIZON_FRACTION:g}%)")


@dataclass(frozen=True)
class Horizons:
    """A controller's parameters for the replay, the note on its horizons, and whether the seed's
    prediction horizon was replaced by the tuning rule's (:func:`seed_horizon_check`)."""

    params: dict
    note: str
    seed_replaced: bool = False


def resolve_horizons(name: str, user: dict, horizons: str, models: ReplayModels,
                     tuning: tuple[DmcTuning | None, str] | None = None) -> Horizons:
    """Controller ``name``'s parameters for the replay and a note on its horizons (:class:`Horizons`).

    ``horizons = "seed"``: ``user`` unchanged (the seed's defaults: p 5, c 5
    of section 3.2.10; smoothed ADMC p 4, c 2, 8-point step response
    resampled to settle by its third point, Table 4.2), tuned for the seed's
    fast plant (tau 0.144 s at T = 0.01 s) -- unless the model's delay or
    settling makes that horizon meaningless (:func:`seed_horizon_check`: its
    last point sees less than 5 % of the step response) and ``p`` is not in
    ``user``: then the ``"model"`` horizon below is used instead, with a
    :class:`~logtool.errors.NumericalWarning` and the reason in the note.
    ``horizons = "model"`` (DMC, ADMC, smoothed ADMC only): the prediction
    horizon of eq. 3.106, ``p = 5 tau/T + k`` (:func:`model_tuning`), capped
    at the length of the step-response model (the settled length that DMC
    uses with ``n_model`` None, or an explicit ``n_model``: beyond ``n`` the
    prediction only repeats ``s(n)``), and the full step response
    (``n_model`` None, at the plant's rate).  The control horizon stays the
    controller's (5; the smoothed ADMC keeps Table 4.2's c = 2, alpha 0.82 and
    the tanh of eq. 4.4), lowered to ``p`` if ``p`` is shorter.  Keys given in
    ``user`` (``--config``) win over both.
    """
    params = dict(user)
    if not spec(name).has_horizons:  # the horizons are the DMC family's
        return Horizons(params, "")
    fallback = ""
    if horizons == "seed":
        if "p" in user:
            return Horizons(params, "")
        ok, why = seed_horizon_check(name, params, models.nominal)
        if ok:
            return Horizons(params, "")
        fallback = f"seed horizon replaced: {why}"
    from ..control.registry import make_config
    from ..control.dmc import step_coefficients

    t, src = tuning if tuning is not None else model_tuning(models)
    if t is None:
        return Horizons(params, f"horizons: seed values kept, {src}" + (f"; {fallback}" if fallback else ""))
    notes = [fallback] if fallback else []
    if "p" not in user:
        n_user = user.get("n_model")
        n = int(n_user) if n_user is not None else step_coefficients(models.nominal, None, 1).size
        p = min(t.p, n)
        params["p"] = p
        notes.append(f"p {p} from {src}" + (f" (p = {t.p} capped at the {n}-point step response)" if p < t.p else ""))
    else:
        notes.append("p as configured")
    params.setdefault("n_model", None)
    if params["n_model"] is None:
        params.setdefault("resample_settle_point", None)
    if "c" not in user:
        c_default = make_config(name).c
        if c_default > params["p"]:
            params["c"] = params["p"]
    if fallback:
        warnings.warn(f"{models.path}: {name}: {fallback}; p {params['p']} used", NumericalWarning, stacklevel=2)
    return Horizons(params, "horizons: " + "; ".join(notes), bool(fallback))


def retrim(model: ArxModel, y0: float, u0: float) -> ArxModel:
    """``model`` with its offset chosen so that the constant command ``u0`` holds ``y0``.

    The identified offset is the flight's trim (per segment, in the flight's
    altitude datum); the replay flies at its own operating point with the
    controllers' bumpless command ``u = r``, so the plant keeps the identified
    dynamics and static gain and takes the offset that makes ``(u0, y0)`` an
    equilibrium.
    """
    return model.trimmed(y0, u0)


def trimmed_plants(models: ReplayModels, altitude_m: float, keep_jump: bool = True) -> dict:
    """The replay's plants at the operating point (command ``u0 = altitude_m``).

    Single model: :func:`retrim`.  Before/after switch: the before model is
    retrimmed, and (``keep_jump``, the plant-switch load of older model
    files) the after model's static offset is shifted by the same amount, so
    the jump the flight's own models show across the release (offset and
    gain change at the same command) is kept.  With the release disturbance
    response (``keep_jump=False``) both are retrimmed to the same
    equilibrium: the response carries the flight's evidence of the release,
    and the switch itself adds nothing.
    """
    u0 = y0 = float(altitude_m)
    out = {"nominal": retrim(models.nominal, y0, u0), "before": None, "after": None}
    if models.before is not None:
        out["before"] = retrim(models.before, y0, u0)
    if models.can_switch and not keep_jump:
        out["after"] = retrim(models.after, y0, u0)
    elif models.can_switch:
        shift = out["before"].static_offset - models.before.static_offset
        out["after"] = models.after.with_static_offset(models.after.static_offset + shift)
    return out


def _with_feedforward(name: str, ts: float, model: ArxModel, params: dict):
    """Controller ``name`` (its row ``takes_disturbance``) with the load's input disturbance as a measured
    disturbance (eq. 3.87).

    The disturbance enters at the command, so its step response ``s^d`` is the
    model's own ``s``.  The release is known to the flight controller (it
    commands the gripper), which is what makes the disturbance "measured".
    """
    from ..control.registry import make_config
    from ..control.dmc import step_coefficients

    cfg = make_config(name, **params)
    sd = step_coefficients(model, cfg.n_model, cfg.p)
    return make_controller(name, ts, model=model, disturbance_step=sd, **params)


def _calibrate_supervisor(ctrl, before, after, release_m=None) -> str:
    """Calibrate ADMC's a1 -> k map on the loaded (before-release) and unloaded (after-release) plants
    when there are two (``release_m``: the release's equivalent command offset, which the disturbance
    mechanism maps the a1 change onto); the note says how."""
    dist = getattr(ctrl, "mechanism", "plant") == "disturbance"
    fallback = "no map: k stays 0" if dist else "from the model's own a1 sensitivity"
    if before is None or after is None:
        return f"{ctrl.mechanism} mechanism, supervisor slope {ctrl.k_gain:+.3g} ({fallback}; no before/after models)"
    try:
        info = ctrl.calibrate(before, after, release_m)
    except ConfigError as exc:
        return f"{ctrl.mechanism} mechanism, supervisor slope {ctrl.k_gain:+.3g} ({fallback}; {exc})"
    return (f"{ctrl.mechanism} mechanism, supervisor calibrated on the before/after models: a1 "
            f"{info['a1_before']:.4f} -> {info['a1_after']:.4f}, k_after {info['k_after']:+.3f}, "
            f"slope {info['k_gain']:+.3g}")


def _decimate(a: np.ndarray, n: int) -> list:
    if a.size <= n:
        return a.tolist()
    idx = np.unique(np.linspace(0, a.size - 1, n).round().astype(int))
    return a[idx].tolist()


def _plan_load_scenario(models: ReplayModels, scenario: str, ts: float, alt: float, load_kg, rcfg: ReplayConfig):
    """Plan and plants of ``input-step``, ``output-step`` and ``parameter-change`` (scenarios module)."""
    sizing = models.load_sizing().with_config(rcfg)
    plants = trimmed_plants(models, alt, keep_jump=False)
    if scenario == "parameter-change":
        if models.plant != "identified":
            from .plants import SEED_A_CHANGE, parameter_change

            base = plants["nominal"]
            if rcfg.load_direction == "drop":  # loaded -> unloaded: faster poles
                plants["before"], plants["after"] = base, parameter_change(base, SEED_A_CHANGE, drop=True)
            else:  # unloaded -> loaded: slower poles
                plants["before"], plants["after"] = parameter_change(base, SEED_A_CHANGE, drop=False), base
            note = (f"load as a parameter change (Figure 4.2): poles z -> z^{1 + SEED_A_CHANGE:g} of the seed plant "
                    f"({'drop' if rcfg.load_direction == 'drop' else 'pick-up'}: a1 "
                    f"{plants['before' if rcfg.load_direction == 'drop' else 'after'].a[0]:.4f} -> "
                    f"{plants['after' if rcfg.load_direction == 'drop' else 'before'].a[0]:.4f}), DC gain kept")
        elif not models.can_switch:
            raise ConfigError(f"{models.path}: scenario 'parameter-change' needs the flight's before- and "
                              "after-release models (identify a log with a load release) or a seed plant (`plant`)")
        elif models.after_ok is False:
            raise ConfigError(f"{models.path}: scenario 'parameter-change': the after-release model does not "
                              f"validate ({models.after_note}); its dynamics are not evidence of the load")
        else:
            note = (f"load as a parameter change (Figure 4.2): before -> after-release model of the flight "
                    f"(a1 {models.before.a[0]:.4f} -> {models.after.a[0]:.4f}; after-release model "
                    f"{models.after_note or 'validation not recorded'}), both at the same equilibrium")
            if rcfg.load_direction == "pick":
                note = note.replace("before -> after-release", "after -> before-release")
        sp = plan(scenario, ts, alt, load_kg or 0.0, rcfg, False, sizing=sizing)
        if sp.load_step_m:  # the combined load: the release's force with the dynamics
            verb = "released" if rcfg.load_direction == "drop" else "picked up"
            note += f"; with the force, an input step of {sp.load_step_m:+.3f} m: {load_kg:g} kg {verb}, " \
                    f"{sizing.describe()}"
        return sp, plants, note
    if load_kg is None:
        raise ConfigError(f"{models.path}: scenario {scenario!r} needs a load (`load_kg`) to size the step")
    sp = plan(scenario, ts, alt, float(load_kg), rcfg, False, sizing=sizing, dc_gain=plants["nominal"].dc_gain)
    kind = "an input step (a force, section 4.1.3)" if scenario == "input-step" else \
        "an output step (a change in sensor output, section 4.1.3)"
    verb = "released" if rcfg.load_direction == "drop" else "picked up"
    note = f"load as {kind} of {sp.load_step_m:+.3f} m: {load_kg:g} kg {verb}, {sizing.describe()}"
    return sp, plants, note


def _bounds(ctrl, r: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The command's allowed range per sample (base.CommandLimits of the controller's config)."""
    c = ctrl.config
    span = float(c.max_correction_m)
    return np.maximum(c.u_min_m, r - span), np.minimum(c.u_max_m, r + span)


def _indices(res, sp, y) -> object:
    return compute_indices(res.t_s, y, res.reference_m, t0_s=sp.t_eval_s, u=res.command_m)


#: the index keys of a record; each also kept as :func:`noise_free_key` (scored on the noise-free output)
INDEX_KEYS = ("max_error_m", "steady_state_error_m", "compensation_time_s", "overshoot_pct", "iae", "ise", "itae")


def noise_free_key(key: str) -> str:
    """``max_error_m`` -> ``max_error_noise_free_m``: the unit stays last."""
    for unit in ("_m", "_s", "_pct"):
        if key.endswith(unit):
            return key[: -len(unit)] + "_noise_free" + unit
    return key + "_noise_free"


@dataclass(frozen=True)
class _Setup:
    """What every controller of one replay shares: the plan, the plants, the noise and the load's note."""

    ts: float
    alt: float
    noise_m: float
    sp: Any
    plants: dict
    load_note: str
    noise: np.ndarray | None

    @property
    def start_model(self) -> ArxModel:
        return self.plants[self.sp.start_plant]

    @property
    def switches(self) -> list:
        return [(k, self.plants[name]) for k, name in self.sp.switches]


def _release_setup(models: ReplayModels, scenario: str, ts: float, alt: float, load_kg, rcfg: ReplayConfig):
    """Plan, plants and note for the flight's own release disturbance response."""
    # y = G u + d: G the before-release model, switched to the after-release one
    # only when that validates; both retrimmed to the same equilibrium.
    switch = bool(models.can_switch and models.after_ok is not False)
    info = {k: math.nan if v is None else v for k, v in (models.release_info or {}).items()}  # null: not known
    load_note = (f"load as the flight's release disturbance response (peak {info.get('peak_m', math.nan):+.3f} m "
                 f"at {info.get('peak_t_s', math.nan):.2f} s, fit {info.get('fit_percent', math.nan):.1f}%)")
    if models.can_switch:
        load_note += ("; plant switched to the after-release model at the release (" if switch
                      else "; after-release model NOT used, before-release model kept (") + f"{models.after_note})"
    elif models.before is None:
        load_note += "; no before-release model: the preferred model is the plant"
    sp = plan(scenario, ts, alt, load_kg or 0.0, rcfg, switch, release_response=models.release_response)
    plants = trimmed_plants(models, alt, keep_jump=False)
    if plants["before"] is None:
        plants["before"] = plants["nominal"]
    return sp, plants, load_note


def _setup(models: ReplayModels, scenario: str, load_kg, rcfg: ReplayConfig) -> _Setup:
    """The operating point, noise, plan and plants of one replay (module docstring)."""
    ts = sample_time(models.nominal.ts_s, f"{models.path}: model sample time ts_s")
    alt = rcfg.altitude_m if rcfg.altitude_m is not None else (
        models.altitude_m if models.altitude_m is not None else DEFAULT_ALTITUDE_M)
    noise_m = rcfg.noise_m if rcfg.noise_m is not None else (
        models.noise_m if models.noise_m is not None else DEFAULT_NOISE_M)
    mode = models.load_mode(rcfg.disturbance)
    flight_release = mode in ("release-response", "switch") and scenario in ("dropoff", "pick-and-place")
    if load_kg is None and not flight_release and scenario in ("dropoff", "pick-and-place"):
        raise ConfigError(f"{models.path}: scenario {scenario!r} without the flight's release "
                          "(release_disturbance or before/after-release models) needs a load (`load_kg`)")
    load_note = ""
    if scenario in LOAD_SCENARIOS:
        sp, plants, load_note = _plan_load_scenario(models, scenario, ts, alt, load_kg, rcfg)
    elif mode == "release-response":
        sp, plants, load_note = _release_setup(models, scenario, ts, alt, load_kg, rcfg)
    else:
        sizing = models.load_sizing().with_config(rcfg)
        sp = plan(scenario, ts, alt, load_kg or 0.0, rcfg, mode == "switch", sizing=sizing)
        plants = trimmed_plants(models, alt)
        if mode == "switch" and models.after_note:
            load_note = f"load as a plant switch (after-release model: {models.after_note})"
        elif mode == "input-step" and sp.load_mode == "input-step":
            load_note = (f"load as an input step of {sp.load_step_m:+.3f} m sized from {load_kg or 0.0:g} kg, "
                         f"{sizing.describe()}" + (" (asked: disturbance 'mass')"
                                                   if rcfg.disturbance == "mass" else ""))
    noise = np.random.default_rng(rcfg.seed).normal(0.0, noise_m, sp.reference_m.size) if noise_m > 0 else None
    return _Setup(ts, alt, noise_m, sp, plants, load_note, noise)


@dataclass(frozen=True)
class _Run:
    """One controller's replay: the controller, its loop result and what its note and record say."""

    name: str
    ctrl: Any
    res: Any
    gains: PidGains | None
    rho: float | None
    feed: bool
    horizons: Horizons
    cal_note: str

    @property
    def hnote(self) -> str:
        return self.horizons.note


def _build(name: str, models: ReplayModels, setup: _Setup, user: dict, rcfg: ReplayConfig, tuning):
    """Controller ``name``'s parameters, gains and instance for this replay; None when it cannot run."""
    row = spec(name)
    hz = resolve_horizons(name, user, rcfg.horizons, models, tuning)
    cparams = hz.params
    gains = None
    if row.gains == "flown":
        if models.flown_gains is None:
            warnings.warn(f"{models.path}: {name} skipped: {models.flown_note}", LogtoolWarning, stacklevel=4)
            return None
        cparams = dict(cparams, **models.flown_gains)
    if row.gains not in (None, "zero"):
        gains = pid_gains(name, models.nominal, cparams)
        if row.gains == "flown":
            gains = dataclasses.replace(gains, source=models.flown_note)
        cparams = dict(cparams, kp=gains.kp, ki=gains.ki, kd=gains.kd)
    feed = rcfg.measured_disturbance and setup.sp.load_mode == "input-step" and row.takes_disturbance
    if feed:
        ctrl = _with_feedforward(name, setup.ts, models.nominal, cparams)
    else:
        ctrl = make_controller(name, setup.ts, model=models.nominal, **cparams)
    return ctrl, cparams, gains, feed, hz


def _run_one(name: str, models: ReplayModels, setup: _Setup, user: dict, rcfg: ReplayConfig, tuning) -> _Run | None:
    """Build controller ``name`` and run it in the closed loop of ``setup``."""
    built = _build(name, models, setup, user, rcfg, tuning)
    if built is None:
        return None
    ctrl, cparams, gains, feed, hz = built
    row = spec(name)
    rho = None
    if row.gains is not None:  # a PID (the autopilot: one with no gains), whose linear loop is checked
        g = gains or PidGains(0.0, 0.0, 0.0, "")
        theta = float(getattr(ctrl.config, "theta0", 1.0))
        rho = closed_loop_spectral_radius(setup.start_model, g.kp, g.ki, g.kd, setup.ts, ctrl.config.tau_d_s
                                          if gains is not None else None, gain=theta)
    cal_note = ""
    if row.supervised and "k_gain" not in cparams:
        rel = setup.sp.release_step_m
        if setup.sp.load_mode == "release-response" and getattr(ctrl, "mechanism", None) == "disturbance":
            # the identified disturbance model: the flight's release response, k = 1 for that release
            m = ctrl.every
            ctrl.set_disturbance_model(models.release_response(ctrl.n * m + 1)[m::m])
            rel = 1.0
        cal_note = _calibrate_supervisor(ctrl, setup.plants.get("before"), setup.plants.get("after"), rel)
    sp = setup.sp
    res = run_loop(ctrl, setup.start_model, sp.reference_m, setup.ts, setup.alt, disturbance_m=sp.disturbance_m,
                   switches=setup.switches, noise=setup.noise, divergence_m=rcfg.divergence_m, feed_disturbance=feed,
                   output_disturbance_m=sp.output_disturbance_m)
    return _Run(name, ctrl, res, gains, rho, feed, hz, cal_note)


def _note(run: _Run, setup: _Setup, rcfg: ReplayConfig) -> str:
    """The record's note before the stability verdict: load, horizons, calibration, gains, noise."""
    sp = setup.sp
    note = "reference tracking" if sp.load_mode == "none" else (setup.load_note or f"load as {sp.load_mode}")
    if run.feed:
        note += " (measured, fed forward by eq. 3.87)"
    if run.hnote:
        note += f"; {run.hnote}"
    if run.cal_note:
        note += f"; {run.cal_note}"
    g = run.gains
    if g is not None:
        note += f"; gains kp {g.kp:.4g}, ki {g.ki:.4g}, kd {g.kd:.4g}: {g.source}"
    if run.rho is not None and run.rho >= 1.0:
        note += f"; linear loop unstable (closed-loop spectral radius {run.rho:.3f})"
    return note + f"; noise {setup.noise_m:.4f} m; seed {rcfg.seed}; ts {setup.ts:g} s"


def _score(run: _Run, setup: _Setup, scenario: str, rcfg: ReplayConfig):
    """The stability verdict, the indices (measured and noise-free) and the finished note."""
    res, sp = run.res, setup.sp
    note = _note(run, setup, rcfg)
    lo, hi = _bounds(run.ctrl, res.reference_m)
    t_change = sp.release_t_s if sp.release_t_s is not None else (
        sp.t_eval_s if sp.load_mode != "none" or scenario == "step" else None)
    verdict = assess(res.t_s, res.output_m, res.command_m, res.reference_m, lo, hi,
                     t_change, res.diverged_at_s if not res.stable else None)
    ix = ix0 = None
    if verdict.stable:
        ix = _indices(res, sp, res.measured_m)
        ix0 = _indices(res, sp, res.output_m)
        if not ix.settled:
            note += "; never settled inside +/-0.15 m (measured altitude)"
    elif verdict.reason == "diverged":
        note += f"; diverged: output left reference +/- {rcfg.divergence_m:g} m at {res.diverged_at_s:.2f} s"
    else:
        note += f"; unstable ({verdict.reason.replace('_', ' ')}) from {verdict.at_s:.2f} s: {verdict.detail}"
    return verdict, ix, ix0, note


def _record(run: _Run, models: ReplayModels, setup: _Setup, scenario: str, load_kg,
            rcfg: ReplayConfig) -> ReplayRecord:
    """One result record (:class:`~logtool.formats.results.ReplayRecord`)."""
    verdict, ix, ix0, note = _score(run, setup, scenario, rcfg)
    res, sp, ctrl, gains = run.res, setup.sp, run.ctrl, run.gains
    k_eval = int(round(sp.t_eval_s / setup.ts))
    row = spec(run.name)
    horizon = row.has_horizons  # a HorizonController (control.base)
    indices = {key: getattr(ix, key) if ix else None for key in INDEX_KEYS}
    noise_free = {noise_free_key(key): getattr(ix0, key) if ix0 else None for key in INDEX_KEYS}
    return ReplayRecord.make(
        source="replay", log=models.log or models.path, model=models.path, controller=run.name,
        load_kg=None if load_kg is None else float(load_kg), scenario=scenario, signal="measured",
        release_t_s=sp.release_t_s, reference_m=float(sp.reference_m[min(k_eval, sp.reference_m.size - 1)]),
        **indices, control_effort=ix.control_effort if ix else None,
        step_time_us=res.step_time_us if rcfg.timing else None, stable=verdict.stable,
        unstable_reason=verdict.reason, unstable_at_s=verdict.at_s, diverged_at_s=res.diverged_at_s, note=note,
        load_mode=sp.load_mode, load_step_m=sp.load_step_m,
        load_direction=rcfg.load_direction if scenario in LOAD_SCENARIOS else None,
        plant_switched=bool(sp.switches),
        # the horizons actually used (None for PID/MRAC); n_model: step-response points
        horizons=rcfg.horizons, p=int(ctrl.p) if horizon else None, c=int(ctrl.c) if horizon else None,
        n_model=int(ctrl.n_model) if horizon else None,
        seed_horizon_replaced=run.horizons.seed_replaced,
        # a supervised controller (ADMC, its row): the Figure 3.4 perturbation (m, standard deviation)
        # and the a1 -> k slope
        excitation_m=float(ctrl.excitation_m) if row.supervised else None,
        k_gain=float(ctrl.k_gain) if row.supervised else None,
        plant=models.plant, ts_s=setup.ts, kp=gains.kp if gains else None, ki=gains.ki if gains else None,
        kd=gains.kd if gains else None, gains=gains.source if gains else None,
        closed_loop_spectral_radius=run.rho, noise_m=setup.noise_m, **noise_free)


def _trace(run: _Run, rec: ReplayRecord, models: ReplayModels, scenario: str, m: int) -> dict:
    """The run's signals decimated to ``m`` points, for the report's figures."""
    res = run.res
    tr = {
        "log": rec.log, "controller": run.name, "scenario": scenario, "load_kg": rec.load_kg,
        "plant": models.plant,
        "t_s": _decimate(res.t_s, m), "reference_m": _decimate(res.reference_m, m),
        "output_m": _decimate(res.output_m, m), "command_m": _decimate(res.command_m, m),
    }
    if getattr(run.ctrl, "k_trace", None):
        # the supervisor's k and the RLS a1 per sample (Figure 4.2)
        tr["k"] = _decimate(np.asarray(run.ctrl.k_trace), m)
        tr["a1_hat"] = _decimate(np.asarray(run.ctrl.a1_trace), m)
    return tr


def replay(models: ReplayModels, controllers, scenario: str, load_kg: float,
           params: dict | None = None, rcfg: ReplayConfig | None = None) -> tuple[list[ReplayRecord], list[dict]]:
    """Run each controller on ``models`` for ``scenario``; return (records, traces).

    The records are :class:`~logtool.formats.results.ReplayRecord`.

    ``params``: per-controller parameter overrides ``{name: {...}}``.  The
    indices are scored on the measured (noisy) altitude, as the flights are
    (section 4.5.2), with the noise-free values beside (``*_noise_free``).
    A run that diverged, limit-cycled or saturated
    (:mod:`logtool.replay.stability`) is ``stable: false`` with
    ``unstable_reason`` and ``unstable_at_s``, and carries no indices.
    Which controllers take horizons, a measured disturbance, PID gains or a
    supervisor's calibration is their row of :mod:`logtool.control.registry`.
    """
    rcfg = rcfg or ReplayConfig()
    params = params or {}
    setup = _setup(models, scenario, load_kg, rcfg)
    tuning = None
    if rcfg.horizons == "model" and any(spec(n).has_horizons for n in controllers):
        tuning = model_tuning(models)
    records, traces = [], []
    for name in controllers:
        run = _run_one(name, models, setup, params.get(name, {}), rcfg, tuning)
        if run is None:
            continue
        rec = _record(run, models, setup, scenario, load_kg, rcfg)
        records.append(rec)
        traces.append(_trace(run, rec, models, scenario, rcfg.trace_points))
    return records, traces
