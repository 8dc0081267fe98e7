"""The tabletop teachers' construction: the oracle run that makes the teachers' demonstration sets and the
benchmark (spec §4-5).

Deterministic from the world seed (generators ``oracle-pool``, ``teacher3-release`` and
``benchmark-<subspace>``); tens of seconds at the defaults. :mod:`sgim_repro.env.world` names, ships,
caches and reads what :func:`build_tabletop_data` returns.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from typing import TYPE_CHECKING

from ..seeding import generator
from .base import rest_distance
from .oracle import OracleResult, grid_targets, nearest, reach
from .tabletop import LEARNER_BODY, ArmBody, TabletopArm, TabletopConfig
from .teachers import Demo

if TYPE_CHECKING:  # annotations only: world.py imports this module
    from .world import WorldConfig


def teacher3_body(wcfg: WorldConfig) -> ArmBody:
    """Teacher 3's body (spec §4's recommended correspondence problem)."""
    return ArmBody(mirror=wcfg.teacher3_mirror, release_clock=wcfg.teacher3_release_clock)


def kinematic_table(arm: TabletopArm, n: int) -> tuple[list[tuple[float, float, float]], list[tuple[float, float]]]:
    """Final postures on an ``n^3`` grid of final-angle parameters and their hand positions (m)."""
    levels = [-1.0 + 2.0 * i / (n - 1) for i in range(n)]
    params, hands = [], []
    for b0 in levels:
        for b1 in levels:
            for b2 in levels:
                pol = (0.0, b0, 0.0, 0.0, b1, 0.0, 0.0, b2, 0.0, 1.0)
                _, finals, _, _ = arm.decode(pol)
                a = x = y = 0.0
                for q, length in zip(finals, arm.config.link_lengths, strict=True):
                    a += q
                    x += length * math.cos(a)
                    y += length * math.sin(a)
                params.append((b0, b1, b2))
                hands.append((x, y))
    return params, hands


def place_policy(finals: tuple[float, float, float], release_param: float) -> tuple[float, ...]:
    """A placing policy: mid-way angles half the final ones, final velocities 0 (dead zone), a release."""
    out: list[float] = []
    for f in finals:
        out += [0.5 * f, f, 0.0]
    return (*out, release_param)


def release_param_for(arm: TabletopArm, release_time: float) -> float:
    """The release parameter that releases at ``release_time`` (s) on ``arm``'s body (inverse mapping)."""
    cfg = arm.config
    x = (release_time / (arm.body.release_clock * cfg.duration) - 0.5) / 0.5
    if not 0.0 <= x <= 1.0:
        raise ValueError(f"release time {release_time} s is outside this body's release window")
    return min(1.0, x * cfg.release_saturation - 1.0)


class _PlaceOracle:
    def __init__(self, arm: TabletopArm, wcfg: WorldConfig) -> None:
        self.arm, self.wcfg = arm, wcfg
        self.params, self.hands = kinematic_table(arm, wcfg.kinematic_grid)

    def __call__(self, target: tuple[float, ...], release_param: float) -> OracleResult:
        ang, dist = target
        i = nearest(self.hands, (dist * math.cos(ang), dist * math.sin(ang)))
        start = place_policy(self.params[i], release_param)
        return reach(
            self.arm.execute,
            self.arm.place_space,
            target,
            start,
            (1, 4, 7),
            tolerance=self.wcfg.oracle_tolerance,
            max_iterations=self.wcfg.oracle_max_iterations,
        )


class _ThrowOracle:
    def __init__(self, arm: TabletopArm, wcfg: WorldConfig) -> None:
        self.arm, self.wcfg = arm, wcfg
        rng = generator(wcfg.world_seed, "oracle-pool")
        pool = rng.uniform(-1.0, 1.0, size=(wcfg.oracle_pool, arm.policy_dim))
        self.policies: list[tuple[float, ...]] = []
        self.coords: list[tuple[float, ...]] = []
        space = arm.throw_space
        for p in pool:
            o = arm.execute(p)
            if o.kind == "throw" and space.contains(o.value):
                self.policies.append(tuple(float(v) for v in p))
                self.coords.append(space.normalise(o.value))

    def __call__(self, target: tuple[float, ...]) -> OracleResult:
        space = self.arm.throw_space
        i = nearest(self.coords, space.normalise(target))
        return reach(
            self.arm.execute,
            space,
            target,
            self.policies[i],
            tuple(range(self.arm.policy_dim)),
            tolerance=self.wcfg.oracle_tolerance,
            max_iterations=self.wcfg.oracle_max_iterations,
        )


def _demos(results: list[tuple[tuple[float, ...], OracleResult]]) -> tuple[Demo, ...]:
    out = []
    for target, r in results:
        if r.ok:
            out.append(Demo(len(out), r.policy, r.outcome.kind, r.outcome.value, target))
    return tuple(out)


