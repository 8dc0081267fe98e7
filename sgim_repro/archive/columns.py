"""An event type's JSON messages decoded into polars columns in one call, checked against its schema.

Two decoders give the same frame. The fast one reads the writer's canonical form (sorted keys, no spaces, plain
ASCII strings without escapes; ``sgim_repro.config.canonical_json``): every message must match, in full, a
regular expression built from the event's fields (JSON's grammar for integers, numbers with exponents of up
to 3 digits, arrays of numbers, booleans, null where the field may be null; schema 3's packed vectors as base64
strings), whose groups capture each value's text in the same pass; the values are then cast by polars
(integers and floats parsed exactly, as a JSON parser does; packed vectors by :func:`unpack_column`).

That pass has two implementations that take the same messages and give the same frames: a C extension
(``archive/_scan.c``: it checks each message and locates its values in one pass without the GIL, parses the
integers, and hands the other texts to polars as Arrow string views), used where it was built (:data:`SCAN`),
and polars' regular expression engine (``str.extract_groups``) otherwise.

Any message the canonical decoder does not vouch for, or a cast that fails (an integer beyond 64 bits, a
number beyond float64, which the general decoder refuses), sends the whole batch to the general decoder:
``polars.read_ndjson`` with the explicit schema, followed by the checks that turn a foreign or damaged message
(missing fields, wrong types or shapes) into an :class:`~sgim_repro.archive.reader.ArchiveError` naming the
archive, never a wrong table.
"""

from __future__ import annotations

import dataclasses
import io
import re
import types
import typing
from functools import cache
from pathlib import Path

import numpy as np
import polars as pl
import pyarrow as pa

from ..events import Event, vector_fields
from .reader import ArchiveError

try:  # built by the install where a C compiler is at hand (pyproject.toml's ext-modules)
    from . import _scan
except ImportError:  # pragma: no cover - depends on the install
    _scan = None

#: The C pass of the canonical decoder (``archive/_scan.c``), or None where the extension was not built (then
#: polars' regular expressions do its work; the frames are the same). Tests set it to None to check the other.
SCAN = _scan

_INT = r"-?(?:0|[1-9][0-9]*)"
_NUM = rf"{_INT}(?:\.[0-9]+)?(?:[eE][+-]?[0-9]{{1,3}})?"  # longer exponents: the general decoder decides
#: Each kind's canonical token as (before, value, after): the value is the text a field's group captures (an
#: array without its brackets, a string without its quotes).
_TOKENS = {
    "int": ("", _INT, ""),
    "float": ("", _NUM, ""),
    "str": ('"', r"[ !#-\[\]-~]*", '"'),  # printable ASCII but the quote and the backslash: no escapes
    "bool": ("", "(?:true|false)", ""),
    "int?": ("", rf"(?:{_INT}|null)", ""),
    "vec": (r"\[", rf"(?:{_NUM}(?:,{_NUM})*)?", r"\]"),
    "packed": ('"', r"[A-Za-z0-9+/]*={0,2}", '"'),  # schema version 3's float vectors (events.pack_vector)
}


def _dtype(tp: typing.Any) -> pl.DataType:
    origin = typing.get_origin(tp)
    if tp is int:
        return pl.Int64()
    if tp is float:
        return pl.Float64()
    if tp is str:
        return pl.String()
    if tp is bool:
        return pl.Boolean()
    if origin is tuple:
        return pl.List(_dtype(typing.get_args(tp)[0]))
    if origin in (typing.Union, types.UnionType):
        return _dtype(next(a for a in typing.get_args(tp) if a is not type(None)))
    raise TypeError(f"no polars type for {tp!r}")


def event_schema(cls: type[Event]) -> dict[str, pl.DataType]:
    """The polars schema of an event type's messages (field order kept)."""
    return dict(_event_schema(cls))


@cache
def _event_schema(cls: type[Event]) -> tuple[tuple[str, pl.DataType], ...]:
    hints = typing.get_type_hints(cls)
    return tuple((f.name, _dtype(hints[f.name])) for f in dataclasses.fields(cls))


