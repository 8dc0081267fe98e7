"""Reading an archive back: typed events, metadata, and whether the run is complete.

CRCs are always validated. A truncated archive (a run killed midway) reads back up to its last
complete chunk and is flagged incomplete; a corrupted one raises :class:`ArchiveError` naming the file.
The reader walks the records once (mcap's stream reader): it never seeks into a damaged summary and
cannot hang on one.
"""

from __future__ import annotations

import io
import json
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path

from mcap.exceptions import EndOfFile
from mcap.records import Channel, Footer, Message, Metadata
from mcap.stream_reader import StreamReader

from ..events import Event, RunFinished, RunStarted, from_dict

MAGIC = b"\x89MCAP0\r\n"


class ArchiveError(ValueError):
    """An archive that cannot be read: missing, not MCAP, or corrupt."""


@dataclass
class Archive:
    """What an archive holds.

    Attributes:
        path: the file.
        raw: per topic, the messages' JSON bytes in event order.
        metadata: MCAP metadata records by name.
        complete: the writer finished (footer present) and the run logged its end.
        problem: why it is incomplete, in words (None when complete).
        n_events: number of events.
    """

    path: Path
    raw: dict[str, list[bytes]] = field(default_factory=dict)
    metadata: dict[str, dict[str, str]] = field(default_factory=dict)
    complete: bool = False
    problem: str | None = None
    n_events: int = 0
    _order: list[tuple[int, str, int]] = field(default_factory=list, repr=False)

    def events(self) -> list[Event]:
        """All events, typed, in the order they were emitted."""
        return [from_dict(topic, json.loads(self.raw[topic][i])) for _, topic, i in self._order]

    def started(self) -> RunStarted | None:
        """The run's start event (config, seed, hashes), if present."""
        msgs = self.raw.get(RunStarted.TOPIC)
        return from_dict(RunStarted.TOPIC, json.loads(msgs[0])) if msgs else None  # type: ignore[return-value]

    def counts(self) -> dict[str, int]:
        """Number of events per topic."""
        return {t: len(v) for t, v in sorted(self.raw.items())}


def read_archive(path: str | Path) -> Archive:
    """Read an MCAP archive written by :class:`~sgim_repro.archive.writer.McapSink`.

    Raises:
        ArchiveError: the file is missing, is not MCAP, or is corrupt (a CRC or decompression failure,
            or damage before its end).
    """
    p = Path(path)
    if not p.is_file():
        raise ArchiveError(f"{p}: no such archive")
    return read_archive_bytes(p.read_bytes(), p)


def read_archive_bytes(blob: bytes, p: Path) -> Archive:
    """:func:`read_archive` of bytes in memory (``p`` names them in messages), e.g. a run sent by a worker."""
    p = Path(p)
    if blob[: len(MAGIC)] != MAGIC:
        raise ArchiveError(f"{p} is not an MCAP archive (it does not start with the MCAP magic bytes)")
    ends_with_magic = len(blob) > 2 * len(MAGIC) and blob[-len(MAGIC) :] == MAGIC
    with io.BytesIO(blob) as f:
        arc = Archive(p)
        channels: dict[int, str] = {}
        entries: list[tuple[int, str, bytes]] = []
        footer = False
        truncated = False
        try:
            for rec in StreamReader(f, validate_crcs=True).records:
                if isinstance(rec, Channel):
                    channels[rec.id] = rec.topic
                elif isinstance(rec, Message):
                    entries.append((rec.sequence, channels[rec.channel_id], rec.data))
                elif isinstance(rec, Metadata):
                    arc.metadata[rec.name] = dict(rec.metadata)
                elif isinstance(rec, Footer):
                    footer = True
        except (EndOfFile, struct.error):
            if ends_with_magic:
                raise ArchiveError(
                    f"{p} is corrupt: its records end early although the file ends with the MCAP magic"
                ) from None
            truncated = True
        except Exception as exc:  # noqa: BLE001 - CRC, zstd, record errors: a damaged record may fail anywhere
            raise ArchiveError(f"{p} is corrupt: {type(exc).__name__}: {exc}") from None
    if footer:
        _check_section_crcs(p, blob)
    entries.sort(key=lambda e: e[0])
    for seq, topic, data in entries:
        lst = arc.raw.setdefault(topic, [])
        arc._order.append((seq, topic, len(lst)))
        lst.append(data)
    arc.n_events = len(entries)
    finished = bool(arc.raw.get(RunFinished.TOPIC))
    arc.complete = footer and finished
    if not arc.complete:
        last = max((json.loads(d).get("index", -1) for d in arc.raw.get("movement", [])[-1:]), default=-1)
        why = (
            "the file was cut (the run was killed or is still running)" if truncated else "the run did not log its end"
        )
        arc.problem = f"{p} is incomplete: {why}; it reads back up to movement {last + 1} ({arc.n_events} events)"
    return arc


_FOOTER = 1 + 8 + 8 + 8 + 4  # opcode, length, summary_start, summary_offset_start, summary_crc
_DATA_END = 1 + 8 + 4  # opcode, length, data_section_crc


def _check_section_crcs(p: Path, blob: bytes) -> None:
    """Validate the data-section and summary CRCs (the stream reader checks only chunks)."""
    foot = blob[-len(MAGIC) - _FOOTER : -len(MAGIC)]
    _, _, summary_start, _, summary_crc = struct.unpack("<BQQQI", foot)
    if summary_crc and zlib.crc32(blob[summary_start : len(blob) - len(MAGIC) - 4]) != summary_crc:
        raise ArchiveError(f"{p} is corrupt: the summary section fails its CRC")
    if summary_start >= _DATA_END:
        _, _, data_crc = struct.unpack("<BQI", blob[summary_start - _DATA_END : summary_start])
        if data_crc and zlib.crc32(blob[: summary_start - _DATA_END]) != data_crc:
            raise ArchiveError(f"{p} is corrupt: the data section fails its CRC")
