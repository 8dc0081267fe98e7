"""The claims' statistics (docs/claims.md) on hand-made runs: each rule and each bug the audit found."""

import json
import math

import numpy as np
import polars as pl
import pytest
from scipy import stats

from sgim_repro.analysis.claims import ClaimsConfig, _above, _below, _decide, _less, check_claims, final_errors
from sgim_repro.analysis.claims import Test as ClaimTest
from sgim_repro.analysis.stats import (
    cohen_d,
    holm,
    kendall_increasing,
    mann_whitney_less,
    mean_t_interval,
    seeds_needed,
    smallest_exact_n,
    welch_interval,
)
from sgim_repro.experiment import ALGORITHMS
from sgim_repro.seeding import generator

OTHERS = [a for a in ALGORITHMS if a != "sgim-acts"]


def test_stats_hand_computed():
    assert holm([0.01, 0.04, 0.03]) == pytest.approx([0.03, 0.06, 0.06])
    p, eff = mann_whitney_less(np.array([1.0, 2.0, 3.0]), np.array([4.0, 5.0, 6.0]))
    assert p == pytest.approx(1 / 20) and eff == 1.0
    tau, p = kendall_increasing(np.array([0.1, 0.2, 0.3, 0.4, 0.5]))
    assert tau == pytest.approx(1.0) and p == pytest.approx(1 / 120)
    # t interval of (1, 2, 3): mean 2, s = 1, t(0.975, 2) = 4.3027
    m, lo, hi = mean_t_interval(np.array([1.0, 2.0, 3.0]))
    assert m == 2.0 and hi - m == pytest.approx(4.302653 / math.sqrt(3), rel=1e-5) and m - lo == pytest.approx(hi - m)
    assert mean_t_interval(np.array([1.0, 1.0])) == (1.0, 1.0, 1.0)
    # Welch against scipy's own interval
    x, y = np.array([1.0, 2.0, 4.0, 7.0]), np.array([3.0, 5.0, 6.0, 9.0, 12.0])
    ref = stats.ttest_ind(x, y, equal_var=False).confidence_interval(0.95)
    d, lo, hi = welch_interval(x, y)
    assert d == pytest.approx(x.mean() - y.mean()) and (lo, hi) == pytest.approx((ref.low, ref.high))
    # Cohen's d: means 1 and 3, both s.d. 1 -> d = -2
    assert cohen_d(np.array([0.0, 1.0, 2.0]), np.array([2.0, 3.0, 4.0])) == pytest.approx(-2.0)
    assert cohen_d(np.array([1.0, 1.0])) == math.inf and cohen_d(np.array([0.0, 0.0])) == 0.0


def test_seeds_needed_hand_computed():
    # exact floors: C(2n, n) > 1/level; 2^n > 1/level
    assert smallest_exact_n("mann-whitney", 0.01 / 8) == 6  # 1/C(10, 5) = 1/252 > 0.00125 > 1/C(12, 6) = 1/924
    assert smallest_exact_n("signed-rank", 0.01 / 3) == 9  # 2^8 = 256 < 300, 2^9 = 512
    z = stats.norm.ppf(1 - 0.00125) + stats.norm.ppf(0.8)
    assert seeds_needed(0.83, "mann-whitney", 0.00125) == math.ceil(2 * z * z / 0.83**2 / (3 / math.pi)) == 46
    assert seeds_needed(-0.5, "mann-whitney", 0.01) == math.inf
    assert seeds_needed(100.0, "signed-rank", 0.01 / 3) == 9  # the exact floor binds


def test_t_band_holds_its_level_at_eight_runs():
    """The percentile bootstrap covered 87-89% with 8-10 runs; the t interval must cover ~95% (normal data)."""
    rng = generator(0, "coverage")
    x = rng.normal(0.0, 1.0, size=(4000, 8))
    hits = 0
    for row in x:
        _, lo, hi = mean_t_interval(row)
        hits += lo <= 0.0 <= hi
    assert 0.94 <= hits / len(x) <= 0.96


def _verdict(t, m: int = 1) -> str:
    return _decide([t], ClaimsConfig())[0].verdict


