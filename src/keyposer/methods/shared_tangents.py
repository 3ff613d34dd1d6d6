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
(``gamma' - |beta'|^2 / alpha'``), it gives a 3% lower played error at 2% keys, the same at 10%. What it
returns is exact: a path's states are that path's own recursion, so its total is
the shared cost of the keys it returns, and a pass is kept only if it lowers
that total.

The state-free parts of each pair (the residual, the curvatures ``G``, the
dot products of ``g1`` and ``g2``, and the vectors themselves) are kept between
passes, as ``near_optimal`` keeps its pair costs, and recomputed only next to
a key that moved. They take ``(k - 1) W^2 (2 D + 7)`` numbers, a few times the
prefix sums of the costs themselves.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.linalg import solveh_banded

from .hermite_segments import RIDGE, HermiteSegmentCosts
from .kernels import passes_until_no_gain, window_candidates

LAYER_CHUNK = 32  # layers whose terms are computed at once (a few (layers, W, W, D) arrays)
BLOCK = 16  # segments per block of the greedy programme (SharedTangentWindows.best)


@dataclass
class _States:
    """The recursion's state at every key: ``alpha (k,)``, ``beta (k, D)``, ``gamma (k,)``."""

    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray

    @classmethod
    def of(cls, alpha: list[float], k: int, dims: int) -> _States:
        return cls(np.array(alpha), np.zeros((k, dims)), np.zeros(k))


@dataclass
class _Path:
    """The current keys, their shared cost and tangents, and the states from either end."""

    keys: np.ndarray
    cost: float
    tangents: np.ndarray
    forward: _States
    backward: _States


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
        self._path: _Path | None = None
        self._calls = 0

    def _update(self, keys: np.ndarray) -> np.ndarray:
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
            for lo in range(0, len(t), 1 << 12):  # one pair per row
                rows, ii, cc = (
                    todo[t[lo : lo + (1 << 12)]],
                    i_new[lo : lo + (1 << 12)],
                    c_new[lo : lo + (1 << 12)],
                )
                a, b = cand[rows, ii], cand[rows + 1, cc]
                allowed = ok[rows, ii] & ok[rows + 1, cc] & (b > a)
                g, values = self._terms(a[:, None], b[:, None], allowed[:, None])
                self.g[rows, ii, cc], self.scalars[rows, :, ii, cc] = g[:, 0], values[:, :, 0]
        self.keys = keys.copy()
        return cand

    def _terms(self, a: np.ndarray, b: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``g`` ``(R, M, 2, D)`` and the seven scalars ``(R, 7, M)`` (``self.scalars``' order) of the
        pairs ``(a, b)`` (frames, ``(R, M)`` after broadcasting; each row of pairs read from one block)."""
        n = self.costs.n
        first = np.minimum(a, n - 2)
        t = self.costs.terms(first, np.maximum(b, first + 1), local=True).per_frame()  # b <= a: masked
        g = np.stack(np.broadcast_arrays(t.g1, t.g2), axis=-2)
        values = np.broadcast_arrays(
            np.where(allowed, t.residual, np.inf),
            t.G11 + RIDGE,
            t.G12,
            t.G22,
            np.einsum("...d,...d->...", t.g1, t.g1),
            2 * np.einsum("...d,...d->...", t.g1, t.g2),
            np.einsum("...d,...d->...", t.g2, t.g2),
        )
        return g, np.stack(values, axis=1)

    def current(self, keys: np.ndarray) -> _Path:
        """The shared cost of ``keys`` themselves (each at offset 0), their best tangents, and the
        recursion's states from either end (the ``alpha, beta, gamma`` of module docs)."""
        if self._path is not None and np.array_equal(self._path.keys, keys):
            return self._path
        self._update(keys)
        c = int(np.flatnonzero(self.offs == 0)[0])
        residual, G11, G12, G22 = (self.scalars[:, t, c, c] for t in range(4))  # G11 holds the ridge
        g1, g2 = self.g[:, c, c, 0], self.g[:, c, c, 1]
        k = len(keys)
        # the curvatures first (scalars: a Python loop over floats), then beta, linear given them
        fa, ba = [0.0] * k, [0.0] * k
        g11, g12, g22 = G11.tolist(), G12.tolist(), G22.tolist()
        for m in range(k - 1):
            fa[m + 1] = g22[m] - g12[m] ** 2 / (fa[m] + g11[m])
        for m in range(k - 2, -1, -1):  # from the last key back: the same with the roles swapped
            ba[m] = g11[m] - g12[m] ** 2 / (ba[m + 1] + g22[m])
        forward, backward = _States.of(fa, k, g1.shape[-1]), _States.of(ba, k, g1.shape[-1])
        A, A_back = forward.alpha[:-1] + G11, backward.alpha[1:] + G22
        r, r_back = G12 / A, G12 / A_back
        const, const_back = g2 - r[:, None] * g1, g1 - r_back[:, None] * g2
        for m in range(k - 1):  # beta' = g2 - r (beta + g1)
            np.subtract(const[m], r[m] * forward.beta[m], out=forward.beta[m + 1])
        for m in range(k - 2, -1, -1):
            np.subtract(const_back[m], r_back[m] * backward.beta[m + 1], out=backward.beta[m])
        B, B_back = forward.beta[:-1] + g1, backward.beta[1:] + g2
        forward.gamma[1:] = np.cumsum(residual - np.einsum("md,md->m", B, B) / A)
        backward.gamma[:-1] = np.cumsum((residual - np.einsum("md,md->m", B_back, B_back) / A_back)[::-1])[
            ::-1
        ]
        # the tangents: the tridiagonal normal equations, one banded solve for every dimension
        banded = np.zeros((2, k))
        banded[0, :-1] += G11
        banded[0, 1:] += G22
        banded[0, -1] += RIDGE  # the other keys' is in G11
        banded[1, :-1] = G12
        rhs = np.zeros((k, g1.shape[-1]))
        rhs[:-1] += g1
        rhs[1:] += g2
        tangents = solveh_banded(banded, rhs, lower=True)
        last = forward.beta[-1]
        cost = float(forward.gamma[-1] - last @ last / (forward.alpha[-1] + RIDGE))
        self._path = _Path(keys.copy(), cost, tangents, forward, backward)
        return self._path

    def best(self, keys: np.ndarray) -> tuple[np.ndarray, float]:
        """Keys within their windows by the greedy programme (module docs), and their shared cost.

        The keys fall into blocks of ``BLOCK`` segments whose end keys stay (half a block further on
        at every other call, so that they move next time); each block starts from the current keys'
        state at its first key and ends with their state from the far end at its last, so all blocks
        run at once, ``BLOCK`` steps of arrays ``(blocks, W, W)`` instead of one step per key."""
        path = self.current(keys)
        cand = self._update(keys)
        k, width, dims = len(keys), len(self.offs), self.costs.x.shape[1]
        centre = int(np.flatnonzero(self.offs == 0)[0])
        start = (self._calls % 2) * (BLOCK // 2) or BLOCK
        self._calls += 1
        bounds = np.unique(np.concatenate([[0, k - 1], np.arange(start, k - 1, BLOCK)]))
        firsts, lasts = bounds[:-1], bounds[1:]
        blocks, longest = len(firsts), int((lasts - firsts).max())
        cols = np.arange(width)
        f, b = path.forward, path.backward
        alpha = np.repeat(f.alpha[firsts][:, None], width, axis=1)
        beta = np.repeat(f.beta[firsts][:, None, :], width, axis=1)
        beta_sq = np.einsum("xwd,xwd->xw", beta, beta)
        gamma = np.full((blocks, width), np.inf)
        gamma[:, centre] = f.gamma[firsts]  # a block's first key stays
        back = np.full((blocks, longest, width), centre, dtype=np.intp)
        for t in range(longest):
            m = np.minimum(firsts + t, k - 2)  # the layer of each block (a finished block idles)
            running = (firsts + t < lasts)[:, None]
            ends = (firsts + t + 1 == lasts)[:, None, None]
            nxt = m + 1
            residual, G11, G12, G22, g11, g12_twice, g22 = np.moveaxis(self.scalars[m], 1, 0)
            g = self.g[m]  # (blocks, W, W, 2, D)
            # 2 beta_i . g1 and 2 beta_i . g2 of every pair (i, c): one batched product
            bg = np.matmul(g.reshape(blocks, width, 2 * width, dims), 2 * beta[..., None])
            bg = bg.reshape(blocks, width, width, 2)
            inv = 1.0 / (alpha[:, :, None] + G11)
            r = G12 * inv
            b_sq = beta_sq[:, :, None] + g11 + bg[..., 0]  # |beta + g1|^2
            alpha2 = G22 - G12 * r
            beta2_sq = g22 + r * (r * b_sq - bg[..., 1] - g12_twice)  # |g2 - r (beta + g1)|^2
            gamma2 = gamma[:, :, None] + residual - b_sq * inv
            # a key inside a block: the cost with its tangent at the current keys' v*; a block's last
            # key: the state from the far end added and the tangent minimised out
            u = np.where(ends[:, 0], b.beta[nxt], path.tangents[nxt])  # (blocks, D)
            u_sq = np.einsum("xd,xd->x", u, u)[:, None, None]
            g_u = np.einsum("xicud,xd->xicu", g, u)
            beta2_u = g_u[..., 1] - r * (np.einsum("xwd,xd->xw", beta, u)[:, :, None] + g_u[..., 0])
            inside = gamma2 - 2 * beta2_u + alpha2 * u_sq
            last = gamma2 + b.gamma[nxt][:, None, None]
            last = last - (beta2_sq + 2 * beta2_u + u_sq) / (alpha2 + b.alpha[nxt][:, None, None] + RIDGE)
            last[:, :, self.offs != 0] = np.inf  # and stays
            i = np.where(running, np.where(ends, last, inside).argmin(axis=1), centre)
            back[:, t] = i
            flat = i * width + cols
            step = np.stack([alpha2, beta2_sq, gamma2, r]).reshape(4, blocks, -1)
            alpha_c, beta_sq_c, gamma_c, r_c = np.take_along_axis(step, flat[None], axis=2)
            chosen = np.take_along_axis(
                g.reshape(blocks, width * width, 2, dims), flat[..., None, None], axis=1
            )  # (blocks, W, 2, D)
            beta_i = np.take_along_axis(beta, i[..., None], axis=1)
            new_beta = chosen[..., 1, :] - r_c[..., None] * (beta_i + chosen[..., 0, :])
            alpha = np.where(running, alpha_c, alpha)
            beta_sq = np.where(running, beta_sq_c, beta_sq)
            gamma = np.where(running, gamma_c, gamma)
            beta = np.where(running[..., None], new_beta, beta)
        moved = keys.copy()
        j = np.full(blocks, centre)
        rows = np.arange(blocks)
        for t in range(longest - 1, 0, -1):  # back from each block's last key (at the centre)
            j = back[rows, t, j]
            inside = firsts + t < lasts
            moved[firsts[inside] + t] = cand[firsts[inside] + t, j[inside]]
        return moved, self.current(moved).cost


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
    start = coarse.current(keys).cost
    keys, total, passes = passes_until_no_gain(coarse.best, keys, start, max_passes)
    if step > 1:
        fine = SharedTangentWindows(costs, math.ceil(step / 2), 1, pins)
        keys, total, more = passes_until_no_gain(fine.best, keys, total, max_passes)
        passes += more
    return keys, passes, total, start
