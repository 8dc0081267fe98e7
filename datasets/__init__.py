"""Published datasets of archived runs (installed as ``sgim_repro.datasets``).

A dataset is a folder, or one uncompressed ``.tar`` file (the archives are zstd already), holding run
directories (``events.mcap`` and ``manifest.json``) and a ``dataset.json`` that names it and lists every
file with its sha256 and size. ``load(name_or_path)`` gives the polars tables of its runs, lazily.

    from sgim_repro.datasets import load
    ds = load("quick")                    # the dataset shipped with the package (offline)
    ds.table("evaluations")               # built on first access
"""

from __future__ import annotations

from .format import Dataset, DatasetError, build, load
from .registry import fetch, registry, resolve

__all__ = ["Dataset", "DatasetError", "build", "fetch", "load", "registry", "resolve"]
