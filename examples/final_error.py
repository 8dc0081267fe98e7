"""Recipe (a): the final error of each algorithm, per kind of outcome (docs/analysis.md).

    python -P examples/final_error.py [--dataset quick] [--out DIR]

One row per (algorithm, kind): the error at each run's last evaluation, its mean and s.d. over the runs
(``kind`` ``mean``: the mean over the kinds). ``--out DIR`` also writes final_error.csv and final_error.png.
"""

import argparse
from pathlib import Path

import polars as pl

from sgim_repro.datasets import load

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--dataset", default="quick", help="a registry name, dataset folder or .tar")
ap.add_argument("--out", type=Path, help="a folder for final_error.csv and final_error.png")
args = ap.parse_args()

table = (
    load(args.dataset)
    .table("evaluations", lazy=True)
    .filter(pl.col("movement") == pl.col("movement").max().over("run"))  # each run's last evaluation
    .group_by("algorithm", "kind")
    .agg(runs=pl.len(), mean=pl.col("error").mean(), sd=pl.col("error").std())
    .sort("algorithm", "kind")
    .collect()
)
with pl.Config(tbl_rows=-1, float_precision=4):
    print(table)

if args.out:
    from matplotlib.figure import Figure

    args.out.mkdir(parents=True, exist_ok=True)
    table.write_csv(args.out / "final_error.csv")
    wide = table.pivot("kind", index="algorithm", values="mean")  # algorithm x kind
    fig = Figure(figsize=(7, 3.5), layout="constrained")
    ax = fig.subplots()
    kinds = wide.columns[1:]
    w = 0.8 / len(kinds)
    for i, kind in enumerate(kinds):
        ax.bar([x + (i - (len(kinds) - 1) / 2) * w for x in range(wide.height)], wide[kind], w, label=kind)
    ax.set_xticks(range(wide.height), wide["algorithm"], rotation=30, ha="right")
    ax.set_yscale("log")
    ax.set_ylabel("final error (mean over runs)")
    ax.legend()
    fig.savefig(args.out / "final_error.png", dpi=110)
    print(f"wrote {args.out / 'final_error.csv'} and {args.out / 'final_error.png'}")
