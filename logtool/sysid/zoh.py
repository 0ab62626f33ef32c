"""Zero-order-hold conversions between discrete models and their continuous equivalents.

A discrete model identified at one sample time describes a different vehicle
if its coefficients are merely relabelled with another sample time.  To run
it at ``ts_s`` it is *re-discretised*:

1. :func:`continuous_equivalent`: the exact inverse of the zero-order hold
   (d2c).  With the discrete state space ``(Ad, Bd, C, D)`` (``scipy.signal``'s
   controllable canonical form of ``B(z)/A(z)``, delay included), the
   continuous ``(A, B)`` satisfy
   ``expm([[A, B], [0, 0]] T) = [[Ad, Bd], [0, I]]``, so
   ``[[A, B], [0, 0]] = logm([[Ad, Bd], [0, I]]) / T`` (the principal matrix
   logarithm, ``scipy.linalg.logm``; Franklin, Powell & Workman, *Digital
   Control of Dynamic Systems*, sec. 6.2).  It exists and is real when no pole
   lies on the negative real axis or at the origin (a pure delay has none: the
   delay is kept as a number of samples of the original ``T``; see below).
2. :func:`resample_arx`: that continuous system discretised again with a
   zero-order hold at the new sample time (``scipy.signal.cont2discrete``,
   method ``"zoh"``), back to ARX form.  At the original sample time the model
   comes back unchanged.

Poles at the origin of the discrete model (the input delay ``nk``) have no
logarithm.  They are taken out first as a dead time ``(nk - 1) T`` and put back
at the new sample time as an exact fractional delay (:func:`delayed_zoh`),
the same construction as for an FOPTD.

:func:`foptd_to_arx` discretises ``K e^(-delay s) / (tau s + 1)`` with a
zero-order hold *including the fractional part of the delay* (the modified
z-transform): with ``delay = n T + theta``, ``0 <= theta < T``,

``y(k) = a y(k-1) + b1 u(k-1-n) + b2 u(k-2-n)``,
``a = e^(-T/tau)``, ``b1 = K (1 - e^(-(T - theta)/tau))``,
``b2 = K (e^(-(T - theta)/tau) - a)``

(the input held during the last ``T - theta`` of a sample acts through
``b1``, the one held during the first ``theta`` through ``b2``).
"""

from __future__ import annotations

import math
import warnings

import numpy as np
from scipy import linalg, signal

from ..errors import ConfigError, IdentificationError
from ..numbers import sample_time
from .arx import ArxModel


def _split_delay(model: ArxModel) -> tuple[np.ndarray, np.ndarray, int]:
    """``B(z)/A(z)`` in powers of z with the pure-delay poles removed: (num, den, delay samples).

    ``B(q) = q^-nk (b1 + b2 q^-1 + ...)``: leading zeros of ``b`` are part of the
    delay too (the seed's ``b = (0, 0.01)`` is a delay of 2 samples).
    """
    b = np.asarray(model.b, dtype=float)
    lead = int(np.argmax(b != 0)) if np.any(b != 0) else 0
    if not np.any(b != 0):
        raise IdentificationError("model with B(q) = 0: no input-output relation to re-discretise")
    b = b[lead:]
    delay = int(model.nk) + lead  # samples
    a = np.concatenate(([1.0], np.asarray(model.a, dtype=float)))
    # B/A in z: z^-delay * (b1 + b2 z^-1 + ...) / (1 + a1 z^-1 + ...); the part without the
    # delay, one sample of it kept for a proper ZOH system: z^-1 (b...) / A.
    n = max(a.size, b.size + 1)
    den = np.concatenate((a, np.zeros(n - a.size)))
    num = np.concatenate(([0.0], b, np.zeros(n - b.size - 1)))
    return num, den, delay - 1


def continuous_equivalent(model: ArxModel) -> tuple[signal.StateSpace, float]:
    """The continuous system whose ZOH discretisation at ``model.ts_s`` is ``model``.

    Returns ``(sys, dead_time_s)``: ``sys`` the continuous state space without
    the model's pure delay, ``dead_time_s`` that delay in seconds (``nk - 1``
    samples plus any leading zero coefficients of ``b``).  The model's offset is
    not part of the dynamics and is not converted.

    Raises
    ------
    IdentificationError
        When a pole (other than the delay's) lies on the non-positive real
        axis: no real continuous equivalent exists.
    """
    num, den, delay = _split_delay(model)
    T = model.ts_s
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", signal.BadCoefficients)
        ss = signal.tf2ss(num, den)
    Ad, Bd, C, D = (np.atleast_2d(m) for m in ss)
    poles = np.linalg.eigvals(Ad) if Ad.size else np.zeros(0)
    bad = [p for p in poles if abs(p.imag) < 1e-12 and p.real <= 0]
    if bad:
        raise IdentificationError(
            f"model pole(s) {', '.join(f'{p.real:.4g}' for p in bad)} on the non-positive real axis: "
            "no real continuous (zero-order-hold) equivalent exists"
        )
    nx, nu = Ad.shape[0], Bd.shape[1]
    M = np.zeros((nx + nu, nx + nu))
    M[:nx, :nx], M[:nx, nx:], M[nx:, nx:] = Ad, Bd, np.eye(nu)
    L = linalg.logm(M) / T
    if np.max(np.abs(L.imag)) > 1e-8 * max(1.0, np.max(np.abs(L.real))):
        raise IdentificationError("matrix logarithm of the model is not real: no continuous equivalent")
    L = L.real
    return signal.StateSpace(L[:nx, :nx], L[:nx, nx:], C, D), delay * T


