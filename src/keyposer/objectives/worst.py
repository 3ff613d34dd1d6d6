"""The worst frame (objective ``worst``): keys that make the worst-rebuilt frame as good as it can be.

The objective of Salient Poses (Roberts et al. 2019): for key-frames ``a < b`` the cost of the
segment is the largest error of the frames strictly between them, and the segments combine by
max along the keys::

    cost(a, b) = max_{a<u<b} || X_u - P_u(a, b) ||^2,      E(keys) = max_j cost(k_j, k_{j+1})

where ``P_u(a, b)`` is the proxy's playback of frame ``u`` from the two keys: linear
interpolation of the positions under slerp (``slerp_proxy.py``), the best cubic Hermite curve with
free end tangents under hermite (``hermite_curve.py``: least squares over the frames between,
the curve's tangents, like ``HermiteSegmentCosts``). ``X`` are the error points' positions (for
near-optimal, their principal components), so a frame's error is the squared distance summed over
its points: the worst frame of ``max_frame_position_error``, by its RMS over points rather than
its mean. Exact: each pair's frames are played and the largest kept, ``O(L D)`` a pair, batched by
segment length (every pair of one length shares its interpolation weights). Key sets of the same
worst segment are ordered by the ``mean`` objective's sum (``tie_break``), so the keys away from
the worst segment still go where they rebuild the motion best.
"""

from __future__ import annotations

import numpy as np

from .hermite_curve import HERMITE_BASIS, HermiteSegmentCosts
from .slerp_kernels import layer_costs_reference
from .slerp_proxy import SegmentCosts, band_gram

CHUNK = 1 << 20  # numbers of (pairs, frames, D) held at once


class WorstFrameCosts:
    """Costs of segments under the worst-frame objective (module docs), for ``(N, D)`` positions
    ``x`` played by ``interpolation`` (``slerp``: linear; ``hermite``: free-tangent curves)."""

    combine = "max"

    def __init__(self, x: np.ndarray, interpolation: str = "slerp"):
        self.tie_break: SegmentCosts | HermiteSegmentCosts = (
            HermiteSegmentCosts(x) if interpolation == "hermite" else SegmentCosts(x)
        )
        self.x, self.n = self.tie_break.x, self.tie_break.n  # detrended: no frame's error changes
        self.hermite = interpolation == "hermite"

    def cost(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """The worst frame's squared error of each segment ``(a[i], b[i])`` (``a < b``)."""
        a = np.atleast_1d(np.asarray(a, dtype=np.intp))
        b = np.atleast_1d(np.asarray(b, dtype=np.intp))
        out = np.zeros(len(a))
        lengths = b - a
        order = np.argsort(lengths, kind="stable")
        values, starts = np.unique(lengths[order], return_index=True)
        ends = np.append(starts[1:], len(order))
        for length, lo, hi in zip(values, starts, ends, strict=True):
            if length < (4 if self.hermite else 2):  # no frame between, or the free tangents fit them
                continue
            weights, projection = self._playback(int(length))
            per_chunk = max(1, CHUNK // (int(length) * self.x.shape[1]))
            for c in range(lo, hi, per_chunk):
                pick = order[c : min(hi, c + per_chunk)]
                out[pick] = self._worst(a[pick], int(length), weights, projection)
        return out

    def _playback(self, length: int) -> tuple[np.ndarray, tuple[np.ndarray, np.ndarray] | None]:
        """The end keys' weights of each frame between (``(2, L-1)``) and, under hermite, the free
        tangents' least-squares fit: the basis of the tangents ``(L-1, 2)`` and its pseudo-inverse."""
        s = np.arange(1, length) / length
        if not self.hermite:
            return np.stack([1 - s, s]), None
        basis = np.stack([np.polyval(h[::-1], s) for h in HERMITE_BASIS])  # (4, L-1): h00 h01 h10 h11
        design = basis[2:].T
        return basis[:2], (design, np.linalg.pinv(design))

    def _worst(
        self, a: np.ndarray, length: int, weights: np.ndarray, fit: tuple[np.ndarray, np.ndarray] | None
    ) -> np.ndarray:
        d = self.x[a[:, None] + np.arange(1, length)]  # (P, L-1, D): the frames between
        d -= weights[0][None, :, None] * self.x[a][:, None]
        d -= weights[1][None, :, None] * self.x[a + length][:, None]
        if fit is not None:  # less the tangents' least-squares fit of what the ends leave
            design, inverse = fit
            d -= np.matmul(design, np.matmul(inverse, d))
        return np.einsum("pud,pud->pu", d, d).max(axis=1)

    def frame_errors(self, a: int, b: int) -> np.ndarray:
        """Squared error of each frame ``a..b`` (zero at the ends): the tie-break's, frame by frame."""
        return self.tie_break.frame_errors(a, b)

    def pair_costs(self, cand: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return layer_costs_reference(self, cand, rows)

    def table_work(self, max_gap: int) -> float:
        """Every frame of every segment: ``N G^2 / 2`` (slerp, from the Gram band), times ``D`` under
        hermite (each frame played)."""
        work = self.n * max_gap**2 / 2
        return work * self.x.shape[1] if self.hermite else work

    def table(self, max_gap: int) -> np.ndarray:
        """``c[a, L-1] = cost(a, a + L)`` for ``L = 1..max_gap``; ``inf`` past the end."""
        if not self.hermite:
            return self._linear_table(int(max_gap))
        n, G = self.n, int(max_gap)
        a = np.repeat(np.arange(n), G)
        b = a + np.tile(np.arange(1, G + 1), n)
        out = np.full(n * G, np.inf)
        valid = b < n
        out[valid] = self.cost(a[valid], b[valid])
        return out.reshape(n, G)

    def _linear_table(self, G: int) -> np.ndarray:
        """:meth:`table` under slerp from the band of the Gram matrix, ``g[a, d] = x_a . x_{a+d}``
        (``O(N G D)`` once, then ``O(N G^2)``): with ``s = o / L`` the error of frame ``a + o`` is
        ``|x_{a+o}|^2 + (1-s)^2 |x_a|^2 + s^2 |x_b|^2 - 2 (1-s) g[a, o] - 2 s g[a+o, L-o]
        + 2 s (1-s) g[a, L]`` for ``b = a + L``."""
        n = self.n
        g = band_gram(self.x, G)
        sq = self.tie_break.sq
        out = np.full((n, G), np.inf)
        out[:, 0] = 0.0
        for L in range(2, min(G, n - 1) + 1):
            a = np.arange(n - L)[:, None]
            o = np.arange(1, L)[None, :]
            s = o / L
            e = (
                sq[a + o]
                + (1 - s) ** 2 * sq[a]
                + s**2 * sq[a + L]
                - 2 * (1 - s) * g[a, o]
                - 2 * s * g[a + o, L - o]
                + 2 * s * (1 - s) * g[a, L]
            )
            out[: n - L, L - 1] = np.maximum(e.max(axis=1), 0.0)
        out[n - 1 :, 0] = np.inf  # no segment starts at the last frame
        return out
