import json
import subprocess
import sys
from pathlib import Path

import pytest
import rerun as rr
from typer.testing import CliRunner

from sgim_repro.cli.app import app
from sgim_repro.experiment import RunConfig
from sgim_repro.run_dirs import run_to_dir

runner = CliRunner()


@pytest.fixture(autouse=True)
def _strict():
    rr.set_strict_mode(True)  # rerun errors raise instead of warning and dropping data
    yield
    rr.set_strict_mode(False)


@pytest.fixture(scope="module")
def run_dir(world, tmp_path_factory):
    out = tmp_path_factory.mktemp("runs")
    return run_to_dir(RunConfig(movements=1200), 0, out, world=world).path


def rrd_verify(path: Path) -> subprocess.CompletedProcess:
    rerun = Path(sys.executable).parent / "rerun"
    return subprocess.run([str(rerun), "rrd", "verify", str(path)], capture_output=True, text=True, timeout=120)


def test_view_save_writes_a_valid_rrd(run_dir, tmp_path):
    out = tmp_path / "v.rrd"
    res = runner.invoke(app, ["view", str(run_dir), "--save", str(out)])
    assert res.exit_code == 0, res.output
    assert out.stat().st_size > 10_000
    v = rrd_verify(out)
    assert v.returncode == 0, v.stderr + v.stdout
    res = runner.invoke(app, ["view", str(run_dir), "--save", str(out)])
    assert res.exit_code == 2 and "--force" in res.output


def test_view_without_display_says_what_to_do(run_dir, monkeypatch):
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    res = runner.invoke(app, ["view", str(run_dir)])
    assert res.exit_code == 2 and "--save" in res.output


def test_a_live_sink_records_every_event_type(world, tmp_path):
    """The sink used by `run --viewer` (flushing at every evaluation) writes a valid recording."""
    from sgim_repro.viewers.rerun_sink import RerunSink, recording

    path = tmp_path / "live.rrd"
    sink = RerunSink(recording("live", "save", path), world, trace="all", animate="0")
    from sgim_repro.experiment import run

    run(RunConfig(movements=260), 0, sink, world=world)
    sink.close()
    assert rrd_verify(path).returncode == 0
    paths = entities(rrd_print(path))
    assert {"/world/arm", "/world/ball_path", "/animation/learner/ball", "/regions/throw/boxes"} <= paths


def test_run_with_viewer_save(tmp_path):
    res = runner.invoke(
        app, ["run", "-a", "mimicry-3", "--movements", "80", "--out", str(tmp_path), "-q", "--viewer", "save"]
    )
    assert res.exit_code == 0, res.output
    (run,) = tmp_path.glob("mimicry-3-s0-*")  # not the default config (80 movements): <algorithm>-s<seed>-<hash8>
    rrd = run / "recording.rrd"
    assert rrd.is_file() and rrd_verify(rrd).returncode == 0


def rrd_print(path: Path) -> str:
    rerun = Path(sys.executable).parent / "rerun"
    res = subprocess.run([str(rerun), "rrd", "print", str(path)], capture_output=True, text=True, timeout=120)
    return res.stdout + res.stderr


def entities(text: str) -> set[str]:
    """The entity paths of the chunks `rerun rrd print` lists."""
    import re

    return set(re.findall(r" - (/\S+) - data columns", text))


def test_rrd_contents_have_the_timelines_shares_and_one_outcomes_entity(run_dir, tmp_path):
    from rerun.chunk import RrdReader  # noqa: F401 - the reader exists in this rerun version

    out = tmp_path / "v.rrd"
    res = runner.invoke(app, ["view", str(run_dir), "--save", str(out), "--trace", "none", "--animate", "auto"])
    assert res.exit_code == 0, res.output
    rerun = Path(sys.executable).parent / "rerun"
    res = subprocess.run([str(rerun), "rrd", "print", "-vv", str(out)], capture_output=True, text=True, timeout=120)
    text = res.stdout + res.stderr
    for needle in (
        "shares/strategy",
        "log10_error/mean",
        "world/benchmark/place",
        "index_name: movement",
        "index_name: animation",
    ):
        assert needle in text, needle
    paths = entities(rrd_print(out))
    for p in (
        "/world/outcomes",
        "/world/legend",
        "/shares/strategy",
        "/shares/kind",
        "/shares/cursor",
        "/interest/map/cells",
        "/interest/strategy/autonomous",
        "/animation/learner/arm",
        "/animation_distance/learner",
        "/animation_log",
    ):
        assert p in paths, p
    assert not [p for p in paths if p.startswith("/lanes")]  # the choice lanes gave way to the share bars
    assert not [p for p in paths if p.startswith("/world/outcomes/")]  # one entity with a timeline, not one per batch
    assert "RecordingInfo:name" in text and "start_time" not in text  # no wall-clock start time in the recording


