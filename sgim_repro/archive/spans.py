"""Canonical messages decoded from their bytes in place, in numpy: no Python object per message.

The tables' fastest decoder, for the event types whose fields are integers, booleans, strings and (schema
version 3) packed float vectors: the movements, decisions and demonstrations, which are most of a record.
It reads messages where the walk left them (a decompressed chunk, ``buf[start[i]:end[i]]``) and vouches only
for what it checks, as :func:`~sgim_repro.archive.columns.decode_canonical` does: a message must be exactly
the writer's canonical JSON (``sgim_repro.config.canonical_json``: sorted keys, no spaces, plain ASCII strings
without escapes). Anything else (another layout, a string with an escape or a non-ASCII byte, an integer of 19
digits or more, base64 that is not whole float64s, a value that is not finite) returns None, and the caller
decodes the batch the general way, which names what is wrong.

How a message is checked: strings hold no double quote, so a canonical message has a fixed number of them,
and the text between consecutive quotes is, in turn, ``{``, a field's name, then either ``:`` and the
field's string (or packed vector) and ``,``, or ``:``, the value and ``,`` (``}`` after the last field).
Each piece is compared with what it must be, byte by byte, for every message at once.
"""

from __future__ import annotations

import binascii
import dataclasses
import types
import typing
from functools import cache

import numpy as np
import polars as pl

from ..events import Event, vector_fields
from .columns import event_schema

