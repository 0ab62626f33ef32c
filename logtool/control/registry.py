"""The controller table: one :class:`ControllerSpec` row per controller, and building one by name.

Everything that names controllers derives from this table: the CLI's choices
and help (``logtool evaluate --controllers``, ``logtool simulate
--controller``), the replay (which controllers take horizons, a measured
disturbance, PID gains), the report's colours, labels and order, the
simulator and ``scripts/make_sample_logs.py``.  Adding a controller is one
module and one row of ``_BUILTIN``, or, from another package, one entry point of
the group ``logtool.controllers`` (:data:`ENTRY_POINT_GROUP`), or a call of
:func:`register` (``docs/controllers.md``).  The table sits on top of the
controllers: it imports their modules, none of them imports it.

The table is cheap to import (no numpy): each factory imports its class
when it builds one, so the CLI can list the names at once.  The entry points
are read once, when the table is first used (:func:`specs`, :func:`names`,
:func:`spec`, ...): a broken one is a :class:`~logtool.errors.LogtoolWarning`
and is left out, never an error.

Rows (in the report's order): ``autopilot`` (no outer controller: the
set-point is the reference), ``pid`` (the comparison PID, tuned for ``model``
by :func:`logtool.control.tuning.tune_pid` unless ``kp``/``ki``/``kd`` are
given), ``pid-table-2.1`` (Table 2.1's thrust-loop gains), ``pid-flown``
(the gains that flew the log: ``kp``, ``ki``, ``kd`` must be given), ``mrac``
(its PID tuned like ``pid``), ``dmc``, ``admc``, ``admc-smooth``.  ``model``
is the identified :class:`logtool.sysid.arx.ArxModel` (command -> altitude,
see ``docs/replay.md``) that the model-based controllers and the tuning need.
``params`` override the defaults of :mod:`logtool.control.config`; invalid
values raise :class:`~logtool.errors.ConfigError`.
"""

from __future__ import annotations

import contextlib
import dataclasses
import functools
import re
import warnings
from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Any, Callable, Iterator, Mapping

from ..errors import ConfigError, LogtoolWarning
from .base import Controller
from .config import (SMOOTH_DEFAULTS, AdmcConfig, CommonConfig, DmcConfig, MracConfig, PidConfig, build_config,
                     check_ts)

__all__ = ["ControllerSpec", "GAIN_RULES", "ENTRY_POINT_GROUP", "register", "unregister", "registered", "spec", "specs", "names",
           "default_names", "check_name", "make_config", "make_controller", "needs_model", "pid_gains"]

_GAIN_KEYS = ("kp", "ki", "kd")
#: ``ControllerSpec.gains``: how a row's PID gains are had.  ``zero``: none, the loop is
#: the plant alone (the autopilot; its closed-loop spectral radius is still reported).
GAIN_RULES = ("tuned", "table-2.1", "flown", "zero")
#: The entry-point group through which an installed package adds rows (docs/controllers.md).
ENTRY_POINT_GROUP = "logtool.controllers"
#: A name the CLI takes as it is: lower case letters and digits, words joined by one '-', '_' or '.'
#: (``pid-table-2.1``), starting with a letter; no space, comma or shell metacharacter.
_NAME = re.compile(r"[a-z][a-z0-9]*(?:[-_.][a-z0-9]+)*")
_COLOUR = re.compile(r"#[0-9a-fA-F]{6}")