def _kind(tp: typing.Any) -> str | None:
    """The canonical token kind of a field type, or None (no fast decoding for it)."""
    if tp in (int, float, str, bool):
        return tp.__name__
    if typing.get_origin(tp) is tuple and typing.get_args(tp)[0] is float:
        return "vec"
    if typing.get_origin(tp) in (typing.Union, types.UnionType) and set(typing.get_args(tp)) == {int, type(None)}:
        return "int?"
    return None


@cache
def _canonical_form(cls: type[Event], packed: bool = False) -> tuple[str, tuple[tuple[str, str, str], ...]] | None:
    """The full-message pattern of ``cls``'s canonical messages (``packed``: float vectors as schema version 3
    writes them), each field's value captured by a group of its name, and, per field in key order: name, kind,
    and the text before its token; None if a field has no canonical token."""
    hints = typing.get_type_hints(cls)
    fields = []
    for i, name in enumerate(sorted(f.name for f in dataclasses.fields(cls))):
        kind = _kind(hints[name])
        kind = "packed" if kind == "vec" and packed else kind
        if kind is None or not re.fullmatch(r"[a-z_][a-z0-9_]*", name):
            return None
        fields.append((name, kind, ("{" if i == 0 else ",") + f'"{name}":'))
    if not fields:
        return None
    tokens = [(re.escape(d), n, *_TOKENS[k]) for n, k, d in fields]
    pattern = "".join(f"{d}{before}(?P<{n}>{value}){after}" for d, n, before, value, after in tokens)
    return f"^{pattern}\\}}$", tuple(fields)


@cache
def _canonical_query(
    cls: type[Event], packed: bool
) -> tuple[pl.Expr, list[pl.Expr], list[pl.Expr], tuple[str, ...]] | None:
    """The canonical decoder's query on the messages' column ``m``, in three steps: the values' texts (a struct
    ``@g`` of the groups, null where a message does not match); ``@ok`` (every message matched) and the value
    columns (packed vectors base64-decoded, still bytes); ``@ok``, ``@finite`` (no float cast to infinity), the
    values in the schema's order and each packed vector's sizes (``@size:<field>``); and the packed vectors'
    fields. None if ``cls`` has no canonical form."""
    form = _canonical_form(cls, packed)
    if form is None:
        return None
    pattern, fields = form
    schema = event_schema(cls)
    values = [pl.col("@g").struct.field(fields[0][0]).is_not_null().all().alias("@ok")]
    for name, kind, _ in fields:
        text = pl.col("@g").struct.field(name)
        values.append(_value(kind, text, schema[name]).alias(name))
    floats = [pl.col(n) if k == "float" else pl.col(n).explode() for n, k, _ in fields if k in ("float", "vec")]
    finite = pl.all_horizontal(True, *(f.is_finite().all() for f in floats)).alias("@finite")
    vectors = tuple(n for n, k, _ in fields if k == "packed")
    sizes = [pl.col(n).bin.size().alias(f"@size:{n}") for n in vectors]
    checked = [pl.col("@ok"), finite, *map(pl.col, schema), *sizes]
    return pl.col("m").str.extract_groups(pattern).alias("@g"), values, checked, vectors


def _value(kind: str, text: pl.Expr, dtype: pl.DataType) -> pl.Expr:
    """A value column from its text (a string's without its quotes, an array's without its brackets)."""
    if kind in ("int", "float"):
        return text.cast(dtype)
    if kind == "bool":
        return text == "true"
    if kind == "int?":
        return pl.when(text != "null").then(text).cast(dtype)
    if kind == "vec":  # "" is the empty array (split would give [""])
        return pl.when(text != "").then(text).str.split(",").cast(dtype).fill_null(pl.lit([], dtype))
    if kind == "packed":  # polars refuses what is not canonical base64; unpacked by _unpack
        return text.str.decode("base64")
    return text