def test_verdicts_hold_fail_and_undecided():
    # 8 vs 8 separated: p = 1/12870: holds
    assert _verdict(_less("a<b", np.arange(8.0), np.arange(8.0) + 10, "x")) == "holds"
    # 2 vs 2 pointing the claimed way: cannot decide; the seeds its effect would need are reported
    t = _decide([_less("a<b", np.array([0.0, 1.0]), np.array([0.5, 2.0]), "x")], ClaimsConfig())[0]
    assert t.verdict == "undecided" and 7 <= t.needed < math.inf
    # 2 vs 2 pointing the other way by a little: undecided too (its interval holds both signs), needs inf
    t = _decide([_less("a<b", np.array([0.5, 2.0]), np.array([0.0, 1.0]), "x")], ClaimsConfig())[0]
    assert t.verdict == "undecided" and t.needed == math.inf
    # 10 vs 10 clearly the other way: contradicted, fails
    assert _verdict(_less("a<b", np.arange(10.0) + 20, np.arange(10.0), "x")) == "fails"


def _made(effect, low, high, *, direction="less", sesoi=0.0, p=0.5, n=20):
    return ClaimTest(
        "t", "x", 0.0, p, effect=effect, low=low, high=high, d=effect, n=n, direction=direction, sesoi=sesoi
    )


@pytest.mark.parametrize(
    ("low", "high", "sesoi", "verdict"),
    [
        (-0.0079, -0.0028, 0.0, "undecided"),  # wholly on the claimed side, not significant: never fails
        (-0.0079, -0.0028, 0.01, "undecided"),  # ... even when every value in it is below the SESOI
        (-0.002, 0.003, 0.0, "undecided"),  # holds 0, does not exclude the claimed side
        (-0.002, 0.003, 0.001, "undecided"),  # holds -0.001: an effect of interest is not excluded
        (-0.0005, 0.003, 0.001, "fails"),  # holds 0 and excludes every effect of 0.001 or more the claimed way
        (0.001, 0.003, 0.0, "fails"),  # wholly on the denied side
    ],
)
def test_fails_only_when_the_interval_contradicts_the_claim(low, high, sesoi, verdict):
    assert _verdict(_made((low + high) / 2, low, high, sesoi=sesoi)) == verdict
    # the same for a claimed increase, mirrored
    assert _verdict(_made(-(low + high) / 2, -high, -low, direction="greater", sesoi=sesoi)) == verdict


def test_no_verdict_from_post_hoc_power():
    """The old rule failed a test once the runs numbered the seeds its observed effect would need. Here 60
    runs, d = -1 (21 seeds would do), not significant, interval on the claimed side: undecided now."""
    t = ClaimTest("t", "x", 0.0, 0.02, effect=-0.5, low=-0.8, high=-0.2, d=-1.0, n=60, kind="mann-whitney")
    t = _decide([t], ClaimsConfig())[0]
    assert t.n >= t.needed and t.verdict == "undecided"


def test_d_has_the_sign_of_the_effect():
    t = _less("a<b", np.arange(8.0), np.arange(8.0) + 10, "x")
    assert t.effect < 0 and t.d < 0
    t = _below("x<1", np.array([0.1, 0.2, 0.4]), 1.0, "x")
    assert t.effect < 0 and t.d < 0
    t = _above("x>0", np.array([0.1, 0.2, 0.4]), 0.0, "x")
    assert t.effect > 0 and t.d > 0 and t.direction == "greater"
    # the seeds it would need are for the claimed direction whichever sign d has
    assert all(_decide([x], ClaimsConfig())[0].needed < math.inf for x in (_less("a", [0, 1.0], [2, 3.0], "x"),))


