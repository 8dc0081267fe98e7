"""Typed events: everything a run decides, asks, does and measures (STYLE principle 5).

The core emits these to a :class:`~sgim_repro.sinks.Sink`; writers (JSON lines now, MCAP and Rerun
later) are pluggable. Topic names are defined here once. Values are plain JSON-able types: tuples of
floats for vectors, ``None`` where a field does not apply. No wall-clock time ever appears here.
"""

from __future__ import annotations

import base64
import binascii
import dataclasses
import math
import struct
from dataclasses import dataclass
from functools import cache
from typing import Any, ClassVar

SCHEMA_VERSION = 3
"""The record's version, written by default.

Version 2 changed only the MCAP clock (``log_time`` and ``publish_time``: one movement = one millisecond,
:data:`NS_PER_MOVEMENT`) and added ``schema_version`` and ``clock`` to the ``run`` metadata; every message's
fields are the same as in version 1. Version 3 keeps version 2's clock and writes every float vector field
(``tuple[float, ...]``: policies, outcomes, goals, region bounds) as a JSON string, :func:`pack_vector`'s
base64 of its float64 bytes in byte planes, instead of an array of numbers; every other field is as in
version 2."""
READABLE_SCHEMA_VERSIONS = (1, 2, 3)
"""The versions this sgim-repro reads (and re-writes byte for byte, for ``verify``)."""
NS_PER_MOVEMENT = {1: 1, 2: 1_000_000, 3: 1_000_000}
"""``log_time`` units (nanoseconds) per movement, per schema version: version 1 wrote the bare movement index,
which MCAP tools read as nanoseconds since 1970; versions 2 and 3 write one movement as one millisecond."""
PACKED_VECTORS = 3
"""The first schema version whose float vectors are packed (:func:`pack_vector`)."""
VECTOR_ENCODING = (
    "base64 (RFC 4648, padded) of the vector's float64 little-endian bytes in byte planes: byte 0 of every "
    "element, then byte 1 of every element, ..., byte 7 (8 x n bytes for n elements; the empty vector is '')"
)


def pack_vector(values: tuple[float, ...]) -> str:
    """A float vector as written by schema version 3: :data:`VECTOR_ENCODING`. Exact (every bit of every
    float64 is kept, ``-0.0`` included); the byte planes group the elements' sign and exponent bytes, which
    compress better than interleaved float64s.

    Raises:
        ValueError: a value that is not finite (the record holds finite numbers only, as JSON does).

    >>> pack_vector((1.0, -2.0))
    'AAAAAAAAAAAAAAAA8AA/wA=='
    """
    raw = struct.pack(f"<{len(values)}d", *values)
    if len(values) and not all(map(math.isfinite, values)):
        raise ValueError(f"a vector holds a non-finite value: {values!r}")
    return base64.b64encode(b"".join(raw[j::8] for j in range(8))).decode("ascii")


def unpack_vector(text: str) -> list[float]:
    """The floats of a :func:`pack_vector` string.

    Raises:
        ValueError: not canonical base64 (the alphabet, padded, zero padding bits: what :func:`pack_vector`
            writes, and all polars' decoder reads), not a whole number of float64s, or a value that is not
            finite.

    >>> unpack_vector("AAAAAAAAAAAAAAAA8AA/wA==")
    [1.0, -2.0]
    """
    try:
        planes = base64.b64decode(text, validate=True)
    except (binascii.Error, ValueError):
        raise ValueError("not base64") from None
    if base64.b64encode(planes).decode("ascii") != text:
        raise ValueError("not canonical base64 (its padding bits are not zero)")
    if len(planes) % 8:
        raise ValueError(f"{len(planes)} bytes, not a whole number of float64s (8 bytes each)")
    n = len(planes) // 8
    raw = bytearray(len(planes))
    for j in range(8):
        raw[j::8] = planes[j * n : (j + 1) * n]
    out = list(struct.unpack(f"<{n}d", raw))
    if not all(map(math.isfinite, out)):
        raise ValueError("a value is not finite")
    return out


