"""The narrow environment interface: a policy in, a typed outcome out.

An environment declares its policy dimension (policies live in ``[-1, 1]^policy_dim``) and its outcome
subspaces (each with frozen bounds). ``execute`` runs one movement and returns an :class:`Outcome`.
Implement :class:`Environment` to plug your own world into the learners.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np


class PolicyError(ValueError):
    """A policy of the wrong shape, with NaN/inf, or outside ``[-1, 1]``."""


@dataclass(frozen=True)
class OutcomeSpace:
    """One outcome subspace with frozen bounds.

    Attributes:
        name: the outcome type, e.g. ``"throw"``.
        labels: one name per dimension, with its unit, e.g. ``("angle_rad", "distance_m")``.
        low, high: bounds per dimension (same units); values outside are clipped when normalised.
    """

    name: str
    labels: tuple[str, ...]
    low: tuple[float, ...]
    high: tuple[float, ...]

    def __post_init__(self) -> None:
        if not (len(self.labels) == len(self.low) == len(self.high)) or not self.labels:
            raise ValueError(f"outcome space {self.name!r}: labels, low and high must have one entry per dimension")
        if any(not hi > lo for lo, hi in zip(self.low, self.high, strict=True)):
            raise ValueError(f"outcome space {self.name!r}: every high must exceed its low")

    @property
    def dim(self) -> int:
        """Number of dimensions."""
        return len(self.labels)

    @property
    def diagonal(self) -> float:
        """Diagonal of the normalised unit box, ``sqrt(dim)``."""
        return math.sqrt(self.dim)

    def normalise(self, value: Sequence[float]) -> tuple[float, ...]:
        """Map a value to ``[0, 1]^dim`` by the frozen bounds, clipping outside values (scalar math)."""
        out = []
        for v, lo, hi in zip(value, self.low, self.high, strict=True):
            x = (v - lo) / (hi - lo)
            out.append(0.0 if x < 0.0 else 1.0 if x > 1.0 else x)
        return tuple(out)

    def denormalise(self, unit: Sequence[float]) -> tuple[float, ...]:
        """Inverse of :meth:`normalise` on ``[0, 1]^dim``."""
        return tuple(lo + u * (hi - lo) for u, lo, hi in zip(unit, self.low, self.high, strict=True))

    def contains(self, value: Sequence[float]) -> bool:
        """Whether a value lies inside the bounds (inclusive)."""
        return all(lo <= v <= hi for v, lo, hi in zip(value, self.low, self.high, strict=True))


@dataclass(frozen=True)
class Trace:
    """What a viewer needs to draw a movement (subsampled).

    Attributes:
        times: shape (n,), seconds from the movement's start.
        joints: shape (n, J + 1, 2), metres: positions of the shoulder, each joint and the hand.
        ball: shape (m, 2), metres: the ball's path, in the hand until release, then sliding to rest.
        ball_times: shape (m,), seconds.
    """

    times: np.ndarray
    joints: np.ndarray
    ball: np.ndarray
    ball_times: np.ndarray


@dataclass(frozen=True)
class Outcome:
    """The result of one movement.

    Attributes:
        kind: name of the outcome subspace the outcome belongs to.
        value: the outcome, in that subspace's units (not clipped to its bounds).
        info: extra scalar measurements (e.g. release speed), JSON-able.
        trace: drawing data, only when asked for (``execute(..., trace=True)``).
    """

    kind: str
    value: tuple[float, ...]
    info: dict[str, Any] = field(default_factory=dict, compare=False)
    trace: Trace | None = field(default=None, compare=False, repr=False)


@runtime_checkable
class Environment(Protocol):
    """What a learner needs of a world.

    All outcome subspaces must share one dimension and meaning (e.g. a rest position in polar
    coordinates), so that an outcome of one type can be normalised in another subspace's coordinates
    (the search heuristics' tie-break of the spec, §2).
    """

    name: str
    policy_dim: int
    spaces: tuple[OutcomeSpace, ...]
    deterministic: bool

    def execute(self, policy: np.ndarray, rng: np.random.Generator | None = None, *, trace: bool = False) -> Outcome:
        """Run one movement of ``policy`` (shape (policy_dim,), in [-1, 1]); ``rng`` drives any noise."""
        ...


@dataclass(frozen=True)
class Request:
    """What a learner asks a teacher for (spec §2).

    Attributes:
        request: ``"mimicry"`` (a movement to copy, for ``goal``), ``"emulation"`` (an outcome to reach)
            or ``"teacher"`` (the teacher's own choice, e.g. SGIM-D's scheduled demonstrations).
        space: the outcome subspace ``goal`` is in.
        goal: the learner's goal, in ``space``'s units (a teacher may ignore it).
        rule: how a set of demonstrations answers: ``"nearest"`` (the one nearest ``goal``), ``"near"`` (one
            of the ``k`` nearest, at random), ``"random"`` (any, at random) or ``"cycle"`` (its set in order:
            the ``turn``-th, modulo its size).
        k: for ``rule = "near"``.
        turn: for ``rule = "cycle"``: how many such requests came before this one.
    """

    request: str
    space: OutcomeSpace
    goal: tuple[float, ...]
    rule: str = "random"
    k: int = 1
    turn: int = 0


@runtime_checkable
class Teacher(Protocol):
    """What a learner needs of a teacher: a name and an answer to a request.

    ``answer`` returns a :class:`~sgim_repro.env.teachers.Demo` (a policy in the teacher's own
    encoding and the outcome its body reached); any randomness comes from ``rng`` (the run's ``teachers``
    generator). The built-in teachers are sets of demonstrations (:class:`~sgim_repro.env.teachers.SetTeacher`).
    """

    name: str

    def answer(self, request: Request, rng: np.random.Generator) -> Any:
        """A demonstration for ``request``."""
        ...


def check_policy(policy: Any, dim: int) -> tuple[float, ...]:
    """Validate a policy and return it as a tuple of Python floats.

    Raises:
        PolicyError: wrong length, a non-finite value, or a value outside ``[-1, 1]``.
    """
    try:
        arr = np.asarray(policy, dtype=np.float64)
    except (TypeError, ValueError) as exc:
        raise PolicyError(f"policy must be {dim} numbers in [-1, 1]; could not read it as numbers: {exc}") from None
    if arr.shape != (dim,):
        raise PolicyError(f"policy must have shape ({dim},), got shape {arr.shape}")
    if not np.all(np.isfinite(arr)):
        bad = [i for i in range(dim) if not math.isfinite(arr[i])]
        raise PolicyError(f"policy has non-finite values at index {bad}: {arr[bad].tolist()}")
    out = [i for i in range(dim) if not -1.0 <= arr[i] <= 1.0]
    if out:
        raise PolicyError(f"policy values must lie in [-1, 1]; index {out} holds {arr[out].tolist()}")
    return tuple(float(x) for x in arr)


def space_by_name(spaces: Sequence[OutcomeSpace], name: str) -> OutcomeSpace:
    """The subspace called ``name``; a clear error listing the known ones otherwise."""
    for s in spaces:
        if s.name == name:
            return s
    raise KeyError(f"unknown outcome type {name!r}; known: {', '.join(s.name for s in spaces)}")


def normalised_distance(space: OutcomeSpace, goal: Sequence[float], outcome: Outcome) -> float:
    """Type-aware distance from a goal in ``space`` to an outcome, as a fraction of the diagonal.

    An outcome of another type is the whole diagonal (1.0). Otherwise the Euclidean distance of the
    normalised, clipped coordinates divided by ``sqrt(dim)``; so the result is in ``[0, 1]``.
    """
    if outcome.kind != space.name:
        return 1.0
    return rest_distance(space, goal, outcome.value)


def rest_distance(space: OutcomeSpace, a: Sequence[float], b: Sequence[float]) -> float:
    """Distance of two values in ``space``'s normalised, clipped coordinates, as a fraction of the diagonal.

    Used whatever the values' types (the spec's rest-position distance).
    """
    na, nb = space.normalise(a), space.normalise(b)
    return math.sqrt(sum((x - y) ** 2 for x, y in zip(na, nb, strict=True))) / space.diagonal
