"""Wall time of the whole paper protocol (9 algorithms x 10 seeds x 10,000 movements) on local processes.

Each run is recorded to a temporary folder (as `sgim-repro run` does) and deleted afterwards. Prints
the wall time, the summed run time and their ratio (the parallel speed-up), and the nine final errors.

    python benchmarks/bench_protocol.py [--seeds 10] [--movements 10000] [--jobs 2]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from multiprocessing import Pool
from pathlib import Path

import numpy as np

from sgim_repro.experiment import ALGORITHMS, RunConfig
from sgim_repro.runner import run_to_dir


def _job(args: tuple[str, int, int, str]) -> tuple[str, int, dict, float]:
    algorithm, seed, movements, out = args
    r = run_to_dir(RunConfig(algorithm=algorithm, movements=movements), seed, Path(out))
    return algorithm, seed, r.final.final_errors, r.seconds


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--movements", type=int, default=10_000)
    ap.add_argument("--jobs", type=int, default=2)
    args = ap.parse_args()
    with tempfile.TemporaryDirectory() as out:
        jobs = [(a, s, args.movements, out) for s in range(args.seeds) for a in ALGORITHMS]
        t0 = time.perf_counter()
        with Pool(args.jobs) as pool:
            results = pool.map(_job, jobs, chunksize=1)
        wall = time.perf_counter() - t0
    busy = sum(r[3] for r in results)
    print(
        f"{len(jobs)} runs of {args.movements} movements, {args.jobs} processes: wall {wall:.0f} s, "
        f"summed run time {busy:.0f} s, speed-up {busy / wall:.2f}"
    )
    print(f"{'algorithm':12s} {'mean':>16s} {'throw':>16s} {'place':>16s}")
    for a in ALGORITHMS:
        errs = [r[2] for r in results if r[0] == a]
        th = np.array([e["throw"] for e in errs])
        pl = np.array([e["place"] for e in errs])
        f = lambda v: f"{v.mean():.4f} ± {v.std(ddof=1) if len(v) > 1 else 0.0:.4f}"  # noqa: E731
        print(f"{a:12s} {f((th + pl) / 2):>16s} {f(th):>16s} {f(pl):>16s}")


if __name__ == "__main__":
    main()
