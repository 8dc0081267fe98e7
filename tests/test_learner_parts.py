import math

import numpy as np
import pytest

from sgim_repro.env.base import Outcome, OutcomeSpace
from sgim_repro.learner.config import LearnerConfig
from sgim_repro.learner.core import MetaLevel
from sgim_repro.learner.interest import Entry, RegionTree, interest
from sgim_repro.learner.memory import Memory
from sgim_repro.learner.nn import IncrementalNN
from sgim_repro.learner.strategies import competence, make_strategy
from sgim_repro.seeding import generator

A = OutcomeSpace("a", ("x", "y"), (0.0, 0.0), (1.0, 1.0))
B = OutcomeSpace("b", ("x", "y"), (0.0, 0.0), (2.0, 2.0))


def test_interest_hand_computed():
    assert interest([], 20) == 0.0
    assert interest([-1.0, -0.5, 0.0], 20) == 0.0  # fewer than 4
    assert interest([-0.8, -0.6, -0.4, -0.2], 20) == pytest.approx(0.4)
    # 5 values, window 20: the last 4 in two halves
    assert interest([-1.0, -0.8, -0.6, -0.4, -0.2], 20) == pytest.approx(0.4)
    # window 4 over 6 values: the last 4 only
    assert interest([0.0, -1.0, -0.5, -0.5, -0.1, -0.1], 4) == pytest.approx(0.4)
    # absolute value: a decrease is progress too
    assert interest([-0.2, -0.2, -0.6, -0.6], 20) == pytest.approx(0.4)


def test_competence_is_minus_the_best_type_aware_distance():
    spaces = {"a": A, "b": B}
    outs = [Outcome("a", (0.3, 0.4)), Outcome("b", (0.5, 0.5)), Outcome("a", (0.0, 0.1))]
    # goal (0, 0) in a: distances 0.5 and 0.1 (normalised by diagonal sqrt 2), b is the whole diagonal
    assert competence(spaces.__getitem__, "a", (0.0, 0.0), outs) == pytest.approx(-0.1 / math.sqrt(2))
    assert competence(spaces.__getitem__, "b", (0.0, 0.0), outs[:1]) == -1.0
    assert competence(spaces.__getitem__, "a", (0.0, 0.0), []) == -1.0


def _tree(max_goals=10, window=4, min_share=0.1):
    return RegionTree(
        {"a": 2, "b": 2}, ("s",), window=window, max_goals=max_goals, cuts_per_dim=20, min_child_share=min_share
    )


def _credit(tree, kind, goal, strategy, competence, episode, rng):
    """What the learner does after an episode: credit its leaf, split it if now too full."""
    r = tree.record(kind, goal, strategy, competence, episode)
    return r, tree.split_if_full(r, rng)


def test_split_cuts_where_the_interests_differ_most():
    tree = _tree(max_goals=12)
    rng = generator(0, "split")
    split = None
    # left half (x < 0.5): constant competence; right half: competence improving fast
    for i in range(13):
        left = i % 2 == 0
        x = 0.1 + 0.3 * (i / 13) if left else 0.6 + 0.3 * (i / 13)
        comp = -0.5 if left else -1.0 + 0.15 * i
        _, split = _credit(tree, "a", (x, 0.5), "s", comp, i, rng)
    assert split is not None and split.dim == 0
    assert 0.4 < split.value < 0.6
    kinds = [(r.id, r.kind) for r in tree.leaves]
    assert kinds == [(2, "a"), (3, "a"), (1, "b")]
    left, right = tree.by_id(split.left), tree.by_id(split.right)
    assert left.high[0] == right.low[0] == split.value
    assert all(e.goal[0] < split.value for e in left.history["s"])
    assert all(e.goal[0] >= split.value for e in right.history["s"])
    assert left.n_goals() + right.n_goals() == 13
    # time order kept
    assert [e.episode for e in right.history["s"]] == sorted(e.episode for e in right.history["s"])


