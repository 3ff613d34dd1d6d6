"""The paper's method: adaptive temporal ISODATA key-frame extraction.

Zhang, Yu, Zhou and Wei (2013), "An efficient method of key-frame extraction
based on a cluster algorithm", J. Human Kinetics 39. ``../shared/docs/METHOD.md``
is the specification; ``docs/method.md`` explains it to users. Every reading of
ours where the paper is silent is a named option below, with METHOD.md's
default.

Segments are contiguous runs of frames, held as the array of their first
frames; per-segment sums come from prefix sums over frames, so each iteration is
vectorised over frames and loops only over clusters.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from ..motion import AnyMotion, MarkerMotion
from ..objectives.prefix_sums import prefix_sums
from ..solvers.seeds import with_ends
from .base import Diagnostics, MethodSpec, Selection
from .features import WEIGHTS_RULE, WeightSpec, joint_weights, marker_features
from .options import MethodOptions, boolean, choice, derived, either, integer, number, option

LOG_EPS = 1e-12  # added before log(): keeps exact repeats (d = 0) finite


@dataclass(frozen=True)
class Options(MethodOptions):
    """The method's options; defaults are METHOD.md's readings."""

    method = "isodata"

    weights: WeightSpec = option("subtree", "joint weights of the distance (eq. 5)", WEIGHTS_RULE)
    split: str = option("log", "step-1 two-class split on log or raw distances", choice("log", "raw"))
    k_rule: str | int = option(
        "frames",
        "K: N / ON (frames), the runs of large-change pairs (runs), or a number",
        either(choice("frames", "runs"), integer(1)),
    )
    on_frames: int | None = option(
        None, "ON, the smallest cluster in frames", derived(integer(1), "round(25 fps / 120), at least 2")
    )
    max_merges: int = option(2, "L, merges per merge round", integer(0))
    max_iterations: int | None = option(None, "I, iterations of step 2", derived(integer(1), "ceil(N / 2K)"))
    init: str = option(
        "path",
        "initial segments: equal shares of the path (sum sqrt d), of squared distances, or of frames",
        choice("path", "squared", "uniform"),
    )
    refine_passes: int = option(3, "boundary-refinement passes per iteration", integer(0))
    # METHOD.md's rule picks the default spread: the reading under which both split and merge
    # still fire on real motions (docs/benchmarks.md: joint-sum splits on 58 and merges on 50
    # of 61 motions, axis on 33 and 31).
    spread: str = option(
        "joint-sum",
        "cluster spread compared with OS: sum over joints of RMS distance (eq. 4) or max per-axis std",
        choice("joint-sum", "axis"),
    )
    reset: str = option(
        "centres",
        "OS and OC re-set from adjacent cluster centres or from frame pairs inside clusters",
        choice("centres", "members"),
    )
    os_scale: float = option(1.0, "factor on OS", number(0, low_open=True))
    oc_scale: float = option(1.0, "factor on OC", number(0, low_open=True))
    ends: bool = option(True, "add the first and last frame to the key-frames", boolean())
    root_velocity: bool = option(
        False, "add the root velocity (body heights per second) as a feature", boolean()
    )
    global_positions: bool = option(
        False, "C3D markers: global positions instead of relative to each frame's centroid", boolean()
    )


# -- features and distances ------------------------------------------------


@dataclass
class Features:
    """Per-frame features ``F_i,t`` and prefix sums over frames, so that any
    contiguous segment's sums cost ``O(D)`` whatever its length.

    Built from ``q`` of shape ``(N, J, c)`` (c = 4 quaternion components, or
    3 marker coordinates), and optionally one ``extra`` feature ``(N, E)`` (the
    root velocity) that is no joint. The methods work on ``x``, the same numbers
    laid out component-major, ``x[i, comp * J + joint]``, with the extra
    feature's ``E`` columns after them: a weighted distance is then one
    matrix-vector product with ``wx``, and a per-item sum adds ``c`` contiguous
    blocks of ``J`` columns, both far cheaper than reducing a short last axis.
    The items are the ``J`` joints, then the extra feature.
    """

    q: np.ndarray  # (N, J, c): sign-consistent quaternions (c = 4), or marker positions (c = 3)
    w: np.ndarray  # (J,) weights of the joints, or (J + 1,) with the extra feature's last; sum 1
    unit: bool = True  # the joints' features are quaternions, whose centre is the normalised mean
    extra: np.ndarray | None = None  # (N, E): a feature that is no joint (never normalised)

    def __post_init__(self) -> None:
        n, j, c = self.q.shape
        self.joints, self.comps, self.n_joint_cols = j, c, c * j
        self.extra_width = 0 if self.extra is None else self.extra.shape[1]
        self.any_unit = bool(self.unit)
        self.all_unit = self.any_unit and self.extra_width == 0
        self.x = np.ascontiguousarray(self.q.transpose(0, 2, 1)).reshape(n, c * j)
        w = np.asarray(self.w, dtype=np.float64)
        self.wx = np.tile(w[:j], c)  # weight of each column
        if self.extra is not None:
            self.x = np.ascontiguousarray(np.concatenate([self.x, self.extra], axis=1))
            self.wx = np.append(self.wx, np.full(self.extra_width, w[j]))
        self.p1 = prefix_sums(self.x)
        jsq = self.per_joint_dot(self.x, self.x)
        self.pj = prefix_sums(jsq)  # per-item squared norms
        self.pw = prefix_sums(jsq @ self.w)  # weighted squared norms
        self._p2: np.ndarray | None = None

    def per_joint_dot(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Each item's dot product of ``a`` and ``b``: ``(..., D) -> (..., J)``, or ``(..., J + 1)``
        with the extra feature."""
        shape = (self.comps, self.joints)
        cols = self.n_joint_cols
        joints = np.einsum(
            "...cj,...cj->...j",
            a[..., :cols].reshape(a.shape[:-1] + shape),
            b[..., :cols].reshape(b.shape[:-1] + shape),
        )
        if not self.extra_width:
            return joints
        extra = np.einsum("...e,...e->...", a[..., cols:], b[..., cols:])
        return np.concatenate([joints, extra[..., None]], axis=-1)

    @property
    def p2(self) -> np.ndarray:
        """Prefix sums of squared components: only the per-axis spread (``spread="axis"``) needs them."""
        if self._p2 is None:
            self._p2 = prefix_sums(self.x * self.x)
        return self._p2