@dataclass(frozen=True)
class ControllerSpec:
    """One controller: how to build it and what the replay, CLI, report and simulator need to know.

    Parameters
    ----------
    name : str
        The name in the CLI, the results and the figures: a CLI-safe identifier (lower-case
        letters and digits, words joined by one ``-``, ``_`` or ``.``, starting with a letter).
    config_class : type
        Its frozen config dataclass (:mod:`logtool.control.config`), with ``validate()``.
    factory : callable
        ``factory(ts_s, model, config, **extra) -> Controller``; ``extra`` is
        ``disturbance_step`` (the measured disturbance's step response, eq. 3.87)
        for a row with ``takes_disturbance``, nothing otherwise.
    label : str
        What it is, in words (CLI help, report legend text).
    colour : str
        Its colour in every figure (``#rrggbb``).
    needs_model : bool
        Built only with an identified model (a ``tuned`` PID needs one too, unless its gains are given).
    gains : str or None
        One of :data:`GAIN_RULES` for a PID-family row (its gains are reported), None otherwise.
    has_horizons : bool
        A DMC-family controller: ``p``, ``c``, ``n_model`` (:class:`~logtool.control.base.HorizonController`),
        chosen by the replay's ``horizons``.
    takes_disturbance : bool
        Accepts a measured disturbance: built with ``disturbance_step`` and stepped with ``disturbance``.
    supervised : bool
        Has the eq. 4.1 supervisor, calibrated on the before/after-release models (``calibrate``).
    simulated : bool
        The simulator can fly it (``logtool simulate --controller``).
    default : bool
        In the default comparison (``logtool evaluate`` without ``--controllers``).
    defaults : mapping
        Overrides of the config class's defaults for this row (Table 4.2 for ``admc-smooth``).
    sample_params : mapping or None
        Its parameters in the bundled sample flights (``scripts/make_sample_logs.py``); None: not flown there.
    """

    name: str
    config_class: type
    factory: Callable[..., Controller]
    label: str
    colour: str
    needs_model: bool = False
    gains: str | None = None
    has_horizons: bool = False
    takes_disturbance: bool = False
    supervised: bool = False
    simulated: bool = True
    default: bool = False
    defaults: Mapping[str, Any] = field(default_factory=dict)
    sample_params: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and _NAME.fullmatch(self.name)):
            raise ConfigError(f"controller name {self.name!r}: expected a CLI-safe identifier: lower-case letters "
                              "and digits, words joined by one '-', '_' or '.', starting with a letter (e.g. 'p-only')")
        if not (isinstance(self.colour, str) and _COLOUR.fullmatch(self.colour)):
            raise ConfigError(f"controller {self.name!r}: colour={self.colour!r}: expected '#rrggbb', '#' and six "
                              "hexadecimal digits (e.g. '#1f77b4')")
        if self.gains is not None and self.gains not in GAIN_RULES:
            raise ConfigError(f"controller {self.name!r}: gains={self.gains!r}: expected one of "
                              f"{', '.join(GAIN_RULES)} or None")
        if not (dataclasses.is_dataclass(self.config_class) and isinstance(self.config_class, type)
                and callable(getattr(self.config_class, "validate", None))):
            raise ConfigError(f"controller {self.name!r}: config_class={self.config_class!r}: expected a config "
                              "dataclass with validate() (a subclass of CommonConfig)")
        if not callable(self.factory):
            raise ConfigError(f"controller {self.name!r}: factory={self.factory!r}: expected a callable")
        if not (isinstance(self.label, str) and self.label.strip()):
            raise ConfigError(f"controller {self.name!r}: label={self.label!r}: expected a description in words")
        object.__setattr__(self, "defaults", MappingProxyType(dict(self.defaults)))
        if self.sample_params is not None:
            object.__setattr__(self, "sample_params", MappingProxyType(dict(self.sample_params)))

    def to_dict(self) -> dict:
        """The row's plain facts (no factory, no class): for listings and ``--json``."""
        return {"name": self.name, "config_class": self.config_class.__name__, "label": self.label,
                "colour": self.colour, "needs_model": self.needs_model, "gains": self.gains,
                "has_horizons": self.has_horizons, "takes_disturbance": self.takes_disturbance,
                "supervised": self.supervised, "simulated": self.simulated, "default": self.default,
                "defaults": dict(self.defaults),
                "sample_params": None if self.sample_params is None else dict(self.sample_params)}


# --- the factories: each imports its class when it builds one -------------------------------

def _autopilot(ts_s, model, config):
    from .autopilot import Autopilot

    return Autopilot(ts_s, config=config)


def _pid(ts_s, model, config, *, name: str):
    from .pid import PID

    c = PID(ts_s, config=config)
    c.name = name
    return c


def _mrac(ts_s, model, config):
    from .mrac import MRAC

    return MRAC(ts_s, model, config=config)


def _dmc(ts_s, model, config, disturbance_step=None):
    from .dmc import DMC

    return DMC(ts_s, model, config=config, disturbance_step=disturbance_step)


def _admc(ts_s, model, config, disturbance_step=None, *, name: str):
    from .admc import ADMC

    return ADMC(ts_s, model, config=config, name=name, disturbance_step=disturbance_step)


#: The sample flights' "adjusted PID" (section 4.5.2, whose gains the seed does not give):
#: Table 2.1's kp 8.15 was tuned for thrust, not for an altitude command, and makes the outer
#: loop so stiff that the release hardly shows.  MRAC keeps it ("the PID part is maintained", 4.5.3).
ADJUSTED_PID = {"kp": 0.5, "ki": 0.25, "kd": 0.0}

