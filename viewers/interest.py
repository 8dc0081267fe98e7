"""The interest of every (region, strategy) pair as a run goes, and the pictures made of it: a heat map
(strategies x current regions), the largest interest of each strategy, and the top pairs.

Pure bookkeeping on event fields (no Rerun): :class:`InterestTable` is fed ``RegionSplit`` and
``InterestUpdate`` values and answers questions about the current regions (the leaves of the tree).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class Leaf:
    """A current region: its id, outcome type and bounds in the subspace's normalised coordinates."""

    id: int
    kind: str
    low: tuple[float, ...]
    high: tuple[float, ...]


class InterestTable:
    """Current regions and the last interest of each (region, strategy) pair.

    Args:
        kinds: the outcome types in display order (one root region each, ids 0, 1, ...).
        dims: the dimension of each outcome type.
        strategies: the run's strategies in display order.
    """

    def __init__(self, kinds: Sequence[str], dims: Sequence[int], strategies: Sequence[str]) -> None:
        self.kinds = tuple(kinds)
        self.strategies = tuple(strategies)
        self.leaves: dict[int, Leaf] = {
            i: Leaf(i, k, (0.0,) * d, (1.0,) * d) for i, (k, d) in enumerate(zip(kinds, dims, strict=True))
        }
        self.values: dict[tuple[int, str], float] = {}
        self.max_seen = 0.0
        self._best: dict[str, float] = {}
        self._stale: set[str] = set()  # strategies whose best may have changed

    def kind_of(self, region: int) -> str:
        """The outcome type of a current region (``"?"`` for an unknown id)."""
        leaf = self.leaves.get(region)
        return leaf.kind if leaf is not None else "?"

    def split(self, parent: int, kind: str, left: Leaf, right: Leaf) -> None:
        """``parent`` is cut into ``left`` and ``right``; its interest values go."""
        self.leaves.pop(parent, None)
        for s in self.strategies:
            self.values.pop((parent, s), None)
        self.leaves[left.id] = left
        self.leaves[right.id] = right
        self._stale.update(self.strategies)

    def update(self, region: int, strategy: str, interest: float) -> None:
        """The interest of one pair changed."""
        if strategy not in self.strategies:
            self.strategies += (strategy,)
        self.values[(region, strategy)] = float(interest)
        self.max_seen = max(self.max_seen, float(interest))
        self._stale.add(strategy)

    def columns(self) -> list[Leaf]:
        """The current regions, grouped by outcome type (in ``kinds`` order), by id within a type."""
        order = {k: i for i, k in enumerate(self.kinds)}
        return sorted(self.leaves.values(), key=lambda leaf: (order.get(leaf.kind, len(order)), leaf.id))

    def matrix(self) -> tuple[list[Leaf], np.ndarray]:
        """(columns, interest of shape (strategies, columns)); 0 for a pair with no value yet."""
        cols = self.columns()
        m = np.zeros((len(self.strategies), len(cols)))
        for j, leaf in enumerate(cols):
            for i, s in enumerate(self.strategies):
                m[i, j] = self.values.get((leaf.id, s), 0.0)
        return cols, m

    def best_by_strategy(self) -> dict[str, float]:
        """Each strategy's largest interest over the current regions (strategies with a value only)."""
        if self._stale:
            for s in self._stale:
                vs = [self.values[(r, s)] for r in self.leaves if (r, s) in self.values]
                if vs:
                    self._best[s] = max(vs)
                else:
                    self._best.pop(s, None)
            self._stale.clear()
        return dict(self._best)

    def best_strategy(self, region: int) -> str | None:
        """The strategy with the largest interest in ``region`` (None while all are 0 or missing)."""
        best, value = None, 0.0
        for s in self.strategies:
            v = self.values.get((region, s), 0.0)
            if v > value:
                best, value = s, v
        return best

    def top(self, k: int = 3) -> list[tuple[Leaf, str, float]]:
        """The ``k`` pairs of current regions with the largest interest, largest first (ties: lower id, then
        strategy order)."""
        rank = {s: i for i, s in enumerate(self.strategies)}
        pairs = [(self.leaves[r], s, v) for (r, s), v in self.values.items() if r in self.leaves and v > 0]
        pairs.sort(key=lambda p: (-p[2], p[0].id, rank[p[1]]))
        return pairs[:k]