def delayed_zoh(sys: signal.StateSpace, dead_time_s: float, ts_s: float) -> tuple[np.ndarray, np.ndarray, int]:
    """ZOH discretisation of ``sys`` preceded by a dead time: ``(num, den, n)`` in powers of z^-1.

    ``dead_time_s = n ts + theta``: the fractional part ``theta`` enters exactly
    (Franklin, Powell & Workman, sec. 4.3.3): with ``Phi = e^(A ts)``,
    ``G1 = int_0^(ts - theta) e^(A s) ds B`` and
    ``G2 = e^(A (ts - theta)) int_0^theta e^(A s) ds B``,
    ``x(k+1) = Phi x(k) + G1 u(k - n) + G2 u(k - n - 1)``.  Returns the transfer
    function ``z^-n (C (zI - Phi)^-1 (G1 + G2 z^-1) + D z^... )`` as coefficient
    arrays of ``z^-1`` (num, den) and the whole-sample delay ``n``.
    """
    T = sample_time(ts_s)
    if not (dead_time_s >= 0 and math.isfinite(dead_time_s)):
        raise ConfigError(f"dead time {dead_time_s!r} s: expected >= 0")
    n = int(math.floor(dead_time_s / T + 1e-9))
    theta = max(0.0, dead_time_s - n * T)
    if theta < 1e-12 * T:
        theta = 0.0
    A, B, C, D = sys.A, sys.B, sys.C, sys.D
    nx = A.shape[0]

    def gamma(h: float) -> tuple[np.ndarray, np.ndarray]:
        # expm([[A, B], [0, 0]] h) = [[e^(Ah), int_0^h e^(As) ds B], [0, I]]
        M = np.zeros((nx + 1, nx + 1))
        M[:nx, :nx], M[:nx, nx:] = A, B
        E = linalg.expm(M * h)
        return E[:nx, :nx], E[:nx, nx:]

    Phi, _ = gamma(T)
    P1, G1 = gamma(T - theta)
    _, Gt = gamma(theta)
    G2 = P1 @ Gt
    # augmented state [x; u(k-n-1)]: x+ = Phi x + G2 u_old + G1 u(k-n)
    Aa = np.block([[Phi, G2], [np.zeros((1, nx)), np.zeros((1, 1))]])
    Ba = np.vstack([G1, np.ones((1, 1))])
    Ca = np.hstack([C, np.zeros((C.shape[0], 1))])
    with warnings.catch_warnings():
        # exact zeros of the leading numerator coefficients come out as ~1e-18; _to_arx trims them
        warnings.simplefilter("ignore", signal.BadCoefficients)
        num, den = signal.ss2tf(Aa, Ba, Ca, D)
    num = np.atleast_2d(num)[0]
    return num, den, n


def _to_arx(num: np.ndarray, den: np.ndarray, n_delay: int, ts_s: float) -> ArxModel:
    """``z^-n_delay num(z^-1)/den(z^-1)`` (leading den 1) as an ArxModel, trimmed of exact zeros."""
    num = np.asarray(num, dtype=float)
    den = np.asarray(den, dtype=float)
    num = num / den[0]
    den = den / den[0]
    scale = max(np.max(np.abs(num)), 1e-300)
    num = np.where(np.abs(num) < 1e-13 * scale, 0.0, num)
    den = np.where(np.abs(den) < 1e-13, 0.0, den)
    while den.size > 1 and den[-1] == 0.0:
        den = den[:-1]
    nz = np.flatnonzero(num)
    if nz.size == 0:
        raise IdentificationError("discretised model has no input-output relation")
    lead, last = int(nz[0]), int(nz[-1])
    b = num[lead:last + 1]
    nk = n_delay + lead
    if nk < 1:
        raise IdentificationError("discretised model has a direct feed-through (nk = 0)")
    return ArxModel(den.size - 1, b.size, nk, a=tuple(den[1:]), b=tuple(b), ts_s=ts_s)


def resample_arx(model: ArxModel, ts_s: float) -> ArxModel:
    """``model`` re-discretised at ``ts_s`` through its continuous equivalent (zero-order hold).

    The DC gain, poles (``z = e^(s ts)``) and the dead time in seconds are
    kept; the offset is rescaled so that the static relation
    ``y = dc_gain u + static_offset`` is kept.  At ``ts_s == model.ts_s`` the
    model itself is returned.
    """
    T = sample_time(ts_s)
    if math.isclose(T, model.ts_s, rel_tol=1e-12):
        return model
    sys, dead = continuous_equivalent(model)
    # the delay-free part keeps one sample of the original as its own ZOH delay; the rest is dead time
    num, den, n = delayed_zoh(sys, dead, T)
    out = _to_arx(num, den, n, T)
    return out.with_static_offset(model.static_offset)


def foptd_to_arx(K: float, tau_s: float, delay_s: float, ts_s: float) -> ArxModel:
    """``K e^(-delay s)/(tau s + 1)`` with a zero-order hold at ``ts_s``, fractional delay exact.

    See the module docstring for the coefficients; ``nk = n + 1`` and ``b``
    has two coefficients (one when the delay is a whole number of samples).
    """
    T = sample_time(ts_s)
    for name, v in (("K", K), ("tau_s", tau_s), ("delay_s", delay_s)):
        if not (isinstance(v, (int, float)) and math.isfinite(v)):
            raise ConfigError(f"FOPTD {name}={v!r}: expected a finite number")
    if tau_s <= 0 or delay_s < 0:
        raise ConfigError(f"FOPTD tau_s={tau_s!r}, delay_s={delay_s!r}: expected tau > 0 and delay >= 0")
    sys = signal.StateSpace([[-1.0 / tau_s]], [[K / tau_s]], [[1.0]], [[0.0]])
    num, den, n = delayed_zoh(sys, float(delay_s), T)
    return _to_arx(num, den, n, T)