def unpack_column(texts: pl.Series) -> pl.Series | None:
    """Packed float vectors (:func:`~sgim_repro.events.pack_vector`'s strings) as a ``List(Float64)`` column,
    or None if one is missing or not canonical base64 of whole float64s, all finite (then the caller's slower
    path says which). Decoded in bulk: per byte length, the rows' bytes as a matrix, their planes put back in
    numpy."""
    try:  # polars refuses what is not canonical base64
        raw = texts.str.decode("base64")
    except pl.exceptions.PolarsError:
        return None
    return _unpack(raw, raw.bin.size())


def _unpack(raw: pl.Series, size: pl.Series) -> pl.Series | None:
    """:func:`unpack_column` from the base64-decoded bytes and their sizes."""
    if raw.null_count():
        return None
    if not len(raw):
        return pl.Series(raw.name, [], pl.List(pl.Float64))
    lo, hi = size.min(), size.max()
    lengths = [lo] if lo == hi else size.unique().sort().to_list()
    if any(n % 8 for n in lengths):
        return None
    parts = []
    for n in lengths:
        rows = raw if len(lengths) == 1 else raw.filter(size == n)
        k = n // 8
        if k == 0:
            vec = pl.Series(raw.name, [[]] * len(rows), pl.List(pl.Float64))
        else:
            planes = rows.bin.reinterpret(dtype=pl.Array(pl.UInt8, n)).to_numpy()
            values = np.ascontiguousarray(planes.reshape(-1, 8, k).transpose(0, 2, 1)).view("<f8").reshape(-1, k)
            if not np.isfinite(values).all():
                return None
            vec = pl.Series(raw.name, values).cast(pl.List(pl.Float64))
        parts.append(vec)
    if len(parts) == 1:
        return parts[0]
    at = np.concatenate([np.flatnonzero((size == n).to_numpy()) for n in lengths])
    return pl.concat(parts)[np.argsort(at, kind="stable")]


def message_views(data: bytes, start: np.ndarray, end: np.ndarray) -> pl.Series | None:
    """The messages ``data[start[i]:end[i]]`` as a ``Binary`` series that views ``data`` (Arrow's binary view
    layout: a 16-byte view per message, no copy; ``data`` is kept alive by the series), or None where that
    layout cannot hold them (a message of 12 bytes or less, which Arrow keeps inline; offsets from 2 GiB on;
    ``data`` not a bytes object)."""
    length = end - start
    if not isinstance(data, bytes) or not len(start) or length.min() <= 12 or end.max() >= 1 << 31:
        return None
    view = np.empty((len(start), 4), np.uint32)  # length, the first 4 bytes, buffer 0, offset
    view[:, 0] = length
    view[:, 1] = np.frombuffer(data, np.uint8)[start[:, None] + np.arange(4)].view("<u4").ravel()
    view[:, 2] = 0
    view[:, 3] = start
    arr = pa.Array.from_buffers(pa.binary_view(), len(start), [None, pa.py_buffer(view), pa.py_buffer(data)])
    return pl.Series("m", arr)


#: Each canonical token kind's code in the C pass (``archive/_scan.c``).
_SCAN_KINDS = {"int": "i", "float": "f", "str": "s", "bool": "b", "int?": "n", "vec": "v", "packed": "p"}


@cache
def _scan_spec(
    cls: type[Event], packed: bool
) -> tuple[tuple[tuple[str, str, str], ...], tuple[bytes, bytes, bytes]] | None:
    """``cls``'s canonical fields (:func:`_canonical_form`'s) and the C pass's description of them: the kind
    codes, the literal texts, and where each literal ends (little-endian uint32s); None if it has no canonical
    form."""
    form = _canonical_form(cls, packed)
    if form is None:
        return None
    fields = form[1]
    kinds = "".join(_SCAN_KINDS[k] for _, k, _ in fields).encode()
    literals = "".join(d for _, _, d in fields).encode()
    ends = np.cumsum([len(d) for _, _, d in fields]).astype("<u4").tobytes()
    return fields, (kinds, literals, ends)


