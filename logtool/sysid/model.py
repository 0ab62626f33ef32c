"""The model file (schema ``logtool.model``, version 1) and the identification pipeline.

:func:`identify` takes :class:`~logtool.sysid.data.IdData` and returns an
:class:`IdentifiedModel`: ARX by least squares, its output-error refinement,
validation beside the static baseline, residual tests, FOPTD, DMC tuning,
step response, RLS trajectories with the change of a1 across each load
release, and before/after-release models.  :func:`write_model` puts it on disk
atomically; :func:`load_model` reads it back, refusing another schema or version.
"""

from __future__ import annotations

import dataclasses
import math
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from .._jsonio import read_json, to_jsonable, write_json
from ..errors import ConfigError, IdentificationError, LogtoolError, NumericalWarning
from . import data as _data
from .arx import ArxModel, fit_arx, min_samples, refine_output_error, regressors
from .foptd import crossing_times, dmc_tuning, fit_foptd, foptd_from_arx, settle_samples
from .rls import rls_arx
from .validation import feedback_test, identity_fit, residual_analysis, score, static_baseline, static_fit, steady_state_error

SCHEMA = "logtool.model"
VERSION = 1
#: Most points stored per time series in the file (decimated for figures).
MAX_POINTS = 2000
#: Window (s) over which a1 is averaged before a release, and after it once settled.
RLS_WINDOW_S = 5.0
#: Window after a release (s from it) over which a1_after is the median.
RLS_AFTER_S = (2.0, 7.0)
#: a1 is settled when it stays within this fraction of its change (or 0.02) of the after value.
RLS_SETTLE_BAND = 0.2
#: Data left out around a release when identifying the before/after models (s).
RELEASE_GUARD_S = 1.0
#: A before/after-release model is used by the replay when stable and its validation fit is at least this (%).
RELEASE_MODEL_MIN_FIT = 70.0
#: Window of the release disturbance response: this long before (level) and after the release (s).
RELEASE_DIST_PRE_S = 6.0
RELEASE_DIST_POST_S = 10.0
#: The residual's model run starts this long before the release (s).
RELEASE_DIST_LEAD_S = 20.0
#: Order of the step-driven release disturbance model (poles, zeros; nk = 1).
DIST_NA = 2
DIST_NB = 3


@dataclass(frozen=True)
class IdentifiedModel:
    """Everything ``logtool identify`` found; ``doc`` is the model file's content.

    Convenience accessors give typed views; ``doc`` keeps every key so that
    files round-trip exactly.
    """

    doc: dict

    @property
    def arx(self) -> ArxModel:
        return ArxModel.from_dict(self.doc["arx"])

    @property
    def refined(self) -> ArxModel | None:
        r = self.doc.get("refined")
        return ArxModel.from_dict(r) if r else None

    @property
    def best(self) -> ArxModel:
        """The model a replay should use (``doc["preferred"]``: ``"arx"`` or ``"refined"``)."""
        r = self.doc.get("refined")
        if r and self.doc.get("preferred") == "refined":
            return ArxModel.from_dict(r)
        return self.arx

    @property
    def before_release(self) -> ArxModel | None:
        r = self.doc.get("before_release")
        return ArxModel.from_dict(r) if r else None

    @property
    def after_release(self) -> ArxModel | None:
        r = self.doc.get("after_release")
        return ArxModel.from_dict(r) if r else None

    @property
    def release_disturbance(self) -> ArxModel | None:
        """The step-driven model of the flight's release disturbance (its ``step_response`` is d)."""
        r = self.doc.get("release_disturbance")
        return ArxModel.from_dict(r["model"]) if r and r.get("model") else None

    @property
    def fit_percent(self) -> dict:
        return dict(self.doc.get("fit_percent") or {})

    @property
    def dmc(self):
        from .foptd import DmcTuning

        d = self.doc.get("dmc_tuning")
        return DmcTuning.from_dict(d) if d else None

    @property
    def foptd(self):
        from .foptd import Foptd

        d = self.doc.get("foptd")
        return Foptd.from_dict(d) if d else None

    def to_dict(self) -> dict:
        return to_jsonable(self.doc)

    @classmethod
    def from_dict(cls, d: dict) -> "IdentifiedModel":
        doc = {k: v for k, v in d.items() if k not in ("schema", "schema_version")}
        if "arx" not in doc:
            raise IdentificationError("model file has no 'arx' section")
        ArxModel.from_dict(doc["arx"])  # validates
        return cls(doc)


