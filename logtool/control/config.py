"""Every controller parameter in one place, with its default and its source.

Each controller's constructor takes its frozen config dataclass (or keyword
overrides of its defaults, which :func:`config_for` turns into one); it imports
nothing from the controller table.  :func:`build_config` builds and validates a
config from keyword overrides; the table's
:func:`logtool.control.registry.make_config` calls it with a row's own defaults
(the ``--config`` JSON of ``logtool evaluate``, the ``**params`` of
:func:`logtool.control.registry.make_controller`).  Invalid values raise
:class:`~logtool.errors.ConfigError` with the value received and what was
expected.

``autopilot`` has no parameter but the common ones: it commands the
reference (the stock autopilot alone, no outer controller).

Common to all controllers (the outer altitude loop of ``docs/replay.md``):

``max_correction_m`` (2.0)
    The command is saturated to ``[r - max_correction_m, r + max_correction_m]``
    around the reference ``r`` (metres).  It plays the part of the seed's
    saturation block (Figure 2.4) and of ArduPilot's position-error leash; it
    is also the "allowed range" that the tanh smoothing of eq. 4.4 maps onto
    the 1000..2000 us scale (:mod:`logtool.control.smoothing`).
``u_min_m`` / ``u_max_m`` (-inf / inf)
    Absolute bounds on the altitude command (for instance 0 for the ground).

PID (eq. 2.46): ``kp``, ``ki`` (1/s), ``kd`` (s); the class defaults are
Table 2.1's 8.15, 3.4, 0.28, the seed's *thrust-loop* gains (controller
``pid-table-2.1``).  The comparison PID ``pid`` (and MRAC's PID) is instead
tuned for the plant under test by ``tuning`` (``"simc"`` default, or
``"ziegler-nichols"``; :mod:`logtool.control.tuning` says why) unless the
gains are given; ``pid-flown`` takes the gains that flew the log (the
sidecar's).  ``tau_d_s`` derivative filter time constant (None: one sample time),
``antiwindup`` ``"conditional"`` (default) or ``"back-calculation"``,
``tt_s`` back-calculation tracking time constant (None: sqrt(kd/ki) clipped
to at least one sample, the usual Astrom-Hagglund choice).

DMC (section 3.2, defaults of section 3.2.10): ``p`` 5 (prediction horizon),
``c`` 5 (control horizon, c <= p), ``r`` 0.5 (move suppression), ``alpha``
0.7 (reference-trajectory aggression, eq. 3.55), ``n_model`` number of
step-response coefficients (None: until the step response has settled, at most
400), ``constrained`` False, ``du_max_m`` bound on each move (inf),
``qp`` ``"osqp"`` or ``"clip"`` (how bounds are enforced when constrained),
``resample_settle_point`` None (the step model at the plant's rate) or the
point by which the resampled step model has settled (the controller then moves
every ``m`` samples, :func:`logtool.control.dmc.resample_factor`).
``p``, ``c`` and ``n_model`` are at most ``MAX_HORIZON`` (10 000).

MRAC (section 4.1.2): the PID gains above, ``gamma`` 0.1 (the seed's
adaptation gain C), ``theta0`` 1.0 initial adaptive gain, ``theta_min`` /
``theta_max`` 0.2 / 5.0 projection bounds, ``dead_zone_m`` 0.05 (m, no
adaptation while the plant-model error is inside it), C counted per time
constant of the reference model, ``norm_m2`` 0.01 (m^2, the
normalisation of the MIT rule, see :mod:`logtool.control.mrac`).

ADMC (sections 3.3, 4.1.1): the DMC fields, ``lam`` 0.98 and ``rho`` 1000 (RLS,
eq. 3.41-3.45), ``mode`` ``"supervisor"`` (eq. 4.1 scaling) or ``"full"``
(step response recomputed from the RLS model), ``mechanism``
``"disturbance"`` (section 4.1.1, Figure 4.3: k, with its sign, scales the
disturbance step response fed forward in the prediction) or ``"plant"`` (k
scales the plant's step response, kept in ``k_min .. k_max``), ``k_gain`` None (the
slope of the a1 -> k map; None derives it from the model, see
:mod:`logtool.control.admc`), ``k_min`` / ``k_max`` 0.8 / 1.25 (plant mechanism),
``deadband_a1`` 0.01 and ``deadband_sd`` 4.0 (the dead band on the change of
a1 is the larger of 0.01 and 4 standard deviations of the RLS a1 over the
second half of the warm-up: in closed loop under measurement noise the
equation-error RLS scatters, and only a change beyond that scatter counts),
``excitation_m`` 0.02 (m, standard deviation of the Figure 3.4 perturbation
added to the command; the seed gives no amplitude: 0.02 m is the replay's
default noise level, a tenth of the +/-0.15 m compensation band at the
output of a DC-gain-1 plant) and ``excitation_seed`` 0, ``warmup_s`` 8.0 s before the supervisor acts
(the RLS from theta(0) = 0 needs ~5 s of the seed's 0.01-s plant to
converge; the hover reference a1 and its scatter are taken over the last
quarter of the warm-up; 8 s fits inside the replay's 10 s of hover),
``update_every`` 1 (full mode: recompute every N samples).

Smoothed ADMC (section 4.4.2, Table 4.2): as ADMC with ``p`` 4, ``c`` 2,
``r`` 0.5, ``alpha`` 0.82, ``n_model`` 8 resampled so that it has settled by
its third point (``resample_settle_point`` 3: "steady state from the third
point"), and ``tanh_k`` 1.0 (the k of
eq. 4.4 on the normalised command).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, fields
from typing import Any, Mapping

from ..errors import ConfigError
from ..numbers import integer, number, refuse, sample_time

__all__ = ["TUNING_RULES", "MAX_HORIZON", "SMOOTH_DEFAULTS", "CommonConfig", "PidConfig", "MracConfig",
           "DmcConfig", "AdmcConfig", "check_ts", "build_config", "config_for"]

#: the rules by which ``pid`` and ``mrac`` are tuned for the plant (logtool.control.tuning)
TUNING_RULES = ("simc", "ziegler-nichols")


def check_ts(ts_s: Any) -> float:
    """Return ``ts_s`` as a float, refusing a non-positive or non-finite sample time."""
    return sample_time(ts_s)


def _num(name: str, value: Any) -> float:
    return number(name, value, finite=False)


def _finite(name: str, value: Any) -> float:
    """``value`` as a float, refusing NaN and infinity (``--config`` JSON may hold NaN)."""
    return number(name, value)


def _int(name: str, value: Any, lo: int = 1, hi: int | None = None) -> int:
    v = integer(name, value, lo, integral_float=True)
    if hi is not None and v > hi:
        refuse(name, value, f"an integer between {lo} and {hi}")
    return v


#: Upper bound on DMC's p, c and n_model: arrays and matrices grow with them (a
#: p of 1e9 asked for 16 GB); the tuning rule gives p of a few hundred (eq. 3.106).
MAX_HORIZON = 10_000


@dataclass(frozen=True)
class CommonConfig:
    """Saturation of the altitude command, shared by every controller."""

    max_correction_m: float = 2.0
    u_min_m: float = -math.inf
    u_max_m: float = math.inf

    def _validate_common(self) -> None:
        if not (_num("max_correction_m", self.max_correction_m) > 0.0):
            raise ConfigError(f"max_correction_m={self.max_correction_m!r}: expected > 0 metres")
        if not (_num("u_min_m", self.u_min_m) < _num("u_max_m", self.u_max_m)):
            raise ConfigError(
                f"u_min_m={self.u_min_m!r}, u_max_m={self.u_max_m!r}: expected u_min_m < u_max_m"
            )

    def validate(self) -> "CommonConfig":
        self._validate_common()
        return self

    def to_dict(self) -> dict:
        return dataclasses.asdict(self)


@dataclass(frozen=True)
class PidConfig(CommonConfig):
    """PID of eq. 2.46 with the gains of Table 2.1."""

    kp: float = 8.15
    ki: float = 3.4
    kd: float = 0.28
    tau_d_s: float | None = None
    antiwindup: str = "conditional"
    tt_s: float | None = None
    #: how ``pid`` / ``mrac`` are tuned for the plant when kp, ki, kd are not given
    tuning: str = "simc"

    def validate(self) -> "PidConfig":
        self._validate_common()
        if self.tuning not in TUNING_RULES:
            raise ConfigError(f"tuning={self.tuning!r}: expected one of {', '.join(TUNING_RULES)}")
        for name in ("kp", "ki", "kd"):
            if _finite(name, getattr(self, name)) < 0.0:
                raise ConfigError(f"{name}={getattr(self, name)!r}: expected a gain >= 0")
        if self.tau_d_s is not None and not (_num("tau_d_s", self.tau_d_s) > 0.0):
            raise ConfigError(f"tau_d_s={self.tau_d_s!r}: expected a positive time constant (s) or null")
        if self.tt_s is not None and not (_num("tt_s", self.tt_s) > 0.0):
            raise ConfigError(f"tt_s={self.tt_s!r}: expected a positive time constant (s) or null")
        if self.antiwindup not in ("conditional", "back-calculation"):
            raise ConfigError(
                f"antiwindup={self.antiwindup!r}: expected 'conditional' or 'back-calculation'"
            )
        return self


@dataclass(frozen=True)
class MracConfig(PidConfig):
    """MRAC of section 4.1.2: a PID whose output gain is adapted by the MIT rule."""

    gamma: float = 0.1
    theta0: float = 1.0
    theta_min: float = 0.2
    theta_max: float = 5.0
    norm_m2: float = 0.01
    dead_zone_m: float = 0.05

    def validate(self) -> "MracConfig":
        super().validate()
        if _finite("gamma", self.gamma) < 0.0:
            raise ConfigError(f"gamma={self.gamma!r}: expected an adaptation gain >= 0")
        if not (_num("norm_m2", self.norm_m2) > 0.0):
            raise ConfigError(f"norm_m2={self.norm_m2!r}: expected a positive normalisation (m^2)")
        if _finite("dead_zone_m", self.dead_zone_m) < 0.0:
            raise ConfigError(f"dead_zone_m={self.dead_zone_m!r}: expected a dead zone >= 0 (m)")
        if not (0.0 < _num("theta_min", self.theta_min) <= _num("theta0", self.theta0)
                <= _num("theta_max", self.theta_max)):
            raise ConfigError(
                f"theta_min={self.theta_min!r}, theta0={self.theta0!r}, theta_max={self.theta_max!r}:"
                " expected 0 < theta_min <= theta0 <= theta_max"
            )
        return self


@dataclass(frozen=True)
class DmcConfig(CommonConfig):
    """DMC of section 3.2 with the defaults of section 3.2.10."""

    p: int = 5
    c: int = 5
    r: float = 0.5
    alpha: float = 0.7
    n_model: int | None = None
    constrained: bool = False
    du_max_m: float = math.inf
    qp: str = "osqp"
    #: resample the step model so it settles by this point (Table 4.2: 3); None: plant rate
    resample_settle_point: int | None = None

    def validate(self) -> "DmcConfig":
        self._validate_common()
        p = _int("p", self.p, hi=MAX_HORIZON)
        c = _int("c", self.c, hi=MAX_HORIZON)
        if c > p:
            raise ConfigError(f"control horizon c={self.c!r} > prediction horizon p={self.p!r}: expected c <= p")
        if _num("r", self.r) < 0.0 or not math.isfinite(self.r):
            raise ConfigError(f"move suppression r={self.r!r}: expected a finite number >= 0")
        a = _num("alpha", self.alpha)
        if not (0.0 <= a < 1.0):
            raise ConfigError(f"aggression factor alpha={self.alpha!r}: expected 0 <= alpha < 1")
        if self.n_model is not None:
            n = _int("n_model", self.n_model, hi=MAX_HORIZON)
            if n < p:
                raise ConfigError(f"n_model={self.n_model!r}: expected at least p={p} step-response points")
        if not (_num("du_max_m", self.du_max_m) > 0.0):
            raise ConfigError(f"du_max_m={self.du_max_m!r}: expected a positive move bound (m)")
        if self.qp not in ("osqp", "clip"):
            raise ConfigError(f"qp={self.qp!r}: expected 'osqp' or 'clip'")
        if not isinstance(self.constrained, bool):
            raise ConfigError(f"constrained={self.constrained!r}: expected true or false")
        if self.resample_settle_point is not None:
            if self.n_model is None:
                raise ConfigError(f"resample_settle_point={self.resample_settle_point!r} needs n_model "
                                  "(the number of resampled step-response points)")
            _int("resample_settle_point", self.resample_settle_point, hi=int(self.n_model))
        return self


@dataclass(frozen=True)
class AdmcConfig(DmcConfig):
    """ADMC of sections 3.3 and 4.1.1: DMC, RLS and the eq. 4.1 supervisor."""

    lam: float = 0.98
    rho: float = 1000.0
    mode: str = "supervisor"
    #: what the supervisor's k scales: "disturbance" (section 4.1.1) or "plant" (the eq. 4.1 variant)
    mechanism: str = "disturbance"
    k_gain: float | None = None
    k_min: float = 0.8
    k_max: float = 1.25
    deadband_a1: float = 0.01
    deadband_sd: float = 4.0
    excitation_m: float = 0.02
    excitation_seed: int = 0
    warmup_s: float = 8.0
    update_every: int = 1
    smooth: bool = False
    tanh_k: float = 1.0

    def validate(self) -> "AdmcConfig":
        super().validate()
        lam = _num("lam", self.lam)
        if not (0.0 < lam <= 1.0):
            raise ConfigError(f"forgetting factor lambda={self.lam!r}: expected 0 < lambda <= 1")
        if not (_finite("rho", self.rho) > 0.0):
            raise ConfigError(f"rho={self.rho!r}: expected a positive initial covariance scale")
        if self.mode not in ("supervisor", "full"):
            raise ConfigError(f"mode={self.mode!r}: expected 'supervisor' or 'full'")
        if self.mechanism not in ("disturbance", "plant"):
            raise ConfigError(f"mechanism={self.mechanism!r}: expected 'disturbance' or 'plant'")
        if self.k_gain is not None:
            _finite("k_gain", self.k_gain)
        if not (0.0 < _num("k_min", self.k_min) <= 1.0 <= _num("k_max", self.k_max)):
            raise ConfigError(
                f"k_min={self.k_min!r}, k_max={self.k_max!r}: expected 0 < k_min <= 1 <= k_max"
            )
        if _finite("deadband_a1", self.deadband_a1) < 0.0:
            raise ConfigError(f"deadband_a1={self.deadband_a1!r}: expected >= 0")
        if _finite("deadband_sd", self.deadband_sd) < 0.0:
            raise ConfigError(f"deadband_sd={self.deadband_sd!r}: expected >= 0 (standard deviations)")
        if _finite("excitation_m", self.excitation_m) < 0.0:
            raise ConfigError(f"excitation_m={self.excitation_m!r}: expected a perturbation amplitude >= 0 (m)")
        _int("excitation_seed", self.excitation_seed, lo=0)
        if not (_finite("warmup_s", self.warmup_s) >= 0.0):
            raise ConfigError(f"warmup_s={self.warmup_s!r}: expected a duration >= 0 s")
        _int("update_every", self.update_every)
        if not (_num("tanh_k", self.tanh_k) > 0.0):
            raise ConfigError(f"tanh_k={self.tanh_k!r}: expected > 0")
        return self


#: Table 4.2 (section 4.4.2): the smoothed ADMC's own defaults.
SMOOTH_DEFAULTS = {"p": 4, "c": 2, "r": 0.5, "alpha": 0.82, "n_model": 8, "smooth": True,
                   "resample_settle_point": 3}


def _nullable(f: dataclasses.Field) -> bool:
    """Whether config field ``f`` may be None: its annotation says so (``float | None``)."""
    return "None" in str(f.type)


def build_config(cls: type, params: Mapping[str, Any], *, defaults: Mapping[str, Any] | None = None,
                 owner: str = "") -> Any:
    """The validated config ``cls(**defaults, **params)``.

    Parameters
    ----------
    cls : type
        A frozen config dataclass with ``validate()`` (a :class:`CommonConfig`).
    params : mapping
        Overrides of its fields.
    defaults : mapping, optional
        Overrides of the class's defaults, applied before ``params`` (a table row's ``defaults``).
    owner : str
        The controller named in the messages.

    Raises
    ------
    ConfigError
        A parameter that is not a field of ``cls``, a null for a field that takes none, an invalid value.
    """
    known = {f.name: f for f in fields(cls)}
    whose = f" for controller {owner!r}" if owner else f" of {cls.__name__}"
    unknown = sorted(set(params) - set(known))
    if unknown:
        raise ConfigError(f"unknown parameter(s) {', '.join(unknown)}{whose}: expected some of "
                          f"{', '.join(sorted(known))}")
    merged = {**(defaults or {}), **params}
    for key, value in merged.items():
        if value is None and not _nullable(known[key]):
            raise ConfigError(f"{key}=null{whose}: expected a value")
    return cls(**merged).validate()


def config_for(cls: type, config: Any, params: Mapping[str, Any], *, owner: str) -> Any:
    """A constructor's config: ``config`` itself (a ``cls``), or one built from ``params`` (:func:`build_config`).

    Raises
    ------
    ConfigError
        ``config`` is not a ``cls``, or both ``config`` and ``params`` are given.
    """
    if config is None:
        return build_config(cls, params, owner=owner)
    if not isinstance(config, cls):
        raise ConfigError(f"controller {owner!r}: config={type(config).__name__}(...): expected a {cls.__name__}")
    if params:
        raise ConfigError(f"controller {owner!r}: config and parameter(s) {', '.join(sorted(params))} given: "
                          "expected one of them")
    return config
