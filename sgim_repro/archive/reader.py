"""Reading an archive back: typed events, metadata, and whether the run is complete.

CRCs are always validated. The reader walks the records in order, from the start: it never seeks into a
damaged summary and cannot hang on one. What it makes of a file (docs/reliability.md, "Archives"):

* **Whole**: the magic, the records, a data-end record, the summary, a footer whose offsets and summary
  CRC check out, and the closing magic as the file's last 8 bytes. ``complete`` when the run also
  logged its end.
* **Cut** anywhere (a run killed midway, a partial copy; also 1 to 8 bytes short, inside the closing
  magic): the prefix of whole chunks (every one CRC-checked), flagged incomplete.
* **Bytes after the closing magic** (appended to, or damaged at the end): the records before them read
  back, flagged incomplete, and the problem says how many bytes follow the footer.
* **Corrupt** (a CRC or decompression failure, records ending early in a file that ends with the magic,
  a footer that points at the wrong place): :class:`ArchiveError` naming the file.
* **Not our record**: a valid MCAP from another tool (another profile, message or schema encoding, a
  topic or schema that is not one of ours) raises :class:`ArchiveError` naming the file when read; a
  message that does not match its topic's JSON Schema (missing or extra fields, wrong types or shapes)
  raises it where the message is decoded (:meth:`Archive.events`, :meth:`Archive.check`, the tables).

The walk is :mod:`~sgim_repro.archive.walk`'s: each chunk decompressed once and its messages split in bulk
(kept as offsets into the decompressed chunks, not as a Python object per message; :attr:`Archive.raw` is
built on first use). A file it does not vouch for (damaged, cut inside anything but a chunk's data or a
message index, written by another tool in ways ours never is) is walked again record by record with
``mcap``'s stream reader (the reference walk, below), whose verdict stands: the same archive or the same error.
"""

from __future__ import annotations

import io
import json
import mmap
import struct
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import EndOfFile
from mcap.records import Attachment, Channel, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from ..events import TOPICS, Evaluation, Event, MessageError, RunFinished, RunStarted, decoder, json_schema
from .walk import walk

MAGIC = b"\x89MCAP0\r\n"
PROFILE = "sgim-repro"


class ArchiveError(ValueError):
    """An archive that cannot be read: missing, not MCAP, corrupt, or not an sgim-repro record."""


@dataclass(frozen=True, eq=False)
class _Messages:
    """An archive's messages in event order (sorted by sequence, ties in file order), without a Python object
    per message: message ``i`` is ``bufs[buf[i]][start[i]:end[i]]`` on topic ``names[topic[i]]``."""

    bufs: tuple[bytes, ...] = ()
    buf: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    start: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    end: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    seq: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    topic: np.ndarray = field(default_factory=lambda: np.zeros(0, np.int64))
    names: tuple[str, ...] = ()
    index: dict[str, np.ndarray] = field(default_factory=dict)  # topic -> its events' positions, in order

    @classmethod
    def build(cls, segments: list[tuple], names: list[str]) -> _Messages:
        """From runs ``(data, topic code, sequence, start, end)`` in file order."""
        if not segments:
            return cls()
        ids: dict[int, int] = {}
        bufs: list[bytes] = []
        for seg in segments:
            if id(seg[0]) not in ids:
                ids[id(seg[0])] = len(bufs)
                bufs.append(seg[0])
        buf = np.concatenate([np.full(len(seg[1]), ids[id(seg[0])], np.int64) for seg in segments])
        topic, seq, start, end = (np.concatenate([seg[k] for seg in segments]) for k in range(1, 5))
        if len(seq) > 1 and (seq[1:] < seq[:-1]).any():
            o = np.argsort(seq, kind="stable")
            buf, topic, seq, start, end = buf[o], topic[o], seq[o], start[o], end[o]
        codes, first = np.unique(topic, return_index=True)
        index = {names[c]: np.flatnonzero(topic == c) for c in codes[np.argsort(first)].tolist()}
        return cls(tuple(bufs), buf, start, end, seq, topic, tuple(names), index)

    def datas(self, topic: str, lo: int = 0, hi: int | None = None) -> list[bytes]:
        """Messages ``lo`` to ``hi`` (default: every one) of ``topic``, as bytes."""
        ix = self.index.get(topic)
        if ix is None:
            return []
        ix = ix[lo:hi]
        bufs = self.bufs
        return [
            bufs[b][s:e]
            for b, s, e in zip(self.buf[ix].tolist(), self.start[ix].tolist(), self.end[ix].tolist(), strict=True)
        ]

    def data(self, topic: str, i: int) -> bytes:
        j = self.index[topic][i]
        return self.bufs[self.buf[j]][self.start[j] : self.end[j]]


