"""The generic environment checker (``sgim-repro env check --env X``): a good env passes, each broken one
fails with the check that names its fault, a noisy one states its noise, and the CLI's exit codes."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap

import pytest
from typer.testing import CliRunner

from sgim_repro.cli.app import app
from sgim_repro.config import to_dict
from sgim_repro.env.contract_check import ContractConfig, check_contract
from sgim_repro.env.env_check import check_env
from sgim_repro.env.reach import ReachConfig
from sgim_repro.env.tabletop import TabletopConfig
from sgim_repro.experiment import RunConfig

runner = CliRunner()
SMALL = ContractConfig(random_policies=40, repeat_policies=4, digest_policies=8)

# A two-joint arm whose options switch on one fault each; teachers and a protocol breaker beside it.
ENVS = textwrap.dedent(
    """
    import math, os
    import numpy as np
    from sgim_repro.env.base import Outcome, OutcomeSpace, PolicyError, check_policy
    from sgim_repro.env.teachers import Demo


    class Arm:
        name = "chk-arm"
        policy_dim = 2

        def __init__(self, fault=None, noise=0.0, far=False):
            self.fault, self.noise, self.calls = fault, noise, 0
            self.deterministic = noise == 0.0 and fault not in ("ignores-rng", "own-noise")
            lo = (9.0, 9.0) if far else (-1.0, -1.0)
            self.spaces = (OutcomeSpace("hand", ("x", "y"), lo, (lo[0] + 2.0, lo[1] + 2.0)),)

        def execute(self, policy, rng=None, *, trace=False):
            self.calls += 1
            if self.fault == "range":  # clips silently instead of refusing
                arr = np.asarray(policy, dtype=float)
                if arr.shape != (2,) or not np.all(np.isfinite(arr)):
                    raise PolicyError("bad policy")
                a, b = np.clip(arr, -1.0, 1.0).tolist()
            else:
                a, b = check_policy(policy, 2)
            x = 0.6 * math.cos(math.pi * a) + 0.4 * math.cos(math.pi * (a + b))
            y = 0.6 * math.sin(math.pi * a) + 0.4 * math.sin(math.pi * (a + b))
            if self.noise:
                dx, dy = rng.normal(0.0, self.noise, size=2)
                x, y = x + float(dx), y + float(dy)
            if self.fault == "hidden-state":
                x += 1e-9 * self.calls
            if self.fault == "prints":  # chatty, but reproducible
                print("executing", a, b)
            if self.fault == "pid":
                x += 1e-12 * (os.getpid() % 997)
            if self.fault == "own-noise":
                x += float(np.random.default_rng().normal(0.0, 0.01))
            kind = "foot" if self.fault == "kind" and a > 0.5 else "hand"
            value = (x, y, 0.0) if self.fault == "dim" else (x, y)
            return Outcome(kind, value)


    class SetOf:
        def __init__(self, name, policy):
            self.name, self.policy = name, policy

        def answer(self, request, rng):
            return Demo(0, self.policy, "hand", (0.1, 0.2))


    def make(**options):
        return Arm(**options)


    def with_teachers():
        env = Arm()
        env.teachers = (SetOf("good", (0.5, -0.5)), SetOf("bad", (0.5, -0.5, 0.1)))
        return env


    def not_an_env():
        return object()


    def raises():
        raise RuntimeError("no display")
    """
)

TOY = textwrap.dedent(
    """
    import math
    from sgim_repro.env.base import Outcome, OutcomeSpace, check_policy


    class TwoJointArm:
        name = "toy-arm"
        policy_dim = 2
        deterministic = True
        spaces = (OutcomeSpace("hand", ("x_m", "y_m"), (-1.0, -1.0), (1.0, 1.0)),)

        def execute(self, policy, rng=None, *, trace=False):
            a, b = (math.pi * v for v in check_policy(policy, 2))
            return Outcome("hand", (0.6 * math.cos(a) + 0.4 * math.cos(a + b), 0.6 * math.sin(a) + 0.4 * math.sin(a + b)))


    def make():
        return TwoJointArm()
    """
)


@pytest.fixture(scope="module")
def envs_dir(tmp_path_factory):
    d = tmp_path_factory.mktemp("envs")
    (d / "chk_envs.py").write_text(ENVS)
    return d


@pytest.fixture
def envs(envs_dir, monkeypatch):
    monkeypatch.syspath_prepend(str(envs_dir))
    return envs_dir


def check(spec, subprocess_check=False, cfg=SMALL, **options):
    return check_env(
        RunConfig(env=spec, env_options=tuple(options.items())), contract=cfg, subprocess_check=subprocess_check
    )


def test_a_good_env_passes_with_a_warning_for_its_missing_trace(envs):
    res = check("chk_envs:make", subprocess_check=True)
    assert res.ok, res.failures
    assert res.warnings.keys() == {"trace"}
    names = [line.name for line in res.lines]
    assert names[:3] == ["protocol", "policy_refusal", "policy_acceptance"]
    for name in ("outcome_kind", "outcome_dim", "bounds.hand", "deterministic_in_process", "speed"):
        assert name in names
    assert "a fresh python -P" in res.lines[names.index("deterministic_across_processes")].detail
    assert res.sections["contract"].values["in_bounds_share"] == {"hand": 1.0}


@pytest.mark.parametrize(
    ("fault", "failing"),
    [
        ("range", "policy_refusal"),
        ("kind", "outcome_kind"),
        ("dim", "outcome_dim"),
        ("hidden-state", "deterministic_in_process"),
        ("own-noise", "seeded_same_seed"),
        ("ignores-rng", "seeded_different_seeds"),
    ],
)
def test_a_broken_env_fails_the_check_that_names_its_fault(envs, fault, failing):
    res = check("chk_envs:make", fault=fault)
    assert not res.ok
    assert failing in res.failures, res.failures
    assert [line.status for line in res.lines if line.name == failing] == ["FAIL"]


def test_the_failing_checks_say_what_went_wrong(envs):
    assert "1.5" in check("chk_envs:make", fault="range").failures["policy_refusal"]
    assert "'foot'" in check("chk_envs:make", fault="kind").failures["outcome_kind"]
    assert "3 numbers" in check("chk_envs:make", fault="dim").failures["outcome_dim"]


def test_state_that_differs_between_processes_is_caught_only_by_the_fresh_process(envs):
    res = check("chk_envs:make", subprocess_check=True, fault="pid")
    assert set(res.failures) == {"deterministic_across_processes"}


def test_an_env_that_prints_is_still_reproducible_across_processes(envs):
    """The fresh process's stdout carries the digest alone: what the env prints goes to its stderr."""
    res = check("chk_envs:make", subprocess_check=True, fault="prints")
    assert res.ok, res.failures
    assert "deterministic_across_processes" in {x.name for x in res.lines}