def test_split_refused_when_no_cut_keeps_enough_goals():
    tree = _tree(max_goals=3, min_share=0.45)
    rng = generator(0, "split")
    for i, x in enumerate([0.1, 0.1, 0.1, 0.9]):
        _, split = _credit(tree, "a", (x, x), "s", -0.5, i, rng)
    assert split is None and len(tree.leaves) == 2


def test_goals_outside_bounds_are_credited_to_the_border_region():
    tree = _tree()
    r = tree.record("a", (1.7, -0.2), "s", -0.3, 0)
    assert r.kind == "a" and r.history["s"][0].goal == (1.0, 0.0)


def _meta_with_interests():
    cfg = LearnerConfig()
    meta = MetaLevel(cfg, (A, B), ("s0", "s1"))
    ra, rb = meta.tree.leaves
    # (a, s0): interest 0.3; (b, s1): interest 0.1; the others 0
    ra.history["s0"] = [Entry((0.2, 0.2), c, i) for i, c in enumerate([-0.9, -0.9, -0.6, -0.6])]
    rb.history["s1"] = [Entry((0.7, 0.7), c, i) for i, c in enumerate([-0.5, -0.5, -0.4, -0.4])]
    ra.history["s1"] = [Entry((0.9, 0.1), -0.8, 0), Entry((0.5, 0.5), -0.2, 1)]
    meta.refresh_weights()
    return meta


def test_selection_modes_follow_their_distributions():
    meta = _meta_with_interests()
    rng = generator(1, "modes")
    n = 20000
    choices = [meta.choose(rng) for _ in range(n)]
    modes = {m: sum(c.mode == m for c in choices) / n for m in ("p1", "p2", "p3")}
    tol = 4.5 * math.sqrt(0.25 / n)  # 4.5 sigma of a proportion
    assert modes["p1"] == pytest.approx(0.7, abs=tol)
    assert modes["p2"] == pytest.approx(0.2, abs=tol)
    assert modes["p3"] == pytest.approx(0.1, abs=tol)
    p1 = [c for c in choices if c.mode == "p1"]
    share_a_s0 = sum(c.kind == "a" and c.strategy == 0 for c in p1) / len(p1)
    assert share_a_s0 == pytest.approx(0.75, abs=4.5 * math.sqrt(0.1875 / len(p1)))
    assert all((c.kind, c.strategy) in {("a", 0), ("b", 1)} for c in p1)
    p2 = [c for c in choices if c.mode == "p2"]
    for share in (sum(c.kind == "a" for c in p2) / len(p2), sum(c.strategy == 0 for c in p2) / len(p2)):
        assert share == pytest.approx(0.5, abs=4.5 * math.sqrt(0.25 / len(p2)))
    # p3 on (a, s0): near its lowest-competence goal (0.2, 0.2), noise 5% of the width
    p3 = np.array([c.goal for c in choices if c.mode == "p3" and c.kind == "a"])
    assert np.allclose(p3.mean(axis=0), (0.2, 0.2), atol=0.01)
    assert np.allclose(p3.std(axis=0), 0.05, atol=0.01)
    # goals in units of the chosen space
    assert all(B.contains(c.goal) for c in choices if c.kind == "b")


def test_uniform_pair_choice_when_no_interest():
    meta = MetaLevel(LearnerConfig(p1=1.0, p2=0.0, p3=0.0), (A, B), ("s0", "s1"))
    rng = generator(2, "uniform")
    picks = [meta.choose(rng) for _ in range(4000)]
    for kind in "ab":
        for s in (0, 1):
            assert sum(c.kind == kind and c.strategy == s for c in picks) / 4000 == pytest.approx(0.25, abs=0.035)


