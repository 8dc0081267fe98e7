"""The event tables as columns: each table's polars schema from its event's declaration, a frame from events,
and the columnar copy a schema-4 archive stores (one Parquet attachment per table, written by
:class:`~sgim_repro.archive.writer.McapSink`, read back by :mod:`~sgim_repro.archive.tables`).

The copy is what the writer made of the very events it wrote as messages, with :func:`frame`,
:func:`evaluations_frame` and :func:`run_frame` (the functions the reader applies to the decoded messages of an
archive that has no copy): ``Archive.check`` (and so ``verify``) compares the two; the messages stay the source
of truth.
"""

from __future__ import annotations

import io
import itertools
import types
import typing
from functools import cache

import msgspec
import numpy as np
import polars as pl
import pyarrow as pa
import pyarrow.parquet as pq

from ..events import (
    PACKED_VECTORS,
    Decision,
    Demonstration,
    EpisodeCompetence,
    Evaluation,
    Event,
    InterestUpdate,
    Movement,
    RegionSplit,
    RunFinished,
    RunStarted,
    field_types,
    wire_names,
    wire_type,
)

#: table name -> event type (the evaluations and runs tables are built from their events by ``tables``)
EVENT_TABLES: dict[str, type[Event]] = {
    "decisions": Decision,
    "demonstrations": Demonstration,
    "movements": Movement,
    "episodes": EpisodeCompetence,
    "interest": InterestUpdate,
    "splits": RegionSplit,
}
#: The evaluations table's own columns (it is long: one row per (evaluation, kind), plus the kind ``mean``).
EVALUATION_COLUMNS: dict[str, pl.DataType] = {
    "movement": pl.Int64(),
    "episode": pl.Int64(),
    "kind": pl.String(),
    "error": pl.Float64(),
}
#: Fields of a run's start event that identify it (the runs table's, and `sgim-repro inspect`'s).
RUN_FIELDS = ("algorithm", "seed", "config_hash", "world_key", "world_data_hash", "package_version")
#: The run's own row in the copy: its start event's :data:`RUN_FIELDS`, and from its end event (or, for a run
#: stopped early, its counts) the movements, episodes and final mean error (null).
RUN_COLUMNS: dict[str, pl.DataType] = {
    "algorithm": pl.String(),
    "seed": pl.Int64(),
    "config_hash": pl.String(),
    "world_key": pl.String(),
    "world_data_hash": pl.String(),
    "package_version": pl.String(),
    "movements": pl.Int64(),
    "episodes": pl.Int64(),
    "final_mean_error": pl.Float64(),
}
#: The tables of the columnar copy: the event tables, the evaluations table and the run's row.
COPY_TABLES = (*EVENT_TABLES, "evaluations", "run")
#: The copy's tables that are not an event type's: their columns.
OTHER_COLUMNS = {"evaluations": EVALUATION_COLUMNS, "run": RUN_COLUMNS}
#: The attachment that holds table ``name``'s columnar copy.
ATTACHMENT = "tables/{name}.parquet"
MEDIA_TYPE = "application/vnd.apache.parquet"
#: Parquet's compression of the copy (zstd at this level: measured in benchmarks/bench_tables.py).
COMPRESSION, LEVEL = "zstd", 9

_DTYPES: dict[typing.Any, pl.DataType] = {
    int: pl.Int64(),
    float: pl.Float64(),
    str: pl.String(),
    bool: pl.Boolean(),
    tuple[float, ...]: pl.List(pl.Float64()),
    int | None: pl.Int64(),
}


@cache
def _schema(cls: type[Event]) -> tuple[tuple[str, pl.DataType], ...]:
    out = []
    for name, tp in field_types(cls).items():
        if tp not in _DTYPES:
            raise TypeError(f"{cls.__name__}.{name}: no column type for {tp!r}")
        out.append((name, _DTYPES[tp]))
    return tuple(out)


def event_schema(cls: type[Event]) -> dict[str, pl.DataType]:
    """The polars schema of an event type's table (its fields, in declaration order; ``int | None`` is a
    nullable Int64, a float vector a List(Float64))."""
    return dict(_schema(cls))


def nullable(cls: type[Event]) -> frozenset[str]:
    """The fields of ``cls`` that may be null."""
    return frozenset(
        n for n, tp in field_types(cls).items() if typing.get_origin(tp) in (typing.Union, types.UnionType)
    )


def frame(cls: type[Event], events: list[Event]) -> pl.DataFrame:
    """The events (all of type ``cls``) as a frame with :func:`event_schema`'s columns, one row per event."""
    schema = event_schema(cls)
    cols = {}
    for name, dtype in schema.items():
        values = [getattr(e, name) for e in events]
        cols[name] = _vectors(values) if dtype == pl.List(pl.Float64()) else pl.Series(name, values, dtype)
    return pl.DataFrame(cols, schema=schema)


