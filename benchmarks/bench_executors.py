"""The quick protocol (72 runs) on local processes vs a Dask local cluster with 1 and 2 workers, each
from an empty cache, and the overhead per run that Dask adds (measured on the tiny protocol, where
the runs themselves are short).

    python benchmarks/bench_executors.py [--protocol quick]
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

from sgim_repro.analysis.executors import DaskExecutor, LocalExecutor
from sgim_repro.analysis.run_cache import PROTOCOLS, fresh_runs, protocol_config
from sgim_repro.experiment import ALGORITHMS


def timed(protocol: str, make) -> tuple[float, int]:
    cfgs = [protocol_config(protocol, a) for a in ALGORITHMS]
    seeds = PROTOCOLS[protocol]["seeds"]
    with tempfile.TemporaryDirectory() as tmp:
        ex = make()
        try:
            t0 = time.perf_counter()
            recs = fresh_runs(cfgs, seeds, executor=ex, cache_dir=Path(tmp))
            return time.perf_counter() - t0, len(recs)
        finally:
            ex.close()


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--protocol", default="quick", choices=list(PROTOCOLS))
    args = ap.parse_args()
    rows = [
        ("local, 2 processes", lambda: LocalExecutor(2)),
        ("dask, 1 worker", lambda: DaskExecutor(None, workers=1)),
        ("dask, 2 workers", lambda: DaskExecutor(None, workers=2)),
    ]
    results = [(name, *timed(args.protocol, make)) for name, make in rows]
    base = results[0][1]
    print(f"{args.protocol} protocol, {results[0][2]} runs, from an empty cache (cluster start-up included)")
    for name, sec, _ in results:
        print(f"{name:22s} {sec:7.1f} s  {sec / base:5.2f}x local")
    t_local, n = timed("tiny", lambda: LocalExecutor(1))
    t_dask, _ = timed("tiny", lambda: DaskExecutor(None, workers=1))
    print(
        f"tiny protocol, {n} runs, one worker each: local {t_local:.1f} s, dask {t_dask:.1f} s: "
        f"Dask adds {(t_dask - t_local) / n * 1e3:.0f} ms per run (cluster start-up included)"
    )


if __name__ == "__main__":
    main()
