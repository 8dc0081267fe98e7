"""One colour and line style per algorithm and per strategy, in every figure; byte-stable output."""

from __future__ import annotations

from sgim_repro.plotting import new_figure, save

__all__ = ["ALGORITHM_MARKER", "ALGORITHM_STYLE", "KIND_COLOUR", "STRATEGY_COLOUR", "caption", "new_figure", "save"]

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
}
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
}
KIND_COLOUR = {"throw": "#ff7f0e", "place": "#17becf", "hand": "#8c564b"}


def caption(fig, text: str) -> None:
    """Put ``text`` under the axes, reserving room for it in the constrained layout."""
    fig.get_layout_engine().set(rect=(0.0, 0.045, 1.0, 0.955))
    fig.text(0.01, 0.012, text, fontsize=6.5, va="bottom")
