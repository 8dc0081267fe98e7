"""The oracle optimiser that builds the teachers' demonstrations and filters the benchmark.

A damped Gauss-Newton on the normalised outcome, with forward-difference Jacobians: every evaluation is
one real movement on the teacher's own body. Pure Python floats (no LAPACK), so the result is the same
on every IEEE machine. Spec §4: each demonstration must land within ``tolerance`` (a fraction of the
subspace diagonal) of its target.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Sequence
from dataclasses import dataclass

from .base import Outcome, OutcomeSpace, normalised_distance


@dataclass(frozen=True)
class OracleResult:
    """The best policy found for one target.

    Attributes:
        policy: the policy (tuple of floats in [-1, 1]).
        outcome: its outcome on the oracle's body.
        error: type-aware distance to the target, fraction of the diagonal.
        evaluations: movements executed.
        ok: ``error <= tolerance``.
    """

    policy: tuple[float, ...]
    outcome: Outcome
    error: float
    evaluations: int
    ok: bool


def _coords(space: OutcomeSpace, value: Sequence[float]) -> tuple[float, ...]:
    """Normalised, unclipped coordinates (the optimiser needs gradients at the bounds)."""
    return tuple((v - lo) / (hi - lo) for v, lo, hi in zip(value, space.low, space.high, strict=True))


def _solve_spd(a: list[list[float]], r: list[float]) -> list[float]:
    """Solve a small symmetric positive definite system by Gaussian elimination (pure Python)."""
    n = len(r)
    m = [[*row, r[i]] for i, row in enumerate(a)]
    for c in range(n):
        piv = m[c][c]
        for rr in range(c + 1, n):
            f = m[rr][c] / piv
            for cc in range(c, n + 1):
                m[rr][cc] -= f * m[c][cc]
    x = [0.0] * n
    for c in range(n - 1, -1, -1):
        x[c] = (m[c][n] - sum(m[c][k] * x[k] for k in range(c + 1, n))) / m[c][c]
    return x


def reach(
    execute: Callable[[tuple[float, ...]], Outcome],
    space: OutcomeSpace,
    target: Sequence[float],
    start: Sequence[float],
    active: Sequence[int],
    *,
    tolerance: float,
    max_iterations: int,
    fd_step: float = 1e-3,
    damping: float = 1e-4,
) -> OracleResult:
    """Move ``start`` towards a policy whose outcome is ``target`` in ``space``.

    Args:
        execute: runs one policy on the oracle's body.
        space: the target's subspace; an outcome of another type counts as the whole diagonal.
        target: the goal, in ``space``'s units.
        start: the initial policy.
        active: indices of the policy parameters the optimiser may change.
        tolerance: success threshold, fraction of the diagonal.
        max_iterations: Gauss-Newton iterations at most.
        fd_step: forward-difference step in policy units.
        damping: Levenberg damping added to ``J J^T``.
    """
    tgt = _coords(space, target)
    p = [float(x) for x in start]
    o = execute(tuple(p))
    err = normalised_distance(space, target, o)
    evals = 1
    for _ in range(max_iterations):
        if err <= tolerance:
            break
        if o.kind != space.name:
            break  # no gradient information from another outcome type
        y = _coords(space, o.value)
        res = [t - v for t, v in zip(tgt, y, strict=True)]
        cols: list[list[float]] = []
        for i in active:
            q = p[:]
            h = fd_step if q[i] + fd_step <= 1.0 else -fd_step
            q[i] += h
            oq = execute(tuple(q))
            evals += 1
            if oq.kind != space.name:
                cols.append([0.0] * len(y))
                continue
            yq = _coords(space, oq.value)
            cols.append([(a - b) / h for a, b in zip(yq, y, strict=True)])
        dim = len(y)
        jjt = [[sum(c[r] * c[s] for c in cols) + (damping if r == s else 0.0) for s in range(dim)] for r in range(dim)]
        z = _solve_spd(jjt, res)
        step = [sum(c[r] * z[r] for r in range(dim)) for c in cols]
        improved = False
        scale = 1.0
        for _ls in range(4):
            q = p[:]
            for i, s in zip(active, step, strict=True):
                q[i] = min(1.0, max(-1.0, q[i] + scale * s))
            oq = execute(tuple(q))
            evals += 1
            e = normalised_distance(space, target, oq)
            if e < err:
                p, o, err, improved = q, oq, e, True
                break
            scale *= 0.5
        if not improved:
            break
    return OracleResult(tuple(p), o, err, evals, err <= tolerance)


def grid_targets(
    space: OutcomeSpace, n: int, extent: tuple[tuple[float, float], tuple[float, float]] = ((0.0, 1.0), (0.0, 1.0))
) -> list[tuple[float, ...]]:
    """An ``n x n`` grid at the centres of the cells of a box (row-major, first dim slowest).

    ``extent`` is the box per dimension, as fractions of the subspace's normalised range (the whole
    subspace by default).
    """
    (a0, b0), (a1, b1) = extent
    pts = []
    for i in range(n):
        for j in range(n):
            pts.append(space.denormalise((a0 + (b0 - a0) * (i + 0.5) / n, a1 + (b1 - a1) * (j + 0.5) / n)))
    return pts


def nearest(points: Sequence[Sequence[float]], x: Sequence[float]) -> int:
    """Index of the point nearest ``x`` (Euclidean; ties to the lowest index)."""
    best, bi = math.inf, -1
    for i, p in enumerate(points):
        d = sum((a - b) ** 2 for a, b in zip(p, x, strict=True))
        if d < best:
            best, bi = d, i
    return bi
