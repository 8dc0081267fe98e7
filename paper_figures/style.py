"""One colour and line style per algorithm and per strategy, in every figure; byte-stable output."""

from __future__ import annotations

from pathlib import Path

ALGORITHM_STYLE: dict[str, tuple[str, str]] = {
    "random": ("#7f7f7f", ":"),
    "sagg-riac": ("#000000", "--"),
    "mimicry-1": ("#d62728", "-."),
    "mimicry-2": ("#1f77b4", "-."),
    "mimicry-3": ("#2ca02c", "-."),
    "emulation-1": ("#ff9896", "--"),
    "emulation-2": ("#aec7e8", "--"),
    "emulation-3": ("#98df8a", "--"),
    "sgim-acts": ("#9467bd", "-"),
}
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


def new_figure(width: float, height: float, ncols: int = 1, nrows: int = 1):
    """A matplotlib Figure (Agg, no pyplot state) and its axes (a flat list, row by row)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, [ax for row in axes for ax in row]


def caption(fig, text: str) -> None:
    """Put ``text`` under the axes, reserving room for it in the constrained layout."""
    fig.get_layout_engine().set(rect=(0.0, 0.045, 1.0, 0.955))
    fig.text(0.01, 0.012, text, fontsize=6.5, va="bottom")


def save(fig, out: Path, stem: str) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg`` with fixed metadata, so the same table gives the same bytes."""
    import matplotlib

    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{stem}.png", out / f"{stem}.svg"]
    with matplotlib.rc_context({"svg.hashsalt": "sgim-repro", "svg.fonttype": "path"}):
        fig.savefig(paths[0], dpi=110, metadata={"Software": None})
        fig.savefig(paths[1], metadata={"Date": None, "Creator": None})
    return paths