@dataclass
class Archive:
    """What an archive holds.

    Attributes:
        path: the file.
        raw: per topic, the messages' JSON bytes in event order (a list built on first use).
        metadata: MCAP metadata records by name.
        complete: the writer finished (footer present, nothing after it) and the run logged its end.
        problem: why it is incomplete, in words (None when complete).
        cut: the file ends before its footer (a run killed midway, a partial copy).
        n_events: number of events.
        forms: per topic, the schema version whose messages its channel holds (see :func:`_foreign_channel`):
            3 on, the float vectors are base64 strings in :attr:`raw`; 4 on, the fields of
            :data:`~sgim_repro.events.RENAMED` have their new names.
        attachments: the MCAP attachments by name (their data, CRC-checked): a columnar copy of the tables,
            schema version 4 on.
    """

    path: Path
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False
    problem: str | None = None
    cut: bool = False
    n_events: int = 0
    _msgs: _Messages = field(default_factory=_Messages, repr=False, compare=False)
    _raw: dict[str, list[bytes]] | None = field(default=None, repr=False, compare=False)
    #: topics handed out while read (read_archive_streaming): their count and last message, nothing else
    _streamed: dict[str, tuple[int, bytes]] = field(default_factory=dict, repr=False, compare=False)
    forms: dict[str, int] = field(default_factory=dict, repr=False, compare=False)
    attachments: dict[str, bytes] = field(default_factory=dict, repr=False, compare=False)

    @property
    def raw(self) -> dict[str, list[bytes]]:
        """Per topic (those with messages, in the order they first occur), the messages' bytes in event order."""
        if self._raw is None:
            self._raw = {t: self._msgs.datas(t) for t in self._msgs.index}
        return self._raw

    @property
    def _order(self) -> list[tuple[int, str, int]]:
        """Per event, in order: (sequence, topic, its position among the topic's messages)."""
        m = self._msgs
        nth = np.zeros(len(m.topic), np.int64)
        for ix in m.index.values():
            nth[ix] = np.arange(len(ix))
        names = m.names
        return [(q, names[t], i) for q, t, i in zip(m.seq.tolist(), m.topic.tolist(), nth.tolist(), strict=True)]

    def count(self, topic: str) -> int:
        """Number of messages of ``topic``."""
        if topic in self._streamed:
            return self._streamed[topic][0]
        ix = self._msgs.index.get(topic)
        return 0 if ix is None else len(ix)

    def message_bytes(self, topic: str, lo: int = 0, hi: int | None = None) -> list[bytes]:
        """Messages ``lo`` to ``hi`` (default: every one) of ``topic`` as bytes (from :attr:`raw` if it is built,
        else a fresh list, not kept)."""
        return self._raw.get(topic, [])[lo:hi] if self._raw is not None else self._msgs.datas(topic, lo, hi)

    def message_sizes(self, topic: str) -> np.ndarray:
        """The size in bytes of each message of ``topic`` (int64), in order."""
        ix = self._msgs.index.get(topic)
        return np.zeros(0, np.int64) if ix is None else self._msgs.end[ix] - self._msgs.start[ix]

    def events(self) -> list[Event]:
        """All events, typed, in the order they were emitted.

        Raises:
            ArchiveError: a message that does not match its topic's schema (named with the file).
        """
        return [self.decode(topic, i) for _, topic, i in self._order]

    def check(self) -> None:
        """Decode every message against its schema (what :meth:`events` does), and check the columnar copy
        (schema 4 on) against them: the same rows.

        Raises:
            ArchiveError: the first message that does not match, a run with several start or end events, or a
                columnar copy that is damaged or differs from the messages.
        """
        for topic in (RunStarted.TOPIC, RunFinished.TOPIC):
            if self.count(topic) > 1:
                raise ArchiveError(f"{self.path}: {self.count(topic)} {topic} events (a run has one)")
        from .columnar import EVENT_TABLES, copy_of, evaluations_frame, frame, run_frame

        decoded = {topic: self.decoded(topic) for topic in self.raw}
        try:
            copy = copy_of(self)
        except ValueError as exc:
            raise ArchiveError(f"{self.path}: {exc}") from None
        for name, df in (copy or {}).items():
            if name == "run":
                st, fin = (decoded.get(t.TOPIC, [None])[0] for t in (RunStarted, RunFinished))
                want, what = run_frame(st, fin, self.count("movement"), self.count("episode")), "start and end"
            else:
                cls = EVENT_TABLES.get(name, Evaluation)
                events = decoded.get(cls.TOPIC, [])
                want = frame(cls, events) if name in EVENT_TABLES else evaluations_frame(events)
                what = cls.TOPIC
            if not df.equals(want):
                raise ArchiveError(
                    f"{self.path}: its columnar copy does not match its messages: its {name} table does not hold "
                    f"its {what} messages"
                )

    def started(self) -> RunStarted | None:
        """The run's start event (config, seed, hashes), if present."""
        return self.decode(RunStarted.TOPIC, 0) if self.count(RunStarted.TOPIC) else None  # type: ignore[return-value]

    def counts(self) -> dict[str, int]:
        """Number of events per topic."""
        return dict(
            sorted(
                {
                    **{t: len(v) for t, v in self._msgs.index.items()},
                    **{t: c for t, (c, _) in self._streamed.items()},
                }.items()
            )
        )

    def decode(self, topic: str, i: int) -> Event:
        """Message ``i`` of ``topic`` as a typed event, checked against its topic's schema
        (:func:`~sgim_repro.events.decoder`).

        Raises:
            ArchiveError: not JSON, not an object, missing or extra fields, or a value of the wrong type.
        """
        if topic in self._streamed and i == self._streamed[topic][0] - 1:
            raw = self._streamed[topic][1]
        else:
            raw = self._raw[topic][i] if self._raw is not None else self._msgs.data(topic, i)
        try:
            return decoder(topic, self.forms.get(topic, 2))(raw)
        except MessageError as exc:
            what = "is not JSON" if str(exc).startswith("not JSON") else f"does not match the {topic} schema"
            raise ArchiveError(f"{self.path}: {topic} message {i} {what}: {exc}") from None

    def decoded(self, topic: str) -> list[Event]:
        """Every message of ``topic`` as a checked event (see :meth:`decode`)."""
        return [self.decode(topic, i) for i in range(self.count(topic))]


