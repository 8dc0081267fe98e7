"""Byte-stable matplotlib output shared by every picture of the toolkit (Agg, no pyplot state)."""

from __future__ import annotations

from pathlib import Path


def new_figure(width: float, height: float, ncols: int = 1, nrows: int = 1, **subplots):
    """A matplotlib Figure and its axes (a flat list, row by row); ``height`` is per row; ``subplots``:
    keyword arguments of ``Figure.subplots`` (``sharey=True`` ...)."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.figure import Figure

    fig = Figure(figsize=(width, height * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False, **subplots)
    return fig, [ax for row in axes for ax in row]


#: Resolution of the PNGs: 300 dpi, print quality (the SVG beside each is resolution-free).
DPI = 300


def render(fig, dpi: int = DPI) -> dict[str, bytes]:
    """The figure as PNG and SVG bytes (``{"png": ..., "svg": ...}``), with fixed metadata and SVG ids: the
    same figure, the same bytes."""
    import io

    import matplotlib

    out = {}
    with matplotlib.rc_context({"svg.hashsalt": "sgim-repro", "svg.fonttype": "path"}):
        for fmt, kw in (
            ("png", {"dpi": dpi, "metadata": {"Software": None}}),
            ("svg", {"metadata": {"Date": None, "Creator": None}}),
        ):
            buf = io.BytesIO()
            fig.savefig(buf, format=fmt, **kw)
            out[fmt] = buf.getvalue()
    return out


def save(fig, out: Path, stem: str, dpi: int = DPI) -> list[Path]:
    """Write ``stem.png`` and ``stem.svg`` (:func:`render`), each through a temporary and a rename: a link at
    either path is replaced, never written through, and a file is never left half-written."""
    from .storage import write_bytes_atomic

    out.mkdir(parents=True, exist_ok=True)
    data = render(fig, dpi)
    paths = [out / f"{stem}.png", out / f"{stem}.svg"]
    for path, fmt in zip(paths, ("png", "svg"), strict=True):
        write_bytes_atomic(path, data[fmt])
    return paths