# colours: the Okabe-Ito palette (colour-blind safe; logtool.report.interactive.OKABE_ITO), the
# autopilot black (drawn dashed: the baseline every controller is compared with); no two rows alike
_BUILTIN = (
    ControllerSpec("autopilot", CommonConfig, _autopilot, "autopilot alone (no outer controller)", "#000000",
                   gains="zero", default=True),
    ControllerSpec("pid", PidConfig, functools.partial(_pid, name="pid"), "PID tuned for the plant (SIMC)",
                   "#0072B2", gains="tuned", default=True, sample_params=ADJUSTED_PID),
    ControllerSpec("pid-table-2.1", PidConfig, functools.partial(_pid, name="pid-table-2.1"),
                   "PID with the seed's thrust-loop gains (Table 2.1)", "#56B4E9", gains="table-2.1"),
    ControllerSpec("pid-flown", PidConfig, functools.partial(_pid, name="pid-flown"),
                   "PID with the gains that flew the log", "#F0E442", gains="flown"),
    ControllerSpec("mrac", MracConfig, _mrac, "MRAC (adaptive PID, section 4.1.2)", "#E69F00", needs_model=True,
                   gains="tuned", default=True, sample_params=ADJUSTED_PID),
    ControllerSpec("dmc", DmcConfig, _dmc, "DMC (section 3.2)", "#009E73", needs_model=True, has_horizons=True,
                   takes_disturbance=True, default=True),
    ControllerSpec("admc", AdmcConfig, functools.partial(_admc, name="admc"), "ADMC (sections 3.3, 4.1.1)",
                   "#D55E00", needs_model=True, has_horizons=True, takes_disturbance=True, supervised=True,
                   default=True, sample_params={}),
    ControllerSpec("admc-smooth", AdmcConfig, functools.partial(_admc, name="admc-smooth"),
                   "smoothed ADMC (section 4.4.2, Table 4.2)", "#CC79A7", needs_model=True, has_horizons=True,
                   takes_disturbance=True, supervised=True, default=True, defaults=SMOOTH_DEFAULTS,
                   sample_params={}),
)

_TABLE: dict[str, ControllerSpec] = {s.name: s for s in _BUILTIN}
#: whether the entry points have been read into the table (once per process, at its first use)
_ENTRY_POINTS_READ = False


def _rows_of(obj: Any) -> tuple[ControllerSpec, ...]:
    """An entry point's object as rows: a :class:`ControllerSpec` or an iterable of them."""
    rows = (obj,) if isinstance(obj, ControllerSpec) else tuple(obj) if isinstance(obj, (list, tuple)) else None
    if rows is None or not all(isinstance(r, ControllerSpec) for r in rows):
        raise ConfigError(f"it gives {type(obj).__name__}: expected a ControllerSpec or a list of them")
    return rows


def _read_entry_points() -> None:
    """Add the rows of the ``logtool.controllers`` entry points; warn about and skip a broken one."""
    from importlib.metadata import entry_points

    for ep in entry_points(group=ENTRY_POINT_GROUP):
        try:
            rows = _rows_of(ep.load())
        except Exception as exc:  # a plug-in's failure, whatever it is, must not stop logtool
            warnings.warn(f"controller entry point {ep.name!r} ({ep.value}) skipped: {type(exc).__name__}: {exc}",
                          LogtoolWarning, stacklevel=3)
            continue
        for row in rows:
            if row.name in _TABLE:
                warnings.warn(f"controller entry point {ep.name!r} ({ep.value}): controller {row.name!r} "
                              "is already in the table; its row is skipped", LogtoolWarning, stacklevel=3)
            else:
                _TABLE[row.name] = row


def _table() -> dict[str, ControllerSpec]:
    """The table, with the entry points' rows once they have been read (at the first use)."""
    global _ENTRY_POINTS_READ
    if not _ENTRY_POINTS_READ:
        _ENTRY_POINTS_READ = True
        _read_entry_points()
    return _TABLE


def register(row: ControllerSpec, *, replace: bool = False) -> ControllerSpec:
    """Add ``row`` to the table (after the others); an existing name only with ``replace``."""
    if not isinstance(row, ControllerSpec):
        raise ConfigError(f"register({row!r}): expected a ControllerSpec")
    table = _table()
    if row.name in table and not replace:
        raise ConfigError(f"controller {row.name!r} is already registered (replace=True to change its row)")
    table[row.name] = row
    return row


def unregister(name: str) -> ControllerSpec:
    """Remove controller ``name`` from the table and return its row."""
    return _table().pop(check_name(name))


@contextlib.contextmanager
def registered(row: ControllerSpec) -> Iterator[ControllerSpec]:
    """``with registered(row):`` the table holds ``row`` inside the block only."""
    register(row)
    try:
        yield row
    finally:
        _table().pop(row.name, None)


