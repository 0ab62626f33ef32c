"""PID gains for the plant under test: the comparison PID's tuning rules and the loop's linear stability.

The seed's comparison PID was "auto-tuned" for its plant (section 4.1.3), by a
tuner "based on Ziegler-Nichols rule" (section 2.2.2).  Table 2.1's gains
(kP 8.15, kI 3.4, kD 0.28) are those of eq. 2.46's *thrust* loop (U1 of the
Newton-Euler model, Figure 2.4), not of an outer loop around a stabilised,
DC-gain-1 vehicle: on the seed's own FOPTD (eq. 3.107) at 0.01 s that PID used
as the outer loop has closed-loop spectral radius 1.17 (unstable).  So the
``pid`` baseline is tuned for the plant under test:

``simc`` (default)
    Skogestad's SIMC rule (S. Skogestad, "Simple analytic rules for model
    reduction and PID controller tuning", J. Process Control 13 (2003)
    291-309) on the plant's FOPTD ``K e^(-theta s)/(tau s + 1)``, with the
    recommended closed-loop time constant ``tau_c = theta`` and the sampled
    loop's extra half-sample delay (the zero-order hold) added to theta:
    ``theta_e = theta + T/2``, ``kp = tau / (K (tau_c + theta_e))``,
    ``Ti = min(tau, 4 (tau_c + theta_e))``, ``ki = kp / Ti``, ``kd = 0``
    (the rule's PI for a first-order model).  The FOPTD is the model's own
    two-point fit (eq. 3.108-3.109, :func:`logtool.sysid.foptd.foptd_from_arx`).
``ziegler-nichols``
    The classic closed-loop rule (Ziegler & Nichols 1942) from the discrete
    model's own ultimate gain ``Ku`` and period ``Tu`` (the first frequency at
    which the phase of ``G(e^(jwT))`` reaches -180 deg): ``kp = 0.6 Ku``,
    ``Ti = Tu/2``, ``Td = Tu/8``.

**Why SIMC is the default.**  The baseline must be the PID a competent
engineer would fly, or the comparison is decided by the baseline's tuning.
Ziegler-Nichols aims at quarter-amplitude decay (a damping ratio near 0.2,
gain margins under 2): on the seed plants it overshoots by 40-60 % and its
ringing under barometer noise is hard to tell from a limit cycle, which would
penalise the PID for its rule rather than for being a PID.  SIMC with
``tau_c = theta`` is designed for load-disturbance rejection with robustness
(gain margin about 3, phase margin about 47 deg for an FOPTD) and is the
usual modern choice; it needs only the FOPTD that logtool already fits.
The seed's own rule remains available (``tuning: "ziegler-nichols"`` in the
``pid`` section of ``--config``).

:func:`closed_loop_spectral_radius` is the largest closed-loop pole modulus
of the discrete PID of :mod:`logtool.control.pid` (derivative on the
measurement through its first-order filter, forward-accumulated integral,
no saturation) around an ARX plant: above 1 the linear loop is unstable.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..errors import ConfigError, IdentificationError, LogtoolError

#: The rules ``pid`` and ``mrac`` can be tuned by.
TUNING_RULES = ("simc", "ziegler-nichols")
#: Table 2.1 (eq. 2.46): the seed's thrust-loop gains.
TABLE_2_1 = {"kp": 8.15, "ki": 3.4, "kd": 0.28}


@dataclass(frozen=True)
class PidGains:
    """Gains ``kp`` (m/m), ``ki`` (1/s), ``kd`` (s) and where they come from."""

    kp: float
    ki: float
    kd: float
    source: str

    def to_dict(self) -> dict:
        return {"kp": self.kp, "ki": self.ki, "kd": self.kd, "source": self.source}

    @classmethod
    def from_dict(cls, d: dict) -> "PidGains":
        return cls(float(d["kp"]), float(d["ki"]), float(d["kd"]), str(d.get("source", "")))


def simc(K: float, tau_s: float, delay_s: float, ts_s: float) -> PidGains:
    """SIMC PI gains (``tau_c = theta``) for an FOPTD sampled at ``ts_s``; see the module docstring."""
    if not (math.isfinite(K) and K != 0 and tau_s > 0 and delay_s >= 0 and ts_s > 0):
        raise ConfigError(f"SIMC on K={K!r}, tau={tau_s!r} s, delay={delay_s!r} s, ts={ts_s!r} s: "
                          "expected a finite non-zero gain, tau > 0, delay >= 0, ts > 0")
    theta = delay_s + 0.5 * ts_s
    tau_c = theta
    kp = tau_s / (K * (tau_c + theta))
    ti = min(tau_s, 4.0 * (tau_c + theta))
    return PidGains(kp, kp / ti, 0.0,
                    f"SIMC (tau_c = theta) on the plant's FOPTD K {K:.4g}, tau {tau_s:.4g} s, "
                    f"delay {delay_s:.4g} s + T/2")


def ultimate_gain(model, n_grid: int = 20000) -> tuple[float, float]:
    """``(Ku, Tu_s)`` of a discrete model: the first -180 deg phase crossing of ``G(e^(jwT))``.

    Raises
    ------
    IdentificationError
        When the phase never reaches -180 deg below the Nyquist frequency
        (no finite ultimate gain: Ziegler-Nichols does not apply).
    """
    from scipy import signal

    T = float(model.ts_s)
    num = np.concatenate((np.zeros(int(model.nk)), np.asarray(model.b, dtype=float)))
    den = np.concatenate(([1.0], np.asarray(model.a, dtype=float)))
    w, h = signal.freqz(num, den, worN=np.linspace(1e-6, math.pi, n_grid))
    ph = np.unwrap(np.angle(h)) - (np.angle(h[0]) if np.real(h[0]) < 0 else 0.0)
    idx = np.flatnonzero(ph <= -math.pi)
    if idx.size == 0 or idx[0] == 0:
        raise IdentificationError("the model's phase never reaches -180 deg below the Nyquist frequency: "
                                  "no ultimate gain (Ziegler-Nichols does not apply)")
    i = int(idx[0])
    f = (-math.pi - ph[i - 1]) / (ph[i] - ph[i - 1])
    wu = w[i - 1] + f * (w[i] - w[i - 1])
    mag = abs(h[i - 1]) + f * (abs(h[i]) - abs(h[i - 1]))
    return 1.0 / mag, 2.0 * math.pi / wu * T


def ziegler_nichols(model) -> PidGains:
    """Classic Ziegler-Nichols PID from the model's ultimate gain and period."""
    ku, tu = ultimate_gain(model)
    kp = 0.6 * ku
    kp, tu = float(kp), float(tu)
    return PidGains(kp, kp / (tu / 2.0), kp * tu / 8.0,
                    f"Ziegler-Nichols (0.6 Ku, Tu/2, Tu/8) on the model's Ku {ku:.4g}, Tu {tu:.4g} s")


