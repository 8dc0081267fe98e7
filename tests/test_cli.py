import json

import pytest
from typer.testing import CliRunner

from sgim_repro.cli.app import app
from sgim_repro.env.tabletop_check import CheckConfig, check_tabletop

runner = CliRunner()

REQUIRED_KEYS = {
    "random_throw_share",
    "random_place_share",
    "teacher3_replay_position_error",
    "teacher3_replay_place_share",
    "teacher12_replay_max_error",
    "deterministic",
    "smooth",
    "movements_per_second",
    "platform",
}


def test_env_check_json_has_the_required_keys_and_passes():
    res = runner.invoke(app, ["env", "check", "--json"])
    assert res.exit_code == 0, res.output
    data = json.loads(res.stdout)
    assert set(data) >= REQUIRED_KEYS
    assert data["ok"] is True and data["failures"] == {}
    assert data["deterministic"] is True
    assert {"cpu", "os", "pymunk", "numpy"} <= set(data["platform"])


def test_env_check_names_a_failing_property(world):
    rep = check_tabletop(
        world,
        CheckConfig(min_throw_share=1.0, random_movements=200, smooth_lines=1, smooth_steps=5),
        subprocess_check=False,
    )
    assert not rep.ok
    assert set(rep.failures) == {"random_throw_share"}
    assert "< 1.0" in rep.failures["random_throw_share"]


def test_env_show_writes_png_and_svg_byte_stable(tmp_path):
    res = runner.invoke(app, ["env", "show", "--out", str(tmp_path), "--samples", "2"])
    assert res.exit_code == 0, res.output
    png, svg = (tmp_path / "world.png").read_bytes(), (tmp_path / "world.svg").read_bytes()
    assert png.startswith(b"\x89PNG") and b"<svg" in svg
    res = runner.invoke(app, ["env", "show", "--out", str(tmp_path)])
    assert res.exit_code == 2 and "--force" in res.output
    res = runner.invoke(app, ["env", "show", "--out", str(tmp_path), "--samples", "2", "--force"])
    assert res.exit_code == 0
    assert (tmp_path / "world.png").read_bytes() == png
    assert (tmp_path / "world.svg").read_bytes() == svg


def test_env_build_refuses_to_overwrite(tmp_path):
    f = tmp_path / "w.json"
    f.write_text("keep me")
    res = runner.invoke(app, ["env", "build", "--out", str(f)])
    assert res.exit_code == 2 and "--force" in res.output
    assert f.read_text() == "keep me"


@pytest.mark.parametrize(
    "args", [["env", "nope"], ["env", "show", "--samples", "-1"], ["env", "build", "--world-seed", "-2"]]
)
def test_bad_cli_input_is_a_usage_error(args):
    res = runner.invoke(app, args)
    assert res.exit_code == 2


def test_help_explains_with_examples():
    for args in (["--help"], ["env", "--help"], ["env", "check", "--help"], ["env", "show", "--help"]):
        res = runner.invoke(app, args)
        assert res.exit_code == 0
    assert "Example" in runner.invoke(app, ["env", "check", "--help"]).output


def test_env_build_out_is_a_folder_and_the_old_file_form_still_works(tmp_path, monkeypatch):
    import sgim_repro.env.world as world

    monkeypatch.setattr(world, "tabletop_world_data", lambda *a, **k: {"key": "k", "data_hash": "h", "x": [1]})
    res = runner.invoke(app, ["env", "build", "--out", str(tmp_path / "w")])
    assert res.exit_code == 0, res.output
    (written,) = (tmp_path / "w").iterdir()
    assert written.name.startswith("world-") and written.suffix == ".json" and f"wrote {written}" in res.stdout
    assert json.loads(written.read_text())["x"] == [1]
    res = runner.invoke(app, ["env", "build", "--out", str(tmp_path / "w")])
    assert res.exit_code == 2 and res.output.splitlines() == [f"error: {written} exists; pass --force to overwrite it"]
    res = runner.invoke(app, ["env", "build", "--out", str(tmp_path / "old.json")])
    assert res.exit_code == 0 and "deprecated" in res.stderr and (tmp_path / "old.json").is_file()


