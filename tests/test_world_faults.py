"""A crashing world is a flagged prefix (issue 26): whatever an environment does mid-run, the archive keeps every
event before it, says why it stopped, and the command exits 2 with one line naming the world and the movement."""

import sys
import textwrap

import pytest
from typer.testing import CliRunner

from sgim_repro.archive.reader import read_archive
from sgim_repro.cli.app import app

runner = CliRunner()

WORLD = """
import math, sys
from sgim_repro.env.base import Outcome, OutcomeSpace, check_policy

class Arm:
    name, policy_dim, deterministic = "arm", 2, True
    spaces = (OutcomeSpace("hand", ("x", "y"), (-1.0, -1.0), (1.0, 1.0)),)
    def __init__(self, fault, at):
        self.fault, self.at, self.calls = fault, at, 0
    def benchmark(self, rng, n):  # its own benchmark: no execute call before the run
        return {"hand": [(0.5 * math.cos(k), 0.5 * math.sin(k)) for k in range(n)]}
    def execute(self, policy, rng=None, *, trace=False):
        a, b = (math.pi * v for v in check_policy(policy, 2))
        good = Outcome("hand", (0.6 * math.cos(a) + 0.4 * math.cos(a + b), 0.6 * math.sin(a) + 0.4 * math.sin(a + b)))
        self.calls += 1
        if self.calls <= self.at:
            return good
        f = self.fault
        if f == "nan":
            return Outcome("hand", (float("nan"), 0.0))
        if f == "kind":
            return Outcome("foot", good.value)
        if f == "tuple":
            return ("hand", good.value)
        if f == "none":
            return None
        if f == "length":
            return Outcome("hand", (0.1, 0.2, 0.3))
        if f == "raises":
            raise RuntimeError("the simulator crashed")
        if f == "exit":
            sys.exit(0)

def make(fault="nan", at=300):
    return Arm(fault, at)
"""


@pytest.fixture
def world_module(tmp_path, monkeypatch):
    (tmp_path / "faulty_world.py").write_text(textwrap.dedent(WORLD))
    monkeypatch.syspath_prepend(str(tmp_path))
    monkeypatch.chdir(tmp_path)
    yield tmp_path
    sys.modules.pop("faulty_world", None)


@pytest.mark.fault("crashing-world")
@pytest.mark.parametrize(
    ("fault", "needle"),
    [
        ("nan", "non-finite"),
        ("kind", "type 'foot', which it does not declare"),
        ("tuple", "tuple, not an Outcome"),
        ("none", "NoneType, not an Outcome"),
        ("length", "expected 2 numbers"),
        ("raises", "raised RuntimeError"),
        ("exit", "called sys.exit(0)"),
    ],
)
def test_a_crashing_world_leaves_a_flagged_prefix(world_module, fault, needle):
    opts = f'env_options={{fault="{fault}", at=300}}'
    res = runner.invoke(
        app,
        [
            "run",
            "-a",
            "sagg-riac",
            "--env",
            "faulty_world:make",
            "--set",
            opts,
            "--movements",
            "700",
            "--out",
            "runs",
            "-q",
        ],
    )
    assert res.exit_code == 2, res.output
    line = res.output.strip().splitlines()[-1]
    assert line.startswith("error: faulty_world:make: ") and needle in line and "at movement 300" in line, line
    (run,) = (world_module / "runs").glob("sagg-riac-s0-*")
    arc = read_archive(run / "events.mcap")
    assert not arc.complete and "stopped on an error" in arc.problem and needle.split("'")[0] in arc.problem
    assert arc.count("movement") == 300  # every movement before the fault, read back
    assert "keeps every event before it, flagged incomplete" in line


def test_a_module_or_factory_that_exits_is_an_error_not_a_success(world_module):
    (world_module / "exits_on_import.py").write_text("import sys\nsys.exit(0)\n")
    res = runner.invoke(
        app, ["run", "-a", "sagg-riac", "--env", "exits_on_import:make", "--movements", "10", "--out", "r", "-q"]
    )
    assert res.exit_code == 2 and "called sys.exit(0)" in res.output, res.output
    (world_module / "exits_in_factory.py").write_text("import sys\ndef make():\n    sys.exit(3)\n")
    res = runner.invoke(
        app, ["run", "-a", "sagg-riac", "--env", "exits_in_factory:make", "--movements", "10", "--out", "r", "-q"]
    )
    assert res.exit_code == 2 and "the factory called sys.exit(3)" in res.output, res.output


@pytest.mark.fault("bounded-input")
@pytest.mark.parametrize("content", ["[]", "[" * 100_000 + "]" * 100_000, '{"format": 1}'])
def test_a_bad_world_cache_file_is_one_line(tmp_path, content):
    from sgim_repro.env.tabletop import TabletopConfig
    from sgim_repro.env.world import WorldConfig, tabletop_world, tabletop_world_key

    wcfg = WorldConfig(demo_grid=3, benchmark_grid=4, benchmark_size=5, oracle_pool=300, kinematic_grid=9)
    f = tmp_path / f"world-{tabletop_world_key(TabletopConfig(), wcfg)}.json"
    f.write_text(content)
    with pytest.raises(ValueError, match=f"world data file {f}"):
        tabletop_world(wcfg=wcfg, cache_dir=tmp_path)


@pytest.mark.fault("symlinked-output")
def test_run_force_replaces_a_linked_run_folder_never_empties_it(tmp_path):
    user = tmp_path / "user"
    user.mkdir()
    (user / "thesis.tex").write_text("precious")
    runs = tmp_path / "runs"
    runs.mkdir()
    (runs / "random-s0").symlink_to(user)
    res = runner.invoke(app, ["run", "-a", "random", "--seeds", "0", "--out", str(runs), "-q"])
    assert res.exit_code == 2 and "exists; pass --force" in res.output
    res = runner.invoke(app, ["run", "-a", "random", "--seeds", "0", "--out", str(runs), "--force", "-q"])
    assert res.exit_code == 0, res.output
    assert (user / "thesis.tex").read_text() == "precious" and sorted(p.name for p in user.iterdir()) == ["thesis.tex"]
    assert not (runs / "random-s0").is_symlink() and (runs / "random-s0" / "events.mcap").is_file(), res.output
