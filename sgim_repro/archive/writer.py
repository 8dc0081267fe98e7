"""The MCAP archive sink (STYLE principle 6).

One channel per event topic, each with its JSON Schema (``jsonschema`` schema encoding, ``json``
message encoding); zstd chunks; canonical (sorted-key) JSON; a logical clock: every message's
``log_time`` and ``publish_time`` is the movement index at which the event happened (the number of
movements executed before it; a movement's own index for a movement event) as one millisecond per
movement from time 0 (schema version 2; version 1 wrote the bare index, read by MCAP tools as
nanoseconds), and ``sequence`` is the event's position in the run. From schema version 3 every float
vector field is a base64 string (:func:`~sgim_repro.events.pack_vector`: float64 bytes in byte planes). The
resolved config, seed and package versions are MCAP metadata; the ``run`` record also states the schema
version and the clock (version 2) and the vectors' encoding (version 3). From version 4, when the archive is
closed (:meth:`McapSink.close`, also for a run stopped early), each event table's columnar copy is attached
as Parquet (:mod:`~sgim_repro.archive.columnar`), after the last message. The writer flushes (closes the
chunk in progress and flushes the file) every ``flush_every`` movements, never by time, so a killed run
loses at most that many movements. Same config and seed: the same
bytes. A run stopped by a signal or an error is closed with :meth:`McapSink.close_incomplete`: an
``interrupted`` metadata record says why, then the summary and footer as usual, so every event emitted
so far reads back (flagged incomplete: the run logged no end).
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import IO

import msgspec
import polars as pl
from mcap.writer import CompressionType, Writer

from ..config import canonical_json
from ..events import (
    CORE_TYPES,
    NS_PER_MOVEMENT,
    PACKED_VECTORS,
    READABLE_SCHEMA_VERSIONS,
    SCHEMA_VERSION,
    VECTOR_ENCODING,
    EpisodeCompetence,
    Evaluation,
    Event,
    Movement,
    RunFinished,
    RunStarted,
    json_schema,
    message_fields,
)
from .columnar import (
    ATTACHMENT,
    COPY_TABLES,
    EVENT_TABLES,
    MEDIA_TYPE,
    evaluations_frame,
    frame,
    run_frame,
    to_parquet,
)

PROFILE = "sgim-repro"
CLOCK = "log_time = publish_time = movement index x 1 ms from time 0 (a logical clock, not wall-clock time)"


def versions() -> dict[str, str]:
    """Versions of the packages that shape the record (metadata)."""
    from importlib import metadata

    out = {}
    for dist in ("sgim-repro", "numpy", "scipy", "pymunk", "mcap"):
        try:
            out[dist] = metadata.version(dist)
        except metadata.PackageNotFoundError:
            out[dist] = "not installed"
    return out


def _frame(name: str, events: list[Event]) -> pl.DataFrame:
    return evaluations_frame(events) if name == "evaluations" else frame(EVENT_TABLES[name], events)


class McapSink:
    """Writes events to an MCAP file.

    Args:
        path: the archive to create (must not exist).
        flush_every: flush after this many movements.
        chunk_size: MCAP chunk size in bytes (a chunk is also closed at each flush).
        schema_version: the record version to write (:data:`~sgim_repro.events.READABLE_SCHEMA_VERSIONS`);
            an older one only to re-write an old archive byte for byte (``verify``).
    """

    def __init__(
        self, path: Path, *, flush_every: int = 1000, chunk_size: int = 1 << 20, schema_version: int = SCHEMA_VERSION
    ) -> None:
        if schema_version not in READABLE_SCHEMA_VERSIONS:
            raise ValueError(
                f"schema_version = {schema_version!r}: expected one of {', '.join(map(str, READABLE_SCHEMA_VERSIONS))}"
            )
        self.schema_version = schema_version
        self._scale = NS_PER_MOVEMENT[schema_version]
        self.path = Path(path)
        self._f: IO[bytes] = open(self.path, "xb")  # noqa: SIM115 - closed in close()
        self._w = Writer(self._f, chunk_size=chunk_size, compression=CompressionType.ZSTD, enable_data_crcs=True)
        self._w.start(profile=PROFILE, library=f"sgim-repro {versions()['sgim-repro']}")
        self._channels: dict[str, int] = {}
        for cls in CORE_TYPES:
            self._register(cls)
        self.flush_every = flush_every
        self._clock = 0
        self._seq = 0
        self._since_flush = 0
        self._closed = False
        self._busy = False  # inside emit: if an exception stops it there, the chunk in progress is not trusted
        # the columnar copy (schema 4 on): per table, the events since the last flush and the frames before them
        self._tables = {cls.TOPIC: name for name, cls in EVENT_TABLES.items()} if schema_version >= 4 else {}
        if self._tables:
            self._tables[Evaluation.TOPIC] = "evaluations"
        self._ends: dict[str, Event] = {}  # the run's start and end events (the copy's run row)
        self._counts = {Movement.TOPIC: 0, EpisodeCompetence.TOPIC: 0}
        self._pending: dict[str, list[Event]] = {t: [] for t in self._tables}
        self._frames: dict[str, list] = {t: [] for t in self._tables}

    def _register(self, cls: type[Event]) -> int:
        """The channel of ``cls``'s topic, with its schema (an on-demand type's: written with its first event)."""
        schema = json_schema(cls, self.schema_version)
        sid = self._w.register_schema(schema["title"], "jsonschema", canonical_json(schema).encode())
        self._channels[cls.TOPIC] = cid = self._w.register_channel(cls.TOPIC, "json", sid)
        return cid

    def annotate(self, name: str, fields: dict[str, str]) -> None:
        """Write a metadata record ``name`` (text values), e.g. ``environment`` for an import-path world."""
        self._w.add_metadata(name, {str(k): str(v) for k, v in fields.items()})

    def emit(self, event: Event) -> None:
        """Append one event."""
        self._busy = True
        if isinstance(event, RunStarted):
            if event.schema_version != self.schema_version:
                event = msgspec.structs.replace(event, schema_version=self.schema_version)
            run = {"algorithm": event.algorithm, "seed": str(event.seed), "config_hash": event.config_hash}
            if self.schema_version >= 2:
                run |= {"schema_version": str(self.schema_version), "clock": CLOCK}
            if self.schema_version >= PACKED_VECTORS:
                run["vectors"] = VECTOR_ENCODING
            self._w.add_metadata("run", run)
            self._w.add_metadata("config", {"json": canonical_json(event.config)})
            self._w.add_metadata("versions", versions())
        clock = (event.index if isinstance(event, Movement) else self._clock) * self._scale
        data = canonical_json(message_fields(event, self.schema_version)).encode()
        channel = self._channels.get(event.TOPIC)
        if channel is None:
            channel = self._register(type(event))
        self._w.add_message(channel, log_time=clock, data=data, publish_time=clock, sequence=self._seq)
        self._seq += 1
        if event.TOPIC in self._pending:
            self._pending[event.TOPIC].append(event)
        if event.TOPIC in self._counts:
            self._counts[event.TOPIC] += 1
        elif isinstance(event, RunStarted | RunFinished):
            self._ends[event.TOPIC] = event
        if isinstance(event, Movement):
            self._clock = event.index + 1
            self._since_flush += 1
            if self._since_flush >= self.flush_every:
                self._w.flush()
                self._since_flush = 0
                self._columns()
        self._busy = False

    def _columns(self) -> None:
        """The pending events into frames (so that a long run keeps columns, not a Python object per event)."""
        for topic, events in self._pending.items():
            if events:
                self._frames[topic].append(_frame(self._tables[topic], events))
                self._pending[topic] = []

    def _attach(self) -> None:
        """Each table's columnar copy as an attachment (schema 4 on)."""
        if not self._tables:
            return
        self._columns()
        clock = self._clock * self._scale
        copy = {n: pl.concat(self._frames[t]) if self._frames[t] else _frame(n, []) for t, n in self._tables.items()}
        copy["run"] = run_frame(
            self._ends.get(RunStarted.TOPIC),
            self._ends.get(RunFinished.TOPIC),
            self._counts[Movement.TOPIC],
            self._counts[EpisodeCompetence.TOPIC],
        )
        for name in COPY_TABLES:
            self._w.add_attachment(
                create_time=clock,
                log_time=clock,
                name=ATTACHMENT.format(name=name),
                media_type=MEDIA_TYPE,
                data=to_parquet(copy[name]),
            )

    def close(self) -> None:
        """Write the summary and footer, fsync, close."""
        if self._closed:
            return
        self._closed = True
        self._attach()
        self._w.finish()
        self._f.flush()
        os.fsync(self._f.fileno())
        self._f.close()

    def close_incomplete(self, why: dict[str, str]) -> None:
        """Close a run that did not finish: record ``why`` (MCAP metadata ``interrupted``, e.g. ``signal``
        and ``movements``, or ``error``), then write the summary and footer like :meth:`close`.

        If an exception stopped :meth:`emit` half-way, the chunk in progress is dropped instead
        (:meth:`abandon`): the archive then reads back up to its last flush.
        """
        if self._closed:
            return
        if self._busy:
            self.abandon()
            return
        self._w.add_metadata("interrupted", why)
        self.close()

    def abandon(self) -> None:
        """Flush what was written and close without a summary (the archive reads back as incomplete).

        The chunk in progress is flushed only if no exception stopped :meth:`emit` half-way.
        """
        if self._closed:
            return
        self._closed = True
        try:
            if not self._busy:
                self._w.flush()
        finally:
            self._f.close()