def load_model(path) -> IdentifiedModel:
    """Read a model file written by ``logtool identify`` (schema logtool.model v1)."""
    doc = read_json(path, SCHEMA, VERSION)
    try:
        return IdentifiedModel.from_dict(doc)
    except LogtoolError as exc:
        raise type(exc)(f"{path}: {exc}") from None


def write_model(model: IdentifiedModel, path) -> Path:
    """Write the model file atomically."""
    return write_json(path, model.to_dict(), SCHEMA, VERSION)


# ---------------------------------------------------------------------- helpers
def _decimate(n: int, max_points: int = MAX_POINTS) -> np.ndarray:
    step = max(1, int(math.ceil(n / max_points)))
    return np.arange(0, n, step)


def t63(m: ArxModel) -> float | None:
    """Time the unit-step response takes to reach 63.2 % of its final value (the seed's
    definition of the time constant, section 3.2.10); None for an unstable model."""
    if not m.is_stable or not math.isfinite(m.dc_gain) or m.dc_gain == 0:
        return None
    n = settle_samples(m)
    y = m.step_response(n) / m.dc_gain
    idx = np.flatnonzero(y >= 1.0 - math.exp(-1.0))
    if idx.size == 0:
        return None
    i = int(idx[0])
    if i == 0:
        return 0.0
    frac = (1.0 - math.exp(-1.0) - y[i - 1]) / (y[i] - y[i - 1])
    return float((i - 1 + frac) * m.ts_s)


def _model_dict(m: ArxModel, **extra) -> dict:
    d = m.to_dict()
    d.update(
        stable=m.is_stable,
        dc_gain=m.dc_gain,
        poles=[[float(p.real), float(p.imag)] for p in m.poles],
        pole_moduli=[float(abs(p)) for p in m.poles],
        dominant_time_constant_s=m.dominant_time_constant_s,
        t63_s=t63(m),
    )
    d.update(extra)
    return d


def _fit_with_offset(pairs, na, nb, nk, ts_s, mode):
    shifted, shift, constant = _data.apply_offset(pairs, mode)
    fit = fit_arx(shifted, None, na=na, nb=nb, nk=nk, ts_s=ts_s, constant=constant)
    model = _data.restore_offset(fit.model, shift)
    return fit, model


def _scores(model, est_pairs, val_pairs, how="model"):
    se = score(model, est_pairs, offset=how)
    sv = score(model, val_pairs, offset=how) if val_pairs else {"simulation": math.nan, "one_step_prediction": math.nan}
    return se, sv


def rls_summary(rls, releases) -> list[dict]:
    """a1 before and after each release, and how long the estimate took to settle.

    ``a1_before``: median of a1 over the :data:`RLS_WINDOW_S` before the release;
    ``a1_after``: median over :data:`RLS_AFTER_S` (2 to 7 s after it, i.e. a few
    RLS memory lengths ``ts/(1 - lambda)`` on, before hover windup or the
    landing change it again); ``settling_time_s``: time from the release after
    which a1, smoothed by a running median over one memory length, stays
    within ``max(RLS_SETTLE_BAND |delta a1|, 3 x the scatter of a1 in the after
    window, 0.02)`` of ``a1_after`` up to the end of that window (None if it
    never does).
    """
    t = rls.t_s
    a1 = rls.param("a1")
    out = []
    rel_times = [float(r.t_s) for r in releases]
    memory_s = rls.ts_s / max(1.0 - rls.lam, 1e-12)
    for i, tr in enumerate(rel_times):
        nxt = rel_times[i + 1] if i + 1 < len(rel_times) else math.inf
        lo, hi = tr + RLS_AFTER_S[0], min(tr + RLS_AFTER_S[1], nxt)
        before = (t >= tr - RLS_WINDOW_S) & (t < tr)
        after = (t >= lo) & (t <= hi)
        if before.sum() < 2 or after.sum() < 2:
            out.append({"t_s": tr, "a1_before": None, "a1_after": None, "delta_a1": None,
                        "settling_time_s": None, "note": "release too close to the ends of the RLS data"})
            continue
        b = float(np.median(a1[before]))
        a = float(np.median(a1[after]))
        # band: a fraction of the change, or the estimator's own scatter in the
        # after window (3 median absolute deviations), whichever is larger
        mad = float(np.median(np.abs(a1[after] - a)))
        band = max(RLS_SETTLE_BAND * abs(a - b), 3.0 * 1.4826 * mad, 0.02)
        post = (t > tr) & (t <= hi)
        tp = t[post]
        # a1 smoothed by a running median over one memory length ts/(1 - lambda)
        from scipy.ndimage import median_filter

        width = max(1, int(round(memory_s / rls.ts_s)) | 1)
        ap = median_filter(a1, size=width, mode="nearest")[post]
        outside = np.flatnonzero(np.abs(ap - a) > band)
        if not outside.size:
            settle = float(tp[0] - tr)
        elif outside[-1] + 1 < tp.size:
            settle = float(tp[outside[-1] + 1] - tr)
        else:
            settle = None
        out.append({"t_s": tr, "a1_before": b, "a1_after": a, "delta_a1": a - b,
                    "settling_time_s": settle, "settle_band": band, "memory_s": memory_s,
                    "after_window_s": [lo, hi]})
    return out


