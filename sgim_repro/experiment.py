"""One run of an algorithm on a world, read top to bottom (spec §2 main loop, §5 protocol).

``run`` emits every decision, demonstration, movement, competence, interest change, split and evaluation
as a typed event to a sink. It never imports a viewer or a file format.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Literal

import numpy as np

from . import __version__
from .config import MAX_MOVEMENTS, Config, ConfigError, config_hash, option, to_dict
from .env.base import Outcome, OutcomeSpace, normalised_distance
from .env.reach import ReachConfig
from .env.tabletop import TabletopConfig
from .env.teachers import Demonstration as Demo
from .env.world import World, WorldConfig, reach_world, tabletop_world
from .events import (
    Decision,
    Demonstration,
    EpisodeCompetence,
    Evaluation,
    InterestUpdate,
    Movement,
    RegionSplit,
    RunFinished,
    RunStarted,
)
from .learner.config import LearnerConfig
from .learner.core import MetaLevel
from .learner.memory import Memory
from .learner.strategies import competence, make_strategy
from .seeding import generator
from .sinks import Sink

#: The nine algorithms of spec §5: one core, each a strategy set.
ALGORITHMS: dict[str, tuple[str, ...]] = {
    "random": ("random",),
    "sagg-riac": ("autonomous",),
    **{f"mimicry-{n}": (f"mimicry-{n}",) for n in (1, 2, 3)},
    **{f"emulation-{n}": (f"emulation-{n}",) for n in (1, 2, 3)},
    "sgim-acts": ("autonomous", *(f"mimicry-{n}" for n in (1, 2, 3)), *(f"emulation-{n}" for n in (1, 2, 3))),
}


@dataclass(frozen=True)
class RunConfig(Config):
    """Everything that defines a run except its seed (spec §5 protocol)."""

    algorithm: str = option(
        "sgim-acts",
        "Algorithm: " + ", ".join(ALGORITHMS) + ".",
        "paper",
        check=lambda v: v in ALGORITHMS,
        expect="one of " + ", ".join(ALGORITHMS),
    )
    strategies: tuple[str, ...] = option(
        (), "Strategy set overriding the algorithm's (e.g. a new strategy); empty: the algorithm's.", "ours"
    )
    env: Literal["tabletop", "reach"] = option("tabletop", "Environment: the tabletop arm or the reaching arm.", "ours")
    movements: int = option(
        10_000,
        "Movement budget per run (the last episode is cut at the budget).",
        "ours",
        check=lambda v: 1 <= v <= MAX_MOVEMENTS,
        expect=f"between 1 and {MAX_MOVEMENTS:_} (the documented maximum)",
    )
    eval_every: int = option(
        250,
        "Evaluate on the benchmark at every multiple of this many movements (and at 0).",
        "ours",
        check=lambda v: v >= 1,
        expect=">= 1",
    )
    learner: LearnerConfig = field(default_factory=LearnerConfig, metadata={"doc": "The learner.", "tag": "ours"})
    tabletop: TabletopConfig = field(
        default_factory=TabletopConfig, metadata={"doc": "The tabletop arm.", "tag": "ours"}
    )
    reach: ReachConfig = field(default_factory=ReachConfig, metadata={"doc": "The reaching arm.", "tag": "lineage"})
    world: WorldConfig = field(default_factory=WorldConfig, metadata={"doc": "Teachers and benchmark.", "tag": "ours"})

    @property
    def strategy_names(self) -> tuple[str, ...]:
        """The strategies this run uses."""
        return self.strategies or ALGORITHMS[self.algorithm]


def world_id(cfg: RunConfig) -> tuple:
    """What determines the world a config runs in (runs with equal ids share teachers and benchmark)."""
    return (cfg.env, cfg.tabletop, cfg.reach, cfg.world)


def load_world(cfg: RunConfig, progress: Callable[[str], None] | None = None) -> World:
    """The world a config runs in (tabletop: shipped or cached teacher data; reach: computed)."""
    if cfg.env == "tabletop":
        return tabletop_world(cfg.tabletop, cfg.world, progress=progress)
    return reach_world(cfg.reach, cfg.world)


class _Episode:
    """The strategies' view of the run: executes movements within the budget, stores, logs, evaluates."""

    def __init__(self, run: _Run) -> None:
        self._run = run
        self.memory = run.memory
        self.rng = run.rng_learner
        self.config = run.cfg.learner
        self.policy_dim = run.env.policy_dim

    def move(self, policy: np.ndarray) -> Outcome:
        return self._run.move(policy)

    def ask(self, teacher: int, request: str, space: OutcomeSpace, goal: tuple[float, ...]) -> Demo:
        return self._run.ask(teacher, request, space, goal)


