"""keyposer's own method: near-optimal key-frames, with a key count of its own.

The objective is `optimal`'s: the total squared error of linear interpolation
of the global positions of the motion's error points between consecutive
key-frames (``segments.py``). Instead of the full ``O(N G k)`` dynamic
programme it

1. projects the (detrended) positions onto the principal components that hold
   all but ``1e-6`` of their variance (a few dozen numbers per frame instead of
   ``3 x points``; the objective changes slightly: 4% at 10% keys on a short
   walk, whose interpolation error is itself tiny against its variance);
2. seeds the key-frames at the quantiles of the asymptotically optimal key
   density of linear interpolation, ``|x''|^(2/5)`` (``density_seed``,
   ``O(N d)``);
3. refines them by *windowed* dynamic programmes: every key may move within a
   window around where it is, all keys jointly, and the best such
   configuration is found exactly; first coarse windows (``+-1.5`` average
   gaps in steps of a quarter gap), which move keys to where the motion needs
   them, then fine ones (single frames, ``+-`` one coarse step), each repeated
   until no key moves. Segment costs come from prefix sums in ``O(d)`` each,
   and the cross terms of all candidate pairs of all layers are a handful of
   batched matrix products; a pass recomputes only the pairs next to a key
   that moved.

Each pass costs ``O(k W^2 d)`` with about 13 candidates ``W`` per key: linear in
the length of the motion for a fixed key ratio. On a short motion (``k N G``
at most ``2e7``, with `optimal`'s gap bound ``G``) the exact programme is
cheaper than the windows and is run instead, on the full positions: there
the result *is* `optimal`'s. The result is never worse than its seed on the objective (the
seed lies inside every window).

Under ``interpolation="hermite"`` the seed is the slerp proxy's keys at the
same count (at most ``SEED_PASSES`` windowed passes per stage: more moved the
final keys by nothing measurable), and the windows (a quarter gap in steps of an
eighth, then single frames) run on the played curve's own objective, one tangent
per key shared by its two segments (``hermite_segments.py``, ``shared_tangents.py``).

With ``polish`` (off by default) the keys then move on the played error itself,
the one keyposer reports (``played_polish.py``).

**Its own count** (no ``count``): the fewest keys at which the RMS position
error of the interpolation, over all points and frames, is at most
``tolerance`` (1% of body height) along the greedy insertion of `curve`. An
average over frames does not change with the frame rate, and a motion with
more going on needs more keys to stay within it.
"""

from __future__ import annotations

import math
import weakref
from dataclasses import dataclass, replace
from typing import Protocol

import numpy as np

from ..metrics import Evaluator
from ..motion import AnyMotion
from .base import Diagnostics, MethodSpec, Selection, with_ends
from .curve import insertion_order
from .hermite_segments import HermiteSegmentCosts
from .kernels import backtrack, layer_costs, passes_until_no_gain, window_candidates
from .optimal import gap_bound, segment_costs, solve
from .options import MethodOptions, integer, number, option
from .played_polish import polish
from .segments import SegmentCosts
from .shared_tangents import refine_shared

DEFAULT_TOLERANCE = 0.01  # fraction of body height, RMS over points and frames
PCA_KEEP = 1.0 - 1e-6  # variance kept by the projection
LAYER_CHUNK = 512  # layers whose pair costs are held in memory at once
COARSE_REACH = 1.5  # average gaps a key may move in the coarse passes
CONTACT_REACH = 0.25  # likewise, when --contacts keep moves the keys with the slide in the objective
CONTACT_STEPS = 8  # and its steps per average gap (the fine passes reach one step)
# Under hermite the refinement starts from the slerp proxy's keys, near where the curve wants them
HERMITE_REACH = 0.25  # average gaps a key may move
HERMITE_STEPS = 8  # steps per average gap of the Hermite refinement (slerp's: 4)
# passes per stage of the Hermite refinement, at most: measured on a quarter of the corpus, passes
# after the fourth lower the played error by 0.3% at 2% and 10% keys, in up to a third more time
HERMITE_PASSES = 4
# passes per stage of the slerp seed under hermite, at most: on the 5,000-frame bench motion at 2, 5
# and 10% keys, 2 against 20 changed the hermite objective by 0 / +0.6 / +0.2% (the refinement moves
# the keys on anyway) and the seed's time by -5 / -18 / -17% (4 passes in all against 5 / 8 / 8)
SEED_PASSES = 2
EXACT_BUDGET = 2e7  # below this many k x N x G table entries the exact programme is the cheaper one


