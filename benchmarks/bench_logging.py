"""Logging overhead and archive size, and loading a large archive into polars.

1. SGIM-ACTS, 10,000 movements, three ways in the same process: no sink (events discarded), the MCAP
   archive, and the archive teed with the Rerun sink saving an .rrd. Prints wall times and ratios to
   the bare run, and the archive's size per 10k movements.
2. A synthetic archive of 1M movement events (real policies and outcomes drawn at random; writing it
   needs no simulation), read back with CRC validation and loaded into the polars ``movements`` table.

    python benchmarks/bench_logging.py [--movements 10000] [--load 1000000]
"""

from __future__ import annotations

import argparse
import resource
import sys
import tempfile
import time
from pathlib import Path

from sgim_repro.archive.reader import read_archive
from sgim_repro.archive.tables import tables
from sgim_repro.archive.writer import McapSink
from sgim_repro.experiment import RunConfig, load_world, run
from sgim_repro.sinks import Tee

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared helpers (also under -P)
from shared import synthetic_archive


class _Null:
    def emit(self, event) -> None:
        pass

    def close(self) -> None:
        pass


def timed_run(cfg, world, sink) -> float:
    t0 = time.perf_counter()
    run(cfg, 0, sink, world=world)
    sink.close()
    return time.perf_counter() - t0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--movements", type=int, default=10_000)
    ap.add_argument("--load", type=int, default=1_000_000)
    ap.add_argument("--repeats", type=int, default=3)
    args = ap.parse_args()
    from sgim_repro.viewers.rerun_sink import RerunSink, recording

    cfg = RunConfig(movements=args.movements)
    world = load_world(cfg)
    with tempfile.TemporaryDirectory() as tmp:
        d = Path(tmp)
        times: dict[str, list[float]] = {"none": [], "archive": [], "both": [], "in process": []}
        for _ in range(args.repeats):  # interleaved, the minimum of each: the machines are shared
            for f in (d / "a.mcap", d / "b.mcap", d / "c.mcap", d / "b.rrd", d / "c.rrd"):
                f.unlink(missing_ok=True)
            times["none"].append(timed_run(cfg, world, _Null()))
            times["archive"].append(timed_run(cfg, world, McapSink(d / "a.mcap")))
            rr_sink = RerunSink(recording("bench", "save", d / "b.rrd"), world)
            times["both"].append(timed_run(cfg, world, Tee(McapSink(d / "b.mcap"), rr_sink)))
            rr_sink = RerunSink(recording("bench", "save", d / "c.rrd"), world, trace_in_worker=False)
            times["in process"].append(timed_run(cfg, world, Tee(McapSink(d / "c.mcap"), rr_sink)))
        bare, arch, both, inproc = (min(v) for v in times.values())
        size = (d / "a.mcap").stat().st_size
        rrd = (d / "b.rrd").stat().st_size
        print(f"sgim-acts, {args.movements} movements")
        print(f"{'sinks':30s} {'seconds':>8s} {'x bare':>7s}")
        rows = (
            ("none", bare),
            ("archive", arch),
            ("archive + rerun (.rrd)", both),
            ("  the same, traces in process", inproc),
        )
        for name, sec in rows:
            print(f"{name:30s} {sec:8.2f} {sec / bare:7.3f}")
        print(
            f"archive + rerun vs archive alone: {both / arch:.3f} (traces re-executed in process: {inproc / arch:.3f})"
        )
        print(
            f"archive: {size / 1e6:.2f} MB ({size / args.movements * 1e4 / 1e6:.2f} MB per 10k movements); .rrd {rrd / 1e6:.2f} MB"
        )

        n = args.load
        big = d / "big.mcap"
        t0 = time.perf_counter()
        synthetic_archive(big, n)
        write = time.perf_counter() - t0
        rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        t0 = time.perf_counter()
        arc = read_archive(big)
        read = time.perf_counter() - t0
        t0 = time.perf_counter()
        m = tables([arc])["movements"]
        load = time.perf_counter() - t0
        rss1 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
        print(
            f"{n} movement events: write {write:.1f} s, {big.stat().st_size / 1e6:.0f} MB; read with CRCs {read:.1f} s; "
            f"polars table {load:.1f} s ({m.height} rows, {m.estimated_size() / 1e6:.0f} MB); peak RSS +{(rss1 - rss0) / 1e3:.0f} MB"
        )


if __name__ == "__main__":
    main()
