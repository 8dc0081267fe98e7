"""The run selection is a library function: called directly (as from a notebook) it gives the same runs,
hence the same figure table, as ``sgim-repro figure``; the commands pass it their options unchanged; a bad
selection is a typed error naming the value or file at fault (one line in the CLI)."""

import ast
import io
import json
import re
import shutil
from pathlib import Path

import pytest
from typer.testing import CliRunner

import sgim_repro.analysis as analysis
import sgim_repro.analysis.selection as selection
from sgim_repro.analysis import PointSelection, RunSelectionError, Selection, SweepError, select_points, select_runs
from sgim_repro.cli.app import app
from sgim_repro.experiment import ALGORITHMS
from sgim_repro.paper_figures import fig3, fig4, needed_algorithms

runner = CliRunner()


def csv_bytes(table) -> bytes:
    buf = io.BytesIO()
    table.write_csv(buf)
    return buf.getvalue()


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """The tiny protocol's 18 runs, made by select_runs itself into a module cache (with its progress)."""
    cache = tmp_path_factory.mktemp("cache")
    seen = []
    sel = select_runs(protocol="tiny", cache=cache, jobs=2, progress=lambda d, n: seen.append((d, n)))
    return cache, sel, seen


def test_fresh_runs_are_the_protocol_s_with_progress(tiny):
    _, sel, seen = tiny
    assert isinstance(sel, Selection) and sel.origin == "protocol" and sel.groups is None
    assert [(r.algorithm, r.seed) for r in sel.records] == [(a, s) for a in ALGORITHMS for s in (0, 1)]
    assert sel.source == "18 runs of the tiny protocol (seeds 0,1)"
    assert seen[0] == (0, 18) and seen[-1] == (18, 18)  # counted before any run, then one call per run
    assert [d for d, _ in seen] == sorted(d for d, _ in seen)


def test_the_library_gives_the_table_of_figure_3(tiny, tmp_path):
    cache, _, _ = tiny
    sel = select_runs(protocol="tiny", cache=cache, algorithms=needed_algorithms(["3"]))
    res = runner.invoke(app, ["figure", "3", "--protocol", "tiny", "--cache", str(cache), "--out", str(tmp_path), "-q"])
    assert res.exit_code == 0, res.output
    assert csv_bytes(fig3.data(sel.tables())) == (tmp_path / "fig3.csv").read_bytes()
    assert f"from {sel.source} in" in res.output


