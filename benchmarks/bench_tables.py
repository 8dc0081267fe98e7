"""Tables at the speed of the data (issues 14, 27): a dataset's eight tables cold and cached, a million movements
into a table, peak memory, archive size.

In one run, on one machine, interleaved (the median of ``--repeat`` rounds; the machines are shared):

1. The eight tables of a dataset (default: the shipped ``quick``), cold (``cache=False``: every archive read,
   hashed and decoded), beside the time to walk the same archives' records with ``mcap``'s stream reader
   with CRC checks (each file read from disk in both), and their ratio (issue 27's target: 0.5 or less):
   the ratio of the medians, each round's own, a 95% bootstrap interval over the rounds, and what else ran on
   the machine meanwhile (other processes' CPU and steal, from ``/proc/stat``).
2. Warm loads from the Parquet cache: all eight tables as DataFrames, and as LazyFrames (the scans, then
   collected).
3. The dataset's runs re-written in the current record schema (4: each event table's columnar copy attached
   as Parquet; its tables come from the copy) and in schema 3 (no copy: its tables come from its messages,
   each decoded and checked by msgspec): cold tables against the walk, and the archives' size per 10,000
   movements (target: 2 MB or less, copy included), the copy's share.
4. A million movements into a table: a synthetic archive (real event types, random policies and outcomes,
   flushed every 10,000 movements as a long run would be) written once to ``--million-archive``, then
   ``tables([path])`` (target: 1 s or less), beside the same stream-reader walk, ``read_archive`` alone, and
   the tables from its messages instead of its copy.
5. Peak memory of building the tables (each in a fresh ``python -P`` process: its peak RSS minus its peak
   before, polars and the package imported, against the tables' in-memory size), in a fresh process and
   after a warm-up on one archive.

Parts 1, 3 and 4 each say what else ran on the machine during their rounds.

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

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared helpers (also under -P)
from shared import rewritten, synthetic_archive

# VmHWM, not ru_maxrss: on Linux a child's ru_maxrss starts at its parent's (it survives exec). Measured twice:
# in a fresh process (polars' first query sets up its thread pool and allocator arenas, a fixed cost), and
# after a warm-up on one archive of the same kind (what scales with the data).
MEMORY_PROBE = """
import json, sys
from pathlib import Path
import polars as pl
from sgim_repro.archive.reader import read_archive
from sgim_repro.archive.tables import tables
from sgim_repro.datasets import load
def hwm():
    return int(open("/proc/self/status").read().split("VmHWM:")[1].split()[0])
what, arg, warm = sys.argv[1], sys.argv[2], sys.argv[3] == "warm"
ds = load(arg, cache=False) if what == "dataset" else None
if what == "one":  # a fresh process's setup: the dataset's first archive alone (polars' first queries, threads)
    whole = load(arg, cache=False)
    one = whole.path / whole.index["runs"][0]["run"] / "events.mcap"
if warm:
    first = ds.path / ds.index["runs"][0]["run"] / "events.mcap" if ds is not None else None
    tables([read_archive(first)]) if first is not None else pl.DataFrame({"x": [1]}).lazy().collect()
before = hwm()
tabs = ds.tables() if ds is not None else tables([read_archive(one)] if what == "one" else [Path(arg)])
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


def rewrite(paths: list[Path], root: Path, version: int | None = None) -> list[Path]:
    """Each archive's events written again by today's writer under ``root``, in schema ``version`` (default:
    the current one)."""
    out = []
    for p in paths:
        (root / p.parent.name).mkdir(parents=True)
        out.append(rewritten(p, root / p.parent.name / "events.mcap", version))
    return out


def from_messages(paths: list[Path]) -> None:
    """The tables of archives built from their messages, their columnar copies ignored."""
    from sgim_repro.archive.reader import read_archive
    from sgim_repro.archive.tables import tables

    def bare(p: Path):
        arc = read_archive(p)
        arc.attachments = {}
        return arc

    tables(bare(p) for p in paths)


def timed(fn) -> float:
    t0 = time.perf_counter()
    fn()
    return time.perf_counter() - t0


def interval(num: list[float], den: list[float], n: int = 4000) -> tuple[float, float]:
    """A 95% bootstrap interval of median(num) / median(den), the rounds resampled in pairs (a fixed seed: the
    same rounds give the same interval)."""
    import numpy as np

    a, b = np.asarray(num), np.asarray(den)
    pick = np.random.default_rng(0).integers(0, len(a), (n, len(a)))
    r = np.median(a[pick], axis=1) / np.median(b[pick], axis=1)
    return float(np.quantile(r, 0.025)), float(np.quantile(r, 0.975))