def _scan_sources(msgs: list[bytes] | pl.Series) -> list | None:
    """``msgs`` as the C pass takes them: a list of bytes as it is, a binary series as its chunks' Arrow views
    and data buffers (no copy); None for a series it cannot read so (then the regular expressions decide)."""
    if not isinstance(msgs, pl.Series):
        return [msgs]
    sources = []
    for chunk in msgs.get_chunks():
        arr = chunk.to_arrow(compat_level=pl.CompatLevel.newest())
        if arr.type != pa.binary_view() or arr.offset or arr.null_count:
            return None
        buffers = arr.buffers()
        sources.append((buffers[1], tuple(buffers[2:])))
    return sources


def _views(views: typing.Any, n: int, data: pa.Buffer, name: str) -> pl.Series:
    """A string column from the C pass's Arrow views into ``data``."""
    arr = pa.Array.from_buffers(pa.string_view(), n, [None, pa.py_buffer(views), data])
    return pl.Series(name, arr)


def _scanned(msgs: list[bytes] | pl.Series, cls: type[Event], packed: bool) -> pl.DataFrame | bool | None:
    """The canonical decoder with the C pass: the frame, None if a message is not canonical, or False if the
    pass cannot take these messages (then the regular expressions decide)."""
    spec, sources = _scan_spec(cls, packed), _scan_sources(msgs)
    if spec is None or sources is None:
        return False
    fields, codes = spec
    n = len(msgs)
    try:
        got = SCAN.scan(sources, n, *codes)
    except OverflowError:  # 2 GiB of messages or more in one call: beyond its 32-bit offsets
        return False
    if got is None:
        return None
    items, shared = got
    shared = pa.py_buffer(shared)
    schema = event_schema(cls)
    columns, floats = {}, []
    for (name, kind, _), item in zip(fields, items, strict=True):
        if kind == "int":
            col = pl.Series(name, np.frombuffer(item, np.int64))
        elif kind == "bool":
            col = pl.Series(name, np.frombuffer(item, np.bool_))
        elif kind == "int?":
            values, valid, nulls = item
            mask = pa.py_buffer(valid) if nulls else None
            col = pl.Series(name, pa.Array.from_buffers(pa.int64(), n, [mask, pa.py_buffer(values)], nulls))
        elif kind == "str":
            col = _views(item[0], n, pa.py_buffer(item[1]), name)
        elif kind == "float":
            col = _views(item, n, shared, name).cast(pl.Float64)
            floats.append(col)
        elif kind == "vec":
            views, offsets = item
            flat = _views(views, len(views) // 16, shared, name).cast(pl.Float64)
            floats.append(flat)
            starts = pa.Array.from_buffers(pa.int64(), n + 1, [None, pa.py_buffer(offsets)])
            col = pl.Series(name, pa.LargeListArray.from_arrays(starts, flat.to_arrow()))
        else:  # packed: polars refuses what is not canonical base64
            raw = _views(item, n, shared, name).str.decode("base64")
            col = _unpack(raw, raw.bin.size())
            if col is None:
                return None
        columns[name] = col
    if not all(np.isfinite(f.to_numpy()).all() for f in floats):  # numpy's: a fraction of a polars query's cost
        return None  # a number beyond float64: the general decoder decides
    return pl.DataFrame([columns[name] for name in schema])


def decode_canonical(msgs: list[bytes] | pl.Series, cls: type[Event], packed: bool = False) -> pl.DataFrame | None:
    """The canonical decoder: the frame, or None if a message is not in canonical form (``packed``: its float
    vectors as schema version 3 writes them).

    One pass both checks every message and locates each value's text (an array's without its brackets, a
    string's without its quotes): the C pass (:data:`SCAN`), or else the full-message pattern, whose groups
    capture the texts. polars then casts them.
    """
    if SCAN is not None and len(msgs):
        try:
            got = _scanned(msgs, cls, packed)
        except pl.exceptions.PolarsError:  # a cast out of range: the general decoder says what it makes of it
            return None
        if got is not False:
            return got
    query = _canonical_query(cls, packed)
    if query is None:
        return None
    groups, values, checked, vectors = query
    try:
        binary = msgs if isinstance(msgs, pl.Series) else pl.Series("m", msgs, dtype=pl.Binary)
        lines = binary.cast(pl.String)  # fails on invalid UTF-8
        got = pl.DataFrame({"m": lines}).select(groups).select(values).select(checked)  # eager: less per call
        if not (got["@ok"][0] and got["@finite"][0]):
            return None  # not canonical, or a number beyond float64: the general decoder decides
        columns = {name: got.get_column(name) for name in event_schema(cls)}
        for name in vectors:
            columns[name] = _unpack(columns[name], got.get_column(f"@size:{name}"))
            if columns[name] is None:
                return None
        return pl.DataFrame(list(columns.values()))
    except pl.exceptions.PolarsError:  # a cast out of range: the general decoder says what it makes of it
        return None


def checked_ndjson(msgs: list[bytes] | pl.Series, cls: type[Event], where: Path, packed: bool = False) -> pl.DataFrame:
    """The general decoder: ``polars.read_ndjson`` with the event's schema, then checked: one row per message,
    no null where the schema has none (a missing field), strings where it has strings (polars would cast a
    number); ``packed``: the float vectors are schema version 3's strings, unpacked and checked.

    Raises:
        ArchiveError: a message that does not match, naming ``where``.
    """
    schema = event_schema(cls)
    msgs = msgs.to_list() if isinstance(msgs, pl.Series) else msgs
    if not msgs:
        return pl.DataFrame(schema=schema)
    vectors = vector_fields(cls) if packed else ()
    blob = b"\n".join(msgs)
    try:
        df = pl.read_ndjson(io.BytesIO(blob), schema={n: pl.String() if n in vectors else t for n, t in schema.items()})
    except pl.exceptions.PolarsError as exc:
        why = (str(exc).strip().splitlines() or [type(exc).__name__])[0]
        raise ArchiveError(f"{where}: its {cls.TOPIC} messages do not match their schema: {why}") from None
    nullable = {
        n for n, tp in typing.get_type_hints(cls).items() if typing.get_origin(tp) in (typing.Union, types.UnionType)
    }
    bad = [] if df.height == len(msgs) else [f"{len(msgs)} messages but {df.height} rows"]
    unpacked = []
    for name in vectors:
        vec = None if df[name].null_count() else unpack_column(df[name])  # a missing one: said below
        if vec is not None:
            df = df.with_columns(vec)
            unpacked.append(name)
    for name, dtype in schema.items():
        col = df[name]
        quoted = name in vectors or (dtype == pl.String() and name not in nullable)  # a string in every message
        if name not in nullable and col.null_count():
            bad.append(f"{name} missing or null in {col.null_count()} message(s)")
        elif quoted and blob.count(f'"{name}":"'.encode()) != len(msgs):
            bad.append(f"{name} is not a string in every message")
        elif name in vectors and name not in unpacked:
            bad.append(f"{name} is not a packed float64 vector (base64 of whole float64s, all finite) in every message")
        elif isinstance(dtype, pl.List) and (col.list.len() - col.list.drop_nulls().list.len()).sum():
            bad.append(f"{name} holds a non-number")
    if bad:
        raise ArchiveError(f"{where}: its {cls.TOPIC} messages do not match their schema: {'; '.join(bad)}")
    return df


def decode(msgs: list[bytes] | pl.Series, cls: type[Event], where: Path, packed: bool = False) -> pl.DataFrame:
    """``cls``'s messages as a frame with :func:`event_schema`'s columns, one row per message, in order
    (``packed``: the messages' float vectors are schema version 3's strings, :func:`unpack_column`).

    Raises:
        ArchiveError: a message that does not match the event's schema, naming ``where``.
    """
    if not len(msgs):
        return pl.DataFrame(schema=event_schema(cls))
    df = decode_canonical(msgs, cls, packed)
    return df if df is not None else checked_ndjson(msgs, cls, where, packed)


__all__ = ["checked_ndjson", "decode", "decode_canonical", "event_schema", "message_views", "unpack_column"]
