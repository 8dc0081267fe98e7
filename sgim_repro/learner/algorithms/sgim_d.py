"""SGIM-D, the seed paper's earlier algorithm: its declaration, parameters and strategy, in this one file.

Socially Guided Intrinsic Motivation by Demonstration (S. M. Nguyen, A. Baranes and P.-Y. Oudeyer,
"Bootstrapping intrinsically motivated learning with human demonstrations", ICDL 2011) "uses both socially
guided exploration ... and intrinsically motivated exploration" (the seed's introduction): SAGG-RIAC, whose
autonomous episodes are interrupted at a fixed rhythm by a demonstration that the *teacher* chooses, not the
learner's interest, and which the learner imitates. Here:

* every ``every``-th episode (the episode ``e`` with ``(e + 1) % every == 0``) is a demonstration episode; the
  others are SAGG-RIAC's goal-directed exploration towards the learner's own goal;
* the teacher is ``teacher`` (0: the teachers in turn, teacher ``1 + (e // every) % n_teachers``);
* it answers a ``"teacher"`` request by ``demo`` (a random demonstration of its set, or its set in order),
  ignoring the learner's goal;
* the learner imitates by ``imitation``: replays the demonstrated policy and then small variations of it
  (``mimicry``, the lineage's rule), or explores towards the demonstrated outcome (``emulation``);
* a demonstration episode's competence is credited to the demonstrated outcome, as the social strategies of
  SGIM-ACTS do, and the interest tree is SAGG-RIAC's (one strategy, ``sgim-d``).

It is built only through the strategy and teacher protocols, declared as the algorithm ``sgim-d`` (its one
strategy is ``sgim-d`` too); it is not one of the paper's nine and no claim is tested on it. Its parameters
are set as ``learner.sgim_d_<field>`` (``--set learner.sgim_d_every=20``; :mod:`sgim_repro.learner.algorithms` says
why there).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np

from ...config import option
from ...env.base import OutcomeSpace
from ..strategies import EpisodeContext, EpisodeResult, goal_directed, without_demonstration
from .spec import AlgorithmSpec, Look


@dataclass(frozen=True)
class SgimDParams:
    """SGIM-D's parameters (``learner.sgim_d_<name>`` in a run's config)."""

    every: int = option(
        10,
        "SGIM-D: a teacher interrupts the learner with a demonstration every this many episodes (the episode "
        "whose index + 1 is a multiple of it). The fixed rhythm is SGIM-D's (Nguyen, Baranes & Oudeyer 2011); "
        "its value here is ours.",
        "ours",
        check=lambda v: v >= 1,
        expect=">= 1",
    )
    teacher: int = option(
        0,
        "SGIM-D: the teacher who demonstrates: 0 for every teacher in turn, n for teacher n alone (SGIM-D "
        "had one teacher; taking several in turn is ours).",
        "ours",
        check=lambda v: v >= 0,
        expect=">= 0 (0: in turn)",
    )
    demo: Literal["random", "cycle"] = option(
        "random",
        "SGIM-D: the teacher's choice of demonstration: a random one of its set, or its set in order. The "
        "teacher, not the learner's interest, chooses (Nguyen, Baranes & Oudeyer 2011).",
        "lineage",
    )
    imitation: Literal["mimicry", "emulation"] = option(
        "mimicry",
        "SGIM-D: the learner imitates a demonstration by replaying its policy with noise (mimicry_noise) or by "
        "goal-directed exploration towards its outcome (emulation). SGIM-D repeats the demonstrated policy with "
        "small variations (Nguyen, Baranes & Oudeyer 2011).",
        "lineage",
    )


@dataclass(frozen=True)
class SgimD:
    """SAGG-RIAC interrupted by teacher-chosen demonstrations (see the module's docstring)."""

    name: str = "sgim-d"
    method: str = "sgim-d"
    teacher: int | None = None

    @staticmethod
    def demonstration_due(episode: int, every: int) -> bool:
        """Whether ``episode`` (0-based) is a demonstration episode."""
        return (episode + 1) % every == 0

    def run(self, ctx: EpisodeContext, space: OutcomeSpace, goal: tuple[float, ...], n: int) -> EpisodeResult:
        """A demonstration episode every ``every``; otherwise goal-directed exploration of ``goal``."""
        p: SgimDParams = SGIM_D.params_of(ctx.config)
        if not self.demonstration_due(ctx.episode, p.every):
            outs, rnd = goal_directed(ctx, space, goal, n)
            return EpisodeResult(tuple(outs), None, space.name, goal, rnd)
        turn = ctx.episode // p.every
        teacher = p.teacher or 1 + turn % ctx.n_teachers
        demo = ctx.ask(teacher, "teacher", space, goal, rule=p.demo, turn=turn)
        if demo is None:
            return without_demonstration(ctx, space, goal, n)
        demo_space = ctx.memory.spaces[demo.kind]
        if p.imitation == "emulation":
            outs, rnd = goal_directed(ctx, demo_space, demo.outcome, n)
            return EpisodeResult(tuple(outs), demo, demo.kind, demo.outcome, rnd)
        base = np.asarray(demo.policy, dtype=np.float64)
        sigma = ctx.config.mimicry_noise * 2.0
        outs = [ctx.move(base)]
        for _ in range(n - 1):
            outs.append(ctx.move(np.clip(base + sigma * ctx.rng.standard_normal(ctx.policy_dim), -1.0, 1.0)))
        return EpisodeResult(tuple(outs), demo, demo.kind, demo.outcome, False)


SGIM_D = AlgorithmSpec(
    "sgim-d",
    "SGIM-D (Nguyen, Baranes & Oudeyer 2011): SAGG-RIAC with demonstrations scheduled by the teachers",
    social=True,
    strategy=lambda teacher: SgimD(),
    params=SgimDParams,
    looks=(Look("#8c564b", (0, (3, 1, 1, 1, 1, 1)), "h", 4),),
)
#: What this module declares (collected by :mod:`sgim_repro.learner.algorithms`).
SPECS = (SGIM_D,)