def _leaf_commands():
    """Every leaf command of the app, as its argument path (``["dataset", "build"]``, ...)."""
    from typer.main import get_command

    def walk(cmd, path):
        if hasattr(cmd, "commands"):
            for name, sub in sorted(cmd.commands.items()):
                yield from walk(sub, [*path, name])
        else:
            yield path

    return list(walk(get_command(app), []))


def test_every_leaf_command_has_an_example_and_the_exit_codes_in_its_help():
    leaves = _leaf_commands()
    assert len(leaves) >= 19 and ["sweep", "status"] in leaves and ["cache", "clear"] in leaves
    for path in leaves:
        res = runner.invoke(app, [*path, "--help"], env={"COLUMNS": "200"})
        assert res.exit_code == 0, (path, res.output)
        assert "Example" in res.output, f"sgim-repro {' '.join(path)} --help has no example"
        assert "Exit codes: 0 ok; 1 a finding" in res.output, path
    top = runner.invoke(app, ["--help"], env={"COLUMNS": "200"}).output
    assert "1 a finding" in top and "2 an error" in top


def test_rich_keeps_bracketed_text_in_help():
    out = runner.invoke(app, ["sweep", "run", "--help"], env={"COLUMNS": "200"}).output
    assert "[set]" in out and "[grid]" in out and "[[variant]]" in out
    out = runner.invoke(app, ["run", "--help"], env={"COLUMNS": "200"}).output
    assert "OUT/<algorithm>-s<seed>-<hash8>/" in out and "events.mcap" in out and "events.jsonl" not in out


def test_figure_stdout_holds_results_only_and_stderr_one_line_per_stage(tmp_path):
    import subprocess
    import sys

    with open(tmp_path / "out.txt", "w") as stdout:
        p = subprocess.run(
            [
                sys.executable,
                "-P",
                "-m",
                "sgim_repro.cli",
                "figure",
                "3",
                "--dataset",
                "quick",
                "--out",
                str(tmp_path / "D"),
            ],
            stdout=stdout,
            stderr=subprocess.PIPE,
            text=True,
            timeout=600,
        )
    assert p.returncode == 0, p.stderr
    # stderr is not a terminal: one progress line per stage, nothing else
    assert p.stderr.splitlines() == [
        "figure: loading dataset quick",
        "figure: reading the tables of 72 runs",
        "figure: drawing figure 3",
    ]
    lines = (tmp_path / "out.txt").read_text().splitlines()
    assert lines and lines[0].startswith("wrote "), lines  # no blank first line, no progress
    assert all(line.startswith(("wrote ", "from ")) for line in lines), lines
    assert "\r" not in (tmp_path / "out.txt").read_text() and "\x1b" not in (tmp_path / "out.txt").read_text()


def test_constrained_fields_set_together_are_checked_once(tmp_path):
    from sgim_repro.config import ConfigError, apply_overrides
    from sgim_repro.experiment import RunConfig

    sets = ["learner.p1=0.5", "learner.p2=0.4", "learner.p3=0.1"]
    for order in (sets, sets[::-1], [sets[1], sets[2], sets[0]]):
        cfg = apply_overrides(RunConfig(), order)
        assert (cfg.learner.p1, cfg.learner.p2, cfg.learner.p3) == (0.5, 0.4, 0.1)
    with pytest.raises(ConfigError, match="p1 \\+ p2 \\+ p3"):
        apply_overrides(RunConfig(), sets[:1])
    args = ["--set", "learner.p1=0.5", "--set", "learner.p2=0.4", "--set", "learner.p3=0.1"]
    res = runner.invoke(app, ["config", "show", *args])
    assert res.exit_code == 0 and "p1 = 0.5" in res.stdout and "p2 = 0.4" in res.stdout, res.output
    f = tmp_path / "c.toml"
    f.write_text(res.stdout)  # a file of the new group, then changed again from the command line
    again = ["--set", "p1=0.6", "--set", "p2=0.3"]  # bare unique names too
    res = runner.invoke(
        app, ["run", "--config", str(f), *again, "--movements", "20", "--out", str(tmp_path / "r"), "-q"]
    )
    assert res.exit_code == 0, res.output
    (run,) = (tmp_path / "r").iterdir()
    from sgim_repro.archive.reader import read_archive

    learner = read_archive(run / "events.mcap").started().config["learner"]
    assert (learner["p1"], learner["p2"], learner["p3"]) == (0.6, 0.3, 0.1)


