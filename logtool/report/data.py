"""What the report reads, and what each table and figure needs from it.

:func:`load_inputs` reads results files (schema ``logtool.results``, written by
``logtool evaluate``) and model files (schema ``logtool.model``, written by
``logtool identify``), refusing any other schema or version, and hashes each
file.  The ``gather_*`` / ``*_rows`` functions turn those documents into plain
rows and arrays; nothing here draws (that is :mod:`logtool.report.figures`).

Choices where the seed leaves room:

* Table 4.3 and the box plots use the *flight* records (``source == "flight"``).
  When a flight has records for several signals, the ``measured`` one is used
  (the seed evaluates the measured altitude, section 4.5.2), else ``filtered``,
  else whichever there is.
* The spread in Table 4.3 is the sample standard deviation (ddof = 1) over the
  flights of a controller and load, with the count ``n`` beside it; an index
  that could not be computed (``None``, e.g. a flight that never settled) is
  left out of the mean and counted in ``n/a``.
* The compute cost (Table 4.4 layout) is the median of ``step_time_us`` over
  every record of a controller that has one, and its ratio to PID's median.
"""

from __future__ import annotations

import json
import os
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Iterable, Sequence

import numpy as np

from .._jsonio import input_file, sha256_file
from ..errors import LogFormatError, LogtoolError, SchemaError
from ..formats import model as model_format
from ..formats import reproduce as reproduce_format
from ..formats import results as results_format
from ..formats._fields import load_bounded
from ..formats.reproduce import read_reproduce_file
from ..formats.kinds import views_of
from ..numbers import finite_or_none
from ..formats.model import ModelFile, read_model_file
from ..formats.results import read_results_file
from .figures import controller_order

METRICS = ("max_error_m", "steady_state_error_m", "compensation_time_s", "overshoot_pct")
_SIGNAL_PREFERENCE = {"measured": 0, "filtered": 1, "simulated": 2}


@dataclass(frozen=True)
class InputFile:
    """One file given to ``logtool report``: its path, kind, SHA-256 and document."""

    path: Path
    kind: str  # "results" or "model"
    sha256: str
    doc: dict = field(repr=False)


@dataclass(frozen=True)
class ReportInputs:
    results: tuple[InputFile, ...]
    models: tuple[InputFile, ...]
    #: ``logtool reproduce --out`` files (schema ``logtool.reproduce``)
    reproductions: tuple[InputFile, ...] = ()

    @property
    def files(self) -> tuple[InputFile, ...]:
        return self.results + self.models + self.reproductions


def _resolve(path: Path) -> list[Path]:
    """The files a path stands for.

    A folder written by ``logtool evaluate --out DIR`` stands for its
    ``results.json``; a folder written by ``logtool identify --each --out DIR``
    for its ``*.model.json`` files (sorted by name).
    """
    if path.is_dir():
        candidate = path / "results.json"
        if candidate.is_file():
            return [candidate]
        if (path / "reproduce.json").is_file():
            return [path / "reproduce.json"]
        models = sorted(path.glob("*.model.json"))
        if models:
            return models
        raise LogFormatError(f"{path}: is a folder without results.json or *.model.json, expected a "
                             "results file (logtool evaluate) or model files (logtool identify)")
    return [path]


def load_inputs(paths: Sequence[str | os.PathLike]) -> ReportInputs:
    """Read every results/model file, checking schema, version and content.

    Raises
    ------
    LogtoolError
        No input at all; a file missing or not JSON; a schema other than
        ``logtool.results`` / ``logtool.model``; a schema version this logtool
        does not read; a results file without flights; a field the report reads of
        the wrong type, an index beyond :data:`MAX_DRAWN`.  Arrays drawn together are
        checked where they are combined (:func:`replay_groups`, :func:`figure_4_2`).
    """
    if not paths:
        raise LogFormatError("no input files: give one or more results files (logtool evaluate) "
                             "or model files (logtool identify)")
    results, models, reproductions = [], [], []
    files = [p for raw in paths for p in _resolve(Path(raw))]
    for path in files:
        input_file(path, "a results or model file")  # missing, a FIFO, a device: one line, no block
        schema = _schema_of(path)
        if schema == results_format.SCHEMA:
            doc = read_results_file(path).to_dict()
            _drawable(path, doc.get("records", []))
            _check_parts(path, doc)
            results.append(InputFile(path, "results", sha256_file(path), doc))
        elif schema == model_format.SCHEMA:
            doc = read_model_file(path).to_dict()  # a version-1 file migrated
            models.append(InputFile(path, "model", sha256_file(path), doc))
        elif schema == reproduce_format.SCHEMA:
            doc = read_reproduce_file(path).to_dict()
            _drawable(path, doc.get("records", []))
            reproductions.append(InputFile(path, "reproduce", sha256_file(path), doc))
        else:
            raise SchemaError(f"{path}: schema is {schema!r}, expected 'logtool.results' "
                              "(logtool evaluate) or 'logtool.model' (logtool identify)")
    return ReportInputs(tuple(results), tuple(models), tuple(reproductions))


