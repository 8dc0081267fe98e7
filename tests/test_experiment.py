import json

import pytest
from typer.testing import CliRunner

from sgim_repro.archive.reader import read_archive
from sgim_repro.cli.app import app
from sgim_repro.config import ConfigError, load_toml
from sgim_repro.events import (
    Decision,
    Demonstration,
    EpisodeCompetence,
    Evaluation,
    InterestUpdate,
    Movement,
    RegionSplit,
    RunFinished,
    RunStarted,
)
from sgim_repro.experiment import ALGORITHMS, RunConfig, run
from sgim_repro.run_dirs import run_dir_name
from sgim_repro.sinks import MemorySink

TINY = 300


def tiny(algorithm="sgim-acts", **kw):
    return RunConfig(algorithm=algorithm, movements=kw.pop("movements", TINY), **kw)


def events(cfg, seed, world):
    sink = MemorySink()
    run(cfg, seed, sink, world=world)
    return sink


def test_same_seed_same_events_different_seed_different(world):
    a = events(tiny(), 3, world).events
    b = events(tiny(), 3, world).events
    c = events(tiny(), 4, world).events
    assert len(a) == len(b)
    for x, y in zip(a, b, strict=True):
        assert x == y
    assert [e for e in a if isinstance(e, Movement)] != [e for e in c if isinstance(e, Movement)]


@pytest.mark.parametrize("algorithm", list(ALGORITHMS))
def test_every_algorithm_runs_and_uses_only_its_strategies(world, algorithm):
    sink = events(tiny(algorithm, movements=120), 0, world)
    used = {d.strategy for d in sink.of(Decision)}
    assert used <= set(ALGORITHMS[algorithm])
    assert len(sink.of(Movement)) == 120
    assert isinstance(sink.events[0], RunStarted) and isinstance(sink.events[-1], RunFinished)


def test_budget_cuts_the_last_episode_and_evaluations_fall_on_multiples(world):
    cfg = tiny(movements=95, eval_every=25)
    sink = events(cfg, 1, world)
    moves = sink.of(Movement)
    assert [m.index for m in moves] == list(range(95))
    comps = sink.of(EpisodeCompetence)
    assert [c.movements for c in comps] == [10] * 9 + [5]
    evals = sink.of(Evaluation)
    assert [e.movements_after for e in evals] == [0, 25, 50, 75, 95]
    # mid-episode: the evaluation at 25 comes right after movement 24
    i = sink.events.index(evals[1])
    assert isinstance(sink.events[i - 1], Movement) and sink.events[i - 1].index == 24
    assert evals[0].errors == {"throw": 1.0, "place": 1.0}
    fin = sink.events[-1]
    assert fin.final_errors == evals[-1].errors and fin.movements == 95 and fin.episodes == 10


def test_event_order_within_an_episode(world):
    sink = events(tiny(movements=200), 2, world)
    topics = [e.TOPIC for e in sink.events if not isinstance(e, (Evaluation, RunStarted, RunFinished))]
    # decision, [demonstration], 10 movements, competence, interest or split(+interests)
    i = 0
    while i < len(topics):
        assert topics[i] == "decision"
        i += 1
        if topics[i] == "demonstration":
            i += 1
        while topics[i] == "movement":
            i += 1
        assert topics[i] == "episode"
        i += 1
        assert topics[i] in ("interest", "split")
        while i < len(topics) and topics[i] in ("interest", "split"):
            i += 1


def test_social_episodes_are_credited_to_the_demonstrated_outcome(world):
    sink = events(tiny(movements=2000), 0, world)
    decisions = {d.episode: d for d in sink.of(Decision)}
    demos = {d.episode: d for d in sink.of(Demonstration)}
    comps = sink.of(EpisodeCompetence)
    seen = set()
    for c in comps:
        d = decisions[c.episode]
        if d.method in ("mimicry", "emulation"):
            demo = demos[c.episode]
            assert demo.teacher == d.teacher and demo.request == d.method
            assert c.kind == demo.kind and tuple(c.goal) == tuple(demo.outcome)
            if d.method == "mimicry" and d.teacher in (1, 2):
                assert c.competence == 0.0  # the first movement replays the demonstration exactly
            if d.method == "mimicry" and d.teacher == 3:
                assert c.competence < 0.0  # the correspondence problem
            seen.add(d.strategy)
        else:
            assert c.kind == d.kind and tuple(c.goal) == tuple(d.goal)
    assert {"mimicry-1", "mimicry-2", "mimicry-3", "emulation-2"} <= seen


def test_interest_and_split_events_are_consistent(world):
    sink = events(tiny(movements=3000), 0, world)
    splits = sink.of(RegionSplit)
    assert splits, "3000 movements should split some region"
    for s in splits:
        assert s.left_high[s.dim] == s.value == s.right_low[s.dim]
    for u in sink.of(InterestUpdate):
        assert 0.0 <= u.interest <= 1.0