@dataclass(frozen=True)
class Options(MethodOptions):
    method = "near-optimal"

    tolerance: float = option(
        DEFAULT_TOLERANCE,
        "own count: fewest keys with RMS interpolation error at most this fraction of body height",
        number(0, 1, low_open=True),
    )
    max_passes: int = option(20, "windowed passes per stage, at most (under hermite at most 4)", integer(1))
    polish: int = option(
        0,
        "sweeps of key moves judged by the played (reported) error after the proxy's refinement "
        "(methods/played_polish.py): each plays the motion about 6 times; 0 = none",
        integer(0),
    )


@dataclass
class NearOptimalDiagnostics(Diagnostics):
    reason: str | None = None  # why no selection ran
    pca_dims: int | None = None  # components the positions were projected on
    points: int | None = None  # error points
    rule: str | None = None  # the own-count rule, when it chose the count
    exact: bool | None = None  # the exact programme ran (a short motion)
    seed_objective: float | None = None
    # what the refinement lowers (slerp: segments.py summed; hermite: shared tangents)
    objective: float | None = None
    refine_passes: int | None = None
    keys_per_second: float | None = None
    polish_playbacks: int | None = None  # playbacks of the motion the played-error polish ran


def reduced_positions(motion: AnyMotion, pts: np.ndarray | None = None) -> tuple[np.ndarray, int, int]:
    """Positions of the error points (``motion.selection_points()``, unless given) on their
    principal components; (x, dims, points)."""
    pts = motion.selection_points() if pts is None else pts
    x = pts.reshape(motion.n_frames, -1)
    x = x - x.mean(axis=0)
    n, width = x.shape
    if n < 3:
        return x, width, pts.shape[1]
    if width <= n:  # the components from the (3P)^2 covariance
        w, v = np.linalg.eigh(x.T @ x)
        w, v = w[::-1], v[:, ::-1]
        d = _kept(w, width)
        return x @ v[:, :d], d, pts.shape[1]
    # More coordinates than frames (a face rig, a dense marker set): the same projections
    # from the N^2 Gram matrix, x v_i = u_i sqrt(w_i), so cost stays linear in the points.
    w, u = np.linalg.eigh(x @ x.T)
    w, u = np.maximum(w[::-1], 0.0), u[:, ::-1]
    d = _kept(w, n)
    return u[:, :d] * np.sqrt(w[:d]), d, pts.shape[1]


def _kept(w: np.ndarray, most: int) -> int:
    """Components holding all but ``1 - PCA_KEEP`` of the variance (eigenvalues ``w``, descending)."""
    total = w.sum()
    d = most if total <= 0 else int(np.searchsorted(np.cumsum(w) / total, PCA_KEEP)) + 1
    return max(1, min(d, most))


class PairTerm(Protocol):
    """An extra segment cost added to the objective (``--contacts keep``: the weighted slide)."""

    def cost(self, a: np.ndarray, b: np.ndarray) -> np.ndarray: ...


