"""Model validation as MATLAB's System Identification Toolbox does it (seed Table 2.4, Fig. 2.24).

* :func:`fit_percent` is ``compare``'s NRMSE fit,
  ``100 (1 - ||y - y_hat|| / ||y - mean(y)||)``; it can be negative.
* :func:`residual_analysis` is ``resid``: one-step prediction errors, biased
  (1/N) covariances, M = 25 lags by default, the residual autocorrelation for
  lags 0..M-1 with the 99 % bound ``2.58 / sqrt(N)``, and the input-residual
  cross-correlation for lags -(M-1)..(M-1) with the bound widened for a
  coloured input, ``2.58 sqrt(1 + 2 sum_{k=1}^{M-1} rho_e(k) rho_u(k)) / sqrt(N)``.
  Positive lags (residual now vs. input in the past; lag 0 too when nk = 0)
  are the test of the model; negative lags (and lag 0 when nk >= 1) show feedback, which closed-loop flight data always
  has, and are reported as such rather than failed.
* :func:`static_baseline` is the model every dynamic fit is put beside:
  ``y = g u + c`` by least squares on the estimation data.

Free-run simulation (``simulate``) and one-step prediction (``predict``) are
kept apart and labelled everywhere.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import IdentificationError
from .arx import ArxModel
from .offsets import estimated_offset

#: Normal quantile of the 99 % two-sided band MATLAB's resid draws.
Z99 = 2.58


def fit_percent(y, y_hat) -> float:
    """NRMSE fit in percent, as MATLAB's ``compare``: ``100 (1 - ||y - yhat|| / ||y - mean y||)``.

    Several segments may be given as lists; they are concatenated (MATLAB
    reports one fit per experiment; one pooled figure is what a summary needs).
    """
    y = _cat(y)
    y_hat = _cat(y_hat)
    if y.shape != y_hat.shape:
        raise IdentificationError(f"fit: y has {y.size} samples and y_hat {y_hat.size}; expected the same")
    den = float(np.linalg.norm(y - np.mean(y)))
    if den == 0.0:
        return math.nan
    return 100.0 * (1.0 - float(np.linalg.norm(y - y_hat)) / den)


def _cat(x) -> np.ndarray:
    if isinstance(x, (list, tuple)) and x and np.ndim(x[0]) > 0:
        return np.concatenate([np.asarray(v, dtype=float).ravel() for v in x])
    return np.asarray(x, dtype=float).ravel()


def _segments(u, y):
    if y is None:
        return [(np.asarray(a, dtype=float), np.asarray(b, dtype=float)) for a, b in u]
    return [(np.asarray(u, dtype=float), np.asarray(y, dtype=float))]


def simulate_segments(model: ArxModel, segments, initial: str = "measured", offset: str = "model") -> list[np.ndarray]:
    """Free-run outputs, one per ``(u, y)`` segment.

    ``initial="measured"`` starts each run from the first ``max_lag``
    measured outputs (as ``compare`` does when it estimates the initial
    state); ``"rest"`` from the equilibrium of the first input.
    ``offset="model"`` uses the model's constant term; ``"initial"`` sets it
    per segment by :func:`estimated_offset` (for data whose altitude zero drifts).
    """
    if offset not in ("model", "initial"):
        raise IdentificationError(f"offset = {offset!r}: expected 'model' or 'initial'")
    out = []
    m = max(model.max_lag, model.na)
    for u, y in segments:
        mod = model.with_offset(estimated_offset(model, u, y)) if offset == "initial" else model
        if initial == "measured" and m and y.size > m:
            out.append(mod.simulate(u, y0=y[:m]))
        else:
            out.append(mod.simulate(u))
    return out


def predict_segments(model: ArxModel, segments) -> list[np.ndarray]:
    """One-step predictions, one per segment."""
    return [model.predict(u, y) for u, y in segments]


def _skip(model: ArxModel) -> int:
    return max(model.max_lag, model.na)


def score(model: ArxModel, u, y=None, offset: str = "model") -> dict:
    """Free-run (``simulation``) and one-step (``prediction``) fit percent on the data.

    The first ``max_lag`` samples of each segment (the initial condition) are
    left out of both, so that the free run is not credited with measured
    values.  ``offset`` as in :func:`simulate_segments` (the one-step
    prediction uses the same constant term).
    """
    segs = _segments(u, y)
    k = _skip(model)
    sims = simulate_segments(model, segs, offset=offset)
    if offset == "initial":
        preds = [model.with_offset(estimated_offset(model, uu, yy, "prediction")).predict(uu, yy) for uu, yy in segs]
    else:
        preds = predict_segments(model, segs)
    ym = [s[1][k:] for s in segs]
    return {
        "simulation": fit_percent(ym, [s[k:] for s in sims]),
        "one_step_prediction": fit_percent(ym, [p[k:] for p in preds]),
    }


@dataclass(frozen=True)
class StaticModel:
    """``y = gain * u + offset`` (the baseline beside every dynamic fit)."""

    gain: float
    offset: float

    def simulate(self, u) -> np.ndarray:
        return self.gain * np.asarray(u, dtype=float) + self.offset

    def to_dict(self) -> dict:
        return {"gain": self.gain, "offset": self.offset}

    @classmethod
    def from_dict(cls, d: dict) -> "StaticModel":
        return cls(float(d["gain"]), float(d["offset"]))


def static_baseline(u, y=None, per_segment: bool = False) -> StaticModel:
    """Least-squares ``y = g u + c`` on (all segments of) the estimation data.

    ``per_segment=True`` gives each segment its own ``c`` (the same freedom
    the dynamic model gets with per-segment offsets); ``offset`` is then the
    last segment's.
    """
    segs = _segments(u, y)
    uu = np.concatenate([s[0] for s in segs])
    yy = np.concatenate([s[1] for s in segs])
    if per_segment and len(segs) > 1:
        cols = [uu]
        start = 0
        for s in segs:
            c = np.zeros(uu.size)
            c[start : start + s[0].size] = 1.0
            start += s[0].size
            cols.append(c)
        theta, *_ = np.linalg.lstsq(np.column_stack(cols), yy, rcond=None)
        return StaticModel(float(theta[0]), float(theta[-1]))
    X = np.column_stack((uu, np.ones_like(uu)))
    (g, c), *_ = np.linalg.lstsq(X, yy, rcond=None)
    return StaticModel(float(g), float(c))


def static_fit(model: StaticModel, u, y=None, skip: int = 0, offset: str = "model") -> float:
    """Fit percent of the static model; ``offset="initial"`` estimates ``c`` per segment (least squares)."""
    segs = _segments(u, y)
    preds = []
    for uu, yy in segs:
        if offset == "initial":
            c = float(np.mean((yy - model.gain * uu)[skip:]))
            preds.append(model.gain * uu + c)
        else:
            preds.append(model.simulate(uu))
    return fit_percent([s[1][skip:] for s in segs], [p[skip:] for p in preds])


def identity_fit(u, y=None, skip: int = 0) -> float:
    """Fit of ``y = u`` (the command is followed exactly)."""
    segs = _segments(u, y)
    return fit_percent([s[1][skip:] for s in segs], [s[0][skip:] for s in segs])


def steady_state_error(model: ArxModel, u, y=None, tail: float = 0.1, offset: str = "model") -> float:
    """Mean of ``y - y_sim`` over the last ``tail`` fraction of the (last) segment, units of y."""
    segs = _segments(u, y)
    uu, yy = segs[-1]
    sim = simulate_segments(model, [(uu, yy)], offset=offset)[0]
    n = max(int(round(tail * yy.size)), 1)
    return float(np.mean(yy[-n:] - sim[-n:]))


# ---------------------------------------------------------------------- resid
def chance_outside(n_lags: int) -> int:
    """Lags a white residual leaves outside the 99 % band by chance, at most (99 % quantile).

    Each lag falls outside with probability 0.01, so of 24 lags up to 2 may
    (binomial 99 % quantile); a verdict that failed on one stray lag would
    fail a correct model one time in five.
    """
    from scipy.stats import binom

    return int(binom.ppf(0.99, max(int(n_lags), 0), 0.01))


def _xcov(a: np.ndarray, b: np.ndarray, maxlag: int) -> np.ndarray:
    """Biased cross-covariance ``R_ab(k) = 1/N sum_t a(t+k) b(t)`` for k = 0..maxlag."""
    n = a.size
    out = np.empty(maxlag + 1)
    for k in range(maxlag + 1):
        out[k] = float(a[k:] @ b[: n - k]) / n if k < n else 0.0
    return out


@dataclass(frozen=True)
class ResidualAnalysis:
    """Result of :func:`residual_analysis` (MATLAB ``resid``)."""

    n: int
    lags_auto: np.ndarray
    autocorrelation: np.ndarray
    auto_bound: float
    auto_outside: int
    lags_cross: np.ndarray
    cross_correlation: np.ndarray
    cross_bound: float
    cross_outside_positive: int
    cross_outside_negative: int
    whiteness_verdict: str
    independence_verdict: str
    feedback_note: str

    ljung_box_p: float | None = None

    @property
    def white(self) -> bool:
        """MATLAB ``resid``'s rule: white only when no lag from 1 is outside the 99 % bound."""
        return self.auto_outside == 0

    @property
    def independent(self) -> bool:
        """No lag of the input leading the residual outside the bound (the same any-lag rule)."""
        return self.cross_outside_positive == 0

    def to_dict(self) -> dict:
        return {
            "n": self.n,
            "method": "one-step prediction errors, biased 1/N covariances (MATLAB resid)",
            "autocorrelation": {
                "lags": self.lags_auto.tolist(),
                "values": self.autocorrelation.tolist(),
                "bound": self.auto_bound,
                "outside": self.auto_outside,
                "pass": self.white,
                "verdict": self.whiteness_verdict,
                "ljung_box_p": self.ljung_box_p,
            },
            "cross_correlation": {
                "lags": self.lags_cross.tolist(),
                "values": self.cross_correlation.tolist(),
                "bound": self.cross_bound,
                "outside_positive_lags": self.cross_outside_positive,
                "outside_negative_lags": self.cross_outside_negative,
                "pass": self.independent,
                "verdict": self.independence_verdict,
                "feedback_note": self.feedback_note,
            },
        }

    @classmethod
    def from_dict(cls, d: dict) -> "ResidualAnalysis":
        a, c = d["autocorrelation"], d["cross_correlation"]
        return cls(
            n=int(d["n"]),
            lags_auto=np.asarray(a["lags"]),
            autocorrelation=np.asarray(a["values"], dtype=float),
            auto_bound=float(a["bound"]),
            auto_outside=int(a["outside"]),
            lags_cross=np.asarray(c["lags"]),
            cross_correlation=np.asarray(c["values"], dtype=float),
            cross_bound=float(c["bound"]),
            cross_outside_positive=int(c["outside_positive_lags"]),
            cross_outside_negative=int(c["outside_negative_lags"]),
            whiteness_verdict=a["verdict"],
            independence_verdict=c["verdict"],
            feedback_note=c.get("feedback_note", ""),
            ljung_box_p=a.get("ljung_box_p"),
        )


