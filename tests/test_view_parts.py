"""The viewer's pure parts, on hand-made inputs: colours, the interest table and heat map, the choice and
layout of animated episodes, the blueprint's ids, the table's bounds."""

import itertools

import numpy as np
import pytest

from sgim_repro.viewers import palette
from sgim_repro.viewers.animation import ATTEMPTS, GAP, Animator, Motion, parse_episodes, teacher_body_env
from sgim_repro.viewers.blueprint import RunView, default_blueprint
from sgim_repro.viewers.interest import InterestTable, Leaf, heat_map, heat_map_layout


def test_colours_are_the_paper_figures_colours():
    from sgim_repro.paper_figures import style

    assert palette.STRATEGY_HEX == style.STRATEGY_COLOUR
    assert {a: c for a, (c, _) in style.ALGORITHM_STYLE.items()} == palette.ALGORITHM_HEX
    assert {k: v for k, v in palette.KIND_HEX.items() if k != "mean"} == style.KIND_COLOUR


def test_unknown_names_get_distinct_unused_colours():
    p = palette.Palette(palette.STRATEGY_HEX)
    known = {p(s) for s in palette.STRATEGY_HEX}
    extra = [p(f"new-{i}") for i in range(5)]
    assert len(set(extra)) == 5 and not set(extra) & known
    assert p("new-0") == extra[0]  # stable


def test_run_colours():
    c = palette.run_colours(["sgim-acts", "sagg-riac", "sgim-acts", "my-algo"])
    assert c[0] == palette.rgb("#9467bd") and c[1] == (0, 0, 0)
    assert len(set(c)) == 4


def test_viridis_ends_and_clipping():
    out = palette.viridis(np.array([-1.0, 0.0, 0.5, 1.0, 2.0]))
    assert out.shape == (5, 3) and out.dtype == np.uint8
    assert tuple(out[1]) == palette.rgb("#440154") == tuple(out[0])
    assert tuple(out[3]) == palette.rgb("#fde725") == tuple(out[4])
    assert tuple(out[2]) == palette.rgb("#21918c")


def _table() -> InterestTable:
    """Roots 0 (throw) and 1 (place); region 0 split into 2 and 3; strategies a and b."""
    t = InterestTable(("throw", "place"), (2, 2), ("a", "b"))
    t.update(0, "a", 0.2)
    t.update(1, "b", 0.5)
    t.split(0, "throw", Leaf(2, "throw", (0.0, 0.0), (0.5, 1.0)), Leaf(3, "throw", (0.5, 0.0), (1.0, 1.0)))
    t.update(2, "a", 0.1)
    t.update(3, "b", 0.3)
    return t


def test_interest_table_by_hand():
    t = _table()
    assert [leaf.id for leaf in t.columns()] == [2, 3, 1]
    cols, m = t.matrix()
    np.testing.assert_array_equal(m, [[0.1, 0.0, 0.0], [0.0, 0.3, 0.5]])
    assert t.best_by_strategy() == {"a": 0.1, "b": 0.5}  # region 0's 0.2 went with the split
    assert t.max_seen == 0.5
    assert [(leaf.id, s, v) for leaf, s, v in t.top(2)] == [(1, "b", 0.5), (3, "b", 0.3)]
    assert t.best_strategy(3) == "b" and t.best_strategy(1) == "b" and t.best_strategy(99) is None
    assert heat_map_layout(cols) == [2, 3, None, 1]


def test_heat_map_by_hand():
    t = _table()
    hm = heat_map(t, lambda s: (1, 2, 3))
    assert hm.image.shape == (2, 4, 3)
    assert (hm.image[:, 2] == 255).all()  # the blank column between throw and place
    np.testing.assert_array_equal(hm.image[1, 3], palette.viridis(np.array(1.0)))  # b in region 1: the largest
    np.testing.assert_array_equal(hm.image[0, 1], palette.viridis(np.array(0.0)))
    texts = [label[2] for label in hm.labels]
    for needle in ("a", "b", "throw", "place", "2", "3", "1", "colour: 0 to 0.5000 (the largest now)"):
        assert needle in texts, needle
    assert "top 1: place 1 x b = 0.5000" in texts
    assert hm.scale[0] > 0 and hm.scale[1] > 0


def test_parse_episodes():
    assert parse_episodes("auto") == "auto" and parse_episodes(" NONE ") == "none"
    assert parse_episodes("3, 40,3") == frozenset({3, 40})
    with pytest.raises(ValueError, match="'x'"):
        parse_episodes("3,x")


def _motion(duration: float) -> Motion:
    t = np.linspace(0.0, duration, 5)
    return Motion(t, np.zeros((5, 4, 2)), np.zeros((5, 2)), t, 2)


