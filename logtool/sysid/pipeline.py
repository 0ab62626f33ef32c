"""The identification pipeline: data in, :class:`~logtool.sysid.model.IdentifiedModel` out.

:func:`identify` takes :class:`~logtool.sysid.data.IdData`: ARX by least
squares, its output-error refinement, validation beside the static baseline,
residual tests, FOPTD, DMC tuning, step response, the offset study and the
untrimmed interval, then the release sections of :mod:`logtool.sysid.release`
(RLS trajectories with the change of a1 across each load release,
before/after-release models, the release disturbance response), each a
named step.  :func:`identify_logs` is ``logtool identify`` on logs already
read (:class:`~logtool.io.Log`); reading them, writing the model file and
identifying every log on its own are
:mod:`logtool.workflows.identify`'s.
"""

from __future__ import annotations

import math
import re
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Callable

import numpy as np

from .. import __version__
from ..errors import ConfigError, IdentificationError, LogtoolError, NumericalWarning
from . import data as _data
from . import verdict as _verdict
from .arx import min_samples, refine_output_error
from .foptd import crossing_times, dmc_tuning, fit_foptd, foptd_from_arx, settle_samples
from .model import IdentifiedModel, decimated, model_section
from .release import release_sections, rls_section
from .cpu import beside, one_blas_thread
from .validation import (feedback_test, identity_fit, residual_analysis, score, simulate_segments, static_baseline,
                         static_fit, steady_state_error)


def _scores(model, est_pairs, val_pairs, how="model"):
    se = score(model, est_pairs, offset=how)
    sv = score(model, val_pairs, offset=how) if val_pairs else {"simulation": math.nan, "one_step_prediction": math.nan}
    return se, sv


# ---------------------------------------------------------------------- pipeline
@dataclass
class _Fits:
    """What :func:`identify` has estimated so far (its steps fill it in order)."""

    est: _data.IdData
    val: _data.IdData
    val_label: str
    est_pairs: list
    val_pairs: list
    how: dict
    fit: Any = None
    model: Any = None
    sb: Any = None
    fits: dict = field(default_factory=dict)
    labels: dict = field(default_factory=dict)
    ref_model: Any = None
    refined_doc: dict | None = None


def _parts(data: _data.IdData, validation, na: int, nb: int, nk: int, offset: str) -> _Fits:
    """Estimation and validation parts, refused when too short for ARX(na, nb, nk)."""
    ts = data.ts_s
    if validation is None:
        est, val = _data.split(data)
        val_label = "last third of the segment(s)"
    else:
        est, val = data, validation
        val_label = "validation log " + ", ".join(Path(l["path"]).name for l in validation.logs)
    need = min_samples(na, nb, nk, offset != "none")
    longest = max((len(p) for p in est.pieces), default=0)
    if longest < need:
        where = "" if validation is not None else " (the first two thirds of the data)"
        raise IdentificationError(
            f"{data.n} samples in {len(data.pieces)} segment(s) at ts = {ts:g} s: ARX{na}{nb}{nk} needs at least "
            f"{need} samples in one segment of the estimation part{where}"
            + ("" if validation is not None else f", i.e. about {math.ceil(1.5 * need)} samples in all")
        )
    est_pairs = est.pairs()
    val_pairs = val.pairs()
    if not val_pairs or sum(len(u) for u, _ in val_pairs) < max(na, nk + nb) + 3:
        raise IdentificationError(f"validation part has {val.n} samples: too few to score the model")
    return _Fits(est, val, val_label, est_pairs, val_pairs, _data.scoring(offset))


def _fit_and_baselines(w: _Fits, na: int, nb: int, nk: int, ts: float, offset: str) -> None:
    """The ARX estimate, its fits and the static and identity baselines beside it."""
    w.fit, w.model = _data.fit_with_offset(w.est_pairs, na, nb, nk, ts, offset)
    how = w.how
    se, sv = _scores(w.model, w.est_pairs, w.val_pairs, how["score"])
    skip = w.model.max_lag
    w.sb = static_baseline(w.est_pairs, per_segment=how["static_per_segment"])
    sb_plain = static_baseline(w.est_pairs)
    w.fits = {
        "estimation": se["simulation"],
        "validation": sv["simulation"],
        "validation_static_baseline": static_fit(w.sb, w.val_pairs, skip=skip, offset=how["score"]),
        "estimation_static_baseline": static_fit(w.sb, w.est_pairs, skip=skip, offset=how["score"]),
        "validation_static_baseline_fixed_offset": static_fit(sb_plain, w.val_pairs, skip=skip),
        "validation_identity_baseline": identity_fit(w.val_pairs, skip=skip),
        "estimation_one_step": se["one_step_prediction"],
        "validation_one_step": sv["one_step_prediction"],
    }
    w.labels = {
        "estimation": "ARX free-run simulation fit on the estimation data (MATLAB compare NRMSE)",
        "validation": f"ARX free-run simulation fit on the validation data ({w.val_label}); the seed's Table 2.4 "
        "figure",
        "validation_static_baseline": "static model y = g u + c (least squares on the estimation data) on the "
        "validation data, with the same offset treatment as the dynamic model",
        "estimation_static_baseline": "static model y = g u + c on the estimation data",
        "validation_static_baseline_fixed_offset": "static model y = g u + c, one c from the estimation data, "
        "on the validation data",
        "validation_identity_baseline": "y = u (command followed exactly) on the validation data",
        "estimation_one_step": "ARX one-step-ahead prediction fit on the estimation data",
        "validation_one_step": "ARX one-step-ahead prediction fit on the validation data",
    }


