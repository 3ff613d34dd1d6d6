"""``keyposer.extract`` and ``keyposer.compare``: any method, with a count, a ratio or an error budget."""

from __future__ import annotations

import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .errors import MotionFileError
from .methods import METHODS, Diagnostics, Selection
from .metrics import Evaluator, Metrics
from .motion import AnyMotion
from .request import Budget, Request, RequestError


@dataclass(frozen=True)
class BudgetSearch:
    """How an error budget was met: the budget in file units and every count tried."""

    budget: Budget
    budget_file_units: float
    tried: tuple[tuple[int, float], ...]  # (key count, mean position error in file units)

    def to_dict(self) -> dict[str, Any]:
        return {
            "max_error": str(self.budget),
            "budget_file_units": self.budget_file_units,
            "tried": [{"count": c, "mean_position_error": e} for c, e in self.tried],
        }


@dataclass(frozen=True)
class Result:
    """What a method found for a request: the key-frames, its diagnostics and how long it took."""

    request: Request
    keyframes: np.ndarray
    diagnostics: Diagnostics
    seconds: float
    budget_search: BudgetSearch | None = None
    notes: tuple[str, ...] = ()  # what the user should know (a count that was clamped)

    @property
    def method(self) -> str:
        return self.request.method

    @property
    def count(self) -> int:
        return len(self.keyframes)


def smallest_count_within(
    select_at: Callable[[int], Selection], n_frames: int, budget: float, evaluator: Evaluator
) -> tuple[Selection, list[tuple[int, float]]]:
    """Fewest key-frames whose mean position error is within ``budget``.

    Doubles the count from 2 until the budget is met, then bisects between the
    last two counts tried. Bisection assumes the error falls as the count
    grows; where a method is not monotone, the count returned still meets the
    budget but may not be the smallest.
    """
    n = n_frames
    tried: list[tuple[int, float]] = []
    cache: dict[int, tuple[Selection, float]] = {}

    def trial(k: int) -> tuple[Selection, float]:
        if k not in cache:
            sel = select_at(k)
            err = evaluator.mean_error(sel.keyframes)
            cache[k] = (sel, err)
            tried.append((k, err))
        return cache[k]

    lo, hi = 1, min(2, n)
    while trial(hi)[1] > budget and hi < n:
        lo, hi = hi, min(n, hi * 2)
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if trial(mid)[1] <= budget:
            hi = mid
        else:
            lo = mid
    return trial(hi)[0], tried


def extract(
    motion: AnyMotion,
    request: Request | str | None = None,
    *,
    count: int | None = None,
    ratio: float | None = None,
    max_error: float | str | None = None,
    options: Mapping[str, Any] | None = None,
) -> Result:
    """Choose key-frames of ``motion``.

    Args:
        motion: the motion.
        request: a :class:`Request`, or the name of a method (default ``near-optimal``)
            with the rest given here:
        count: exactly this many key-frames.
        ratio: this fraction of the frames (rounded).
        max_error: the fewest key-frames whose mean position error is at most
            this: file units, ``"N mm"``, ``"N cm"``, ``"N m"`` or ``"N%"`` of body height.
        options: the method's options by name (``keyposer extract --method NAME
            --help-options`` lists them); unknown names and bad values raise.

    Returns:
        A :class:`Result` with sorted ``keyframes``, the validated ``request``,
        the method's ``diagnostics`` and the selection time.
    """
    if isinstance(request, Request):
        if count is not None or ratio is not None or max_error is not None or options:
            raise RequestError("give a Request, or a method name with its settings, not both")
    else:
        request = Request.create(request, count=count, ratio=ratio, max_error=max_error, options=options)
    if motion.n_frames == 0:
        raise MotionFileError(motion.source, "the motion has no frames")
    spec = request.spec
    k, note = request.key_count(motion.n_frames)
    start = time.perf_counter()
    search = None
    if request.max_error is not None:
        budget = request.max_error.in_file_units(motion)
        sel, tried = smallest_count_within(
            lambda c: spec.select(motion, c, request.options), motion.n_frames, budget, Evaluator(motion)
        )
        search = BudgetSearch(request.max_error, budget, tuple(tried))
    else:
        sel = spec.select(motion, k, request.options)
    seconds = time.perf_counter() - start
    keys = np.asarray(sel.keyframes, dtype=np.intp)
    return Result(request, keys, sel.diagnostics, seconds, search, (note,) if note else ())


@dataclass(frozen=True)
class Comparison:
    """One method's line of a comparison: its result and every metric of its keys."""

    result: Result
    metrics: Metrics


def compare(
    motion: AnyMotion,
    request: Request,
    methods: Iterable[str] | None = None,
    progress: bool = False,
    evaluator: Evaluator | None = None,
) -> list[Comparison]:
    """Every method (or ``methods``) at the count, ratio or budget of ``request``, one row each;
    ``request``'s own method runs with its options, the others with their defaults."""
    import sys

    from tqdm import tqdm

    evaluator = evaluator or Evaluator(motion)
    names = list(methods or METHODS)
    show = progress and sys.stderr.isatty()
    rows = []
    for name in tqdm(names, desc="methods", disable=not show, leave=False):
        result = extract(motion, request if name == request.method else request.with_method(name))
        rows.append(Comparison(result, evaluator.evaluate(result.keyframes)))
    return rows
