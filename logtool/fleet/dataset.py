"""The flight dataset: plain Parquet that any reader takes as it is, committed a batch at a time.

Layout of a dataset folder::

    dataset.json                                  schema logtool.fleet-dataset v2
    <table>/schema.parquet                        no rows: the table's schema, always there
    <table>/<vehicle>/<YYYY-MM|no-date>/<content hash>.parquet
    _committed/<batch>.parquet                    the batch's manifest: one row per log, its rows per table
    _staging/<batch>~<table>~<vehicle>~<month>~<hash>.parquet   fragments of a batch not yet in place
    _staging/<batch>~manifest.parquet
    _lock.json                                    the writer's lock (logtool.fleet.lock)
    _quarantine/<path>                            damaged or foreign files moved aside (logtool.fleet.check, fleet check: logtool.fleet.repair)

A vehicle's folder is its name percent-encoded (:func:`folder_value`,
reversed by :func:`folder_text`); the ``vehicle`` column holds the name as
given.

Tables (:data:`TABLES`; columns, types, units and meanings from :func:`columns`,
also in each file's Parquet field metadata and in ``docs/fleet.md``):
``flights`` (one row per boot), ``releases`` (one row per load release and
signal, the indices of section 4.5.2), ``models`` (one row per boot: the
identified model, or the reason identification refused the log), ``events``
(modes, EV, ERR, load releases) and ``failures`` (a log that could not be
read).  Every column is in the files with its type (``date`` a DATE, null
when the flight has no UTC time; ``vehicle`` a string): the folders group
the files by vehicle and month (:func:`group_folder`) for listing,
compaction and deletion, and are not Hive partitions, so no reader infers a
type from a folder name.

Commit, one batch of logs at a time (:meth:`Dataset.commit_batch`): a worker
writes the batch's fragments (one file per table, vehicle and date, named by
the SHA-256 of its bytes) and its manifest into ``_staging/``, flat, each
name starting with the batch's; the driver renames the manifest into
``_committed/`` (the commit point), then renames the fragments into their
folders: one rename per file, no folder made or removed but a table's new
vehicle or month (a rename or a folder costs milliseconds on a journalled
file system: what the driver does per batch is what limits a large cluster).  The table folders hold committed
rows only: a run killed before the commit point leaves the batch in
``_staging`` (removed, its logs reviewed again, by the next run); one killed
after it leaves fragments that the next run (or ``fleet compact``) moves into
place (:meth:`Dataset.recover`).  A log is keyed by the SHA-256 of its bytes:
a log whose hash is committed adds nothing, wherever it lies and whatever its
name.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import io
import json
import os
import shutil
import urllib.parse
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .._jsonio import read_json, write_json
from ..errors import OutputError, SchemaError
from ..io.writer import _public_mode
from . import metrics as M

SCHEMA = "logtool.fleet-dataset"
VERSION = 2
TABLES = ("flights", "releases", "models", "events", "failures")
GROUPS = ("vehicle", "month")  # the folders under a table
NO_DATE = "no-date"
_UTC = pa.timestamp("us", tz="UTC")
_F = pa.float64()
_I = pa.int64()
_S = pa.string()
_TYPES = {"float64": _F, "int64": _I}

_KEY = [("log_hash", _S, "", "SHA-256 of the log file's bytes (the row key, with boot)"),
        ("vehicle", _S, "", "vehicle id (rule and evidence in flights.vehicle_rule, vehicle_evidence)"),
        ("date", pa.date32(), "", "UTC date of the flight's start; null when the log has no UTC time"),
        ("boot", _I, "", "boot number in the file, from 1 (logtool's --boot; a file whose time restarts holds "
                         "several)")]

_FLIGHTS = [
    ("log_path", _S, "", "path of the log when it was ingested"),
    ("log_name", _S, "", "file name of the log"),
    ("vehicle_rule", _S, "", "rule that named the vehicle: override, brd_serial_num, fc_uid, sysid_thismav, "
                             "folder"),
    ("vehicle_evidence", _S, "", "what the rule read (BRD_SERIAL_NUM = 1001, the MSG naming the board's id...)"),
    ("start_utc", _UTC, "", "UTC time of the boot's first time stamp"),
    ("start_utc_source", _S, "", "'gps' (GPS week/ms), 'file_mtime' (no GPS time logged) or 'none'"),
    ("t_start_s", _F, "s", "first time stamp, s since boot"),
    ("t_end_s", _F, "s", "last time stamp, s since boot"),
    ("duration_s", _F, "s", "t_end_s - t_start_s"),
    ("firmware", _S, "", "firmware string (MSG)"),
    ("vehicle_type", _S, "", "copter, plane, rover, sub or unknown (as logtool inspect)"),
    ("modes", pa.list_(_S), "", "flight modes entered, in order of first use"),
    ("n_mode_changes", _I, "count", "MODE messages"),
    ("n_errors", _I, "count", "ERR messages"),
    ("n_failsafes", _I, "count", "failsafes that occurred (ERR FAILSAFE_*, EKF variance, crash check, mode reasons)"),
    ("n_events", _I, "count", "EV messages"),
    ("n_gaps", _I, "count", "logging gaps (no message at all for longer than logtool inspect's threshold)"),
    ("n_load_releases", _I, "count", "load releases found (logtool.events.load_releases)"),
    ("airborne_s", _F, "s", "time airborne (land detector)"),
    ("load_kg", _F, "kg", "payload mass from a simulator sidecar (null for real logs)"),
    ("controller", _S, "", "outer-loop controller from a simulator sidecar (null for real logs)"),
    ("n_warnings", _I, "count", "distinct warnings while reading and inspecting the log (damage skipped)"),
]
_RELEASES = [
    ("start_utc", _UTC, "", "UTC start of the flight"),
    ("release_index", _I, "", "release number in the log, from 0"),
    ("release_t_s", _F, "s", "release time, s since boot"),
    ("signal", _S, "", "'measured' altitude or 'filtered' (1 Hz zero-phase low-pass)"),
    ("reference_m", _F, "m", "reference: the altitude at the release"),
    ("max_error_m", _F, "m", "E_M, largest |r - y| after the release (section 4.5.2)"),
    ("steady_state_error_m", _F, "m", "E_SS, |r - y_ss|"),
    ("compensation_time_s", _F, "s", "T_C, time to enter and stay inside +/-0.15 m of y_ss (null: never)"),
    ("overshoot_pct", _F, "%", "O_V, % of the steady-state output"),
    ("iae_m_s", _F, "m s", "IAE, integral of |e| dt"),
    ("ise_m2_s", _F, "m^2 s", "ISE, integral of e^2 dt"),
    ("itae_m_s2", _F, "m s^2", "ITAE, integral of t |e| dt"),
    ("control_effort_m", _F, "m", "total variation of the altitude command"),
    ("note", _S, "", "why an index is missing (never settled, too few samples)"),
]
_MODELS = [
    ("start_utc", _UTC, "", "UTC start of the flight"),
    ("input", _S, "", "input channel"),
    ("output", _S, "", "output channel"),
    ("ts_s", _F, "s", "sample time"),
    ("na", _I, "", "order of A"), ("nb", _I, "", "order of B"), ("nk", _I, "samples", "input delay"),
    ("preferred", _S, "", "'arx' or 'refined' (output-error), the model the coefficients are of"),
    ("a", pa.list_(_F), "", "A(q) coefficients a1..a_na"),
    ("b", pa.list_(_F), "", "B(q) coefficients b1..b_nb"),
    ("stable", pa.bool_(), "", "all poles inside the unit circle"),
    ("dc_gain", _F, "m/m", "DC gain of the preferred model"),
    ("dominant_time_constant_s", _F, "s", "-ts / ln|p| of the slowest pole"),
    ("t63_s", _F, "s", "time to 63.2 % of the step response (seed sec. 3.2.10)"),
    ("fit_validation_pct", _F, "%", "free-run fit on the validation data (MATLAB compare NRMSE)"),
    ("fit_static_baseline_pct", _F, "%", "fit of the static model y = g u + c on the same data"),
    ("beats_static_baseline", pa.bool_(), "", "fit_validation_pct > fit_static_baseline_pct"),
    ("verdict", _S, "", "accepted / caution / rejected where identification gives a verdict, else null"),
    ("verdict_reasons", pa.list_(_S), "", "the verdict's reasons"),
    ("foptd_k", _F, "m/m", "FOPTD gain K"), ("foptd_tau_s", _F, "s", "FOPTD time constant"),
    ("foptd_delay_s", _F, "s", "FOPTD dead time"),
    ("dmc_p", _I, "samples", "DMC prediction horizon (eq. 3.106)"),
    ("dmc_c", _I, "samples", "DMC control horizon"),
    ("dmc_k", _I, "samples", "DMC discrete dead time (eq. 3.105)"),
    ("error", _S, "", "why identification refused the log (then the model columns are null)"),
    ("warnings", pa.list_(_S), "", "the warnings identification raised (numerical trouble, clipped delay)"),
]
_EVENTS = [
    ("t_s", _F, "s", "time, s since boot"),
    ("kind", _S, "", "'mode', 'ev', 'err' or 'release'"),
    ("name", _S, "", "mode name, EV name, ERR name (subsystem and code, ArduPilot's), or the release's source"),
    ("value", _I, "", "mode number, EV id, ERR code (null for releases)"),
]
_FAILURES = [
    ("log_path", _S, "", "path of the log"),
    ("reason", _S, "", "the one-line reason it could not be reviewed"),
]
#: The manifest's count of the rows each log committed to each table: the truth ``fleet check`` holds the
#: tables to (a deleted or damaged fragment of any table, ``events`` and ``releases`` included, leaves its
#: logs short of their count).  Null in a manifest written before the counts were recorded.
ROW_COUNTS = {t: f"n_{t}_rows" for t in TABLES}
#: The manifest's columns: one row per log of a committed batch.
COMMIT_COLUMNS = [("log_hash", _S), ("log_path", _S), ("size_bytes", _I), ("mtime_ns", _I), ("vehicle", _S),
                  ("status", _S), ("batch", _S), ("committed_utc", _UTC), *[(c, _I) for c in ROW_COUNTS.values()]]


def columns(table: str) -> list[tuple[str, pa.DataType, str, str]]:
    """``(column, arrow type, unit, meaning)`` of ``table``; the ``flights`` metrics from the metric table."""
    if table == "flights":
        metric_cols = [(m.column, _TYPES[m.dtype], m.unit, m.doc) for m in M.flight_metrics()]
        return _KEY + _FLIGHTS + metric_cols
    rest = {"releases": _RELEASES, "models": _MODELS, "events": _EVENTS, "failures": _FAILURES}[table]
    return (_KEY[:3] if table == "failures" else _KEY) + rest


def arrow_schema(table: str) -> pa.Schema:
    """The Arrow schema of ``table``, each field's description and unit in its metadata."""
    fields = []
    for name, typ, unit, doc in columns(table):
        meta = {"description": doc}
        if unit:
            meta["unit"] = unit
        fields.append(pa.field(name, typ, metadata=meta))
    return pa.schema(fields, metadata={"logtool.table": table, "logtool.schema": f"{SCHEMA} v{VERSION}"})


