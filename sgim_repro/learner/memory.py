"""The learner's memory of its own movements and its nearest-neighbour inverse model (spec §2).

Distances are in each subspace's normalised, clipped coordinates and expressed as a fraction of the
diagonal (so they lie in [0, 1]). Teachers' demonstrations are never stored here.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from ..env.base import Outcome, OutcomeSpace
from .nn import IncrementalNN


@dataclass(frozen=True)
class Neighbour:
    """A stored movement found for a goal.

    Attributes:
        index: movement index in memory.
        distance: distance to the goal, fraction of the goal subspace's diagonal (type-aware unless
            ``fallback``, in which case the rest-position distance).
        fallback: no movement of the goal's type was stored: found among all by rest position.
    """

    index: int
    distance: float
    fallback: bool


class Memory:
    """Every movement the learner executed: policy, outcome type, outcome value.

    Args:
        spaces: the environment's outcome subspaces.
        policy_dim: policy dimension.
    """

    def __init__(self, spaces: tuple[OutcomeSpace, ...], policy_dim: int) -> None:
        self.spaces = {s.name: s for s in spaces}
        self.policy_dim = policy_dim
        self._policies = np.empty((1024, policy_dim))
        self._values = np.empty((1024, next(iter(self.spaces.values())).dim))
        self.kinds: list[str] = []
        self._index = {name: IncrementalNN(s.dim) for name, s in self.spaces.items()}
        self._lo = {n: np.asarray(s.low) for n, s in self.spaces.items()}
        self._span = {n: np.asarray(s.high) - np.asarray(s.low) for n, s in self.spaces.items()}

    def __len__(self) -> int:
        return len(self.kinds)

    def count(self, kind: str) -> int:
        """Distinct stored outcomes of type ``kind``."""
        return len(self._index[kind])

    def add(self, policy: np.ndarray, outcome: Outcome) -> int:
        """Store a movement; return its index."""
        i = len(self.kinds)
        if i == len(self._policies):
            self._policies = np.concatenate([self._policies, np.empty_like(self._policies)])
            self._values = np.concatenate([self._values, np.empty_like(self._values)])
        self._policies[i] = policy
        self._values[i] = outcome.value
        self.kinds.append(outcome.kind)
        if outcome.kind in self._index:
            self._index[outcome.kind].add(self.spaces[outcome.kind].normalise(outcome.value), i)
        return i

    def policy(self, i: int) -> np.ndarray:
        """Policy of movement ``i`` (a copy)."""
        return self._policies[i].copy()

    def value(self, i: int) -> tuple[float, ...]:
        """Outcome value of movement ``i``."""
        return tuple(float(v) for v in self._values[i])

    def outcome(self, i: int) -> Outcome:
        """Outcome of movement ``i``."""
        return Outcome(self.kinds[i], self.value(i))

    def nearest(self, space: OutcomeSpace, goal: tuple[float, ...]) -> Neighbour | None:
        """Nearest stored movement of the goal's type; none of that type: nearest of all by rest position.

        Returns None when memory is empty.
        """
        if not self.kinds:
            return None
        g = space.normalise(goal)
        d, i = self._index[space.name].query(g)
        if i >= 0:
            return Neighbour(i, d / space.diagonal, False)
        n = len(self.kinds)
        unit = np.clip((self._values[:n] - self._lo[space.name]) / self._span[space.name], 0.0, 1.0)
        dd = np.sqrt(((unit - np.asarray(g)) ** 2).sum(axis=1))
        j = int(np.argmin(dd))  # argmin returns the lowest index among ties
        return Neighbour(j, float(dd[j]) / space.diagonal, True)

    def inverse_errors(
        self, space: OutcomeSpace, points: np.ndarray, empty: str = "diagonal"
    ) -> tuple[np.ndarray, np.ndarray]:
        """For benchmark points (m, dim) in ``space`` units: the error of the nearest-neighbour inverse model.

        Args:
            space: the benchmark's subspace.
            points: the benchmark points, shape (m, dim), in ``space`` units.
            empty: the rule while no movement of the type is stored (``RunConfig.empty_subspace``):
                ``diagonal``, every point's error is 1 (the whole diagonal); ``rest``, the nearest stored
                movement of any type by rest position, its error the rest-position distance (both types are
                rest positions in the same polar coordinates; normalised and clipped in ``space``).

        Returns:
            errors (m,), fraction of the diagonal, and the movement ids used (-1 where none: nothing of the
            type stored under ``diagonal``, or an empty memory).
        """
        idx = self._index[space.name]
        unit = np.clip((points - self._lo[space.name]) / self._span[space.name], 0.0, 1.0)
        if len(idx) == 0:
            n = len(self.kinds)
            if empty == "diagonal" or n == 0:
                return np.ones(len(points)), np.full(len(points), -1)
            stored = np.clip((self._values[:n] - self._lo[space.name]) / self._span[space.name], 0.0, 1.0)
            dd = np.sqrt(((unit[:, None, :] - stored[None, :, :]) ** 2).sum(axis=2))
            ids = np.argmin(dd, axis=1)  # the lowest index among ties, as nearest()
            return dd[np.arange(len(points)), ids] / math.sqrt(space.dim), ids
        d, ids = idx.query_many(unit)
        return d / math.sqrt(space.dim), ids
