"""What the airframe adds to a log beside the altitude loop: vibration, rate loop, GPS time.

* **Vibration** (``VIBE``): the IMU's vibration levels, m/s/s, as ArduPilot
  logs them (the standard deviation of the high-passed acceleration).  They
  grow with the mean rotor actuator (``vibe = base * x / 0.5``, nominal at the
  unloaded hover's 0.5) and with motor wear (a motor whose thrust factor is
  ``s`` below 1 is out of balance: ``* (1 + wear_vibration_gain (1 - min s))``),
  with ``vibe_noise`` relative scatter per sample.  Accelerometer clipping
  (``Clip``, a running count) is a Poisson process with rate
  ``clip_rate_hz * exp((vibe_z - clip_onset_m_s2) / 5)`` per second, which
  is next to nothing below 30 m/s/s (ArduPilot's own "vibration too high"
  line).
* **Rate loop** (``RATE``): attitude is not simulated in the altitude model,
  so the roll and pitch rate targets are an Ornstein-Uhlenbeck process
  (``rate_target_deg_s`` standard deviation, 0.5 s correlation time) scaled by
  the flight's gust level, and the measured rate follows them through a
  first-order lag ``rate_lag_s`` with ``rate_noise_deg_s`` gyro noise: the
  tracking error ``R - RDes`` is what a rate-loop trend needs.
* **GPS time** (``GPS.GWk``, ``GPS.GMS``): GPS week and milliseconds of the
  week of the flight's ``utc_start`` (:mod:`logtool.gpstime`), with a 3D fix
  from 1 s after boot.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ._params import ParamsDict, check_numbers



@dataclass(frozen=True)
class AirframeParams(ParamsDict):
    vibe_xy_m_s2: float = 9.0
    vibe_z_m_s2: float = 14.0
    vibe_noise: float = 0.08
    wear_vibration_gain: float = 2.0
    clip_rate_hz: float = 0.5
    clip_onset_m_s2: float = 60.0
    rate_target_deg_s: float = 6.0
    rate_lag_s: float = 0.06
    rate_noise_deg_s: float = 0.4
    latitude_deg: float = -25.7461
    longitude_deg: float = 28.1881

    def __post_init__(self) -> None:
        check_numbers(self, ("vibe_xy_m_s2", "vibe_z_m_s2", "rate_lag_s", "clip_onset_m_s2"), "airframe ")
        check_numbers(self, ("vibe_noise", "wear_vibration_gain", "clip_rate_hz", "rate_target_deg_s",
                             "rate_noise_deg_s"), "airframe ", positive=False)


class Airframe:
    """Vibration, clipping and rate-loop state, advanced at the logging rate."""

    def __init__(self, p: AirframeParams, motor_thrust_scale, gust_m_s: float, dt_s: float) -> None:
        self.p = p
        self.dt = dt_s
        self.wear = 1.0 + p.wear_vibration_gain * max(0.0, 1.0 - min(motor_thrust_scale))
        self.gust_scale = max(gust_m_s, 0.05) / 0.3
        self.clips = 0
        self.r_des = self.p_des = 0.0
        self.r = self.pp = 0.0
        self._a = math.exp(-dt_s / 0.5)
        self._lag = 1.0 - math.exp(-dt_s / p.rate_lag_s)

    def vibe_row(self, tus: int, actuator: float, flying: bool, noise3, u_clip: float) -> tuple:
        """One ``VIBE`` row; ``noise3`` three N(0, 1) draws, ``u_clip`` a U(0, 1) draw."""
        p = self.p
        level = (actuator / 0.5) * self.wear if flying else 0.08
        vx = max(p.vibe_xy_m_s2 * level * (1.0 + p.vibe_noise * noise3[0]), 0.0)
        vy = max(p.vibe_xy_m_s2 * level * (1.0 + p.vibe_noise * noise3[1]), 0.0)
        vz = max(p.vibe_z_m_s2 * level * (1.0 + p.vibe_noise * noise3[2]), 0.0)
        lam = p.clip_rate_hz * math.exp((vz - p.clip_onset_m_s2) / 5.0) * self.dt
        if u_clip < 1.0 - math.exp(-lam):
            self.clips += 1
        return (tus, 0, vx, vy, vz, self.clips)

    def rate_row(self, tus: int, flying: bool, noise4, accel_m_s2: float) -> tuple:
        """One ``RATE`` row (deg/s; ``A`` the vertical acceleration); ``noise4`` four N(0, 1) draws."""
        p = self.p
        if flying:
            b = math.sqrt(1.0 - self._a**2) * p.rate_target_deg_s * self.gust_scale
            self.r_des = self._a * self.r_des + b * noise4[0]
            self.p_des = self._a * self.p_des + b * noise4[1]
        else:
            self.r_des = self.p_des = 0.0
        self.r += self._lag * (self.r_des - self.r)
        self.pp += self._lag * (self.p_des - self.pp)
        r = self.r + p.rate_noise_deg_s * noise4[2]
        pm = self.pp + p.rate_noise_deg_s * noise4[3]
        return (tus, self.r_des, r, 0.01 * (self.r_des - r), self.p_des, pm, 0.01 * (self.p_des - pm),
                0.0, 0.0, 0.0, accel_m_s2, accel_m_s2, 0.0)
