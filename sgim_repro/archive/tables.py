"""Archives as polars tables (the eight tables of the record), with documented schemas (docs/analysis.md).

Every table starts with the columns :data:`KEY_COLUMNS`: ``run`` (``<algorithm>-s<seed>``, plus
``-<config hash>`` where two runs share both), ``algorithm`` and ``seed`` (of the run's start event), so
that no analysis needs a join with the runs table to group by algorithm or seed. Vector fields (policies,
goals, outcome values) are ``List(Float64)``; ``teacher`` is null for non-social strategies. ``kind`` is the
outcome type (``throw``, ``place``, ...), the record's word. The ``evaluations`` table is long: one row per
(evaluation, kind), plus the kind ``"mean"`` for the mean over the kinds.

Built from columns: each table's messages are decoded in batches (from :data:`BATCH` bytes, growing with the
data), many runs' messages in one call (:func:`~sgim_repro.archive.columns.decode`: checked against the schema,
never inferred), by :data:`DECODERS` thread(s) while the next archives are read (the same frames, in the same
order, as in one thread), and the key columns are attached at the end; only the runs and evaluations
tables (a row per run, a few hundred rows per run) go through Python objects. Archives are taken one at a
time, so an iterable that reads them lazily keeps one archive in memory besides the tables. A message that
does not decode to its schema (a foreign or damaged record: missing fields, wrong types or shapes) raises
:class:`~sgim_repro.archive.reader.ArchiveError` naming the archive, never a wrong table.
"""

from __future__ import annotations

import contextlib
import os
import typing
from collections import deque
from collections.abc import Iterable
from concurrent.futures import Future, ThreadPoolExecutor
from pathlib import Path

import numpy as np
import polars as pl

from ..events import (
    Decision,
    Demonstration,
    EpisodeCompetence,
    Event,
    InterestUpdate,
    Movement,
    RegionSplit,
)
from .columns import SCAN, checked_ndjson, decode_canonical, event_schema, message_views
from .reader import Archive, ArchiveError, read_archive, read_archive_streaming

#: The version of the tables' code: anything that changes a table's content or schema bumps it (a cache of
#: tables is keyed by it, with the archives' sha256).
TABLE_VERSION = 3
#: Message bytes pending decoding, over all tables, at the start: once they reach the bound, the table with the
#: most is decoded (a batch). The bound then grows with the message bytes handed to decoding so far (a
#: :data:`BATCH_SHARE`-th of them, up to :data:`BATCH_MAX`), so that the memory the decoding needs beside the
#: tables (with :data:`INFLIGHT`) stays a small share of them, while a large archive's batches are large enough
#: for the cost of a call not to count.
BATCH = 512 << 10
#: See :data:`BATCH`.
BATCH_SHARE = 64
#: See :data:`BATCH`.
BATCH_MAX = 8 << 20


#: Threads decoding batches while the archives are read, by default (``tables(decoders=...)``; 0: decode in the
#: reading thread). The canonical decoder's C pass (:data:`~sgim_repro.archive.columns.SCAN`) and polars'
#: casts release the GIL, and with that pass one thread keeps up with the reading (zstd, CRC, splitting, the
#: walk's Python), which is then the slowest stage: more threads only contend for the GIL (measured on 2 cores:
#: the quick dataset's cold build 0.42 s decoding in the calling thread, 0.44 s with 1 thread, 0.46-0.50 s
#: with 2; a million movements from a path 1.57 s, 0.99 s, 0.94 s; again 1.07 s with 1, 1.10 s with 2). With the regex pass, decoding is the
#: slowest stage: up to 4 threads (quick: 0.56 s with 2 against 0.71 s with 1).
def default_decoders(c_pass: bool) -> int:
    """The default number of decoding threads (:data:`DECODERS`) with the C pass or with the regex pass."""
    return 1 if c_pass else min(4, os.cpu_count() or 1)


