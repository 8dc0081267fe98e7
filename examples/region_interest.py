"""Recipe (d): per-region interest: where an algorithm's interest lay at the end of each run
(docs/analysis.md).

    python -P examples/region_interest.py [--dataset quick] [--algorithm sgim-acts] [--out DIR]

One row per current region (one never split) of each run: its kind, the episodes credited to it, its last
interest for each strategy (null: the pair was never updated), the largest of them and the first strategy
that has it. ``--out DIR`` also writes
region_interest.csv and region_interest.png (the first run's regions x strategies).
"""

import argparse
from pathlib import Path

import polars as pl

from sgim_repro.datasets import load

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--dataset", default="quick", help="a registry name, dataset folder or .tar")
ap.add_argument("--algorithm", default="sgim-acts", help="whose regions")
ap.add_argument("--out", type=Path, help="a folder for region_interest.csv and region_interest.png")
args = ap.parse_args()

ds = load(args.dataset)
mine = pl.col("algorithm") == args.algorithm
interest = ds.table("interest").filter(mine)
splits = ds.table("splits").filter(mine)
episodes = ds.table("episodes").filter(mine).group_by("run", "region").agg(pl.col("kind").first(), episodes=pl.len())
kinds = pl.concat(  # a region's kind: the roots' from their episodes, the others' from the split that made them
    [
        episodes.select("run", "region", "kind"),
        *(splits.select("run", region=side, kind="kind") for side in ("left", "right")),
    ]
).unique(["run", "region"])
split = splits.select("run", region="parent")  # regions cut in two
last = (
    interest.group_by("run", "seed", "region", "strategy", maintain_order=True)
    .agg(pl.col("interest").last())  # the pair's interest after its last update
    .join(split, on=["run", "region"], how="anti")  # current regions only
    .pivot("strategy", index=["run", "seed", "region"], values="interest", sort_columns=True)
)
strategies = last.columns[3:]
regions = (
    last.join(kinds, on=["run", "region"], how="left")
    .join(episodes.drop("kind"), on=["run", "region"], how="left")
    .with_columns(
        pl.col("episodes").fill_null(0),  # credited to the region itself (a region made by a split starts at 0)
        interest=pl.max_horizontal(strategies),
        best=pl.concat_list(strategies).list.arg_max().replace_strict(dict(enumerate(strategies))),
    )
    .select("run", "seed", "region", "kind", "episodes", "interest", "best", *strategies)
    .sort("seed", "region")
)
with pl.Config(tbl_rows=-1, tbl_cols=-1, tbl_width_chars=200, float_precision=3):
    print(regions)

if args.out:
    from matplotlib.figure import Figure

    args.out.mkdir(parents=True, exist_ok=True)
    regions.write_csv(args.out / "region_interest.csv")
    first = regions.filter(pl.col("run") == regions["run"][0])
    fig = Figure(figsize=(7, 1.2 + 0.5 * first.height), layout="constrained")
    ax = fig.subplots()
    im = ax.imshow(first.select(strategies).fill_null(0.0).to_numpy(), cmap="viridis", aspect="auto")
    ax.set_xticks(range(len(strategies)), strategies, rotation=30, ha="right")
    ax.set_yticks(range(first.height), [f"region {r} ({k})" for r, k in first.select("region", "kind").rows()])
    ax.set_title(f"last interest of each (region, strategy), {first['run'][0]}")
    fig.colorbar(im, ax=ax, label="interest")
    fig.savefig(args.out / "region_interest.png", dpi=110)
    print(f"wrote {args.out / 'region_interest.csv'} and {args.out / 'region_interest.png'}")
