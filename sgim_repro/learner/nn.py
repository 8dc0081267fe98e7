"""An incremental nearest-neighbour index that never rebuilds from scratch on insertion.

The logarithmic method (Bentley & Saxe): points go to a small brute-force buffer; a full buffer becomes
a block with its own k-d tree, and blocks of equal size are merged, so there are O(log n) blocks and
each point is re-indexed O(log n) times in all. A query asks every block and the buffer. Exact
duplicates are indexed once (the first, lowest id), so equal distances resolve to the lowest id.
"""

from __future__ import annotations

import numpy as np
from scipy.spatial import cKDTree


class IncrementalNN:
    """Nearest neighbour in ``R^dim`` with cheap insertions.

    Args:
        dim: dimension of the points.
        buffer_size: points kept unindexed before they form a block.
    """

    def __init__(self, dim: int, buffer_size: int = 32) -> None:
        self.dim = dim
        self.buffer_size = buffer_size
        self._buf_pts: list[tuple[float, ...]] = []
        self._buf_ids: list[int] = []
        self._blocks: list[tuple[cKDTree, np.ndarray, np.ndarray]] = []  # (tree, points, ids)
        self._seen: set[tuple[float, ...]] = set()
        self.size = 0

    def __len__(self) -> int:
        return self.size

    def add(self, point: tuple[float, ...], ident: int) -> None:
        """Insert ``point`` (a tuple of ``dim`` floats) with integer id ``ident`` (ids must increase)."""
        if point in self._seen:
            return
        self._seen.add(point)
        self._buf_pts.append(point)
        self._buf_ids.append(ident)
        self.size += 1
        if len(self._buf_pts) >= self.buffer_size:
            pts = np.asarray(self._buf_pts, dtype=np.float64)
            ids = np.asarray(self._buf_ids, dtype=np.int64)
            self._buf_pts, self._buf_ids = [], []
            while self._blocks and len(self._blocks[-1][2]) <= len(ids):
                _, p2, i2 = self._blocks.pop()
                pts, ids = np.concatenate([p2, pts]), np.concatenate([i2, ids])
            self._blocks.append((cKDTree(pts), pts, ids))

    def query(self, x: tuple[float, ...] | np.ndarray) -> tuple[float, int]:
        """(Euclidean distance, id) of the nearest point; ``(inf, -1)`` when empty. Ties: lowest id."""
        best_d, best_i = np.inf, -1
        xa = np.asarray(x, dtype=np.float64)
        for tree, _, ids in self._blocks:
            d, j = tree.query(xa)
            if d < best_d or (d == best_d and ids[j] < best_i):
                best_d, best_i = float(d), int(ids[j])
        if self._buf_pts:
            b = np.asarray(self._buf_pts)
            dd = np.sqrt(((b - xa) ** 2).sum(axis=1))
            j = int(np.argmin(dd))
            if dd[j] < best_d or (dd[j] == best_d and self._buf_ids[j] < best_i):
                best_d, best_i = float(dd[j]), self._buf_ids[j]
        return best_d, best_i

    def query_many(self, xs: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Vectorised :meth:`query` for points of shape (m, dim): distances (m,) and ids (m,)."""
        m = len(xs)
        best_d = np.full(m, np.inf)
        best_i = np.full(m, -1, dtype=np.int64)
        cands = []
        for tree, _, ids in self._blocks:
            d, j = tree.query(xs)
            cands.append((d, ids[j]))
        if self._buf_pts:
            b = np.asarray(self._buf_pts)
            dd = np.sqrt(((xs[:, None, :] - b[None, :, :]) ** 2).sum(axis=2))
            j = np.argmin(dd, axis=1)
            cands.append((dd[np.arange(m), j], np.asarray(self._buf_ids)[j]))
        for d, i in cands:
            better = (d < best_d) | ((d == best_d) & (i < best_i))
            best_d = np.where(better, d, best_d)
            best_i = np.where(better, i, best_i)
        return best_d, best_i