class _Windows:
    """Candidate frames (``+-half_width`` steps of ``step`` frames around each key) and their pair costs,
    kept between passes: a transition's costs depend only on its two keys, so a
    pass recomputes only the transitions next to a key that moved."""

    def __init__(
        self,
        costs: SegmentCosts,
        half_width: int,
        step: int = 1,
        pins: tuple[int, ...] = (),
        term: PairTerm | None = None,
    ):
        self.costs = costs
        self.term = term
        self.offs = step * np.arange(-half_width, half_width + 1)
        self.keys: np.ndarray | None = None
        self.pair = np.empty((0, len(self.offs), len(self.offs)))
        self.pins = np.asarray(pins, dtype=np.intp)

    def pair_costs(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cand, ok = window_candidates(keys, self.offs, self.costs.n, self.pins)
        k = len(keys)
        if self.keys is None or len(self.keys) != k or len(self.pair) != k - 1:
            todo = np.arange(k - 1)
            self.pair = np.empty((k - 1, len(self.offs), len(self.offs)))
        else:
            moved = keys != self.keys
            todo = np.flatnonzero(moved[:-1] | moved[1:])
        for lo in range(0, len(todo), LAYER_CHUNK):
            rows = todo[lo : lo + LAYER_CHUNK]
            pc = layer_costs(self.costs, cand, rows)  # the hand-expanded kernel of the slerp proxy
            pc[~ok[rows]] = np.inf
            pc.transpose(0, 2, 1)[~ok[rows + 1]] = np.inf
            if self.term is not None:
                a, b = np.broadcast_arrays(cand[rows][:, :, None], cand[rows + 1][:, None, :])
                finite = np.isfinite(pc)
                pc[finite] += self.term.cost(a[finite], b[finite])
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
    tot = np.empty((width, width))
    for m in range(k - 1):  # min-plus recursion, layer by layer
        np.add(best[:, None], pair[m], out=tot)
        i = tot.argmin(axis=0)
        back[m] = i
        best = tot[i, cols]
    return backtrack(cand, back, best)


def _passes(
    costs: SegmentCosts,
    keys: np.ndarray,
    total: float,
    half_width: int,
    step: int,
    max_passes: int,
    pins: tuple[int, ...] = (),
    term: PairTerm | None = None,
):
    """Windowed DP passes with one window shape until the objective stops falling."""
    windows = _Windows(costs, half_width, step, pins, term)
    return passes_until_no_gain(lambda keys: windowed_dp(windows, keys), keys, total, max_passes)


def refine(
    costs: SegmentCosts,
    keys: np.ndarray,
    max_passes: int = 20,
    pins: tuple[int, ...] = (),
    coarse_reach: float = COARSE_REACH,
    steps_per_gap: int = 4,
    term: PairTerm | None = None,
) -> tuple[np.ndarray, int, float]:
    """Coarse, then fine, windowed DP passes; (keys, passes, objective); ``pins`` (among ``keys``) stay;
    ``term`` adds its cost to every segment's.

    Coarse: every key may move ``+-coarse_reach`` average gaps (1.5) in steps of
    ``1/steps_per_gap`` of a gap (a quarter: about 13 candidates per key), which
    lets keys migrate to where the motion needs them. Fine: ``+-`` one step in
    single frames. Each stage runs
    until no key moves; each pass is never worse than the one before.
    """
    keys = np.asarray(keys, dtype=np.intp)
    k = len(keys)
    total = float(costs.cost(keys[:-1], keys[1:]).sum()) if k > 1 else 0.0
    if term is not None and k > 1:
        total += float(term.cost(keys[:-1], keys[1:]).sum())
    if k < 3:
        return keys, 0, total
    gap = max(2, math.ceil((costs.n - 1) / (k - 1)))
    step = max(1, gap // steps_per_gap)
    reach = math.ceil(coarse_reach * gap / step)
    keys, total, coarse = _passes(costs, keys, total, reach, step, max_passes, pins, term)
    fine = 0
    if step > 1:
        keys, total, fine = _passes(costs, keys, total, step, 1, max_passes, pins, term)
    return keys, coarse + fine, total


class Refiner:
    """near-optimal's slerp objective, and its windowed refinement with an extra segment cost in
    it: how ``--contacts keep`` re-chooses near-optimal's keys with the slide in the objective
    (``contact_keys.py``). ``pins`` stay where they are."""

    def __init__(self, motion: AnyMotion, pins: tuple[int, ...] = (), max_passes: int = 20):
        self.costs = SegmentCosts(_prepared(motion)[1][0])
        self.max_passes = max_passes
        self.pins = pins

    def objective(self, keys: np.ndarray) -> float:
        """The proxy of ``segments.py`` summed over the segments of ``keys``."""
        return float(self.costs.cost(keys[:-1], keys[1:]).sum()) if len(keys) > 1 else 0.0

    def refine(self, keys: np.ndarray, term: PairTerm) -> np.ndarray:
        """``keys`` moved (coarse, then fine windows) to lower the objective plus ``term``."""
        return refine(
            self.costs,
            keys,
            self.max_passes,
            self.pins,
            coarse_reach=CONTACT_REACH,
            steps_per_gap=CONTACT_STEPS,
            term=term,
        )[0]


def cumulative_density(costs: SegmentCosts, k: int) -> np.ndarray:
    """``(N,)`` the cumulative key density of ``density_seed`` for ``k`` keys (trapezoids over frames)."""
    n = costs.n
    h = max(1, round((n - 1) / (k - 1) / 2))
    t = np.arange(n)
    local = costs.cost(np.clip(t - h, 0, n - 1), np.clip(t + h, 0, n - 1))
    rho = local**0.2
    rho += 1e-9 * rho.max() + 1e-300  # still stretches still get a few keys, evenly
    return np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]))])


