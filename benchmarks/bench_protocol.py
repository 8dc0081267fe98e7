"""Wall time of the whole paper protocol (9 algorithms x 10 seeds x 10,000 movements) on local processes.

Each run is recorded to a temporary folder (as `sgim-repro run` does) and deleted afterwards. Prints
the wall time, the summed run time and CPU time and their ratio to the wall time (the parallel speed-up),
the nine final errors, and the archives' size per 10,000 movements.

``--arm-at REV`` runs the protocol with the tabletop arm as it was at git revision ``REV`` (only
``sgim_repro/env/tabletop.py`` is taken from there, everything else is today's). ``--against REV`` times
today's arm and ``REV``'s in the same command, for a fair comparison on a shared machine: one pass per
seed, the nine runs of that seed with one arm then with the other (the order alternating from seed to
seed), each pass on its own pool; it prints the wall times summed per arm, their ratio, and checks that
both arms wrote byte-identical archives.

    python benchmarks/bench_protocol.py [--seeds 10] [--movements 10000] [--jobs 2] [--arm-at REV | --against REV]
"""

from __future__ import annotations

import argparse
import hashlib
import importlib.util
import multiprocessing
import sys
import tempfile
import time
from pathlib import Path

# Nothing of sgim_repro is imported at module level: a worker may first have to install another revision's
# tabletop module (``_use_arm``) before anything imports today's.
ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "benchmarks"))  # the benchmarks' shared helpers (also under -P)
from shared import tabletop_source  # noqa: E402


def arm_source(rev: str) -> Path:
    """``sgim_repro/env/tabletop.py`` at git revision ``rev``, written to a temporary file."""
    return tabletop_source(rev, "bench-protocol-")


def _use_arm(path: str | None) -> None:
    """Pool initializer: make ``sgim_repro.env.tabletop`` the module at ``path`` (None: today's)."""
    if path is None:
        return
    import sgim_repro.env  # the (empty) package, so that the module's relative imports resolve

    assert "sgim_repro.env.tabletop" not in sys.modules, "today's arm was imported before the swap"
    spec = importlib.util.spec_from_file_location("sgim_repro.env.tabletop", path)
    module = importlib.util.module_from_spec(spec)
    sys.modules["sgim_repro.env.tabletop"] = module
    spec.loader.exec_module(module)
    sgim_repro.env.tabletop = module


def _job(args: tuple[str, int, int, str]) -> tuple[str, int, dict, float, float, str, str, int]:
    from sgim_repro.experiment import RunConfig
    from sgim_repro.run_dirs import run_to_dir

    algorithm, seed, movements, out = args
    c0 = time.process_time()
    r = run_to_dir(RunConfig(algorithm=algorithm, movements=movements), seed, Path(out))
    cpu = time.process_time() - c0
    data = (r.path / "events.mcap").read_bytes()
    arm_file = sys.modules["sgim_repro.env.tabletop"].__file__
    return algorithm, seed, r.final.final_errors, r.seconds, cpu, hashlib.sha256(data).hexdigest(), arm_file, len(data)


def run_pass(algorithms, seeds, movements: int, jobs: int, arm: Path | None) -> tuple[float, list]:
    """Wall time (s) and results of the runs of ``algorithms`` x ``seeds`` on a fresh spawned pool."""
    ctx = multiprocessing.get_context("spawn")  # fresh interpreters: the arm is chosen before any import
    with tempfile.TemporaryDirectory() as out:
        work = [(a, s, movements, out) for s in seeds for a in algorithms]
        with ctx.Pool(jobs, initializer=_use_arm, initargs=(None if arm is None else str(arm),)) as pool:
            pool.map(_noop, range(jobs), chunksize=1)  # interpreters up and imports done before the clock
            t0 = time.perf_counter()
            results = pool.map(_job, work, chunksize=1)
            wall = time.perf_counter() - t0
    expected = str(arm) if arm is not None else str(ROOT / "sgim_repro" / "env" / "tabletop.py")
    used = {r[6] for r in results}
    assert used == {expected}, f"the runs used the arm in {used}, not {expected}"
    return wall, results


