"""near-optimal's refinement under hermite: windowed programmes on the shared-tangent objective.

The played Hermite curve has one tangent per key, shared by the two segments
that meet there, so its error is no sum of segment costs: a segment's best
tangent at its first key depends on the segment before. ``hermite_segments.py``
("Shared tangents") writes that error as a recursion over the keys whose state
at key ``j`` is the quadratic ``alpha |v|^2 - 2 beta . v + gamma`` in its tangent
(``2 + D`` numbers). The windows are ``near_optimal``'s (every key may move
within a window around where it is, all keys jointly); in place of min-plus over
fixed pair costs, each candidate ``c`` of key ``j + 1`` keeps the state of the
predecessor ``i`` whose path costs least with the tangent at ``c`` set to
``v*_{j+1}``, the tangent the current keys have there::

    cost(i -> c) = alpha' |v*|^2 - 2 beta' . v* + gamma'     (alpha', beta', gamma' of the recursion)

and at the last key the tangent is minimised out. That choice is greedy (a path
dearer at ``c`` might end cheaper), so the programme is not exact over its
windows; measured against the choice with the tangent at ``c`` minimised out
(``gamma' - |beta'|^2 / alpha'``), it gives a 3% lower played error at 2% keys,
the same at 10%. What it returns is exact: a path's states are that path's own
recursion, so its total is the shared cost of the keys it returns, and a pass is
kept only if it lowers that total. (Blocks of keys run side by side, each between
the current keys' states from either end, took 27% less time on a 5,000-frame
motion but a third more on the corpus's files, which have a few dozen keys:
not kept.)

The state-free parts of each pair (the residual, the curvatures ``G``, the
dot products of ``g1`` and ``g2``, and the vectors themselves) are kept between
passes, as ``near_optimal`` keeps its pair costs, and recomputed only next to
a key that moved. They take ``(k - 1) W^2 (2 D + 7)`` numbers, a few times the
prefix sums of the costs themselves.
"""

from __future__ import annotations

import math

import numpy as np

from .hermite_segments import RIDGE, HermiteSegmentCosts, eliminate
from .kernels import backtrack, passes_until_no_gain, window_candidates

LAYER_CHUNK = 32  # layers whose terms are computed at once (a few (layers, W, W, D) arrays)
PAIR_CHUNK = 4096  # single pairs whose terms are computed at once


