"""Recipe (b): learning curves with 95% bands: the benchmark error against movements, per algorithm
(docs/analysis.md).

    python -P examples/learning_curves.py [--dataset quick] [--kind mean] [--out DIR]

One row per (algorithm, movement): the mean error over the runs, its geometric mean and the 95% Student t
interval of the mean of log10(error) taken back to the error's scale (10 ** (m +- t(0.975, runs - 1) sd /
sqrt(runs)), m and sd those of log10(error): above 0, as a log axis needs), for one kind (``mean``, the
default: the mean over the kinds; or ``throw``, ``place``, ...): the curves of Fig. 3. ``--out DIR`` also
writes learning_curves.csv and .png.
"""

import argparse
from pathlib import Path

import polars as pl
from scipy import stats

from sgim_repro.datasets import load

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--dataset", default="quick", help="a registry name, dataset folder or .tar")
ap.add_argument("--kind", default="mean", help="the kind of outcome (mean: the mean over the kinds)")
ap.add_argument("--out", type=Path, help="a folder for learning_curves.csv and learning_curves.png")
args = ap.parse_args()

curves = (
    load(args.dataset)
    .table("evaluations", lazy=True)
    .filter(pl.col("kind") == args.kind)
    .group_by("algorithm", "movement")
    .agg(
        runs=pl.len(),
        mean=pl.col("error").mean(),
        m=pl.col("error").log10().mean(),  # the mean and s.d. of log10(error): the band is on the log scale
        sd=pl.col("error").log10().std(),
    )
    .sort("algorithm", "movement")
    .collect()
)
t = stats.t.ppf(0.975, curves["runs"].to_numpy() - 1)  # Student t quantile, runs - 1 degrees of freedom
half = pl.Series(t) * curves["sd"] / curves["runs"].sqrt()
curves = curves.with_columns(
    geomean=10 ** pl.col("m"), low=10 ** (pl.col("m") - half), high=10 ** (pl.col("m") + half)
).drop("m", "sd")
with pl.Config(tbl_rows=-1, float_precision=4):
    print(curves)

if args.out:
    from matplotlib.figure import Figure

    from sgim_repro.paper_figures.style import algorithm_style

    args.out.mkdir(parents=True, exist_ok=True)
    curves.write_csv(args.out / "learning_curves.csv")
    fig = Figure(figsize=(7, 4.5), layout="constrained")
    ax = fig.subplots()
    for (alg,), c in curves.group_by("algorithm", maintain_order=True):
        colour, dash = algorithm_style(alg)
        ax.fill_between(c["movement"], c["low"], c["high"], color=colour, alpha=0.15, lw=0)
        ax.plot(c["movement"], c["geomean"], color=colour, linestyle=dash, label=alg)
    ax.set_yscale("log")
    ax.set_xlabel("movements")
    ax.set_ylabel(f"error ({args.kind})")
    ax.legend(fontsize=7, ncols=2, handlelength=4)
    fig.savefig(args.out / "learning_curves.png", dpi=110)
    print(f"wrote {args.out / 'learning_curves.csv'} and {args.out / 'learning_curves.png'}")
