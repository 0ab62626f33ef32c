"""Vertical dynamics of the quadrotor: Newton-Euler z equation, rotor thrust, payload.

With the attitude held level (roll = pitch = 0; attitude is not simulated), the
z row of eq. 2.34, ``z'' = -(cos(theta) cos(phi)) u1 / m + g`` with z down,
becomes for the altitude ``h = -z``::

    m h'' = T - m g + F_drag + F_gust,      T = b * sum(omega_i^2)   (eq. 2.20, f = b omega^2 eq. 2.9)

Defaults are the seed's Appendix B (Table 2.2): m = 0.55 kg, l = 0.23 m, thrust
factor b = 3.13e-3, drag factor d = 7.5e-3, g = 9.81.  The seed gives b without
units and no rotor-speed range; logtool chooses the rotor-speed scale so that
the unloaded vehicle hovers at 1500 us, as section 4.5.1 says
("at approximately 1500 microseconds PWM the quadrotor is expected to hold
altitude, when unloaded"): the ESC maps 1000..2000 us linearly onto
0..omega_max, so hover at actuator 0.5 gives ``omega_max = 2 sqrt(m g / (4 b))``
and the maximum thrust is four times the unloaded weight.  The motor follows
its command with a first-order lag (``motor_tau_s``).  The arm length and the
drag factor enter only roll/pitch/yaw torques (eq. 2.27-2.29), which a level
vertical model does not need; they are carried for the record.  A linear
vertical body drag (``vertical_drag_n_s_m``) couples the vehicle to a vertical
gust.  The payload hangs under the vehicle and adds its mass until released.

Motor wear (``motor_thrust_scale``): each rotor's thrust factor is ``b s_i``
(nominal ``s_i = 1``; a worn motor or a chipped propeller has ``s_i < 1``).
The attitude loop keeps the vehicle level, so every rotor gives a quarter of
the thrust: rotor i turns at ``omega sqrt(s_mean / s_i)``, its PWM above idle
scaled by the same factor (what ``RCOU`` shows: the weak motor runs higher),
and the total thrust is ``n b s_mean omega^2``, the mean rotor of the thrust
equation.  The rotor-speed scale stays the nominal vehicle's, so wear shows
as a higher hover throttle, as on a real vehicle.

Ground contact: the ground carries the vehicle (h >= 0, no bounce): the
vehicle rests until the thrust exceeds its weight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ..errors import ConfigError
from ._params import ParamsDict, check_numbers


@dataclass(frozen=True)
class VehicleParams(ParamsDict):
    """Physical parameters (Appendix B defaults)."""

    mass_kg: float = 0.55
    arm_length_m: float = 0.23
    thrust_factor: float = 3.13e-3
    drag_factor: float = 7.5e-3
    g_m_s2: float = 9.81
    hover_pwm_unloaded_us: float = 1500.0
    pwm_min_us: float = 1000.0
    pwm_max_us: float = 2000.0
    motor_tau_s: float = 0.05
    motor_tau_down_s: float = 0.05
    vertical_drag_n_s_m: float = 0.15
    n_rotors: int = 4
    motor_thrust_scale: tuple = (1.0, 1.0, 1.0, 1.0)

    def __post_init__(self) -> None:
        check_numbers(self, ("mass_kg", "thrust_factor", "g_m_s2", "motor_tau_s", "motor_tau_down_s"), "vehicle ")
        scale = tuple(self.motor_thrust_scale)
        ok = len(scale) == self.n_rotors and all(
            isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x) and 0.3 <= x <= 1.2
            for x in scale)
        if not ok:
            raise ConfigError(f"motor_thrust_scale = {self.motor_thrust_scale!r}: expected {self.n_rotors} "
                              "numbers in 0.3..1.2 (1 = a nominal motor)")
        object.__setattr__(self, "motor_thrust_scale", tuple(float(x) for x in scale))
        if not (self.pwm_min_us < self.hover_pwm_unloaded_us < self.pwm_max_us):
            raise ConfigError(
                f"hover_pwm_unloaded_us = {self.hover_pwm_unloaded_us!r}: expected between "
                f"{self.pwm_min_us} and {self.pwm_max_us}"
            )

    @property
    def hover_actuator_unloaded(self) -> float:
        return (self.hover_pwm_unloaded_us - self.pwm_min_us) / (self.pwm_max_us - self.pwm_min_us)

    @property
    def omega_hover_unloaded(self) -> float:
        """Rotor speed that holds the unloaded vehicle (eq. 2.20 with T = m g)."""
        return math.sqrt(self.mass_kg * self.g_m_s2 / (self.n_rotors * self.thrust_factor))

    @property
    def omega_max(self) -> float:
        """Rotor speed at ``pwm_max_us``."""
        return self.omega_hover_unloaded / self.hover_actuator_unloaded

    @property
    def mean_thrust_scale(self) -> float:
        return sum(self.motor_thrust_scale) / self.n_rotors

    @property
    def max_thrust_n(self) -> float:
        """Total thrust at full PWM, ``n b s_mean omega_max^2``."""
        return self.n_rotors * self.thrust_factor * self.mean_thrust_scale * self.omega_max**2

    def motor_pwm_us(self, pwm_us: float) -> list[float]:
        """Each motor's PWM when the mean rotor is at ``pwm_us`` (a weak motor runs higher)."""
        s = self.mean_thrust_scale
        span = pwm_us - self.pwm_min_us
        return [self.pwm_min_us + span * math.sqrt(s / si) for si in self.motor_thrust_scale]

    def hover_throttle(self, load_kg: float = 0.0) -> float:
        """Thrust fraction (0..1) that holds the vehicle with ``load_kg`` aboard."""
        return (self.mass_kg + load_kg) * self.g_m_s2 / self.max_thrust_n

    def hover_pwm(self, load_kg: float = 0.0) -> float:
        a = math.sqrt(self.hover_throttle(load_kg))
        return self.pwm_min_us + a * (self.pwm_max_us - self.pwm_min_us)

    def to_dict(self) -> dict:
        d = super().to_dict()
        d["omega_max_rad_s"] = self.omega_max
        d["max_thrust_n"] = self.max_thrust_n
        return d


