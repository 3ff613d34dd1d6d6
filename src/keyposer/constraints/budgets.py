"""Error budgets (``--max-error``): the fewest key-frames whose played figures are within limits.

A budget is a search over key counts (:func:`smallest_count_within`), each trial the method's
selection at a count (with the request's objective, pins and contacts), measured by
``budget_figures.SegmentFigures``, which plays each piece of the motion once for the whole search.
Methods that warm-start begin each trial from the nearest count's keys.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..errors import MotionFileError
from ..methods import METHODS
from ..methods.base import Selection
from ..metrics import Evaluator
from ..motion import AnyMotion, MarkerMotion
from ..request import Budget
from .budget_figures import SegmentFigures
from .compose import Selector


@dataclass(frozen=True)
class BudgetSearch:
    """How an error budget was met: each limit in measured units (file units, or degrees for
    ``angle``) and, for every count tried, the figure of each limit's kind."""

    budget: Budget
    limits: tuple[float, ...]  # per budget.limits, in measured units
    tried: tuple[tuple[int, tuple[float, ...]], ...]  # (key count, figures in measured units)
    # keys the search added to the method's selection where a worst-case figure peaked
    added_at_worst_frames: int = 0

    def to_dict(self) -> dict[str, Any]:
        kinds = self.budget.kinds
        return {
            "max_error": str(self.budget),
            "limits": {str(k): v for k, v in zip(self.budget.limits, self.limits, strict=True)},
            "units": "file units for lengths, degrees for angle",
            "tried": [{"count": c, **dict(zip(kinds, figures, strict=True))} for c, figures in self.tried],
            "added_at_worst_frames": self.added_at_worst_frames,
        }


PROBES_BELOW = (0.85, 0.7, 0.55)  # worst-case budgets: counts tried below the answer (fractions of it)
# worst-case budgets: the counts are settled to within this fraction (the keys added at the worst
# frames, from the lowest probe, are what finds the fewest keys: those trials would be spent for nothing)
WORST_CASE_SETTLE = 0.05
# a mean budget: to within this fraction (exact below 200 keys; on long takes the figure is rough
# from one count to the next, and each trial a selection)
MEAN_SETTLE = 0.005
SLOPE = 1.4  # error ~ k^-SLOPE: the first steps of a budget search (the mean error's median slope from 2% to
# 4% keys over the shared corpus: 1.42; 2 is smooth motion's), before two trials measure it
# worst points and angles under slerp: probes of keys added piece by piece, each from this share of
# the best probe's keys (the fewest keys come from selections of about 0.6 to 0.8 of the answer)
PROBE_SHARE, PROBES = 0.7, 2
PLAIN_NEAR = 1.25  # and plain counts are searched too where one probed came within this of the bounds