def machine() -> tuple[float, float, float]:
    """The whole machine's (busy, steal, total) core-seconds since boot, from ``/proc/stat`` (zeros where there
    is none): to say how much else ran beside the rounds."""
    try:
        with open("/proc/stat") as f:
            v = [int(x) for x in f.readline().split()[1:9]]
    except (OSError, ValueError):
        return 0.0, 0.0, 0.0
    v += [0] * (8 - len(v))
    hz = os.sysconf("SC_CLK_TCK")
    return (sum(v) - v[3] - v[4] - v[7]) / hz, v[7] / hz, sum(v) / hz  # idle, iowait and steal are not busy


def beside(before: tuple[float, float, float], ours: float) -> str:
    """What else ran on the machine since ``before``, in words (``ours``: this process's CPU seconds then)."""
    busy, steal, total = (a - b for a, b in zip(machine(), before, strict=True))
    if total <= 0:
        return "the machine's load is unknown here (no /proc/stat)"
    return (
        f"this process {ours:.1f} core-s, the machine's other processes {max(0.0, busy - ours):.1f} core-s, "
        f"steal {100 * steal / total:.0f}% (over {total / (os.cpu_count() or 1):.0f} s)"
    )


def probe(what: str, arg: str, warm: str) -> dict:
    """MEMORY_PROBE's measure in a fresh process."""
    res = subprocess.run(
        [sys.executable, "-P", "-c", MEMORY_PROBE, what, arg, warm],
        capture_output=True,
        text=True,
        check=True,
        timeout=900,
    )
    return json.loads(res.stdout.strip().splitlines()[-1])


def peak_memory(what: str, arg: str) -> str:
    """The peak memory of building tables, in words: fresh process, then warmed up (see MEMORY_PROBE); for a
    dataset, also a fresh process's setup (its first archive alone)."""
    out = []
    for warm in ("fresh", "warm"):
        m = probe(what, arg, warm)
        tab = m["tables_bytes"]
        out.append(f"{warm} process +{m['peak_kb'] / 1024:.0f} MiB ({m['peak_kb'] * 1024 / tab:.2f}x)")
        if warm == "fresh":
            out.insert(0, f"for {tab / 2**20:.0f} MiB of tables:")
    if what == "dataset":
        one = probe("one", arg, "fresh")
        out.append(
            f"(target 2x or less; a fresh process's setup: +{one['peak_kb'] / 1024:.0f} MiB for the first "
            f"archive's {one['tables_bytes'] / 2**20:.1f} MiB of tables)"
        )
        return " ".join(out)
    return " ".join(out) + " (target 2x or less)"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--dataset", default="quick", help="a registry name, dataset folder or .tar")
    ap.add_argument("--repeat", type=int, default=5, help="interleaved rounds (medians are printed)")
    ap.add_argument("--million", type=int, default=1_000_000, help="movements in the synthetic archive (0: skip)")
    ap.add_argument(
        "--million-archive",
        type=Path,
        default=Path(tempfile.gettempdir()) / "sgim-repro-bench-1m.mcap",
        help="the synthetic archive (written once, reused while its movement count and schema match)",
    )
    args = ap.parse_args()
    with tempfile.TemporaryDirectory(prefix="sgim-bench-cache-") as cache:
        os.environ["XDG_CACHE_HOME"] = cache  # before any sgim_repro import
        run(args)


