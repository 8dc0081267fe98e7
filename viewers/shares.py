"""Summaries of a long run that stay readable at 10,000 movements: the share of each choice per window of
movements (what the paper's Fig. 4 shows), a rolling mean per strategy, and the geometry of the stacked
share bars the viewer draws.

Rerun-free bookkeeping on event fields: the sink feeds it and turns what it returns into rows.
"""

from __future__ import annotations

import math
from collections import deque
from collections.abc import Sequence
from dataclasses import dataclass

#: windows a run's budget is cut into for the share bars (10,000 movements: windows of 250, ~25 episodes)
SHARE_WINDOWS = 40
#: episodes of one strategy in its rolling mean of competence
COMPETENCE_EPISODES = 20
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
    """The mean of the last ``k`` values of each name (a strategy's competence over its last episodes)."""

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


@dataclass(frozen=True)
class Bar:
    """One coloured part of a stacked bar: ``label``'s share of the window, from ``low`` to ``high`` (0..1
    stacked), centred on ``x`` (scene units), ``half_width`` wide each side."""

    label: str
    x: float
    half_width: float
    low: float
    high: float
    text: str


def stacked_bars(window: Window, labels: Sequence[str], budget: int, width: float = CHART_WIDTH) -> list[Bar]:
    """The parts of ``window``'s bar, one per label with a share > 0, stacked in ``labels`` order from 0 up;
    x spans ``[0, width]`` for movements ``[0, budget]`` (labels the order does not know come last, by name)."""
    span = max(budget, window.end, 1)
    x0, x1 = window.start / span * width, window.end / span * width
    order = list(labels) + sorted(set(window.counts) - set(labels))
    out, low = [], 0.0
    for lab in order:
        s = window.share(lab)
        if s <= 0:
            continue
        text = f"{lab}: {100 * s:.0f}% of {window.n} episodes, movements {window.start}-{window.end}"
        out.append(Bar(lab, (x0 + x1) / 2, (x1 - x0) / 2, low, low + s, text))
        low += s
    return out
