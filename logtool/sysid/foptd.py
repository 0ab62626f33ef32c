"""First-order-plus-dead-time models and the DMC tuning rules (seed section 3.2.10).

The FOPTD model (eq. 3.101-3.102) ``tau dy/dt + y = K u(t - delay)``, i.e.
``G(s) = K e^(-delay s) / (tau s + 1)``, obtained three ways:

(a) :func:`two_point` on a step response, eq. 3.108-3.109:
    ``tau = (t2 - t1) / 0.7`` and ``delay = t1 - 0.4 tau``.  The rule is exact for
    an FOPTD when t1, t2 are the times the response reaches the fractions
    ``1 - e^-0.4 = 0.330`` and ``1 - e^-1.1 = 0.667`` of its final change (one
    third and two thirds); :func:`crossing_times` uses those fractions.
(b) :func:`fit_foptd` by least squares (``scipy.optimize.least_squares``) on
    input-output data: the continuous model, with a fractional delay, simulated
    on the sampled input (zero-order hold, the delay exact: :func:`zoh_coefficients`)
    against the measured output.
(c) :func:`foptd_from_arx` from an identified model's step response, by (a)
    or by (b) applied to the step.

:func:`dmc_tuning` turns an FOPTD model into DMC horizons by eq. 3.103-3.106.
"""

from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np
from scipy import optimize, signal

from ..errors import ConfigError, IdentificationError, NumericalWarning
from ..numbers import sample_time
from .arx import ArxModel

#: Fractions of the final change at which eq. 3.108-3.109 are exact for an FOPTD.
F1 = 1.0 - math.exp(-0.4)
F2 = 1.0 - math.exp(-1.1)


@dataclass(frozen=True)
class Foptd:
    """``K e^(-delay_s s) / (tau_s s + 1)``; ``method`` says how it was obtained."""

    K: float
    tau_s: float
    delay_s: float
    method: str = ""
    offset: float = 0.0

    def step_response(self, t_s) -> np.ndarray:
        """Continuous unit-step response at the times ``t_s`` (step at t = 0)."""
        t = np.asarray(t_s, dtype=float) - self.delay_s
        return np.where(t > 0, self.K * (1.0 - np.exp(-np.clip(t, 0, None) / self.tau_s)), 0.0)

    def simulate(self, u, ts_s: float, y0: float | None = None) -> np.ndarray:
        """Output for the sampled input ``u`` (zero-order hold, the fractional delay exact: :func:`zoh_coefficients`)."""
        return _simulate(self.K, self.tau_s, self.delay_s, self.offset, np.asarray(u, dtype=float), ts_s, y0)

    def to_dict(self) -> dict:
        return {"K": self.K, "tau_s": self.tau_s, "delay_s": self.delay_s, "method": self.method, "offset": self.offset}

    @classmethod
    def from_dict(cls, d: dict) -> "Foptd":
        return cls(float(d["K"]), float(d["tau_s"]), float(d["delay_s"]), str(d.get("method", "")), float(d.get("offset", 0.0) or 0.0))


@dataclass(frozen=True)
class DmcTuning:
    """DMC horizons from an FOPTD model (eq. 3.103-3.106): prediction ``p``, control ``c``,
    discrete dead time ``k`` (samples), at sample time ``ts_s``."""

    p: int
    c: int
    k: int
    ts_s: float

    def to_dict(self) -> dict:
        return {"p": self.p, "c": self.c, "k": self.k, "ts_s": self.ts_s}

    @classmethod
    def from_dict(cls, d: dict) -> "DmcTuning":
        return cls(int(d["p"]), int(d["c"]), int(d["k"]), float(d["ts_s"]))


