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

import dataclasses
import io
import json
import math
import mmap
import struct
import types
import typing
import zlib
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from mcap.exceptions import EndOfFile
from mcap.records import Channel, DataEnd, Footer, Header, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from ..events import PACKED_VECTORS, TOPICS, Event, RunFinished, RunStarted, json_schema, unpack_vector, vector_fields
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
        n_events: number of events.
        packed: the topics whose channel schema packs the float vectors (schema version 3); their messages'
            vectors are base64 strings in :attr:`raw`, lists of floats from :meth:`message` on.
    """

    path: Path
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False
    problem: str | None = None
    n_events: int = 0
    _msgs: _Messages = field(default_factory=_Messages, repr=False, compare=False)
    _raw: dict[str, list[bytes]] | None = field(default=None, repr=False, compare=False)
    #: topics handed out while read (read_archive_streaming): their count and last message, nothing else
    _streamed: dict[str, tuple[int, bytes]] = field(default_factory=dict, repr=False, compare=False)
    packed: frozenset[str] = field(default=frozenset(), repr=False, compare=False)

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
        """Decode every message against its schema (what :meth:`events` does, without keeping them).

        Raises:
            ArchiveError: the first message that does not match, or a run with several start or end events.
        """
        for topic in (RunStarted.TOPIC, RunFinished.TOPIC):
            if self.count(topic) > 1:
                raise ArchiveError(f"{self.path}: {self.count(topic)} {topic} events (a run has one)")
        for topic, msgs in self.raw.items():
            for i in range(len(msgs)):
                self.message(topic, i)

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

    def message(self, topic: str, i: int) -> dict[str, Any]:
        """Message ``i`` of ``topic`` as a dict, checked against the topic's schema.

        Raises:
            ArchiveError: not JSON, not an object, missing or extra fields, or a value of the wrong type.
        """
        if topic in self._streamed and i == self._streamed[topic][0] - 1:
            raw = self._streamed[topic][1]
        else:
            raw = self._raw[topic][i] if self._raw is not None else self._msgs.data(topic, i)
        try:
            obj = json.loads(raw)
        except (ValueError, RecursionError) as exc:  # JSONDecodeError, UnicodeDecodeError
            raise ArchiveError(f"{self.path}: {topic} message {i} is not JSON ({exc})") from None
        why = _unpack(topic, obj) if topic in self.packed and type(obj) is dict else None
        why = why or _mismatch(topic, obj)
        if why:
            raise ArchiveError(f"{self.path}: {topic} message {i} does not match the {topic} schema: {why}")
        return obj

    def messages(self, topic: str) -> list[dict[str, Any]]:
        """Every message of ``topic`` as a checked dict (see :meth:`message`)."""
        return [self.message(topic, i) for i in range(self.count(topic))]

    def decode(self, topic: str, i: int) -> Event:
        """Message ``i`` of ``topic`` as a typed event (checked, see :meth:`message`)."""
        cls, fields = _spec(topic)
        obj = self.message(topic, i)
        return cls(**{name: tuple(obj[name]) if tup else obj[name] for name, _, _, tup in fields})


# ----- message schemas: one checker per field, from the event dataclasses' type hints -------------------------
def _number(v: Any) -> bool:
    return type(v) is int or (type(v) is float and math.isfinite(v))


def _checker(tp: Any) -> tuple[Callable[[Any], bool], str, str]:
    """A predicate for decoded JSON values of type ``tp``, and its name in words (singular, plural)."""
    origin = typing.get_origin(tp)
    if tp is int:
        return (lambda v: type(v) is int), "an integer", "integers"
    if tp is float:
        return _number, "a finite number", "finite numbers"
    if tp is str:
        return (lambda v: type(v) is str), "a string", "strings"
    if tp is bool:
        return (lambda v: type(v) is bool), "a boolean", "booleans"
    if tp is dict:
        return (lambda v: type(v) is dict), "an object", "objects"
    if origin is dict:
        inner, _, what = _checker(typing.get_args(tp)[1])
        return (lambda v: type(v) is dict and all(inner(x) for x in v.values())), f"an object of {what}", "objects"
    if origin is tuple:
        inner, _, what = _checker(typing.get_args(tp)[0])
        return (lambda v: type(v) is list and all(inner(x) for x in v)), f"an array of {what}", "arrays"
    if origin in (typing.Union, types.UnionType):
        arg = next(a for a in typing.get_args(tp) if a is not type(None))
        inner, one, many = _checker(arg)
        return (lambda v: v is None or inner(v)), f"{one} or null", many
    raise TypeError(f"no JSON check for {tp!r}")  # pragma: no cover - every event field type is above


_SPECS: dict[str, tuple[type[Event], tuple[tuple[str, Callable[[Any], bool], str, bool], ...], frozenset[str]]] = {}


def _spec(topic: str):
    """The event class of a topic and, per field: name, check, expected type in words, list -> tuple."""
    if topic not in _SPECS:
        cls = TOPICS[topic]
        hints = typing.get_type_hints(cls)
        fields = tuple(
            (f.name, *_checker(hints[f.name])[:2], typing.get_origin(hints[f.name]) is tuple)
            for f in dataclasses.fields(cls)
        )
        _SPECS[topic] = (cls, fields, frozenset(f[0] for f in fields))  # type: ignore[assignment]
    cls, fields, _ = _SPECS[topic]
    return cls, fields


def _mismatch(topic: str, obj: Any) -> str | None:
    """Why a decoded message does not match its topic's schema, or None."""
    if type(obj) is not dict:
        return f"expected a JSON object, got {type(obj).__name__}"
    _, fields = _spec(topic)
    names = _SPECS[topic][2]
    if obj.keys() != names:
        missing, extra = sorted(names - obj.keys()), sorted(obj.keys() - names)
        return "; ".join(
            [f"missing field(s) {', '.join(missing)}"] * bool(missing)
            + [f"unexpected field(s) {', '.join(map(str, extra))}"] * bool(extra)
        )
    for name, ok, what, _ in fields:
        if not ok(obj[name]):
            return f"{name} = {_short(obj[name])} is not {what}"
    return None


