"""keyposer's own method: near-optimal key-frames, with a key count of its own.

The objective is `optimal`'s: the total squared error of linear interpolation
of the global positions of the motion's error points between consecutive
key-frames (``segments.py``). Instead of the full ``O(N G k)`` dynamic
programme it

1. projects the (detrended) positions onto the principal components that hold
   all but ``1e-6`` of their variance (a few dozen numbers per frame instead of
   ``3 x points``; the cost changes by at most that fraction);
2. seeds the key-frames with the greedy insertion of `curve`, which also gives
   the error of every key count on the way;
3. refines them by a *windowed* dynamic programme: every key may move within
   ``+-W`` frames of where it is (``W`` = one average gap), all keys jointly,
   and the best such configuration is found exactly; repeated until no key
   moves. Segment costs come from prefix sums in ``O(d)`` each, and the cross
   terms of all candidate pairs of all layers are a handful of batched matrix
   products.

Each pass costs ``O(N W d)``, linear in the length of the motion for a fixed
key ratio. On a short motion (``k N G`` at most ``2e7``, with `optimal`'s gap
bound ``G``) the exact programme is cheaper than the windows, and is run
instead: there the result *is* `optimal`'s. The result is never worse than the greedy seed on the objective
(the seed lies inside every window), and it is exactly `optimal` whenever the
optimum lies within the windows of the seed (checked against `optimal` in the
tests and the corpus benchmark).

**Its own count** (no ``count``): the fewest keys at which the RMS position
error of the interpolation, over all points and frames, is at most
``tolerance`` (1% of body height) along the greedy insertion. An average over
frames does not change with the frame rate, and a motion with more going on
needs more keys to stay within it.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..motion import Motion
from .base import Selection
from .curve import insertion_order
from .optimal import gap_bound, solve
from .segments import SegmentCosts

DEFAULT_TOLERANCE = 0.01  # fraction of body height, RMS over points and frames
PCA_KEEP = 1.0 - 1e-6  # variance kept by the projection
LAYER_CHUNK = 512  # layers whose pair costs are held in memory at once
EXACT_BUDGET = 2e7  # below this many k x N x G table entries the exact programme is the cheaper one


def reduced_positions(motion: Motion) -> tuple[np.ndarray, int, int]:
    """Positions of the error points on their principal components; (x, dims, points)."""
    pts = motion.points()
    x = pts.reshape(motion.n_frames, -1)
    x = x - x.mean(axis=0)
    if motion.n_frames < 3:
        return x, x.shape[1], pts.shape[1]
    w, v = np.linalg.eigh(x.T @ x)
    w, v = w[::-1], v[:, ::-1]
    total = w.sum()
    d = x.shape[1] if total <= 0 else int(np.searchsorted(np.cumsum(w) / total, PCA_KEEP)) + 1
    d = max(1, min(d, x.shape[1]))
    return x @ v[:, :d], d, pts.shape[1]


def _pair_costs(costs: SegmentCosts, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Costs of all pairs ``(a[l, i], b[l, j])``: shape ``(layers, Wa, Wb)``; ``inf`` where ``a >= b``.

    ``SegmentCosts.cost`` expanded so that the five a-by-b dot products are
    batched matrix products and the rest is a few in-place passes. With
    ``L = b - a`` and ``r = 1/L``: ``sum s^2 = L/3 - 1/2 + r/6`` and
    ``sum s(1-s) = (L - r)/6``.
    """
    x, px, pt, psq, sq = costs.x, costs.prefix_x, costs.prefix_tx, costs.prefix_sq, costs.sq
    a1 = a + 1
    xa, xb = x[a], x[b]
    wb = b.shape[1]
    g_b = np.matmul(xa, np.concatenate([px[b], pt[b], xb], axis=1).transpose(0, 2, 1))
    g1, g2, g5 = g_b[..., :wb], g_b[..., wb : 2 * wb], g_b[..., 2 * wb :]  # px[b].xa, pt[b].xa, xa.xb
    wa = a.shape[1]
    g_a = np.matmul(np.concatenate([px[a1], pt[a1]], axis=1), xb.transpose(0, 2, 1))
    g3, g4 = g_a[:, :wa], g_a[:, wa:]  # px[a+1].xb, pt[a+1].xb
    af = a.astype(np.float64)[..., None]
    h1 = np.einsum("lid,lid->li", px[a1], xa)[..., None]
    h2 = np.einsum("lid,lid->li", pt[a1], xa)[..., None]
    h3 = np.einsum("ljd,ljd->lj", px[b], xb)[:, None, :]
    h4 = np.einsum("ljd,ljd->lj", pt[b], xb)[:, None, :]
    L = b.astype(np.float64)[:, None, :] - af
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
    t += psq[b][:, None, :] - psq[a1][..., None] + 2.0 * h1
    t -= 2.0 * g1
    # + (L/3 - 1/2 + r/6)(sq_a + sq_b) + (L - r)/3 g5
    quad = L / 3.0 - 0.5 + r / 6.0
    quad *= sq[a][..., None] + sq[b][:, None, :]
    t += quad
    L -= r
    L *= g5
    L /= 3.0
    t += L
    np.maximum(t, 0.0, out=t)
    near = (b[:, None, :] - a[..., None]) <= 1
    t[near] = 0.0  # adjacent frames: nothing in between
    t[b[:, None, :] <= a[..., None]] = np.inf
    return t