def dmc_tuning(K: float, tau_s: float, delay_s: float, ts_s: float, c: int = 5) -> DmcTuning:
    """DMC tuning from an FOPTD model, eq. 3.103-3.106.

    ``k = delay/T + 1`` (3.105) and ``p = 5 tau/T + k`` (3.106), each term
    rounded to the nearest integer; the control horizon ``c`` is up to 6
    (default 5).  The sample-time rules ``T <= 0.5 delay`` (3.103) and
    ``T <= 0.1 tau`` (3.104) are guidelines: a violation is a
    :class:`NumericalWarning`, not an error.  The seed's altitude model,
    eq. 3.107 at T = 0.01 s, gives p = 78, c = 5 (Table 3.1).

    ``K`` does not enter the horizons; it is checked for being finite and non-zero.
    """
    for name, v in (("K", K), ("tau_s", tau_s), ("delay_s", delay_s), ("ts_s", ts_s)):
        if not isinstance(v, (int, float, np.floating, np.integer)) or not math.isfinite(float(v)):
            raise ConfigError(f"{name} = {v!r}: expected a finite number")
    if K == 0:
        raise ConfigError("K = 0: expected a non-zero process gain")
    if tau_s <= 0:
        raise ConfigError(f"tau_s = {tau_s!r}: expected a positive time constant in seconds")
    if delay_s < 0:
        raise ConfigError(f"delay_s = {delay_s!r}: expected a delay >= 0 s")
    sample_time(ts_s, "ts_s", sep=" = ")
    if not isinstance(c, (int, np.integer)) or not 1 <= c <= 6:
        raise ConfigError(f"control horizon c = {c!r}: expected an integer 1..6 (seed section 3.2.10)")
    if ts_s > 0.5 * delay_s + 1e-12:
        warnings.warn(
            f"sample time {ts_s:g} s exceeds 0.5 x delay = {0.5 * delay_s:.4g} s (eq. 3.103)",
            NumericalWarning,
            stacklevel=2,
        )
    if ts_s > 0.1 * tau_s + 1e-12:
        warnings.warn(
            f"sample time {ts_s:g} s exceeds 0.1 x tau = {0.1 * tau_s:.4g} s (eq. 3.104)",
            NumericalWarning,
            stacklevel=2,
        )
    k = int(round(delay_s / ts_s)) + 1
    p = int(round(5.0 * tau_s / ts_s)) + k
    if c > p:
        raise ConfigError(f"control horizon c = {c} exceeds prediction horizon p = {p}")
    return DmcTuning(p=p, c=int(c), k=k, ts_s=float(ts_s))


# ---------------------------------------------------------------------- (a) two-point
def two_point(t1_s: float, t2_s: float, K: float = 1.0) -> Foptd:
    """FOPTD from the two times of a step response, eq. 3.108-3.109.

    ``tau = (t2 - t1)/0.7``, ``delay = t1 - 0.4 tau``; the seed's t1 = 0.12 s,
    t2 = 0.22 s give tau = 0.142 s and delay = 0.063 s (eq. 3.110-3.111).
    A negative delay (t1 < 0.4 tau: the response rises faster than an FOPTD)
    is clipped to 0 with a :class:`NumericalWarning`.
    """
    if not (math.isfinite(t1_s) and math.isfinite(t2_s)) or t2_s <= t1_s or t1_s < 0:
        raise IdentificationError(f"two-point times t1 = {t1_s!r} s, t2 = {t2_s!r} s: expected 0 <= t1 < t2")
    tau = (t2_s - t1_s) / 0.7
    delay = t1_s - 0.4 * tau
    if delay < 0:
        warnings.warn(
            f"two-point delay t1 - 0.4 tau = {delay:.4g} s is negative; clipped to 0",
            NumericalWarning,
            stacklevel=2,
        )
        delay = 0.0
    return Foptd(K=float(K), tau_s=float(tau), delay_s=float(delay), method="two-point")


