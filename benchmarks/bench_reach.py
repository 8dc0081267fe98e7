"""SAGG-RIAC (and random exploration, for reference) on the reaching arm: error after 5,000 and 20,000
movements, and speed, so anyone can compare with other SAGG-RIAC implementations.

    python benchmarks/bench_reach.py [--seeds 3]
"""

from __future__ import annotations

import argparse
import time

import numpy as np

from sgim_repro.events import Evaluation
from sgim_repro.experiment import RunConfig, load_world, run
from sgim_repro.sinks import MemorySink


class _Evals(MemorySink):
    def emit(self, event) -> None:
        if isinstance(event, Evaluation):
            self.events.append(event)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=3)
    args = ap.parse_args()
    print(f"{'algorithm':10s} {'error @5k':>16s} {'error @20k':>16s} {'movements/s':>12s}")
    for algorithm in ("sagg-riac", "random"):
        cfg = RunConfig(algorithm=algorithm, env="reach", movements=20_000, eval_every=5_000)
        world = load_world(cfg)
        at5, at20, speed = [], [], []
        for seed in range(args.seeds):
            sink = _Evals()
            t0 = time.perf_counter()
            run(cfg, seed, sink, world=world)
            speed.append(20_000 / (time.perf_counter() - t0))
            by = {e.movement: e.mean_error for e in sink.events}
            at5.append(by[5_000])
            at20.append(by[20_000])
        f = lambda v: f"{np.mean(v):.4f} ± {np.std(v, ddof=1) if len(v) > 1 else 0:.4f}"  # noqa: E731
        print(f"{algorithm:10s} {f(at5):>16s} {f(at20):>16s} {np.mean(speed):12.0f}")
    print("error: mean distance from the 100 benchmark points to the reached hand position, fraction of the diagonal")


if __name__ == "__main__":
    main()