def density_seed(costs: SegmentCosts, k: int) -> np.ndarray:
    """``k`` keys spaced by the asymptotically optimal density of linear interpolation.

    A segment of length ``h`` around frame ``t`` costs about ``|x''(t)|^2 h^5``,
    so the total error for a key density ``rho`` is smallest with ``rho``
    proportional to ``|x''|^(2/5)``. ``|x''(t)|^2`` is read off the cost of the
    segment ``t - h .. t + h`` with ``h`` half an average gap (which smooths
    the noise of a second difference at the scale the keys can resolve); the
    keys are then the quantiles of the cumulative density. ``O(N D)``.
    """
    n = costs.n
    cum = cumulative_density(costs, k)
    keys = np.searchsorted(cum, cum[-1] * np.arange(k) / (k - 1))
    # strictly increasing, first and last frame included
    i = np.arange(k)
    keys = np.minimum(np.maximum.accumulate(np.clip(keys, 0, n - 1) - i), n - k) + i
    keys[0], keys[-1] = 0, n - 1
    return keys.astype(np.intp)


def _own_count_scale(motion: AnyMotion, pts: np.ndarray) -> tuple[float, str]:
    """The length the own count's tolerance is a fraction of, and what it is: the body height;
    where that is 0 (a skeleton whose offsets are all zero), the extent of the motion's travel,
    the diagonal of the box its points move in (0 too where nothing moves: then the two ends)."""
    height = motion.height()
    if height > 0:
        return height, "height"
    travel = float(np.linalg.norm(np.ptp(pts.reshape(-1, 3), axis=0)))
    return travel, "the motion's extent (the diagonal of the box its points move in: body height is 0)"


def own_count(
    costs: SegmentCosts | HermiteSegmentCosts, n_points: int, height: float, tolerance: float
) -> tuple[int, list[int]]:
    """Fewest greedy keys whose RMS interpolation error is within ``tolerance * height``."""
    target = (tolerance * height) ** 2 * costs.n * n_points  # a total squared error
    order = insertion_order(costs, costs.n, stop_below=target)
    return len(order), order


