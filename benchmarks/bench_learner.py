"""The learner's own overhead per movement (total minus environment time) as memory grows.

Runs SGIM-ACTS on the tabletop world (or SAGG-RIAC on the reaching arm) with a sink that discards
events, timing the environment separately, and prints the overhead per movement in windows around
1k, 10k and 100k stored movements, absolute and as a ratio to the environment's own time per movement.

    python benchmarks/bench_learner.py [--movements 100000] [--env tabletop|reach]
"""

from __future__ import annotations

import argparse
import time

from sgim_repro.experiment import RunConfig, load_world, run


class _Null:
    def emit(self, event) -> None:
        pass

    def close(self) -> None:
        pass


class _TimedEnv:
    """Wraps an environment, accumulating the time spent in ``execute``."""

    def __init__(self, env) -> None:
        self._env = env
        self.seconds = 0.0
        self.name, self.policy_dim, self.spaces, self.deterministic = (
            env.name,
            env.policy_dim,
            env.spaces,
            env.deterministic,
        )

    def execute(self, policy, rng=None, *, trace=False):
        t0 = time.perf_counter()
        o = self._env.execute(policy, rng, trace=trace)
        self.seconds += time.perf_counter() - t0
        return o

    def __getattr__(self, name):
        return getattr(self._env, name)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--movements", type=int, default=100_000)
    ap.add_argument("--env", choices=("tabletop", "reach"), default="tabletop")
    args = ap.parse_args()
    algorithm = "sgim-acts" if args.env == "tabletop" else "sagg-riac"
    cfg = RunConfig(algorithm=algorithm, env=args.env, movements=args.movements, eval_every=args.movements)
    world = load_world(cfg)
    timed = _TimedEnv(world.env)
    world = type(world)(timed, world.teachers, world.benchmark, world.data_hash, world.config_hash, world.config)
    marks: list[tuple[int, float, float]] = []
    t0 = time.perf_counter()

    def progress(done: int, total: int) -> None:
        marks.append((done, time.perf_counter() - t0, timed.seconds))

    run(cfg, 0, _Null(), world=world, progress=progress)
    total = time.perf_counter() - t0
    print(
        f"{algorithm} on {args.env}: {args.movements} movements in {total:.1f} s ({args.movements / total:.0f} movements/s)"
    )
    print(f"{'stored movements':>18s} {'learner ms/mov':>15s} {'env ms/mov':>11s} {'learner / env':>14s}")
    for centre in (1_000, 10_000, 100_000):
        lo, hi = int(centre * 0.9), int(centre * 1.0)
        window = [m for m in marks if lo <= m[0] <= hi]
        if len(window) < 2:
            continue
        (m0, w0, e0), (m1, w1, e1) = window[0], window[-1]
        n = m1 - m0
        learner = ((w1 - w0) - (e1 - e0)) / n
        env = (e1 - e0) / n
        print(f"{f'{lo}-{hi}':>18s} {learner * 1e3:15.4f} {env * 1e3:11.4f} {learner / env:14.2f}")


if __name__ == "__main__":
    main()
