"""Byte-stable matplotlib output shared by every picture of the toolkit (Agg, no pyplot state)."""

from __future__ import annotations

from pathlib import Path


def new_figure(width: float, height: float, ncols: int = 1, nrows: int = 1):
    """A matplotlib Figure and its axes (a flat list, row by row); ``height`` is per row."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False)
    return fig, [ax for row in axes for ax in row]


def save(fig, out: Path, stem: str, dpi: int = 110) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg`` with fixed metadata and SVG ids: the same figure, the same bytes."""
    import matplotlib

    out.mkdir(parents=True, exist_ok=True)
    paths = [out / f"{stem}.png", out / f"{stem}.svg"]
    with matplotlib.rc_context({"svg.hashsalt": "sgim-repro", "svg.fonttype": "path"}):
        fig.savefig(paths[0], dpi=dpi, metadata={"Software": None})
        fig.savefig(paths[1], metadata={"Date": None, "Creator": None})
    return paths