DECODERS = default_decoders(SCAN is not None)
#: Batches handed to the decoders beyond those being decoded, per decoder, before the reading waits.
INFLIGHT = 1

#: table name -> event type (the evaluations and runs tables are built separately)
EVENT_TABLES: dict[str, type[Event]] = {
    "decisions": Decision,
    "demonstrations": Demonstration,
    "movements": Movement,
    "episodes": EpisodeCompetence,
    "interest": InterestUpdate,
    "splits": RegionSplit,
}
TABLE_NAMES = ("runs", *EVENT_TABLES, "evaluations")
#: Fields of a run's start event that identify it (the runs table's, and `sgim-repro inspect`'s).
RUN_FIELDS = ("algorithm", "seed", "config_hash", "world_key", "world_data_hash", "package_version")
#: The columns every table starts with: the run and, from its start event, its algorithm and seed (null for
#: an archive without one).
KEY_COLUMNS: dict[str, pl.DataType] = {"run": pl.String(), "algorithm": pl.String(), "seed": pl.Int64()}

RUNS_SCHEMA = {
    "run": pl.String,
    "algorithm": pl.String,
    "seed": pl.Int64,
    "config_hash": pl.String,
    "world_key": pl.String,
    "world_data_hash": pl.String,
    "package_version": pl.String,
    "complete": pl.Boolean,
    "movements": pl.Int64,
    "episodes": pl.Int64,
    "final_mean_error": pl.Float64,
}
EVALUATIONS_SCHEMA = {
    **KEY_COLUMNS,
    "movement": pl.Int64,
    "episode": pl.Int64,
    "kind": pl.String,
    "error": pl.Float64,
}


def schemas() -> dict[str, dict[str, pl.DataType]]:
    """Every table's schema, the :data:`KEY_COLUMNS` first (``run``, ``algorithm``, ``seed``)."""
    out = {"runs": dict(RUNS_SCHEMA)}
    for name, cls in EVENT_TABLES.items():
        out[name] = {**KEY_COLUMNS, **event_schema(cls)}
    out["evaluations"] = dict(EVALUATIONS_SCHEMA)
    return out


def run_id(arc: Archive) -> str:
    """``<algorithm>-s<seed>`` from the archive's start event."""
    st = arc.started()
    return f"{st.algorithm}-s{st.seed}" if st else arc.path.parent.name


def run_ids(archives: list[Archive]) -> list[str]:
    """The ``run`` column value of each archive: ``<algorithm>-s<seed>``, plus ``-<config hash>`` where
    several archives share algorithm and seed (a sweep)."""
    base = [run_id(a) for a in archives]
    dup = {b for b in base if base.count(b) > 1}
    out = []
    for b, a in zip(base, archives, strict=True):
        st = a.started()
        out.append(f"{b}-{st.config_hash}" if b in dup and st else b)
    return out


def _names(bases: list[str], hashes: list[str | None]) -> list[str]:
    dup = {b for b in bases if bases.count(b) > 1}
    return [f"{b}-{h}" if b in dup and h else b for b, h in zip(bases, hashes, strict=True)]