def _refine(w: _Fits) -> None:
    """The output-error refinement of the ARX estimate, and its fits."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", NumericalWarning)
        ref = refine_output_error(w.model, w.est_pairs, offset=w.how["refine"])
    w.ref_model = ref.model
    rse, rsv = _scores(w.ref_model, w.est_pairs, w.val_pairs, w.how["score"])
    w.fits["refined_estimation"] = rse["simulation"]
    w.fits["refined_validation"] = rsv["simulation"]
    w.fits["refined_validation_one_step"] = rsv["one_step_prediction"]
    w.labels["refined_estimation"] = "output-error refined model, free-run fit on the estimation data"
    w.labels["refined_validation"] = "output-error refined model, free-run fit on the validation data"
    w.labels["refined_validation_one_step"] = "output-error refined model, one-step fit on the validation data"
    w.refined_doc = model_section(
        w.ref_model, improved=ref.improved, converged=ref.converged, nfev=ref.nfev,
        method="output-error: scipy.optimize.least_squares on the free-run simulation error, from the ARX estimate"
        + (", one constant per segment by least squares" if w.how["refine"] == "initial" else ""),
        message=ref.message,
    )
    if not w.ref_model.is_stable:
        warnings.warn("refined model is unstable", NumericalWarning, stacklevel=3)


@dataclass(frozen=True)
class _Choice:
    """Which model :func:`identify` prefers, and the checks and residuals behind the choice."""

    best: Any
    best_name: str
    use_refined: bool
    preferred_reason: str
    residuals: Any
    arx_checks: dict
    ref_checks: dict | None
    feedback: Any
    altitude_plant: bool


def _choose(w: _Fits, data: _data.IdData, lags: int) -> _Choice:
    """The preferred model: the better free-run validation fit, unless worse in any verdict check.

    As an engineer choosing between models with MATLAB's compare(zv, m1, m2)
    would (model selection on validation data; said so in preferred_reason).
    The feedback test is reported beside: output-error estimates are biased
    when the data are closed-loop (Ljung, System Identification, sec. 13.4).
    """
    fits, ts = w.fits, data.ts_s
    fb_test = feedback_test(w.est_pairs)
    altitude_plant = not _data.is_throttle_input(data.input) and "CRt" not in data.output
    res_arx = residual_analysis(w.model, w.val_pairs, lags=lags, offset=w.how["score"])
    val_s = sum(len(p) for p in w.val.pieces) * ts
    arx_checks = _verdict.checks(w.model, "ARX", fits["validation"], fits["validation_static_baseline"], res_arx,
                                 altitude_plant=altitude_plant, validation_s=val_s)
    res_ref = ref_checks = None
    worse_in: list[str] = []
    if w.ref_model is not None:
        res_ref = residual_analysis(w.ref_model, w.val_pairs, lags=lags, offset=w.how["score"])
        ref_checks = _verdict.checks(w.ref_model, "refined", fits["refined_validation"],
                                     fits["validation_static_baseline"], res_ref, altitude_plant=altitude_plant,
                                     validation_s=val_s)
        worse_in = _verdict.worse(ref_checks, arx_checks)
    use_refined = bool(
        w.ref_model is not None and w.refined_doc["improved"]
        and fits["refined_validation"] > fits["validation"] and not worse_in
    )
    best_name = "refined" if use_refined else "arx"
    reason = _preferred_reason(w, best_name, worse_in, ref_checks)
    if fb_test.feedback:
        reason += "; " + fb_test.verdict + ", where output-error refinement is biased"
    return _Choice(w.ref_model if use_refined else w.model, best_name, use_refined, reason,
                   res_ref if use_refined else res_arx, arx_checks, ref_checks, fb_test, altitude_plant)


def _preferred_reason(w: _Fits, best_name: str, worse_in: list, ref_checks: dict | None) -> str:
    fits = w.fits
    if w.ref_model is None:
        return "arx: refinement not asked for"
    if not w.refined_doc["improved"]:
        return "arx: refinement did not improve the estimation fit"
    if worse_in and fits["refined_validation"] > fits["validation"]:
        return (f"arx: the refined model fits the validation data better ({fits['refined_validation']:.1f}% vs "
                f"{fits['validation']:.1f}%) but is worse in: " + "; ".join(ref_checks[k][1] for k in worse_in))
    if fits["refined_validation"] <= fits["validation"]:
        return (f"arx: the better free-run validation fit ({fits['validation']:.1f}% ARX vs "
                f"{fits['refined_validation']:.1f}% refined; selection on validation data)")
    return (f"{best_name}: the better free-run validation fit "
            f"({fits['refined_validation']:.1f}% refined vs {fits['validation']:.1f}% ARX; selection on validation "
            "data)")


def _step_foptd_dmc(best, best_name: str, est_pairs, ts: float, foptd_method: str, dmc_c: int,
                    foptd_max_nfev: int | None) -> dict:
    """``step_response``, ``foptd``, ``foptd_alternatives`` and ``dmc_tuning`` of a stable ``best``.

    An unstable model has none of them (a :class:`NumericalWarning` says so).
    """
    out: dict[str, Any] = {"foptd": None, "foptd_alternatives": [], "dmc_tuning": None, "step_response": None}
    if not best.is_stable:
        warnings.warn(
            f"identified model ({best_name}) is unstable (pole moduli "
            f"{', '.join(f'{abs(p):.3f}' for p in best.poles)}): no step response, FOPTD or DMC tuning",
            NumericalWarning,
            stacklevel=3,
        )
        return out
    n = settle_samples(best)
    step = best.step_response(n)
    t_step = np.arange(n) * ts
    out["step_response"] = {"t_s": t_step, "y": step, "model": best_name}
    fo = foptd_from_arx(best, "two-point")
    t1, t2 = crossing_times(t_step, step, 0.0, best.dc_gain)
    chosen = {**fo.to_dict(), "t1_s": t1, "t2_s": t2}
    out["foptd_alternatives"].append(chosen)
    if foptd_method in ("least-squares", "step-least-squares"):
        if foptd_method == "least-squares":
            f2 = fit_foptd(est_pairs, None, ts, x0=(fo.K, fo.tau_s, fo.delay_s), max_nfev=foptd_max_nfev)
        else:
            f2 = foptd_from_arx(best, "least-squares")
        chosen = f2.to_dict()
        out["foptd_alternatives"].append(chosen)
    out["foptd"] = chosen
    try:
        t = dmc_tuning(chosen["K"], chosen["tau_s"], chosen["delay_s"], ts, c=dmc_c)
        out["dmc_tuning"] = {"p": t.p, "c": t.c, "k": t.k}  # at the file's one ts_s
    except LogtoolError as exc:
        warnings.warn(f"no DMC tuning: {exc}", NumericalWarning, stacklevel=3)
    return out


def _validation_trace(best, best_name: str, w: _Fits) -> dict:
    """The validation data and the chosen model's free run on it, decimated for the file."""
    val = w.val
    vu = np.concatenate([p.u for p in val.pieces])
    vt = np.concatenate([p.t_s for p in val.pieces])
    vy = np.concatenate([p.y for p in val.pieces])
    vs = np.concatenate(simulate_segments(best, w.val_pairs, offset=w.how["score"]))
    idx = decimated(vt.size)
    return {"t_s": vt[idx], "u": vu[idx], "y_measured": vy[idx], "y_simulated": vs[idx], "model": best_name}


