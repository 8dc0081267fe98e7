"""Rows buffered for Rerun's columnar API (``send_columns``): many rows per call, 100-200x faster than one
``log`` per row, and cut where the caller decides, never by a timer."""

from __future__ import annotations

from collections import defaultdict

import numpy as np
import rerun as rr

from .blueprint import TIMELINE


def u8(colours) -> np.ndarray:
    """RGB colours as an (n, 3) uint8 array."""
    return np.asarray(colours, dtype=np.uint8).reshape(-1, 3)


class Rows:
    """Rows of one entity, one archetype and one timeline, to be sent with the columnar API.

    Each row holds any number of instances (points, strips, boxes): ``add(t, **components)`` with one
    list per component, all of the same length (0 clears the entity from ``t`` on).
    """

    def __init__(self, archetype, timeline: str = TIMELINE, duration: bool = False) -> None:
        self.archetype, self.timeline, self.duration = archetype, timeline, duration
        self.times: list = []
        self.lengths: list[int] = []
        self.values: dict[str, list] = defaultdict(list)

    def add(self, t, **components) -> None:
        n = {len(v) for v in components.values()}
        if len(n) != 1:
            raise ValueError(f"components of one row differ in length: { {k: len(v) for k, v in components.items()} }")
        self.times.append(t)
        self.lengths.append(n.pop())
        for k, v in components.items():
            self.values[k].extend(v)

    def extend(self, times, **components) -> None:
        """Rows of one instance each, one per time (each component a list as long as ``times``)."""
        if any(len(v) != len(times) for v in components.values()):
            raise ValueError("every component needs one value per time")
        self.times.extend(times)
        self.lengths.extend([1] * len(times))
        for k, v in components.items():
            self.values[k].extend(v)

    def send(self, rec: rr.RecordingStream, path: str) -> None:
        if not self.times:
            return
        kw = (
            {"duration": np.asarray(self.times, dtype=np.float64)}
            if self.duration
            else {"sequence": np.asarray(self.times, dtype=np.int64)}
        )
        values = {k: as_column(k, v) for k, v in self.values.items()}
        cols = self.archetype.columns(**values).partition(self.lengths)
        rec.send_columns(path, indexes=[rr.TimeColumn(self.timeline, **kw)], columns=cols)
        self.times, self.lengths, self.values = [], [], defaultdict(list)


_VEC2 = ("positions", "centers", "half_sizes")


def as_column(name: str, values: list):
    """One component's values as the array rerun converts fastest (colours uint8 rgb, 2D vectors float32)."""
    if name == "colors":
        return np.asarray(values, dtype=np.uint8).reshape(-1, 3)
    if name in _VEC2:
        return np.asarray(values, dtype=np.float32).reshape(-1, 2)
    return values


def send_static(rec: rr.RecordingStream, path: str, columns) -> None:
    """One static row (``columns`` of one instance batch)."""
    rec.send_columns(path, indexes=[], columns=columns)