def _noop(_: int) -> None:
    import sgim_repro.experiment
    import sgim_repro.run_dirs  # noqa: F401


def print_errors(algorithms, results, movements: int) -> None:
    """The final errors per algorithm, and its archives' size per 10,000 movements (mean and largest)."""
    import numpy as np

    from sgim_repro.events import SCHEMA_VERSION

    print(
        f"{'algorithm':12s} {'mean':>16s} {'throw':>16s} {'place':>16s}   archive MB/10k (schema {SCHEMA_VERSION}) mean, max"
    )
    per10k = 1e4 / movements / 1e6
    for a in algorithms:
        errs = [r[2] for r in results if r[0] == a]
        th = np.array([e["throw"] for e in errs])
        pl = np.array([e["place"] for e in errs])
        mb = np.array([r[7] for r in results if r[0] == a]) * per10k
        f = lambda v: f"{v.mean():.4f} ± {v.std(ddof=1) if len(v) > 1 else 0.0:.4f}"  # noqa: E731
        print(f"{a:12s} {f((th + pl) / 2):>16s} {f(th):>16s} {f(pl):>16s}   {mb.mean():.3f}, {mb.max():.3f}")
    mb = np.array([r[7] for r in results]) * per10k
    print(f"archives: {mb.mean():.3f} MB per 10,000 movements on average, largest {mb.max():.3f}")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", type=int, default=10)
    ap.add_argument("--movements", type=int, default=10_000)
    ap.add_argument("--jobs", type=int, default=2)
    group = ap.add_mutually_exclusive_group()
    group.add_argument("--arm-at", metavar="REV", help="run with the tabletop arm of this git revision")
    group.add_argument("--against", metavar="REV", help="time today's arm and this revision's, interleaved")
    args = ap.parse_args()
    from sgim_repro.experiment import ALGORITHMS

    algorithms = list(ALGORITHMS)
    n_runs = len(algorithms) * args.seeds
    if not args.against:
        arm = arm_source(args.arm_at) if args.arm_at else None
        wall, results = run_pass(algorithms, range(args.seeds), args.movements, args.jobs, arm)
        busy, cpu = sum(r[3] for r in results), sum(r[4] for r in results)
        which = f"the arm at {args.arm_at}" if args.arm_at else "today's arm"
        print(
            f"{n_runs} runs of {args.movements} movements, {args.jobs} processes, {which}: wall {wall:.0f} s, "
            f"summed run time {busy:.0f} s (cpu {cpu:.0f} s), speed-up {busy / wall:.2f}"
        )
        print_errors(algorithms, results, args.movements)
        return
    ref = arm_source(args.against)
    walls = {"today": 0.0, args.against: 0.0}
    results: dict[str, list] = {"today": [], args.against: []}
    for s in range(args.seeds):
        order = [("today", None), (args.against, ref)]
        for name, arm in order if s % 2 == 0 else order[::-1]:
            wall, res = run_pass(algorithms, [s], args.movements, args.jobs, arm)
            walls[name] += wall
            results[name] += res
            print(f"seed {s}, {name:>8s}: wall {wall:6.1f} s", flush=True)
    digests = {name: sorted((r[0], r[1], r[5]) for r in res) for name, res in results.items()}
    same = digests["today"] == digests[args.against]
    print(f"{n_runs} runs of {args.movements} movements per arm, {args.jobs} processes, interleaved by seed:")
    for name in walls:
        busy, cpu = sum(r[3] for r in results[name]), sum(r[4] for r in results[name])
        print(f"  {name:>8s}: wall {walls[name]:7.1f} s, summed run time {busy:7.1f} s, cpu {cpu:7.1f} s")
    w = walls["today"] / walls[args.against]
    c = sum(r[4] for r in results["today"]) / sum(r[4] for r in results[args.against])
    print(f"  today / {args.against}: wall {w:.3f}, cpu {c:.3f}")
    print(f"  archives byte-identical between the two arms: {'yes' if same else 'NO'}")
    print_errors(algorithms, results["today"], args.movements)
    if not same:
        sys.exit(1)


if __name__ == "__main__":
    main()
