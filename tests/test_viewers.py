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
    run_to_dir(RunConfig(movements=1200), 0, out, world=world)
    return out / "sgim-acts-s0"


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


def test_run_with_viewer_save(tmp_path):
    res = runner.invoke(
        app, ["run", "-a", "mimicry-3", "--movements", "80", "--out", str(tmp_path), "-q", "--viewer", "save"]
    )
    assert res.exit_code == 0, res.output
    rrd = tmp_path / "mimicry-3-s0" / "recording.rrd"
    assert rrd.is_file() and rrd_verify(rrd).returncode == 0


def test_rrd_contents_have_the_timeline_and_lanes(run_dir, tmp_path):
    from rerun.chunk import RrdReader  # noqa: F401 - the reader exists in this rerun version

    out = tmp_path / "v.rrd"
    runner.invoke(app, ["view", str(run_dir), "--save", str(out), "--trace", "none"])
    rerun = Path(sys.executable).parent / "rerun"
    res = subprocess.run([str(rerun), "rrd", "print", "-vv", str(out)], capture_output=True, text=True, timeout=120)
    text = res.stdout + res.stderr
    for needle in ("lanes/strategy", "error/mean", "world/benchmark/place", "index_name: movement"):
        assert needle in text, needle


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