def reseed(costs: SegmentCosts, keys: np.ndarray, k: int, pins: tuple[int, ...] = ()) -> np.ndarray:
    """``keys`` (another count's refined keys, with the ends) brought to ``k`` keys, the seed of a
    warm start: to add keys, the segments of highest cost split at their middles; to drop keys,
    those whose removal raises the cost least, ``cost(a, c) - cost(a, b) - cost(b, c)`` for a key
    ``b`` between ``a`` and ``c``, no two neighbours in one round, never an end or a pin."""
    keys = with_ends(keys, costs.n)
    k = max(k, len(set(pins) | {0, costs.n - 1}))
    held = np.isin(keys, np.asarray(pins, dtype=np.intp))
    while len(keys) < k:
        cost = np.where(np.diff(keys) >= 2, costs.cost(keys[:-1], keys[1:]), -np.inf)
        split = np.argsort(-cost, kind="stable")[: min(k - len(keys), int(np.isfinite(cost).sum()))]
        if not len(split):
            break
        keys = np.union1d(keys, (keys[split] + keys[split + 1]) // 2)
        held = np.isin(keys, np.asarray(pins, dtype=np.intp))
    while len(keys) > k:
        a, b, c = keys[:-2], keys[1:-1], keys[2:]
        rise = costs.cost(a, c) - costs.cost(a, b) - costs.cost(b, c)
        rise[held[1:-1]] = np.inf
        drop = np.zeros(len(keys), dtype=bool)
        for i in np.argsort(rise, kind="stable")[: len(keys) - k]:
            if np.isfinite(rise[i]) and not (drop[i] or drop[i + 2]):  # keys[i + 1], its neighbours kept
                drop[i + 1] = True
        if not drop.any():
            break
        keys, held = keys[~drop], held[~drop]
    return keys


def pinned_seed(costs: SegmentCosts, k: int, pins: tuple[int, ...]) -> np.ndarray:
    """``k`` keys holding ``pins``: the pins and the ends, the rest spread by the key density."""
    from .pinned import allocate

    n = costs.n
    bounds = np.unique(np.concatenate([[0, n - 1], np.asarray(pins, dtype=np.intp)]))
    k = max(k, len(bounds))
    cum = cumulative_density(costs, k)
    give = allocate(cum[bounds[1:]] - cum[bounds[:-1]], np.diff(bounds) - 1, k - len(bounds))
    keys = [bounds]
    for a, b, c in zip(bounds[:-1], bounds[1:], give, strict=True):
        if c:  # c keys at the density's quantiles inside (a, b)
            inner = np.searchsorted(cum, cum[a] + (cum[b] - cum[a]) * np.arange(1, c + 1) / (c + 1))
            inner = np.clip(inner, a + 1, b - 1)
            inner = np.minimum(np.maximum.accumulate(inner - np.arange(c)), b - c) + np.arange(c)
            keys.append(inner)
    return np.unique(np.concatenate(keys)).astype(np.intp)


def select(
    motion: AnyMotion,
    count: int | None,
    options: Options,
    interpolation: str = "slerp",
    pins: tuple[int, ...] = (),
    near: np.ndarray | None = None,
) -> Selection:
    """Near-optimal keys; with ``pins``, the pins are keys and the rest are chosen around them
    (seeded by the density within each stretch, then refined with the pins held). ``near``:
    another count's keys of this request to start from (:func:`reseed`), as an error budget's
    next trial does: the refinement then needs few passes."""
    n = motion.n_frames
    if n <= 2 or (count is not None and count >= n):
        return Selection(np.arange(n), NearOptimalDiagnostics(reason="every frame is a key-frame"))
    return _select(motion, count, options, interpolation, pins, *_prepared(motion), near=near)


# What select() computes of a motion before any count: an error budget, --contacts keep and
# pins select on one motion many times. Keyed weakly: it lives as long as the motion does.
_PREPARED: weakref.WeakKeyDictionary[AnyMotion, tuple[np.ndarray, tuple[np.ndarray, int, int]]] = (
    weakref.WeakKeyDictionary()
)


def _prepared(motion: AnyMotion) -> tuple[np.ndarray, tuple[np.ndarray, int, int]]:
    """The motion's selection points and their principal components (:func:`reduced_positions`),
    computed once per motion."""
    if motion not in _PREPARED:
        pts = motion.selection_points()
        _PREPARED[motion] = (pts, reduced_positions(motion, pts))
    return _PREPARED[motion]


def _select(
    motion: AnyMotion,
    count: int | None,
    options: Options,
    interpolation: str,
    pins: tuple[int, ...],
    pts: np.ndarray,
    reduced: tuple[np.ndarray, int, int],
    near: np.ndarray | None = None,
) -> Selection:
    """:func:`select` on the motion's (selection) points and their principal components, computed once."""
    n = motion.n_frames
    pins = tuple(p for p in pins if 0 < p < n - 1)
    x, dims, n_points = reduced
    costs = segment_costs(x, interpolation)
    diag = NearOptimalDiagnostics(pca_dims=dims, points=n_points)
    if count is None:
        scale, of = _own_count_scale(motion, pts)
        k, _ = own_count(costs, n_points, scale, options.tolerance)
        diag.rule = f"fewest keys with RMS interpolation error <= {options.tolerance:g} x {of}"
    else:
        k = max(2, count)
    if pins:
        k = max(k, len(pins) + 2)
    if isinstance(costs, HermiteSegmentCosts):
        # the slerp proxy's keys at the same count (they sit near where the curve needs keys), then
        # small moves on the played curve's own objective, one tangent per key (shared_tangents.py);
        # unpolished: a polish judges keys by the played error of the model that plays them
        seeding = replace(options, polish=0, max_passes=min(options.max_passes, SEED_PASSES))
        seed = _select(motion, k, seeding, "slerp", pins, pts, reduced, near).keyframes
        keys, passes, objective, diag.seed_objective = refine_shared(
            costs, seed, min(options.max_passes, HERMITE_PASSES), pins, HERMITE_REACH, HERMITE_STEPS
        )
        diag.exact = False
    else:
        if near is not None:
            seed = reseed(costs, near, k, pins)
        else:
            seed = pinned_seed(costs, k, pins) if pins else density_seed(costs, k)
        diag.seed_objective = float(costs.cost(seed[:-1], seed[1:]).sum())
        keys, objective, passes = _slerp_keys(costs, seed, k, n, pts, options, pins, diag)
    diag.objective, diag.refine_passes = objective, passes
    if options.polish:  # judged by the played error
        # the error points are the selection points unless weights scale those
        evaluator = Evaluator(motion, points=pts if motion.point_weights is None else None)
        keys, diag.polish_playbacks = polish(evaluator, keys, interpolation, options.polish, pins)
    diag.keys_per_second = len(keys) / motion.duration if motion.duration > 0 else None
    return Selection(keys, diag)


def _slerp_keys(
    costs: SegmentCosts,
    seed: np.ndarray,
    k: int,
    n: int,
    pts: np.ndarray,
    options: Options,
    pins: tuple[int, ...],
    diag: NearOptimalDiagnostics,
) -> tuple[np.ndarray, float, int]:
    """The slerp proxy's keys from ``seed``: (keys, objective, passes)."""
    # A short motion: the exact programme is the cheaper one, and runs on the full
    # positions, optimal's own objective. (4 (N-1)/(k-1) is a lower bound of
    # optimal's gap bound G, which costs a greedy run to know.)
    if k >= 3 and k * n * 4 * (n - 1) / (k - 1) <= EXACT_BUDGET:
        full = segment_costs(pts.reshape(n, -1), "slerp")
        gap = gap_bound(full, k)
        if k * n * gap <= EXACT_BUDGET:
            keys, objective = solve(full, k, max(gap, int(np.diff(seed).max())), pins)
            diag.exact = True
            return keys, objective, 0
    keys, passes, objective = refine(costs, seed, options.max_passes, pins)
    diag.exact = False
    return keys, objective, passes


SPEC = MethodSpec(
    "near-optimal",
    "keyposer's own: within 0.1% of optimal's objective, at a fraction of its time",
    Options,
    select,
    chooses_count=True,
    chooses_for_playback=True,
    takes_pins=True,
    warm_starts=True,
    refiner=lambda motion, options, pins: Refiner(motion, pins, options.max_passes),
)
