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
one frame at once for the threshold walk, :meth:`LinearWorstFrameCosts.reach`), the band at most
``BAND`` numbers wide in all (longer segments, a few keys on a long take, played as under hermite,
``O(L D)``). Key sets of the same
worst segment are ordered by the ``mean`` objective's sum (``tie_break``), so the keys away from
the worst segment still go where they rebuild the motion best.
"""

from __future__ import annotations

import functools

import numpy as np

from .hermite_curve import HERMITE_BASIS, HermiteSegmentCosts
from .slerp_proxy import SegmentCosts, band_gram

CHUNK = 1 << 20  # numbers of (pairs, frames, D) held at once
BAND = 1 << 24  # numbers of the Gram band held at most (N x its width: 128 MB)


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
        self._sq = np.ascontiguousarray(self.tie_break.sq, dtype=np.float64)  # |x_a|^2
        self.widest = max(2, BAND // self.n)  # the longest segment played from the band

    def _gram(self, width: int) -> np.ndarray:
        """The band of the Gram matrix up to ``width`` frames apart (``O(N width D)``, kept)."""
        if self._band.shape[1] <= width:
            self._band = band_gram(self.x, max(width, min(self.widest, 2 * (self._band.shape[1] - 1))))
        return self._band

    def cost(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """The worst frame's squared error of each segment ``(a[i], b[i])`` (``a < b``)."""
        a = np.atleast_1d(np.asarray(a, dtype=np.intp))
        b = np.atleast_1d(np.asarray(b, dtype=np.intp))
        out = np.zeros(len(a))
        if not len(a):
            return out
        lengths = b - a
        order = np.argsort(lengths, kind="stable")
        values, starts = np.unique(lengths[order], return_index=True)
        ends = np.append(starts[1:], len(order))
        banded = values[values <= self.widest]
        if not self.hermite and len(banded):
            self._gram(int(banded[-1]))
        for length, lo, hi in zip(values, starts, ends, strict=True):
            if length < (4 if self.hermite else 2):  # no frame between, or the free tangents fit them
                continue
            if not self.hermite and length <= self.widest:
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
        tangents' least-squares fit: the basis of the tangents ``(L-1, 2)`` and its pseudo-inverse
        (under slerp :meth:`_linear_worst` plays the frames from the Gram band, but for segments
        longer than ``widest``: the band would hold ``N x L`` numbers)."""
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
        (``O(L)`` a segment, no ``D``). With ``s = o / L``, ``r = x_{a+o} - x_a`` and ``d = x_b - x_a``
        the error of frame ``a + o`` is ``|r - s d|^2 = |r|^2 + 2 s (s |d|^2 / 2 - r . d)``, where

            |r|^2 = |x_{a+o}|^2 - 2 g[a, o] + |x_a|^2,     |d|^2 = |x_b|^2 - 2 g[a, L] + |x_a|^2,
            -r . d = (g[a, o] - |x_a|^2) - g[a+o, L-o] + g[a, L]

        (:func:`_near_terms` the parts of frame ``a + o`` that do not depend on ``L``). The terms of
        frame ``a + o`` are views of ``|x|^2`` and the band with a row per start frame
        (:meth:`_by_start`), so a segment's frames are one row of each, and consecutive starts (the
        exact programme's table) a slice, not a gather."""
        pick: slice | np.ndarray = a
        if a[-1] - a[0] == len(a) - 1 and bool((np.diff(a) == 1).all()):
            pick = slice(int(a[0]), int(a[-1]) + 1)
        return self._rows_worst(pick, a, length)

    def _rows_worst(
        self,
        pick: slice | np.ndarray,
        a: np.ndarray,
        length: int,
        near: tuple[np.ndarray, np.ndarray] | None = None,
    ) -> np.ndarray:
        """:meth:`_linear_worst` of the starts ``a``, rows ``pick`` of :meth:`_by_start` (a slice
        where ``a`` are consecutive); ``near``: their :func:`_near_terms` up to this length, where
        known (the table's, computed once for every length)."""
        two_s, half_s = _linear_weights(length)
        g, sq = self._band, self._sq
        at_u, at_start, at_end = self._by_start(length)
        to_start, lift = _near_terms(at_u[pick], at_start[pick], sq[a]) if near is None else near
        g_ab = g[a, length]
        span = (sq[a + length] - 2 * g_ab) + sq[a]  # |d|^2
        # elementwise, term by term (not a matrix product: a pair's cost must not depend on the
        # pairs costed with it); five passes over the frames, where the expanded square took ten
        e = np.subtract(lift, at_end[pick])
        e += g_ab[:, None]
        e += np.multiply.outer(span, half_s)
        e *= two_s
        e += to_start
        return np.maximum(e.max(axis=1), 0.0)

    def _by_start(self, length: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(N - L, L - 1)`` views, row ``a``, column ``o - 1``: ``|x_{a+o}|^2``, ``g[a, o]`` and
        ``g[a+o, L-o]`` (the band's anti-diagonal: one row down is one column left), for every
        segment ``(a, a + L)`` in the motion; strided views of ``|x|^2`` and the band, no copies."""
        g, sq = self._band, self._sq
        rows, s0, s1, step = self.n - length, g.strides[0], g.strides[1], sq.strides[0]
        shape = (rows, length - 1)
        return (
            np.ndarray(shape, np.float64, sq, step, (step, step)),
            np.ndarray(shape, np.float64, g, s1, (s0, s1)),
            np.ndarray(shape, np.float64, g, s0 + (length - 1) * s1, (s0, s0 - s1)),
        )

    def around(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        """``cost(lo, p)`` and ``cost(p, hi)`` for every ``p`` strictly between: a key's two
        segments at each place between its neighbours (``solvers/descent.py``)."""
        p = np.arange(lo + 1, hi)
        return self.cost(np.full(len(p), lo), p), self.cost(p, np.full(len(p), hi))

    def frame_errors(self, a: int, b: int) -> np.ndarray:
        """Squared error of each frame ``a..b`` (zero at the ends): the tie-break's, frame by frame."""
        return self.tie_break.frame_errors(a, b)

    def pair_costs(self, cand: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """:func:`~.slerp_kernels.layer_costs_reference`, each distinct pair costed once (a segment
        costs ``O(L)`` here, and the windows repeat pairs: the frames a window leaves out are given
        as the key's own, and the end keys' every candidate is the end frame)."""
        a, b = np.broadcast_arrays(cand[rows][:, :, None], cand[rows + 1][:, None, :])
        out = np.full(a.shape, np.inf)
        valid = b > a
        pairs, index = np.unique(a[valid] * self.n + b[valid], return_inverse=True)
        out[valid] = self.cost(pairs // self.n, pairs % self.n)[index]
        return out

    def table_work(self, max_gap: int) -> float:
        """Every frame of every segment, ``N G^2``, at about 2.5 of the programme's steps a frame (from
        the Gram band; under hermite each frame is played, ``D`` times that)."""
        work = 2.5 * self.n * max_gap**2
        return work * self.x.shape[1] if self.hermite else work

    def table(self, max_gap: int) -> np.ndarray:
        """``c[a, L-1] = cost(a, a + L)`` for ``L = 1..max_gap``; ``inf`` past the end (under slerp each
        length's starts a slice of :meth:`_by_start`'s views)."""
        n, G = self.n, int(max_gap)
        if not self.hermite:
            table = np.full((n, G), np.inf)
            table[: n - 1, 0] = 0.0  # neighbours: no frame between
            longest = min(G, n - 1)
            if longest < 2:
                return table
            g = self._gram(longest)
            # |x_{a+o}|^2 for o = 1..longest-1 (zero past the last frame: no segment reads those)
            padded = np.concatenate([self._sq, np.zeros(longest)])
            at_u = np.lib.stride_tricks.as_strided(
                padded[1:], (n, longest - 1), (padded.strides[0],) * 2, writeable=False
            )
            block = max(1, CHUNK // longest)  # start frames at a time, every length of each
            for lo in range(0, n - 2, block):
                hi = min(n - 2, lo + block)
                to_start, lift = _near_terms(at_u[lo:hi], g[lo:hi, 1:longest], self._sq[lo:hi])
                for length in range(2, longest + 1):
                    top = min(hi, n - length)
                    if top <= lo:
                        break
                    near = (to_start[: top - lo, : length - 1], lift[: top - lo, : length - 1])
                    starts = np.arange(lo, top)
                    table[lo:top, length - 1] = self._rows_worst(slice(lo, top), starts, length, near)
            return table
        a = np.repeat(np.arange(n), G)
        b = a + np.tile(np.arange(1, G + 1), n)
        out = np.full(n * G, np.inf)
        valid = b < n
        out[valid] = self.cost(a[valid], b[valid])
        return out.reshape(n, G)


@functools.lru_cache(maxsize=4096)
def _linear_weights(length: int) -> tuple[np.ndarray, np.ndarray]:
    """``2 s`` and ``s / 2`` for ``s = o / L``, ``o = 1..L-1``, of :meth:`WorstFrameCosts._linear_worst`
    (read-only, kept per length: every motion's are alike)."""
    s = np.arange(1, length) / length
    two_s, half_s = 2 * s, s / 2
    two_s.flags.writeable = half_s.flags.writeable = False
    return two_s, half_s


def _near_terms(u_sq: np.ndarray, g_au: np.ndarray, a_sq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The parts of frame ``u = a + o``'s error (:meth:`WorstFrameCosts._linear_worst`) that do not
    depend on the segment's end: ``|x_u - x_a|^2`` and ``x_a . x_u - |x_a|^2``, from ``|x_u|^2``,
    ``g[a, o]`` (rows ``a``, columns ``o - 1``) and ``|x_a|^2``. Elementwise, in one order, wherever
    they are computed: the table's and a few segments' costs agree to the last bit."""
    to_start = u_sq - 2 * g_au
    to_start += a_sq[:, None]
    return to_start, g_au - a_sq[:, None]


class LinearWorstFrameCosts(WorstFrameCosts):
    """:class:`WorstFrameCosts` under slerp (linear interpolation of the positions), with the
    threshold walk's ``reach``: every segment from one frame at once. (Under hermite each length's
    free tangents are a fit of their own, ``O(L D)`` a segment: the walk would cost five to fifteen
    times the windows it seeds, and near-optimal's windows start from the key density there.)"""

    def __init__(self, x: np.ndarray):
        super().__init__(x, "slerp")
        self._square = _Square(1)
        self._backwards: LinearWorstFrameCosts | None = None  # for :meth:`around`

    def reach(self, a: int, length: int, known: np.ndarray | None = None) -> np.ndarray:
        """``cost(a, a + l)`` for ``l = 1..length`` (``solvers/threshold.py``): the terms of
        :meth:`_linear_worst` as ``(l, o)`` matrices, ``o < l`` kept, no gathers: ``|x_{a+o}|^2``
        and ``g[a, o]`` rows, ``|x_{a+l}|^2`` and ``g[a, l]`` columns, and ``g[a+o, l-o]`` a strided
        view of the band (one more ``l`` is one column right, one more ``o`` one row down and one
        column left). ``known``: the costs of the first segments, from an earlier reach of ``a``;
        only the rows of the longer ones are computed (each row on its own: the same numbers)."""
        done = 1 if known is None else max(1, len(known))  # rows l <= done are not computed
        out = np.zeros(length)
        if known is not None:
            out[:done] = known[:done]
        if length <= done:
            return out
        if self._square.length < length:
            self._square = _Square(max(length, 2 * self._square.length))
        g, sq, m = self._gram(length), self._sq, self._square
        L, s0, s1 = length, g.strides[0], g.strides[1]
        # rows l = done+1..L (row r: l = r + 2), columns o = 1..L-1: g[a+o, l-o] starts at g[a+1, 1]
        r0, cols = done - 1, slice(0, L - 1)
        rows = slice(r0, L - 1)
        skew = np.ndarray((L - 1 - r0, L - 1), np.float64, g, (a + 1) * s0 + s1 + r0 * s1, (s1, s0 - s1))
        e = skew * m.two_s[rows, cols]
        np.subtract(sq[a + 1 : a + L], e, out=e)
        e -= m.two_rest[rows, cols] * g[a, 1:L]
        e += m.w_a[rows, cols] * sq[a]
        e += m.w_b[rows, cols] * sq[a + 2 + r0 : a + L + 1, None]
        e += m.w_ab[rows, cols] * g[a, 2 + r0 : L + 1, None]
        e += m.outside[rows, cols]  # -inf where o >= l
        out[done:] = np.maximum(e.max(axis=1), 0.0)
        return out

    def around(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]:
        """:meth:`WorstFrameCosts.around` as two reaches: from ``lo`` forward, and from ``hi``
        on the motion played backwards (a segment's worst frame of linear interpolation is the
        same either way; that motion's own band, made once when first asked). Neighbours further
        apart than the band is wide are costed one segment at a time, as :meth:`cost` does."""
        width = hi - lo
        if width > self.widest:
            return super().around(lo, hi)
        if self._backwards is None:
            self._backwards = LinearWorstFrameCosts(self.x[::-1])
        left = self.reach(lo, width - 1)
        right = self._backwards.reach(self.n - 1 - hi, width - 1)[::-1]
        return left, right


class _Square:
    """The weights of :meth:`LinearWorstFrameCosts.reach` for segments up to ``length`` frames long:
    ``(length - 1, length - 1)`` matrices over ``l = 2..length`` (rows) and ``o = 1..length-1``
    (columns), ``s = o / l``: ``2 s``, ``2 (1 - s)``, the end keys' ``(1-s)^2, s^2, 2 s (1-s)`` and
    ``-inf`` where ``o >= l`` (no such frame). They depend on ``(l, o)`` alone: the top left corner
    serves every shorter reach."""

    def __init__(self, length: int):
        self.length = length
        lengths = np.arange(2, length + 1)[:, None]
        offsets = np.arange(1, length)[None, :]
        s = np.minimum(offsets / lengths, 1.0)
        self.two_s, self.two_rest = 2 * s, 2 * (1 - s)
        self.w_a, self.w_b, self.w_ab = (1 - s) ** 2, s**2, 2 * s * (1 - s)
        self.outside = np.where(offsets < lengths, 0.0, -np.inf)


def worst_frame_costs(x: np.ndarray, interpolation: str = "slerp") -> WorstFrameCosts:
    """The worst-frame objective of positions ``x`` played by ``interpolation`` (with the walk's
    ``reach`` under slerp)."""
    return LinearWorstFrameCosts(x) if interpolation == "slerp" else WorstFrameCosts(x, interpolation)
