"""Your own world, teachers and strategies (issue 12): the contracts of docs/extending.md, end to end."""

from __future__ import annotations

import hashlib
import math
import sys
import textwrap
from dataclasses import dataclass

import numpy as np
import pytest

from sgim_repro.config import ConfigError, config_hash, to_dict
from sgim_repro.env.base import Outcome, OutcomeSpace, Request, Teacher, check_policy
from sgim_repro.env.benchmark import random_policy_benchmark
from sgim_repro.env.factory import EnvError, is_env_spec, make_env
from sgim_repro.env.teachers import Demo
from sgim_repro.events import Decision, Demonstration, RunStarted
from sgim_repro.experiment import RunConfig, algorithm_strategies, load_world, run
from sgim_repro.learner.strategies import STRATEGIES, EpisodeResult, make_strategy, register_strategy
from sgim_repro.sinks import MemorySink

# ----- a toy world: a two-joint arm with two teachers that compute their demonstrations ---------------


class ToyArm:
    """A two-joint planar arm (links 0.6 and 0.4 m), joint angles pi * policy; outcome: the hand."""

    name = "toy-arm"
    policy_dim = 2
    deterministic = True

    def __init__(self, teachers: int = 0, own_benchmark: bool = False) -> None:
        self.spaces = (OutcomeSpace("hand", ("x_m", "y_m"), (-1.0, -1.0), (1.0, 1.0)),)
        self.config = {"links": [0.6, 0.4]}
        self.teachers = tuple(ToyTeacher(f"toy-teacher-{i}", offset=0.1 * i) for i in range(1, teachers + 1))
        if own_benchmark:
            self.benchmark = lambda rng, n: {"hand": [tuple(rng.uniform(-0.5, 0.5, 2)) for _ in range(n)]}

    def execute(self, policy, rng=None, *, trace=False):
        a, b = (math.pi * v for v in check_policy(policy, 2))
        return Outcome("hand", (0.6 * math.cos(a) + 0.4 * math.cos(a + b), 0.6 * math.sin(a) + 0.4 * math.sin(a + b)))


@dataclass(frozen=True)
class ToyTeacher:
    """Answers any request with a policy that reaches near the goal (a coarse inverse model) or a random one."""

    name: str
    offset: float

    def answer(self, request: Request, rng: np.random.Generator) -> Demo:
        arm = ToyArm()
        if request.request == "mimicry":
            x, y = request.goal
            pol = (max(-1.0, min(1.0, math.atan2(y, x) / math.pi)), self.offset)
        else:
            pol = tuple(float(v) for v in rng.uniform(-1.0, 1.0, 2))
        o = arm.execute(pol)
        return Demo(request.turn, pol, o.kind, o.value)


def make_toy(teachers: int = 0, own_benchmark: bool = False) -> ToyArm:
    return ToyArm(teachers, own_benchmark)


SPEC = f"{__name__}:make_toy"


@pytest.fixture(autouse=True)
def _importable(monkeypatch):
    """This test module is importable by its name (as a user's module would be)."""
    monkeypatch.setitem(sys.modules, __name__, sys.modules[__name__])


# ----- environments by name or import path -------------------------------------------------------------
def test_env_specs_are_names_or_import_paths():
    assert is_env_spec("tabletop") and is_env_spec("reach") and is_env_spec("a.b_c:make") and is_env_spec("m:C.f")
    for bad in ("moon", "a.b", ":make", "a:", "a:b:c", "a-b:make", 3):
        assert not is_env_spec(bad), bad
    with pytest.raises(ConfigError, match=r"import path PACKAGE\.MODULE:FACTORY"):
        RunConfig(env="toy_env.make")


@pytest.mark.parametrize(
    ("spec", "options", "needle"),
    [
        ("no_such_module_xyz:make", {}, "no module named 'no_such_module_xyz'"),
        (f"{__name__}:nothing", {}, "has no attribute 'nothing'"),
        (f"{__name__}:SPEC", {}, "is not callable"),
        (SPEC, {"legs": 4}, "the factory raised TypeError"),
        (f"{__name__}:ToyTeacher.__doc__", {}, "is not callable"),
        ("math:floor", {}, "the factory raised TypeError"),
        ("builtins:dict", {}, "lacks name, policy_dim, spaces, deterministic, execute"),
    ],
)
def test_bad_environments_are_named(spec, options, needle):
    with pytest.raises(EnvError, match=needle):
        make_env(spec, options)


