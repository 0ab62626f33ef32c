"""SQL over a flight dataset with DuckDB: one view per table, named after it.

:func:`connect` opens an in-memory DuckDB database whose views ``flights``,
``releases``, ``models``, ``events`` and ``failures`` read the dataset's
Parquet files (Hive partitions ``vehicle`` and ``date`` as text columns),
keeping only the rows of committed logs (:mod:`logtool.fleet.dataset`), and
``committed``, the commit markers.  A table no log has rows in yet is an
empty view with its documented columns.
"""

from __future__ import annotations

import os
from pathlib import Path

import duckdb
import pyarrow as pa

from ..errors import ConfigError
from .dataset import COMMIT_COLUMNS, TABLES, Dataset, arrow_schema


def _sql_str(text: str) -> str:
    return "'" + str(text).replace("'", "''") + "'"


def connect(dataset: str | os.PathLike) -> duckdb.DuckDBPyConnection:
    """A DuckDB connection with the dataset's views (see the module docstring)."""
    ds = Dataset.open(dataset)
    con = duckdb.connect(":memory:")
    con.execute("SET TimeZone = 'UTC'")
    marks = sorted(ds.committed_dir.glob("*.parquet"))
    if marks:
        glob = _sql_str(str(ds.committed_dir / "*.parquet"))
        con.execute(f"CREATE VIEW committed AS SELECT * FROM read_parquet({glob})")
    else:
        con.register("_empty_committed", pa.schema(COMMIT_COLUMNS).empty_table())
        con.execute("CREATE VIEW committed AS SELECT * FROM _empty_committed")
    for table in TABLES:
        if ds.data_files(table) and marks:
            glob = _sql_str(str(Path(ds.root) / table / "vehicle=*" / "date=*" / "*.parquet"))
            cols = ", ".join(f'"{n}"' for n in arrow_schema(table, with_partitions=True).names)
            con.execute(
                f"CREATE VIEW {table} AS SELECT {cols} FROM read_parquet({glob}, hive_partitioning = true, "
                "hive_types = {'vehicle': VARCHAR, 'date': VARCHAR}, union_by_name = true) "
                "WHERE log_hash IN (SELECT log_hash FROM committed)")
        else:
            con.register(f"_empty_{table}", arrow_schema(table, with_partitions=True).empty_table())
            con.execute(f"CREATE VIEW {table} AS SELECT * FROM _empty_{table}")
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
