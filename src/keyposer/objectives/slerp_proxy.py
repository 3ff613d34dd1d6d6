"""The slerp proxy (objective ``mean``): the interpolation error of a segment of frames, the
objective `curve`, `optimal` and `near-optimal` share.

For key-frames ``a < b`` the error of the segment is the total squared
distance, over the frames strictly between them and over every error point,
between the global positions and their linear interpolation from frames ``a``
and ``b``::

    cost(a, b) = sum_{a<u<b} || X_u - (1 - s_u) X_a - s_u X_b ||^2,  s_u = (u-a)/(b-a)

(the tractable proxy of the slerp reconstruction error). Expanding the square,
every term is an entry of the Gram matrix ``X X^T`` near its diagonal, or a
prefix sum of such entries, so the whole table of costs for segment lengths up
to ``G`` takes one banded matrix product (BLAS, ``O(N G D)``) plus ``O(N G)``
elementwise work, instead of ``O(N G D)`` elementwise work.
"""

from __future__ import annotations

import numpy as np
from numpy.lib.stride_tricks import as_strided

from ..motion import AnyMotion
from .positions import detrended
from .prefix_sums import prefix_sums
from .slerp_kernels import layer_costs

_BLOCK = 128  # rows a product: each costs (rows + width) columns, so a narrow band wants few rows


def band_gram(x: np.ndarray, width: int) -> np.ndarray:
    """``g[a, d] = x[a] . x[a + d]`` for ``d = 0..width`` (zero past the end)."""
    n = len(x)
    g = np.zeros((n, width + 1))
    for r0 in range(0, n, _BLOCK):
        r1 = min(n, r0 + _BLOCK)
        c1 = min(n, r1 + width)
        block = np.zeros((r1 - r0, (r1 - r0) + width))
        block[:, : c1 - r0] = x[r0:r1] @ x[r0:c1].T
        s0, s1 = block.strides
        g[r0:r1] = as_strided(block, shape=(r1 - r0, width + 1), strides=(s0 + s1, s1))
    return g


class SegmentCosts:
    """Costs of segments for one motion, from its error-point positions.

    Args:
        x: ``(N, D)`` per-frame features (flattened positions); centred here.
    """

    combine = "sum"
    tie_break = None

    def __init__(self, x: np.ndarray):
        x = detrended(x)  # no cost changes; the prefix sums below stay small
        n = len(x)
        t = np.arange(n, dtype=np.float64)
        self.x = x
        self.n = n
        self.sq = np.einsum("nd,nd->n", x, x)
        self.prefix_sq = prefix_sums(self.sq)
        self.prefix_x = prefix_sums(x)
        self.prefix_tx = prefix_sums(x * t[:, None])

    @classmethod
    def of_motion(cls, motion: AnyMotion) -> SegmentCosts:
        return cls(motion.selection_points().reshape(motion.n_frames, -1))

    # -- a few segments ----------------------------------------------------
    def cost(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """Cost of each segment ``(a[i], b[i])`` (``a < b``), ``O(D)`` each from prefix sums."""
        a = np.atleast_1d(np.asarray(a, dtype=np.intp))
        b = np.atleast_1d(np.asarray(b, dtype=np.intp))
        L = (b - a).astype(np.float64)
        safe = np.maximum(L, 1.0)
        a1 = np.minimum(a + 1, b)
        inner = self.prefix_x[b] - self.prefix_x[a1]  # sum of x_u, a < u < b
        # sum of s_u x_u, then of (1 - s_u) x_u
        toward_b = (self.prefix_tx[b] - self.prefix_tx[a1] - a[:, None] * inner) / safe[:, None]
        toward_a = inner - toward_b
        xa, xb = self.x[a], self.x[b]
        sum_s = (L - 1) / 2
        sum_s2 = (L - 1) * (2 * L - 1) / (6 * safe)
        c = (
            (self.prefix_sq[b] - self.prefix_sq[a1])
            - 2 * np.einsum("nd,nd->n", toward_a, xa)
            - 2 * np.einsum("nd,nd->n", toward_b, xb)
            + sum_s2 * (self.sq[a] + self.sq[b])
            + 2 * (sum_s - sum_s2) * np.einsum("nd,nd->n", xa, xb)
        )
        return np.where(L > 1, np.maximum(c, 0.0), 0.0)

    def frame_errors(self, a: int, b: int) -> np.ndarray:
        """Squared error of each frame ``a..b`` (zero at the ends)."""
        if b <= a + 1:
            return np.zeros(max(b - a + 1, 1))
        s = (np.arange(a, b + 1) - a) / (b - a)
        interp = (1 - s)[:, None] * self.x[a] + s[:, None] * self.x[b]
        d = self.x[a : b + 1] - interp
        return np.einsum("nd,nd->n", d, d)

    def pair_costs(self, cand: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The windowed solver's pair costs, by the hand-expanded kernel (``slerp_kernels.py``)."""
        return layer_costs(self, cand, rows)

    # -- the whole table ---------------------------------------------------
    def table_work(self, max_gap: int) -> float:
        """None beyond the programme's (one banded product: ``O(N G D)``, as the programme's ``N G k``)."""
        return 0.0

    def table(self, max_gap: int) -> np.ndarray:
        """``c[a, L-1] = cost(a, a + L)`` for ``L = 1..max_gap``; ``inf`` past the end."""
        n, G = self.n, int(max_gap)
        g = band_gram(self.x, G)  # g[a, d] = x_a . x_{a+d}
        d = np.arange(1, G + 1)
        # forward sums from a: F0[a, L-1] = sum_{d=1}^{L-1} g[a, d], F1 likewise weighted by d
        f0 = np.zeros((n, G))
        f1 = np.zeros((n, G))
        f0[:, 1:] = np.cumsum(g[:, 1:G], axis=1)
        f1[:, 1:] = np.cumsum(g[:, 1:G] * d[: G - 1], axis=1)
        # backward sums from b = a + L: h[b, e] = x_{b-e} . x_b = g[b-e, e]
        rows = np.arange(n)[:, None] - d[None, : G - 1]
        h = np.where(rows >= 0, g[np.clip(rows, 0, None), d[None, : G - 1]], 0.0)
        b0 = np.zeros((n, G))
        b1 = np.zeros((n, G))
        b0[:, 1:] = np.cumsum(h, axis=1)
        b1[:, 1:] = np.cumsum(h * d[: G - 1], axis=1)

        a = np.arange(n)[:, None]
        b = a + d[None, :]
        valid = b < n
        bc = np.minimum(b, n - 1)
        L = d[None, :].astype(np.float64)
        sum_s = (L - 1) / 2
        sum_s2 = (L - 1) * (2 * L - 1) / (6 * L)  # = sum (1 - s_u)^2 too, by symmetry
        interior_sq = self.prefix_sq[bc] - self.prefix_sq[np.minimum(a + 1, bc)]
        toward_a = f0 - f1 / L  # sum_u (1 - s_u) x_u . x_a
        col = d[None, :] - 1
        toward_b = b0[bc, col] - b1[bc, col] / L  # sum_u s_u x_u . x_b  (u = b - e, s_u = 1 - e/L)
        gab = g[:, 1:]
        cost = (
            interior_sq
            - 2 * toward_a
            - 2 * toward_b
            + sum_s2 * self.sq[:, None]
            + 2 * (sum_s - sum_s2) * gab
            + sum_s2 * self.sq[bc]
        )
        cost = np.maximum(cost, 0.0)
        cost[~valid] = np.inf
        return cost