def test_animator_chooses_from_mid_run_once_per_strategy_and_lays_out_back_to_back():
    a = Animator("auto", budget=100)
    a.decision(0, 10, "autonomous", (0.0, 0.0))  # before half the budget
    assert not a.wants()
    a.decision(5, 50, "autonomous", (1.0, 0.0))
    shown = []
    for i in range(ATTEMPTS + 2):
        if a.wants():
            shown.append(a.add(50 + i, _motion(1.0)))
    assert [s.movement for s in shown] == list(range(50, 50 + ATTEMPTS))
    assert shown[0].start == 0.0 and shown[1].start == pytest.approx(1.0 + GAP)
    a.decision(6, 60, "autonomous", (1.0, 0.0))  # the strategy was shown already
    assert not a.wants()
    a.decision(7, 70, "mimicry-3", (1.0, 0.0))
    a.demonstration(3, (0.1,) * 10, (0.5, 0.5))
    assert a.teacher_request() == (3, (0.1,) * 10) and a.teacher_request() is None  # once per episode
    a.teacher_motion(_motion(2.0))
    seg = a.add(70, _motion(1.0))
    assert seg.end - seg.start == pytest.approx(2.0)  # as long as the longer of the two
    assert seg.teacher_id == 3 and seg.demonstrated == (0.5, 0.5) and "teacher 3" in seg.caption


def test_animator_explicit_episodes_and_none():
    a = Animator(frozenset({4}), budget=100)
    a.decision(3, 0, "autonomous", None)
    assert not a.wants()
    a.decision(4, 1, "autonomous", None)
    assert a.wants()
    n = Animator("none", budget=100)
    n.decision(4, 60, "autonomous", None)
    assert not n.wants()


def test_teacher_body_env(world):
    env = world.env
    mirrored = [t for t in world.teachers if t.body.get("mirror")]
    assert mirrored, "the default world's teacher 3 is the learner's mirror image"
    tenv = teacher_body_env(env, mirrored[0])
    assert tenv is not None and tenv.body.mirror is True and tenv.config == env.config
    assert teacher_body_env(env, None) is None
    assert teacher_body_env(object(), mirrored[0]) is None


def test_blueprint_ids_are_derived_from_the_layout():
    def ids(bp):
        out = []

        def walk(part):
            out.append(part.id)
            for c in getattr(part, "contents", None) or []:
                if not isinstance(c, str):
                    walk(c)

        walk(bp.root_container)
        return out

    runs = [RunView("a-s0", "runs/a-s0/", "sgim-acts", kinds=("throw",)), RunView("b-s0", "runs/b-s0/", "sagg-riac")]
    assert ids(default_blueprint(runs)) == ids(default_blueprint(runs))
    assert ids(default_blueprint()) == ids(default_blueprint())
    with pytest.raises(ValueError, match="timeline"):
        default_blueprint(timeline="log_time")


def test_table_bounds_hold_every_subspace(world):
    from sgim_repro.viewers.geometry import arm_bounds, outline, table_bounds

    x0, x1, y0, y1 = table_bounds(world.env)
    for s in world.env.spaces:
        o = outline(s, polar=True)
        assert x0 <= o[:, 0].min() and o[:, 0].max() <= x1 and y0 <= o[:, 1].min() and o[:, 1].max() <= y1
    a0, a1, b0, b1 = arm_bounds(world.env)
    assert x0 <= a0 < a1 <= x1 and a1 - a0 < x1 - x0  # the arm's pane is a close-up
    assert b0 < 0 < b1


