"""The table's geometry in display coordinates: subspace outlines and the bounds of the table views.

Display coordinates are metres on the table with y negated: Rerun's 2D views point y down, the paper's
figures (and the arm's own frame) up.
"""

from __future__ import annotations

import numpy as np


def display(points: np.ndarray) -> np.ndarray:
    """Metres (k, 2) on the table to display coordinates (y negated); a new array."""
    out = np.array(points, dtype=np.float64, copy=True).reshape(-1, 2)
    out[:, 1] = -out[:, 1]
    return out


def outline(space, polar: bool) -> np.ndarray:
    """The border of an outcome subspace on the table, display coordinates, shape (k, 2): an annulus sector
    for polar (angle, distance) subspaces, a rectangle of the first two dimensions otherwise."""
    if polar:
        a0, r0 = space.low
        a1, r1 = space.high
        th = np.linspace(a0, a1, 64)
        pts = np.concatenate(
            [np.c_[r1 * np.cos(th), r1 * np.sin(th)], np.c_[r0 * np.cos(th[::-1]), r0 * np.sin(th[::-1])]]
        )
        pts = np.vstack([pts, pts[:1]])
    else:
        lo, hi = (*space.low, 0.0)[:2], (*space.high, 0.0)[:2]
        (x0, y0), (x1, y1) = lo, hi
        pts = np.array([[x0, y0], [x1, y0], [x1, y1], [x0, y1], [x0, y0]], dtype=np.float64)
    return display(pts)


#: the share of the table's width added on its left for the colour legend
LEGEND_ROOM = 0.3


def _extent(env, margin: float) -> tuple[float, float, float, float]:
    polar = getattr(env, "name", "") == "tabletop"
    pts = np.vstack([outline(s, polar) for s in env.spaces] + [np.zeros((1, 2))])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = margin * float(max(hi - lo))
    return float(lo[0] - pad), float(hi[0] + pad), float(lo[1] - pad), float(hi[1] + pad)


def table_bounds(env, margin: float = 0.05) -> tuple[float, float, float, float]:
    """(x min, x max, y min, y max) of every subspace and the arm's base, display coordinates, plus a margin,
    and :data:`LEGEND_ROOM` of the width on the left for the colour legend (:func:`legend_positions`)."""
    x0, x1, y0, y1 = _extent(env, margin)
    return x0 - LEGEND_ROOM * (x1 - x0), x1, y0, y1


def legend_positions(env, n: int, margin: float = 0.05) -> list[tuple[float, float]]:
    """Where the ``n`` lines of the table's colour legend go: a column in the room :func:`table_bounds` keeps
    on the left, from the top down, a line every 6.5% of the table's height (less for more than 14 lines: they
    fill 95% of it), so that the lines do not overlap in a pane of 270 pixels or more."""
    x0, x1, y0, y1 = _extent(env, margin)
    x = x0 - LEGEND_ROOM * (x1 - x0) / 2
    step = min(0.065, 0.95 / max(n, 1)) * (y1 - y0)
    return [(x, y0 + step * (i + 0.5)) for i in range(n)]


def arm_bounds(env, margin: float = 0.3) -> tuple[float, float, float, float]:
    """Bounds of the animation pane: the smallest subspace (the arm's reach: placing) and the arm's base,
    plus a margin; a throw's ball leaves it, the arm's motion and the release stay readable."""
    polar = getattr(env, "name", "") == "tabletop"
    outlines = [outline(s, polar) for s in env.spaces]
    small = min(outlines, key=lambda o: float(np.ptp(o, axis=0).max()))
    pts = np.vstack([small, np.zeros((1, 2))])
    lo, hi = pts.min(axis=0), pts.max(axis=0)
    pad = margin * float(max(hi - lo))
    return float(lo[0] - pad), float(hi[0] + pad), float(lo[1] - pad), float(hi[1] + pad)