def test_without_a_terminal_there_is_no_progress_bar_only_one_line_per_stage(tiny, tmp_path):
    cache, _, _ = tiny
    res = runner.invoke(app, ["figure", "5", "--protocol", "tiny", "--cache", str(cache), "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert res.stderr.splitlines() == [
        "figure: 2 runs of the tiny protocol: 2 in the run cache, 0 to make now",
        "figure: reading the tables of 2 runs",
        "figure: drawing figure 5",
    ]
    assert "\r" not in res.output and "\x1b" not in res.output
    assert [line.split()[0] for line in res.stdout.splitlines()] == ["wrote"] * 3 + ["from"]


def test_stored_runs_and_seeds_as_a_list_give_the_same_table(tiny, tmp_path):
    cache, sel, _ = tiny
    runs = tmp_path / "runs"
    for r in sel.records:
        shutil.copytree(r.archive.path.parent, runs / f"{r.algorithm}-s{r.seed}")
    stored = select_runs(runs=runs)
    assert stored.origin == "stored" and stored.source == f"18 stored runs in {runs}"
    listed = select_runs(protocol="tiny", seeds=[1, 0], cache=cache)
    assert listed.source == "18 runs of the tiny protocol (seeds 0,1)"
    want = csv_bytes(fig3.data(sel.tables()))
    assert csv_bytes(fig3.data(stored.tables())) == want == csv_bytes(fig3.data(listed.tables()))
    res = runner.invoke(app, ["figure", "3", "--runs", str(runs), "--out", str(tmp_path / "f"), "-q"])
    assert res.exit_code == 0, res.output
    assert (tmp_path / "f" / "fig3.csv").read_bytes() == want


def test_algorithms_select_only_their_runs(tiny):
    cache, _, _ = tiny
    sel = select_runs(protocol="tiny", cache=cache, seeds="1", algorithms=["sgim-acts"])
    assert [(r.algorithm, r.seed) for r in sel.records] == [("sgim-acts", 1)]
    assert sel.source == "1 runs of the tiny protocol (seeds 1)"


def test_the_dataset_gives_the_table_of_figure_4(tmp_path):
    sel = select_runs(dataset="quick", algorithms=("sgim-acts",))
    assert sel.origin == "dataset" and {r.algorithm for r in sel.records} == {"sgim-acts"}
    res = runner.invoke(app, ["figure", "4", "--dataset", "quick", "--out", str(tmp_path), "-q"])
    assert res.exit_code == 0, res.output
    assert csv_bytes(fig4.data(sel.tables())) == (tmp_path / "fig4.csv").read_bytes()


SWEEP = """
name = "window"
algorithms = ["sgim-acts"]
seeds = "0-1"
protocol = "tiny"
[grid]
"learner.window" = [10, 30]
"""


def test_a_sweep_selection_waits_for_its_runs_then_groups_by_the_field(tiny, tmp_path):
    from sgim_repro.analysis.run_cache import fresh_jobs
    from sgim_repro.analysis.sweep import load_sweep

    cache, _, _ = tiny
    f = tmp_path / "window.toml"
    f.write_text(SWEEP)
    with pytest.raises(
        RunSelectionError, match=re.escape(f"4 of the 4 runs of {f} are missing: run `sgim-repro sweep run {f}` first")
    ):
        select_runs(runs=f, cache=cache)
    fresh_jobs([(c, s) for c, s, _ in load_sweep(f).jobs], jobs=2, cache_dir=cache)
    with pytest.raises(RunSelectionError, match=r"mix 2 different configs.*--group-by"):
        select_runs(runs=f, cache=cache)
    sel = select_runs(runs=f, cache=cache, group_by="learner.window")
    assert sel.origin == "sweep" and sel.source == "4 runs of sweep window"
    assert sorted(set(sel.groups.values())) == ["learner.window=10", "learner.window=30"]
    args = ["figure", "3", "--runs", str(f), "--cache", str(cache), "--group-by", "learner.window", "-q"]
    res = runner.invoke(app, [*args, "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    assert csv_bytes(fig3.data(sel.tables(), sel.groups)) == (tmp_path / "o" / "fig3.csv").read_bytes()
    with pytest.raises(RunSelectionError, match=r"--group-by: .*learner\.windw"):
        select_runs(runs=f, cache=cache, group_by="learner.windw")
    study = select_points(runs=f, cache=cache, group_by="variant")
    assert [p.label for p in study.points] == ["learner.window=10", "learner.window=30"]
    assert study.source == f"4 runs in 2 points of {f}" and study.protocol == "tiny"


def test_select_points_gives_the_claims_of_the_command(tiny):
    cache, _, _ = tiny
    sel = select_points(protocol="tiny", cache=cache)
    assert isinstance(sel, PointSelection) and sel.protocol == "tiny" and len(sel.points) == 1
    assert sel.points[0].label == "tiny" and sel.source == "18 runs of the tiny protocol (seeds 0,1)"
    res = runner.invoke(app, ["claims", "--protocol", "tiny", "--cache", str(cache), "--json", "-q"])
    assert res.exit_code == 0, res.output
    assert json.loads(res.stdout) == json.loads(json.dumps([c.to_dict() for c in sel.points[0].claims]))
    fin = sel.final_errors()
    assert fin.columns == ["variant", "algorithm", "kind", "mean", "sd", "runs"]
    assert set(fin["runs"].to_list()) == {2} and set(fin["algorithm"].to_list()) == set(ALGORITHMS)
    assert set(sel.atlas()["claim"].to_list()) == set(range(1, 9))


def test_stored_runs_give_their_protocol_from_their_budget(tiny, tmp_path):
    _, sel, _ = tiny
    for r in sel.records:
        shutil.copytree(r.archive.path.parent, tmp_path / "runs" / f"{r.algorithm}-s{r.seed}")
    pts = select_points(runs=tmp_path / "runs", protocol="paper")  # --protocol does not apply to stored runs
    assert pts.protocol == "tiny" and pts.points[0].label == "runs"


# ----- the commands only parse and delegate -----------------------------------------------------------
def test_figure_passes_its_options_to_select_runs_unchanged(tiny, tmp_path, monkeypatch):
    cache, sel, _ = tiny
    calls = []

    def fake(**kwargs):
        calls.append(kwargs)
        return Selection(tuple(r for r in sel.records if r.algorithm == "sgim-acts"), "some runs", "stored")

    monkeypatch.setattr(selection, "select_runs", fake)
    args = ["figure", "4", "--runs", str(tmp_path / "r"), "--cache", str(cache), "--jobs", "3", "-q"]
    res = runner.invoke(app, [*args, "--executor", "dask", "--scheduler", "tcp://h:1", "--out", str(tmp_path / "o")])
    assert res.exit_code == 0, res.output
    (kw,) = calls
    assert callable(kw.pop("progress"))
    assert kw == {
        "runs": tmp_path / "r",
        "dataset": None,
        "protocol": "quick",
        "seeds": None,
        "algorithms": ("sgim-acts",),
        "group_by": None,
        "cache": cache,
        "executor": "dask",
        "jobs": 3,
        "scheduler": "tcp://h:1",
    }
    assert "from some runs in" in res.output


def test_claims_and_report_pass_their_options_to_select_points(tiny, tmp_path, monkeypatch):
    cache, _, _ = tiny
    real = selection.select_points
    calls = []

    def spy(**kwargs):
        calls.append(dict(kwargs))
        return real(**kwargs)

    monkeypatch.setattr(selection, "select_points", spy)
    base = ["--protocol", "tiny", "--seeds", "0-1", "--cache", str(cache), "-q"]
    assert runner.invoke(app, ["claims", *base, "--json"]).exit_code == 0
    res = runner.invoke(app, ["report", *base, "--out", str(tmp_path / "rep")])
    assert res.exit_code == 0, res.output
    for kw in calls:
        assert callable(kw.pop("progress"))
        assert kw == {
            "runs": None,
            "dataset": None,
            "protocol": "tiny",
            "seeds": "0-1",
            "group_by": None,
            "cache": cache,
            "executor": "local",
            "jobs": None,
            "scheduler": None,
        }
    assert len(calls) == 2


# ----- bad selections: a typed error naming the value or file; one line in the CLI --------------------
@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"runs": "r", "dataset": "quick"}, "choose one of --dataset and --runs"),
        ({"protocol": "huge"}, "unknown protocol 'huge'; expected one of paper, quick, tiny"),
        ({"protocol": "tiny", "seeds": "0-x"}, "seeds must look like 0-9 or 0,3,5 (non-negative integers), got '0-x'"),
        ({"protocol": "tiny", "seeds": [0, -1]}, "seeds must be non-negative integers, got [0, -1]"),
        ({"protocol": "tiny", "algorithms": ["sgim"]}, "unknown algorithm(s) 'sgim'"),
        ({"protocol": "tiny", "executor": "slurm"}, "unknown executor 'slurm'; expected local or dask"),
        ({"protocol": "tiny", "scheduler": "tcp://x:1"}, "--scheduler goes with --executor dask"),
    ],
)
def test_bad_arguments_are_refused_before_any_run(tmp_path, kwargs, needle):
    with pytest.raises(RunSelectionError) as info:
        select_runs(cache=tmp_path / "c", **kwargs)
    assert needle in str(info.value)
    assert not (tmp_path / "c").exists()