def run(args: argparse.Namespace) -> None:
    from sgim_repro.archive.reader import read_archive
    from sgim_repro.archive.tables import tables
    from sgim_repro.datasets import load
    from sgim_repro.datasets.format import Dataset
    from sgim_repro.events import SCHEMA_VERSION

    ds = load(args.dataset, cache=False)
    paths = [ds.path / r["run"] / "events.mcap" for r in ds.index["runs"]]
    n_moves = ds.table("runs")["movements"].sum()
    versions = sorted({read_archive(p).started().schema_version for p in paths})
    Dataset(ds.path, ds.index, cache=True).tables()  # the cache, for the warm loads

    def lazy_all() -> None:
        for lf in Dataset(ds.path, ds.index).tables(lazy=True).values():
            lf.collect()

    rounds: dict[str, list[float]] = {"walk": [], "cold": [], "warm": [], "lazy scans": [], "lazy collected": []}
    load0, cpu0 = machine(), time.process_time()
    for _ in range(args.repeat):
        rounds["walk"].append(timed(lambda: walk(paths)))
        rounds["cold"].append(timed(lambda: Dataset(ds.path, ds.index, cache=False).tables()))
        rounds["warm"].append(timed(lambda: Dataset(ds.path, ds.index).tables()))
        rounds["lazy scans"].append(timed(lambda: Dataset(ds.path, ds.index).tables(lazy=True)))
        rounds["lazy collected"].append(timed(lazy_all))
    load = beside(load0, time.process_time() - cpu0)
    med = {k: statistics.median(v) for k, v in rounds.items()}
    size = sum(p.stat().st_size for p in paths)
    print(
        f"{ds.name}: {len(paths)} runs, {n_moves} movements, {walk(paths)} records, "
        f"archives {size / 1e6:.1f} MB, record schema {', '.join(map(str, versions))}"
    )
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
    ratios = [c / w for c, w in zip(rounds["cold"], rounds["walk"], strict=True)]
    lo, hi = interval(rounds["cold"], rounds["walk"])
    print(
        f"  cold / walk = {med['cold'] / med['walk']:.2f} (target 0.5 or less); per round: "
        f"{' '.join(f'{r:.2f}' for r in ratios)} ({sum(r <= 0.5 for r in ratios)} of {len(ratios)} at 0.5 or "
        f"under); 95% bootstrap interval of the ratio of the medians: {lo:.2f}-{hi:.2f}"
    )
    print(f"  during these rounds: {load}")
    print(f"  archive size per 10,000 movements: {size / n_moves * 1e4 / 1e6:.2f} MB")
    print(f"  peak memory of the cold tables {peak_memory('dataset', str(ds.path))}")

    with tempfile.TemporaryDirectory(prefix="sgim-bench-rewrite-") as tmp:
        now, v3 = rewrite(paths, Path(tmp) / "now"), rewrite(paths, Path(tmp) / "v3", 3)
        r: dict[str, list[float]] = {"walk": [], "copy": [], "messages": []}
        load0, cpu0 = machine(), time.process_time()
        for _ in range(args.repeat):
            r["walk"].append(timed(lambda: walk(now)))
            r["copy"].append(timed(lambda: tables(now)))
            r["messages"].append(timed(lambda: tables(v3)))
        load = beside(load0, time.process_time() - cpu0)
        m = {k: statistics.median(v) for k, v in r.items()}
        sizes = {"now": sum(p.stat().st_size for p in now), "v3": sum(p.stat().st_size for p in v3)}
        copy = sum(len(b) for p in now for b in read_archive(p).attachments.values())
        print(f"the same runs written in record schema {SCHEMA_VERSION} (columnar copy) and 3 (messages alone):")
        for k, label in (
            ("walk", f"walk the schema-{SCHEMA_VERSION} records"),
            ("copy", f"eight tables, cold, schema {SCHEMA_VERSION} (the copy)"),
            ("messages", "eight tables, cold, schema 3 (messages)"),
        ):
            print(f"  {label:44s} {m[k]:9.3f} {m[k] / m['walk']:7.2f}   ({' '.join(f'{t:.2f}' for t in r[k])})")
        per = {k: v / n_moves * 1e4 / 1e6 for k, v in sizes.items()}
        print(
            f"  archive size per 10,000 movements: schema {SCHEMA_VERSION} {per['now']:.2f} MB (target 2 MB or "
            f"less; its copy {copy / n_moves * 1e4 / 1e6:.2f} MB, {100 * copy / sizes['now']:.0f}%), schema 3 "
            f"{per['v3']:.2f} MB"
        )
        print(f"  during these rounds: {load}")

    if args.million:
        big = args.million_archive
        mark = big.with_name(big.name + ".movements")  # written after the archive: it is whole
        key = f"{args.million} movements, schema {SCHEMA_VERSION}"  # another schema's archive is written again
        if not big.is_file() or not mark.is_file() or mark.read_text().strip() != key:
            t = timed(lambda: synthetic_archive(big, args.million))
            mark.write_text(f"{key}\n")
            print(f"wrote {big} ({args.million} movements) in {t:.0f} s")
        one: dict[str, list[float]] = {"walk": [], "file": [], "read": [], "messages": []}
        load0, cpu0 = machine(), time.process_time()
        for _ in range(max(1, min(args.repeat, 3))):
            one["walk"].append(timed(lambda: walk([big])))
            one["file"].append(timed(lambda: tables([big])))
            one["read"].append(timed(lambda: read_archive(big)))
            one["messages"].append(timed(lambda: from_messages([big])))
        load = beside(load0, time.process_time() - cpu0)
        m1 = {k: statistics.median(v) for k, v in one.items()}
        size = big.stat().st_size
        print(
            f"{args.million} movements, synthetic archive {size / 1e6:.0f} MB ({size / args.million * 1e4 / 1e6:.2f} MB per 10k)"
        )
        labels = {
            "walk": "walk the records (mcap stream reader, CRCs)",
            "file": "tables([path]): read + tables from the copy",
            "read": "read_archive alone (fast walk, CRCs)",
            "messages": "read + tables from the messages (no copy)",
        }
        for k, label in labels.items():
            print(f"  {label:44s} {m1[k]:8.2f} s   ({' '.join(f'{t:.2f}' for t in one[k])})")
        print(
            f"  into a table: tables([path]) {m1['file']:.2f} s (target 1 s or less), x walk {m1['file'] / m1['walk']:.2f}; "
            f"from the messages {m1['messages']:.2f} s"
        )
        print(f"  during these rounds: {load}")
        print(f"  peak memory of tables([path]) {peak_memory('archive', str(big))}")


if __name__ == "__main__":
    main()