@dataclass(frozen=True, kw_only=True)
class Event:
    """Base of all events; ``TOPIC`` names the stream."""

    TOPIC: ClassVar[str] = ""

    def to_dict(self) -> dict[str, Any]:
        """Fields as a JSON-able dict (tuples become lists)."""
        return _plain(self.fields())

    def fields(self) -> dict[str, Any]:
        """Fields as a shallow dict (tuples stay tuples; ``json`` writes them as arrays). Fast."""
        names = _FIELD_NAMES.get(type(self))
        if names is None:
            names = _FIELD_NAMES[type(self)] = tuple(f.name for f in dataclasses.fields(self))
        return {n: getattr(self, n) for n in names}


_FIELD_NAMES: dict[type, tuple[str, ...]] = {}


def _plain(v: Any) -> Any:
    if isinstance(v, dict):
        return {k: _plain(x) for k, x in v.items()}
    if isinstance(v, (list, tuple)):
        return [_plain(x) for x in v]
    return v


@dataclass(frozen=True, kw_only=True)
class RunStarted(Event):
    """A run begins: its full resolved config and the hashes of the shared data it uses."""

    TOPIC: ClassVar[str] = "run_started"
    algorithm: str
    seed: int
    strategies: tuple[str, ...]
    config: dict
    config_hash: str
    world_key: str
    world_data_hash: str
    package_version: str
    schema_version: int = SCHEMA_VERSION


@dataclass(frozen=True, kw_only=True)
class Decision(Event):
    """The meta level's choice for an episode: mode, region, strategy (and teacher), goal."""

    TOPIC: ClassVar[str] = "decision"
    episode: int
    movement: int  # movements executed before this episode
    mode: str  # "p1" | "p2" | "p3"
    region: int
    strategy: str
    method: str  # "random" | "autonomous" | "mimicry" | "emulation"
    teacher: int | None
    kind: str  # the outcome type the learner chose
    goal: tuple[float, ...]  # in the subspace's units


@dataclass(frozen=True, kw_only=True)
class Demonstration(Event):
    """A teacher's answer to a request."""

    TOPIC: ClassVar[str] = "demonstration"
    episode: int
    movement: int
    teacher: int
    request: str  # "mimicry" (nearest the goal) | "emulation" (random)
    index: int
    kind: str
    outcome: tuple[float, ...]
    policy: tuple[float, ...]


@dataclass(frozen=True, kw_only=True)
class Movement(Event):
    """One executed (and stored) movement of the learner."""

    TOPIC: ClassVar[str] = "movement"
    index: int  # 0-based; the logical clock
    episode: int
    policy: tuple[float, ...]
    kind: str
    value: tuple[float, ...]


@dataclass(frozen=True, kw_only=True)
class EpisodeCompetence(Event):
    """An episode's competence and where it was credited."""

    TOPIC: ClassVar[str] = "episode"
    episode: int
    movement: int  # movements executed after this episode
    strategy: str
    region: int  # credited region
    kind: str  # credited goal's type (the demonstrated outcome's for social episodes)
    goal: tuple[float, ...]  # credited goal, subspace units
    competence: float  # -min distance / diagonal, in [-1, 0]
    movements: int  # movements in the episode
    explored_randomly: bool


@dataclass(frozen=True, kw_only=True)
class InterestUpdate(Event):
    """The interest of a (region, strategy) pair after an episode or a split."""

    TOPIC: ClassVar[str] = "interest"
    episode: int
    region: int
    strategy: str
    interest: float
    n_episodes: int


@dataclass(frozen=True, kw_only=True)
class RegionSplit(Event):
    """A region cut in two."""

    TOPIC: ClassVar[str] = "split"
    episode: int
    parent: int
    kind: str
    dim: int
    value: float  # normalised coordinate of the cut
    left: int
    right: int
    left_low: tuple[float, ...]
    left_high: tuple[float, ...]
    right_low: tuple[float, ...]
    right_high: tuple[float, ...]
    score: float


@dataclass(frozen=True, kw_only=True)
class Evaluation(Event):
    """Benchmark error of the nearest-neighbour inverse model (fraction of the diagonal)."""

    TOPIC: ClassVar[str] = "evaluation"
    movement: int  # movements executed when evaluated
    episode: int
    errors: dict[str, float]  # per outcome type, mean over its benchmark points
    mean_error: float  # mean over the outcome types
    stored: dict[str, int]  # distinct stored outcomes per type


