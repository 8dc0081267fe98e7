import json
import subprocess
import sys
from pathlib import Path

import pytest
import rerun as rr
from typer.testing import CliRunner

from sgim_repro.cli.app import app
from sgim_repro.experiment import RunConfig
from sgim_repro.runner import run_to_dir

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


def test_rrd_contents_have_the_timelines_lanes_and_one_outcomes_entity(run_dir, tmp_path):
    from rerun.chunk import RrdReader  # noqa: F401 - the reader exists in this rerun version

    out = tmp_path / "v.rrd"
    res = runner.invoke(app, ["view", str(run_dir), "--save", str(out), "--trace", "none", "--animate", "auto"])
    assert res.exit_code == 0, res.output
    rerun = Path(sys.executable).parent / "rerun"
    res = subprocess.run([str(rerun), "rrd", "print", "-vv", str(out)], capture_output=True, text=True, timeout=120)
    text = res.stdout + res.stderr
    for needle in (
        "lanes/strategy",
        "error/mean",
        "world/benchmark/place",
        "index_name: movement",
        "index_name: animation",
    ):
        assert needle in text, needle
    paths = entities(rrd_print(out))
    for p in ("/world/outcomes", "/interest/map/cells", "/interest/strategy/autonomous", "/animation/learner/arm"):
        assert p in paths, p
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
        assert f"/runs/{label}/error/mean" in paths, label
    assert "/error/mean" not in paths
    assert rrd_verify(out).returncode == 0


def test_view_mistakes_are_one_line(run_dir, tmp_path):
    for args, needle in (
        (["--timeline", "log_time"], "--timeline must be movement or animation"),
        (["--animate", "3,x"], "--animate: episodes to animate"),
        (["--trace", "some"], "--trace must be sampled, first, all or none"),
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
    """An environment the trace worker cannot rebuild from ``(module, class, config)``: it is defined in a test
    module (not importable in the worker) and takes another environment, not a config."""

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