#: where logtool's writers put the schema: the first key of the document
_SCHEMA_AT_HEAD = re.compile(rb'^\s*\{\s*"schema"\s*:\s*"((?:[^"\\]|\\.){0,200})"')
_HEAD_BYTES = 4096
#: the largest index magnitude the report draws: beyond it an axis' ticks overflow (1e308 m is no flight)
MAX_DRAWN = 1e100


def _schema_of(path: Path) -> object:
    """The file's ``schema``, from its head when logtool wrote it (the typed reader parses the
    file, with its bounds), else from the whole document; bad JSON is a :class:`SchemaError`."""
    try:
        with open(path, "rb") as fh:
            head = fh.read(_HEAD_BYTES)
        m = _SCHEMA_AT_HEAD.match(head)
        if m:
            return json.loads(b'"' + m.group(1) + b'"')
        peek = load_bounded(path, "a logtool.results or logtool.model file")  # size, depth bounded
    except SchemaError:
        raise  # the bounded reader's own message (it names the bound)
    except RecursionError:
        raise SchemaError(f"{path}: not a logtool.results or logtool.model file (JSON nested too deeply)") from None
    except (UnicodeDecodeError, ValueError):  # ValueError: also an integer of over 4,300 digits
        raise SchemaError(f"{path}: not a JSON file, expected a logtool.results or "
                          "logtool.model file") from None
    except OSError as exc:
        raise LogFormatError(f"{path}: cannot read ({exc.strerror or exc})") from None
    return peek.get("schema") if isinstance(peek, dict) else None


def _drawable(path: Path, records) -> None:
    """Refuse a record's index beyond :data:`MAX_DRAWN` (finite, but no axis can hold it)."""
    for i, rec in enumerate(records):
        for key in results_format.RECORD_NUMBERS:
            v = rec.get(key)
            if isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) > MAX_DRAWN:
                raise SchemaError(f"{path}: records[{i}].{key} = {v!r}: expected a value within "
                                  f"+-{MAX_DRAWN:g} (the report cannot draw it)")


def _is_num(v) -> bool:
    return v is None or (isinstance(v, (int, float)) and not isinstance(v, bool) and abs(v) <= MAX_DRAWN)


def _is_text(v) -> bool:
    return v is None or isinstance(v, str)


#: the fields of a results file's flights and traces the report reads: name -> (check, expected)
_FLIGHT_FIELDS = {"sha256": (_is_text, "a string"), "firmware": (_is_text, "a string"),
                  "controller": (_is_text, "a string"), "duration_s": (_is_num, "a number (s)"),
                  "load_kg": (_is_num, "a number (kg)"),
                  "release_events": (lambda v: v is None or (isinstance(v, list) and all(
                      isinstance(e, dict) and _is_num(e.get("t_s")) for e in v)),
                      "a list of objects with a number t_s")}
_TRACE_FIELDS = {"log": (_is_text, "a string"), "controller": (_is_text, "a string"),
                 "scenario": (_is_text, "a string"), "load_kg": (_is_num, "a number (kg)")}


def _check_parts(path: Path, doc: dict) -> None:
    """Refuse a results file whose flights, traces or assumptions the report cannot read (a
    :class:`SchemaError` naming the field); the file's reader keeps them as written."""
    for part, fields in (("flights", _FLIGHT_FIELDS), ("traces", _TRACE_FIELDS)):
        for i, item in enumerate(doc.get(part) or ()):
            for name, (ok, expected) in fields.items():
                if name in item and not ok(item[name]):
                    raise SchemaError(f"{path}: {part}[{i}].{name} = {_short(item[name])}: expected {expected} "
                                      "or null")
    assumed = doc.get("assumptions")
    if assumed is not None and not (isinstance(assumed, list) and all(isinstance(a, str) for a in assumed)):
        raise SchemaError(f"{path}: assumptions = {_short(assumed)}: expected a list of strings")


