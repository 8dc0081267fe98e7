"""Fig. 5: share of SGIM-ACTS's episodes over all runs for each (chosen kind of outcome, strategy, teacher)."""

from __future__ import annotations

import numpy as np
import polars as pl

from sgim_repro.analysis.shares import decisions_of

from .style import KIND_COLOUR, STRATEGY_COLOUR, budget_note, caption, new_figure

CAPTION = "Share of all SGIM-ACTS episodes (all runs pooled) by the kind of outcome the learner chose and the strategy (and teacher) it used."


def data(tables: dict[str, pl.DataFrame]) -> pl.DataFrame:
    """Columns: kind, strategy, method, teacher, episodes, share (of all episodes), share_within_kind, runs
    (SGIM-ACTS runs pooled), movements (their largest budget)."""
    dec = decisions_of(tables, "sgim-acts")
    total = dec.height
    runs = dec["run"].n_unique()
    budget = int(dec["movements"].max()) if total else 0
    strategies = [s for s in STRATEGY_COLOUR if s in set(dec["strategy"].to_list())]
    kinds = sorted(set(dec["kind"].to_list()), key=lambda k: (k != "throw", k))
    rows = []
    for kind in kinds:
        n_kind = dec.filter(pl.col("kind") == kind).height
        for s in strategies:
            n = dec.filter((pl.col("kind") == kind) & (pl.col("strategy") == s)).height
            method, _, t = s.partition("-")
            rows.append(
                (
                    kind,
                    s,
                    method,
                    int(t) if t else None,
                    n,
                    n / total if total else 0.0,
                    n / n_kind if n_kind else 0.0,
                    runs,
                    budget,
                )
            )
    return pl.DataFrame(
        rows,
        schema={
            "kind": pl.String,
            "strategy": pl.String,
            "method": pl.String,
            "teacher": pl.Int64,
            "episodes": pl.Int64,
            "share": pl.Float64,
            "share_within_kind": pl.Float64,
            "runs": pl.Int64,
            "movements": pl.Int64,
        },
        orient="row",
    )


def plot(table: pl.DataFrame) -> dict:
    """{"fig5": grouped bars, one group per strategy, one bar per chosen kind}."""
    fig, (ax,) = new_figure(8.0, 4.5)
    strategies = table["strategy"].unique(maintain_order=True).to_list()
    kinds = table["kind"].unique(maintain_order=True).to_list()
    x = np.arange(len(strategies))
    w = 0.8 / max(1, len(kinds))
    for i, kind in enumerate(kinds):
        sub = table.filter(pl.col("kind") == kind)
        shares = [sub.filter(pl.col("strategy") == s)["share"][0] for s in strategies]
        ax.bar(x + (i - (len(kinds) - 1) / 2) * w, shares, w, color=KIND_COLOUR.get(kind, "#333333"), label=kind)
    ax.set_xticks(x, strategies, rotation=30, ha="right")
    ax.set_ylabel("share of all episodes")
    ax.set_title("Fig. 5: kind x strategy x teacher chosen by SGIM-ACTS")
    ax.grid(alpha=0.3, axis="y")
    ax.legend(fontsize=8)
    note = budget_note(int(table["movements"].max()), table["runs"].to_list()) if table.height else ""
    caption(fig, f"{note[:1].upper()}{note[1:]}. {CAPTION}" if note else CAPTION)
    return {"fig5": fig}
