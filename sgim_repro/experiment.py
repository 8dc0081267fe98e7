"""One run of an algorithm on a world, read top to bottom (spec §2 main loop, §5 protocol).

``run`` emits every decision, demonstration, movement, competence, interest change, split and evaluation
as a typed event to a sink. It never imports a viewer or a file format.
"""

from __future__ import annotations

import dataclasses
import math
import numbers
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from . import __version__
from .config import MAX_MOVEMENTS, Config, ConfigError, config_hash, option, to_dict
from .env.base import Outcome, OutcomeSpace, Request, normalised_distance, rest_distance
from .env.factory import ENV_EXPECT, EnvError, is_builtin, is_env_spec
from .env.provenance import provenance
from .env.reach import ReachConfig
from .env.tabletop import TabletopConfig
from .env.teachers import Demo
from .env.world import World, WorldConfig, factory_world, reach_world, tabletop_world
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
    TeachAnswer,
    TeachPreview,
    TeachRequest,
)
from .learner import algorithms
from .learner.config import LearnerConfig
from .learner.core import MetaLevel
from .learner.memory import Memory
from .learner.strategies import competence, make_strategy
from .seeding import generator
from .sinks import Sink
from .teach.person import PersonRequest

#: The nine algorithms of spec §5 in the tabletop world (three teachers): one core, each a strategy set. Every
#: algorithm is declared once, in :mod:`sgim_repro.learner.algorithms`; these names are read from there.
ALGORITHMS: dict[str, tuple[str, ...]] = algorithms.paper_algorithms()
#: Algorithms beyond the paper's nine (not part of its claims; drawn only when asked for by name): name -> doc.
EXTRA_ALGORITHMS: dict[str, str] = algorithms.extra_algorithms()
ALGORITHM_EXPECT = algorithms.expectation()
algorithm_order = algorithms.order
is_algorithm = algorithms.is_algorithm


def algorithm_strategies(name: str, n_teachers: int) -> tuple[str, ...]:
    """The strategy set of algorithm ``name`` in a world with ``n_teachers`` teachers (its declaration's).

    ``mimicry-N`` / ``emulation-N`` use teacher N; ``sgim-acts`` uses autonomous exploration and mimicry and
    emulation of every teacher; ``sgim-d`` is its own strategy (see :mod:`sgim_repro.learner.algorithms.sgim_d`).

    Raises:
        ConfigError: an unknown algorithm, or a social one this world's teachers cannot serve.
    """
    return algorithms.strategies_of(name, n_teachers)


def _algorithm_doc() -> str:
    families = [s.pattern for s in algorithms.REGISTRY.values() if s.per_teacher]
    return (
        "Algorithm: "
        + ", ".join(ALGORITHMS)
        + " (the paper's nine), or "
        + ", ".join(EXTRA_ALGORITHMS)
        + f"; {' and '.join(families)} for any teacher n of the world."
    )


