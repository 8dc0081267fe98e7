"""The policy level: how an episode's movements are produced (spec §2).

A strategy implements :class:`Strategy`: a ``name``, a ``method``, an optional ``teacher`` and ``run(ctx,
space, goal, n)``, which executes ``n`` movements through ``ctx`` and returns an :class:`EpisodeResult`.
Add a strategy with :func:`register_strategy` (social or not, by its own declaration); the loop does not
change. docs/extending.md walks through one.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Protocol

import numpy as np

from ..env.base import Outcome, OutcomeSpace, normalised_distance, rest_distance
from ..env.teachers import Demo
from .memory import Memory

if TYPE_CHECKING:  # not at run time: LearnerConfig is built from the algorithms, whose strategies import this
    from .config import LearnerConfig


class EpisodeContext(Protocol):
    """What a strategy may use: execute movements, read memory, ask teachers, draw random numbers.

    Attributes:
        memory: every movement so far (policies and outcomes).
        rng: the run's ``learner`` generator (the only randomness a strategy may use).
        config: the learner's parameters.
        policy_dim: the environment's policy dimension.
        episode: the index of the current episode (0-based).
        n_teachers: how many teachers the world has (teacher numbers are 1..n_teachers).
    """

    memory: Memory
    rng: np.random.Generator
    config: LearnerConfig
    policy_dim: int
    episode: int
    n_teachers: int

    def move(self, policy: np.ndarray) -> Outcome:
        """Execute one movement (stored, counted, logged)."""
        ...

    def ask(
        self,
        teacher: int,
        request: str,
        space: OutcomeSpace,
        goal: tuple[float, ...],
        *,
        rule: str | None = None,
        turn: int = 0,
    ) -> Demo | None:
        """Ask teacher ``teacher`` for a demonstration (logged as a ``demonstration`` event); None when the teacher
        gives none (a person who skips or does not answer in time: :mod:`sgim_repro.teach.person`).

        ``request``: ``"mimicry"`` (answered by ``config.mimicry_request``: nearest the goal by default),
        ``"emulation"`` (a random one) or ``"teacher"`` (the teacher's choice, by ``rule``: ``random`` or
        ``cycle``, the ``turn``-th of its set). ``rule`` overrides the request's default rule.
        """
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


def without_demonstration(ctx: EpisodeContext, space: OutcomeSpace, goal: tuple[float, ...], n: int) -> EpisodeResult:
    """A social episode whose teacher gave no demonstration (a person who skipped, or did not answer in time):
    goal-directed exploration towards the chosen goal, credited to the strategy that asked (docs/teach.md)."""
    outs, rnd = goal_directed(ctx, space, goal, n)
    return EpisodeResult(tuple(outs), None, space.name, goal, rnd)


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
        if demo is None:
            return without_demonstration(ctx, space, goal, n)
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
        if demo is None:
            return without_demonstration(ctx, space, goal, n)
        demo_space = ctx.memory.spaces[demo.kind]
        outs, rnd = goal_directed(ctx, demo_space, demo.outcome, n)
        return EpisodeResult(tuple(outs), demo, demo.kind, demo.outcome, rnd)


class Strategy(Protocol):
    """How an episode's movements are produced (the policy level).

    Attributes:
        name: the strategy's name in the run (logged with every decision), e.g. ``mimicry-2``.
        method: the family it belongs to (``random``, ``autonomous``, ``mimicry``, ``emulation``, or a
            registered one), logged with every decision.
        teacher: the teacher it asks (1-based), or None.
    """

    name: str
    method: str
    teacher: int | None

    def run(self, ctx: EpisodeContext, space: OutcomeSpace, goal: tuple[float, ...], n: int) -> EpisodeResult:
        """Execute ``n`` movements through ``ctx`` for ``goal`` (in ``space``'s units) and say what happened."""
        ...


@dataclass(frozen=True)
class Registration:
    """A registered strategy.

    Attributes:
        factory: builds the strategy; called with the teacher number (``per_teacher``) or None.
        social: it asks teachers, so it is refused in a world without teachers.
        per_teacher: its names are ``<name>-<n>``, one per teacher ``n`` (``mimicry-2``).
        doc: one line for listings.
    """

    factory: Callable[[int | None], Strategy]
    social: bool
    per_teacher: bool
    doc: str


#: Strategies by name (a ``per_teacher`` one is used as ``<name>-<n>``). Add yours with :func:`register_strategy`.
STRATEGIES: dict[str, Registration] = {}


def register_strategy(
    name: str,
    factory: Callable[[int | None], Strategy],
    *,
    social: bool = False,
    per_teacher: bool | None = None,
    doc: str = "",
    replace: bool = False,
) -> None:
    """Register a strategy under ``name`` (any text without spaces; hyphens are fine).

    Args:
        name: the name runs use in ``RunConfig.strategies`` (``<name>-<n>`` if ``per_teacher``).
        factory: ``factory(teacher)`` returns an object implementing :class:`Strategy`; ``teacher`` is the
            teacher number for a ``per_teacher`` strategy, else None.
        social: the strategy asks teachers (``ctx.ask``); a world without teachers refuses it.
        per_teacher: one strategy per teacher, named ``<name>-<n>``; default: ``social``.
        doc: one line describing it.
        replace: allow replacing an existing registration.

    Raises:
        ValueError: an empty name, a name with whitespace, or a name taken (without ``replace``).
    """
    if not name or any(c.isspace() for c in name):
        raise ValueError(f"strategy name {name!r}: expected a non-empty name without spaces")
    if name in STRATEGIES and not replace:
        raise ValueError(f"strategy {name!r} is already registered (pass replace=True to replace it)")
    STRATEGIES[name] = Registration(factory, social, social if per_teacher is None else per_teacher, doc)


register_strategy("random", lambda t: RandomPolicy(), doc="uniformly random policies (the goal is ignored)")
register_strategy("autonomous", lambda t: Autonomous(), doc="SAGG-RIAC's goal-directed exploration")
register_strategy("mimicry", lambda t: Mimicry(t, f"mimicry-{t}"), social=True, doc="replay a teacher's movement")
register_strategy(
    "emulation", lambda t: Emulation(t, f"emulation-{t}"), social=True, doc="reach a teacher's demonstrated outcome"
)


def parse_strategy(name: str) -> tuple[str, int | None]:
    """Split a strategy name into its registered name and teacher number (``mimicry-2`` -> ``mimicry``, 2).

    A registered name is taken whole (so ``my-strategy`` may contain hyphens); otherwise a trailing
    ``-<n>`` names the teacher of a ``per_teacher`` strategy.

    Raises:
        ValueError: an unknown name, naming the registered ones.
    """
    if name in STRATEGIES:
        return name, None
    base, sep, t = name.rpartition("-")
    if sep and t.isdigit() and base in STRATEGIES:
        return base, int(t)
    known = ", ".join(f"{k}-<teacher>" if r.per_teacher else k for k, r in STRATEGIES.items())
    raise ValueError(f"unknown strategy {name!r}; registered: {known}")


def make_strategy(name: str, n_teachers: int) -> Strategy:
    """Build a strategy from its name (``autonomous``, ``random``, ``mimicry-2``, ``emulation-3`` ...).

    Raises:
        ValueError: unknown name, a missing or unknown teacher, a social strategy in a world without
            teachers, naming the accepted values.
    """
    base, t = parse_strategy(name)
    reg = STRATEGIES[base]
    have = f"1..{n_teachers}" if n_teachers else "none (this environment has no teachers)"
    if reg.per_teacher:
        if t is None or not 1 <= t <= n_teachers:
            raise ValueError(f"strategy {name!r} needs a teacher number; teachers: {have}")
    elif t is not None:
        raise ValueError(f"strategy {base!r} takes no teacher (got {name!r})")
    if reg.social and n_teachers == 0:
        raise ValueError(f"strategy {name!r} asks teachers; teachers: {have}")
    strategy = reg.factory(t)
    missing = [a for a in ("name", "method", "teacher", "run") if not hasattr(strategy, a)]
    if missing:
        raise ValueError(f"strategy {name!r}: its factory returned an object without {', '.join(missing)}")
    return strategy


def competence(space_of: Callable[[str], OutcomeSpace], kind: str, goal: tuple[float, ...], outcomes) -> float:
    """``-min`` type-aware distance (fraction of the diagonal) from ``goal`` to the outcomes; -1 if none."""
    space = space_of(kind)
    return -min((normalised_distance(space, goal, o) for o in outcomes), default=1.0)