def test_two_saves_of_one_archive_compare_equal(run_dir, tmp_path):
    """The recording is a function of the archive: `rerun rrd compare` (ordered, the stricter) finds them equal.
    The files' bytes still differ: rerun gives every chunk and row a fresh id (a time-based TUID)."""
    a, b = tmp_path / "a.rrd", tmp_path / "b.rrd"
    for out in (a, b):  # trace "first" re-executes in the worker process: its timing must not matter
        res = runner.invoke(app, ["view", str(run_dir), "--save", str(out), "--trace", "first"])
        assert res.exit_code == 0, res.output
    rerun = Path(sys.executable).parent / "rerun"
    cmp = subprocess.run([str(rerun), "rrd", "compare", str(a), str(b)], capture_output=True, text=True, timeout=300)
    assert cmp.returncode == 0, (cmp.stdout + cmp.stderr)[-2000:]


def test_several_runs_in_one_recording(run_dir, tmp_path):
    other = tmp_path / "runs"
    sagg = run_to_dir(RunConfig(algorithm="sagg-riac", movements=300), 0, other).path
    out = tmp_path / "both.rrd"
    res = runner.invoke(app, ["view", str(run_dir), str(sagg), str(run_dir), "--save", str(out)])
    assert res.exit_code == 0, res.output
    assert "3 runs" in res.output
    paths = entities(rrd_print(out))
    for label in ("sgim-acts-s0", "sagg-riac-s0", "sgim-acts-s0-2"):  # the same run twice gets a suffix
        assert f"/runs/{label}/log10_error/mean" in paths, label
        assert f"/runs/{label}/shares/strategy" in paths, label
    assert "/log10_error/mean" not in paths
    assert rrd_verify(out).returncode == 0


def test_view_mistakes_are_one_line(run_dir, tmp_path):
    for args, needle in (
        (["--timeline", "log_time"], "'log_time' is not one of"),
        (["--animate", "3,x"], "--animate: episodes to animate"),
        (["--trace", "some"], "'some' is not one of"),
        (["--save", str(tmp_path / "x.rrd"), "--serve"], "choose one of"),
    ):
        res = runner.invoke(app, ["view", str(run_dir), *args])
        assert res.exit_code == 2 and needle in res.output, (args, res.output)
    res = runner.invoke(app, ["view", str(tmp_path / "nope"), "--save", str(tmp_path / "y.rrd")])
    assert res.exit_code == 2 and "does not exist" in res.output