# ----- channels: which are ours, and in which form ----------------------------------------------------------------
_FORMS = (2, 3, 4)  # the distinct message forms: 1 and 2 write the same messages; 3 packs vectors; 4 renames
_SCHEMA_FIELDS: dict[str, dict[int, tuple[dict, list]]] = {}  # topic -> form -> (properties, required)
_SAME_SCHEMA: dict[tuple[str, bytes], int | None] = {}  # (topic, schema bytes) -> form, or None: not ours


def _foreign_channel(ch: Channel, sch: Schema | None) -> tuple[str | None, int]:
    """Why a channel is not one of an sgim-repro archive's (or None), and the form of its messages: the
    schema version (of :data:`_FORMS`) whose channel schema it has (a topic whose messages are the same in
    several versions: the first)."""
    cls = TOPICS.get(ch.topic)
    if cls is None:
        return f"its channel {ch.topic!r} is not an sgim-repro event topic (expected {', '.join(TOPICS)})", 0
    if ch.message_encoding != "json":
        return f"its channel {ch.topic!r} has message encoding {ch.message_encoding!r} (expected 'json')", 0
    if sch is None:
        return f"its channel {ch.topic!r} has no schema (schema id {ch.schema_id})", 0
    if sch.encoding != "jsonschema":
        return f"the schema of its channel {ch.topic!r} has encoding {sch.encoding!r} (expected 'jsonschema')", 0
    if ch.topic not in _SCHEMA_FIELDS:
        shapes = {}
        for version in _FORMS[-1:] if cls.ON_DEMAND else _FORMS:
            ours = json_schema(cls, version)
            shapes[version] = (ours["properties"], ours["required"])
        _SCHEMA_FIELDS[ch.topic] = shapes
    key = (ch.topic, bytes(sch.data))
    if key not in _SAME_SCHEMA:
        try:
            theirs = json.loads(sch.data)
            fields = (theirs["properties"], theirs["required"])
        except (ValueError, TypeError, KeyError, RecursionError):
            fields = None
        _SAME_SCHEMA[key] = next((v for v, shape in _SCHEMA_FIELDS[ch.topic].items() if fields == shape), None)
        if len(_SAME_SCHEMA) > 256:  # another tool's schemas are not kept without bound
            _SAME_SCHEMA.pop(next(iter(_SAME_SCHEMA)))
    form = _SAME_SCHEMA[key]
    if sch.name != f"sgim_repro.{cls.__name__}" or form is None:
        return f"the schema of its channel {ch.topic!r} ({sch.name!r}) is not sgim-repro's {cls.__name__} schema", 0
    return None, form