#: the tuned loop's largest closed-loop pole modulus must stay below this (stable), else the gains
#: are detuned (a margin would be unreachable on a plant with a slow pole of its own: the integrator's
#: closed-loop pole tends to 1 as the gains fall)
MAX_SPECTRAL_RADIUS = 1.0
#: at most this many halvings of kp, ki and kd
MAX_DETUNE_STEPS = 30


def tune_pid(model, rule: str = "simc") -> PidGains:
    """Gains of the comparison PID for ``model`` (an :class:`~logtool.sysid.arx.ArxModel`) by ``rule``.

    The rule's gains are checked on the model itself: when the linear loop
    (logtool's discrete PID, derivative filter of one sample) has a
    closed-loop spectral radius of 1 or more (unstable: an FOPTD rule applied
    to a model it fits badly, or a time constant shorter than the sample
    time), all three gains are halved until it is below, as an engineer
    detunes a loop that oscillates, and the source says so.
    """
    g = _rule_gains(model, rule)
    T = float(model.ts_s)
    rho0 = rho = closed_loop_spectral_radius(model, g.kp, g.ki, g.kd, T)
    scale, steps = 1.0, 0
    while rho >= MAX_SPECTRAL_RADIUS and steps < MAX_DETUNE_STEPS:
        scale *= 0.5
        steps += 1
        rho = closed_loop_spectral_radius(model, g.kp * scale, g.ki * scale, g.kd * scale, T)
    if steps == 0:
        return g
    how = (f"detuned x{scale:.3g} (the rule's gains gave closed-loop spectral radius {rho0:.3g}, now {rho:.3g})"
           if rho < MAX_SPECTRAL_RADIUS else
           f"no stable detuning found (spectral radius {rho0:.3g}, {rho:.3g} after x{scale:.3g})")
    if rho >= MAX_SPECTRAL_RADIUS:
        scale = 1.0
    return PidGains(g.kp * scale, g.ki * scale, g.kd * scale, f"{g.source}; {how}")


