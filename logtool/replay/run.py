"""Replays of the controllers on an identified model, as result records.

The model file (schema ``logtool.model`` v1, keys in the lead's schemas) gives

* the controllers' model: ``refined`` when present, else ``arx`` (the
  identified command -> altitude model the reviewer accepted); DMC's step
  response, MRAC's reference model and ADMC's initial model all come from it;
* the plant: ``before_release`` / ``after_release`` when the file has both
  (switched at the release, :mod:`logtool.replay.scenarios`), else the same
  model with the load as an input step disturbance;
* the operating point: every plant is retrimmed (:func:`trimmed_plants`) so
  that the command ``u = r`` holds the operating altitude; the identified
  dynamics and static gains are kept, the flight's own offsets are not (for a
  release, the change of offset across it is kept);
* the noise level: the replay's ``noise_m`` if given, else estimated from
  ``validation_data`` as ``std(diff(y_measured - y_simulated)) / sqrt(2)``
  (white measurement noise survives first differences, slow model error does
  not), else 0.02 m;
* the operating altitude: the replay's ``altitude_m`` if given, else the
  median of ``validation_data.y_measured``, else 2.0 m.

Every controller of a batch sees the same noise sequence
(``default_rng(seed)``) and the same plant.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from .._jsonio import read_json
from ..control.registry import make_controller
from ..errors import ConfigError, LogtoolError, SchemaError
from ..metrics import compute_indices
from ..sysid.arx import ArxModel
from .loop import run_loop
from .scenarios import ReplayConfig, plan

MODEL_SCHEMA = ("logtool.model", 1)
DEFAULT_ALTITUDE_M = 2.0
DEFAULT_NOISE_M = 0.02


@dataclass(frozen=True)
class ReplayModels:
    """What a replay needs from a model file."""

    path: str
    log: str | None
    nominal: ArxModel
    before: ArxModel | None = None
    after: ArxModel | None = None
    noise_m: float | None = None
    altitude_m: float | None = None

    @property
    def can_switch(self) -> bool:
        return self.before is not None and self.after is not None


def _arx(d, where: str) -> ArxModel:
    if isinstance(d, dict) and "arx" in d and isinstance(d["arx"], dict) and "a" not in d:
        d = d.get("refined") or d["arx"]
    try:
        return ArxModel.from_dict(d)
    except LogtoolError as exc:
        raise SchemaError(f"{where}: {exc}") from None


def load_replay_models(path: str | Path) -> ReplayModels:
    """Read a ``logtool.model`` file for the replay (refusing another schema or version)."""
    path = Path(path)
    try:
        from ..sysid.model import load_model
    except ImportError:  # the identification package without its model-file module
        doc = read_json(path, *MODEL_SCHEMA)
    else:
        doc = load_model(path).doc
    main = doc.get("refined") or doc.get("arx")
    if not isinstance(main, dict):
        raise SchemaError(f"{path}: model file has no 'arx' model; expected the output of logtool identify")
    nominal = _arx(main, f"{path}: arx")
    before = after = None
    if doc.get("before_release") and doc.get("after_release"):
        before = _arx(doc["before_release"], f"{path}: before_release")
        after = _arx(doc["after_release"], f"{path}: after_release")
    noise = alt = None
    vd = doc.get("validation_data") or {}
    try:
        ym = np.asarray([np.nan if v is None else v for v in vd.get("y_measured") or []], dtype=float)
        ys = np.asarray([np.nan if v is None else v for v in vd.get("y_simulated") or []], dtype=float)
    except (TypeError, ValueError):
        ym = ys = np.zeros(0)
    if ym.size >= 10 and ym.size == ys.size:
        res = ym - ys
        res = res[np.isfinite(res)]
        if res.size >= 10:
            noise = float(np.std(np.diff(res)) / math.sqrt(2.0))
        alt = float(np.nanmedian(ym))
    logs = (doc.get("source") or {}).get("logs") or []
    log = logs[0].get("path") if logs and isinstance(logs[0], dict) else None
    return ReplayModels(str(path), log, nominal, before, after, noise, alt)


def retrim(model: ArxModel, y0: float, u0: float) -> ArxModel:
    """``model`` with its offset chosen so that the constant command ``u0`` holds ``y0``.

    The identified offset is the flight's trim (per segment, in the flight's
    altitude datum); the replay flies at its own operating point with the
    controllers' bumpless command ``u = r``, so the plant keeps the identified
    dynamics and static gain and takes the offset that makes ``(u0, y0)`` an
    equilibrium.
    """
    a1 = 1.0 + float(np.sum(model.a))
    return dataclasses.replace(model, offset=(float(y0) - model.dc_gain * float(u0)) * a1)


def trimmed_plants(models: ReplayModels, altitude_m: float) -> dict:
    """The replay's plants at the operating point (command ``u0 = altitude_m``).

    Single model: :func:`retrim`.  Before/after switch: the before model is
    retrimmed, and the after model's static offset is shifted by the same
    amount, so the jump the flight's own models show across the release
    (offset and gain change at the same command) is kept.
    """
    u0 = y0 = float(altitude_m)
    out = {"nominal": retrim(models.nominal, y0, u0), "before": None, "after": None}
    if models.can_switch:
        b = retrim(models.before, y0, u0)
        shift = b.static_offset - models.before.static_offset
        a1 = 1.0 + float(np.sum(models.after.a))
        out["before"] = b
        out["after"] = dataclasses.replace(models.after, offset=(models.after.static_offset + shift) * a1)
    return out


def _with_feedforward(name: str, ts: float, model: ArxModel, params: dict):
    """DMC/ADMC with the load's input disturbance as a measured disturbance (eq. 3.87).

    The disturbance enters at the command, so its step response ``s^d`` is the
    model's own ``s``.  The release is known to the flight controller (it
    commands the gripper), which is what makes the disturbance "measured".
    """
    from ..control.admc import ADMC
    from ..control.config import make_config
    from ..control.dmc import DMC, step_coefficients

    cfg = make_config(name, **params)
    sd = step_coefficients(model, cfg.n_model, cfg.p)
    if name == "dmc":
        return DMC(ts, model, config=cfg, disturbance_step=sd)
    return ADMC(ts, model, config=cfg, name=name, disturbance_step=sd)


def _num(x):
    return None if x is None or (isinstance(x, float) and not math.isfinite(x)) else x


def _decimate(a: np.ndarray, n: int) -> list:
    if a.size <= n:
        return a.tolist()
    idx = np.unique(np.linspace(0, a.size - 1, n).round().astype(int))
    return a[idx].tolist()


def replay(models: ReplayModels, controllers, scenario: str, load_kg: float,
           params: dict | None = None, rcfg: ReplayConfig | None = None) -> tuple[list[dict], list[dict]]:
    """Run each controller on ``models`` for ``scenario``; return (records, traces).

    ``params``: per-controller parameter overrides ``{name: {...}}``.
    """
    rcfg = rcfg or ReplayConfig()
    params = params or {}
    ts = float(models.nominal.ts_s)
    if not (ts > 0):
        raise ConfigError(f"{models.path}: model sample time ts_s={ts!r}: expected > 0")
    alt = rcfg.altitude_m if rcfg.altitude_m is not None else (
        models.altitude_m if models.altitude_m is not None else DEFAULT_ALTITUDE_M)
    noise_m = rcfg.noise_m if rcfg.noise_m is not None else (
        models.noise_m if models.noise_m is not None else DEFAULT_NOISE_M)
    if load_kg is None and not models.can_switch and scenario in ("dropoff", "pick-and-place"):
        raise ConfigError(f"{models.path}: scenario {scenario!r} without before/after-release models needs a load (--load)")
    sp = plan(scenario, ts, alt, load_kg or 0.0, rcfg, models.can_switch)
    plants = trimmed_plants(models, alt)
    start_model = plants[sp.start_plant]
    switches = [(k, plants[name]) for k, name in sp.switches]
    noise = np.random.default_rng(rcfg.seed).normal(0.0, noise_m, sp.reference_m.size) if noise_m > 0 else None
    records, traces = [], []
    for name in controllers:
        feed = rcfg.measured_disturbance and sp.load_mode == "input-step" and name in ("dmc", "admc", "admc-smooth")
        if feed:
            ctrl = _with_feedforward(name, ts, models.nominal, params.get(name, {}))
        else:
            ctrl = make_controller(name, ts, model=models.nominal, **params.get(name, {}))
        res = run_loop(ctrl, start_model, sp.reference_m, ts, alt, disturbance_m=sp.disturbance_m,
                       switches=switches, noise=noise, divergence_m=rcfg.divergence_m, feed_disturbance=feed)
        note = f"load as {sp.load_mode}" if sp.load_mode != "none" else "reference tracking"
        if feed:
            note += " (measured, fed forward by eq. 3.87)"
        note += f"; noise {noise_m:.4f} m; seed {rcfg.seed}; ts {ts:g} s"
        ix = None
        if res.stable:
            ix = compute_indices(res.t_s, res.output_m, res.reference_m, t0_s=sp.t_eval_s, u=res.command_m)
            if not ix.settled:
                note += "; never settled inside +/-0.15 m"
        else:
            note += f"; diverged: output left reference +/- {rcfg.divergence_m:g} m at {res.diverged_at_s:.2f} s"
        k_eval = int(round(sp.t_eval_s / ts))
        rec = {
            "source": "replay", "log": models.log or models.path, "model": models.path,
            "controller": name, "load_kg": None if load_kg is None else float(load_kg), "scenario": scenario, "signal": "simulated",
            "release_t_s": sp.release_t_s, "reference_m": float(sp.reference_m[min(k_eval, sp.reference_m.size - 1)]),
            "max_error_m": _num(ix.max_error_m) if ix else None,
            "steady_state_error_m": _num(ix.steady_state_error_m) if ix else None,
            "compensation_time_s": _num(ix.compensation_time_s) if ix else None,
            "overshoot_pct": _num(ix.overshoot_pct) if ix else None,
            "iae": _num(ix.iae) if ix else None, "ise": _num(ix.ise) if ix else None,
            "itae": _num(ix.itae) if ix else None,
            "control_effort": _num(ix.control_effort) if ix else None,
            "step_time_us": _num(res.step_time_us), "stable": bool(res.stable),
            "diverged_at_s": res.diverged_at_s, "note": note,
        }
        records.append(rec)
        m = rcfg.trace_points
        traces.append({
            "log": rec["log"], "controller": name, "scenario": scenario, "load_kg": rec["load_kg"],
            "t_s": _decimate(res.t_s, m), "reference_m": _decimate(res.reference_m, m),
            "output_m": _decimate(res.output_m, m), "command_m": _decimate(res.command_m, m),
        })
    return records, traces
