"""The flight dataset: Parquet tables partitioned by vehicle and date, one atomic commit per log.

Layout of a dataset folder::

    dataset.json                               schema logtool.fleet-dataset v1
    <table>/vehicle=<id>/date=<YYYY-MM-DD>/<log hash>.parquet
    _committed/<log hash>.parquet              one row per committed log
    _staging/                                  files being written (removed at the next run)

Tables (:data:`TABLES`, columns and meanings in :data:`COLUMNS`, also in
``docs/fleet.md``): ``flights`` (one row per boot), ``releases`` (one row
per load release and signal, the indices of section 4.5.2), ``models``
(one row per log: the identified model, its fit, baseline, verdict, FOPTD
and DMC tuning, or the reason identification refused the log), ``events``
(modes, EV, ERR, load releases) and ``failures`` (a log that could not be
read, with its one-line reason).  ``vehicle`` and ``date`` (UTC, or
``unknown``) are the Hive partition columns: in the folder names, not in
the files.

Commit (:meth:`Dataset.commit`): a log's rows are written to files in
``_staging``, renamed into their partitions, and the log's marker is renamed
into ``_committed`` last.  Readers (:mod:`logtool.fleet.query`) see only rows
whose ``log_hash`` has a marker, so a run killed at any point leaves either
all of a log's rows or none visible; the next run removes the staging files
and any data file without a marker, and reviews that log again.  A log is
keyed by the SHA-256 of its bytes: a log whose hash is committed adds
nothing, wherever it lies and whatever its name.
"""

from __future__ import annotations

import datetime as _dt
import hashlib
import os
import re
import shutil
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from .._jsonio import read_json, write_json
from ..io.writer import _public_mode
from ..errors import OutputError, SchemaError

SCHEMA = "logtool.fleet-dataset"
VERSION = 1
TABLES = ("flights", "releases", "models", "events", "failures")
PARTITIONS = ("vehicle", "date")
_UTC = pa.timestamp("us", tz="UTC")
_F = pa.float64()
_I = pa.int64()
_S = pa.string()

_KEY = [("log_hash", _S, "SHA-256 of the log file's bytes (the row key, with boot)"),
        ("vehicle", _S, "vehicle id (partition; rule in logtool.fleet.review)"),
        ("date", _S, "UTC date of the flight's start, YYYY-MM-DD, or 'unknown' (partition)"),
        ("boot", _I, "boot number in the file, from 1 (logtool's --boot; a file whose time restarts holds several)")]

