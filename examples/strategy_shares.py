"""Recipe (c): strategy shares over time: which strategy an algorithm chose, per time bin (docs/analysis.md).

    python -P examples/strategy_shares.py [--dataset quick] [--algorithm sgim-acts] [--bin 200] [--out DIR]

One row per time bin (episodes binned by the movement at which they start, ``--bin`` movements wide): each
run's share of its episodes per strategy, then the mean over the runs (the curves of Fig. 4a; the shares
of a bin sum to 1). ``--out DIR`` also writes strategy_shares.csv and strategy_shares.png.
"""

import argparse
from pathlib import Path

import polars as pl

from sgim_repro.datasets import load

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--dataset", default="quick", help="a registry name, dataset folder or .tar")
ap.add_argument("--algorithm", default="sgim-acts", help="whose choices")
ap.add_argument("--bin", type=int, default=200, help="the width of a time bin, in movements")
ap.add_argument("--out", type=Path, help="a folder for strategy_shares.csv and strategy_shares.png")
args = ap.parse_args()

decisions = load(args.dataset).table("decisions").filter(pl.col("algorithm") == args.algorithm)
strategies = sorted(decisions["strategy"].unique())
shares = (
    decisions.with_columns(bin_start=pl.col("movements_before") // args.bin * args.bin)
    .group_by("run", "bin_start")
    .agg((pl.col("strategy") == s).mean().alias(s) for s in strategies)  # each run's shares in the bin
    .group_by("bin_start")
    .agg(pl.len().alias("runs"), pl.col(strategies).mean())  # their mean over the runs
    .sort("bin_start")
)
with pl.Config(tbl_rows=-1, tbl_cols=-1, tbl_width_chars=160, float_precision=3):
    print(shares)

if args.out:
    from matplotlib.figure import Figure

    from sgim_repro.paper_figures.style import STRATEGY_COLOUR

    args.out.mkdir(parents=True, exist_ok=True)
    shares.write_csv(args.out / "strategy_shares.csv")
    fig = Figure(figsize=(7, 4), layout="constrained")
    ax = fig.subplots()
    x = shares["bin_start"] + args.bin / 2
    ax.stackplot(
        x, *(shares[s] for s in strategies), labels=strategies, colors=[STRATEGY_COLOUR[s] for s in strategies]
    )
    ax.set_xlabel("movements")
    ax.set_ylabel(f"share of {args.algorithm}'s episodes")
    ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1, 1))
    fig.savefig(args.out / "strategy_shares.png", dpi=110)
    print(f"wrote {args.out / 'strategy_shares.csv'} and {args.out / 'strategy_shares.png'}")
