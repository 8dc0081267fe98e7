import json
import shutil

import numpy as np
import polars as pl
import pytest
from typer.testing import CliRunner

from sgim_repro.analysis.run_cache import (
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
    sgim_runs = [r for r in recs if r.algorithm == "sgim-acts"]
    assert set(f5["runs"].to_list()) == {len(sgim_runs)}  # the caption's n: the SGIM-ACTS runs pooled
    assert set(f5["movements"].to_list()) == {max(r.config.movements for r in sgim_runs)}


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
    from sgim_repro.run_dirs import run_to_dir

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
    assert res.exit_code == 2 and res.output.splitlines() == [
        "error: --protocol: 'huge' is not one of quick, paper, tiny"
    ]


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
                rows.append((alg, kind, 250 * k, v, v, v * 0.9, v * 1.1, 8, 1e-4 * (i + 1), "log"))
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

    from sgim_repro.paper_figures.style import SMALL, algorithm_look

    figs = fig3.plot(_curve_table(points))
    for fig in figs.values():
        for ax in fig.axes:
            lines = {ln.get_label().split(" ")[0]: ln for ln in ax.get_lines() if not ln.get_label().startswith("_")}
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
        (legend,) = fig.legends  # one legend per figure, outside the panels
        for ax in fig.axes:
            lines = {ln.get_label().split(" ")[0]: ln for ln in ax.get_lines() if not ln.get_label().startswith("_")}
            assert legend.handlelength * SMALL >= 1.6 * 18.5  # the longest dash pattern whole (line 1.6 pt)
            for h in legend.legend_handles:
                alg = h.get_label().split(" ")[0]
                look = algorithm_look(alg)
                assert h.get_marker() == look.marker and h.get_markevery() == [1]  # one marker, in the middle
                assert h.get_linestyle() == lines[alg].get_linestyle() and h.get_linewidth() == look.linewidth


# --- issue 28: intervals on the log scale, readable figures -------------------------------------------------


def test_log_band_stays_above_zero_where_the_t_band_went_below():
    """By hand: errors 0.01, 0.1, 1 (three runs): log10 mean -1, s.d. 1; t(0.975, 2) = 4.302653."""
    from sgim_repro.analysis.stats import log_t_interval, mean_t_interval

    x = np.array([0.01, 0.1, 1.0])
    _, old_low, _ = mean_t_interval(x)
    assert old_low < 0  # the earlier band: mean 0.37 - 4.3027 * 0.5434 / sqrt(3) = -0.980
    assert old_low == pytest.approx(0.37 - 4.302653 * np.std(x, ddof=1) / np.sqrt(3), rel=1e-6)
    geo, low, high = log_t_interval(x)
    half = 4.302653 / np.sqrt(3)
    assert geo == pytest.approx(0.1) and low == pytest.approx(10 ** (-1 - half), rel=1e-6)
    assert high == pytest.approx(10 ** (-1 + half), rel=1e-6) and 0 < low < geo < high
    assert log_t_interval(np.array([0.2, 0.2])) == pytest.approx((0.2, 0.2, 0.2))  # no spread: the point
    assert log_t_interval(np.array([0.3])) == pytest.approx((0.3, 0.3, 0.3))
    with pytest.raises(ValueError, match=r"a log interval needs positive values; got 0\.0"):
        log_t_interval(np.array([0.1, 0.0]))


def _evaluations(errors: dict[tuple[str, str], list[list[float]]], movements=(0, 100)) -> dict[str, pl.DataFrame]:
    """An evaluations table: (algorithm, kind) -> per run, its error at each movement."""
    rows = []
    for (alg, kind), runs in errors.items():
        for r, errs in enumerate(runs):
            for m, e in zip(movements, errs, strict=True):
                rows.append((f"{alg}-s{r}", alg, r, m, m // 10, kind, e))
    schema = {"run": pl.String, "algorithm": pl.String, "seed": pl.Int64, "movement": pl.Int64}
    schema |= {"episode": pl.Int64, "kind": pl.String, "error": pl.Float64}
    return {"evaluations": pl.DataFrame(rows, schema=schema, orient="row")}


def test_fig3_table_columns_and_both_bands():
    t = _evaluations({("random", "mean"): [[1.0, 0.01], [1.0, 0.1], [1.0, 1.0]]})
    tab = fig3.data(t)
    assert tab.columns == [
        "algorithm",
        "kind",
        "movement",
        "mean",
        "geomean",
        "low",
        "high",
        "runs",
        "final_variance",
        "band",
    ]
    row = tab.filter(pl.col("movement") == 100).row(0, named=True)
    assert row["band"] == "log" and row["mean"] == pytest.approx(0.37) and row["geomean"] == pytest.approx(0.1)
    assert row["low"] == pytest.approx(10 ** (-1 - 4.302653 / np.sqrt(3)), rel=1e-6) and row["low"] > 0
    old = fig3.data(t, band="t").filter(pl.col("movement") == 100).row(0, named=True)
    assert old["band"] == "t" and old["low"] < 0 and old["mean"] == row["mean"] and old["geomean"] == row["geomean"]
    with pytest.raises(ValueError, match="unknown band 'wide'; expected one of log, t"):
        fig3.data(t, band="wide")


def test_fig3_log_band_names_a_zero_error_and_the_t_band_takes_it():
    t = _evaluations({("sgim-acts", "final"): [[1.0, 0.0], [1.0, 0.5]]})
    with pytest.raises(ValueError, match=r"sgim-acts's final error at movement 100: .*got 0\.0.*band='t'"):
        fig3.data(t)
    tab = fig3.data(t, band="t").filter(pl.col("movement") == 100)
    assert tab["geomean"][0] == 0.0 and tab["mean"][0] == pytest.approx(0.25)


def _texts(fig) -> list[str]:
    return [t.get_text().replace("\n", " ") for t in fig.texts]  # a wrapped caption, unwrapped


def test_fig3_titles_come_from_the_worlds_kinds():
    one = fig3.data(
        _evaluations({(a, k): [[1.0, 0.2], [1.0, 0.3]] for a in ("random", "sgim-acts") for k in ("mean", "final")})
    )
    figs = fig3.plot(one)
    assert figs["fig3a"]._suptitle.get_text() == "Fig. 3a: error (final)"
    assert figs["fig3a"].axes[0].get_ylabel() == "error (final)"
    assert [ax.get_title() for ax in figs["fig3b"].axes] == ["final"]
    assert figs["fig3b"]._suptitle.get_text() == "Fig. 3b: error, final"
    assert "throw" not in figs["fig3a"]._suptitle.get_text() + figs["fig3b"]._suptitle.get_text()
    two = fig3.plot(_curve_table(9))
    assert two["fig3a"]._suptitle.get_text() == "Fig. 3a: error, mean over the kinds (throw, place)"
    assert [ax.get_title() for ax in two["fig3b"].axes] == ["throw", "place"]
    assert two["fig3b"]._suptitle.get_text() == "Fig. 3b: error of each kind of outcome (throw, place)"
    three = fig3.data(
        _evaluations({("random", k): [[1.0, 0.2], [1.0, 0.3]] for k in ("mean", "place", "hand", "throw")})
    )
    assert fig3.kinds_of(three) == ["throw", "place", "hand"]  # another world's kind is drawn too, after the paper's


def test_budget_note_names_the_protocol_by_its_budget_and_the_seeds():
    from sgim_repro.paper_figures.style import budget_note

    assert budget_note(2000, [8, 8]) == "quick protocol, 2,000 movements, n = 8 seeds"
    assert budget_note(10_000, [46]) == "paper protocol, 10,000 movements, n = 46 seeds"
    assert budget_note(1234, [2, 8, 5]) == "1,234 movements, n = 2-8 seeds"  # no protocol has that budget
    assert budget_note(300, [1]) == "tiny protocol, 300 movements, n = 1 seed"


def _layout(fig):
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    canvas = FigureCanvasAgg(fig)
    canvas.draw()
    return canvas.get_renderer()


@pytest.mark.parametrize("stem", ["fig3a", "fig3b"])
@pytest.mark.parametrize("kinds", [("final",), ("throw", "place")])
def test_caption_fits_is_legible_and_says_protocol_and_n(stem, kinds):
    """On single- and multi-panel figures: the caption >= 8 pt, inside the image, under the panels; the legend
    outside every panel; labelled 1-2-5 ticks on the log axis."""
    from sgim_repro.paper_figures.style import SMALL

    errs = {(a, k): [[1.0, 0.5, 0.02] for _ in range(8)] for a in ("random", "sgim-acts") for k in ("mean", *kinds)}
    fig = fig3.plot(fig3.data(_evaluations(errs, movements=(0, 1000, 2000))))[stem]
    renderer = _layout(fig)
    frame = fig.bbox
    (cap,) = [t for t in fig.texts if "n = 8 seeds" in t.get_text()]
    assert cap.get_text().startswith("Quick protocol, 2,000 movements, n = 8 seeds. Curves: geometric mean")
    assert cap.get_fontsize() >= 8 and SMALL >= 8
    box = cap.get_window_extent(renderer)
    assert frame.x0 <= box.x0 and box.x1 <= frame.x1 and frame.y0 <= box.y0 and box.y1 <= frame.y1  # not cut off
    legend = fig.legends[0].get_window_extent(renderer)
    for ax in fig.axes:
        panel = ax.get_window_extent(renderer)
        assert box.y1 < panel.y0  # the caption under every panel
        assert not legend.overlaps(panel)  # the legend over no curve
        labels = [t.get_text() for t in ax.get_yticklabels() if t.get_visible() and t.get_text()]
        assert {"0.02", "0.05", "0.1", "0.2", "0.5", "1"} <= set(labels), labels


def test_pngs_are_300_dpi(tmp_path):
    from PIL import Image

    from sgim_repro.plotting import DPI, save

    fig = fig3.plot(_curve_table(9))["fig3a"]
    png, svg = save(fig, tmp_path, "f")
    assert DPI == 300 and svg.suffix == ".svg" and svg.read_bytes().startswith(b"<?xml")
    with Image.open(png) as im:
        w, h = fig.get_size_inches()
        assert im.size == (round(w * 300), round(h * 300))
        assert im.info["dpi"] == pytest.approx((300, 300), abs=0.01)
    again = save(fig3.plot(_curve_table(9))["fig3a"], tmp_path / "b", "f")
    assert [p.read_bytes() for p in again] == [png.read_bytes(), svg.read_bytes()]  # byte-stable


def test_fig4_intervals_are_cut_to_the_unit_interval(tiny):
    from sgim_repro.analysis.shares import binned_run_shares, decisions_of
    from sgim_repro.analysis.stats import mean_t_interval

    _, _, t = tiny
    tab = fig4.data(t)
    assert ((tab["low"] >= 0) & (tab["high"] <= 1) & (tab["low"] <= tab["share"]) & (tab["share"] <= tab["high"])).all()
    # with 2 runs (t(0.975, 1) = 12.7) some intervals reach past 0: cut there; the others are the t interval
    dec = decisions_of(t, "sgim-acts")
    per_bin, _ = binned_run_shares(dec, pl.col("strategy") == "autonomous", fig4.BINS)
    row = tab.filter((pl.col("panel") == "strategy") & (pl.col("label") == "autonomous")).sort("bin")
    cut = 0
    for k, shares in enumerate(per_bin):
        _, lo, hi = mean_t_interval(shares)
        assert row["low"][k] == max(lo, 0.0) and row["high"][k] == min(hi, 1.0)
        cut += lo < 0 or hi > 1
    assert cut  # the rule is exercised on this data
    figs = fig4.plot(tab)
    assert figs["fig4a"]._suptitle.get_text() == "Fig. 4a: strategy chosen by SGIM-ACTS over time"
    titles = [ax.get_title() for ax in figs["fig4a"].axes if ax.get_visible()]
    assert titles[:-1] == tab.filter(pl.col("panel") == "strategy")["label"].unique(maintain_order=True).to_list()
    assert titles[-1].startswith("all, stacked")
    assert any("tiny protocol, 300 movements, n = 2 seeds" in s.lower() for s in _texts(figs["fig4b"]))


def test_a_grouped_figure_names_no_delta_in_its_one_legend():
    errs = {(a, k): [[1.0, 0.2], [1.0, 0.3]] for a in ("random", "sgim-acts") for k in ("mean", "throw", "place")}
    t = _evaluations(errs)
    groups = {"random-s0": "w=1", "sgim-acts-s0": "w=1", "random-s1": "w=2", "sgim-acts-s1": "w=2"}
    for fig in fig3.plot(fig3.data(t, groups)).values():
        assert [h.get_label() for h in fig.legends[0].legend_handles] == ["random", "sgim-acts"]
        assert any("Delta: in fig3.csv (final_variance), per group" in x for x in _texts(fig))
    plain = fig3.plot(fig3.data(t))["fig3a"]
    assert [h.get_label() for h in plain.legends[0].legend_handles] == ["random (Δ=5.0e-03)", "sgim-acts (Δ=5.0e-03)"]