def residual_analysis(model: ArxModel, u, y=None, lags: int = 25, offset: str = "model") -> ResidualAnalysis:
    """Residual tests as MATLAB's ``resid`` (see the module docstring).

    Residuals are the one-step prediction errors of each segment (its first
    ``max_lag`` samples dropped), means removed, segments concatenated.
    Lag 0 of the autocorrelation is 1 by construction and not tested.
    """
    segs = _segments(u, y)
    k0 = _skip(model)
    es, us = [], []
    if offset == "initial":
        preds = [model.with_offset(estimated_offset(model, a, b, "prediction")).predict(a, b) for a, b in segs]
    else:
        preds = predict_segments(model, segs)
    for (uu, yy), p in zip(segs, preds):
        es.append((yy - p)[k0:])
        us.append(uu[k0:])
    e = np.concatenate(es)
    uu = np.concatenate(us)
    n = e.size
    M = int(lags)
    if n <= M:
        raise IdentificationError(f"residual analysis with {lags} lags needs more than {lags} residuals, got {n}")
    e = e - e.mean()
    uu = uu - uu.mean()
    ree = _xcov(e, e, M - 1)
    ruu = _xcov(uu, uu, M - 1)
    if ree[0] == 0:
        rho_e = np.zeros(M)
        rho_e[0] = 1.0
    else:
        rho_e = ree / ree[0]
    rho_u = ruu / ruu[0] if ruu[0] > 0 else np.zeros(M)
    norm = math.sqrt(ree[0] * ruu[0]) if ree[0] > 0 and ruu[0] > 0 else math.inf
    pos = _xcov(e, uu, M - 1) / norm  # e(t+k) vs u(t), k >= 0
    neg = _xcov(uu, e, M - 1) / norm  # u(t+k) vs e(t) = e(t-k) vs u(t)
    cross = np.concatenate((neg[:0:-1], pos))
    lags_cross = np.arange(-(M - 1), M)
    from .residual_tests import bound_z

    # the simultaneous 99 % band over the lags tested (residual_tests: any lag outside rejects)
    auto_bound = bound_z(M - 1) / math.sqrt(n)
    widen = 1.0 + 2.0 * float(np.sum(rho_e[1:] * rho_u[1:]))
    cross_bound = bound_z(M) * math.sqrt(max(widen, 1e-12)) / math.sqrt(n)
    auto_out = int(np.sum(np.abs(rho_e[1:]) > auto_bound))
    # Lag 0 can only come from the model when it has direct feedthrough (nk = 0);
    # otherwise e(t) vs u(t) correlation is a controller reacting to y(t), i.e. feedback.
    first = 0 if model.nk == 0 else 1
    out_pos = int(np.sum(np.abs(pos[first:]) > cross_bound))
    out_neg = int(np.sum(np.abs(neg[1:]) > cross_bound)) + (
        int(abs(pos[0]) > cross_bound) if first == 1 else 0
    )
    from .residual_tests import ljung_box

    lb = ljung_box(e, M - 1)
    white = (
        f"residuals are white: no lag of 1..{M - 1} outside the 99% bound +-{auto_bound:.3g} "
        f"(Ljung-Box p = {lb:.2g})"
        if auto_out == 0
        else f"residuals are not white: {auto_out} of {M - 1} lags outside the 99% bound "
        f"+-{auto_bound:.3g}, largest |r| {float(np.max(np.abs(rho_e[1:]))):.3g} (Ljung-Box p = {lb:.2g}): "
        "dynamics or disturbance left unmodelled"
    )
    indep = (
        f"residuals are independent of past inputs: no lag of {first}..{M - 1} outside "
        f"+-{cross_bound:.3g}"
        if out_pos == 0
        else f"residuals correlate with past inputs at {out_pos} of {M - first} lags {first}..{M - 1} "
        f"(bound +-{cross_bound:.3g}): the model misses part of the input-output dynamics"
    )
    fb = (
        f"{out_neg} lags <= {0 if first else -1} outside the bound: the input depends on past output errors, "
        "i.e. the data are closed-loop (feedback); expected for flight data, not a model defect"
        if out_neg > chance_outside(M)
        else f"{out_neg} lags <= 0 outside the bound, within chance: no sign of feedback"
    )
    return ResidualAnalysis(
        n=n,
        lags_auto=np.arange(M),
        autocorrelation=rho_e,
        auto_bound=auto_bound,
        auto_outside=auto_out,
        lags_cross=lags_cross,
        cross_correlation=cross,
        cross_bound=cross_bound,
        cross_outside_positive=out_pos,
        cross_outside_negative=out_neg,
        whiteness_verdict=white,
        independence_verdict=indep,
        feedback_note=fb,
        ljung_box_p=lb,
    )


