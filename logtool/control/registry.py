"""Build a controller by name: ``make_controller(name, ts_s, model=None, **params)``.

Names: ``pid``, ``mrac``, ``dmc``, ``admc``, ``admc-smooth``.  ``model`` is the
identified :class:`logtool.sysid.arx.ArxModel` (command -> altitude, see
``docs/replay.md``) that the model-based controllers need (DMC's step response,
MRAC's reference model, ADMC's initial model); PID ignores it.  ``params``
override the defaults of :mod:`logtool.control.config`; invalid values raise
:class:`~logtool.errors.ConfigError`.
"""

from __future__ import annotations

from typing import Any

from ..errors import ConfigError
from .base import Controller
from .config import CONTROLLER_NAMES, check_name, check_ts, make_config

__all__ = ["make_controller", "CONTROLLER_NAMES"]


def make_controller(name: str, ts_s: float, model: Any = None, **params: Any) -> Controller:
    """A fresh controller ``name`` at sample time ``ts_s`` (s).

    Raises
    ------
    ConfigError
        Unknown name, invalid parameter, non-positive ``ts_s``, or a model-based
        controller without a model.
    """
    check_name(name)
    ts_s = check_ts(ts_s)
    config = make_config(name, **params)
    if name == "pid":
        from .pid import PID

        return PID(ts_s, config=config)
    if model is None:
        raise ConfigError(f"controller {name!r} needs an identified model (model=None received)")
    if name == "mrac":
        from .mrac import MRAC

        return MRAC(ts_s, model, config=config)
    if name == "dmc":
        from .dmc import DMC

        return DMC(ts_s, model, config=config)
    from .admc import ADMC

    return ADMC(ts_s, model, config=config, name=name)
