"""The Gymnasium adapter: policy encoding, outcome reading, the seeding contract, errors, a run end to end."""

from __future__ import annotations

import importlib
import json
import math
import pickle
import subprocess
import sys

import numpy as np
import pytest

from sgim_repro.env.base import Environment, PolicyError

gym = pytest.importorskip("gymnasium")

from sgim_repro.env import gym_adapter as ga  # noqa: E402

LINE = "SgimReproTestLine-v0"


class Line(gym.Env):
    """A point on a line (or plane): ``x += action`` each step; terminates once ``|x[0]| > stop``.

    Hand-checkable: the final observation is the sum of the actions taken. ``bounded=False`` gives an
    unbounded observation space, ``action_bound=inf`` an unbounded action space. ``noise`` adds
    ``np_random.normal(0, noise)`` to the start (so ``reset(seed)`` decides it).
    """

    def __init__(self, dim=1, stop=math.inf, bounded=True, action_bound=1.0, noise=0.0, max_x=1000.0):
        self.dim, self.stop, self.noise = dim, stop, noise
        self.action_space = gym.spaces.Box(-action_bound, action_bound, (dim,), np.float64)
        b = max_x if bounded else np.inf
        self.observation_space = gym.spaces.Box(-b, b, (dim,), np.float64)

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.x = self.np_random.normal(0.0, self.noise, self.dim) if self.noise else np.zeros(self.dim)
        return self.x.copy(), {}

    def step(self, action):
        self.x = self.x + np.asarray(action, dtype=np.float64)
        return self.x.copy(), float(self.x[0]), bool(abs(self.x[0]) > self.stop), False, {}


@pytest.fixture(scope="module", autouse=True)
def line_env():
    gym.register(id=LINE, entry_point=Line, max_episode_steps=50)
    yield
    gym.registry.pop(LINE)


def line(**kw):
    make_kwargs = kw.pop("make_kwargs", {})
    kw.setdefault("low", (-100.0,) * make_kwargs.get("dim", 1))
    kw.setdefault("high", (100.0,) * make_kwargs.get("dim", 1))
    kw.setdefault("outcome", tuple(range(make_kwargs.get("dim", 1))))
    return ga.GymEnvironment(LINE, make_kwargs=make_kwargs, **kw)


# ----- the protocol and the policy encoding -------------------------------------------------------------
def test_mountain_car_implements_the_protocol():
    env = ga.mountain_car()
    assert isinstance(env, Environment)
    assert env.policy_dim == 5 and env.name == "mountain-car" and env.deterministic is False
    (space,) = env.spaces
    assert space.name == "final" and space.labels == ("position", "velocity")
    assert space.low == pytest.approx((-1.2, -0.07)) and space.high == pytest.approx((0.6, 0.07))
    o = env.execute(np.zeros(5), np.random.default_rng(0))
    assert o.kind == "final" and len(o.value) == 2 and space.contains(o.value)
    assert o.info["steps"] == 200 and isinstance(o.info["reset_seed"], int)
    json.dumps(env.config)  # JSON-able
    assert env.config["id"] == "MountainCarContinuous-v0" and env.config["outcome"] == [0, 1]
    assert env.config["gymnasium"] == gym.__version__


def test_knots_map_to_the_action_bounds_and_interpolate_linearly():
    env = line(knots=3, horizon=5)  # knots at steps 0, 2, 4
    np.testing.assert_array_equal(env.actions(np.array([-1.0, 1.0, 0.0]))[:, 0], [-1.0, 0.0, 1.0, 0.5, 0.0])
    # the final observation is the sum of the actions
    assert env.execute(np.array([-1.0, 1.0, 0.0])).value == (0.5,)
    pend = ga.make(id="Pendulum-v1", knots=1, horizon=4, outcome=(2,))  # torque bounds -2..2, one knot: constant
    np.testing.assert_array_equal(pend.actions(np.array([0.5])), np.full((4, 1), 1.0, dtype=np.float32))
    assert pend.actions(np.array([0.5])).dtype == np.float32  # the action space's dtype


def test_policy_is_knot_major_over_action_dimensions():
    env = line(knots=2, horizon=2, make_kwargs={"dim": 2})
    assert env.policy_dim == 4
    # policy[k * action_dim + d]: knot 0 = (0.1, 0.2), knot 1 = (0.3, 0.4)
    np.testing.assert_allclose(env.actions(np.array([0.1, 0.2, 0.3, 0.4])), [[0.1, 0.2], [0.3, 0.4]])


