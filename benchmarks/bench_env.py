"""Speed of the tabletop world: movements per second, against two floors, and the cost of building the teachers.

The machines are shared and noisy, so every row is timed in the same process, interleaved with the others
(blocks of ``--block`` movements, the order rotated from block to block, ``--repeats`` passes), and the
medians over the passes are printed, in CPU time of this process (``time.process_time``: what other
processes' load does not add) and in wall time. Ratios are the medians of the per-pass ratios.

Two floors, both on a Space built like the arm's (same bodies, iterations, solver):

* ``bare pymunk loop``: what issue 14 measured against: reset through pymunk's Python API (bodies'
  properties, ``PivotJoint``/``SimpleMotor`` objects, ``Space.remove``/``add``: the arm's reset before
  issue 14), then 120 C-level steps; no servo, no policy decoding. It does not depend on the arm's code.
* ``C steps only``: nothing but ``cpSpaceStep`` calls, as many as each random movement takes (about 97
  of them: the release ends a movement after 60-120 steps): the physics itself, which no wrapper
  can beat. ``x C floor`` compares each row with that per-step cost times the row's own steps.

``--against REV`` also times the arm as it was at git revision ``REV`` (e.g. ``d5f2ce8``, before issue
14's speed work), interleaved with today's, and checks that both give the same outcomes.

    python benchmarks/bench_env.py [--movements N] [--repeats R] [--against REV] [--no-build]
"""

from __future__ import annotations

import argparse
import importlib.util
import math
import statistics
import sys
import time
from pathlib import Path

import numpy as np
import pymunk
from pymunk._chipmunk import lib

from sgim_repro.env.tabletop import N_JOINTS, TabletopArm, TabletopConfig
from sgim_repro.env.world import WorldConfig, build_tabletop_data, tabletop_world
from sgim_repro.seeding import generator

sys.path.insert(0, str(Path(__file__).resolve().parent))  # the benchmarks' shared helpers (also under -P)
from shared import tabletop_source


class BareLoop:
    """The arm's Space and a reset through pymunk's Python API, stepped with no servo (the floor of issue 14)."""

    def __init__(self, env: TabletopArm) -> None:
        cfg = env.config
        self.dt = env.dt
        self.space = space = pymunk.Space(threaded=False)
        space.threads = 1
        space.iterations = cfg.solver_iterations
        space.collision_slop = cfg.collision_slop
        space.solver_mode = pymunk.SolverMode.BASELINE
        space.gravity = (0.0, 0.0)
        space.damping = 1.0
        self.links = [pymunk.Body(cfg.link_masses[i], env.moments[i]) for i in range(N_JOINTS)]
        self.ball = pymunk.Body(cfg.ball_mass, 0.5 * cfg.ball_mass * cfg.ball_radius**2)
        x = env.joint_x
        self.rest = [((x[i] + x[i + 1]) / 2.0, 0.0) for i in range(N_JOINTS)] + [(x[-1], 0.0)]
        self.joint_x, self.torques = x, cfg.torque_limits
        self.constraints: list[pymunk.Constraint] = []
        space.add(*self.links, self.ball)
        space.step(0.0)

    def reset(self) -> list[pymunk.SimpleMotor]:
        """The arm's exact reset as it was written before issue 14 (pymunk objects throughout)."""
        space = self.space
        if self.constraints:
            space.remove(*self.constraints)
        for body, pos in zip((*self.links, self.ball), self.rest, strict=True):
            body.position = pos
            body.angle = 0.0
            body.velocity = (0.0, 0.0)
            body.angular_velocity = 0.0
            body.force = (0.0, 0.0)
            body.torque = 0.0
            pymunk.Body.update_position(body, 0.0)
        parents = [space.static_body, *self.links]
        items: list[pymunk.Constraint] = []
        motors = []
        for i in range(N_JOINTS):
            items.append(pymunk.PivotJoint(parents[i], self.links[i], (self.joint_x[i], 0.0)))
            m = pymunk.SimpleMotor(parents[i], self.links[i], 0.0)
            m.max_force = self.torques[i]
            motors.append(m)
            items.append(m)
        items.append(pymunk.PivotJoint(self.links[-1], self.ball, (self.joint_x[-1], 0.0)))
        space.add(*items)
        self.constraints = items
        return motors

    def movements(self, count: int, steps: int = 120) -> None:
        """``count`` times: reset, then ``steps`` C-level steps."""
        sp, dt, step = self.space._space, self.dt, lib.cpSpaceStep
        for _ in range(count):
            for m in self.reset():
                m.rate = 1.0
            for _ in range(steps):
                step(sp, dt)

    def steps_only(self, step_counts: list[int]) -> None:
        """Nothing but ``cpSpaceStep``, ``sum(step_counts)`` times."""
        sp, dt, step = self.space._space, self.dt, lib.cpSpaceStep
        for n in step_counts:
            for _ in range(n):
                step(sp, dt)


def steps_of(env: TabletopArm, policy) -> int:
    """Physics steps of one movement (the release ends it)."""
    pos = env.decode(tuple(float(x) for x in policy))[3] * env.config.physics_hz
    k = math.floor(pos)
    return k + 1 if pos - k > 0.0 else k


def arm_at(rev: str) -> type:
    """``TabletopArm`` as it was at git revision ``rev`` (its module loaded under a private name)."""
    path = tabletop_source(rev, "bench-env-")
    name = f"sgim_repro.env._tabletop_at_{rev.replace('-', '_').replace('~', '_').replace('^', '_')}"
    spec = importlib.util.spec_from_file_location(name, path)
    module = importlib.util.module_from_spec(spec)
    sys.modules[name] = module
    spec.loader.exec_module(module)
    return module.TabletopArm


