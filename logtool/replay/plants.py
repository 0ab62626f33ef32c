"""The seed's plants as named replay plants (``logtool evaluate --plant NAME``).

``seed-arx``
    The seed's ARX221 (eq. 2.54-2.55, ``A = 1 - 1.8 z^-1 + 0.81 z^-2``,
    ``B = 0.01 z^-2``), identified at its true sample time of 0.01 s
    (section 2.2.2, Table 3.1): :data:`logtool.sysid.arx.SEED_PLANT`.
``seed-foptd``
    The seed's FOPTD of the altitude system, eq. 3.107:
    ``1.002 e^(-0.0484 s) / (0.14436 s + 1)``, the plant section 4.1.4
    simulates, discretised with a zero-order hold including the fractional
    part of its delay (:func:`logtool.sysid.zoh.foptd_to_arx`; at 0.01 s:
    ``nk`` 5, two ``b`` coefficients).

Both run at 0.01 s unless another sample time is asked for
(``--plant-ts``, the ``replay.plant_ts_s`` key of ``--config``).  The ARX is
then re-discretised from its continuous equivalent (the exact inverse of the
zero-order hold by the matrix logarithm, :func:`logtool.sysid.zoh.resample_arx`;
a double pole at ``s = ln(0.9)/0.01 = -10.54 rad/s``, a zero at -207 rad/s
and one 0.01-s sample of dead time), the FOPTD discretised at that sample
time; relabelling the coefficients with another sample time would describe a
vehicle that many times slower.

For an input-step load the seed plants take the seed's own vehicle: mass
0.55 kg (Appendix B) and the stiffness of its altitude loop, eq. 2.46 with
Table 2.1's ``kP`` 8.15 N/m: ``K = kP / m = 14.8 s^-2`` (so the equivalent
command offset of releasing ``m_L`` is ``m_L g / kP``: 0.48 m for 0.4 kg).

For a parameter-change load (the ``parameter-change`` scenario, Figure 4.2),
the seed plants switch at the release to a plant whose ``a1`` and ``a2`` change
by :data:`SEED_A_CHANGE` of their size, ``b`` rescaled so that the DC gain is
kept; see :func:`parameter_change`.  The scenario applies the release's force (the input step
above) at the same sample: a combined load (:mod:`logtool.replay.scenarios`).
"""

from __future__ import annotations

import dataclasses

import numpy as np

from ..errors import ConfigError
from ..numbers import sample_time
from ..sysid.arx import SEED_PLANT, ArxModel
from ..sysid.zoh import foptd_to_arx, resample_arx

PLANT_NAMES = ("seed-arx", "seed-foptd")
#: the sample time of the seed's identification (section 2.2.2, Table 3.1)
SEED_TS_S = 0.01
#: eq. 3.107
SEED_FOPTD = {"K": 1.002, "tau_s": 0.14436, "delay_s": 0.0484}
#: Appendix B: the seed vehicle's mass (kg)
SEED_MASS_KG = 0.55
#: eq. 2.46 / Table 2.1: the altitude (thrust) loop's proportional gain (N/m)
SEED_KP_THRUST_N_M = 8.15
#: The seed plants' parameter change at the release: the poles' continuous-time speed changes by 20 %
SEED_A_CHANGE = 0.2


def check_plant(name: str) -> str:
    if name not in PLANT_NAMES:
        raise ConfigError(f"unknown plant {name!r}: expected one of {', '.join(PLANT_NAMES)}")
    return name


def seed_plant(name: str, ts_s: float | None = None) -> ArxModel:
    """The named seed plant at ``ts_s`` (default 0.01 s, the seed's own)."""
    check_plant(name)
    ts = SEED_TS_S if ts_s is None else sample_time(ts_s, "plant sample time", sep=" ")
    if name == "seed-arx":
        return resample_arx(SEED_PLANT, ts)
    return foptd_to_arx(SEED_FOPTD["K"], SEED_FOPTD["tau_s"], SEED_FOPTD["delay_s"], ts)


def seed_stiffness_s2() -> float:
    """The seed vehicle's altitude-loop stiffness ``kP / m`` (s^-2), eq. 2.46 and Appendix B."""
    return SEED_KP_THRUST_N_M / SEED_MASS_KG


def parameter_change(model: ArxModel, fraction: float = SEED_A_CHANGE, drop: bool = True) -> ArxModel:
    """``model`` after a load change: its poles moved, DC gain kept (Figure 4.2).

    The seed reports that a load change moves ``a1`` and ``a2`` markedly and
    ``b1``, ``b2`` little (section 4.1), without giving a size.  logtool moves
    every pole radially in the continuous domain: ``s -> s (1 + fraction)``
    for a drop-off (the lighter vehicle responds faster: ``|a1|`` falls),
    ``s -> s / (1 + fraction)`` for a pick-up, i.e. ``z -> z^(1 + fraction)``;
    poles inside the unit circle stay inside, so the changed model is stable
    whenever the model is.  ``b`` is rescaled to keep the DC gain (the
    stabilised vehicle still holds its set-point).  For the seed ARX at
    0.01 s and ``fraction`` 0.2 (drop): ``a1`` -1.8 -> -1.7625,
    ``a2`` 0.81 -> 0.7766, ``b2`` 0.01 -> 0.0141 (pick-up: ``a1`` -1.8319,
    ``a2`` 0.8390); for the seed FOPTD ``a1`` -0.9331 -> -0.9202.
    """
    if not (isinstance(fraction, (int, float)) and 0 < fraction < 1):
        raise ConfigError(f"parameter change {fraction!r}: expected a fraction between 0 and 1")
    if not model.is_stable:
        raise ConfigError("parameter change of an unstable model: expected a stable plant")
    p = np.roots(np.concatenate(([1.0], model.a)))
    power = (1.0 + fraction) if drop else 1.0 / (1.0 + fraction)
    p_new = np.power(p.astype(complex), power)
    a_new = np.real(np.poly(p_new))[1:]
    moved = ArxModel(model.na, model.nb, model.nk, a=tuple(a_new), b=model.b, ts_s=model.ts_s)
    b_new = np.asarray(model.b, dtype=float) * (moved.a_at_one / model.a_at_one)
    return dataclasses.replace(moved, b=tuple(b_new)).with_static_offset(model.static_offset)
