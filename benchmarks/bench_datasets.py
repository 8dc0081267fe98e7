"""Loading a dataset into polars: time and memory, for the runs in a folder (default: build one from the
paper protocol's fresh runs in the run cache).

    python benchmarks/bench_datasets.py RUNS_FOLDER     # e.g. a folder of 90 paper-protocol runs
"""

from __future__ import annotations

import argparse
import resource
import tempfile
import time
from pathlib import Path

from sgim_repro.datasets import build, load


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("runs", type=Path, help="a folder of run directories (*/events.mcap)")
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as tmp:
        t0 = time.perf_counter()
        tar = build([args.runs], name="bench", version="0", out=Path(tmp) / "bench.tar")
        built = time.perf_counter() - t0
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t0 = time.perf_counter()
        ds = load(tar)
        opened = time.perf_counter() - t0
        t0 = time.perf_counter()
        tabs = ds.tables()
        loaded = time.perf_counter() - t0
        rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        n_runs = tabs["runs"].height
        n_mov = tabs["movements"].height
        size = sum(t.estimated_size() for t in tabs.values())
        print(
            f"{n_runs} runs, {n_mov} movements, dataset {tar.stat().st_size / 1e6:.0f} MB: build {built:.1f} s, "
            f"unpack + verify {opened:.1f} s, eight tables {loaded:.1f} s ({size / 1e6:.0f} MB in polars), "
            f"peak RSS +{(rss1 - rss0) / 1e3:.0f} MB"
        )


if __name__ == "__main__":
    main()
