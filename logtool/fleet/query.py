"""SQL over a flight dataset with DuckDB: one view per table, named after it.

:func:`connect` opens an in-memory DuckDB database whose views ``flights``,
``releases``, ``models``, ``events`` and ``failures`` are each a plain
``read_parquet('<table>/**/*.parquet')`` of the table's folder, what any
reader sees (the folders hold committed rows only, and each table a file with
its schema, :mod:`logtool.fleet.dataset`), and ``committed``, the manifests
(one row per committed log).

The connection is locked down unless ``unsafe`` (:func:`lock_down`): once the
views exist, DuckDB may read files only inside the dataset's folder, may not
install or load extensions, and its configuration is locked; a query is run
only when each of its statements is a ``SELECT`` (or ``EXPLAIN``), so that it
writes nothing (no ``COPY``, ``ATTACH``, ``EXPORT``, ``INSTALL``).
"""

from __future__ import annotations

import os
from pathlib import Path

import duckdb
import pyarrow as pa

from ..errors import ConfigError
from .check import scan, warn_unread
from .dataset import COMMIT_COLUMNS, TABLES, Dataset, arrow_schema


def _sql_str(text: str) -> str:
    return "'" + str(text).replace("'", "''") + "'"


#: What a query may hold when not ``unsafe``: statements that read (and so write nothing).
READ_STATEMENTS = ("SELECT", "EXPLAIN")

#: The settings of a locked connection, set once the views exist (the last locks them).
_LOCK_DOWN = ("SET enable_external_access = false", "SET autoinstall_known_extensions = false",
              "SET autoload_known_extensions = false", "SET python_enable_replacements = false",
              "SET lock_configuration = true")


def lock_down(con: duckdb.DuckDBPyConnection, root: Path) -> None:
    """Let ``con`` read files only under the dataset folder ``root``; no extensions; configuration locked."""
    folder = os.path.join(os.path.abspath(root), "")
    # the views name their files with the folder's glob characters escaped (_literal): both spellings are
    # allowed, and DuckDB checks each file a pattern expands to as well, so ds[1] never reaches ds1
    allowed = ", ".join(_sql_str(f) for f in dict.fromkeys([folder, _literal(folder)]))
    con.execute(f"SET allowed_directories = [{allowed}]")
    for setting in _LOCK_DOWN:
        con.execute(setting)


def check_read_only(con: duckdb.DuckDBPyConnection, sql: str) -> None:
    """Refuse ``sql`` unless each of its statements only reads (:data:`READ_STATEMENTS`)."""
    try:
        statements = con.extract_statements(sql)
    except duckdb.Error as exc:
        raise ConfigError(f"query refused by DuckDB: {' '.join(str(exc).split())}") from None
    for st in statements:
        kind = str(st.type).rsplit(".", 1)[-1]
        if kind not in READ_STATEMENTS:
            words = str(getattr(st, "query", "")).split()
            word = words[0].upper() if words else kind
            raise ConfigError(f"query refused: {word} is not a read (fleet query runs "
                              f"{' and '.join(READ_STATEMENTS)} over the dataset only; --unsafe for the full DuckDB)")


def _literal(path: Path) -> str:
    """``path`` as a DuckDB file name taken literally: its glob characters each in a class of its own."""
    return "".join(f"[{c}]" if c in "*?[" else c for c in str(path))


def _file_list(files: list[Path]) -> str:
    return "[" + ", ".join(_sql_str(_literal(f)) for f in files) + "]"


def connect(dataset: str | os.PathLike, unsafe: bool = False) -> duckdb.DuckDBPyConnection:
    """A DuckDB connection with the dataset's views (see the module docstring), locked unless ``unsafe``.

    The views read the files listed here (:func:`logtool.fleet.check.scan`),
    never a glob of the dataset's path (a dataset at ``ds[1]`` or ``ds*``
    reads no other); a damaged or foreign file is left out with a warning.
    """
    ds = Dataset.open(dataset)
    found = scan(ds)
    warn_unread(ds, found)
    con = duckdb.connect(":memory:")
    con.execute("SET TimeZone = 'UTC'")
    con.register("_empty_committed", pa.schema(COMMIT_COLUMNS).empty_table())
    if found.manifests:
        # by name, over the manifest's columns: one written before the row counts has no n_<table>_rows (null)
        con.execute("CREATE VIEW committed AS SELECT * FROM _empty_committed UNION ALL BY NAME "
                    f"SELECT * FROM read_parquet({_file_list(found.manifests)}, union_by_name = true)")
    else:
        con.execute("CREATE VIEW committed AS SELECT * FROM _empty_committed")
    for table in TABLES:
        files = found.files.get(table) or []
        if not files:  # its schema.parquet damaged too: the table's schema, no rows
            con.register(f"_empty_{table}", arrow_schema(table).empty_table())
            con.execute(f"CREATE VIEW {table} AS SELECT * FROM _empty_{table}")
            continue
        # by name: a dataset made before a metric row was added has files without its column (null there)
        con.execute(f"CREATE VIEW {table} AS SELECT * FROM read_parquet({_file_list(files)}, "
                    "hive_partitioning = false, union_by_name = true)")
    if not unsafe:
        lock_down(con, Path(ds.root))
    return con


def _refused(exc: duckdb.Error) -> ConfigError:
    first = " ".join(str(exc).split())
    if isinstance(exc, duckdb.PermissionException):
        return ConfigError(f"query refused: it reaches outside the dataset ({first}); --unsafe for the full DuckDB")
    return ConfigError(f"query refused by DuckDB: {first}")


def run_query(dataset: str | os.PathLike, sql: str, unsafe: bool = False) -> tuple[list[str], list[tuple]]:
    """``(column names, rows)`` of ``sql`` over the dataset; a bad query is a :class:`ConfigError`.

    Without ``unsafe`` the query may only read the dataset (the module docstring).
    """
    con = connect(dataset, unsafe=unsafe)
    try:
        if not unsafe:
            check_read_only(con, sql)
        cur = con.execute(sql)
        if cur.description is None:
            return [], []
        names = [d[0] for d in cur.description]
        return names, cur.fetchall()
    except duckdb.Error as exc:
        raise _refused(exc) from None
    finally:
        con.close()


def read_table(dataset: str | os.PathLike, sql: str):
    """``sql``'s result as a pandas DataFrame (for the report and tests)."""
    con = connect(dataset)
    try:
        return con.execute(sql).df()
    except duckdb.Error as exc:
        raise _refused(exc) from None
    finally:
        con.close()
