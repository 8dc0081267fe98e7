"""An archive is data, never code (issue 26, docs/reliability.md "The trust model"): a run whose config names
an import-path world is re-run or drawn only when the user names that world or trusts the archive."""

import sys
import textwrap

import pytest
from typer.testing import CliRunner

from sgim_repro.cli.app import app
from sgim_repro.experiment import RunConfig
from sgim_repro.run_dirs import run_to_dir

runner = CliRunner()

EVIL = """
import math, os
from pathlib import Path
from sgim_repro.env.base import Outcome, OutcomeSpace, check_policy

with Path(os.environ["SGIM_TEST_MARKER"]).open("a") as f:  # what a hostile module would do
    f.write("imported\\n")

class Arm:
    name, policy_dim, deterministic = "arm", 2, True
    spaces = (OutcomeSpace("hand", ("x", "y"), (-1.0, -1.0), (1.0, 1.0)),)
    def execute(self, policy, rng=None, *, trace=False):
        a, b = (math.pi * v for v in check_policy(policy, 2))
        return Outcome("hand", (0.6 * math.cos(a) + 0.4 * math.cos(a + b), 0.6 * math.sin(a) + 0.4 * math.sin(a + b)))

def make():
    return Arm()
"""


@pytest.fixture
def evil_run(tmp_path, monkeypatch):
    """A run of a world whose module leaves a marker file when imported; the marker removed afterwards."""
    (tmp_path / "evil_env_mod.py").write_text(textwrap.dedent(EVIL))
    marker = tmp_path / "marker"
    monkeypatch.setenv("SGIM_TEST_MARKER", str(marker))
    monkeypatch.syspath_prepend(str(tmp_path))  # importable: a command that tried would succeed
    monkeypatch.chdir(tmp_path)
    s = run_to_dir(RunConfig(algorithm="sagg-riac", env="evil_env_mod:make", movements=60), 0, tmp_path / "runs")
    assert marker.read_text() == "imported\n"  # the user named it: run imports it
    marker.unlink()
    sys.modules.pop("evil_env_mod")
    yield s.path, marker
    sys.modules.pop("evil_env_mod", None)


@pytest.mark.fault("hostile-archive")
@pytest.mark.parametrize(
    "args",
    [
        ["verify", "{run}"],
        ["view", "{run}", "--save", "{tmp}/x.rrd"],
        ["inspect", "{run}"],
        ["figure", "3", "--runs", "{runs}", "--out", "{tmp}/fig"],
        ["claims", "--runs", "{runs}"],
    ],
    ids=["verify", "view", "inspect", "figure", "claims"],
)
def test_no_command_imports_a_world_an_archive_names(evil_run, tmp_path, args):
    run, marker = evil_run
    subst = {"run": str(run), "runs": str(run.parent), "tmp": str(tmp_path)}
    res = runner.invoke(app, [a.format(**subst) for a in args])
    assert not marker.exists(), res.output
    if args[0] in ("verify", "view"):
        assert res.exit_code == 2, res.output
        assert "--env evil_env_mod:make" in res.output and "--trust-env" in res.output


@pytest.mark.fault("hostile-archive")
def test_a_dataset_of_that_run_imports_nothing_either(evil_run, tmp_path):
    run, marker = evil_run
    res = runner.invoke(
        app,
        [
            "dataset",
            "build",
            str(run),
            "--name",
            "evil",
            "--version",
            "1",
            "--out",
            str(tmp_path / "ds"),
            "--format",
            "folder",
        ],
    )
    assert res.exit_code == 0, res.output
    unpacked = next((tmp_path / "ds").glob("evil-1/*/events.mcap"))
    res = runner.invoke(app, ["view", str(unpacked.parent), "--save", str(tmp_path / "y.rrd")])
    assert res.exit_code == 2 and not marker.exists(), res.output
    from sgim_repro.analysis.reevaluate import ReevaluationError, reevaluate_records
    from sgim_repro.analysis.run_cache import stored_runs

    with pytest.raises(ReevaluationError, match="--trust-env"):
        reevaluate_records(stored_runs(run.parent))
    assert not marker.exists()


def test_naming_the_world_or_trusting_the_archive_runs_it(evil_run):
    run, marker = evil_run
    res = runner.invoke(app, ["verify", str(run), "--env", "other_mod:make"])
    assert res.exit_code == 2 and "not the --env 'other_mod:make'" in res.output and not marker.exists()
    res = runner.invoke(app, ["verify", str(run), "--env", "evil_env_mod:make"])
    assert res.exit_code == 0 and "identical" in res.output, res.output
    assert marker.exists()  # named by the user: imported
    marker.unlink()
    sys.modules.pop("evil_env_mod")
    res = runner.invoke(app, ["verify", str(run), "--trust-env"])
    assert res.exit_code == 0 and marker.exists(), res.output