class Vehicle:
    """State (altitude, climb rate, rotor speed) integrated with a fixed step.

    ``step`` uses the exact solution of the motor lag over the step and
    semi-implicit Euler for h and h'.
    """

    def __init__(self, params: VehicleParams, load_kg: float) -> None:
        self.p = params
        self.load_kg = float(load_kg)
        self.h = 0.0
        self.v = 0.0
        self.accel = 0.0
        self.omega = 0.0
        self.on_ground = True
        self._kt = params.n_rotors * params.thrust_factor * params.mean_thrust_scale
        self._span = params.pwm_max_us - params.pwm_min_us
        # constants of the step, once rather than every 2.5 ms
        self._omega_max = params.omega_max
        self._dt = None
        self._decay_up = self._decay_down = 1.0

    @property
    def mass_kg(self) -> float:
        return self.p.mass_kg + self.load_kg

    @property
    def thrust_n(self) -> float:
        return self._kt * self.omega * self.omega

    def release(self) -> None:
        """The payload leaves the vehicle."""
        self.load_kg = 0.0

    def step(self, dt: float, pwm_us: float, wind_m_s: float = 0.0) -> None:
        p = self.p
        x = (pwm_us - p.pwm_min_us) / self._span
        x = 0.0 if x < 0.0 else (1.0 if x > 1.0 else x)  # ESC saturation 1000..2000 us
        w_cmd = self._omega_max * x
        if dt != self._dt:
            self._dt = dt
            self._decay_up = math.exp(-dt / p.motor_tau_s)
            self._decay_down = math.exp(-dt / p.motor_tau_down_s)
        decay = self._decay_up if w_cmd >= self.omega else self._decay_down
        self.omega = w_cmd + (self.omega - w_cmd) * decay
        m = self.mass_kg
        force = self.thrust_n - m * p.g_m_s2 + p.vertical_drag_n_s_m * (wind_m_s - self.v)
        a = force / m
        if self.on_ground and a <= 0.0:
            self.accel = 0.0
            self.v = 0.0
            self.h = 0.0
            return
        self.v += a * dt
        self.h += self.v * dt
        self.accel = a
        if self.h <= 0.0:
            self.h = 0.0
            if self.v < 0.0:
                self.v = 0.0
            self.on_ground = True
        else:
            self.on_ground = False