def features(motion: AnyMotion, opts: Options) -> Features:
    if isinstance(motion, MarkerMotion):  # each marker's position is its feature, all markers weigh the same
        q = marker_features(motion, opts.global_positions)
        return Features(q, np.full(q.shape[1], 1.0 / q.shape[1]), unit=False)
    q = motion.rotations
    w = joint_weights(motion, opts.weights)
    if opts.root_velocity:  # a feature of its own, weighted as the root joint
        vel = np.gradient(motion.root_translation, axis=0) * motion.fps / max(motion.height(), 1e-12)
        w = np.append(w, w[0])
        return Features(q, w / w.sum(), extra=vel)
    return Features(q, w)


def weighted_dist(f: Features, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``sum_t w_t |a_t - b_t|^2`` for rows of ``x`` layout (eq. 5)."""
    diff = a - b
    diff *= diff
    return diff @ f.wx


def joint_sum_dist(f: Features, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """``sum_t |a_t - b_t|`` for rows of ``x`` layout (eq. 4)."""
    diff = a - b
    return np.sqrt(f.per_joint_dot(diff, diff)).sum(axis=-1)


# -- step 1 ----------------------------------------------------------------


def two_class_split(values: np.ndarray) -> tuple[float, np.ndarray]:
    """Exact optimal 1-D two-class split (minimum within-class sum of squares).

    Returns the threshold (the smallest value of the upper class) and the mask
    of the upper class. With fewer than two distinct values everything is in
    the lower class and the threshold is ``inf``.
    """
    v = np.asarray(values, dtype=np.float64)
    order = np.argsort(v, kind="stable")
    s = v[order]
    n = len(s)
    if n < 2 or s[0] == s[-1]:
        return math.inf, np.zeros(n, dtype=bool)
    c1 = np.cumsum(s)
    c2 = np.cumsum(s * s)
    k = np.arange(1, n)  # left class = s[:k]
    left = c2[k - 1] - c1[k - 1] ** 2 / k
    right = (c2[-1] - c2[k - 1]) - (c1[-1] - c1[k - 1]) ** 2 / (n - k)
    cost = left + right
    cost[s[k] == s[k - 1]] = np.inf  # never split between equal values
    best = int(np.argmin(cost)) + 1
    upper = np.zeros(n, dtype=bool)
    upper[order[best:]] = True
    return float(s[best]), upper


def split_distances(d: np.ndarray, how: str) -> np.ndarray:
    """The upper ('large change') class of distances, split on log or raw values."""
    vals = np.log(d + LOG_EPS) if how == "log" else d
    return two_class_split(vals)[1]


@dataclass
class Thresholds:
    dt: float
    os: float
    oc: float
    pair: tuple[int, int] | None  # the adjacent pair (frames or clusters) that gave DT


def thresholds_from(
    f: Features,
    d: np.ndarray,
    a: np.ndarray,
    b: np.ndarray,
    how: str,
    opts: Options,
    upper: np.ndarray | None = None,
) -> Thresholds | None:
    """Step-1 rule on distances ``d[i]`` between items ``a[i]`` and ``b[i]``.

    DT is the smallest distance of the large-change class, OC = DT and OS is
    eq. 4 for the pair that gave DT; ``None`` when the distances do not split.
    """
    if len(d) < 2:
        return None
    upper = split_distances(d, how) if upper is None else upper
    if not upper.any():
        return None
    idx = np.flatnonzero(upper)
    i = int(idx[np.argmin(d[idx])])
    return Thresholds(
        dt=float(d[i]),
        os=float(joint_sum_dist(f, a[i], b[i])) * opts.os_scale,
        oc=float(d[i]) * opts.oc_scale,
        pair=(i, i + 1),
    )


def derived_k(n: int, on: int, d: np.ndarray, upper: np.ndarray, rule: str | int) -> int:
    if isinstance(rule, int):
        return max(1, rule)
    if rule == "runs":  # maximal runs of consecutive large-change pairs
        runs = int(np.count_nonzero(np.diff(np.concatenate([[0], upper.astype(np.int8)])) == 1))
        return int(min(max(2, runs), max(2, n // on)))
    return max(2, round(n / on))


# -- segments --------------------------------------------------------------


@dataclass
class Stats:
    lengths: np.ndarray  # (S,)
    centres: np.ndarray  # (S, D) in the layout of Features.x
    dispersion: np.ndarray  # (S,) mean weighted distance of members to the centre
    spread: np.ndarray  # (S,) compared with OS (see Options.spread)


def _normalised(f: Features, m: np.ndarray) -> np.ndarray:
    """Quaternion means ``(..., D)`` back onto the unit sphere, per joint (marker positions and
    the root velocity stay as they are)."""
    if not f.any_unit:
        return m
    cols = f.n_joint_cols
    m3 = m[..., :cols].reshape(m.shape[:-1] + (f.comps, f.joints))
    norm_sq = np.einsum("...cj,...cj->...j", m3, m3)
    norm_sq[norm_sq == 0] = 1.0
    joints = (m3 / np.sqrt(norm_sq)[..., None, :]).reshape(m.shape[:-1] + (cols,))
    if not f.extra_width:
        return joints
    return np.concatenate([joints, m[..., cols:]], axis=-1)


def segment_sums(prefix: np.ndarray, starts: np.ndarray) -> np.ndarray:
    """Per-segment sums from prefix sums: one gather of the ``S + 1`` bounds (rows
    of a large prefix array are the costly part), then differences."""
    bounds = prefix[np.append(starts, len(prefix) - 1)]
    return bounds[1:] - bounds[:-1]


def _centres(f: Features, sums: np.ndarray, lengths) -> np.ndarray:
    """Centres from segment sums: quaternion means normalised per joint (the mean's
    ``1 / length`` cancels, so it is skipped), marker means as they are."""
    if f.all_unit:
        return _normalised(f, sums)
    return _normalised(f, sums / np.asarray(lengths, dtype=np.float64)[..., None])


def segment_centres(f: Features, starts: np.ndarray) -> np.ndarray:
    """``(S, D)`` per-joint normalised mean of each segment (prefix sums: ``O(S D)``)."""
    return _centres(f, segment_sums(f.p1, starts), np.diff(np.append(starts, len(f.x))))


def segment_stats(f: Features, starts: np.ndarray, opts: Options) -> Stats:
    """Centres, dispersions and spreads of the segments, from prefix sums: ``O(S D)``."""
    n = len(f.x)
    ends = np.append(starts[1:], n)
    lengths = ends - starts
    per = lengths[:, None]
    sums = segment_sums(f.p1, starts)
    centres = _centres(f, sums, lengths)
    # sum over members of |F_u,t - c_t|^2 = sum |F|^2 - 2 c . sum F + n |c|^2, per joint
    joint_sq = segment_sums(f.pj, starts) + f.per_joint_dot(centres, per * centres - 2 * sums)
    joint_sq = np.maximum(joint_sq, 0.0)
    dispersion = joint_sq @ f.w / lengths
    if opts.spread == "axis":
        mean = sums / per
        var = np.maximum(segment_sums(f.p2, starts) / per - mean**2, 0.0)
        spread = np.sqrt(var).max(axis=1)
    else:  # sum over joints of each joint's RMS distance to the centre (the form of eq. 4)
        spread = np.sqrt(joint_sq / per).sum(axis=1)
    return Stats(lengths, centres, dispersion, spread)


def initial_starts(d: np.ndarray, n: int, k: int, how: str) -> np.ndarray:
    """``k`` contiguous segments with equal shares of the cumulative path."""
    k = max(1, min(k, n))
    if how == "uniform":
        step = np.ones(n - 1)
    else:
        step = np.sqrt(d) if how == "path" else d.copy()
    cum = np.concatenate([[0.0], np.cumsum(step)])
    if cum[-1] <= 0:
        cum = np.arange(n, dtype=np.float64)
    targets = cum[-1] * np.arange(1, k) / k
    cuts = np.searchsorted(cum, targets, side="left")
    return np.unique(np.concatenate([[0], np.clip(cuts, 1, n - 1)])).astype(np.intp)


def refine_boundaries(f: Features, starts: np.ndarray, opts: Options, passes: int) -> tuple[np.ndarray, int]:
    """Move frames at segment boundaries to the neighbour whose centre is nearer."""
    n = len(f.x)
    moved_total = 0
    for _ in range(passes):
        if len(starts) < 2:
            break
        centres = segment_centres(f, starts)
        b = starts[1:]  # boundary s sits between segment s (ends at b-1) and s+1 (starts at b)
        # d(x, right) - d(x, left) = |c_r|^2 - |c_l|^2 - 2 x . w (c_r - c_l), for the last
        # frame of each segment and the first of the next: one product instead of four distances
        toward = centres[1:] - centres[:-1]
        toward *= f.wx
        sq = (centres * centres) @ f.wx
        gain = np.einsum("isd,sd->is", f.x[np.stack([b - 1, b])], toward)
        gain *= 2.0
        gain -= sq[1:] - sq[:-1]  # > 0: nearer the right-hand centre
        left_to_right = gain[0] > 0
        right_to_left = gain[1] < 0
        delta = np.where(left_to_right, -1, np.where(right_to_left, 1, 0))
        new = b + delta
        bounds = np.concatenate([[0], new, [n]])
        empty = np.diff(bounds) <= 0  # segments a move would empty: cancel the moves touching them
        cancel = empty[:-1] | empty[1:]
        delta[cancel] = 0
        moved = int(np.count_nonzero(delta))
        if moved == 0:
            break
        moved_total += moved
        starts = np.concatenate([[0], b + delta]).astype(np.intp)
    return starts, moved_total


def absorb_small(f: Features, starts: np.ndarray, on: int, opts: Options) -> tuple[np.ndarray, int]:
    """Merge segments shorter than ON frames into the neighbour with the nearer centre.

    The smallest goes first (the earliest among equals). Segments are a linked
    list with running sums and a heap of the small ones, so each merge costs
    ``O(D + log S)``: only the merged centre is recomputed.
    """
    lengths = np.diff(np.append(starts, len(f.x)))
    if len(starts) < 2 or lengths.min() >= on:
        return starts, 0
    sums = segment_sums(f.p1, starts)
    centres = segment_centres(f, starts)
    size = lengths.tolist()
    count = len(size)
    prev = list(range(-1, count - 1))
    nxt = list(range(1, count + 1))
    nxt[-1] = -1
    alive = np.ones(count, dtype=bool)
    small = [(size[s], s) for s in range(count) if size[s] < on]
    heapq.heapify(small)
    absorbed = 0
    while small and count > 1:
        length, s = heapq.heappop(small)
        if not alive[s] or size[s] != length:
            continue  # merged away, or grown since it was pushed
        left, right = prev[s], nxt[s]
        if left < 0 or right < 0:
            into = right if left < 0 else left
        else:
            d_left, d_right = weighted_dist(f, centres[[left, right]], centres[s])
            into = left if d_left <= d_right else right
        keep, gone = min(s, into), max(s, into)
        sums[keep] += sums[gone]
        size[keep] += size[gone]
        centres[keep] = _centres(f, sums[keep], size[keep])
        alive[gone] = False
        nxt[keep] = nxt[gone]
        if nxt[gone] >= 0:
            prev[nxt[gone]] = keep
        count -= 1
        absorbed += 1
        if size[keep] < on:
            heapq.heappush(small, (size[keep], keep))
    return starts[alive], absorbed


def best_cuts(f: Features, starts: np.ndarray, ends: np.ndarray, min_len: int) -> np.ndarray:
    """For each segment ``[starts[i], ends[i])``, the cut minimising the halves' total
    within-segment weighted SSE; ``-1`` where the segment is shorter than ``2 min_len``.

    From the prefix sums: ``SSE = sum w |F|^2 - |sum F|_w^2 / n`` for each half.
    All segments' candidate cuts are evaluated in one batch, and the first
    minimum of each segment wins (as ``argmin`` would).
    """
    starts, ends = np.asarray(starts, dtype=np.intp), np.asarray(ends, dtype=np.intp)
    cuts = np.full(len(starts), -1, dtype=np.intp)
    n = ends - starts
    ok = np.flatnonzero(n >= 2 * min_len)
    if not len(ok):
        return cuts
    s, e, length = starts[ok], ends[ok], n[ok]
    count = length - 2 * min_len + 1  # candidate cuts per segment
    seg = np.repeat(np.arange(len(ok)), count)
    first = np.cumsum(count) - count
    k = np.arange(len(seg)) - first[seg] + min_len  # left half = frames start .. start + k - 1
    cut = s[seg] + k
    # each segment's start row and total once; per candidate only the row at the cut
    base, total = f.p1[s], f.p1[e] - f.p1[s]
    left_sum = f.p1[cut] - base[seg]
    right_sum = total[seg] - left_sum
    left_sq = f.pw[cut] - f.pw[s][seg]
    right_sq = (f.pw[e] - f.pw[s])[seg] - left_sq
    left_sum *= left_sum
    right_sum *= right_sum
    sse = left_sq - (left_sum @ f.wx) / k + right_sq - (right_sum @ f.wx) / (length[seg] - k)
    lowest = np.minimum.reduceat(sse, first)
    at_min = np.flatnonzero(sse == lowest[seg])
    _, firsts = np.unique(seg[at_min], return_index=True)
    cuts[ok] = cut[at_min[firsts]]
    return cuts


def split_step(f: Features, starts: np.ndarray, st: Stats, th: Thresholds, on: int) -> tuple[np.ndarray, int]:
    """Split every cluster whose dispersion is above the mean and whose spread is above OS."""
    n = len(f.x)
    ends = np.append(starts[1:], n)
    candidates = np.flatnonzero((st.dispersion > st.dispersion.mean()) & (st.spread > th.os))
    cuts = best_cuts(f, starts[candidates], ends[candidates], max(on, 1))
    cuts = cuts[cuts >= 0]
    if not len(cuts):
        return starts, 0
    return np.unique(np.concatenate([starts, cuts])).astype(np.intp), len(cuts)


def merge_step(
    f: Features, starts: np.ndarray, st: Stats, th: Thresholds, max_merges: int
) -> tuple[np.ndarray, int]:
    """Merge up to L adjacent pairs with centre distance below OC, closest first."""
    if len(starts) < 2:
        return starts, 0
    d = weighted_dist(f, st.centres[:-1], st.centres[1:])
    used = np.zeros(len(starts), dtype=bool)
    drop: list[int] = []
    for p in np.argsort(d, kind="stable"):
        if d[p] >= th.oc or len(drop) >= max_merges:
            break
        if used[p] or used[p + 1]:
            continue
        used[p] = used[p + 1] = True
        drop.append(p + 1)  # the boundary between p and p+1
    return (np.delete(starts, drop) if drop else starts), len(drop)


def reset_thresholds(f: Features, starts: np.ndarray, d: np.ndarray, opts: Options) -> Thresholds | None:
    if opts.reset == "centres":
        if len(starts) < 3:
            return None
        c = segment_centres(f, starts)
        dist = weighted_dist(f, c[:-1], c[1:])
        return thresholds_from(f, dist, c[:-1], c[1:], opts.split, opts)
    inside = np.ones(len(d), dtype=bool)
    inside[starts[1:] - 1] = False  # pair (i, i+1) straddles a boundary when i+1 starts a segment
    idx = np.flatnonzero(inside)
    th = thresholds_from(f, d[idx], f.x[idx], f.x[idx + 1], opts.split, opts)
    if th is not None and th.pair is not None:
        i = int(idx[th.pair[0]])
        th.pair = (i, i + 1)
    return th


# -- the method ------------------------------------------------------------


@dataclass
class Trace:
    """What step 2 did; its fields are the diagnostics of the same names."""

    iterations: int = 0
    clusters_per_iteration: list[int] = field(default_factory=list)
    splits: int = 0
    merges: int = 0
    absorptions: int = 0
    boundary_moves: int = 0
    resets: int = 0
    split_rounds: int = 0
    merge_rounds: int = 0
    threshold_history: list[dict[str, float]] = field(default_factory=list)


def cluster(
    f: Features, d: np.ndarray, k: int, on: int, th: Thresholds, opts: Options, iterations: int, trace: Trace
):
    """Step 2: temporally ordered ISODATA. Returns the final segment starts."""
    n = len(f.x)
    starts = initial_starts(d, n, k, opts.init)
    trace.clusters_per_iteration.append(len(starts))
    for it in range(1, iterations + 1):
        trace.iterations = it
        starts, moved = refine_boundaries(f, starts, opts, opts.refine_passes)
        starts, absorbed = absorb_small(f, starts, on, opts)
        st = segment_stats(f, starts, opts)
        c = len(starts)
        changed = bool(moved or absorbed)
        trace.boundary_moves += moved
        trace.absorptions += absorbed
        in_band = k / 2 <= c <= 2 * k
        try_split = c < k / 2 or (it % 2 == 1 and in_band)
        try_merge = c > 2 * k or (it % 2 == 0 and in_band)
        done = 0
        if try_split:
            trace.split_rounds += 1
            starts, done = split_step(f, starts, st, th, on)
            trace.splits += done
        elif try_merge:
            trace.merge_rounds += 1
            starts, done = merge_step(f, starts, st, th, opts.max_merges)
            trace.merges += done
        if done:
            changed = True
            new = reset_thresholds(f, starts, d, opts)
            if new is not None:
                th = new
                trace.resets += 1
            trace.threshold_history.append({"iteration": it, "OS": th.os, "OC": th.oc})
        trace.clusters_per_iteration.append(len(starts))
        if not changed and k / 2 <= len(starts) <= 2 * k:
            break
    return starts, th


def adjust_count(f: Features, starts: np.ndarray, target: int, opts: Options) -> np.ndarray:
    """Merge (closest adjacent centres first) or split (largest within-segment SSE
    first, at the best cut) until there are ``target`` segments.

    Works in rounds of disjoint merges, or of splits of distinct segments, so a
    far target takes a few rounds rather than one round per segment.
    """
    n = len(f.x)
    target = max(1, min(target, n))
    while len(starts) > target:
        c = segment_centres(f, starts)
        d = weighted_dist(f, c[:-1], c[1:])
        used = np.zeros(len(starts), dtype=bool)
        drop: list[int] = []
        for p in np.argsort(d, kind="stable"):
            if len(drop) >= len(starts) - target:
                break
            if not (used[p] or used[p + 1]):
                used[p] = used[p + 1] = True
                drop.append(p + 1)
        starts = np.delete(starts, drop)
    while len(starts) < target:
        st = segment_stats(f, starts, opts)
        sse = st.dispersion * st.lengths
        sse[st.lengths < 2] = -1
        ends = np.append(starts[1:], n)
        chosen = np.argsort(-sse, kind="stable")[: target - len(starts)]
        chosen = chosen[sse[chosen] >= 0]  # sorted by sse: the same as stopping at the first < 0
        cuts = best_cuts(f, starts[chosen], ends[chosen], 1)
        cuts = cuts[cuts >= 0]
        if not len(cuts):
            break
        starts = np.sort(np.concatenate([starts, cuts])).astype(np.intp)
    return starts


def nearest_frames(f: Features, starts: np.ndarray, opts: Options) -> np.ndarray:
    """Step 3: in each segment, the frame nearest its centre."""
    lengths = np.diff(np.append(starts, len(f.x)))
    dist = weighted_dist(f, f.x, np.repeat(segment_centres(f, starts), lengths, axis=0))
    seg = np.repeat(np.arange(len(starts)), lengths)
    order = np.lexsort((dist, seg))  # by segment, then distance: first of each segment wins
    first = np.concatenate([[0], np.cumsum(lengths)[:-1]])
    return np.sort(order[first])


def key_frames(f: Features, starts: np.ndarray, opts: Options) -> np.ndarray:
    """Step 3 and the end frames (unless ``ends=False``)."""
    keys = nearest_frames(f, starts, opts)
    return with_ends(keys, len(f.x)) if opts.ends else keys


@dataclass
class IsodataDiagnostics(Diagnostics):
    """Step 1's derived values, what step 2 did (the fields of :class:`Trace`), and the final segments.

    Only ``ON`` and ``L`` (and ``reason``) are set when no clustering was needed."""

    ON: int
    L: int
    reason: str | None = None  # why no clustering ran
    K: int | None = None
    I: int | None = None
    DT: float | None = None
    DT_pair: list[int] | None = None
    OS: float | None = None
    OC: float | None = None
    large_change_pairs: int | None = None
    adjacent_distances: np.ndarray | None = None  # eq. 5 between frames t and t+1 (not written to files)
    iterations: int | None = None
    clusters_per_iteration: list[int] | None = None
    splits: int | None = None
    merges: int | None = None
    absorptions: int | None = None
    boundary_moves: int | None = None
    resets: int | None = None
    split_rounds: int | None = None
    merge_rounds: int | None = None
    threshold_history: list[dict[str, float]] | None = None
    final_OS: float | None = None
    final_OC: float | None = None
    segments: list[list[int]] | None = None  # [first, last] frame of each final segment
    ends: bool = True  # the end frames were added

    def to_dict(self) -> dict[str, Any]:
        out = super().to_dict()
        out.pop("adjacent_distances")  # N - 1 numbers: for the step-1 figure, not for key files
        return out

    def explain(self) -> str:
        return explain(self)


def select(motion: AnyMotion, count: int | None, options: Options, interpolation: str = "slerp") -> Selection:
    opts = options
    n = motion.n_frames
    on = opts.on_frames if opts.on_frames is not None else max(2, round(25 * motion.fps / 120))
    diag = IsodataDiagnostics(ON=on, L=opts.max_merges, ends=opts.ends)
    if n <= 2:
        diag.reason = "two frames or fewer: the end frames are the key-frames"
        return Selection(np.arange(n), diag)
    f = features(motion, opts)
    d = weighted_dist(f, f.x[:-1], f.x[1:])  # adjacent-frame distances, eq. 5
    upper = split_distances(d, opts.split)
    th = thresholds_from(f, d, f.x[:-1], f.x[1:], opts.split, opts, upper)
    if th is None or float(d.max()) <= 0:
        diag.reason = "no change between frames splits into two classes: only the end frames"
        return Selection(np.array([0, n - 1]), diag)
    if count is not None and opts.ends and count <= 2:
        diag.reason = f"a count of {count}: the end frames"
        return Selection(np.array([0, n - 1])[:count], diag)
    k = derived_k(n, on, d, upper, opts.k_rule)
    target = 0
    if count is not None:  # a target count drives the schedule
        target = max(1, count - 2) if opts.ends else count
        k = target
    iterations = opts.max_iterations if opts.max_iterations is not None else math.ceil(n / (2 * k))
    assert th.pair is not None
    diag.K, diag.I, diag.DT, diag.DT_pair, diag.OS, diag.OC = (
        k,
        iterations,
        th.dt,
        list(th.pair),
        th.os,
        th.oc,
    )
    diag.large_change_pairs, diag.adjacent_distances = int(upper.sum()), d
    trace = Trace()
    starts, final_th = cluster(f, d, k, on, th, opts, iterations, trace)
    if count is not None:
        starts = adjust_count(f, starts, target, opts)
    keys = key_frames(f, starts, opts)
    if count is not None:
        extra = 0
        while len(keys) < count and len(starts) < n:  # a nearest frame coincided with an end
            extra += 1
            starts = adjust_count(f, starts, target + extra, opts)
            keys = key_frames(f, starts, opts)
    for name, value in asdict(trace).items():
        setattr(diag, name, value)
    diag.final_OS, diag.final_OC = final_th.os, final_th.oc
    diag.segments = [[int(s), int(e) - 1] for s, e in zip(starts, np.append(starts[1:], n), strict=True)]
    return Selection(keys, diag)


def explain(p: IsodataDiagnostics) -> str:
    """``keyposer extract --explain``: the method's derived values and what each rule did."""
    if p.K is None:
        return "isodata: " + (p.reason or "no clustering was needed")
    assert p.adjacent_distances is not None and p.DT_pair is not None and p.segments is not None
    lines = [
        "isodata (Zhang et al. 2013), step by step:",
        f"  step 1  {p.large_change_pairs} of {len(p.adjacent_distances)} adjacent pairs are 'large change';",
        f"          DT = {p.DT:.4g} (frames {p.DT_pair[0]}-{p.DT_pair[1]}), OS = {p.OS:.4g}, OC = {p.OC:.4g}",
        f"          K = {p.K}, ON = {p.ON} frames, L = {p.L}, I = {p.I} iterations",
        f"  step 2  {p.iterations} iterations; clusters per iteration: {p.clusters_per_iteration}",
        f"          splits {p.splits} (in {p.split_rounds} split rounds), merges {p.merges} "
        f"(in {p.merge_rounds} merge rounds),",
        f"          small-cluster absorptions {p.absorptions}, boundary moves {p.boundary_moves}, "
        f"threshold re-sets {p.resets}",
        f"          final OS = {p.final_OS:.4g}, OC = {p.final_OC:.4g}",
        f"  step 3  {len(p.segments)} segments -> the frame nearest each centre"
        + (" + the end frames" if p.ends else ""),
    ]
    return "\n".join(lines)


SPEC = MethodSpec(
    "isodata",
    "the paper's method (Zhang et al. 2013): adaptive temporal ISODATA clustering, the frame nearest each centre",
    Options,
    select,
    chooses_count=True,
)
