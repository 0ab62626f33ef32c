"""Output-error refinement of a loop's ARX model and its noise model (Box-Jenkins form, ``C = 1``).

The loop model is ``y(t) = G(q) u(t) + v(t)`` on deviations from the
estimation means, ``G = q^-nk B(q) / A(q)``, with a coloured disturbance
``v = e / D(q)``, ``e`` white.  Two estimates are kept apart and labelled:

- **one-step prediction** (equation error): the least-squares ARX of
  :mod:`logtool.sysid.loops`, ``A y = B u + e``, what the delay scan and the
  order grid fit.  Under a disturbance that is not of that form (the sample
  flights: barometer noise through the estimator's second-order low-pass,
  its drift and the gusts, all coloured; the real flights: the EKF's fused
  estimate) it is biased towards the high frequencies and its free-run
  simulation can lose to a static gain;
- **free-run simulation** (output error): :func:`refine` minimises
  ``sum (y - G u)^2``, the error of the model simulated from the measured
  first samples with no output feedback, what ``fit_validation_pct`` scores
  and what the replay runs.  Levenberg-Marquardt (:func:`_marquardt`, a few
  steps: :data:`MAX_NFEV`) with the analytic Jacobian ``d yhat / d b_j = q^-(nk+j) u / A``,
  ``d yhat / d a_i = -q^-i yhat / A``, from several starts of the same
  family (the one-step estimate, the static gain, the pure delay); the best
  free-run loss wins, and a start is kept when the optimiser does not lower
  its loss, so the result is never worse on the estimation data than any
  start, the static model included (Ljung, *System Identification*, 2nd ed.,
  sec. 4.2 "output-error model structure" and 10.2).

The disturbance model ``1 / D`` is the autoregression of the refined model's
output error of least Akaike criterion, orders 0..:data:`NOISE_ORDER_MAX`
(least squares; Ljung sec. 4.2's Box-Jenkins structure with ``C = 1``, ``G``
and ``H`` estimated in turn).  The innovations ``e = D (y - G u)`` are the
one-step prediction errors of the whole model and are what the residual
tests judge (MATLAB's ``resid`` on a Box-Jenkins model): whiteness tests the
noise model, the input cross-correlation tests ``G``.  The covariance of
``G``'s coefficients is the prediction-error one with that noise model,
``s_e^2 (J_f' J_f)^-1``, ``J_f = D J`` the prewhitened Jacobian (Ljung
sec. 9.3), not the white-error ``s^2 (J' J)^-1`` that a coloured error
would make too narrow.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

NOISE_ORDER_MAX = 12  #: highest order of the disturbance model ``1 / D``
MAX_NFEV = 25  #: free-run simulations of one refinement (each start): few, the starts are good
#: a trial model is inadmissible with a pole of modulus above this or a real pole below :data:`RINGING_POLE`
MAX_POLE_MODULUS = 0.999
#: nor with a mode slower than the estimation data's length over this (in samples: modulus above
#: ``exp(-SLOWEST_MODE_FRACTION / N)``): ten time constants must fit in the data, else the free-run error
#: cannot tell a slow mode of large gain from a drifting near-cancellation or the barometer's drift (on the
#: 24 sample flights, five let poles at 0.995 take up the drift: DC gains 0.36-0.67 where the truth is 1;
#: with ten the mean |DC gain - 1| falls from 0.18 to 0.12)
SLOWEST_MODE_FRACTION = 10.0
RINGING_POLE = -0.5  #: a real pole below this oscillates at the sample rate (the loop verdict rejects it)


def simulate_free(a, b, nk: int, u: np.ndarray, y_init: np.ndarray) -> np.ndarray:
    """Free-run simulation of ``A y = B u(t - nk)`` on deviations (no output feedback), the first
    ``len(y_init)`` samples the measured ones, by ``scipy.signal.lfilter`` from the state they give."""
    from scipy.signal import lfilter, lfiltic

    m = y_init.size
    bp = np.concatenate((np.zeros(nk), b))
    ap = np.concatenate(([1.0], a))
    zi = lfiltic(bp, ap, y_init[::-1], np.concatenate((u[:m][::-1], np.zeros(bp.size)))[: bp.size])
    out = np.empty(u.size)
    out[:m] = y_init
    out[m:] = lfilter(bp, ap, u[m:], zi=zi)[0]
    return out


def admissible(a, max_modulus: float = MAX_POLE_MODULUS) -> bool:
    """``A``'s poles inside ``max_modulus`` and none real below :data:`RINGING_POLE`."""
    p = np.roots(np.concatenate(([1.0], np.asarray(a, float))))
    ringing = (np.abs(p.imag) < 1e-9) & (p.real < RINGING_POLE)
    return bool(np.all(np.abs(p) < max_modulus) and not np.any(ringing))