# --------------------------------------------------------------------------- helpers
def num(value: Any) -> float | None:
    """A float from a number, or from a labelled entry ``{"value": x, ...}``; else None."""
    if isinstance(value, dict):
        for key in ("value", "percent", "fit_percent"):
            if key in value:
                return num(value[key])
        return None
    return finite_or_none(value)


def _load_key(load) -> float | None:
    """The load as a grouping key: a float, or None when the flight's load is not known."""
    return num(load)


def load_sort_key(load: float | None) -> tuple:
    return (load is None, load or 0.0)


def all_records(inputs: ReportInputs) -> list[dict]:
    """Every record of every results file, with ``results_file`` added."""
    rows = []
    for rf in inputs.results:
        for rec in rf.doc.get("records", []):
            rows.append({**rec, "results_file": str(rf.path)})
    return rows


def flight_records(records: Iterable[dict]) -> list[dict]:
    """One record per (flight log, controller, release): the measured signal when there is one."""
    best: dict[tuple, dict] = {}
    for rec in records:
        if rec.get("source") != "flight":
            continue
        key = (rec.get("results_file"), rec.get("log"), rec.get("controller"), rec.get("scenario"),
               num(rec.get("release_t_s")))  # a flight with two releases gives two evaluations
        rank = _SIGNAL_PREFERENCE.get(rec.get("signal"), 9)
        if key not in best or rank < _SIGNAL_PREFERENCE.get(best[key].get("signal"), 9):
            best[key] = rec
    return list(best.values())


def replay_records(records: Iterable[dict]) -> list[dict]:
    return [r for r in records if r.get("source") == "replay"]


# --------------------------------------------------------------------------- tables
@dataclass(frozen=True)
class Flight:
    """One flight of a results file, with where its log is now (or why not)."""

    results_file: Path
    log: str
    sha256: str | None
    firmware: str | None
    duration_s: float | None
    controller: str | None
    load_kg: float | None
    release_events: tuple[dict, ...]
    log_path: Path | None  # None when the log is no longer at its recorded path

    @property
    def name(self) -> str:
        return Path(self.log).name


def locate_log(recorded: str, results_file: Path) -> Path | None:
    """The flight's log: at its recorded path, else (a relative path) from a folder above the file.

    A relative path was relative to where ``logtool evaluate`` ran, typically the
    project folder, so it is tried from the results file's folder and each of
    the (up to four) folders above it: a report made from another folder
    still finds ``sample_logs/x.bin``.
    """
    p = Path(recorded)
    if p.is_file():
        return p
    if not p.is_absolute():
        base = results_file.resolve().parent
        for folder in [base, *list(base.parents)[:4]]:
            q = folder / p
            if q.is_file():
                return q
    return None


def flights(inputs: ReportInputs) -> list[Flight]:
    out = []
    for rf in inputs.results:
        for f in rf.doc.get("flights", []):
            log = str(f.get("log", ""))
            out.append(Flight(
                results_file=rf.path, log=log, sha256=f.get("sha256"),
                firmware=f.get("firmware"), duration_s=num(f.get("duration_s")),
                controller=f.get("controller"), load_kg=num(f.get("load_kg")),
                release_events=tuple(f.get("release_events") or ()),
                log_path=locate_log(log, rf.path) if log else None,
            ))
    return out


def _mean_sd(values: Sequence[float | None]) -> tuple[float | None, float | None, int, int]:
    arr = np.asarray([np.nan if v is None else float(v) for v in values], dtype=float)
    ok = arr[np.isfinite(arr)]
    missing = int(arr.size - ok.size)
    if ok.size == 0:
        return None, None, 0, missing
    sd = float(np.std(ok, ddof=1)) if ok.size > 1 else None
    return float(np.mean(ok)), sd, int(ok.size), missing


