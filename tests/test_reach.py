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


def test_reach_policy_validation():
    with pytest.raises(PolicyError, match=r"shape \(7,\)"):
        ReachingArm().execute(np.zeros(10), generator(0, "x"))