class _Run:
    def __init__(self, cfg: RunConfig, seed: int, world: World, sink: Sink) -> None:
        self.cfg, self.seed, self.world, self.sink = cfg, seed, world, sink
        self.env = world.env
        self.rng_learner = generator(seed, "learner")
        self.rng_teachers = generator(seed, "teachers")
        self.rng_env = generator(seed, "environment")
        self.rng_eval = generator(seed, "evaluation")
        self.memory = Memory(self.env.spaces, self.env.policy_dim)
        self.spaces = {s.name: s for s in self.env.spaces}
        self.bench = {k: np.asarray(v, dtype=np.float64) for k, v in world.benchmark.items()}
        self.episode = 0
        self.last_eval: Evaluation | None = None

    # ----- one movement ---------------------------------------------------------------------------
    def move(self, policy: np.ndarray) -> Outcome:
        p = np.asarray(policy, dtype=np.float64)
        o = self.env.execute(p, self.rng_env)
        i = self.memory.add(p, o)
        self.sink.emit(Movement(i, self.episode, tuple(p.tolist()), o.kind, o.value))
        if (i + 1) % self.cfg.eval_every == 0:
            self.evaluate()
        return o

    def ask(self, teacher: int, request: str, space: OutcomeSpace, goal: tuple[float, ...]) -> Demo:
        t = self.world.teacher(teacher)
        rule = self.cfg.learner.mimicry_request if request == "mimicry" else "random"
        if rule == "nearest":
            d = t.nearest_demo(space, goal)
        elif rule == "near":
            d = t.near_demo(space, goal, self.cfg.learner.mimicry_k, self.rng_teachers)
        else:
            d = t.random_demo(self.rng_teachers)
        self.sink.emit(
            Demonstration(self.episode, len(self.memory), teacher, request, d.index, d.kind, d.outcome, d.policy)
        )
        return d

    def evaluate(self) -> None:
        errors = {}
        for kind, pts in self.bench.items():
            space = self.spaces[kind]
            err, ids = self.memory.inverse_errors(space, pts)
            if not self.env.deterministic:  # re-execute the neighbours with the evaluation's own noise
                err = np.asarray(
                    [
                        1.0
                        if i < 0
                        else normalised_distance(
                            space, tuple(pt), self.env.execute(self.memory.policy(int(i)), self.rng_eval)
                        )
                        for pt, i in zip(pts, ids, strict=True)
                    ]
                )
            errors[kind] = float(np.mean(err))
        mean = sum(errors.values()) / len(errors)
        stored = {k: self.memory.count(k) for k in self.spaces}
        self.last_eval = Evaluation(len(self.memory), self.episode, errors, mean, stored)
        self.sink.emit(self.last_eval)


def run(
    cfg: RunConfig,
    seed: int,
    sink: Sink,
    *,
    world: World | None = None,
    progress: Callable[[int, int], None] | None = None,
) -> RunFinished:
    """Run ``cfg`` with ``seed``, emitting every event to ``sink``; return the final summary event.

    Args:
        cfg: the run's configuration.
        seed: the run seed (a non-negative integer): learner, teachers' choices, noise, evaluation.
        sink: receives the events in order.
        world: the world (built from ``cfg`` if not given).
        progress: called after each episode with (movements done, budget).

    Raises:
        ConfigError: a strategy that does not exist or a teacher this world does not have.
    """
    world = world or load_world(cfg)
    n_teachers = len(world.teachers)
    try:
        strategies = [make_strategy(s, n_teachers) for s in cfg.strategy_names]
    except ValueError as exc:
        raise ConfigError(f"RunConfig: {exc}") from None
    names = tuple(s.name for s in strategies)
    r = _Run(cfg, seed, world, sink)
    meta = MetaLevel(cfg.learner, r.env.spaces, names)
    ctx = _Episode(r)
    sink.emit(
        RunStarted(
            cfg.algorithm, seed, names, to_dict(cfg), config_hash(cfg), world.config_hash, world.data_hash, __version__
        )
    )
    r.evaluate()  # at 0 movements

    while len(r.memory) < cfg.movements:
        # 1. the meta level chooses what to aim at and how
        choice = meta.choose(r.rng_learner)
        strategy = strategies[choice.strategy]
        sink.emit(
            Decision(
                r.episode,
                len(r.memory),
                choice.mode,
                choice.region,
                strategy.name,
                strategy.method,
                strategy.teacher,
                choice.kind,
                choice.goal,
            )
        )
        # 2. the policy level executes the strategy, within the budget
        n = min(cfg.learner.episode_movements, cfg.movements - len(r.memory))
        result = strategy.run(ctx, r.spaces[choice.kind], choice.goal, n)
        # 3. the outcome level measures competence and credits it; interest and regions follow
        comp = competence(r.spaces.__getitem__, result.credit_kind, result.credit_goal, result.outcomes)
        region, split = meta.credit(
            result.credit_kind,
            result.credit_goal,
            choice.strategy,
            comp,
            r.episode,
            r.rng_learner,
            random=result.explored_randomly,
        )
        sink.emit(
            EpisodeCompetence(
                r.episode,
                len(r.memory),
                strategy.name,
                region.id,
                result.credit_kind,
                result.credit_goal,
                comp,
                len(result.outcomes),
                result.explored_randomly,
            )
        )
        if split is None:
            h = region.history[strategy.name]
            sink.emit(InterestUpdate(r.episode, region.id, strategy.name, meta.interest(region, strategy.name), len(h)))
        else:
            left, right = meta.tree.by_id(split.left), meta.tree.by_id(split.right)
            sink.emit(
                RegionSplit(
                    r.episode,
                    split.parent,
                    split.kind,
                    split.dim,
                    split.value,
                    split.left,
                    split.right,
                    left.low,
                    left.high,
                    right.low,
                    right.high,
                    split.score,
                )
            )
            for child in (left, right):
                for s in names:
                    sink.emit(InterestUpdate(r.episode, child.id, s, meta.interest(child, s), len(child.history[s])))
        r.episode += 1
        if progress is not None:
            progress(len(r.memory), cfg.movements)

    if r.last_eval is None or r.last_eval.movement != len(r.memory):
        r.evaluate()
    final = RunFinished(len(r.memory), r.episode, r.last_eval.errors, r.last_eval.mean_error)
    sink.emit(final)
    return final
