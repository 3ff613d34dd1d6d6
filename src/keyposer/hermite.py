"""The cubic Hermite playback model: key values with one fitted tangent per key and channel.

Between keys ``k`` and ``k + 1`` at times ``t_k < t_{k+1}`` (seconds), with
``s = (t - t_k) / dt`` and ``dt = t_{k+1} - t_k``, every channel plays

    p(t) = h00(s) v_k + h10(s) dt m_k + h01(s) v_{k+1} + h11(s) dt m_{k+1}

    h00 = 2s^3 - 3s^2 + 1,  h10 = s^3 - 2s^2 + s,  h01 = -2s^3 + 3s^2,  h11 = s^3 - s^2

with ``v`` the key values and ``m`` the tangents (value per second): exactly
glTF 2.0's ``CUBICSPLINE`` sampler with the in-tangent equal to the
out-tangent (``io/gltf.py`` scales both by the true key interval over the one
its single-precision key times give, so that players play this curve). A
skeleton's channels are the quaternion components of every joint
(sign-consistent along time, as the motion stores them; renormalised
after interpolation), the root translation and any animated joint offsets; a
marker motion's are the marker coordinates. Before the first key and after the
last, the motion holds that key.

**The tangents** are fitted to the dense motion: for each channel, the ``m``
that minimise the squared difference between ``p`` and the motion over every
frame from the first key to the last. ``p`` is linear in ``m`` and each frame
involves only the two tangents of its segment, so the normal equations are
tridiagonal: one banded solve for all channels at once, ``O(N C)``. A tiny
ridge towards the finite-difference (Catmull-Rom) tangents keeps a tangent that
no frame constrains (two adjacent keys with nothing between them) defined.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from scipy.linalg import solveh_banded

from .motion import AnyMotion, MarkerMotion

RIDGE = 1e-12  # relative weight of the pull towards the finite-difference tangents


def channels(motion: AnyMotion) -> np.ndarray:
    """``(N, C)`` the channels the model interpolates (module docs)."""
    n = motion.n_frames
    if isinstance(motion, MarkerMotion):
        return motion.positions.reshape(n, -1)
    parts = [motion.rotations.reshape(n, -1), motion.root_translation]
    if motion.translations is not None:
        parts.append(motion.translations.reshape(n, -1))
    return np.concatenate(parts, axis=1)


def with_channels(motion: AnyMotion, values: np.ndarray, aligned: bool = True) -> AnyMotion:
    """``motion`` with its channels replaced by ``values`` ``(N, C)`` (quaternions renormalised;
    ``aligned``: their signs made consistent in time, ``Motion.with_frames``)."""
    n = len(values)
    if isinstance(motion, MarkerMotion):
        return motion.with_positions(values.reshape(n, motion.n_markers, 3))
    j = motion.n_joints
    q = values[:, : 4 * j].reshape(n, j, 4)
    norm = np.sqrt(np.einsum("...i,...i->...", q, q))[..., None]  # (a third of linalg.norm's time)
    q = q / np.where(norm > 0, norm, 1.0)
    root = values[:, 4 * j : 4 * j + 3]
    trans = values[:, 4 * j + 3 :].reshape(n, j, 3) if motion.translations is not None else None
    return motion.with_frames(q, root, trans, aligned)


def hermite_basis(s: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """``h00, h10, h01, h11`` at ``s`` (module docs)."""
    s2, s3 = s * s, s * s * s
    return 2 * s3 - 3 * s2 + 1, s3 - 2 * s2 + s, -2 * s3 + 3 * s2, s3 - s2


def _segments(keys: np.ndarray, fps: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """For the frames ``keys[0] .. keys[-1]``: their frame numbers, segment, ``s`` and each segment's ``dt``."""
    frames = np.arange(keys[0], keys[-1] + 1)
    seg = np.clip(np.searchsorted(keys, frames, side="right") - 1, 0, len(keys) - 2)
    span = np.diff(keys).astype(np.float64)
    s = (frames - keys[seg]) / span[seg]
    return frames, seg, s, span / fps


def finite_difference_tangents(keys: np.ndarray, values: np.ndarray, fps: float) -> np.ndarray:
    """Catmull-Rom tangents ``(K, C)``: central differences of the key values (one-sided at the ends)."""
    t = keys / fps
    if len(keys) < 2:
        return np.zeros_like(values)
    return np.gradient(values, t, axis=0, edge_order=1)


