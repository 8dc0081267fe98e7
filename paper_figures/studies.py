"""The report's analyses beyond one point's claims (issue 25): the claims under the other empty-subspace
readings, the world study's views and gaps, SGIM-ACTS against SGIM-D, the mechanisms of claims 7 and 8,
and the list of every run.

A *view* is a point's runs evaluated again from their stored movements on another benchmark (the default
world's, or a part of it): docs/study/world.md registers which (W1 on the default benchmark, W2's halves,
W5's far tail); :data:`WORLD_VIEWS` is that list, and nothing else here knows a variant's name.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import polars as pl

from sgim_repro.analysis.claims import ClaimResult, ClaimsConfig, check_claims, first_stored
from sgim_repro.analysis.mechanisms import gaps, mechanism_table, paired_gap_change, schedule_test
from sgim_repro.analysis.reevaluate import reevaluate_records
from sgim_repro.analysis.study import Point, compare
from sgim_repro.env.world import tabletop_world

#: The gaps claims 7 and 8 turn on (docs/study/world.md, "A gap"): SGIM-ACTS against each, per kind.
GAP_PAIRS = [
    ("emulation-1", "throw"),
    ("mimicry-1", "throw"),
    ("sagg-riac", "throw"),
    ("random", "throw"),
    ("mimicry-2", "place"),
]

#: Which points of a subspace a view keeps: kind -> (normalised dimension, low, high); a kind absent is whole.
Part = dict[str, tuple[int, float, float]]
FAR_TAIL: Part = {"throw": (1, 2 / 3, 1.0)}
COVERED: Part = {"throw": (1, 0.0, 0.5), "place": (0, 0.0, 0.5)}
UNCOVERED: Part = {"throw": (1, 0.5, 1.0), "place": (0, 0.5, 1.0)}
#: (label, source point, part, description): the world study's registered views (docs/study/world.md). Every
#: view is on the default world's benchmark (W1's own benchmark differs; the others' is the default).
WORLD_VIEWS: list[tuple[str, str, Part | None, str]] = [
    ("demos-16 @ default benchmark", "demos-16", None, "W1's runs on the default benchmark (its primary numbers)"),
    ("base @ far tail", "base", FAR_TAIL, "W5: base's runs, throw benchmark at >= 5.5 m only"),
    ("base @ covered halves", "base", COVERED, "W2's reference: base's runs on the halves W2's teachers cover"),
    ("narrow-sets @ covered halves", "narrow-sets", COVERED, "W2 on the halves its teachers cover"),
    ("base @ uncovered halves", "base", UNCOVERED, "W2's reference: base's runs on the other halves"),
    ("narrow-sets @ uncovered halves", "narrow-sets", UNCOVERED, "W2 on the halves no teacher covers"),
]


@dataclass
class Extras:
    """What the report shows beyond the headline point (each part optional).

    Attributes:
        readings: the headline's tables and claims under the other empty-subspace readings
            (:func:`~sgim_repro.paper_figures.studies.rule_readings`).
        exploratory: the points of the exploratory study (its base first), and its sweep file.
        world: the points of the world study (its base first), its views, its gap table and its sweep file.
        schedule: SGIM-ACTS against SGIM-D: (study, point, result) rows.
        mechanisms: per (study label, table) the mechanism tables of claims 7 and 8.
        runs: the listing of every run (:func:`~sgim_repro.paper_figures.studies.run_listing`).
        levels: (title, table) of per-algorithm level comparisons (W2's halves).
    """

    readings: dict = field(default_factory=dict)
    exploratory: list[Point] = field(default_factory=list)
    exploratory_source: str = ""
    world: list[Point] = field(default_factory=list)
    world_views: list[Point] = field(default_factory=list)
    world_gaps: pl.DataFrame | None = None
    world_source: str = ""
    schedule: list = field(default_factory=list)
    mechanisms: list = field(default_factory=list)
    runs: list = field(default_factory=list)
    levels: list = field(default_factory=list)


def _own(point: Point):
    return [r for r in point.records if r.algorithm not in point.borrowed]


def _keep(benchmark: dict, env, part: Part | None) -> dict[str, np.ndarray]:
    """Per kind, a boolean mask of the benchmark points a part keeps."""
    out = {}
    for kind, pts in benchmark.items():
        space = next(s for s in env.spaces if s.name == kind)
        u = np.asarray([space.normalise(p) for p in pts])
        if part is None or kind not in part:
            out[kind] = np.ones(len(pts), dtype=bool)
            continue
        dim, lo, hi = part[kind]
        out[kind] = (u[:, dim] >= lo) & ((u[:, dim] < hi) | ((hi >= 1.0) & (u[:, dim] == 1.0)))
    return out


def evaluations_of_points(per_point: pl.DataFrame, keep: dict[str, np.ndarray]) -> pl.DataFrame:
    """The evaluations table (with the ``mean`` kind) from per-point errors, over the points ``keep`` keeps."""
    parts = []
    for kind, mask in keep.items():
        idx = np.flatnonzero(mask).tolist()
        parts.append(per_point.filter((pl.col("kind") == kind) & pl.col("point").is_in(idx)))
    ev = (
        pl.concat(parts).group_by("run", "algorithm", "seed", "movement", "episode", "kind").agg(pl.col("error").mean())
    )
    mean = ev.group_by("run", "algorithm", "seed", "movement", "episode").agg(pl.col("error").mean())
    mean = mean.with_columns(pl.lit("mean").alias("kind")).select(ev.columns)
    return pl.concat([ev, mean]).sort("run", "movement", "kind")


def rule_readings(point: Point, cfg: ClaimsConfig | None = None) -> dict[str, tuple[dict, list[ClaimResult]]]:
    """The point's tables and claims under the other readings of an empty subspace (docs/claims.md): ``rest``
    (its runs evaluated again under the rest rule) and ``first-stored`` (flatness from each run's first
    stored outcome of the kind)."""
    cfg = cfg or ClaimsConfig()
    recs = point.records
    protocol = "paper" if int(point.tables["runs"]["movements"].max()) == 10_000 else None
    rest = {**point.tables, "evaluations": reevaluate_records(recs, rule="rest")}
    firsts = pl.concat([_first_of(r) for r in recs])
    fs = {**point.tables, "first_stored": firsts}
    fcfg = dataclasses.replace(cfg, flat_from="first-stored")
    return {
        "rest": (rest, check_claims(rest, cfg, protocol)),
        "first-stored": (fs, check_claims(fs, fcfg, protocol)),
    }


def _first_of(rec) -> pl.DataFrame:
    from sgim_repro.archive.tables import run_ids, tables

    t = tables([rec.archive.path], only=("movements",))["movements"]
    return first_stored(t.with_columns(pl.lit(run_ids([rec.archive])[0]).alias("run")))


def world_views(
    points: list[Point], cfg: ClaimsConfig | None = None, say: Callable[[str], None] | None = None
) -> list[Point]:
    """The registered views (:data:`WORLD_VIEWS`) of a world study's points, each a point with its claims."""
    by_label = {p.label: p for p in points}
    default = tabletop_world()
    cache: dict[str, pl.DataFrame] = {}
    out = []
    for label, source, part, _ in WORLD_VIEWS:
        p = by_label.get(source)
        if p is None:
            continue
        if source not in cache:
            if say:
                say(f"re-evaluating {source}'s runs on the default benchmark, point by point")
            cache[source] = reevaluate_records(_own(p), default.benchmark, points=True)
        ev = evaluations_of_points(cache[source], _keep(default.benchmark, default.env, part))
        t = {**p.tables, "evaluations": ev}
        view = Point(label, _own(p), (), t)
        view.claims = check_claims(t, cfg, "paper" if int(t["runs"]["movements"].max()) == 10_000 else None)
        out.append(view)
    return out


def view_description(label: str) -> str:
    return next((d for lab, _, _, d in WORLD_VIEWS if lab == label), "")


def gap_table(points: list[Point], views: list[Point]) -> pl.DataFrame:
    """The registered gaps in every world point against base, and in every view against its reference view
    (W1's against base; W2's halves against base on the same halves; W5's far tail against base)."""
    base = points[0]
    parts = [gaps([(p.label, p.tables) for p in points], GAP_PAIRS)]
    by = {v.label: v for v in views}
    refs = {
        "demos-16 @ default benchmark": base,
        "base @ far tail": base,
        "narrow-sets @ covered halves": by.get("base @ covered halves"),
        "narrow-sets @ uncovered halves": by.get("base @ uncovered halves"),
    }
    for v in views:
        ref = refs.get(v.label)
        if ref is None:
            continue
        g = gaps([(ref.label, ref.tables), (v.label, v.tables)], GAP_PAIRS).filter(pl.col("variant") == v.label)
        if v.label == "base @ far tail":  # the same runs: each run paired with itself (docs/study/world.md, W5)
            paired = [paired_gap_change(v.tables, ref.tables, other, kind) for other, kind in GAP_PAIRS]
            g = g.with_columns(
                pl.Series("change", [x[0] for x in paired]),
                pl.Series("change_low", [x[1] for x in paired]),
                pl.Series("change_high", [x[2] for x in paired]),
                pl.Series("shrinks", [x[3] + " (paired)" for x in paired]),
            )
        parts.append(g.with_columns(pl.lit(ref.label).alias("against")))
    parts[0] = parts[0].with_columns(pl.lit(base.label).alias("against"))
    return pl.concat(parts)


def level_table(a: Point, b: Point, kinds=("throw", "place")) -> pl.DataFrame:
    """Per algorithm and kind: final error of ``a``'s runs against ``b``'s: means, difference [95% Welch],
    two-sided Mann-Whitney p."""
    from sgim_repro.analysis.claims import final_errors

    fa, fb = final_errors(a.tables), final_errors(b.tables)
    rows = []
    for alg in sorted(set(fa["algorithm"].to_list()) & set(fb["algorithm"].to_list())):
        for kind in kinds:
            x = fa.filter((pl.col("algorithm") == alg) & (pl.col("kind") == kind))["error"].to_numpy()
            y = fb.filter((pl.col("algorithm") == alg) & (pl.col("kind") == kind))["error"].to_numpy()
            if not len(x) or not len(y):
                continue
            rows.append((alg, kind, float(x.mean()), float(y.mean()), *compare(x, y)))
    return pl.DataFrame(
        rows,
        schema={
            "algorithm": pl.String,
            "kind": pl.String,
            "mean": pl.Float64,
            "base_mean": pl.Float64,
            "diff": pl.Float64,
            "low": pl.Float64,
            "high": pl.Float64,
            "p": pl.Float64,
        },
        orient="row",
    )


def schedule_rows(studies: list[tuple[str, list[Point]]]) -> list[tuple[str, str, dict]]:
    """SGIM-ACTS against SGIM-D in every point (of every study) that ran both: (study, point, result)."""
    out = []
    for title, points in studies:
        for p in points:
            res = schedule_test(p.tables)
            if res is not None:
                out.append((title, p.label, res))
    return out


def mechanisms(point: Point) -> pl.DataFrame:
    """:func:`~sgim_repro.analysis.mechanisms.mechanism_table` of a point's runs (final per-point errors)."""
    recs = _own(point)
    world = tabletop_world(recs[0].config.tabletop, recs[0].config.world)
    pe = reevaluate_records(recs, points=True, at="final")
    return mechanism_table(pe, world)


def run_listing(studies: list[tuple[str, str, list[Point]]]) -> list[list[str]]:
    """Every run a study holds: (study file, point, algorithms, seeds, runs, budget), borrowed runs apart."""
    rows = []
    for title, source, points in studies:
        for p in points:
            own = _own(p)
            algs = sorted({r.algorithm for r in own})
            seeds = sorted({r.seed for r in own})
            budget = int(p.tables["runs"]["movements"].max())
            rows.append(
                [
                    f"{title} (`{source}`)",
                    p.label,
                    ", ".join(algs),
                    f"{seeds[0]}-{seeds[-1]} ({len(seeds)})" if seeds else "-",
                    str(len(own)),
                    f"{budget:,}",
                ]
            )
    return rows


def build_extras(
    points: list[Point],
    *,
    exploratory: tuple[str, list[Point]] | None = None,
    world: tuple[str, list[Point]] | None = None,
    headline_source: str = "",
    cfg: ClaimsConfig | None = None,
    say: Callable[[str], None] | None = None,
):
    """Everything the report shows beyond the headline point's claims (:class:`Extras`):
    the other empty-subspace readings of the headline, the exploratory and world studies (with the world's
    views, gaps and W2's halves), SGIM-ACTS against SGIM-D, the mechanisms of claims 7 and 8 (headline and
    exploratory base) and the run listing. ``exploratory`` and ``world``: (source, points)."""
    say = say or (lambda _m: None)
    base = points[0]
    ex = Extras()
    deterministic = all(r.config.tabletop.release_noise == 0 for r in base.records)
    if deterministic and base.tables["runs"].height:
        say("the headline's runs under the other empty-subspace readings")
        ex.readings = rule_readings(base, cfg)
    studies: list[tuple[str, list[Point]]] = [("headline", [base])]
    listing = [("headline", headline_source, [base])]
    if exploratory is not None:
        ex.exploratory_source, ex.exploratory = exploratory
        studies.append(("exploratory", ex.exploratory))
        listing.append(("exploratory", ex.exploratory_source, ex.exploratory))
    if world is not None:
        ex.world_source, ex.world = world
        ex.world_views = world_views(ex.world, cfg, say)
        ex.world_gaps = gap_table(ex.world, ex.world_views)
        by = {v.label: v for v in ex.world_views}
        if "demos-16 @ default benchmark" in by:
            ex.levels.append(
                (
                    "W1 on the default benchmark against base",
                    level_table(by["demos-16 @ default benchmark"], ex.world[0]),
                )
            )
        for side in ("covered", "uncovered"):
            a, b = by.get(f"narrow-sets @ {side} halves"), by.get(f"base @ {side} halves")
            if a is not None and b is not None:
                ex.levels.append((f"W2, {side} halves: narrow-sets against base", level_table(a, b)))
        studies.append(("world", ex.world))
        listing.append(("world", ex.world_source, ex.world))
    ex.schedule = schedule_rows(studies)
    for title, p in [("headline", base), *([("exploratory", ex.exploratory[0])] if ex.exploratory else [])]:
        if all(r.config.tabletop.release_noise == 0 for r in p.records) and p.tables["runs"].height:
            say(f"mechanisms of claims 7 and 8 ({title})")
            ex.mechanisms.append((f"{title}: {p.label}", mechanisms(p)))
    ex.runs = run_listing(listing)
    return ex
