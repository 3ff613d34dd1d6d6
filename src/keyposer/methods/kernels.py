"""Hand-optimised inner loops, each beside the plain version it must agree with.

The algorithms (``segments.py``, ``near_optimal.py``, ``isodata.py``) call the
fast versions; ``tests/test_kernels.py`` checks every fast version against its
reference on random and real inputs. Read the reference to know what a kernel
computes, the fast version to know how it is made quick; ``make bench`` says
how much quicker.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .hermite_segments import HermiteSegmentCosts
    from .segments import SegmentCosts


# -- prefix sums -------------------------------------------------------------


def prefix_sums_reference(a: np.ndarray) -> np.ndarray:
    """Sums over the first axis with a leading zero row: ``p[e] - p[s]`` sums rows ``s..e-1``."""
    a = np.asarray(a, dtype=np.float64)
    out = np.zeros((len(a) + 1,) + a.shape[1:])
    np.cumsum(a, axis=0, out=out[1:])
    return out


def prefix_sums(a: np.ndarray) -> np.ndarray:
    """:func:`prefix_sums_reference`, computed by blocks on wide arrays.

    numpy's ``cumsum`` along the first axis adds one element at a time; for a
    wide array it is faster to scan blocks of ``sqrt(N)`` rows side by side
    (each step one vectorised row addition), then add each block's offset.
    """
    a = np.asarray(a, dtype=np.float64)
    n = len(a)
    width = a[0].size if n else 0
    if a.ndim == 1 or n < 1024 or width < 8:
        return prefix_sums_reference(a)
    out = np.empty((n + 1,) + a.shape[1:])
    out[0] = 0.0
    flat, dst = a.reshape(n, width), out.reshape(n + 1, width)
    size = math.isqrt(n)  # rows per block
    blocks = n // size
    body = dst[1 : 1 + blocks * size].reshape(blocks, size, width)
    src = flat[: blocks * size].reshape(blocks, size, width)
    body[:, 0] = src[:, 0]
    for j in range(1, size):  # every block at once, one row at a time
        np.add(body[:, j - 1], src[:, j], out=body[:, j])
    offsets = np.cumsum(body[:, -1], axis=0)  # the sum of each block and those before it
    body[1:] += offsets[:-1, None, :]
    tail = blocks * size
    if tail < n:
        np.cumsum(flat[tail:], axis=0, out=dst[1 + tail :])
        dst[1 + tail :] += dst[tail]
    return out


# -- the pair costs of near-optimal's windowed programme ---------------------


def passes_until_no_gain(
    best: Callable[[np.ndarray], tuple[np.ndarray, float]], keys: np.ndarray, total: float, max_passes: int
) -> tuple[np.ndarray, float, int]:
    """Windowed passes (``best``: keys -> moved keys and their objective) while the objective falls;
    (keys, objective, passes run)."""
    passes = 0
    for _ in range(max_passes):
        passes += 1
        new, new_total = best(keys)
        if not new_total < total - 1e-12 * max(total, 1.0) or np.array_equal(new, keys):
            break
        keys, total = new, new_total
    return keys, total, passes


def backtrack(cand: np.ndarray, back: np.ndarray, final: np.ndarray) -> tuple[np.ndarray, float]:
    """The keys of a windowed programme's best path: ``back[m, c]`` the candidate of key ``m`` before
    candidate ``c`` of key ``m + 1``, ``final`` the total of each candidate of the last key."""
    k = len(cand)
    path = np.empty(k, dtype=np.intp)
    path[-1] = int(np.argmin(final))
    for m in range(k - 1, 0, -1):
        path[m - 1] = back[m - 1, path[m]]
    return cand[np.arange(k), path], float(final[path[-1]])


def window_candidates(
    keys: np.ndarray, offs: np.ndarray, n: int, pins: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(k, W)`` candidate frames ``keys + offs`` (clipped to the motion) and which are allowed:
    inside the motion, the end frames and ``pins`` only where they are."""
    cand = keys[:, None] + offs[None, :]
    ok = (cand >= 1) & (cand <= n - 2)
    ok[0] = ok[-1] = offs == 0
    ok[np.isin(keys, pins)] = offs == 0
    return np.clip(cand, 0, n - 1), ok


def layer_costs_reference(
    costs: SegmentCosts | HermiteSegmentCosts, cand: np.ndarray, rows: np.ndarray
) -> np.ndarray:
    """Costs of all pairs ``(cand[l, i], cand[l + 1, j])`` for ``l`` in ``rows``: ``(len(rows), W, W)``,
    ``costs.cost`` of each pair (any segment objective); ``inf`` where ``a >= b``."""
    a = cand[rows][:, :, None]
    b = cand[rows + 1][:, None, :]
    a, b = np.broadcast_arrays(a, b)
    out = costs.cost(a.reshape(-1), np.where(b > a, b, a).reshape(-1)).reshape(a.shape)
    out[b <= a] = np.inf
    return out


