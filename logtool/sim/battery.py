"""The flight battery: current drawn by the rotors, voltage sag, the logged ``BAT`` message.

Electrical power of the rotors from momentum theory, ``P = k T^1.5`` (T the
total thrust in N, ``power_coeff_w_n15`` = k lumps the figure of merit, the
disc area and the motor/ESC efficiency; 3.9 gives about 110 W for the loaded
vehicle's 9.3 N hover), plus the avionics' constant current.  The pack is
``cells`` lithium-polymer cells whose open-circuit voltage falls linearly
from 4.2 V to 3.7 V per cell over the capacity (a documented simplification
of the discharge curve; a short delivery flight uses a few percent of it), in
series with the internal resistance ``internal_resistance_ohm``:
``V = OCV - I R``.  The voltage sag under the hover load is ``I_hover R``.

Logged as ArduPilot's ``BAT`` (``Volt``, ``VoltR`` the resting-voltage
estimate ``V + I Res``, ``Curr``, ``CurrTot`` mAh, ``EnrgTot`` Wh, ``Temp``,
``Res`` the battery monitor's resistance estimate: the true value plus
``res_noise_ohm`` of estimation noise).  The ESCs are taken as compensated for
the pack voltage (ArduCopter's ``MOT_BAT_VOLT_MAX`` compensation), so the sag
does not change the thrust.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from ._params import ParamsDict, check_numbers

CELL_FULL_V = 4.2
CELL_EMPTY_V = 3.7


@dataclass(frozen=True)
class BatteryParams(ParamsDict):
    cells: int = 3
    capacity_mah: float = 2200.0
    internal_resistance_ohm: float = 0.030
    res_noise_ohm: float = 0.0015
    current_noise_a: float = 0.1
    avionics_current_a: float = 0.5
    power_coeff_w_n15: float = 3.9
    temperature_c: float = 25.0

    def __post_init__(self) -> None:
        check_numbers(self, ("cells", "capacity_mah", "internal_resistance_ohm", "power_coeff_w_n15"), "battery ")
        check_numbers(self, ("res_noise_ohm", "current_noise_a", "avionics_current_a"), "battery ", positive=False)


class Battery:
    """State of charge, and the ``BAT`` row at each logging step."""

    def __init__(self, p: BatteryParams) -> None:
        self.p = p
        self.used_mah = 0.0
        self.energy_wh = 0.0
        self.current_a = p.avionics_current_a
        self.volt = self.ocv

    @property
    def ocv(self) -> float:
        frac = min(self.used_mah / self.p.capacity_mah, 1.0)
        return self.p.cells * (CELL_FULL_V - (CELL_FULL_V - CELL_EMPTY_V) * frac)

    def step(self, dt: float, thrust_n: float) -> None:
        p = self.p
        power = p.power_coeff_w_n15 * max(thrust_n, 0.0) ** 1.5
        ocv = self.ocv
        # I from P = (OCV - I R) I, the root on the battery's side of maximum power
        disc = ocv * ocv - 4.0 * p.internal_resistance_ohm * power
        motor_a = (ocv - math.sqrt(max(disc, 0.0))) / (2.0 * p.internal_resistance_ohm)
        self.current_a = motor_a + p.avionics_current_a
        self.volt = ocv - self.current_a * p.internal_resistance_ohm
        self.used_mah += self.current_a * dt / 3.6
        self.energy_wh += self.volt * self.current_a * dt / 3600.0

    def row(self, tus: int, res_noise: float, current_noise: float) -> tuple:
        """One ``BAT`` row; the noises are N(0, 1) draws."""
        p = self.p
        curr = self.current_a + p.current_noise_a * current_noise
        res = max(p.internal_resistance_ohm + p.res_noise_ohm * res_noise, 0.0)
        rem = max(0, min(100, int(round(100.0 * (1.0 - self.used_mah / p.capacity_mah)))))
        return (tus, 0, self.volt, self.volt + curr * res, curr, self.used_mah, self.energy_wh,
                p.temperature_c, res, rem, 1, 0)
