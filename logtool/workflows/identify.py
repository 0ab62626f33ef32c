"""``logtool identify``: logs read, identified (:mod:`logtool.sysid.pipeline`), model files written.

:func:`identify_logs` reads the logs (paths, or logs already read) and
identifies them as one model; :func:`identify_file` writes it
(:func:`write_model`; :func:`load_model` reads one back);
:func:`identify_each` identifies every log on its own into
``<folder>/<stem>.model.json``, in parallel, one failing log isolated from
the others.  User options are checked up front, and errors name the CLI's
flags (:mod:`logtool.workflows.flags`).
"""

from __future__ import annotations

import dataclasses
import time
import warnings
from dataclasses import dataclass
from pathlib import Path

from .._jsonio import atomic_files_into, output_dir, sha256_file
from .._parallel import check_jobs, run_jobs
from ..errors import ConfigError, LogtoolError
from ..sysid import pipeline
from ..formats.model import LoopSection, read_model_file, write_model_file
from ..sysid.model import IdentifiedModel
from .flags import flagged, naming_flags

#: the defaults of :func:`identify_logs`'s options that :func:`check_options` looks at
_CHECKED = {"offset": "segment", "foptd": "two-point", "na": 2, "nb": 2, "nk": 1, "ts_s": None}


def check_options(**options) -> None:
    """The identification options of ``options`` checked once, up front, naming the flags.

    :func:`logtool.sysid.pipeline.check_options` on ``offset``, ``foptd``,
    ``na``, ``nb``, ``nk`` and ``ts_s``, and ``foptd_max_nfev`` positive.
    """
    with naming_flags():
        pipeline.check_options(**{k: options.get(k, v) for k, v in _CHECKED.items()})
        n = options.get("foptd_max_nfev")
        if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
            raise ConfigError(f"`foptd_max_nfev` {n!r}: expected a positive number of evaluations")


def load_model(path) -> IdentifiedModel:
    """Read a model file written by ``logtool identify`` (version 2, or 1 migrated;
    :func:`logtool.formats.model.read_model_file`)."""
    return IdentifiedModel(read_model_file(path))


def write_model(model: IdentifiedModel, path) -> Path:
    """Write ``model``'s file atomically (:func:`logtool.formats.model.write_model_file`), from the
    dictionary the CLI's summary reads too (``model.doc``: made once)."""
    return write_model_file(model.file, path, model.doc)


def read(log):
    """``log`` read (:func:`logtool.io.read_log`) when it is a path; a log already read as it is."""
    from ..io import read_log

    return read_log(log) if isinstance(log, (str, Path)) else log


def identify_logs(logs, validate=None, **options) -> IdentifiedModel:
    """The whole of ``logtool identify`` on one or more logs (paths or :class:`~logtool.io.Log`).

    Options as :func:`logtool.sysid.pipeline.identify_from_logs`; the
    warnings of reading the logs (a damaged log) are kept in the model
    file's ``warnings`` with those of identifying them, and go on to the
    caller.
    """
    check_options(**options)
    if not isinstance(logs, (list, tuple)):
        logs = [logs]
    if not logs:
        raise ConfigError("no logs given: expected at least one DataFlash log")
    flight = options.pop("flight", None)
    if flight is not None:
        options["options"] = dict(options.get("options") or {}, flight=flight)
    with naming_flags():
        read_logs = [_flight_of(read(p), flight, options) for p in logs]
        vlog = None if validate is None else read(validate)
        hashes = {str(x.path): sha256_file(x.path) for x in (*read_logs, *([vlog] if vlog else []))
                  if Path(str(x.path)).is_file()}
        try:
            model = pipeline.keeping_warnings(lambda: pipeline.identify_from_logs(read_logs, vlog, hashes=hashes,
                                                                                  **options))
        except LogtoolError as exc:
            _flag_report(exc)
            raise
    if model.file.loops:
        # the loops' reasons and remedies name identify's flags: a remedy's args are a command line's
        loops = tuple(dataclasses.replace(lp, verdict_reasons=tuple(flagged(t) for t in lp.verdict_reasons),
                                          remedy=_flag_remedy(lp.remedy)) for lp in model.file.loops)
        model = IdentifiedModel(dataclasses.replace(model.file, loops=loops))
    return model


def _flag_remedy(r: dict | None) -> dict | None:
    return None if r is None else {"args": None if r["args"] is None else [flagged(a) for a in r["args"]],
                                   "why": flagged(r["why"])}


