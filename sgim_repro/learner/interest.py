"""Competence progress: interest of a history, and the region tree of SAGG-RIAC (spec §2).

Each region is a box of one outcome subspace's normalised coordinates ``[0, 1]^dim``. It keeps, per
strategy, the time-ordered (goal, competence) of the episodes credited to it. Interest of a
(region, strategy) is the absolute difference of the mean competence of the older and newer halves of
its last ``window`` episodes. A region holding more than ``max_goals`` goals (all strategies) is cut in
two along the dimension and value that best separate the interests.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np


def interest(competences: list[float], window: int, *, min_episodes: int = 4, signed: bool = False) -> float:
    """Competence progress of a time-ordered competence history (oldest first).

    ``|mean(older half) - mean(newer half)|`` over the last ``window`` values (``signed``:
    ``max(mean(newer) - mean(older), 0)``, improvement only); 0 with fewer than ``min_episodes``; with
    ``n < window`` values, the last ``2 floor(n / 2)`` in two equal halves.
    """
    n = len(competences)
    if n < min_episodes or n < 2:
        return 0.0
    m = min(n, window)
    m -= m % 2
    recent = competences[n - m :]
    h = m // 2
    if signed:
        return max(sum(recent[h:]) / h - sum(recent[:h]) / h, 0.0)
    return abs(sum(recent[:h]) / h - sum(recent[h:]) / h)


@dataclass
class Entry:
    """One credited episode: goal (normalised coordinates), competence, episode number, random exploration."""

    goal: tuple[float, ...]
    competence: float
    episode: int
    random: bool = False


@dataclass
class Region:
    """A leaf of the region tree.

    Attributes:
        id: unique, in creation order.
        kind: the outcome subspace.
        low, high: the box, in normalised coordinates.
        history: per strategy, the time-ordered entries credited here.
    """

    id: int
    kind: str
    low: tuple[float, ...]
    high: tuple[float, ...]
    history: dict[str, list[Entry]] = field(default_factory=dict)

    def n_goals(self) -> int:
        """Goals credited here, all strategies."""
        return sum(len(h) for h in self.history.values())

    def contains(self, x: tuple[float, ...]) -> bool:
        """Half-open box membership, closed at the subspace's upper bound 1."""
        return all(lo <= v < hi or (v == hi == 1.0) for v, lo, hi in zip(x, self.low, self.high, strict=True))

    def interest(self, strategy: str, window: int, rule: InterestRule | None = None) -> float:
        """Interest of (this region, strategy) (reads only the last ``window`` entries that count)."""
        return (rule or DEFAULT_RULE).of(self.history.get(strategy, []), window)

    def counted(self, strategy: str, rule: InterestRule | None = None) -> int:
        """Entries of ``strategy`` that count towards its interest."""
        return (rule or DEFAULT_RULE).count(self.history.get(strategy, []))


@dataclass(frozen=True)
class InterestRule:
    """How a history becomes interest (defaults: SAGG-RIAC's absolute progress over every episode).

    Attributes:
        min_episodes: fewer counted entries give interest 0.
        signed: improvement only (``max(newer - older, 0)``) instead of ``|newer - older|``.
        non_random: only entries that did not explore randomly count.
    """

    min_episodes: int = 4
    signed: bool = False
    non_random: bool = False

    def _kept(self, h: list[Entry]) -> list[Entry]:
        return [e for e in h if not e.random] if self.non_random else h

    def of(self, h: list[Entry], window: int) -> float:
        """Interest of a time-ordered history: 0 with fewer than ``min_episodes`` counted entries, else the
        progress over the last ``window`` of them."""
        kept = self._kept(h)
        if len(kept) < self.min_episodes:
            return 0.0
        return interest([e.competence for e in kept[-window:]], window, min_episodes=2, signed=self.signed)

    def count(self, h: list[Entry]) -> int:
        """Entries that count."""
        return len(self._kept(h))


DEFAULT_RULE = InterestRule()


@dataclass(frozen=True)
class Split:
    """A region cut in two: ``parent`` -> (``left``, ``right``) at ``value`` along ``dim``."""

    parent: int
    kind: str
    dim: int
    value: float
    left: int
    right: int
    score: float


