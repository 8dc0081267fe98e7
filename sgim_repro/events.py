"""Typed events: everything a run decides, asks, does and measures (STYLE principle 5).

Each event type is declared once, here, as a :class:`msgspec.Struct`; from that declaration come the MCAP
channel's JSON Schema (:func:`json_schema`), the reader's validation and decoding (:func:`decoder`), the polars
schema of its table (``sgim_repro.archive.tables``), the Rerun sink's handler lookup and docs/record.md. The
core emits events to a :class:`~sgim_repro.sinks.Sink`. Topic names are defined here once. Values are plain
JSON-able types: tuples of floats for vectors, ``None`` where a field does not apply. No wall-clock time ever
appears here.
"""

from __future__ import annotations

import base64
import binascii
import math
import struct
from functools import cache
from typing import Annotated, Any, ClassVar

import msgspec
import numpy as np

SCHEMA_VERSION = 4
"""The record's version, written by default.

Version 2 changed only the MCAP clock (``log_time`` and ``publish_time``: one movement = one millisecond,
:data:`NS_PER_MOVEMENT`) and added ``schema_version`` and ``clock`` to the ``run`` metadata. Version 3 writes
every float vector field (``tuple[float, ...]``: policies, outcomes, goals, region bounds) as a JSON string,
:func:`pack_vector`'s base64 of its float64 bytes in byte planes. Version 4 renames the field ``movement``,
which meant "before the episode" in decisions and demonstrations, "after it" in episodes and "when evaluated"
in evaluations: :data:`RENAMED` gives each its unambiguous name; and it stores a columnar copy of each event
table as a Parquet attachment (``sgim_repro.archive.tables``). Every other field is as in version 3."""
READABLE_SCHEMA_VERSIONS = (1, 2, 3, 4)
"""The versions this sgim-repro reads (and re-writes byte for byte, for ``verify``)."""
NS_PER_MOVEMENT = {1: 1, 2: 1_000_000, 3: 1_000_000, 4: 1_000_000}
"""``log_time`` units (nanoseconds) per movement, per schema version: version 1 wrote the bare movement index,
which MCAP tools read as nanoseconds since 1970; later versions write one movement as one millisecond."""
PACKED_VECTORS = 3
"""The first schema version whose float vectors are packed (:func:`pack_vector`)."""
RENAMED_IN = 4
"""The schema version that renamed the fields of :data:`RENAMED`."""
RENAMED: dict[str, dict[str, str]] = {
    "decision": {"movements_before": "movement"},
    "demonstration": {"movements_before": "movement"},
    "episode": {"movements_after": "movement"},
    "evaluation": {"movements_after": "movement"},
}
"""Per topic, each field renamed in :data:`RENAMED_IN`: its name there -> its name in earlier versions."""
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
    out = np.frombuffer(planes, np.uint8).reshape(8, n).T.copy().view("<f8").ravel()
    if not np.isfinite(out).all():
        raise ValueError("a value is not finite")
    return out.tolist()


class Event(msgspec.Struct, frozen=True, kw_only=True):
    """Base of all events; ``TOPIC`` names the stream."""

    TOPIC: ClassVar[str] = ""
    #: Written only by runs that have one (a person teacher's events): the writer registers its channel with its
    #: first event, so a record without one is byte for byte what it was before the type existed.
    ON_DEMAND: ClassVar[bool] = False

    def to_dict(self) -> dict[str, Any]:
        """Fields as a JSON-able dict (tuples become lists)."""
        return msgspec.to_builtins(self)

    def fields(self) -> dict[str, Any]:
        """Fields as a shallow dict (tuples stay tuples; ``json`` writes them as arrays). Fast."""
        return {n: getattr(self, n) for n in self.__struct_fields__}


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


class Decision(Event):
    """The meta level's choice for an episode: mode, region, strategy (and teacher), goal."""

    TOPIC: ClassVar[str] = "decision"
    episode: int
    movements_before: int  # movements executed before this episode
    mode: str  # "p1" | "p2" | "p3"
    region: int
    strategy: str
    method: str  # "random" | "autonomous" | "mimicry" | "emulation"
    teacher: int | None
    kind: str  # the outcome type the learner chose
    goal: tuple[float, ...]  # in the subspace's units


class Demonstration(Event):
    """A teacher's answer to a request."""

    TOPIC: ClassVar[str] = "demonstration"
    episode: int
    movements_before: int  # movements executed before this episode
    teacher: int
    request: str  # "mimicry" (nearest the goal) | "emulation" (random)
    index: int
    kind: str
    outcome: tuple[float, ...]
    policy: tuple[float, ...]