def _unpack(topic: str, obj: dict[str, Any]) -> str | None:
    """Unpack a schema-3 message's float vectors in place (lists of floats); why one does not unpack, or None
    (a missing field is left to :func:`_mismatch`)."""
    for name in vector_fields(TOPICS[topic]):
        if name not in obj:
            continue
        v = obj[name]
        if type(v) is not str:
            return f"{name} = {_short(v)} is not a string (a packed float64 vector, schema version {PACKED_VECTORS})"
        try:
            obj[name] = unpack_vector(v)
        except ValueError as exc:
            return f"{name} = {_short(v)} is not a packed float64 vector ({exc})"
    return None


def _short(v: Any, n: int = 60) -> str:
    text = repr(v)
    return text if len(text) <= n else text[: n - 3] + "..."


_SCHEMA_FIELDS: dict[str, dict[bool, tuple[dict, list]]] = {}  # topic -> packed -> (properties, required)
_SAME_SCHEMA: dict[tuple[str, bytes], bool | None] = {}  # (topic, schema bytes) -> packed, or None: not ours


def _foreign_channel(ch: Channel, sch: Schema | None) -> tuple[str | None, bool]:
    """Why a channel is not one of an sgim-repro archive's (or None), and whether its schema packs the float
    vectors (schema version 3 on)."""
    cls = TOPICS.get(ch.topic)
    if cls is None:
        return f"its channel {ch.topic!r} is not an sgim-repro event topic (expected {', '.join(TOPICS)})", False
    if ch.message_encoding != "json":
        return f"its channel {ch.topic!r} has message encoding {ch.message_encoding!r} (expected 'json')", False
    if sch is None:
        return f"its channel {ch.topic!r} has no schema (schema id {ch.schema_id})", False
    if sch.encoding != "jsonschema":
        return f"the schema of its channel {ch.topic!r} has encoding {sch.encoding!r} (expected 'jsonschema')", False
    if ch.topic not in _SCHEMA_FIELDS:
        shapes = {}
        for packed, version in ((False, PACKED_VECTORS - 1), (True, PACKED_VECTORS)):
            ours = json_schema(cls, version)
            shapes[packed] = (ours["properties"], ours["required"])
        _SCHEMA_FIELDS[ch.topic] = shapes
    key = (ch.topic, bytes(sch.data))
    if key not in _SAME_SCHEMA:
        try:
            theirs = json.loads(sch.data)
            fields = (theirs["properties"], theirs["required"])
        except (ValueError, TypeError, KeyError, RecursionError):
            fields = None
        shapes = _SCHEMA_FIELDS[ch.topic]
        # a topic without vectors has one shape for every version: unpacked
        _SAME_SCHEMA[key] = False if fields == shapes[False] else True if fields == shapes[True] else None
        if len(_SAME_SCHEMA) > 256:  # another tool's schemas are not kept without bound
            _SAME_SCHEMA.pop(next(iter(_SAME_SCHEMA)))
    packed = _SAME_SCHEMA[key]
    if sch.name != f"sgim_repro.{cls.__name__}" or packed is None:
        return f"the schema of its channel {ch.topic!r} ({sch.name!r}) is not sgim-repro's {cls.__name__} schema", False
    return None, packed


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
    end, packed)`` as each chunk is read (``data[start[i]:end[i]]`` the messages, in event order; ``packed``:
    their float vectors are schema version 3's strings, :attr:`Archive.packed`) instead of keeping them. The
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
    if not w.header and (w.n_messages or w.channels or w.footer is not None):
        w.not_ours("it has no header record")
    if w.foreign:  # only now: a damaged file is corrupt (above), an intact one is not ours
        raise ArchiveError(w.foreign)
    arc._msgs = _Messages.build(w.segments(), w.names)
    arc._streamed = {w.names[c]: (n, last) for c, (n, last) in w.streamed.items()}
    arc.n_events = len(arc._msgs.seq) + sum(n for n, _ in arc._streamed.values())
    finished = arc.count(RunFinished.TOPIC) > 0
    arc.complete = w.footer is not None and tail == MAGIC and finished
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
            self.stream(topic, data, s, e, topic in self.arc.packed)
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
            why, packed = _foreign_channel(rec, self.schemas.get(rec.schema_id))
            if why:
                self.not_ours(why)
                self.foreign_ids.add(rec.id)
            elif rec.id not in self.foreign_ids:
                self.channels[rec.id] = rec.topic
                if packed:
                    self.arc.packed = self.arc.packed | {rec.topic}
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
    last = arc.message("movement", moves - 1)["index"] if moves else -1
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
