"""The slerp proxy's hand-optimised kernel, beside the plain version it must agree with.

``layer_costs`` computes the pair costs of the windowed solver (``solvers/windows.py``) for
:class:`~keyposer.objectives.slerp_proxy.SegmentCosts`; ``tests/test_kernels.py`` checks it
against ``layer_costs_reference`` (which works on any objective) on random and real inputs.
Read the reference to know what a kernel computes, the fast version to know how it is made
quick; ``make bench`` says how much quicker.
"""

from __future__ import annotations

from typing import Protocol

import numpy as np

from .base import SegmentObjective


class PrefixSummed(Protocol):
    """What :func:`layer_costs` reads of ``SegmentCosts`` (named here: the kernel imports no cost class)."""

    x: np.ndarray
    sq: np.ndarray
    prefix_x: np.ndarray
    prefix_tx: np.ndarray
    prefix_sq: np.ndarray


def layer_costs_reference(costs: SegmentObjective, cand: np.ndarray, rows: np.ndarray) -> np.ndarray:
    """Costs of all pairs ``(cand[l, i], cand[l + 1, j])`` for ``l`` in ``rows``: ``(len(rows), W, W)``,
    ``costs.cost`` of each pair (any segment objective); ``inf`` where ``a >= b``."""
    a = cand[rows][:, :, None]
    b = cand[rows + 1][:, None, :]
    a, b = np.broadcast_arrays(a, b)
    out = costs.cost(a.reshape(-1), np.where(b > a, b, a).reshape(-1)).reshape(a.shape)
    out[b <= a] = np.inf
    return out


def layer_costs(costs: PrefixSummed, cand: np.ndarray, rows: np.ndarray) -> np.ndarray:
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