def smallest_count_within(
    select_at: Callable[[int, np.ndarray | None], Selection],
    n_frames: int,
    limits: Mapping[str, float],
    figures: SegmentFigures,
    progress: bool = False,
    start: int | None = None,
    keeps: Callable[[np.ndarray], bool] | None = None,
) -> tuple[Selection, list[tuple[int, tuple[float, ...]]], int]:
    """Fewest key-frames whose figures are all within ``limits`` (kind -> bound, measured units);
    (the selection, each count tried with its figures, keys added at worst frames).
    ``select_at(k, near)``: the keys at ``k``, ``near`` those of the count tried nearest ``k`` (None
    for the first; a method that warm-starts starts from them, ``MethodSpec.warm_starts``). ``figures``
    measures the key sets (its kinds those of ``limits``; each slerp segment played once for the
    whole search: ``budget_figures.py``). ``keeps``: what else keys with added frames must still
    do (``--contacts keep``: planted feet planted).

    The search runs on the worst ratio of figure to bound, ``max_i e_i(k) / b_i``, against 1.

    A root search on the count, each trial a full selection and evaluation.
    The error of interpolating between ``k`` keys falls roughly as a power of
    ``k`` (``k^-2`` for smooth motion, ``k^-1.4`` for the median mocap take), so
    the first steps follow :data:`SLOPE` and each next count is where the line
    through the last two trials crosses the budget in log-log coordinates
    (regula falsi, with a bisection whenever the same end moves twice): a
    handful of trials from a first guess (``start``, else 2% of the frames)
    instead of the dozen of doubling and bisecting. The answer ``k`` meets the
    budget and ``k - s`` does not, for a step ``s`` of one key below 200 keys
    and :data:`MEAN_SETTLE` of ``k`` above (a long take's figure is rough from
    one count to the next, and every trial is a selection). Where a
    figure is not monotone in ``k`` the count still meets the budget but may
    not be the smallest; worst-case figures (``joint``, ``angle``, ``slide``) are
    the least monotone, so for them three counts below the answer
    (:data:`PROBES_BELOW`) are tried too, and the search settles again below the
    smallest that meets the budget, each time by bisection (their figures are too
    flat and too rough for regula falsi) and only to within :data:`WORST_CASE_SETTLE`.
    Often one bad frame is what fails a count, so
    finally the selection at the lowest probe gets keys added where the figure
    furthest over its bound peaks (``joint``, ``angle``, ``mean``: one frame each;
    a piece at a time, all at once, where the pieces are independent); if that
    meets the budget with fewer keys, it is the answer: on long takes it is the
    answer by far the most often, which is why the counts need not settle further,
    and why it is tried first, from the first count that meets the budget, before
    any settling (the probes and the settling run only where that fails).

    Worst points and angles under slerp (independent pieces) whose first count
    fails start there instead (:func:`_probes_with_keys_added`): keys added
    piece by piece to the first count's selection, then to selections at
    :data:`PROBE_SHARE` of the fewest keys so far (where no key can be added, the
    search runs as above); the plain counts are searched
    as above (below those keys) only where a count probed came within
    :data:`PLAIN_NEAR` of the bounds. Far over them (a long take at 2% keys) no
    plain count beats keys added, and the walk up to one that meets is what cost most.
    """
    from tqdm import tqdm

    n = n_frames
    kinds, bounds = tuple(limits), np.array(list(limits.values()), dtype=float)
    budget = 1.0  # every figure over its bound: at most 1
    tried: list[tuple[int, tuple[float, ...]]] = []
    cache: dict[int, tuple[Selection, float]] = {}
    bar = tqdm(desc="error budget: counts tried", unit="count", delay=2.0, leave=False, disable=not progress)

    def error_at(k: int) -> float:
        if k not in cache:
            near = min(cache, key=lambda c: (abs(c - k), c), default=None)
            sel = select_at(k, None if near is None else cache[near][0].keyframes)
            found = figures.bounded_at(sel.keyframes)[0]
            cache[k] = (sel, float(np.max(np.asarray(found) / bounds)))
            tried.append((k, found))
            bar.update()
        return cache[k][1]

    fewest = min(2, n)  # the fewest keys a method returns
    first = start if start is not None else round(0.02 * n)
    low, high = fewest - 1, min(n, max(fewest, first))  # low fails (or is below fewest), high meets
    k = high
    worst_case = any(kind != "mean" for kind in kinds)
    probed: tuple[Selection, int] | None = None
    most = n  # the walk up stops here
    if worst_case and figures.pieces_independent and keeps is None and error_at(high) > budget:
        # worst points and angles under slerp, the first count over: keys added piece by piece from
        # a few counts; plain counts are searched below their fewest keys only where a count probed
        # came near the budget (far over it, on long takes, no plain count does better)
        probed = _probes_with_keys_added(high, fewest, bounds, figures, error_at, cache)
        if probed is not None:
            most = len(probed[0].keyframes) - 1
            if most <= high or min(e for _, e in cache.values()) > PLAIN_NEAR:
                bar.close()
                return probed[0], tried, probed[1]
    while error_at(k) > budget and k < most:  # walk up along the power law until the budget is met
        # a mean's power law as the last two trials measure it (worst-case figures are too rough)
        slope = _measured_slope(low, k, error_at) if low >= fewest and not worst_case else SLOPE
        low = k
        k = min(most, max(k + 1, math.ceil(k * (error_at(k) / budget) ** (1 / slope))))
    if probed is not None and error_at(k) > budget:  # no plain count below the probes' keys met
        bar.close()
        return probed[0], tried, probed[1]
    high = k

    def keys_added(high: int) -> tuple[Selection | None, int]:
        """The selection at the lowest probe below ``high`` with keys added where the figure
        furthest over its bound peaks, if that meets the budget with fewer keys than ``high``'s
        (and keeps what ``keeps`` asks); the keys added."""
        start_at = max(fewest, math.floor(high * PROBES_BELOW[-1]))
        if start_at >= high - 1:
            return None, 0
        error_at(start_at)  # selects at the count, and measures it, once
        base = cache[start_at][0]
        # (a selection may hold more keys than its count: pins, --contacts keep)
        answer = _keys_added_at_worst_frames(base, len(cache[high][0].keyframes) - 1, bounds, figures)
        if answer is None or (keeps is not None and not keeps(answer.keyframes)):
            return None, 0
        return answer, len(answer.keyframes) - len(base.keyframes)

    if worst_case and error_at(high) <= budget:  # the added keys straight from the first count met
        answer, added = keys_added(high)
        if answer is not None:
            bar.close()
            return answer, tried, added
    while low < fewest <= high - 1 and error_at(high) <= budget:  # walk down until a count fails
        k = max(fewest, min(high - 1, math.floor(high * (error_at(high) / budget) ** (1 / SLOPE))))
        if start is not None and len(tried) == 1:
            k = high - 1  # a good first guess: its neighbour is the likeliest answer
        if error_at(k) > budget:
            low = k
        else:
            high = k

    close_enough = WORST_CASE_SETTLE if worst_case else MEAN_SETTLE

    def settle(low: int, high: int) -> int:
        """Regula falsi in log-log (bisection when one end sticks, and for worst-case figures)."""
        same_end, last = 0, ""
        while high - low > (step := max(1, math.floor(close_enough * high))):
            e_low, e_high = error_at(low), error_at(high)
            guess = (low + high) / 2
            if not worst_case and same_end < 2 and e_low > budget >= e_high > 0:
                slope = math.log(e_high / e_low) / math.log(high / low)
                if slope < 0:
                    guess = math.exp(math.log(low) + math.log(budget / e_low) / slope)
            k = min(high - 1, max(low + 1, math.ceil(guess)))
            if high - k < step:  # a guess just below the answer: try where a failure ends the search
                k = max(low + 1, high - step)
            end = "high" if error_at(k) <= budget else "low"
            same_end, last = (same_end + 1 if end == last else 0), end
            if end == "high":
                high = k
            else:
                low = k
        return high

    high = settle(low, high)
    answer, added = None, 0
    if worst_case:
        # a worst-case figure (a joint, an angle, a slide) is not monotone in the count: a few
        # counts below the answer may meet the budget too; the smallest that does is settled again
        for factor in PROBES_BELOW:
            k = max(fewest, math.floor(high * factor))
            if k < high and error_at(k) <= budget:
                below = max((c for c, (_, e) in cache.items() if c < k and e > budget), default=fewest - 1)
                high = settle(below, k)
        # and a key at the worst frame often fixes a count that fails by one bad frame
        answer, added = keys_added(high)
    bar.close()
    if answer is None:
        answer = cache[high][0]
    if probed is not None and len(probed[0].keyframes) < len(answer.keyframes):
        answer, added = probed
    return answer, tried, added


