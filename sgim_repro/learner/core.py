"""The meta level: choose (mode, region, strategy, goal) by competence progress, and learn from episodes."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..env.base import OutcomeSpace
from .config import LearnerConfig
from .interest import InterestRule, Region, RegionTree, Split


@dataclass(frozen=True)
class Choice:
    """A decision of the meta level.

    Attributes:
        mode: ``p1``, ``p2`` or ``p3``.
        region: the region chosen (p1, p3) or containing the goal (p2).
        strategy: index into the learner's strategies.
        kind: outcome type chosen.
        goal: the goal, in the subspace's units.
    """

    mode: str
    region: int
    strategy: int
    kind: str
    goal: tuple[float, ...]


class MetaLevel:
    """Interest-driven choice of goals and strategies over a shared region tree.

    Args:
        config: learner parameters.
        spaces: the outcome subspaces.
        strategies: strategy names, in a fixed order.
    """

    def __init__(self, config: LearnerConfig, spaces: tuple[OutcomeSpace, ...], strategies: tuple[str, ...]) -> None:
        self.config = config
        self.spaces = {s.name: s for s in spaces}
        self.kinds = tuple(s.name for s in spaces)
        self.strategies = strategies
        self.costs = [config.cost(s) for s in strategies]
        self.rule = InterestRule(
            min_episodes=config.min_episodes,
            signed=config.progress == "signed",
            non_random=config.progress_on == "non_random",
        )
        self.tree = RegionTree(
            {s.name: s.dim for s in spaces},
            strategies,
            window=config.window,
            max_goals=config.max_goals,
            cuts_per_dim=config.cuts_per_dim,
            min_child_share=config.min_child_share,
            rule=self.rule,
        )
        self.refresh_weights()

    # ----- interest weights, kept up to date incrementally -------------------------------------------
    def interest(self, r: Region, strategy: str) -> float:
        """Interest of (region, strategy) under this learner's rule (before any cost)."""
        return r.interest(strategy, self.config.window, self.rule)

    def _weight(self, r: Region, si: int) -> float:
        return self.interest(r, self.strategies[si]) / self.costs[si]

    def _young(self, r: Region, si: int) -> bool:
        return r.counted(self.strategies[si], self.rule) < self.config.min_episodes

    def refresh_weights(self) -> None:
        """Recompute every pair's weight (after a split, or after editing histories by hand)."""
        self._pairs = [(r, si) for r in self.tree.leaves for si in range(len(self.strategies))]
        self._pos = {(r.id, si): i for i, (r, si) in enumerate(self._pairs)}
        self._w = np.asarray([self._weight(r, si) for r, si in self._pairs], dtype=np.float64)
        self._yng = np.asarray([self._young(r, si) for r, si in self._pairs], dtype=bool)
        self._kind = np.asarray([self.kinds.index(r.kind) for r, _ in self._pairs], dtype=np.int64)

    def _update(self, region: Region, si: int) -> None:
        i = self._pos[(region.id, si)]
        self._w[i] = self._weight(region, si)
        self._yng[i] = self._young(region, si)

    # ----- choice --------------------------------------------------------------------------------
    def pair_weights(self) -> tuple[list[tuple[Region, int]], np.ndarray]:
        """All (leaf, strategy index) pairs, in leaf order, and their selection weights.

        The weight is interest / cost; with ``young_interest = "max"``, a pair with fewer than
        ``min_episodes`` counted episodes weighs as much as the heaviest pair.
        """
        if self.config.young_interest == "max" and self._yng.any():
            w = self._w.copy()
            w[self._yng] = float(w.max()) if w.max() > 0.0 else 1.0
            return self._pairs, w
        return self._pairs, self._w

    @staticmethod
    def _draw(w: np.ndarray, rng: np.random.Generator) -> int:
        cum = np.cumsum(w)
        total = float(cum[-1])
        if total > 0.0:
            return min(int(np.searchsorted(cum, rng.random() * total, side="right")), len(w) - 1)
        return int(rng.integers(len(w)))

    def _pick_pair(self, rng: np.random.Generator) -> tuple[Region, int]:
        pairs, w = self.pair_weights()
        if self.config.subspace_weight == "sum":
            return pairs[self._draw(w, rng)]
        # "mean": a subspace by its mean weight per region, then a pair within it
        n_regions = np.bincount([self.kinds.index(r.kind) for r in self.tree.leaves], minlength=len(self.kinds))
        per_kind = np.bincount(self._kind, weights=w, minlength=len(self.kinds)) / np.maximum(n_regions, 1)
        k = self._draw(per_kind, rng)
        idx = np.flatnonzero(self._kind == k)
        return pairs[int(idx[self._draw(w[idx], rng)])]

    def choose(self, rng: np.random.Generator) -> Choice:
        """Draw a mode, then (region, strategy, goal) as spec §2 says."""
        cfg = self.config
        u = rng.random()
        if u < cfg.p1:
            r, si = self._pick_pair(rng)
            unit = tuple(float(x) for x in rng.uniform(r.low, r.high))
            mode = "p1"
        elif u < cfg.p1 + cfg.p2:
            si = int(rng.integers(len(self.strategies)))
            kind = self.kinds[int(rng.integers(len(self.kinds)))]
            dim = self.spaces[kind].dim
            unit = tuple(float(x) for x in rng.uniform(0.0, 1.0, dim))
            r = self.tree.leaf(kind, unit)
            mode = "p2"
        else:
            r, si = self._pick_pair(rng)
            unit = self._p3_goal(r, self.strategies[si], rng)
            mode = "p3"
        space = self.spaces[r.kind]
        return Choice(mode, r.id, si, r.kind, space.denormalise(unit))

    def _p3_goal(self, r: Region, strategy: str, rng: np.random.Generator) -> tuple[float, ...]:
        hist = r.history[strategy]
        if not hist:
            return tuple(float(x) for x in rng.uniform(r.low, r.high))
        worst = min(hist, key=lambda e: e.competence)  # the first of equal competences
        width = np.asarray(r.high) - np.asarray(r.low)
        g = np.asarray(worst.goal) + rng.normal(0.0, 1.0, len(width)) * self.config.p3_noise * width
        return tuple(float(x) for x in np.clip(g, r.low, r.high))

    # ----- learning ------------------------------------------------------------------------------
    def credit(
        self,
        kind: str,
        goal: tuple[float, ...],
        strategy: int,
        comp: float,
        episode: int,
        *,
        random: bool = False,
    ) -> Region:
        """Record an episode's competence in the leaf containing ``goal`` (subspace units); ``random``: the
        episode explored randomly. Returns that leaf."""
        unit = self.spaces[kind].normalise(goal)
        region = self.tree.record(kind, unit, self.strategies[strategy], comp, episode, random=random)
        self._update(region, strategy)
        return region

    def split_if_full(self, region: Region, rng: np.random.Generator) -> Split | None:
        """Cut ``region`` in two if it holds more than ``max_goals`` goals; the split made, if any."""
        split = self.tree.split_if_full(region, rng)
        if split is not None:
            self.refresh_weights()
        return split