class Movement(Event):
    """One executed (and stored) movement of the learner."""

    TOPIC: ClassVar[str] = "movement"
    index: int  # 0-based; the logical clock
    episode: int
    policy: tuple[float, ...]
    kind: str
    value: tuple[float, ...]


class EpisodeCompetence(Event):
    """An episode's competence and where it was credited."""

    TOPIC: ClassVar[str] = "episode"
    episode: int
    movements_after: int  # movements executed after this episode
    strategy: str
    region: int  # credited region
    kind: str  # credited goal's type (the demonstrated outcome's for social episodes)
    goal: tuple[float, ...]  # credited goal, subspace units
    competence: float  # -min distance / diagonal, in [-1, 0]
    movements: int  # movements in the episode
    explored_randomly: bool


class InterestUpdate(Event):
    """The interest of a (region, strategy) pair after an episode or a split."""

    TOPIC: ClassVar[str] = "interest"
    episode: int
    region: int
    strategy: str
    interest: float
    n_episodes: int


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


class Evaluation(Event):
    """Benchmark error of the nearest-neighbour inverse model (fraction of the diagonal)."""

    TOPIC: ClassVar[str] = "evaluation"
    movements_after: int  # movements executed when evaluated (after the episode that preceded it)
    episode: int
    errors: dict[str, float]  # per outcome type, mean over its benchmark points
    mean_error: float  # mean over the outcome types
    stored: dict[str, int]  # distinct stored outcomes per type


class RunFinished(Event):
    """A run ends."""

    TOPIC: ClassVar[str] = "run_finished"
    movements: int
    episodes: int
    final_errors: dict[str, float]
    final_mean_error: float


class TeachRequest(Event):
    """The learner asks the person a request (``sgim-repro teach``; docs/teach.md)."""

    TOPIC: ClassVar[str] = "teach_request"
    ON_DEMAND: ClassVar[bool] = True
    request_id: int  # 0-based, among the run's requests to the person
    episode: int
    movements_before: int
    teacher: int  # the person's teacher number
    request: str  # "mimicry" | "emulation" | "teacher"
    kind: str  # the goal's outcome type
    goal: tuple[float, ...]


class TeachPreview(Event):
    """A movement the person tried for a pending request, executed in the learner's physics without noise (not
    one of the learner's movements)."""

    TOPIC: ClassVar[str] = "teach_preview"
    ON_DEMAND: ClassVar[bool] = True
    request_id: int
    policy: tuple[float, ...]
    kind: str
    value: tuple[float, ...]
    seconds: float  # since the request


class TeachAnswer(Event):
    """How a request to the person ended: a demonstration (its policy and the outcome it reached, without noise),
    a skip, or no answer within the timeout; and the person's response time."""

    TOPIC: ClassVar[str] = "teach_answer"
    ON_DEMAND: ClassVar[bool] = True
    request_id: int
    answer: str  # "demonstration" | "skip" | "no answer"
    policy: tuple[float, ...]  # empty unless a demonstration
    kind: str  # "" unless a demonstration
    outcome: tuple[float, ...]
    response_time: float  # seconds from the request to its end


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
    TeachRequest,
    TeachPreview,
    TeachAnswer,
)
#: The types whose channels every record registers (the rest: with their first event).
CORE_TYPES: tuple[type[Event], ...] = tuple(t for t in EVENT_TYPES if not t.ON_DEMAND)
TOPICS: dict[str, type[Event]] = {t.TOPIC: t for t in EVENT_TYPES}


# ----- the record's forms: what each schema version writes, and how it is read back ----------------------------
def field_types(cls: type[Event]) -> dict[str, Any]:
    """``cls``'s fields and their (resolved) types, in declaration order."""
    return dict(_field_types(cls))


@cache
def _field_types(cls: type[Event]) -> tuple[tuple[str, Any], ...]:
    return tuple((f.name, f.type) for f in msgspec.structs.fields(cls))


@cache
def vector_fields(cls: type[Event]) -> tuple[str, ...]:
    """The names of ``cls``'s float vector fields (``tuple[float, ...]``), in field order: the fields schema
    version 3 on packs (:func:`pack_vector`)."""
    return tuple(n for n, tp in field_types(cls).items() if tp == tuple[float, ...])