def fit_tangents(motion: AnyMotion, keyframes: np.ndarray) -> np.ndarray:
    """Least-squares tangents ``(K, C)`` of every channel at ``keyframes`` (module docs)."""
    return _fit(channels(motion), np.asarray(keyframes, dtype=np.intp), motion.fps)


def play(motion: AnyMotion, keyframes: np.ndarray, tangents: np.ndarray) -> np.ndarray:
    """``(N, C)`` every channel at every frame, played from the keys' values and ``tangents``."""
    return _play(channels(motion), np.asarray(keyframes, dtype=np.intp), tangents, motion.fps)


def fit_curve_tangents(values: np.ndarray, keyframes: np.ndarray, fps: float) -> np.ndarray:
    """Least-squares tangents ``(K, C)`` (value per second) of any dense curves ``values`` ``(N, C)``
    at ``keyframes``: the fit of the module docs on channels of the caller's (a Blender F-curve's)."""
    return _fit(np.asarray(values, dtype=np.float64), np.asarray(keyframes, dtype=np.intp), fps)


def fit_metric_tangents(
    values: np.ndarray, keyframes: np.ndarray, fps: float, metric: np.ndarray
) -> np.ndarray:
    """Tangents ``(K, G, C)`` of ``G`` groups of ``C`` curves ``values`` ``(N, G, C)``, each group
    playing one quantity together (a bone's Euler angles), fitted where the error of that quantity
    is what matters: with ``r_t`` a group's residuals at frame ``t`` and ``M_t`` its positive
    semi-definite ``(C, C)`` ``metric`` (``(N, G, C, C)``),

        minimise  sum_t  r_t^T M_t r_t        (each group on its own).

    For Euler angles ``M_t = J_t^T J_t``, ``J_t`` the angular velocity per unit change of each
    angle, measures the rotation's error: near gimbal lock two angles turn about nearly one axis,
    and only one combination of them need fit (the Blender extension weighs the rotation further
    by how far it moves the body: ``io.blender_scene.euler_bone_metric``).
    ``r_t`` is linear in the tangents and each frame involves its segment's two keys, so the normal
    equations are block tridiagonal (``C x C`` blocks) within a group and the groups independent:
    one banded solve for all, ``O(N G C^2)``. The ridge is :func:`fit_curve_tangents`'s; with
    ``M_t`` the identity this is that fit."""
    y = np.asarray(values, dtype=np.float64)
    keys = np.asarray(keyframes, dtype=np.intp)
    k, (g, c) = len(keys), y.shape[1:]
    if k < 2:
        return np.zeros((k, g, c))
    frames, seg, a0, a1, target = _residuals(y, keys, fps)
    a0, a1 = a0[:, None, None], a1[:, None, None]
    m = metric if len(frames) == len(metric) else metric[frames]
    starts = np.searchsorted(seg, np.arange(k - 1))  # frames come in segment order

    def by_segment(x: np.ndarray) -> np.ndarray:
        return np.add.reduceat(x, starts, axis=0)

    diag = np.zeros((k, g, c, c))
    diag[:-1] = by_segment((a0 * a0)[..., None] * m)
    diag[1:] += by_segment((a1 * a1)[..., None] * m)
    off = by_segment((a0 * a1)[..., None] * m)  # (K - 1, G, C, C): keys k and k + 1
    weighted = np.einsum("tgij,tgj->tgi", m, target)
    rhs = np.zeros((k, g, c))
    rhs[:-1] = by_segment(a0 * weighted)
    rhs[1:] += by_segment(a1 * weighted)
    guess = finite_difference_tangents(keys, y[keys].reshape(k, -1), fps).reshape(k, g, c)
    return _solve_block_tridiagonal(diag, off, rhs, guess)


