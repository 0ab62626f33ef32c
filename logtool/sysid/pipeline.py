"""The identification pipeline: data in, :class:`~logtool.sysid.model.IdentifiedModel` out.

:func:`identify` takes :class:`~logtool.sysid.data.IdData`: ARX by least
squares, its output-error refinement, validation beside the static baseline,
residual tests, FOPTD, DMC tuning, step response, the offset study and the
untrimmed interval, then the release sections of :mod:`logtool.sysid.release`
(RLS trajectories with the change of a1 across each load release,
before/after-release models, the release disturbance response).
:func:`identify_logs` is the whole of ``logtool identify`` on logs;
:func:`identify_each` runs it on every log separately, in parallel.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from .._jsonio import to_jsonable
from ..errors import ConfigError, IdentificationError, LogtoolError, NumericalWarning
from . import data as _data
from . import verdict as _verdict
from .arx import min_samples, refine_output_error
from .foptd import crossing_times, dmc_tuning, fit_foptd, foptd_from_arx, settle_samples
from .model import IdentifiedModel, decimated, model_section, write_model
from .release import release_sections, rls_section
from .validation import (feedback_test, identity_fit, residual_analysis, score, simulate_segments, static_baseline,
                         static_fit, steady_state_error)


def _scores(model, est_pairs, val_pairs, how="model"):
    se = score(model, est_pairs, offset=how)
    sv = score(model, val_pairs, offset=how) if val_pairs else {"simulation": math.nan, "one_step_prediction": math.nan}
    return se, sv


# ---------------------------------------------------------------------- pipeline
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
) -> IdentifiedModel:
    """Identify, validate and summarise ``data``; see the module docstring.

    Parameters
    ----------
    data : IdData
        The chosen data; split 2/3 : 1/3 unless ``validation`` is given.
    rls_data : IdData, optional
        Contiguous data for RLS (the untrimmed holding interval); default ``data``.
    releases : list of LoadEvent
        Load releases (of the log of ``rls_data``); with one inside the data,
        before/after models are made (``release_models``: only when ``data``
        comes from that one log, since times of different logs do not mix).
    whole : IdData, optional
        The untrimmed holding interval, scored beside the trimmed data (so
        that the effect of trimming is shown, not hidden).
    """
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
    fit, model = _data.fit_with_offset(est_pairs, na, nb, nk, ts, offset)
    how = _data.scoring(offset)
    se, sv = _scores(model, est_pairs, val_pairs, how["score"])
    skip = model.max_lag
    sb = static_baseline(est_pairs, per_segment=how["static_per_segment"])
    sb_plain = static_baseline(est_pairs)
    fits: dict[str, Any] = {
        "estimation": se["simulation"],
        "validation": sv["simulation"],
        "validation_static_baseline": static_fit(sb, val_pairs, skip=skip, offset=how["score"]),
        "estimation_static_baseline": static_fit(sb, est_pairs, skip=skip, offset=how["score"]),
        "validation_static_baseline_fixed_offset": static_fit(sb_plain, val_pairs, skip=skip),
        "validation_identity_baseline": identity_fit(val_pairs, skip=skip),
        "estimation_one_step": se["one_step_prediction"],
        "validation_one_step": sv["one_step_prediction"],
    }
    labels = {
        "estimation": "ARX free-run simulation fit on the estimation data (MATLAB compare NRMSE)",
        "validation": f"ARX free-run simulation fit on the validation data ({val_label}); the seed's Table 2.4 figure",
        "validation_static_baseline": "static model y = g u + c (least squares on the estimation data) on the "
        "validation data, with the same offset treatment as the dynamic model",
        "estimation_static_baseline": "static model y = g u + c on the estimation data",
        "validation_static_baseline_fixed_offset": "static model y = g u + c, one c from the estimation data, "
        "on the validation data",
        "validation_identity_baseline": "y = u (command followed exactly) on the validation data",
        "estimation_one_step": "ARX one-step-ahead prediction fit on the estimation data",
        "validation_one_step": "ARX one-step-ahead prediction fit on the validation data",
    }
    refined_doc = None
    ref_model = None
    if refine:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", NumericalWarning)
            ref = refine_output_error(model, est_pairs, offset=how["refine"])
        ref_model = ref.model
        rse, rsv = _scores(ref_model, est_pairs, val_pairs, how["score"])
        fits["refined_estimation"] = rse["simulation"]
        fits["refined_validation"] = rsv["simulation"]
        fits["refined_validation_one_step"] = rsv["one_step_prediction"]
        labels["refined_estimation"] = "output-error refined model, free-run fit on the estimation data"
        labels["refined_validation"] = "output-error refined model, free-run fit on the validation data"
        labels["refined_validation_one_step"] = "output-error refined model, one-step fit on the validation data"
        refined_doc = model_section(
            ref_model, improved=ref.improved, converged=ref.converged, nfev=ref.nfev,
            method="output-error: scipy.optimize.least_squares on the free-run simulation error, from the ARX estimate"
            + (", one constant per segment by least squares" if how["refine"] == "initial" else ""),
            message=ref.message,
        )
        if not ref_model.is_stable:
            warnings.warn("refined model is unstable", NumericalWarning, stacklevel=2)
    # Which model to use: the one with the better free-run validation fit, as an
    # engineer choosing between models with MATLAB's compare(zv, m1, m2) would
    # (model selection on validation data; said so in preferred_reason).  The
    # feedback test is reported beside: output-error estimates are biased
    # when the data are closed-loop (Ljung, System Identification, sec. 13.4).
    fb_test = feedback_test(est_pairs)
    # Each model is checked (logtool.sysid.verdict); a refined model worse than the plain
    # ARX in any check is not preferred, whatever its fit.
    altitude_plant = not _data.is_throttle_input(data.input) and "CRt" not in data.output
    res_arx = residual_analysis(model, val_pairs, lags=lags, offset=how["score"])
    val_s = sum(len(p) for p in val.pieces) * ts
    arx_checks = _verdict.checks(model, "ARX", fits["validation"], fits["validation_static_baseline"], res_arx,
                                 altitude_plant=altitude_plant, validation_s=val_s)
    res_ref = ref_checks = None
    worse_in: list[str] = []
    if ref_model is not None:
        res_ref = residual_analysis(ref_model, val_pairs, lags=lags, offset=how["score"])
        ref_checks = _verdict.checks(ref_model, "refined", fits["refined_validation"],
                                     fits["validation_static_baseline"], res_ref, altitude_plant=altitude_plant,
                                     validation_s=val_s)
        worse_in = _verdict.worse(ref_checks, arx_checks)
    use_refined = bool(
        ref_model is not None and refined_doc["improved"]
        and fits["refined_validation"] > fits["validation"] and not worse_in
    )
    best = ref_model if use_refined else model
    best_name = "refined" if use_refined else "arx"
    if ref_model is None:
        preferred_reason = "arx: refinement not asked for"
    elif not refined_doc["improved"]:
        preferred_reason = "arx: refinement did not improve the estimation fit"
    elif worse_in and fits["refined_validation"] > fits["validation"]:
        preferred_reason = (
            f"arx: the refined model fits the validation data better ({fits['refined_validation']:.1f}% vs "
            f"{fits['validation']:.1f}%) but is worse in: "
            + "; ".join(ref_checks[k][1] for k in worse_in)
        )
    elif fits["refined_validation"] <= fits["validation"]:
        preferred_reason = (
            f"arx: the better free-run validation fit ({fits['validation']:.1f}% ARX vs "
            f"{fits['refined_validation']:.1f}% refined; selection on validation data)"
        )
    else:
        preferred_reason = (
            f"{best_name}: the better free-run validation fit "
            f"({fits['refined_validation']:.1f}% refined vs {fits['validation']:.1f}% ARX; selection on validation data)"
        )
    if fb_test.feedback:
        preferred_reason += "; " + fb_test.verdict + ", where output-error refinement is biased"
    dyn_val = fits["refined_validation"] if best_name == "refined" else fits["validation"]
    beats = bool(dyn_val > fits["validation_static_baseline"])
    fits["labels"] = labels
    baseline_verdict = (
        f"the dynamic model ({best_name}, {dyn_val:.1f}%) "
        + ("beats" if beats else "does NOT beat")
        + f" the static baseline y = g u + c ({fits['validation_static_baseline']:.1f}%) on the validation data"
    )
    # residuals of the chosen model on the validation data (MATLAB resid on validation data)
    res = res_ref if use_refined else res_arx
    # FOPTD, DMC tuning, step response
    foptd_doc = None
    dmc_doc = None
    step_doc = None
    foptd_alt = []
    if best.is_stable:
        n = settle_samples(best)
        step = best.step_response(n)
        t_step = np.arange(n) * ts
        step_doc = {"t_s": t_step, "y": step, "model": best_name}
        fo = foptd_from_arx(best, "two-point")
        t1, t2 = crossing_times(t_step, step, 0.0, best.dc_gain)
        fo_doc = {**fo.to_dict(), "t1_s": t1, "t2_s": t2}
        foptd_alt.append(fo_doc)
        chosen = fo_doc
        if foptd_method in ("least-squares", "step-least-squares"):
            if foptd_method == "least-squares":
                f2 = fit_foptd(est_pairs, None, ts, x0=(fo.K, fo.tau_s, fo.delay_s), max_nfev=foptd_max_nfev)
            else:
                f2 = foptd_from_arx(best, "least-squares")
            chosen = f2.to_dict()
            foptd_alt.append(chosen)
        foptd_doc = chosen
        try:
            dmc_doc = dmc_tuning(foptd_doc["K"], foptd_doc["tau_s"], foptd_doc["delay_s"], ts, c=dmc_c).to_dict()
        except LogtoolError as exc:
            warnings.warn(f"no DMC tuning: {exc}", NumericalWarning, stacklevel=2)
    else:
        warnings.warn(
            f"identified model ({best_name}) is unstable (pole moduli "
            f"{', '.join(f'{abs(p):.3f}' for p in best.poles)}): no step response, FOPTD or DMC tuning",
            NumericalWarning,
            stacklevel=2,
        )
    # validation trace (decimated)
    vu = np.concatenate([p.u for p in val.pieces])
    vt = np.concatenate([p.t_s for p in val.pieces])
    vy = np.concatenate([p.y for p in val.pieces])
    vs = np.concatenate(simulate_segments(best, val_pairs, offset=how["score"]))
    idx = decimated(vt.size)
    val_doc = {"t_s": vt[idx], "u": vu[idx], "y_measured": vy[idx], "y_simulated": vs[idx], "model": best_name}
    # RLS, and the before/after release models and the release's disturbance response
    rdata = rls_data or data
    rel_list = list(releases)
    rls_doc = rls_section(rdata, rel_list, na, nb, nk, lam, rho)
    extra = {}
    rel_docs = []
    if rel_list and release_models:
        extra = release_sections(data, rdata, rel_list, best, best_name, na, nb, nk, offset)
        for r in rel_list:
            rel_docs.append({"t_s": r.t_s, "source": r.source, "pwm_before": r.pwm_before,
                             "pwm_after": r.pwm_after, "altitude_m": r.altitude_m})
    # offset study: the same data under every offset mode (the chosen one is the ARX fit above)
    offset_study = {}
    for mode in _data.OFFSET_MODES:
        if mode == offset:
            offset_study[mode] = {"validation": fits["validation"], "dc_gain": model.dc_gain,
                                  "static_offset_m": model.static_offset}
            continue
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                _, mm = _data.fit_with_offset(est_pairs, na, nb, nk, ts, mode)
            offset_study[mode] = {"validation": score(mm, val_pairs, offset=_data.scoring(mode)["score"])["simulation"],
                                  "dc_gain": mm.dc_gain, "static_offset_m": mm.static_offset}
        except LogtoolError as exc:
            offset_study[mode] = {"error": str(exc)}
    whole_doc = None
    if whole is not None and whole.segments != data.segments:
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore")
                we, wv = _data.split(whole)
                _, wm = _data.fit_with_offset(we.pairs(), na, nb, nk, ts, offset)
                wsb = static_baseline(we.pairs(), per_segment=how["static_per_segment"])
                whole_doc = {
                    "segments": whole.segments,
                    "validation": score(wm, wv.pairs(), offset=how["score"])["simulation"],
                    "validation_static_baseline": static_fit(wsb, wv.pairs(), skip=skip, offset=how["score"]),
                    "validation_identity_baseline": identity_fit(wv.pairs(), skip=skip),
                    "dc_gain": wm.dc_gain,
                    "stable": wm.is_stable,
                }
        except LogtoolError as exc:
            whole_doc = {"segments": whole.segments, "error": str(exc)}
    final = dict(ref_checks if use_refined else arx_checks)
    final.update({k: v for k, v in _verdict.checks(model, "ARX", fits["validation"], fits["validation_static_baseline"],
                                                     whole=whole_doc, altitude_plant=altitude_plant).items()
                  if k == "untrimmed"})
    model_verdict, verdict_reasons = _verdict.verdict(final)
    if altitude_plant:
        plant = f"altitude command {data.input} -> altitude {data.output} (the closed altitude loop)"
    elif "CRt" in data.output:
        plant = (f"throttle {data.input} -> climb rate {data.output}; the altitude integrates the climb rate, "
                 "so throttle -> altitude is this model with an integrator (a pole at z = 1)")
    else:
        plant = (f"throttle {data.input} -> {data.output}: an integrating plant (a pole near z = 1 is expected); "
                 "the replay needs an altitude-command model")
    doc: dict[str, Any] = {
        "logtool_version": __version__,
        "source": {
            "logs": list(data.logs) + ([] if validation is None else [dict(l, role="validation") for l in validation.logs]),
            "input": data.input,
            "output": data.output,
            "segments": data.segments,
            "estimation_segments": est.segments,
            "validation_segments": val.segments,
            "segment_choice": data.segment_choice + (
                "" if validation is None else f"; validation: {validation.segment_choice}"),
            "hold_interval": list(data.hold_interval) if data.hold_interval else None,
            "ts_s": ts,
            "n_samples": data.n,
            "notes": list(data.notes) + ([] if validation is None else list(validation.notes)),
            "options": dict(options or {}, na=na, nb=nb, nk=nk, offset=offset, refine=refine, lags=lags,
                            foptd_method=foptd_method, dmc_c=dmc_c, lam=lam, rho=rho),
        },
        "segments": list(data.candidates),
        "arx": model_section(model, condition_number=fit.condition_number, n_equations=fit.n_rows,
                           segment_offsets=list(fit.segment_offsets),
                           method="least squares (numpy.linalg.lstsq), regressors inside each segment"),
        "refined": refined_doc,
        "preferred": best_name,
        "preferred_reason": preferred_reason,
        "stable": best.is_stable,
        "fit_percent": fits,
        "verdict": model_verdict,
        "verdict_reasons": verdict_reasons,
        "verdict_rules": {"fit_margin_pct": _verdict.FIT_MARGIN_PCT, "negative_pole": _verdict.NEGATIVE_POLE,
                          "dc_gain_ok": list(_verdict.DC_GAIN_OK), "dc_gain_possible": list(_verdict.DC_GAIN_POSSIBLE),
                          "tau_max_s": _verdict.TAU_MAX_S},
        "plant": plant,
        "baseline_verdict": baseline_verdict,
        "beats_static_baseline": beats,
        "steady_state_error_m": steady_state_error(best, val_pairs, offset=how["score"]),
        "static_baseline": sb.to_dict(),
        "residuals": res.to_dict(),
        "feedback_test": fb_test.to_dict(),
        "foptd": foptd_doc,
        "foptd_alternatives": foptd_alt,
        "dmc_tuning": dmc_doc,
        "step_response": step_doc,
        "rls": rls_doc,
        "validation_data": val_doc,
        "offset_study": offset_study,
        "whole_interval": whole_doc,
        "releases": rel_docs,
        **extra,
    }
    return IdentifiedModel(to_jsonable(doc))


# ---------------------------------------------------------------------- from logs
FOPTD_METHODS = ("two-point", "step-least-squares", "least-squares")


def check_options(offset: str = "segment", foptd: str = "two-point", na: int = 2, nb: int = 2,
                  nk: int = 1, ts_s: float | None = None) -> None:
    """Refuse an unknown ``offset`` mode or ``foptd`` method, ``na < 1``, or orders, delay or
    sample time outside the model file's bounds (:class:`ConfigError`).

    The model file follows a1 across the releases (RLS) and ADMC's supervisor
    adapts on it (eq. 4.1): an ARX model without poles (``na = 0``) has none.
    A model identify writes is one the model reader accepts
    (:data:`~logtool.sysid.model.MAX_ORDER`, ``MAX_DELAY_SAMPLES``, ``TS_RANGE_S``).
    """
    from .model import MAX_DELAY_SAMPLES, MAX_ORDER, TS_RANGE_S

    if isinstance(na, (int, np.integer)) and not isinstance(na, bool) and na < 1:
        raise ConfigError(f"--na {na}: expected at least 1 (the RLS summary and ADMC's supervisor track a1, eq. 4.1)")
    for flag, v, high in (("--na", na, MAX_ORDER), ("--nb", nb, MAX_ORDER), ("--nk", nk, MAX_DELAY_SAMPLES)):
        if isinstance(v, (int, np.integer)) and not isinstance(v, bool) and v > high:
            raise ConfigError(f"{flag} {v}: expected at most {high} (the model file's bound)")
    if ts_s is not None and not (TS_RANGE_S[0] <= ts_s <= TS_RANGE_S[1]):
        raise ConfigError(f"--ts {ts_s!r}: expected a sample time of {TS_RANGE_S[0]:g}..{TS_RANGE_S[1]:g} s")
    if offset not in _data.OFFSET_MODES:
        raise ConfigError(f"--offset {offset!r}: expected one of {', '.join(_data.OFFSET_MODES)}")
    if foptd not in FOPTD_METHODS:
        raise ConfigError(f"--foptd {foptd!r}: expected two-point, step-least-squares or least-squares")


def _one_log(p, boot: int | None, strict: bool = True):
    """The log ``p`` (path or Log), one boot of it, refused unless it is a multicopter's.

    ``strict=False`` (a validation log): ``boot`` applies only when the log holds several.
    """
    from .. import read_log
    from ..io.timeline import boots, one_boot
    from ..io.vehicle import require_multicopter

    log = read_log(p) if isinstance(p, (str, Path)) else p
    if not strict and boot is not None and len(boots(log)) == 1:
        boot = None
    log = one_boot(log, boot)
    require_multicopter(log)
    return log


def identify_logs(*args, **kwargs) -> IdentifiedModel:
    """:func:`_identify_logs`, with every warning raised on the way kept in the model file.

    The warnings (a damaged log, a clipped delay, a sample time too coarse
    for the tuning rules...) go on to the caller as well, so that the CLI
    shows them; the file's ``warnings`` lets the report show them too.
    """
    caught: list = []
    try:
        with warnings.catch_warnings(record=True) as caught:
            warnings.simplefilter("always")
            model = _identify_logs(*args, **kwargs)
    finally:
        for w in caught:
            warnings.warn(w.message, stacklevel=2)
    model.doc["warnings"] = list(dict.fromkeys(str(w.message) for w in caught))
    return model


def _identify_logs(
    logs,
    input: str = _data.DEFAULT_INPUT,
    output: str | None = None,
    ts_s: float | None = None,
    t_from: float | None = None,
    t_to: float | None = None,
    validate=None,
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
) -> IdentifiedModel:
    """The whole of ``logtool identify`` on one or more logs (paths or :class:`~logtool.io.Log`).

    Several logs are merged as separate experiments (regressors never cross
    from one to the next).  The automatic segment (:func:`logtool.sysid.data.build`)
    is airborne, altitude-holding, off take-off and the landing descent, with
    quiet command stretches and release transients cut out; RLS runs over the
    untrimmed holding interval of the first log, releases included; the
    release models and the release disturbance response come from the first
    log only, and only when it is the only one (times since boot of different
    logs do not mix).  ``validate``: a second log (path or Log) validating the
    model instead of the last third.  ``options``: extra entries recorded in
    ``source.options`` (e.g. the output path).  ``boot``: the boot to use of
    logs that hold several (:func:`logtool.io.timeline.one_boot` refuses to
    mix them); a log of a known non-copter vehicle is refused
    (:func:`logtool.io.vehicle.require_multicopter`).
    """
    check_options(offset, foptd, na, nb, nk, ts_s)
    if not isinstance(logs, (list, tuple)):
        logs = [logs]
    if not logs:
        raise ConfigError("no logs given: expected at least one DataFlash log")
    # each log is read, hashed and searched for its holding interval and releases once,
    # for all the data sets built from it below
    loaded = [_data.LogSource(_one_log(p, boot), input, output, load_channel) for p in logs]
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
        vlog = _one_log(validate, boot, strict=False)
        # With an explicit --from/--to the validation log is used over its whole span;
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
    return identify(data, vdata, na=na, nb=nb, nk=nk, offset=offset, refine=refine, foptd_method=foptd,
                    lam=lam, rls_data=rls_data, releases=releases, whole=whole, options=opts,
                    foptd_max_nfev=foptd_max_nfev, release_models=len(loaded) == 1)


@dataclass(frozen=True)
class EachResult:
    """One log of :func:`identify_each`: its model file, or the one-line reason it failed."""

    log: str
    out: str | None
    error: str | None = None
    warnings: tuple = ()
    seconds: float = 0.0

    @property
    def ok(self) -> bool:
        return self.error is None


def each_out_path(log, out_dir) -> Path:
    """``<out_dir>/<log stem>.model.json``."""
    return Path(out_dir) / (Path(str(log)).stem + ".model.json")


def _identify_one(job: tuple) -> EachResult:
    import time

    log, out_dir, options = job
    t0 = time.perf_counter()
    out = each_out_path(log, out_dir)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            model = identify_logs([log], options={"out": str(out)}, **options)
            write_model(model, out)
        except LogtoolError as exc:
            return EachResult(str(log), None, str(exc), tuple(str(w.message) for w in caught),
                              time.perf_counter() - t0)
        except Exception as exc:  # noqa: BLE001 - one bad log must not stop the others
            return EachResult(str(log), None, f"{type(exc).__name__}: {exc}",
                              tuple(str(w.message) for w in caught), time.perf_counter() - t0)
    return EachResult(str(log), str(out), None, tuple(str(w.message) for w in caught), time.perf_counter() - t0)


def identify_each(logs, out_dir, jobs: int = 1, progress=None, **options) -> list[EachResult]:
    """Identify every log separately: ``<out_dir>/<stem>.model.json`` each, written atomically.

    ``jobs > 1`` runs that many processes (:class:`concurrent.futures.ProcessPoolExecutor`).
    A log that fails gives an :class:`EachResult` with its reason; the others go on.
    ``progress(done, total)`` is called after each log.  Options as :func:`identify_logs`.
    Results are in the order of ``logs``.
    """
    from .._jsonio import output_dir
    from .._parallel import check_jobs, run_jobs

    check_jobs(jobs)
    check_options(options.get("offset", "segment"), options.get("foptd", "two-point"), options.get("na", 2),
                  options.get("nb", 2), options.get("nk", 1), options.get("ts_s"))
    logs = [str(p) for p in logs]
    if not logs:
        raise ConfigError("no logs given: expected at least one DataFlash log")
    stems = {}
    for p in logs:
        stems.setdefault(Path(p).stem, []).append(p)
    dup = [v for v in stems.values() if len(v) > 1]
    if dup:
        raise ConfigError(f"--each: logs {', '.join(dup[0])} would write the same model file "
                          f"{Path(dup[0][0]).stem}.model.json")
    out = output_dir(out_dir, "--out (with --each, a folder)")
    return run_jobs(_identify_one, [(p, str(out), options) for p in logs], jobs=jobs, progress=progress)