def test_env_options_reach_the_factory_and_are_sparse():
    base = RunConfig(env=SPEC)
    assert "env_options" not in to_dict(base)  # sparse: absent at its default, so old hashes hold
    cfg = RunConfig(env=SPEC, env_options={"teachers": 2})
    assert to_dict(cfg)["env_options"] == [["teachers", 2]]
    assert config_hash(cfg) != config_hash(base)
    assert len(load_world(cfg).teachers) == 2
    with pytest.raises(ConfigError, match="env_options is for import paths"):
        RunConfig(env="reach", env_options={"n_joints": 3})


def test_a_world_without_teachers_runs_autonomous_algorithms_only():
    world = load_world(RunConfig(env=SPEC))
    assert world.teachers == ()
    fin = run(RunConfig(env=SPEC, algorithm="sagg-riac", movements=200), 0, MemorySink(), world=world)
    assert fin.movements == 200 and set(fin.final_errors) == {"hand"}
    for algo in ("sgim-acts", "mimicry-1", "emulation-1", "sgim-d"):
        with pytest.raises(ConfigError, match="no teachers"):
            run(RunConfig(env=SPEC, algorithm=algo, movements=50), 0, MemorySink(), world=world)


def test_the_default_benchmark_is_spread_over_random_outcomes_and_seeded_by_the_world():
    env = make_toy()
    a = random_policy_benchmark(env, 20, 500, world_seed=0)
    assert a == random_policy_benchmark(env, 20, 500, world_seed=0)
    assert a != random_policy_benchmark(env, 20, 500, world_seed=1)
    pts = np.asarray(a["hand"])
    assert pts.shape == (20, 2) and all(env.spaces[0].contains(p) for p in a["hand"])
    # farthest-point: no two chosen points closer than the 20th choice's distance to the others
    d = np.sqrt(((pts[:, None] - pts[None]) ** 2).sum(-1)) + np.eye(20) * 9
    assert d.min() > 0.1
    own = load_world(RunConfig(env=SPEC, env_options={"own_benchmark": True}))
    assert len(own.benchmark["hand"]) == 100 and own.data_hash != load_world(RunConfig(env=SPEC)).data_hash


def test_teachers_by_protocol_serve_every_social_algorithm():
    cfg = RunConfig(env=SPEC, env_options={"teachers": 2}, movements=300)
    world = load_world(cfg)
    assert all(isinstance(t, Teacher) for t in world.teachers)
    assert algorithm_strategies("sgim-acts", 2) == (
        "autonomous",
        "mimicry-1",
        "mimicry-2",
        "emulation-1",
        "emulation-2",
    )
    sink = MemorySink()
    run(RunConfig(env=SPEC, env_options={"teachers": 2}, movements=300, algorithm="sgim-acts"), 0, sink, world=world)
    assert sink.of(RunStarted)[0].strategies == ("autonomous", "mimicry-1", "mimicry-2", "emulation-1", "emulation-2")
    asked = {d.teacher for d in sink.of(Demonstration)}
    assert asked == {1, 2}
    run(
        RunConfig(env=SPEC, env_options={"teachers": 2}, movements=100, algorithm="mimicry-2"),
        0,
        MemorySink(),
        world=world,
    )
    with pytest.raises(ConfigError, match=r"teachers 1\.\.2"):
        run(RunConfig(env=SPEC, env_options={"teachers": 2}, algorithm="emulation-3"), 0, MemorySink(), world=world)


# ----- strategies by protocol ----------------------------------------------------------------------------
@dataclass(frozen=True)
class Nudge:
    """A toy strategy: the policy of the nearest stored outcome, nudged by a fixed step (or random at first)."""

    name: str = "nudge-the-best"
    method: str = "nudge"
    teacher: int | None = None

    def run(self, ctx, space, goal, n):
        outs = []
        for _ in range(n):
            if len(ctx.memory) == 0:
                p = ctx.rng.uniform(-1, 1, ctx.policy_dim)
            else:
                p = np.clip(ctx.memory.policy(ctx.memory.nearest(space, goal).index) + 0.05, -1, 1)
            outs.append(ctx.move(p))
        return EpisodeResult(tuple(outs), None, space.name, goal, False)


