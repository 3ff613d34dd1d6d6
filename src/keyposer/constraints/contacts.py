"""``--contacts keep``: keys that keep planted feet planted, with the slide in the objective where
the method allows it, and more keys where feet still slide.

Interpolating joint rotations between keys (slerp or Hermite) moves a planted foot: the foot is
at the end of a chain of rotations, and a straight path in rotation space is a curved path for
the foot. **The goal**: the 95th percentile of the reconstruction's planted speed
(``contacts.py``) at most :data:`SLIDE_RATIO` times the original's own, ``s``, by each of two
definitions of a planted sample (:class:`SlideLimit`): keyposer's detector, and the plain one
that covers the whole stance (heel strike and toe-off too), each with its own ``s``. "The planted
samples over ``s``" below are both definitions' samples over their own limits. With the method's
own count, the keys also keep the mean position error within :data:`ERROR_ALLOWANCE` of the
unconstrained keys' where some count up to twice the own does (the feet are not bought with the
rest of the motion); else they are the fewest found that keep the feet.

**1. The slide in the objective** (methods with a ``refiner``, `near-optimal` and `optimal`,
under slerp). The keys are re-chosen by the refiner (``solvers/windows.Refiner``) on

    sum over segments of  cost(a, b) + lambda slide(a, b),

the method's proxy plus the segment's planted samples over ``s`` (``objectives/slide.py``; a
slerp segment's slide depends on its two keys alone). On a short take this is the exact optimum
at the count; on a long one only the keys of the segments that slide most move
(:func:`_away_from_slides`, :data:`SLIDE_SHARE`). ``lambda`` runs over :data:`WEIGHTS`, powers of
4 times the proxy per planted sample; the smallest that meets the goal is kept, as it costs the
rest of the motion least. With a count asked for, that is all. With the method's own count
``k0``: the fewest keys from ``k0`` up that meet the goal and the error allowance (tried at
``k0``, then at :data:`COUNT_STEPS` times it, bisected below the first that meets both).

**2. Under hermite** a segment's curve also depends on the tangents it shares with its
neighbours, so the slide is no cost of its two keys. Three starts (:func:`_from_starts`): the
method's keys, and those keys moved by each of two stand-ins for the curve's slide in the
objective (``lambda`` 16 times the proxy per planted sample, by the windows on any take): the
slerp segments' slide, and each segment's slide played with its own best end tangents
(``objectives/slide.HermiteSlideCosts``). Each start gets keys added (3) and removed (4),
and the start that ends with fewest is kept: no start wins on every file, and which does shows
only at the end. (On a take of :data:`LOCAL_FRAMES` or more: two starts, the one with fewer keys
added pruned.)

**3. More keys** (every other method, and wherever the above falls short,
:func:`add_keys_where_feet_slide`): each round plays the keys back and counts, in every contact,
its planted samples over ``s``; all but 5% of them must go. The contacts with the most go first,
each keyed at its fastest sample over ``s``, until those keyed hold as many as must go. Rounds
repeat until the goal is met or every frame is a key.

**4. Then fewer** (:func:`_prune`): a round keys more stretches than the goal needs (under hermite
the more so: a key's fitted tangents reach its neighbours), so each key in turn, first to last,
is removed where the goal still holds and the mean error stays within the allowance; a method of
its own rule (uniform, say) keeps its keys, only those added may go. Under hermite on takes under
:data:`LOCAL_FRAMES`, a key that cannot go alone goes with one neighbour moved, between its own
neighbours, to where the feet slide least, else with both (:class:`_StretchJudge`): greedy
removal leaves each key where a round of added keys put it, and a stance two keys held is often
held by one moved. Under slerp, where the slide in the objective met the goal only above the own
count, the keys of each weight tried at that count are added to and pruned too, the fewest kept
(:func:`_fewest`).

How a removal is judged: under slerp from the segments already played (``budget_figures.py``);
under hermite on a long take, on the stretch of a few keys around it, checked on the whole take
every few removals (a whole playback per trial made the removal quadratic in the length). What
each part gained and cost on the shared walks, and what was tried and not kept:
``docs/benchmarks.md``, "Foot contacts".
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from ..metrics import Evaluator
from ..motion import AnyMotion
from ..objectives.slide import HermiteSlideCosts, SlideCosts
from .budget_figures import SegmentFigures

SLIDE_RATIO = 1.5  # the reconstruction's planted-foot speed (p95) may be this much above the original's
WEIGHTS = 4.0 ** np.arange(-3, 9)  # lambda, in units of the proxy per planted sample
FIRST_WEIGHT = 5  # index into WEIGHTS of the first tried (4^2: where most walks succeed)
COUNT_STEPS = (1.1, 1.25, 1.5, 2.0)  # own count: key counts tried above it (fractions of it), then bisected
ERROR_ALLOWANCE = 1.05  # own count: the mean error may be this much above the unconstrained keys'
# the keys that move with the slide in the objective: the two of each of the segments that slide
# most, until they hold this many times the samples over the limit that must go (3: slower for
# the same contact figures; their neighbours too: the same)
SLIDE_SHARE = 2.0
# passes of key removal after keys were added (_prune): a third removed none on the shared walks
PRUNE_PASSES = 2
# under hermite on a take this long, a removal is judged on the stretch of LOCAL_KEYS keys either
# side of it (a key's fitted tangents reach a few neighbours), checked whole every few removals
LOCAL_FRAMES = 10_000
LOCAL_KEYS = 5
SPLICE_KEYS = 2  # of which the frames within this many keys are put in
CHECK_EVERY = 8  # removals between checks on the whole take
# under hermite on takes shorter than LOCAL_FRAMES, passes of removals with a move (a neighbour of
# the removed key moved where the feet slide least), each judged on the whole take: a second pass
# removed few keys more for much more time; on longer takes the stretches' checks failed
MOVE_PASSES = 1
# passes of removals alone before them: the moves take what a second pass would, and more
PASSES_BEFORE_MOVES = 1
# a removal that no move of one neighbour allows is tried with both moved (one key after the
# other along its range: as few keys as the whole grid, in less time)
TWO_MOVES = True
PAIR_TRIES = 3  # places of the two neighbours within the slide limits checked for the error limit
MOVE_COARSE = 8  # a removal with a move: the neighbour's places first tried between its neighbours


class _Weighted:
    """``lambda slide(a, b)``: the term the refinement adds to each segment's cost."""

    def __init__(self, costs: SlideCosts, weight: float):
        self.costs, self.weight = costs, weight

    def cost(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        return self.weight * self.costs.cost(a, b)

    def table(self, max_gap: int) -> np.ndarray:
        return self.weight * self.costs.table(max_gap)

    def table_work(self, max_gap: int) -> float:
        return self.costs.table_work(max_gap)


@dataclass(frozen=True)
class SlideLimit:
    """One definition's planted samples and the speed their 95th percentile must stay within:
    :data:`SLIDE_RATIO` times the original's own over the same samples (file units per second)."""

    planted: np.ndarray  # (N, C)
    limit: float
    groups: tuple[tuple[tuple[int, int], ...], ...]  # per contact point, the stretches keys are added to


class ContactGoal:
    """The slide goal of one motion and the played checks against it, made once for every
    selection of a request (an error budget's counts share its segments' slide costs).

    The goal holds by two definitions of a planted foot at once (``contacts.py``): keyposer's
    detector (its contacts' still frames) and the plain one (near the floor, slow: the whole
    stance, heel strike and toe-off included); each has its own limit."""

    def __init__(self, motion: AnyMotion, evaluator: Evaluator):
        self.motion, self.evaluator = motion, evaluator
        self.contacts = contacts = evaluator.contacts
        own = contacts.speeds(evaluator.points)
        limits = []
        for planted, groups in (  # keyposer's detector, then the plain definition
            (contacts.planted, contacts.intervals),
            (contacts.plain, tuple(_runs(column) for column in contacts.plain.T)),
        ):
            if planted.any():
                limit = SLIDE_RATIO * float(np.percentile(own[planted], 95))
                limits.append(SlideLimit(planted, limit, groups))
        self.limits = tuple(limits)  # none: no foot is planted by either definition

    @cached_property
    def slide(self) -> SlideCosts:
        """The slerp segments' slide costs (``objectives/slide.py``), each segment played once."""
        return SlideCosts(self.motion, self.contacts, [(g.planted, g.limit) for g in self.limits])

    @cached_property
    def hermite_slide(self) -> HermiteSlideCosts:
        """The Hermite segments' slide costs, each segment's curve fitted to its own frames."""
        return HermiteSlideCosts(self.motion, self.contacts, [(g.planted, g.limit) for g in self.limits])

    @cached_property
    def chain(self) -> AnyMotion:
        """The motion at its contact points alone, with the joints that carry them (less to play;
        the same positions to the last bit)."""
        return self.motion.only_points(list(self.contacts.point_index))

    @cached_property
    def _pieces(self) -> SegmentFigures:
        """Slerp's pieces of the motion (``budget_figures.py``), each played once for every key set
        of the request: their mean error per frame and their contact points."""
        return SegmentFigures(self.evaluator, ("mean", "slide"))

    def speeds(self, keys: np.ndarray, interpolation: str) -> np.ndarray:
        """``(N, C)`` the horizontal speed of each contact point played from ``keys`` (under slerp
        from the pieces played so far; the same numbers as a whole playback, to the last bit)."""
        from ..contacts import horizontal_speed
        from ..playback import reconstruct

        keys = np.asarray(keys, dtype=np.intp)
        if interpolation == "slerp" and len(keys) >= 2:
            points = self._pieces.curves_at(keys)[-1]
        else:
            points = reconstruct(self.chain, keys, interpolation, aligned=False).points()
        return horizontal_speed(points, self.contacts.up_axis, self.contacts.fps)

    def speeds_of(self, points: np.ndarray) -> np.ndarray:
        """:meth:`speeds` of a playback of every error point ``(F, P, 3)`` (its contact points': the
        chain's numbers to the last bit)."""
        from ..contacts import horizontal_speed

        contact = points[:, list(self.contacts.point_index)]
        return horizontal_speed(contact, self.contacts.up_axis, self.contacts.fps)

    def mean_error(self, keys: np.ndarray) -> float:
        """The mean position error of ``keys`` played by slerp (``Evaluator.mean_error``, to the last
        bit), from the pieces played so far."""
        return float(np.nanmean(self._pieces.curves_at(keys)[0]))

    def played_mean_error(self, keys: np.ndarray, interpolation: str) -> float:
        """The mean position error of ``keys`` played by ``interpolation`` (slerp: :meth:`mean_error`)."""
        if interpolation == "slerp" and len(keys) >= 2:
            return self.mean_error(keys)
        return self.evaluator.mean_error(keys, interpolation)

    def excess(self, keys: np.ndarray, interpolation: str) -> float:
        """The largest ratio of a definition's 95th-percentile speed to its limit (met: at most 1)."""
        return self.excess_of(self.speeds(np.asarray(keys), interpolation))

    def excess_of(self, speed: np.ndarray) -> float:
        """:meth:`excess` of the contact points' speeds ``(N, C)``."""
        return max((float(np.percentile(speed[g.planted], 95)) / g.limit for g in self.limits), default=0.0)

    def met(self, keys: np.ndarray, interpolation: str) -> bool:
        """Whether ``keys`` played by ``interpolation`` meet the goal (the module docs)."""
        return self.excess(keys, interpolation) <= 1.0


def _runs(mask: np.ndarray) -> tuple[tuple[int, int], ...]:
    """The first and last frame of each run of True in ``mask`` ``(N,)``."""
    edges = np.flatnonzero(np.diff(np.concatenate([[0], mask.astype(np.int8), [0]])))
    return tuple((int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True))


def keep_contacts(
    goal: ContactGoal,
    keyframes: np.ndarray,
    interpolation: str,
    make_refiner: Callable[[], Any] | None = None,
    select_at: Callable[[int], np.ndarray] | None = None,
    pins: tuple[int, ...] = (),
) -> tuple[np.ndarray, str]:
    """``keyframes`` re-chosen or added to as the module docs say; (keys, what was done).

    ``make_refiner()``: the method's refiner (``MethodSpec.refiner``) for this motion, or None;
    ``select_at(k)``: the method's own keys at ``k`` (given only when it chose the count itself);
    ``pins``: keys no removal takes away (the refiner holds them already).
    """
    pinned = np.asarray(pins, dtype=np.intp)
    keys = np.unique(np.asarray(keyframes, dtype=np.intp))
    if not goal.limits:
        return keys, "--contacts keep: no planted foot to keep"
    if goal.met(keys, interpolation):
        return keys, "--contacts keep: planted feet already stay within the limit"
    refiner = make_refiner() if make_refiner is not None else None
    note = ""
    start = keys

    def limit() -> float:
        """What removing keys may cost: the mean error within the allowance of the method's keys'."""
        return ERROR_ALLOWANCE * goal.played_mean_error(start, interpolation)

    if refiner is not None and interpolation == "slerp":
        keys, met, note, at_own = _slide_in_objective(goal, keys, refiner, select_at)
        if met and select_at is not None and len(keys) > len(start):  # the count grew: fewer may do
            return _fewest(goal, keys, [start, *at_own], limit(), note, pinned)
        if met:
            return keys, note
        if select_at is not None:  # no count met both: keys added to each start, the fewest kept
            more, count = _add_keys(goal, keys, interpolation)
            return _fewest(
                goal, more, [start, *at_own], limit(), f"{note}; then added {_keys(count)}", pinned
            )
    if refiner is not None and interpolation != "slerp":
        return _from_starts(goal, keys, interpolation, refiner, limit(), pinned)
    # a method of its own rule keeps its keys: only the keys added may go
    stay = np.union1d(pinned, keys) if refiner is None else pinned
    keys, added = _add_keys(goal, keys, interpolation)
    keys, removed = _prune(goal, keys, interpolation, limit(), stay)
    return keys, (
        note + "; then " if note else "--contacts keep: "
    ) + f"added {_keys(added)} where planted feet slid{_pruned(removed)}"


def _from_starts(
    goal: ContactGoal, keys: np.ndarray, interpolation: str, refiner: Any, limit: float, pins: np.ndarray
) -> tuple[np.ndarray, str]:
    """Under hermite (module docs): keys added to each of three starts (two on a long take), removed
    alone and then with moves, the fewest kept; (keys, what was done)."""
    long = goal.motion.n_frames >= LOCAL_FRAMES  # one start is pruned there (most of the time)
    firsts = [(keys, "")]
    stand_ins = [(goal.slide, "slerp"), (goal.hermite_slide, "hermite")]
    for slide, played in stand_ins[1:] if long else stand_ins:  # slerp's costs a long take time, not keys
        weight = WEIGHTS[FIRST_WEIGHT] * refiner.objective(keys) / slide.samples
        # the windows, not the exact programme (slerp's stand-in alone: with it, 537 keys against 534
        # on the shared walks, and a median of 1.32x the own count against 1.23x on eight CMU walks)
        moved = refiner.refine(keys, _Weighted(slide, weight), _away_from_slides(slide, keys), exact=False)
        firsts.append((moved, f"the keys moved by the {played} segments' slide in the objective, then "))
    starts: list[tuple[np.ndarray, str]] = []
    for first, how in firsts:
        more, count = _add_keys(goal, first, interpolation)
        if not any(np.array_equal(more, k) for k, _ in starts):  # the same keys end the same
            starts.append((more, f"{how}added {_keys(count)} where planted feet slid"))
    if long:
        starts = [min(starts, key=lambda each: len(each[0]))]
    # each start's removals alone, then with moves, the fewest kept (neither the fewest added nor
    # the fewest left by removals alone is always the fewest left: on the shared walks 531 keys
    # with the moves after the fewest removals alone, 514 with the moves after each)
    left = []
    for added_to, what in starts:
        pruned = _prune(goal, added_to, interpolation, limit, pins, moves=False)[0]
        left.append((_with_moves(goal, pruned, interpolation, limit, pins), added_to, what))
    kept, added_to, what = min(left, key=lambda each: len(each[0]))
    return kept, f"--contacts keep: {what}{_pruned(len(added_to) - len(kept))}"


def _fewest(
    goal: ContactGoal, found: np.ndarray, starts: list[np.ndarray], limit: float, note: str, pins: np.ndarray
) -> tuple[np.ndarray, str]:
    """Under slerp, where the slide in the objective met the goal only at more keys than the
    method's own count: the fewest of those keys pruned (:func:`_prune`) and of each of ``starts``
    (the method's own keys, and those keys refined with each weight tried at its count) with keys
    added where feet slid, then pruned, of those that meet the goal within ``limit``."""
    best, removed = _prune(goal, found, "slerp", limit, pins)
    what = note + _pruned(removed)
    for i, start in enumerate(starts):
        added, count = _add_keys(goal, start, "slerp")
        added, dropped = _prune(goal, added, "slerp", limit, pins)
        if len(added) < len(best) and goal.met(added, "slerp") and goal.mean_error(added) <= limit:
            origin = "the method's keys" if i == 0 else "the keys moved by the slide in the objective"
            best = added
            what = (
                f"--contacts keep: {origin}, {_keys(count)} added where planted feet slid{_pruned(dropped)}"
            )
    return best, what


def _pruned(removed: int) -> str:
    return f", then {_keys(removed)} the feet did not need removed" if removed else ""


def _keys(count: int) -> str:
    return f"{count} key-frame{'s' if count != 1 else ''}"


def _prune(
    goal: ContactGoal,
    keys: np.ndarray,
    interpolation: str,
    limit: float,
    stay: np.ndarray | None = None,
    moves: bool = True,
) -> tuple[np.ndarray, int]:
    """``keys`` without those the goal holds without (:data:`PRUNE_PASSES` passes from the first
    key to the last, :data:`PASSES_BEFORE_MOVES` where removals with a move follow; each key removed
    where the goal stays met and the mean position error within ``limit``; the ends and ``stay``,
    pins among them, stay): adding keys a round at a time keys more stretches than the goal needs,
    the more so under hermite, where a key's tangents reach its neighbours. ``moves``: those
    removals with a move too (:func:`_with_moves`; False: the caller runs them). (keys, removed)."""
    n = len(keys)
    fixed = _fixed(stay)
    local = interpolation != "slerp" and goal.motion.n_frames >= LOCAL_FRAMES

    def whole(trial: np.ndarray, i: int) -> bool:
        return goal.met(trial, interpolation) and goal.played_mean_error(trial, interpolation) <= limit

    moving = _move_passes(goal, interpolation) > 0
    for _ in range(min(PRUNE_PASSES, PASSES_BEFORE_MOVES) if moving else PRUNE_PASSES):
        keys = (
            _StretchJudge(goal, keys, interpolation, limit).prune(keys, fixed)
            if local
            else _prune_pass(whole, keys, fixed)
        )
    if moves:
        keys = _with_moves(goal, keys, interpolation, limit, stay)
    return keys, n - len(keys)


def _move_passes(goal: ContactGoal, interpolation: str) -> int:
    """How many passes of removals with a move a prune runs (hermite, takes under LOCAL_FRAMES)."""
    return MOVE_PASSES if interpolation != "slerp" and goal.motion.n_frames < LOCAL_FRAMES else 0


def _with_moves(
    goal: ContactGoal, keys: np.ndarray, interpolation: str, limit: float, stay: np.ndarray | None = None
) -> np.ndarray:
    """``keys`` after the passes of removals with a move (:meth:`_StretchJudge.prune_with_moves`)."""
    for _ in range(_move_passes(goal, interpolation)):
        keys = _StretchJudge(goal, keys, interpolation, limit).prune_with_moves(keys, _fixed(stay))
    return keys


def _fixed(stay: np.ndarray | None) -> set[int]:
    return set(np.asarray(stay if stay is not None else (), dtype=np.intp).tolist())


def _prune_pass(judge: Callable[[np.ndarray, int], bool], keys: np.ndarray, fixed: set[int]) -> np.ndarray:
    """One pass of :func:`_prune`, first key to last: ``judge(trial, i)`` says whether ``trial``,
    the keys so far without their key ``i``, still meet the goal."""
    i = 1
    while i < len(keys) - 1:
        if int(keys[i]) in fixed:
            i += 1
            continue
        trial = np.delete(keys, i)
        if judge(trial, i):
            keys = trial
        else:
            i += 1
    return keys


class _StretchJudge:
    """Removals judged on their stretch: a pass of removals alone (:meth:`prune`, takes of
    :data:`LOCAL_FRAMES` or more), and of removals with a move of one neighbour or both
    (:meth:`prune_with_moves`: the places judged so, each removal then on the whole take). The contact points' speeds and each
    frame's error of the whole take from the keys so far, with the stretch from
    :data:`LOCAL_KEYS` keys before the removed key to as many after it played again (its tangents
    fitted there) put in within :data:`SPLICE_KEYS` keys of it. Every :data:`CHECK_EVERY` removals
    the keys are played on the whole take: where the goal holds there, that playback is what the
    next trials are put into; where it does not (greedy removal runs the goal to its edge, where
    the stretches' own fits can tip it), the removals since the last check are undone and tried
    again each checked whole, up to where the failed check had reached. So the keys meet the goal as
    surely as with a whole playback per trial, in a whole playback per few keys removed."""

    def __init__(self, goal: ContactGoal, keys: np.ndarray, interpolation: str, limit: float):
        self.goal, self.interpolation, self.limit = goal, interpolation, limit
        self.speed, self.errors = self._played(keys)
        self._stretch_of: tuple[tuple[int, int], Any] = ((-1, -1), None)
        # per definition, the most planted samples over its limit with its 95th percentile within
        # it (np.percentile's linear interpolation between ranks)
        counts = np.array([g.planted.sum() for g in goal.limits])
        self.allowed = counts - 1 - np.floor(0.95 * (counts - 1)).astype(int)

    def _played(self, keys: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """``keys`` played on the whole take: the contact points' speeds, each frame's error."""
        from ..playback import reconstruct

        played = reconstruct(self.goal.motion, keys, self.interpolation, aligned=False).points()
        return self.goal.speeds_of(played), self.goal.evaluator.played_frame_errors(played)

    def _meets(self, speed: np.ndarray, errors: np.ndarray) -> bool:
        return self.goal.excess_of(speed) <= 1.0 and float(np.nanmean(errors)) <= self.limit

    def _whole(self, keys: np.ndarray) -> bool:
        """Whether ``keys`` meet the goal on the whole take (their playback kept if so)."""
        speed, errors = self._played(keys)
        if not self._meets(speed, errors):
            return False
        self.speed, self.errors = speed, errors
        return True

    def prune(self, keys: np.ndarray, fixed: set[int]) -> np.ndarray:
        """One pass of :func:`_prune` (class docs)."""
        i, since = 1, 0  # removals since the last check on the whole take
        mark = (keys, i)  # the keys of the last check, and where the pass stood
        careful = -1  # removals of keys up to this frame are each checked whole (after an undo)
        while True:
            while i < len(keys) - 1:
                if int(keys[i]) in fixed:
                    i += 1
                    continue
                trial = np.delete(keys, i)
                whole = int(keys[i]) <= careful
                played = self._stretch(keys, trial, i)
                if played is None or (whole and not self._whole(trial)):
                    i += 1
                    continue
                if not whole:
                    self.speed, self.errors = played
                keys, since = trial, 0 if whole else since + 1
                if whole:
                    mark = (keys, i)
                elif since >= CHECK_EVERY:
                    if self._whole(keys):
                        mark, since = (keys, i), 0
                    else:
                        careful, since = int(keys[i]), 0  # where the failed check had reached
                        keys, i = mark
                        self.speed, self.errors = self._played(keys)
            if since == 0 or self._whole(keys):
                return keys
            careful, since = int(keys[-1]), 0
            keys, i = mark
            self.speed, self.errors = self._played(keys)

    def prune_with_moves(self, keys: np.ndarray, fixed: set[int]) -> np.ndarray:
        """A pass of removals with a move (:meth:`_removal_with_move`; where none allows a key to
        go, with two: :meth:`_removal_with_two_moves`), first key to last, each kept where the
        keys meet the goal, and the mean error its limit, on the whole take."""
        i = 1
        while i < len(keys) - 1:
            moved = None
            if int(keys[i]) not in fixed:
                moved = self._removal_with_move(keys, i, fixed)
                if moved is None and TWO_MOVES:
                    moved = self._removal_with_two_moves(keys, i, fixed)
            if moved is None:
                i += 1
            else:
                keys = moved
        return keys

    def _removal_with_move(self, keys: np.ndarray, i: int, fixed: set[int]) -> np.ndarray | None:
        """``keys`` without key ``i`` and one of its two neighbours moved to where, between its own
        neighbours, the feet slide least (:meth:`_best_place`), where those keys meet the goal on
        the whole take; else None. (Greedy removal leaves each key where a round of added keys put
        it: a stance two keys held is often held by one moved.)"""
        trial = np.delete(keys, i)
        for j in (i - 1, i):  # the neighbours, in ``trial``
            if j <= 0 or j >= len(trial) - 1 or int(trial[j]) in fixed:
                continue
            placed = self._best_place(keys, trial, i, j)
            if placed is not None and self._whole(placed):
                return placed
        return None

    def _removal_with_two_moves(self, keys: np.ndarray, i: int, fixed: set[int]) -> np.ndarray | None:
        """``keys`` without key ``i`` and both its neighbours moved, between their own neighbours,
        to where the feet slide least (:meth:`_best_pair_places`), where those keys meet the goal
        and the error limit, on the stretch and then on the whole take; else None."""
        trial = np.delete(keys, i)
        a, b = i - 1, i  # the neighbours, in ``trial``
        if a <= 0 or b >= len(trial) - 1 or int(trial[a]) in fixed or int(trial[b]) in fixed:
            return None
        for placed in self._best_pair_places(keys, trial, i):
            if self._stretch(keys, placed, i) is not None and self._whole(placed):
                return placed
        return None

    def _best_pair_places(self, keys: np.ndarray, trial: np.ndarray, i: int) -> list[np.ndarray]:
        """``trial`` with its keys ``i - 1`` and ``i`` moved between their neighbours: up to
        ``PAIR_TRIES`` places within the slide limits, fewest planted samples over first (judged
        as :meth:`_best_place` judges one key's). A grid of ``MOVE_COARSE`` steps a side first,
        then, around the best, a quarter of the step: each key along its range with the other
        where it is best, in turn, until neither moves; and so on down to single frames (on the
        shared walks 534 keys, against 537 for the whole grid around the best at each step, in
        two thirds of its time)."""
        a, b = i - 1, i
        lo, hi = int(trial[a - 1]) + 1, int(trial[b + 1]) - 1
        if hi <= lo:  # no two frames between their neighbours
            return []
        frames = self._frames(keys, i)
        rest = self._outside(frames)
        tried: dict[tuple[int, int], tuple[tuple[float, float], np.ndarray, bool]] = {}

        def place(firsts: range, seconds: range) -> tuple[int, int]:
            new = [(fa, fb) for fa in firsts for fb in seconds if fa < fb and (fa, fb) not in tried]
            candidates = []
            for fa, fb in new:
                candidate = trial.copy()
                candidate[a], candidate[b] = fa, fb
                candidates.append(candidate)
            tried.update(zip(new, self._judged(keys, candidates, i, frames, rest), strict=True))
            return min(tried, key=lambda p: (tried[p][0], p))

        step = max(1, -(-(hi - lo + 1) // MOVE_COARSE))
        best = place(range(lo, hi + 1, step), range(lo, hi + 1, step))  # at least (lo, lo + step)
        while step > 1:
            fine = max(1, step // 4)
            while True:  # each key's range with the other where it is best, until neither moves
                near = [range(max(lo, f - step + fine), min(hi, f + step - fine) + 1, fine) for f in best]
                before = best
                best = place(near[0], range(best[1], best[1] + 1))
                best = place(range(best[0], best[0] + 1), near[1])
                if best == before:
                    break
            step = fine
        within = sorted((p for p in tried if tried[p][2]), key=lambda p: (tried[p][0], p))
        return [tried[p][1] for p in within[:PAIR_TRIES]]

    def _best_place(self, keys: np.ndarray, trial: np.ndarray, i: int, j: int) -> np.ndarray | None:
        """``trial`` with key ``j`` where, between its neighbours, the stretch's feet slide least:
        frames ``MOVE_COARSE`` steps apart, then a quarter of the step around the best, down to
        single frames; None where even the best leaves more planted samples over a limit than its
        95th percentile allows. A place is judged by those samples alone: a definition's 95th
        percentile is within its limit where few enough of its samples are over it, so the samples
        outside the stretch, the same for every place, are counted once."""
        lo, hi = int(trial[j - 1]) + 1, int(trial[j + 1]) - 1
        frames = self._frames(keys, i)
        rest = self._outside(frames)
        tried: dict[int, tuple[tuple[float, float], np.ndarray, bool]] = {}

        def place(places: range) -> int:
            new = [f for f in places if f not in tried]
            candidates = []
            for f in new:
                candidate = trial.copy()
                candidate[j] = f
                candidates.append(candidate)
            tried.update(zip(new, self._judged(keys, candidates, i, frames, rest), strict=True))
            return min(tried, key=lambda f: (tried[f][0], f))

        step = max(1, -(-(hi - lo + 1) // MOVE_COARSE))
        best = place(range(lo, hi + 1, step))
        while step > 1:
            fine = max(1, step // 4)
            best = place(range(max(lo, best - step + fine), min(hi, best + step - fine) + 1, fine))
            step = fine
        _, placed, within = tried[best]
        return placed if within else None

    def _outside(self, frames: slice) -> np.ndarray:
        """Per definition, its planted samples over the limit outside ``frames`` in the playback
        the trials are judged against: the whole take's less the stretch's."""
        return self._over(self.speed, slice(None))[0] - self._over(self.speed[frames], frames)[0]

    def _judged(
        self, keys: np.ndarray, candidates: list[np.ndarray], i: int, frames: slice, rest: np.ndarray
    ) -> list[tuple[tuple[float, float], np.ndarray, bool]]:
        """The places of :meth:`_best_place` or :meth:`_best_pair_places`: each of ``candidates``
        (``keys`` changed near key ``i``) by its stretch's planted samples over each limit with
        ``rest`` (those outside :meth:`_frames`), as (the most of any definition's allowance, by how
        much over in all), the candidate, and whether every definition is within its allowance."""
        allowed, judged = self.allowed, []
        for candidate, speed in zip(candidates, self._stretch_speeds(keys, candidates, i), strict=True):
            over, beyond = self._over(speed, frames)
            total = rest + over
            worst = (float((total / np.maximum(allowed, 1)).max()), beyond)
            judged.append((worst, candidate, bool((total <= allowed).all())))
        return judged

    def _over(self, speed: np.ndarray, frames: slice) -> tuple[np.ndarray, float]:
        """The contact points' ``speed`` at ``frames``: per definition, how many of its planted
        samples there are over its limit, and by how much they are over in all (of each limit)."""
        counts, beyond = [], 0.0
        for g in self.goal.limits:
            fast = speed[g.planted[frames]]
            counts.append(int(np.count_nonzero(fast > g.limit)))
            beyond += float(np.maximum(fast - g.limit, 0.0).sum()) / g.limit
        return np.array(counts), beyond

    def _stretch_speeds(self, keys: np.ndarray, trials: list[np.ndarray], i: int) -> list[np.ndarray]:
        """The contact points' speeds at :meth:`_frames` of each of ``trials`` (``keys`` changed near
        key ``i``), its stretch played on the contact points alone (``ContactGoal.chain``: the same
        numbers, a few joints played); every trial's stretch in one playback (the judge runs under
        hermite alone: ``hermite.reconstruct_hermite_each``, the same numbers)."""
        from ..contacts import horizontal_speed
        from ..hermite import reconstruct_hermite_each

        if not trials:
            return []
        goal, (lo, hi, inner) = self.goal, self._around(keys, i)
        stretch = self._chain_stretch(lo, hi)
        near = [trial[(trial >= lo) & (trial <= hi)] - lo for trial in trials]
        points = reconstruct_hermite_each(stretch, near).points()
        played = points.reshape(len(near), stretch.n_frames, *points.shape[1:])
        return [horizontal_speed(p, goal.contacts.up_axis, goal.contacts.fps)[inner] for p in played]

    def _chain_stretch(self, lo: int, hi: int) -> AnyMotion:
        """``goal.chain``'s frames ``lo..hi``: one stretch for every place a move tries (kept)."""
        if self._stretch_of[0] != (lo, hi):
            self._stretch_of = ((lo, hi), self.goal.chain[lo : hi + 1])
        return self._stretch_of[1]

    def _frames(self, keys: np.ndarray, i: int) -> slice:
        """The frames of the take a change near key ``i`` is put into (:meth:`_around`)."""
        lo, _, inner = self._around(keys, i)
        return slice(lo + inner.start, lo + inner.stop)

    @staticmethod
    def _around(keys: np.ndarray, i: int) -> tuple[int, int, slice]:
        """The stretch a change near key ``i`` is played on (its first and last frame), and the
        frames of it put in (relative to its first)."""
        lo, hi = int(keys[max(0, i - LOCAL_KEYS)]), int(keys[min(len(keys) - 1, i + LOCAL_KEYS)])
        # where the removal tells: the segments next to the removed key's neighbours change too
        # (their tangents are fitted again)
        first, last = max(0, i - SPLICE_KEYS), min(len(keys) - 1, i + SPLICE_KEYS)
        return lo, hi, slice(int(keys[first]) - lo, int(keys[last]) + 1 - lo)

    def _stretch(self, keys: np.ndarray, trial: np.ndarray, i: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The speeds and frame errors of ``trial`` (``keys`` without key ``i``), its stretch put
        into the playback the trials are judged against, where they meet the goal; else None."""
        from ..playback import reconstruct

        goal, (lo, hi, inner) = self.goal, self._around(keys, i)
        near = trial[(trial >= lo) & (trial <= hi)] - lo
        played = reconstruct(goal.motion[lo : hi + 1], near, self.interpolation, aligned=False).points()
        speed = self.speed.copy()
        speed[lo:][inner] = goal.speeds_of(played)[inner]
        errors = self.errors.copy()
        errors[lo:][inner] = goal.evaluator.played_frame_errors(played, slice(lo, hi + 1))[inner]
        return (speed, errors) if self._meets(speed, errors) else None


def _slide_in_objective(
    goal: ContactGoal, keys0: np.ndarray, refiner: Any, select_at: Callable[[int], np.ndarray] | None
) -> tuple[np.ndarray, bool, str, list[np.ndarray]]:
    """The module docs' first part: (keys, goal met, what was done, the keys of every weight tried
    at the method's own count where none met the goal there)."""
    slide = goal.slide
    scale = refiner.objective(keys0) / slide.samples or 1.0
    k0 = len(keys0)
    start = [FIRST_WEIGHT]
    tried: dict[int, tuple[np.ndarray, bool, float]] = {}  # count -> (keys, goal met, mean error)
    at_own: list[np.ndarray] = []  # every weight's keys at k0, where none met the goal

    def at(k: int) -> tuple[np.ndarray, bool, float]:
        if k not in tried:
            seed = keys0 if k == k0 or select_at is None else select_at(k)
            found, i = _lightest_weight(
                goal, slide, refiner, seed, scale, start[0], at_own if k == k0 else None
            )
            if i is not None:
                start[0] = i
            tried[k] = (found, i is not None, goal.mean_error(found))
        return tried[k]

    keys, met, _ = at(k0)
    if select_at is None:  # a count was asked for: that count or nothing
        return keys, met, f"--contacts keep: the slide in the objective at {_keys(len(keys))}", at_own
    limit = ERROR_ALLOWANCE * goal.mean_error(keys0)

    def good(k: int) -> bool:
        _, ok, error = at(k)
        return ok and error <= limit

    low, high = k0, k0 if good(k0) else None
    for factor in COUNT_STEPS if high is None else ():
        k = min(goal.motion.n_frames, math.ceil(factor * k0))
        if good(k):
            high = k
            break
        low = k
    if high is None:  # no count met both: the fewest keys that keep the feet planted, if any did
        met_at = [c for c, (_, ok, _) in tried.items() if ok]
        k = min(met_at) if met_at else max(tried)
        return (
            tried[k][0],
            bool(met_at),
            (
                f"--contacts keep: the slide in the objective at {_keys(k)} (a mean error within "
                f"{ERROR_ALLOWANCE:g}x of the method's own {k0} keys' not reached up to {max(tried)} keys)"
            ),
            at_own,
        )
    while high - low > 1:
        mid = (low + high) // 2
        low, high = (low, mid) if good(mid) else (mid, high)
    return (
        tried[high][0],
        True,
        (
            f"--contacts keep: the slide in the objective at {_keys(high)} "
            f"({high - k0:+d} on the method's own {k0}, the mean error within {ERROR_ALLOWANCE:g}x of theirs)"
        ),
        at_own,
    )


def _lightest_weight(
    goal: ContactGoal,
    slide: SlideCosts,
    refiner: Any,
    seed: np.ndarray,
    scale: float,
    first: int,
    tried: list[np.ndarray] | None = None,
) -> tuple[np.ndarray, int | None]:
    """The keys refined from ``seed`` with the smallest weight of :data:`WEIGHTS` (searched from
    index ``first``) that meets the goal, and that index; else the keys that slid least, and None.
    ``tried``: where given and no weight met the goal, the keys of every weight tried, and of
    every weight lighter than the first, are appended to it."""
    results: dict[int, tuple[np.ndarray, float]] = {}
    hold = _away_from_slides(slide, seed)

    def run(i: int) -> bool:
        if i not in results:
            keys = refiner.refine(seed, _Weighted(slide, WEIGHTS[i] * scale), hold)
            results[i] = (keys, goal.excess(keys, "slerp"))
        return results[i][1] <= 1.0

    i = first
    if run(i):
        while i > 0 and run(i - 1):
            i -= 1
        return results[i][0], i
    while i + 1 < len(WEIGHTS):
        i += 1
        if run(i):
            return results[i][0], i
        if np.array_equal(results[i][0], results[i - 1][0]):  # heavier weights move nothing more
            break
    if tried is not None:  # the lighter weights too: with keys added after them, they can need fewer
        for lighter in range(first):
            run(lighter)
        tried.extend(keys for keys, _ in results.values())
    least = min(results.values(), key=lambda r: r[1])
    return least[0], None


def _away_from_slides(slide: SlideCosts, keys: np.ndarray) -> tuple[int, ...]:
    """The keys that stay where they are when the slide joins the objective: all but the two of
    each of the segments that slide most (the fewest, from the worst, that hold
    :data:`SLIDE_SHARE` times the planted samples over their limits that must go)."""
    cost = slide.cost(keys[:-1], keys[1:])  # segments i: keys i and i + 1
    if not (cost > 0).any():  # the slide is at the keys themselves: every key may move
        return ()
    need = cost.sum() - 0.05 * slide.samples
    order = np.argsort(-cost, kind="stable")
    cum = np.cumsum(cost[order])
    take = int(np.searchsorted(cum, min(cum[-1], SLIDE_SHARE * max(need, 1.0)))) + 1
    over = order[:take][cost[order[:take]] > 0]
    movable = np.zeros(len(keys), dtype=bool)
    movable[over] = movable[over + 1] = True  # segment i's keys: i and i + 1
    return tuple(int(k) for k in keys[~movable])


def _add_keys(goal: ContactGoal, keys: np.ndarray, interpolation: str) -> tuple[np.ndarray, int]:
    """The module docs' second part, for every definition not yet met: (keys, how many were added)."""
    return add_keys_where_feet_slide(goal, keys, lambda k: goal.speeds(k, interpolation))


def add_keys_where_feet_slide(
    goal: ContactGoal, keys: np.ndarray, speeds: Callable[[np.ndarray], np.ndarray]
) -> tuple[np.ndarray, int]:
    """The module docs' "more keys", for every definition not yet met, the contact points' speeds
    played from a key set given by ``speeds(keys)`` ``(N, C)`` (any player: the Blender extension's
    Euler-angle curves, say): (keys, how many were added)."""
    n = goal.motion.n_frames
    keys = np.asarray(keys, dtype=np.intp)
    added = 0
    while len(keys) < n:
        speed = speeds(keys)
        is_key = np.zeros(n, dtype=bool)
        is_key[keys] = True
        new: set[int] = set()
        for g in goal.limits:
            if np.percentile(speed[g.planted], 95) <= g.limit:
                continue
            new |= _frames_to_key(g, speed, is_key)
        if not new:  # met, or nothing left to gain where the feet are planted
            break
        keys = np.union1d(keys, sorted(new))
        added += len(new)
    return keys, added


def _frames_to_key(g: SlideLimit, speed: np.ndarray, is_key: np.ndarray) -> set[int]:
    """One round's keys for the definition ``g``: of its planted samples over the limit, all but
    5% must go; the stretches with the most go first, each keyed at its fastest sample over it."""
    n = len(is_key)
    allowed = int(0.05 * g.planted.sum())  # planted samples that may be over the limit (the 95th percentile)
    over = g.planted & (speed > g.limit)
    fastest = np.where(over, speed, -np.inf)
    worst: list[tuple[int, int]] = []  # (samples over the limit, the frame of the fastest), per stretch
    for c, stretches in enumerate(g.groups):
        for a, b in stretches:
            count = int(over[a : b + 1, c].sum())
            if count:
                worst.append((count, a + int(np.argmax(fastest[a : b + 1, c]))))
    new: set[int] = set()
    covered, needed = 0, max(1, int(over.sum()) - allowed)
    for count, t in sorted(worst, reverse=True):
        if covered >= needed:
            break
        # a key's own speed comes from its neighbours (central differences): key those
        frames = [f for f in ((t,) if not is_key[t] else (t - 1, t + 1)) if 0 <= f < n and not is_key[f]]
        if frames:
            new.update(frames)
            covered += count
    return new