def max_modulus(n: int) -> float:
    """The largest pole modulus admitted on ``n`` estimation samples: :data:`MAX_POLE_MODULUS`, or less
    so that :data:`SLOWEST_MODE_FRACTION` time constants fit in the data."""
    return float(min(MAX_POLE_MODULUS, math.exp(-SLOWEST_MODE_FRACTION / max(n, 1))))


def max_lag(na: int, nb: int, nk: int) -> int:
    """The samples a free-run simulation takes measured before it runs: ``max(na, nk + nb - 1, 1)``."""
    return max(na, nk + nb - 1, 1)


class Coefficients:
    """``a`` and ``b`` of an ARX/OE estimate's ``theta = [a_1..a_na, b_1..b_nb]`` (``na`` its field)."""

    @property
    def a(self) -> np.ndarray:
        return self.theta[: self.na]

    @property
    def b(self) -> np.ndarray:
        return self.theta[self.na:]


@dataclass(frozen=True)
class OeFit(Coefficients):
    """A free-run (output-error) estimate: ``theta = (a_1..a_na, b_0..b_nb-1)`` at delay ``nk``.

    ``loss``: the mean squared free-run simulation error on the estimation data
    (samples from ``skip``, the same for every start); ``start_loss`` the start's; ``start``: the start it was refined from
    (``one-step ARX``, ``static gain`` or ``pure delay``); ``nfev``: function
    evaluations; ``cov``: the prediction-error covariance with the noise model
    ``d`` (``D = 1 + d_1 q^-1 + ...``, :func:`noise_model`).
    """

    na: int
    nb: int
    nk: int
    theta: np.ndarray
    loss: float
    start: str
    nfev: int
    cov: np.ndarray
    d: np.ndarray
    start_loss: float
    skip: int



def segments(u, y) -> list:
    """``[(u, y), ...]``: one pair of arrays, or the list of segments given (``u`` a list of ``(u, y)``,
    ``y`` None): the estimation data, each segment simulated from its own first measured samples."""
    return list(u) if y is None else [(u, y)]


def n_samples(u, y=None) -> int:
    """The samples of :func:`segments`."""
    return sum(s[0].size for s in segments(u, y))


def output_error(theta: np.ndarray, na: int, nk: int, u, y=None, skip: int = 0) -> np.ndarray:
    """``y - yhat`` from sample ``max(skip, max_lag)`` on of each of :func:`segments` (concatenated),
    ``yhat`` the free-run simulation of ``theta`` from the segment's first :func:`max_lag` measured
    samples."""
    return np.concatenate([_output_error1(theta, na, nk, uu, yy, skip) for uu, yy in segments(u, y)])


def _output_error1(theta: np.ndarray, na: int, nk: int, u: np.ndarray, y: np.ndarray, skip: int) -> np.ndarray:
    nb = theta.size - na
    m = max_lag(na, nb, nk)
    return (y - simulate_free(theta[:na], theta[na:], nk, u, y[:m]))[max(m, skip):]


def _jacobian(theta: np.ndarray, na: int, nk: int, u, y=None, skip: int = 0) -> np.ndarray:
    """``d (y - yhat) / d theta`` from sample ``max(skip, max_lag)`` on of each segment, transposed (one row
    per coefficient; the initial state's dependence left out)."""
    return np.hstack([_jacobian1(theta, na, nk, uu, yy, skip) for uu, yy in segments(u, y)])


