"""The vertical loops a flight log carries, each identified on its own with its own verdict.

Three loops (:data:`LOOPS`), each with the channel pairs the firmware logs
for it, first present wins:

- ``position``: ``CTUN.DAlt -> CTUN.Alt``, or ``PSCD.TPD -> PSCD.PD``;
- ``velocity``: ``CTUN.DCRt -> CTUN.CRt``, or ``PSCD.DVD -> PSCD.VD``;
- ``thrust``: ``CTUN.ThO`` (or ``RATE.AOut``; ``CTUN.ThrOut`` on ArduCopter 3.3 and older) minus the hover thrust
  (``CTUN.ThH`` where logged, else the estimation mean) -> the upward
  acceleration (``-IMU.AccZ`` at its own rate, or ``-PSCD.AD``; a log with
  neither gives the climb rate as an integrating plant, fitted as its
  derivative ``d CRt / dt``, i.e. ``(1 - q^-1) CRt``).

Both channels go onto the grid of the slower one (the highest rate at which
both are measured); the faster one is low-passed first, zero phase
(``scipy.signal.butter`` + ``filtfilt`` at 0.8 of the new Nyquist
frequency), then interpolated, so nothing aliases.

Estimation is on the first two thirds of the airborne stretch (or the
whole of it when another flight validates), less each load release's
transient (1 s before to 10 s after, as :mod:`logtool.sysid.data`: a step of
the disturbance no command explains), the runs between them separate
segments each simulated from its own first samples; validation on the rest
(or the other flight).  Deviations from the estimation means ``u0``, ``y0`` (stored:
nothing is re-estimated on validation data).

Two estimates, kept apart and labelled (``criterion``):

1. **one-step prediction** (equation error, :func:`fit_arx`, :func:`select`):
   the delay ``nk`` scanned over 0..:data:`MAX_DELAY_S` and the orders
   chosen from the small grid :data:`ORDERS` (as MATLAB's ``selstruc`` /
   ``arxstruc``), each candidate a least-squares ARX, the winner the one of
   least Akaike criterion of its *free-run* error on the estimation data
   (:func:`sim_aic`);
2. **free-run simulation** (output error, :func:`refined`,
   :mod:`logtool.sysid.oe`): that structure refined to minimise the
   simulation error on the estimation data, from the one-step estimate, the
   static gain and the pure delay (both baselines are models of the family),
   so that the model reported, written (``a``, ``b``, ``nk``) and replayed is
   never worse than the static model on the estimation data
   (``fit_estimation_pct >= fit_static_estimation_pct``); the one-step
   estimate is kept in ``one_step_*``.

The disturbance is coloured (the sample flights: barometer noise through
the estimator's second-order low-pass, its 30-s drift and the gusts; the
real ones: the EKF's fused estimate), which is why the one-step ARX's
residuals failed the whiteness test at every order of the grid: it is
not of equation-error form.  Rather than raise the ARX order until the
residuals whiten (an ARX(8,8) or (10,10) that takes in the noise's colour
and whose poles mean nothing), the model gets a noise model of its own, the
Box-Jenkins form ``y = G u + e / D`` with ``C = 1``: ``G`` the refined model,
``1 / D`` the autoregression of its output error (order by AIC up to
:data:`logtool.sysid.oe.NOISE_ORDER_MAX`, ``noise_d`` in the file).  The
residual tests judge its one-step prediction errors, the innovations
``e = D (y - G u)`` on the validation data (MATLAB's ``resid`` on a
Box-Jenkins model): whiteness the noise model, the input cross-correlation
``G``.  The band is MATLAB's rule, any lag from 1 to :data:`LAGS` outside,
with the band simultaneous over the lags tested (Sidak, 99 % joint:
``+-3.54 / sqrt(N)`` for 25 lags, :mod:`logtool.sysid.residual_tests`), so
that white residuals pass 99 % of the time; whiteness also needs the
Ljung-Box p-value at 0.01 or more (:func:`residuals_white`), which sees a
colour spread thinly over many lags that no one lag shows.

95 % intervals come from the refined model's prediction-error covariance
(the Jacobian prewhitened by ``D``, :mod:`logtool.sysid.oe`) by the delta
method (DC gain, t63, numerically differentiated) and, for the delay, from
the likelihood ratio over the one-step scan (every ``nk`` with
``N ln(V_nk / V_best) < 3.84``, widened to the refined model's ``nk`` when
its start moved it).  Two baselines fitted on the same estimation data: the
static gain ``y = g u + c`` and the pure delay ``y = g u(t - d) + c`` (``d``
scanned); the margin is the fraction of the baseline's validation error the
model removes.  The coherence (Welch, :func:`welch_spectra`) gives the band
where it exceeds 0.6; the model's gain and phase are compared with the
empirical transfer function (``csd / welch``) inside it.  The verdict is
:func:`loop_verdict`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import ChannelError
from . import oe as _oe
from .residual_tests import independence, whiteness
from .cpu import one_blas_thread

POSITION, VELOCITY, THRUST = "position", "velocity", "thrust"
#: each loop: its name and the (input, output) field pairs tried, first present wins
LOOPS = (
    (POSITION, (("CTUN.DAlt", "CTUN.Alt"), ("PSCD.TPD", "PSCD.PD"))),
    (VELOCITY, (("CTUN.DCRt", "CTUN.CRt"), ("PSCD.DVD", "PSCD.VD"))),
    (THRUST, (("CTUN.ThO", "-IMU.AccZ"), ("CTUN.ThO", "-PSCD.AD"), ("RATE.AOut", "-IMU.AccZ"),
              ("RATE.AOut", "-PSCD.AD"), ("CTUN.ThO", "d/dt CTUN.CRt"),
              # ArduCopter 3.3 and older name the throttle out ThrOut (0..1, as ThO)
              ("CTUN.ThrOut", "-IMU.AccZ"), ("CTUN.ThrOut", "d/dt CTUN.CRt"))),
)
#: the command's standard deviation below which a loop is not excited, in the input's unit
MIN_COMMAND_STD = {POSITION: 0.1, VELOCITY: 0.05, THRUST: 0.005}
UNITS = {POSITION: "m", VELOCITY: "m/s", THRUST: "(throttle 0..1)"}
MIN_AIRBORNE_S = 20.0  #: shortest airborne stretch identified
COHERENCE_MIN = 0.6  #: the coherent band: where the coherence exceeds this
MARGIN_MIN = 0.2  #: fraction of a baseline's validation error a model must remove to be accepted
TRACKS_FIT_PCT = 90.0  #: a baseline fitting this well, not beaten by MARGIN_MIN: the output tracks
FIT_MIN_PCT = 50.0  #: validation fit below this: caution
ORDERS = ((1, 1), (2, 1), (2, 2), (3, 2))  #: the (na, nb) grid
SIM_CANDIDATES = 3  #: delays per order whose free-run criterion is computed (those of least one-step loss)
MAX_DELAY_S = 0.6  #: the delay scan's reach
LAGS = 25  #: residual test lags
LJUNG_BOX_MIN_P = 0.01  #: innovations with a Ljung-Box p-value below this are not white (a 99 % test)
MIN_SEGMENT = 100  #: shortest run of estimation data between cuts that is used (samples)
LR_95 = 3.841458820694124  #: chi-square(1) 95 % quantile (delay interval)


# ---------------------------------------------------------------------- signals
def _series(log, spec: str):
    """``(t, v, unit)`` of a field spec: ``MSG.F``, ``-MSG.F`` (negated), ``d/dt MSG.F`` (differentiated)."""
    from .. import channels as _channels

    neg, deriv = spec.startswith("-"), spec.startswith("d/dt ")
    name = spec[1:] if neg else spec[5:] if deriv else spec
    ch = _channels.field(log, name)
    ok = np.isfinite(ch.t_s) & np.isfinite(ch.values)
    t, v = ch.t_s[ok], ch.values[ok]
    if t.size < 10:
        raise ChannelError(f"{name}: {t.size} finite samples")
    if deriv:
        v = np.gradient(v, t)
    return t, (-v if neg else v), ch.unit


def _dt(t: np.ndarray) -> float:
    return float(np.median(np.diff(t)))


def _onto(t: np.ndarray, v: np.ndarray, grid: np.ndarray, ts: float) -> np.ndarray:
    """``v`` on ``grid``: zero-phase low-passed below the grid's Nyquist frequency when faster, then interpolated."""
    from scipy.signal import butter, filtfilt

    dt = _dt(t)
    if ts > 1.5 * dt and v.size > 30:
        b, a = butter(4, 0.8 * (0.5 / ts) / (0.5 / dt))
        v = filtfilt(b, a, v)
    return np.interp(grid, t, v)