@dataclass(frozen=True)
class RunConfig(Config):
    """Everything that defines a run except its seed (spec §5 protocol)."""

    algorithm: str = option(
        "sgim-acts",
        _algorithm_doc(),
        "paper",
        check=is_algorithm,
        expect=ALGORITHM_EXPECT,
    )
    strategies: tuple[str, ...] = option(
        (), "Strategy set overriding the algorithm's (e.g. a new strategy); empty: the algorithm's.", "ours"
    )
    env: str = option(
        "tabletop",
        "Environment: tabletop (the paper's arm), reach (the reaching arm), or an import path MODULE:FACTORY "
        "whose factory returns an Environment (docs/extending.md).",
        "ours",
        check=is_env_spec,
        expect=ENV_EXPECT,
    )
    env_options: tuple[tuple[str, Any], ...] = option(
        (),
        "Keyword arguments for an import-path environment's factory (a TOML table, e.g. --set "
        "'env_options={links=2}'); must be empty for the built-in ones.",
        "ours",
        sparse=True,
    )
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
    empty_subspace: Literal["diagonal", "rest"] = option(
        "diagonal",
        "Evaluation while no movement of a benchmark point's type is stored: diagonal, its error is 1 (the whole "
        "diagonal); rest, the nearest stored movement of any type by rest position, its error the rest-position "
        "distance (both types are rest positions in the same polar coordinates). The paper does not say; claim 3's "
        "'almost flat' cells depend on it (docs/claims.md). Evaluation touches no learner state: the movements are "
        "the same under either rule.",
        "ours",
        sparse=True,
    )
    person: Literal["none", "only", "beside"] = option(
        "none",
        "A person as a teacher (sgim-repro teach, docs/teach.md): none; only, the person is the world's one teacher "
        "(teacher 1); beside, the person is one more teacher after the world's own (teacher 4 in the tabletop). A "
        "run with a person is made by `sgim-repro teach` and replayed from its record by `verify`.",
        "ours",
        sparse=True,
    )
    learner: LearnerConfig = field(default_factory=LearnerConfig, metadata={"doc": "The learner.", "tag": "ours"})
    tabletop: TabletopConfig = field(
        default_factory=TabletopConfig, metadata={"doc": "The tabletop arm.", "tag": "ours"}
    )
    reach: ReachConfig = field(default_factory=ReachConfig, metadata={"doc": "The reaching arm.", "tag": "lineage"})
    world: WorldConfig = field(default_factory=WorldConfig, metadata={"doc": "Teachers and benchmark.", "tag": "ours"})

    def __post_init__(self) -> None:
        super().__post_init__()
        if self.env_options and is_builtin(self.env):
            raise ConfigError(
                f"RunConfig.env_options = {dict(self.env_options)!r}: the built-in environment {self.env!r} takes "
                "its settings from its own section ([tabletop] or [reach]); env_options is for import paths"
            )
        names = [k for k, _ in self.env_options]
        if any(not isinstance(k, str) or not k.isidentifier() for k in names) or len(set(names)) != len(names):
            raise ConfigError(f"RunConfig.env_options: keys must be distinct Python identifiers, got {names!r}")

    def strategy_names(self, n_teachers: int = 3) -> tuple[str, ...]:
        """The strategies this run uses in a world with ``n_teachers`` teachers."""
        return self.strategies or algorithm_strategies(self.algorithm, n_teachers)


def with_person(world: World, cfg: RunConfig, person: Any) -> World:
    """``world`` with ``person`` (a :class:`~sgim_repro.teach.person.PersonTeacher`) among its teachers as
    ``cfg.person`` says: the only one, or one more after the world's own.

    Raises:
        ConfigError: ``cfg.person`` is ``none``.
    """
    if cfg.person == "none":
        raise ConfigError("RunConfig.person = 'none': set it to 'only' or 'beside' for a run with a person")
    teachers = (person,) if cfg.person == "only" else (*world.teachers, person)
    return dataclasses.replace(world, teachers=teachers)


def world_id(cfg: RunConfig) -> tuple:
    """What determines the world a config runs in (runs with equal ids share teachers and benchmark)."""
    if is_builtin(cfg.env):
        return (cfg.env, cfg.tabletop, cfg.reach, cfg.world)
    return (cfg.env, cfg.env_options, cfg.world)


def load_world(cfg: RunConfig, progress: Callable[[str], None] | None = None) -> World:
    """The world a config runs in (tabletop: shipped or cached teacher data; reach: computed; an import
    path: built by its factory, see :mod:`sgim_repro.env.factory`).

    Raises:
        ConfigError: an import-path environment that cannot be imported, built, or is not an Environment.
    """
    if cfg.env == "tabletop":
        return tabletop_world(cfg.tabletop, cfg.world, progress=progress)
    if cfg.env == "reach":
        return reach_world(cfg.reach, cfg.world)
    try:
        return factory_world(cfg.env, dict(cfg.env_options), cfg.world)
    except EnvError as exc:
        raise ConfigError(f"RunConfig.env: {exc}") from None


class WorldError(ValueError):
    """The environment failed or broke its contract mid-run (raised, exited, or returned an outcome it did not
    declare); the run stops there and its record keeps every event before it, flagged with this cause."""


