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
segment length (every pair of one length shares its interpolation weights); under slerp ``O(L)`` a
pair from the band of the Gram matrix (:meth:`WorstFrameCosts._linear_worst`; every segment from
one frame at once for the threshold walk, :meth:`LinearWorstFrameCosts.reach`). Key sets of the same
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
        self._band = np.zeros((self.n, 1))  # g[a, d] = x_a . x_{a+d}, widened as segments need
        self._weights: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    def _gram(self, width: int) -> np.ndarray:
        """The band of the Gram matrix up to ``width`` frames apart (``O(N width D)``, kept)."""
        if self._band.shape[1] <= width:
            self._band = band_gram(self.x, max(width, 2 * (self._band.shape[1] - 1)))
        return self._band

    def cost(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """The worst frame's squared error of each segment ``(a[i], b[i])`` (``a < b``)."""
        a = np.atleast_1d(np.asarray(a, dtype=np.intp))
        b = np.atleast_1d(np.asarray(b, dtype=np.intp))
        out = np.zeros(len(a))
        lengths = b - a
        order = np.argsort(lengths, kind="stable")
        values, starts = np.unique(lengths[order], return_index=True)
        ends = np.append(starts[1:], len(order))
        if not self.hermite and len(values):
            self._gram(int(values[-1]))
        for length, lo, hi in zip(values, starts, ends, strict=True):
            if length < (4 if self.hermite else 2):  # no frame between, or the free tangents fit them
                continue
            if not self.hermite:
                for c in range(lo, hi, max(1, CHUNK // int(length))):
                    pick = order[c : min(hi, c + max(1, CHUNK // int(length)))]
                    out[pick] = self._linear_worst(a[pick], int(length))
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

    def _linear_worst(self, a: np.ndarray, length: int) -> np.ndarray:
        """The worst frame of segments ``(a, a + L)`` under linear interpolation, from the Gram band
        (``O(L)`` a segment, no ``D``): with ``s = o / L`` the error of frame ``a + o`` is
        ``|x_{a+o}|^2 + (1-s)^2 |x_a|^2 + s^2 |x_b|^2 - 2 (1-s) g[a, o] - 2 s g[a+o, L-o]
        + 2 s (1-s) g[a, L]``."""
        g, sq = self._band, self.tie_break.sq
        o, s, ends_weights = self._linear_weights(length)
        rows = a[:, None] + o  # the frames between
        e = sq[rows]
        e -= (2 * (1 - s)) * g[a[:, None], o]
        e -= (2 * s) * g[rows, length - o]
        # the ends' part: per pair three numbers, per frame three weights
        e += np.stack([sq[a], sq[a + length], g[a, length]], axis=1) @ ends_weights
        return np.maximum(e.max(axis=1), 0.0)

    def _linear_weights(self, length: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The offsets ``o = 1..L-1``, ``s = o / L`` and the end keys' weights ``(1-s)^2, s^2,
        2 s (1-s)`` ``(3, L-1)`` of :meth:`_linear_worst`, kept per length."""
        if length not in self._weights:
            o = np.arange(1, length)
            s = o / length
            self._weights[length] = o, s, np.stack([(1 - s) ** 2, s**2, 2 * s * (1 - s)])
        return self._weights[length]

    def frame_errors(self, a: int, b: int) -> np.ndarray:
        """Squared error of each frame ``a..b`` (zero at the ends): the tie-break's, frame by frame."""
        return self.tie_break.frame_errors(a, b)

    def pair_costs(self, cand: np.ndarray, rows: np.ndarray) -> np.ndarray:
        return layer_costs_reference(self, cand, rows)

    def table_work(self, max_gap: int) -> float:
        """Every frame of every segment, ``N G^2``, at about 2.5 of the programme's steps a frame (from
        the Gram band; under hermite each frame is played, ``D`` times that)."""
        work = 2.5 * self.n * max_gap**2
        return work * self.x.shape[1] if self.hermite else work

    def table(self, max_gap: int) -> np.ndarray:
        """``c[a, L-1] = cost(a, a + L)`` for ``L = 1..max_gap``; ``inf`` past the end."""
        n, G = self.n, int(max_gap)
        a = np.repeat(np.arange(n), G)
        b = a + np.tile(np.arange(1, G + 1), n)
        out = np.full(n * G, np.inf)
        valid = b < n
        out[valid] = self.cost(a[valid], b[valid])
        return out.reshape(n, G)


class LinearWorstFrameCosts(WorstFrameCosts):
    """:class:`WorstFrameCosts` under slerp (linear interpolation of the positions), with the
    threshold walk's ``reach``: every segment from one frame at once. (Under hermite each length's
    free tangents are a fit of their own, ``O(L D)`` a segment: the walk would cost five to fifteen
    times the windows it seeds, and near-optimal's windows start from the key density there.)"""

    def __init__(self, x: np.ndarray):
        super().__init__(x, "slerp")
        self._triangle = _Triangle(1)

    def _rows(self, length: int) -> _Triangle:
        """The triangle of segments up to ``length`` frames (widened as needed, kept)."""
        if self._triangle.length < length:
            self._triangle = _Triangle(max(length, 2 * self._triangle.length))
        return self._triangle

    def reach(self, a: int, length: int) -> np.ndarray:
        """``cost(a, a + l)`` for ``l = 1..length`` (``solvers/threshold.py``): every frame of every one of
        them in one pass over the Gram band (the terms of :meth:`_linear_worst`)."""
        out = np.zeros(length)
        if length < 2:
            return out
        t, g, sq = self._rows(length), self._gram(length), self.tie_break.sq
        size = length * (length - 1) // 2  # the pairs (l, o) of l <= length: the triangle's first rows
        l, o, s = t.l[:size], t.o[:size], t.s[:size]
        rows = a + o
        e = sq[rows]
        e -= (2 * (1 - s)) * g[a, o]
        e -= (2 * s) * g[rows, l - o]
        e += t.w_a[:size] * sq[a]
        e += t.w_b[:size] * sq[a + l]
        e += t.w_ab[:size] * g[a, l]
        out[1:] = np.maximum.reduceat(e, t.starts[: length - 1])
        return np.maximum(out, 0.0)


class _Triangle:
    """The frames of every segment from one frame, up to ``length`` frames long, in one row:
    ``(l, o)`` for ``l = 2..length``, ``o = 1..l-1`` (``l`` the segment's length, ``o`` the frame's offset),
    with ``s = o / l`` and the end keys' weights of :meth:`WorstFrameCosts._linear_worst`; ``starts``
    where each ``l`` begins. The rows of ``l <= L`` are the first ``L (L-1) / 2``: one triangle serves
    every shorter reach."""

    def __init__(self, length: int):
        self.length = length
        lengths = np.arange(2, length + 1)
        self.l = np.repeat(lengths, lengths - 1)
        self.starts = np.cumsum(np.concatenate([[0], lengths - 1]))[:-1].astype(np.intp)
        self.o = np.arange(len(self.l)) - np.repeat(self.starts, lengths - 1) + 1
        self.s = self.o / self.l
        self.w_a, self.w_b, self.w_ab = (1 - self.s) ** 2, self.s**2, 2 * self.s * (1 - self.s)


def worst_frame_costs(x: np.ndarray, interpolation: str = "slerp") -> WorstFrameCosts:
    """The worst-frame objective of positions ``x`` played by ``interpolation`` (with the walk's
    ``reach`` under slerp)."""
    return LinearWorstFrameCosts(x) if interpolation == "slerp" else WorstFrameCosts(x, interpolation)