def _rule_gains(model, rule: str) -> PidGains:
    if rule not in TUNING_RULES:
        raise ConfigError(f"PID tuning rule {rule!r}: expected one of {', '.join(TUNING_RULES)}")
    if model is None:
        raise ConfigError("the comparison PID is tuned for the plant under test: it needs an identified model "
                          "(model=None received; use 'pid-table-2.1' for fixed gains)")
    if rule == "ziegler-nichols":
        return ziegler_nichols(model)
    from ..sysid.foptd import foptd_from_arx

    try:
        fo = foptd_from_arx(model)
    except LogtoolError as exc:
        raise IdentificationError(f"SIMC tuning needs the model's FOPTD: {exc}") from None
    return simc(fo.K, fo.tau_s, max(fo.delay_s, 0.0), float(model.ts_s))


def closed_loop_spectral_radius(model, kp: float, ki: float, kd: float, ts_s: float,
                                tau_d_s: float | None = None, gain: float = 1.0) -> float:
    """Largest closed-loop pole modulus of logtool's discrete PID around ``model`` (no saturation).

    With ``q = z^-1``, the PID of :mod:`logtool.control.pid` acting on ``-y``
    is ``C = kp + ki T / (1 - q) + kd (1 - q) / ((tau + T)(1 - f q))``,
    ``f = tau / (tau + T)``; the characteristic polynomial is
    ``A(q) Dc(q) + gain B(q) Nc(q)`` with ``C = Nc / Dc``.  ``kp = ki = kd = 0``
    gives the plant's own spectral radius (the autopilot alone).
    """
    T = float(ts_s)
    tau = T if tau_d_s is None else float(tau_d_s)
    f = tau / (tau + T)
    # C = Nc/Dc as a sum of the terms present (an absent term adds no pole)
    terms = [(np.array([kp]), np.array([1.0]))]
    if ki != 0.0:
        terms.append((np.array([ki * T]), np.array([1.0, -1.0])))
    if kd != 0.0:
        terms.append((kd / (tau + T) * np.array([1.0, -1.0]), np.array([1.0, -f])))
    dc = np.array([1.0])
    for _, d in terms:
        dc = np.convolve(dc, d)
    nc = np.zeros(1)
    for n_i, d_i in terms:
        rest = np.array([1.0])
        for _, d in terms:
            if d is not d_i:
                rest = np.convolve(rest, d)
        part = np.convolve(n_i, rest)
        m = max(nc.size, part.size)
        nc = np.pad(nc, (0, m - nc.size)) + np.pad(part, (0, m - part.size))
    a = np.concatenate(([1.0], np.asarray(model.a, dtype=float)))
    b = np.concatenate((np.zeros(int(model.nk)), np.asarray(model.b, dtype=float)))
    c1 = np.convolve(a, dc)
    c2 = gain * np.convolve(b, nc)
    n = max(c1.size, c2.size)
    c = np.pad(c1, (0, n - c1.size)) + np.pad(c2, (0, n - c2.size))
    c = np.trim_zeros(c, "b")
    if c.size <= 1:
        return 0.0
    return float(np.max(np.abs(np.roots(c))))