class RegionTree:
    """The partition of every outcome subspace into regions (shared by all strategies).

    Args:
        kinds: subspace names and dimensions.
        strategies: strategy names (histories are kept per strategy).
        window: interest window (zeta).
        max_goals: split a region holding more than this many goals (g_max).
        cuts_per_dim: random candidate cuts per dimension.
        min_child_share: each child keeps at least this share of the goals.
        rule: how a history becomes interest (for splits and weights).
    """

    def __init__(
        self,
        kinds: dict[str, int],
        strategies: tuple[str, ...],
        *,
        window: int,
        max_goals: int,
        cuts_per_dim: int,
        min_child_share: float,
        rule: InterestRule | None = None,
    ) -> None:
        self.rule = rule or DEFAULT_RULE
        self.strategies = strategies
        self.window = window
        self.max_goals = max_goals
        self.cuts_per_dim = cuts_per_dim
        self.min_child_share = min_child_share
        self.leaves: list[Region] = []
        self._next = 0
        self._roots: dict[str, int] = {}
        self._inner: dict[int, tuple[int, float, int, int]] = {}  # id -> (dim, value, left, right)
        self._leaf_by_id: dict[int, Region] = {}
        for kind, dim in kinds.items():
            r = self._new(kind, (0.0,) * dim, (1.0,) * dim)
            self._roots[kind] = r.id
            self.leaves.append(r)

    def _new(self, kind: str, low: tuple[float, ...], high: tuple[float, ...]) -> Region:
        r = Region(self._next, kind, low, high, {s: [] for s in self.strategies})
        self._leaf_by_id[r.id] = r
        self._next += 1
        return r

    def leaf(self, kind: str, x: tuple[float, ...]) -> Region:
        """The leaf of subspace ``kind`` containing normalised point ``x`` (clipped to [0, 1])."""
        node = self._roots[kind]
        while node in self._inner:
            dim, value, left, right = self._inner[node]
            node = left if min(1.0, max(0.0, x[dim])) < value else right
        return self._leaf_by_id[node]

    def by_id(self, rid: int) -> Region:
        """The leaf with id ``rid``."""
        r = self._leaf_by_id.get(rid)
        if r is None:
            raise KeyError(f"no leaf region {rid}")
        return r

    def record(
        self,
        kind: str,
        goal: tuple[float, ...],
        strategy: str,
        competence: float,
        episode: int,
        *,
        random: bool = False,
    ) -> Region:
        """Credit an episode to the leaf containing ``goal`` (normalised, clipped to [0, 1]); return that leaf."""
        g = tuple(min(1.0, max(0.0, v)) for v in goal)
        r = self.leaf(kind, g)
        r.history[strategy].append(Entry(g, competence, episode, random))
        return r

    def split_if_full(self, r: Region, rng: np.random.Generator) -> Split | None:
        """Split ``r`` if it holds more than ``max_goals`` goals (see :meth:`split`); the split made, if any."""
        return self.split(r, rng) if r.n_goals() > self.max_goals else None

    def split(self, r: Region, rng: np.random.Generator) -> Split | None:
        """Cut ``r`` at the best of ``cuts_per_dim`` random values per dimension (None if no cut is valid).

        Score of a cut: ``card(left) * card(right) * sum_s |interest_s(left) - interest_s(right)|``; each
        child must keep at least ``min_child_share`` of the goals. Candidates are drawn uniformly
        between the smallest and largest goal coordinate; ties keep the first candidate.
        """
        entries = [(s, e) for s in self.strategies for e in r.history[s]]
        n = len(entries)
        best: tuple[float, int, float] | None = None
        for dim in range(len(r.low)):
            coords = [e.goal[dim] for _, e in entries]
            lo, hi = min(coords), max(coords)
            cuts = rng.uniform(lo, hi, size=self.cuts_per_dim) if hi > lo else []
            for c in cuts:
                c = float(c)
                n_left = sum(1 for v in coords if v < c)
                n_right = n - n_left
                if min(n_left, n_right) < self.min_child_share * n:
                    continue
                score = float(n_left * n_right) * self._interest_gap(r, dim, c)
                if best is None or score > best[0]:
                    best = (score, dim, c)
        if best is None:
            return None
        score, dim, c = best
        left_high = tuple(c if d == dim else v for d, v in enumerate(r.high))
        right_low = tuple(c if d == dim else v for d, v in enumerate(r.low))
        left, right = self._new(r.kind, r.low, left_high), self._new(r.kind, right_low, r.high)
        for s in self.strategies:
            for e in r.history[s]:
                (left if e.goal[dim] < c else right).history[s].append(e)
        i = self.leaves.index(r)
        self.leaves[i : i + 1] = [left, right]
        self._inner[r.id] = (dim, c, left.id, right.id)
        del self._leaf_by_id[r.id]
        return Split(r.id, r.kind, dim, c, left.id, right.id, score)

    def _interest_gap(self, r: Region, dim: int, c: float) -> float:
        gap = 0.0
        for s in self.strategies:
            left = [e for e in r.history[s] if e.goal[dim] < c]
            right = [e for e in r.history[s] if e.goal[dim] >= c]
            gap += abs(self.rule.of(left, self.window) - self.rule.of(right, self.window))
        return gap