def test_run_folders_never_collide(tmp_path):
    from sgim_repro.experiment import RunConfig
    from sgim_repro.run_dirs import run_dir_name

    assert run_dir_name(RunConfig(algorithm="random"), 3) == "random-s3"
    small = run_dir_name(RunConfig(algorithm="random", movements=20), 3)
    assert small.startswith("random-s3-") and len(small) == len("random-s3-") + 8
    assert small != run_dir_name(RunConfig(algorithm="random", movements=20, env="reach"), 3)
    out = tmp_path / "runs"
    base = ["run", "-a", "random", "--movements", "20", "--out", str(out), "-q"]
    res = runner.invoke(app, [*base, "-a", "random"])
    assert res.exit_code == 0, res.output
    assert "given more than once" in res.stderr and res.stdout.count("random-s0") == 1
    assert runner.invoke(app, [*base, "--env", "reach"]).exit_code == 0
    assert runner.invoke(app, [*base, "--set", "learner.window=10"]).exit_code == 0
    names = sorted(p.name for p in out.iterdir())
    assert len(names) == 3 and all(n.startswith("random-s0-") for n in names), names
    before = {n: (out / n / "events.mcap").read_bytes() for n in names}
    res = runner.invoke(app, base)  # the same config and seed: the same folder, refused
    assert res.exit_code == 2 and res.output.splitlines() == [
        f"error: {out / small.replace('-s3-', '-s0-')} exists; pass --force to overwrite it"
    ]
    assert {n: (out / n / "events.mcap").read_bytes() for n in names} == before


def test_view_out_is_the_folder_the_recording_goes_into(tmp_path):
    res = runner.invoke(app, ["run", "-a", "random", "--movements", "20", "--out", str(tmp_path / "runs"), "-q"])
    assert res.exit_code == 0, res.output
    (run,) = (tmp_path / "runs").iterdir()
    res = runner.invoke(app, ["view", str(run), "--out", str(run), "--trace", "none"])
    assert res.exit_code == 0, res.output
    assert (run / "recording.rrd").stat().st_size > 0 and f"wrote {run / 'recording.rrd'}" in res.stdout
    res = runner.invoke(app, ["view", str(run), "--out", str(run)])
    assert res.exit_code == 2 and res.output.splitlines() == [
        f"error: {run / 'recording.rrd'} exists; pass --force to overwrite it"
    ]
    res = runner.invoke(app, ["view", str(run), "--out", str(run / "events.mcap")])
    assert res.exit_code == 2 and "is a file" in res.output
    res = runner.invoke(app, ["view", str(tmp_path / "nope"), "--out", str(tmp_path / "new")])
    assert res.exit_code == 2 and not (tmp_path / "new").exists()