def test_bad_folders_and_files_are_named(tmp_path):
    afile = tmp_path / "afile"
    afile.write_text("x")
    with pytest.raises(RunSelectionError, match=re.escape(f"{afile} is not a folder of runs")):
        select_runs(runs=afile)
    (tmp_path / "empty").mkdir()
    with pytest.raises(
        RunSelectionError, match=re.escape(f"no runs in {tmp_path / 'empty'}: make them with `sgim-repro run")
    ):
        select_runs(runs=tmp_path / "empty")
    with pytest.raises(SweepError, match=re.escape(f"sweep file {tmp_path / 'nope.toml'} does not exist")):
        select_runs(runs=tmp_path / "nope.toml")
    (tmp_path / "bad.toml").write_text('colour = "red"\n')
    with pytest.raises(SweepError, match=re.escape(f"{tmp_path / 'bad.toml'}: unknown key")):
        select_runs(runs=tmp_path / "bad.toml")
    from sgim_repro.datasets import DatasetError

    with pytest.raises(DatasetError, match=re.escape(f"{tmp_path / 'gone.tar'}: no such dataset")):
        select_runs(dataset=str(tmp_path / "gone.tar"))
    with pytest.raises(RunSelectionError, match="--group-by needs --runs"):
        select_points(group_by="variant")
    with pytest.raises(RunSelectionError, match=re.escape(f"{afile} is not a folder of point folders")):
        select_points(runs=afile, group_by="variant")
    with pytest.raises(RunSelectionError, match="a folder of point folders groups by folder: use variant"):
        select_points(runs=tmp_path / "empty", group_by="learner.window")


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["figure", "3", "--runs", "{d}/afile"], "{d}/afile is not a folder of runs"),
        (["figure", "3", "--protocol", "tiny", "--seeds", "0-x"], "got '0-x'"),
        (["figure", "3", "--runs", "{d}/r", "--dataset", "quick"], "choose one of --dataset and --runs"),
        (["claims", "--runs", "{d}/nope.toml", "--group-by", "variant"], "sweep file {d}/nope.toml does not exist"),
        (["report", "--runs", "{d}/afile", "--group-by", "variant"], "{d}/afile is not a folder of point folders"),
    ],
)
def test_the_cli_says_a_bad_selection_in_one_line(tmp_path, args, needle):
    (tmp_path / "afile").write_text("x")
    args = [a.replace("{d}", str(tmp_path)) for a in args]
    if args[0] != "claims":
        args += ["--out", str(tmp_path / "o")]
    res = runner.invoke(app, [*args, "-q"])
    assert res.exit_code == 2, res.output
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), res.stderr
    assert needle.replace("{d}", str(tmp_path)) in lines[0]


