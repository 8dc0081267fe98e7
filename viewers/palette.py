"""The viewer's colours: the paper figures' colour for every strategy, algorithm and outcome type, a
distinct fallback for any other name, and a sequential colour map for the interest heat map.

The strategy, algorithm, outcome-type and teacher colours are the project's one palette,
:mod:`sgim_repro.colours`, which the paper figures read too (the viewer does not import ``paper_figures``: that
would import polars and every figure into a live run). The time-series and scene views that use them have a white background, as the figures do,
so that the paper's black (autonomous exploration, SAGG-RIAC) stays visible.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from sgim_repro import colours

RGB = tuple[int, int, int]

#: The project's palette (:mod:`sgim_repro.colours`, the figures' too): strategies, algorithms, teachers.
STRATEGY_HEX: dict[str, str] = dict(colours.STRATEGY_COLOUR)
ALGORITHM_HEX: dict[str, str] = dict(colours.ALGORITHM_COLOUR)
#: The outcome types' colours, plus the mean of the outcome types (black, drawn thicker).
KIND_HEX: dict[str, str] = {**colours.KIND_COLOUR, "mean": "#000000"}
#: Teacher ``n`` (1-based) has the colour of mimicry of teacher ``n``.
TEACHER_HEX: dict[int, str] = dict(colours.TEACHER_COLOUR)

#: For names none of the tables above knows (a new strategy, outcome type or algorithm): the tab20
#: colours the tables do not use, dark ones first, taken in order of first request per table.
FALLBACK_HEX: tuple[str, ...] = (
    "#8c564b",
    "#e377c2",
    "#bcbd22",
    "#17becf",
    "#ff7f0e",
    "#9467bd",
    "#c49c94",
    "#f7b6d2",
    "#dbdb8d",
    "#9edae5",
    "#ffbb78",
    "#c5b0d5",
    "#c7c7c7",
)
#: viridis at 0, 1/8, ..., 1 (matplotlib's values): perceptually uniform, readable in grey.
VIRIDIS_HEX: tuple[str, ...] = (
    "#440154",
    "#472d7b",
    "#3b528b",
    "#2c728e",
    "#21918c",
    "#28ae80",
    "#5ec962",
    "#addc30",
    "#fde725",
)

GREY: RGB = (150, 150, 150)
BLACK: RGB = (0, 0, 0)
WHITE: RGB = (255, 255, 255)


def rgb(hex_colour: str) -> RGB:
    """``"#rrggbb"`` as an (r, g, b) tuple of 0-255 integers."""
    h = hex_colour.lstrip("#")
    return int(h[0:2], 16), int(h[2:4], 16), int(h[4:6], 16)


class Palette:
    """A colour for each name of one kind (strategies, outcome types, algorithms), stable within a view.

    Known names get the paper's colour; unknown ones the next unused fallback colour, so two unknown
    names never share one (up to 13 of them), and the same sequence of requests gives the same colours.
    """

    def __init__(self, known: dict[str, str]) -> None:
        self.known = known
        self._extra: dict[str, str] = {}
        self._rgb: dict[str, RGB] = {}

    def __call__(self, name: str) -> RGB:
        c = self._rgb.get(name)
        if c is not None:
            return c
        if name not in self.known and name not in self._extra:
            used = set(self.known.values()) | set(self._extra.values())
            free = [c for c in FALLBACK_HEX if c not in used]
            self._extra[name] = free[0] if free else FALLBACK_HEX[len(self._extra) % len(FALLBACK_HEX)]
        c = self._rgb[name] = rgb(self.known.get(name) or self._extra[name])
        return c


def run_colours(algorithms: Sequence[str]) -> list[RGB]:
    """One colour per compared run: its algorithm's colour for the first run of each algorithm; later runs
    of the same algorithm (and unknown algorithms) get fallback colours no run uses."""
    own = [rgb(ALGORITHM_HEX[a]) if a in ALGORITHM_HEX else None for a in algorithms]
    out: list[RGB] = []
    for c in own:
        if c is None or c in out:
            taken = set(out) | {o for o in own if o is not None}
            c = next(
                (rgb(h) for h in FALLBACK_HEX if rgb(h) not in taken), rgb(FALLBACK_HEX[len(out) % len(FALLBACK_HEX)])
            )
        out.append(c)
    return out


def viridis(values: np.ndarray) -> np.ndarray:
    """Values in [0, 1] (any shape; clipped) as RGB colours, shape ``values.shape + (3,)``, uint8."""
    anchors = _VIRIDIS
    x = np.clip(np.asarray(values, dtype=np.float64), 0.0, 1.0) * (len(anchors) - 1)
    i = np.minimum(x.astype(np.int64), len(anchors) - 2)
    f = (x - i)[..., None]
    return np.rint(anchors[i] * (1.0 - f) + anchors[i + 1] * f).astype(np.uint8)


_VIRIDIS = np.asarray([rgb(h) for h in VIRIDIS_HEX], dtype=np.float64)
