import hashlib
import os
import re
import signal
import sys
import threading
import time

import pytest
from typer.testing import CliRunner

from sgim_repro.analysis.executors import DaskExecutor, make_executor
from sgim_repro.analysis.run_cache import fresh_runs, protocol_config
from sgim_repro.analysis.sweep import SweepError, load_sweep, status
from sgim_repro.cli.app import app

runner = CliRunner()

SWEEP = """
name = "window"
algorithms = ["sgim-acts", "sagg-riac"]
seeds = "0-1"
protocol = "tiny"
[set]
"learner.p3_noise" = 0.04
[grid]
"learner.window" = [10, 30]
"""


@pytest.fixture
def sweep_file(tmp_path):
    f = tmp_path / "sweep.toml"
    f.write_text(SWEEP)
    return f


def sha(path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()


def test_sweep_expands_the_grid(sweep_file):
    s = load_sweep(sweep_file)
    assert [p.label for p in s.points] == ["learner.window=10", "learner.window=30"]
    assert len(s.jobs) == 2 * 2 * 2
    assert {c.learner.window for c, _, _ in s.jobs} == {10, 30} and {c.learner.p3_noise for c, _, _ in s.jobs} == {0.04}
    assert {c.movements for c, _, _ in s.jobs} == {300}


@pytest.mark.parametrize(
    ("text", "needle"),
    [
        ('[grid]\n"learner.windw" = [1]', "unknown field 'learner.windw'"),
        ('[grid]\n"learner.window" = ["x"]', "LearnerConfig.window = 'x': expected int"),
        ('[grid]\n"learner.window" = [2]', "LearnerConfig.window = 2: expected >= 4"),
        ('algorithms = ["sgim"]', "unknown algorithm"),
        ('seedz = "0"', "unknown key"),
        ('[grid]\n"learner.window" = 5', "must list at least one value"),
        ('[set]\nalgorithm = "random"', "cannot be set"),
    ],
)
def test_bad_sweep_files_are_refused_before_any_run(tmp_path, text, needle):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(SweepError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        load_sweep(f)
    res = runner.invoke(app, ["sweep", "run", str(f), "--cache", str(tmp_path / "c")])
    assert res.exit_code == 2 and not (tmp_path / "c").exists()


def test_sweep_is_resumable_and_figures_group_by_the_swept_field(sweep_file, tmp_path):
    cache = tmp_path / "cache"
    res = runner.invoke(
        app,
        ["sweep", "run", str(sweep_file), "--cache", str(cache), "--jobs", "2", "-q", "--out", str(tmp_path / "out")],
    )
    assert res.exit_code == 0, res.output
    assert "8 runs made" in res.output
    assert (tmp_path / "out" / "learner.window=30" / "sagg-riac-s1" / "events.mcap").is_file()
    res = runner.invoke(app, ["sweep", "run", str(sweep_file), "--cache", str(cache), "-q"])
    assert "0 runs made" in res.output and "8 already done" in res.output
    res = runner.invoke(app, ["sweep", "status", str(sweep_file), "--cache", str(cache)])
    assert "8 of 8 runs done" in res.output
    res = runner.invoke(
        app, ["figure", "3", "--runs", str(sweep_file), "--cache", str(cache), "--out", str(tmp_path / "f"), "-q"]
    )
    assert res.exit_code == 2 and "--group-by" in res.output
    res = runner.invoke(
        app,
        [
            "figure",
            "3",
            "--runs",
            str(sweep_file),
            "--cache",
            str(cache),
            "--group-by",
            "learner.window",
            "--out",
            str(tmp_path / "f"),
            "-q",
        ],
    )
    assert res.exit_code == 0, res.output
    csv = (tmp_path / "f" / "fig3.csv").read_text().splitlines()
    assert csv[0].startswith("group,algorithm")
    assert {line.split(",")[0] for line in csv[1:]} == {"learner.window=10", "learner.window=30"}
    # the selection's tables say the swept value on every row, in a column named by the field
    from sgim_repro.analysis.selection import select_runs

    sel = select_runs(runs=sweep_file, cache=cache, group_by="learner.window")
    tabs = sel.tables()
    for name in ("runs", "episodes", "evaluations"):
        t = tabs[name]
        assert t.columns[:4] == ["run", "algorithm", "seed", "learner.window"], (name, t.columns)
        by_run = dict(t.select("run", "learner.window").unique().iter_rows())
        assert by_run == {r: int(g.split("=")[1]) for r, g in sel.groups.items()}, name
    assert tabs["runs"]["learner.window"].to_list().count(10) == 4 and tabs["runs"].height == 8


@pytest.fixture(scope="module")
def dask_executor():
    ex = DaskExecutor(None, workers=2)
    yield ex
    ex.close()


def test_dask_runs_are_byte_identical_to_local_runs(dask_executor, tmp_path):
    cfgs = [protocol_config("tiny", a) for a in ("sgim-acts", "emulation-2")]
    local = fresh_runs(cfgs, (0, 1), jobs=1, cache_dir=tmp_path / "local")
    remote = fresh_runs(cfgs, (0, 1), executor=dask_executor, cache_dir=tmp_path / "dask")
    assert [sha(r.archive.path) for r in local] == [sha(r.archive.path) for r in remote]
    res_l = runner.invoke(
        app,
        [
            "figure",
            "5",
            "--protocol",
            "tiny",
            "--cache",
            str(tmp_path / "local"),
            "--out",
            str(tmp_path / "fl"),
            "-q",
            "--jobs",
            "1",
        ],
    )
    res_d = runner.invoke(
        app,
        [
            "figure",
            "5",
            "--protocol",
            "tiny",
            "--cache",
            str(tmp_path / "dask"),
            "--out",
            str(tmp_path / "fd"),
            "-q",
            "--executor",
            "dask",
        ],
    )
    assert res_l.exit_code == 0 and res_d.exit_code == 0, res_d.output
    assert (tmp_path / "fl" / "fig5.csv").read_bytes() == (tmp_path / "fd" / "fig5.csv").read_bytes()


def test_a_worker_killed_mid_run_is_retried_with_identical_bytes(dask_executor, tmp_path):
    cfgs = [protocol_config("tiny", "sgim-acts").__class__(algorithm="sgim-acts", movements=3000)]
    client = dask_executor.client
    killed = []

    def killer():
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not killed:
            busy = [w for w, tasks in client.processing().items() if tasks]
            if busy:
                time.sleep(0.5)  # well inside the run
                pid = client.run(os.getpid, workers=[busy[0]])[busy[0]]
                os.kill(pid, signal.SIGKILL)
                killed.append(pid)
            time.sleep(0.05)

    t = threading.Thread(target=killer)
    t.start()
    remote = fresh_runs(cfgs, (0, 1), executor=dask_executor, cache_dir=tmp_path / "dask")
    t.join()
    assert killed, "no worker was killed"
    local = fresh_runs(cfgs, (0, 1), jobs=1, cache_dir=tmp_path / "local")
    assert [sha(r.archive.path) for r in local] == [sha(r.archive.path) for r in remote]
    assert not [p for p in (tmp_path / "dask").iterdir() if p.name.startswith(".")]


def test_unreachable_scheduler_and_missing_dask_are_clear_errors(monkeypatch, tmp_path):
    with pytest.raises(RuntimeError, match=r"cannot reach the Dask scheduler tcp://127\.0\.0\.1:9"):
        DaskExecutor("tcp://127.0.0.1:9", timeout=2)
    monkeypatch.setitem(sys.modules, "dask.distributed", None)
    with pytest.raises(RuntimeError, match=r"pip install 'sgim-repro\[dask\]'"):
        make_executor("dask")
    res = runner.invoke(
        app,
        [
            "figure",
            "5",
            "--protocol",
            "tiny",
            "--executor",
            "dask",
            "--cache",
            str(tmp_path),
            "--out",
            str(tmp_path / "o"),
        ],
    )
    assert res.exit_code == 2 and "sgim-repro[dask]" in res.output
    with pytest.raises(ValueError, match="--scheduler goes with --executor dask"):
        make_executor("local", scheduler="tcp://x:1")


def test_status_counts_missing(sweep_file, tmp_path):
    done, total, missing = status(load_sweep(sweep_file), tmp_path)
    assert (done, total) == (0, 8) and len(missing) == 8


STUDY = """
name = "study"
protocol = "tiny"
seeds = "0-2"
algorithms = ["sgim-acts", "sagg-riac"]
[[variant]]
name = "base"
[[variant]]
name = "young"
algorithms = ["sgim-acts"]
seeds = [0, 1]
set = { "learner.young_interest" = "max", "learner.p1" = 0.5, "learner.p2" = 0.4 }
"""


def test_study_variants_have_their_own_algorithms_seeds_and_overrides(tmp_path):
    f = tmp_path / "study.toml"
    f.write_text(STUDY)
    s = load_sweep(f)
    assert [p.label for p in s.points] == ["base", "young"]
    assert [(c.algorithm, seed, label) for c, seed, label in s.jobs][-2:] == [
        ("sgim-acts", 0, "young"),
        ("sgim-acts", 1, "young"),
    ]
    assert len(s.jobs) == 2 * 3 + 2 and s.seeds == (0, 1, 2)
    young = next(c for c, _, label in s.jobs if label == "young")
    assert young.learner.young_interest == "max" and young.learner.p2 == 0.4
    assert s.point_of(young) == "young"


@pytest.mark.parametrize(
    ("extra", "needle"),
    [
        ('[[variant]]\nname = "base"\n', "unique non-empty 'name'"),
        ('[[variant]]\nname = "x"\nalgorithms = ["nope"]\n', "unknown algorithm"),
        ('[[variant]]\nname = "x"\nset = { "learner.window" = 2 }\n', "x: LearnerConfig.window"),
        ('[[variant]]\nname = "x"\ncolour = 3\n', "unknown key(s) colour"),
        ('[grid]\n"learner.window" = [10]\n', "either [grid] or [[variant]]"),
    ],
)
def test_bad_variants_are_refused(tmp_path, extra, needle):
    f = tmp_path / "study.toml"
    f.write_text(STUDY + extra)
    with pytest.raises(SweepError, match=re.escape(needle)):
        load_sweep(f)


def test_run_sweep_is_the_library_behind_sweep_run(sweep_file, tmp_path):
    from sgim_repro.analysis import copy_runs, run_sweep
    from sgim_repro.analysis.sweep import load_sweep

    sweep = load_sweep(sweep_file)
    seen = []
    first = run_sweep(sweep, cache=tmp_path / "c", jobs=1, progress=lambda d, n: seen.append((d, n)))
    assert first.made == first.total == len(sweep.jobs) and seen[-1] == (first.total, first.total)
    again = run_sweep(sweep, cache=tmp_path / "c", executor="no-such-executor", records=False)
    assert (again.made, again.records) == (0, ())  # finished: no executor is made, nothing read back
    written = copy_runs(run_sweep(sweep, cache=tmp_path / "c"), tmp_path / "out")
    assert len(written) == first.total and all((d / "events.mcap").is_file() for d in written)
    assert copy_runs(run_sweep(sweep, cache=tmp_path / "c"), tmp_path / "out") == []  # copies are kept
