"""The numbers behind claims 7 and 8 and the world study (docs/study/world.md): gaps between algorithms on
the log scale, SGIM-ACTS against SGIM-D, and what each benchmark point's error depends on.

Pure functions of tables (and, for per-point numbers, of a world's teachers and benchmark).
"""

from __future__ import annotations

import math

import numpy as np
import polars as pl
from scipy import stats as sps

from ..env.base import rest_distance
from .claims import final_errors
from .stats import mann_whitney_less, welch_interval

Z95 = float(sps.norm.ppf(0.975))


def log_gap(a: np.ndarray, b: np.ndarray) -> tuple[float, float]:
    """G = mean ln(a) - mean ln(b) over runs (positive: ``a`` worse) and its standard error
    sqrt(var ln a / n_a + var ln b / n_b) (docs/study/world.md, "A gap")."""
    la, lb = np.log(np.asarray(a, dtype=np.float64)), np.log(np.asarray(b, dtype=np.float64))
    se = math.sqrt(la.var(ddof=1) / len(la) + lb.var(ddof=1) / len(lb)) if len(la) > 1 and len(lb) > 1 else math.nan
    return float(la.mean() - lb.mean()), se


def gap_change(variant: tuple[float, float], base: tuple[float, float]) -> tuple[float, float, float, str]:
    """G_variant - G_base with its normal 95% interval, and what it shows of "the gap shrinks": ``shown``
    (interval wholly below 0), ``contradicted`` (wholly above 0) or ``not shown``."""
    d = variant[0] - base[0]
    half = Z95 * math.sqrt(variant[1] ** 2 + base[1] ** 2)
    lo, hi = d - half, d + half
    word = "shown" if hi < 0 else "contradicted" if lo > 0 else "not shown"
    return d, lo, hi, word


def _final(tables: dict[str, pl.DataFrame], alg: str, kind: str) -> np.ndarray:
    fin = final_errors(tables)
    return fin.filter((pl.col("algorithm") == alg) & (pl.col("kind") == kind)).sort("run")["error"].to_numpy()


def gaps(
    points: list[tuple[str, dict[str, pl.DataFrame]]], pairs: list[tuple[str, str]], of: str = "sgim-acts"
) -> pl.DataFrame:
    """The gap of ``of`` to each (algorithm, kind) of ``pairs`` in every point, and its change against the
    first point (the base).

    Columns: variant, other, kind, gap, low, high (95% normal interval), change, change_low, change_high,
    shrinks (``shown`` / ``contradicted`` / ``not shown``; empty for the base), ratio (exp(gap): the ratio
    of the geometric means).
    """
    rows = []
    base = {}
    for i, (label, t) in enumerate(points):
        for other, kind in pairs:
            a, b = _final(t, of, kind), _final(t, other, kind)
            if not len(a) or not len(b):
                continue
            g = log_gap(a, b)
            if i == 0:
                base[(other, kind)] = g
            ch = gap_change(g, base[(other, kind)]) if i and (other, kind) in base else (math.nan,) * 3 + ("",)
            half = Z95 * g[1]
            rows.append((label, other, kind, g[0], g[0] - half, g[0] + half, *ch, math.exp(g[0])))
    return pl.DataFrame(
        rows,
        schema={
            "variant": pl.String,
            "other": pl.String,
            "kind": pl.String,
            "gap": pl.Float64,
            "low": pl.Float64,
            "high": pl.Float64,
            "change": pl.Float64,
            "change_low": pl.Float64,
            "change_high": pl.Float64,
            "shrinks": pl.String,
            "ratio": pl.Float64,
        },
        orient="row",
    )


def paired_gap_change(
    view: dict[str, pl.DataFrame], whole: dict[str, pl.DataFrame], other: str, kind: str, of: str = "sgim-acts"
) -> tuple[float, float, float, str]:
    """The change of the gap of ``of`` to ``other`` between two evaluations of the *same* runs (``view``, e.g.
    a part of the benchmark, against ``whole``): per run r = ln(view error / whole error), the change is
    mean r of ``of``'s runs - mean r of ``other``'s, with its normal 95% interval (the two algorithms' runs
    independent, each run paired with itself; docs/study/world.md, W5), and the word of :func:`gap_change`."""

    def ratios(alg: str) -> np.ndarray:
        fin_v = (
            final_errors(view).filter((pl.col("algorithm") == alg) & (pl.col("kind") == kind)).select("run", "error")
        )
        fin_w = (
            final_errors(whole).filter((pl.col("algorithm") == alg) & (pl.col("kind") == kind)).select("run", "error")
        )
        j = fin_v.join(fin_w, on="run", suffix="_whole")
        return np.log(j["error"].to_numpy() / j["error_whole"].to_numpy())

    a, b = ratios(of), ratios(other)
    d = float(a.mean() - b.mean())
    half = Z95 * math.sqrt(a.var(ddof=1) / len(a) + b.var(ddof=1) / len(b))
    lo, hi = d - half, d + half
    return d, lo, hi, "shown" if hi < 0 else "contradicted" if lo > 0 else "not shown"


