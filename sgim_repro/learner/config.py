"""The learner's parameters (spec §2). Tags say which are the paper's, the lineage's or ours.

:class:`LearnerConfig` is :class:`LearnerCore` (the core's parameters, defined here) plus every declared
algorithm's parameters (``sgim_d_every`` ...), defined by their algorithm's declaration in
:mod:`sgim_repro.learner.algorithms` and serialized here, sparse: see that package's docstring for why here.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Literal

from ..config import Config, option, positive
from .algorithms import parameter_fields


def _probability(v: float) -> bool:
    return 0.0 <= v <= 1.0


@dataclass(frozen=True)
class LearnerCore(Config):
    """SGIM-ACTS's three levels: selection, regions and interest, strategies."""

    episode_movements: int = option(10, "Movements per episode (N_ep).", "ours", check=lambda v: v >= 1, expect=">= 1")
    p1: float = option(
        0.7,
        "Mode p1: (region, strategy) by interest, goal uniform in the region.",
        "lineage",
        check=_probability,
        expect="in [0, 1]",
    )
    p2: float = option(
        0.2, "Mode p2: strategy, outcome type and goal uniform.", "lineage", check=_probability, expect="in [0, 1]"
    )
    p3: float = option(
        0.1,
        "Mode p3: (region, strategy) by interest, goal near the region's lowest-competence goal.",
        "lineage",
        check=_probability,
        expect="in [0, 1]",
    )
    p3_noise: float = option(
        0.05,
        "Mode p3's Gaussian goal noise, fraction of the region's width per dimension.",
        "ours",
        check=lambda v: v >= 0,
        expect=">= 0",
    )
    window: int = option(
        20,
        "Interest window zeta: the last episodes of a (region, strategy) whose halves are compared.",
        "ours",
        check=lambda v: v >= 4,
        expect=">= 4",
    )
    max_goals: int = option(
        100, "Split a region holding more than g_max goals.", "lineage", check=lambda v: v >= 2, expect=">= 2"
    )
    cuts_per_dim: int = option(
        20, "Random candidate cuts per dimension when splitting.", "ours", check=lambda v: v >= 1, expect=">= 1"
    )
    min_child_share: float = option(
        0.1,
        "Each child of a split keeps at least this share of the goals.",
        "ours",
        check=lambda v: 0 <= v < 0.5,
        expect="in [0, 0.5)",
    )
    bootstrap_movements: int = option(
        100,
        "Goal-directed exploration explores randomly until this many movements are stored.",
        "lineage",
        check=lambda v: v >= 0,
        expect=">= 0",
    )
    p_rand_min: float = option(
        0.1,
        "Random exploration probability near a good neighbour (p_rand's floor).",
        "ours",
        check=_probability,
        expect="in [0, 1]",
    )
    p_rand_distance: float = option(
        0.1,
        "Neighbour distance (fraction of the diagonal) at which p_rand reaches 1.",
        "ours",
        check=positive,
        expect="> 0",
    )
    es_step: float = option(
        0.05,
        "(1+1)-ES initial Gaussian step, fraction of each parameter's range.",
        "ours",
        check=positive,
        expect="> 0",
    )
    es_up: float = option(
        1.5,
        "(1+1)-ES step factor on success; on failure es_up^(-1/4) (the 1/5 success rule).",
        "ours",
        check=lambda v: v > 1,
        expect="> 1",
    )
    mimicry_noise: float = option(
        0.03,
        "Mimicry: Gaussian noise on the demonstrated policy, fraction of each parameter's range (from the 2nd movement).",
        "ours",
        check=lambda v: v >= 0,
        expect=">= 0",
    )
    min_episodes: int = option(
        4,
        "Interest of a (region, strategy) is 0 (or young_interest) with fewer than this many credited episodes.",
        "ours",
        check=lambda v: v >= 2,
        expect=">= 2",
    )
    young_interest: Literal["zero", "max"] = option(
        "zero",
        "Weight of a (region, strategy) with fewer than min_episodes episodes: zero, or the largest weight of any "
        "pair (optimistic: every pair is tried until its interest can be measured). An ablation of interest lock-in.",
        "ours",
    )
    progress_on: Literal["all", "non_random"] = option(
        "all",
        "Episodes whose competences make interest: all, or only those that did not explore randomly (random "
        "episodes still count towards splits). An ablation of interest that follows noise.",
        "ours",
    )
    progress: Literal["absolute", "signed"] = option(
        "absolute",
        "Interest: abs(newer half - older half) (SAGG-RIAC), or max(newer - older, 0) (only improvement counts).",
        "lineage",
    )
    subspace_weight: Literal["sum", "mean"] = option(
        "sum",
        "Mode p1/p3: pairs drawn by interest over all regions (sum: a subspace split into more regions draws more), "
        "or a subspace first by its mean interest per region, then a pair within it.",
        "ours",
    )
    mimicry_request: Literal["nearest", "random", "near"] = option(
        "nearest",
        "Mimicry asks for the demonstration nearest the chosen goal, a random one, or a random one of the "
        "mimicry_k nearest the goal.",
        "ours",
    )
    mimicry_k: int = option(
        10,
        "Mimicry request 'near': draw among this many demonstrations nearest the goal.",
        "ours",
        check=lambda v: v >= 1,
        expect=">= 1",
    )
    strategy_cost: tuple[tuple[str, float], ...] = option(
        (),
        "Interest of a strategy is divided by its cost (an ablation); pairs (strategy, cost), default cost 1.",
        "ours",
        check=lambda v: all(c > 0 for _, c in v),
        expect="positive costs",
    )

    person_time_cost: float = option(
        0.0,
        "A person's time as a cost (sgim-repro teach, docs/teach.md): a strategy that asks the person costs 1 + this "
        "x the person's mean response time so far, in minutes (times strategy_cost); 0: no cost, as the paper.",
        "ours",
        check=lambda v: v >= 0,
        expect=">= 0",
        sparse=True,
    )

    def __post_init__(self) -> None:
        super().__post_init__()
        from ..config import ConfigError

        total = self.p1 + self.p2 + self.p3
        if abs(total - 1.0) > 1e-9:
            raise ConfigError(f"LearnerConfig.p1 + p2 + p3 = {total}: expected 1")

    def cost(self, strategy: str) -> float:
        """The cost of a strategy (1 unless listed in ``strategy_cost``)."""
        return dict(self.strategy_cost).get(strategy, 1.0)


#: The learner's parameters: the core's (:class:`LearnerCore`), then each declared algorithm's, named
#: ``<algorithm>_<field>`` (:func:`sgim_repro.learner.algorithms.parameter_fields`).
_ALGORITHM_FIELDS = parameter_fields()
_CLASH = sorted({n for n, _, _ in _ALGORITHM_FIELDS} & {f.name for f in dataclasses.fields(LearnerCore)})
if _CLASH:
    raise TypeError(f"algorithm parameters named like the learner's own: {', '.join(_CLASH)}; rename them")
LearnerConfig = dataclasses.make_dataclass(
    "LearnerConfig",
    _ALGORITHM_FIELDS,
    bases=(LearnerCore,),
    frozen=True,
    namespace={"__module__": __name__, "__doc__": LearnerCore.__doc__},
)
