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