def _release_part(data, rls_data, releases, choice: _Choice, na, nb, nk, offset, lam, rho,
                  release_models: bool) -> dict:
    """``rls``, ``releases`` and the release sections (:mod:`logtool.sysid.release`)."""
    rdata = rls_data or data
    rel_list = list(releases)
    out: dict[str, Any] = {"rls": rls_section(rdata, rel_list, na, nb, nk, lam, rho), "releases": []}
    if rel_list and release_models:
        out.update(release_sections(data, rdata, rel_list, choice.best, choice.best_name, na, nb, nk, offset))
        out["releases"] = [{"t_s": r.t_s, "source": r.source, "pwm_before": r.pwm_before,
                            "pwm_after": r.pwm_after, "altitude_m": r.altitude_m} for r in rel_list]
    return out


def _offset_study(w: _Fits, na: int, nb: int, nk: int, ts: float, offset: str) -> dict:
    """The same data under every offset mode (the chosen one is the ARX fit of :func:`identify`)."""
    study = {}
    for mode in _data.OFFSET_MODES:
        if mode == offset:
            study[mode] = {"validation": w.fits["validation"], "dc_gain": w.model.dc_gain,
                           "static_offset_m": w.model.static_offset}
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _, mm = _data.fit_with_offset(w.est_pairs, na, nb, nk, ts, mode)
            study[mode] = {"validation": score(mm, w.val_pairs, offset=_data.scoring(mode)["score"])["simulation"],
                           "dc_gain": mm.dc_gain, "static_offset_m": mm.static_offset}
        except LogtoolError as exc:
            study[mode] = {"error": str(exc)}
    return study


def _whole_interval(whole, data, w: _Fits, na: int, nb: int, nk: int, offset: str) -> dict | None:
    """The untrimmed holding interval scored like the trimmed data (None when they are the same)."""
    if whole is None or whole.segments == data.segments:
        return None
    how, skip = w.how, w.model.max_lag
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            we, wv = _data.split(whole)
            _, wm = _data.fit_with_offset(we.pairs(), na, nb, nk, data.ts_s, offset)
            wsb = static_baseline(we.pairs(), per_segment=how["static_per_segment"])
            return {
                "segments": whole.segments,
                "validation": score(wm, wv.pairs(), offset=how["score"])["simulation"],
                "validation_static_baseline": static_fit(wsb, wv.pairs(), skip=skip, offset=how["score"]),
                "validation_identity_baseline": identity_fit(wv.pairs(), skip=skip),
                "dc_gain": wm.dc_gain,
                "stable": wm.is_stable,
            }
    except LogtoolError as exc:
        return {"segments": whole.segments, "error": str(exc)}


def _plant_text(data: _data.IdData, altitude_plant: bool) -> str:
    if altitude_plant:
        return f"altitude command {data.input} -> altitude {data.output} (the closed altitude loop)"
    if "CRt" in data.output:
        return (f"throttle {data.input} -> climb rate {data.output}; the altitude integrates the climb rate, "
                "so throttle -> altitude is this model with an integrator (a pole at z = 1)")
    return (f"throttle {data.input} -> {data.output}: an integrating plant (a pole near z = 1 is expected); "
            "the replay needs an altitude-command model")