def build_tabletop_data(tcfg: TabletopConfig, wcfg: WorldConfig, progress: Callable[[str], None] | None = None) -> dict:
    """Run the oracle: the teachers' demonstration sets and the benchmark.

    Returns:
        A JSON-able ``{"teachers": [...], "benchmark": {subspace: [point, ...]}}``; the world file adds its
        format, key, configs and data hash (:func:`sgim_repro.env.world.tabletop_world_data`).
    """
    say = progress or (lambda _msg: None)
    learner = TabletopArm(tcfg, LEARNER_BODY)
    t3_arm = TabletopArm(tcfg, teacher3_body(wcfg))
    t0 = time.perf_counter()
    throw_oracle = _ThrowOracle(learner, wcfg)
    place_oracle = _PlaceOracle(learner, wcfg)
    t3_oracle = _PlaceOracle(t3_arm, wcfg)
    say(f"oracle warm starts ready ({time.perf_counter() - t0:.1f} s)")
    full_release = 1.0

    throw_extent = ((0.0, 1.0), wcfg.throw_demo_distance)  # (angle, distance)
    t1 = [(t, throw_oracle(t)) for t in grid_targets(learner.throw_space, wcfg.demo_grid, throw_extent)]
    say(f"teacher 1 (throwing): {sum(r.ok for _, r in t1)} demonstrations ({time.perf_counter() - t0:.1f} s)")
    place_targets = grid_targets(learner.place_space, wcfg.demo_grid, (wcfg.place_demo_angle, (0.0, 1.0)))
    t2 = [(t, place_oracle(t, full_release)) for t in place_targets]
    say(f"teacher 2 (placing): {sum(r.ok for _, r in t2)} demonstrations ({time.perf_counter() - t0:.1f} s)")
    rel_rng = generator(wcfg.world_seed, "teacher3-release")
    lo, hi = wcfg.teacher3_release_window
    t3 = []
    for t, r2 in t2:
        release = float(rel_rng.uniform(lo, hi))
        if r2.ok:  # teachers 2 and 3 demonstrate the same outcomes: the targets teacher 2 reaches
            t3.append((t, t3_oracle(t, release_param_for(t3_arm, release))))
    # Keep only the targets both placing teachers reach, so their demonstrated outcome sets match.
    both = {t for t, r in t3 if r.ok}
    t2 = [(t, r) for t, r in t2 if t in both]
    t3 = [(t, r) for t, r in t3 if t in both]
    say(f"teacher 3 (placing, other body): {len(t3)} demonstrations ({time.perf_counter() - t0:.1f} s)")

    teachers = [
        {"name": "teacher-1", "expert": "throw", "body": {"mirror": False, "release_clock": 1.0}, "demos": _demos(t1)},
        {"name": "teacher-2", "expert": "place", "body": {"mirror": False, "release_clock": 1.0}, "demos": _demos(t2)},
        {
            "name": "teacher-3",
            "expert": "place",
            "body": {"mirror": wcfg.teacher3_mirror, "release_clock": wcfg.teacher3_release_clock},
            "demos": _demos(t3),
        },
    ]
    benchmark = {}
    for space, oracle in ((learner.throw_space, throw_oracle), (learner.place_space, None)):
        demo_targets = [d.target for t in teachers if t["expert"] == space.name for d in t["demos"]]
        reachable = []
        for c in grid_targets(space, wcfg.benchmark_grid):
            if any(rest_distance(space, c, d) < wcfg.benchmark_min_demo_distance for d in demo_targets):
                continue
            r = oracle(c) if oracle is not None else place_oracle(c, full_release)
            if r.ok:
                reachable.append(c)
        if len(reachable) < wcfg.benchmark_size:
            raise RuntimeError(
                f"only {len(reachable)} reachable benchmark candidates in {space.name}; "
                f"need benchmark_size = {wcfg.benchmark_size}: raise benchmark_grid"
            )
        pick = generator(wcfg.world_seed, f"benchmark-{space.name}").permutation(len(reachable))[: wcfg.benchmark_size]
        benchmark[space.name] = [list(reachable[i]) for i in sorted(pick.tolist())]
        say(
            f"benchmark {space.name}: {wcfg.benchmark_size} of {len(reachable)} reachable ({time.perf_counter() - t0:.1f} s)"
        )
    return {
        "teachers": [
            {
                **t,
                "demos": [
                    {"policy": list(d.policy), "kind": d.kind, "outcome": list(d.outcome), "target": list(d.target)}
                    for d in t["demos"]
                ],
            }
            for t in teachers
        ],
        "benchmark": benchmark,
    }
