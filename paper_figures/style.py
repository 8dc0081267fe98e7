"""One look per algorithm (colour, line style, marker) and one colour per strategy and kind, in every figure;
byte-stable output. The looks and colours are the project's one palette, :mod:`sgim_repro.colours` (the
viewer's too), gathered from the algorithms' declarations."""

from __future__ import annotations

from typing import NamedTuple

from sgim_repro.colours import ALGORITHM_LOOK, KIND_COLOUR, STRATEGY_COLOUR
from sgim_repro.plotting import new_figure, save

__all__ = [
    "ALGORITHM_MARKER",
    "ALGORITHM_STYLE",
    "KIND_COLOUR",
    "STRATEGY_COLOUR",
    "Look",
    "algorithm_look",
    "algorithm_style",
    "budget_note",
    "caption",
    "legend_handle",
    "log_axis",
    "markevery",
    "new_figure",
    "save",
]

#: (colour, line style) of each algorithm, from its declaration (:mod:`sgim_repro.learner.algorithms`; the reasons for
#: the patterns are in :mod:`sgim_repro.learner.algorithms.paper`). Patterns are in units of the line width.
ALGORITHM_STYLE: dict[str, tuple[str, str | tuple]] = {a: (lk.colour, lk.linestyle) for a, lk in ALGORITHM_LOOK.items()}
#: Colours for the algorithms of other worlds (mimicry-4 ...), given in their canonical order.
_OTHER = ("#bcbd22", "#e377c2", "#17becf", "#c49c94", "#dbdb8d", "#f7b6d2", "#9edae5", "#c5b0d5")
#: (marker, phase) of each algorithm: a marker of its own, drawn on every ``step``-th evaluation from the
#: ``phase % step``-th (:func:`markevery`), so curves that lie on top of each other (emulation-2 and -3) are
#: marked at different points.
ALGORITHM_MARKER: dict[str, tuple[str, int]] = {a: (lk.marker, lk.phase) for a, lk in ALGORITHM_LOOK.items()}
_OTHER_MARKERS = ("p", "H", "d", "8", "X", "1", "2", "3")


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
    declared = ALGORITHM_LOOK.get(name)
    return Look(colour, dash, marker, phase, declared.linewidth if declared else 1.6)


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


#: Font size (pt) of the captions, legends and subtitles: legible in print at the figures' size.
SMALL = 8.5
#: Average width of a character of the caption's font (DejaVu Sans), in font sizes: a caption line holds the
#: figure's width over this, less a margin.
_CHAR_WIDTH = 0.53


def caption(fig, text: str) -> None:
    """Put ``text`` under the axes, wrapped to the figure's width at :data:`SMALL` points, reserving room for
    its lines in the constrained layout (a narrow figure gets more lines, never a cut sentence)."""
    import textwrap

    width, height = fig.get_size_inches()
    chars = int((width * 72 - 2 * 6) / (SMALL * _CHAR_WIDTH))
    lines = textwrap.wrap(text, chars, break_on_hyphens=False)
    room = (len(lines) * 1.3 * SMALL + 8) / 72 / height  # line spacing 1.3, margins: in figure fractions
    fig.get_layout_engine().set(rect=(0.0, room, 1.0, 1.0 - room))
    fig.text(6 / 72 / width, 4 / 72 / height, "\n".join(lines), fontsize=SMALL, va="bottom", linespacing=1.3)


def log_axis(ax) -> None:
    """A log y axis with labelled ticks at 1, 2 and 5 of every decade (``0.01 0.02 0.05 0.1 ...``), grid at
    each (unlabelled ticks at the other integers): a value can be read off the axis without counting lines."""
    from matplotlib.ticker import FuncFormatter, LogLocator, NullFormatter

    ax.set_yscale("log")
    ax.yaxis.set_major_locator(LogLocator(base=10.0, subs=(1.0, 2.0, 5.0)))
    ax.yaxis.set_major_formatter(FuncFormatter(lambda v, _pos: f"{v:g}"))
    ax.yaxis.set_minor_locator(LogLocator(base=10.0, subs=(3.0, 4.0, 6.0, 7.0, 8.0, 9.0)))
    ax.yaxis.set_minor_formatter(NullFormatter())
    ax.grid(alpha=0.3, which="major")


def budget_note(movements: int, runs: list[int]) -> str:
    """What the figure is drawn from, for the image itself: the protocol (the one whose budget the runs have,
    as ``claims`` reads it; none for another budget), the budget and the runs per curve (n, the seeds)."""
    from sgim_repro.analysis.run_cache import PROTOCOLS

    protocol = next((p for p, v in PROTOCOLS.items() if v["movements"] == movements), None)
    lo, hi = min(runs), max(runs)
    n = f"n = {lo} seed{'s' if lo != 1 else ''}" if lo == hi else f"n = {lo}-{hi} seeds"
    return ", ".join(x for x in (f"{protocol} protocol" if protocol else "", f"{movements:,} movements", n) if x)
