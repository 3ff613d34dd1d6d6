"""``keyposer.extract``: any method, with a count, a ratio or an error budget."""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from .errors import MotionFileError
from .methods import METHODS, Selection
from .metrics import Evaluator
from .motion import Motion


@dataclass
class Result:
    """The key-frames a method chose, and how it got there."""

    keyframes: np.ndarray
    method: str
    params: dict[str, Any] = field(default_factory=dict)
    seconds: float = 0.0

    @property
    def count(self) -> int:
        return len(self.keyframes)


def resolve_count(n_frames: int, count: int | None, ratio: float | None) -> int | None:
    """The key count asked for, clamped to ``[min(2, N), N]``."""
    if count is not None and ratio is not None:
        raise ValueError("give a count or a ratio, not both")
    if ratio is not None:
        if not (0 < ratio <= 1):
            raise ValueError(f"ratio must be in (0, 1], got {ratio}")
        count = max(1, round(ratio * n_frames))
    if count is None:
        return None
    if count < 1:
        raise ValueError(f"count must be at least 1, got {count}")
    return int(min(n_frames, max(count, min(2, n_frames))))


def budget_in_file_units(motion: Motion, max_error: float | str) -> float:
    """An error budget as a number of file units.

    A number is in file units; a string may end in ``mm`` (needs a known unit)
    or ``%`` (percent of the skeleton height): ``"20mm"``, ``"1%"``.
    """
    if isinstance(max_error, int | float):
        value = float(max_error)
    else:
        text = str(max_error).strip().lower()
        try:
            if text.endswith("%"):
                value = float(text[:-1]) / 100.0 * motion.height()
            elif text.endswith("mm"):
                if not motion.mm_per_unit:
                    raise MotionFileError(
                        motion.source, "an error budget in mm needs a known length unit (use --unit)"
                    )
                value = float(text[:-2]) / motion.mm_per_unit
            else:
                value = float(text)
        except ValueError:
            raise ValueError(f"error budget {max_error!r} is not a number, N mm or N%") from None
    if not (value > 0 and np.isfinite(value)):
        raise ValueError(f"error budget must be positive, got {max_error!r}")
    return value


def smallest_count_within(
    motion: Motion, select_at: Any, budget: float, evaluator: Evaluator
) -> tuple[Selection, list[tuple[int, float]]]:
    """Fewest key-frames whose mean position error is within ``budget``.

    Doubles the count from 2 until the budget is met, then bisects between the
    last two counts tried. Bisection assumes the error falls as the count
    grows; where a method is not monotone, the count returned still meets the
    budget but may not be the smallest.
    """
    n = motion.n_frames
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
    motion: Motion,
    method: str = "isodata",
    count: int | None = None,
    ratio: float | None = None,
    max_error: float | str | None = None,
    **options: Any,
) -> Result:
    """Choose key-frames of ``motion`` with ``method``.

    Args:
        motion: the motion.
        method: a name from ``keyposer.methods.METHODS``.
        count: exactly this many key-frames.
        ratio: this fraction of the frames (rounded).
        max_error: the fewest key-frames whose mean position error (slerp
            reconstruction) is at most this: file units, ``"N mm"`` or ``"N%"``
            of body height.
        options: method-specific options.

    Returns:
        A :class:`Result` with sorted ``keyframes``, the ``method``, ``params``
        (the options and the method's diagnostics) and the selection time.
    """
    if method not in METHODS:
        raise ValueError(f"unknown method {method!r}; choose from {', '.join(METHODS)}")
    if motion.n_frames == 0:
        raise MotionFileError(motion.source, "the motion has no frames")
    select = METHODS[method]
    k = resolve_count(motion.n_frames, count, ratio)
    if max_error is not None and k is not None:
        raise ValueError("give a count/ratio or an error budget, not both")
    start = time.perf_counter()
    params: dict[str, Any] = {"options": dict(options)}
    if max_error is not None:
        budget = budget_in_file_units(motion, max_error)
        evaluator = Evaluator(motion)
        sel, tried = smallest_count_within(motion, lambda c: select(motion, c, **options), budget, evaluator)
        params["max_error"] = max_error
        params["budget_file_units"] = budget
        params["budget_search"] = [{"count": c, "mean_position_error": e} for c, e in tried]
    else:
        sel = select(motion, k, **options)
        params["count"] = k
    seconds = time.perf_counter() - start
    params.update(sel.diagnostics)
    return Result(np.asarray(sel.keyframes, dtype=np.intp), method, params, seconds)


def comparison_row(evaluator: Evaluator, result: Result) -> dict[str, Any]:
    """One method's line of a comparison: its keys, selection time and every metric."""
    return {
        "method": result.method,
        "keyframes": result.keyframes,
        "seconds": result.seconds,
        "metrics": evaluator.evaluate(result.keyframes),
    }


def compare(
    motion: Motion,
    count: int | None = None,
    ratio: float | None = None,
    methods: list[str] | None = None,
    progress: bool = False,
    evaluator: Evaluator | None = None,
) -> list[dict[str, Any]]:
    """Every method (or ``methods``) at the same key count, one row each (``comparison_row``)."""
    import sys

    from tqdm import tqdm

    evaluator = evaluator or Evaluator(motion)
    names = list(methods or METHODS)
    show = progress and sys.stderr.isatty()
    return [
        comparison_row(evaluator, extract(motion, name, count=count, ratio=ratio))
        for name in tqdm(names, desc="methods", disable=not show, leave=False)
    ]
