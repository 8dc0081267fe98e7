"""The world study's knobs (docs/study/world.md) and the evaluation's empty-subspace rule.

Each is a sparse config field: at its default it leaves every config hash, world key and record as it was.
"""

import math

import numpy as np
import pytest

from sgim_repro.config import ConfigError, config_hash, to_dict
from sgim_repro.env.base import Outcome, OutcomeSpace
from sgim_repro.env.oracle import grid_targets
from sgim_repro.env.tabletop import TabletopArm, TabletopConfig
from sgim_repro.env.world import WorldConfig, tabletop_world_data, tabletop_world_key
from sgim_repro.events import Evaluation, Movement
from sgim_repro.experiment import RunConfig, run
from sgim_repro.learner.memory import Memory
from sgim_repro.seeding import generator
from sgim_repro.sinks import MemorySink

SMALL = WorldConfig(demo_grid=3, benchmark_grid=4, benchmark_size=5, oracle_pool=300, kinematic_grid=9)


def test_the_new_fields_at_their_defaults_change_no_hash():
    assert "empty_subspace" not in to_dict(RunConfig())
    assert "release_noise" not in to_dict(TabletopConfig())
    assert {"throw_demo_distance", "place_demo_angle"}.isdisjoint(to_dict(WorldConfig()))
    assert tabletop_world_key(TabletopConfig(), WorldConfig()) == tabletop_world_key(
        TabletopConfig(release_noise=0.0), WorldConfig(throw_demo_distance=(0.0, 1.0))
    )
    assert config_hash(RunConfig(empty_subspace="rest")) != config_hash(RunConfig())


@pytest.mark.parametrize(
    "make",
    [
        lambda: RunConfig(empty_subspace="nearest"),
        lambda: TabletopConfig(release_noise=-0.01),
        lambda: TabletopConfig(release_noise=1.0),
        lambda: WorldConfig(throw_demo_distance=(0.5, 0.5)),
        lambda: WorldConfig(place_demo_angle=(0.0, 1.5)),
    ],
)
def test_bad_values_are_refused(make):
    with pytest.raises(ConfigError):
        make()


def test_grid_targets_over_a_part_of_the_box():
    space = OutcomeSpace("s", ("a", "b"), (0.0, 10.0), (4.0, 20.0))
    assert grid_targets(space, 2) == [(1.0, 12.5), (1.0, 17.5), (3.0, 12.5), (3.0, 17.5)]
    # the first dimension over [0, 1/2] of its range: cell centres at 1/8 and 3/8 of it
    assert grid_targets(space, 2, ((0.0, 0.5), (0.0, 1.0))) == [(0.5, 12.5), (0.5, 17.5), (1.5, 12.5), (1.5, 17.5)]


def test_narrow_teachers_demonstrate_only_their_part():
    data = tabletop_world_data(
        wcfg=WorldConfig(**{**SMALL.__dict__, "throw_demo_distance": (0.0, 0.5), "place_demo_angle": (0.5, 1.0)}),
        rebuild=True,
    )
    arm = TabletopArm()
    t1, t2, t3 = data["teachers"]
    lo, hi = arm.throw_space.low[1], arm.throw_space.high[1]
    assert t1["demos"] and all(d["target"][1] < lo + 0.5 * (hi - lo) for d in t1["demos"])
    assert t2["demos"] and all(d["target"][0] > 0.0 for d in t2["demos"])  # the positive half of the angles
    assert [d["target"] for d in t2["demos"]] == [d["target"] for d in t3["demos"]]


def test_release_noise_is_seeded_relative_and_absent_without_a_generator():
    policy = np.array([0.3, 0.5, 0.9, -0.2, 0.4, 0.8, 0.1, -0.3, 0.7, 0.9])
    clean = TabletopArm().execute(policy)
    noisy = TabletopArm(TabletopConfig(release_noise=0.03))
    assert TabletopArm().deterministic and not noisy.deterministic
    assert noisy.execute(policy).value == clean.value  # no generator: noise-free (the oracle's case)
    a = noisy.execute(policy, generator(1, "environment"))
    b = noisy.execute(policy, generator(1, "environment"))
    c = noisy.execute(policy, generator(2, "environment"))
    assert a.value == b.value != c.value
    # each velocity component times (1 + 0.03 e), e the generator's two normals
    e = generator(1, "environment").standard_normal(2)
    vx, vy = clean.info["release_vx"] * (1 + 0.03 * e[0]), clean.info["release_vy"] * (1 + 0.03 * e[1])
    assert a.info["release_vx"] == vx and a.info["release_vy"] == vy
    assert math.isclose(a.info["release_speed"], math.hypot(vx, vy))


