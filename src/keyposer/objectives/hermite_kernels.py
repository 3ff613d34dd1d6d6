"""The hermite curve's hand-optimised kernel, beside the plain version it must agree with.

``hermite_window_terms`` computes the per-pair terms of the shared-tangent windows
(``solvers/shared_tangents.py``) for :class:`~keyposer.objectives.hermite_curve.HermiteSegmentCosts`;
``tests/test_kernels.py`` checks it against ``hermite_window_terms_reference`` on random and
real inputs.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from .hermite_curve import HERMITE_BASIS, RIDGE, HermiteSegmentCosts, length_sums


def hermite_window_terms_reference(
    costs: HermiteSegmentCosts, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Per-frame terms of every pair ``(a, b)`` (``a`` ``(R, Wa, 1)``, ``b`` ``(R, 1, Wb)``, from each
    row's block sums): ``g`` ``(R, Wa, Wb, 2, D)`` (``g1``, ``g2``) and ``(R, 4, Wa, Wb)``
    (``residual``, ``G11`` with the ridge, ``G12``, ``G22``): ``costs.terms(a, b, local=True)``
    in tangents per frame. Pairs with ``b <= a`` hold finite values that mean nothing."""
    t = costs.terms(a, np.maximum(b, a + 1), local=True).per_frame()
    g = np.stack(np.broadcast_arrays(t.g1, t.g2), axis=-2)
    return g, np.stack(np.broadcast_arrays(t.residual, t.G11, t.G12, t.G22), axis=1)


@lru_cache(maxsize=1)
def _moment_basis() -> np.ndarray:
    """``(20, 16)``: row ``(j, e)`` (``L^(1 - j) (-delta)^e``), column ``(h, q)``: the coefficient of
    ``raw_q`` in ``sum_u h(s_u) X_u`` for ``h = h00, h01`` (times ``L`` for ``h10``, ``h11``: the
    tangents per frame), ``h[p] C(p, q)`` where ``q = p - e`` and ``L^-p`` (``L^(1 - p)``)."""

    out = np.zeros((5, 4, 4, 4))
    for h in range(4):
        for p in range(4):
            for q in range(p + 1):
                out[p + (1 if h < 2 else 0), p - q, h, q] = math.comb(p, q) * HERMITE_BASIS[h, p]
    return out.reshape(20, 16)


@lru_cache(maxsize=8)
def _length_table(size: int) -> np.ndarray:
    """``(15, size)`` by segment length ``L`` (at least 1): ``s00, s01, s11`` (``hermite_curve.
    length_sums``), ``-L s10_00, -L s10_01, -L s11_00, -L s11_01``, ``L^2 G11 + RIDGE, L^2 G12,
    L^2 G22``, and ``L^1 .. L^-3``: everything of a pair that depends on its length alone."""

    sums = length_sums(size - 1)[:, :size]
    L = np.maximum(np.arange(size), 1).astype(np.float64)
    out = np.concatenate([sums[:3], -L * sums[3:7], L**2 * sums[7:], L ** (1 - np.arange(5))[:, None]])
    out[7] += RIDGE
    out.flags.writeable = False
    return out


