"""SGIM-D (sgim_repro/learner/algorithms/sgim_d.py): its schedule, its rules, and its parameters' place in the record."""

from __future__ import annotations

import dataclasses

from sgim_repro.config import config_hash, to_dict
from sgim_repro.events import Decision, Demonstration, EpisodeCompetence
from sgim_repro.experiment import RunConfig, run
from sgim_repro.learner.algorithms import REGISTRY
from sgim_repro.learner.algorithms.sgim_d import SGIM_D, SgimD, SgimDParams
from sgim_repro.learner.config import LearnerConfig
from sgim_repro.sinks import MemorySink


def test_sgim_d_is_declared_with_its_parameters_serialized_as_sparse_learner_fields():
    assert REGISTRY["sgim-d"] is SGIM_D and SGIM_D.social and not SGIM_D.paper
    names = [f"sgim_d_{f.name}" for f in dataclasses.fields(SgimDParams)]
    assert names == ["sgim_d_every", "sgim_d_teacher", "sgim_d_demo", "sgim_d_imitation"]
    assert not set(names) & set(to_dict(LearnerConfig()))  # sparse: absent at their defaults, so old hashes hold
    assert to_dict(LearnerConfig(sgim_d_every=5))["sgim_d_every"] == 5
    assert config_hash(RunConfig(algorithm="sgim-d")) != config_hash(
        RunConfig(algorithm="sgim-d", learner=LearnerConfig(sgim_d_every=5))
    )
    assert SGIM_D.params_of(LearnerConfig(sgim_d_demo="cycle")) == SgimDParams(demo="cycle")


def test_sgim_d_demonstrates_on_the_teachers_schedule(world):
    cfg = RunConfig(algorithm="sgim-d", movements=600, learner=LearnerConfig(sgim_d_every=4))
    sink = MemorySink()
    run(cfg, 0, sink, world=world)
    demos = sink.of(Demonstration)
    episodes = [d.episode for d in demos]
    assert episodes == [e for e in range(60) if (e + 1) % 4 == 0]  # every 4th episode, none other
    assert [d.teacher for d in demos] == [1 + (e // 4) % 3 for e in episodes]  # the teachers in turn
    assert {d.request for d in demos} == {"teacher"}
    credited = {c.episode: c for c in sink.of(EpisodeCompetence)}
    for d in demos:  # a demonstration episode is credited to the demonstrated outcome
        assert credited[d.episode].goal == d.outcome and credited[d.episode].kind == d.kind
    assert {d.strategy for d in sink.of(Decision)} == {"sgim-d"}
    assert SgimD.demonstration_due(9, 10) and not SgimD.demonstration_due(10, 10)


def test_sgim_d_teacher_and_cycle_rules(world):
    cfg = RunConfig(
        algorithm="sgim-d",
        movements=400,
        learner=LearnerConfig(sgim_d_every=2, sgim_d_teacher=2, sgim_d_demo="cycle", sgim_d_imitation="emulation"),
    )
    sink = MemorySink()
    run(cfg, 0, sink, world=world)
    demos = sink.of(Demonstration)
    assert {d.teacher for d in demos} == {2}
    assert [d.index for d in demos] == [i % len(world.teacher(2).demos) for i in range(len(demos))]