def _verdict_part(w: _Fits, choice: _Choice, whole_doc: dict | None) -> dict:
    """``verdict``, its reasons and rules, and the baseline sentence of the chosen model."""
    fits = w.fits
    final = dict(choice.ref_checks if choice.use_refined else choice.arx_checks)
    final.update({k: v for k, v in _verdict.checks(w.model, "ARX", fits["validation"],
                                                     fits["validation_static_baseline"], whole=whole_doc,
                                                     altitude_plant=choice.altitude_plant).items()
                  if k == "untrimmed"})
    model_verdict, verdict_reasons = _verdict.verdict(final)
    dyn_val = fits["refined_validation"] if choice.best_name == "refined" else fits["validation"]
    beats = bool(dyn_val > fits["validation_static_baseline"])
    return {
        "verdict": model_verdict,
        "verdict_reasons": verdict_reasons,
        "verdict_rules": {"fit_margin_pct": _verdict.FIT_MARGIN_PCT, "negative_pole": _verdict.NEGATIVE_POLE,
                          "dc_gain_ok": list(_verdict.DC_GAIN_OK), "dc_gain_possible": list(_verdict.DC_GAIN_POSSIBLE),
                          "tau_max_s": _verdict.TAU_MAX_S},
        "baseline_verdict": (
            f"the dynamic model ({choice.best_name}, {dyn_val:.1f}%) "
            + ("beats" if beats else "does NOT beat")
            + f" the static baseline y = g u + c ({fits['validation_static_baseline']:.1f}%) on the validation data"),
        "beats_static_baseline": beats,
    }


def _source_part(data: _data.IdData, validation, w: _Fits, options: dict) -> dict:
    """The ``source`` section: the logs, signals, segments, sample time and options."""
    return {
        "logs": list(data.logs) + ([] if validation is None else [dict(l, role="validation") for l in validation.logs]),
        "input": data.input,
        "output": data.output,
        "segments": data.segments,
        "estimation_segments": w.est.segments,
        "validation_segments": w.val.segments,
        "segment_choice": data.segment_choice + (
            "" if validation is None else f"; validation: {validation.segment_choice}"),
        "hold_interval": list(data.hold_interval) if data.hold_interval else None,
        "n_samples": data.n,
        "notes": list(data.notes) + ([] if validation is None else list(validation.notes)),
        "options": options,
    }


def identify(
    data: _data.IdData,
    validation: _data.IdData | None = None,
    na: int = 2,
    nb: int = 2,
    nk: int = 1,
    offset: str = "segment",
    refine: bool = True,
    lags: int = 25,
    foptd_method: str = "two-point",
    dmc_c: int = 5,
    lam: float = 0.98,
    rho: float = 1000.0,
    rls_data: _data.IdData | None = None,
    releases=(),
    whole: _data.IdData | None = None,
    options: dict | None = None,
    foptd_max_nfev: int | None = None,
    release_models: bool = True,
    loops: dict | Callable[[], dict] | None = None,
) -> IdentifiedModel:
    """Identify, validate and summarise ``data``; see the module docstring.

    Parameters
    ----------
    data : IdData
        The chosen data; split 2/3 : 1/3 unless ``validation`` is given.
    rls_data : IdData, optional
        Contiguous data for RLS (the untrimmed holding interval); default ``data``.
    loops : dict, optional
        ``loops`` and ``preferred_loop`` (:func:`loops_part`), written into the file as they are;
        or a function giving them, called last (:func:`logtool.sysid.cpu.beside`'s ``join``).
    releases : list of LoadEvent
        Load releases (of the log of ``rls_data``); with one inside the data,
        before/after models are made (``release_models``: only when ``data``
        comes from that one log, since times of different logs do not mix).
    whole : IdData, optional
        The untrimmed holding interval, scored beside the trimmed data (so
        that the effect of trimming is shown, not hidden).
    """
    ts = data.ts_s
    w = _parts(data, validation, na, nb, nk, offset)
    _fit_and_baselines(w, na, nb, nk, ts, offset)
    if refine:
        _refine(w)
    choice = _choose(w, data, lags)
    w.fits["labels"] = w.labels
    step_part = _step_foptd_dmc(choice.best, choice.best_name, w.est_pairs, ts, foptd_method, dmc_c, foptd_max_nfev)
    val_doc = _validation_trace(choice.best, choice.best_name, w)
    rel_part = _release_part(data, rls_data, releases, choice, na, nb, nk, offset, lam, rho, release_models)
    offset_study = _offset_study(w, na, nb, nk, ts, offset)
    whole_doc = _whole_interval(whole, data, w, na, nb, nk, offset)
    verdict_part = _verdict_part(w, choice, whole_doc)
    opts = dict(options or {}, na=na, nb=nb, nk=nk, offset=offset, refine=refine, lags=lags,
                foptd_method=foptd_method, dmc_c=dmc_c, lam=lam, rho=rho)
    # the current version (formats.model.VERSION): ts_s once, at the top, no section holds its own
    doc: dict[str, Any] = {
        "ts_s": ts,
        "logtool_version": __version__,
        "source": _source_part(data, validation, w, opts),
        "segments": list(data.candidates),
        "arx": model_section(w.model, condition_number=w.fit.condition_number, n_equations=w.fit.n_rows,
                             segment_offsets=list(w.fit.segment_offsets),
                             method="least squares (numpy.linalg.lstsq), regressors inside each segment"),
        "refined": w.refined_doc,
        "preferred": choice.best_name,
        "preferred_reason": choice.preferred_reason,
        "stable": choice.best.is_stable,
        "fit_percent": w.fits,
        "verdict": verdict_part["verdict"],
        "verdict_reasons": verdict_part["verdict_reasons"],
        "verdict_rules": verdict_part["verdict_rules"],
        "plant": _plant_text(data, choice.altitude_plant),
        "baseline_verdict": verdict_part["baseline_verdict"],
        "beats_static_baseline": verdict_part["beats_static_baseline"],
        "steady_state_error_m": steady_state_error(choice.best, w.val_pairs, offset=w.how["score"]),
        "static_baseline": w.sb.to_dict(),
        "residuals": choice.residuals.to_dict(),
        "feedback_test": choice.feedback.to_dict(),
        **step_part,
        "rls": rel_part.pop("rls"),
        "validation_data": val_doc,
        "offset_study": offset_study,
        "whole_interval": whole_doc,
        "releases": rel_part.pop("releases"),
        **rel_part,
        **((loops() if callable(loops) else loops) or {}),
    }
    return IdentifiedModel.from_dict(doc)


