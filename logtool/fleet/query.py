"""SQL over a flight dataset with DuckDB: one view per table, named after it.

:func:`connect` opens an in-memory DuckDB database whose views ``flights``,
``releases``, ``models``, ``events`` and ``failures`` are each a plain
``read_parquet('<table>/**/*.parquet')`` of the table's folder, what any
reader sees (the folders hold committed rows only, and each table a file with
its schema, :mod:`logtool.fleet.dataset`), and ``committed``, the manifests
(one row per committed log).
"""

from __future__ import annotations

import os
from pathlib import Path

import duckdb
import pyarrow as pa

from ..errors import ConfigError
from .dataset import COMMIT_COLUMNS, TABLES, Dataset


def _sql_str(text: str) -> str:
    return "'" + str(text).replace("'", "''") + "'"


def connect(dataset: str | os.PathLike) -> duckdb.DuckDBPyConnection:
    """A DuckDB connection with the dataset's views (see the module docstring)."""
    ds = Dataset.open(dataset)
    con = duckdb.connect(":memory:")
    con.execute("SET TimeZone = 'UTC'")
    if ds.manifests():
        glob = _sql_str(str(ds.committed_dir / "*.parquet"))
        con.execute(f"CREATE VIEW committed AS SELECT * FROM read_parquet({glob})")
    else:
        con.register("_empty_committed", pa.schema(COMMIT_COLUMNS).empty_table())
        con.execute("CREATE VIEW committed AS SELECT * FROM _empty_committed")
    for table in TABLES:
        glob = _sql_str(str(Path(ds.root) / table / "**" / "*.parquet"))
        # by name: a dataset made before a metric row was added has files without its column (null there)
        con.execute(f"CREATE VIEW {table} AS SELECT * FROM read_parquet({glob}, hive_partitioning = false, "
                    "union_by_name = true)")
    return con


def run_query(dataset: str | os.PathLike, sql: str) -> tuple[list[str], list[tuple]]:
    """``(column names, rows)`` of ``sql`` over the dataset; a bad query is a :class:`ConfigError`."""
    con = connect(dataset)
    try:
        cur = con.execute(sql)
        if cur.description is None:
            return [], []
        names = [d[0] for d in cur.description]
        return names, cur.fetchall()
    except duckdb.Error as exc:
        first = " ".join(str(exc).split())
        raise ConfigError(f"query refused by DuckDB: {first}") from None
    finally:
        con.close()


def read_table(dataset: str | os.PathLike, sql: str):
    """``sql``'s result as a pandas DataFrame (for the report and tests)."""
    con = connect(dataset)
    try:
        return con.execute(sql).df()
    except duckdb.Error as exc:
        raise ConfigError(f"query refused by DuckDB: {' '.join(str(exc).split())}") from None
    finally:
        con.close()
