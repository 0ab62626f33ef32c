"""Build a controller by name: ``make_controller(name, ts_s, model=None, **params)``.

Names (:data:`~logtool.control.config.CONTROLLER_NAMES`): ``autopilot`` (no
outer controller: the set-point is the reference), ``pid`` (the comparison
PID, tuned for ``model`` by :func:`logtool.control.tuning.tune_pid` unless
``kp``/``ki``/``kd`` are given), ``pid-table-2.1`` (Table 2.1's thrust-loop
gains), ``pid-flown`` (the gains that flew the log: ``kp``, ``ki``, ``kd``
must be given), ``mrac`` (its PID tuned like ``pid``), ``dmc``, ``admc``,
``admc-smooth``.  ``model`` is the identified
:class:`logtool.sysid.arx.ArxModel` (command -> altitude, see
``docs/replay.md``) that the model-based controllers and the tuning need.
``params`` override the defaults of :mod:`logtool.control.config`; invalid
values raise :class:`~logtool.errors.ConfigError`.
"""

from __future__ import annotations

import dataclasses
from typing import Any

from ..errors import ConfigError
from .base import Controller
from .config import CONTROLLER_NAMES, check_name, check_ts, make_config
from .tuning import TABLE_2_1, PidGains, tune_pid

__all__ = ["make_controller", "pid_gains", "CONTROLLER_NAMES"]

_GAIN_KEYS = ("kp", "ki", "kd")


def pid_gains(name: str, model: Any = None, params: dict | None = None) -> PidGains | None:
    """The PID gains controller ``name`` runs with and their source (None for non-PID controllers).

    ``pid`` / ``mrac``: tuned for ``model`` by the config's ``tuning`` rule;
    gains given in ``params`` win (each one named in the source).
    ``pid-table-2.1``: Table 2.1.  ``pid-flown``: ``params`` must hold all
    three (the replay takes them from the log's sidecar).
    """
    params = dict(params or {})
    given = {k: float(params[k]) for k in _GAIN_KEYS if k in params}
    if name == "pid-table-2.1":
        g = dict(TABLE_2_1, **given)
        src = "Table 2.1 (eq. 2.46 thrust-loop gains)" + (
            f"; {', '.join(given)} from the parameters" if given else "")
        return PidGains(g["kp"], g["ki"], g["kd"], src)
    if name == "pid-flown":
        if len(given) < 3:
            raise ConfigError("controller 'pid-flown' needs the gains that flew the log (kp, ki, kd): "
                              "its source log's sidecar has none")
        return PidGains(given["kp"], given["ki"], given["kd"], "the flown gains (kp, ki, kd given)")
    if name not in ("pid", "mrac"):
        return None
    if len(given) == 3:
        return PidGains(given["kp"], given["ki"], given["kd"], "given (kp, ki, kd from the parameters)")
    rule = make_config(name, **params).tuning
    t = tune_pid(model, rule)
    g = {"kp": t.kp, "ki": t.ki, "kd": t.kd, **given}
    return PidGains(g["kp"], g["ki"], g["kd"],
                    t.source + (f"; {', '.join(given)} from the parameters" if given else ""))


def make_controller(name: str, ts_s: float, model: Any = None, **params: Any) -> Controller:
    """A fresh controller ``name`` at sample time ``ts_s`` (s).

    Raises
    ------
    ConfigError
        Unknown name, invalid parameter, non-positive ``ts_s``, a model-based
        controller (or the tuned ``pid``) without a model, ``pid-flown``
        without gains.
    """
    check_name(name)
    ts_s = check_ts(ts_s)
    config = make_config(name, **params)
    if name == "autopilot":
        from .autopilot import Autopilot

        return Autopilot(ts_s, config=config)
    gains = pid_gains(name, model, params) if name in ("pid", "pid-table-2.1", "pid-flown", "mrac") else None
    if gains is not None:
        config = dataclasses.replace(config, kp=gains.kp, ki=gains.ki, kd=gains.kd).validate()
    if name in ("pid", "pid-table-2.1", "pid-flown"):
        from .pid import PID

        c = PID(ts_s, config=config)
        c.name = name
        c.gains = gains
        return c
    if model is None:
        raise ConfigError(f"controller {name!r} needs an identified model (model=None received)")
    if name == "mrac":
        from .mrac import MRAC

        c = MRAC(ts_s, model, config=config)
        c.gains = gains
        return c
    if name == "dmc":
        from .dmc import DMC

        return DMC(ts_s, model, config=config)
    from .admc import ADMC

    return ADMC(ts_s, model, config=config, name=name)