def specs() -> tuple[ControllerSpec, ...]:
    """Every row, in the table's order (the report's): the built-in rows, then the entry points'."""
    return tuple(_table().values())


def names(*, simulated: bool | None = None) -> tuple[str, ...]:
    """The controllers' names in the table's order (``simulated=True``: those the simulator flies)."""
    return tuple(s.name for s in _table().values() if simulated is None or s.simulated == simulated)


def default_names() -> tuple[str, ...]:
    """The default comparison: the rows marked ``default`` (the stock autopilot alone and the seed's five)."""
    return tuple(s.name for s in _table().values() if s.default)


def check_name(name: str) -> str:
    """``name`` when it is in the table, else a :class:`ConfigError` naming the choices."""
    table = _table()
    if name not in table:
        raise ConfigError(f"unknown controller {name!r}: expected one of {', '.join(table)}")
    return name


def spec(name: str) -> ControllerSpec:
    """The row of controller ``name``."""
    return _table()[check_name(name)]


def make_config(name: str, **params: Any):
    """The validated config of controller ``name``: its row's defaults, then ``params``."""
    row = spec(name)
    return build_config(row.config_class, params, defaults=row.defaults, owner=name)


def pid_gains(name: str, model: Any = None, params: dict | None = None):
    """The :class:`~logtool.control.tuning.PidGains` controller ``name`` runs with and their source.

    None for a row without PID gains (and the autopilot's ``zero``).  ``tuned``
    (``pid``, ``mrac``): tuned for ``model`` by the config's ``tuning`` rule;
    gains given in ``params`` win (each one named in the source).
    ``table-2.1``: Table 2.1.  ``flown``: ``params`` must hold all three
    (the replay takes them from the log's sidecar).
    """
    from .tuning import TABLE_2_1, PidGains, tune_pid

    rule = spec(name).gains
    params = dict(params or {})
    given = {k: float(params[k]) for k in _GAIN_KEYS if k in params}
    if rule == "table-2.1":
        g = dict(TABLE_2_1, **given)
        src = "Table 2.1 (eq. 2.46 thrust-loop gains)" + (
            f"; {', '.join(given)} from the parameters" if given else "")
        return PidGains(g["kp"], g["ki"], g["kd"], src)
    if rule == "flown":
        if len(given) < 3:
            raise ConfigError(f"controller {name!r} needs the gains that flew the log (kp, ki, kd): "
                              "its source log's sidecar has none")
        return PidGains(given["kp"], given["ki"], given["kd"], "the flown gains (kp, ki, kd given)")
    if rule != "tuned":
        return None
    if len(given) == 3:
        return PidGains(given["kp"], given["ki"], given["kd"], "given (kp, ki, kd from the parameters)")
    t = tune_pid(model, make_config(name, **params).tuning)
    g = {"kp": t.kp, "ki": t.ki, "kd": t.kd, **given}
    return PidGains(g["kp"], g["ki"], g["kd"],
                    t.source + (f"; {', '.join(given)} from the parameters" if given else ""))


def needs_model(name: str, params: Mapping[str, Any] | None = None) -> bool:
    """Whether controller ``name`` with ``params`` can be built only with a model (a tuned PID without its gains)."""
    row = spec(name)
    return row.needs_model or (row.gains == "tuned" and not all(k in (params or {}) for k in _GAIN_KEYS))


def make_controller(name: str, ts_s: float, model: Any = None, *, disturbance_step: Any = None,
                    **params: Any) -> Controller:
    """A fresh controller ``name`` at sample time ``ts_s`` (s).

    ``disturbance_step``: the measured disturbance's step response, for a
    row that ``takes_disturbance`` (eq. 3.87 feed-forward).

    Raises
    ------
    ConfigError
        Unknown name, invalid parameter, non-positive ``ts_s``, a model-based
        controller (or the tuned ``pid``) without a model, ``pid-flown``
        without gains, a disturbance for a controller that takes none.
    """
    row = spec(name)
    ts_s = check_ts(ts_s)
    config = make_config(name, **params)
    gains = pid_gains(name, model, params) if row.gains not in (None, "zero") else None
    if gains is not None:
        config = dataclasses.replace(config, kp=gains.kp, ki=gains.ki, kd=gains.kd).validate()
    if row.needs_model and model is None:
        raise ConfigError(f"controller {name!r} needs an identified model (model=None received)")
    extra = {}
    if disturbance_step is not None:
        if not row.takes_disturbance:
            raise ConfigError(f"controller {name!r} takes no measured disturbance (disturbance_step given)")
        extra["disturbance_step"] = disturbance_step
    c = row.factory(ts_s, model, config, **extra)
    if gains is not None:
        c.gains = gains
    return c