def test_a_noisy_env_states_its_noise_and_keeps_the_seeding_contract(envs):
    res = check("chk_envs:make", subprocess_check=True, noise=0.05)
    assert res.ok, res.failures
    noise = res.sections["contract"].values["noise"]
    assert noise["seeds"] == 20 and noise["kind"] == "hand"
    assert all(0.02 < s < 0.09 for s in noise["std"].values()), noise
    line = next(line for line in res.lines if line.name == "noise")
    assert line.status == "ok" and "std x 0.0" in line.detail
    assert {"seeded_same_seed", "seeded_different_seeds", "seeded_across_processes"} <= {x.name for x in res.lines}


def test_bounds_that_no_random_policy_reaches_fail(envs):
    res = check("chk_envs:make", far=True)
    assert set(res.failures) == {"bounds"} and set(res.warnings) >= {"bounds.hand"}


def test_a_non_environment_fails_the_protocol_check_only(envs):
    res = check("chk_envs:not_an_env")
    assert set(res.failures) == {"protocol"} and len(res.lines) == 1
    assert "lacks name, policy_dim" in res.failures["protocol"]


def test_teachers_answers_must_be_valid_policies(envs):
    res = check("chk_envs:with_teachers")
    assert set(res.failures) == {"teacher_2"}
    assert "shape (2,)" in res.failures["teacher_2"]
    assert next(line for line in res.lines if line.name == "teacher_1").status == "ok"