_QUOTE, _COLON, _COMMA, _BRACE_OPEN, _BRACE_CLOSE = (ord(c) for c in '":,{}')
_SEXTET = np.zeros(256, np.uint8)  # a base64 character's 6 bits (the checks of padding bits only)
_SEXTET[np.frombuffer(b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/", np.uint8)] = np.arange(64)
_MAX_DIGITS = 18  # an integer of 18 digits fits int64 exactly (longer ones: the general decoder)
_MAX_STRING = 256  # bytes; longer strings: the general decoder
PAD = _MAX_STRING  # zero bytes after a buffer's data (:func:`padded`): a gather never runs past its end


@cache
def _layout(cls: type[Event], packed: bool) -> tuple[tuple[str, str], ...] | None:
    """Per field in key order: name and kind (``int``, ``int?``, ``bool``, ``str``, ``packed``); None if a
    field is of another kind (floats, JSON arrays: the other decoders)."""
    hints = typing.get_type_hints(cls)
    vec = set(vector_fields(cls)) if packed else set()
    out = []
    for name in sorted(f.name for f in dataclasses.fields(cls)):
        tp = hints[name]
        if name in vec:
            kind = "packed"
        elif tp in (int, bool, str):
            kind = tp.__name__
        elif typing.get_origin(tp) in (typing.Union, types.UnionType) and set(typing.get_args(tp)) == {int, type(None)}:
            kind = "int?"
        else:
            return None
        out.append((name, kind))
    return tuple(out)


def supported(cls: type[Event], packed: bool) -> bool:
    """Whether :func:`decode_spans` can decode ``cls``'s messages (``packed``: schema version 3's vectors)."""
    return _layout(cls, packed) is not None


def padded(data: bytes) -> np.ndarray:
    """``data`` as the buffer :func:`decode_spans` reads: uint8, followed by :data:`PAD` zero bytes."""
    buf = np.zeros(len(data) + PAD, np.uint8)
    buf[: len(data)] = np.frombuffer(data, np.uint8)
    return buf


def quotes(buf: np.ndarray) -> np.ndarray:
    """The offsets of every double quote in ``buf`` (to share between the topics of one chunk)."""
    return np.flatnonzero(buf == _QUOTE)


def decode_spans(
    buf: np.ndarray, start: np.ndarray, end: np.ndarray, cls: type[Event], packed: bool, q: np.ndarray | None = None
) -> pl.DataFrame | None:
    """The messages ``buf[start[i]:end[i]]`` of ``cls`` as a frame with
    :func:`~sgim_repro.archive.columns.event_schema`'s columns, or None if one is not canonical or
    :func:`supported` says no.

    Args:
        buf: the bytes holding the messages, :func:`padded`.
        start, end: each message's offsets (int64).
        packed: the float vectors are schema version 3's strings.
        q: :func:`quotes` of ``buf``, if known.
    """
    fields = _layout(cls, packed)
    if fields is None:
        return None
    n = len(start)
    schema = event_schema(cls)
    if n == 0:
        return pl.DataFrame(schema=schema)
    q = quotes(buf) if q is None else q
    n_quotes = sum(4 if kind in ("str", "packed") else 2 for _, kind in fields)
    first = np.searchsorted(q, start)
    if not (np.searchsorted(q, end) - first == n_quotes).all():
        return None
    at = q[first[:, None] + np.arange(n_quotes)]  # (n, quotes): every message's quotes
    if not _is(buf, start, at[:, 0], b"{"):
        return None
    cols: dict[str, pl.Series] = {}
    c = 0
    for i, (name, kind) in enumerate(fields):
        last = i == len(fields) - 1
        if not _is(buf, at[:, c] + 1, at[:, c + 1], name.encode()):
            return None
        if kind in ("str", "packed"):
            after = end if last else at[:, c + 4]
            if not (
                _is(buf, at[:, c + 1] + 1, at[:, c + 2], b":")
                and _is(buf, at[:, c + 3] + 1, after, b"}" if last else b",")
            ):
                return None
            lo, hi = at[:, c + 2] + 1, at[:, c + 3]
            col = _string(buf, lo, hi, name) if kind == "str" else _packed(buf, lo, hi, name)
            c += 4
        else:
            lo, hi = at[:, c + 1] + 1, end if last else at[:, c + 2]
            if not ((buf[lo] == _COLON).all() and (buf[hi - 1] == (_BRACE_CLOSE if last else _COMMA)).all()):
                return None
            col = _scalar(buf, lo + 1, hi - 1, name, kind)
            c += 2
        if col is None:
            return None
        cols[name] = col
    return pl.DataFrame([cols[name].cast(dtype) for name, dtype in schema.items()])


def _gather(buf: np.ndarray, lo: np.ndarray, width: int) -> np.ndarray:
    """``buf[lo[i]:lo[i] + width]`` for every ``i``, as a matrix (a row per message, copied whole; ``buf`` is
    :func:`padded`, and ``width`` at most :data:`PAD` past a message's end)."""
    rows = np.lib.stride_tricks.as_strided(buf, (len(buf) - width + 1, width), (1, 1), writeable=False)
    return rows[lo]


def _is(buf: np.ndarray, lo: np.ndarray, hi: np.ndarray, text: bytes) -> bool:
    """Every ``buf[lo[i]:hi[i]]`` is ``text``."""
    if not ((hi - lo) == len(text)).all():
        return False
    return not text or bool((_gather(buf, lo, len(text)) == np.frombuffer(text, np.uint8)).all())


def _scalar(buf: np.ndarray, lo: np.ndarray, hi: np.ndarray, name: str, kind: str) -> pl.Series | None:
    """Integers (``int?``: or ``null``) or booleans, from their JSON text ``buf[lo:hi]``."""
    size = hi - lo
    width = int(size.max())
    if (size < 1).any() or width > _MAX_DIGITS + 1:
        return None
    g = _gather(buf, lo, width)
    inside = np.arange(width) < size[:, None]
    if kind == "bool":
        true = (size == 4) & (g[:, :4] == np.frombuffer(b"true", np.uint8)).all(axis=1) if width >= 4 else 0
        false = (size == 5) & (g[:, :5] == np.frombuffer(b"false", np.uint8)).all(axis=1) if width >= 5 else 0
        if not (np.asarray(true) | np.asarray(false)).all():
            return None
        return pl.Series(name, np.asarray(true, bool))
    null = np.zeros(len(lo), bool)
    if kind == "int?" and width >= 4:
        null = (size == 4) & (g[:, :4] == np.frombuffer(b"null", np.uint8)).all(axis=1)
    neg = g[:, 0] == ord("-")
    digit = inside & (np.arange(width) >= neg[:, None])  # the digits' places
    d = g.astype(np.int64) - ord("0")
    n_digits = size - neg
    ok = ((d >= 0) & (d <= 9) | ~digit).all(axis=1) & (n_digits >= 1) & (n_digits <= _MAX_DIGITS)
    ok &= (d[np.arange(len(lo)), neg.astype(np.int64)] != 0) | (n_digits == 1)  # no leading zero
    if not (ok | null).all():
        return None
    power = np.where(digit, size[:, None] - 1 - np.arange(width), 0)
    value = np.where(digit, d * 10**power, 0).sum(axis=1)
    value = np.where(neg, -value, value)
    if null.any():
        return pl.Series(name, value).scatter(np.flatnonzero(null), None)
    return pl.Series(name, value)


def _string(buf: np.ndarray, lo: np.ndarray, hi: np.ndarray, name: str) -> pl.Series | None:
    """Strings of printable ASCII without escapes (a backslash, a control or non-ASCII byte: None)."""
    size = hi - lo
    width = int(size.max())
    if width > _MAX_STRING:
        return None
    if width == 0:
        return pl.Series(name, [""] * len(lo))
    g = _gather(buf, lo, width)
    inside = np.arange(width) < size[:, None]
    if not (((g >= 0x20) & (g <= 0x7E) & (g != ord("\\"))) | ~inside).all():
        return None
    g[~inside] = 0  # numpy's fixed-width bytes drop trailing NULs, which a string here cannot hold
    return pl.Series(name, g.view(f"S{width}").ravel()).cast(pl.String)


def _packed(buf: np.ndarray, lo: np.ndarray, hi: np.ndarray, name: str) -> pl.Series | None:
    """Packed float vectors (``events.pack_vector``), by text length: each length's texts decoded as one
    (their padding made zero bits), the byte planes put back, the floats checked finite."""
    size = hi - lo
    lengths = np.unique(size)
    parts, rows = [], []
    for length in lengths.tolist():
        sel = np.flatnonzero(size == length) if len(lengths) > 1 else slice(None)
        n_bytes = length // 4 * 3
        pad = n_bytes % 8  # the '=' a whole number of float64s needs at the end: 0, 1 or 2
        if length % 4 or pad > 2 or (length == 0 and pad):
            return None
        k = (n_bytes - pad) // 8
        count = len(lo) if isinstance(sel, slice) else len(sel)
        if k == 0:
            parts.append(pl.Series(name, [[]] * count, pl.List(pl.Float64)))
        else:
            g = _gather(buf, lo[sel], length)
            if pad and (g[:, length - pad :] != ord("=")).any():
                return None
            if pad and (_SEXTET[g[:, length - pad - 1]] & (0b1111 if pad == 2 else 0b11)).any():
                return None  # padding bits that are not zero: not the writer's (canonical) base64
            g[:, length - pad :] = ord("A")  # zero bits: the rows' texts then join into one base64 text
            try:
                raw = binascii.a2b_base64(g.tobytes(), strict_mode=True)  # refuses anything not base64
            except binascii.Error:
                return None
            planes = np.frombuffer(raw, np.uint8).reshape(count, -1)[:, : 8 * k].reshape(count, 8, k)
            values = np.ascontiguousarray(planes.transpose(0, 2, 1)).view("<f8").reshape(count, k)
            if not np.isfinite(values).all():
                return None
            parts.append(pl.Series(name, values).cast(pl.List(pl.Float64)))
        rows.append(np.arange(len(lo))[sel])
    if len(parts) == 1:
        return parts[0]
    return pl.concat(parts)[np.argsort(np.concatenate(rows), kind="stable")]


__all__ = ["decode_spans", "quotes", "supported"]