def test_inspect_and_verify(run_dir):
    res = runner.invoke(app, ["inspect", str(run_dir), "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["complete"] is True and info["events"]["movement"] == 1200 and info["seed"] == 0
    res = runner.invoke(app, ["verify", str(run_dir)])
    assert res.exit_code == 0 and "identical" in res.output


def test_inspect_a_bad_archive(tmp_path):
    f = tmp_path / "events.mcap"
    f.write_bytes(b"\x89MCAP0\r\n" + b"\x00" * 40)
    res = runner.invoke(app, ["inspect", str(tmp_path)])
    assert res.exit_code in (0, 2)
    assert "incomplete" in res.output or "corrupt" in res.output


class _Wrapped:
    """An environment no other process can rebuild: not built by ``build_env`` from a name or an import path
    (it wraps another environment, in a test module)."""

    def __init__(self, inner) -> None:
        self.inner = inner
        self.config = inner.config
        self.name, self.policy_dim, self.spaces = inner.name, inner.policy_dim, inner.spaces
        self.deterministic = inner.deterministic

    def execute(self, policy, rng=None, *, trace=False):
        return self.inner.execute(policy, rng, trace=trace)


def test_a_worker_that_cannot_rebuild_the_environment_falls_back_to_tracing_here(world, tmp_path):
    import dataclasses

    from sgim_repro.experiment import run
    from sgim_repro.viewers.rerun_sink import RerunSink, recording

    wrapped = dataclasses.replace(world, env=_Wrapped(world.env))
    path = tmp_path / "w.rrd"
    sink = RerunSink(recording("w", "save", path), wrapped, trace="first", trace_in_worker=True)
    run(RunConfig(movements=260), 0, sink, world=world)
    sink.close()
    text = rrd_print(path)
    assert "/world/arm" in entities(text)  # drawn all the same, in this process
    assert rrd_verify(path).returncode == 0
    (note,) = [line for line in log_lines(path) if line.startswith("trace worker")]
    assert "_Wrapped was not built from a name or an import path" in note and "tracing in this process" in note


def log_lines(path: Path) -> list[str]:
    """Every text of the recording's log entity, in the order of its chunks."""
    from rerun.chunk import RrdReader

    out = []
    for chunk in RrdReader(path).stream():
        if str(chunk.entity_path) == "/log":
            batch = chunk.to_record_batch()
            out += [t for row in batch.column(batch.schema.names.index("TextLog:text")).to_pylist() for t in row]
    return out


#: an import-path environment that draws its movements (docs/extending.md's arm, with a Trace), and prints
TRACED_TOY = """
import math

import numpy as np

from sgim_repro.env.base import Outcome, OutcomeSpace, Trace, check_policy


class TracedArm:
    name = "traced-two-joint-arm"
    policy_dim = 2
    deterministic = True

    def __init__(self, l1, l2):
        self.l1, self.l2 = l1, l2
        self.spaces = (OutcomeSpace("hand", ("x_m", "y_m"), (-1.0, -1.0), (1.0, 1.0)),)
        self.config = {"l1": l1, "l2": l2}

    def execute(self, policy, rng=None, *, trace=False):
        a, b = (math.pi * v for v in check_policy(policy, 2))
        elbow = (self.l1 * math.cos(a), self.l1 * math.sin(a))
        hand = (elbow[0] + self.l2 * math.cos(a + b), elbow[1] + self.l2 * math.sin(a + b))
        tr = None
        if trace:
            t = np.linspace(0.0, 1.0, 5)
            joints = np.array([[(0.0, 0.0), (s * elbow[0], s * elbow[1]), (s * hand[0], s * hand[1])] for s in t])
            tr = Trace(t, joints, joints[:, 2].copy(), t.copy())
        return Outcome("hand", hand, trace=tr)


def make(l1=0.6, l2=0.4):
    print("building the traced arm")  # on the worker's stdout: it must not be taken for an answer
    return TracedArm(l1, l2)
"""


@pytest.fixture
def toy_folder(tmp_path, monkeypatch):
    """A folder holding ``traced_toy_env.py``, as the current folder (found there as docs/extending.md says)."""
    (tmp_path / "traced_toy_env.py").write_text(TRACED_TOY)
    monkeypatch.chdir(tmp_path)
    monkeypatch.setattr(sys, "path", list(sys.path))  # the registry appends the current folder: undone after
    yield tmp_path
    sys.modules.pop("traced_toy_env", None)


def test_the_trace_worker_rebuilds_an_import_path_environment(toy_folder, capfd):
    import numpy as np

    from sgim_repro.env.factory import env_spec, make_env
    from sgim_repro.env.rebuild import rebuild_recipe
    from sgim_repro.viewers.trace_worker import TraceWorker

    env = make_env("traced_toy_env:make", {"l1": 0.7})
    assert env_spec(env) == ("traced_toy_env:make", {"l1": 0.7})
    worker = TraceWorker(rebuild_recipe(*env_spec(env)))
    for i, p in enumerate([(0.1, 0.2), (-0.5, 0.9)]):
        worker.submit(i, p)
    answers = worker.collect(wait=True)
    worker.close()
    assert [a[0] for a in answers] == [0, 1]
    for (_, joints, ball), p in zip(answers, [(0.1, 0.2), (-0.5, 0.9)], strict=True):
        here = env.execute(np.asarray(p), trace=True).trace
        assert np.array_equal(joints, here.joints[-1]) and np.array_equal(ball, here.ball)
    err = capfd.readouterr().err
    assert "building the traced arm" in err and "Traceback" not in err  # its print went to stderr


def test_run_with_viewer_save_traces_an_import_path_environment(toy_folder, capfd):
    args = ["run", "-a", "sagg-riac", "--env", "traced_toy_env:make", "--movements", "300", "--out", "runs", "-q"]
    res = runner.invoke(app, [*args, "--viewer", "save"])
    assert res.exit_code == 0, res.output
    (rrd,) = (toy_folder / "runs").glob("sagg-riac-s0*/recording.rrd")
    assert rrd_verify(rrd).returncode == 0
    assert {"/world/arm", "/world/ball_path", "/animation/learner/arm"} <= entities(rrd_print(rrd))
    logs = log_lines(rrd)
    assert not [line for line in logs if "trace worker" in line or "no traces" in line], logs
    assert "Traceback" not in capfd.readouterr().err


def test_an_environment_without_traces_is_said_once_and_not_re_executed(tmp_path, monkeypatch):
    """The Gymnasium adapter rebuilds in the worker, but its movements have no Trace: one line says so."""
    pytest.importorskip("gymnasium")
    import dataclasses

    from sgim_repro.experiment import load_world, run
    from sgim_repro.viewers import trace_worker
    from sgim_repro.viewers.rerun_sink import RerunSink, recording

    cfg = RunConfig(algorithm="random", env="sgim_repro.env.gym_adapter:mountain_car", movements=120, eval_every=20)
    cfg = dataclasses.replace(cfg, world=dataclasses.replace(cfg.world, random_benchmark_policies=50, benchmark_size=5))
    world = load_world(cfg)
    submitted = []
    real_submit = trace_worker.TraceWorker.submit
    monkeypatch.setattr(trace_worker.TraceWorker, "submit", lambda w, i, p: (submitted.append(i), real_submit(w, i, p)))
    path = tmp_path / "g.rrd"
    sink = RerunSink(
        recording("g", "save", path), world, trace="all", animate="none", trace_in_worker=True, deterministic=True
    )  # deterministic: the worker's answers are read at each evaluation
    run(cfg, 0, sink, world=world)
    sink.close()
    (note,) = [line for line in log_lines(path) if "no traces" in line]
    assert note.startswith("no traces: mountain-car's execute(policy, rng, trace=True) returned no Trace")
    assert not [line for line in log_lines(path) if "trace worker" in line]  # the worker rebuilt it
    assert 0 < len(submitted) < cfg.movements  # it stopped asking
    assert "/world/arm" not in entities(rrd_print(path))


def column_rows(path: Path, entity: str, column: str) -> list[tuple[int, object]]:
    """(movement, value) of every row of one entity's column in a recording, in chunk order."""
    from rerun.chunk import RrdReader

    out = []
    for chunk in RrdReader(path).stream():
        if str(chunk.entity_path) == entity:
            batch = chunk.to_record_batch()
            if column in batch.schema.names and "movement" in batch.schema.names:
                times = batch.column(batch.schema.names.index("movement")).to_pylist()
                values = batch.column(batch.schema.names.index(column)).to_pylist()
                out += list(zip(times, values, strict=True))
    return out


def test_the_long_run_summaries_are_the_archives_numbers(run_dir, tmp_path):
    """log10 of every evaluation's error, and the last share image is the shares of the archive's decisions
    counted per window of 1/40 of the budget (by the movement each episode starts at)."""
    import math

    import numpy as np

    from sgim_repro.archive.reader import read_archive
    from sgim_repro.archive.verify import archive_path
    from sgim_repro.viewers.palette import STRATEGY_HEX, rgb

    out = tmp_path / "s.rrd"
    res = runner.invoke(app, ["view", str(run_dir), "--save", str(out), "--trace", "none", "--animate", "none"])
    assert res.exit_code == 0, res.output
    events = read_archive(archive_path(run_dir)).events()
    evals = [e for e in events if type(e).__name__ == "Evaluation"]
    logged = sorted(column_rows(out, "/log10_error/mean", "Scalars:scalars"))
    assert [t for t, _ in logged] == [e.movements_after for e in evals]
    assert [v[0] for _, v in logged] == pytest.approx([math.log10(e.mean_error) for e in evals])

    decisions = [e for e in events if type(e).__name__ == "Decision"]
    width = -(-1200 // 40)
    start = next(e for e in events if type(e).__name__ == "RunStarted")
    columns, rows = 40, 200
    images = column_rows(out, "/shares/strategy", "Image:buffer")
    t_last, buffer = max(images, key=lambda r: r[0])
    img = np.asarray(buffer, dtype=np.uint8).reshape(rows, columns, 3)
    for k in range(columns):
        chosen = [d.strategy for d in decisions if d.movements_before // width == k]
        bottom_up = img[::-1, k]
        for s in start.strategies:  # each strategy's pixel rows: its share of the window, to half a pixel
            share = chosen.count(s) / len(chosen)
            mine = int((bottom_up == rgb(STRATEGY_HEX[s])).all(axis=1).sum())
            assert abs(mine - share * rows) <= 1.0, (k, s, mine, share)
    assert t_last == 1200


def test_the_interest_pane_is_a_rolling_mean_of_each_strategys_best(world, tmp_path, monkeypatch):
    """At each change of a strategy's largest interest over the current regions, the mean of its last
    INTEREST_VALUES such values (here 2), by hand: a change of a region that is not the best logs nothing."""
    from sgim_repro.events import Decision, InterestUpdate, Movement, RunStarted
    from sgim_repro.viewers import rerun_sink
    from sgim_repro.viewers.blueprint import INTEREST_BY_STRATEGY
    from sgim_repro.viewers.rerun_sink import RerunSink, recording

    monkeypatch.setattr(rerun_sink, "INTEREST_VALUES", 2)
    out = tmp_path / "i.rrd"
    sink = RerunSink(recording("i", "save", out), world, trace="none", animate="none")
    strategies = ("autonomous", "mimicry-1")
    sink.emit(
        RunStarted(
            algorithm="x",
            seed=0,
            strategies=strategies,
            config={},
            config_hash="c",
            world_key="w",
            world_data_hash="d",
            package_version="0",
        )
    )
    # (movement, region, strategy, interest): regions 0 (throw) and 1 (place), the roots
    updates = [
        (10, 1, "autonomous", 0.4),
        (20, 0, "autonomous", 0.2),
        (30, 1, "autonomous", 0.1),
        (30, 0, "mimicry-1", 0.6),
        (40, 1, "autonomous", 0.8),
    ]
    for episode, (t, region, strategy, interest) in enumerate(updates):
        sink.emit(Movement(index=t - 1, episode=episode, policy=(0.0,), kind="throw", value=(0.0, 0.5)))
        sink.emit(InterestUpdate(episode=episode, region=region, strategy=strategy, interest=interest, n_episodes=1))
        sink.emit(
            Decision(
                episode=episode + 1,
                movements_before=t,
                mode="p1",
                region=0,
                strategy=strategy,
                method="autonomous",
                teacher=None,
                kind="throw",
                goal=(0.0, 0.5),
            )
        )
    sink.close()
    logged = {s: column_rows(out, f"/{INTEREST_BY_STRATEGY}/{s}", "Scalars:scalars") for s in strategies}
    # autonomous: best 0.4 (t 10), still 0.4 (t 20: no point), 0.2 (t 30), 0.8 (t 40; 0.4 left the window)
    assert [t for t, _ in logged["autonomous"]] == [10, 30, 40]
    assert [v[0] for _, v in logged["autonomous"]] == pytest.approx([0.4, (0.4 + 0.2) / 2, (0.2 + 0.8) / 2])
    assert [(t, v[0]) for t, v in logged["mimicry-1"]] == [(30, pytest.approx(0.6))]  # its own window