#: (column, arrow type, meaning) per table; ``vehicle`` and ``date`` are the partitions.
COLUMNS: dict[str, list[tuple[str, pa.DataType, str]]] = {
    "flights": _KEY + [
        ("log_path", _S, "path of the log when it was ingested"),
        ("log_name", _S, "file name of the log"),
        ("start_utc", _UTC, "UTC time of the boot's first time stamp"),
        ("start_utc_source", _S, "'gps' (GPS week/ms), 'file_mtime' (no GPS time logged) or 'none'"),
        ("t_start_s", _F, "first time stamp, s since boot"),
        ("t_end_s", _F, "last time stamp, s since boot"),
        ("duration_s", _F, "t_end_s - t_start_s"),
        ("firmware", _S, "firmware string (MSG)"),
        ("vehicle_type", _S, "copter, plane, rover, sub or unknown (as logtool inspect)"),
        ("modes", pa.list_(_S), "flight modes entered, in order of first use"),
        ("n_mode_changes", _I, "MODE messages"),
        ("n_errors", _I, "ERR messages"),
        ("n_failsafes", _I, "failsafes that occurred (ERR FAILSAFE_*, EKF variance, crash check, mode reasons)"),
        ("n_events", _I, "EV messages"),
        ("n_gaps", _I, "logging gaps (no message at all for longer than logtool inspect's threshold)"),
        ("n_load_releases", _I, "load releases found (logtool.events.load_releases)"),
        ("airborne_s", _F, "time airborne (land detector), s"),
        ("load_kg", _F, "payload mass from a simulator sidecar (null for real logs)"),
        ("controller", _S, "outer-loop controller from a simulator sidecar (null for real logs)"),
        ("n_warnings", _I, "distinct warnings while reading and inspecting the log (damage skipped)"),
        ("hover_throttle", _F, "CTUN.ThH at the end of the flight (learnt hover throttle, 0..1)"),
        ("mot_thst_hover", _F, "MOT_THST_HOVER parameter at boot"),
        ("vibe_x_m_s2", _F, "median VIBE.VibeX in the air, m/s/s"),
        ("vibe_y_m_s2", _F, "median VIBE.VibeY in the air, m/s/s"),
        ("vibe_z_m_s2", _F, "median VIBE.VibeZ in the air, m/s/s"),
        ("clip_count", _I, "accelerometer clipping events in the log (rise of VIBE.Clip)"),
        ("battery_res_ohm", _F, "median BAT.Res in the air, Ohm"),
        ("hover_current_a", _F, "median BAT.Curr in the air, A"),
        ("voltage_sag_v", _F, "BAT.Volt at rest before take-off minus under the hover load, V"),
        ("motor_divergence_us", _F, "max - min of the motors' mean RCOU outputs in the air, us"),
        ("esc_rpm_divergence", _F, "max - min of the ESCs' mean RPM in the air"),
        ("rate_tracking_error_deg_s", _F, "RMS of RATE.R - RDes and P - PDes in the air, deg/s"),
    ],
    "releases": _KEY + [
        ("start_utc", _UTC, "UTC start of the flight"),
        ("release_index", _I, "release number in the log, from 0"),
        ("release_t_s", _F, "release time, s since boot"),
        ("signal", _S, "'measured' altitude or 'filtered' (1 Hz zero-phase low-pass)"),
        ("reference_m", _F, "reference: the altitude at the release, m"),
        ("max_error_m", _F, "E_M, largest |r - y| after the release, m (section 4.5.2)"),
        ("steady_state_error_m", _F, "E_SS, |r - y_ss|, m"),
        ("compensation_time_s", _F, "T_C, time to enter and stay inside +/-0.15 m of y_ss, s (null: never)"),
        ("overshoot_pct", _F, "O_V, % of the steady-state output"),
        ("iae", _F, "integral of |e| dt, m s"),
        ("ise", _F, "integral of e^2 dt, m^2 s"),
        ("itae", _F, "integral of t |e| dt, m s^2"),
        ("control_effort", _F, "total variation of the altitude command, m"),
        ("note", _S, "why an index is missing (never settled, too few samples)"),
    ],
    "models": _KEY + [
        ("start_utc", _UTC, "UTC start of the flight"),
        ("input", _S, "input channel"),
        ("output", _S, "output channel"),
        ("ts_s", _F, "sample time, s"),
        ("na", _I, "order of A"), ("nb", _I, "order of B"), ("nk", _I, "input delay, samples"),
        ("preferred", _S, "'arx' or 'refined' (output-error), the model the coefficients are of"),
        ("a", pa.list_(_F), "A(q) coefficients a1..a_na"),
        ("b", pa.list_(_F), "B(q) coefficients b1..b_nb"),
        ("stable", pa.bool_(), "all poles inside the unit circle"),
        ("dc_gain", _F, "DC gain of the preferred model"),
        ("dominant_time_constant_s", _F, "-ts / ln|p| of the slowest pole, s"),
        ("t63_s", _F, "time to 63.2 % of the step response (seed sec. 3.2.10), s"),
        ("fit_validation_pct", _F, "free-run fit on the validation data, % (MATLAB compare NRMSE)"),
        ("fit_static_baseline_pct", _F, "fit of the static model y = g u + c on the same data, %"),
        ("beats_static_baseline", pa.bool_(), "fit_validation_pct > fit_static_baseline_pct"),
        ("verdict", _S, "accepted / caution / rejected where identification gives a verdict, else null"),
        ("verdict_reasons", pa.list_(_S), "the verdict's reasons"),
        ("foptd_k", _F, "FOPTD gain K"), ("foptd_tau_s", _F, "FOPTD time constant, s"),
        ("foptd_delay_s", _F, "FOPTD dead time, s"),
        ("dmc_p", _I, "DMC prediction horizon (eq. 3.106)"), ("dmc_c", _I, "DMC control horizon"),
        ("dmc_k", _I, "DMC discrete dead time (eq. 3.105)"),
        ("error", _S, "why identification refused the log (then the model columns are null)"),
        ("warnings", pa.list_(_S), "the warnings identification raised (numerical trouble, clipped delay)"),
    ],
    "events": _KEY + [
        ("t_s", _F, "time, s since boot"),
        ("kind", _S, "'mode', 'ev', 'err' or 'release'"),
        ("name", _S, "mode name, EV name, ERR name (subsystem and code, ArduPilot's), or the release's source"),
        ("value", _I, "mode number, EV id, ERR code (null for releases)"),
    ],
    "failures": _KEY[:3] + [
        ("log_path", _S, "path of the log"),
        ("reason", _S, "the one-line reason it could not be reviewed"),
    ],
}
COMMIT_COLUMNS = [("log_hash", _S), ("log_path", _S), ("size_bytes", _I), ("mtime_ns", _I), ("vehicle", _S),
                  ("status", _S), ("committed_utc", _UTC)]


def arrow_schema(table: str, with_partitions: bool = False) -> pa.Schema:
    """The Arrow schema of ``table`` (the files hold it without the partition columns).

    The columns' descriptions are in ``dataset.json`` and ``docs/fleet.md``, not
    in every file: one small file per log would carry them thousands of times.
    """
    return pa.schema([pa.field(n, t) for n, t, _ in COLUMNS[table] if with_partitions or n not in PARTITIONS])


