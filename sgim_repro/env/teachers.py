"""Teachers: the :class:`~sgim_repro.env.base.Teacher` protocol's built-in kind, a set of demonstrations,
each a (policy, outcome) pair exact for the teacher's own body."""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from .base import Outcome, OutcomeSpace, Request, normalised_distance, rest_distance


@dataclass(frozen=True)
class Demo:
    """One demonstration of a teacher's (spec §2: a policy-outcome pair), what ``Teacher.answer`` returns.

    Not the event of receiving one, which the record logs: that is :class:`sgim_repro.events.Demonstration`.

    Attributes:
        index: position in the teacher's set.
        policy: policy parameters, shape (policy_dim,), in the teacher's own encoding.
        kind: outcome type reached.
        outcome: outcome reached by the teacher's body (subspace units).
        target: the grid target the oracle aimed at (subspace units); None when there was none.
    """

    index: int
    policy: tuple[float, ...]
    kind: str
    outcome: tuple[float, ...]
    target: tuple[float, ...] | None = None

    def as_outcome(self) -> Outcome:
        """The demonstrated outcome as an :class:`Outcome`."""
        return Outcome(self.kind, self.outcome)


@dataclass(frozen=True)
class SetTeacher:
    """A teacher that answers from a fixed set of demonstrations (implements :class:`~sgim_repro.env.base.Teacher`).

    A name, the outcome type it is expert in, its body, and its demonstrations.

    Attributes:
        name: e.g. ``"teacher-1"``.
        expert: outcome type it demonstrates.
        body: description of the body that produced the demonstrations (JSON-able dict).
        demos: the demonstration set, in a fixed order.
    """

    name: str
    expert: str
    body: dict
    demos: tuple[Demo, ...]

    def answer(self, request: Request, rng: np.random.Generator) -> Demo:
        """Answer by ``request.rule``: :meth:`nearest_demo`, :meth:`near_demo`, :meth:`random_demo`, or in order."""
        if request.rule == "nearest":
            return self.nearest_demo(request.space, request.goal)
        if request.rule == "near":
            return self.near_demo(request.space, request.goal, request.k, rng)
        if request.rule == "random":
            return self.random_demo(rng)
        if request.rule == "cycle":
            return self.demos[request.turn % len(self.demos)]
        raise ValueError(f"unknown request rule {request.rule!r}; expected nearest, near, random or cycle")

    def random_demo(self, rng: np.random.Generator) -> Demo:
        """A uniformly random demonstration (spec §2: asked for emulation)."""
        return self.demos[int(rng.integers(len(self.demos)))]

    def near_demo(self, space: OutcomeSpace, goal: Sequence[float], k: int, rng: np.random.Generator) -> Demo:
        """A uniformly random one of the ``k`` demonstrations nearest ``goal`` (ranked as :meth:`nearest_demo`)."""
        ranked = sorted(
            self.demos,
            key=lambda d: (
                normalised_distance(space, goal, d.as_outcome()),
                rest_distance(space, goal, d.outcome),
                d.index,
            ),
        )[: max(1, k)]
        return ranked[int(rng.integers(len(ranked)))]

    def nearest_demo(self, space: OutcomeSpace, goal: Sequence[float]) -> Demo:
        """The demonstration whose outcome is nearest ``goal`` in ``space`` (spec §2: asked for mimicry).

        Type-aware distance first; ties (e.g. every demonstration of another type) broken by the
        rest-position distance in ``space``'s normalised coordinates, then by index.
        """
        return min(
            self.demos,
            key=lambda d: (
                normalised_distance(space, goal, d.as_outcome()),
                rest_distance(space, goal, d.outcome),
                d.index,
            ),
        )


#: The former name of :class:`SetTeacher` (kept so that older code and notebooks still import).
Teacher = SetTeacher
#: The former name of :class:`Demo` (kept so that teachers written against it still import).
Demonstration = Demo