def test_knot_weights():
    for interp in ga.INTERPOLATIONS:
        w = ga.knot_weights(4, 10, interp)
        assert w.shape == (10, 4)
        np.testing.assert_allclose(w.sum(axis=1), 1.0)
        np.testing.assert_allclose(w[[0, 3, 6, 9]], np.eye(4), atol=1e-12)  # passes through every knot
    assert (ga.knot_weights(4, 10, "linear") >= 0).all()
    np.testing.assert_array_equal(ga.knot_weights(1, 3), np.ones((3, 1)))


def test_cubic_is_clipped_to_the_action_bounds():
    env = line(knots=4, horizon=30, interpolation="cubic")
    a = env.actions(np.array([1.0, 1.0, -1.0, -1.0]))
    assert a.max() == 1.0 and a.min() == -1.0  # the spline overshoots between knots; clipped
    raw = ga.knot_weights(4, 30, "cubic") @ np.array([1.0, 1.0, -1.0, -1.0])
    assert raw.max() > 1.0


def test_an_episode_that_terminates_stops_the_movement():
    env = line(knots=1, horizon=20, make_kwargs={"stop": 2.5})
    o = env.execute(np.array([1.0]))
    assert o.value == (3.0,) and o.info["steps"] == 3 and o.info["terminated"] is True
    assert o.info["return"] == 1.0 + 2.0 + 3.0


def test_outcome_function_and_its_import_path():
    env = ga.pendulum()
    assert env.config["outcome"] == "sgim_repro.env.gym_adapter:pendulum_state"
    o = env.execute(np.zeros(4))
    assert -math.pi <= o.value[0] <= math.pi and env.spaces[0].labels == ("angle", "angular_velocity")
    again = ga.make(
        id="Pendulum-v1",
        knots=4,
        horizon=100,
        outcome="sgim_repro.env.gym_adapter:pendulum_state",
        low=(-4, -8),
        high=(4, 8),
    )
    assert again.execute(np.zeros(4)).value == o.value


def test_the_readme_example():
    env = ga.make(id="Pendulum-v1", knots=3, horizon=50, outcome=(0, 1), low=(-1, -1), high=(1, 1))
    c, s = env.execute(np.zeros(env.policy_dim), np.random.default_rng(0)).value
    assert c * c + s * s == pytest.approx(1.0, abs=1e-6)


def test_pickles_by_config():
    env = ga.mountain_car(deterministic=True)
    back = pickle.loads(pickle.dumps(env))
    assert back.config == env.config and back.name == env.name
    p = np.linspace(-1, 1, 5)
    assert back.execute(p) == env.execute(p)
    back.close()


# ----- the seeding contract -----------------------------------------------------------------------------
def test_deterministic_ignores_the_generator_and_the_order():
    env = ga.mountain_car(deterministic=True)
    p, q = np.array([1.0, -1.0, 1.0, -1.0, 1.0]), np.array([-1.0, 1.0, -1.0, 1.0, 0.0])
    a = env.execute(p, np.random.default_rng(1))
    env.execute(q, np.random.default_rng(2))
    assert env.execute(p, np.random.default_rng(3)) == a and env.execute(p) == a
    assert a.info["reset_seed"] == 0


def test_stochastic_same_seed_equal_different_seed_differ():
    env = ga.mountain_car()
    pols = np.random.default_rng(7).uniform(-1, 1, (5, env.policy_dim))

    def outcomes(seed):
        rng = np.random.default_rng(seed)
        return [env.execute(p, rng).value for p in pols]

    assert outcomes(11) == outcomes(11)
    assert outcomes(11) != outcomes(12)
    # a fresh adapter gives the same outcomes for the same generator state
    other = ga.mountain_car()
    rng = np.random.default_rng(11)
    assert [other.execute(p, rng).value for p in pols] == outcomes(11)
    # without a generator, the fixed seed
    assert env.execute(pols[0]).info["reset_seed"] == 0
    assert env.execute(pols[0]) == ga.mountain_car(deterministic=True).execute(pols[0])


def test_reset_seed_is_one_draw_from_the_generator():
    env = line(make_kwargs={"noise": 1.0}, knots=1, horizon=1)
    rng = np.random.default_rng(5)
    o = env.execute(np.zeros(1), rng)
    assert o.info["reset_seed"] == int(np.random.default_rng(5).integers(2**32))
    start, _ = Line(noise=1.0).reset(seed=o.info["reset_seed"])
    assert o.value == (float(start[0]),)  # the start state is the one reset(seed) gives