def table_4_3(records: Iterable[dict]) -> list[dict]:
    """Rows controller x load with mean and spread of E_M, E_SS, T_C, O_V (Table 4.3 layout).

    Each row: ``controller``, ``load_kg``, ``n`` (flights), and for each metric
    ``<metric>_mean``, ``<metric>_sd``, ``<metric>_n``, ``<metric>_missing``.
    """
    groups: dict[tuple[str, float], list[dict]] = {}
    for rec in records:
        groups.setdefault((str(rec.get("controller")), _load_key(rec.get("load_kg"))), []).append(rec)
    order = controller_order({c for c, _ in groups})
    rows = []
    for ctrl, load in sorted(groups, key=lambda k: (order.index(k[0]), load_sort_key(k[1]))):
        recs = groups[(ctrl, load)]
        row: dict[str, Any] = {"controller": ctrl, "load_kg": load, "n": len(recs)}
        for m in METRICS:
            mean, sd, n, missing = _mean_sd([num(r.get(m)) for r in recs])
            row.update({f"{m}_mean": mean, f"{m}_sd": sd, f"{m}_n": n, f"{m}_missing": missing})
        rows.append(row)
    return rows


def replay_table(records: Iterable[dict]) -> list[dict]:
    """Replays in the Table 4.3 layout: rows plant x scenario x controller x load over the models.

    Each row as :func:`table_4_3` over the *stable* replays (``n``; means and
    spreads of each index), plus ``plant``, ``scenario``, ``replays`` (all of
    them) and ``unstable`` (left out of the means, listed by
    :func:`unstable_replays`).
    """
    groups: dict[tuple, list[dict]] = {}
    for rec in records:
        groups.setdefault((str(rec.get("plant") or "identified"), str(rec.get("scenario")),
                           str(rec.get("controller")), _load_key(rec.get("load_kg"))), []).append(rec)
    order = controller_order({c for _, _, c, _ in groups})
    rows = []
    for pl, sc, ctrl, load in sorted(groups, key=lambda k: (k[0], k[1], order.index(k[2]), load_sort_key(k[3]))):
        recs = groups[(pl, sc, ctrl, load)]
        stable = [r for r in recs if r.get("stable") is not False]
        row = table_4_3(stable)[0] if stable else {"controller": ctrl, "load_kg": load, "n": 0, **{
            f"{m}_{k}": (0 if k in ("n", "missing") else None) for m in METRICS for k in ("mean", "sd", "n", "missing")}}
        row.update(plant=pl, scenario=sc, replays=len(recs), unstable=len(recs) - len(stable),
                   stable=len(stable))
        rows.append(row)
    return rows


def stable_replays(records: Iterable[dict]) -> list[dict]:
    """The replays whose run was stable: the only ones in means and box plots."""
    return [r for r in records if r.get("stable") is not False]


def unstable_replays(records: Iterable[dict]) -> list[dict]:
    """The replays recorded ``stable: false`` (diverged, limit cycle, saturated), listed apart."""
    return [r for r in records if r.get("stable") is False]


def box_values(records: Iterable[dict], metric: str) -> dict[tuple[str, float], list[float | None]]:
    """``{(controller, load_kg): [metric per flight]}`` for :func:`figures.box_plot`."""
    out: dict[tuple[str, float], list[float | None]] = {}
    for rec in records:
        out.setdefault((str(rec.get("controller")), _load_key(rec.get("load_kg"))), []).append(
            num(rec.get(metric)))
    return out


def compute_cost(records: Iterable[dict]) -> list[dict]:
    """Median microseconds per controller step and ratio to PID (Table 4.4 layout)."""
    times: dict[str, list[float]] = {}
    for rec in records:
        v = num(rec.get("step_time_us"))
        if v is not None:
            times.setdefault(str(rec.get("controller")), []).append(v)
    medians = {c: float(np.median(v)) for c, v in times.items()}
    pid = medians.get("pid")
    return [{"controller": c, "median_step_time_us": medians[c], "records": len(times[c]),
             "ratio_to_pid": (medians[c] / pid) if pid else None}
            for c in controller_order(medians)]