# ----- the walk --------------------------------------------------------------------------------------------------
def read_archive(path: str | Path) -> Archive:
    """Read an MCAP archive written by :class:`~sgim_repro.archive.writer.McapSink`.

    Raises:
        ArchiveError: the file is missing or unreadable, is not MCAP, is corrupt (a CRC or decompression
            failure, or damage before its end), or is an MCAP file that is not an sgim-repro archive.
    """
    p = Path(path)
    if not p.is_file():
        raise ArchiveError(f"{p}: no such archive" + (" (it is a folder)" if p.is_dir() else ""))
    try:
        blob = p.read_bytes()
    except OSError as exc:
        raise ArchiveError(f"{p}: cannot read the archive: {exc.strerror or exc}") from None
    return read_archive_bytes(blob, p)


def _corrupt(p: Path, why: str) -> ArchiveError:
    return ArchiveError(f"{p} is corrupt: {why}")


def read_archive_bytes(blob: bytes, p: Path) -> Archive:
    """:func:`read_archive` of bytes in memory (``p`` names them in messages), e.g. a run sent by a worker."""
    p = Path(p)
    if blob[: len(MAGIC)] != MAGIC:
        if MAGIC.startswith(blob):  # empty, or cut inside the opening magic: an empty prefix
            arc = Archive(p)
            arc.problem = f"{p} is incomplete: the file was cut after {len(blob)} bytes, before any record; no events"
            return arc
        raise ArchiveError(f"{p} is not an MCAP archive (it does not start with the MCAP magic bytes)")
    w = _Walk(p, Archive(p))
    try:
        w.truncated = walk(blob, w)
    except Exception:  # noqa: BLE001 - Fallback, or anything else the fast walk did not expect: it vouches for nothing
        w = _reference_walk(blob, p)
    else:
        if w.truncated and len(blob) > 2 * len(MAGIC) and blob[-len(MAGIC) :] == MAGIC:
            raise _corrupt(p, "its records end early although the file ends with the MCAP magic")
    return _finish(blob, p, w)


