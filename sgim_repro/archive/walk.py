"""The fast record walk of an MCAP archive: each chunk decompressed once, its messages split in bulk.

:func:`walk` visits the same records, in the same order, as ``mcap``'s ``StreamReader(validate_crcs=True)``
(the reader's reference walk) and hands them to the same target, but it parses only the few top-level records
in Python: a chunk's message records are located from the message index records that follow it (their
offsets sorted, then checked in numpy to tile the chunk exactly, record by record) and handed over as arrays
(:meth:`take_run`). A chunk without a usable index is split record by record, still without a Python object
per message.

It vouches only for what it has checked. Anything else (a CRC, decompression or parse failure, a record
whose length disagrees with its content, a record that runs past the end of the file other than a cut chunk
or message index, an index that does not tile its chunk with the gaps between them parsed, lz4 chunks, a
record over mcap's 4 GiB limit) raises :class:`Fallback` before the target is trusted, and the caller
walks the file again with ``mcap``'s stream reader, whose verdict (an error, a prefix) is then the answer.
So the fast walk may be wrong only by being slower: never in what it reads.

The target's interface: ``take(record, pos)`` for every record but messages (``pos``: the offset just after
the record, after its chunk for a chunk's records), and ``take_run(data, channel, sequence, start, end)`` for a
run of consecutive messages of one chunk (``data``: the decompressed chunk; the other four are int64 arrays,
``data[start[i]:end[i]]`` message ``i``'s bytes).
"""

from __future__ import annotations

import io
import itertools
import struct
import zlib
from collections.abc import Callable
from typing import Any

import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.opcode import Opcode
from mcap.records import (
    Attachment,
    AttachmentIndex,
    Channel,
    ChunkIndex,
    DataEnd,
    Footer,
    Header,
    Metadata,
    MetadataIndex,
    Schema,
    Statistics,
    SummaryOffset,
)

#: mcap's StreamReader refuses records longer than this (its default ``record_size_limit``)
LIMIT = 4 * 2**30
_MSG_HEAD = 9 + 2 + 4 + 8 + 8  # opcode, length, channel id, sequence, log time, publish time
_PARSERS = {
    Opcode.HEADER: Header.read,
    Opcode.FOOTER: Footer.read,
    Opcode.SCHEMA: Schema.read,
    Opcode.CHANNEL: Channel.read,
    Opcode.METADATA: Metadata.read,
    Opcode.DATA_END: DataEnd.read,
    Opcode.ATTACHMENT: Attachment.read,
    Opcode.ATTACHMENT_INDEX: AttachmentIndex.read,
    Opcode.CHUNK_INDEX: ChunkIndex.read,
    Opcode.METADATA_INDEX: MetadataIndex.read,
    Opcode.STATISTICS: Statistics.read,
    Opcode.SUMMARY_OFFSET: SummaryOffset.read,
}


def _str(b: bytes, i: int, end: int) -> tuple[str, int]:
    """A length-prefixed UTF-8 string at ``i``, within ``end``."""
    n = int.from_bytes(b[i : i + 4], "little")
    if i + 4 + n > end:
        raise Fallback
    try:
        return str(b[i + 4 : i + 4 + n], "utf-8"), i + 4 + n
    except UnicodeDecodeError:
        raise Fallback from None


def _strmap(b: bytes, i: int, end: int) -> tuple[dict[str, str], int]:
    """A map of strings (its byte length first), every entry within it."""
    stop = i + 4 + int.from_bytes(b[i : i + 4], "little")
    if i + 4 > end or stop > end:
        raise Fallback
    out, i = {}, i + 4
    while i < stop:
        k, i = _str(b, i, stop)
        out[k], i = _str(b, i, stop)
    return out, i


def _skipmap(b: bytes, i: int, end: int, entry: int) -> int:
    """Past a map of fixed-size entries (its byte length first, a whole number of entries)."""
    n = int.from_bytes(b[i : i + 4], "little")
    if i + 4 > end or n % entry or i + 4 + n > end:
        raise Fallback
    return i + 4 + n


