"""Speed of the tabletop world: movements per second and the cost of building the teachers.

Prints absolute figures and ratios to a bare pymunk stepping loop (the same Space, the same number of
steps, no servo, no policy decoding) run in the same process, since the machines are shared and noisy.

    python benchmarks/bench_env.py [--movements N] [--no-build]
"""

from __future__ import annotations

import argparse
import time

import numpy as np
import pymunk

from sgim_repro.env.tabletop import TabletopArm, TabletopConfig
from sgim_repro.env.world import WorldConfig, build_tabletop_data, tabletop_world
from sgim_repro.seeding import generator


def bare_loop(env: TabletopArm, n: int, steps: int = 120) -> float:
    """Seconds per 'movement' of a bare stepping loop: reset, then ``steps`` C-level steps."""
    from pymunk._chipmunk import lib

    if getattr(env, "_space", None) is None:
        env._build()
    t0 = time.perf_counter()
    for _ in range(n):
        motors = env._reset()
        for m in motors:
            m.rate = 1.0
        sp = env._space._space
        for _ in range(steps):
            lib.cpSpaceStep(sp, env.dt)
    return (time.perf_counter() - t0) / n


def per_movement(env: TabletopArm, policies, trace: bool = False) -> float:
    t0 = time.perf_counter()
    for p in policies:
        env.execute(p, trace=trace)
    return (time.perf_counter() - t0) / len(policies)


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--movements", type=int, default=2000)
    ap.add_argument("--no-build", action="store_true", help="skip timing the teachers' construction")
    args = ap.parse_args()
    world = tabletop_world()
    env = TabletopArm()
    n = args.movements
    print(f"pymunk {pymunk.version}; {n} movements per line")
    bare = bare_loop(env, n)
    rows = [("bare pymunk loop (reset + 120 steps)", bare)]
    rows.append(("random policies", per_movement(env, generator(0, "bench").uniform(-1, 1, (n, 10)))))
    t1 = [np.asarray(d.policy) for d in world.teacher(1).demos]
    t2 = [np.asarray(d.policy) for d in world.teacher(2).demos]
    reps = max(1, n // len(t1))
    rows.append(("throws (teacher 1's policies)", per_movement(env, t1 * reps)))
    rows.append(("places (teacher 2's policies)", per_movement(env, t2 * reps)))
    rows.append(
        (
            "random policies with trace",
            per_movement(env, generator(1, "bench").uniform(-1, 1, (n // 4, 10)), trace=True),
        )
    )
    print(f"{'what':40s} {'ms/movement':>12s} {'movements/s':>12s} {'x bare loop':>12s}")
    for name, sec in rows:
        print(f"{name:40s} {sec * 1e3:12.3f} {1 / sec:12.0f} {sec / bare:12.2f}")
    if not args.no_build:
        t0 = time.perf_counter()
        build_tabletop_data(TabletopConfig(), WorldConfig())
        build = time.perf_counter() - t0
        print(f"building the three teachers and the benchmark: {build:.1f} s = {build / bare:.0f} bare-loop movements")


if __name__ == "__main__":
    main()