# ---------------------------------------------------------------------- from logs
FOPTD_METHODS = ("two-point", "step-least-squares", "least-squares")


def check_options(offset: str = "segment", foptd: str = "two-point", na: int = 2, nb: int = 2,
                  nk: int = 1, ts_s: float | None = None) -> None:
    """Refuse an unknown ``offset`` mode or ``foptd`` method, ``na < 1``, or orders, delay or
    sample time outside the model file's bounds (:class:`ConfigError`).

    The model file follows a1 across the releases (RLS) and ADMC's supervisor
    adapts on it (eq. 4.1): an ARX model without poles (``na = 0``) has none.
    A model identify writes is one the model reader accepts
    (:data:`~logtool.formats.model.MAX_ORDER`, ``MAX_DELAY_SAMPLES``; the one sample-time check,
    :func:`logtool.numbers.sample_time`).
    Messages name the parameters in backquotes (a front end may name its options
    there instead: :func:`logtool.workflows.flags.flagged`).
    """
    from ..formats.model import MAX_DELAY_SAMPLES, MAX_ORDER
    from ..numbers import sample_time

    if isinstance(na, (int, np.integer)) and not isinstance(na, bool) and na < 1:
        raise ConfigError(f"`na` {na}: expected at least 1 (the RLS summary and ADMC's supervisor track a1, eq. 4.1)")
    for p, v, high in (("na", na, MAX_ORDER), ("nb", nb, MAX_ORDER), ("nk", nk, MAX_DELAY_SAMPLES)):
        if isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v > high:
            raise ConfigError(f"`{p}` {v}: expected at most {high} (the model file's bound)")
    if ts_s is not None:
        sample_time(ts_s, "`ts_s`", sep=" ", parse=False)
    if offset not in _data.OFFSET_MODES:
        raise ConfigError(f"`offset` {offset!r}: expected one of {', '.join(_data.OFFSET_MODES)}")
    if foptd not in FOPTD_METHODS:
        raise ConfigError(f"`foptd` {foptd!r}: expected two-point, step-least-squares or least-squares")


def one_log(log, boot: int | None, strict: bool = True):
    """One boot of ``log`` (a :class:`~logtool.io.Log`), refused unless it is a multicopter's.

    ``strict=False`` (a validation log): ``boot`` applies only when the log holds several.
    """
    from ..io.timeline import boots, one_boot
    from ..io.vehicle import require_multicopter

    if not strict and boot is not None and len(boots(log)) == 1:
        boot = None
    try:
        log = one_boot(log, boot)
    except ConfigError as exc:
        exc.remedy = boot_remedy(log) if boot is None else None
        raise
    require_multicopter(log)
    return log


def boot_remedy(log) -> dict | None:
    """The ``remedy`` of a log that holds several boots: the boot with the longest airborne time
    (:func:`logtool.events.airborne_intervals`; the longest boot when none flew), None for one boot."""
    from ..events import airborne_intervals
    from ..io.timeline import boots, select_boot

    found = boots(log)
    if len(found) < 2:
        return None

    def air(b) -> float:
        try:
            return sum(s.t_end_s - s.t_start_s for s in airborne_intervals(select_boot(log, b.boot)))
        except LogtoolError:
            return 0.0

    score = {b.boot: (air(b), b.t_end_s - b.t_start_s) for b in found}
    best = max(found, key=lambda b: score[b.boot])
    return remedy(f"identify boot {best.boot} of {len(found)}, the one longest in the air "
                  f"({score[best.boot][0]:.1f} s); the others with `boot` 1..{len(found)}", ["`boot`", best.boot])


def keeping_warnings(run: Callable[[], IdentifiedModel]) -> IdentifiedModel:
    """``run()``, with every warning raised on the way kept in the model file's ``warnings``.

    The warnings (a damaged log, a clipped delay, a sample time too coarse
    for the tuning rules...) go on to the caller as well, so that the CLI
    shows them; the file's ``warnings`` lets the report show them too.
    """
    caught: list = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model = run()
    finally:
        for w in caught:
            warnings.warn(w.message, stacklevel=3)
    return model.with_warnings(dict.fromkeys(str(w.message) for w in caught))


def identify_logs(logs, validate=None, **options) -> IdentifiedModel:
    """:func:`identify_from_logs` on read logs, every warning kept (:func:`keeping_warnings`).

    Logs on disk are read by :func:`logtool.workflows.identify.identify_logs`.
    """
    return keeping_warnings(lambda: identify_from_logs(logs, validate, **options))