@dataclass(frozen=True)
class LoopData:
    """One loop's signals on one grid: ``t``, ``u``, ``y`` over an airborne window."""

    loop: str
    input: str
    output: str
    ts: float
    t: np.ndarray
    u: np.ndarray
    y: np.ndarray
    hover: float | None = None


def loop_data(log, loop: str, pairs, window: tuple) -> LoopData:
    """The first pair of ``pairs`` the log has, on the grid of its slower channel over ``window``.

    Raises :class:`ChannelError` naming every field tried when none is there.
    """
    tried = []
    for inp, out in pairs:
        try:
            tu, u, _ = _series(log, inp)
            ty, y, _ = _series(log, out)
        except ChannelError as exc:
            tried.append(f"{inp} -> {out} ({str(exc).split(';')[0]})")
            continue
        ts = round(max(_dt(tu), _dt(ty)), 6)
        a, b = max(window[0], tu[0], ty[0]), min(window[1], tu[-1], ty[-1])
        grid = np.arange(a, b, ts)
        if grid.size < 10:
            tried.append(f"{inp} -> {out} (no samples in the airborne window)")
            continue
        uu = _onto(tu, u, grid, ts)
        hover = None
        if loop == THRUST:
            hover = _hover(log, grid)
            if hover is not None:
                uu = uu - hover
        return LoopData(loop, inp, out, ts, grid, uu, _onto(ty, y, grid, ts),
                        None if hover is None else float(np.mean(hover)))
    raise ChannelError("the log has none of " + "; ".join(tried))


def _hover(log, grid):
    """``CTUN.ThH`` on ``grid`` where logged and positive, else None (the estimation mean is removed)."""
    try:
        t, v, _ = _series(log, "CTUN.ThH")
    except ChannelError:
        return None
    return None if np.nanmax(v) <= 0 else np.interp(grid, t, v)


# ---------------------------------------------------------------------- estimation
def _regressors(u: np.ndarray, y: np.ndarray, na: int, nb: int, nk: int):
    """``Phi``, target for ``y(t) + a1 y(t-1) + ... = b1 u(t-nk) + ...``, t from the largest lag."""
    m = max(na, nk + nb - 1, 1)
    n = y.size
    cols = [-y[m - i: n - i] for i in range(1, na + 1)]
    cols += [u[m - nk - j: n - nk - j] for j in range(nb)]
    return np.column_stack(cols), y[m:], m


@dataclass
class Arx(_oe.Coefficients):
    """An ARX-structure fit on deviations: orders, coefficients, their covariance, loss.

    ``criterion`` says which error ``loss`` (mean square) is of: ``one-step prediction`` (the
    least-squares equation-error fit, :func:`fit_arx`, the scan) or ``free-run simulation`` (the
    output-error refinement, :func:`refined`).
    """

    na: int
    nb: int
    nk: int
    theta: np.ndarray
    cov: np.ndarray
    loss: float
    n: int
    criterion: str = "one-step prediction"

    @property
    def aic(self) -> float:
        return self.n * math.log(max(self.loss, 1e-300)) + 2 * self.theta.size


def fit_arx(u: np.ndarray, y: np.ndarray, na: int, nb: int, nk: int) -> Arx:
    """One-step prediction (equation error): least squares with its covariance ``s^2 (Phi' Phi)^-1``
    (``s^2`` the residual variance)."""
    phi, target, _ = _regressors(u, y, na, nb, nk)
    theta, *_ = np.linalg.lstsq(phi, target, rcond=None)
    e = target - phi @ theta
    n, d = phi.shape
    s2 = float(e @ e) / max(n - d, 1)
    cov = s2 * np.linalg.pinv(phi.T @ phi)
    return Arx(na, nb, nk, theta, cov, float(e @ e) / n, n)