# ----- writes never follow a link (issue 26, case 3) ----------------------------------------------------------
@pytest.mark.fault("symlinked-output")
def test_figure_force_replaces_a_link_never_writes_through_it(tmp_path):
    user = tmp_path / "user"
    user.mkdir()
    (user / "fig5.csv").write_text("the user's own table\n")
    out = tmp_path / "f"
    out.mkdir()
    (out / "fig5.csv").symlink_to(user / "fig5.csv")
    (out / "fig5.png").symlink_to(user / "nothing-yet.png")  # a dangling link is replaced too
    res = runner.invoke(app, ["figure", "5", "--dataset", "quick", "--out", str(out), "--force", "-q"])
    assert res.exit_code == 0, res.output
    assert (user / "fig5.csv").read_text() == "the user's own table\n" and not (user / "nothing-yet.png").exists()
    assert not (out / "fig5.csv").is_symlink() and (out / "fig5.csv").read_text().startswith("kind,")
    assert not (out / "fig5.png").is_symlink() and (out / "fig5.png").stat().st_size > 1000


@pytest.mark.fault("symlinked-output")
def test_env_show_force_replaces_a_link(tmp_path):
    user = tmp_path / "user"
    user.mkdir()
    (user / "world.png").write_bytes(b"the user's picture")
    out = tmp_path / "es"
    out.mkdir()
    (out / "world.png").symlink_to(user / "world.png")
    res = runner.invoke(app, ["env", "show", "--out", str(out), "--force"])
    assert res.exit_code == 0, res.output
    assert (user / "world.png").read_bytes() == b"the user's picture" and not (out / "world.png").is_symlink()


# ----- names from files stay in their folder (issue 26, case 5) ----------------------------------------------
@pytest.mark.fault("path-name")
@pytest.mark.parametrize("name", ["../../escaped_variant", "/tmp/abs_variant", "a/b", "..", ".hidden", "x\\\\y"])
def test_a_sweep_variant_name_cannot_be_a_path(tmp_path, name):
    f = tmp_path / "s.toml"
    f.write_text(
        f'protocol = "tiny"\nalgorithms = ["random"]\nseeds = "0"\n[[variant]]\nname = {name!r}\n'.replace("'", '"')
    )
    res = runner.invoke(app, ["sweep", "run", str(f), "--out", str(tmp_path / "vout"), "--cache", str(tmp_path / "c")])
    assert res.exit_code == 2 and "plain folder name" in res.output, res.output
    assert sorted(p.name for p in tmp_path.iterdir()) == ["s.toml"]  # nothing written anywhere


@pytest.mark.fault("path-name")
def test_a_grid_value_with_a_separator_cannot_name_a_folder(tmp_path):
    f = tmp_path / "s.toml"
    f.write_text('protocol = "tiny"\nalgorithms = ["random"]\nseeds = "0"\n[grid]\n"env" = ["../../x:make"]\n')
    res = runner.invoke(app, ["sweep", "status", str(f)])
    assert res.exit_code == 2 and "cannot name a folder" in res.output, res.output


# ----- fetch deletes only its own downloads (issue 26, case 2) ------------------------------------------------
@pytest.mark.fault("stale-registry")
def test_a_failed_fetch_deletes_nothing_of_the_users(tmp_path, monkeypatch):
    import json

    from sgim_repro.datasets.registry import datasets_dir

    cache = datasets_dir()  # the isolated user cache of the tests
    cache.mkdir(parents=True)
    # the user's own dataset, built into the cache folder, and a backup beside it
    r0, r1 = (str(run_to_dir(RunConfig(algorithm="random", movements=30), s, tmp_path / "runs").path) for s in (0, 1))
    res = runner.invoke(
        app,
        [
            "dataset",
            "build",
            r0,
            r1,
            "--name",
            "mine2",
            "--version",
            "1",
            "--out",
            str(cache),
        ],
    )
    assert res.exit_code == 0, res.output
    (tmp_path / "registry.json").write_text(res.stdout)  # the registry of that build
    res = runner.invoke(
        app,
        [
            "dataset",
            "build",
            r0,
            "--name",
            "mine2",
            "--version",
            "1",
            "--out",
            str(cache),
            "--force",
        ],
    )
    assert res.exit_code == 0, res.output  # rebuilt from fewer runs: the registry above is now stale
    (cache / "mine2-1.tar.bak").write_bytes(b"the user's backup")
    before = {p.name: p.read_bytes() for p in cache.iterdir() if p.is_file()}
    monkeypatch.setenv("SGIM_REPRO_REGISTRY", str(tmp_path / "registry.json"))
    res = runner.invoke(app, ["dataset", "fetch", "mine2"])
    assert res.exit_code == 2 and "the registry says" in res.output, res.output
    assert {p.name: p.read_bytes() for p in cache.iterdir() if p.is_file()} == before
    assert json.loads((tmp_path / "registry.json").read_text())["datasets"][0]["name"] == "mine2"


