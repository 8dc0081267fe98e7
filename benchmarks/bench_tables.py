"""Tables at the speed of the data (issue 14): a dataset's eight tables cold and cached, a million movements
into a table, peak memory, archive size.

In one run, on one machine, interleaved (the median of ``--repeat`` rounds; the machines are shared):

1. The eight tables of a dataset (default: the shipped ``quick``), cold (``cache=False``: every archive read,
   hashed and decoded), beside the time to walk the same archives' records with ``mcap``'s stream reader
   with CRC checks (each file read from disk in both), and their ratio (the issue's target: 0.5 or less).
2. Warm loads from the Parquet cache: all eight tables as DataFrames, and as LazyFrames (the scans, then
   collected).
3. A million movements into a table: a synthetic archive (real event types, random policies and outcomes,
   flushed every 10,000 movements as a long run would be) written once to ``--million-archive``, then
   ``read_archive`` + ``tables`` (target: 2 s or less), beside the same stream-reader walk.
4. Peak memory of building the tables (each in a fresh ``python -P`` process: its peak RSS minus its peak
   before, polars and the package imported, against the tables' in-memory size; target: at most twice).
5. Archive size per 10,000 movements (the dataset's archives, and the synthetic one).

    python benchmarks/bench_tables.py [--dataset quick] [--repeat 5] [--million 1000000]

The datasets and the tables' cache go to a temporary ``XDG_CACHE_HOME`` (the user's cache is not touched).
"""

from __future__ import annotations

import argparse
import io
import json
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

# VmHWM, not ru_maxrss: on Linux a child's ru_maxrss starts at its parent's (it survives exec)
MEMORY_PROBE = """
import json, sys
from pathlib import Path
import polars as pl
from sgim_repro.archive.reader import read_archive
from sgim_repro.archive.tables import tables
from sgim_repro.datasets import load
def hwm():
    return int(open("/proc/self/status").read().split("VmHWM:")[1].split()[0])
what, arg = sys.argv[1], sys.argv[2]
ds = load(arg, cache=False) if what == "dataset" else None
before = hwm()
tabs = ds.tables() if ds is not None else tables([read_archive(Path(arg))])
print(json.dumps({"peak_kb": hwm() - before, "tables_bytes": sum(t.estimated_size() for t in tabs.values())}))
"""