def test_a_registered_strategy_with_a_hyphenated_name_runs_end_to_end():
    register_strategy("nudge-the-best", lambda t: Nudge(), doc="toy", replace=True)
    try:
        with pytest.raises(ValueError, match="already registered"):
            register_strategy("nudge-the-best", lambda t: Nudge())
        cfg = RunConfig(env=SPEC, algorithm="sagg-riac", strategies=("autonomous", "nudge-the-best"), movements=200)
        sink = MemorySink()
        run(cfg, 0, sink)
        assert {d.strategy for d in sink.of(Decision)} == {"autonomous", "nudge-the-best"}
        assert {d.method for d in sink.of(Decision)} == {"autonomous", "nudge"}
    finally:
        del STRATEGIES["nudge-the-best"]


def test_strategy_names_and_teacher_numbers():
    assert make_strategy("mimicry-12", 12).teacher == 12
    register_strategy("ask-2x", lambda t: Nudge(name=f"ask-2x-{t}", teacher=t), social=True)
    try:
        assert make_strategy("ask-2x-2", 3).teacher == 2
        with pytest.raises(ValueError, match="needs a teacher number"):
            make_strategy("ask-2x", 3)
        register_strategy("lonely-social", lambda t: Nudge(), social=True, per_teacher=False)
        with pytest.raises(ValueError, match="asks teachers"):
            make_strategy("lonely-social", 0)
    finally:
        STRATEGIES.pop("ask-2x", None)
        STRATEGIES.pop("lonely-social", None)
    with pytest.raises(ValueError, match="without spaces"):
        register_strategy("two words", lambda t: Nudge())


# ----- the record -------------------------------------------------------------------------------------------
#: sha256 of the archives of two built-in runs as made at commit 9d4f6b7, before environments, teachers and
#: strategies became pluggable (seed 3, 300 movements, eval_every 100): the refactor must not change a byte.
#: These are record schema version 1 archives; written with ``McapSink(schema_version=1)`` they still come out
#: byte for byte (what ``verify`` of an old archive relies on).
GOLDEN = {
    ("tabletop", "sgim-acts"): "4eaae45e27015ecb7c909b2dde605059accb075979354b5373ee11273ceeb0f0",
    ("reach", "sagg-riac"): "a14afec7897019ecf1616e92251d19097e8e2e07f56d26dbe2e3e35f4c7c427b",
}
#: The same runs in schema version 2 (the clock: one movement = 1 ms), as first written by the commit that
#: introduced it (by ``run_to_dir`` then; by ``McapSink(schema_version=2)`` since version 3).
GOLDEN_V2 = {
    ("tabletop", "sgim-acts"): "240834bceec63d3cd9b51d6ecbd6bbec27507a2109bd1ca070348015578bca24",
    ("reach", "sagg-riac"): "ce23428a8ce7c41e47171146bcf30a11d231c374a2aa382cfbfbba1551c8946d",
}
#: The same runs in schema version 3 (float vectors packed), as ``run_to_dir`` first wrote them (by
#: ``McapSink(schema_version=3)`` since version 4).
GOLDEN_V3 = {
    ("tabletop", "sgim-acts"): "22a7bc68dfad5f25f6a2d7b8e21aaa40b809ee555dfee252f30fb65326f48875",
    ("reach", "sagg-riac"): "d5845153533fe9502496d70492190237403b65753634cb7e9f28917112be66d7",
}


#: The same runs in schema version 4 (movement fields renamed, the columnar copy attached), as ``run_to_dir``
#: first wrote them. A change here is a change of the record: it needs a new schema version.
GOLDEN_V4 = {
    ("tabletop", "sgim-acts"): "32931492b1797e9e2c1d6896574fe1575ef34006633b3befaeec26bcc7e8d145",
    ("reach", "sagg-riac"): "079fd058611bbaef93924261365766fe3adea2d2958bbee7162307bfaaae8665",
}


@pytest.mark.parametrize(("version", "golden"), [(1, GOLDEN), (2, GOLDEN_V2), (3, GOLDEN_V3)])
@pytest.mark.parametrize(("env", "algorithm"), list(GOLDEN))
def test_builtin_records_of_an_older_schema_are_byte_identical(tmp_path, env, algorithm, version, golden):
    from sgim_repro.archive.writer import McapSink

    cfg = RunConfig(algorithm=algorithm, env=env, movements=300, eval_every=100)
    sink = McapSink(tmp_path / "old.mcap", schema_version=version)
    run(cfg, 3, sink)
    sink.close()
    assert hashlib.sha256((tmp_path / "old.mcap").read_bytes()).hexdigest() == golden[(env, algorithm)]