def fit_coupled_tangents(
    values: np.ndarray,
    keyframes: np.ndarray,
    fps: float,
    metric: Callable[[np.ndarray], np.ndarray],
    chunk: int = 256,
) -> np.ndarray:
    """Tangents ``(K, C)`` of ``C`` curves ``values`` ``(N, C)`` that together play one quantity (a
    rig's pose), fitted where the quantity's error is what matters: with ``r_t`` all the curves'
    residuals at frame ``t`` and ``M_t`` ``(C, C)`` positive semi-definite (``metric(frames)``:
    ``(n, C, C)`` for those frames; ``J_t^T J_t`` with ``J_t`` how a small change of each curve
    moves a skeleton's points, say),

        minimise  sum_t r_t^T M_t r_t.

    :func:`fit_metric_tangents` with one group whose metric couples every curve, asked for
    ``chunk`` frames at a time so that no ``(N, C, C)`` array is held: where one curve's error
    cancels another's (a shoulder's and an elbow's angles moving a hand), the fit weighs them
    together. Each segment's sums of ``a^2 M_t`` are one sparse product over the frames; the normal
    equations are block tridiagonal in ``C x C`` blocks, one banded solve. The sums run over the
    metric's entries: a metric that also has ``entries(frames)`` (its nonzero entries: ``(n, E)``
    values and their rows and columns ``(E,)``, an entry listed twice adding;
    ``io.blender_scene.BodyMetric``) gives only those, any other every one of its ``C^2``."""
    from scipy.sparse import csr_matrix

    y = np.asarray(values, dtype=np.float64)
    keys = np.asarray(keyframes, dtype=np.intp)
    k, c = len(keys), y.shape[1]
    if k < 2:
        return np.zeros((k, c))
    frames, seg, a0, a1, target = _residuals(y, keys, fps)
    entries = getattr(metric, "entries", None) or _every_entry(metric, c)  # M by its (nonzero) entries
    _, rows, cols = entries(frames[:1])
    onto_rows = _onto(rows, c)
    sums, rhs = np.zeros((3 * k, len(rows))), np.zeros((k, c))  # rows: diag, off (k - 1 used), diag's other
    for lo in range(0, len(frames), chunk):
        part = slice(lo, lo + chunk)
        flat = entries(frames[part])[0]  # (n, E) values at (rows, cols) of M_t
        weighted = (flat * target[part][:, cols]) @ onto_rows  # M_t r_t, entry by entry
        n, here, w0, w1 = len(flat), seg[part], a0[part], a1[part]
        frame = np.tile(np.arange(n), 3)
        # every segment sum of the chunk in one product: a0^2 onto key k, a0 a1 onto pair (k, k+1),
        # a1^2 onto key k + 1
        weights = np.concatenate([w0 * w0, w0 * w1, w1 * w1])
        slots = np.concatenate([here, k + here, 2 * k + here + 1])
        sums += csr_matrix((weights, (slots, frame)), shape=(3 * k, n)) @ flat
        both = csr_matrix(
            (np.concatenate([w0, w1]), (np.concatenate([here, here + 1]), frame[: 2 * n])), shape=(k, n)
        )
        rhs += both @ weighted
    dense = _onto(rows * c + cols, c * c)  # the entries' sums into M's blocks (entries listed twice add)
    diag, off = (sums[:k] + sums[2 * k :]) @ dense, sums[k : 2 * k - 1] @ dense
    guess = finite_difference_tangents(keys, y[keys], fps)
    blocks = (diag.reshape(k, 1, c, c), off.reshape(k - 1, 1, c, c), rhs[:, None], guess[:, None])
    return _solve_block_tridiagonal(*blocks)[:, 0]