def layer_costs(costs: SegmentCosts, cand: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """:func:`layer_costs_reference`, with ``SegmentCosts.cost`` expanded so that the five
    a-by-b dot products are batched matrix products and the rest is a few in-place passes.

    Each key's candidates are gathered once, although a key ends one layer and
    starts the next, and ``prefix[c + 1] = prefix[c] + x[c]`` saves the gathers
    at ``a + 1`` (gathers of rows were the slowest part). With ``L = b - a`` and
    ``r = 1/L``: ``sum s^2 = L/3 - 1/2 + r/6`` and ``sum s(1-s) = (L - r)/6``.
    """
    need = np.unique(np.concatenate([rows, rows + 1]))
    c = cand[need]
    xc, pc, tc = costs.x[c], costs.prefix_x[c], costs.prefix_tx[c]
    cf, sqc, psqc = c.astype(np.float64), costs.sq[c], costs.prefix_sq[c]
    hp = np.einsum("kwd,kwd->kw", pc, xc)  # prefix_x[c] . x[c]
    ht = np.einsum("kwd,kwd->kw", tc, xc)  # prefix_tx[c] . x[c]
    ia: slice | np.ndarray
    ib: slice | np.ndarray
    if len(need) == len(rows) + 1:  # consecutive layers (a first pass): views, not copies
        ia, ib = slice(0, -1), slice(1, None)
    else:
        ia, ib = np.searchsorted(need, rows), np.searchsorted(need, rows + 1)
    xa, xb = xc[ia], xc[ib]
    af, bf = cf[ia][..., None], cf[ib][:, None, :]
    pa1 = pc[ia] + xa  # prefix_x[a + 1]
    ta1 = tc[ia] + af * xa  # prefix_tx[a + 1]
    wb = cand.shape[1]
    g_b = np.matmul(xa, np.concatenate([pc[ib], tc[ib], xb], axis=1).transpose(0, 2, 1))
    g1, g2, g5 = g_b[..., :wb], g_b[..., wb : 2 * wb], g_b[..., 2 * wb :]  # px[b].xa, pt[b].xa, xa.xb
    g_a = np.matmul(np.concatenate([pa1, ta1], axis=1), xb.transpose(0, 2, 1))
    g3, g4 = g_a[:, :wb], g_a[:, wb:]  # px[a+1].xb, pt[a+1].xb
    sq_a = sqc[ia][..., None]
    h1 = hp[ia][..., None] + sq_a  # px[a+1].xa
    h2 = ht[ia][..., None] + af * sq_a  # pt[a+1].xa
    h3 = hp[ib][:, None, :]  # px[b].xb
    h4 = ht[ib][:, None, :]  # pt[b].xb
    L = bf - af
    r = 1.0 / np.maximum(L, 1.0)
    # 2 r [g2 + g4 - a (g1 + g3) + a (h1 + h3) - h2 - h4]
    t = g1 + g3
    t -= h1 + h3
    t *= -af
    t += g2
    t += g4
    t -= h2 + h4
    t *= r
    t *= 2.0
    # + psq[b] - psq[a+1] - 2 (g1 - h1)
    t += psqc[ib][:, None, :] - (psqc[ia][..., None] + sq_a) + 2.0 * h1
    t -= 2.0 * g1
    # + (L/3 - 1/2 + r/6)(sq_a + sq_b) + (L - r)/3 g5
    quad = L / 3.0 - 0.5 + r / 6.0
    quad *= sq_a + sqc[ib][:, None, :]
    t += quad
    near = L <= 1
    L -= r
    L *= g5
    L /= 3.0
    t += L
    np.maximum(t, 0.0, out=t)
    t[near] = 0.0  # adjacent frames: nothing in between
    t[bf <= af] = np.inf
    return t


# -- the Hermite terms of the shared-tangent windows ---------------------------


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
    from .hermite_segments import HERMITE_BASIS

    out = np.zeros((5, 4, 4, 4))
    for h in range(4):
        for p in range(4):
            for q in range(p + 1):
                out[p + (1 if h < 2 else 0), p - q, h, q] = math.comb(p, q) * HERMITE_BASIS[h, p]
    return out.reshape(20, 16)


@lru_cache(maxsize=8)
def _length_table(size: int) -> np.ndarray:
    """``(15, size)`` by segment length ``L`` (at least 1): ``s00, s01, s11`` (``hermite_segments.
    length_sums``), ``-L s10_00, -L s10_01, -L s11_00, -L s11_01``, ``L^2 G11 + RIDGE, L^2 G12,
    L^2 G22``, and ``L^1 .. L^-3``: everything of a pair that depends on its length alone."""
    from .hermite_segments import RIDGE, length_sums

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
