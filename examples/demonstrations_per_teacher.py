"""Recipe (e): the demonstrations each algorithm asked of each teacher (docs/analysis.md).

    python -P examples/demonstrations_per_teacher.py [--dataset quick] [--out DIR]

One row per (algorithm, teacher, request): the runs that asked, the demonstrations in all and per run (mean
over those runs), and the share of the algorithm's demonstrations. A request is ``mimicry`` (the
demonstration nearest the goal) or ``emulation`` (a random one). ``--out DIR`` also writes
demonstrations_per_teacher.csv and demonstrations_per_teacher.png.
"""

import argparse
from pathlib import Path

import polars as pl

from sgim_repro.datasets import load

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--dataset", default="quick", help="a registry name, dataset folder or .tar")
ap.add_argument("--out", type=Path, help="a folder for demonstrations_per_teacher.csv and .png")
args = ap.parse_args()

asked = (
    load(args.dataset)
    .table("demonstrations", lazy=True)
    .group_by("algorithm", "teacher", "request", "run")
    .agg(demonstrations=pl.len())  # per run
    .group_by("algorithm", "teacher", "request")
    .agg(runs=pl.len(), total=pl.col("demonstrations").sum(), per_run=pl.col("demonstrations").mean())
    .with_columns(share=pl.col("total") / pl.col("total").sum().over("algorithm"))
    .sort("algorithm", "teacher", "request")
    .collect()
)
with pl.Config(tbl_rows=-1, float_precision=3):
    print(asked)

if args.out:
    from matplotlib.figure import Figure

    args.out.mkdir(parents=True, exist_ok=True)
    asked.write_csv(args.out / "demonstrations_per_teacher.csv")
    bars = asked.with_columns(bar=pl.format("teacher {}, {}", "teacher", "request"))
    wide = bars.pivot("bar", index="algorithm", values="per_run").fill_null(0)  # algorithm x (teacher, request)
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    bottom = [0.0] * wide.height
    for col in wide.columns[1:]:
        ax.bar(wide["algorithm"], wide[col], bottom=bottom, label=col)
        bottom = [b + v for b, v in zip(bottom, wide[col], strict=True)]
    ax.tick_params(axis="x", rotation=30)
    ax.set_ylabel("demonstrations per run")
    ax.legend(fontsize=7)
    fig.savefig(args.out / "demonstrations_per_teacher.png", dpi=110)
    print(f"wrote {args.out / 'demonstrations_per_teacher.csv'} and {args.out / 'demonstrations_per_teacher.png'}")