def test_same_outcomes_in_a_fresh_process():
    code = (
        "import numpy as np\n"
        "from sgim_repro.env.gym_adapter import mountain_car\n"
        "env, rng = mountain_car(), np.random.default_rng(3)\n"
        "pols = np.random.default_rng(4).uniform(-1, 1, (8, env.policy_dim))\n"
        "print([env.execute(p, rng).value for p in pols])\n"
    )
    out = subprocess.run([sys.executable, "-P", "-c", code], capture_output=True, text=True, check=True, timeout=120)
    env, rng = ga.mountain_car(), np.random.default_rng(3)
    pols = np.random.default_rng(4).uniform(-1, 1, (8, env.policy_dim))
    assert out.stdout.strip() == repr([env.execute(p, rng).value for p in pols])


def test_built_by_import_path_with_options():
    from sgim_repro.env.factory import make_env

    env = make_env(
        "sgim_repro.env.gym_adapter:make",
        {"id": "Pendulum-v1", "knots": 3, "horizon": 50, "outcome": (0, 1), "low": (-1, -1), "high": (1, 1)},
    )
    assert env.policy_dim == 3 and env.config["outcome"] == [0, 1] and env.config["horizon"] == 50
    assert make_env("sgim_repro.env.gym_adapter:mountain_car", {"deterministic": True}).deterministic is True


# ----- errors ----------------------------------------------------------------------------------------
def test_bad_policies():
    env = line(knots=2, horizon=4)
    with pytest.raises(PolicyError, match=r"shape \(2,\)"):
        env.execute(np.zeros(3))
    with pytest.raises(PolicyError, match=r"\[-1, 1\]"):
        env.execute(np.array([0.0, 1.5]))
    with pytest.raises(PolicyError, match="non-finite"):
        env.execute(np.array([0.0, np.nan]))


def test_discrete_action_space_is_refused_by_name():
    with pytest.raises(ValueError, match=r"CartPole-v1 has the action space Discrete\(2\).*continuous \(Box\)"):
        ga.GymEnvironment("CartPole-v1", outcome=(0,), low=(-1,), high=(1,))


def test_unbounded_action_space_is_refused_by_name():
    with pytest.raises(ValueError, match=r"SgimReproTestLine-v0 has the unbounded action space Box\(-inf, inf"):
        line(make_kwargs={"action_bound": math.inf})


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"knots": 0}, r"knots must be an integer >= 1, got 0"),
        ({"knots": 5, "horizon": 4}, r"horizon must be an integer >= knots \(5\), got 4"),
        (
            {"horizon": 51},
            r"horizon 51 exceeds SgimReproTestLine-v0's max_episode_steps \(50\).*max_episode_steps': 51",
        ),
        ({"interpolation": "spline"}, r"interpolation must be one of linear, cubic, got 'spline'"),
        ({"outcome": (0, 3)}, r"outcome indices \[3\] are out of range: .* has 1 values"),
        ({"outcome": ()}, r"at least one observation index"),
        ({"low": (0.0, 0.0)}, r"the outcome has 1 dimensions; low has 2 values, high 1"),
        ({"low": (1.0,), "high": (1.0,)}, r"every high must exceed its low"),
        ({"low": (-math.inf,)}, r"outcome bounds must be finite"),
        ({"seed": -1}, r"seed must be a non-negative integer, got -1"),
    ],
)
def test_construction_errors(kwargs, message):
    kwargs = {"horizon": 10, **kwargs}
    with pytest.raises(ValueError, match=message):
        line(**kwargs)


def test_unbounded_observation_needs_bounds():
    with pytest.raises(ValueError, match=r"observation is unbounded at indices \[0\].*pass low and high"):
        ga.GymEnvironment(LINE, make_kwargs={"bounded": False}, outcome=(0,), horizon=5)
    env = ga.GymEnvironment(LINE, make_kwargs={"bounded": False}, outcome=(0,), low=(-5,), high=(5,), horizon=5)
    assert env.spaces[0].low == (-5.0,)


def test_outcome_function_needs_bounds():
    with pytest.raises(ValueError, match="an outcome function needs its bounds"):
        ga.GymEnvironment("Pendulum-v1", outcome=ga.pendulum_state, horizon=5)


def test_outcome_function_path_must_resolve():
    with pytest.raises(ValueError, match=r"'sgim_repro.env.gym_adapter' has no attribute 'nothing'"):
        ga.make(id="Pendulum-v1", outcome="sgim_repro.env.gym_adapter:nothing", low=(0,), high=(1,))
    with pytest.raises(ValueError, match=r"must read 'module:function', got 'pendulum_state'"):
        ga.make(id="Pendulum-v1", outcome="pendulum_state", low=(0,), high=(1,))


