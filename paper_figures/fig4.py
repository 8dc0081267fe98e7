"""Fig. 4: SGIM-ACTS's choices over time (4a: share of episodes per strategy; 4b: per chosen kind of
outcome, throw or place).

Episodes are binned by the movement at which they start (``bins`` equal bins over the budget); each
run's share per bin is computed, then the mean over runs with a 95% Student t band.
"""

from __future__ import annotations

import polars as pl

from sgim_repro.analysis.shares import binned_run_shares, decisions_of
from sgim_repro.analysis.stats import mean_t_interval

from .style import KIND_COLOUR, STRATEGY_COLOUR, caption, new_figure

BINS = 10
CAPTION = "Share of SGIM-ACTS's episodes in each time bin: mean over runs, band: 95% Student t interval over runs; kind = the kind of outcome the learner chose."


def binned_shares(tables: dict[str, pl.DataFrame], column: str, labels: list[str], bins: int = BINS) -> pl.DataFrame:
    """Per (label, bin): mean share over SGIM-ACTS runs and its interval.

    Returns columns: label, bin, bin_start, bin_end, share, low, high, runs.
    """
    dec = decisions_of(tables, "sgim-acts")
    rows = []
    for lab in labels:
        per_bin, edges = binned_run_shares(dec, pl.col(column) == lab, bins)
        for k, shares in enumerate(per_bin):
            if len(shares):
                m, lo, hi = mean_t_interval(shares)
                rows.append((lab, k, int(edges[k]), int(edges[k + 1]), m, lo, hi, len(shares)))
    return pl.DataFrame(
        rows,
        schema={
            "label": pl.String,
            "bin": pl.Int64,
            "bin_start": pl.Int64,
            "bin_end": pl.Int64,
            "share": pl.Float64,
            "low": pl.Float64,
            "high": pl.Float64,
            "runs": pl.Int64,
        },
        orient="row",
    )


def data(tables: dict[str, pl.DataFrame], bins: int = BINS) -> pl.DataFrame:
    """Both panels in one table: panel (strategy / kind), label, bin, bin_start, bin_end, share, low, high, runs."""
    dec = decisions_of(tables, "sgim-acts")
    strategies = [s for s in STRATEGY_COLOUR if s in set(dec["strategy"].to_list())]
    kinds = sorted(set(dec["kind"].to_list()), key=lambda k: (k != "throw", k))
    a = binned_shares(tables, "strategy", strategies, bins).select(pl.lit("strategy").alias("panel"), pl.all())
    b = binned_shares(tables, "kind", kinds, bins).select(pl.lit("kind").alias("panel"), pl.all())
    return pl.concat([a, b])


def _panel(ax, table: pl.DataFrame, colours: dict[str, str]) -> None:
    for lab in table["label"].unique(maintain_order=True).to_list():
        sub = table.filter(pl.col("label") == lab).sort("bin")
        x = (sub["bin_start"].to_numpy() + sub["bin_end"].to_numpy()) / 2
        c = colours.get(lab, "#333333")
        ax.fill_between(x, sub["low"].to_numpy(), sub["high"].to_numpy(), color=c, alpha=0.15, lw=0)
        ax.plot(x, sub["share"].to_numpy(), "-o", color=c, ms=3, lw=1.6, label=lab)
    ax.set_xlabel("movements")
    ax.set_ylabel("share of episodes")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7)


def plot(table: pl.DataFrame) -> dict:
    """{"fig4a": strategies over time, "fig4b": chosen kinds over time}."""
    out = {}
    for stem, panel, colours, title in (
        ("fig4a", "strategy", STRATEGY_COLOUR, "Fig. 4a: strategy chosen by SGIM-ACTS over time"),
        ("fig4b", "kind", KIND_COLOUR, "Fig. 4b: kind of outcome chosen by SGIM-ACTS over time"),
    ):
        fig, (ax,) = new_figure(7.5, 4.5)
        _panel(ax, table.filter(pl.col("panel") == panel), colours)
        ax.set_title(title)
        caption(fig, CAPTION)
        out[stem] = fig
    return out
