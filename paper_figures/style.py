"""One look per algorithm (colour, line style, marker) and one colour per strategy and kind, in every figure;
byte-stable output. The colours are repeated in ``viewers/palette.py`` (a test pins them equal)."""

from __future__ import annotations

from typing import NamedTuple

from sgim_repro.plotting import new_figure, save

__all__ = [
    "ALGORITHM_MARKER",
    "ALGORITHM_STYLE",
    "KIND_COLOUR",
    "STRATEGY_COLOUR",
    "Look",
    "algorithm_look",
    "algorithm_style",
    "caption",
    "legend_handle",
    "markevery",
    "new_figure",
    "save",
]

#: (colour, line style) of each algorithm: every colour and every dash pattern its own. Patterns are in units of
#: the line width. Mimicry: dash-dot families (one dot, two dots, a long and a short dash); emulation: dashes.
#: Emulation of teachers 2 and 3 (who demonstrate the same outcomes, so the curves coincide) have the same period,
#: emulation-3's double dash falling in emulation-2's gaps: where they coincide, both colours alternate.
ALGORITHM_STYLE: dict[str, tuple[str, str | tuple]] = {
    "random": ("#7f7f7f", (0, (1, 1.6))),
    "sagg-riac": ("#000000", (0, (6, 2.5))),
    "mimicry-1": ("#d62728", (0, (8, 2.5, 1.5, 2.5))),
    "mimicry-2": ("#1f77b4", (0, (8, 2.5, 1.5, 2.5, 1.5, 2.5))),
    "mimicry-3": ("#2ca02c", (0, (8, 2.5, 4, 2.5))),
    "emulation-1": ("#ff9896", (0, (3, 2))),
    "emulation-2": ("#aec7e8", (0, (5, 5))),
    "emulation-3": ("#98df8a", (5, (2, 1, 2, 5))),
    "sgim-acts": ("#9467bd", "-"),
    "sgim-d": ("#8c564b", (0, (3, 1, 1, 1, 1, 1))),
}
#: Colours for the algorithms of other worlds (mimicry-4 ...), given in their canonical order.
_OTHER = ("#bcbd22", "#e377c2", "#17becf", "#c49c94", "#dbdb8d", "#f7b6d2", "#9edae5", "#c5b0d5")
#: (marker, phase) of each algorithm: a marker of its own, drawn on every ``step``-th evaluation from the
#: ``phase % step``-th (:func:`markevery`), so curves that lie on top of each other (emulation-2 and -3) are
#: marked at different points.
ALGORITHM_MARKER: dict[str, tuple[str, int]] = {
    "random": ("v", 0),
    "sagg-riac": ("s", 1),
    "mimicry-1": ("^", 2),
    "mimicry-2": ("<", 3),
    "mimicry-3": (">", 4),
    "emulation-1": ("D", 0),
    "emulation-2": ("o", 1),
    "emulation-3": ("P", 2),
    "sgim-acts": ("*", 3),
    "sgim-d": ("h", 4),
}
_OTHER_MARKERS = ("p", "H", "d", "8", "X", "1", "2", "3")
STRATEGY_COLOUR: dict[str, str] = {
    "autonomous": "#000000",
    "random": "#7f7f7f",
    "mimicry-1": "#d62728",
    "mimicry-2": "#1f77b4",
    "mimicry-3": "#2ca02c",
    "emulation-1": "#ff9896",
    "emulation-2": "#aec7e8",
    "emulation-3": "#98df8a",
    "sgim-d": "#8c564b",
}
#: One colour per kind of outcome, none an algorithm's or a strategy's (``hand``: the toy world of docs/extending.md).
KIND_COLOUR = {"throw": "#ff7f0e", "place": "#17becf", "hand": "#e7ba52"}


def algorithm_style(name: str) -> tuple[str, str | tuple]:
    """(colour, line style) of an algorithm: the table's, else a stable one from its name (other worlds)."""
    if name in ALGORITHM_STYLE:
        return ALGORITHM_STYLE[name]
    import zlib

    dash = "--" if name.startswith("emulation-") else (0, (7, 2, 1.5, 2)) if name.startswith("mimicry-") else "-"
    return _OTHER[zlib.crc32(name.encode()) % len(_OTHER)], dash


class Look(NamedTuple):
    """How an algorithm's curves are drawn."""

    colour: str
    linestyle: str | tuple
    marker: str
    phase: int  # which evaluations carry the marker (:func:`markevery`)
    linewidth: float

    def line(self) -> dict:
        """Keyword arguments of ``Axes.plot`` for this look (without ``markevery``): markers filled with the
        colour and edged in a darker shade of it, so that the light colours' markers stand out too."""
        edge = "#" + "".join(f"{int(self.colour[i : i + 2], 16) * 3 // 5:02x}" for i in (1, 3, 5))
        return {
            "color": self.colour,
            "linestyle": self.linestyle,
            "linewidth": self.linewidth,
            "marker": self.marker,
            "markersize": 9.0 if self.marker == "*" else 6.0,
            "markeredgecolor": edge,
            "markeredgewidth": 0.8,
        }


def algorithm_look(name: str) -> Look:
    """The colour, line style, marker (and its phase) and line width of an algorithm's curves."""
    import zlib

    colour, dash = algorithm_style(name)
    marker, phase = ALGORITHM_MARKER.get(name) or (
        _OTHER_MARKERS[zlib.crc32(name.encode()) % len(_OTHER_MARKERS)],
        zlib.crc32(name.encode()) % 5,
    )
    return Look(colour, dash, marker, phase, 2.6 if name == "sgim-acts" else 1.6)


def markevery(points: int, phase: int) -> tuple[int, int]:
    """``markevery`` for a curve of ``points`` evaluations: about eight markers, every ``step``-th point from
    the ``phase % step``-th (step at least 2, so two phases never mark the same points)."""
    step = max(2, (points - 1) // 8)
    return phase % step, step


def legend_handle(name: str, label: str):
    """The legend handle of an algorithm's curve: its look, with one marker in the middle (the plotted line's
    ``markevery`` would mark the handle's ends, or nothing)."""
    from matplotlib.lines import Line2D

    return Line2D([], [], markevery=[1], label=label, **algorithm_look(name).line())


def caption(fig, text: str) -> None:
    """Put ``text`` under the axes, reserving room for it in the constrained layout."""
    fig.get_layout_engine().set(rect=(0.0, 0.045, 1.0, 0.955))
    fig.text(0.01, 0.012, text, fontsize=6.5, va="bottom")
