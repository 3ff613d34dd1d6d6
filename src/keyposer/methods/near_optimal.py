"""keyposer's own method: near-optimal key-frames, with a key count of its own.

The objective is `optimal`'s: by default (``mean``) the total squared error of linear
interpolation of the global positions of the motion's error points between consecutive
key-frames (``objectives/slerp_proxy.py``); with ``objective="worst"`` the worst frame's
(``objectives/worst.py``). Instead of the full ``O(N G k)`` dynamic programme
(``solvers/dynamic.py``) it

1. projects the (detrended) positions onto the principal components that hold
   all but ``1e-6`` of their variance (a few dozen numbers per frame instead of
   ``3 x points``; the objective changes slightly: 4% at 10% keys on a short
   walk, whose interpolation error is itself tiny against its variance);
2. seeds the key-frames at the quantiles of the asymptotically optimal key
   density of linear interpolation, ``|x''|^(2/5)`` (``solvers/seeds.py``,
   ``O(N d)``);
3. refines them by *windowed* dynamic programmes (``solvers/windows.py``): every key may move within a
   window around where it is, all keys jointly, and the best such
   configuration is found exactly; first coarse windows (``+-1.5`` average
   gaps in steps of a quarter gap), which move keys to where the motion needs
   them, then fine ones (single frames, ``+-`` one coarse step), each repeated
   until no key moves. Segment costs come from prefix sums in ``O(d)`` each,
   and the cross terms of all candidate pairs of all layers are a handful of
   batched matrix products; a pass recomputes only the pairs next to a key
   that moved.

For an objective combined by max (``worst``) the windows start from the threshold walk's keys
(``solvers/threshold.py``: the least worst segment at which a greedy walk from the first frame
needs at most ``k`` keys) where those are lower than the density's (the density of its tie-break
sum): the windows move each key by at most one and a half gaps, and a min-max optimum can need
keys far from the density's (a motion that rests, then moves quickly); from the walk's keys the
coarse windows reach half a gap (``WALK_REACH``).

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
per key shared by its two segments (``objectives/hermite_curve.py``, ``solvers/shared_tangents.py``).
A max objective under hermite (``worst``) is minimised on the played curve itself: its segments'
free tangents (``objectives/worst.py``, what `optimal` minimises exactly) are not what plays, one
tangent per key fitted over both its segments, and keys chosen by them played a worse worst frame
than the mean objective's keys on about four files in five. So the keys are the mean objective's
under hermite, then ``HERMITE_WORST_SWEEPS`` sweeps (or ``polish``'s, if more) of key moves that
lower the played worst frame, and moves of the worst frame's own keys (``solvers/polish.py``,
combined by max: it never rises).

With ``polish`` (off by default) the keys then move on the played error itself,
the one keyposer reports (``solvers/polish.py``). A max objective under slerp is played a
segment at a time instead (a slerp frame depends on the keys either side of it alone): the
played worst segment's keys move to where the proxy, scaled on each segment by its playback,
says its two segments are lowest, up to ``polish`` rounds a key (``solvers/descent.py``).

**Its own count** (no ``count``): the fewest keys at which the RMS position
error of the interpolation, over all points and frames, is at most
``tolerance`` (1% of body height) along the greedy insertion of `curve`. An
average over frames does not change with the frame rate, and a motion with
more going on needs more keys to stay within it.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from ..choices import OBJECTIVE_NAMES
from ..metrics import Evaluator
from ..motion import AnyMotion
from ..objectives import OBJECTIVES, SegmentObjective, segment_objective, value
from ..objectives.hermite_curve import HermiteSegmentCosts
from ..objectives.positions import prepared
from ..solvers.descent import Around, lower_worst_segment
from ..solvers.dynamic import gap_bound, solve
from ..solvers.greedy import insertion_order
from ..solvers.polish import polish
from ..solvers.seeds import density_seed, pinned_seed, reseed
from ..solvers.shared_tangents import refine_shared
from ..solvers.threshold import Reaching, walk_keys
from ..solvers.windows import COARSE_REACH, Refiner, refine
from .base import Diagnostics, MethodSpec, Selection
from .options import MethodOptions, integer, number, option

DEFAULT_TOLERANCE = 0.01  # fraction of body height, RMS over points and frames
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
# a max objective's coarse windows after the threshold walk, in average gaps (the walk placed the keys
# of the worst segments; the windows move the others by the tie-break): on a third of the corpus at 2%
# keys, 0.5 against 1.5 kept the worst segment (1.0076x the exact optimum) in 0.8x the time
WALK_REACH = 0.5
WALK_FINE_REACH = 0.5  # and the fine windows half a coarse step (each key is within that of one)
# sweeps of the played-worst polish of a max objective under hermite (then the worst segment's own
# moves, solvers/polish.FINISH_PLAYS): on the corpus at 2 / 5 / 10% keys, before those moves, the
# played worst frame below the mean keys' on 74 / 82 / 84% of files with 1, 2 or 3 sweeps, the worst
# 0.946 / 0.942 / 0.947 of the mean keys' with 1 (0.931 / 0.915 / 0.908 with 3) in 2.0-2.3x the mean
# selection's time (3.9-4.4x with 3); with them and 1 sweep 92 / 94 / 94%, 3.0-3.1x
HERMITE_WORST_SWEEPS = 1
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
        "(solvers/polish.py): each plays the motion about 6 times; a max objective under slerp: rounds a key "
        "of moves of the played worst segment's keys (solvers/descent.py); 0 = none (a max objective under "
        "hermite: at least 1)",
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
    # what the refinement lowers (the objective: objectives/; under hermite the mean's shared
    # tangents, also for a max objective, whose played polish follows)
    objective: float | None = None
    refine_passes: int | None = None
    keys_per_second: float | None = None
    # playbacks of the motion the played-error polish ran (a max objective under slerp: the frames
    # its worst-segment moves played, in whole playbacks, rounded up)
    polish_playbacks: int | None = None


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
    costs: SegmentObjective, n_points: int, height: float, tolerance: float
) -> tuple[int, list[int]]:
    """Fewest greedy keys whose RMS interpolation error is within ``tolerance * height``."""
    target = (tolerance * height) ** 2 * costs.n * n_points  # a total squared error
    order = insertion_order(costs, costs.n, stop_below=target)
    return len(order), order


def select(
    motion: AnyMotion,
    count: int | None,
    options: Options,
    interpolation: str = "slerp",
    pins: tuple[int, ...] = (),
    near: np.ndarray | None = None,
    objective: str = "mean",
) -> Selection:
    """Near-optimal keys of ``objective`` (``objectives/``); with ``pins``, the pins are keys and the
    rest are chosen around them (seeded by the density within each stretch, then refined with the
    pins held). ``near``: another count's keys of this request to start from (``seeds.reseed``), as
    an error budget's next trial does: the refinement then needs few passes."""
    n = motion.n_frames
    if n <= 2 or (count is not None and count >= n):
        return Selection(np.arange(n), NearOptimalDiagnostics(reason="every frame is a key-frame"))
    return _select(motion, count, options, interpolation, pins, *prepared(motion), near, objective)


