"""Fig. 3: benchmark error against movements, one curve per algorithm (3a: the mean over the kinds of
outcome; 3b: each kind, throw and place).

Curves are the mean over runs with a 95% Student t band (mean +- t s / sqrt(n) over runs); the
legend gives the final variance across runs (Delta), as the paper does. Each algorithm has its own colour,
dash pattern and marker (``style.algorithm_look``), the legend shows all three.
"""

from __future__ import annotations

import polars as pl

from sgim_repro.analysis.stats import mean_t_interval
from sgim_repro.experiment import algorithm_order

from .style import algorithm_look, caption, legend_handle, markevery, new_figure

#: Legend handle length, in font sizes (see :func:`_legend`).
LEGEND_HANDLE = 7.0
CAPTION = "Mean error over runs (fraction of the kind's outcome-space diagonal), band: 95% Student t interval of the mean over runs; Delta: final variance across runs."


def data(tables: dict[str, pl.DataFrame], groups: dict[str, str] | None = None) -> pl.DataFrame:
    """Table of the curves: algorithm, kind (``mean``: the mean over the kinds, then ``place``, ``throw``, ...),
    movement, mean, low, high, runs, final_variance (of the last evaluation's errors across runs).

    With ``groups`` (run -> label, e.g. ``learner.window=10``), one set of curves per label, in a first
    column ``group``.
    """
    if groups:
        parts = []
        for label in sorted(set(groups.values())):
            runs = [r for r, g in groups.items() if g == label]
            sub = {k: v.filter(pl.col("run").is_in(runs)) if "run" in v.columns else v for k, v in tables.items()}
            parts.append(data(sub).select(pl.lit(label).alias("group"), pl.all()))
        return pl.concat(parts)
    ev = tables["evaluations"]
    rows = []
    order = algorithm_order(ev["algorithm"].to_list())
    kinds = ["mean", *sorted(k for k in set(ev["kind"].to_list()) if k != "mean")]
    for alg in order:
        for kind in kinds:
            sub = ev.filter((pl.col("algorithm") == alg) & (pl.col("kind") == kind)).sort("run", "movement")
            last = sub["movement"].max()
            fin = sub.filter(pl.col("movement") == last)["error"].to_numpy()
            var = float(fin.var(ddof=1)) if len(fin) > 1 else 0.0
            for m in sorted(set(sub["movement"].to_list())):
                x = sub.filter(pl.col("movement") == m)["error"].to_numpy()
                mean, lo, hi = mean_t_interval(x)
                rows.append((alg, kind, m, mean, lo, hi, len(x), var))
    return pl.DataFrame(
        rows,
        schema={
            "algorithm": pl.String,
            "kind": pl.String,
            "movement": pl.Int64,
            "mean": pl.Float64,
            "low": pl.Float64,
            "high": pl.Float64,
            "runs": pl.Int64,
            "final_variance": pl.Float64,
        },
        orient="row",
    )


def _curves(ax, table: pl.DataFrame, kind: str) -> list:
    """Draw one kind's curves; their legend handles."""
    handles = []
    for alg in algorithm_order(table["algorithm"].to_list()):
        sub = table.filter((pl.col("algorithm") == alg) & (pl.col("kind") == kind)).sort("movement")
        if sub.height == 0:
            continue
        look = algorithm_look(alg)
        m = sub["movement"].to_numpy()
        ax.fill_between(m, sub["low"].to_numpy(), sub["high"].to_numpy(), color=look.colour, alpha=0.15, lw=0)
        label = f"{alg} (Δ={sub['final_variance'][0]:.1e})"
        ax.plot(m, sub["mean"].to_numpy(), markevery=markevery(sub.height, look.phase), label=label, **look.line())
        handles.append(legend_handle(alg, label))
    ax.set_yscale("log")
    ax.set_xlabel("movements")
    ax.grid(alpha=0.3, which="both")
    return handles


def _legend(ax, handles: list) -> None:
    """Markers in the legend, and handles long enough to show each dash pattern whole (the longest, mimicry-2's,
    is 18.5 line widths: 30 pt at 1.6 pt; 7 font sizes of 7 pt are 49 pt)."""
    ax.legend(handles=handles, fontsize=7, ncols=2, handlelength=LEGEND_HANDLE)


def plot_a(table: pl.DataFrame):
    """Fig. 3a: the error's mean over the kinds (one panel per group, if grouped)."""
    groups = table["group"].unique(maintain_order=True).to_list() if "group" in table.columns else [None]
    fig, axes = new_figure(7.5 * len(groups), 5.0, ncols=len(groups))
    for ax, g in zip(axes, groups, strict=True):
        handles = _curves(ax, table if g is None else table.filter(pl.col("group") == g), "mean")
        ax.set_ylabel("error, mean over the kinds")
        ax.set_title("Fig. 3a: error, mean over the kinds (throw, place)" + ("" if g is None else f"\n{g}"))
        _legend(ax, handles)
    caption(fig, CAPTION)
    return fig


def plot_b(table: pl.DataFrame):
    """Fig. 3b: error for throwing and for placing separately (one row per group, if grouped); another
    world's kinds, one panel each, in their sorted order."""
    groups = table["group"].unique(maintain_order=True).to_list() if "group" in table.columns else [None]
    present = set(table["kind"].to_list()) - {"mean"}
    kinds = [k for k in ("throw", "place") if k in present] or sorted(present)
    fig, axes = new_figure(6.0 * len(kinds), 5.0, ncols=len(kinds), nrows=len(groups))
    for gi, g in enumerate(groups):
        sub = table if g is None else table.filter(pl.col("group") == g)
        row = axes[gi * len(kinds) : (gi + 1) * len(kinds)]
        for ax, s in zip(row, kinds, strict=True):
            handles = _curves(ax, sub, s)
            ax.set_title(f"Fig. 3b: {s}" + ("" if g is None else f" ({g})"))
            ax.set_ylabel(f"error, {s}")
        _legend(row[-1], handles)
    caption(fig, CAPTION)
    return fig


def plot(table: pl.DataFrame) -> dict:
    """Both panels: {"fig3a": Figure, "fig3b": Figure}."""
    return {"fig3a": plot_a(table), "fig3b": plot_b(table)}
