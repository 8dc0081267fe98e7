"""One colour and line style per algorithm and per strategy, in every figure; byte-stable output."""

from __future__ import annotations

from sgim_repro.plotting import new_figure, save

__all__ = [
    "ALGORITHM_MARKER",
    "ALGORITHM_STYLE",
    "KIND_COLOUR",
    "STRATEGY_COLOUR",
    "algorithm_style",
    "caption",
    "new_figure",
    "save",
]

ALGORITHM_STYLE: dict[str, tuple[str, str | tuple]] = {
    "random": ("#7f7f7f", ":"),
    "sagg-riac": ("#000000", "--"),
    "mimicry-1": ("#d62728", (0, (7, 2, 1.5, 2))),
    "mimicry-2": ("#1f77b4", (0, (7, 2, 1.5, 2))),
    "mimicry-3": ("#2ca02c", (0, (7, 2, 1.5, 2))),
    "emulation-1": ("#ff9896", "--"),
    "emulation-2": ("#aec7e8", "--"),
    "emulation-3": ("#98df8a", "--"),
    "sgim-acts": ("#9467bd", "-"),
    "sgim-d": ("#8c564b", (0, (3, 1, 1, 1, 1, 1))),
}
#: Colours for the algorithms of other worlds (mimicry-4 ...), given in their canonical order.
_OTHER = ("#bcbd22", "#e377c2", "#17becf", "#c49c94", "#dbdb8d", "#f7b6d2", "#9edae5", "#c5b0d5")
#: Markers (marker, first marked point) for curves that often lie on top of each other: emulation of
#: teachers 2 and 3, who demonstrate the same outcomes, so both stay visible where they coincide.
ALGORITHM_MARKER: dict[str, tuple[str, int]] = {"emulation-2": ("o", 0), "emulation-3": ("x", 2)}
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
KIND_COLOUR = {"throw": "#ff7f0e", "place": "#17becf", "hand": "#8c564b"}


def algorithm_style(name: str) -> tuple[str, str | tuple]:
    """(colour, line style) of an algorithm: the table's, else a stable one from its name (other worlds)."""
    if name in ALGORITHM_STYLE:
        return ALGORITHM_STYLE[name]
    import zlib

    dash = "--" if name.startswith("emulation-") else (0, (7, 2, 1.5, 2)) if name.startswith("mimicry-") else "-"
    return _OTHER[zlib.crc32(name.encode()) % len(_OTHER)], dash


def caption(fig, text: str) -> None:
    """Put ``text`` under the axes, reserving room for it in the constrained layout."""
    fig.get_layout_engine().set(rect=(0.0, 0.045, 1.0, 0.955))
    fig.text(0.01, 0.012, text, fontsize=6.5, va="bottom")