def _vectors(values: list[tuple[float, ...]]) -> pl.Series:
    """Float vectors as a List(Float64) column, from their flat values and offsets (polars' own conversion of a
    list of tuples is about 8x slower)."""
    lens = np.fromiter(map(len, values), np.int64, len(values))
    offsets = np.zeros(len(values) + 1, np.int64)
    np.cumsum(lens, out=offsets[1:])
    flat = np.fromiter(itertools.chain.from_iterable(values), np.float64, int(offsets[-1]))
    return pl.Series(pl.from_arrow(pa.LargeListArray.from_arrays(pa.array(offsets), pa.array(flat))))


def messages_frame(cls: type[Event], messages: list[bytes], version: int) -> pl.DataFrame | None:
    """The frame :func:`frame` gives of these messages' events (schema ``version``'s JSON), decoded in one
    msgspec call and the packed vectors unpacked in bulk (numpy), without a Python object per value; None if
    any message does not match (then the per-message decoder, :func:`~sgim_repro.events.decoder`, says which
    and why)."""
    schema = event_schema(cls)
    names = wire_names(cls.TOPIC, version)
    try:
        rows = msgspec.json.decode(b"[" + b",".join(messages) + b"]", type=list[wire_type(cls.TOPIC, version)])
    except msgspec.DecodeError:
        return None
    cols = {}
    for name, dtype in schema.items():
        values = [getattr(r, names[name]) for r in rows]
        if dtype != pl.List(pl.Float64()):
            cols[name] = pl.Series(name, values, dtype)
        elif version < PACKED_VECTORS:
            cols[name] = _vectors(values)
        else:
            col = _unpacked(values)
            if col is None:
                return None
            cols[name] = col
    return pl.DataFrame(cols, schema=schema)


def _unpacked(texts: list[str]) -> pl.Series | None:
    """Schema 3's packed vectors (:func:`~sgim_repro.events.pack_vector`) as a List(Float64) column, in bulk;
    None if one is not canonical base64 of whole, finite float64s."""
    s = pl.Series(texts, dtype=pl.String())
    try:
        raw = s.str.decode("base64")
    except pl.exceptions.PolarsError:
        return None
    if raw.null_count() or not raw.bin.encode("base64").equals(s):
        return None
    lens = raw.bin.size().to_numpy().astype(np.int64)
    if (lens % 8).any():
        return None
    n = lens // 8
    flat = np.frombuffer(b"".join(raw.to_list()), np.uint8)
    start = np.zeros(len(n) + 1, np.int64)
    np.cumsum(lens, out=start[1:])
    out = np.empty(int(n.sum()), np.float64)
    offsets = np.zeros(len(n) + 1, np.int64)
    np.cumsum(n, out=offsets[1:])
    for k in np.unique(n).tolist():
        if k == 0:
            continue
        rows = np.flatnonzero(n == k)
        planes = flat[(start[rows, None] + np.arange(8 * k)).ravel()].reshape(len(rows), 8, k)
        values = np.ascontiguousarray(planes.transpose(0, 2, 1)).view("<f8").reshape(len(rows), k)
        out[(offsets[rows, None] + np.arange(k)).ravel()] = values.ravel()
    if not np.isfinite(out).all():
        return None
    return pl.Series(pl.from_arrow(pa.LargeListArray.from_arrays(pa.array(offsets), pa.array(out))))


def evaluations_frame(events: list[Evaluation]) -> pl.DataFrame:
    """The evaluations table's own columns (:data:`EVALUATION_COLUMNS`) from evaluation events, in order: per
    evaluation, one row per kind (sorted) and then ``mean``."""
    rows = []
    for e in events:
        for kind, err in sorted(e.errors.items()):
            rows.append((e.movements_after, e.episode, kind, err))
        rows.append((e.movements_after, e.episode, "mean", e.mean_error))
    return pl.DataFrame(rows, schema=EVALUATION_COLUMNS, orient="row")


def run_frame(started: RunStarted | None, finished: RunFinished | None, movements: int, episodes: int) -> pl.DataFrame:
    """The run's row (:data:`RUN_COLUMNS`): no row without a start event; ``movements`` and ``episodes`` (the
    counts of their events) where it logged no end."""
    if started is None:
        return pl.DataFrame(schema=RUN_COLUMNS)
    row = {f: getattr(started, f) for f in RUN_FIELDS}
    row["movements"] = finished.movements if finished else movements
    row["episodes"] = finished.episodes if finished else episodes
    row["final_mean_error"] = finished.final_mean_error if finished else None
    return pl.DataFrame([row], schema=RUN_COLUMNS)


def to_parquet(df: pl.DataFrame) -> bytes:
    """A table's columnar copy: deterministic Parquet bytes (the same frame, the same bytes)."""
    buf = io.BytesIO()
    df.write_parquet(buf, compression=COMPRESSION, compression_level=LEVEL, statistics=False)
    return buf.getvalue()


