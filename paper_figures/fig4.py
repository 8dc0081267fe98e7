"""Fig. 4: SGIM-ACTS's choices over time (4a: share of episodes per strategy; 4b: per chosen kind of
outcome, throw or place).

Episodes are binned by the movement at which they start (``bins`` equal bins over the budget); each
run's share per bin is computed, then the mean over runs with its 95% Student t interval, cut to [0, 1]
(a share's mean lies there: the cut interval covers it as often as the whole one). The intervals are error
bars, one strategy's beside the next in each bin, so that seven of them stay apart.
"""

from __future__ import annotations

import polars as pl

from sgim_repro.analysis.shares import binned_run_shares, decisions_of
from sgim_repro.analysis.stats import mean_t_interval

from .style import KIND_COLOUR, SMALL, STRATEGY_COLOUR, budget_note, caption, new_figure

BINS = 10
CAPTION = (
    "Share of SGIM-ACTS's episodes in each time bin (by the movement an episode starts at): mean over runs; "
    "{band}: 95% Student t interval of the mean, cut to [0, 1]{more}."
)


def binned_shares(tables: dict[str, pl.DataFrame], column: str, labels: list[str], bins: int = BINS) -> pl.DataFrame:
    """Per (label, bin): mean share over SGIM-ACTS runs and its interval.

    Returns columns: label, bin, bin_start, bin_end, share, low, high (the t interval cut to [0, 1]), runs.
    """
    dec = decisions_of(tables, "sgim-acts")
    rows = []
    for lab in labels:
        per_bin, edges = binned_run_shares(dec, pl.col(column) == lab, bins)
        for k, shares in enumerate(per_bin):
            if len(shares):
                m, lo, hi = mean_t_interval(shares)
                lo, hi = max(lo, 0.0), min(hi, 1.0)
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
    """The labels' shares as lines, their intervals as error bars side by side within each bin."""
    labels = table["label"].unique(maintain_order=True).to_list()
    for i, lab in enumerate(labels):
        sub = table.filter(pl.col("label") == lab).sort("bin")
        start, end = sub["bin_start"].to_numpy(), sub["bin_end"].to_numpy()
        spread = min(0.3, 0.05 * len(labels))  # each side of the bin's middle, a fraction of the bin
        x = start + (end - start) * (0.5 + (spread * (2 * i / (len(labels) - 1) - 1) if len(labels) > 1 else 0.0))
        y = sub["share"].to_numpy()
        err = [y - sub["low"].to_numpy(), sub["high"].to_numpy() - y]
        c = colours.get(lab, "#333333")
        ax.errorbar(x, y, yerr=err, fmt="-o", color=c, ms=3.5, lw=1.6, elinewidth=1.0, capsize=2.0, label=lab)
    ax.set_xlabel("movements")
    ax.set_ylabel("share of episodes")
    ax.set_ylim(0, 1)
    ax.grid(alpha=0.3)


def _small_multiples(fig, axes, table: pl.DataFrame, colours: dict[str, str]) -> None:
    """One panel per label (its mean share and interval band, the others' means in grey behind), and a last
    panel of every label's mean share stacked: the whole choice at a glance."""
    labels = table["label"].unique(maintain_order=True).to_list()
    curves = {}
    for lab in labels:
        sub = table.filter(pl.col("label") == lab).sort("bin")
        x = (sub["bin_start"].to_numpy() + sub["bin_end"].to_numpy()) / 2
        curves[lab] = (x, sub["share"].to_numpy(), sub["low"].to_numpy(), sub["high"].to_numpy())
    for ax, lab in zip(axes, labels, strict=False):
        for other, (x, y, _, _) in curves.items():
            if other != lab:
                ax.plot(x, y, color="#bbbbbb", lw=0.9, zorder=1)
        x, y, lo, hi = curves[lab]
        c = colours.get(lab, "#333333")
        ax.fill_between(x, lo, hi, color=c, alpha=0.25, lw=0, zorder=2)
        ax.plot(x, y, "-o", color=c, ms=3, lw=1.8, zorder=3)
        ax.set_title(lab, fontsize=SMALL + 1, color="#000000")
        ax.grid(alpha=0.3)
    rest = axes[len(labels) :]
    if rest:
        ax = rest[0]
        x = next(iter(curves.values()))[0]
        same = [lab for lab in labels if len(curves[lab][0]) == len(x) and (curves[lab][0] == x).all()]
        ax.stackplot(x, *[curves[lab][1] for lab in same], colors=[colours.get(lab, "#333333") for lab in same])
        ax.set_title("all, stacked (the panels' colours)", fontsize=SMALL + 1)
        for extra in rest[1:]:
            extra.set_visible(False)
    axes[0].set_ylim(0, 1)
    if table.height:
        axes[0].set_xlim(0, int(table["bin_end"].max()))
    ncols = axes[0].get_gridspec().ncols
    for ax in axes[-ncols:]:
        ax.set_xlabel("movements")
    for ax in axes[::ncols]:
        ax.set_ylabel("share of episodes")


def plot(table: pl.DataFrame) -> dict:
    """{"fig4a": strategies over time (small multiples), "fig4b": chosen kinds over time}."""
    out = {}
    strategy = table.filter(pl.col("panel") == "strategy")
    kind = table.filter(pl.col("panel") == "kind")
    n = strategy["label"].n_unique()
    cols = 4 if n > 4 else max(n, 1)
    rows = -(-(n + 1) // cols)
    fig, axes = new_figure(10.0, 2.5, ncols=cols, nrows=rows, sharex=True, sharey=True)
    _small_multiples(fig, axes, strategy, STRATEGY_COLOUR)
    fig.suptitle("Fig. 4a: strategy chosen by SGIM-ACTS over time")
    caption(fig, _caption(strategy, "band", ""))
    out["fig4a"] = fig
    fig, (ax,) = new_figure(8.4, 4.4)
    _panel(ax, kind, KIND_COLOUR)
    fig.suptitle("Fig. 4b: kind of outcome chosen by SGIM-ACTS over time")
    fig.legend(loc="outside right center", fontsize=SMALL)
    caption(fig, _caption(kind, "bars", "; kind: the kind of outcome the learner chose"))
    out["fig4b"] = fig
    return out


def _caption(sub: pl.DataFrame, band: str, more: str) -> str:
    text = CAPTION.format(band=band, more=more)
    if not sub.height:
        return text
    note = budget_note(int(sub["bin_end"].max()), sub["runs"].to_list())
    return f"{note[:1].upper()}{note[1:]} of SGIM-ACTS. {text}"