def heat_map_layout(cols: Sequence[Leaf]) -> list[int | None]:
    """The image column of each heat-map column: one blank column between outcome types.

    Returns the region id shown in each image column (None for a blank one)."""
    out: list[int | None] = []
    for j, leaf in enumerate(cols):
        if j and leaf.kind != cols[j - 1].kind:
            out.append(None)
        out.append(leaf.id)
    return out


@dataclass(frozen=True)
class HeatMap:
    """The heat map picture: a small RGB image, the scale that stretches it, and text labels.

    Attributes:
        image: shape (len(strategies), columns, 3), uint8: one row per strategy, one column per current
            region, a white column between outcome types.
        scale: (x, y) units per image pixel: the image spans about :data:`PANE` units whatever its size, so
            that the labels (whose size is in screen pixels) fit beside it in a pane of about that many pixels.
        labels: (x, y, text, rgb) of each label, in the stretched units: strategy names left of their row,
            region ids below their column, outcome types above their group, the colour scale and the top
            pairs underneath.
    """

    image: np.ndarray
    scale: tuple[float, float]
    labels: list[tuple[float, float, str, tuple[int, int, int]]]


#: the (width, height) in screen pixels the heat map is laid out for (its pane in a 1600 x 1000 window)
PANE = (380.0, 340.0)
#: room for the strategy names, the height of a label line (both in pane pixels)
_NAMES, _LINE = 90.0, 17.0


def heat_map(table: InterestTable, colour_of, *, top: int = 3) -> HeatMap:
    """Draw ``table`` as a :class:`HeatMap` (``colour_of``: strategy name -> rgb for its label).

    Colours are viridis from 0 to the largest interest of the picture (stated in its first caption line:
    interest rises and falls by orders of magnitude over a run, a fixed scale would leave most pictures
    dark); a pair with no value yet is 0."""
    from .palette import viridis

    cols, m = table.matrix()
    layout = heat_map_layout(cols)
    n, w = max(len(table.strategies), 1), max(len(layout), 1)
    top_value = float(m.max()) if m.size else 0.0
    scale = top_value if top_value > 0 else 1.0
    img = np.full((len(table.strategies), w, 3), 255, dtype=np.uint8)
    filled = [x for x, rid in enumerate(layout) if rid is not None]
    img[:, filled] = viridis(m / scale)
    lines = [f"colour: 0 to {top_value:.4f} (the largest now)"]
    lines += [
        f"top {k}: {leaf.kind} {leaf.id} x {s} = {v:.4f}" for k, (leaf, s, v) in enumerate(table.top(top), start=1)
    ]
    sx = (PANE[0] - _NAMES - 10.0) / w
    rows = id_rows(sx, max((len(str(rid)) for rid in layout if rid is not None), default=1))
    sy = min(2.0 * _LINE, (PANE[1] - _LINE * (3.5 + rows + len(lines))) / n)
    grey = (60, 60, 60)
    labels = [(-_NAMES / 2, (i + 0.5) * sy, s, colour_of(s)) for i, s in enumerate(table.strategies)]
    ids = [(x, rid) for x, rid in enumerate(layout) if rid is not None]
    rows = id_rows(sx, max((len(str(rid)) for _, rid in ids), default=1))
    bottom = n * sy
    labels += [((x + 0.5) * sx, bottom + _LINE * (0.7 + k % rows), str(rid), grey) for k, (x, rid) in enumerate(ids)]
    for kind in table.kinds:
        xs = [x for (x, _), leaf in zip(ids, cols, strict=True) if leaf.kind == kind]
        if xs:
            labels.append(((xs[0] + xs[-1] + 1) / 2 * sx, -_LINE * 0.7, kind, grey))
    below = bottom + _LINE * (rows + 0.6)
    labels.append((-_NAMES / 2, -_LINE * 0.7, "strategy", grey))
    labels.append((w * sx / 2, below, "region (id), grouped by outcome type", grey))
    labels += [(w * sx / 2, below + _LINE * (1.2 + k), line, grey) for k, line in enumerate(lines)]
    return HeatMap(img, (sx, sy), labels)


#: the width of one character of a label, and the padding of its box (pane pixels)
_CHAR, _PAD = 7.5, 8.0


def id_rows(column: float, digits: int) -> int:
    """Rows the region ids are staggered over so that every column is labelled: a label of ``digits`` digits
    needs ``digits * 7.5 + 8`` pixels; ``column`` pixels per column, so ids ``rows`` columns apart share a row."""
    return max(1, math.ceil((digits * _CHAR + _PAD) / max(column, 1e-9)))