def _parse(op: int, b: bytes, i: int, end: int) -> Any:
    """The record with opcode ``op`` whose content is ``b[i:end]``, as mcap's own parser reads it (None for
    the summary's index records, which the walk's target ignores), or Fallback if mcap's parser would not
    read exactly ``end - i`` bytes without an error."""
    if op == Opcode.CHANNEL:
        if end - i < 4:
            raise Fallback
        cid, sid = struct.unpack_from("<HH", b, i)
        topic, j = _str(b, i + 4, end)
        encoding, j = _str(b, j, end)
        meta, j = _strmap(b, j, end)
        rec: Any = Channel(id=cid, topic=topic, message_encoding=encoding, metadata=meta, schema_id=sid)
    elif op == Opcode.SCHEMA:
        if end - i < 2:
            raise Fallback
        name, j = _str(b, i + 2, end)
        encoding, j = _str(b, j, end)
        n = int.from_bytes(b[j : j + 4], "little")
        if j + 4 + n > end:
            raise Fallback
        rec = Schema(id=int.from_bytes(b[i : i + 2], "little"), name=name, encoding=encoding, data=b[j + 4 : j + 4 + n])
        j += 4 + n
    elif op == Opcode.METADATA:
        name, j = _str(b, i, end)
        meta, j = _strmap(b, j, end)
        rec = Metadata(name=name, metadata=meta)
    elif op == Opcode.HEADER:
        profile, j = _str(b, i, end)
        library, j = _str(b, j, end)
        rec = Header(profile=profile, library=library)
    elif op == Opcode.DATA_END and end - i == 4:
        rec, j = DataEnd(data_section_crc=int.from_bytes(b[i:end], "little")), end
    elif op == Opcode.FOOTER and end - i == 20:
        a, c, crc = struct.unpack_from("<QQI", b, i)
        rec, j = Footer(summary_start=a, summary_offset_start=c, summary_crc=crc), end
    elif op == Opcode.CHUNK_INDEX and end - i >= 36:
        j = _skipmap(b, i + 32, end, 10) + 8
        j = _str(b, j, end)[1] + 16
        rec = None
    elif op == Opcode.STATISTICS and end - i >= 46:
        rec, j = None, _skipmap(b, i + 42, end, 10)
    elif op == Opcode.SUMMARY_OFFSET and end - i == 17:
        rec, j = None, end
    elif op == Opcode.METADATA_INDEX and end - i >= 20:
        rec, j = None, _str(b, i + 16, end)[1]
    elif op == Opcode.ATTACHMENT_INDEX and end - i >= 44:
        j = _str(b, i + 40, end)[1]
        rec, j = None, _str(b, j, end)[1]
    else:  # attachments, and anything of an unexpected size: mcap's parser, on the record alone
        stream = ReadDataStream(io.BytesIO(b[i:end]))
        try:
            rec = _PARSERS[op](stream)
        except Exception:  # noqa: BLE001 - whatever the stream reader would make of it, it decides
            raise Fallback from None
        j = i + stream.count
    if j != end:
        raise Fallback
    return rec


class Fallback(Exception):
    """Something the fast walk does not vouch for: read the file with mcap's stream reader instead."""


def walk(blob: bytes, target: Any, passed: Callable[[int], None] | None = None) -> bool:
    """Walk the records of ``blob`` (which starts with the MCAP magic) into ``target``, up to its footer.

    ``blob`` may be an ``mmap``: it is read in order, and ``passed(offset)`` (if given) is called once the
    bytes before ``offset`` are no longer needed (after each chunk), e.g. to release their pages.

    Returns:
        True if the file is cut before its footer (the stream reader's ``EndOfFile``), False at the footer.

    Raises:
        Fallback: see the module docstring; ``target`` is then to be discarded.
    """
    return _walk(blob, memoryview(blob), target, passed)


