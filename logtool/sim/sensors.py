"""Sensors: barometer, rangefinder, accelerometer, and the altitude estimate.

* **Barometer** (``BARO.Alt``, ``CTUN.BAlt``): true altitude plus white noise
  (``baro_noise_m``) plus a slow drift, an Ornstein-Uhlenbeck process of
  standard deviation ``baro_drift_m`` and time constant ``baro_drift_tc_s``
  (section 4.4.3: the barometer is noisy and "inconsistent from one experiment
  to the other, one minute to the next", being affected by pressure changes and
  wind).
* **Rangefinder** (``RFND.Dist``): the ultrasound sensor of section 4.4.3, mounted
  ``rfnd_mount_m`` above the ground when landed, with a noise that grows with
  distance, ``rfnd_noise_m * (1 + d / 3 m)`` ("not entirely noise-free
  especially as distance increases"), valid from ``rfnd_min_m`` to its 6 m range
  limit; outside it reports ``Stat`` 2 (out of range low) or 3 (high) and,
  above the limit, the limit itself.
* **Altitude estimate** (``CTUN.Alt``, ``CTUN.CRt``, what the inner loop and the
  outer loop see): the EKF's fusion of barometer and accelerometer is modelled
  as the true altitude plus the barometer's error passed through a
  second-order low-pass (natural frequency ``est_wn_rad_s``, damping 0.9), so
  the estimate follows the barometer's drift and smooths its noise, and the
  climb-rate estimate carries the derivative of that error.
* **Accelerometer**: true vertical acceleration plus white noise
  ``accel_noise_m_s2`` at the loop rate.
"""

from __future__ import annotations

from dataclasses import dataclass

from ..errors import ConfigError
from ._params import ParamsDict, check_numbers


@dataclass(frozen=True)
class SensorParams(ParamsDict):
    baro_noise_m: float = 0.10
    baro_drift_m: float = 0.25
    baro_drift_tc_s: float = 30.0
    rfnd_noise_m: float = 0.02
    rfnd_min_m: float = 0.20
    rfnd_max_m: float = 6.0
    rfnd_mount_m: float = 0.10
    accel_noise_m_s2: float = 0.2
    est_wn_rad_s: float = 1.5
    est_zeta: float = 0.9
    field_elevation_m: float = 1650.0
    ground_temp_c: float = 24.0

    def __post_init__(self) -> None:
        check_numbers(self, ("baro_noise_m", "baro_drift_m", "rfnd_noise_m", "accel_noise_m_s2"), positive=False)
        if not (0 < self.rfnd_min_m < self.rfnd_max_m):
            raise ConfigError(f"rangefinder range {self.rfnd_min_m}..{self.rfnd_max_m} m: expected 0 < min < max")



def pressure_pa(alt_amsl_m: float) -> float:
    """International standard atmosphere pressure at an altitude above sea level."""
    return 101325.0 * (1.0 - 2.25577e-5 * alt_amsl_m) ** 5.25588


class AltitudeEstimate:
    """Second-order low-pass of the barometer error added to the true state."""

    def __init__(self, p: SensorParams) -> None:
        self.wn = p.est_wn_rad_s
        self.zeta = p.est_zeta
        self.err = 0.0
        self.err_rate = 0.0

    def update(self, dt: float, baro_err_m: float) -> None:
        acc = self.wn * self.wn * (baro_err_m - self.err) - 2.0 * self.zeta * self.wn * self.err_rate
        self.err_rate += acc * dt
        self.err += self.err_rate * dt


def rangefinder_reading(p: SensorParams, h_m: float, noise_unit: float) -> tuple[float, int]:
    """``(distance_m, status)`` for true altitude ``h_m``; ``noise_unit`` ~ N(0, 1)."""
    d = h_m + p.rfnd_mount_m
    d_meas = d + p.rfnd_noise_m * (1.0 + d / 3.0) * noise_unit
    if d > p.rfnd_max_m:
        return p.rfnd_max_m, 3
    if d_meas < p.rfnd_min_m:
        return max(d_meas, 0.0), 2
    return d_meas, 4