def timed(rows: dict, n: int, block: int, repeats: int) -> tuple[dict, dict]:
    """Seconds per movement of each row, per pass: (cpu, wall). ``rows[name](i0, i1)`` runs movements i0..i1-1."""
    names = list(rows)
    cpu: dict[str, list[float]] = {k: [] for k in names}
    wall: dict[str, list[float]] = {k: [] for k in names}
    for _ in range(repeats):
        c = dict.fromkeys(names, 0.0)
        w = dict.fromkeys(names, 0.0)
        for b, i0 in enumerate(range(0, n, block)):
            i1 = min(i0 + block, n)
            r = b % len(names)
            for k in names[r:] + names[:r]:
                w0, c0 = time.perf_counter(), time.process_time()
                rows[k](i0, i1)
                c[k] += time.process_time() - c0
                w[k] += time.perf_counter() - w0
        for k in names:
            cpu[k].append(c[k] / n)
            wall[k].append(w[k] / n)
    return cpu, wall


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--movements", type=int, default=600, help="movements per row and pass")
    ap.add_argument("--repeats", type=int, default=5, help="interleaved passes (medians are printed)")
    ap.add_argument("--block", type=int, default=20, help="movements per row between switches")
    ap.add_argument("--against", metavar="REV", help="also time the arm at this git revision, interleaved")
    ap.add_argument("--no-build", action="store_true", help="skip timing the teachers' construction")
    args = ap.parse_args()
    n = args.movements
    world = tabletop_world()
    env = TabletopArm()
    bare = BareLoop(env)
    rand = generator(0, "bench").uniform(-1, 1, (n, 10))
    traced = generator(1, "bench").uniform(-1, 1, (n, 10))
    t1 = [np.asarray(d.policy) for d in world.teacher(1).demos]
    t2 = [np.asarray(d.policy) for d in world.teacher(2).demos]
    t1 = [t1[i % len(t1)] for i in range(n)]
    t2 = [t2[i % len(t2)] for i in range(n)]
    rand_steps = [steps_of(env, p) for p in rand]

    def run(arm, policies, trace=False):
        return lambda i0, i1: [arm.execute(p, trace=trace) for p in policies[i0:i1]]

    rows = {
        "bare pymunk loop (reset + 120 steps)": lambda i0, i1: bare.movements(i1 - i0),
        "C steps only (random movements' steps)": lambda i0, i1: bare.steps_only(rand_steps[i0:i1]),
        "random policies": run(env, rand),
        "throws (teacher 1's policies)": run(env, t1),
        "places (teacher 2's policies)": run(env, t2),
        "random policies with trace": run(env, traced, trace=True),
    }
    steps = {
        "bare pymunk loop (reset + 120 steps)": 120.0,
        "C steps only (random movements' steps)": statistics.mean(rand_steps),
        "random policies": statistics.mean(rand_steps),
        "throws (teacher 1's policies)": statistics.mean(steps_of(env, p) for p in t1),
        "places (teacher 2's policies)": statistics.mean(steps_of(env, p) for p in t2),
        "random policies with trace": statistics.mean(steps_of(env, p) for p in traced),
    }
    if args.against:
        old = arm_at(args.against)()
        for p in rand[:50]:
            a, b = old.execute(p), env.execute(p)
            assert (a.kind, a.value, a.info) == (b.kind, b.value, b.info), f"outcomes differ from {args.against}'s"
        rows[f"random policies, arm at {args.against}"] = run(old, rand)
        steps[f"random policies, arm at {args.against}"] = steps["random policies"]
        rows[f"places, arm at {args.against}"] = run(old, t2)
        steps[f"places, arm at {args.against}"] = steps["places (teacher 2's policies)"]
    for f in rows.values():  # warm up: build the Spaces, fill the caches
        f(0, min(n, 5))
    cpu, wall = timed(rows, n, args.block, args.repeats)
    base, floor = "bare pymunk loop (reset + 120 steps)", "C steps only (random movements' steps)"

    def ratio(d, k, ref, scale=1.0):
        return statistics.median(a / (b * scale) for a, b in zip(d[k], d[ref], strict=True))

    print(
        f"pymunk {pymunk.version}; {n} movements per row and pass, {args.repeats} interleaved passes, medians; "
        "x C floor: against the C steps' cost per step times the row's steps"
    )
    head = f"{'what':44s} {'steps':>6s} {'cpu ms':>8s} {'wall ms':>8s} {'mov/s':>7s} {'x bare':>7s} {'x C floor':>9s}"
    print(head + f" {'(wall: x bare':>14s} {'x C floor)':>10s}")
    for k in rows:
        c, w = statistics.median(cpu[k]), statistics.median(wall[k])
        scale = steps[k] / steps[floor]
        print(
            f"{k:44s} {steps[k]:6.1f} {c * 1e3:8.3f} {w * 1e3:8.3f} {1 / c:7.0f} {ratio(cpu, k, base):7.2f} "
            f"{ratio(cpu, k, floor, scale):9.2f} {ratio(wall, k, base):14.2f} {ratio(wall, k, floor, scale):10.2f}"
        )
    if args.against:
        for what, new in (("random policies", "random policies"), ("places", "places (teacher 2's policies)")):
            k = f"{what}, arm at {args.against}"
            print(
                f"{what}: today / at {args.against} = {ratio(cpu, new, k):.3f} (cpu), {ratio(wall, new, k):.3f} (wall)"
            )
    if not args.no_build:
        t0 = time.perf_counter()
        build_tabletop_data(TabletopConfig(), WorldConfig())
        build = time.perf_counter() - t0
        per = statistics.median(wall[base])
        print(f"building the three teachers and the benchmark: {build:.1f} s = {build / per:.0f} bare-loop movements")


if __name__ == "__main__":
    main()