_MAX_FOLDER = 200
_PLAIN = frozenset(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789._-")


def folder_value(text) -> str:
    """A vehicle id as a folder name, reversibly (:func:`folder_text`): each UTF-8 byte outside
    ``[A-Za-z0-9._-]`` as ``%XX``, and a leading ``.`` too (no hidden folder, no ``..``); ``""`` is ``%``.

    ``a/b``, ``a_b``, ``a b`` and ``\u00e9`` stay four folders (``a%2Fb``, ``a_b``, ``a%20b``, ``%C3%A9``).
    """
    raw = str(text).encode("utf-8", "surrogatepass")
    out = "".join(chr(c) if c in _PLAIN and not (i == 0 and c == 0x2E) else f"%{c:02X}" for i, c in enumerate(raw))
    if len(out) > _MAX_FOLDER:  # a file system's name limit is 255 bytes: the start, then a hash of the whole
        out = out[:_MAX_FOLDER - 42].rstrip("%0123456789ABCDEF") + "%%" + hashlib.sha256(raw).hexdigest()[:40]
    return out or "%"


def folder_text(name: str) -> str:
    """The vehicle id of a folder name made by :func:`folder_value`."""
    if name == "%":
        return ""
    if "%%" in name:
        raise ValueError(f"{name}: a long vehicle id's folder (its start and a hash): the id is in the rows")
    return urllib.parse.unquote(name, encoding="utf-8", errors="surrogatepass")


def group_folder(table: str, vehicle, date) -> str:
    """The folder of a table's rows of one vehicle and month (``YYYY-MM``), relative to the dataset.

    A month, not a day: a batch of consecutive logs of one vehicle lands in
    one or two folders (few fragments per batch), and a compacted folder
    stays small enough to rewrite.
    """
    month = f"{date:%Y-%m}" if isinstance(date, _dt.date) else NO_DATE
    return f"{table}/{folder_value(vehicle)}/{month}"


def path_key(path: str) -> str:
    """The key of an input that has no content hash (a file that could not be read)."""
    return "path-" + hashlib.sha256(os.fsencode(os.path.abspath(path))).hexdigest()


def parquet_bytes(table: pa.Table) -> bytes:
    buf = io.BytesIO()
    pq.write_table(table, buf)
    return buf.getvalue()


def content_name(data: bytes) -> str:
    """A fragment's file name: the SHA-256 of its bytes (the same rows always land in the same file)."""
    return hashlib.sha256(data).hexdigest()[:40] + ".parquet"


def fragments(tables: dict) -> dict[str, bytes]:
    """``{relative path: Parquet bytes}`` of rows ``tables[name] = [row dicts]``: one file per table and folder."""
    out = {}
    for table in TABLES:
        rows = tables.get(table) or []
        groups: dict[str, list] = {}
        for r in rows:
            groups.setdefault(group_folder(table, r["vehicle"], r["date"]), []).append(r)
        schema = arrow_schema(table)
        for folder, part in sorted(groups.items()):
            data = parquet_bytes(pa.Table.from_pylist([{k: r.get(k) for k in schema.names} for r in part],
                                                      schema=schema))
            out[f"{folder}/{content_name(data)}"] = data
    return out


def manifest_bytes(rows: list[dict]) -> bytes:
    now = _dt.datetime.now(_dt.timezone.utc)
    return parquet_bytes(pa.Table.from_pylist([dict(r, committed_utc=now) for r in rows],
                                              schema=pa.schema(COMMIT_COLUMNS)))


def _write_bytes(path: Path, data: bytes) -> None:
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_name(f".{path.name}.tmp")
    tmp.write_bytes(data)
    os.replace(tmp, path)


SEP = "~"  # between the parts of a staged file's name (not in a batch id, a table, a folder value or a hash)


def staged_name(batch: str, rel: str) -> str:
    """The staged file of fragment ``rel`` (``table/vehicle/month/hash.parquet``) of ``batch``."""
    return batch + SEP + rel.replace("/", SEP)


def stage(staging: Path, batch: str, files: dict[str, bytes], manifest: bytes) -> list[str]:
    """Write a batch's fragments and manifest into ``staging`` (a worker's part); the fragments' staged names.

    Written in place, not renamed: nothing reads a staged file before the
    manifest exists, and the manifest is written last.
    """
    names = []
    for rel, data in files.items():
        names.append(staged_name(batch, rel))
        (staging / names[-1]).write_bytes(data)
    (staging / f"{batch}{SEP}manifest.parquet").write_bytes(manifest)
    return names


class Dataset:
    """A dataset folder: what is committed, the commit of a batch, recovery and compaction."""

    def __init__(self, root: str | os.PathLike) -> None:
        self.root = Path(root)
        self.committed_dir = self.root / "_committed"
        self.staging = self.root / "_staging"

    # ------------------------------------------------------------------ opening
    @staticmethod
    def check(root: str | os.PathLike, create: bool = False) -> bool:
        """Whether ``root`` is a dataset (True) or may become one (False, with ``create``); else an error."""
        root = Path(root)
        meta = root / "dataset.json"
        if root.exists() and not root.is_dir():
            raise OutputError(f"{root}: exists and is not a folder (expected a fleet dataset folder)")
        if meta.is_file():
            try:
                read_json(meta, SCHEMA, VERSION)
            except SchemaError as exc:  # a dataset of another logtool: its files are not these
                raise SchemaError(f"{exc}; ingest its logs into a new dataset "
                                  "('logtool fleet ingest LOGS --out NEW')") from None
            return True
        if not create:
            raise SchemaError(f"{root}: not a logtool fleet dataset (no dataset.json; make one with "
                              "'logtool fleet ingest LOGS --out DATASET')")
        if root.is_dir() and any(root.iterdir()):
            raise OutputError(f"--out {root}: folder exists, is not empty and is not a fleet dataset "
                              "(expected a new folder or one made by 'logtool fleet ingest')")
        return False

    @classmethod
    def open(cls, root: str | os.PathLike, create: bool = False) -> "Dataset":
        """Open a dataset; with ``create``, make it (refusing a non-empty folder that is not one)."""
        root = Path(root)
        if not cls.check(root, create):
            try:
                root.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise OutputError(f"cannot create {root}: {exc.strerror or exc}") from None
            doc = {"tables": {t: [{"name": n, "type": str(ty), "unit": u, "description": d}
                                  for n, ty, u, d in columns(t)] for t in TABLES},
                   "folders": list(GROUPS)}
            _public_mode(write_json(root / "dataset.json", doc, SCHEMA, VERSION))  # for other users' tools too
        ds = cls(root)
        if create:
            ds.committed_dir.mkdir(exist_ok=True)
            ds.staging.mkdir(exist_ok=True)
            for t in TABLES:  # every table has a file with its schema, even with no rows
                if not (root / t / "schema.parquet").is_file():
                    _write_bytes(root / t / "schema.parquet", parquet_bytes(arrow_schema(t).empty_table()))
        return ds

    # ------------------------------------------------------------------ state
    def manifests(self) -> list[Path]:
        return sorted(self.committed_dir.glob("*.parquet")) if self.committed_dir.is_dir() else []

    def manifest_table(self) -> pa.Table:
        """Every manifest's rows (a column a manifest does not have, such as older ones' row counts: null)."""
        files = self.manifests()
        if not files:
            return pa.schema(COMMIT_COLUMNS).empty_table()
        return pa.concat_tables([pq.read_table(f, schema=pa.schema(COMMIT_COLUMNS)) for f in files])

    def committed(self) -> set[str]:
        """Keys (log hashes, or :func:`path_key`) of the committed logs."""
        return set(self.manifest_table()["log_hash"].to_pylist())

    def committed_index(self) -> dict[tuple, str]:
        """``(path, size, mtime_ns) -> key`` of committed logs, to skip them without reading them."""
        t = self.manifest_table()
        return {(p, s, m): h for p, s, m, h in zip(t["log_path"].to_pylist(), t["size_bytes"].to_pylist(),
                                                  t["mtime_ns"].to_pylist(), t["log_hash"].to_pylist())}

    def data_files(self, table: str) -> list[Path]:
        """The table's fragments (its ``schema.parquet`` left out)."""
        return sorted(p for p in (self.root / table).glob("*/*/*.parquet") if p.is_file())

    # ------------------------------------------------------------------ commit
    def commit_batch(self, batch: str, names: list[str]) -> None:
        """Commit the batch staged in ``_staging`` (its fragments ``names``, :func:`stage`): its manifest into
        ``_committed`` (the commit point), then its fragments into their folders."""
        os.replace(self.staging / f"{batch}{SEP}manifest.parquet", self.committed_dir / f"{batch}.parquet")
        self._move_fragments(names)

    def _move_fragments(self, names: list[str]) -> None:
        made = self.__dict__.setdefault("_folders", set())
        for name in names:
            _, table, vehicle, month, file = name.split(SEP)
            folder = self.root / table / vehicle / month
            if folder not in made:
                folder.mkdir(parents=True, exist_ok=True)
                made.add(folder)
            os.replace(self.staging / name, folder / file)

    def recover(self) -> int:
        """Finish or undo what a killed run left in ``_staging``; how many files or plans it touched.

        A staged fragment whose batch's manifest is committed is moved into
        place; any other staged file is removed (its logs are reviewed again); a
        compaction plan is finished or undone (:meth:`recover_plan`).
        """
        if not self.staging.is_dir():
            return 0
        n = 0
        for p in sorted(self.staging.iterdir()):
            n += 1
            batch = p.name.split(SEP)[0]
            if p.is_dir() and p.name.startswith("compact-"):
                self.recover_plan(p)
            elif p.is_file() and p.name.count(SEP) == 4 and (self.committed_dir / f"{batch}.parquet").is_file():
                self._move_fragments([p.name])
            else:
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
        return n

    def recover_plan(self, work: Path) -> None:
        """Finish (the merged file is in place: delete the old ones) or undo a compaction's plan
        (``_staging/compact-<id>/plan.json``, :mod:`logtool.fleet.compact`)."""
        plan_file = work / "plan.json"
        if plan_file.is_file():
            plan = json.loads(plan_file.read_text())
            folder = self.root / plan["folder"]
            if (folder / plan["new"]).is_file():
                for name in plan["old"]:
                    if name != plan["new"]:
                        (folder / name).unlink(missing_ok=True)
        shutil.rmtree(work, ignore_errors=True)