def hermite_window_terms(
    costs: HermiteSegmentCosts, a: np.ndarray, b: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`hermite_window_terms_reference`, as one batched matrix product per pair.

    A pair's sums ``sum_u h(s_u) X_u`` for the four basis functions are linear in the
    differences ``raw_q = P_q[b] - P_q[a + 1]`` of the block sums of ``(u - c)^q (X_u - m)``
    (``c``, ``m`` the block's centre and mean): with ``delta = a - c`` and ``L = b - a``, the
    moment ``sum_u s_u^p X_u = L^-p sum_q C(p, q) (-delta)^(p - q) raw_q``. So ``g1``, ``g2``
    (which subtract multiples of ``X_a`` and ``X_b``) and the two sums the residual needs are a
    ``4 x 6`` matrix of coefficients per pair times its vectors ``raw_0..raw_3, X_a, X_b``: one
    product in place of a few dozen passes over ``(pairs, D)`` arrays. The prefix sums are
    gathered once per candidate and differenced before anything multiplies them (multiplying
    first, then subtracting, left 10 to 100 times the reference's error on short segments of a
    20,000-frame random walk). What depends on ``L`` alone comes from a table (:func:`_length_table`).
    """
    a, b = np.asarray(a, dtype=np.intp), np.asarray(b, dtype=np.intp)
    rows, wa, wb = a.shape[0], a.shape[1], b.shape[2]
    sums = costs._local_sums(a, b)
    dims = costs.x.shape[1]
    ia, ib = sums.row(a + 1)[:, :, 0], sums.row(b)[:, 0, :]  # (R, Wa), (R, Wb)
    mean = np.asarray(sums.mean)[:, 0]  # (R, 1, D): the block's, which changes no term
    xa, xb = costs.x[a[:, :, 0]] - mean, costs.x[b[:, 0, :]] - mean
    lengths = np.maximum(b - a, 1)  # (R, Wa, Wb); pairs with b <= a are the caller's to mask
    size = 1 << max(5, int(lengths.max()).bit_length())
    by_length = np.moveaxis(_length_table(size)[:, lengths], 0, -1)  # (R, Wa, Wb, 15)
    s00, s01, s11 = by_length[..., 0], by_length[..., 1], by_length[..., 2]
    minus_delta = np.asarray(sums.centre - a, dtype=np.float64)  # (R, Wa, 1)
    # sum_u h(s_u) X_u for h = h00, h01 (for the residual), then g1, g2 per frame:
    # g_j = L (sum_q K_jq raw_q - S(h1j, h00) X_a - S(h1j, h01) X_b), one product of a pair's
    # coefficients with its vectors [raw_0..raw_3, X_a, X_b]; raw_q first: the difference of two
    # prefix sums, taken before anything multiplies them, keeps the digits of a short segment
    vectors = np.empty((rows, wa, wb, 6, dims))
    np.subtract(sums.powers[ib][:, None], sums.powers[ia][:, :, None], out=vectors[..., :4, :])
    vectors[..., 4, :] = xa[:, :, None]
    vectors[..., 5, :] = xb[:, None]
    coef = np.zeros(lengths.shape + (4, 6))  # [..., h, q]: h = h00, h01, h10, h11 (HERMITE_BASIS' order)
    # K_hq = sum_p h[p] C(p, q) (-delta)^(p - q) L^-p: every power of L and of -delta, then one product
    scales = by_length[..., 10:, None] * (minus_delta[..., None] ** np.arange(4))[..., None, :]
    coef[..., :4] = (scales.reshape(lengths.shape + (20,)) @ _moment_basis()).reshape(lengths.shape + (4, 4))
    coef[..., 2:, 4:] = by_length[..., 3:7].reshape(lengths.shape + (2, 2))
    sums_ab = np.matmul(coef, vectors)  # (R, Wa, Wb, 4, D)
    w00, w01, g = sums_ab[..., 0, :], sums_ab[..., 1, :], sums_ab[..., 2:, :]
    interior = sums.squares[ib][:, None, :] - sums.squares[ia][:, :, None]
    sq_a = np.einsum("rad,rad->ra", xa, xa)[:, :, None]
    sq_b = np.einsum("rbd,rbd->rb", xb, xb)[:, None, :]
    ab = np.matmul(xa, xb.transpose(0, 2, 1))
    residual = interior - 2 * np.einsum("rabd,rad->rab", w00, xa) - 2 * np.einsum("rabd,rbd->rab", w01, xb)
    residual += s00 * sq_a + 2 * s01 * ab + s11 * sq_b
    quadratic = np.empty((rows, 4, wa, wb))
    quadratic[:, 0] = residual
    quadratic[:, 1:] = np.moveaxis(by_length[..., 7:10], -1, 1)
    return g, quadratic