def schedule_test(tables: dict[str, pl.DataFrame], alpha: float = 0.01, kind: str = "mean") -> dict | None:
    """SGIM-ACTS against SGIM-D (docs/study/world.md, "Active choice against a schedule"): final error of
    ``kind``, the difference of means SGIM-ACTS - SGIM-D with its 95% Welch interval, the one-sided exact
    Mann-Whitney p of each direction, and the word: ``active choice wins``, ``the schedule wins`` or
    ``neither``. None without runs of both."""
    a, b = _final(tables, "sgim-acts", kind), _final(tables, "sgim-d", kind)
    if not len(a) or not len(b):
        return None
    p_active, _ = mann_whitney_less(a, b)
    p_schedule, _ = mann_whitney_less(b, a)
    d, lo, hi = welch_interval(a, b)
    word = "active choice wins" if p_active < alpha else "the schedule wins" if p_schedule < alpha else "neither"
    return {
        "runs": (len(a), len(b)),
        "sgim_acts": float(a.mean()),
        "sgim_d": float(b.mean()),
        "diff": d,
        "low": lo,
        "high": hi,
        "p_active": p_active,
        "p_schedule": p_schedule,
        "verdict": word,
    }


def demo_distances(world, kind: str) -> np.ndarray:
    """Per benchmark point of ``kind``, its rest-position distance (fraction of the diagonal) to the nearest
    demonstrated outcome of that kind among all teachers' sets."""
    space = next(s for s in world.env.spaces if s.name == kind)
    demos = [d.outcome for t in world.teachers for d in t.demos if d.kind == kind]
    if not demos:
        return np.full(len(world.benchmark[kind]), math.nan)
    return np.asarray([min(rest_distance(space, p, o) for o in demos) for p in world.benchmark[kind]])


def mechanism_table(point_errors: pl.DataFrame, world) -> pl.DataFrame:
    """Per algorithm and kind, from the final per-point errors of :func:`~sgim_repro.analysis.reevaluate.reevaluate`
    (``points=True, at="final"``) in ``world``: runs; mean distinct stored outcomes of the kind; mean final
    error; mean error x sqrt(stored) (per run; the coverage of a 2-D benchmark by n points scales as
    1/sqrt(n), so equal values mean equally well-placed outcomes); Spearman's rho between a point's error
    (mean over runs) and its distance to the nearest demonstration; and the mean error over the third of the
    points nearest the demonstrations and over the farthest third.

    In a deterministic world a point's error *is* its distance to the nearest stored outcome of its type.
    """
    rows = []
    for (alg, kind), g in sorted(point_errors.group_by("algorithm", "kind"), key=lambda kv: kv[0]):
        per_run = g.group_by("run").agg(pl.col("error").mean(), pl.col("stored").first())
        err, stored = per_run["error"].to_numpy(), per_run["stored"].to_numpy().astype(np.float64)
        by_point = g.group_by("point").agg(pl.col("error").mean()).sort("point")["error"].to_numpy()
        dd = demo_distances(world, kind)
        rho, near, far = math.nan, math.nan, math.nan
        if np.isfinite(dd).all() and len(dd) == len(by_point):
            if np.ptp(dd) > 0 and np.ptp(by_point) > 0:  # a constant column has no rank correlation
                rho = float(sps.spearmanr(dd, by_point).statistic)
            order = np.argsort(dd, kind="stable")
            third = len(order) // 3
            near, far = float(by_point[order[:third]].mean()), float(by_point[order[-third:]].mean())
        rows.append(
            (
                alg,
                kind,
                len(per_run),
                float(stored.mean()),
                float(err.mean()),
                float((err * np.sqrt(stored)).mean()),
                rho,
                near,
                far,
            )
        )
    return pl.DataFrame(
        rows,
        schema={
            "algorithm": pl.String,
            "kind": pl.String,
            "runs": pl.Int64,
            "stored": pl.Float64,
            "error": pl.Float64,
            "error_sqrt_n": pl.Float64,
            "rho_demo": pl.Float64,
            "near_third": pl.Float64,
            "far_third": pl.Float64,
        },
        orient="row",
    )
