import dataclasses

import pytest

from sgim_repro.config import ConfigError, config_hash, describe, from_dict, to_dict
from sgim_repro.env.reach import ReachConfig
from sgim_repro.env.tabletop import TabletopConfig
from sgim_repro.env.world import WorldConfig


def test_round_trip_and_hash_are_stable():
    cfg = TabletopConfig()
    again = from_dict(TabletopConfig, to_dict(cfg))
    assert again == cfg
    assert config_hash(again) == config_hash(cfg)
    assert config_hash(dataclasses.replace(cfg, friction=0.31)) != config_hash(cfg)


def test_lists_from_toml_become_tuples_and_ints_floats():
    cfg = from_dict(TabletopConfig, {"link_lengths": [1, 0.5, 0.25], "friction": 1})
    assert cfg.link_lengths == (1.0, 0.5, 0.25)
    assert isinstance(cfg.friction, float)


@pytest.mark.parametrize(
    ("cls", "changes", "needle"),
    [
        (TabletopConfig, {"link_masses": (0.0, 1.0, 1.0)}, "TabletopConfig.link_masses"),
        (TabletopConfig, {"ball_mass": float("nan")}, "TabletopConfig.ball_mass"),
        (TabletopConfig, {"physics_hz": 12.5}, "expected int"),
        (TabletopConfig, {"slide": "magic"}, "'closed_form', 'simulated'"),
        (TabletopConfig, {"link_lengths": (0.5, 0.35)}, "TabletopConfig.link_lengths"),
        (WorldConfig, {"world_seed": -1}, "WorldConfig.world_seed"),
        (WorldConfig, {"teacher3_mirror": "yes"}, "expected bool"),
        (ReachConfig, {"n_joints": 0}, "ReachConfig.n_joints"),
    ],
)
def test_bad_values_name_the_field(cls, changes, needle):
    with pytest.raises(ConfigError, match=needle.replace("(", r"\(").replace(")", r"\)")):
        cls(**changes)


def test_unknown_field_is_named_with_the_known_ones():
    with pytest.raises(ConfigError, match=r"unknown field.*frction.*known:.*friction"):
        from_dict(TabletopConfig, {"frction": 0.3}, source="my.toml")


def test_every_field_is_documented_and_tagged():
    for cls in (TabletopConfig, WorldConfig, ReachConfig):
        for row in describe(cls):
            assert row["doc"], f"{cls.__name__}.{row['name']} has no doc"
            assert row["tag"] in ("paper", "lineage", "ours")


def test_reference_pages_are_up_to_date():
    from pathlib import Path

    from sgim_repro.docs import PAGES

    for name, make in PAGES.items():
        page = Path(__file__).parent.parent / "docs" / name
        assert page.read_text() == make() + "\n", f"regenerate: python -m sgim_repro.docs docs/ ({name})"


def test_constrained_fields_change_together():
    from sgim_repro.config import ConfigError, apply_overrides, apply_values
    from sgim_repro.experiment import RunConfig

    cfg = apply_overrides(RunConfig(), ["learner.p1=0.5", "learner.p2=0.4"])
    assert (cfg.learner.p1, cfg.learner.p2, cfg.learner.p3) == (0.5, 0.4, 0.1)
    cfg = apply_values(RunConfig(), {"p1": 0.6, "p2": 0.3, "movements": 5})
    assert (cfg.learner.p1, cfg.movements) == (0.6, 5)
    with pytest.raises(ConfigError, match="p1 \\+ p2 \\+ p3"):
        apply_overrides(RunConfig(), ["learner.p1=0.5"])


def test_suggested_overrides_rebuild_the_config():
    """The --set arguments an error suggests (config.differences + override_text) make the same config."""
    import dataclasses
    import shlex

    from sgim_repro.config import apply_overrides, config_hash, differences, override_text
    from sgim_repro.experiment import RunConfig
    from sgim_repro.learner.config import LearnerConfig

    cfg = RunConfig(
        algorithm="sagg-riac",
        movements=300,
        env="toy_env:make",
        env_options={"l1": 0.7, "name": "a b"},
        learner=LearnerConfig(window=10, strategy_cost=(("autonomous", 2.0),), mimicry_request="near"),
    )
    base = dataclasses.replace(RunConfig(), algorithm="sagg-riac")
    words = shlex.split(" ".join(override_text(k, v) for k, v in differences(cfg, base).items()))
    sets = [w for w in words if w != "--set"]
    assert config_hash(apply_overrides(base, sets)) == config_hash(cfg)
    assert differences(base, base) == {}


def test_values_are_converted_by_their_type_and_errors_name_field_and_source():
    from sgim_repro.config import from_dict
    from sgim_repro.experiment import RunConfig

    assert RunConfig(strategies=["autonomous"]).strategies == ("autonomous",)  # a list: a tuple
    with pytest.raises(ConfigError, match=r"RunConfig\.strategies = \{'autonomous'\}: expected tuple"):
        RunConfig(strategies={"autonomous"})  # a set has no order: refused, never converted
    assert RunConfig(env="toy_env:make", env_options={"b": [1, [2]], "a": 1}).env_options == (
        ("a", 1),
        ("b", (1, (2,))),
    )
    with pytest.raises(ConfigError, match=r"RunConfig\.env_options = \(\('b', nan\),\)"):
        RunConfig(env="toy_env:make", env_options={"b": float("nan")})  # no NaN at any depth (canonical JSON has none)
    assert from_dict(RunConfig, {"learner": {"window": 10}}, "my.toml").learner.window == 10
    for data, needle in (
        ({"learner": {"window": "x"}}, r"LearnerConfig.window = 'x': expected int \(in my.toml\)$"),
        ({"learner": {"windw": 1}}, r"unknown field\(s\) windw in my.toml for LearnerConfig; known: .*window"),
        ({"learner": 3}, r"RunConfig.learner = 3: expected LearnerConfig \(in my.toml\)$"),
        ({"learner": {"p1": 0.5}}, r"p1 \+ p2 \+ p3 = .*: expected 1 \(in my.toml\)$"),
    ):
        with pytest.raises(ConfigError, match=needle):
            from_dict(RunConfig, data, "my.toml")
    with pytest.raises(ConfigError, match=r"RunConfig in my.toml: expected a table of fields, got \[1\]"):
        from_dict(RunConfig, [1], "my.toml")