class _Builder:
    """The tables of archives taken one by one: event tables decoded in batches, the run column last."""

    def __init__(self, want: set[str], pool: ThreadPoolExecutor | None = None, decoders: int = 0) -> None:
        self.pool, self.decoders = pool, decoders
        self.inflight: deque[Future] = deque()  # batches being decoded, oldest first
        self.raised: list[ArchiveError] = []
        self.events = {n: c for n, c in EVENT_TABLES.items() if n in want}
        self.pending: dict[str, list[tuple[int, Path, list[bytes] | pl.Series]]] = {n: [] for n in self.events}
        self.size = dict.fromkeys(self.events, 0)
        self.decoding = 0  # message bytes handed to decoding
        self.packed = dict.fromkeys(self.events, False)  # the pending batch's vectors are packed (schema 3)
        self.parts: dict[str, list[tuple[pl.DataFrame | _Failed | Future, np.ndarray]]] = {n: [] for n in self.events}
        self.bases: list[str] = []
        self.hashes: list[str | None] = []
        self.algorithms: list[str | None] = []
        self.seeds: list[int | None] = []
        self.runs: list[dict] = []
        self.evals: list[tuple] = []

    def add(self, arc: Archive) -> None:
        k = len(self.bases)
        arc.started()  # a start event that does not decode is the first error, as it always was
        for name, cls in self.events.items():
            self._encoding(name, cls.TOPIC in arc.packed)
            cum = np.cumsum(arc.message_sizes(cls.TOPIC))
            lo = 0
            while lo < len(cum):  # slices of a batch's bytes (the messages' bytes, not the archive, are kept)
                done = int(cum[lo - 1]) if lo else 0
                room = self._bound() - self.size[name]  # a batch of its own: the others wait, or go first
                hi = len(cum) if cum[-1] - done <= room else max(lo + 1, int(np.searchsorted(cum, done + room)))
                self._take(name, (k, arc.path, arc.message_bytes(cls.TOPIC, lo, hi)), int(cum[hi - 1]) - done)
                lo = hi
        self._rest(k, arc)

    def add_file(self, path: Path) -> None:
        """An archive read from its file chunk by chunk, its event tables' messages decoded as they come
        (:func:`~sgim_repro.archive.reader.read_archive_streaming`), or, if it cannot be, read whole.

        Its messages join the pending batches, as an archive's do in :meth:`add` (small files share batches);
        if the file must be read whole after all, its rows are taken out of the batches and parts again."""
        k, marks = len(self.bases), {n: len(self.parts[n]) for n in self.events}
        by_topic = {cls.TOPIC: n for n, cls in EVENT_TABLES.items()}
        failed: list[ArchiveError] = []  # a message that does not decode: raised once the file has been read

        def take(topic: str, data: bytes, start: np.ndarray, end: np.ndarray, packed: bool) -> None:
            name = by_topic[topic]
            if name not in self.events or failed:
                return
            try:
                self._encoding(name, packed)
            except ArchiveError as exc:
                failed.append(exc)
                return
            size = int((end - start).sum())
            # a chunk's main topic views it (no copy); the others copy theirs, so as not to keep chunks alive
            msgs = message_views(data, start, end) if 2 * size >= len(data) else None
            if msgs is None:
                msgs = [data[a:b] for a, b in zip(start.tolist(), end.tolist(), strict=True)]
            try:
                self._take(name, (k, path, msgs), size)
            except ArchiveError as exc:
                failed.append(exc)

        arc = read_archive_streaming(path, by_topic, take)
        if arc is None:
            for n in self.events:  # this file's rows out again (those of earlier files stay)
                for i in range(marks[n], len(self.parts[n])):
                    part, codes = self.parts[n][i]
                    got = part.result() if isinstance(part, Future) else part
                    if isinstance(got, _Failed):  # decoded again without this file's rows (it may fail again)
                        got = _decode(self.events[n], [e for e in got.batch if e[0] != k], self.packed[n])
                    else:
                        got = got.filter(codes != k)
                    self.parts[n][i] = (got, codes[codes != k])
                self.pending[n] = [e for e in self.pending[n] if e[0] != k]
                self.size[n] = sum(_nbytes(ms) for _, _, ms in self.pending[n])
            self.add(read_archive(path))
            return
        if failed:
            raise failed[0]
        self._rest(k, arc)

    def _rest(self, k: int, arc: Archive) -> None:
        """The run's row, its evaluations, and its name's parts."""
        st = arc.started()
        self.bases.append(f"{st.algorithm}-s{st.seed}" if st else arc.path.parent.name)
        self.hashes.append(st.config_hash if st else None)
        self.algorithms.append(st.algorithm if st else None)
        self.seeds.append(st.seed if st else None)
        for e in arc.messages("evaluation"):
            for kind, err in sorted(e["errors"].items()):
                self.evals.append((k, e["movement"], e["episode"], kind, err))
            self.evals.append((k, e["movement"], e["episode"], "mean", e["mean_error"]))
        fin = arc.message("run_finished", 0) if arc.count("run_finished") else None
        self.runs.append(
            {
                **{f: getattr(st, f) if st else None for f in RUN_FIELDS},
                "complete": arc.complete,
                "movements": fin["movements"] if fin else arc.count("movement"),
                "episodes": fin["episodes"] if fin else arc.count("episode"),
                "final_mean_error": fin["final_mean_error"] if fin else None,
            }
        )

    def _encoding(self, name: str, packed: bool) -> None:
        """The next messages of table ``name`` have packed vectors or not: a batch holds one encoding."""
        if packed != self.packed[name]:
            self._flush(name)
            self.packed[name] = packed

    def _take(self, name: str, entry: tuple[int, Path, list[bytes] | pl.Series], size: int) -> None:
        """Messages of table ``name`` (``size`` bytes) joining its pending batch; while all tables' pending
        bytes reach their bound (:data:`BATCH`), the largest batch is decoded."""
        self.pending[name].append(entry)
        self.size[name] += size
        while sum(self.size.values()) >= self._bound():
            self._flush(max(self.size, key=self.size.__getitem__))

    def _bound(self) -> int:
        """The pending bytes that make a batch (:data:`BATCH`)."""
        return min(BATCH_MAX, max(BATCH, self.decoding // BATCH_SHARE))

    def _flush(self, name: str) -> None:
        cls, batch, packed = self.events[name], self.pending[name], self.packed[name]
        if not batch:
            return
        codes = np.repeat(np.array([k for k, _, _ in batch], np.int64), [len(ms) for _, _, ms in batch])
        self.decoding += self.size[name]
        self.pending[name], self.size[name] = [], 0
        if self.pool is None:
            self.parts[name].append((_decode(cls, batch, packed), codes))
            self._frame(self.parts[name][-1][0])  # its error now, in the reading thread
            return
        fut = self.pool.submit(_decode, cls, batch, packed)
        self.inflight.append(fut)
        self.parts[name].append((fut, codes))
        while len(self.inflight) > (1 + INFLIGHT) * self.decoders:  # bounds the batches held in memory
            self._frame(self.inflight.popleft())

    def _frame(self, part: pl.DataFrame | _Failed | Future) -> pl.DataFrame:
        """A part's frame (waiting for it if it is being decoded), or its batch's error."""
        got = part.result() if isinstance(part, Future) else part
        if isinstance(got, _Failed):
            self.raised.append(got.error)  # raised in order: not to be settled again (tables)
            raise got.error
        return got

    def drain(self) -> None:
        """Wait for the batches being decoded, in the order they were handed out (the first error raised)."""
        while self.inflight:
            self._frame(self.inflight.popleft())

    def settle(self) -> None:
        """Before an error reading the next archive is raised: decode what the earlier ones left pending, so
        that a message of theirs that does not decode is the error raised instead (the earlier archive)."""
        k = len(self.bases)  # the archive being read: its rows are not decoded
        for n in self.events:
            self.pending[n] = [e for e in self.pending[n] if e[0] != k]
            self._flush(n)
        self.drain()

    def finish(self) -> dict[str, pl.DataFrame]:
        sch = schemas()
        for name in self.events:
            self._flush(name)
        self.drain()
        names = _names(self.bases, self.hashes)
        keys = pl.DataFrame([names, self.algorithms, self.seeds], schema=KEY_COLUMNS, orient="col")
        out = {
            "runs": pl.DataFrame(
                [{"run": r, **row} for r, row in zip(names, self.runs, strict=True)], schema=sch["runs"]
            )
        }
        for name in self.events:
            parts = self.parts[name]
            if not parts:
                out[name] = pl.DataFrame(schema=sch[name])
                continue
            df = pl.concat([self._frame(p) for p, _ in parts]) if len(parts) > 1 else self._frame(parts[0][0])
            out[name] = pl.concat([keys[np.concatenate([c for _, c in parts])], df], how="horizontal")
        rest = {k: v for k, v in sch["evaluations"].items() if k not in KEY_COLUMNS}
        ev = pl.DataFrame(self.evals, schema={"@arc": pl.Int64, **rest}, orient="row")
        out["evaluations"] = pl.concat([keys[ev["@arc"].to_numpy()], ev.drop("@arc")], how="horizontal")
        return {n: out[n] for n in TABLE_NAMES if n in out}


class _Failed(typing.NamedTuple):
    """A batch that does not decode: the error (naming its first archive that fails) and the batch."""

    error: ArchiveError
    batch: list[tuple[int, Path, list[bytes] | pl.Series]]


def _nbytes(msgs: list[bytes] | pl.Series) -> int:
    return int(msgs.bin.size().sum()) if isinstance(msgs, pl.Series) else sum(map(len, msgs))


def _decode(
    cls: type[Event], batch: list[tuple[int, Path, list[bytes] | pl.Series]], packed: bool
) -> pl.DataFrame | _Failed:
    """A batch's frame: the canonical decoder on all its messages, or the general one archive by archive."""
    lists = [ms for _, _, ms in batch]
    if not lists:
        return pl.DataFrame(schema=event_schema(cls))
    if len(lists) == 1:
        msgs = lists[0]
    elif any(isinstance(ms, pl.Series) for ms in lists):
        msgs = pl.concat([ms if isinstance(ms, pl.Series) else pl.Series("m", ms, pl.Binary) for ms in lists])
    else:
        msgs = [m for ms in lists for m in ms]
    df = decode_canonical(msgs, cls, packed)
    if df is not None:
        return df
    try:
        return pl.concat([checked_ndjson(ms, cls, where, packed) for _, where, ms in batch])
    except ArchiveError as exc:
        return _Failed(exc, batch)


def tables(
    archives: Iterable[Archive | str | Path], only: Iterable[str] | None = None, *, decoders: int | None = None
) -> dict[str, pl.DataFrame]:
    """The eight tables of a set of archives (each concatenated over runs, in the given order).

    ``only``: build just these tables (``runs`` and ``evaluations`` are always built). ``archives`` is read
    once, in order, one archive at a time (a generator that reads each lazily keeps one in memory). An item
    may be an archive's path: it is then read chunk by chunk, its messages decoded as they come, so that a
    large archive never sits in memory whole (what ``tables([read_archive(path)])`` gives, with less memory).
    ``decoders``: threads decoding batches while the archives are read (default :data:`DECODERS`; 0: in the
    calling thread); the tables are the same whatever their number.

    Raises:
        ValueError: an unknown table name in ``only``.
        ArchiveError: a message that does not match its schema (the first archive, in order, whose
            messages of a table fail), or an archive that cannot be read (unless an earlier one's messages
            fail: that error comes first).
    """
    want = set(TABLE_NAMES if only is None else (*only, "runs", "evaluations"))
    if want - set(TABLE_NAMES):
        raise ValueError(
            f"unknown table(s) {', '.join(sorted(want - set(TABLE_NAMES)))}; expected {', '.join(TABLE_NAMES)}"
        )
    n = DECODERS if decoders is None else decoders
    if n < 0:
        raise ValueError(f"decoders must be 0 or more (got {n})")
    with ThreadPoolExecutor(n, thread_name_prefix="sgim-tables") if n else contextlib.nullcontext() as pool:
        b = _Builder(want, pool, n)
        try:
            for arc in archives:
                if isinstance(arc, Archive):
                    b.add(arc)
                else:
                    b.add_file(Path(arc))
        except ArchiveError as exc:
            if exc not in b.raised:  # an archive's read failed: an earlier one's message that fails comes first
                b.settle()
            raise
        return b.finish()
