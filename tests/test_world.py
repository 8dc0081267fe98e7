import json
import math

import numpy as np
import pytest

from sgim_repro.env.base import normalised_distance, rest_distance
from sgim_repro.env.tabletop import TabletopArm, TabletopConfig
from sgim_repro.env.world import (
    WorldConfig,
    packaged_world_file,
    tabletop_world,
    tabletop_world_data,
    tabletop_world_key,
    teacher3_body,
)
from sgim_repro.seeding import generator

SMALL = WorldConfig(demo_grid=3, benchmark_grid=4, benchmark_size=5, oracle_pool=300, kinematic_grid=9)


def test_default_world_ships_as_package_data():
    key = tabletop_world_key(TabletopConfig(), WorldConfig())
    assert packaged_world_file(key) is not None, (
        "rebuild with `sgim-repro env build --out sgim_repro/data/world-<key>.json`"
    )


def test_rebuilding_the_shipped_world_gives_the_same_data():
    rebuilt = tabletop_world_data(rebuild=True)
    shipped = json.loads(packaged_world_file(rebuilt["key"]).read_text())
    assert rebuilt["data_hash"] == shipped["data_hash"]
    assert rebuilt["teachers"] == shipped["teachers"]
    assert rebuilt["benchmark"] == shipped["benchmark"]


def test_three_teachers_about_100_demonstrations_each_within_one_percent(world):
    env = world.env
    spaces = {s.name: s for s in env.spaces}
    assert [t.expert for t in world.teachers] == ["throw", "place", "place"]
    for t in world.teachers:
        assert 90 <= len(t.demos) <= 100
        for d in t.demos:
            assert d.kind == t.expert
            assert rest_distance(spaces[t.expert], d.target, d.outcome) <= 0.01


def test_teachers_2_and_3_demonstrate_the_same_outcomes(world):
    t2, t3 = world.teacher(2), world.teacher(3)
    assert [d.target for d in t2.demos] == [d.target for d in t3.demos]
    sp = world.env.place_space
    assert max(rest_distance(sp, a.outcome, b.outcome) for a, b in zip(t2.demos, t3.demos, strict=True)) <= 0.02


def test_demonstrations_spread_over_the_subspace(world):
    sp = world.env.place_space
    pts = np.array([sp.normalise(d.outcome) for d in world.teacher(2).demos])
    assert pts.min(axis=0) == pytest.approx([0.05, 0.05], abs=0.02)
    assert pts.max(axis=0) == pytest.approx([0.95, 0.95], abs=0.02)


def test_teachers_1_and_2_replay_exactly_on_the_learner(world):
    env = world.env
    for n in (1, 2):
        t = world.teacher(n)
        sp = env.place_space if t.expert == "place" else env.throw_space
        for d in t.demos:
            o = env.execute(np.asarray(d.policy))
            assert o.kind == d.kind and o.value == d.outcome
            assert normalised_distance(sp, d.outcome, o) == 0.0


def test_teacher3_has_a_correspondence_problem(world):
    env = world.env
    t3 = world.teacher(3)
    own = TabletopArm(body=teacher3_body(WorldConfig()))
    misses, places = [], 0
    for d in t3.demos:
        assert own.execute(np.asarray(d.policy)).value == d.outcome  # exact for its own body
        o = env.execute(np.asarray(d.policy))
        misses.append(rest_distance(env.place_space, d.outcome, o.value))
        places += o.kind == "place"
    assert places / len(t3.demos) < 0.10
    assert float(np.mean(misses)) >= 0.30


def test_benchmark_100_reachable_points_per_subspace_away_from_the_demos(world):
    for name in ("throw", "place"):
        pts = world.benchmark[name]
        assert len(pts) == 100 and len(set(pts)) == 100
        sp = world.env.place_space if name == "place" else world.env.throw_space
        demos = [d.target for t in world.teachers if t.expert == name for d in t.demos]
        assert min(rest_distance(sp, p, q) for p in pts for q in demos) >= 0.01
        assert all(sp.contains(p) for p in pts)


def test_teacher_choice_helpers(world):
    t2 = world.teacher(2)
    sp = world.env.place_space
    goal = t2.demos[17].outcome
    assert t2.nearest_demo(sp, goal).index == 17
    # a place teacher asked for a throw goal: every demo is at the full diagonal, rest-position tie-break
    t1_goal = world.teacher(1).demos[0].outcome
    nd = t2.nearest_demo(world.env.throw_space, t1_goal)
    assert (
        nd.index
        == min(t2.demos, key=lambda d: (rest_distance(world.env.throw_space, t1_goal, d.outcome), d.index)).index
    )
    a = [t2.random_demo(generator(5, "teach")).index for _ in range(3)]
    b = [t2.random_demo(generator(5, "teach")).index for _ in range(3)]
    assert a == b
    with pytest.raises(KeyError, match=r"teachers 1\.\.3"):
        world.teacher(4)


def test_small_world_is_deterministic_from_its_seed(tmp_path):
    a = tabletop_world_data(wcfg=SMALL, rebuild=True)
    b = tabletop_world_data(wcfg=SMALL, rebuild=True)
    c = tabletop_world_data(wcfg=WorldConfig(**{**SMALL.__dict__, "world_seed": 1}), rebuild=True)
    assert a["data_hash"] == b["data_hash"]
    assert a["benchmark"] != c["benchmark"] or a["teachers"] != c["teachers"]


def test_non_default_world_is_cached_and_a_tampered_file_is_refused(tmp_path):
    w = tabletop_world(wcfg=SMALL, cache_dir=tmp_path)
    f = tmp_path / f"world-{w.config_hash}.json"
    assert f.is_file()
    assert tabletop_world(wcfg=SMALL, cache_dir=tmp_path).data_hash == w.data_hash
    data = json.loads(f.read_text())
    data["benchmark"]["place"][0][0] += 0.1
    f.write_text(json.dumps(data))
    with pytest.raises(ValueError, match=f"{f}.*corrupt"):
        tabletop_world(wcfg=SMALL, cache_dir=tmp_path)
    f.write_text("{not json")
    with pytest.raises(ValueError, match="unreadable"):
        tabletop_world(wcfg=SMALL, cache_dir=tmp_path)


def test_polar_outcomes_agree_with_rest_positions(world):
    for d in world.teacher(1).demos[:5]:
        o = world.env.execute(np.asarray(d.policy))
        assert o.value[1] == pytest.approx(math.hypot(o.info["rest_x"], o.info["rest_y"]))