def replay_groups(inputs: ReportInputs) -> list[dict]:
    """Replay traces grouped by (results file, log, scenario, load): one Figure 4.17 each.

    Each group: ``log``, ``scenario``, ``load_kg``, ``traces`` (list of dicts
    with ``controller``, ``t_s``, ``reference_m``, ``output_m``, ``command_m``),
    and ``release_t_s`` from the matching replay record when there is one.
    """
    groups: dict[tuple, dict] = {}
    for rf in inputs.results:
        rel, status = {}, {}
        for rec in rf.doc.get("records", []):
            if rec.get("source") == "replay":
                k = (rec.get("log"), rec.get("scenario"), _load_key(rec.get("load_kg")))
                rel[k] = num(rec.get("release_t_s"))
                status[k + (rec.get("controller"),)] = (rec.get("stable"), num(rec.get("diverged_at_s")))
        for i, tr in enumerate(rf.doc.get("traces", [])):
            key = (str(rf.path), tr.get("log"), tr.get("scenario"), _load_key(tr.get("load_kg")))
            g = groups.setdefault(key, {"log": tr.get("log"), "scenario": tr.get("scenario"),
                                        "load_kg": _load_key(tr.get("load_kg")), "traces": [],
                                        "release_t_s": rel.get(key[1:])})
            arrays = _trace_arrays(rf.path, i, tr)
            if arrays is None:
                continue
            stable, diverged = status.get(key[1:] + (tr.get("controller"),), (None, None))
            g["traces"].append({"controller": str(tr.get("controller")), **arrays,
                                "stable": stable, "diverged_at_s": diverged})
    return [g for g in groups.values() if g["traces"]]


def _trace_arrays(path: Path, i: int, tr: dict) -> dict | None:
    """A trace's ``t_s``, ``output_m``, ``reference_m``, ``command_m`` as arrays, or None without
    ``t_s``/``output_m``; each a list of numbers of ``t_s``'s length (else a :class:`SchemaError`)."""
    out = {}
    for name in ("t_s", "output_m", "reference_m", "command_m"):
        value = tr.get(name)
        a = None if value is None or value == [] else _arr(value)  # JSON's null samples: NaN, gaps
        if value is not None and value != [] and (a is None or a.ndim != 1):
            raise SchemaError(f"{path}: traces[{i}].{name} = {_short(value)}: expected a list of numbers")
        if a is not None and not np.all(np.isnan(a) | (np.abs(a) <= MAX_DRAWN)):  # None is NaN: a gap
            raise SchemaError(f"{path}: traces[{i}].{name} holds a value beyond +-{MAX_DRAWN:g}: "
                              "expected a replay's samples (the report cannot draw it)")
        out[name] = a
    if out["t_s"] is None or out["output_m"] is None:
        return None
    n = out["t_s"].size
    for name in ("output_m", "reference_m", "command_m"):
        if out[name] is not None and out[name].size != n:
            raise SchemaError(f"{path}: traces[{i}].{name} has {out[name].size} values, expected one per "
                              f"t_s ({n})")
    return out


def _short(value) -> str:
    text = repr(value)
    return text if len(text) <= 40 else text[:37] + "..."


def figure_4_2(f: InputFile) -> dict | None:
    """A reproduce file's Figure 4.2 (``change_t_s``, ``panels``, ``title``, ``caption``) checked for
    drawing: None without panels; each panel's ``k`` and ``a1_hat`` one per ``t_s`` (at least two),
    its ``a1_true`` pair and ``change_t_s`` within :data:`MAX_DRAWN`, else a :class:`SchemaError`."""
    fig = f.doc.get("figure_4_2") or {}
    if not fig.get("panels"):
        return None
    change = num(fig.get("change_t_s"))
    if change is None or abs(change) > MAX_DRAWN:
        raise SchemaError(f"{f.path}: figure_4_2.change_t_s = {fig.get('change_t_s')!r}: expected the time of the "
                          "plant's change (s) to draw its panels")
    panels = []
    for j, p in enumerate(fig["panels"]):
        where = f"{f.path}: figure_4_2.panels[{j}]"
        t = _arr(p.get("t_s"))
        if t is None or t.size < 2 or np.nanmax(np.abs(t)) > MAX_DRAWN or not np.all(np.isfinite(t)):
            raise SchemaError(f"{where}.t_s: expected at least two finite times (s) within +-{MAX_DRAWN:g}")
        arrays = {"t_s": t}
        for name in ("k", "a1_hat"):
            a = _arr(p.get(name))
            if a is None or a.size != t.size:
                raise SchemaError(f"{where}.{name} has {0 if a is None else a.size} values, expected one per "
                                  f"t_s ({t.size})")
            if np.nanmax(np.abs(a), initial=0.0) > MAX_DRAWN:
                raise SchemaError(f"{where}.{name} holds a value beyond +-{MAX_DRAWN:g}")
            arrays[name] = a
        pair = p.get("a1_true")
        if pair is None or any(abs(float(x)) > MAX_DRAWN for x in pair):
            raise SchemaError(f"{where}.a1_true = {pair!r}: expected the plant's a1 [before, after] "
                              f"within +-{MAX_DRAWN:g}")
        panels.append({"label": str(p.get("label", "")), **arrays, "a1_true": tuple(float(x) for x in pair)})
    return {"change_t_s": change, "panels": panels, "title": fig.get("title") or "",
            "caption": fig.get("caption") or "Figure 4.2: k(t) and a1(t) across the load change."}