def _select(
    motion: AnyMotion,
    count: int | None,
    options: Options,
    interpolation: str,
    pins: tuple[int, ...],
    pts: np.ndarray,
    reduced: tuple[np.ndarray, int, int],
    near: np.ndarray | None = None,
    objective_name: str = "mean",
) -> Selection:
    """:func:`select` on the motion's (selection) points and their principal components, computed once."""
    n = motion.n_frames
    pins = tuple(p for p in pins if 0 < p < n - 1)
    x, dims, n_points = reduced
    costs = segment_objective(x, interpolation, objective_name)
    diag = NearOptimalDiagnostics(pca_dims=dims, points=n_points)
    if count is None:
        scale, of = _own_count_scale(motion, pts)
        k, _ = own_count(costs, n_points, scale, options.tolerance)
        diag.rule = f"fewest keys with RMS interpolation error <= {options.tolerance:g} x {of}"
    else:
        k = max(2, count)
    if pins:
        k = max(k, len(pins) + 2)
    sweeps, shared = options.polish, costs  # shared: the objective refined, costs' own by default
    if costs.combine == "max" and interpolation == "hermite":
        # the played worst frame: its tie-break's keys (the mean's), then moves that lower it (docs)
        shared, sweeps = costs.tie_break or costs, max(sweeps, HERMITE_WORST_SWEEPS)
    if isinstance(shared, HermiteSegmentCosts):
        # the slerp proxy's keys at the same count (they sit near where the curve needs keys), then
        # small moves on the played curve's own objective, one tangent per key (shared_tangents.py);
        # unpolished: a polish judges keys by the played error of the model that plays them
        seeding = replace(options, polish=0, max_passes=min(options.max_passes, SEED_PASSES))
        seed = _select(motion, k, seeding, "slerp", pins, pts, reduced, near).keyframes
        keys, passes, objective, diag.seed_objective = refine_shared(
            shared, seed, min(options.max_passes, HERMITE_PASSES), pins, HERMITE_REACH, HERMITE_STEPS
        )
        diag.exact = False
    else:
        # a max objective's key density: its tie-break sum's (the walk starts from its worst alone)
        spread = costs.tie_break if costs.combine == "max" and costs.tie_break is not None else costs
        if near is not None:
            seed = reseed(costs, near, k, pins)
        else:
            seed = pinned_seed(spread, k, pins) if pins else density_seed(spread, k)
        full = lambda: segment_objective(pts.reshape(n, -1), interpolation, objective_name)  # noqa: E731
        keys, objective, passes = _window_keys(costs, full, seed, k, n, options, pins, diag)
    diag.objective, diag.refine_passes = objective, passes
    if sweeps:  # judged by the played error
        # the error points are the selection points unless weights scale those
        evaluator = Evaluator(motion, points=pts if motion.point_weights is None else None)
        combine = OBJECTIVES[objective_name].combine
        if combine == "max" and interpolation == "slerp" and isinstance(costs, Around):
            # played a segment at a time: the worst segment's keys moved (solvers/descent.py)
            keys, frames = lower_worst_segment(evaluator.segment_worst, costs, keys, pins, sweeps * len(keys))
            diag.polish_playbacks = math.ceil(frames / n)
        else:
            played = lambda k: evaluator.frame_errors(k, interpolation)  # noqa: E731
            keys, diag.polish_playbacks = polish(played, keys, sweeps, pins, combine)
    diag.keys_per_second = len(keys) / motion.duration if motion.duration > 0 else None
    return Selection(keys, diag)