def _probes_with_keys_added(
    first: int,
    fewest: int,
    bounds: np.ndarray,
    figures: SegmentFigures,
    error_at: Callable[[int], float],
    cache: dict[int, tuple[Selection, float]],
) -> tuple[Selection, int] | None:
    """The fewest keys of a few probes, each a count's selection with keys added where the figures
    peak until the budget holds (:func:`_keys_added_at_worst_frames`: piece by piece here): from
    ``first``, then from :data:`PROBE_SHARE` of the best probe's keys, :data:`PROBES` in all;
    (keys, keys added), or None where no key could be added (a piece whose worst frame is a key
    already)."""
    best: tuple[Selection, int] | None = None
    count = first
    for _ in range(PROBES):
        if count in cache and best is not None:
            break
        error_at(count)  # selects at the count, and measures it, once
        base = cache[count][0]
        within = _keys_added_at_worst_frames(base, figures.n, bounds, figures)
        if within is not None and (best is None or len(within.keyframes) < len(best[0].keyframes)):
            best = within, len(within.keyframes) - len(base.keyframes)
        if best is None:
            break
        count = max(fewest, math.floor(PROBE_SHARE * len(best[0].keyframes)))
    return best


def _measured_slope(low: int, high: int, error_at: Callable[[int], float]) -> float:
    """The power law's exponent through two trials that both fail (``error ~ k^-slope``), within
    ``[1, 2 SLOPE]``; :data:`SLOPE` where the figure did not fall."""
    e_low, e_high = error_at(low), error_at(high)
    if not (e_low > e_high > 0) or high <= low:
        return SLOPE
    return min(2 * SLOPE, max(1.0, math.log(e_low / e_high) / math.log(high / low)))


