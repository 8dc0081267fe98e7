"""Typed events: everything a run decides, asks, does and measures (STYLE principle 5).

The core emits these to a :class:`~sgim_repro.sinks.Sink`; writers (JSON lines now, MCAP and Rerun
later) are pluggable. Topic names are defined here once. Values are plain JSON-able types: tuples of
floats for vectors, ``None`` where a field does not apply. No wall-clock time ever appears here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any, ClassVar

SCHEMA_VERSION = 2
"""The record's version, written by default. Version 2 changed only the MCAP clock (``log_time`` and
``publish_time``: one movement = one millisecond, :data:`NS_PER_MOVEMENT`) and added ``schema_version`` and
``clock`` to the ``run`` metadata; every message's fields are the same as in version 1."""
READABLE_SCHEMA_VERSIONS = (1, 2)
"""The versions this sgim-repro reads (and re-writes byte for byte, for ``verify``)."""
NS_PER_MOVEMENT = {1: 1, 2: 1_000_000}
"""``log_time`` units (nanoseconds) per movement, per schema version: version 1 wrote the bare movement index,
which MCAP tools read as nanoseconds since 1970; version 2 writes one movement as one millisecond."""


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


def json_schema(cls: type[Event], version: int = SCHEMA_VERSION) -> dict[str, Any]:
    """The JSON Schema (draft 2020-12) of one event type's messages, as written by schema ``version``."""
    import typing

    hints = typing.get_type_hints(cls)
    fields = [f for f in dataclasses.fields(cls)]
    return {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "$id": f"sgim-repro/events/{cls.TOPIC}/v{version}",
        "title": f"sgim_repro.{cls.__name__}",
        "description": (cls.__doc__ or "").strip(),
        "type": "object",
        "properties": {f.name: _json_type(hints[f.name]) for f in fields},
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