def wire_names(topic: str, version: int) -> dict[str, str]:
    """Each field of ``topic``'s event: its name -> its name in schema ``version``'s messages."""
    old = RENAMED.get(topic, {}) if version < RENAMED_IN else {}
    return {n: old.get(n, n) for n in TOPICS[topic].__struct_fields__}


def message_fields(event: Event, version: int = SCHEMA_VERSION) -> dict[str, Any]:
    """An event's message as schema ``version`` writes it (before JSON): its fields under that version's names,
    the float vectors packed from version 3 on (:func:`pack_vector`).

    Raises:
        ValueError: a float vector holding a non-finite value (version 3 on; earlier versions' JSON refuses it).
    """
    out = event.fields()
    if version >= PACKED_VECTORS:
        for name in vector_fields(type(event)):
            out[name] = pack_vector(out[name])
    if version < RENAMED_IN and event.TOPIC in RENAMED:
        out = {wire_names(event.TOPIC, version)[k]: v for k, v in out.items()}
    return out


@cache
def _legacy_schemas() -> dict[str, dict[str, dict[str, Any]]]:
    from importlib import resources

    return msgspec.json.decode(resources.files("sgim_repro.data").joinpath("record-schemas-v1-v3.json").read_bytes())


def json_schema(cls: type[Event], version: int = SCHEMA_VERSION) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of one event type's messages, as written by schema ``version``: from the
    event's declaration (msgspec's schema of it, every field required, the packed vectors as base64 strings);
    versions 1 to 3 as they were written, kept in ``sgim_repro/data/record-schemas-v1-v3.json`` (re-written
    byte for byte by ``verify``)."""
    if version < RENAMED_IN:
        if cls.ON_DEMAND:
            raise ValueError(f"{cls.TOPIC} events exist from schema version {RENAMED_IN} on, not in {version}")
        return _legacy_schemas()[str(version)][cls.TOPIC]
    (body,) = msgspec.json.schema_components([cls])[1].values()
    props = body["properties"]
    for name in vector_fields(cls):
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
        "required": list(cls.__struct_fields__),
        "additionalProperties": False,
    }


_FINITE = Annotated[float, msgspec.Meta(ge=-1.7976931348623157e308, le=1.7976931348623157e308)]


def _wire_type(tp: Any, packed: bool) -> Any:
    if tp is float:
        return _FINITE
    if tp == tuple[float, ...]:
        return str if packed else tuple[_FINITE, ...]
    if tp == dict[str, float]:
        return dict[str, _FINITE]
    if tp is dict:
        return dict[str, Any]
    return tp


class MessageError(ValueError):
    """A message that does not decode to its event (``str(exc)`` says why, in words)."""


@cache
def wire_type(topic: str, version: int) -> type:
    """The struct of ``topic``'s messages as schema ``version`` writes them (its names, packed vectors as
    strings from version 3), for msgspec to decode and check: every field required, none unknown."""
    cls = TOPICS[topic]
    names = wire_names(topic, version)
    return msgspec.defstruct(
        f"{cls.__name__}V{version}",
        [(names[n], _wire_type(tp, version >= PACKED_VECTORS)) for n, tp in field_types(cls).items()],
        forbid_unknown_fields=True,
    )


@cache
def decoder(topic: str, version: int):
    """A function from one of ``topic``'s messages (JSON bytes, as schema ``version`` writes them) to its event:
    every field present, none unknown, each of its declared type (numbers finite; schema 3's packed vectors
    canonical base64 of whole float64s), renamed fields under their names in :data:`RENAMED`.

    Raises (from the function):
        MessageError: a message that does not match (not JSON, not an object, missing or unknown fields, a
            value of the wrong type).
    """
    cls = TOPICS[topic]
    packed = version >= PACKED_VECTORS
    names = wire_names(topic, version)
    dec = msgspec.json.Decoder(wire_type(topic, version))
    pairs = tuple((n, names[n]) for n in cls.__struct_fields__)
    vectors = frozenset(vector_fields(cls)) if packed else frozenset()

    def decode(data: bytes) -> Event:
        try:
            msg = dec.decode(data)
        except msgspec.ValidationError as exc:
            raise MessageError(str(exc)) from None
        except msgspec.DecodeError as exc:
            raise MessageError(f"not JSON ({exc})") from None
        kw = {n: getattr(msg, w) for n, w in pairs}
        for n in vectors:
            try:
                kw[n] = tuple(unpack_vector(kw[n]))
            except ValueError as exc:
                raise MessageError(f"{n} is not a packed float64 vector ({exc})") from None
        return cls(**kw)

    return decode