def test_inverse_errors_under_each_empty_rule_by_hand():
    place = OutcomeSpace("place", ("a", "d"), (0.0, 0.0), (1.0, 1.0))
    throw = OutcomeSpace("throw", ("a", "d"), (0.0, 0.0), (2.0, 2.0))
    m = Memory((throw, place), 10)
    pts = np.array([[0.0, 0.0], [1.0, 1.0]])
    for rule in ("diagonal", "rest"):  # empty memory: 1 under both
        err, ids = m.inverse_errors(place, pts, rule)
        assert err.tolist() == [1.0, 1.0] and ids.tolist() == [-1, -1]
    m.add(np.zeros(10), Outcome("throw", (0.3, 0.4)))
    m.add(np.zeros(10), Outcome("throw", (5.0, 5.0)))  # clipped to (1, 1) in place's unit box
    assert m.inverse_errors(place, pts, "diagonal")[0].tolist() == [1.0, 1.0]
    err, ids = m.inverse_errors(place, pts, "rest")
    assert ids.tolist() == [0, 1]
    assert err.tolist() == pytest.approx([0.5 / math.sqrt(2), 0.0])
    m.add(np.zeros(10), Outcome("place", (1.0, 0.0)))  # a place stored: both rules are the type's nearest
    for rule in ("diagonal", "rest"):
        err, ids = m.inverse_errors(place, pts, rule)
        assert ids.tolist() == [2, 2] and err.tolist() == pytest.approx([1 / math.sqrt(2), 1 / math.sqrt(2)])


def test_the_rest_rule_changes_evaluations_only(world):
    def events(rule):
        sink = MemorySink()
        run(RunConfig(algorithm="mimicry-2", movements=200, empty_subspace=rule), 0, sink, world=world)
        return sink

    a, b = events("diagonal"), events("rest")
    assert a.of(Movement) == b.of(Movement)
    ea, eb = a.of(Evaluation), b.of(Evaluation)
    assert [e.movements_after for e in ea] == [e.movements_after for e in eb]
    # mimicry-2 replays place demonstrations: while no throw is stored its throw error is 1 under the
    # default rule and the rest-position distance to its places under the other; places are the same
    assert all(x.errors["place"] == y.errors["place"] for x, y in zip(ea, eb, strict=True))
    empty = [(x, y) for x, y in zip(ea, eb, strict=True) if x.stored["throw"] == 0 and x.movements_after > 0]
    assert empty and all(x.errors["throw"] == 1.0 > y.errors["throw"] for x, y in empty)


def test_a_noisy_run_is_seeded_and_re_executes_its_evaluation(world):
    import dataclasses

    noisy = dataclasses.replace(world, env=TabletopArm(TabletopConfig(release_noise=0.03)))
    cfg = RunConfig(algorithm="sagg-riac", movements=150, tabletop=TabletopConfig(release_noise=0.03))

    def events(seed):
        sink = MemorySink()
        run(cfg, seed, sink, world=noisy)
        return sink

    a, b, c = events(0), events(0), events(1)
    assert a.events == b.events and a.of(Movement) != c.of(Movement)
    # a deterministic world's evaluation is its neighbours' stored outcomes; a noisy one executes them again
    clean = MemorySink()
    run(RunConfig(algorithm="sagg-riac", movements=150), 0, clean, world=world)
    assert a.of(Movement) != clean.of(Movement)
    last = a.of(Evaluation)[-1]
    memory = Memory(noisy.env.spaces, 10)
    for m in a.of(Movement):
        memory.add(np.asarray(m.policy), Outcome(m.kind, m.value))
    space = noisy.env.throw_space
    stored, _ = memory.inverse_errors(space, np.asarray(noisy.benchmark["throw"]))
    assert 0.0 < last.errors["throw"] < 1.0 and last.errors["throw"] != float(np.mean(stored))