# ---------------------------------------------------------------------- release
def release_model(part: _data.IdData, na: int, nb: int, nk: int, ts_s: float, offset: str,
                  segment=None) -> dict:
    """ARX model of one side of a release, estimated and validated like the main model.

    ``part`` is the identification data on that side (airborne, holding, off
    the landing descent and the release transient).  The first two thirds
    estimate, the last third validates (free-run fit, as ``compare``); the
    model is *usable* for the replay (``validates``) when it is stable and its
    validation fit is at least :data:`RELEASE_MODEL_MIN_FIT` percent.
    """
    if not part.pieces:
        raise IdentificationError(f"no identification data in {segment[0]:.1f}-{segment[1]:.1f} s")
    how = _data.scoring(offset)
    est, val = _data.split(part)
    need = min_samples(na, nb, nk, offset != "none")
    if max((len(p) for p in est.pieces), default=0) < need or val.n < max(na, nk + nb) + 3:
        raise IdentificationError(
            f"{part.n} samples in {segment[0]:.1f}-{segment[1]:.1f} s: too few to estimate ARX{na}{nb}{nk} "
            f"on two thirds (at least {need} in one segment) and validate on the last third")
    _, pm = _fit_with_offset(est.pairs(), na, nb, nk, ts_s, offset)
    fit_est = score(pm, est.pairs(), offset=how["score"])["simulation"]
    try:
        fit_val = score(pm, val.pairs(), offset=how["score"])["simulation"]
    except LogtoolError:
        fit_val = math.nan
    ok = bool(pm.is_stable and math.isfinite(fit_val) and fit_val >= RELEASE_MODEL_MIN_FIT)
    why = ("stable, validation fit "
           f"{fit_val:.1f}% >= {RELEASE_MODEL_MIN_FIT:g}%") if ok else (
        ("unstable" if not pm.is_stable else "stable")
        + f", validation fit {fit_val:.1f}% " + ("< " if not (fit_val >= RELEASE_MODEL_MIN_FIT) else ">= ")
        + f"{RELEASE_MODEL_MIN_FIT:g}%")
    return _model_dict(
        pm, segment=list(segment), segments=part.segments, estimation_segments=est.segments,
        validation_segments=val.segments, n_samples=part.n,
        fit_percent=fit_est, fit_label="free-run fit on its estimation data (first two thirds)",
        validation_fit_percent=fit_val,
        validation_fit_label="free-run fit on its validation data (last third), MATLAB compare NRMSE",
        validates=ok, validates_reason=why,
        validation_rule=f"stable and validation fit >= {RELEASE_MODEL_MIN_FIT:g}%",
    )


def _step_model_response(theta, na: int, nb: int, s: np.ndarray) -> np.ndarray:
    from scipy.signal import lfilter

    a = np.concatenate(([1.0], theta[:na]))
    b = np.concatenate(([0.0], theta[na:na + nb]))  # nk = 1
    return lfilter(b, a, s)