def _keys_added_at_worst_frames(
    sel: Selection, most: int, bounds: np.ndarray, figures: SegmentFigures
) -> Selection | None:
    """``sel`` with keys added one at a time where the figure furthest over its bound peaks, until
    every figure is within its bound (the selection), or ``most`` keys or a ``slide`` bound (no
    single worst frame) stop it (None). Budgets of worst points and angles alone, played by slerp,
    add a key to every piece over its bound at once (``SegmentFigures.keys_within``)."""
    keys = np.asarray(sel.keyframes, dtype=np.intp)
    if figures.pieces_independent:
        within = figures.keys_within(keys, bounds, most)
        return None if within is None else Selection(within, sel.diagnostics)
    while True:
        found, peaks = figures.bounded_at(keys)
        ratios = np.asarray(found) / bounds
        if ratios.max() <= 1.0:
            return Selection(keys, sel.diagnostics)
        frame = peaks[int(np.argmax(ratios))]
        if frame is None or len(keys) >= most or frame in keys:
            return None
        keys = np.sort(np.append(keys, frame))


def within_budget(
    selector: Selector, evaluator: Evaluator, progress: bool = False
) -> tuple[Selection, BudgetSearch]:
    """The fewest keys of ``selector``'s request within its error budget, and how the search went.
    A method with a ``budget_stand_in`` searches with the stand-in first and confirms around its count."""
    motion, request = selector.motion, selector.request
    assert request.max_error is not None
    limits = {lim.kind: lim.in_measured_units(motion) for lim in request.max_error.limits}
    if "angle" in limits and isinstance(motion, MarkerMotion):
        raise MotionFileError(motion.source, "an angle budget needs joint rotations; markers have none")
    if "slide" in limits:
        _check_slide_reachable(motion, evaluator, request.max_error, limits["slide"])
    figures = SegmentFigures(evaluator, tuple(limits), request.interpolation)  # one for every count
    keeps = selector.keeps if selector.goal is not None else None
    guess = None
    if request.spec.budget_stand_in is not None:
        stand_in = METHODS[request.spec.budget_stand_in]
        found, _, _ = smallest_count_within(
            lambda c, near: selector.at(c, near, stand_in),
            motion.n_frames,
            limits,
            figures,
            progress,
            keeps=keeps,
        )
        guess = len(found.keyframes)
    sel, tried, added = smallest_count_within(
        lambda c, near: selector.at(c, near), motion.n_frames, limits, figures, progress, guess, keeps
    )
    return sel, BudgetSearch(request.max_error, tuple(limits.values()), tuple(tried), added)


def _check_slide_reachable(motion: AnyMotion, evaluator: Evaluator, budget: Budget, bound: float) -> None:
    """A ``slide:`` bound below the original's own furthest contact travel: every frame a key plays
    the original, so no key-frames meet it; said, rather than every frame returned."""
    from ..contacts import furthest_contact

    found = furthest_contact(evaluator.contacts, evaluator.points)
    if found is None or found[0] <= bound:
        return
    travel, point, first, last = found
    (limit,) = (lim for lim in budget.limits if lim.kind == "slide")
    height = evaluator.height
    share = f" ({100 * travel / height:.2g}% of body height)" if height > 0 else ""
    raise MotionFileError(
        motion.source,
        f"--max-error {limit}: the original's own {point} travels {travel:.3g} file units{share} "
        f"in its contact at frames {first} to {last}, so no key-frames slide less; ask for more",
    )