def _walk(blob: bytes, view: memoryview, target: Any, passed: Callable[[int], None] | None) -> bool:
    n = len(blob)
    pos = 8
    crc = zlib.crc32(view[:8])  # of the data section so far (the stream reader's running CRC)
    while True:
        if n - pos < 9:
            return True
        op = blob[pos]
        length = int.from_bytes(blob[pos + 1 : pos + 9], "little")
        if length > LIMIT:
            raise Fallback
        body, end = pos + 9, pos + 9 + length
        if end > n:  # cut inside a message index, an attachment (the columnar copy) or a chunk's data: a cut file
            if op in (Opcode.MESSAGE_INDEX, Opcode.ATTACHMENT) or (
                op == Opcode.CHUNK and _cut_chunk(blob, body, length)
            ):
                return True
            raise Fallback
        if op == Opcode.CHUNK:
            data = _chunk_data(view, body, length)
            _split(data, target, _index_offsets(blob, end), end)
        elif op == Opcode.MESSAGE_INDEX:
            if length < 6 or int.from_bytes(blob[body + 2 : body + 6], "little") != length - 6 or (length - 6) % 16:
                raise Fallback
        elif op == Opcode.MESSAGE:
            if length < _MSG_HEAD - 9:
                raise Fallback
            ch, seq = struct.unpack_from("<HI", blob, body)
            target.take_run(blob, *(np.array([v], np.int64) for v in (ch, seq, body + 22, end)))
        elif op in _PARSERS:
            rec = _parse(op, blob, body, end)
            if op == Opcode.DATA_END and rec.data_section_crc and rec.data_section_crc != crc:
                raise Fallback
            if rec is not None:
                target.take(rec, end)
            if op == Opcode.FOOTER:
                return False
        # any other opcode: skipped, as the stream reader skips it
        crc = zlib.crc32(view[pos:end], crc)
        if passed is not None and op == Opcode.CHUNK:
            passed(end)
        pos = end


def _cut_chunk(blob: bytes, body: int, length: int) -> bool:
    """A chunk record cut in its compressed data, its header whole and consistent: the stream reader reads
    it short and then fails on the missing rest (``EndOfFile``)."""
    n = len(blob)
    if n - body < 32:
        return False
    clen = int.from_bytes(blob[body + 28 : body + 32], "little")
    if n - body < 40 + clen:
        return False
    try:
        str(blob[body + 32 : body + 32 + clen], "utf-8")
    except UnicodeDecodeError:
        return False
    dlen = int.from_bytes(blob[body + 32 + clen : body + 40 + clen], "little")
    return 40 + clen + dlen == length and dlen > 0


def _chunk_data(blob: memoryview, body: int, length: int) -> bytes:
    """A whole chunk record's decompressed records, their CRC checked."""
    if length < 40:
        raise Fallback
    size, crc, clen = struct.unpack_from("<QII", blob, body + 16)
    if 40 + clen > length:
        raise Fallback
    try:
        compression = str(blob[body + 32 : body + 32 + clen], "utf-8")
    except UnicodeDecodeError:
        raise Fallback from None
    dlen = int.from_bytes(blob[body + 32 + clen : body + 40 + clen], "little")
    if 40 + clen + dlen != length:
        raise Fallback
    raw = blob[body + 40 + clen : body + length]
    if compression == "zstd":
        try:
            data = zstandard.decompress(raw, size)
        except Exception:  # noqa: BLE001 - zstd errors: the stream reader reports them
            raise Fallback from None
    elif compression == "":
        data = bytes(raw)
    else:
        raise Fallback
    if crc and zlib.crc32(data) != crc:
        raise Fallback
    return data


