"""Fig. 3: benchmark error against movements, one curve per algorithm (3a: the mean over the kinds of
outcome; 3b: each kind, e.g. throw and place; the titles name the kinds the runs' world has).

The curves are the geometric mean of the error over runs, with the 95% Student t interval of the mean of
log10(error), taken back to the error's scale: a band of a positive quantity on a log axis, always above 0
(``band="log"``, the default). ``band="t"`` gives the earlier one, the arithmetic mean +- t s / sqrt(n)
(the interval earlier results were reported with; its low bound can fall below 0). The legend gives the
final variance across runs (Delta), as the paper does. Each algorithm has its own colour, dash pattern and
marker (``style.algorithm_look``), the legend shows all three; the intervals are drawn as error bars, side by
side at a few evaluations, so that nine of them stay apart.
"""

from __future__ import annotations

import numpy as np
import polars as pl

from sgim_repro.analysis.stats import log_t_interval, mean_t_interval
from sgim_repro.experiment import algorithm_order

from .style import SMALL, algorithm_look, budget_note, caption, legend_handle, log_axis, markevery, new_figure

#: Legend handle length, in font sizes (see :func:`_legend`).
LEGEND_HANDLE = 4.0
#: The bands (``data(..., band=)``): what the curve and its interval are, in the caption's words.
BANDS = {
    "log": "Curves: geometric mean of the error over runs (fraction of the kind's outcome-space diagonal); "
    "bars: 95% Student t interval of the mean of log10(error), on the error's scale",
    "t": "Curves: mean error over runs (fraction of the kind's outcome-space diagonal); bars: 95% Student t "
    "interval of the mean",
}
#: Error bars at about this many evaluations of a curve (all of them when there are no more).
BAR_POINTS = 8


def kinds_of(table: pl.DataFrame) -> list[str]:
    """The kinds of outcome of a fig3 table (its world's own), the mean over them apart: throw and place
    first (the paper's order), then the others sorted."""
    present = set(table["kind"].to_list()) - {"mean"}
    return [k for k in ("throw", "place") if k in present] + sorted(present - {"throw", "place"})


def data(tables: dict[str, pl.DataFrame], groups: dict[str, str] | None = None, band: str = "log") -> pl.DataFrame:
    """Table of the curves: algorithm, kind (``mean``: the mean over the kinds, then ``place``, ``throw``, ...),
    movement, mean (arithmetic, over runs), geomean (geometric), low, high (the ``band``'s 95% interval: of
    the geometric mean for ``log``, of the mean for ``t``), runs, final_variance (of the last evaluation's
    errors across runs), band.

    With ``groups`` (run -> label, e.g. ``learner.window=10``), one set of curves per label, in a first
    column ``group``. ``band="log"`` refuses an error <= 0 (it has no logarithm), naming where it is.
    """
    if band not in BANDS:
        raise ValueError(f"unknown band {band!r}; expected one of {', '.join(BANDS)}")
    if groups:
        parts = []
        for label in sorted(set(groups.values())):
            runs = [r for r, g in groups.items() if g == label]
            sub = {k: v.filter(pl.col("run").is_in(runs)) if "run" in v.columns else v for k, v in tables.items()}
            parts.append(data(sub, band=band).select(pl.lit(label).alias("group"), pl.all()))
        return pl.concat(parts)
    ev = tables["evaluations"]
    rows = []
    order = algorithm_order(ev["algorithm"].to_list())
    kinds = ["mean", *sorted(k for k in set(ev["kind"].to_list()) if k != "mean")]
    for alg in order:
        for kind in kinds:
            sub = ev.filter((pl.col("algorithm") == alg) & (pl.col("kind") == kind)).sort("run", "movement")
            if sub.height == 0:
                continue
            last = sub["movement"].max()
            fin = sub.filter(pl.col("movement") == last)["error"].to_numpy()
            var = float(fin.var(ddof=1)) if len(fin) > 1 else 0.0
            for m in sorted(set(sub["movement"].to_list())):
                x = sub.filter(pl.col("movement") == m)["error"].to_numpy()
                mean = float(x.mean())
                geo = float(10.0 ** np.log10(x).mean()) if (x > 0).all() else 0.0
                if band == "t":
                    _, lo, hi = mean_t_interval(x)
                else:
                    try:
                        _, lo, hi = log_t_interval(x)
                    except ValueError as exc:
                        raise ValueError(
                            f"Fig. 3: {alg}'s {kind} error at movement {m}: {exc}; the t band (band='t') takes it"
                        ) from None
                rows.append((alg, kind, m, mean, geo, lo, hi, len(x), var, band))
    return pl.DataFrame(
        rows,
        schema={
            "algorithm": pl.String,
            "kind": pl.String,
            "movement": pl.Int64,
            "mean": pl.Float64,
            "geomean": pl.Float64,
            "low": pl.Float64,
            "high": pl.Float64,
            "runs": pl.Int64,
            "final_variance": pl.Float64,
            "band": pl.String,
        },
        orient="row",
    )