class _Gram:
    """The normal equations of every ARX of the scan from one regressor matrix per segment (all lags, one
    start), summed over the segments (:func:`logtool.sysid.oe.segments`): each candidate is a sub-block,
    solved in O(d^3) instead of a least-squares problem of N rows."""

    def __init__(self, segs: list, na_max: int, lag_u_max: int) -> None:
        m = max(na_max, lag_u_max, 1)
        d = na_max + lag_u_max + 1
        self.na_max, self.R, self.r, self.tt, self.n = na_max, np.zeros((d, d)), np.zeros(d), 0.0, 0
        for u, y in segs:
            n = y.size
            if n <= m:
                continue
            z = np.column_stack([-y[m - i: n - i] for i in range(1, na_max + 1)]
                                + [u[m - j: n - j] for j in range(lag_u_max + 1)])
            t = y[m:]
            self.R, self.r = self.R + z.T @ z, self.r + z.T @ t
            self.tt, self.n = self.tt + float(t @ t), self.n + t.size

    def fit(self, na: int, nb: int, nk: int) -> Arx:
        idx = list(range(na)) + [self.na_max + nk + j for j in range(nb)]
        R = self.R[np.ix_(idx, idx)]
        r = self.r[idx]
        inv = np.linalg.pinv(R)
        theta = inv @ r
        loss = max((self.tt - 2 * float(theta @ r) + float(theta @ R @ theta)) / self.n, 0.0)
        s2 = loss * self.n / max(self.n - len(idx), 1)
        return Arx(na, nb, nk, theta, s2 * inv, loss, self.n)


def sim_aic(f: Arx, u, y=None) -> float:
    """Akaike's criterion of ``f``'s free-run simulation error on ``(u, y)`` (or the segments ``u``, each
    simulated from its own first samples, :func:`logtool.sysid.oe.output_error`): ``N ln V_sim + 2 d``, the
    estimation data's own test of the model the replay uses; inf when the output-error refinement would
    not admit ``f`` as its start (:func:`logtool.sysid.oe.admissible`: unstable, a mode too slow for
    the data, or a real pole below -0.5, which the verdict rejects)."""
    if not _oe.admissible(f.a, _oe.max_modulus(_oe.n_samples(u, y))):
        return math.inf
    e = _oe.output_error(f.theta, f.na, f.nk, u, y)
    return e.size * math.log(max(float(e @ e) / e.size, 1e-300)) + 2 * f.theta.size


def select(u, y, ts: float) -> tuple[Arx, tuple]:
    """The (na, nb, nk) over :data:`ORDERS` and ``nk`` in 0..MAX_DELAY_S of smallest :func:`sim_aic`
    on the estimation data (``(u, y)``, or the list of segments ``u`` with ``y`` None; the one-step AIC
    when none is admitted), and the delay's 95 % likelihood-ratio interval in samples (one-step losses
    of that order's scan)."""
    kmax = max(1, min(int(round(MAX_DELAY_S / ts)), 15))
    segs = _oe.segments(u, y)
    gram = _Gram(segs, max(na for na, _ in ORDERS), kmax + max(nb for _, nb in ORDERS) - 1)
    fits = [gram.fit(na, nb, nk) for na, nb in ORDERS for nk in range(kmax + 1)]
    # the free-run criterion for the SIM_CANDIDATES delays of least one-step loss of each order
    short = [f for na, nb in ORDERS
             for f in sorted((g for g in fits if (g.na, g.nb) == (na, nb)), key=lambda g: g.loss)[:SIM_CANDIDATES]]
    crit = [sim_aic(f, segs) for f in short]
    best = short[int(np.argmin(crit))] if np.isfinite(min(crit)) else min(fits, key=lambda f: f.aic)
    same = [f for f in fits if (f.na, f.nb) == (best.na, best.nb)]
    ok = [f.nk for f in same if f.n * math.log(f.loss / best.loss) < LR_95] if best.loss > 0 else [best.nk]
    return best, (min(ok), max(ok))