@pytest.mark.parametrize(("env", "algorithm"), list(GOLDEN_V4))
def test_builtin_records_in_the_current_schema_are_pinned(tmp_path, env, algorithm):
    from sgim_repro.run_dirs import run_to_dir

    s = run_to_dir(RunConfig(algorithm=algorithm, env=env, movements=300, eval_every=100), 3, tmp_path)
    assert hashlib.sha256((s.path / "events.mcap").read_bytes()).hexdigest() == GOLDEN_V4[(env, algorithm)]


def test_an_import_path_world_is_archived_named_and_verified(tmp_path, monkeypatch):
    from sgim_repro.archive.reader import read_archive
    from sgim_repro.archive.verify import verify
    from sgim_repro.run_dirs import run_to_dir

    mod = tmp_path / "toy_env_for_verify.py"
    mod.write_text(
        textwrap.dedent(
            """
            import math
            from sgim_repro.env.base import Outcome, OutcomeSpace, check_policy

            __version__ = "1.0"

            class Arm:
                name, policy_dim, deterministic = "arm", 2, True
                spaces = (OutcomeSpace("hand", ("x", "y"), (-1.0, -1.0), (1.0, 1.0)),)
                def execute(self, policy, rng=None, *, trace=False):
                    a, b = (math.pi * v for v in check_policy(policy, 2))
                    return Outcome("hand", (0.6 * math.cos(a) + 0.4 * math.cos(a + b), 0.6 * math.sin(a) + 0.4 * math.sin(a + b)))

            def make():
                return Arm()
            """
        )
    )
    monkeypatch.chdir(tmp_path)
    monkeypatch.syspath_prepend(str(tmp_path))
    s = run_to_dir(RunConfig(algorithm="sagg-riac", env="toy_env_for_verify:make", movements=100), 0, tmp_path / "runs")
    arc = read_archive(s.path / "events.mcap")
    env = arc.metadata["environment"]
    assert env["factory"] == "toy_env_for_verify:make" and env["version"] == "1.0"
    assert env["module_sha256"] == hashlib.sha256(mod.read_bytes()).hexdigest()
    assert verify(s.path, env="toy_env_for_verify:make").identical  # the user names the world the archive names
    mod.write_text(mod.read_text().replace('"1.0"', '"1.1"'))  # a new version of the module, same physics
    sys.modules.pop("toy_env_for_verify")
    res = verify(s.path, trust_env=True)
    assert any("module source archived" in c for c in res.causes) and any(
        "version archived '1.0'" in c for c in res.causes
    )
    # the world data hash names the module's code, so the run cache (keyed by it) never serves a stale run
    assert load_world(RunConfig(env="toy_env_for_verify:make")).data_hash != arc.started().world_data_hash


def test_figure_3_draws_sgim_d_when_asked_and_another_world_as_it_is(tmp_path, world):
    from typer.testing import CliRunner

    from sgim_repro.analysis import select_runs
    from sgim_repro.cli.app import app
    from sgim_repro.run_dirs import run_to_dir

    for algo in ("sgim-d", "sagg-riac"):
        run_to_dir(RunConfig(algorithm=algo, movements=60, eval_every=30), 0, tmp_path / "runs", world=world)
    r = CliRunner().invoke(
        app, ["figure", "3", "--runs", str(tmp_path / "runs"), "-a", "sgim-d,sagg-riac", "--out", str(tmp_path / "f")]
    )
    assert r.exit_code == 0, r.output
    csv = (tmp_path / "f" / "fig3.csv").read_text().splitlines()
    assert {line.split(",")[0] for line in csv[1:]} == {"sgim-d", "sagg-riac"}
    r = CliRunner().invoke(app, ["figure", "3", "--runs", str(tmp_path / "runs"), "--out", str(tmp_path / "g")])
    assert r.exit_code == 2 and "missing algorithm" in r.output  # a tabletop figure 3 means the paper's nine
    for algo in ("sagg-riac", "random"):
        run_to_dir(RunConfig(algorithm=algo, env=SPEC, movements=60, eval_every=30), 0, tmp_path / "toy")
    assert {r.algorithm for r in select_runs(runs=tmp_path / "toy").records} == {"sagg-riac", "random"}
