"""The linear command -> altitude model that the simulation implies.

Linearising the vehicle (:mod:`logtool.sim.vehicle`) and its inner loop
(:mod:`logtool.sim.inner`) about hover, with the inner loop treated as
continuous (it runs at 400 Hz, ten times the outer loop's bandwidth and more):

    v_t  = Kz (u - h)                       climb-rate target (PSC_POSZ_P)
    a_t  = Kv (v_t - h')                    acceleration target (PSC_VELZ_P)
    e    = a_t - a_f                        a_f: measured acceleration, low-pass at PSC_ACCZ_FLTE
    dthr = 0.1 (FF a_t + Pa e + Ia int e)   throttle deviation (0.001 per cm/s/s)
    x_T' = (dthr - x_T) / tau_m             motor lag: dT = T_max x_T exactly to first order
    h''  = (T_max x_T - c h') / m           eq. 2.34 about hover, linear drag c

States ``[h, h', x_T, a_f, int e]``; the model is discretised with a zero-order
hold at the outer loop's sample time (the command is held between outer-loop
steps, so the delay is one sample, ``nk = 1``) and returned as an ARX model
``A(q) y = B(q) u`` of order 5 (``logtool.sysid.arx.ArxModel``).  Its DC gain
is exactly 1 (the integral in the acceleration loop removes any hover-throttle
error).  Neglected, and said here: the hover-throttle learning (10 s time
constant, a near-cancelling slow pole/zero pair), the estimator error (it acts
as a disturbance, not on the command path) and the limits.

The mass is the loaded one (``loaded=True``, the model before the release) or
the bare vehicle (after it).
"""

from __future__ import annotations

import math

import numpy as np
from scipy import signal

from .inner import InnerLoopParams, matched_accel_ff
from .vehicle import VehicleParams


def accel_ff(vehicle: VehicleParams, inner: InnerLoopParams, takeoff_mass_kg: float) -> float:
    """The ``PSC_ACCZ_FF`` the flight uses (its parameter, or matched to the take-off mass)."""
    if inner.accel_ff is not None:
        return float(inner.accel_ff)
    return matched_accel_ff(vehicle.max_thrust_n, takeoff_mass_kg)


def state_space(vehicle: VehicleParams, inner: InnerLoopParams, mass_kg: float, ff: float = 0.0):
    """Continuous ``(A, B, C, D)`` of the closed inner loop, input u (m), output h (m)."""
    kz, kv = inner.pos_p, inner.vel_p
    pa, ia = 0.1 * inner.accel_p, 0.1 * inner.accel_i
    tau_m = vehicle.motor_tau_s
    tau_f = 1.0 / (2.0 * math.pi * inner.accel_filt_hz)
    tm = vehicle.max_thrust_n / mass_kg
    c = vehicle.vertical_drag_n_s_m / mass_kg
    # x = [h, v, xT, af, I];  e = kv*kz*(u - h) - kv*v - af
    e_row = np.array([-kv * kz, -kv, 0.0, -1.0, 0.0])
    e_u = kv * kz
    # throttle deviation 0.1 (ff a_t + pa e + ia I), a_t = kv kz (u - h) - kv v
    at_row = np.array([-kv * kz, -kv, 0.0, 0.0, 0.0])
    ff = 0.1 * ff
    vdot = np.array([0.0, -c, tm, 0.0, 0.0])
    A = np.zeros((5, 5))
    B = np.zeros((5, 1))
    A[0, 1] = 1.0
    A[1] = vdot
    A[2] = (pa * e_row + ff * at_row) / tau_m
    A[2, 2] -= 1.0 / tau_m
    A[2, 4] += ia / tau_m
    B[2, 0] = (pa + ff) * e_u / tau_m
    A[3] = vdot / tau_f
    A[3, 3] -= 1.0 / tau_f
    A[4] = e_row
    B[4, 0] = e_u
    C = np.array([[1.0, 0.0, 0.0, 0.0, 0.0]])
    D = np.zeros((1, 1))
    return A, B, C, D


def discrete_arx_coefficients(vehicle: VehicleParams, inner: InnerLoopParams, mass_kg: float,
                              ts_s: float, ff: float = 0.0) -> tuple[tuple, tuple]:
    """``(a, b)`` of the zero-order-hold discretisation, ``nk = 1``, ``na = nb = 5``."""
    A, B, C, D = state_space(vehicle, inner, mass_kg, ff)
    Ad, Bd, Cd, Dd, _ = signal.cont2discrete((A, B, C, D), ts_s, method="zoh")
    num, den = signal.ss2tf(Ad, Bd, Cd, Dd)
    num = np.atleast_2d(num)[0]
    den = np.asarray(den, dtype=float)
    num = num / den[0]
    den = den / den[0]
    # strictly proper: num[0] is zero up to rounding
    a = tuple(float(x) for x in den[1:])
    b = tuple(float(x) for x in num[1:])
    return a, b


def truth_arx(vehicle: VehicleParams, inner: InnerLoopParams, mass_kg: float, ts_s: float,
              ff: float = 0.0):
    """The model as a :class:`logtool.sysid.arx.ArxModel`."""
    from ..sysid.arx import ArxModel

    a, b = discrete_arx_coefficients(vehicle, inner, mass_kg, ts_s, ff)
    return ArxModel(na=len(a), nb=len(b), nk=1, a=a, b=b, ts_s=ts_s)


def continuous_poles(vehicle: VehicleParams, inner: InnerLoopParams, mass_kg: float,
                     ff: float = 0.0) -> np.ndarray:
    A, _, _, _ = state_space(vehicle, inner, mass_kg, ff)
    return np.linalg.eigvals(A)


def model_summary(model, vehicle: VehicleParams, inner: InnerLoopParams, mass_kg: float,
                  ff: float = 0.0) -> dict:
    """The sidecar's entry: ARX coefficients, DC gain, dominant time constant, poles."""
    poles = continuous_poles(vehicle, inner, mass_kg, ff)
    step = model.step_response(int(round(10.0 / model.ts_s)))
    final = float(model.dc_gain)
    above = np.nonzero(np.asarray(step) >= 0.632 * final)[0]
    return {
        "arx": model.to_dict(),
        "mass_kg": mass_kg,
        "dc_gain": final,
        "dominant_time_constant_s": float(model.dominant_time_constant_s),
        "t63_s": float(above[0] * model.ts_s) if above.size else None,
        "continuous_poles": [[float(p.real), float(p.imag)] for p in sorted(poles, key=lambda p: -p.real)],
    }
