"""Re-evaluation from stored movements (sgim_repro.analysis.reevaluate) against the recorded evaluations."""

import polars as pl
import pytest

from sgim_repro.analysis.reevaluate import ReevaluationError, benchmark_part, reevaluate
from sgim_repro.archive.reader import read_archive
from sgim_repro.archive.tables import tables
from sgim_repro.env.tabletop import TabletopArm, TabletopConfig
from sgim_repro.experiment import RunConfig
from sgim_repro.run_dirs import run_to_dir

COLS = ["run", "algorithm", "seed", "movement", "episode", "kind", "error"]


def _tables(tmp_path, world, rule="diagonal", algorithms=("mimicry-2", "sgim-acts", "random")):
    archives = []
    for alg in algorithms:
        cfg = RunConfig(algorithm=alg, movements=600, empty_subspace=rule)
        s = run_to_dir(cfg, 1, tmp_path / rule, world=world)
        archives.append(read_archive(s.path / "events.mcap"))
    return tables(archives, only=("movements", "evaluations"))


def _same(a: pl.DataFrame, b: pl.DataFrame) -> bool:
    key = ["run", "movement", "kind"]
    return a.select(COLS).sort(key).equals(b.select(COLS).sort(key))


@pytest.mark.parametrize("rule", ["diagonal", "rest"])
def test_reevaluation_under_the_runs_own_rule_is_the_record_bit_for_bit(tmp_path, world, rule):
    t = _tables(tmp_path, world, rule)
    again = reevaluate(t, world.env, world.benchmark, rule=rule)
    assert _same(again, t["evaluations"])


def test_another_rule_changes_only_the_empty_subspace_scores(tmp_path, world):
    t = _tables(tmp_path, world, "diagonal")
    rest = _tables(tmp_path, world, "rest")
    assert t["movements"].equals(rest["movements"])  # evaluation touches no learner state
    again = reevaluate(t, world.env, world.benchmark, rule="rest")
    assert _same(again, rest["evaluations"])
    j = t["evaluations"].join(again, on=["run", "movement", "kind"], suffix="_rest")
    changed = j.filter(pl.col("error") != pl.col("error_rest"))
    assert changed.height and (changed["error"] >= changed["error_rest"]).all()  # 1 was the worst score


def test_points_and_a_part_of_the_benchmark(tmp_path, world):
    t = _tables(tmp_path, world, algorithms=("sgim-acts",))
    per_point = reevaluate(t, world.env, world.benchmark, points=True, at="final")
    assert per_point.height == sum(len(v) for v in world.benchmark.values())
    means = per_point.group_by("kind").agg(pl.col("error").mean()).sort("kind")
    final = t["evaluations"].filter(pl.col("movement") == 600, pl.col("kind") != "mean").sort("kind")
    assert means["error"].to_list() == pytest.approx(final["error"].to_list(), rel=1e-12)
    tail = benchmark_part(world.benchmark, world.env, "throw", 1, 2 / 3, 1.0)
    lo, hi = world.env.throw_space.low[1], world.env.throw_space.high[1]
    assert tail["place"] == [tuple(p) for p in world.benchmark["place"]]
    assert 0 < len(tail["throw"]) < 100 and all(p[1] >= lo + (hi - lo) * 2 / 3 - 1e-12 for p in tail["throw"])
    part = reevaluate(t, world.env, tail, at="final").filter(pl.col("kind") == "place")
    assert part["error"].to_list() == final.filter(pl.col("kind") == "place")["error"].to_list()


def test_refusals_name_the_problem(world):
    empty = {"movements": pl.DataFrame(), "evaluations": pl.DataFrame()}
    with pytest.raises(ReevaluationError, match="noisy"):
        reevaluate(empty, TabletopArm(TabletopConfig(release_noise=0.01)), world.benchmark)
    with pytest.raises(ReevaluationError, match="rule 'nearest'"):
        reevaluate(empty, world.env, world.benchmark, rule="nearest")
    with pytest.raises(ReevaluationError, match="'movements' table"):
        reevaluate({"evaluations": pl.DataFrame()}, world.env, world.benchmark)
    with pytest.raises(ReevaluationError, match="hand"):
        reevaluate(empty, world.env, {"hand": [(0.0, 0.0)]})
    with pytest.raises(ReevaluationError, match="no throw benchmark point"):
        benchmark_part(world.benchmark, world.env, "throw", 1, 2.0, 3.0)