def _jacobian1(theta: np.ndarray, na: int, nk: int, u: np.ndarray, y: np.ndarray, skip: int) -> np.ndarray:
    from scipy.signal import lfilter

    nb = theta.size - na
    m = max(max_lag(na, nb, nk), skip)
    ap = np.concatenate(([1.0], theta[:na]))
    yhat = simulate_free(theta[:na], theta[na:], nk, u, y[:m])
    wu = lfilter([1.0], ap, u)
    wy = lfilter([1.0], ap, yhat)
    n = u.size
    cols = [_shift(wy, i, n) for i in range(1, na + 1)] + [-_shift(wu, nk + j, n) for j in range(nb)]
    return np.vstack(cols)[:, m:]


def _shift(w: np.ndarray, k: int, n: int) -> np.ndarray:
    return np.concatenate((np.zeros(k), w[: n - k])) if k else w


def _refine_one(theta0: np.ndarray, na: int, nk: int, u: np.ndarray, y: np.ndarray, skip: int, max_nfev: int):
    """``(theta, loss, loss0, nfev)``: ``theta0`` refined by Levenberg-Marquardt on the free-run error from
    ``skip`` (:func:`_marquardt`), or ``theta0`` itself when that does not lower its loss ``loss0``:
    the result is never worse than the start."""
    rmax = max_modulus(n_samples(u, y))
    r0 = output_error(theta0, na, nk, u, y, skip)
    loss0 = float(r0 @ r0) / r0.size
    if max_nfev < 1 or loss0 == 0:
        return theta0, loss0, loss0, 0
    theta, loss, nfev = _marquardt(theta0, r0, (na, nk, rmax), u, y, skip, max_nfev)
    if not (math.isfinite(loss) and loss < loss0 and admissible(theta[:na], rmax)):
        return theta0, loss0, loss0, nfev
    return theta, loss, loss0, nfev


def _marquardt(theta, r, structure: tuple, u, y, skip, max_nfev):
    """Levenberg-Marquardt (Marquardt 1963: the step ``-(J'J + lam diag J'J)^-1 J' r``, ``lam`` cut by 3 on
    a step that lowers the loss, raised 4-fold on one that does not or leaves :func:`admissible`).

    On the d x d normal equations: with d <= 10 coefficients and N ~ 1e5
    samples, ``scipy.optimize.least_squares`` spends its time in an SVD of the
    N x d Jacobian at each step (20 ms here), the normal equations take 1 ms.
    ``structure``: ``(na, nk, largest pole modulus admitted)``.  Returns ``(theta, loss, nfev)``.
    """
    na, nk, rmax = structure
    loss, lam, nfev = float(r @ r) / r.size, 1e-3, 0
    while nfev < max_nfev:
        Jt = _jacobian(theta, na, nk, u, y, skip)
        H, g = Jt @ Jt.T, Jt @ r
        scale = np.maximum(np.diag(H), 1e-300)
        improved = False
        while nfev < max_nfev and not improved:
            cand = theta - np.linalg.solve(H + lam * np.diag(scale), g)
            nfev += 1
            rc = output_error(cand, na, nk, u, y, skip) if admissible(cand[:na], rmax) else None
            lc = float(rc @ rc) / rc.size if rc is not None and np.all(np.isfinite(rc)) else math.inf
            improved = lc < loss
            lam = lam / 3.0 if improved else lam * 4.0
        if not improved:
            break
        done = loss - lc <= 1e-6 * loss
        theta, r, loss = cand, rc, lc
        if done:
            break
    return theta, loss, nfev


def starts(na: int, nb: int, nk: int, theta_arx: np.ndarray | None, static: float, delay: tuple) -> list:
    """The starts of :func:`refine`: ``(label, nk, theta0)``: the one-step ARX (used when admissible), the
    static gain ``y = g u`` (``a = 0``, ``b = (g, 0, ...)`` at ``nk = 0``) and the pure delay
    ``y = g u(t - d)`` (at ``nk = d``), all of orders ``(na, nb)``: both baselines are in the family."""
    out = []
    if theta_arx is not None:
        out.append(("one-step ARX", nk, np.asarray(theta_arx, float)))
    for label, k, g in (("static gain", 0, static), ("pure delay", delay[0], delay[1])):
        th = np.zeros(na + nb)
        th[na] = g
        out.append((label, int(k), th))
    return out


