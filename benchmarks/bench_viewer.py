"""The cost of a live Rerun view: a run with the archive alone against the archive teed with the Rerun sink.

SGIM-ACTS, 10,000 movements, in one process, the sink set up as ``sgim-repro run --viewer`` does (the
default :class:`~sgim_repro.viewers.rerun_sink.RerunSink`: rows sent at every evaluation, the first movement
of each episode re-executed in the trace worker, episodes animated from mid-run):

* ``archive``: the MCAP archive alone (the baseline);
* ``archive + rerun, .rrd``: and the recording saved to a file (``--viewer save``);
* ``archive + rerun, served``: and the recording streamed to a Rerun server started on loopback
  (``--viewer serve``; the server is another process and shares the machine's cores);
* ``archive + rerun, traces in process``: the .rrd, re-executing movements in the run's own process.

The configurations are interleaved, ``--repeats`` times, in a rotating order (the machines are shared);
printed: the minimum and median wall time of each, its CPU time (this process: the run, the sinks'
threads; not the trace worker or server), and the ratios to the archive alone. The target: a live view
within 10% of the archive alone.

    python -P benchmarks/bench_viewer.py [--movements 10000] [--repeats 5]
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time
from pathlib import Path

from sgim_repro.archive.writer import McapSink
from sgim_repro.experiment import RunConfig, load_world, run
from sgim_repro.sinks import Tee


def timed(cfg, world, sink) -> tuple[float, float]:
    """(wall seconds, CPU seconds of this process) of one run into ``sink``, closing included."""
    w0, c0 = time.perf_counter(), time.process_time()
    run(cfg, 0, sink, world=world)
    sink.close()
    return time.perf_counter() - w0, time.process_time() - c0


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--movements", type=int, default=10_000)
    ap.add_argument("--repeats", type=int, default=5)
    args = ap.parse_args()
    from sgim_repro.viewers import serve
    from sgim_repro.viewers.rerun_sink import RerunSink, recording

    cfg = RunConfig(movements=args.movements)
    world = load_world(cfg)
    server = serve.start_server(port=0, web_port=0)
    try:
        with tempfile.TemporaryDirectory() as tmp:
            d = Path(tmp)

            def archive(name: str) -> McapSink:
                (d / f"{name}.mcap").unlink(missing_ok=True)
                return McapSink(d / f"{name}.mcap")

            def rrd(name: str) -> Path:
                (d / f"{name}.rrd").unlink(missing_ok=True)
                return d / f"{name}.rrd"

            configs = {
                "archive": lambda: archive("a"),
                "archive + rerun, .rrd": lambda: Tee(archive("b"), RerunSink(recording("b", "save", rrd("b")), world)),
                "archive + rerun, served": lambda: Tee(
                    archive("c"), RerunSink(recording("c", "serve", server=server), world)
                ),
                "archive + rerun, traces in process": lambda: Tee(
                    archive("e"), RerunSink(recording("e", "save", rrd("e")), world, trace_in_worker=False)
                ),
            }
            names = list(configs)
            times: dict[str, list[tuple[float, float]]] = {n: [] for n in names}
            timed(cfg, world, configs["archive"]())  # warm-up (imports, caches), not counted
            for r in range(args.repeats):
                for n in names[r % len(names) :] + names[: r % len(names)]:
                    times[n].append(timed(cfg, world, configs[n]()))
            rrd_size = (d / "b.rrd").stat().st_size
    finally:
        server.stop()

    base_min = min(w for w, _ in times["archive"])
    base_med = statistics.median(w for w, _ in times["archive"])
    base_cpu = min(c for _, c in times["archive"])
    print(f"sgim-acts, {args.movements} movements, {args.repeats} interleaved repeats")
    print(
        f"{'sinks':36s} {'min s':>7s} {'median s':>9s} {'CPU s':>7s} {'x archive (min)':>16s} {'(median)':>9s} {'(CPU)':>7s}"
    )
    for n in names:
        ws, cs = [w for w, _ in times[n]], [c for _, c in times[n]]
        print(
            f"{n:36s} {min(ws):7.2f} {statistics.median(ws):9.2f} {min(cs):7.2f} "
            f"{min(ws) / base_min:16.3f} {statistics.median(ws) / base_med:9.3f} {min(cs) / base_cpu:7.3f}"
        )
    live = min(w for w, _ in times["archive + rerun, .rrd"]) / base_min
    print(f"live view (.rrd) vs archive alone: {live:.3f} ({'within' if live <= 1.10 else 'NOT within'} 10%)")
    print(f".rrd of the live view: {rrd_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