def _outcome_problem(o, spaces: dict[str, OutcomeSpace]) -> str:
    """What is wrong with an environment's return value (empty when it is a declared, finite Outcome)."""
    if not isinstance(o, Outcome):
        return f"{type(o).__name__}, not an Outcome"
    space = spaces.get(o.kind)
    if space is None:
        return f"an outcome of type {o.kind!r}, which it does not declare (its types: {', '.join(spaces)})"
    v = o.value
    if not isinstance(v, (tuple, list)) or len(v) != space.dim:
        return f"a {o.kind} outcome {v!r}: expected {space.dim} numbers"
    if not all(isinstance(x, numbers.Real) and not isinstance(x, bool) and math.isfinite(x) for x in v):
        return f"a {o.kind} outcome with a non-finite or non-numeric value {tuple(v)!r}"
    return ""


class _RunContext:
    """The strategies' view of the run (an :class:`~sgim_repro.learner.strategies.EpisodeContext`), one for the
    whole run and handed to every episode: executes movements within the budget, stores, logs, evaluates."""

    def __init__(self, run: _Run) -> None:
        self._run = run
        self.memory = run.memory
        self.rng = run.rng_learner
        self.config = run.cfg.learner
        self.policy_dim = run.env.policy_dim
        self.n_teachers = len(run.world.teachers)
        self.move = run.move  # EpisodeContext.move and .ask are the run's own methods (one signature each)
        self.ask = run.ask

    @property
    def episode(self) -> int:
        return self._run.episode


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
        self.person_requests = 0
        self.person_times: list[float] = []  # the person's response times, in order
        self.last_eval: Evaluation | None = None

    # ----- one movement ---------------------------------------------------------------------------
    def execute(self, policy: np.ndarray, rng) -> Outcome:
        """The environment's outcome for ``policy``, checked against what it declared (:class:`WorldError`
        otherwise, naming the world and the movement): nothing it returns reaches the record unchecked."""
        i = len(self.memory)
        try:
            o = self.env.execute(policy, rng)
        except (KeyboardInterrupt, WorldError):
            raise
        except SystemExit as exc:
            raise WorldError(f"{self.cfg.env}: execute called sys.exit({exc.code!r}) at movement {i}") from None
        except Exception as exc:
            raise WorldError(f"{self.cfg.env}: execute raised {type(exc).__name__} at movement {i}: {exc}") from exc
        problem = _outcome_problem(o, self.spaces)
        if problem:
            raise WorldError(f"{self.cfg.env}: execute returned {problem} at movement {i}")
        return o

    def move(self, policy: np.ndarray) -> Outcome:
        p = np.asarray(policy, dtype=np.float64)
        o = self.execute(p, self.rng_env)
        i = self.memory.add(p, o)
        self.sink.emit(Movement(index=i, episode=self.episode, policy=tuple(p.tolist()), kind=o.kind, value=o.value))
        if (i + 1) % self.cfg.eval_every == 0:
            self.evaluate()
        return o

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
        t = self.world.teacher(teacher)
        if rule is None:
            rule = self.cfg.learner.mimicry_request if request == "mimicry" else "random"
        if getattr(t, "person", False):
            d = self._ask_person(t, teacher, request, space, goal)
            if d is None:
                return None
        else:
            d = t.answer(Request(request, space, goal, rule, self.cfg.learner.mimicry_k, turn), self.rng_teachers)
        policy = tuple(float(x) for x in d.policy)
        if len(policy) != self.env.policy_dim or d.kind not in self.spaces:
            raise ValueError(
                f"teacher {teacher} ({getattr(t, 'name', '?')}) answered a policy of {len(policy)} numbers of type "
                f"{d.kind!r}; this environment takes {self.env.policy_dim} and has types {', '.join(self.spaces)}"
            )
        self.sink.emit(
            Demonstration(
                episode=self.episode,
                movements_before=len(self.memory),
                teacher=teacher,
                request=request,
                index=d.index,
                kind=d.kind,
                outcome=tuple(d.outcome),
                policy=policy,
            )
        )
        return d

    def _ask_person(self, t, teacher: int, request: str, space: OutcomeSpace, goal: tuple[float, ...]) -> Demo | None:
        """A request to a person (:mod:`sgim_repro.teach.person`): the request, the person's previews and answer as
        events; the demonstration (:meth:`ask` checks and logs it as any teacher's), or None for a skip or no
        answer (the strategy goes on without one)."""
        req = PersonRequest(
            self.person_requests, self.episode, len(self.memory), teacher, request, space.name, tuple(goal)
        )
        self.person_requests += 1
        self.sink.emit(
            TeachRequest(
                request_id=req.request_id,
                episode=req.episode,
                movements_before=req.movements_before,
                teacher=teacher,
                request=request,
                kind=req.kind,
                goal=req.goal,
            )
        )
        a = t.ask(req)
        self.person_times.append(a.response_time)
        for pv in a.previews:
            self.sink.emit(
                TeachPreview(
                    request_id=req.request_id, policy=pv.policy, kind=pv.kind, value=pv.value, seconds=pv.seconds
                )
            )
        self.sink.emit(
            TeachAnswer(
                request_id=req.request_id,
                answer=a.answer,
                policy=a.policy,
                kind=a.kind,
                outcome=a.outcome,
                response_time=a.response_time,
            )
        )
        return Demo(req.request_id, a.policy, a.kind, a.outcome) if a.answer == "demonstration" else None

    def _executed_error(self, space: OutcomeSpace, point, i: int, by_rest: bool) -> float:
        """Error at a benchmark point when movement ``i`` is executed again (a noisy world): type-aware, or the
        rest-position distance (``by_rest``: an empty subspace under the ``rest`` rule); 1.0 when ``i`` < 0."""
        if i < 0:
            return 1.0
        o = self.execute(self.memory.policy(i), self.rng_eval)
        return rest_distance(space, tuple(point), o.value) if by_rest else normalised_distance(space, tuple(point), o)

    def evaluate(self) -> None:
        errors = {}
        for kind, pts in self.bench.items():
            space = self.spaces[kind]
            empty = self.cfg.empty_subspace
            err, ids = self.memory.inverse_errors(space, pts, empty)
            if not self.env.deterministic:  # re-execute the neighbours with the evaluation's own noise
                by_rest = empty == "rest" and self.memory.count(kind) == 0
                err = np.asarray(
                    [self._executed_error(space, pt, int(i), by_rest) for pt, i in zip(pts, ids, strict=True)]
                )
            errors[kind] = float(np.mean(err))
        mean = sum(errors.values()) / len(errors)
        stored = {k: self.memory.count(k) for k in self.spaces}
        self.last_eval = Evaluation(
            movements_after=len(self.memory), episode=self.episode, errors=errors, mean_error=mean, stored=stored
        )
        self.sink.emit(self.last_eval)