class SharedTangentWindows:
    """Candidate frames (``+-half_width`` steps of ``step`` frames around each key) and the terms of
    their pairs, kept between passes."""

    def __init__(
        self, costs: HermiteSegmentCosts, half_width: int, step: int = 1, pins: tuple[int, ...] = ()
    ):
        self.costs = costs
        self.step = step
        self.offs = step * np.arange(-half_width, half_width + 1)
        self.pins = np.asarray(pins, dtype=np.intp)
        self.keys: np.ndarray | None = None
        self.cand = np.empty((0, len(self.offs)), dtype=np.intp)

    def _update(self, keys: np.ndarray) -> np.ndarray:
        if self.keys is not None and np.array_equal(keys, self.keys):
            return self.cand
        n, width, k, dims = self.costs.n, len(self.offs), len(keys), self.costs.x.shape[1]
        cand, ok = window_candidates(keys, self.offs, n, self.pins)
        shift = None if self.keys is None or len(self.keys) != k else keys - self.keys
        if shift is None or np.any(shift % self.step):
            # [layer, i, c, 0 or 1]: g1 or g2 of the pair (cand[layer, i], cand[layer + 1, c])
            self.g = np.empty((k - 1, width, width, 2, dims))
            # [layer, term, i, c]: residual (inf where the pair is not allowed), G11 + ridge, G12, G22,
            # g1.g1, 2 g1.g2, g2.g2
            self.scalars = np.empty((k - 1, 7, width, width))
            for lo in range(0, k - 1, LAYER_CHUNK):  # whole windows: each key's rows gathered once
                rows = np.arange(lo, min(lo + LAYER_CHUNK, k - 1))
                a, b = cand[rows][:, :, None], cand[rows + 1][:, None, :]
                allowed = ok[rows][:, :, None] & ok[rows + 1][:, None, :] & (b > a)
                self.g[rows], self.scalars[rows] = self._terms(a, b, allowed)
        else:
            # a key that moved by s steps still has most of its candidates: the pairs of both windows
            # that were there before are moved over, only the new ones computed
            todo = np.flatnonzero((shift[:-1] != 0) | (shift[1:] != 0))
            steps = shift // self.step
            src_i = np.arange(width) + steps[todo][:, None]  # (T, W): where candidate i was
            src_c = np.arange(width) + steps[todo + 1][:, None]
            i, c = np.clip(src_i, 0, width - 1)[:, :, None], np.clip(src_c, 0, width - 1)[:, None, :]
            layer = todo[:, None, None]
            self.g[todo] = self.g[layer, i, c]
            self.scalars[todo] = self.scalars[
                layer[:, None], np.arange(7)[:, None, None], i[:, None], c[:, None]
            ]
            had = ((src_i >= 0) & (src_i < width))[:, :, None] & ((src_c >= 0) & (src_c < width))[:, None, :]
            t, i_new, c_new = np.nonzero(~had)
            for lo in range(0, len(t), PAIR_CHUNK):  # one pair per row
                part = slice(lo, lo + PAIR_CHUNK)
                rows, ii, cc = todo[t[part]], i_new[part], c_new[part]
                a, b = cand[rows, ii], cand[rows + 1, cc]
                allowed = ok[rows, ii] & ok[rows + 1, cc] & (b > a)
                g, values = self._terms(a[:, None], b[:, None], allowed[:, None])
                self.g[rows, ii, cc], self.scalars[rows, :, ii, cc] = g[:, 0], values[:, :, 0]
        self.keys, self.cand = keys.copy(), cand
        return cand

    def _terms(self, a: np.ndarray, b: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``g`` ``(R, ..., 2, D)`` and the seven scalars ``(R, 7, ...)`` (``self.scalars``' order) of
        the pairs ``(a, b)`` (frames, ``(R, ...)`` after broadcasting; each row read from one block)."""
        n = self.costs.n
        first = np.minimum(a, n - 2)
        t = self.costs.terms(first, np.maximum(b, first + 1), local=True).per_frame()  # b <= a: masked
        g = np.stack(np.broadcast_arrays(t.g1, t.g2), axis=-2)
        values = np.broadcast_arrays(
            np.where(allowed, t.residual, np.inf),
            t.G11,
            t.G12,
            t.G22,
            np.einsum("...d,...d->...", t.g1, t.g1),
            2 * np.einsum("...d,...d->...", t.g1, t.g2),
            np.einsum("...d,...d->...", t.g2, t.g2),
        )
        return g, np.stack(values, axis=1)

    def current(self, keys: np.ndarray) -> tuple[float, np.ndarray]:
        """The shared cost of ``keys`` themselves (each at offset 0) and their best tangents
        ``(k, D)``, from the kept terms: the recursion of ``HermiteSegmentCosts.shared_cost``
        along one path, then back: ``v_a = (B - G12 v_b) / A``."""
        self._update(keys)
        c = int(np.flatnonzero(self.offs == 0)[0])
        residual, G11, G12, G22 = (self.scalars[:, t, c, c] for t in range(4))
        g = self.g[:, c, c]
        k = len(keys)
        alpha, beta, gamma = 0.0, np.zeros(g.shape[-1]), 0.0
        A, B = np.empty(k - 1), np.empty((k - 1, g.shape[-1]))
        for m in range(k - 1):
            A[m], B[m], alpha, beta, gamma = eliminate(
                alpha, beta, gamma, residual[m], g[m, 0], g[m, 1], G11[m], G12[m], G22[m]
            )
        tangents = np.empty((k, g.shape[-1]))
        tangents[-1] = beta / (alpha + RIDGE)
        for m in range(k - 2, -1, -1):
            tangents[m] = (B[m] - G12[m] * tangents[m + 1]) / A[m]
        return float(gamma - beta @ beta / (alpha + RIDGE)), tangents

    def best(self, keys: np.ndarray) -> tuple[np.ndarray, float]:
        """Keys within their windows by the greedy programme (module docs), and their shared cost."""
        _, tangents = self.current(keys)
        cand = self.cand  # current() brought the terms to these keys
        k, width, dims = len(keys), len(self.offs), self.costs.x.shape[1]
        cols = np.arange(width)
        # g1 . v* and g2 . v* of every pair, v* the tangent of the key the pair ends at
        g_v = np.einsum("micud,md->micu", self.g, tangents[1:])
        v_sq = np.einsum("md,md->m", tangents[1:], tangents[1:])
        alpha, beta, beta_sq = np.zeros(width), np.zeros((width, dims)), np.zeros(width)
        gamma = np.where(self.offs == 0, 0.0, np.inf)  # the first key stays
        back = np.empty((k - 1, width), dtype=np.intp)
        # every (i, c) of a layer: alpha', |beta'|^2, gamma', G12 / A; in place, since at a few
        # dozen numbers per array the time goes to making arrays, not to the arithmetic
        layer = np.empty((4, width, width))
        alpha2, beta2_sq, gamma2, r = layer
        inv, b_sq, value = np.empty((3, width, width))
        for m in range(k - 1):
            residual, G11, G12, G22, g11, g12_twice, g22 = self.scalars[m]
            g = self.g[m]
            # 2 beta_i . g1 and 2 beta_i . g2 for every pair (i, c): one batched product
            bg = np.matmul(g.reshape(width, 2 * width, dims), 2 * beta[:, :, None]).reshape(width, width, 2)
            np.add(alpha[:, None], G11, out=inv)
            np.reciprocal(inv, out=inv)  # 1 / A
            np.multiply(G12, inv, out=r)
            np.add(beta_sq[:, None], g11, out=b_sq)
            b_sq += bg[..., 0]  # |beta + g1|^2
            np.multiply(G12, r, out=alpha2)
            np.subtract(G22, alpha2, out=alpha2)
            np.multiply(r, b_sq, out=beta2_sq)  # |g2 - r (beta + g1)|^2 = g22 + r (r B^2 - 2 (beta.g2 + g12))
            beta2_sq -= bg[..., 1]
            beta2_sq -= g12_twice
            beta2_sq *= r
            beta2_sq += g22
            np.multiply(b_sq, inv, out=gamma2)
            np.subtract(residual, gamma2, out=gamma2)
            gamma2 += gamma[:, None]
            if m < k - 2:  # the path's cost with the tangent at c the current keys' v*
                # beta' . v* = g2 . v* - r (beta . v* + g1 . v*)
                np.add((beta @ tangents[m + 1])[:, None], g_v[m, ..., 0], out=value)
                value *= r
                np.subtract(g_v[m, ..., 1], value, out=value)
                value *= -2.0
                value += gamma2
                value += alpha2 * v_sq[m]
            else:  # the last key: its tangent minimised out
                np.add(alpha2, RIDGE, out=value)
                np.divide(beta2_sq, value, out=value)
                np.subtract(gamma2, value, out=value)
            i = value.argmin(axis=0)
            back[m] = i
            alpha, beta_sq, gamma, r_chosen = layer.reshape(4, -1)[:, i * width + cols]
            chosen = g[i, cols]  # (W, 2, D)
            beta = chosen[:, 1] - r_chosen[:, None] * (beta[i] + chosen[:, 0])
        return backtrack(cand, back, gamma - beta_sq / (alpha + RIDGE))


def refine_shared(
    costs: HermiteSegmentCosts,
    keys: np.ndarray,
    max_passes: int,
    pins: tuple[int, ...] = (),
    reach: float = 0.25,
    steps_per_gap: int = 8,
) -> tuple[np.ndarray, int, float, float]:
    """Coarse, then fine, passes on the shared-tangent objective; (keys, passes, objective, the
    objective of the keys given).

    Coarse: every key may move ``+-reach`` average gaps in steps of ``1/steps_per_gap`` of a gap;
    fine: ``+-`` half a step in single frames (a key a coarse step from its best place is at most
    half a step from a grid point; measured, no worse than a whole step, in half the pairs). Each
    stage runs until no pass lowers the objective; ``pins`` (among ``keys``) stay.
    """
    keys = np.asarray(keys, dtype=np.intp)
    k = len(keys)
    if k < 3:
        total = costs.shared_cost(keys)
        return keys, 0, total, total
    gap = max(2, math.ceil((costs.n - 1) / (k - 1)))
    step = max(1, gap // steps_per_gap)
    coarse = SharedTangentWindows(costs, math.ceil(reach * gap / step), step, pins)
    start = coarse.current(keys)[0]
    keys, total, passes = passes_until_no_gain(coarse.best, keys, start, max_passes)
    if step > 1:
        fine = SharedTangentWindows(costs, math.ceil(step / 2), 1, pins)
        keys, total, more = passes_until_no_gain(fine.best, keys, total, max_passes)
        passes += more
    return keys, passes, total, start