def read_archive_streaming(
    path: str | Path, topics: Iterable[str], take: Callable[[str, bytes, np.ndarray, np.ndarray, bool], None]
) -> Archive | None:
    """:func:`read_archive` of a file that hands the messages of ``topics`` to ``take(topic, data, start,
    end, form)`` as each chunk is read (``data[start[i]:end[i]]`` the messages, in event order; ``form``:
    the schema version of their form, :attr:`Archive.forms`) instead of keeping them. The
    archive returned holds the other topics; of these, only their counts and last messages. The file is
    mapped and its pages released as the walk passes them: one chunk at a time is in memory.

    Returns None if the file cannot be read that way (the fast walk does not vouch for it, or its messages
    are not in sequence order): read it with :func:`read_archive` (``take`` may have had some messages;
    discard them).

    Raises:
        ArchiveError: as :func:`read_archive`, for a file the fast walk read.
    """
    p = Path(path)
    try:
        with open(p, "rb") as f:
            mm = mmap.mmap(f.fileno(), 0, access=mmap.ACCESS_READ)
    except (OSError, ValueError):  # missing, unreadable, empty: read_archive says what it is
        return None
    if mm[: len(MAGIC)] != MAGIC:
        return None
    w = _Walk(p, Archive(p))
    w.stream, w.streamed_topics = take, frozenset(topics)
    released = 0

    def passed(end: int) -> None:
        nonlocal released
        upto = end - end % mmap.PAGESIZE
        if upto > released and hasattr(mmap, "MADV_DONTNEED"):
            mm.madvise(mmap.MADV_DONTNEED, released, upto - released)
            released = upto

    try:
        w.truncated = walk(mm, w, passed)
    except Exception:  # noqa: BLE001 - as in read_archive_bytes: the reference walk decides, in read_archive
        return None
    if not w.in_order:
        return None
    if w.truncated and len(mm) > 2 * len(MAGIC) and mm[-len(MAGIC) :] == MAGIC:
        raise _corrupt(p, "its records end early although the file ends with the MCAP magic")
    return _finish(mm, p, w)


_DATA_END = 1 + 8 + 4  # opcode, length, data_section_crc


def read_archive_summary(path: str | Path, blob: bytes | None = None) -> Archive | None:
    """A whole, complete archive read from its summary alone, for its tables (schema 4's): the columnar copy's
    attachments and each topic's count (the summary's statistics); no chunk is decompressed. Nothing is
    trusted unchecked:
    the file must end with its footer and the MCAP magic, the footer, the data-end record and the summary must
    be where the footer says, the summary must pass its CRC and the data section, every byte of every record
    before the summary (chunks, attachments, metadata), its CRC, the header must be sgim-repro's and every
    channel one of its topics, and the copy whole.

    Returns None otherwise (anything damaged, cut, appended to, foreign, incomplete, or without a copy): read
    it with :func:`read_archive`, whose verdict then stands. The archive returned holds no message
    (:meth:`Archive.count` gives every topic's count; its start and end are in the copy's ``run`` table).
    """
    from mcap.reader import SeekingReader

    p = Path(path)
    try:
        blob = p.read_bytes() if blob is None else blob
    except OSError:
        return None
    n = len(blob)
    if n < 2 * len(MAGIC) + _FOOTER + _DATA_END or blob[: len(MAGIC)] != MAGIC or blob[-len(MAGIC) :] != MAGIC:
        return None
    end = n - len(MAGIC)
    summary_start = int.from_bytes(blob[end - _FOOTER + 9 : end - _FOOTER + 17], "little")
    de = summary_start - _DATA_END
    if not len(MAGIC) <= de < summary_start <= end - _FOOTER:
        return None
    if blob[de] != 0x0F or blob[de + 1 : de + 9] != (4).to_bytes(8, "little"):
        return None
    data_crc = int.from_bytes(blob[de + 9 : de + 13], "little")
    if not data_crc or zlib.crc32(memoryview(blob)[:de]) != data_crc:
        return None
    try:
        footer = Footer(
            summary_start=summary_start,
            summary_offset_start=int.from_bytes(blob[end - _FOOTER + 17 : end - _FOOTER + 25], "little"),
            summary_crc=int.from_bytes(blob[end - 4 : end], "little"),
        )
        _check_footer(p, blob, footer, end, summary_start)
        if not footer.summary_crc:
            return None
        reader = SeekingReader(io.BytesIO(blob), validate_crcs=True)
        header, summary = reader.get_header(), reader.get_summary()
        if header.profile != PROFILE or summary is None or summary.statistics is None:
            return None
        arc = Archive(p)
        topics = {}
        for ch in summary.channels.values():
            why, form = _foreign_channel(ch, summary.schemas.get(ch.schema_id))
            if why:
                return None
            arc.forms[ch.topic], topics[ch.id] = form, ch.topic
        counts = dict.fromkeys(TOPICS, 0)
        for cid, count in summary.statistics.channel_message_counts.items():
            counts[topics[cid]] += count
        if counts[RunStarted.TOPIC] != 1 or counts[RunFinished.TOPIC] != 1:
            return None
        arc.attachments = {a.name: bytes(a.data) for a in reader.iter_attachments()}
        arc.metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
    except Exception:  # noqa: BLE001 - whatever the summary walk makes of a file, read_archive decides
        return None
    if "interrupted" in arc.metadata:
        return None
    arc._streamed = {t: (c, b"") for t, c in counts.items() if c}
    arc.n_events = summary.statistics.message_count
    arc.complete = True
    return arc