def from_parquet(data: bytes, cls: type[Event] | str) -> pl.DataFrame:
    """A columnar copy read back, its schema checked against event type ``cls``'s (or table ``cls``'s, of
    :data:`OTHER_COLUMNS`).

    Raises:
        ValueError: not Parquet, or not this table's columns and types (in words).
    """
    try:
        df = pl.read_parquet(io.BytesIO(data))
    except (pl.exceptions.PolarsError, OSError) as exc:
        raise ValueError(
            f"not a Parquet table ({(str(exc).strip().splitlines() or [type(exc).__name__])[0]})"
        ) from None
    return _checked(df, cls)


def _checked(df: pl.DataFrame, cls: type[Event] | str) -> pl.DataFrame:
    """``df`` if it has table ``cls``'s columns and types and no null where its event type allows none."""
    event = not isinstance(cls, str)
    want = event_schema(cls) if event else OTHER_COLUMNS[cls]
    if dict(df.schema) != want:
        raise ValueError(f"its columns are {dict(df.schema)}, expected {want}")
    for name in set(want) - (nullable(cls) if event else {"final_mean_error"}):
        if df[name].null_count():
            raise ValueError(f"{name} is null in {df[name].null_count()} row(s)")
    return df


def copy_of(arc: typing.Any) -> dict[str, pl.DataFrame] | None:
    """An archive's columnar copy (an :class:`~sgim_repro.archive.reader.Archive`'s attachments), each table
    schema-checked and holding one row per message of its topic (the evaluations table: its evaluations'
    rows); None if it has none (schema 1 to 3, or a run killed before its archive was closed), or if the file
    was cut (its messages then decide).

    Raises:
        ValueError: a copy that is partial, is not Parquet, has other columns or types, or another number of rows.
    """
    names = {n: ATTACHMENT.format(name=n) for n in COPY_TABLES}
    if arc.cut or not any(a in arc.attachments for a in names.values()):
        return None  # a cut file's messages decide (its last chunk may follow the copy: the writer's order)
    out = {}
    for name, att in names.items():
        cls = EVENT_TABLES.get(name, name)
        if att not in arc.attachments:
            raise ValueError(f"its columnar copy does not match its messages: it is partial (no attachment {att!r})")
        try:
            df = from_parquet(arc.attachments[att], cls)
        except ValueError as exc:
            raise ValueError(f"its columnar copy does not match its schema: attachment {att!r}: {exc}") from None
        topic, rows = _rows(name, df)
        if rows != arc.count(topic):
            raise ValueError(
                f"its columnar copy does not match its messages: attachment {att!r} has {rows} rows for "
                f"{arc.count(topic)} {topic} messages"
            )
        out[name] = df
    return out


def _rows(name: str, df: pl.DataFrame) -> tuple[str, int]:
    """The topic whose message count table ``name``'s copy ``df`` must match, and its count in ``df``."""
    if name == "evaluations":
        return "evaluation", df.select("movement", "episode").n_unique()
    return (RunStarted.TOPIC if name == "run" else EVENT_TABLES[name].TOPIC), df.height


def copies_of(arcs: list[typing.Any]) -> list[dict[str, pl.DataFrame] | None]:
    """:func:`copy_of` of each archive where it is a whole copy that checks out, each table's Parquet read for all
    of them in one polars call (quick's 72 archives: 0.10 s against 0.75 s one archive at a time, measured: the
    cost is polars' per-call setup); None for the others, and for all of them if any copy does not check out (a
    damaged one, a schema that differs between them): :func:`copy_of`, archive by archive, then decides and names
    it. The frames are those :func:`copy_of` gives."""
    names = {n: ATTACHMENT.format(name=n) for n in COPY_TABLES}
    idx = [i for i, a in enumerate(arcs) if not a.cut and all(att in a.attachments for att in names.values())]
    none: list[dict[str, pl.DataFrame] | None] = [None] * len(arcs)
    if len(idx) < 2:
        return none
    out = list(none)
    try:
        for name, att in names.items():
            blobs = [arcs[i].attachments[att] for i in idx]
            files = [pq.ParquetFile(pa.BufferReader(b)) for b in blobs]
            if any(f.schema_arrow != files[0].schema_arrow for f in files):
                return none
            df = _checked(pl.read_parquet(blobs), EVENT_TABLES.get(name, name))
            rows = [f.metadata.num_rows for f in files]
            if sum(rows) != df.height:
                return none
            start = 0
            for i, n in zip(idx, rows, strict=True):
                part = df.slice(start, n)
                start += n
                topic, count = _rows(name, part)
                if count != arcs[i].count(topic):
                    return none
                out[i] = {**(out[i] or {}), name: part}
    except (ValueError, OSError, pl.exceptions.PolarsError, pa.ArrowException):
        return none
    return out
