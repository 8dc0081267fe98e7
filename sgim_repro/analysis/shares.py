"""Shares of an algorithm's episodes, per run and per time bin: shared by Fig. 4, Fig. 5 and the claims."""

from __future__ import annotations

import numpy as np
import polars as pl


def decisions_of(tables: dict[str, pl.DataFrame], algorithm: str = "sgim-acts") -> pl.DataFrame:
    """The decisions of ``algorithm``'s runs, with each run's budget (column ``movements``)."""
    runs = tables["runs"].filter(pl.col("algorithm") == algorithm).select("run", "movements")
    return tables["decisions"].join(runs, on="run")


def binned_run_shares(dec: pl.DataFrame, hit: pl.Expr, bins: int) -> tuple[list[np.ndarray], np.ndarray]:
    """Per time bin, each run's share of episodes for which ``hit`` holds (runs in sorted order).

    Episodes are binned by the movement at which they start, in ``bins`` equal bins over the budget; a
    run with no episode in a bin has no share there.

    Returns:
        per bin an array of shares (one per run with episodes in that bin), and the bin edges.
    """
    budget = int(dec["movements"].max())
    edges = np.linspace(0, budget, bins + 1)
    out: list[list[float]] = [[] for _ in range(bins)]
    for rid in sorted(set(dec["run"].to_list())):
        d = dec.filter(pl.col("run") == rid)
        b = np.minimum(np.searchsorted(edges, d["movements_before"].to_numpy(), side="right") - 1, bins - 1)
        h = d.select(hit.alias("hit"))["hit"].to_numpy()
        for k in range(bins):
            n = int((b == k).sum())
            if n:
                out[k].append(float(((b == k) & h).sum()) / n)
    return [np.asarray(x, dtype=np.float64) for x in out], edges


def binned_mean_share(dec: pl.DataFrame, hit: pl.Expr, bins: int) -> np.ndarray:
    """The mean over runs of :func:`binned_run_shares`, for the bins that have episodes."""
    shares, _ = binned_run_shares(dec, hit, bins)
    return np.asarray([s.mean() for s in shares if len(s)])