def test_non_finite_outcome_is_refused():
    env = ga.GymEnvironment(LINE, outcome=lambda obs: (math.nan,), low=(0,), high=(1,), knots=1, horizon=2)
    with pytest.raises(ValueError, match=r"outcome read from the final observation is \(nan,\); expected 1 finite"):
        env.execute(np.zeros(env.policy_dim))


def test_make_needs_an_id():
    with pytest.raises(ValueError, match="make needs id="):
        ga.make(knots=3)


def test_lazy_import_names_the_install_line(monkeypatch):
    monkeypatch.setattr(sys.modules["sgim_repro.env"], "gym_adapter", ga)  # restored after the test
    monkeypatch.setitem(sys.modules, "gymnasium", None)  # `import gymnasium` now raises ImportError
    monkeypatch.delitem(sys.modules, "sgim_repro.env.gym_adapter")
    fresh = importlib.import_module("sgim_repro.env.gym_adapter")  # importing the module needs no gymnasium
    with pytest.raises(ImportError, match=r"pip install 'sgim-repro\[gymnasium\]'"):
        fresh.mountain_car()
    with pytest.raises(ImportError, match=r"pip install 'sgim-repro\[gymnasium\]'"):
        fresh.make(id="Pendulum-v1")


# ----- end to end: run, verify, figure 3 ----------------------------------------------------------------
MOUNTAIN_CAR = "sgim_repro.env.gym_adapter:mountain_car"


def test_sagg_riac_on_mountain_car_end_to_end(tmp_path):
    from typer.testing import CliRunner

    from sgim_repro.analysis.run_cache import check_selection, stored_runs
    from sgim_repro.archive.tables import tables
    from sgim_repro.cli.app import app
    from sgim_repro.paper_figures import make

    cli = CliRunner()
    runs = tmp_path / "runs"
    small = ["--set", "world.random_benchmark_policies=300", "--set", "world.benchmark_size=50"]  # a quicker world
    res = cli.invoke(
        app, ["run", "-a", "sagg-riac", "--env", MOUNTAIN_CAR, "--movements", "300", *small, "--out", str(runs), "-q"]
    )
    assert res.exit_code == 0, res.output
    (run_dir,) = runs.glob("sagg-riac-s0-*")  # <algorithm>-s<seed>-<hash8>: not the default config
    assert (run_dir / "events.mcap").stat().st_size > 10_000 and "300 movements" in res.output
    res = cli.invoke(app, ["inspect", str(run_dir), "--json"])
    assert res.exit_code == 0, res.output
    info = json.loads(res.stdout)
    assert info["complete"] and info["events"]["movement"] == 300
    assert info["environment"]["factory"] == MOUNTAIN_CAR  # the adapter's config is archived with the run
    assert json.loads(info["environment"]["config"]) == ga.mountain_car().config
    # verify re-runs the archived config and seed (the env, named again by the user, rebuilt from its import
    # path) and compares bytes
    res = cli.invoke(app, ["verify", str(run_dir), "--env", MOUNTAIN_CAR, "-q"])
    assert res.exit_code == 0 and "identical" in res.output, res.output
    # figure 3 from these runs: `figure 3 --runs` draws the algorithms there (docs/gymnasium.md), sagg-riac alone
    res = cli.invoke(app, ["figure", "3", "--runs", str(runs), "--out", str(tmp_path / "fig"), "-q"])
    assert res.exit_code == 0, res.output
    files = [tmp_path / "fig" / n for n in ("fig3.csv", "fig3a.png", "fig3b.png")]
    assert all(f.stat().st_size > 400 for f in files) and "from 1 stored runs in" in res.stdout, res.output
    # the same table as the functions it calls
    recs = stored_runs(runs)
    check_selection(recs, ["sagg-riac"], runs)
    again = make("3", tables([r.archive for r in recs]), tmp_path / "again")
    assert (tmp_path / "again" / "fig3.csv").read_bytes() == files[0].read_bytes() and len(again) >= 3
    import polars as pl

    table = pl.read_csv(tmp_path / "fig" / "fig3.csv")
    sagg = table.filter(pl.col("algorithm") == "sagg-riac")
    assert set(sagg["kind"]) == {"mean", "final"}
    assert sagg.filter(pl.col("kind") == "mean")["movement"].to_list() == [0, 250, 300]
    final_error = sagg.filter((pl.col("kind") == "mean") & (pl.col("movement") == 300))["mean"][0]
    assert 0.0 < final_error < 1.0  # the learner reached into the benchmark's area