def walk(paths: list[Path]) -> int:
    """Every record of the archives with mcap's stream reader, CRCs checked; the number of records."""
    from mcap.stream_reader import StreamReader

    n = 0
    for p in paths:
        for _ in StreamReader(io.BytesIO(p.read_bytes()), validate_crcs=True).records:
            n += 1
    return n


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def synthetic_archive(path: Path, n: int) -> None:
    """``n`` movement events (bench_logging's: random policies and outcomes) between a start and an end."""
    from sgim_repro.archive.writer import McapSink
    from sgim_repro.events import Movement, RunFinished, RunStarted

    rng = np.random.default_rng(0)
    pol = rng.uniform(-1, 1, (n, 10)).round(15)
    val = np.c_[rng.uniform(-2.5, 2.5, n), rng.uniform(0, 8, n)]
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    tmp.unlink(missing_ok=True)
    sink = McapSink(tmp, flush_every=10_000)
    sink.emit(
        RunStarted(
            algorithm="sgim-acts",
            seed=0,
            strategies=("autonomous",),
            config={},
            config_hash="synthetic",
            world_key="-",
            world_data_hash="-",
            package_version="0",
        )
    )
    for i in range(n):
        sink.emit(
            Movement(
                index=i, episode=i // 10, policy=tuple(pol[i].tolist()), kind="throw", value=tuple(val[i].tolist())
            )
        )
    sink.emit(RunFinished(movements=n, episodes=n // 10, final_errors={"throw": 0.0}, final_mean_error=0.0))
    sink.close()
    os.replace(tmp, path)


def peak_memory(what: str, arg: str) -> dict:
    out = subprocess.run(
        [sys.executable, "-P", "-c", MEMORY_PROBE, what, arg], capture_output=True, text=True, check=True, timeout=600
    )
    return json.loads(out.stdout.strip().splitlines()[-1])


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default="quick", help="a registry name, dataset folder or .tar")
    ap.add_argument("--repeat", type=int, default=5, help="interleaved rounds (medians are printed)")
    ap.add_argument("--million", type=int, default=1_000_000, help="movements in the synthetic archive (0: skip)")
    ap.add_argument(
        "--million-archive",
        type=Path,
        default=Path(tempfile.gettempdir()) / "sgim-repro-bench-1m.mcap",
        help="the synthetic archive (written once, reused while its movement count matches)",
    )
    args = ap.parse_args()
    os.environ["XDG_CACHE_HOME"] = tempfile.mkdtemp(prefix="sgim-bench-cache-")  # before any sgim_repro import

    from sgim_repro.archive.reader import read_archive
    from sgim_repro.archive.tables import tables
    from sgim_repro.datasets import load
    from sgim_repro.datasets.format import Dataset

    ds = load(args.dataset, cache=False)
    paths = [ds.path / r["run"] / "events.mcap" for r in ds.index["runs"]]
    n_moves = ds.table("runs")["movements"].sum()
    Dataset(ds.path, ds.index, cache=True).tables()  # the cache, for the warm loads

    def lazy_all() -> None:
        for lf in Dataset(ds.path, ds.index).tables(lazy=True).values():
            lf.collect()

    rounds: dict[str, list[float]] = {"walk": [], "cold": [], "warm": [], "lazy scans": [], "lazy collected": []}
    for _ in range(args.repeat):
        rounds["walk"].append(timed(lambda: walk(paths)))
        rounds["cold"].append(timed(lambda: Dataset(ds.path, ds.index, cache=False).tables()))
        rounds["warm"].append(timed(lambda: Dataset(ds.path, ds.index).tables()))
        rounds["lazy scans"].append(timed(lambda: Dataset(ds.path, ds.index).tables(lazy=True)))
        rounds["lazy collected"].append(timed(lazy_all))
    med = {k: statistics.median(v) for k, v in rounds.items()}
    size = sum(p.stat().st_size for p in paths)
    print(f"{ds.name}: {len(paths)} runs, {n_moves} movements, {walk(paths)} records, archives {size / 1e6:.1f} MB")
    print(f"  {'':44s} {'median s':>9s} {'x walk':>7s}   (all rounds)")
    labels = {
        "walk": "walk the records (mcap stream reader, CRCs)",
        "cold": "eight tables, cold (no Parquet cache)",
        "warm": "eight tables, warm (from the Parquet cache)",
        "lazy scans": "eight LazyFrames (cache checked, scans)",
        "lazy collected": "eight LazyFrames, collected",
    }
    for k, label in labels.items():
        print(f"  {label:44s} {med[k]:9.3f} {med[k] / med['walk']:7.2f}   ({' '.join(f'{t:.2f}' for t in rounds[k])})")
    print(f"  cold / walk = {med['cold'] / med['walk']:.2f} (target 0.5 or less)")
    print(f"  archive size per 10,000 movements: {size / n_moves * 1e4 / 1e6:.2f} MB")
    mem = peak_memory("dataset", str(ds.path))
    print(
        f"  peak memory of the cold tables: +{mem['peak_kb'] / 1e3:.0f} MB for {mem['tables_bytes'] / 1e6:.0f} MB of tables "
        f"({mem['peak_kb'] * 1024 / mem['tables_bytes']:.2f}x; target 2 or less)"
    )

    if args.million:
        big = args.million_archive
        if not big.is_file() or read_archive(big).count("movement") != args.million:
            t = timed(lambda: synthetic_archive(big, args.million))
            print(f"wrote {big} ({args.million} movements) in {t:.0f} s")
        one: dict[str, list[float]] = {"walk": [], "table": []}
        for _ in range(max(1, min(args.repeat, 3))):
            one["walk"].append(timed(lambda: walk([big])))
            one["table"].append(timed(lambda: tables([read_archive(big)])["movements"]))
        wm, tm = statistics.median(one["walk"]), statistics.median(one["table"])
        size = big.stat().st_size
        print(
            f"{args.million} movements, synthetic archive {size / 1e6:.0f} MB ({size / args.million * 1e4 / 1e6:.2f} MB per 10k)"
        )
        print(
            f"  walk the records (mcap stream reader, CRCs) {wm:8.2f} s   ({' '.join(f'{t:.2f}' for t in one['walk'])})"
        )
        print(
            f"  read_archive + movements table           {tm:8.2f} s   ({' '.join(f'{t:.2f}' for t in one['table'])}); "
            f"x walk {tm / wm:.2f} (target 2 s or less)"
        )
        mem = peak_memory("archive", str(big))
        print(
            f"  peak memory: +{mem['peak_kb'] / 1e3:.0f} MB for {mem['tables_bytes'] / 1e6:.0f} MB of tables "
            f"({mem['peak_kb'] * 1024 / mem['tables_bytes']:.2f}x; target 2 or less)"
        )


if __name__ == "__main__":
    main()
