"""What the load release shows: RLS's a1 across it, the models either side, its disturbance.

The release sections of the model file, filled by
:func:`logtool.sysid.pipeline.identify`: ``rls`` (:func:`rls_section`, the
recursive estimate over the untrimmed holding interval with the change of a1
across each release, :func:`rls_summary`), ``before_release`` /
``after_release`` (:func:`release_model`) and ``release_disturbance``
(:func:`release_disturbance`, the seed's Figure 4.3), made together by
:func:`release_sections`.
"""

from __future__ import annotations

import math
import warnings

import numpy as np

from .._jsonio import to_jsonable
from ..errors import IdentificationError, LogtoolError, NumericalWarning
from . import data as _data
from .arx import ArxModel, min_samples, regressors
from .model import decimated, model_section
from .rls import rls_arx
from .validation import score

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


# ---------------------------------------------------------------------- RLS
def rls_section(rdata: _data.IdData, releases, na: int, nb: int, nk: int, lam: float, rho: float) -> dict | None:
    """The ``rls`` section: RLS ARX(na, nb, nk) over the longest piece of ``rdata`` (None if too short).

    One common offset (the piece's first output) is taken off both signals;
    trajectories are decimated to :data:`~logtool.sysid.model.MAX_POINTS`;
    ``releases`` are summarised by :func:`rls_summary`.
    """
    longest = max(rdata.pieces, key=len)
    if len(longest) <= max(na, nk + nb) + na + nb:
        return None
    rr = rls_arx(longest.u, longest.y, na=na, nb=nb, nk=nk, lam=lam, rho=rho, ts_s=rdata.ts_s,
                 t0_s=float(longest.t_s[0]), offset=float(longest.y[0]))
    idx = decimated(rr.t_s.size)
    doc = {"lam": lam, "rho": rho, "t_s": rr.t_s[idx], "segment": list(longest.span),
           "common_offset": float(longest.y[0])}
    for name in rr.names:
        doc[name] = rr.param(name)[idx]
    doc["releases"] = rls_summary(rr, releases)
    doc["final"] = {name: float(rr.param(name)[-1]) for name in rr.names}
    return doc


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
    from scipy.ndimage import median_filter

    rel_times = [float(r.t_s) for r in releases]
    if not rel_times:
        return []
    t = rls.t_s
    a1 = rls.param("a1")
    out = []
    memory_s = rls.ts_s / max(1.0 - rls.lam, 1e-12)
    # a1 smoothed by a running median over one memory length ts/(1 - lambda)
    width = max(1, int(round(memory_s / rls.ts_s)) | 1)
    a1_smooth = median_filter(a1, size=width, mode="nearest")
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
        ap = a1_smooth[post]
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
def release_sections(data: _data.IdData, rdata: _data.IdData, releases, best: ArxModel, best_name: str,
                     na: int, nb: int, nk: int, offset: str) -> dict:
    """``before_release``, ``after_release`` and ``release_disturbance``, those that could be made.

    Around the first of ``releases`` when it lies inside the span of ``rdata``
    (the RLS data), ended before the landing descent: the models of
    :func:`release_model` on the windows of the identification data ``data``
    either side (:data:`RELEASE_GUARD_S` off the release), and
    :func:`release_disturbance` on ``rdata`` with the before-release model as
    the plant (``best`` when there is none).  What cannot be made is a
    :class:`NumericalWarning`.
    """
    out: dict = {}
    # Windows of the identification data (airborne, holding, release
    # transients left out by the automatic segment), ended before the
    # landing descent; the span is that of the RLS data.
    span_lo = min(p.t_s[0] for p in rdata.pieces)
    span_hi = max(p.t_s[-1] for p in rdata.pieces)
    land = data.landing_t_s if data.landing_t_s is not None else rdata.landing_t_s
    if land is not None:  # hover only: the landing descent is not the after-release vehicle in hover
        span_hi = min(span_hi, float(land) - _data.LANDING_GUARD_S)
    tr = float(releases[0].t_s)
    if not span_lo < tr < span_hi:
        return out
    for key, (a, b) in (("before_release", (span_lo, tr - RELEASE_GUARD_S)),
                        ("after_release", (tr + RELEASE_GUARD_S, span_hi))):
        part = _data.window(data, a, b)
        try:
            out[key] = release_model(part, na, nb, nk, data.ts_s, offset, segment=[a, b])
        except LogtoolError as exc:
            warnings.warn(f"no {key.replace('_', ' ')} model: {exc}", NumericalWarning, stacklevel=3)
    plant = ArxModel.from_dict({**out["before_release"], "ts_s": data.ts_s}) if "before_release" in out else best
    plant_name = "before_release" if "before_release" in out else best_name
    nxt = float(releases[1].t_s) if len(releases) > 1 else math.inf
    try:
        out["release_disturbance"] = release_disturbance(
            plant, rdata, tr, t_end_s=min(span_hi, nxt - RELEASE_GUARD_S), plant_name=plant_name)
    except LogtoolError as exc:
        warnings.warn(f"no release disturbance response: {exc}", NumericalWarning, stacklevel=3)
    return out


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
    _, pm = _data.fit_with_offset(est.pairs(), na, nb, nk, ts_s, offset)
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
    return model_section(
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


def _release_residual(plant: ArxModel, rdata: _data.IdData, t_release_s: float, t_end_s: float, pre_s: float,
                      post_s: float) -> tuple[np.ndarray, np.ndarray]:
    """Times and free-run residual ``r = (y - y0) - G (u - u0)`` from ``pre_s`` before the release.

    ``G`` (``plant`` without its constant) runs from :data:`RELEASE_DIST_LEAD_S`
    before the release (or the start of the data), so that its start from rest
    has died out when the window opens; the window ends ``post_s`` after the
    release or at ``t_end_s``.
    """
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
    run = (piece.t_s >= t_release_s - max(RELEASE_DIST_LEAD_S, pre_s)) & (piece.t_s <= hi)
    tr_, ur_, yr_ = piece.t_s[run], piece.u[run], piece.y[run]
    g = plant.with_offset(0.0)
    r_all = (yr_ - yr_[0]) - g.simulate(ur_ - ur_[0], y0=0.0)
    sel = tr_ >= t_release_s - pre_s
    return tr_[sel], r_all[sel]


def _step_model_fit(r: np.ndarray, post: np.ndarray, na: int, nb: int, t_release_s: float) -> tuple:
    """The step-driven model of ``r``: ``(stable, fit %, method, theta, response)`` of the better estimate.

    Equation-error least squares, then output-error least squares from it
    (``scipy.optimize.least_squares`` on ``r - d``); stable before unstable,
    then the better free-run fit over the window after the release.
    """
    from scipy.optimize import least_squares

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
    return scored[0]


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
    if not plant.is_stable:
        # its free run from rest diverges: the residual would measure the model, not the
        # load (and one that overflows makes LAPACK's least squares hang, not fail)
        raise IdentificationError(
            f"the {plant_name} model is unstable (pole moduli {', '.join(f'{abs(p):.3f}' for p in plant.poles)}): "
            "expected a stable command -> altitude model for the free-run residual")
    pre_s = RELEASE_DIST_PRE_S if pre_s is None else float(pre_s)
    post_s = RELEASE_DIST_POST_S if post_s is None else float(post_s)
    na = DIST_NA if na is None else int(na)
    nb = DIST_NB if nb is None else int(nb)
    ts = float(rdata.ts_s)
    t, r = _release_residual(plant, rdata, t_release_s, t_end_s, pre_s, post_s)
    pre = t < t_release_s
    post = ~pre
    if pre.sum() < 5 or post.sum() < na + nb + 10:
        raise IdentificationError(f"too few samples around the release at {t_release_s:.2f} s "
                                  f"({int(pre.sum())} before, {int(post.sum())} after)")
    r = r - float(np.mean(r[pre]))
    is_stable, fp, method, theta, d = _step_model_fit(r, post, na, nb, t_release_s)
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
        "model": {k: v for k, v in dm.to_dict().items() if k != "ts_s"},  # the file's ts_s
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
