import json
import shutil

import numpy as np
import polars as pl
import pytest
from typer.testing import CliRunner

from sgim_repro.analysis.runs import (
    PROTOCOLS,
    RunSelectionError,
    check_selection,
    fresh_runs,
    list_cache,
    protocol_config,
    stored_runs,
)
from sgim_repro.archive.tables import tables
from sgim_repro.cli.app import app
from sgim_repro.experiment import ALGORITHMS
from sgim_repro.paper_figures import FIGURES, fig3, fig4, fig5, make

runner = CliRunner()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny protocol's 18 runs, fresh, in a module cache."""
    cache = tmp_path_factory.mktemp("cache")
    cfgs = [protocol_config("tiny", a) for a in ALGORITHMS]
    recs = fresh_runs(cfgs, PROTOCOLS["tiny"]["seeds"], jobs=2, cache_dir=cache)
    return cache, recs, tables([r.archive for r in recs])


def test_fig3_table_matches_a_hand_check(tiny):
    _, recs, t = tiny
    tab = fig3.data(t)
    assert set(tab["algorithm"].to_list()) == set(ALGORITHMS)
    start = tab.filter(pl.col("movement") == 0)
    assert start["mean"].to_list() == [1.0] * start.height and (start["low"] == start["high"]).all()
    # final variance of sgim-acts's error, the mean over the kinds, by hand from the archives
    finals = [r.archive.events()[-1].final_mean_error for r in recs if r.algorithm == "sgim-acts"]
    row = tab.filter((pl.col("algorithm") == "sgim-acts") & (pl.col("kind") == "mean") & (pl.col("movement") == 300))
    assert row["mean"][0] == pytest.approx(np.mean(finals))
    assert row["final_variance"][0] == pytest.approx(np.var(finals, ddof=1))
    assert row["runs"][0] == 2


def test_fig4_and_fig5_shares(tiny):
    _, recs, t = tiny
    tab = fig4.data(t)
    for panel in ("strategy", "kind"):
        sums = tab.filter(pl.col("panel") == panel).group_by("bin").agg(pl.col("share").sum())
        assert np.allclose(sums["share"].to_numpy(), 1.0)
    f5 = fig5.data(t)
    n_sgim = sum(1 for r in recs if r.algorithm == "sgim-acts" for e in r.archive.events() if e.TOPIC == "decision")
    assert f5["episodes"].sum() == n_sgim
    assert f5["share"].sum() == pytest.approx(1.0)
    assert set(f5["strategy"].to_list()) <= set(ALGORITHMS["sgim-acts"])


def test_every_figure_renders_and_is_byte_stable(tiny, tmp_path):
    _, _, t = tiny
    for n in FIGURES:
        a = make(n, t, tmp_path / "a")
        b = make(n, t, tmp_path / "b")
        assert [p.name for p in a] == [p.name for p in b]
        for pa, pb in zip(a, b, strict=True):
            assert pa.read_bytes() == pb.read_bytes(), pa.name
        assert any(p.suffix == ".png" for p in a) and any(p.suffix == ".svg" for p in a)


def test_stored_runs_and_fresh_runs_give_the_same_bytes(tiny, tmp_path):
    cache, recs, _ = tiny
    runs = tmp_path / "runs"
    for r in recs:
        d = runs / f"{r.algorithm}-s{r.seed}"
        shutil.copytree(r.archive.path.parent, d)
    fresh = runner.invoke(
        app, ["figure", "3", "--protocol", "tiny", "--cache", str(cache), "--out", str(tmp_path / "f"), "-q"]
    )
    stored = runner.invoke(app, ["figure", "3", "--runs", str(runs), "--out", str(tmp_path / "s"), "-q"])
    assert fresh.exit_code == 0, fresh.output
    assert stored.exit_code == 0, stored.output
    for name in ("fig3.csv", "fig3a.png", "fig3a.svg", "fig3b.png"):
        assert (tmp_path / "f" / name).read_bytes() == (tmp_path / "s" / name).read_bytes(), name


