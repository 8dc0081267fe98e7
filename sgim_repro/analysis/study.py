"""A study: the runs of a sweep's points (variants), each point's claims, and the atlas of claims x variants.

A point that does not run every algorithm takes the missing ones from the study's first point (its
``base``), so a learner-only variant is judged against unchanged baselines (docs/study/README.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import polars as pl
from scipy import stats as sps

from ..experiment import ALGORITHMS
from .claims import ClaimResult, ClaimsConfig, check_claims
from .run_cache import RunRecord, RunSelectionError, stored_runs
from .stats import welch_interval
from .sweep import Sweep, cached_runs, load_sweep

#: Tables the claims and the atlas read (the movement table is not needed: stored counts come from the
#: last evaluation event).
CLAIM_TABLES = ("decisions",)


@dataclass
class Point:
    """One point of a study: its label, runs (with the base's filling in) and derived tables."""

    label: str
    records: list[RunRecord]
    borrowed: tuple[str, ...] = ()
    tables: dict[str, pl.DataFrame] = field(default_factory=dict)
    claims: list[ClaimResult] = field(default_factory=list)


def points_of_sweep(
    sweep: Path | Sweep,
    cache_dir: Path | None = None,
    *,
    progress: Callable[[int, int], None] | None = None,
    warn: Callable[[str], None] | None = None,
) -> list[tuple[str, list[RunRecord]]]:
    """Each point of a sweep (a file, or one already loaded) and its runs, from the run cache (every run
    must be there), in the sweep's point order.

    Raises:
        SweepError: the sweep file cannot be read or is invalid.
        RunSelectionError: runs are missing (the message names the sweep command that makes them).
    """
    if not isinstance(sweep, Sweep):
        sweep = load_sweep(sweep)
    recs = cached_runs(sweep, cache_dir, progress=progress, warn=warn)
    out: list[tuple[str, list[RunRecord]]] = [(pt.label, []) for pt in sweep.points]
    where = {pt.label: i for i, pt in enumerate(sweep.points)}
    for r, label in zip(recs, sweep.labels, strict=True):
        out[where[label]][1].append(r)
    return out


def points_of_folder(folder: Path) -> list[tuple[str, list[RunRecord]]]:
    """Each subfolder of ``folder`` (a sweep's ``--out``: ``<point>/<algorithm>-s<seed>/``) as a point, in
    name order with ``base`` first."""
    folder = Path(folder)
    if not folder.is_dir():
        raise RunSelectionError(
            f"{folder} is not a folder of point folders (expected <point>/<algorithm>-s<seed>/events.mcap inside)"
        )
    subs = sorted((d for d in folder.iterdir() if d.is_dir()), key=lambda d: (d.name != "base", d.name))
    if not subs:
        raise RunSelectionError(f"{folder} holds no point folders (<point>/<algorithm>-s<seed>/events.mcap)")
    return [(d.name, stored_runs(d)) for d in subs]


def build_points(points: list[tuple[str, list[RunRecord]]], cfg: ClaimsConfig | None = None) -> list[Point]:
    """Tables and claims of each point; algorithms a point lacks come from the first point."""
    from ..archive.tables import tables

    base_label, base = points[0]
    out = []
    for label, recs in points:
        have = {r.algorithm for r in recs}
        borrowed = tuple(a for a in ALGORITHMS if a not in have and any(r.algorithm == a for r in base))
        full = recs + [r for r in base if r.algorithm in borrowed]
        t = tables([r.archive for r in full], only=CLAIM_TABLES)
        p = Point(label, full, borrowed if label != base_label else (), t)
        p.claims = check_claims(t, cfg, protocol="paper" if _budget(t) == 10_000 else None)
        out.append(p)
    light: dict[Path, object] = {}  # a run shared by points (a borrowed one) is lightened once
    for p in out:
        p.records = [_lighten(r, light) for r in p.records]
    return out


def _lighten(r: RunRecord, done: dict) -> RunRecord:
    """``r`` with an archive that keeps only its start and end events, and of the others their counts and
    last messages (what the measures, provenance and the report read from a run once its tables are built):
    a study of thousands of runs is then not held in memory whole. Whatever needs every message again reads
    the file (``tables([path])``)."""
    from dataclasses import replace

    from ..archive.reader import read_archive_streaming
    from ..events import TOPICS

    path = r.archive.path
    if path not in done:
        streamed = [t for t in TOPICS if t not in ("run_started", "run_finished")]
        arc = read_archive_streaming(path, streamed, lambda *_: None)
        done[path] = arc if arc is not None and arc.complete == r.archive.complete else r.archive
    return replace(r, archive=done[path])


def _budget(t: dict[str, pl.DataFrame]) -> int:
    return int(t["runs"]["movements"].max()) if t["runs"].height else 0


# ----- per-run measures for the predictions ----------------------------------------------------------
def run_measures(point: Point) -> pl.DataFrame:
    """Per run of the point's own algorithms: final errors, stored movements per kind, the change of each
    kind's error from early (the first evaluation at or after 10% of the budget) to final and, for
    SGIM-ACTS, its shares (autonomous, chosen places in the last 20%, |emulation-2 - emulation-3|).

    Columns: run, algorithm, seed, measure, value.
    """
    from ..archive.tables import run_ids

    rows = []
    own = [r for r in point.records if r.algorithm not in point.borrowed]
    ids = dict(zip((id(r) for r in point.records), run_ids([r.archive for r in point.records]), strict=True))
    for r in own:
        rid = ids[id(r)]
        last = r.archive.decode("evaluation", r.archive.count("evaluation") - 1)  # checked; no other topic built
        for kind, err in last.errors.items():
            rows.append((rid, r.algorithm, r.seed, f"final {kind} error", float(err)))
        rows.append((rid, r.algorithm, r.seed, "final error", float(last.mean_error)))
        for kind, n in last.stored.items():
            rows.append((rid, r.algorithm, r.seed, f"stored {kind}s", float(n)))
    own_ids = {ids[id(r)] for r in own}
    ev = point.tables["evaluations"].join(point.tables["runs"].select("run", "movements"), on="run")
    early = ev.filter(pl.col("movement") >= 0.1 * pl.col("movements"))
    early = early.filter(pl.col("movement") == pl.col("movement").min().over("run"))
    final = ev.filter(pl.col("movement") == pl.col("movement").max().over("run"))
    change = final.join(early, on=["run", "kind"], suffix="_early")
    for r in change.filter(pl.col("kind") != "mean").iter_rows(named=True):
        if r["run"] in own_ids:
            rows.append(
                (r["run"], r["algorithm"], r["seed"], f"change of {r['kind']} error", r["error"] - r["error_early"])
            )
    dec = point.tables["decisions"].filter(pl.col("algorithm") == "sgim-acts")
    dec = dec.join(point.tables["runs"].select("run", "movements"), on="run")  # the budget
    for (rid,), d in sorted(dec.group_by("run"), key=lambda kv: kv[0]):
        if rid not in own_ids:
            continue
        seed = int(d["seed"][0])
        budget = int(d["movements"][0])
        s = d["strategy"]
        late = d.filter(pl.col("movements_before") >= 0.8 * budget)
        vals = {
            "autonomous share": float((s == "autonomous").mean()),
            "late place share": float((late["kind"] == "place").mean()) if late.height else float("nan"),
            "|emulation-2 - emulation-3| share": abs(float((s == "emulation-2").mean() - (s == "emulation-3").mean())),
            "teacher 1 share": float(s.is_in(["mimicry-1", "emulation-1"]).mean()),
        }
        b = np.minimum((d["movements_before"].to_numpy() * 10) // budget, 9)
        aut = (s == "autonomous").to_numpy()
        ys = [aut[b == k].mean() for k in range(10) if (b == k).any()]
        vals["autonomous share tau"] = 0.0 if len(set(ys)) < 2 else float(sps.kendalltau(range(len(ys)), ys).statistic)
        for name, v in vals.items():
            rows.append((rid, "sgim-acts", seed, name, v))
    return pl.DataFrame(
        rows,
        schema={"run": pl.String, "algorithm": pl.String, "seed": pl.Int64, "measure": pl.String, "value": pl.Float64},
        orient="row",
    )


def compare(x: np.ndarray, y: np.ndarray) -> tuple[float, float, float, float]:
    """Per-run values of a variant (``x``) against the base's (``y``): the difference of means, its 95% Welch
    t interval, and the two-sided Mann-Whitney p (1 when every value is the same)."""
    d, lo, hi = welch_interval(x, y)
    p = float(sps.mannwhitneyu(x, y, alternative="two-sided").pvalue) if np.ptp(np.r_[x, y]) > 0 else 1.0
    return d, lo, hi, p


def compare_to_base(points: list[Point]) -> pl.DataFrame:
    """Every measure of every variant's own algorithms against the same measure in the base point.

    Columns: variant, algorithm, measure, runs, mean, base_runs, base_mean, diff, low, high (95% Welch t
    interval of diff), p (two-sided Mann-Whitney).
    """
    base = run_measures(points[0])
    rows = []
    for p in points[1:]:
        m = run_measures(p)
        for (alg, measure), g in sorted(m.group_by("algorithm", "measure"), key=lambda kv: kv[0]):
            x = g["value"].drop_nans().to_numpy()
            y = base.filter((pl.col("algorithm") == alg) & (pl.col("measure") == measure))["value"].drop_nans()
            y = y.to_numpy()
            if len(x) == 0 or len(y) == 0:
                continue
            rows.append((p.label, alg, measure, len(x), float(x.mean()), len(y), float(y.mean()), *compare(x, y)))
    return pl.DataFrame(
        rows,
        schema={
            "variant": pl.String,
            "algorithm": pl.String,
            "measure": pl.String,
            "runs": pl.Int64,
            "mean": pl.Float64,
            "base_runs": pl.Int64,
            "base_mean": pl.Float64,
            "diff": pl.Float64,
            "low": pl.Float64,
            "high": pl.Float64,
            "p": pl.Float64,
        },
        orient="row",
    )


def atlas(points: list[Point]) -> pl.DataFrame:
    """Claim x variant: verdict, tests holding, seeds needed (columns: claim, variant, verdict, parts, seeds_needed)."""
    rows = []
    for p in points:
        for c in p.claims:
            rows.append((c.claim, p.label, c.verdict, c.parts, c.seeds_needed))
    return pl.DataFrame(
        rows,
        schema={
            "claim": pl.Int64,
            "variant": pl.String,
            "verdict": pl.String,
            "parts": pl.String,
            "seeds_needed": pl.Float64,
        },
        orient="row",
    )


def final_error_table(points: list[Point]) -> pl.DataFrame:
    """Per variant, algorithm (its own runs) and kind (``mean``, ``place``, ``throw``): mean and s.d. of the
    final error, and the runs (columns variant, algorithm, kind, mean, sd, runs)."""
    from .claims import final_errors

    out = []
    for p in points:
        fin = final_errors(p.tables).filter(~pl.col("algorithm").is_in(list(p.borrowed)))
        g = fin.group_by("algorithm", "kind").agg(
            pl.col("error").mean().alias("mean"), pl.col("error").std().alias("sd"), pl.len().alias("runs")
        )
        out.append(g.select(pl.lit(p.label).alias("variant"), pl.all()))
    order = {a: i for i, a in enumerate(ALGORITHMS)}
    df = pl.concat(out) if out else pl.DataFrame()
    return df.sort(
        pl.col("variant").replace_strict({p.label: i for i, p in enumerate(points)}, return_dtype=pl.Int64),
        pl.col("algorithm").replace_strict(order, default=99, return_dtype=pl.Int64),
        "kind",
    )