def pick_replays(groups: list[dict], n: int) -> list[dict]:
    """One replay group of each (scenario, load), the first in order, at most ``n``.

    Replays of the same scenario and load on other models look alike (every
    controller flies each model); their indices are in the replay tables.
    """
    first, seen = [], set()
    for g in groups:
        key = (g["scenario"], g["load_kg"])
        if key not in seen:
            first.append(g)
            seen.add(key)
    return first[:n]


# --------------------------------------------------------------------------- models
def _arr(value) -> np.ndarray | None:
    if value is None:
        return None
    try:
        a = np.asarray([np.nan if v is None else v for v in value], dtype=float)
    except (TypeError, ValueError):
        return None
    return a if a.size else None


def _fits(mf: ModelFile) -> tuple[dict, dict]:
    """The file's fits that were computed (percent) and their labels."""
    fp = mf.fit_percent
    if fp is None:
        return {}, {}
    fits = {k: float(v) for k, v in fp.values.items() if v is not None}
    return fits, {k: str(fp.labels.get(k) or "") for k in fits}


def _validation_view(mf: ModelFile, fits: dict) -> dict | None:
    vd = mf.validation_data
    if vd is None or not vd.t_s:
        return None
    # The simulated curve is the model named in validation_data (the preferred one).
    which = vd.model or mf.preferred
    fit = None if mf.fit_percent is None else mf.fit_percent.validation_of(which)
    return {"t_s": _arr(vd.t_s), "y_measured": _arr(vd.y_measured), "y_simulated": _arr(vd.y_simulated),
            "model": which, "fit_percent": fit if fit is not None else fits.get("validation")}


def _correlation_view(c) -> dict:
    return {"lags": _arr(c.lags), "values": _arr(c.values), "bound": c.bound, "verdict": c.verdict,
            "pass": c.passed}


def _residuals_view(mf: ModelFile) -> dict | None:
    res = mf.residuals
    if res is None or res.autocorrelation is None or res.cross_correlation is None:
        return None
    if not (res.autocorrelation.lags and res.cross_correlation.lags):
        return None
    return {"auto": _correlation_view(res.autocorrelation), "cross": _correlation_view(res.cross_correlation)}


def _step_view(mf: ModelFile) -> dict | None:
    sr, fo = mf.step_response, mf.foptd
    if sr is None or fo is None or not sr.t_s:
        return None
    st, sy = _arr(sr.t_s), _arr(sr.y)
    t1, t2 = fo.t1_s, fo.t2_s
    if t1 is None or t2 is None:
        # The two-point marks are where the step response itself crosses 33 % and
        # 67 % of K (eq. 3.108-3.109 invert them), whatever method gave the FOPTD.
        from ..sysid.foptd import crossing_times

        try:
            t1, t2 = crossing_times(st, sy, 0.0, fo.K)
        except LogtoolError:
            t1 = t2 = None
    return {"t_s": st, "y": sy, "K": fo.K, "tau_s": fo.tau_s, "delay_s": fo.delay_s, "t1_s": t1, "t2_s": t2,
            "method": fo.method}


def _rls_view(mf: ModelFile) -> dict | None:
    rls = mf.rls
    if rls is None or not rls.t_s:
        return None
    # the estimates of an ARX of any order: a1..a<na>, b1..b<nb>
    params = {n: _arr(rls.trajectories[n]) for n, _ in mf.arx.coefficients() if n in rls.trajectories}
    if not params:
        return None
    return {"t_s": _arr(rls.t_s), "params": params,
            "release_times_s": [r.t_s for r in rls.releases if r.t_s is not None],
            "releases": [r.to_dict() for r in rls.releases], "lam": rls.lam, "rho": rls.rho}