def simulate(a, b, nk: int, u: np.ndarray, y_init: np.ndarray) -> np.ndarray:
    """Free-run output of ``A y = B u(t - nk)`` on deviations, the first ``len(y_init)`` samples measured."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    na, m = a.size, y_init.size
    y = np.zeros(u.size)
    y[:m] = y_init
    ub = np.concatenate((np.zeros(nk + b.size), u))
    for t in range(m, u.size):
        acc = 0.0
        for i in range(na):
            acc -= a[i] * y[t - 1 - i]
        for j in range(b.size):
            acc += b[j] * ub[t + b.size - j]  # u(t - nk - j)
        y[t] = acc
    return y


_simulate_fast = _oe.simulate_free  # free-run simulation from the measured first samples


def fit_pct(y: np.ndarray, yhat: np.ndarray) -> float:
    """MATLAB ``compare``: ``100 (1 - |y - yhat| / |y - mean y|)``."""
    den = float(np.linalg.norm(y - np.mean(y)))
    return math.nan if den == 0 else 100.0 * (1.0 - float(np.linalg.norm(y - yhat)) / den)


def dc_gain(a, b) -> float:
    s = 1.0 + float(np.sum(a))
    return math.nan if abs(s) < 1e-12 else float(np.sum(b)) / s


def t63(a, b, nk: int, ts: float, horizon: int = 3000) -> float:
    """Time (s) the unit step response first reaches 63.2 % of its final value (linear interpolation)."""
    g = dc_gain(a, b)
    if not math.isfinite(g) or g == 0 or np.any(np.abs(np.roots(np.concatenate(([1.0], a)))) >= 1):
        return math.nan
    s = _simulate_fast(a, b, nk, np.ones(horizon), np.zeros(0)) / g
    k = int(np.argmax(s >= 0.632))
    if s[k] < 0.632:
        return math.nan
    if k == 0:
        return 0.0
    frac = (0.632 - s[k - 1]) / (s[k] - s[k - 1])
    return float((k - 1 + frac) * ts)  # sample k is k ts after the step


def intervals(f: Arx, ts: float) -> dict:
    """95 % intervals of ``f``'s DC gain and t63 (s) by the delta method on its covariance
    (:func:`_delta_ci`; None where the value is not finite)."""
    na = f.na
    return {"dc_gain_ci95": _delta_ci(lambda th: dc_gain(th[:na], th[na:]), f.theta, f.cov),
            "t63_ci95_s": _delta_ci(lambda th: t63(th[:na], th[na:], f.nk, ts), f.theta, f.cov)}


def _delta_ci(fun, theta: np.ndarray, cov: np.ndarray) -> tuple:
    """95 % interval of ``fun(theta)`` by the delta method (central differences)."""
    v = fun(theta)
    if not math.isfinite(v):
        return None
    grad = np.zeros(theta.size)
    for i in range(theta.size):
        h = 1e-6 * max(1.0, abs(theta[i]))
        tp, tm = theta.copy(), theta.copy()
        tp[i] += h
        tm[i] -= h
        fp, fm = fun(tp), fun(tm)
        if not (math.isfinite(fp) and math.isfinite(fm)):
            return None
        grad[i] = (fp - fm) / (2 * h)
    sd = math.sqrt(max(float(grad @ cov @ grad), 0.0))
    return (v - 1.959963984540054 * sd, v + 1.959963984540054 * sd)


# ---------------------------------------------------------------------- baselines, frequency
def _lagged(u, y, nk: int) -> tuple[np.ndarray, np.ndarray]:
    """``(u(t - nk), y(t))`` over ``(u, y)`` or within each of the segments ``u`` (``y`` None)."""
    segs = [s for s in _oe.segments(u, y) if s[0].size > nk]
    return (np.concatenate([uu[: uu.size - nk] for uu, _ in segs]), np.concatenate([yy[nk:] for _, yy in segs]))


def static_gain(u, y, nk: int = 0) -> tuple[float, float]:
    """``y(t) = g u(t - nk) + c`` by least squares over ``(u, y)`` or the segments ``u`` (``y`` None):
    ``(g, c)`` (the normal equations' closed form, ``g = cov(u, y) / var(u)``, ``c = mean y - g mean u``;
    ``g = 0`` for a constant ``u``)."""
    uu, yy = _lagged(u, y, nk)
    du = uu - np.mean(uu)
    den = float(du @ du)
    g = float(du @ (yy - np.mean(yy))) / den if den > 0 else 0.0
    return g, float(np.mean(yy) - g * np.mean(uu))


def delay_baseline(u, y, ts: float) -> tuple[int, float, float]:
    """The pure delay ``y = g u(t - d) + c`` of least error over ``d`` in 0..MAX_DELAY_S (over ``(u, y)`` or
    the segments ``u``, ``y`` None): ``(d, g, c)``."""
    best = None
    for d in range(0, max(1, int(round(MAX_DELAY_S / ts))) + 1):
        g, c = static_gain(u, y, d)
        uu, yy = _lagged(u, y, d)
        e = yy - g * uu - c
        v = float(e @ e) / e.size
        if best is None or v < best[0]:
            best = (v, d, g, c)
    return best[1], best[2], best[3]


def shifted(u: np.ndarray, d: int) -> np.ndarray:
    """``u(t - d)``, the first ``d`` samples held at ``u(0)``."""
    return np.concatenate((np.full(d, u[0]), u[: u.size - d])) if d else u


def coherent_band(u: np.ndarray, y: np.ndarray, ts: float):
    """Welch coherence and ETFE: ``(band [f_lo, f_hi] or None, f, coherence, etfe)``.

    The band is the widest run of frequency bins above f = 0 where the
    coherence exceeds :data:`COHERENCE_MIN`.  The spectra are
    :func:`welch_spectra`'s (``scipy.signal.coherence`` and ``csd / welch``'s values).
    """
    nper = int(min(256, max(16, u.size // 8)))
    f, puu, pyy, puy = welch_spectra(u, y, nper, 1.0 / ts)
    den = puu * pyy
    c = np.where(den > 0, np.abs(puy) ** 2 / np.where(den > 0, den, 1.0), 0.0)  # scipy.signal.coherence
    etfe = puy / np.where(puu > 0, puu, np.nan)
    good = (c > COHERENCE_MIN) & (f > 0)
    best, start = None, None
    for i, g in enumerate(np.append(good, False)):
        if g and start is None:
            start = i
        elif not g and start is not None:
            if best is None or i - start > best[1] - best[0]:
                best = (start, i)
            start = None
    band = None if best is None else (float(f[best[0]]), float(f[best[1] - 1]))
    return band, f, c, etfe


def welch_spectra(u: np.ndarray, y: np.ndarray, nper: int, fs: float):
    """``(f, Puu, Pyy, Puy)``: the Welch spectra of ``scipy.signal.welch`` / ``csd`` (Hann window of
    ``nper``, half overlap, each segment's mean removed, segments averaged, one-sided density), from one
    FFT of all segments at once: ``scipy.signal``'s short-time FFT takes one FFT call per segment, 1.4 s
    for the three spectra of the three loops of a one-hour flight where this takes 0.03 s."""
    from numpy.lib.stride_tricks import sliding_window_view
    from scipy.signal import get_window

    step = nper - nper // 2
    win = get_window("hann", nper)

    def frames(x):
        s = sliding_window_view(np.asarray(x, float), nper)[::step]
        return np.fft.rfft((s - s.mean(axis=1, keepdims=True)) * win, axis=1)

    U, Y = frames(u), frames(y)
    scale = np.full(nper // 2 + 1, 2.0 / (fs * float(win @ win)))
    scale[0] /= 2.0
    if nper % 2 == 0:
        scale[-1] /= 2.0
    f = np.fft.rfftfreq(nper, 1.0 / fs)
    puu = scale * np.mean(np.abs(U) ** 2, axis=0)
    pyy = scale * np.mean(np.abs(Y) ** 2, axis=0)
    puy = scale * np.mean(np.conj(U) * Y, axis=0)
    return f, puu, pyy, puy


def model_response(a, b, nk: int, f: np.ndarray, ts: float) -> np.ndarray:
    """``B(e^{-jw}) e^{-jw nk} / A(e^{-jw})`` at frequencies ``f`` (Hz)."""
    z = np.exp(-1j * 2 * np.pi * f * ts)
    num = sum(bj * z ** (nk + j) for j, bj in enumerate(b))
    den = 1 + sum(ai * z ** (i + 1) for i, ai in enumerate(a))
    return num / den


# ---------------------------------------------------------------------- one loop
@dataclass
class LoopResult:
    """One loop's identification: every key of the model file's loop section (:meth:`to_dict`)."""

    loop: str
    input: str
    output: str
    ts_s: float | None
    verdict: str
    verdict_reasons: list
    values: dict = field(default_factory=dict)

    def to_dict(self) -> dict:
        return {"loop": self.loop, "input": self.input, "output": self.output, "ts_s": self.ts_s,
                "verdict": self.verdict, "verdict_reasons": list(self.verdict_reasons), **self.values}


def refused(loop: str, inp: str, out: str, ts, reason: str, values: dict | None = None) -> LoopResult:
    """A loop that could not be identified, and its physical cause (``values``: its numbers, e.g. ``command_std``)."""
    return LoopResult(loop, inp, out, ts, "refused", [reason], dict(values or {}))


def _split(d: LoopData, val: LoopData | None, cuts=()):
    """``(estimation segments, (u, y) of validation, where)``: the estimation data (the first two thirds,
    or the whole flight when ``val`` validates) less the intervals ``cuts`` (s), as the list of its runs
    of at least :data:`MIN_SEGMENT` samples (the whole of it when no run is that long)."""
    if val is not None:
        k, v, where = d.t.size, (val.u, val.y), "the other flight"
    else:
        k = int(d.t.size * 2 / 3)
        v, where = (d.u[k:], d.y[k:]), "last third"
    keep = np.ones(k, bool)
    for a, b in cuts:
        keep &= ~((d.t[:k] >= a) & (d.t[:k] <= b))
    idx = np.flatnonzero(keep)
    runs = [r for r in np.split(idx, np.flatnonzero(np.diff(idx) > 1) + 1) if r.size >= MIN_SEGMENT]
    if not runs:
        runs = [np.arange(k)]
    return [(d.u[r], d.y[r]) for r in runs], v, where


def identify_loop(d: LoopData, val: LoopData | None = None, cuts=()) -> LoopResult:
    """Identify one loop (module docstring): the estimate, baselines, band, intervals and verdict.

    ``cuts``: intervals ``(t0, t1)`` (s) left out of the estimation data (a load release's transient:
    a step of the disturbance no command explains); the runs between them are estimated as separate
    segments, each simulated from its own first samples.

    On one BLAS thread (:func:`logtool.sysid.cpu.one_blas_thread`).
    """
    with one_blas_thread():
        return _identify_loop(d, val, cuts)


def _identify_loop(d: LoopData, val: LoopData | None, cuts) -> LoopResult:
    segs, (uv, yv), where = _split(d, val, cuts)
    ue, ye = np.concatenate([s[0] for s in segs]), np.concatenate([s[1] for s in segs])
    unit = UNITS[d.loop]
    dur = d.t[-1] - d.t[0]
    cstd = float(np.std(ue))
    if cstd < MIN_COMMAND_STD[d.loop]:
        win = excited_window(d) if val is None else None
        part = "" if val is not None else f"its {ue.size * d.ts:.0f}-s estimation part, of "
        fix = (f"identify over {win[0]:.1f}-{win[1]:.1f} s, where it moves (`t_from` {win[0]:.2f} `t_to` "
               f"{win[1]:.2f})" if win else "fly steps of the command (in AltHold, climb and descend by 1-2 m "
               "every 10 s) for at least 60 s")
        return refused(d.loop, d.input, d.output, d.ts,
                       f"the command {d.input} moves too little to excite the {d.loop} loop: std {cstd:.3g} {unit} "
                       f"< {MIN_COMMAND_STD[d.loop]:g} {unit} over {part}{dur:.0f} s airborne; remedy: {fix}",
                       {"command_std": cstd, "airborne_s": float(dur),
                        "excited_window_s": None if win is None else list(win[:2]),
                        "excited_command_std": None if win is None else win[2]})
    u0, y0 = float(np.mean(ue)), float(np.mean(ye))
    dev = [(u - u0, y - y0) for u, y in segs]
    arx, (k_lo, k_hi) = select(dev, None, d.ts)
    base = {"static": static_gain(segs, None), "delay": delay_baseline(segs, None, d.ts)}
    best, fit = refined(arx, dev, None, base)
    vals = _scores(d, (arx, best, fit), segs, (uv, yv), u0, y0, base)
    vals.update({"delay_ci95_s": [min(k_lo, best.nk) * d.ts, max(k_hi, best.nk) * d.ts], "validation_on": where,
                 "command_std": cstd, "airborne_s": float(dur)})
    # the flight's own data (a validation flight is not joined to it: a step at the seam is no excitation)
    band, f, coh, etfe = coherent_band(d.u - u0, d.y - y0, d.ts)
    vals["coherent_band_hz"] = None if band is None else list(band)
    vals.update(_band_errors(best, f, coh, etfe, d.ts))
    verdict, reasons = loop_verdict(d.loop, vals, unit)
    return LoopResult(d.loop, d.input, d.output, d.ts, verdict, reasons, vals)


#: the shortest stretch :func:`excited_window` proposes, and the step of its ends
EXCITED_MIN_S, EXCITED_STEP_S = 60.0, 5.0


def excited_window(d: LoopData) -> tuple | None:
    """``(t_from, t_to, std)``: the longest stretch of ``d`` (at least :data:`EXCITED_MIN_S`, ends on a
    :data:`EXCITED_STEP_S` grid) whose estimation part (its first two thirds, as :func:`_split`) has the
    command's standard deviation ``std`` at least 1.2 x :data:`MIN_COMMAND_STD` and whose validation part
    (the last third) at least half of it; None when no stretch has (the flight does not excite the loop).

    The remedy of a loop refused for too little command movement over the whole stretch, when the
    command does move in a part of it (an altitude hold with the steps at its end): identified over
    that stretch, its command is no longer too still (the margin 1.2 covers the grid's rounding)."""
    n, need = d.t.size, 1.2 * MIN_COMMAND_STD[d.loop]
    if n < 3 or (d.t[-1] - d.t[0]) < EXCITED_MIN_S:
        return None
    c1 = np.concatenate(([0.0], np.cumsum(d.u)))
    c2 = np.concatenate(([0.0], np.cumsum(d.u * d.u)))

    def std(i: int, j: int) -> float:  # of u[i:j]
        m = (c1[j] - c1[i]) / (j - i)
        return math.sqrt(max((c2[j] - c2[i]) / (j - i) - m * m, 0.0))

    ends = np.unique(np.searchsorted(d.t, np.arange(d.t[0], d.t[-1], EXCITED_STEP_S)).tolist() + [n])
    best = None
    for i in ends[:-1]:
        for j in ends[ends > i]:
            if d.t[j - 1] - d.t[i] < EXCITED_MIN_S - d.ts or (best and j - i <= best[1] - best[0]):
                continue
            k = i + int((j - i) * 2 / 3)
            s_est = std(i, k)
            if s_est >= need and std(k, j) >= need / 2:
                best = (int(i), int(j), s_est)
    if best is None:
        return None
    i, j, s_est = best
    # t_to past the last sample taken by half a sample: the stretch's grid ends on it
    return float(d.t[i]), float(d.t[j - 1] + d.ts / 2), float(s_est)


def refined(arx: Arx, u, y, base: dict) -> tuple[Arx, _oe.OeFit]:
    """The free-run (output-error) refinement of the scan's one-step estimate ``arx`` on the
    estimation deviations ``(u, y)`` (or the segments ``u``, ``y`` None; :func:`logtool.sysid.oe.refine`),
    started from ``arx``, the
    static gain and the pure delay of ``base`` (both in the family: never worse than the static
    model on the estimation data), as an :class:`Arx` of criterion ``free-run simulation`` with the
    prediction-error covariance, and the :class:`~logtool.sysid.oe.OeFit`."""
    g = base["static"][0]
    dd, gd, _ = base["delay"]
    fit = _oe.refine(arx.na, arx.nb, _oe.starts(arx.na, arx.nb, arx.nk, arx.theta, g, (dd, gd)), u, y)
    n = sum(max(s[0].size - fit.skip, 0) for s in _oe.segments(u, y))
    return Arx(fit.na, fit.nb, fit.nk, fit.theta, fit.cov, fit.loss, n, "free-run simulation"), fit


def _band_errors(best: Arx, f, coh, etfe, ts) -> dict:
    inside = (coh > COHERENCE_MIN) & (f > 0) & np.isfinite(etfe)
    if not np.any(inside):
        return {"band_gain_error_db": None, "band_phase_error_deg": None}
    g = model_response(best.a, best.b, best.nk, f[inside], ts)
    ratio = g / etfe[inside]
    return {"band_gain_error_db": float(np.max(np.abs(20 * np.log10(np.abs(ratio))))),
            "band_phase_error_deg": float(np.max(np.abs(np.degrees(np.angle(ratio)))))}


def _fits(best: Arx, segs: list, u0: float, y0: float, base: dict, skip: int) -> dict:
    """Free-run fits on the segments ``[(u, y), ...]``, each from its sample ``skip`` on, all scored
    together: the model's (each segment simulated from its first ``max_lag`` measured samples) and
    both baselines', the errors' norms and the free-run output error."""
    m = _oe.max_lag(best.na, best.nb, best.nk)
    (gs, cs), (dd, gd, cd) = base["static"], base["delay"]
    parts = []
    for u, y in segs:
        ysim = _simulate_fast(best.a, best.b, best.nk, u - u0, y[:m] - y0) + y0
        parts.append([x[skip:] for x in (y, ysim, gs * u + cs, gd * shifted(u, dd) + cd)])
    y, ysim, ystat, ydel = (np.concatenate([p[i] for p in parts]) for i in range(4))
    out = {"fit": fit_pct(y, ysim), "fit_s": fit_pct(y, ystat), "fit_d": fit_pct(y, ydel)}
    for key, yh in (("err", ysim), ("e_s", ystat), ("e_d", ydel)):
        out[key] = float(np.linalg.norm(y - yh))
    out["v"] = y - ysim
    return out


def _residual_tests(best: Arx, d: np.ndarray, v: np.ndarray, u: np.ndarray, skip: int) -> dict:
    """MATLAB ``resid`` on the whole model ``y = G u + e / D``: its one-step prediction errors, the
    innovations ``e = D (y - G u)`` of the free-run output error ``v`` (from ``skip``), white, and
    uncorrelated with the input ``u(t - nk)`` (deviations) at lags 0..:data:`LAGS`."""
    e = _oe.innovations(d, v)
    lead = skip + d.size - best.nk  # >= 0: skip >= nk + nb - 1
    ul = u[lead: lead + e.size]
    (white, white_ok), indep = residuals_white(e), independence(ul, e, LAGS)
    return {"whiteness_max_abs": white.max_abs, "whiteness_bound": white.bound, "whiteness_pass": white_ok,
            "ljung_box_p": white.p_value, "cross_correlation_max_abs": indep.max_abs,
            "cross_correlation_pass": indep.passed}


def residuals_white(e: np.ndarray) -> tuple:
    """``(whiteness test, white)``: ``e`` is white when every autocorrelation at lags 1..:data:`LAGS` is
    inside the simultaneous 99 % band (MATLAB ``resid``'s any-lag rule) and the Ljung-Box p-value is at
    least :data:`LJUNG_BOX_MIN_P`: the portmanteau catches a colour spread thinly over many lags
    (a slow drift left in the residual) that no single lag shows."""
    white = whiteness(e, LAGS)
    return white, bool(white.passed and white.p_value is not None and white.p_value >= LJUNG_BOX_MIN_P)


def _scores(d: LoopData, models: tuple, est, val, u0: float, y0: float, base: dict) -> dict:
    """Fits of the model and both baselines on validation (and on the estimation segments ``est``),
    residual tests, intervals: the loop's numbers, with every offset and both data sets the fits are
    rebuilt from (the estimation segments concatenated, with their lengths).  ``models``:
    the scan's one-step ARX, the refined :class:`Arx` and its :class:`~logtool.sysid.oe.OeFit`."""
    arx, best, oefit = models
    (uv, yv) = val
    ue, ye = np.concatenate([s[0] for s in est]), np.concatenate([s[1] for s in est])
    ts = d.ts
    (gs, cs), (dd, gd, cd) = base["static"], base["delay"]
    skip = max(_oe.max_lag(best.na, best.nb, best.nk), dd)
    fv = _fits(best, [(uv, yv)], u0, y0, base, skip)
    fe = _fits(best, est, u0, y0, base, max(skip, oefit.skip))
    poles = np.roots(np.concatenate(([1.0], best.a)))
    sd = np.sqrt(np.maximum(np.diag(best.cov), 0.0))
    gain, t = dc_gain(best.a, best.b), t63(best.a, best.b, best.nk, ts)
    ci = intervals(best, ts)
    ci_g, ci_t = ci["dc_gain_ci95"], ci["t63_ci95_s"]
    track = yv[skip:] - shifted(uv, dd)[skip:] if d.loop != THRUST else yv[skip:] - (gd * shifted(uv, dd) + cd)[skip:]
    e_s, e_d, err = fv["e_s"], fv["e_d"], fv["err"]
    return {
        "na": best.na, "nb": best.nb, "nk": best.nk, "a": best.a.tolist(), "b": best.b.tolist(),
        "criterion": best.criterion, "refined_from": oefit.start, "refinement_nfev": oefit.nfev,
        "one_step_nk": arx.nk, "one_step_a": arx.a.tolist(), "one_step_b": arx.b.tolist(),
        "noise_d": oefit.d.tolist(),
        "coefficient_ci95": [[float(x - 1.96 * s), float(x + 1.96 * s)] for x, s in zip(best.theta, sd)],
        "u_offset": u0, "y_offset": y0, "hover_thrust": d.hover,
        "poles": [[float(p.real), float(p.imag)] for p in poles],
        "stable": bool(np.all(np.abs(poles) < 1)),
        "dc_gain": gain, "dc_gain_ci95": None if ci_g is None else list(ci_g),
        "t63_s": t, "t63_ci95_s": None if ci_t is None else list(ci_t),
        "delay_s": best.nk * ts,
        "fit_validation_pct": fv["fit"], "fit_static_baseline_pct": fv["fit_s"], "fit_delay_baseline_pct": fv["fit_d"],
        "fit_estimation_pct": fe["fit"], "fit_static_estimation_pct": fe["fit_s"],
        "fit_delay_estimation_pct": fe["fit_d"],
        "margin_static": 1 - err / e_s if e_s > 0 else None, "margin_delay": 1 - err / e_d if e_d > 0 else None,
        "static_gain": gs, "static_offset": cs, "delay_baseline_nk": dd, "delay_baseline_gain": gd,
        "delay_baseline_offset": cd,
        "tracking_error_rms": float(np.sqrt(np.mean(track ** 2))), "lag_bound_s": (dd + 1) * ts,
        **_residual_tests(best, oefit.d, fv["v"], uv - u0, skip),
        "validation_skip": skip, "validation_u": uv.tolist(), "validation_y": yv.tolist(),
        "estimation_skip": max(skip, oefit.skip), "estimation_u": ue.tolist(), "estimation_y": ye.tolist(),
        "estimation_lengths": [int(s[0].size) for s in est],
    }


def loop_verdict(loop: str, v: dict, unit: str) -> tuple[str, list]:
    """``accepted``, ``caution``, ``rejected`` or ``tracks``, with the reasons, from a loop's numbers.

    Rejected: a negative DC gain, a real pole below -0.5, an unstable model, or a
    model that loses to either baseline on validation.  Tracks: a baseline fits
    >= :data:`TRACKS_FIT_PCT`, the model removes less than :data:`MARGIN_MIN` of
    its error, and the pure delay's lag is at most one sample (the output follows
    the command within the noise).  Refused: no
    coherent band.  Accepted: beats both baselines by :data:`MARGIN_MIN`, validation fit
    >= :data:`FIT_MIN_PCT`, white residuals (:func:`residuals_white`: every lag inside the band and
    the Ljung-Box p-value at least :data:`LJUNG_BOX_MIN_P`) uncorrelated with the input; else caution.
    """
    ms, md = v["margin_static"] or 0.0, v["margin_delay"] or 0.0
    if v["coherent_band_hz"] is None:
        return "refused", [f"the coherence of {loop} input and output stays below {COHERENCE_MIN} at every "
                           f"frequency (command std {v['command_std']:.3g} {unit}): the output is not linearly "
                           "related to the command above the noise; remedy: larger, faster command steps"]
    bad = []
    if v["dc_gain"] is None or not math.isfinite(v["dc_gain"]) or v["dc_gain"] < 0:
        bad.append(f"DC gain {v['dc_gain']:.3g} is not positive")
    if any(abs(im) < 1e-9 and re < -0.5 for re, im in v["poles"]):
        bad.append("a real pole below -0.5 (an oscillation at the sample rate, not flight dynamics)")
    if not v["stable"]:
        bad.append("the model is unstable")
    best_base = max(v["fit_static_baseline_pct"], v["fit_delay_baseline_pct"])
    if best_base >= TRACKS_FIT_PCT and min(ms, md) < MARGIN_MIN and v["delay_baseline_nk"] <= 1 and not bad:
        return "tracks", [f"the output tracks the command: error RMS {v['tracking_error_rms']:.3g} {unit}, "
                          f"lag at most {v['lag_bound_s']:.3g} s, coherent over {_band(v)}; a baseline fits "
                          f"{best_base:.1f} % and no dynamic model removes {100 * MARGIN_MIN:.0f} % of its error "
                          f"(this one: {100 * min(ms, md):.0f} %)"]
    if ms <= 0 or md <= 0:
        follows = ""
        if v["fit_delay_baseline_pct"] >= FIT_MIN_PCT:
            follows = (f": the output follows the command delayed by "
                       f"{v['delay_baseline_nk'] * v['lag_bound_s'] / (v['delay_baseline_nk'] + 1):.3g} s (pure delay "
                       f"fits {v['fit_delay_baseline_pct']:.1f} %, error RMS {v['tracking_error_rms']:.3g} {unit})")
        bad.append(f"loses to a baseline on validation (error removed: static {100 * ms:.0f} %, "
                   f"pure delay {100 * md:.0f} %){follows}")
    if bad:
        return "rejected", bad
    caution = []
    if min(ms, md) < MARGIN_MIN:
        caution.append(f"removes only {100 * min(ms, md):.0f} % of a baseline's error (< {100 * MARGIN_MIN:.0f} %)")
    ci = v.get("dc_gain_ci95")
    if ci is not None and ci[0] <= 0:
        caution.append(f"the DC gain's 95 % interval [{ci[0]:.3g}, {ci[1]:.3g}] includes 0: its sign is not known")
    if v["fit_validation_pct"] < FIT_MIN_PCT:
        caution.append(f"validation fit {v['fit_validation_pct']:.1f} % < {FIT_MIN_PCT:g} %")
    if not v["whiteness_pass"]:
        caution.append(f"residuals not white: |r| up to {v['whiteness_max_abs']:.2f} (bound "
                       f"{v['whiteness_bound']:.2f}), Ljung-Box p = {v['ljung_box_p']:.2g} (white: p >= "
                       f"{LJUNG_BOX_MIN_P:g})")
    if not v["cross_correlation_pass"]:
        caution.append(f"residuals correlated with the input: |r| up to {v['cross_correlation_max_abs']:.2f}")
    if caution:
        return "caution", caution
    return "accepted", [f"beats both baselines (static {100 * ms:.0f} %, delay {100 * md:.0f} % of their error "
                        f"removed), validation fit {v['fit_validation_pct']:.1f} %, coherent over {_band(v)}"]


def _band(v: dict) -> str:
    lo, hi = v["coherent_band_hz"]
    return f"{lo:.3g}-{hi:.3g} Hz"


# ---------------------------------------------------------------------- all loops
def identify_loops(log, window: tuple | dict | None, validate=None, vwindow: tuple | dict | None = None,
                   cuts=()) -> list[LoopResult]:
    """Every loop of :data:`LOOPS` on ``log`` over the airborne ``window`` (None: none found; a dict:
    each loop's own), each validated on the last third or on ``validate`` (another log, over ``vwindow``,
    a dict likewise), with the intervals ``cuts`` (s: the load releases' transients) left out of the
    estimation data."""
    out = []
    for loop, pairs in LOOPS:
        inp, outp = pairs[0]
        w = window.get(loop) if isinstance(window, dict) else window
        vw = vwindow.get(loop) if isinstance(vwindow, dict) else vwindow
        if w is None or w[1] - w[0] < MIN_AIRBORNE_S:
            air = 0.0 if w is None else w[1] - w[0]
            out.append(refused(loop, inp, outp, None, f"airborne time {air:.1f} s < {MIN_AIRBORNE_S:g} s: too "
                                                      "short to identify; no remedy in this log",
                                    {"airborne_s": air}))
            continue
        try:
            d = loop_data(log, loop, pairs, w)
            v = None if validate is None or vw is None else loop_data(validate, loop, ((d.input, d.output),), vw)
        except ChannelError as exc:
            out.append(refused(loop, inp, outp, None, f"{exc}: the firmware did not log this loop"))
            continue
        if v is not None and not math.isclose(v.ts, d.ts, rel_tol=0.05):
            out.append(refused(loop, d.input, d.output, d.ts, f"the validation flight logs {d.input} every "
                                                              f"{v.ts:g} s, this one every {d.ts:g} s"))
            continue
        out.append(identify_loop(d, v, cuts))
    return out


def preferred_loop(results: list[LoopResult]) -> str | None:
    """The first accepted loop in :data:`LOOPS` order, else the first with caution, else None."""
    for want in ("accepted", "caution"):
        for r in results:
            if r.verdict == want:
                return r.loop
    return None


# ---------------------------------------------------------------------- vehicles, flights
#: the parameters that tell one vehicle from another
VEHICLE_PARAMS = ("BRD_SERIAL_NUM", "FRAME_CLASS", "FRAME_TYPE")


def vehicle_of(log) -> dict:
    """What names ``log``'s vehicle: ``BRD_SERIAL_NUM``, ``FRAME_CLASS``, ``FRAME_TYPE`` (where set) and the
    firmware."""
    params = getattr(log, "params", {}) or {}
    out = {k: params[k] for k in VEHICLE_PARAMS if k in params}
    out["firmware"] = getattr(log, "firmware", None)
    return out


def vehicle_differences(logs) -> list[str]:
    """One line per key of :func:`vehicle_of` on which ``logs`` differ (empty: one vehicle, as far as known)."""
    ids = [(str(getattr(x, "path", "?")), vehicle_of(x)) for x in logs]
    out = []
    for key in (*VEHICLE_PARAMS, "firmware"):
        seen = {p: v.get(key) for p, v in ids if v.get(key) is not None}
        if len(set(seen.values())) > 1:
            out.append(f"{key}: " + ", ".join(f"{Path(p).name} {v}" for p, v in seen.items()))
    return out


def consistency(per_flight: list[dict]) -> list[dict]:
    """Per loop, over flights (each ``{loop: section dict}``): the median and spread (max - min) of the DC
    gain, t63 and delay of the flights whose loop has a model (not refused), and their count."""
    rows = []
    for loop, _ in LOOPS:
        row = {"loop": loop}
        got = [f[loop] for f in per_flight if loop in f and f[loop].get("dc_gain") is not None
               and f[loop].get("verdict") != "refused"]
        row["n_flights"] = len(got)
        for key in ("dc_gain", "t63_s", "delay_s"):
            vals = np.array([g[key] for g in got if g.get(key) is not None], float)
            vals = vals[np.isfinite(vals)]
            row[f"{key}_median"] = float(np.median(vals)) if vals.size else None
            row[f"{key}_spread"] = float(np.ptp(vals)) if vals.size else None
        row["verdicts"] = [f[loop]["verdict"] for f in per_flight if loop in f]
        rows.append(row)
    return rows


__all__ = ["LOOPS", "POSITION", "VELOCITY", "THRUST", "LoopData", "LoopResult", "loop_data", "identify_loop",
           "identify_loops", "loop_verdict", "excited_window", "preferred_loop", "simulate", "fit_pct", "fit_arx", "select",
           "coherent_band", "model_response", "t63", "dc_gain", "intervals", "vehicle_of", "vehicle_differences", "consistency",
           "residuals_white"]