def check_runnable(cfg: RunConfig, world: World) -> list:
    """The strategies ``cfg`` runs with in ``world``, built (so a run can be refused before it starts).

    Raises:
        ConfigError: an unknown strategy, a teacher this world does not have, or a social algorithm or
            strategy in a world without teachers.
    """
    n_teachers = len(world.teachers)
    has_person = any(getattr(t, "person", False) for t in world.teachers)
    if (cfg.person != "none") != has_person:
        raise ConfigError(
            f"RunConfig.person = {cfg.person!r}, but this world "
            + ("has a person teacher" if has_person else "has no person teacher")
            + ": a run with a person is made by `sgim-repro teach` and replayed by `verify` (docs/teach.md)"
        )
    try:
        return [make_strategy(s, n_teachers) for s in cfg.strategy_names(n_teachers)]
    except ConfigError:
        raise
    except ValueError as exc:
        raise ConfigError(f"RunConfig: {exc}") from None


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
        sink: receives the events in order (and, for an import-path environment, its provenance through an
            optional ``annotate(name, fields)`` method: the MCAP archive's ``environment`` metadata).
        world: the world (built from ``cfg`` if not given).
        progress: called after each episode with (movements done, budget).

    Raises:
        ConfigError: a strategy that does not exist, or a teacher this world does not have.
    """
    world = world or load_world(cfg)
    strategies = check_runnable(cfg, world)
    names = tuple(s.name for s in strategies)
    r = _Run(cfg, seed, world, sink)
    meta = MetaLevel(cfg.learner, r.env.spaces, names)
    ctx = _RunContext(r)
    if not is_builtin(cfg.env) and hasattr(sink, "annotate"):
        sink.annotate("environment", provenance(cfg.env, dict(cfg.env_options), world.env))
    sink.emit(
        RunStarted(
            algorithm=cfg.algorithm,
            seed=seed,
            strategies=names,
            config=to_dict(cfg),
            config_hash=config_hash(cfg),
            world_key=world.config_hash,
            world_data_hash=world.data_hash,
            package_version=__version__,
        )
    )
    r.evaluate()  # at 0 movements

    priced = 0  # the person's answers the strategies' costs account for (learner.person_time_cost)
    while len(r.memory) < cfg.movements:
        # 1. the meta level chooses what to aim at and how
        choice = meta.choose(r.rng_learner)
        strategy = strategies[choice.strategy]
        sink.emit(
            Decision(
                episode=r.episode,
                movements_before=len(r.memory),
                mode=choice.mode,
                region=choice.region,
                strategy=strategy.name,
                method=strategy.method,
                teacher=strategy.teacher,
                kind=choice.kind,
                goal=choice.goal,
            )
        )
        # 2. the policy level executes the strategy, within the budget
        n = min(cfg.learner.episode_movements, cfg.movements - len(r.memory))
        result = strategy.run(ctx, r.spaces[choice.kind], choice.goal, n)
        if cfg.learner.person_time_cost and len(r.person_times) != priced:
            priced = len(r.person_times)
            price_person(meta, strategies, world, cfg.learner, r.person_times)
        # 3. the outcome level measures competence and credits it to the region holding the credited goal
        comp = competence(r.spaces.__getitem__, result.credit_kind, result.credit_goal, result.outcomes)
        region = meta.credit(
            result.credit_kind, result.credit_goal, choice.strategy, comp, r.episode, random=result.explored_randomly
        )
        sink.emit(
            EpisodeCompetence(
                episode=r.episode,
                movements_after=len(r.memory),
                strategy=strategy.name,
                region=region.id,
                kind=result.credit_kind,
                goal=result.credit_goal,
                competence=comp,
                movements=len(result.outcomes),
                explored_randomly=result.explored_randomly,
            )
        )
        # 4. a region holding too many goals splits in two; interest follows
        split = meta.split_if_full(region, r.rng_learner)
        if split is None:
            emit_interest(sink, meta, r.episode, region, (strategy.name,))
        else:
            emit_split(sink, meta, r.episode, split, names)
        r.episode += 1
        if progress is not None:
            progress(len(r.memory), cfg.movements)

    if r.last_eval is None or r.last_eval.movements_after != len(r.memory):
        r.evaluate()
    final = RunFinished(
        movements=len(r.memory),
        episodes=r.episode,
        final_errors=r.last_eval.errors,
        final_mean_error=r.last_eval.mean_error,
    )
    sink.emit(final)
    return final


def price_person(meta: MetaLevel, strategies: list, world: World, learner: LearnerConfig, times: list[float]) -> None:
    """The cost of every strategy that asks the person: its ``strategy_cost`` x (1 + ``person_time_cost`` x the
    person's mean response time so far, in minutes)."""
    factor = 1.0 + learner.person_time_cost * (sum(times) / len(times)) / 60.0
    for si, s in enumerate(strategies):
        if s.teacher is not None and getattr(world.teacher(s.teacher), "person", False):
            meta.costs[si] = learner.cost(s.name) * factor
    meta.refresh_weights()


def emit_interest(sink: Sink, meta: MetaLevel, episode: int, region, strategies: tuple[str, ...]) -> None:
    """The interest of ``region`` for each of ``strategies``, after an episode credited it."""
    for s in strategies:
        sink.emit(
            InterestUpdate(
                episode=episode,
                region=region.id,
                strategy=s,
                interest=meta.interest(region, s),
                n_episodes=len(region.history[s]),
            )
        )


def emit_split(sink: Sink, meta: MetaLevel, episode: int, split, names: tuple[str, ...]) -> None:
    """A region split: the cut, then the interest of both children for every strategy."""
    left, right = meta.tree.by_id(split.left), meta.tree.by_id(split.right)
    sink.emit(
        RegionSplit(
            episode=episode,
            parent=split.parent,
            kind=split.kind,
            dim=split.dim,
            value=split.value,
            left=split.left,
            right=split.right,
            left_low=left.low,
            left_high=left.high,
            right_low=right.low,
            right_high=right.high,
            score=split.score,
        )
    )
    for child in (left, right):
        emit_interest(sink, meta, episode, child, names)