class _Windows:
    """Candidate frames (``+-half_width`` around each key) and their pair costs,
    kept between passes: a transition's costs depend only on its two keys, so a
    pass recomputes only the transitions next to a key that moved."""

    def __init__(self, costs: SegmentCosts, half_width: int):
        self.costs = costs
        self.offs = np.arange(-half_width, half_width + 1)
        self.keys: np.ndarray | None = None
        self.pair: np.ndarray | None = None

    def candidates(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        n = self.costs.n
        cand = keys[:, None] + self.offs[None, :]
        ok = (cand >= 1) & (cand <= n - 2)
        ok[0] = ok[-1] = self.offs == 0  # the end frames stay
        return np.clip(cand, 0, n - 1), ok

    def pair_costs(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cand, ok = self.candidates(keys)
        k = len(keys)
        if self.keys is None or len(self.keys) != k:
            todo = np.arange(k - 1)
            self.pair = np.empty((k - 1, len(self.offs), len(self.offs)))
        else:
            moved = keys != self.keys
            todo = np.flatnonzero(moved[:-1] | moved[1:])
        for lo in range(0, len(todo), LAYER_CHUNK):
            rows = todo[lo : lo + LAYER_CHUNK]
            pc = _pair_costs(self.costs, cand[rows], cand[rows + 1])
            pc[~ok[rows]] = np.inf
            pc.transpose(0, 2, 1)[~ok[rows + 1]] = np.inf
            self.pair[rows] = pc
        self.keys = keys.copy()
        return cand, self.pair


def windowed_dp(windows: _Windows, keys: np.ndarray) -> tuple[np.ndarray, float]:
    """The best keys with each key within its window around its current frame."""
    k = len(keys)
    cand, pair = windows.pair_costs(keys)
    width = cand.shape[1]
    cols = np.arange(width)
    best = np.where(windows.offs == 0, 0.0, np.inf)
    back = np.empty((k - 1, width), dtype=np.intp)
    for m in range(k - 1):  # min-plus recursion, layer by layer
        tot = best[:, None] + pair[m]
        i = np.argmin(tot, axis=0)
        back[m] = i
        best = tot[i, cols]
    path = np.empty(k, dtype=np.intp)
    path[-1] = int(np.argmin(best))
    total = float(best[path[-1]])
    for m in range(k - 1, 0, -1):
        path[m - 1] = back[m - 1, path[m]]
    return cand[np.arange(k), path], total


def refine(costs: SegmentCosts, keys: np.ndarray, max_passes: int = 20) -> tuple[np.ndarray, int, float]:
    """Windowed DP passes until no key moves; (keys, passes, objective)."""
    keys = np.asarray(keys, dtype=np.intp)
    k = len(keys)
    total = float(costs.cost(keys[:-1], keys[1:]).sum()) if k > 1 else 0.0
    if k < 3:
        return keys, 0, total
    gap = max(2, math.ceil((costs.n - 1) / (k - 1)))
    passes = 0
    # Windows of one average gap until no key moves; then of two gaps, which
    # lets a key travel past its neighbour's old place, until that settles too.
    for half_width in (math.ceil(1.5 * gap),):
        windows = _Windows(costs, half_width)
        for _ in range(max_passes):
            passes += 1
            new, new_total = windowed_dp(windows, keys)
            if new_total >= total - 1e-12 * max(total, 1.0) or np.array_equal(new, keys):
                break
            keys, total = new, new_total
    return keys, passes, total


def own_count(costs: SegmentCosts, n_points: int, height: float, tolerance: float) -> tuple[int, list[int]]:
    """Fewest greedy keys whose RMS interpolation error is within ``tolerance * height``."""
    target = (tolerance * height) ** 2 * costs.n * n_points  # a total squared error
    order = insertion_order(costs, costs.n, stop_below=target)
    return len(order), order


def select(
    motion: Motion,
    count: int | None = None,
    tolerance: float = DEFAULT_TOLERANCE,
    max_passes: int = 20,
    **options: Any,
) -> Selection:
    if options:
        raise ValueError(
            f"unknown near-optimal option(s) {', '.join(sorted(options))}; known: tolerance, max_passes"
        )
    n = motion.n_frames
    if n <= 2 or (count is not None and count >= n):
        return Selection(np.arange(n), {"reason": "every frame is a key-frame"})
    if not tolerance > 0:
        raise ValueError("near-optimal tolerance must be positive (a fraction of body height)")
    x, dims, n_points = reduced_positions(motion)
    costs = SegmentCosts(x)
    diag: dict[str, Any] = {"pca_dims": dims, "points": n_points}
    if count is None:
        k, order = own_count(costs, n_points, motion.height(), tolerance)
        diag.update(
            rule=f"fewest keys with RMS interpolation error <= {tolerance:g} x height", tolerance=tolerance
        )
    else:
        k = max(2, count)
        order = insertion_order(costs, k)
    seed = np.sort(np.asarray(order[:k], dtype=np.intp))
    seed_objective = float(costs.cost(seed[:-1], seed[1:]).sum())
    gap = gap_bound(costs, k, seed)
    if k >= 3 and k * n * gap <= EXACT_BUDGET:  # a short motion: the exact programme is cheaper
        keys, objective = solve(costs, k, gap)
        passes, diag["exact"] = 0, True
    else:
        keys, passes, objective = refine(costs, seed, max_passes)
        diag["exact"] = False
    diag.update(
        count=len(keys),
        seed_objective=seed_objective,
        objective=objective,
        refine_passes=passes,
        keys_per_second=len(keys) / motion.duration if motion.duration > 0 else None,
    )
    return Selection(keys, diag)