def test_the_screenshot_script_skips_without_a_browser(tmp_path):
    import subprocess
    import sys

    res = subprocess.run(
        [
            sys.executable,
            "-P",
            "-m",
            "sgim_repro.viewers.screenshots",
            "--browser",
            str(tmp_path / "no-chromium"),
            "--out",
            str(tmp_path / "shots"),
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    assert res.returncode == 0
    assert res.stderr.startswith("skipped: --browser") and "apt-get install -y chromium" in res.stderr
    assert not (tmp_path / "shots").exists()


# ----- a long run's summaries: log error, windowed shares, rolling competence ------------------------------
def test_log10_error_and_its_floor():
    from sgim_repro.viewers.shares import ERROR_FLOOR, log10_error

    assert log10_error(0.01) == pytest.approx(-2.0) and log10_error(1.0) == 0.0
    assert log10_error(0.0) == log10_error(ERROR_FLOOR / 10) == pytest.approx(-6.0)  # never minus infinity


def test_share_window_cuts_the_budget_into_forty():
    from sgim_repro.viewers.shares import share_window

    assert share_window(10_000) == 250 and share_window(10_001) == 251 and share_window(7) == 1
    assert share_window(0) == 100  # no budget known


def test_window_shares_by_hand():
    from sgim_repro.viewers.shares import WindowShares

    w = WindowShares(10)
    assert w.add(0, "a") == [] and w.add(3, "b") == [] and w.add(9, "a") == []
    closed = w.add(25, "b")  # closes [0, 10) and the empty [10, 20)
    assert [(c.start, c.end, c.counts) for c in closed] == [(0, 10, {"a": 2, "b": 1}), (10, 20, {})]
    assert closed[0].n == 3 and closed[0].share("a") == pytest.approx(2 / 3) and closed[1].share("a") == 0.0
    last = w.finish(27)
    assert (last.start, last.end, last.counts) == (20, 27, {"b": 1})
    assert w.finish(30) is None  # nothing left
    with pytest.raises(ValueError, match="at least 1 movement"):
        WindowShares(0)


def test_rolling_mean_by_hand():
    from sgim_repro.viewers.shares import Rolling

    r = Rolling(2)
    assert r.add("a", 1.0) == 1.0 and r.add("a", 0.0) == 0.5
    assert r.add("b", -1.0) == -1.0  # each name its own window
    assert r.add("a", -1.0) == -0.5  # the first value left the window
    with pytest.raises(ValueError, match="at least 1"):
        Rolling(0)


def test_share_image_by_hand():
    from sgim_repro.viewers.shares import Window, share_image

    colours = {"a": (1, 1, 1), "b": (2, 2, 2), "c": (3, 3, 3)}
    wins = [Window(0, 10, {"a": 3, "b": 1}), Window(10, 20, {}), Window(20, 30, {"c": 1, "a": 1})]
    img = share_image(wins, ("a", "b"), colours.__getitem__, columns=4, height=4)
    assert img.shape == (4, 4, 3) and img.dtype == np.uint8
    # column 0 from the top: b (25%), then a (75%) down to the bottom
    assert [tuple(p) for p in img[:, 0]] == [(2, 2, 2), (1, 1, 1), (1, 1, 1), (1, 1, 1)]
    assert (img[:, 1] == 255).all() and (img[:, 3] == 255).all()  # an empty window, a column without one
    # column 2: a first (the bottom half), the unknown c after the known labels (the top half)
    assert [tuple(p) for p in img[:, 2]] == [(3, 3, 3), (3, 3, 3), (1, 1, 1), (1, 1, 1)]


def test_every_heat_map_column_is_labelled_staggered_so_ids_do_not_overlap():
    from sgim_repro.viewers.interest import _CHAR, _PAD, id_rows

    assert id_rows(30.0, 2) == 1 and id_rows(10.0, 2) == 3 and id_rows(23.0, 2) == 1 and id_rows(22.9, 2) == 2
    t = InterestTable(("throw",), (2,), ("a",))
    ids = list(range(1, 41))
    for k, rid in enumerate(ids):  # 40 leaves: far more columns than a label's width
        t.leaves[rid] = Leaf(rid, "throw", (k / 40, 0.0), ((k + 1) / 40, 1.0))
    del t.leaves[0]
    hm = heat_map(t, lambda s: (0, 0, 0))
    id_labels = [(x, y, text) for x, y, text, _ in hm.labels if text.isdigit()]
    assert sorted(int(text) for _, _, text in id_labels) == ids  # every column
    by_row = {}
    for x, y, text in id_labels:
        by_row.setdefault(y, []).append((x, text))
    assert len(by_row) > 1
    for row in by_row.values():
        row.sort()
        for (x0, t0), (x1, t1) in itertools.pairwise(row):
            assert x1 - x0 >= max(len(t0), len(t1)) * _CHAR + _PAD - 1e-9  # in pane pixels: no overlap
    texts = [label[2] for label in hm.labels]
    assert "strategy" in texts and "region (id), grouped by outcome type" in texts


def _tab_names(bp) -> list[str]:
    root = bp.root_container
    return [str(c.name) for c in root.contents] if type(root).__name__ == "Tabs" else [str(root.name)]


def test_the_animation_has_its_own_tab_opened_by_the_animation_timeline():
    one = RunView("a-s0")
    assert _tab_names(default_blueprint([one])) == ["a-s0", "a-s0: animation"]
    assert _tab_names(default_blueprint([one], animate=False)) == ["a-s0"]  # nothing animated: no empty tab
    assert default_blueprint([one]).root_container.active_tab == 0
    assert default_blueprint([one], "animation").root_container.active_tab == 1
    two = [RunView("a-s0", "runs/a-s0/"), RunView("b-s0", "runs/b-s0/")]
    assert _tab_names(default_blueprint(two)) == ["compare", "a-s0", "b-s0", "a-s0: animation", "b-s0: animation"]
    assert default_blueprint(two, "animation").root_container.active_tab == 3
    assert _tab_names(default_blueprint(two, "animation", animate=False)) == ["compare", "a-s0", "b-s0"]
    assert default_blueprint(two, "animation", animate=False).root_container.active_tab == 0


def test_legend_positions_lie_in_the_room_the_table_bounds_keep(world):
    from sgim_repro.viewers.geometry import LEGEND_ROOM, legend_positions, outline, table_bounds

    x0, x1, y0, y1 = table_bounds(world.env)
    drawn = np.vstack([outline(s, polar=True) for s in world.env.spaces])
    room_end = drawn[:, 0].min()
    pos = legend_positions(world.env, 12)
    assert all(x0 < x < room_end and y0 < y < y1 for x, y in pos)
    assert [y for _, y in pos] == sorted(y for _, y in pos)  # top down
    assert room_end - x0 >= LEGEND_ROOM * (x1 - room_end)