def crossing_times(t_s, y, y_initial: float | None = None, y_final: float | None = None) -> tuple[float, float]:
    """Times a step response first reaches fractions F1 (~1/3) and F2 (~2/3) of its change.

    Linear interpolation between samples.  ``y_final`` defaults to the mean of
    the last 5 % of samples.
    """
    t = np.asarray(t_s, dtype=float)
    y = np.asarray(y, dtype=float)
    if y.size < 3:
        raise IdentificationError(f"step response of {y.size} samples: expected at least 3")
    y0 = float(y[0]) if y_initial is None else float(y_initial)
    yf = float(np.mean(y[-max(1, y.size // 20):])) if y_final is None else float(y_final)
    change = yf - y0
    if change == 0 or not math.isfinite(change):
        raise IdentificationError(f"step response changes by {change!r}: expected a settled, non-zero change")
    z = (y - y0) / change
    out = []
    for f in (F1, F2):
        idx = np.flatnonzero(z >= f)
        if idx.size == 0:
            raise IdentificationError(
                f"step response never reaches {100 * f:.0f}% of its final change: expected a settling response"
            )
        i = int(idx[0])
        if i == 0:
            out.append(float(t[0]))
        else:
            frac = (f - z[i - 1]) / (z[i] - z[i - 1])
            out.append(float(t[i - 1] + frac * (t[i] - t[i - 1])))
    return out[0], out[1]


# ---------------------------------------------------------------------- (b) least squares
def zoh_coefficients(K: float, tau: float, delay: float, ts: float) -> tuple[float, float, float, int]:
    """``(a, b1, b2, n)`` of the FOPTD with a zero-order hold at ``ts``, the fractional delay exact.

    With ``delay = n ts + theta``, ``0 <= theta < ts`` (the modified z-transform;
    Franklin, Powell & Workman, sec. 4.3.3):
    ``y(k+1) = a y(k) + b1 u(k-n) + b2 u(k-n-1)``, ``a = e^(-ts/tau)``,
    ``b1 = K (1 - e^(-(ts - theta)/tau))``, ``b2 = K (e^(-(ts - theta)/tau) - a)``: the
    input held during the last ``ts - theta`` of a sample acts through ``b1``, the one
    held during its first ``theta`` through ``b2``.  The same arithmetic as
    :func:`logtool.sysid.zoh.foptd_to_arx` (which this row of the sysid layers may
    not import), the same tolerance for a whole number of samples.
    """
    n = int(math.floor(delay / ts + 1e-9))
    theta = max(0.0, delay - n * ts)
    if theta < 1e-12 * ts:
        theta = 0.0
    a = math.exp(-ts / tau)
    held = math.exp(-(ts - theta) / tau)
    return a, K * (1.0 - held), K * (held - a), n


def _simulate(K, tau, delay, offset, u, ts, y0):
    n = u.size
    if n == 0:
        return np.zeros(0)
    a, b1, b2, nd = zoh_coefficients(K, tau, delay, ts)
    # u(k - nd) and u(k - nd - 1), the input before the data equal to u[0]
    up = np.concatenate((np.full(nd + 1, u[0]), u))
    x = b1 * up[1:n + 1] + b2 * up[:n] + (1.0 - a) * offset
    start = K * u[0] + offset if y0 is None else float(y0)
    # ZOH recursion y[k+1] = a y[k] + x[k] with y[0] = start.
    y = np.empty(n)
    y[0] = start
    if n > 1:
        y[1:], _ = signal.lfilter([1.0], [1.0, -a], x[:-1], zi=[a * start])
    return y


def fit_foptd(
    u,
    y,
    ts_s: float,
    x0: tuple[float, float, float] | None = None,
    max_delay_s: float | None = None,
    max_nfev: int | None = None,
    offset: float | None = None,
) -> Foptd:
    """FOPTD by nonlinear least squares on input-output data (method (b)).

    Minimises ``y - y_foptd`` with ``scipy.optimize.least_squares`` over K,
    tau, delay and one constant offset per segment, each segment's model
    starting at its first measured output (``offset`` of the result: the
    last segment's).  ``u, y`` may be one segment or a list of ``(u, y)``
    segments (via ``u`` with ``y=None``).  ``offset`` given: every
    segment's offset is fixed to it and not estimated (a step response from
    rest has offset 0: with the offset free, a response with one rest
    sample cannot tell gain from offset).

    Raises
    ------
    IdentificationError
        When the optimiser does not converge (status <= 0, e.g. ``max_nfev``
        reached) or the estimate lies on a bound.
    """
    if max_nfev is not None and (not isinstance(max_nfev, (int, np.integer)) or isinstance(max_nfev, bool)
                                 or max_nfev < 1):
        raise ConfigError(f"`max_nfev` {max_nfev!r}: expected a positive number of evaluations")
    if y is None:
        segs = [(np.asarray(a, float), np.asarray(b, float)) for a, b in u]
    else:
        segs = [(np.asarray(u, float), np.asarray(y, float))]
    n_total = sum(s[0].size for s in segs)
    if n_total < 10:
        raise IdentificationError(f"FOPTD fit on {n_total} samples: need at least 10")
    dur = min(s[0].size for s in segs) * ts_s
    max_delay = 0.25 * dur if max_delay_s is None else float(max_delay_s)
    if x0 is None:
        uu = np.concatenate([s[0] for s in segs])
        yy = np.concatenate([s[1] for s in segs])
        su = float(np.std(uu))
        K0 = float(np.cov(uu, yy)[0, 1] / su**2) if su > 0 else 1.0
        x0 = (K0 if K0 != 0 else 1.0, 5 * ts_s, ts_s)
    # one constant per segment (each experiment keeps its own altitude datum), unless fixed
    c0 = [float(np.mean(yy - x0[0] * uu)) for uu, yy in segs]
    S = 0 if offset is not None else len(segs)
    fixed = [float(offset)] * len(segs) if offset is not None else None

    def resid(p):
        K, tau, d = p[:3]
        cs = fixed if fixed is not None else p[3:]
        r = [_simulate(K, tau, d, c, uu, ts_s, yy[0]) - yy for (uu, yy), c in zip(segs, cs)]
        return np.concatenate(r)

    lo = [-np.inf, ts_s / 20, 0.0] + [-np.inf] * S
    hi = [np.inf, max(100 * dur, 1.0), max_delay] + [np.inf] * S
    p0 = [x0[0], min(max(x0[1], lo[1] * 1.01), hi[1] * 0.99), min(max(x0[2], 0.0), max_delay * 0.99)] + (
        c0 if fixed is None else [])
    with np.errstate(all="ignore"):
        res = optimize.least_squares(resid, p0, bounds=(lo, hi), x_scale="jac", max_nfev=max_nfev)
    if res.status <= 0 or not np.all(np.isfinite(res.x)):
        raise IdentificationError(
            f"FOPTD least-squares fit did not converge ({res.message.strip()}, {res.nfev} evaluations); "
            "expected a step-like response in the data"
        )
    K, tau, d = (float(v) for v in res.x[:3])
    c = float(res.x[-1]) if fixed is None else fixed[-1]
    if tau >= 0.999 * hi[1]:
        raise IdentificationError(
            f"FOPTD fit did not converge: tau = {tau:.4g} s hit its bound {hi[1]:.4g} s (no settling in the data)"
        )
    return Foptd(K=K, tau_s=tau, delay_s=d, method="least-squares", offset=c)


# ---------------------------------------------------------------------- (c) from ARX
def settle_samples(model: ArxModel, cap: int = 200_000) -> int:
    """Step-response length that covers ~10 dominant time constants."""
    tau = model.dominant_time_constant_s
    if not math.isfinite(tau):
        return 0
    return int(min(max(10 * tau / model.ts_s + model.nk + 20, 50), cap))


def foptd_from_arx(model: ArxModel, method: str = "two-point") -> Foptd:
    """FOPTD from an ARX model's step response: ``"two-point"`` (eq. 3.108-3.109) or ``"least-squares"``.

    The step response is sampled at ``t = k ts`` (step applied at t = 0);
    K is the model's DC gain.
    """
    if not model.is_stable:
        raise IdentificationError("FOPTD from an unstable ARX model: its step response does not settle")
    n = settle_samples(model)
    y = model.step_response(n)
    t = np.arange(n) * model.ts_s
    K = model.dc_gain
    if method == "two-point":
        t1, t2 = crossing_times(t, y, 0.0, K)
        f = two_point(t1, t2, K=K)
        return Foptd(K=f.K, tau_s=f.tau_s, delay_s=f.delay_s, method="two-point on ARX step response")
    if method == "least-squares":
        t1, t2 = crossing_times(t, y, 0.0, K)
        f0 = two_point(t1, t2, K=K) if t2 > t1 else None
        x0 = (K, f0.tau_s, f0.delay_s) if f0 else None
        u = np.ones(n)
        u[0] = 0.0  # step at sample 1 so that the initial rest state is 0
        yy = np.concatenate(([0.0], y[:-1]))
        # from rest at 0 the offset is 0: fixed, so that the gain is the response's
        f = fit_foptd(u, yy, model.ts_s, x0=x0, offset=0.0)
        return Foptd(K=f.K, tau_s=f.tau_s, delay_s=f.delay_s, method="least-squares on ARX step response")
    raise ConfigError(f"FOPTD method {method!r}: expected 'two-point' or 'least-squares'")
