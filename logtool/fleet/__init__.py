"""Fleet scale: the flight dataset (Parquet), its ingest on Dask, SQL over it, and trends."""
