"""Catalogue encoding on a Dask cluster: ``cuecast batch MANIFEST`` (docs/batch.md).

manifest (CSV or JSON lines) ─► one Dask task per programme (encoder.batch.task)
  ─► encode into a hidden part file ─► self-check on the file (encoder.batch.verify:
     the stream read back with codec's carrier detection, keys compared with the score sent)
  ─► atomic rename + sidecar record (encoder.batch.record: a rerun skips what is done and verified)
  ─► summary report, JSON and Markdown (encoder.batch.run)
"""

from .manifest import Entry, parse, read
from .run import local_cluster, run_batch, write_summary

__all__ = ["Entry", "parse", "read", "local_cluster", "run_batch", "write_summary"]