def _reference_walk(blob: bytes, p: Path) -> _Walk:
    """The walk with mcap's stream reader, record by record: the reference :func:`walk` falls back on."""
    w = _Walk(p, Archive(p))
    with io.BytesIO(blob) as f:
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                w.take(rec, f.tell())
        except (EndOfFile, struct.error):
            if w.footer is None:
                if len(blob) > 2 * len(MAGIC) and blob[-len(MAGIC) :] == MAGIC:
                    raise _corrupt(p, "its records end early although the file ends with the MCAP magic") from None
                w.truncated = True
            # after the footer only the closing magic is read: the tail check below decides
        except Exception as exc:  # noqa: BLE001 - CRC, zstd, record errors: a damaged record may fail anywhere
            if w.footer is None:
                raise _corrupt(p, f"{type(exc).__name__}: {exc}") from None
    return w


def _finish(blob: bytes, p: Path, w: _Walk) -> Archive:
    """The archive a walk has seen, once the footer, the closing magic and its provenance check out."""
    arc = w.arc
    tail = b""
    if w.footer is not None:
        _check_footer(p, blob, w.footer, w.footer_end, w.data_end)
        tail = blob[w.footer_end :]
        if tail[: len(MAGIC)] != MAGIC and not MAGIC.startswith(tail):
            raise _corrupt(p, "the closing MCAP magic after its footer is damaged")
    for att, end in w.attachments:
        size = 8 + 8 + 4 + len(att.name.encode()) + 4 + len(att.media_type.encode()) + 8 + len(att.data)
        crc = int.from_bytes(blob[end - 4 : end], "little")
        if crc and zlib.crc32(blob[end - 4 - size : end - 4]) != crc:
            raise _corrupt(p, f"its attachment {att.name!r} fails its CRC")
    if not w.header and (w.n_messages or w.channels or w.footer is not None):
        w.not_ours("it has no header record")
    if w.foreign:  # only now: a damaged file is corrupt (above), an intact one is not ours
        raise ArchiveError(w.foreign)
    arc._msgs = _Messages.build(w.segments(), w.names)
    arc._streamed = {w.names[c]: (n, last) for c, (n, last) in w.streamed.items()}
    arc.n_events = len(arc._msgs.seq) + sum(n for n, _ in arc._streamed.values())
    finished = arc.count(RunFinished.TOPIC) > 0
    arc.complete = w.footer is not None and tail == MAGIC and finished
    arc.cut = w.footer is None
    if not arc.complete:
        arc.problem = f"{p} is incomplete: {_why(arc, w.footer is not None, w.truncated, tail)}; {_extent(arc)}"
    return arc