def _bar_rows(movements: list[int]) -> list[int]:
    """The evaluations (indices) that carry error bars: every one after the start, or about
    :data:`BAR_POINTS` evenly spaced ones ending at the last."""
    n = len(movements)
    step = max(1, -(-(n - 1) // BAR_POINTS))
    return list(range(n - 1, 0, -step))[::-1]


def _curves(ax, table: pl.DataFrame, kind: str, delta: bool = True) -> list:
    """Draw one kind's curves and their intervals; their legend handles (labelled with Delta if ``delta``:
    one legend serves every panel, so a grouped figure's, whose panels differ in Delta, names none)."""
    handles = []
    algs = [a for a in algorithm_order(table["algorithm"].to_list()) if a in set(table["algorithm"].to_list())]
    movements = sorted(set(table["movement"].to_list()))
    spacing = float(np.diff(movements).min()) if len(movements) > 1 else 1.0
    bars = _bar_rows(movements)
    width = 0.5 * spacing * max(1, -(-(len(movements) - 1) // BAR_POINTS))  # the side-by-side bars' spread
    for i, alg in enumerate(algs):
        sub = table.filter((pl.col("algorithm") == alg) & (pl.col("kind") == kind)).sort("movement")
        if sub.height == 0:
            continue
        look = algorithm_look(alg)
        m = sub["movement"].to_numpy()
        y = sub["geomean" if sub["band"][0] == "log" else "mean"].to_numpy()
        lo, hi = sub["low"].to_numpy(), sub["high"].to_numpy()
        label = f"{alg} (Δ={sub['final_variance'][0]:.1e})" if delta else alg
        ax.plot(m, y, markevery=markevery(sub.height, look.phase), label=label, **look.line())
        at = [k for k in bars if k < sub.height]
        off = (i - (len(algs) - 1) / 2) * (width / max(1, len(algs) - 1)) if len(algs) > 1 else 0.0
        ax.errorbar(
            m[at] + off,
            y[at],
            yerr=np.vstack([y[at] - lo[at], hi[at] - y[at]]).clip(0.0),
            fmt="none",
            ecolor=look.colour,
            elinewidth=1.1,
            capsize=2.0,
            capthick=1.1,
            zorder=1.5,
        )
        handles.append(legend_handle(alg, label))
    log_axis(ax)
    ax.set_xlabel("movements")
    return handles


def _legend(fig, handles: list) -> None:
    """One legend for the figure, right of every panel (never over a curve): markers in it, and handles
    long enough to show each dash pattern whole (the longest, mimicry-2's, is 18.5 line widths: 30 pt at
    1.6 pt; 4 font sizes of 8.5 pt are 34 pt)."""
    fig.legend(handles=handles, loc="outside right center", fontsize=SMALL, handlelength=LEGEND_HANDLE)


def _caption(table: pl.DataFrame) -> str:
    note = budget_note(int(table["movement"].max()), table["runs"].to_list())
    delta = "final variance across runs" if "group" not in table.columns else "in fig3.csv (final_variance), per group"
    return f"{note[0].upper()}{note[1:]}. {BANDS[table['band'][0]]}; Delta: {delta}."


def _groups(table: pl.DataFrame) -> list:
    return table["group"].unique(maintain_order=True).to_list() if "group" in table.columns else [None]


def plot_a(table: pl.DataFrame):
    """Fig. 3a: the error's mean over the kinds (one panel per group, if grouped)."""
    groups = _groups(table)
    kinds = kinds_of(table)
    what = f"error, mean over the kinds ({', '.join(kinds)})" if len(kinds) > 1 else f"error ({', '.join(kinds)})"
    fig, axes = new_figure(6.0 * len(groups) + 2.4, 4.6, ncols=len(groups), sharey=True)
    for ax, g in zip(axes, groups, strict=True):
        handles = _curves(ax, table if g is None else table.filter(pl.col("group") == g), "mean", g is None)
        if g is not None:
            ax.set_title(g, fontsize=SMALL + 1)
    axes[0].set_ylabel(what)
    fig.suptitle(f"Fig. 3a: {what}")
    _legend(fig, handles)
    caption(fig, _caption(table))
    return fig


def plot_b(table: pl.DataFrame):
    """Fig. 3b: the error of each kind of outcome (throw and place; another world's kinds, one panel each),
    one row per group if grouped."""
    groups = _groups(table)
    kinds = kinds_of(table)
    fig, axes = new_figure(5.0 * len(kinds) + 2.4, 4.4, ncols=len(kinds), nrows=len(groups))
    for gi, g in enumerate(groups):
        sub = table if g is None else table.filter(pl.col("group") == g)
        row = axes[gi * len(kinds) : (gi + 1) * len(kinds)]
        for ax, s in zip(row, kinds, strict=True):
            handles = _curves(ax, sub, s, g is None)
            ax.set_title(s if g is None else f"{s} ({g})", fontsize=SMALL + 1.5)
            ax.set_ylabel(f"error, {s}")
    fig.suptitle(
        f"Fig. 3b: error of each kind of outcome ({', '.join(kinds)})"
        if len(kinds) > 1
        else f"Fig. 3b: error, {kinds[0]}"
    )
    _legend(fig, handles)
    caption(fig, _caption(table))
    return fig


def plot(table: pl.DataFrame) -> dict:
    """Both panels: {"fig3a": Figure, "fig3b": Figure}."""
    return {"fig3a": plot_a(table), "fig3b": plot_b(table)}