def _every_entry(
    metric: Callable[[np.ndarray], np.ndarray], c: int
) -> Callable[[np.ndarray], tuple[np.ndarray, np.ndarray, np.ndarray]]:
    """A metric given as ``(n, C, C)`` matrices, by entries (``fit_coupled_tangents``): every one."""
    rows, cols = np.repeat(np.arange(c), c), np.tile(np.arange(c), c)

    def entries(frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        return metric(frames).reshape(len(frames), c * c), rows, cols

    return entries


def _onto(index: np.ndarray, size: int):
    """The sparse ``(E, size)`` matrix that adds entry ``e`` of a row onto column ``index[e]``."""
    from scipy.sparse import csr_matrix

    e = len(index)
    return csr_matrix((np.ones(e), (np.arange(e), index)), shape=(e, size))


def play_curves(values: np.ndarray, keyframes: np.ndarray, tangents: np.ndarray, fps: float) -> np.ndarray:
    """``(N, C)`` the curves ``values`` played from their keys and ``tangents`` (module docs)."""
    return _play(np.asarray(values, dtype=np.float64), np.asarray(keyframes, dtype=np.intp), tangents, fps)


def reconstruct_hermite(
    motion: AnyMotion, keyframes: np.ndarray, tangents: np.ndarray | None = None, aligned: bool = True
) -> AnyMotion:
    """The motion played by the Hermite model (tangents fitted unless given; ``aligned``:
    :func:`with_channels`)."""
    keys = np.asarray(keyframes, dtype=np.intp)
    y = channels(motion)  # once: the fit and the playback read the same channels
    tangents = _fit(y, keys, motion.fps) if tangents is None else np.asarray(tangents, dtype=np.float64)
    if tangents.shape != (len(keys), y.shape[1]):
        raise ValueError(f"tangents must be {len(keys)} keys x {y.shape[1]} channels, got {tangents.shape}")
    return with_channels(motion, _play(y, keys, tangents, motion.fps), aligned)


def reconstruct_hermite_each(motion: AnyMotion, key_sets: list[np.ndarray]) -> AnyMotion:
    """The motion played by the Hermite model from each of ``key_sets`` (tangents fitted), one after
    another: ``M N`` frames, block ``m`` the frames of ``reconstruct_hermite(motion, key_sets[m])``.
    The channels are read once, and a frame's pose depends on its own channels alone, so the
    blocks' forward kinematics run as one (the same positions: a quaternion's sign does not change a
    rotated vector's bits, so the signs are left as played, not made consistent in time)."""
    y = channels(motion)
    sets = [np.asarray(k, dtype=np.intp) for k in key_sets]
    every = np.tile(np.arange(motion.n_frames), len(sets))
    return with_channels(motion[every], _played_each(y, sets, motion.fps), aligned=False)


def _played_each(y: np.ndarray, sets: list[np.ndarray], fps: float) -> np.ndarray:
    """``(M N, C)``: ``_play(y, k, _fit(y, k, fps), fps)`` of each key set ``k`` of ``sets``, one
    after another, with the same numbers. The sets' frames are laid end to end, so every step of
    the fit and the playback runs once over all of them: each frame's terms are the same
    products in the same order, each sum adds the same terms in the same order, and the normal
    equations of all the sets are one tridiagonal system whose blocks do not touch (the entries
    between two sets are 0, which leaves every elimination step as it was)."""
    n = len(y)
    out = np.empty((len(sets) * n, y.shape[1]))
    many = [m for m, k in enumerate(sets) if len(k) >= 2]
    for m, k in enumerate(sets):  # holds before the first key and after the last
        out[m * n : m * n + k[0]] = y[k[0]]
        out[m * n + k[-1] : (m + 1) * n] = y[k[-1]]
    if not many:
        return out
    keys = np.concatenate([sets[m] for m in many])
    sizes = np.array([len(sets[m]) for m in many])
    first = np.concatenate([[0], np.cumsum(sizes)[:-1]])  # each set's first key among ``keys``
    parts = [_segments(sets[m], fps) for m in many]
    frames = np.concatenate([p[0] for p in parts])
    seg = np.concatenate([p[1] + f for p, f in zip(parts, first, strict=True)])  # among ``keys``
    s = np.concatenate([p[2] for p in parts])
    d = np.concatenate([p[3][p[1]] for p in parts])
    values = y[keys]
    h00, h10, h01, h11 = hermite_basis(s)
    a0, a1 = d * h10, d * h11
    target = y[frames] - h00[:, None] * values[seg] - h01[:, None] * values[seg + 1]
    by_set = zip(many, np.split(values, first[1:]), strict=True)
    guess = np.concatenate([finite_difference_tangents(sets[m], v, fps) for m, v in by_set])
    tangents = _solve_tridiagonal(seg, a0, a1, target, sizes, guess)
    at = np.concatenate([m * n + p[0] for m, p in zip(many, parts, strict=True)])
    out[at] = (
        h00[:, None] * values[seg]
        + h01[:, None] * values[seg + 1]
        + d[:, None] * (h10[:, None] * tangents[seg] + h11[:, None] * tangents[seg + 1])
    )
    return out


def _solve_tridiagonal(
    seg: np.ndarray,
    a0: np.ndarray,
    a1: np.ndarray,
    target: np.ndarray,
    sizes: np.ndarray,
    guess: np.ndarray,
) -> np.ndarray:
    """:func:`_fit`'s normal equations and solve for key sets laid end to end (``_played_each``):
    ``sizes`` how many keys each set has, ``seg`` each frame's segment (its first key, among all
    the sets' keys), ``guess`` the keys' finite-difference tangents; each set's ridge from its own
    largest diagonal entry."""
    k = len(guess)  # symmetric tridiagonal, in lower form: the diagonal, then the sub-diagonal
    diag = np.bincount(seg, a0 * a0, minlength=k) + np.bincount(seg + 1, a1 * a1, minlength=k)
    off = np.bincount(seg, a0 * a1, minlength=k)  # 0 at each set's last key: no segment starts there
    # frames come in segment order, each segment a non-empty run: sums over runs, not scattered adds
    starts = np.flatnonzero(np.diff(seg, prepend=-1))
    left = seg[starts]
    rhs = np.zeros(guess.shape)
    rhs[left] = np.add.reduceat(a0[:, None] * target, starts, axis=0)
    rhs[left + 1] += np.add.reduceat(a1[:, None] * target, starts, axis=0)
    ends = np.cumsum(sizes)
    ridge = RIDGE * np.maximum(np.maximum.reduceat(diag, ends - sizes), 1e-300)
    ridge = np.repeat(ridge, sizes)
    banded = np.zeros((2, k))
    banded[0] = diag + ridge
    banded[1] = off
    return solveh_banded(banded, rhs + ridge[:, None] * guess, lower=True)


def _residuals(
    y: np.ndarray, keys: np.ndarray, fps: float
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """What every fit of the tangents needs, for the frames ``keys[0] .. keys[-1]``: the frames,
    their segments, the weights ``a0 = dt h10(s)`` and ``a1 = dt h11(s)`` of the segment's two
    tangents, and ``target`` the curves ``y`` less the keys' values' part (``h00 v_k + h01 v_{k+1}``),
    which the tangents' part must make up: ``p(t) - y(t) = a0 m_k + a1 m_{k+1} - target``."""
    values = y[keys]
    frames, seg, s, dt = _segments(keys, fps)
    h00, h10, h01, h11 = hermite_basis(s)
    d = dt[seg]
    per_frame = (-1,) + (1,) * (y.ndim - 1)  # h00, h01 against the curves' trailing axes
    target = y[frames] - h00.reshape(per_frame) * values[seg] - h01.reshape(per_frame) * values[seg + 1]
    return frames, seg, d * h10, d * h11, target


def _solve_block_tridiagonal(
    diag: np.ndarray, off: np.ndarray, rhs: np.ndarray, guess: np.ndarray
) -> np.ndarray:
    """The tangents ``(K, G, C)`` of ``G`` independent groups from their normal equations: ``diag``
    ``(K, G, C, C)`` the blocks of each key, ``off`` ``(K - 1, G, C, C)`` those of keys ``k`` and
    ``k + 1``, ``rhs`` ``(K, G, C)``; with the ridge towards ``guess`` (the finite-difference
    tangents). Unknowns group by group, key by key: the groups' blocks never meet, and the band
    reaches the next key's block, ``2 C - 1`` above the diagonal; one banded solve."""
    k, g, c = rhs.shape
    ridge = RIDGE * max(float(np.einsum("kgii->kgi", diag).max()), 1e-300)
    u = 2 * c - 1
    banded = np.zeros((u + 1, g * k * c))
    at = (k * c * np.arange(g))[None, :, None] + (c * np.arange(k))[:, None, None]  # (K, G, 1) blocks' firsts
    i, j = np.triu_indices(c)  # the diagonal blocks' upper triangle
    banded[u + i - j, at + j] = diag[:, :, i, j] + np.where(i == j, ridge, 0.0)
    i, j = np.indices((c, c)).reshape(2, -1)
    banded[u + i - j - c, at[1:] + j] = off[:, :, i, j]  # row (k, i), column (k + 1, j)
    solution = solveh_banded(banded, (rhs + ridge * guess).transpose(1, 0, 2).ravel())
    return solution.reshape(g, k, c).transpose(1, 0, 2)


def _fit(y: np.ndarray, keys: np.ndarray, fps: float) -> np.ndarray:
    values = y[keys]
    if len(keys) < 2:
        return np.zeros_like(values)
    _, seg, a0, a1, target = _residuals(y, keys, fps)  # a0, a1: tangents seg and seg + 1
    guess = finite_difference_tangents(keys, values, fps)
    return _solve_tridiagonal(seg, a0, a1, target, np.array([len(keys)]), guess)


def _play(y: np.ndarray, keys: np.ndarray, tangents: np.ndarray, fps: float) -> np.ndarray:
    values = y[keys]
    out = np.empty_like(y)
    out[: keys[0]] = values[0]  # hold before the first key and after the last
    out[keys[-1] :] = values[-1]
    if len(keys) < 2:
        return out
    frames, seg, s, dt = _segments(keys, fps)
    h00, h10, h01, h11 = hermite_basis(s)
    d = dt[seg][:, None]
    out[frames] = (
        h00[:, None] * values[seg]
        + h01[:, None] * values[seg + 1]
        + d * (h10[:, None] * tangents[seg] + h11[:, None] * tangents[seg + 1])
    )
    return out


__all__ = [
    "channels",
    "fit_curve_tangents",
    "fit_metric_tangents",
    "fit_tangents",
    "hermite_basis",
    "play",
    "play_curves",
    "reconstruct_hermite",
]