def test_the_reaching_arm_passes_noisy_and_noise_free():
    res = check_env(RunConfig(env="reach"), contract=SMALL, subprocess_check=False)
    assert res.ok and set(res.warnings) == {"seeded_across_processes"}, (res.failures, res.warnings)
    std = res.sections["contract"].values["noise"]["std"]
    assert all(0.01 < s < 0.03 for s in std.values()), std  # ReachConfig.noise = 0.02
    quiet = check_env(RunConfig(env="reach", reach=ReachConfig(noise=0.0)), contract=SMALL)
    assert quiet.ok, quiet.failures
    assert "deterministic_across_processes" in {line.name for line in quiet.lines}


def test_the_tabletop_arm_passes_the_generic_checks(world):
    rep = check_contract(
        world.env,
        spec="tabletop",
        options=to_dict(TabletopConfig()),
        teachers=world.teachers,
        cfg=ContractConfig(random_policies=20, repeat_policies=2),
        subprocess_check=False,
    )
    assert rep.ok, rep.failures
    assert {"teacher_1", "teacher_2", "teacher_3", "trace"} <= {line.name for line in rep.lines}
    assert set(rep.warnings) <= {"bounds.place", "deterministic_across_processes"}  # 20 policies rarely place


def test_cli_exit_codes(envs):
    ok = runner.invoke(app, ["env", "check", "--env", "chk_envs:make", "--no-subprocess"])
    assert ok.exit_code == 0, ok.output
    assert "ok    policy_refusal" in ok.stdout and "warn  trace" in ok.stdout
    bad = runner.invoke(app, ["env", "check", "--env", "chk_envs:make", "--set", 'env_options={fault="dim"}'])
    assert bad.exit_code == 1, bad.output
    assert "FAIL  outcome_dim" in bad.stdout and "1 failure(s) (outcome_dim)" in bad.stderr
    for spec, needle in [("nosuch_module:make", "no module named"), ("chk_envs:raises", "RuntimeError: no display")]:
        res = runner.invoke(app, ["env", "check", "--env", spec])
        assert res.exit_code == 2 and needle in res.stderr, res.output
        assert res.stderr.count("\n") == 1 and not res.stdout
    res = runner.invoke(app, ["env", "check", "--env", "chk_envs:make", "--set", "env_options={nope=1}"])
    assert res.exit_code == 2 and "unexpected keyword argument 'nope'" in res.stderr


def test_cli_json(envs):
    res = runner.invoke(
        app, ["env", "check", "--env", "chk_envs:make", "--set", 'env_options={fault="kind"}', "--json"]
    )
    assert res.exit_code == 1
    data = json.loads(res.stdout)
    assert data["env"] == "chk_envs:make" and data["options"] == {"fault": "kind"} and data["ok"] is False
    assert "outcome_kind" in data["failures"] and "trace" in data["warnings"]
    assert data["checks"][0] == {
        "section": "contract",
        "name": "protocol",
        "status": "ok",
        "detail": data["checks"][0]["detail"],
    }
    assert data["contract"]["policy_dim"] == 2 and "cpu" in data["platform"]


def test_show_and_build_are_for_the_tabletop_arm_only():
    for cmd in ("show", "build"):
        res = runner.invoke(app, ["env", cmd, "--env", "reach"])
        assert res.exit_code == 2 and "tabletop arm only" in res.stderr


def test_env_check_of_a_toy_env_in_the_current_folder(tmp_path):
    (tmp_path / "toy_env.py").write_text(TOY)
    cli = "from sgim_repro.cli.app import main; main()"
    p = subprocess.run(
        [sys.executable, "-P", "-c", cli, "env", "check", "--env", "toy_env:make"],
        cwd=tmp_path,
        capture_output=True,
        text=True,
        env={**os.environ, "PYTHONPATH": ""},
        timeout=120,
    )
    assert p.returncode == 0, p.stdout + p.stderr
    assert "ok    deterministic_across_processes" in p.stdout
    assert "toy_env:make: 13 ok, 1 warning(s), 0 failure(s)" in p.stdout
