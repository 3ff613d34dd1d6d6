"""The segment cost of the Hermite model, the objective `near-optimal` and `optimal` use for
``interpolation="hermite"`` (``slerp_proxy.py`` is the slerp one, and the model of this module).

For key-frames ``a < b`` (``L = b - a``), the frames strictly between them at
``s_u = (u - a) / L``, and the error points' positions ``X``, the cost is the
squared error of the best cubic Hermite curve through ``X_a`` and ``X_b`` with
*both end tangents free*::

    cost(a, b) = min_{m_a, m_b} sum_{a<u<b} || X_u - h00 X_a - h01 X_b - h10 m_a - h11 m_b ||^2

(``h.. = h..(s_u)``, tangents in units of the segment). With ``r_u = X_u - h00 X_a - h01 X_b``,
``g_i = sum h1i r_u`` and the 2 x 2 Gram matrix ``G`` of ``(h10, h11)`` over the segment,
``cost = sum |r_u|^2 - g^T G^-1 g``. Every term is a sum over ``u`` of a polynomial of
degree at most 6 in ``s`` times ``X_u``, ``X_u . X_u`` or a constant, so prefix sums of
``(u - c)^p X_u`` (``p <= 3``) give any segment's cost in ``O(D)``.

**How faithful.** The played curve shares one tangent per key between the two
segments that meet there (``hermite.py`` fits them jointly over the whole motion),
so this proxy, which lets each segment choose its own, is a lower bound of the
played error at the same keys, and it ignores the quaternion renormalisation.
It ranks key sets as the played error does where segments are long enough for
their tangents to matter; ``docs/benchmarks.md`` measures the keys it chooses
under the played model.

**Shared tangents.** In tangents per frame (``m = L v``) a segment's error is a
quadratic ``residual - 2 g1.v_a - 2 g2.v_b + G11|v_a|^2 + 2 G12 v_a.v_b + G22|v_b|^2``
(:class:`SegmentTerms`), whose curvatures ``G`` are scalars, the same in every
dimension. The played curve's error at keys ``k_0 < ... < k_K`` is the minimum of
the sum of these over one ``v_j`` per key. Minimising the tangents out key by key
keeps it exact: the best cost up to key ``j`` is ``alpha |v_j|^2 - 2 beta.v_j + gamma``,
and adding the segment to key ``j + 1`` gives, with ``A = alpha + G11`` and
``B = beta + g1``::

    alpha' = G22 - G12^2 / A,   beta' = g2 - (G12 / A) B,   gamma' = gamma + residual - |B|^2 / A

and at the last key ``cost = gamma - |beta|^2 / alpha``
(:meth:`HermiteSegmentCosts.shared_cost`). This *is* the played model's own fit of
the tangents, on the positions instead of the rotation channels; ``near-optimal``
refines its keys on it (``solvers/shared_tangents.py``), the free-tangent ``cost`` being
what the exact programme of ``optimal`` and the own count can afford.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property, lru_cache, reduce

import numpy as np

from .positions import detrended
from .prefix_sums import prefix_sums
from .slerp_kernels import layer_costs_reference

_DEG = 7  # powers of s needed: s^0 .. s^6


def _power_sums(lengths: np.ndarray) -> np.ndarray:
    """``(len, 7)``: ``sum_{j=1}^{L-1} (j/L)^p`` for ``p = 0..6``."""
    most = int(lengths.max(initial=1))
    j = np.arange(1, most, dtype=np.float64)
    out = np.zeros((len(lengths), _DEG))
    for p in range(_DEG):
        cum = np.concatenate([[0.0], np.cumsum(j**p)])  # cum[L-1] = sum_{j<L} j^p
        out[:, p] = cum[np.maximum(lengths - 1, 0)] / np.maximum(lengths, 1).astype(np.float64) ** p
    return out


# the basis as coefficient vectors of s^0..s^3
_H00 = np.array([1.0, 0.0, -3.0, 2.0])
_H01 = np.array([0.0, 0.0, 3.0, -2.0])
_H10 = np.array([0.0, 1.0, -2.0, 1.0])
_H11 = np.array([0.0, 0.0, -1.0, 1.0])
HERMITE_BASIS = np.stack([_H00, _H01, _H10, _H11])  # rows h00, h01, h10, h11; column p: s^p


def _product_sum(p: np.ndarray, q: np.ndarray, sums: np.ndarray) -> np.ndarray:
    """``sum_u p(s_u) q(s_u)`` for cubic polynomials ``p``, ``q`` from the power sums."""
    coef = np.convolve(p, q)  # degree 6
    return sums @ coef


def length_sums(most: int) -> np.ndarray:
    """``(10, M)`` for segment lengths ``0 .. M - 1`` (``M > most``): the sums over a segment's
    inner frames of ``h00 h00, h00 h01, h01 h01, h10 h00, h10 h01, h11 h00, h11 h01, h10 h10,
    h10 h11, h11 h11`` (the last three are the Gram matrix ``G``), in units of the segment."""
    return _length_sums(1 << max(5, int(most).bit_length()))


@lru_cache(maxsize=8)
def _length_sums(size: int) -> np.ndarray:
    sums = _power_sums(np.arange(size))
    pairs = [(_H00, _H00), (_H00, _H01), (_H01, _H01), (_H10, _H00), (_H10, _H01)]
    pairs += [(_H11, _H00), (_H11, _H01), (_H10, _H10), (_H10, _H11), (_H11, _H11)]
    out = np.stack([_product_sum(p, q, sums) for p, q in pairs])
    out.flags.writeable = False
    return out


def _dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
    return np.einsum("...d,...d->...", u, v)


RIDGE = 1e-9  # added to the tangent's curvature: a key with no frame on either side has none
SEGMENT_CHUNK = 256  # segments whose terms shared_cost computes at once


@dataclass(frozen=True)
class SegmentTerms:
    """A segment's error as a quadratic in its end tangents ``m_a``, ``m_b`` (units of the
    segment, or of a frame after :meth:`per_frame`)::

        residual - 2 g1 . m_a - 2 g2 . m_b + G11 |m_a|^2 + 2 G12 m_a . m_b + G22 |m_b|^2
    """

    lengths: np.ndarray
    residual: np.ndarray
    g1: np.ndarray  # (..., D)
    g2: np.ndarray
    G11: np.ndarray
    G12: np.ndarray
    G22: np.ndarray

    def per_frame(self) -> SegmentTerms:
        """The same form in tangents per frame (``m = L v``): what two segments meeting at a key
        share; ``RIDGE`` added to ``G11``, so that the recursion never divides by zero."""
        L = self.lengths.astype(np.float64)
        Lv = L[..., None]
        return SegmentTerms(
            self.lengths,
            self.residual,
            self.g1 * Lv,
            self.g2 * Lv,
            self.G11 * L**2 + RIDGE,
            self.G12 * L**2,
            self.G22 * L**2,
        )


def eliminate(alpha, beta, gamma, residual, g1, g2, G11, G12, G22):  # type: ignore[no-untyped-def]
    """One key of the shared-tangent recursion (module docs): the state ``alpha, beta, gamma`` at a
    segment's first key and the segment's per-frame terms give ``A``, ``B`` and the state at its
    last key."""
    A, B = alpha + G11, beta + g1
    return A, B, G22 - G12**2 / A, g2 - (G12 / A) * B, gamma + residual - B @ B / A


@dataclass(frozen=True)
class _Sums:
    """Prefix sums over frames of ``(u - centre)^q (X_u - mean)`` (``powers[:, q]``, ``q = 0..3``) and
    of ``|X_u - mean|^2``, read at row ``offset + stride u`` (``offset``, ``centre`` and ``mean``
    broadcast against the frames asked for; the motion's own sums have ``stride`` 1 and ``mean`` 0)."""

    powers: np.ndarray  # (rows, 4, D)
    squares: np.ndarray
    offset: np.ndarray | int
    centre: np.ndarray | float
    mean: np.ndarray | float = 0.0
    stride: int = 1

    def row(self, u: np.ndarray) -> np.ndarray:
        """Where the sums over the frames before ``u`` are."""
        return self.offset + self.stride * u


class HermiteSegmentCosts:
    """Costs of segments under the Hermite proxy (module docs), with ``SegmentCosts``'s interface.

    Args:
        x: ``(N, D)`` per-frame features (flattened positions); detrended here.
    """

    combine = "sum"
    tie_break = None

    def __init__(self, x: np.ndarray):
        x = detrended(x)  # a linear trend is played exactly by a cubic Hermite curve: no cost changes
        self.x, self.n = x, len(x)
        self.sq = np.einsum("nd,nd->n", x, x)
        self._block_cache: dict[int, tuple[np.ndarray, np.ndarray, np.ndarray]] = {}

    @cached_property
    def _sums(self) -> _Sums:
        """The motion's own prefix sums, about its centre (``(u - centre)^q`` stays smaller than
        ``u^q``: fewer digits cancel); what :meth:`cost` reads, made when first needed."""
        centre = (self.n - 1) / 2.0
        u = np.arange(self.n, dtype=np.float64) - centre
        powers = np.stack([prefix_sums(self.x * (u**p)[:, None]) for p in range(4)], axis=1)
        return _Sums(powers, prefix_sums(self.sq), 0, centre)

    def _local_sums(self, a: np.ndarray, b: np.ndarray) -> _Sums:
        """Prefix sums that each row of pairs (``a``, ``b`` of shape ``(R, ...)``) reads within one
        block of frames, about the block's centre and less the block's mean: on a long motion
        ``(u - c)^3`` about the motion's centre reaches ``(N/2)^3``, and the difference of two such
        sums loses digits a short segment's error cannot spare (the mean changes no segment's terms:
        ``h00 + h01 = 1``). Blocks of ``2 h`` frames start every ``h`` frames (:meth:`_blocks`), so a
        row spanning at most ``h`` frames lies inside the block where it starts."""
        rows = len(a)
        lo = a.reshape(rows, -1).min(axis=1)
        span = int((b.reshape(rows, -1).max(axis=1) - lo).max(initial=0)) + 1
        # blocks already made serve any row that fits them; else the next power of two
        half = min((h for h in self._block_cache if h >= span), default=1 << max(4, (span - 1).bit_length()))
        powers, squares, means = self._blocks(half)
        block, blocks = lo // half, len(means)
        lead = (1,) * (a.ndim - 1)
        # frame u of block i is its (u - i half)-th: row (u - i half) blocks + i
        offset = (block * (1 - half * blocks)).reshape(rows, *lead)
        centre = (block * half + (2 * half - 1) / 2.0).reshape(rows, *lead)
        return _Sums(powers, squares, offset, centre, means[block].reshape(rows, *lead, -1), blocks)

    def _blocks(self, half: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Prefix sums of ``(u - c)^q (X_u - m)`` ``(rows, 4, D)`` and of ``|X_u - m|^2`` within each
        block of ``2 half`` frames starting every ``half`` frames (``c`` the block's centre, ``m`` its
        mean), the ``j``-th frames of every block side by side (rows ``j blocks .. (j + 1) blocks``:
        ``2 half + 1`` of them, flattened, or ``N + 1`` on a shorter motion), and the means; once for
        each ``half``."""
        if half not in self._block_cache:
            size = min(2 * half, max(self.n, 1))  # no block reads past the motion's last frame
            starts = np.arange(0, max(self.n, 1), half)
            frames = np.minimum(starts + np.arange(size)[:, None], self.n - 1)  # (size, blocks)
            x = self.x[frames]
            means = x.mean(axis=0)
            x -= means
            u = np.arange(size) - (2 * half - 1) / 2.0  # about the centre of the block's 2 half frames
            u_powers = np.stack([u**q for q in range(4)], axis=1)[:, None, :, None]  # (size, 1, 4, 1)
            sums = np.empty((size + 1, len(starts), 4, x.shape[-1]))
            sums[0] = 0.0
            term = np.empty(sums.shape[1:])
            for j in range(size):  # every block at once, one frame at a time (cf. prefix_sums.prefix_sums)
                np.multiply(x[j][:, None, :], u_powers[j], out=term)
                np.add(sums[j], term, out=sums[j + 1])
            squares = np.zeros((size + 1, len(starts)))
            np.cumsum(np.einsum("fbd,fbd->fb", x, x), axis=0, out=squares[1:])
            self._block_cache[half] = (sums.reshape(-1, 4, x.shape[-1]), squares.reshape(-1), means)
        return self._block_cache[half]

    def _moments(self, a: np.ndarray, b: np.ndarray, lengths: np.ndarray, sums: _Sums) -> list[np.ndarray]:
        """``sum_{a<u<b} s_u^p X_u`` for ``p = 0..3``, each of shape ``a.shape + (D,)`` (or broadcast)."""
        ia, ib = sums.row(a + 1), sums.row(b)
        both = sums.powers[ib] - sums.powers[ia]
        raw = [both[..., q, :] for q in range(4)]  # sum (u - c)^q (X_u - mean)
        shift = np.asarray(a - sums.centre)[..., None]  # u - a = (u - c) - (a - c)
        L = np.maximum(lengths, 1).astype(np.float64)[..., None]
        out = []
        binom = [[1], [1, 1], [1, 2, 1], [1, 3, 3, 1]]
        for p in range(4):
            acc = raw[p].copy()
            for q in range(p):
                acc += binom[p][q] * (-shift) ** (p - q) * raw[q]
            out.append(acc / L**p)
        return out

    def terms(self, a: np.ndarray, b: np.ndarray, local: bool = False) -> SegmentTerms:
        """The quadratic form in the two end tangents of each segment ``(a, b)`` (``a < b``,
        broadcast: ``a`` of shape ``(R, W, 1)`` and ``b`` of shape ``(R, 1, W)`` give every pair of
        two windows while each key's rows are gathered once), ``O(D)`` each from prefix sums;
        ``local``: from sums over each row's own frames (:meth:`_local_sums`), the precise ones."""
        a = np.asarray(a, dtype=np.intp)
        b = np.asarray(b, dtype=np.intp)
        prefix = self._local_sums(a, b) if local else self._sums
        lengths = b - a
        sums = _power_sums(np.maximum(lengths, 0).reshape(-1)).reshape(*lengths.shape, _DEG)
        m = self._moments(a, b, lengths, prefix)

        def weighted(poly: np.ndarray) -> np.ndarray:  # sum_u poly(s_u) X_u
            # reduce, not sum(): sum's start of 0 makes the result "ndarray | int" to a type checker
            return reduce(np.add, [c * m[p] for p, c in enumerate(poly) if c])

        xa, xb = self.x[a] - prefix.mean, self.x[b] - prefix.mean
        s00, s01, s11 = (
            _product_sum(_H00, _H00, sums),
            _product_sum(_H00, _H01, sums),
            _product_sum(_H01, _H01, sums),
        )
        w00, w01 = weighted(_H00), weighted(_H01)
        interior = prefix.squares[prefix.row(b)] - prefix.squares[prefix.row(a + 1)]
        sq_a, sq_b = (_dot(xa, xa), _dot(xb, xb)) if local else (self.sq[a], self.sq[b])
        ab = _dot(xa, xb)
        residual = interior - 2 * _dot(w00, xa) - 2 * _dot(w01, xb) + s00 * sq_a + 2 * s01 * ab + s11 * sq_b
        # g_i = sum h1i r_u = sum h1i X_u - X_a sum h1i h00 - X_b sum h1i h01
        g1 = (
            weighted(_H10)
            - _product_sum(_H10, _H00, sums)[..., None] * xa
            - _product_sum(_H10, _H01, sums)[..., None] * xb
        )
        g2 = (
            weighted(_H11)
            - _product_sum(_H11, _H00, sums)[..., None] * xa
            - _product_sum(_H11, _H01, sums)[..., None] * xb
        )
        gram = (
            _product_sum(_H10, _H10, sums),
            _product_sum(_H10, _H11, sums),
            _product_sum(_H11, _H11, sums),
        )
        return SegmentTerms(lengths, residual, g1, g2, *gram)

    def cost(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """Cost of each segment ``(a, b)`` with both end tangents free (broadcast as :meth:`terms`)."""
        t = self.terms(np.atleast_1d(a), np.atleast_1d(b))
        det = t.G11 * t.G22 - t.G12 * t.G12
        fits = t.lengths > 3  # up to two frames between the keys: the free tangents fit them exactly
        safe = np.where(fits & (det > 0), det, 1.0)
        explained = (
            t.G22 * _dot(t.g1, t.g1) - 2 * t.G12 * _dot(t.g1, t.g2) + t.G11 * _dot(t.g2, t.g2)
        ) / safe
        return np.where(fits, np.maximum(t.residual - explained, 0.0), 0.0)

    def shared_cost(self, keys: np.ndarray) -> float:
        """The total cost of ``keys`` with one tangent per key shared by its two segments
        (module docs, "Shared tangents"): the readable reference of ``solvers/shared_tangents.py``."""
        keys = np.asarray(keys, dtype=np.intp)
        if len(keys) < 2:
            return 0.0
        alpha, beta, gamma = 0.0, np.zeros(self.x.shape[1]), 0.0  # nothing before the first key
        starts, ends = keys[:-1, None], keys[1:, None]
        for lo in range(0, len(starts), SEGMENT_CHUNK):  # a row per segment
            t = self.terms(
                starts[lo : lo + SEGMENT_CHUNK], ends[lo : lo + SEGMENT_CHUNK], local=True
            ).per_frame()
            for j in range(len(t.lengths)):
                _, _, alpha, beta, gamma = eliminate(
                    alpha,
                    beta,
                    gamma,
                    t.residual[j, 0],
                    t.g1[j, 0],
                    t.g2[j, 0],
                    t.G11[j, 0],
                    t.G12[j, 0],
                    t.G22[j, 0],
                )
        return float(gamma - beta @ beta / (alpha + RIDGE))

    def frame_errors(self, a: int, b: int) -> np.ndarray:
        """Squared error of each frame ``a..b`` under the segment's best free-tangent curve."""
        if b - a <= 3:
            return np.zeros(max(b - a + 1, 1))
        s = (np.arange(a, b + 1) - a) / (b - a)
        basis = np.stack([np.polyval(h[::-1], s) for h in (_H00, _H01, _H10, _H11)], axis=1)  # (L+1, 4)
        seg = self.x[a : b + 1]
        r = seg - np.outer(basis[:, 0], self.x[a]) - np.outer(basis[:, 1], self.x[b])
        design = basis[1:-1, 2:]
        coef, *_ = np.linalg.lstsq(design, r[1:-1], rcond=None)
        fit = basis[:, 2:] @ coef
        d = r - fit
        d[[0, -1]] = 0.0
        return np.einsum("nd,nd->n", d, d)

    def pair_costs(self, cand: np.ndarray, rows: np.ndarray) -> np.ndarray:
        """The windowed solver's pair costs (free tangents; the shared-tangent windows of
        ``solvers/shared_tangents.py`` are what near-optimal refines hermite keys with)."""
        return layer_costs_reference(self, cand, rows)

    def table_work(self, max_gap: int) -> float:
        """None counted beyond the programme's (``O(N G D)``, as ``optimal`` has always run it)."""
        return 0.0

    def table(self, max_gap: int) -> np.ndarray:
        """``c[a, L-1] = cost(a, a + L)`` for ``L = 1..max_gap``; ``inf`` past the end."""
        n, G = self.n, int(max_gap)
        a = np.repeat(np.arange(n), G)
        b = a + np.tile(np.arange(1, G + 1), n)
        valid = b < n
        out = np.full(n * G, np.inf)
        for lo in range(0, n * G, 1 << 16):  # in chunks: a few (chunk, D) arrays at a time
            sl = slice(lo, min(n * G, lo + (1 << 16)))
            ok = valid[sl]
            part = np.full(ok.shape, np.inf)
            if ok.any():
                part[ok] = self.cost(a[sl][ok], b[sl][ok])
            out[sl] = part
        return out.reshape(n, G)
