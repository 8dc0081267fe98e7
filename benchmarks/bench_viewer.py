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
printed: the minimum and median wall time of each, its CPU time (this process: the run and the sinks'
threads; not the trace worker or server) and the CPU time of the run's own thread, the wall and CPU time
spent inside the Rerun sink's ``emit`` and ``close`` (what the view takes from the run's thread), and the
ratios to the archive alone. The target: a live view within 10% of the archive alone. On a loaded machine (``uptime``) the end-to-end
ratios also measure the load: the trace worker and the server are processes of their own, competing
for the cores with whatever else runs.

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


class Clocked:
    """A sink wrapper that adds up the wall time and this thread's CPU time spent in its sink's ``emit`` and
    ``close``: what a sink takes from the run's own thread."""

    def __init__(self, sink) -> None:
        self.sink, self.seconds, self.cpu = sink, 0.0, 0.0

    def emit(self, event) -> None:
        t, c = time.perf_counter(), time.thread_time()
        self.sink.emit(event)
        self.seconds += time.perf_counter() - t
        self.cpu += time.thread_time() - c

    def close(self) -> None:
        t, c = time.perf_counter(), time.thread_time()
        self.sink.close()
        self.seconds += time.perf_counter() - t
        self.cpu += time.thread_time() - c


def timed(cfg, world, sinks: list[Clocked]) -> tuple[float, float, float, float, float]:
    """(wall s, CPU s of this process, CPU s of the run's thread, wall s and thread CPU s inside the Rerun
    sink) of one run into ``sinks`` (the first the archive, the second, if any, the Rerun sink)."""
    sink = sinks[0] if len(sinks) == 1 else Tee(*sinks)
    w0, c0, t0 = time.perf_counter(), time.process_time(), time.thread_time()
    run(cfg, 0, sink, world=world)
    sink.close()
    rr_wall = sum(s.seconds for s in sinks[1:])
    rr_cpu = sum(s.cpu for s in sinks[1:])
    return time.perf_counter() - w0, time.process_time() - c0, time.thread_time() - t0, rr_wall, rr_cpu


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

            def archive(name: str) -> Clocked:
                (d / f"{name}.mcap").unlink(missing_ok=True)
                return Clocked(McapSink(d / f"{name}.mcap"))

            def rrd(name: str) -> Path:
                (d / f"{name}.rrd").unlink(missing_ok=True)
                return d / f"{name}.rrd"

            configs = {
                "archive": lambda: [archive("a")],
                "archive + rerun, .rrd": lambda: [
                    archive("b"),
                    Clocked(RerunSink(recording("b", "save", rrd("b")), world)),
                ],
                "archive + rerun, served": lambda: [
                    archive("c"),
                    Clocked(RerunSink(recording("c", "serve", server=server), world)),
                ],
                "archive + rerun, traces in process": lambda: [
                    archive("e"),
                    Clocked(RerunSink(recording("e", "save", rrd("e")), world, trace_in_worker=False)),
                ],
            }
            names = list(configs)
            times: dict[str, list[tuple[float, ...]]] = {n: [] for n in names}
            timed(cfg, world, configs["archive"]())  # warm-up (imports, caches), not counted
            for r in range(args.repeats):
                for n in names[r % len(names) :] + names[: r % len(names)]:
                    times[n].append(timed(cfg, world, configs[n]()))
            rrd_size = (d / "b.rrd").stat().st_size
    finally:
        server.stop()

    def col(n: str, i: int) -> list[float]:
        return [r[i] for r in times[n]]

    med = statistics.median
    base_wall, base_med, base_thread = min(col("archive", 0)), med(col("archive", 0)), min(col("archive", 2))
    print(
        f"sgim-acts, {args.movements} movements, {args.repeats} interleaved repeats (seconds; ratios to the archive alone)"
    )
    head = ("wall min", "wall med", "proc CPU", "thread CPU", "in rerun", "rerun CPU", "x wall", "x med", "x thread")
    print(f"{'sinks':36s} " + " ".join(f"{h:>10s}" for h in head))
    for n in names:
        cells = (
            min(col(n, 0)),
            med(col(n, 0)),
            min(col(n, 1)),
            min(col(n, 2)),
            med(col(n, 3)),
            med(col(n, 4)),
            min(col(n, 0)) / base_wall,
            med(col(n, 0)) / base_med,
            min(col(n, 2)) / base_thread,
        )
        print(f"{n:36s} " + " ".join(f"{v:10.{3 if i >= 6 else 2}f}" for i, v in enumerate(cells)))
    live = "archive + rerun, .rrd"
    inside, inside_cpu = med(col(live, 3)), med(col(live, 4))
    print(
        f"live view (.rrd): {inside:.2f} s wall ({inside_cpu:.2f} s CPU) inside the Rerun sink per run = "
        f"{inside / base_wall:.1%} ({inside_cpu / base_thread:.1%} of the run thread's CPU) of the archive-alone run "
        f"({base_wall:.2f} s); end to end x{min(col(live, 0)) / base_wall:.3f} (min), x{med(col(live, 0)) / base_med:.3f} (median)"
    )
    print(f".rrd of the live view: {rrd_size / 1e6:.2f} MB")


if __name__ == "__main__":
    main()
