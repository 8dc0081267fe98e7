"""Gaps, SGIM-ACTS against SGIM-D, and the per-point mechanism table (sgim_repro.analysis.mechanisms)."""

import math

import numpy as np
import polars as pl
import pytest

from sgim_repro.analysis.mechanisms import demo_distances, gap_change, gaps, log_gap, mechanism_table, schedule_test


def test_log_gap_by_hand():
    g, se = log_gap(np.array([2.0, 2.0 * math.e]), np.array([1.0, 1.0]))
    assert g == pytest.approx(math.log(2) + 0.5) and se == pytest.approx(math.sqrt(0.5 / 2))
    # every error times the same factor: the gap does not move
    a, b = np.array([0.01, 0.02, 0.03]), np.array([0.004, 0.005, 0.007])
    assert log_gap(3 * a, 3 * b)[0] == pytest.approx(log_gap(a, b)[0])


@pytest.mark.parametrize(
    ("variant", "base", "word"),
    [
        ((0.2, 0.05), (0.7, 0.05), "shown"),
        ((0.65, 0.05), (0.7, 0.05), "not shown"),
        ((1.2, 0.05), (0.7, 0.05), "contradicted"),
    ],
)
def test_gap_change_labels_each_side(variant, base, word):
    d, lo, hi, w = gap_change(variant, base)
    assert d - lo == pytest.approx(hi - d)
    assert w == word and d == pytest.approx(variant[0] - base[0])
    assert hi - d == pytest.approx(1.959964 * math.sqrt(0.005), rel=1e-5)


def _tables(acts, d, kind="mean"):
    rows = []
    for alg, vals in (("sgim-acts", acts), ("sgim-d", d)):
        for s, v in enumerate(vals):
            rows.append(
                {
                    "run": f"{alg}-s{s}",
                    "algorithm": alg,
                    "seed": s,
                    "movement": 100,
                    "episode": 1,
                    "kind": kind,
                    "error": v,
                }
            )
    return {"evaluations": pl.DataFrame(rows)}


def test_schedule_test_words_on_each_side():
    low, high = [0.1 + 0.01 * i for i in range(10)], [0.5 + 0.01 * i for i in range(10)]
    assert schedule_test(_tables(low, high))["verdict"] == "active choice wins"
    res = schedule_test(_tables(high, low))
    assert res["verdict"] == "the schedule wins" and res["diff"] == pytest.approx(0.4) and res["p_schedule"] < 0.01
    mixed = [0.3 + 0.01 * i for i in range(10)]
    assert schedule_test(_tables(mixed, list(reversed(mixed))))["verdict"] == "neither"
    assert (
        schedule_test({"evaluations": _tables(low, high)["evaluations"].filter(pl.col("algorithm") == "sgim-d")})
        is None
    )


def test_gaps_against_the_base_point():
    base = _tables([0.02] * 5 + [0.03] * 5, [0.01] * 5 + [0.015] * 5)
    closer = _tables([0.02] * 5 + [0.03] * 5, [0.019] * 5 + [0.028] * 5)
    g = gaps([("base", base), ("v", closer)], [("sgim-d", "mean")])
    assert g["shrinks"].to_list() == ["", "shown"] and g["ratio"][0] == pytest.approx(2.0)


def test_mechanism_table_by_hand(world):
    n = len(world.benchmark["place"])
    dd = demo_distances(world, "place")
    assert dd.shape == (n,) and (dd > 0).all()  # the benchmark is offset from the demonstrations
    # errors equal to the distance to the demonstrations: rho = 1, the far third worse than the near third
    rows = [
        {"run": f"a-s{r}", "algorithm": "a", "kind": "place", "point": j, "error": float(dd[j]), "stored": 100}
        for r in range(2)
        for j in range(n)
    ]
    t = mechanism_table(pl.DataFrame(rows), world).row(0, named=True)
    assert t["runs"] == 2 and t["stored"] == 100 and t["rho_demo"] == pytest.approx(1.0)
    assert t["far_third"] > t["near_third"] and t["error_sqrt_n"] == pytest.approx(dd.mean() * 10)


def test_paired_gap_change_by_hand():
    from sgim_repro.analysis.mechanisms import paired_gap_change

    # the same runs evaluated twice: SGIM-ACTS's errors halve on the part, sgim-d's stay
    whole = _tables([0.02, 0.04, 0.03], [0.01, 0.02, 0.03])
    part = _tables([0.01, 0.02, 0.015], [0.01, 0.02, 0.03])
    d, lo, hi, word = paired_gap_change(part, whole, "sgim-d", "mean")
    assert d == pytest.approx(math.log(0.5)) and lo == pytest.approx(d) == pytest.approx(hi) and word == "shown"
