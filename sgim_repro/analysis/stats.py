"""Shared statistics: bootstrap intervals, one-sided rank tests with Holm's correction, trend tests.

Pure functions of arrays; every random draw comes from an explicit ``numpy.random.Generator``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def mean_ci(
    x: np.ndarray, rng: np.random.Generator, *, n_boot: int = 2000, level: float = 0.95
) -> tuple[float, float, float]:
    """Mean of ``x`` (shape (runs,)) and its percentile-bootstrap interval.

    Returns (mean, low, high); with one value, the interval is that value.
    """
    x = np.asarray(x, dtype=np.float64)
    m = float(x.mean())
    if len(x) < 2:
        return m, m, m
    idx = rng.integers(0, len(x), size=(n_boot, len(x)))
    boots = x[idx].mean(axis=1)
    a = (1.0 - level) / 2.0
    return m, float(np.quantile(boots, a)), float(np.quantile(boots, 1.0 - a))


def mann_whitney_less(x: np.ndarray, y: np.ndarray) -> tuple[float, float]:
    """One-sided exact Mann-Whitney test that ``x`` tends to be smaller than ``y``.

    Returns (p value, effect size): the effect is the common-language effect size P(X < Y) + P(X = Y) / 2.
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    res = stats.mannwhitneyu(x, y, alternative="less", method="exact" if len(x) * len(y) <= 10_000 else "auto")
    u_less = float(len(x) * len(y) - res.statistic)  # scipy's U counts x > y
    return float(res.pvalue), u_less / (len(x) * len(y))


def holm(pvalues: list[float]) -> list[float]:
    """Holm-Bonferroni adjusted p values (same order as given)."""
    m = len(pvalues)
    order = sorted(range(m), key=lambda i: pvalues[i])
    adj = [0.0] * m
    running = 0.0
    for rank, i in enumerate(order):
        running = max(running, min(1.0, (m - rank) * pvalues[i]))
        adj[i] = running
    return adj


def wilcoxon_less(d: np.ndarray) -> float:
    """One-sided exact Wilcoxon signed-rank test that the paired differences ``d`` are below 0 (p value)."""
    d = np.asarray(d, dtype=np.float64)
    if np.all(d == 0):
        return 1.0
    return float(stats.wilcoxon(d, alternative="less", zero_method="wilcox").pvalue)


def kendall_increasing(y: np.ndarray) -> tuple[float, float]:
    """Kendall's tau of ``y`` against its index and the one-sided p value of an increasing trend."""
    y = np.asarray(y, dtype=np.float64)
    if len(y) < 3 or np.all(y == y[0]):
        return 0.0, 1.0
    res = stats.kendalltau(np.arange(len(y)), y, alternative="greater")
    tau = float(res.statistic)
    return tau, float(res.pvalue) if not math.isnan(res.pvalue) else 1.0
