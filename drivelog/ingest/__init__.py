"""Recordings (MCAP, ROS 1/2 bags, Donkey tubs, Udacity logs, HDF5) -> canonical MCAP drive logs.

`ingest_sources` is the stage's entry point; `IngestConfig` its configuration. The parts, in the
data's path: `detect` (which format), `sources` (one adapter per format behind `source.Source`;
`ros_messages`, `ros_types` and `drivelog.io.protobuf_wire` read image messages without
copying), `mapping`
(which stream is which), `frames` (image checks, raw encoding), `sync` (docs/spec.md §1's
synchronisation, pure), `runs` (frames -> one drive log per run), `convert` (all of it per source,
many sources in a process pool), `naming` (course and run ids), `receipts` (what a re-run knows:
each source's fingerprint and drive logs, published so that a kill at any point is recovered
from), `locking` (one writer per run; what killed ingests left).
"""

from __future__ import annotations

from drivelog.ingest.config import IngestConfig, TopicMapping, load_mapping_file
from drivelog.ingest.convert import (
    IngestResult,
    SourceFailure,
    SourceOutcome,
    ingest_source,
    ingest_sources,
)
from drivelog.ingest.runs import RunOutput

__all__ = [
    "IngestConfig",
    "IngestResult",
    "RunOutput",
    "SourceFailure",
    "SourceOutcome",
    "TopicMapping",
    "ingest_source",
    "ingest_sources",
    "load_mapping_file",
]