def identify_from_logs(logs, validate=None, **options) -> IdentifiedModel:
    """Identification of one or more read logs (:class:`~logtool.io.Log`, or
    :class:`~logtool.sysid.data.LogSource` of the same channels), as ``logtool identify``:
    :func:`identify_altitude`, whose options it takes.

    When the command-to-altitude model cannot be made (a :class:`LogtoolError`
    other than a :class:`ConfigError`: no airborne stretch for the altitude, a
    channel missing, too few samples...), the error goes on with the loops of the
    first log still identified (:func:`loops_after_error`) as its ``loops``
    attribute (``{"loops": [...], "preferred_loop": ...}``, None when the log
    itself cannot be read), and a machine-readable ``remedy``
    (:func:`error_remedy`), so that the caller can report the velocity and thrust
    loops and why the position loop has no model.  On one BLAS thread
    (:func:`logtool.sysid.cpu.one_blas_thread`).
    """
    try:
        with one_blas_thread():
            return identify_altitude(logs, validate, **options)
    except ConfigError:
        raise
    except LogtoolError as exc:
        exc.loops = loops_after_error(logs, validate, exc, options)
        exc.remedy = error_remedy(str(exc))
        raise


def identify_altitude(
    logs,
    validate=None,
    input: str = _data.DEFAULT_INPUT,
    output: str | None = None,
    ts_s: float | None = None,
    t_from: float | None = None,
    t_to: float | None = None,
    na: int = 2,
    nb: int = 2,
    nk: int = 1,
    offset: str = "segment",
    trim: bool = True,
    refine: bool = True,
    foptd: str = "two-point",
    foptd_max_nfev: int | None = None,
    lam: float = 0.98,
    load_channel: str | None = None,
    options: dict | None = None,
    boot: int | None = None,
    hashes: dict | None = None,
    merge: bool = False,
) -> IdentifiedModel:
    """The command-to-altitude model of one or more read logs, with their ``loops`` (:func:`loops_part`).

    Several logs are merged as separate experiments (regressors never cross
    from one to the next).  The automatic segment (:func:`logtool.sysid.data.build`)
    is airborne, altitude-holding, off take-off and the landing descent, with
    quiet command stretches and release transients cut out; RLS runs over the
    untrimmed holding interval of the first log, releases included; the
    release models and the release disturbance response come from the first
    log only, and only when it is the only one (times since boot of different
    logs do not mix).  ``validate``: a second Log validating the
    model instead of the last third.  ``options``: extra entries recorded in
    ``source.options`` (e.g. the output path).  ``boot``: the boot to use of
    logs that hold several (:func:`logtool.io.timeline.one_boot` refuses to
    mix them); a log of a known non-copter vehicle is refused
    (:func:`logtool.io.vehicle.require_multicopter`).  ``hashes``: each log file's SHA-256
    by its path (``source.logs[].sha256``; the reader of the files gives them,
    :func:`logtool.workflows.identify.identify_logs`: sysid does no file I/O), None
    when not given.  ``merge``: logs of different vehicles (``BRD_SERIAL_NUM``, frame, firmware,
    :func:`logtool.sysid.loops.vehicle_differences`) are merged only with it, else refused.
    """
    check_options(offset, foptd, na, nb, nk, ts_s)
    if not isinstance(logs, (list, tuple)):
        logs = [logs]
    if not logs:
        raise ConfigError("no logs given: expected at least one DataFlash log")
    # each log is hashed and searched for its holding interval and releases once,
    # for all the data sets built from it below
    # (a LogSource of these channels is used as it is: its log's boot already chosen)
    hashes = hashes or {}
    loaded = [p if isinstance(p, _data.LogSource) and p.key == (input, output, load_channel)
              else _data.LogSource(one_log(p, boot), input, output, load_channel, hashes.get(str(p.path)))
              for p in logs]
    _check_one_vehicle([x.log for x in loaded], merge)
    data = _data.build(loaded, input=input, output=output, ts_s=ts_s, t_from=t_from, t_to=t_to, trim=trim,
                       load_channel=load_channel)
    explicit = t_from is not None or t_to is not None
    whole = None
    if trim and not explicit:
        whole = _data.build(loaded, input=input, output=output, ts_s=data.ts_s, trim=False, load_channel=load_channel)
    # RLS runs over the untrimmed holding interval, releases included (it is there to see
    # them), of the first log: times of different logs (seconds since each boot) do not mix.
    rls_data = data if explicit and len(loaded) == 1 else _data.build(
        loaded[:1], input=input, output=output, ts_s=data.ts_s, t_from=t_from, t_to=t_to,
        trim=False, exclude_releases=False, load_channel=load_channel)
    vdata = None
    if validate is not None:
        vlog = _data.LogSource(one_log(validate, boot, strict=False), input, output, load_channel,
                               hashes.get(str(validate.path)))
        diff = vehicle_differences_of(loaded[0].log, vlog.log)
        if diff:
            warnings.warn("the validation flight is of another vehicle: " + "; ".join(diff), NumericalWarning,
                          stacklevel=2)
        # With an explicit t_from/t_to the validation log is used over its whole span;
        # otherwise its own automatic segment is chosen by the same rules.
        if explicit:
            vdata = _data.build([vlog], input=input, output=output, ts_s=data.ts_s, t_from=-math.inf, t_to=math.inf)
        else:
            vdata = _data.build([vlog], input=input, output=output, ts_s=data.ts_s, trim=trim,
                                load_channel=load_channel)
    releases = loaded[0].releases()  # none without a load channel
    lo = min(p.t_s[0] for p in rls_data.pieces)
    hi = max(p.t_s[-1] for p in rls_data.pieces)
    releases = [r for r in releases if lo < r.t_s < hi]
    opts = {"input": input, "output": output, "ts_s": ts_s, "from": t_from, "to": t_to,
            "validate": None if validate is None else str(getattr(validate, "path", validate)), "trim": trim,
            "load_channel": load_channel, "boot": boot}
    opts.update(options or {})
    given = None if not explicit else (-math.inf if t_from is None else t_from, math.inf if t_to is None else t_to)
    # the loops are independent of the model below: on a second core they run beside it (a forked
    # child, logtool.sysid.cpu.beside), else after it; their warnings come after its own either way
    with beside(lambda: loops_part(loaded[0], data.ts_s, None if validate is None else vlog, given)) as loops:
        return identify(data, vdata, na=na, nb=nb, nk=nk, offset=offset, refine=refine, foptd_method=foptd,
                        lam=lam, rls_data=rls_data, releases=releases, whole=whole, options=opts,
                        foptd_max_nfev=foptd_max_nfev, release_models=len(loaded) == 1, loops=loops)