def arx_view(section, ts_s: float) -> dict:
    """An ARX section as the report shows it (the model-kind table's view): its fields, ``ts_s``, coefficients."""
    return dict(section.to_dict(), ts_s=ts_s, coefficients=section.coefficients())


def foptd_view(section, ts_s: float) -> dict:
    """An ``foptd`` section as the report shows it (the model-kind table's view)."""
    return dict(section.to_dict(), ts_s=ts_s)


def model_views(doc: dict | ModelFile) -> dict:
    """What the identification figures and tables need from one model document.

    ``doc``: a model file (:class:`~logtool.formats.model.ModelFile`) or its content; every
    section is read as the typed attribute it is.
    Keys (each ``None`` when the model file lacks it): ``validation``
    (t_s, y_measured, y_simulated, fit_percent), ``residuals`` (auto / cross
    lags, values, bound, verdict), ``step`` (t_s, y, K, tau_s, delay_s, t1_s,
    t2_s), ``rls`` (t_s, params a1.. b.., release_times_s), ``dmc`` (p, c, k, ts_s),
    ``fits`` (label -> percent), ``arx`` (the preferred section, with ``ts_s``),
    ``coefficients`` (its ``[("a1", x), ..., ("b1", x), ...]``, of any order),
    ``ts_s``, ``foptd`` (as stored), ``verdict`` (one of
    :data:`~logtool.formats.model.VERDICTS`) with ``verdict_reasons``,
    ``baseline_verdict``, the identification ``warnings``, the candidate
    ``segments``, and ``models``: every model section's view by its row of
    the model-kind table (:func:`logtool.formats.kinds.views_of`).
    """
    mf = doc if isinstance(doc, ModelFile) else ModelFile.from_dict(doc)
    fits, labels = _fits(mf)
    best = mf.preferred_section
    return {"validation": _validation_view(mf, fits), "residuals": _residuals_view(mf), "step": _step_view(mf),
            "rls": _rls_view(mf), "dmc": mf.dmc_dict(), "arx": dict(best.to_dict(), ts_s=mf.ts_s),
            "coefficients": best.coefficients(), "ts_s": mf.ts_s, "preferred": mf.preferred,
            "foptd": None if mf.foptd is None else mf.foptd.to_dict(), "fits": fits, "fit_labels": labels,
            "verdict": mf.verdict, "verdict_reasons": list(mf.verdict_reasons or ()),
            "baseline_verdict": mf.baseline_verdict, "warnings": list(mf.warnings or ()),
            "segments": [c.to_dict() for c in mf.segments or ()], "models": views_of(mf)}


# --------------------------------------------------------------------------- logs
#: the other altitude sources a flight page draws beside the measured altitude (GPS only at a 3D fix)
OTHER_ALTITUDES = ("BARO.Alt", "CTUN.BAlt", "RFND.Dist", "RFND.Dist1", "GPS.Alt")
#: the EKF's down position (m, from its origin), newest EKF first: drawn as the EKF's altitude, -PD
EKF_DOWN = ("XKF1.PD", "NKF1.PD", "EKF1.PD")


def flight_series(log_path: Path) -> dict:
    """The signals and the time line of a flight's page, read from a log.

    ``altitude``: the measured altitude (:func:`logtool.channels.get`,
    ``CTUN.Alt`` first); ``filtered``: that altitude through the same zero-phase
    1 Hz low-pass that ``logtool evaluate`` computes the ``filtered`` indices on
    (:func:`logtool.signal.lowpass`), here over the whole flight;
    ``load``: the load servo PWM; ``pilot``: the pilot's throttle PWM;
    ``desired``, ``climb``, ``desired_climb``, ``thrust``: the altitude loop's
    command, climb rate and demand, and its throttle out;
    ``sources``: the other altitude sources (:data:`OTHER_ALTITUDES`, the EKF's
    ``-PD`` as ``EKF``), each a channel; ``timeline``: :func:`flight_timeline`.
    A signal the log lacks is ``None`` (absent from ``sources``).
    """
    from .. import channels, read_log
    from ..signal import CUTOFF_HZ, lowpass

    # Only the messages the panels can come from are decoded up front.
    log = read_log(log_path, types=("BARO", "CTUN", "RCIN", "RCOU", "RFND", "GPS", "PARM", "MODE", "EV",
                                    "ERR", "XKF1", "NKF1", "EKF1"))

    def get(name, **kw):
        try:
            return channels.get(log, name, **kw)
        except LogtoolError:
            return None

    alt = get("altitude")
    filt = None
    if alt is not None and len(alt.t_s) > 3:
        tf, yf = lowpass(np.asarray(alt.t_s, dtype=float), np.asarray(alt.values, dtype=float), CUTOFF_HZ)
        filt = channels.Channel(name="altitude", source=f"{alt.source}, {CUTOFF_HZ:g} Hz low-pass",
                                unit="m", t_s=tf, values=yf)
    return {"altitude": alt, "filtered": filt, "load": get("load_pwm"),
            "pilot": get("pilot_throttle_pwm"), "desired": get("desired_altitude"),
            "climb": get("climb_rate"), "desired_climb": _field(log, "CTUN.DCRt"),
            "thrust": get("throttle_out"),
            "sources": _altitude_sources(log, alt), "timeline": flight_timeline(log)}