def _flag_loop(d: dict, i: int) -> LoopSection:
    """A ``loops`` entry as the model file holds it (every key, null when not computed:
    :class:`~logtool.formats.model.LoopSection`), its reasons and remedy naming identify's flags."""
    return LoopSection.from_dict(dict(d, verdict_reasons=[flagged(t) for t in d["verdict_reasons"]],
                                      remedy=_flag_remedy(d.get("remedy"))), f"loops[{i}]")


def _flag_report(exc: LogtoolError) -> None:
    """The ``loops`` and ``remedy`` an identification error carries (:func:`logtool.sysid.pipeline.identify_from_logs`),
    their parameter names written as identify's flags (:func:`~logtool.workflows.flags.flagged`)."""
    if getattr(exc, "remedy", None) is not None:
        exc.remedy = _flag_remedy(exc.remedy)
    doc = getattr(exc, "loops", None)
    if doc:
        exc.loops = dict(doc, loops=[_flag_loop(d, i).to_dict() for i, d in enumerate(doc["loops"])])


def _flight_of(log, flight: int | None, options: dict):
    """``log``, or its flight ``flight`` (:func:`logtool.events.select_flight`; then its boot is chosen)."""
    if flight is None:
        return log
    from ..events import select_flight

    sub = select_flight(log, flight, options.get("boot"))
    options["boot"] = None  # the flight's boot, already chosen
    return sub


def identify_file(logs, out_path, validate=None, recorded_out=None, **options) -> IdentifiedModel:
    """:func:`identify_logs`, its model written to ``out_path`` atomically (``source.options.out`` says where).

    ``recorded_out``: the path recorded instead, when ``out_path`` is a temporary moved there later.
    """
    extra = dict(options.pop("options", None) or {}, out=str(recorded_out or out_path))
    model = identify_logs(logs, validate, options=extra, **options)
    write_model(model, out_path)
    return model


@dataclass(frozen=True)
class EachResult:
    """One log of :func:`identify_each`: its model file, or the one-line reason it failed."""

    log: str
    out: str | None
    error: str | None = None
    warnings: tuple = ()
    seconds: float = 0.0
    #: the loops of a log whose command-to-altitude model failed (``loops``, ``preferred_loop``), else None
    loops: dict | None = None

    @property
    def ok(self) -> bool:
        return self.error is None


def each_out_path(log, out_dir) -> Path:
    """``<out_dir>/<log stem>.model.json``."""
    return Path(out_dir) / (Path(str(log)).stem + ".model.json")


def _identify_one(job: tuple) -> EachResult:
    log, tmp_dir, out_dir, options = job
    t0 = time.perf_counter()
    out = each_out_path(log, out_dir)
    loops = None
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            identify_file([log], each_out_path(log, tmp_dir), recorded_out=out, **options)
        except LogtoolError as exc:
            error, loops = str(exc), getattr(exc, "loops", None)
        except Exception as exc:  # noqa: BLE001 - one bad log must not stop the others
            error = f"{type(exc).__name__}: {exc}"
        else:
            error = None
    said = tuple(flagged(str(w.message)) for w in caught)
    return EachResult(str(log), None if error else str(out), error, said, time.perf_counter() - t0, loops)


def identify_each(logs, out_dir, jobs: int = 1, progress=None, **options) -> list[EachResult]:
    """Identify every log separately: ``<out_dir>/<stem>.model.json`` each, moved in when all are written.

    ``jobs > 1`` runs that many processes (:class:`concurrent.futures.ProcessPoolExecutor`).
    A log that fails gives an :class:`EachResult` with its reason; the others go on.
    ``progress(done, total)`` is called after each log.  Options as :func:`identify_logs`,
    checked once here, not in each worker.  Results are in the order of ``logs``.
    """
    check_jobs(jobs)
    check_options(**options)
    logs = [str(p) for p in logs]
    if not logs:
        raise ConfigError("no logs given: expected at least one DataFlash log")
    stems: dict = {}
    for p in logs:
        stems.setdefault(Path(p).stem, []).append(p)
    dup = [v for v in stems.values() if len(v) > 1]
    if dup:
        raise ConfigError(f"--each: logs {', '.join(dup[0])} would write the same model file "
                          f"{Path(dup[0][0]).stem}.model.json")
    out = output_dir(out_dir, "--out (with --each, a folder)")
    with atomic_files_into(out) as tmp:  # every model written before the first is moved in
        return run_jobs(_identify_one, [(p, str(tmp), str(out), options) for p in logs], jobs=jobs,
                        progress=progress)