class _Walk:
    """What the record walk has seen: messages by channel, metadata, where the data end and footer are,
    and the first sign that the file is not an sgim-repro archive (reported only if the file is intact)."""

    def __init__(self, p: Path, arc: Archive) -> None:
        self.p, self.arc = p, arc
        self.channels: dict[int, str] = {}
        self.schemas: dict[int, Schema] = {}
        self.foreign_ids: set[int] = set()
        self.names: list[str] = []  # topic code -> topic
        self._codes: dict[str, int] = {}
        self._runs: list[tuple] = []  # (data, topic code, sequence, start, end), in file order
        self._one: list[tuple[int, int, bytes]] = []  # (sequence, topic code, data) of Message records
        self._lut: np.ndarray | None = None  # channel id -> topic code, -2 foreign, -1 unknown
        self.n_messages = 0
        self.stream: Callable[[str, bytes, np.ndarray, np.ndarray, bool], None] | None = None  # read_archive_streaming
        self.streamed_topics: frozenset[str] = frozenset()
        self.streamed: dict[int, tuple[int, bytes]] = {}  # topic code -> (count, last message)
        self.in_order, self._last_seq = True, -1
        self.footer: Footer | None = None
        self.footer_end = self.data_end = 0
        self.header = self.truncated = False
        self.foreign: str | None = None
        self.attachments: list[tuple[Attachment, int]] = []  # and the offset just after each

    def _code(self, topic: str) -> int:
        if topic not in self._codes:
            self._codes[topic] = len(self.names)
            self.names.append(topic)
        return self._codes[topic]

    def segments(self) -> list[tuple]:
        """The messages taken, as runs (those of Message records joined into one)."""
        if not self._one:
            return self._runs
        data = b"".join(d for _, _, d in self._one)
        ends = np.cumsum([len(d) for _, _, d in self._one], dtype=np.int64)
        seq, code = (np.array([m[k] for m in self._one], np.int64) for k in (0, 1))
        return [*self._runs, (data, code, seq, ends - [len(d) for _, _, d in self._one], ends)]

    def take_run(self, data: bytes, chan: np.ndarray, seq: np.ndarray, start: np.ndarray, end: np.ndarray) -> None:
        """Consecutive messages of a chunk, as :meth:`take` would take them one by one."""
        if self._lut is None:
            lut = np.full(max([0, *self.channels, *self.foreign_ids]) + 2, -1, np.int64)  # the last: any other id
            lut[list(self.foreign_ids)] = -2
            for cid, topic in self.channels.items():
                lut[cid] = self._code(topic)
            self._lut = lut
        code = self._lut[np.minimum(chan, len(self._lut) - 1)]
        unknown = code == -1
        if unknown.any():
            cid = int(chan[np.argmax(unknown)])
            self.not_ours(f"a message on channel {cid}, which has no channel record", corrupt=True)
        keep = code >= 0
        if not keep.all():
            code, seq, start, end = code[keep], seq[keep], start[keep], end[keep]
        if len(code) and self.stream is not None:
            code, seq, start, end = self._hand_out(data, code, seq, start, end)
        if len(code):
            self._runs.append((data, code, seq, start, end))
            self.n_messages += len(code)

    def _hand_out(self, data: bytes, code: np.ndarray, seq: np.ndarray, start: np.ndarray, end: np.ndarray) -> tuple:
        """Hand the streamed topics' messages of a run to ``stream``; the rest, to keep."""
        if seq[0] < self._last_seq or (seq[1:] < seq[:-1]).any():
            self.in_order = False
        self._last_seq = int(seq[-1])
        out = np.array([t in self.streamed_topics for t in self.names])[code]
        for c in np.unique(code[out]).tolist():
            sel = code == c
            s, e = start[sel], end[sel]
            topic = self.names[c]
            self.stream(topic, data, s, e, self.arc.forms.get(topic, 2))
            n = self.streamed.get(c, (0, b""))[0] + len(s)
            self.streamed[c] = (n, data[int(s[-1]) : int(e[-1])])
        self.n_messages += int(out.sum())
        return code[~out], seq[~out], start[~out], end[~out]

    def take(self, rec: Any, pos: int) -> None:
        """One record; ``pos`` is the offset just after it (after its chunk, for a chunk's records)."""
        if isinstance(rec, Message):
            topic = self.channels.get(rec.channel_id)
            if topic is not None:
                self._one.append((rec.sequence, self._code(topic), rec.data))
                self.n_messages += 1
            elif rec.channel_id not in self.foreign_ids:
                self.not_ours(f"a message on channel {rec.channel_id}, which has no channel record", corrupt=True)
        elif isinstance(rec, Channel):
            self._lut = None
            why, form = _foreign_channel(rec, self.schemas.get(rec.schema_id))
            if why:
                self.not_ours(why)
                self.foreign_ids.add(rec.id)
            elif rec.id not in self.foreign_ids:
                self.channels[rec.id] = rec.topic
                self.arc.forms[rec.topic] = form
        elif isinstance(rec, Attachment):  # its CRC is checked in _finish (mcap's parser skips it)
            self.attachments.append((rec, pos))
            self.arc.attachments[rec.name] = bytes(rec.data)
        elif isinstance(rec, Schema):
            self.schemas[rec.id] = rec
        elif isinstance(rec, Metadata):
            self.arc.metadata[rec.name] = dict(rec.metadata)
        elif isinstance(rec, Header):
            self.header = True
            if rec.profile != PROFILE:
                self.not_ours(f"its profile is {rec.profile!r} (expected {PROFILE!r}; written by {rec.library!r})")
        elif isinstance(rec, DataEnd):
            self.data_end = pos
        elif isinstance(rec, Footer):
            self.footer, self.footer_end = rec, pos

    def not_ours(self, why: str, corrupt: bool = False) -> None:
        """Keep the first reason the file is not an sgim-repro archive (or, ``corrupt``, not valid MCAP)."""
        if self.foreign is None:
            self.foreign = (
                str(_corrupt(self.p, why))
                if corrupt
                else f"{self.p} is an MCAP file but not an sgim-repro archive: {why}"
            )


