import math

import numpy as np
import pytest

from sgim_repro.env.base import PolicyError
from sgim_repro.env.reach import ReachConfig, ReachingArm
from sgim_repro.env.world import WorldConfig, reach_world
from sgim_repro.seeding import generator


def test_links_shrink_by_three_halves_and_sum_to_one():
    env = ReachingArm()
    assert sum(env.lengths) == pytest.approx(1.0)
    for a, b in zip(env.lengths, env.lengths[1:], strict=False):
        assert a / b == pytest.approx(1.5)


def test_forward_kinematics_hand_computed():
    env = ReachingArm(ReachConfig(noise=0.0))
    assert env.execute(np.zeros(7)).value == pytest.approx((1.0, 0.0))
    # first joint at +60 deg, the rest straight: the hand is on the 60 deg ray at distance 1
    p = np.zeros(7)
    p[0] = 1.0
    assert env.execute(p).value == pytest.approx((0.5, math.sqrt(3) / 2))


def test_noise_comes_from_the_runs_generator():
    env = ReachingArm()
    p = np.full(7, 0.3)
    a = env.execute(p, generator(3, "env-noise")).value
    b = env.execute(p, generator(3, "env-noise")).value
    c = env.execute(p, generator(4, "env-noise")).value
    assert a == b and a != c
    clean = ReachingArm(ReachConfig(noise=0.0)).execute(p).value
    assert math.dist(a, clean) < 0.1
    with pytest.raises(ValueError, match="pass the run's generator"):
        env.execute(p)


def test_reach_world_benchmark_is_fixed_by_the_world_seed():
    a, b = reach_world(), reach_world()
    assert a.benchmark == b.benchmark and len(a.benchmark["hand"]) == 100
    assert reach_world(wcfg=WorldConfig(world_seed=1)).benchmark != a.benchmark
    assert a.teachers == ()
    assert a.benchmark["hand"] == tuple(a.env.benchmark(generator(0, "reach-benchmark"), 100))


def _cloud(env, n=100):
    """The hand positions the benchmark is chosen from: 100 * n random commands of the world seed's generator."""
    commands = generator(0, "reach-benchmark").uniform(-1.0, 1.0, size=(100 * n, env.policy_dim))
    return np.asarray([env.joints(tuple(float(v) for v in c))[-1] for c in commands])


def _nearest(a, b):
    """For each point of a, the distance to the nearest point of b."""
    return np.sqrt(((np.asarray(a)[:, None, :] - np.asarray(b)[None, :, :]) ** 2).sum(axis=-1)).min(axis=1)


def test_reach_benchmark_points_are_reachable_and_inside_the_bounds():
    w = reach_world()
    env, pts = w.env, np.asarray(w.benchmark["hand"])
    assert all(env.space.contains(p) for p in w.benchmark["hand"])
    assert (np.hypot(pts[:, 0], pts[:, 1]) <= 1.0).all()  # the arm is 1 long
    # each point is where some legal command puts the hand (noise-free); the arm's base is not
    cloud = _cloud(env)
    assert _nearest(pts, cloud).max() < 1e-12
    assert _nearest([(0.0, 0.0)], cloud)[0] > 0.3


def test_reach_benchmark_points_are_spread_over_the_reachable_area():
    w = reach_world()
    env, pts = w.env, np.asarray(w.benchmark["hand"])
    cloud = _cloud(env)
    pair = np.sqrt(((pts[:, None, :] - pts[None, :, :]) ** 2).sum(axis=-1))
    np.fill_diagonal(pair, np.inf)
    # farthest points: every reached position within 0.105 of a point, no two points closer than 0.1
    assert pair.min() > 0.1
    assert _nearest(cloud, pts).max() < 0.105
    # the old benchmark (the outcomes of 100 random commands) bunches in the middle: it fails both
    old = cloud[:100]
    old_pair = np.sqrt(((old[:, None, :] - old[None, :, :]) ** 2).sum(axis=-1))
    np.fill_diagonal(old_pair, np.inf)
    assert old_pair.min() < 0.01 and _nearest(cloud, old).max() > 0.3


def test_reach_benchmark_refuses_bounds_the_arm_does_not_reach():
    env = ReachingArm(ReachConfig(x_bounds=(-0.5, -0.4), y_bounds=(-0.05, 0.05)))
    with pytest.raises(ValueError, match="inside the outcome bounds"):
        env.benchmark(generator(0, "reach-benchmark"), 100)


def test_reach_policy_validation():
    with pytest.raises(PolicyError, match=r"shape \(7,\)"):
        ReachingArm().execute(np.zeros(10), generator(0, "x"))