def test_run_without_a_terminal_says_one_line_per_run_and_draws_no_bar(tmp_path):
    res = runner.invoke(app, ["run", "-a", "random", "-a", "sagg-riac", "--movements", "20", "--out", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert res.stderr.splitlines() == [
        "run: random seed 0 (1 of 2): 20 movements",
        "run: sagg-riac seed 0 (2 of 2): 20 movements",
    ]
    assert res.stdout.startswith(str(tmp_path)) and res.stdout.count("\n") == 2, res.output
    assert "\r" not in res.output and "\x1b" not in res.output
    res = runner.invoke(app, ["run", "-a", "random", "--movements", "20", "--out", str(tmp_path), "--force", "-q"])
    assert res.exit_code == 0 and res.stderr == "", res.output  # --quiet: no progress at all


def test_on_a_terminal_a_run_s_result_is_printed_after_its_bar_is_gone(tmp_path):
    """Under a pseudo-terminal (stdout and stderr both on it, as in a shell), each result line starts a clean
    line: the bar was erased first, never written over (the old ``...1440/1500 0:00:01runs/...``)."""
    import os
    import pty
    import re
    import subprocess
    import sys

    main, sub = pty.openpty()
    env = {**os.environ, "TERM": "xterm", "COLUMNS": "100"}
    env.pop("NO_COLOR", None)
    cmd = [sys.executable, "-P", "-m", "sgim_repro.cli", "run", "-a", "random", "--seeds", "0-1", "--movements", "600"]
    p = subprocess.Popen([*cmd, "--out", str(tmp_path)], stdout=sub, stderr=sub, env=env)
    os.close(sub)
    chunks = []
    while True:
        try:
            data = os.read(main, 65536)
        except OSError:  # the other end closed: the command is done
            break
        if not data:
            break
        chunks.append(data)
    assert p.wait(timeout=300) == 0
    raw = b"".join(chunks).decode()
    assert "━" in raw  # a bar was drawn
    plain = re.sub(r"\x1b\[[0-9;?]*[A-Za-z]", "", raw)
    segments = re.split(r"[\r\n]+", plain)
    results = [seg for seg in segments if str(tmp_path) in seg]
    assert len(results) == 2, segments
    assert all(seg.startswith(str(tmp_path)) for seg in results), results


def test_no_bracketed_help_text_is_eaten_by_rich_markup():
    """Any ``[word]`` in a command's help or its options' help (a TOML table, an optional part) is shown."""
    import re

    from typer.main import get_command

    root = get_command(app)
    for path in _leaf_commands():
        cmd = root
        for name in path:
            cmd = cmd.commands[name]
        texts = [cmd.help or "", *(getattr(p, "help", None) or "" for p in cmd.params)]
        wanted = {m.replace("\\", "") for t in texts for m in re.findall(r"\\?\[[^\]\s]*\]+", t)}
        out = runner.invoke(app, [*path, "--help"], env={"COLUMNS": "1000"}).output
        for w in wanted:
            assert w in out, (path, w)


def test_claims_out_writes_what_json_prints(tmp_path):
    res = runner.invoke(app, ["claims", "--dataset", "quick", "--json", "--out", str(tmp_path / "c")])
    assert res.exit_code == 0, res.output
    assert json.loads((tmp_path / "c" / "claims.json").read_text()) == json.loads(res.stdout)
    res = runner.invoke(app, ["claims", "--dataset", "quick", "--out", str(tmp_path / "c")])
    assert res.exit_code == 2 and res.output.splitlines() == [
        f"error: {tmp_path / 'c' / 'claims.json'} exists; pass --force to overwrite it"
    ]


def test_inspect_names_the_record_schema_and_its_clock(tmp_path):
    """A schema-4 run and a schema-1 archive (the shipped quick@1 dataset's) each say their version and clock."""
    from sgim_repro.datasets import load
    from sgim_repro.experiment import RunConfig
    from sgim_repro.run_dirs import run_to_dir

    new = run_to_dir(RunConfig(movements=30, eval_every=10), 0, tmp_path).path
    old = load("quick@1").path / "random-s0"
    res = runner.invoke(app, ["inspect", str(new)])
    assert res.exit_code == 0, res.output
    assert "schema           4 (as 3; movement fields named movements_before/after; the tables attached" in res.output
    res = runner.invoke(app, ["inspect", str(old)])
    assert res.exit_code == 0, res.output
    assert "schema           1 (log_time = movement index (read as ns" in res.output
    assert json.loads(runner.invoke(app, ["inspect", str(old), "--json"]).output)["schema_version"] == 1


def test_version_says_the_record_schema():
    from sgim_repro import __version__
    from sgim_repro.events import SCHEMA_VERSION

    res = runner.invoke(app, ["--version"])
    assert res.exit_code == 0
    assert res.output.strip() == f"sgim-repro {__version__} (record schema {SCHEMA_VERSION})"


def test_stages_off_a_terminal_one_line_each_a_counted_one_at_its_first_count(capsys):
    from sgim_repro.cli.progress import Stages

    st = Stages("figure", terminal=False)
    with st.stage("loading dataset quick") as update:
        update(3, 10)  # not a counted stage: its line was written at the start, no more
    with st.stage("runs", counted=lambda done, total: f"{total} runs: {done} cached") as update:
        update(4, 9)
        update(5, 9)
    with st.stage("a counted stage that never counts", counted=lambda d, t: "never"):
        pass
    assert capsys.readouterr().err.splitlines() == [
        "figure: loading dataset quick",
        "figure: 9 runs: 4 cached",
        "figure: a counted stage that never counts",
    ]
    quiet = Stages("figure", quiet=True, terminal=False)
    with quiet.stage("x", counted=lambda d, t: "y") as update:
        update(1, 2)
    quiet.line("z")
    assert capsys.readouterr().err == ""


def _complete(words: str) -> list[str]:
    """What bash completion offers for ``words`` (the last one being completed), through Typer's machinery."""
    parts = words.split(" ")
    env = {"_SGIM_REPRO_COMPLETE": "complete_bash", "COMP_WORDS": words, "COMP_CWORD": str(len(parts) - 1)}
    res = runner.invoke(app, [], env=env, prog_name="sgim-repro")
    assert res.exit_code == 0, res.output
    return res.stdout.split()


def test_shell_completion_of_algorithm_and_world_names():
    from sgim_repro.env.factory import BUILTIN
    from sgim_repro.experiment import ALGORITHMS
    from sgim_repro.learner.algorithms import REGISTRY

    assert _complete("sgim-repro run -a sg") == ["sgim-acts", "sgim-d"]
    assert _complete("sgim-repro run --algorithm mim") == ["mimicry-1", "mimicry-2", "mimicry-3"]
    assert _complete("sgim-repro config show -a ra") == ["random"]
    assert _complete("sgim-repro figure 3 -a sgim-d,sa") == ["sgim-d,sagg-riac"]  # the item after the comma
    assert _complete("sgim-repro figure 3 -a sgim-d,sgim") == ["sgim-d,sgim-acts"]  # not sgim-d twice
    assert _complete("sgim-repro run --env r") == ["reach"]
    assert _complete("sgim-repro env check --env t") == ["tabletop"]
    assert _complete("sgim-repro verify x --env sgim_repro.env.gym_adapter:m") == [
        "sgim_repro.env.gym_adapter:mountain_car",
        "sgim_repro.env.gym_adapter:make",
    ]
    assert _complete("sgim-repro run -a zz") == []
    everything = _complete("sgim-repro run -a ")
    assert set(ALGORITHMS) <= set(everything) and "sgim-d" in everything  # the registry's, the paper's nine first
    assert everything[: len(ALGORITHMS)] == list(ALGORITHMS)
    assert all(n.split("-")[0] in {s.split("-")[0] for s in REGISTRY} for n in everything)
    assert _complete("sgim-repro run --env ")[: len(BUILTIN)] == list(BUILTIN)


def test_cache_list_rows_say_protocol_and_config_and_the_count_goes_to_stderr(tmp_path):
    import dataclasses

    from sgim_repro.analysis.run_cache import fresh_jobs, protocol_config
    from sgim_repro.config import config_hash

    cache = tmp_path / "cache"
    tiny = protocol_config("tiny", "random")
    other = dataclasses.replace(tiny, movements=40)  # no protocol's budget: custom
    fresh_jobs([(dataclasses.replace(tiny, movements=300), 0), (other, 1)], cache_dir=cache)
    res = runner.invoke(app, ["cache", "list", "--cache", str(cache)])
    assert res.exit_code == 0, res.output
    assert res.stderr.splitlines() == [f"2 cached runs in {cache}"]
    rows = sorted(res.stdout.splitlines(), key=lambda line: "seed 1" in line)
    assert len(rows) == 2
    first, second = (line.split() for line in rows)
    assert first[1:7] == ["random", "seed", "0", "tiny", "config", config_hash(tiny)[:8]], rows
    assert second[1:7] == ["random", "seed", "1", "custom", "config", config_hash(other)[:8]], rows
    assert first[7:] == [first[7], "MB"]


def test_dataset_build_names_a_licence_only_when_given(tmp_path):
    import tarfile

    from sgim_repro.experiment import RunConfig
    from sgim_repro.run_dirs import run_to_dir

    run_to_dir(RunConfig(algorithm="random", movements=20, eval_every=10), 0, tmp_path / "runs")

    def build(*extra):
        res = runner.invoke(
            app,
            [
                "dataset",
                "build",
                str(tmp_path / "runs"),
                "--name",
                "mine",
                "--version",
                "1",
                "--force",
                *extra,
                "--out",
                str(tmp_path / "ds"),
            ],
        )
        assert res.exit_code == 0, res.output
        with tarfile.open(tmp_path / "ds" / "mine-1.tar") as tar:
            index = json.loads(tar.extractfile("dataset.json").read())
        return index, json.loads(res.stdout)["datasets"][0]

    index, entry = build()
    assert "licence" not in index and "licence" not in entry  # the user's data: no licence chosen for them
    index, entry = build("--license", "CC0-1.0")
    assert index["licence"] == "CC0-1.0" and entry["licence"] == "CC0-1.0"
    index, entry = build("--licence", "MIT")  # the British spelling is the same option
    assert index["licence"] == "MIT" and entry["licence"] == "MIT"


TOY_WORLD = """
import math
from sgim_repro.env.base import Outcome, OutcomeSpace, check_policy

class Arm:
    name, policy_dim, deterministic = "arm", 2, True
    spaces = (OutcomeSpace("hand", ("x", "y"), (-1.0, -1.0), (1.0, 1.0)),)
    def execute(self, policy, rng=None, *, trace=False):
        a, b = (math.pi * v for v in check_policy(policy, 2))
        return Outcome("hand", (0.6 * math.cos(a) + 0.4 * math.cos(a + b), 0.6 * math.sin(a) + 0.4 * math.sin(a + b)))

def make():
    return Arm()
"""


def test_inspect_shows_only_the_sections_the_world_reads_and_the_config_reads_back(tmp_path, monkeypatch):
    from sgim_repro.config import apply_overrides, config_hash, load_toml
    from sgim_repro.experiment import RunConfig
    from sgim_repro.run_dirs import run_to_dir

    (tmp_path / "toy_world_for_inspect.py").write_text(TOY_WORLD)
    monkeypatch.syspath_prepend(str(tmp_path))
    base = RunConfig(algorithm="random", movements=30, eval_every=10)
    cfgs = {
        "tabletop": base,
        "reach": apply_overrides(base, ['env="reach"']),
        "toy": apply_overrides(base, ['env="toy_world_for_inspect:make"']),
        "reach, oracle set": apply_overrides(base, ['env="reach"', "world.oracle_pool=100"]),
    }
    shown = {}
    for name, cfg in cfgs.items():
        run = run_to_dir(cfg, 0, tmp_path / name.replace(" ", "").replace(",", "")).path
        res = runner.invoke(app, ["inspect", str(run)])
        assert res.exit_code == 0, res.output
        toml = res.stdout.split("\n# resolved config", 1)[1].split("\n", 1)[1]
        f = tmp_path / f"{name}.toml"
        f.write_text(toml)
        assert config_hash(load_toml(RunConfig, f)) == config_hash(cfg), name  # a valid config: the same one
        shown[name] = res.stdout
    tables = {name: {line for line in out.splitlines() if line.startswith("[")} for name, out in shown.items()}
    assert tables["tabletop"] == {"[learner]", "[tabletop]", "[world]"}
    assert tables["reach"] == {"[learner]", "[reach]", "[world]"}
    assert tables["toy"] == {"[learner]", "[world]"}  # no tabletop physics for a world that has none
    # a field the world does not read, set away from its default, is shown: the config says what it is
    assert tables["reach, oracle set"] == tables["reach"]
    assert "oracle_pool = 100" in shown["reach, oracle set"] and "oracle_tolerance" not in shown["reach, oracle set"]
    assert "oracle_pool" in shown["tabletop"] and "oracle_pool" not in shown["toy"]
    assert "random_benchmark_policies" in shown["toy"] and "reach_benchmark_size" in shown["reach"]
    assert "env_options" in shown["toy"] and "env_options" not in shown["reach"]
    assert len(shown["toy"].splitlines()) < len(shown["tabletop"].splitlines()) - 60