def _why(arc: Archive, footer: bool, truncated: bool, tail: bytes) -> str:
    if truncated:
        return "the file was cut (the run was killed or is still running)"
    if footer and len(tail) < len(MAGIC):
        return f"the file was cut {len(MAGIC) - len(tail)} byte(s) short, inside its closing MCAP magic"
    if footer and len(tail) > len(MAGIC):
        n = len(tail) - len(MAGIC)
        return f"{n} unexpected byte(s) follow its MCAP footer and closing magic (appended to, or damaged)"
    stop = arc.metadata.get("interrupted")
    if stop and stop.get("signal"):
        return f"the run was interrupted by {stop['signal']} at movement {stop.get('movements', '?')}"
    if stop and stop.get("error"):
        return f"the run stopped on an error ({stop['error']})"
    return "the run did not log its end"


def _extent(arc: Archive) -> str:
    moves = arc.count("movement")
    last = arc.decode("movement", moves - 1).index if moves else -1
    return f"it reads back up to movement {last + 1} ({arc.n_events} events)"


_FOOTER = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc


def _check_footer(p: Path, blob: bytes, footer: Footer, end: int, data_end: int) -> None:
    """The footer is a whole 20-byte record right after the data section's end and its summary, which pass
    their CRC (the stream reader checks the chunks and the data section)."""
    start = end - _FOOTER
    if start < 0 or blob[start] != 0x02 or struct.unpack_from("<Q", blob, start + 1)[0] != _FOOTER - 9:
        raise _corrupt(p, "its footer record is damaged")
    if not data_end:
        raise _corrupt(p, "it has a footer but no data-end record")
    if footer.summary_start not in (0, data_end) or not (
        footer.summary_offset_start == 0 or data_end <= footer.summary_offset_start <= start
    ):
        raise _corrupt(p, "its footer does not point at its summary section")
    if footer.summary_crc and zlib.crc32(blob[data_end : end - 4]) != footer.summary_crc:
        raise _corrupt(p, "the summary section fails its CRC")
