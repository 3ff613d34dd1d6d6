"""The segment cost of the Hermite model, the objective `near-optimal` and `optimal` use for
``interpolation="hermite"`` (``segments.py`` is the slerp one, and the model of this module).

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
"""

from __future__ import annotations

import numpy as np

from .kernels import prefix_sums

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


def _product_sum(p: np.ndarray, q: np.ndarray, sums: np.ndarray) -> np.ndarray:
    """``sum_u p(s_u) q(s_u)`` for cubic polynomials ``p``, ``q`` from the power sums."""
    coef = np.convolve(p, q)  # degree 6
    return sums @ coef


class HermiteSegmentCosts:
    """Costs of segments under the Hermite proxy (module docs), with ``SegmentCosts``'s interface.

    Args:
        x: ``(N, D)`` per-frame features (flattened positions); detrended here.
    """

    def __init__(self, x: np.ndarray):
        x = np.array(x, dtype=np.float64)
        n = len(x)
        t = np.arange(n, dtype=np.float64)
        if n:  # a linear trend is played exactly by a cubic Hermite curve: removing it changes no cost
            x -= x.mean(axis=0)
            tc = t - t.mean()
            if n > 1:
                x -= np.outer(tc, (tc @ x) / (tc @ tc))
        self.x, self.n = x, n
        self.centre = (n - 1) / 2.0  # powers of (u - centre) stay small: fewer digits cancel
        u = t - self.centre
        self.sq = np.einsum("nd,nd->n", x, x)
        self.prefix_sq = prefix_sums(self.sq)
        self.prefix_pow = [prefix_sums(x * (u**p)[:, None]) for p in range(4)]

    def _moments(self, a: np.ndarray, b: np.ndarray, lengths: np.ndarray) -> list[np.ndarray]:
        """``sum_{a<u<b} s_u^p X_u`` for ``p = 0..3``, each of shape ``a.shape + (D,)`` (or broadcast)."""
        raw = [self.prefix_pow[q][b] - self.prefix_pow[q][a + 1] for q in range(4)]  # sum (u - c)^q X_u
        shift = (a - self.centre)[..., None]  # u - a = (u - c) - (a - c)
        L = np.maximum(lengths, 1).astype(np.float64)[..., None]
        out = []
        binom = [[1], [1, 1], [1, 2, 1], [1, 3, 3, 1]]
        for p in range(4):
            acc = raw[p].copy()
            for q in range(p):
                acc += binom[p][q] * (-shift) ** (p - q) * raw[q]
            out.append(acc / L**p)
        return out

    def cost(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """Cost of each segment ``(a, b)`` (``a < b``; broadcast, so that ``a`` of shape ``(R, W, 1)``
        and ``b`` of shape ``(R, 1, W)`` give every pair of two windows while each key's rows are
        gathered once), ``O(D)`` each from prefix sums."""
        a = np.atleast_1d(np.asarray(a, dtype=np.intp))
        b = np.atleast_1d(np.asarray(b, dtype=np.intp))
        lengths = b - a
        sums = _power_sums(np.maximum(lengths, 0).reshape(-1)).reshape(*lengths.shape, _DEG)
        m = self._moments(a, b, lengths)

        def weighted(poly: np.ndarray) -> np.ndarray:  # sum_u poly(s_u) X_u
            return sum(c * m[p] for p, c in enumerate(poly) if c)

        def dot(u: np.ndarray, v: np.ndarray) -> np.ndarray:
            return np.einsum("...d,...d->...", u, v)

        xa, xb = self.x[a], self.x[b]
        s00, s01, s11 = (
            _product_sum(_H00, _H00, sums),
            _product_sum(_H00, _H01, sums),
            _product_sum(_H01, _H01, sums),
        )
        w00, w01 = weighted(_H00), weighted(_H01)
        interior = self.prefix_sq[b] - self.prefix_sq[a + 1]
        sq_a, sq_b, ab = self.sq[a], self.sq[b], dot(xa, xb)
        residual = interior - 2 * dot(w00, xa) - 2 * dot(w01, xb) + s00 * sq_a + 2 * s01 * ab + s11 * sq_b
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
        G11, G12, G22 = (
            _product_sum(_H10, _H10, sums),
            _product_sum(_H10, _H11, sums),
            _product_sum(_H11, _H11, sums),
        )
        det = G11 * G22 - G12 * G12
        fits = lengths > 3  # up to two frames between the keys: the free tangents fit them exactly
        safe = np.where(fits & (det > 0), det, 1.0)
        explained = (G22 * dot(g1, g1) - 2 * G12 * dot(g1, g2) + G11 * dot(g2, g2)) / safe
        return np.where(fits, np.maximum(residual - explained, 0.0), 0.0)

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