# ---------------------------------------------------------------------- feedback
@dataclass(frozen=True)
class FeedbackTest:
    """Whether future inputs help predict the output (a sign of feedback in the data)."""

    f_statistic: float
    p_value: float
    n_future: int
    feedback: bool
    verdict: str

    def to_dict(self) -> dict:
        return {"f_statistic": self.f_statistic, "p_value": self.p_value, "n_future": self.n_future,
                "feedback": self.feedback, "verdict": self.verdict}


def feedback_test(u, y=None, na: int = 4, nb: int = 8, n_future: int = 5, alpha: float = 0.01) -> FeedbackTest:
    """Test for feedback: do ``u(t+1) .. u(t+n_future)`` help explain ``y(t)``?

    In open loop the output cannot depend on future inputs; under feedback
    the future input reacts to the present output, so in a (non-causal)
    ARX(na, nb) regression extended by future inputs their coefficients
    are significant.  The F test of those coefficients (one constant per
    segment in both regressions) at level ``alpha`` gives the verdict (Ljung,
    System Identification, sec. 13.4, the test of non-causal input terms).
    Unlike the residual cross-correlation at negative lags, it does not
    mistake a biased model fitted to a coloured input for feedback.
    """
    from scipy.stats import f as f_dist

    segs = _segments(u, y)
    m = max(na, nb)
    full_rows, tg, consts = [], [], []
    for uu, yy in segs:
        n = uu.size
        rows = n - m - n_future
        if rows <= 0:
            continue
        cols = []
        for i in range(1, na + 1):
            cols.append(-yy[m - i : m - i + rows])
        for j in range(0, nb + 1):
            cols.append(uu[m - j : m - j + rows])
        for j in range(1, n_future + 1):
            cols.append(uu[m + j : m + j + rows])
        full_rows.append(np.column_stack(cols))
        tg.append(yy[m : m + rows])
        consts.append(rows)
    if not full_rows:
        return FeedbackTest(math.nan, math.nan, n_future, False, "too few samples for the feedback test")
    X = np.concatenate(full_rows)
    Y = np.concatenate(tg)
    C = np.zeros((X.shape[0], len(consts)))
    r0 = 0
    for j, nr in enumerate(consts):
        C[r0 : r0 + nr, j] = 1.0
        r0 += nr
    Xf = np.hstack((X, C))
    Xr = np.hstack((X[:, : X.shape[1] - n_future], C))

    def rss(A):
        sc = np.sqrt(np.einsum("ij,ij->j", A, A))
        sc[sc == 0] = 1.0
        th, *_ = np.linalg.lstsq(A / sc, Y, rcond=None)
        r = Y - (A / sc) @ th
        return float(r @ r)

    N, pf = Xf.shape
    if N <= pf + 1:
        return FeedbackTest(math.nan, math.nan, n_future, False, "too few samples for the feedback test")
    rf, rr = rss(Xf), rss(Xr)
    if rf <= 0:
        return FeedbackTest(math.inf, 0.0, n_future, True, "output exactly explained with future inputs")
    F = ((rr - rf) / n_future) / (rf / (N - pf))
    p = float(f_dist.sf(F, n_future, N - pf))
    fb = p < alpha
    verdict = (
        f"feedback: future inputs explain the output (F = {F:.3g}, p = {p:.2g} < {alpha:g}); the data are closed-loop"
        if fb
        else f"no evidence of feedback (F = {F:.3g}, p = {p:.2g} >= {alpha:g})"
    )
    return FeedbackTest(float(F), p, n_future, bool(fb), verdict)