def _window_keys(
    costs: SegmentObjective,
    full_costs: Callable[[], SegmentObjective],
    seed: np.ndarray,
    k: int,
    n: int,
    options: Options,
    pins: tuple[int, ...],
    diag: NearOptimalDiagnostics,
) -> tuple[np.ndarray, float, int]:
    """The keys of objective ``costs`` from ``seed`` by the windowed solver (or, on a short motion,
    the exact programme on ``full_costs()``, the objective of the full positions): (keys,
    objective, passes)."""
    # A short motion: the exact programme is the cheaper one, and runs on the full
    # positions, optimal's own objective. (4 (N-1)/(k-1) is a lower bound of
    # optimal's gap bound G, which costs a greedy run to know, where it is below N - 1;
    # the reduced positions' table costs at most the full ones'.)
    least = 4 * (n - 1) / (k - 1) if k >= 3 else 0
    walks = costs.combine == "max" and isinstance(costs, Reaching)
    table = costs.table_work(math.ceil(min(n - 1, least)))
    if k >= 3 and k * n * least + table <= EXACT_BUDGET:
        full = full_costs()
        gap = gap_bound(full, k)
        if k * n * gap + full.table_work(gap) <= EXACT_BUDGET:
            keys, objective = solve(full, k, max(gap, int(np.diff(seed).max())), pins, feasible=seed)
            diag.exact, diag.seed_objective = True, value(costs, seed)
            return keys, objective, 0
    reach, fine = COARSE_REACH, 1.0
    if walks:
        seed, reach, fine = _walked(costs, seed, k, pins), WALK_REACH, WALK_FINE_REACH
    diag.seed_objective = value(costs, seed)
    keys, passes, objective = refine(
        costs, seed, options.max_passes, pins, coarse_reach=reach, fine_reach=fine
    )
    diag.exact = False
    return keys, objective, passes


def _walked(costs: SegmentObjective, seed: np.ndarray, k: int, pins: tuple[int, ...]) -> np.ndarray:
    """A max objective's start: the threshold walk's keys (``solvers/threshold.py``) below the worst
    segment of ``seed``, brought to ``k`` keys (the segments of highest cost split), where their
    worst is lower than ``seed``'s; else ``seed``. The walk costs segments 2 average gaps ahead
    first, further where they reach (up to 16: ``threshold.REACH``)."""
    assert isinstance(costs, Reaching)
    bound = value(costs, seed)
    walked = walk_keys(costs, k, bound, int(np.ceil(2 * (costs.n - 1) / (k - 1))), pins)
    if walked is None:
        return seed
    walked = reseed(costs, walked, k, pins)
    return walked if value(costs, walked) < bound else seed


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
    objectives=OBJECTIVE_NAMES,
)