def release_disturbance(plant: ArxModel, rdata: _data.IdData, t_release_s: float, t_end_s: float = math.inf,
                        plant_name: str = "before_release", pre_s: float | None = None,
                        post_s: float | None = None, na: int | None = None, nb: int | None = None) -> dict:
    """The release's output disturbance, as the flight shows it (the seed's Figure 4.3).

    Over ``pre_s`` before to ``post_s`` after the release (cut at ``t_end_s``),
    on the untrimmed data ``rdata`` (the RLS data, releases included):

    1. the free-run residual of the command -> altitude model ``plant`` (the
       before-release model: the vehicle as it was when the load left),
       ``r = (y - y0) - G (u - u0)``, ``G`` started at rest at ``u0``, ``y0``
       (the first samples) :data:`RELEASE_DIST_LEAD_S` before the release so
       that the start has died out; ``r`` is shifted to zero mean over the
       ``pre_s`` before the release.  What the measured command explains (the outer
       controller's reaction) is thereby removed: ``r`` is the altitude the
       load's leaving adds at the output of the stabilised vehicle;
    2. ``r`` is fitted by a discrete model driven by a unit step ``s`` at the
       release instant, ``d(k) + c1 d(k-1) + ... = e1 s(k-1) + ... + e_nb s(k-nb)``
       (``DIST_NA`` poles, ``DIST_NB`` zeros, nk = 1): equation-error least
       squares, refined by output-error least squares
       (``scipy.optimize.least_squares`` on ``r - d``), the better free-run
       fit kept.  Its fit percent is MATLAB's NRMSE fit over the window after
       the release.

    Linear superposition (the replay's ``y = G u + d``) holds because the
    inner loop is linear in logtool's architecture (docs/replay.md).
    Returns the ``release_disturbance`` section of the model file.
    """
    from scipy.optimize import least_squares

    pre_s = RELEASE_DIST_PRE_S if pre_s is None else float(pre_s)
    post_s = RELEASE_DIST_POST_S if post_s is None else float(post_s)
    na = DIST_NA if na is None else int(na)
    nb = DIST_NB if nb is None else int(nb)
    ts = float(rdata.ts_s)
    piece = None
    for p in rdata.pieces:
        if p.t_s[0] <= t_release_s - 0.5 * pre_s and p.t_s[-1] >= t_release_s + 0.5 * post_s:
            piece = p
            break
    if piece is None:
        raise IdentificationError(
            f"no contiguous data from {t_release_s - 0.5 * pre_s:.1f} to {t_release_s + 0.5 * post_s:.1f} s "
            f"around the release at {t_release_s:.2f} s")
    hi = min(t_release_s + post_s, float(t_end_s))
    # the model runs from RELEASE_DIST_LEAD_S before the release (or the start of
    # the data), so that its start from rest has died out when the window opens
    run = (piece.t_s >= t_release_s - max(RELEASE_DIST_LEAD_S, pre_s)) & (piece.t_s <= hi)
    tr_, ur_, yr_ = piece.t_s[run], piece.u[run], piece.y[run]
    g = dataclasses.replace(plant, offset=0.0)
    r_all = (yr_ - yr_[0]) - g.simulate(ur_ - ur_[0], y0=0.0)
    sel = tr_ >= t_release_s - pre_s
    t, r = tr_[sel], r_all[sel]
    pre = t < t_release_s
    post = ~pre
    if pre.sum() < 5 or post.sum() < na + nb + 10:
        raise IdentificationError(f"too few samples around the release at {t_release_s:.2f} s "
                                  f"({int(pre.sum())} before, {int(post.sum())} after)")
    r = r - float(np.mean(r[pre]))
    s = post.astype(float)
    # equation error: r(k) = -c r(k-1..k-na) + e s(k-1..k-nb), the ARX(na, nb, 1) rows of s -> r
    phi, tgt = regressors(s, r, na, nb, 1)
    theta_ls, *_ = np.linalg.lstsq(phi, tgt, rcond=None)

    def fitp(theta):
        d = _step_model_response(theta, na, nb, s)
        rp, dp = r[post], d[post]
        den = float(np.linalg.norm(rp - np.mean(rp)))
        return 100.0 * (1.0 - float(np.linalg.norm(rp - dp)) / den) if den > 0 else math.nan, d

    def stable(theta):
        return bool(np.all(np.abs(np.roots(np.concatenate(([1.0], theta[:na])))) < 1.0))

    cands = [("equation-error least squares", theta_ls)]
    try:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")
            oe = least_squares(lambda th: _step_model_response(th, na, nb, s) - r, theta_ls,
                               method="lm", max_nfev=400)
        cands.append(("output-error least squares (scipy.optimize.least_squares) from the equation-error estimate",
                      oe.x))
    except (ValueError, np.linalg.LinAlgError):
        pass
    scored = []
    for name, th in cands:
        if not np.all(np.isfinite(th)):
            continue
        fp, d = fitp(th)
        scored.append((stable(th), fp if math.isfinite(fp) else -math.inf, name, th, d))
    if not scored:
        raise IdentificationError(f"release disturbance fit at {t_release_s:.2f} s gave no finite estimate")
    scored.sort(key=lambda x: (x[0], x[1]), reverse=True)
    is_stable, fp, method, theta, d = scored[0]
    dm = ArxModel(na, nb, 1, a=tuple(float(x) for x in theta[:na]), b=tuple(float(x) for x in theta[na:na + nb]),
                  ts_s=ts)
    tp = t[post] - t_release_s
    dp = d[post]
    k_peak = int(np.argmax(np.abs(dp)))
    return to_jsonable({
        "t_release_s": float(t_release_s),
        "window_s": [float(t[0]), float(t[-1])],
        "plant_model": plant_name,
        "input": "unit step at the release instant (nk = 1)",
        "model": dm.to_dict(),
        "stable": is_stable,
        "dc_gain": dm.dc_gain if is_stable else None,
        "fit_percent": fp,
        "fit_label": "free-run fit of the step-driven model to the residual over the window after the release "
                     "(MATLAB compare NRMSE)",
        "method": method,
        "residual_definition": "r = (y - y0) - G (u - u0), G the command -> altitude model of plant_model started "
                               f"at rest at (u0, y0) {RELEASE_DIST_LEAD_S:g} s before the release, r shifted to zero "
                               f"mean over the {pre_s:g} s before it",
        "t_s": tp,
        "residual_m": r[post],
        "response_m": dp,
        "peak_m": float(dp[k_peak]),
        "peak_t_s": float(tp[k_peak]),
        "final_m": float(dp[-1]),
        "residual_rms_before_m": float(np.sqrt(np.mean(r[pre] ** 2))),
    })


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
    """Identify, validate and summarise; see the module docstring.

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
    fit, model = _fit_with_offset(est_pairs, na, nb, nk, ts, offset)
    how = _data.scoring(offset)
    se, sv = _scores(model, est_pairs, val_pairs, how["score"])
    skip = model.max_lag
    sb = static_baseline(est_pairs, per_segment=how["static_per_segment"])
    sb_plain = static_baseline(est_pairs)
    fits: dict[str, Any] = {
        "estimation": se["simulation"],
        "validation": sv["simulation"],
        "validation_static_baseline": static_fit(sb, val_pairs, skip=skip, offset=how["score"], ts_s=ts),
        "estimation_static_baseline": static_fit(sb, est_pairs, skip=skip, offset=how["score"], ts_s=ts),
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
        refined_doc = _model_dict(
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
    use_refined = bool(
        ref_model is not None and refined_doc["improved"]
        and fits["refined_validation"] > fits["validation"]
    )
    best = ref_model if use_refined else model
    best_name = "refined" if use_refined else "arx"
    if ref_model is None:
        preferred_reason = "arx: refinement not asked for"
    elif not refined_doc["improved"]:
        preferred_reason = "arx: refinement did not improve the estimation fit"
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
    verdict = (
        f"the dynamic model ({best_name}, {dyn_val:.1f}%) "
        + ("beats" if beats else "does NOT beat")
        + f" the static baseline y = g u + c ({fits['validation_static_baseline']:.1f}%) on the validation data"
    )
    # residuals of the chosen model on the validation data (MATLAB resid on validation data)
    res = residual_analysis(best, val_pairs, lags=lags, offset=how["score"])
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
    from .validation import simulate_segments

    vy = np.concatenate([p.y for p in val.pieces])
    vs = np.concatenate(simulate_segments(best, val_pairs, offset=how["score"]))
    idx = _decimate(vt.size)
    val_doc = {"t_s": vt[idx], "u": vu[idx], "y_measured": vy[idx], "y_simulated": vs[idx], "model": best_name}
    # RLS
    rdata = rls_data or data
    rls_doc = None
    rel_list = [r for r in releases]
    longest = max(rdata.pieces, key=len)
    if len(longest) > max(na, nk + nb) + na + nb:
        rr = rls_arx(longest.u, longest.y, na=na, nb=nb, nk=nk, lam=lam, rho=rho, ts_s=ts,
                     t0_s=float(longest.t_s[0]), offset=float(longest.y[0]))
        idx = _decimate(rr.t_s.size)
        rls_doc = {"lam": lam, "rho": rho, "t_s": rr.t_s[idx], "segment": list(longest.span),
                   "common_offset": float(longest.y[0])}
        for name in rr.names:
            rls_doc[name] = rr.param(name)[idx]
        rls_doc["releases"] = rls_summary(rr, rel_list)
        rls_doc["final"] = {name: float(rr.param(name)[-1]) for name in rr.names}
    # before/after release models, and the release's disturbance response
    extra = {}
    rel_docs = []
    if rel_list and release_models:
        # Windows of the identification data (airborne, holding, release
        # transients left out by the automatic segment), ended before the
        # landing descent; the span is that of the RLS data.
        span_lo = min(p.t_s[0] for p in (rls_data or data).pieces)
        span_hi = max(p.t_s[-1] for p in (rls_data or data).pieces)
        land = data.landing_t_s if data.landing_t_s is not None else (rls_data or data).landing_t_s
        if land is not None:  # hover only: the landing descent is not the after-release vehicle in hover
            span_hi = min(span_hi, float(land) - _data.LANDING_GUARD_S)
        tr = float(rel_list[0].t_s)
        if span_lo < tr < span_hi:
            for key, (a, b) in (("before_release", (span_lo, tr - RELEASE_GUARD_S)),
                                ("after_release", (tr + RELEASE_GUARD_S, span_hi))):
                part = _data.window(data, a, b)
                try:
                    extra[key] = release_model(part, na, nb, nk, ts, offset, segment=[a, b])
                except LogtoolError as exc:
                    warnings.warn(f"no {key.replace('_', ' ')} model: {exc}", NumericalWarning, stacklevel=2)
            plant = ArxModel.from_dict(extra["before_release"]) if "before_release" in extra else best
            plant_name = "before_release" if "before_release" in extra else best_name
            nxt = float(rel_list[1].t_s) if len(rel_list) > 1 else math.inf
            try:
                extra["release_disturbance"] = release_disturbance(
                    plant, rdata, tr, t_end_s=min(span_hi, nxt - RELEASE_GUARD_S), plant_name=plant_name)
            except LogtoolError as exc:
                warnings.warn(f"no release disturbance response: {exc}", NumericalWarning, stacklevel=2)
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
                _, mm = _fit_with_offset(est_pairs, na, nb, nk, ts, mode)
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
                _, wm = _fit_with_offset(we.pairs(), na, nb, nk, ts, offset)
                wsb = static_baseline(we.pairs(), per_segment=how["static_per_segment"])
                whole_doc = {
                    "segments": whole.segments,
                    "validation": score(wm, wv.pairs(), offset=how["score"])["simulation"],
                    "validation_static_baseline": static_fit(wsb, wv.pairs(), skip=skip, offset=how["score"], ts_s=ts),
                    "validation_identity_baseline": identity_fit(wv.pairs(), skip=skip),
                    "dc_gain": wm.dc_gain,
                    "stable": wm.is_stable,
                }
        except LogtoolError as exc:
            whole_doc = {"segments": whole.segments, "error": str(exc)}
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
        "arx": _model_dict(model, condition_number=fit.condition_number, n_equations=fit.n_rows,
                           segment_offsets=list(fit.segment_offsets),
                           method="least squares (numpy.linalg.lstsq), regressors inside each segment"),
        "refined": refined_doc,
        "preferred": best_name,
        "preferred_reason": preferred_reason,
        "stable": best.is_stable,
        "fit_percent": fits,
        "verdict": verdict,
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


def check_options(offset: str = "segment", foptd: str = "two-point") -> None:
    """Refuse an unknown ``offset`` mode or ``foptd`` method (:class:`ConfigError`)."""
    if offset not in _data.OFFSET_MODES:
        raise ConfigError(f"--offset {offset!r}: expected one of {', '.join(_data.OFFSET_MODES)}")
    if foptd not in FOPTD_METHODS:
        raise ConfigError(f"--foptd {foptd!r}: expected two-point, step-least-squares or least-squares")


def identify_logs(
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
    ``source.options`` (e.g. the output path).
    """
    from .. import read_log

    check_options(offset, foptd)
    if not isinstance(logs, (list, tuple)):
        logs = [logs]
    if not logs:
        raise ConfigError("no logs given: expected at least one DataFlash log")
    # each log is read, hashed and searched for its holding interval and releases once,
    # for all the data sets built from it below
    loaded = [_data.LogSource(read_log(p) if isinstance(p, (str, Path)) else p, input, output, load_channel)
              for p in logs]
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
        vlog = read_log(validate) if isinstance(validate, (str, Path)) else validate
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
            "load_channel": load_channel}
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
    check_options(options.get("offset", "segment"), options.get("foptd", "two-point"))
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