def _tables(final: dict[str, list[float]], early: dict[str, list[float]] | None = None, decisions=None, budget=1000):
    """Runs with errors at 0 (1.0), at 10% of the budget (``early``, default 0.9) and at the end (``final``)."""
    runs, evs = [], []
    for alg, vals in final.items():
        for seed, v in enumerate(vals):
            rid = f"{alg}-s{seed}"
            runs.append({"run": rid, "algorithm": alg, "seed": seed, "movements": budget})
            e0 = (early or {}).get(alg, [0.9] * len(vals))[seed]
            key = {"run": rid, "algorithm": alg, "seed": seed}
            for kind in ("mean", "throw", "place"):
                evs += [
                    {**key, "movement": 0, "episode": 0, "kind": kind, "error": 1.0},
                    {**key, "movement": budget // 10, "episode": 1, "kind": kind, "error": e0},
                    {**key, "movement": budget, "episode": 9, "kind": kind, "error": v},
                ]
    dec = decisions if decisions is not None else pl.DataFrame(schema=DECISIONS)
    return {"runs": pl.DataFrame(runs), "evaluations": pl.DataFrame(evs), "decisions": dec}


DECISIONS = {
    "run": pl.String,
    "algorithm": pl.String,
    "seed": pl.Int64,
    "movements_before": pl.Int64,
    "strategy": pl.String,
    "kind": pl.String,
}


def _decisions(per_run: dict[str, list[tuple[int, str, str]]]) -> pl.DataFrame:
    """Decision rows of runs named ``<algorithm>-s<seed>``, with the algorithm and seed columns every table has."""
    rows = []
    for r, eps in per_run.items():
        alg, _, seed = r.rpartition("-s")
        rows += [
            {"run": r, "algorithm": alg, "seed": int(seed), "movements_before": m, "strategy": s, "kind": k}
            for m, s, k in eps
        ]
    return pl.DataFrame(rows, schema=DECISIONS)


def _good(n=10):
    f = {a: [0.5 + 0.01 * s for s in range(n)] for a in ALGORITHMS}
    f["sgim-acts"] = [0.1 + 0.01 * s for s in range(n)]
    return f


def test_claim1_holds_on_separated_runs_and_json_parses():
    res = check_claims(_tables(_good()), ClaimsConfig(), "paper")
    c1 = res[0]
    assert c1.verdict == "holds" and c1.expected and c1.parts == "10/10"
    # one rank-sum over 10 vs 10 separated runs: p = 1 / C(20, 10); Holm over 10 tests
    assert c1.tests[0].p == pytest.approx(1 / math.comb(20, 10)) and c1.tests[0].p_holm == pytest.approx(10 / 184756)
    data = json.loads(json.dumps([r.to_dict() for r in res]))  # every verdict JSON-able (numpy bools were not)
    assert [c["claim"] for c in data] == list(range(1, 9))
    assert data[0]["verdict"] == "holds" and data[0]["holds"] is True and data[0]["sentence"].startswith("SGIM-ACTS")
    assert data[0]["tests"][0]["ci95"][0] < data[0]["tests"][0]["ci95"][1] < 0


def test_claim1_decrease_is_measured_after_the_bootstrap():
    """The error at movement 0 is 1 by definition: a run that stays at its early error has not decreased it."""
    f = _good()
    flat = _tables(f, early={"sgim-acts": list(f["sgim-acts"])})
    c1 = check_claims(flat, ClaimsConfig(), "paper")[0]
    falls = [t for t in c1.tests if "falls" in t.name]
    assert len(falls) == 2 and all(t.verdict != "holds" for t in falls) and c1.verdict != "holds"


def test_runs_are_paired_by_id_not_by_text_order_or_position():
    """From seed 10, run ids sort as text (s10 < s2): the early/final pairing must follow the id."""
    f = _good(12)
    early = {a: [v + 0.2 for v in vals] for a, vals in f.items()}
    fin = final_errors(_tables(f, early))
    assert fin.filter(pl.col("algorithm") == "sgim-acts")["error"].max() == pytest.approx(0.21)
    c1 = check_claims(_tables(f, early), ClaimsConfig(), "paper")[0]
    falls = [t for t in c1.tests if "falls" in t.name]
    assert all(t.effect == pytest.approx(-0.2) and t.low == pytest.approx(-0.2) for t in falls)


def _sgim_decisions(n_runs: int, pattern) -> pl.DataFrame:
    """``pattern(run index, episode index) -> (strategy, kind)`` for 100 episodes of 10 movements per run."""
    return _decisions({f"sgim-acts-s{r}": [(10 * e, *pattern(r, e)) for e in range(100)] for r in range(n_runs)})


def test_same_proportion_is_tested_per_run():
    """Pooled means equal but per-run lock-in (one teacher or the other): not 'the same proportion'."""
    f = _good(10)

    def locked(r, e):
        return ("emulation-2" if r % 2 else "emulation-3") if e % 2 else "autonomous", "place"

    c4 = check_claims(_tables(f, decisions=_sgim_decisions(10, locked)), ClaimsConfig(), "paper")[3]
    same = next(t for t in c4.tests if "same proportion" in t.name)
    assert same.value == pytest.approx(0.5) and same.verdict == "fails" and same.note.startswith("0 of 10 runs")

    def even(r, e):
        return ("emulation-2", "emulation-3", "autonomous", "autonomous")[e % 4], "place"

    c4 = check_claims(_tables(f, decisions=_sgim_decisions(10, even)), ClaimsConfig(), "paper")[3]
    same = next(t for t in c4.tests if "same proportion" in t.name)
    assert same.verdict == "holds" and same.note.startswith("10 of 10 runs")

    def mostly_apart(r, e):  # 7 of 10 runs differ by 0.2, 3 agree: the centre is near 0.14, not within 0.05
        if r < 7:
            return ("emulation-2", "emulation-2", "emulation-3", "autonomous", "autonomous")[e % 5], "place"
        return ("emulation-2", "emulation-3", "autonomous", "autonomous")[e % 4], "place"

    c4 = check_claims(_tables(f, decisions=_sgim_decisions(10, mostly_apart)), ClaimsConfig(), "paper")[3]
    same = next(t for t in c4.tests if "same proportion" in t.name)
    assert same.verdict != "holds" and same.note.startswith("3 of 10 runs")


def test_trend_is_tested_per_run_not_on_bin_means():
    """Half the runs rise, half fall: the bin means are flat-ish but no run-level trend exists."""
    f = _good(10)

    def rising(r, e):
        return ("autonomous" if (e > 50) == (r < 9) else "emulation-2"), "place"

    c4 = check_claims(_tables(f, decisions=_sgim_decisions(10, rising)), ClaimsConfig(), "paper")[3]
    trend = next(t for t in c4.tests if "steadily" in t.name)
    assert trend.verdict != "holds"

    def all_rise(r, e):
        return ("autonomous" if e > 10 * (r % 3 + 1) + (e % 7 == 0) * 100 else "emulation-2"), "place"

    c4 = check_claims(_tables(f, decisions=_sgim_decisions(10, all_rise)), ClaimsConfig(), "paper")[3]
    assert next(t for t in c4.tests if "steadily" in t.name).verdict == "holds"


def test_claim5_rise_then_plateau_holds():
    """The place share rises in the first fifth and then stays: 'in the end more on placing' holds."""

    def pattern(r, e):
        return "autonomous", ("place" if e >= 20 and (e + r) % 5 else "throw") if e >= 10 else "throw"

    c5 = check_claims(_tables(_good(10), decisions=_sgim_decisions(10, pattern)), ClaimsConfig(), "paper")[4]
    assert c5.verdict == "holds", [(t.name, t.p_holm) for t in c5.tests]


def test_claim6_leaves_out_runs_without_place_episodes():
    """A run that never chose places must not shift the pairing of the others (it used to pair by position)."""

    def pattern(r, e):
        if r == 0:
            return "autonomous", "throw"
        return ("autonomous", "throw") if e % 2 else ("emulation-2", "place")

    c6 = check_claims(_tables(_good(10), decisions=_sgim_decisions(10, pattern)), ClaimsConfig(), "paper")[5]
    gap = next(t for t in c6.tests if "more autonomous" in t.name)
    assert gap.n == 9 and gap.value == pytest.approx(1.0) and gap.verdict == "holds"
    seldom = next(t for t in c6.tests if "teacher 1" in t.name)
    assert seldom.n == 9


def _mimicry_tables(early: float, final: float, n: int = 12):
    f = _good(n)
    for m in ("mimicry-1", "mimicry-2", "mimicry-3"):
        f[m] = [final * (1 + 0.01 * s) for s in range(n)]
    return _tables(
        f, early={**{a: [0.9] * n for a in f}, **{m: [early] * n for m in ("mimicry-1", "mimicry-2", "mimicry-3")}}
    )


def _flat_tests(t, cfg=None):
    c3 = check_claims(t, cfg or ClaimsConfig(), "paper")[2]
    return [x for x in c3.tests if "flat" in x.name]


def test_flat_is_relative_to_the_curves_level_and_per_run():
    # a fall from 0.0232 to 0.0048 (79%): within 0.02 of the diagonal, but a factor 4.8: not flat
    flat = _flat_tests(_mimicry_tables(0.0232, 0.0048))
    assert all(t.verdict == "fails" for t in flat)
    assert all("12 of 12 runs within +-0.02" in t.note for t in flat)  # the absolute reading, reported
    # within a factor of 1.2 either way: flat
    assert all(t.verdict == "holds" for t in _flat_tests(_mimicry_tables(0.0232, 0.021)))
    assert all(t.verdict == "holds" for t in _flat_tests(_mimicry_tables(0.0232, 0.026)))  # rising a little
    # a rise by a factor of 3 is not flat either
    assert all(t.verdict == "fails" for t in _flat_tests(_mimicry_tables(0.01, 0.03)))


def test_flat_from_the_first_stored_outcome():
    """A run whose early error is the empty-subspace score (1) starts from its first stored outcome instead."""
    t = _mimicry_tables(1.0, 0.42)
    assert all(x.verdict == "fails" for x in _flat_tests(t))  # 1 -> 0.42 is a factor of 2.4
    # every mimicry run stores its first outcome of each kind at movement 150: the evaluation at 1000 (the
    # budget's end) is then the first with one stored; at movement 100 (the early one) nothing was
    rows = [
        {"run": r, "algorithm": r.rpartition("-s")[0], "seed": int(r.rpartition("-s")[2]), "index": 150, "kind": k}
        for r in t["runs"]["run"].to_list()
        for k in ("throw", "place")
    ]
    t["movements"] = pl.DataFrame(rows)
    with pytest.raises(ValueError, match="movements table"):
        check_claims({k: v for k, v in t.items() if k != "movements"}, ClaimsConfig(flat_from="first-stored"))
    flat = _flat_tests(t, ClaimsConfig(flat_from="first-stored"))
    assert all(x.value == pytest.approx(0.0) and x.verdict == "holds" for x in flat)  # start = final: flat
    assert all("from the first evaluation" in x.note for x in flat)


def test_claims_7_and_8_are_per_subspace():
    f = _good(10)
    res = check_claims(_tables(f), ClaimsConfig(), "paper")
    assert res[6].claim == 7 and len(res[6].tests) == 16 and res[6].verdict == "holds"
    assert res[7].claim == 8 and len(res[7].tests) == 8 and res[7].verdict == "holds"
    worse = dict(f)
    worse["emulation-1"] = [0.01] * 10
    res = check_claims(_tables(worse), ClaimsConfig(), "paper")
    assert res[6].verdict == "fails" and res[7].verdict == "fails"
    assert [t.verdict for t in res[7].tests if "emulation-1" in t.name] == ["fails"]


def test_quick_and_tiny_expect_nothing():
    res = check_claims(_tables(_good()), ClaimsConfig(), "quick")
    assert not any(c.expected for c in res)


def test_quick_dataset_verdicts_follow_the_amended_rules():
    """Issue 25's checks on the shipped runs: no test whose interval lies wholly on the claimed side fails;
    'same proportion' does not hold where most runs differ by more than the margin."""
    from sgim_repro.analysis import select_points

    claims = select_points(dataset="quick").points[0].claims
    for c in claims:
        for t in c.tests:
            on_claimed_side = t.high < 0 if t.direction == "less" else t.low > 0
            assert not (on_claimed_side and t.verdict == "fails"), (c.claim, t.name)
            if t.d and t.effect:
                assert math.copysign(1, t.d) == math.copysign(1, t.effect), (c.claim, t.name)
    same = next(t for t in claims[3].tests if "same proportion" in t.name)
    inside, _, total = same.note.partition(" of ")
    assert int(inside) < int(total.split()[0]) / 2 and same.verdict != "holds"
    # the test the issue names: its interval lies on the claimed side; it was "fails" by post-hoc power
    t = next(t for t in claims[6].tests if t.name == "sgim-acts < emulation-2 (throw)")
    assert t.high < 0 and t.verdict == "undecided"