def refine(na: int, nb: int, start_list: list, u, y=None, max_nfev: int = MAX_NFEV) -> OeFit:
    """The output-error estimate of orders ``(na, nb)`` of least free-run loss over ``start_list``
    (:func:`starts`) on the estimation deviations ``(u, y)`` (or the list of segments ``u``,
    :func:`segments`), with its noise model and covariance.

    Free-run simulation, not one-step prediction: the criterion is the
    simulation error (module docstring).  Never worse than a start: each
    start's refinement keeps the start when it does not lower the loss.
    """
    rmax = max_modulus(n_samples(u, y))
    start_list = [s for s in start_list if admissible(s[2][:na], rmax)]
    skip = max(max_lag(na, nb, nk) for _, nk, _ in start_list)
    best = None
    for label, nk, theta0 in start_list:
        theta, loss, loss0, nfev = _refine_one(theta0, na, nk, u, y, skip, max_nfev)
        if best is None or loss < best[1]:
            best = (theta, loss, nfev, label, nk, loss0)
    theta, loss, nfev, label, nk, loss0 = best
    vs = [_output_error1(theta, na, nk, uu, yy, skip) for uu, yy in segments(u, y)]
    d = noise_model(vs)
    cov = _covariance(theta, na, nk, segments(u, y), vs, d, skip)
    return OeFit(na, nb, nk, theta, loss, label, nfev, cov, d, loss0, skip)


def _covariance(theta, na, nk, segs, vs, d, skip) -> np.ndarray:
    """``s_e^2 (J_f' J_f)^-1`` with ``J_f``, ``e`` the Jacobian and output error filtered by ``D``
    (each segment on its own)."""
    from scipy.signal import lfilter

    dp = np.concatenate(([1.0], d))
    jf = np.hstack([lfilter(dp, [1.0], _jacobian1(theta, na, nk, uu, yy, skip), axis=1)[:, d.size:]
                    for uu, yy in segs])
    e = np.concatenate([lfilter(dp, [1.0], v)[d.size:] for v in vs])
    s2 = float(e @ e) / max(e.size - theta.size, 1)
    return s2 * np.linalg.pinv(jf @ jf.T)


def noise_model(v, order_max: int = NOISE_ORDER_MAX) -> np.ndarray:
    """``d = (d_1..d_nd)`` of the autoregression ``D(q) v = e`` of least Akaike criterion
    ``N ln V + 2 nd`` over ``nd`` in 0..``order_max`` (least squares from one lag matrix per segment of
    ``v``, an array or a list of them; all orders on the same ``N`` samples)."""
    vs = [np.asarray(x, float) for x in ([v] if isinstance(v, np.ndarray) else v)]
    mean = float(np.mean(np.concatenate(vs)))
    p = int(min(order_max, max(min(x.size for x in vs) // 10, 0)))
    if p == 0:
        return np.zeros(0)
    R, r, tt, n = np.zeros((p, p)), np.zeros(p), 0.0, 0
    for x in vs:
        x = x - mean
        z = np.column_stack([-x[p - i: x.size - i] for i in range(1, p + 1)])
        t = x[p:]
        R, r, tt, n = R + z.T @ z, r + z.T @ t, tt + float(t @ t), n + t.size
    best = (n * math.log(max(tt / n, 1e-300)), np.zeros(0))
    for k in range(1, p + 1):
        d = np.linalg.lstsq(R[:k, :k], r[:k], rcond=None)[0]
        aic = n * math.log(max((tt - float(d @ r[:k])) / n, 1e-300)) + 2 * k
        if aic < best[0]:
            best = (aic, d)
    return best[1]


def innovations(d: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``e = D(q) v`` from sample ``len(d)`` on: the one-step prediction errors of ``y = G u + v / D``,
    ``v`` the free-run output error (sample 0 of ``v`` the first simulated one)."""
    from scipy.signal import lfilter

    return lfilter(np.concatenate(([1.0], d)), [1.0], v)[d.size:]


__all__ = ["OeFit", "refine", "starts", "segments", "n_samples", "simulate_free", "output_error", "noise_model",
           "innovations",
           "admissible", "max_lag", "NOISE_ORDER_MAX", "MAX_NFEV"]