def test_mimicry_asks_the_demo_nearest_the_goal(world):
    sink = events(tiny("mimicry-2", movements=200), 0, world)
    demos = {d.episode: d for d in sink.of(Demonstration)}
    t2 = world.teacher(2)
    for d in sink.of(Decision):
        space = world.env.place_space if d.kind == "place" else world.env.throw_space
        assert demos[d.episode].index == t2.nearest_demo(space, tuple(d.goal)).index


@pytest.mark.parametrize(
    ("kwargs", "needle"),
    [
        ({"algorithm": "sgim"}, "one of random, sagg-riac"),
        ({"movements": 0}, "RunConfig.movements = 0"),
        ({"strategies": ("mimicry-5",)}, "teachers: 1..3"),
        ({"env": "moon"}, "expected tabletop, reach, or an import path"),
    ],
)
def test_bad_run_configs_are_named(world, kwargs, needle):
    with pytest.raises(ConfigError, match=needle):
        cfg = RunConfig(**kwargs)
        run(cfg, 0, MemorySink(), world=world)


def test_reach_env_runs_sagg_riac_and_refuses_teachers():
    from sgim_repro.env.world import reach_world

    w = reach_world()
    cfg = RunConfig(algorithm="sagg-riac", env="reach", movements=400, eval_every=100)
    sink = events(cfg, 0, w)
    evals = sink.of(Evaluation)
    assert [e.movements_after for e in evals] == [0, 100, 200, 300, 400]
    assert evals[-1].errors["hand"] < evals[1].errors["hand"] or evals[-1].errors["hand"] < 0.2
    with pytest.raises(ConfigError, match="no teachers"):
        run(RunConfig(algorithm="mimicry-1", env="reach", movements=10), 0, MemorySink(), world=w)


runner = CliRunner()


def test_cli_run_writes_a_run_dir_and_refuses_to_overwrite(tmp_path):
    args = ["run", "-a", "sagg-riac", "--seeds", "0,2", "--movements", "60", "--out", str(tmp_path), "-q"]
    res = runner.invoke(app, args)
    assert res.exit_code == 0, res.output
    assert "final error" in res.output and "strategies: autonomous 100%" in res.output
    d = tmp_path / run_dir_name(RunConfig(algorithm="sagg-riac", movements=60), 2)
    assert d.name.startswith("sagg-riac-s2-") and len(d.name) == len("sagg-riac-s2-") + 8
    evs = read_archive(d / "events.mcap").events()
    assert isinstance(evs[0], RunStarted) and isinstance(evs[-1], RunFinished)
    assert json.loads((d / "manifest.json").read_text())["complete"] is True
    before = (d / "events.mcap").read_bytes()
    res = runner.invoke(app, args)
    assert res.exit_code == 2 and "--force" in res.output
    assert (d / "events.mcap").read_bytes() == before
    res = runner.invoke(app, [*args, "--force"])
    assert res.exit_code == 0 and (d / "events.mcap").read_bytes() == before  # same seed, same bytes


@pytest.mark.parametrize(
    ("args", "needle"),
    [
        (["run", "-a", "sgim"], "unknown algorithm 'sgim'"),
        (["run", "--seeds", "3-1"], "0-9 or 0,3,5"),
        (["run", "--set", "learner.window=two"], "LearnerConfig.window"),
        (["run", "--set", "nosuch=1"], "unknown field 'nosuch'"),
        (["run", "--movements", "0"], "--movements"),
        (["run", "--config", "/nonexistent.toml"], "does not exist"),
    ],
)
def test_cli_run_bad_input(args, needle, tmp_path):
    res = runner.invoke(app, [*args, "--out", str(tmp_path)])
    assert res.exit_code == 2
    assert needle in res.output


def test_config_show_round_trips(tmp_path):
    res = runner.invoke(app, ["config", "show", "-a", "sagg-riac", "--set", "learner.window=10"])
    assert res.exit_code == 0, res.output
    assert "# Interest window zeta" in res.output and "[ours]" in res.output and "[lineage]" in res.output
    f = tmp_path / "c.toml"
    f.write_text(res.output)
    cfg = load_toml(RunConfig, f)
    assert cfg.algorithm == "sagg-riac" and cfg.learner.window == 10
    res = runner.invoke(app, ["run", "--config", str(f), "--movements", "30", "--out", str(tmp_path), "-q"])
    assert res.exit_code == 0, res.output
    assert (
        tmp_path / run_dir_name(RunConfig(algorithm="sagg-riac", movements=30, learner=cfg.learner), 0) / "events.mcap"
    ).exists()
