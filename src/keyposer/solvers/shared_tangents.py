"""near-optimal's refinement under hermite: windowed programmes on the shared-tangent objective.

The played Hermite curve has one tangent per key, shared by the two segments
that meet there, so its error is no sum of segment costs: a segment's best
tangent at its first key depends on the segment before. ``hermite_curve.py``
("Shared tangents") writes that error as a recursion over the keys whose state
at key ``j`` is the quadratic ``alpha |v|^2 - 2 beta . v + gamma`` in its tangent
(``2 + D`` numbers). The windows are ``solvers/windows.py``'s (every key may move
within a window around where it is, keys jointly); in place of min-plus over
fixed pair costs, each candidate ``c`` of key ``j + 1`` keeps the state of the
predecessor ``i`` whose path costs least with the tangent at ``c`` set to
``v*_{j+1}``, the tangent the current keys have there::

    cost(i -> c) = alpha' |v*|^2 - 2 beta' . v* + gamma'     (alpha', beta', gamma' of the recursion)

and at a programme's last key the tangent is minimised out. That choice is
greedy (a path dearer at ``c`` might end cheaper), so the programme is not exact
over its windows; measured against the choice with the tangent at ``c``
minimised out (``gamma' - |beta'|^2 / alpha'``), it gives a 3% lower played
error at 2% keys, the same at 10%.

**Blocks.** A programme steps from key to key, and a step is a few dozen
numpy calls on arrays of ``W x W`` numbers, so its time is the number of steps,
not the arithmetic. The keys therefore fall into blocks of about ``BLOCK``
segments that run side by side, ``(blocks, W, W)`` arrays at each step. A block
starts from the current keys' state at its first key and ends with their state
from the far end of the motion at its last (:class:`Path` keeps both), so its
path's total is the exact cost of the keys with that block moved and the others
where they are; a block keeps its keys unless that total is lower. Its end keys
stay, and the boundaries move half a block at every other pass. The first pass
of a stage, which moves keys furthest, runs blocks of ``FIRST_BLOCK``: long
chains move together. Measured on a third of the corpus at 2, 5 and 10% keys
against a single programme over all keys: the objective -0.2 / -0.3 / +0.8%
(geometric means), the median selection time 1.85 / 2.37 / 2.36x slerp's against
1.96 / 2.70 / 2.91x; blocks of 3 or 5 were 2-6% worse, and blocks of 8 in every
pass lost 18% at 2% keys on the 5,000-frame bench motion (32 in the first pass:
1%).

What a pass returns is exact: the shared cost of the keys it moved to, from
their own recursion (:meth:`Path.of`), and a pass is kept only if it lowers it.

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
from scipy.linalg.lapack import dptsv, dtbtrs

from ..objectives.base import as_number
from ..objectives.hermite_curve import RIDGE, HermiteSegmentCosts
from ..objectives.hermite_kernels import hermite_window_terms
from .windows import fine_stages, passes_until_no_gain, window_candidates

# np.vecdot is NumPy 2's; Blender bundles NumPy 1.26 (the extension runs keyposer there)
_vecdot = getattr(np, "vecdot", None) or (
    lambda a, b: np.einsum("...d,...d->...", *np.broadcast_arrays(a, b))
)

PAIR_CHUNK = 4096  # pairs whose terms are computed at once (a few (pairs, 6, D) arrays)
SMALL = 512  # pairs in all below which a pass computes them all again rather than move them over
BLOCK = 8  # segments per block of the greedy programme, about (module docs, "Blocks")
FIRST_BLOCK = 32  # the same in a stage's first pass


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
        self._path: Path | None = None
        self._calls = 0

    def _update(self, keys: np.ndarray) -> np.ndarray:
        if self.keys is not None and np.array_equal(keys, self.keys):
            return self.cand
        n, width, k, dims = self.costs.n, len(self.offs), len(keys), self.costs.x.shape[1]
        cand, ok = window_candidates(keys, self.offs, n, self.pins)
        shift = None if self.keys is None or len(self.keys) != k else keys - self.keys
        # all pairs at once where they fit in one product: fewer calls than moving them over
        if shift is None or np.any(shift % self.step) or (k - 1) * width * width <= SMALL:
            # [layer, i, c, 0 or 1]: g1 or g2 of the pair (cand[layer, i], cand[layer + 1, c])
            self.g = np.empty((k - 1, width, width, 2, dims))
            # [layer, term, i, c]: residual (inf where the pair is not allowed), G11 + ridge, G12, G22,
            # g1.g1, 2 g1.g2, g2.g2
            self.scalars = np.empty((k - 1, 7, width, width))
            chunk = max(1, PAIR_CHUNK // (width * width))
            for lo in range(0, k - 1, chunk):  # whole windows: each key's rows gathered once
                rows = np.arange(lo, min(lo + chunk, k - 1))
                a, b = cand[rows][:, :, None], cand[rows + 1][:, None, :]
                self.g[rows], self.scalars[rows] = self._terms(
                    a, b, ok[rows][:, :, None] & ok[rows + 1][:, None, :]
                )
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
            # new pairs: the rows of candidates new to the first key's window (with every candidate of
            # the second), and the columns new to the second's
            layers, new = np.nonzero((src_i < 0) | (src_i >= width))
            self._store(cand, ok, todo[layers], new, rows=True)
            layers, new = np.nonzero((src_c < 0) | (src_c >= width))
            self._store(cand, ok, todo[layers], new, rows=False)
        self.keys, self.cand = keys.copy(), cand
        return cand

    def _store(
        self, cand: np.ndarray, ok: np.ndarray, layers: np.ndarray, new: np.ndarray, rows: bool
    ) -> None:
        """Compute and keep the terms of candidate ``new[j]`` of layer ``layers[j]``'s first key with
        every candidate of its second (``rows``), or of every candidate of its first with candidate
        ``new[j]`` of its second."""
        chunk = max(1, PAIR_CHUNK // len(self.offs))
        for lo in range(0, len(layers), chunk):
            layer = layers[lo : lo + chunk]
            pick = np.arange(len(layer)), new[lo : lo + chunk]
            a, a_ok, b, b_ok = cand[layer], ok[layer], cand[layer + 1], ok[layer + 1]  # (P, W) each
            if rows:
                a, a_ok = a[pick][:, None], a_ok[pick][:, None]
            else:
                b, b_ok = b[pick][:, None], b_ok[pick][:, None]
            g, values = self._terms(a[:, :, None], b[:, None, :], a_ok[:, :, None] & b_ok[:, None, :])
            if rows:
                self.g[layer, pick[1]], self.scalars[layer, :, pick[1]] = g[:, 0], values[:, :, 0]
            else:
                self.g[layer, :, pick[1]], self.scalars[layer, :, :, pick[1]] = g[:, :, 0], values[..., 0]

    def _terms(self, a: np.ndarray, b: np.ndarray, allowed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``g`` ``(R, Wa, Wb, 2, D)`` and the seven scalars ``(R, 7, Wa, Wb)`` (``self.scalars``' order)
        of the pairs ``(a, b)`` (frames, ``a`` ``(R, Wa, 1)`` and ``b`` ``(R, 1, Wb)``; ``allowed``:
        the candidates that may be keys: a pair is allowed where both are and ``b > a``)."""
        g, quadratic = hermite_window_terms(self.costs, np.minimum(a, self.costs.n - 2), b)
        values = np.empty((len(g), 7) + g.shape[1:3])
        values[:, 0] = np.where(allowed & (b > a), quadratic[:, 0], np.inf)  # not allowed: never chosen
        values[:, 1:4] = quadratic[:, 1:]
        g1, g2 = g[..., 0, :], g[..., 1, :]
        values[:, 4], values[:, 5], values[:, 6] = _vecdot(g1, g1), 2 * _vecdot(g1, g2), _vecdot(g2, g2)
        return g, values

    def current(self, keys: np.ndarray) -> Path:
        """The current keys' own recursion (each key at offset 0), from the kept terms."""
        if self._path is not None and np.array_equal(self._path.keys, keys):
            return self._path
        self._update(keys)
        c = int(np.flatnonzero(self.offs == 0)[0])
        residual, G11, G12, G22 = (self.scalars[:, t, c, c] for t in range(4))
        self._path = Path.of(keys, residual, self.g[:, c, c, 0], self.g[:, c, c, 1], G11, G12, G22)
        return self._path

    def best(self, keys: np.ndarray) -> tuple[np.ndarray, float]:
        """Keys within their windows by the greedy programme in blocks (module docs), and their
        shared cost."""
        path = self.current(keys)
        layers = len(keys) - 1
        blocks = max(1, round(layers / (FIRST_BLOCK if self._calls == 0 else BLOCK)))
        span = -(-layers // blocks)  # segments per block
        shift = (self._calls % 2) * (span // 2) if blocks > 1 else 0
        self._calls += 1
        # a block owns the keys from its nominal start to the next one's and runs span segments
        # from that start (moved back where it would run past the end), holding the keys it does
        # not own and both its ends
        owners = np.unique(np.concatenate([[0], np.arange(shift or span, layers, span)]))
        owned_to = np.append(owners[1:], layers)
        firsts = np.minimum(owners, layers - span)
        steps = firsts + np.arange(span)[:, None]  # (span, blocks): each block's layer at each step
        free = (steps + 1 > owners) & (steps + 1 < owned_to)  # the key each step ends at is the block's
        held = np.where(free[..., None] | (self.offs == 0), 0.0, np.inf)  # (span, blocks, W)
        moved = keys.copy()
        for first, lo, hi, frames in zip(
            firsts, owners, owned_to, self._programme(path, steps, held), strict=True
        ):
            if frames is not None:
                moved[lo + 1 : hi] = frames[lo + 1 - first : hi - first]
        return moved, self.current(moved).cost

    def _programme(self, path: Path, steps: np.ndarray, held: np.ndarray) -> list[np.ndarray | None]:
        """Each block's greedy programme from its first key's state to its last (``steps`` the layer
        of each block at each step, ``held`` what each candidate costs for being there: 0 or inf);
        the frames of each block's path, or ``None`` where that costs no less than its keys."""
        span, blocks = steps.shape
        far = steps[-1] + 1  # each block's last key
        width, dims = len(self.offs), self.g.shape[-1]
        cols = np.arange(width)
        rows = np.arange(blocks)[:, None]
        centre = int(np.flatnonzero(self.offs == 0)[0])
        f, w = path.forward, path.backward
        first = steps[0]
        alpha = np.repeat(f.alpha[first][:, None], width, axis=1)  # (B, W)
        beta = np.repeat(f.beta[first][:, None, :], width, axis=1)  # (B, W, D)
        beta_sq = _vecdot(beta, beta)
        gamma = np.full((blocks, width), np.inf)
        gamma[:, centre] = f.gamma[first]  # a block's first key stays
        back = np.empty((span, blocks, width), dtype=np.intp)
        # each step's layers gathered at once, (span, B, ...); v* the current keys' tangent where a
        # pair ends, 2 g1 . v* and 2 g2 . v* of every pair
        all_g, all_scalars, v = self.g[steps], self.scalars[steps], path.tangents[steps + 1]
        all_g_v2 = 2 * np.einsum("tbicud,tbd->tbicu", all_g, v)
        all_v_sq = np.einsum("tbd,tbd->tb", v, v)[..., None, None]
        all_v2 = 2 * v[..., None]
        any_held = np.isinf(held).any(axis=(1, 2))
        # the arrays of a step, (B, W, W) each, written in place: at a few dozen numbers per array
        # the time goes to making arrays, not to the arithmetic
        layer = np.empty((3, blocks, width, width))
        alpha2, gamma2, r = layer
        inv, b_sq, value = np.empty((3, blocks, width, width))
        for t in range(span):
            residual, G11, G12, G22, g11 = all_scalars[t, :, :5].transpose(1, 0, 2, 3)
            g = all_g[t]  # (B, W, W, 2, D)
            # beta_i . g1 and beta_i . g2 of every pair (i, c): one batched product
            bg = np.matmul(g.reshape(blocks, width, 2 * width, dims), beta[..., None]).reshape(
                blocks, width, width, 2
            )
            np.add(alpha[:, :, None], G11, out=inv)
            np.reciprocal(inv, out=inv)  # 1 / A
            np.multiply(G12, inv, out=r)
            np.add(beta_sq[:, :, None], g11, out=b_sq)
            b_sq += bg[..., 0]
            b_sq += bg[..., 0]  # |beta + g1|^2
            np.multiply(G12, r, out=alpha2)
            np.subtract(G22, alpha2, out=alpha2)  # alpha'
            np.multiply(b_sq, inv, out=gamma2)
            np.subtract(residual, gamma2, out=gamma2)
            gamma2 += gamma[:, :, None]  # gamma'
            if t < span - 1:  # the path's cost with the tangent at c the current keys' v*:
                # gamma' + alpha' |v*|^2 - 2 beta' . v*, beta' . v* = g2 . v* - r (beta . v* + g1 . v*)
                gv = all_g_v2[t]
                np.matmul(beta, all_v2[t], out=value[:, :, :1])
                np.add(value[:, :, :1], gv[..., 0], out=value)
                value *= r
                value -= gv[..., 1]
                value += gamma2
                value += alpha2 * all_v_sq[t]
            else:  # a block's last key: the current keys' state from the far end added, the tangent
                # minimised out (at the motion's last key that state is nothing: the ridge alone)
                u = w.beta[far]  # (B, D)
                g_u = _vecdot(g, u[:, None, None, None, :])
                beta2_u = g_u[..., 1] - r * (_vecdot(beta, u[:, None, :])[:, :, None] + g_u[..., 0])
                g12_twice, g22 = all_scalars[t, :, 5:].transpose(1, 0, 2, 3)
                beta2_sq = g22 + r * (r * b_sq - 2 * bg[..., 1] - g12_twice)  # |beta'|^2
                u_sq = _vecdot(u, u)[:, None, None]
                beyond = w.gamma[far][:, None, None] - (beta2_sq + 2 * beta2_u + u_sq) / (
                    alpha2 + w.alpha[far][:, None, None]
                )
                np.add(gamma2, beyond, out=value)
            if any_held[t]:
                value += held[t][:, None, :]
            i = value.argmin(axis=1)  # (B, W)
            back[t] = i
            flat = i * width + cols
            alpha, gamma, r_chosen = layer.reshape(3, blocks, -1)[:, rows, flat]
            chosen = g.reshape(blocks, width * width, 2, dims)[rows, flat]  # (B, W, 2, D)
            beta = chosen[..., 1, :] - r_chosen[..., None] * (beta[rows, i] + chosen[..., 0, :])
            beta_sq = _vecdot(beta, beta)
        total = value.min(axis=1)[:, centre]  # each block's path with the current keys elsewhere
        out: list[np.ndarray | None] = []
        for b in range(blocks):  # back from each block's last key, at its centre
            if not total[b] < path.cost - 1e-12 * max(path.cost, 1.0):
                out.append(None)
                continue
            frames = np.empty(span + 1, dtype=np.intp)
            j = centre
            frames[span] = self.cand[steps[-1, b] + 1, j]
            for t in range(span - 1, -1, -1):
                j = back[t, b, j]
                frames[t] = self.cand[steps[t, b], j]
            out.append(frames)
        return out


@dataclass
class States:
    """The recursion's state at every key: ``alpha |v|^2 - 2 beta . v + gamma``, the best cost of the
    segments on one side of the key as a quadratic in its tangent; ``alpha`` ``(k,)``, ``beta``
    ``(k, D)``, ``gamma`` ``(k,)``."""

    alpha: np.ndarray
    beta: np.ndarray
    gamma: np.ndarray


@dataclass
class Path:
    """Keys, their shared cost and tangents, and their states from the first key (``forward``) and
    from the last (``backward``)."""

    keys: np.ndarray
    cost: float
    tangents: np.ndarray
    forward: States
    backward: States

    @classmethod
    def of(
        cls,
        keys: np.ndarray,
        residual: np.ndarray,
        g1: np.ndarray,
        g2: np.ndarray,
        G11: np.ndarray,
        G12: np.ndarray,
        G22: np.ndarray,
    ) -> Path:
        """From the per-frame terms of the keys' segments (``G11`` holding the ridge)."""
        k, dims = len(keys), g1.shape[-1]
        # the curvatures first (a loop over floats), then beta, linear given them; from the last
        # key back, the same with the roles of the two ends swapped
        fa, ba = [0.0] * k, [0.0] * k
        ba[-1] = RIDGE  # the last key's (the others' is in G11)
        g11, g12, g22 = G11.tolist(), G12.tolist(), G22.tolist()
        for m in range(k - 1):
            fa[m + 1] = g22[m] - g12[m] ** 2 / (fa[m] + g11[m])
        for m in range(k - 2, -1, -1):
            ba[m] = g11[m] - g12[m] ** 2 / (ba[m + 1] + g22[m])
        forward = States(np.array(fa), np.zeros((k, dims)), np.zeros(k))
        backward = States(np.array(ba), np.zeros((k, dims)), np.zeros(k))
        A, A_back = forward.alpha[:-1] + G11, backward.alpha[1:] + G22
        r, r_back = G12 / A, G12 / A_back
        # beta' = g2 - r (beta + g1), i.e. beta_{m+1} + r_m beta_m = g2 - r_m g1 from beta_0 = 0:
        # a unit bidiagonal system, one banded solve for every dimension (from the far end likewise;
        # LAPACK's own routines: scipy.linalg's wrappers cost more than the solve at a few dozen keys)
        bidiagonal = np.ones((2, k - 1))
        bidiagonal[1, :-1] = r[1:]
        forward.beta[1:], info = dtbtrs(bidiagonal, g2 - r[:, None] * g1, uplo="L", diag="U")
        bidiagonal[0, 1:], bidiagonal[1] = r_back[:-1], 1.0
        backward.beta[:-1], info_back = dtbtrs(bidiagonal, g1 - r_back[:, None] * g2, uplo="U", diag="U")
        B, B_back = forward.beta[:-1] + g1, backward.beta[1:] + g2
        forward.gamma[1:] = np.cumsum(residual - np.einsum("md,md->m", B, B) / A)
        back_steps = residual - np.einsum("md,md->m", B_back, B_back) / A_back
        backward.gamma[:-1] = np.cumsum(back_steps[::-1])[::-1]
        # the tangents: the tridiagonal normal equations (positive definite: the ridge), one solve
        # for every dimension
        diagonal = np.zeros(k)
        diagonal[:-1] += G11
        diagonal[1:] += G22
        diagonal[-1] += RIDGE
        rhs = np.zeros((k, dims))
        rhs[:-1] += g1
        rhs[1:] += g2
        *_, tangents, info_tangents = dptsv(diagonal, G12, rhs)
        if info or info_back or info_tangents:
            raise np.linalg.LinAlgError(f"shared tangents: LAPACK info {info}, {info_back}, {info_tangents}")
        last = forward.beta[-1]
        cost = float(forward.gamma[-1] - last @ last / (forward.alpha[-1] + RIDGE))
        return cls(keys.copy(), cost, tangents, forward, backward)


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
    half a step from a grid point; measured, no worse than a whole step, in half the pairs), in
    steps first where half a step is more than ``FINE_HALF`` frames (``windows.fine_stages``: a
    few keys on a long take). Each stage runs until no pass lowers
    the objective; ``pins`` (among ``keys``) stay.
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
    keys, reached, passes = passes_until_no_gain(coarse.best, keys, start, max_passes)
    for half_width, finer in fine_stages(step, reach=0.5):  # +-half a step in single frames
        fine = SharedTangentWindows(costs, half_width, finer, pins)
        keys, reached, more = passes_until_no_gain(fine.best, keys, reached, max_passes)
        passes += more
    return keys, passes, as_number(reached), start
