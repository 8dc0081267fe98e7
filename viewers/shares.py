"""Summaries of a long run that stay readable at 10,000 movements: the share of each choice per window of
movements (what the paper's Fig. 4 shows), rolling means per strategy (of its competence, of its largest
interest), and the geometry of the stacked share bars the viewer draws.

Rerun-free bookkeeping on event fields: the sink feeds it and turns what it returns into rows.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

#: windows a run's budget is cut into for the share bars (10,000 movements: windows of 250, ~25 episodes)
SHARE_WINDOWS = 40
#: episodes of one strategy in its rolling mean of competence
COMPETENCE_EPISODES = 20
#: values of one strategy's largest interest over the current regions (a new one at each change) in its
#: rolling mean: 20 cuts the raw series' total variation ~7x and its crossings ~5x at 10,000 movements
#: (SGIM-ACTS, seed 0); 40 adds little to that and lags twice as long
INTEREST_VALUES = 20
#: the smallest error drawn on the log10 axis (an error of 0 would be minus infinity)
ERROR_FLOOR = 1e-6
#: width of the share chart in scene units (its height is 1: a share of 100%)
CHART_WIDTH = 2.0


def log10_error(error: float) -> float:
    """``log10(error)``, the error floored at :data:`ERROR_FLOOR` (-6)."""
    return math.log10(max(float(error), ERROR_FLOOR))


def share_window(budget: int, windows: int = SHARE_WINDOWS) -> int:
    """Movements per share window: the budget cut into ``windows`` (at least 1 movement; 100 without a budget)."""
    return max(1, -(-budget // windows)) if budget > 0 else 100


@dataclass(frozen=True)
class Window:
    """The choices made in one window of movements: ``counts[label]`` of the ``n`` episodes that started in
    ``[start, end)``."""

    start: int
    end: int
    counts: dict[str, int]

    @property
    def n(self) -> int:
        return sum(self.counts.values())

    def share(self, label: str) -> float:
        """The share of ``label`` among the window's episodes (0 in an empty window)."""
        return self.counts.get(label, 0) / self.n if self.n else 0.0


class WindowShares:
    """Counts of each label (a strategy, an outcome type) among the episodes starting in each window of
    ``width`` movements.

    :meth:`add` an episode's label at the movement it starts at (non-decreasing); it returns the windows
    closed by it (a window closes when an episode starts at or after its end; windows with no episode are
    returned too, empty). :meth:`finish` closes the last one at the run's end."""

    def __init__(self, width: int) -> None:
        if width < 1:
            raise ValueError(f"a share window must be at least 1 movement, got {width}")
        self.width = width
        self._start = 0
        self._counts: dict[str, int] = {}

    def add(self, movement: int, label: str) -> list[Window]:
        closed = []
        while movement >= self._start + self.width:
            closed.append(Window(self._start, self._start + self.width, self._counts))
            self._start += self.width
            self._counts = {}
        self._counts[label] = self._counts.get(label, 0) + 1
        return closed

    def finish(self, movements: int) -> Window | None:
        """The last window, cut at ``movements`` (None when it holds no episode)."""
        if not self._counts:
            return None
        w = Window(self._start, max(min(movements, self._start + self.width), self._start + 1), self._counts)
        self._counts = {}
        self._start += self.width
        return w


class Rolling:
    """The mean of the last ``k`` values of each name (a strategy's competence over its last episodes, its
    largest interest over its last changes)."""

    def __init__(self, k: int = COMPETENCE_EPISODES) -> None:
        if k < 1:
            raise ValueError(f"a rolling mean needs at least 1 value, got {k}")
        self.k = k
        self._last: dict[str, deque[float]] = {}

    def add(self, name: str, value: float) -> float:
        """Add ``value`` to ``name``'s window and return the window's mean."""
        q = self._last.setdefault(name, deque())
        q.append(float(value))
        if len(q) > self.k:
            q.popleft()
        return math.fsum(q) / len(q)  # fsum: the same mean whatever came before (no drifting running sum)


def share_image(windows: Sequence[Window], labels: Sequence[str], colour_of, columns: int, height: int) -> np.ndarray:
    """The stacked share bars of ``windows`` as an RGB image of shape (height, columns, 3), uint8: column k is
    window k, its pixels from the bottom up coloured by ``labels`` in order (labels the order does not know
    last, by name), each as many rows as its share; a pixel goes to the label whose part of the bar holds the
    pixel's centre. Columns without a window (or an empty one) are white. ``colour_of``: label -> rgb."""
    img = np.full((height, columns, 3), 255, dtype=np.uint8)
    centres = (np.arange(height)[::-1] + 0.5) / height  # row 0 is the top: a share of 100%
    for k, win in enumerate(windows[:columns]):
        if not win.n:
            continue
        order = list(labels) + sorted(set(win.counts) - set(labels))
        edges = np.cumsum([win.counts.get(lab, 0) for lab in order]) / win.n
        part = np.minimum(np.searchsorted(edges, centres, side="right"), len(order) - 1)
        img[:, k] = np.asarray([colour_of(lab) for lab in order], dtype=np.uint8)[part]
    return img
