"""From archived runs to numbers: run sets (stored or fresh, cached), statistics, the paper's claims.

The run selection that ``sgim-repro figure``, ``claims`` and ``report`` use is importable from here::

    from sgim_repro.analysis import select_runs
    sel = select_runs(dataset="quick")          # or runs="runs/", runs="sweep.toml", protocol="tiny", ...
    tables = sel.tables()                       # what the figures are computed from

The names below are loaded on first use, so importing one submodule (e.g. the executors on a worker)
does not import the others.
"""

from __future__ import annotations

from importlib import import_module
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    from .run_cache import PROTOCOLS, RunRecord, RunSelectionError
    from .selection import PointSelection, Selection, SweepRun, copy_runs, run_sweep, select_points, select_runs
    from .sweep import SweepError

_EXPORTS = {
    "PROTOCOLS": "run_cache",
    "RunRecord": "run_cache",
    "RunSelectionError": "run_cache",
    "SweepError": "sweep",
    "PointSelection": "selection",
    "Selection": "selection",
    "select_points": "selection",
    "select_runs": "selection",
    "SweepRun": "selection",
    "run_sweep": "selection",
    "copy_runs": "selection",
}
__all__ = [
    "PROTOCOLS",
    "PointSelection",
    "RunRecord",
    "RunSelectionError",
    "Selection",
    "SweepError",
    "SweepRun",
    "copy_runs",
    "run_sweep",
    "select_points",
    "select_runs",
]


def __getattr__(name: str):
    if name in _EXPORTS:
        return getattr(import_module(f".{_EXPORTS[name]}", __name__), name)
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__() -> list[str]:
    return sorted({*globals(), *__all__})