def _field(log, source: str):
    from .. import channels

    try:
        return channels.field(log, source) if channels._has(log, source) else None
    except LogtoolError:
        return None


def _altitude_sources(log, alt) -> dict:
    """The log's other altitude sources by label: GPS less its median offset from ``alt`` (it is above sea
    level), the EKF's ``-PD``."""
    from .. import channels

    out = {}
    for src in OTHER_ALTITUDES:
        if (alt is not None and src == alt.source) or (src == "CTUN.BAlt" and "BARO.Alt" in out):
            continue  # the measured altitude itself; the controller's copy of the barometer beside the barometer
        ch = channels.altitude_source(log, src)
        if ch is None or ch.values.size < 2 or not np.nanmax(ch.values) > np.nanmin(ch.values):
            continue  # absent, or a field the firmware logs but never fills (all zero)
        if src.startswith("GPS.") and alt is not None and alt.values.size > 1:
            off = float(np.nanmedian(ch.values - np.interp(ch.t_s, alt.t_s, alt.values)))
            ch = channels.Channel(ch.name, f"{src} - {off:.1f} m", "m", ch.t_s, ch.values - off)
        out[ch.source] = ch
    for src in EKF_DOWN:
        ch = _field(log, src)
        if ch is not None and ch.values.size > 1 and np.nanmax(ch.values) > np.nanmin(ch.values):
            out[f"EKF (-{src})"] = channels.Channel("altitude", f"-{src}", "m", ch.t_s, -ch.values)
            break
    return out


def flight_timeline(log) -> dict:
    """A read log's time line for its page: ``modes`` (``[t_start, t_end, name]``), ``events``
    (``[t, kind, text]``, kind ``EV``, ``ERR`` or ``failsafe``), ``gaps`` (``[t_start, t_end, what]``:
    the log's own gaps, nothing logged) and ``t_start_s``/``t_end_s``; each list empty when the log has none."""
    from .. import events as E
    from ..io import timeline

    modes = E.mode_changes(log)
    try:
        found, _ = timeline.gaps(log)
    except LogtoolError:
        found = []
    times = [float(log[k]["t"].min()) for k in ("CTUN", "BARO") if k in log and len(log[k])]
    ends = [float(log[k]["t"].max()) for k in ("CTUN", "BARO", "RCIN") if k in log and len(log[k])]
    t0 = min(times) if times else (modes[0].t_s if modes else 0.0)
    t1 = max(ends) if ends else (modes[-1].t_s if modes else t0)
    spans = [[m.t_s, (modes[i + 1].t_s if i + 1 < len(modes) else t1), m.mode] for i, m in enumerate(modes)]
    errors = E.log_errors(log)
    marks = [[e.t_s, "EV", e.name] for e in E.log_events(log)]
    marks += [[e.t_s, "ERR", f"{e.subsystem}: {e.name}"] for e in errors]
    marks += [[f.t_s, "failsafe", f"{f.kind} failsafe {f.state} ({f.source})"
               + (f", then {f.action_mode}" if f.action_mode else "")]
              for f in E.failsafes(log, errors=errors, modes=modes)]
    gaps = [[g.t_s, g.t_end_s, f"nothing logged for {g.duration_s:.1f} s"] for g in found if g.message == "*"]
    return {"modes": spans, "events": sorted(marks, key=lambda m: m[0]), "gaps": gaps,
            "t_start_s": t0, "t_end_s": t1}
