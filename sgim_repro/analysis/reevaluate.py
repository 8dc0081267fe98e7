"""Evaluations computed again from a run's stored movements: under another empty-subspace rule, on another
benchmark (a part of it, or another world's), or point by point.

Evaluation touches no learner state (spec §5), so a run's movements are the same whatever the evaluation;
in a deterministic world the nearest-neighbour inverse model's error at a point is the distance to the
nearest stored outcome, so the stored movements decide every evaluation exactly. :func:`reevaluate` replays
them into the learner's own :class:`~sgim_repro.learner.memory.Memory` and asks it at the run's evaluation
movements: under the run's own rule and benchmark it gives the recorded ``evaluations`` table bit for bit
(tested). A noisy world's evaluation executes movements again with the evaluation's generator, so it cannot
be recomputed this way (refused).
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping

import numpy as np
import polars as pl

from ..env.base import Outcome
from ..learner.memory import Memory

#: The rules of ``RunConfig.empty_subspace``.
EMPTY_RULES = ("diagonal", "rest")


class ReevaluationError(ValueError):
    """A re-evaluation that cannot be done (a noisy world, a table or benchmark subspace missing)."""


def _spaces(env) -> dict:
    return {s.name: s for s in env.spaces}


def reevaluate(
    tables: Mapping[str, pl.DataFrame],
    env,
    benchmark: Mapping[str, Iterable[Iterable[float]]],
    *,
    rule: str = "diagonal",
    points: bool = False,
    at: str = "all",
) -> pl.DataFrame:
    """The evaluations of the runs in ``tables``, computed again from their stored movements.

    Args:
        tables: the runs' tables; needs ``movements`` and ``evaluations`` (whose movement numbers are the
            ones evaluated again, per run).
        env: the runs' environment (its subspaces normalise distances); must be deterministic.
        benchmark: per outcome type, the points (subspace units): the world's, a part of it, or another's.
        rule: the empty-subspace rule (:data:`EMPTY_RULES`, ``RunConfig.empty_subspace``).
        points: return one row per benchmark point instead of the means (no ``mean`` kind then), with columns
            ``point`` (its index in the benchmark), ``nearest`` (the movement index the inverse model used, -1
            where none) and ``stored`` (distinct outcomes of the point's type stored then).
        at: ``all`` the run's evaluation movements, or ``final`` its last one only.

    Returns:
        The ``evaluations`` table's columns (run, algorithm, seed, movement, episode, kind, error), the kind
        ``mean`` being the mean over the benchmark's kinds; sorted by run, movement and kind as built.

    Raises:
        ReevaluationError: a noisy environment, an unknown rule, a benchmark type the environment lacks, or
            a missing table.
    """
    if not getattr(env, "deterministic", False):
        raise ReevaluationError(
            "a noisy world's evaluation executes movements again with the evaluation's own generator: it cannot "
            "be recomputed from stored movements"
        )
    if rule not in EMPTY_RULES:
        raise ReevaluationError(f"empty-subspace rule {rule!r}: expected one of {', '.join(EMPTY_RULES)}")
    for name in ("movements", "evaluations"):
        if name not in tables:
            raise ReevaluationError(f"re-evaluation needs the {name!r} table")
    spaces = _spaces(env)
    bench = {k: np.asarray(list(v), dtype=np.float64) for k, v in benchmark.items()}
    missing = sorted(set(bench) - set(spaces))
    if missing:
        raise ReevaluationError(f"benchmark types {missing} are not subspaces of this environment ({sorted(spaces)})")
    evs = tables["evaluations"].filter(pl.col("kind") != "mean").select("run", "movement", "episode").unique()
    moves = tables["movements"].sort("run", "index")
    rows: list[dict] = []
    for (run,), mv in moves.group_by("run", maintain_order=True):
        when = evs.filter(pl.col("run") == run).sort("movement")
        if at == "final":
            when = when.tail(1)
        key = {"run": run, "algorithm": mv["algorithm"][0], "seed": int(mv["seed"][0])}
        rows += _replay(mv, when, env, spaces, bench, rule, points, key)
    return pl.DataFrame(rows, schema=_schema(points))


def _schema(points: bool) -> dict:
    schema = {
        "run": pl.String,
        "algorithm": pl.String,
        "seed": pl.Int64,
        "movement": pl.Int64,
        "episode": pl.Int64,
        "kind": pl.String,
        "error": pl.Float64,
    }
    if points:
        schema |= {"point": pl.Int64, "nearest": pl.Int64, "stored": pl.Int64}
    return schema


def _replay(mv: pl.DataFrame, when: pl.DataFrame, env, spaces, bench, rule, points, key) -> list[dict]:
    """One run: its movements added to a fresh memory in order, the benchmark asked at each evaluation."""
    memory = Memory(env.spaces, env.policy_dim)
    policies = mv["policy"].to_list()
    kinds = mv["kind"].to_list()
    values = mv["value"].to_list()
    out: list[dict] = []
    done = 0
    for movement, episode in zip(when["movement"].to_list(), when["episode"].to_list(), strict=True):
        for i in range(done, movement):
            memory.add(np.asarray(policies[i], dtype=np.float64), Outcome(kinds[i], tuple(values[i])))
        done = max(done, movement)
        errors = {}
        for kind, pts in bench.items():
            err, ids = memory.inverse_errors(spaces[kind], pts, rule)
            if points:
                stored = memory.count(kind)
                out += [
                    {
                        **key,
                        "movement": movement,
                        "episode": episode,
                        "kind": kind,
                        "error": float(e),
                        "point": j,
                        "nearest": int(n),
                        "stored": stored,
                    }
                    for j, (e, n) in enumerate(zip(err, ids, strict=True))
                ]
            else:
                errors[kind] = float(np.mean(err))
        if not points:
            for kind, e in errors.items():
                out.append({**key, "movement": movement, "episode": episode, "kind": kind, "error": e})
            out.append(
                {
                    **key,
                    "movement": movement,
                    "episode": episode,
                    "kind": "mean",
                    "error": sum(errors.values()) / len(errors),
                }
            )
    return out


def benchmark_part(
    benchmark: Mapping[str, Iterable[Iterable[float]]], env, kind: str, dim: int, low: float, high: float
) -> dict[str, list[tuple[float, ...]]]:
    """The benchmark with subspace ``kind`` cut to its points whose normalised coordinate ``dim`` lies in
    [``low``, ``high``) (``high`` = 1 includes 1); the other subspaces whole.

    E.g. the far tail of the throw benchmark (``kind="throw", dim=1, low=2/3, high=1``), or one half of the
    place angles. Raises ReevaluationError when no point is left.
    """
    space = _spaces(env)[kind]
    out = {k: [tuple(p) for p in v] for k, v in benchmark.items()}
    keep = []
    for p in out[kind]:
        u = space.normalise(p)[dim]
        if low <= u < high or (high >= 1.0 and u == 1.0):
            keep.append(p)
    if not keep:
        raise ReevaluationError(f"no {kind} benchmark point has normalised coordinate {dim} in [{low}, {high})")
    out[kind] = keep
    return out


def reevaluate_records(
    records: Iterable,
    benchmark: Mapping[str, Iterable[Iterable[float]]] | None = None,
    *,
    rule: str = "diagonal",
    points: bool = False,
    at: str = "all",
) -> pl.DataFrame:
    """:func:`reevaluate` over runs (:class:`~sgim_repro.analysis.run_cache.RunRecord`), one archive at a time (a
    run's movements are read, replayed and dropped before the next), each in its own world; ``benchmark``
    (default: each run's world's own) replaces the benchmark of every run."""
    from ..archive.tables import run_ids, tables
    from ..archive.trust import UntrustedWorldError, world_of_record
    from ..experiment import world_id

    records = list(records)
    ids = run_ids([r.archive for r in records])
    worlds: dict = {}
    parts = []
    for rec, rid in zip(records, ids, strict=True):
        key = world_id(rec.config)
        if key not in worlds:
            try:  # a record names its world: an import-path one is never imported from here
                worlds[key] = world_of_record(rec.config, where=str(rec.archive.path))
            except UntrustedWorldError as exc:
                raise ReevaluationError(str(exc)) from None
        world = worlds[key]
        t = tables([rec.archive.path], only=("movements", "evaluations"))  # read again, chunk by chunk
        t = {k: v.with_columns(pl.lit(rid).alias("run")) for k, v in t.items()}  # the id among all the runs
        parts.append(
            reevaluate(
                t, world.env, benchmark if benchmark is not None else world.benchmark, rule=rule, points=points, at=at
            )
        )
    return (
        pl.concat(parts)
        if parts
        else reevaluate({"movements": pl.DataFrame(), "evaluations": pl.DataFrame()}, None, {})
    )