def test_cache_is_reused_and_listed(tiny):
    cache, recs, _ = tiny
    seen = []
    again = fresh_runs(
        [protocol_config("tiny", "sgim-acts")], (0, 1), cache_dir=cache, progress=lambda d, n: seen.append((d, n))
    )
    assert seen[0] == (2, 2)  # everything found in the cache before any run
    assert again[0].archive.path == next(r for r in recs if r.algorithm == "sgim-acts" and r.seed == 0).archive.path
    rows = list_cache(cache)
    assert len(rows) == 18 and all(r["complete"] for r in rows)


def test_an_interrupted_run_leaves_nothing_in_the_cache(tmp_path, monkeypatch):
    import sgim_repro.analysis.executors as ex_mod

    def boom(*a, **k):
        raise KeyboardInterrupt

    monkeypatch.setattr(ex_mod, "run_job", boom)
    with pytest.raises(KeyboardInterrupt):
        fresh_runs([protocol_config("tiny", "random")], (0,), cache_dir=tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_run_selection_errors_say_what_is_missing(tiny, tmp_path):
    _, recs, _ = tiny
    runs = tmp_path / "runs"
    for r in recs:
        if r.algorithm == "mimicry-2" or (r.algorithm == "emulation-3" and r.seed == 1):
            continue
        shutil.copytree(r.archive.path.parent, runs / f"{r.algorithm}-s{r.seed}")
    sel = stored_runs(runs)
    with pytest.raises(
        RunSelectionError, match=r"missing algorithm\(s\) mimicry-2.*sgim-repro run -a mimicry-2 --seeds 0,1"
    ):
        check_selection(sel, ALGORITHMS, runs)
    check_selection(sel, ("sgim-acts",), runs)  # figure 4 needs only SGIM-ACTS
    shutil.copytree(
        next(r for r in recs if r.algorithm == "mimicry-2" and r.seed == 0).archive.path.parent, runs / "mimicry-2-s0"
    )
    shutil.copytree(
        next(r for r in recs if r.algorithm == "mimicry-2" and r.seed == 1).archive.path.parent, runs / "mimicry-2-s1"
    )
    with pytest.raises(RunSelectionError, match=r"emulation-3 lacks seed\(s\) 1"):
        check_selection(stored_runs(runs), ALGORITHMS, runs)
    res = runner.invoke(app, ["figure", "3", "--runs", str(runs), "--out", str(tmp_path / "o")])
    assert res.exit_code == 2 and "emulation-3 lacks seed(s) 1" in res.output
    # an incomplete archive is named
    f = runs / "sgim-acts-s0" / "events.mcap"
    f.write_bytes(f.read_bytes()[: len(f.read_bytes()) // 2])
    with pytest.raises(RunSelectionError, match=r"incomplete.*--force"):
        stored_runs(runs)


def test_mixed_configs_are_refused(tiny, tmp_path, world):
    from sgim_repro.experiment import RunConfig
    from sgim_repro.runner import run_to_dir

    _, recs, _ = tiny
    runs = tmp_path / "runs"
    shutil.copytree(next(r for r in recs if r.algorithm == "sgim-acts").archive.path.parent, runs / "sgim-acts-s0")
    run_to_dir(RunConfig(movements=310), 1, runs, world=world)
    with pytest.raises(RunSelectionError, match="mix 2 different configs"):
        check_selection(stored_runs(runs), ("sgim-acts",), runs)


def test_unknown_figure_and_protocol(tmp_path):
    res = runner.invoke(app, ["figure", "7", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "unknown figure '7'" in res.output
    res = runner.invoke(app, ["figure", "3", "--protocol", "huge", "--out", str(tmp_path)])
    assert res.exit_code == 2 and res.output.splitlines() == ["error: --protocol: 'huge' is not one of quick, paper, tiny"]


def test_claims_cli_on_tiny_runs(tiny):
    cache, _, _ = tiny
    res = runner.invoke(app, ["claims", "--protocol", "tiny", "--cache", str(cache), "--json", "-q"])
    assert res.exit_code == 0, res.output  # tiny expects no claim
    data = json.loads(res.stdout)
    assert [c["claim"] for c in data] == [1, 2, 3, 4, 5, 6, 7, 8]
    assert all(c["tests"] and c["verdict"] in ("holds", "fails", "undecided") for c in data)
    res = runner.invoke(app, ["claims", "--protocol", "tiny", "--cache", str(cache), "-q"])
    assert "final errors" in res.output and "sgim-acts" in res.output


def _curve_table(points: int) -> pl.DataFrame:
    """A fig3 table of every algorithm (and sgim-d), ``points`` evaluations each, emulation-2 and -3 equal."""
    rows = []
    algs = [*ALGORITHMS, "sgim-d"]
    for i, alg in enumerate(algs):
        same = "emulation-2" if alg == "emulation-3" else alg
        for kind in ("mean", "place", "throw"):
            for k in range(points):
                v = 1.0 / (1 + k * (1 + algs.index(same) / 10))
                rows.append((alg, kind, 250 * k, v, v * 0.9, v * 1.1, 8, 1e-4 * (i + 1)))
    return pl.DataFrame(rows, schema=fig3.data(_empty()).schema, orient="row")


def _empty() -> dict[str, pl.DataFrame]:
    from sgim_repro.archive.tables import schemas

    return {n: pl.DataFrame(schema=s) for n, s in schemas().items()}


def test_every_algorithm_has_its_own_colour_line_style_and_marker():
    from sgim_repro.paper_figures.style import KIND_COLOUR, STRATEGY_COLOUR, algorithm_look

    algs = [*ALGORITHMS, "sgim-d"]
    looks = {a: algorithm_look(a) for a in algs}
    for part in ("colour", "linestyle", "marker"):
        values = [str(getattr(lk, part)) for lk in looks.values()]
        assert len(set(values)) == len(algs), part
    colours = {lk.colour for lk in looks.values()} | set(STRATEGY_COLOUR.values())
    assert not set(KIND_COLOUR.values()) & colours  # sgim-d's brown was the hand kind's


@pytest.mark.parametrize("points", [9, 41])  # the quick and paper protocols' evaluations
def test_fig3_curves_and_legend_show_line_style_and_marker(points):
    import matplotlib.colors as mc

    from sgim_repro.paper_figures.style import algorithm_look

    figs = fig3.plot(_curve_table(points))
    for fig in figs.values():
        for ax in fig.axes:
            lines = {ln.get_label().split(" ")[0]: ln for ln in ax.get_lines()}
            assert set(lines) == {*ALGORITHMS, "sgim-d"}
            marked = {}
            for alg, ln in lines.items():
                look = algorithm_look(alg)
                assert ln.get_marker() == look.marker and mc.to_hex(ln.get_color()) == look.colour
                start, step = ln.get_markevery()
                marked[alg] = set(range(start, points, step))
                assert 4 <= len(marked[alg]) <= 9  # markers along the whole curve, not a cloud of them
            # the coinciding curves: marked at different evaluations, dashes of the same period interleaved
            assert not marked["emulation-2"] & marked["emulation-3"]
            legend = ax.get_legend()
            if legend is None:
                continue
            assert legend.handlelength * 7 >= 1.6 * 18.5  # the longest dash pattern whole (font 7 pt, line 1.6 pt)
            for h in legend.legend_handles:
                alg = h.get_label().split(" ")[0]
                look = algorithm_look(alg)
                assert h.get_marker() == look.marker and h.get_markevery() == [1]  # one marker, in the middle
                assert h.get_linestyle() == lines[alg].get_linestyle() and h.get_linewidth() == look.linewidth