_SAFE = re.compile(r"[^A-Za-z0-9._-]+")


def partition_value(text) -> str:
    """A vehicle id or date as a folder-name-safe value (other characters become ``_``)."""
    return _SAFE.sub("_", str(text)).strip("._") or "unknown"


def path_key(path: str) -> str:
    """The marker name of an input that has no content hash (a file that could not be read)."""
    return "path-" + hashlib.sha256(os.fsencode(os.path.abspath(path))).hexdigest()


class Dataset:
    """A dataset folder: what is committed, and the commit of one log's rows."""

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
            read_json(meta, SCHEMA, VERSION)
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
        meta = root / "dataset.json"
        if not cls.check(root, create):
            try:
                root.mkdir(parents=True, exist_ok=True)
            except OSError as exc:
                raise OutputError(f"cannot create {root}: {exc.strerror or exc}") from None
            write_json(meta, {"tables": {t: [{"name": n, "type": str(ty), "description": d} for n, ty, d in COLUMNS[t]]
                                         for t in TABLES},
                              "partitions": list(PARTITIONS)}, SCHEMA, VERSION)
            _public_mode(meta)  # a dataset is for reading by other users' tools too
        ds = cls(root)
        if create:
            for d in (ds.committed_dir, ds.staging, *(root / t for t in TABLES)):
                d.mkdir(exist_ok=True)
        return ds

    # ------------------------------------------------------------------ state
    def committed(self) -> set[str]:
        """Keys (log hashes, or :func:`path_key`) of the committed logs."""
        if not self.committed_dir.is_dir():
            return set()
        return {p.name[:-8] for p in self.committed_dir.iterdir() if p.name.endswith(".parquet")}

    def committed_index(self) -> dict[tuple, str]:
        """``(path, size, mtime_ns) -> key`` of committed logs, to skip them without reading them."""
        files = sorted(self.committed_dir.glob("*.parquet")) if self.committed_dir.is_dir() else []
        if not files:
            return {}
        t = pa.concat_tables([pq.read_table(f) for f in files]) if len(files) < 64 else \
            pq.read_table(self.committed_dir)
        return {(p, s, m): h for p, s, m, h in zip(t["log_path"].to_pylist(), t["size_bytes"].to_pylist(),
                                                  t["mtime_ns"].to_pylist(), t["log_hash"].to_pylist())}

    def data_files(self, table: str) -> list[Path]:
        return sorted((self.root / table).glob("vehicle=*/date=*/*.parquet"))

    def clean(self) -> int:
        """Remove staging files and data files of uncommitted logs (a killed run); how many."""
        n = 0
        if self.staging.is_dir():
            for p in self.staging.iterdir():
                shutil.rmtree(p, ignore_errors=True) if p.is_dir() else p.unlink(missing_ok=True)
                n += 1
        done = self.committed()
        for table in TABLES:
            for p in self.data_files(table):
                if p.stem not in done:
                    p.unlink(missing_ok=True)
                    n += 1
        return n

    # ------------------------------------------------------------------ commit
    def commit(self, review, size_bytes: int | None = None, mtime_ns: int | None = None) -> bool:
        """Write ``review``'s rows and its marker, atomically; False if its log was committed already."""
        key = review.log_hash or path_key(review.log_path)
        marker = self.committed_dir / f"{key}.parquet"
        if marker.exists():
            return False
        moves = []
        for table in TABLES:
            rows = review.tables.get(table) or []
            if not rows:
                continue
            groups: dict[tuple, list] = {}
            for r in rows:
                groups.setdefault((partition_value(r["vehicle"]), partition_value(r["date"])), []).append(r)
            schema = arrow_schema(table)
            for (veh, date), part in sorted(groups.items()):
                data = pa.Table.from_pylist([{k: r.get(k) for k in schema.names} for r in part], schema=schema)
                tmp = self.staging / f"{key}.{table}.{veh}.{date}.parquet"
                pq.write_table(data, tmp)
                dest = self.root / table / f"vehicle={veh}" / f"date={date}" / f"{key}.parquet"
                moves.append((tmp, dest))
        status = "failed" if review.failed else "reviewed"
        mark = pa.Table.from_pylist([{
            "log_hash": key, "log_path": review.log_path, "size_bytes": size_bytes, "mtime_ns": mtime_ns,
            "vehicle": review.vehicle, "status": status,
            "committed_utc": _dt.datetime.now(_dt.timezone.utc)}], schema=pa.schema(COMMIT_COLUMNS))
        tmp_mark = self.staging / f"{key}.marker.parquet"
        pq.write_table(mark, tmp_mark)
        for tmp, dest in moves:
            dest.parent.mkdir(parents=True, exist_ok=True)
            os.replace(tmp, dest)
        os.replace(tmp_mark, marker)  # the commit point
        return True
