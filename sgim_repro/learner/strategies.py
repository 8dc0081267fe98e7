"""The policy level: how an episode's movements are produced (spec §2).

A strategy is an object with a ``name``, a ``method``, an optional ``teacher`` and ``run(ctx, space,
goal, n)``, which executes ``n`` movements through ``ctx`` and returns an :class:`EpisodeResult`. Add a
strategy by registering a factory in :data:`METHODS`; the loop does not change.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from ..env.base import Outcome, OutcomeSpace, normalised_distance, rest_distance
from ..env.teachers import Demonstration as Demo
from .config import LearnerConfig
from .memory import Memory


class EpisodeContext(Protocol):
    """What a strategy may use: execute movements, read memory, ask teachers, draw random numbers."""

    memory: Memory
    rng: np.random.Generator
    config: LearnerConfig
    policy_dim: int

    def move(self, policy: np.ndarray) -> Outcome:
        """Execute one movement (stored, counted, logged)."""
        ...

    def ask(self, teacher: int, request: str, space: OutcomeSpace, goal: tuple[float, ...]) -> Demo:
        """Ask teacher ``teacher`` for a demonstration: ``"mimicry"`` (nearest the goal) or ``"emulation"`` (random)."""
        ...


@dataclass(frozen=True)
class EpisodeResult:
    """What an episode did.

    Attributes:
        outcomes: the outcomes of its movements, in order.
        demo: the demonstration received, if any.
        credit_kind, credit_goal: the goal competence is measured against and credited to: the chosen
            goal, or the demonstrated outcome for social strategies (spec §2).
        explored_randomly: the episode explored with random policies.
    """

    outcomes: tuple[Outcome, ...]
    demo: Demo | None
    credit_kind: str
    credit_goal: tuple[float, ...]
    explored_randomly: bool


def _key(space: OutcomeSpace, goal: tuple[float, ...], o: Outcome) -> tuple[float, float]:
    """Ranking of an outcome for a goal: type-aware distance, then rest-position distance."""
    return normalised_distance(space, goal, o), rest_distance(space, goal, o.value)


def random_policies(ctx: EpisodeContext, n: int) -> list[Outcome]:
    """``n`` uniformly random movements."""
    return [ctx.move(ctx.rng.uniform(-1.0, 1.0, ctx.policy_dim)) for _ in range(n)]


def goal_directed(
    ctx: EpisodeContext, space: OutcomeSpace, goal: tuple[float, ...], n: int
) -> tuple[list[Outcome], bool]:
    """SAGG-RIAC's low level: explore randomly, or hill-climb from the goal's nearest neighbour.

    Fewer than ``bootstrap_movements`` stored: random. Otherwise, with probability
    ``p_rand = clip(p_rand_min + (1 - p_rand_min) d / p_rand_distance, p_rand_min, 1)`` (d: the
    neighbour's distance to the goal, fraction of the diagonal; drawn once per episode) random, else a
    (1+1)-ES from the neighbour's policy, every proposal one real movement.

    Returns the outcomes and whether the episode explored randomly.
    """
    cfg = ctx.config
    mem = ctx.memory
    if len(mem) < cfg.bootstrap_movements:
        return random_policies(ctx, n), True
    nb = mem.nearest(space, goal)
    p_rand = min(1.0, max(cfg.p_rand_min, cfg.p_rand_min + (1.0 - cfg.p_rand_min) * nb.distance / cfg.p_rand_distance))
    if ctx.rng.random() < p_rand:
        return random_policies(ctx, n), True
    best_p = mem.policy(nb.index)
    best_k = _key(space, goal, mem.outcome(nb.index))
    sigma = cfg.es_step * 2.0  # parameters span [-1, 1]
    down = cfg.es_up**-0.25
    outs = []
    for _ in range(n):
        cand = np.clip(best_p + sigma * ctx.rng.standard_normal(ctx.policy_dim), -1.0, 1.0)
        o = ctx.move(cand)
        outs.append(o)
        k = _key(space, goal, o)
        if k < best_k:
            best_p, best_k = cand, k
            sigma = min(1.0, sigma * cfg.es_up)
        else:
            sigma = max(1e-4, sigma * down)
    return outs, False


@dataclass(frozen=True)
class RandomPolicy:
    """Random policy exploration: the chosen goal is ignored."""

    name: str = "random"
    method: str = "random"
    teacher: int | None = None

    def run(self, ctx: EpisodeContext, space: OutcomeSpace, goal: tuple[float, ...], n: int) -> EpisodeResult:
        """``n`` random movements; competence is measured against the chosen goal."""
        return EpisodeResult(tuple(random_policies(ctx, n)), None, space.name, goal, True)


@dataclass(frozen=True)
class Autonomous:
    """Intrinsically motivated goal-directed exploration (SAGG-RIAC)."""

    name: str = "autonomous"
    method: str = "autonomous"
    teacher: int | None = None

    def run(self, ctx: EpisodeContext, space: OutcomeSpace, goal: tuple[float, ...], n: int) -> EpisodeResult:
        """Goal-directed exploration towards the chosen goal."""
        outs, rnd = goal_directed(ctx, space, goal, n)
        return EpisodeResult(tuple(outs), None, space.name, goal, rnd)


@dataclass(frozen=True)
class Mimicry:
    """Mimicry of a teacher: replay the demonstrated policy, then small variations of it."""

    teacher: int
    name: str = ""
    method: str = "mimicry"

    def run(self, ctx: EpisodeContext, space: OutcomeSpace, goal: tuple[float, ...], n: int) -> EpisodeResult:
        """Ask for the demonstration nearest the goal; replay it, then add noise of ``mimicry_noise``."""
        demo = ctx.ask(self.teacher, "mimicry", space, goal)
        base = np.asarray(demo.policy, dtype=np.float64)
        sigma = ctx.config.mimicry_noise * 2.0
        outs = [ctx.move(base)]
        for _ in range(n - 1):
            outs.append(ctx.move(np.clip(base + sigma * ctx.rng.standard_normal(ctx.policy_dim), -1.0, 1.0)))
        return EpisodeResult(tuple(outs), demo, demo.kind, demo.outcome, False)


@dataclass(frozen=True)
class Emulation:
    """Emulation of a teacher: take a random demonstration's outcome as the goal and reach it alone."""

    teacher: int
    name: str = ""
    method: str = "emulation"

    def run(self, ctx: EpisodeContext, space: OutcomeSpace, goal: tuple[float, ...], n: int) -> EpisodeResult:
        """Ask for a random demonstration; goal-directed exploration towards its outcome."""
        demo = ctx.ask(self.teacher, "emulation", space, goal)
        demo_space = ctx.memory.spaces[demo.kind]
        outs, rnd = goal_directed(ctx, demo_space, demo.outcome, n)
        return EpisodeResult(tuple(outs), demo, demo.kind, demo.outcome, rnd)


#: Strategy factories by method; a name is ``method`` or ``method-<teacher>``.
METHODS: dict[str, Callable[[int | None], object]] = {
    "random": lambda t: RandomPolicy(),
    "autonomous": lambda t: Autonomous(),
    "mimicry": lambda t: Mimicry(t, f"mimicry-{t}"),
    "emulation": lambda t: Emulation(t, f"emulation-{t}"),
}
SOCIAL = ("mimicry", "emulation")


def make_strategy(name: str, n_teachers: int):
    """Build a strategy from its name (``autonomous``, ``random``, ``mimicry-2``, ``emulation-3`` ...).

    Raises:
        ValueError: unknown method, a missing or unknown teacher, naming the accepted values.
    """
    method, _, t = name.partition("-")
    if method not in METHODS:
        raise ValueError(f"unknown strategy {name!r}; methods: {', '.join(METHODS)} (social ones take -<teacher>)")
    if method in SOCIAL:
        if not t.isdigit() or not 1 <= int(t) <= n_teachers:
            have = f"1..{n_teachers}" if n_teachers else "none (this environment has no teachers)"
            raise ValueError(f"strategy {name!r} needs a teacher number; teachers: {have}")
        return METHODS[method](int(t))
    if t:
        raise ValueError(f"strategy {method!r} takes no teacher (got {name!r})")
    return METHODS[method](None)


def competence(space_of: Callable[[str], OutcomeSpace], kind: str, goal: tuple[float, ...], outcomes) -> float:
    """``-min`` type-aware distance (fraction of the diagonal) from ``goal`` to the outcomes; -1 if none."""
    space = space_of(kind)
    return -min((normalised_distance(space, goal, o) for o in outcomes), default=1.0)