def test_strategy_cost_divides_interest():
    meta = MetaLevel(LearnerConfig(strategy_cost=(("s0", 3.0),)), (A, B), ("s0", "s1"))
    meta.tree.leaves[0].history["s0"] = [Entry((0.2, 0.2), c, i) for i, c in enumerate([-0.9, -0.9, -0.6, -0.6])]
    meta.refresh_weights()
    _, w = meta.pair_weights()
    assert w[0] == pytest.approx(0.1)


def test_incremental_nn_matches_brute_force():
    rng = generator(3, "nn")
    idx = IncrementalNN(2, buffer_size=8)
    pts = rng.uniform(0, 1, (700, 2))
    pts[100] = pts[50]  # an exact duplicate: the lower id answers
    for i, p in enumerate(pts):
        idx.add(tuple(p), i)
        if i % 97 == 0 or i == 699:
            qs = rng.uniform(0, 1, (30, 2))
            d, ids = idx.query_many(qs)
            for q, dd, ii in zip(qs, d, ids, strict=True):
                brute = np.sqrt(((pts[: i + 1] - q) ** 2).sum(axis=1))
                j = int(np.argmin(brute))
                assert ii == j and dd == pytest.approx(brute[j])
                assert idx.query(tuple(q)) == (pytest.approx(brute[j]), j)
    assert idx.query(tuple(pts[50])) == (0.0, 50)
    assert len(idx) == 699


def test_memory_inverse_model_and_fallback():
    mem = Memory((A, B), 2)
    assert mem.nearest(A, (0.5, 0.5)) is None
    mem.add(np.zeros(2), Outcome("b", (1.0, 1.0)))  # b's (0.5, 0.5) in its own units; (1, 1) clipped in a's
    mem.add(np.ones(2), Outcome("b", (0.2, 0.2)))
    nb = mem.nearest(A, (0.2, 0.3))  # no 'a' yet: fallback by rest position in a's coordinates
    assert nb.fallback and nb.index == 1 and nb.distance == pytest.approx(0.1 / math.sqrt(2))
    err, ids = mem.inverse_errors(A, np.array([[0.0, 0.0]]))
    assert err.tolist() == [1.0] and ids.tolist() == [-1]
    mem.add(np.full(2, 0.5), Outcome("a", (0.9, 0.9)))
    nb = mem.nearest(A, (0.2, 0.3))
    assert not nb.fallback and nb.index == 2
    assert nb.distance == pytest.approx(math.hypot(0.7, 0.6) / math.sqrt(2))
    err, ids = mem.inverse_errors(B, np.array([[0.2, 0.4], [2.0, 2.0]]))
    assert ids.tolist() == [1, 0]
    assert err == pytest.approx([0.1 / math.sqrt(2), math.hypot(0.5, 0.5) / math.sqrt(2)])
    assert mem.policy(2).tolist() == [0.5, 0.5]


@pytest.mark.parametrize(
    ("name", "needle"),
    [
        ("mimicry-4", "teachers: 1..3"),
        ("mimicry", "needs a teacher"),
        ("dance", "unknown strategy"),
        ("autonomous-1", "takes no teacher"),
    ],
)
def test_bad_strategy_names(name, needle):
    with pytest.raises(ValueError, match=needle):
        make_strategy(name, 3)


def test_probabilities_must_sum_to_one():
    from sgim_repro.config import ConfigError

    with pytest.raises(ConfigError, match="p1 \\+ p2 \\+ p3"):
        LearnerConfig(p1=0.5)


