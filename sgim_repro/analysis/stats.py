"""Shared statistics: t intervals (of a mean, or of a geometric mean on the log scale), one-sided rank
tests with Holm's correction, trend tests, effect sizes and the seeds a test needs (docs/claims.md states how each is used).

Pure functions of arrays; every random draw comes from an explicit ``numpy.random.Generator``.
"""

from __future__ import annotations

import math

import numpy as np
from scipy import stats


def mean_t_interval(x: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Mean of ``x`` (shape (runs,)) and its Student t interval ``mean +- t(1 - a/2, n - 1) s / sqrt(n)``.

    Returns (mean, low, high); with one value, or none that differ, the interval is the mean.
    """
    x = np.asarray(x, dtype=np.float64)
    m = float(x.mean())
    if len(x) < 2:
        return m, m, m
    half = float(stats.t.ppf(0.5 + level / 2.0, len(x) - 1) * x.std(ddof=1) / math.sqrt(len(x)))
    return m, m - half, m + half


def log_t_interval(x: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """Geometric mean of ``x`` (shape (runs,), every value > 0) and the Student t interval of the mean of
    ``log10(x)``, taken back to ``x``'s scale: ``10 ** (mean(log10 x) +- t(1 - a/2, n - 1) s / sqrt(n))``.

    The interval of a positive quantity on a log axis: its bounds are positive and symmetric about the
    geometric mean in log space. Returns (geometric mean, low, high); with one value, or none that differ,
    the interval is the geometric mean. A value <= 0 (or not finite) is refused: it has no logarithm.
    """
    x = np.asarray(x, dtype=np.float64)
    bad = x[~(np.isfinite(x) & (x > 0))]
    if len(bad):
        raise ValueError(f"a log interval needs positive values; got {float(bad[0])!r}")
    m, lo, hi = mean_t_interval(np.log10(x), level)
    return float(10.0**m), float(10.0**lo), float(10.0**hi)


def welch_interval(x: np.ndarray, y: np.ndarray, level: float = 0.95) -> tuple[float, float, float]:
    """``mean(x) - mean(y)`` and its Welch t interval (Welch-Satterthwaite degrees of freedom).

    Returns (difference, low, high); the interval is the difference when both variances are 0.
    """
    x, y = np.asarray(x, dtype=np.float64), np.asarray(y, dtype=np.float64)
    d = float(x.mean() - y.mean())
    if len(x) < 2 or len(y) < 2:
        return d, d, d
    vx, vy = x.var(ddof=1) / len(x), y.var(ddof=1) / len(y)
    se = math.sqrt(vx + vy)
    if se == 0.0:
        return d, d, d
    df = (vx + vy) ** 2 / (vx**2 / (len(x) - 1) + vy**2 / (len(y) - 1))
    half = float(stats.t.ppf(0.5 + level / 2.0, df) * se)
    return d, d - half, d + half


def cohen_d(x: np.ndarray, y: np.ndarray | None = None) -> float:
    """Standardised effect: ``(mean(x) - mean(y)) / pooled s.d.``; one sample: ``mean(x) / s.d.(x)``.

    Infinite (signed) when the spread is 0 and the difference is not; 0 when both are 0.
    """
    x = np.asarray(x, dtype=np.float64)
    if y is None:
        diff, sd = float(x.mean()), float(x.std(ddof=1)) if len(x) > 1 else 0.0
    else:
        y = np.asarray(y, dtype=np.float64)
        diff = float(x.mean() - y.mean())
        vx = x.var(ddof=1) if len(x) > 1 else 0.0
        vy = y.var(ddof=1) if len(y) > 1 else 0.0
        sd = math.sqrt(((len(x) - 1) * vx + (len(y) - 1) * vy) / max(len(x) + len(y) - 2, 1))
    if sd == 0.0:
        return 0.0 if diff == 0.0 else math.copysign(math.inf, diff)
    return diff / sd


#: Asymptotic relative efficiency of the rank tests against the t test (normal data).
RANK_EFFICIENCY = 3.0 / math.pi


def smallest_exact_n(test: str, level: float) -> int:
    """The fewest seeds (per algorithm) whose exact one-sided test can reach p < ``level`` at all.

    ``test``: ``"mann-whitney"`` (n vs n: smallest p 1 / C(2n, n)) or ``"signed-rank"`` (smallest p 1 / 2^n).
    """
    n = 1
    while (1.0 / math.comb(2 * n, n) if test == "mann-whitney" else 0.5**n) >= level:
        n += 1
    return n


def seeds_needed(d: float, test: str, level: float, power: float = 0.8) -> float:
    """Seeds per algorithm for ``power`` at one-sided ``level``, given the standardised effect ``d`` in the
    claimed direction (normal approximation, divided by :data:`RANK_EFFICIENCY`; at least
    :func:`smallest_exact_n`). ``inf`` when ``d <= 0``.
    """
    if not d > 0.0:
        return math.inf
    z = float(stats.norm.ppf(1.0 - level) + stats.norm.ppf(power))
    n = (2.0 if test == "mann-whitney" else 1.0) * z * z / (d * d) / RANK_EFFICIENCY
    return float(max(math.ceil(n), smallest_exact_n(test, level)))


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
