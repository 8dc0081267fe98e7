"""The paper's figures, one module per figure: ``data(tables) -> table`` and ``plot(table) -> figures``
(installed as ``sgim_repro.paper_figures``). Tables come from :func:`sgim_repro.archive.tables.tables`.
"""

from __future__ import annotations

from pathlib import Path

import polars as pl

from sgim_repro.experiment import ALGORITHMS
from sgim_repro.storage import write_bytes_atomic

from . import fig3, fig4, fig5
from .style import save

#: figure number -> (module, algorithms whose runs it needs)
FIGURES = {
    "3": (fig3, tuple(ALGORITHMS)),
    "4": (fig4, ("sgim-acts",)),
    "5": (fig5, ("sgim-acts",)),
}


def needed_algorithms(numbers: list[str]) -> tuple[str, ...]:
    """The algorithms whose runs these figures need, in the canonical order."""
    need = {a for n in numbers for a in FIGURES[n][1]}
    return tuple(a for a in ALGORITHMS if a in need)


def make(number: str, tables: dict[str, pl.DataFrame], out: Path, groups: dict[str, str] | None = None) -> list[Path]:
    """Compute figure ``number`` from ``tables``; write its CSV table and its images under ``out``.

    ``groups`` (run -> label) draws one curve group per label (figure 3 only).
    """
    module, _ = FIGURES[number]
    if groups and number != "3":
        raise ValueError("--group-by is for figure 3")
    table = module.data(tables, groups) if groups else module.data(tables)
    out.mkdir(parents=True, exist_ok=True)
    figures = module.plot(table)  # everything computed before the first file is written
    csv = out / f"fig{number}.csv"
    write_bytes_atomic(csv, table.write_csv().encode())  # a link at the path is replaced, never followed
    paths = [csv]
    for stem, fig in figures.items():
        paths += save(fig, out, stem)
    return paths