def test_interest_rules_hand_computed():
    from sgim_repro.learner.interest import InterestRule

    h = [
        Entry((0.5,), c, i, r)
        for i, (c, r) in enumerate(
            [(-1.0, True), (-0.8, False), (-1.0, True), (-0.6, False), (-0.4, False), (-0.2, False)]
        )
    ]
    # all six: last 6 in halves (-1, -0.8, -1) / (-0.6, -0.4, -0.2): |-0.933 + 0.4| = 0.5333
    assert InterestRule().of(h, 20) == pytest.approx(abs((-2.8 / 3) - (-1.2 / 3)))
    # non-random only: (-0.8, -0.6) / (-0.4, -0.2) -> 0.4
    assert InterestRule(non_random=True).of(h, 20) == pytest.approx(0.4)
    assert InterestRule(non_random=True).count(h) == 4 and InterestRule().count(h) == 6
    # signed: a fall in competence is no progress
    falling = [Entry((0.5,), c, i) for i, c in enumerate([-0.2, -0.2, -0.6, -0.6])]
    assert InterestRule().of(falling, 20) == pytest.approx(0.4)
    assert InterestRule(signed=True).of(falling, 20) == 0.0
    assert interest([-0.6, -0.6, -0.2, -0.2], 20, signed=True) == pytest.approx(0.4)
    # min_episodes 6: four entries are not enough; larger than the window is allowed
    assert InterestRule(min_episodes=6).of(falling, 20) == 0.0
    assert InterestRule(min_episodes=6).of(h, 4) == pytest.approx(0.5)  # (-1, -0.6) / (-0.4, -0.2)


def test_young_pairs_weigh_as_the_heaviest_with_young_interest_max():
    cfg = LearnerConfig(young_interest="max")
    meta = MetaLevel(cfg, (A, B), ("s0", "s1"))
    meta.tree.leaves[0].history["s0"] = [Entry((0.2, 0.2), c, i) for i, c in enumerate([-0.9, -0.9, -0.6, -0.6])]
    meta.refresh_weights()
    _, w = meta.pair_weights()
    # (a, s0) has interest 0.3; the three young pairs weigh 0.3 too
    assert list(w) == pytest.approx([0.3, 0.3, 0.3, 0.3])
    _, w0 = MetaLevel(LearnerConfig(), (A, B), ("s0", "s1")).pair_weights()
    assert list(w0) == [0.0] * 4


def test_subspace_weight_mean_draws_a_subspace_by_its_mean_interest():
    """a cut in 3 regions each of interest 0.3, b one region of interest 0.3: sum favours a 3:1, mean 1:1."""
    out = {}
    for rule in ("sum", "mean"):
        meta = MetaLevel(LearnerConfig(p1=1.0, p2=0.0, p3=0.0, subspace_weight=rule), (A, B), ("s0",))
        rng = generator(5, "split")
        for i in range(12):
            _credit(meta.tree, "a", (0.04 + 0.08 * i, 0.5), "s0", -1.0, i, rng)
        meta.tree.split(meta.tree.leaves[0], rng)
        meta.tree.split(meta.tree.leaves[0], rng)
        assert [r.kind for r in meta.tree.leaves] == ["a", "a", "a", "b"]
        for r in meta.tree.leaves:
            r.history["s0"] = [Entry(r.low, c, i) for i, c in enumerate([-0.9, -0.9, -0.6, -0.6])]
        meta.refresh_weights()
        rng = generator(7, rule)
        picks = [meta.choose(rng).kind for _ in range(4000)]
        out[rule] = picks.count("a") / 4000
    assert out["sum"] == pytest.approx(0.75, abs=0.035)
    assert out["mean"] == pytest.approx(0.5, abs=0.035)


def test_mimicry_request_rules(world):
    from sgim_repro.env.tabletop import TabletopArm  # noqa: F401  (the world's environment)

    t = world.teacher(2)
    space = world.env.spaces[1] if world.env.spaces[1].name == "place" else world.env.spaces[0]
    goal = t.demos[17].outcome
    assert t.nearest_demo(space, goal).index == 17
    near = {t.near_demo(space, goal, 5, generator(i, "near")).index for i in range(60)}
    ranked = sorted(t.demos, key=lambda d: math.dist(space.normalise(d.outcome), space.normalise(goal)))[:5]
    assert near == {d.index for d in ranked}
    assert t.near_demo(space, goal, 1, generator(0, "near")).index == 17