# ----- layering --------------------------------------------------------------------------------------
def test_the_selection_is_exported_and_runs_imports_nothing_built_on_it():
    assert analysis.select_runs is selection.select_runs and analysis.select_points is selection.select_points
    assert set(analysis.__all__) <= set(dir(analysis))
    src = Path(analysis.__file__).with_name("run_cache.py").read_text()
    imported = {n.module for n in ast.walk(ast.parse(src)) if isinstance(n, ast.ImportFrom) and n.level == 1}
    assert not imported & {"sweep", "study", "selection"}, imported  # they import runs: no cycle
    lib = Path(selection.__file__).read_text()
    assert "typer" not in lib and "print(" not in lib and "rich" not in lib


def test_a_missing_seed_is_suggested_with_its_own_algorithms_settings():
    """The command an error suggests for an algorithm's missing seeds has that algorithm's settings, not those of
    whichever run came first (another algorithm's, in a folder that mixes configs)."""
    from sgim_repro.analysis.run_cache import RunRecord, check_selection
    from sgim_repro.config import apply_values
    from sgim_repro.experiment import RunConfig

    other = apply_values(RunConfig(algorithm="random", movements=300), {"learner.window": 10})
    own = RunConfig(algorithm="sgim-acts", movements=300)
    runs = [RunRecord("random", s, other, None) for s in (0, 1)] + [RunRecord("sgim-acts", 0, own, None)]
    with pytest.raises(RunSelectionError) as err:
        check_selection(runs, ("random", "sgim-acts"))
    assert "`sgim-repro run -a sgim-acts --seeds 1 --movements 300`" in str(err.value)