def vehicle_differences_of(a, b) -> list:
    """:func:`logtool.sysid.loops.vehicle_differences` of two logs."""
    from .loops import vehicle_differences

    return vehicle_differences([a, b])


def _check_one_vehicle(logs, merge: bool) -> None:
    """Refuse logs of different vehicles unless ``merge`` (then warn)."""
    from .loops import vehicle_differences

    diff = vehicle_differences(logs) if len(logs) > 1 else []
    if diff and not merge:
        raise ConfigError("the logs are of different vehicles (" + "; ".join(diff) + "): identify each on its "
                          "own (`each`), or give `merge` to make one model of them")
    if diff:
        warnings.warn("merging logs of different vehicles (`merge`): " + "; ".join(diff), NumericalWarning,
                      stacklevel=3)


def airborne_window(src: _data.LogSource, ts_s: float, loop: str | None = None) -> tuple | None:
    """The stretch ``loop`` is identified on: for the position and velocity loops (and None) the
    longest altitude-holding stretch of ``src`` less its margins
    (:func:`logtool.sysid.data.candidate_segments`) when one is long enough to identify
    (:data:`logtool.sysid.loops.MIN_AIRBORNE_S`), else the longest airborne stretch; for the thrust
    loop the longest airborne stretch; None when the log has none.  In a manual-throttle mode
    (STABILIZE) the altitude and climb-rate commands are not the controller's (they do not move), so the
    position and velocity loops there would be refused for a flight that does carry them; the pilot's
    throttle is a free input, the thrust loop's best."""
    from .loops import MIN_AIRBORNE_S, THRUST

    cands = [c for c in src.candidates(ts_s) if c.duration_s > 0]
    if not cands:
        return None
    hold = loop != THRUST
    c = max(cands, key=lambda c: (hold and c.kind == "altitude-hold" and c.duration_s >= MIN_AIRBORNE_S,
                                  c.duration_s))
    return (c.t_start_s, c.t_end_s)


def loop_windows(src: _data.LogSource, ts_s: float) -> dict | None:
    """``{loop: airborne_window(src, ts_s, loop)}`` for every loop; None when the log has no airborne stretch."""
    from .loops import LOOPS

    got = {loop: airborne_window(src, ts_s, loop) for loop, _ in LOOPS}
    return got if any(w is not None for w in got.values()) else None


def loops_part(src: _data.LogSource, ts_s: float, vsrc: _data.LogSource | None = None,
               given: tuple | None = None) -> dict:
    """``loops`` and ``preferred_loop`` of the model file (:mod:`logtool.sysid.loops`): over each loop's
    airborne stretch of each log (:func:`loop_windows`), or over ``given`` (``--from``/``--to``; then the
    validation log's whole span), the load releases' transients left out of the estimation data."""
    from . import loops as _loops

    window = loop_windows(src, ts_s) if given is None else given
    vwindow = None if vsrc is None else loop_windows(vsrc, ts_s) if given is None else (-math.inf, math.inf)
    vlog = None if vsrc is None or vwindow is None else vsrc.log
    # a load release is a step of the disturbance no command explains: its transient is left out of the
    # estimation data, as the ARX pipeline's segment leaves it out (logtool.sysid.data)
    cuts = [(float(r.t_s) - _data.RELEASE_BEFORE_S, float(r.t_s) + _data.RELEASE_AFTER_S) for r in src.releases()]
    results = _loops.identify_loops(src.log, window, vlog, vwindow, cuts)
    return loops_doc(results)


def loops_doc(results) -> dict:
    """``loops`` (each with its :func:`loop_remedy`) and ``preferred_loop`` of :class:`~logtool.sysid.loops.LoopResult` s."""
    from . import loops as _loops

    return {"loops": [dict(d, remedy=loop_remedy(d)) for d in (r.to_dict() for r in results)],
            "preferred_loop": _loops.preferred_loop(results)}