def _index_offsets(blob: bytes, pos: int) -> np.ndarray | None:
    """The message offsets listed by the message index records right after a chunk (None if there are none,
    or one is not whole)."""
    parts = []
    n = len(blob)
    while n - pos >= 15 and blob[pos] == Opcode.MESSAGE_INDEX:
        length = int.from_bytes(blob[pos + 1 : pos + 9], "little")
        size = int.from_bytes(blob[pos + 11 : pos + 15], "little")
        if length != size + 6 or size % 16 or pos + 9 + length > n:
            return None
        parts.append(np.frombuffer(blob, "<u8", size // 8, pos + 15)[1::2])
        pos += 9 + length
    if not parts:
        return None
    offs = np.concatenate(parts)
    if len(offs) and offs.max() > 1 << 62:
        return None
    return np.sort(offs.astype(np.int64))


def _split(data: bytes, target: Any, offs: np.ndarray | None, pos: int) -> None:
    """Hand a chunk's records to ``target`` in order: messages located by ``offs`` (checked to tile the chunk,
    the gaps between them parsed record by record), or every record parsed in turn."""
    n = len(data)
    if offs is None or not len(offs) or offs[-1] + _MSG_HEAD > n or offs[0] < 0:
        _records(data, 0, n, target, pos)
        return
    u = np.frombuffer(data, np.uint8)
    head = u[offs[:, None] + np.arange(_MSG_HEAD - 16)]  # opcode .. sequence (log and publish times unused)
    length = np.ascontiguousarray(head[:, 1:9]).view("<u8").ravel()
    if (head[:, 0] != Opcode.MESSAGE).any() or (length < _MSG_HEAD - 9).any() or (length > n).any():
        _records(data, 0, n, target, pos)
        return
    ends = offs + 9 + length.astype(np.int64)
    if ends[-1] > n or (ends[:-1] > offs[1:]).any():
        _records(data, 0, n, target, pos)
        return
    chan = np.ascontiguousarray(head[:, 9:11]).view("<u2").ravel().astype(np.int64)
    seq = np.ascontiguousarray(head[:, 11:15]).view("<u4").ravel().astype(np.int64)
    starts = offs + _MSG_HEAD
    # runs of messages between gaps (other records, or messages the index does not list)
    gap = np.flatnonzero(ends[:-1] != offs[1:]) + 1
    bounds = [0, *gap.tolist(), len(offs)]
    lo = 0
    for a, b in itertools.pairwise(bounds):
        if lo < offs[a]:
            _records(data, lo, int(offs[a]), target, pos)
        target.take_run(data, chan[a:b], seq[a:b], starts[a:b], ends[a:b])
        lo = int(ends[b - 1])
    if lo < n:
        _records(data, lo, n, target, pos)


def _records(data: bytes, lo: int, hi: int, target: Any, pos: int) -> None:
    """Records of a chunk from ``lo`` to exactly ``hi``, one by one, as mcap's ``breakup_chunk`` reads them
    (messages gathered into runs)."""
    run: list[tuple[int, int, int, int]] = []
    while lo < hi:
        if hi - lo < 9:
            raise Fallback
        op = data[lo]
        length = int.from_bytes(data[lo + 1 : lo + 9], "little")
        body, end = lo + 9, lo + 9 + length
        if end > hi:
            raise Fallback
        if op == Opcode.MESSAGE:
            if length < _MSG_HEAD - 9:
                raise Fallback
            ch, seq = struct.unpack_from("<HI", data, body)
            run.append((ch, seq, body + 22, end))
        elif op in (Opcode.SCHEMA, Opcode.CHANNEL):
            _flush(data, run, target)
            target.take(_parse(op, data, body, end), pos)
        # other records inside a chunk are skipped, as breakup_chunk skips them
        lo = end
    _flush(data, run, target)


def _flush(data: bytes, run: list[tuple[int, int, int, int]], target: Any) -> None:
    if run:
        cols = np.array(run, np.int64).reshape(-1, 4).T
        target.take_run(data, *cols)
        run.clear()


__all__ = ["LIMIT", "Fallback", "walk"]