@dataclass(frozen=True, kw_only=True)
class RunFinished(Event):
    """A run ends."""

    TOPIC: ClassVar[str] = "run_finished"
    movements: int
    episodes: int
    final_errors: dict[str, float]
    final_mean_error: float


EVENT_TYPES: tuple[type[Event], ...] = (
    RunStarted,
    Decision,
    Demonstration,
    Movement,
    EpisodeCompetence,
    InterestUpdate,
    RegionSplit,
    Evaluation,
    RunFinished,
)
TOPICS: dict[str, type[Event]] = {t.TOPIC: t for t in EVENT_TYPES}


# ----- JSON Schemas, one per event type (versioned with SCHEMA_VERSION) ----------------------------------
def _json_type(tp: Any) -> dict[str, Any]:
    import types
    import typing

    origin = typing.get_origin(tp)
    if tp is int:
        return {"type": "integer"}
    if tp is float:
        return {"type": "number"}
    if tp is str:
        return {"type": "string"}
    if tp is bool:
        return {"type": "boolean"}
    if tp is dict or origin is dict:
        args = typing.get_args(tp)
        return {"type": "object", **({"additionalProperties": _json_type(args[1])} if args else {})}
    if origin is tuple:
        args = typing.get_args(tp)
        return {"type": "array", "items": _json_type(args[0])}
    if origin in (typing.Union, types.UnionType):
        kinds = [_json_type(a) for a in typing.get_args(tp)]
        return {"type": [k["type"] for k in kinds]}
    if tp is type(None):
        return {"type": "null"}
    raise TypeError(f"no JSON Schema type for {tp!r}")


@cache
def vector_fields(cls: type[Event]) -> tuple[str, ...]:
    """The names of ``cls``'s float vector fields (``tuple[float, ...]``), in field order: the fields schema
    version 3 packs (:func:`pack_vector`)."""
    import typing

    hints = typing.get_type_hints(cls)
    return tuple(
        f.name
        for f in dataclasses.fields(cls)
        if typing.get_origin(hints[f.name]) is tuple and typing.get_args(hints[f.name])[0] is float
    )


def message_fields(event: Event, version: int = SCHEMA_VERSION) -> dict[str, Any]:
    """An event's message as schema ``version`` writes it (before JSON): its fields, the float vectors packed
    from version 3 on (:func:`pack_vector`).

    Raises:
        ValueError: a float vector holding a non-finite value (version 3; earlier versions' JSON refuses it).
    """
    out = event.fields()
    if version >= PACKED_VECTORS:
        for name in vector_fields(type(event)):
            out[name] = pack_vector(out[name])
    return out


def json_schema(cls: type[Event], version: int = SCHEMA_VERSION) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of one event type's messages, as written by schema ``version``."""
    import typing

    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls)]
    packed = vector_fields(cls) if version >= PACKED_VECTORS else ()
    props = {f.name: _json_type(hints[f.name]) for f in fields}
    for name in packed:
        props[name] = {
            "type": "string",
            "contentEncoding": "base64",
            "description": f"float64 vector: {VECTOR_ENCODING}",
        }
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": f"sgim-repro/events/{cls.TOPIC}/v{version}",
        "title": f"sgim_repro.{cls.__name__}",
        "description": (cls.__doc__ or "").strip(),
        "type": "object",
        "properties": props,
        "required": [f.name for f in fields],
        "additionalProperties": False,
    }


def from_dict(topic: str, data: dict[str, Any]) -> Event:
    """Rebuild a typed event from its topic and decoded JSON (lists become tuples)."""
    import typing

    cls = TOPICS[topic]
    hints = typing.get_type_hints(cls)
    kwargs = {}
    for f in dataclasses.fields(cls):
        v = data[f.name]
        if typing.get_origin(hints[f.name]) is tuple and isinstance(v, list):
            v = tuple(v)
        kwargs[f.name] = v
    return cls(**kwargs)