# ---------------------------------------------------------------------- remedies
#: ``remedy`` (of a loop, of an identification that failed, of a model evaluate refuses):
#: None, or ``{"args": [...] | None, "why": text}``: ``args`` the identify options that, added
#: to the same command line, are the remedy; None when the remedy is a new flight (nothing
#: more can be done with this log).  A remedy with ``args``, followed, ends in a model
#: ``evaluate`` replays or in a refusal with no ``args`` (tests/test_identify_shared.py).
def remedy(why: str, args: list | None = None) -> dict:
    """A ``remedy`` (:data:`remedy`'s form)."""
    return {"args": None if args is None else [str(a) for a in args], "why": why}


def loop_remedy(d: dict) -> dict | None:
    """The remedy of a loop (a ``loops`` entry), from its numbers: a refused loop whose command
    moved too little on the estimation part but does move in a stretch of the flight
    (``excited_window_s``, :func:`logtool.sysid.loops.excited_window`) is identified over that
    stretch (``t_from``/``t_to``); one whose command moves nowhere, or whose output is not coherent
    with it, needs a new flight with larger, faster steps of the command; every other loop
    (identified, ``tracks``, too short in the air, a channel not logged) has none."""
    from . import loops as _loops

    if d.get("verdict") != "refused" or d.get("command_std") is None:
        return None
    loop, std = d["loop"], d["command_std"]
    unit = _loops.UNITS[loop]
    win = d.get("excited_window_s")
    if std < _loops.MIN_COMMAND_STD[loop] and win:
        return remedy(f"identify over {win[0]:.1f}-{win[1]:.1f} s, where the command moves (std "
                      f"{d['excited_command_std']:.3g} "
                      f"{unit} on its estimation part)", ["`t_from`", f"{win[0]:.2f}", "`t_to`", f"{win[1]:.2f}"])
    if std < _loops.MIN_COMMAND_STD[loop]:
        return remedy(f"a new flight: the command moved {std:.3g} {unit} (std); fly steps of it, at least "
                      f"{_loops.MIN_COMMAND_STD[loop]:g} {unit} in std over 60 s or more (in AltHold, climb and "
                      "descend by 1-2 m every 10 s)")
    return remedy(f"a new flight: the output is not coherent with the command above "
                  f"{_loops.COHERENCE_MIN:g} at any frequency (command std {std:.3g} {unit}); fly larger, faster "
                  "steps of the command")


#: ``give `name` value`` in a message: an option the remedy sets (the numerics name parameters in backquotes)
_GIVE = re.compile(r"give((?:\s+`\w+`\s+[^\s`;,)]+)+)")
_PAIR = re.compile(r"`(\w+)`\s+([^\s`;,)]+)")


def error_remedy(message: str) -> dict | None:
    """The machine-readable remedy of an identification error's message: the options of its
    ``give `name` value`` (as identify's flags, :data:`logtool.workflows.flags.FLAGS`' names), or
    None when it names none (``give `t_from`/`t_to``` names no stretch: not a remedy one can follow)."""
    m = _GIVE.search(message)
    if m is None:
        return None
    args = []
    for name, value in _PAIR.findall(m.group(1)):
        args += [f"`{name}`", value]
    return remedy(message[m.start():].split(";")[0].strip(), args)


def loops_after_error(logs, validate, exc: LogtoolError, options: dict) -> dict | None:
    """The ``loops`` of the first of ``logs`` when its command-to-altitude model could not be made
    (``exc``): over its airborne stretch (:func:`_window_after_error`), or ``t_from``/``t_to``; the
    position loop's reasons end with ``exc``.  None when the log cannot be read as a copter's."""
    from . import loops as _loops

    first = (logs[0] if logs else None) if isinstance(logs, (list, tuple)) else logs
    if first is None:
        return None
    try:
        log = first.log if isinstance(first, _data.LogSource) else one_log(first, options.get("boot"))
        vlog = None if validate is None else one_log(validate, options.get("boot"), strict=False)
    except LogtoolError:
        return None
    window, vwindow = _window_after_error(log, options), None if vlog is None else _window_after_error(vlog, options)
    doc = loops_doc(_loops.identify_loops(log, window, vlog if vwindow is not None else None, vwindow))
    for d in doc["loops"]:
        if d["loop"] == _loops.POSITION:
            d["verdict_reasons"] = [*d["verdict_reasons"], f"the command-to-altitude model (the replay's) could "
                                                          f"not be made: {exc}"]
    return doc


def _window_after_error(log, options: dict) -> tuple | None:
    """The stretch :func:`loops_part` would take (``t_from``/``t_to``, else :func:`loop_windows` of the
    altitude channels' candidates), or, when the altitude channels are not there, the
    longest take-off to landing of :func:`logtool.events.airborne_intervals` less the take-off and
    landing margins; None when the log has none."""
    from ..events import airborne_intervals
    from ..signal import median_interval_s

    t_from, t_to = options.get("t_from"), options.get("t_to")
    if t_from is not None or t_to is not None:
        return (-math.inf if t_from is None else t_from, math.inf if t_to is None else t_to)
    try:
        src = _data.LogSource(log, options.get("input", _data.DEFAULT_INPUT), options.get("output"),
                              options.get("load_channel"))
        ts = options.get("ts_s") or (median_interval_s(src.y.t_s) if src.y.t_s.size > 1 else 0.1)
        return loop_windows(src, ts)
    except LogtoolError:
        spans = [(s.t_start_s + _data.TAKEOFF_MARGIN_S, s.t_end_s - _data.LANDING_MARGIN_S)
                 for s in airborne_intervals(log)]
        spans = [s for s in spans if s[1] > s[0]]
        return max(spans, key=lambda s: s[1] - s[0]) if spans else None

