"""SGIM-D, the seed paper's earlier algorithm, built only through the strategy and teacher protocols.

Socially Guided Intrinsic Motivation by Demonstration (S. M. Nguyen, A. Baranes and P.-Y. Oudeyer,
"Bootstrapping intrinsically motivated learning with human demonstrations", ICDL 2011) "uses both socially
guided exploration ... and intrinsically motivated exploration" (the seed's introduction): SAGG-RIAC, whose
autonomous episodes are interrupted at a fixed rhythm by a demonstration that the *teacher* chooses, not the
learner's interest, and which the learner imitates. Here:

* every ``sgim_d_every``-th episode (the episode ``e`` with ``(e + 1) % sgim_d_every == 0``) is a demonstration
  episode; the others are SAGG-RIAC's goal-directed exploration towards the learner's own goal;
* the teacher is ``sgim_d_teacher`` (0: the teachers in turn, teacher ``1 + (e // every) % n_teachers``);
* it answers a ``"teacher"`` request by ``sgim_d_demo`` (a random demonstration of its set, or its set in
  order), ignoring the learner's goal;
* the learner imitates by ``sgim_d_imitation``: replays the demonstrated policy and then small variations of
  it (``mimicry``, the lineage's rule), or explores towards the demonstrated outcome (``emulation``);
* a demonstration episode's competence is credited to the demonstrated outcome, as the social strategies of
  SGIM-ACTS do, and the interest tree is SAGG-RIAC's (one strategy, ``sgim-d``).

It is registered as the strategy ``sgim-d`` and run as the algorithm ``sgim-d``; it is not one of the
paper's nine and no claim is tested on it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..env.base import OutcomeSpace
from .strategies import EpisodeContext, EpisodeResult, goal_directed, register_strategy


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
        """A demonstration episode every ``sgim_d_every``; otherwise goal-directed exploration of ``goal``."""
        cfg = ctx.config
        if not self.demonstration_due(ctx.episode, cfg.sgim_d_every):
            outs, rnd = goal_directed(ctx, space, goal, n)
            return EpisodeResult(tuple(outs), None, space.name, goal, rnd)
        turn = ctx.episode // cfg.sgim_d_every
        teacher = cfg.sgim_d_teacher or 1 + turn % ctx.n_teachers
        demo = ctx.ask(teacher, "teacher", space, goal, rule=cfg.sgim_d_demo, turn=turn)
        demo_space = ctx.memory.spaces[demo.kind]
        if cfg.sgim_d_imitation == "emulation":
            outs, rnd = goal_directed(ctx, demo_space, demo.outcome, n)
            return EpisodeResult(tuple(outs), demo, demo.kind, demo.outcome, rnd)
        base = np.asarray(demo.policy, dtype=np.float64)
        sigma = cfg.mimicry_noise * 2.0
        outs = [ctx.move(base)]
        for _ in range(n - 1):
            outs.append(ctx.move(np.clip(base + sigma * ctx.rng.standard_normal(ctx.policy_dim), -1.0, 1.0)))
        return EpisodeResult(tuple(outs), demo, demo.kind, demo.outcome, False)


register_strategy(
    "sgim-d",
    lambda t: SgimD(),
    social=True,
    per_teacher=False,
    doc="SGIM-D: SAGG-RIAC with demonstrations the teachers schedule (Nguyen, Baranes & Oudeyer 2011)",
)