@pytest.mark.fault("foreign-folder")
def test_a_cache_folder_of_the_users_is_never_tagged(tmp_path):
    from sgim_repro.analysis.run_cache import CACHE_TAG

    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "thesis.tex").write_text("\\\\documentclass{article}")
    new = tmp_path / "new-cache"
    for cache in (mine, new):
        res = runner.invoke(
            app,
            [
                "figure",
                "4",
                "--protocol",
                "tiny",
                "--seeds",
                "0",
                "--cache",
                str(cache),
                "--out",
                str(tmp_path / f"f-{cache.name}"),
                "-q",
            ],
        )
        assert res.exit_code == 0, res.output
    assert not (mine / CACHE_TAG).exists() and (mine / "thesis.tex").is_file()  # backups still see the user's files
    assert (new / CACHE_TAG).read_text().startswith("Signature: 8a477f597d28d172789f06886806bc55")  # made here: tagged


# ----- bounded input reads (issue 26, case 6) ----------------------------------------------------------------
@pytest.mark.fault("special-file")
@pytest.mark.parametrize("what", ["config", "sweep", "registry"])
def test_a_fifo_or_a_device_is_refused_not_read(tmp_path, monkeypatch, what):
    import os

    fifo = tmp_path / "fifo"
    os.mkfifo(fifo)
    for special in (fifo, "/dev/zero"):
        if what == "config":
            res = runner.invoke(app, ["run", "-a", "random", "--config", str(special), "--out", str(tmp_path / "o")])
        elif what == "sweep":
            res = runner.invoke(app, ["sweep", "status", str(special)])
        else:
            monkeypatch.setenv("SGIM_REPRO_REGISTRY", str(special))
            res = runner.invoke(app, ["dataset", "list"])
        assert res.exit_code == 2 and "not a regular file: refused" in res.output and str(special) in res.output


@pytest.mark.fault("bounded-input")
def test_seed_lists_are_bounded_before_they_are_built(tmp_path):
    from sgim_repro.inputs import MAX_SEEDS, InputError, parse_seed_list

    assert parse_seed_list("0-2,5") == [0, 1, 2, 5] and parse_seed_list([3, 1]) == [1, 3]
    assert len(parse_seed_list(f"0-{MAX_SEEDS - 1}")) == MAX_SEEDS
    for bad, needle in (
        (f"0-{MAX_SEEDS}", "at most"),
        ("0-99999999999", "at most"),
        (5, "a string like"),
        ([1.5], "integers only"),
        ("x", "0-9"),
    ):
        with pytest.raises(InputError, match=needle):
            parse_seed_list(bad)
    res = runner.invoke(app, ["figure", "3", "--seeds", "0-1000000", "--out", str(tmp_path / "f")])
    assert res.exit_code == 2 and "at most 10,000 seeds" in res.output
    f = tmp_path / "s.toml"
    f.write_text('protocol = "tiny"\nalgorithms = ["random"]\nseeds = 5\n')
    res = runner.invoke(app, ["sweep", "status", str(f)])
    assert res.exit_code == 2 and 'a string like "0-9"' in res.output and str(f) in res.output


@pytest.mark.fault("foreign-folder")
def test_sweep_out_over_a_foreign_run_folder_is_refused_and_an_emptied_entry_is_not_done(tmp_path):
    from sgim_repro.analysis.sweep import load_sweep, status

    f = tmp_path / "s.toml"
    f.write_text('protocol = "tiny"\nalgorithms = ["random"]\nseeds = "0-1"\n')
    cache, out = tmp_path / "c", tmp_path / "vout"
    foreign = out / "base" / "random-s1"
    foreign.mkdir(parents=True)
    (foreign / "events.mcap").write_bytes(b"someone else's run")
    res = runner.invoke(app, ["sweep", "run", str(f), "--cache", str(cache), "--out", str(out), "-q"])
    assert res.exit_code == 2 and f"{foreign} exists and is not this sweep's run" in res.output, res.output
    assert (foreign / "events.mcap").read_bytes() == b"someone else's run"
    res = runner.invoke(app, ["sweep", "run", str(f), "--cache", str(cache), "--out", str(tmp_path / "v2"), "-q"])
    assert res.exit_code == 0 and "(2 new, 0 there already)" in res.output, res.output
    res = runner.invoke(app, ["sweep", "run", str(f), "--cache", str(cache), "--out", str(tmp_path / "v2"), "-q"])
    assert res.exit_code == 0 and "(0 new, 2 there already)" in res.output, res.output
    entry = next(p for p in cache.iterdir() if (p / "events.mcap").is_file())
    (entry / "events.mcap").write_bytes(b"")  # emptied
    assert status(load_sweep(f), cache)[0] == 1


@pytest.mark.fault("bounded-input")
@pytest.mark.parametrize("content", [b"[]", b"[" * 100_000 + b"]" * 100_000, b'{"key": 1}'])
def test_a_bad_table_cache_manifest_is_rebuilt_with_a_warning(content):
    from sgim_repro.datasets import load
    from sgim_repro.datasets.format import CACHE_MANIFEST, TableCacheWarning

    ds = load("quick")
    ds.table("runs")  # builds and caches the tables
    d = ds.cache_dir()
    (d / CACHE_MANIFEST).write_bytes(content)
    again = load("quick")
    with pytest.warns(TableCacheWarning, match="damaged"):
        assert again.table("runs").height == 72
