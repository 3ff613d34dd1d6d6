"""``keyposer.extract`` and ``keyposer.compare``: any method, with a count, a ratio or an error budget."""

from __future__ import annotations

import sys
import time
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

from .constraints.budgets import BudgetSearch, within_budget
from .constraints.compose import Selector, pinned_frames
from .errors import MotionFileError
from .methods import METHODS, Diagnostics
from .metrics import Evaluator, Metrics
from .motion import AnyMotion
from .request import Request, RequestError


@dataclass(frozen=True)
class Result:
    """What a method found for a request: the key-frames, its diagnostics and how long it took."""

    request: Request
    keyframes: np.ndarray
    diagnostics: Diagnostics
    seconds: float
    budget_search: BudgetSearch | None = None
    notes: tuple[str, ...] = ()  # what the user should know (a count that was clamped)
    tangents: np.ndarray | None = None  # hermite: (keys, channels) fitted tangents (hermite.py)

    @property
    def method(self) -> str:
        return self.request.method

    @property
    def count(self) -> int:
        return len(self.keyframes)


def extract(
    motion: AnyMotion,
    request: Request | str | None = None,
    *,
    count: int | None = None,
    ratio: float | None = None,
    max_error: float | str | None = None,
    options: Mapping[str, Any] | None = None,
    interpolation: str = "slerp",
    keep: Iterable[int] = (),
    contacts: str = "ignore",
    holds: str = "ignore",
    objective: str = "mean",
    progress: bool = False,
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
        options: the method's options by name (``keyposer methods NAME`` lists
            them); unknown names and bad values raise.
        interpolation: how the keys play back, ``slerp`` or ``hermite`` (curves with
            fitted tangents, returned in ``Result.tangents``); an error budget is
            measured under it. The methods choose their keys by their own rules.
        keep: frames that must be keys (pinned); the method chooses the others around them.
        contacts: ``"keep"``: keys that keep planted feet planted, the slide in near-optimal's
            or optimal's objective under slerp, else keys added where feet slide
            (``constraints/contacts.py``).
        holds: ``"keep"`` pins both ends of every still stretch (``holds.py``).
        objective: what near-optimal and optimal minimise (``objectives/``): ``"mean"``, the
            error of every frame, or ``"worst"``, the worst frame's.
        progress: show a bar on stderr while an error budget search runs (after 2 s).

    Returns:
        A :class:`Result` with sorted ``keyframes``, the validated ``request``,
        the method's ``diagnostics`` and the selection time.
    """
    if isinstance(request, Request):
        if (
            count is not None
            or ratio is not None
            or max_error is not None
            or options
            or interpolation != "slerp"
            or keep
            or contacts != "ignore"
            or holds != "ignore"
            or objective != "mean"
        ):
            raise RequestError("give a Request, or a method name with its settings, not both")
    else:
        request = Request.create(
            request,
            count=count,
            ratio=ratio,
            max_error=max_error,
            options=options,
            interpolation=interpolation,
            keep=keep,
            contacts=contacts,
            holds=holds,
            objective=objective,
        )
    if motion.n_frames == 0:
        raise MotionFileError(motion.source, "the motion has no frames")
    k, count_note = request.key_count(motion.n_frames)
    # one FK of the original for whatever measures it: the budget search, --contacts keep
    evaluator = Evaluator(motion) if request.max_error is not None or request.contacts == "keep" else None
    pins, pin_notes = pinned_frames(motion, request)  # --keep, --holds keep
    selector = Selector(motion, request, pins, evaluator)  # the method on the objective, pins held, feet kept

    start = time.perf_counter()
    search = None
    if request.max_error is not None and evaluator is not None:  # the fewest keys within the budget
        sel, search = within_budget(selector, evaluator, progress and sys.stderr.isatty())
    else:
        sel = selector.at(k)
    seconds = time.perf_counter() - start

    keys = np.asarray(sel.keyframes, dtype=np.intp)
    tangents = None
    if request.interpolation == "hermite":
        from .hermite import fit_tangents

        tangents = fit_tangents(motion, keys)
    notes = ((count_note,) if count_note else ()) + pin_notes + sel.notes
    if request.contacts == "keep" and not sel.notes:  # the budget search added keys after it
        notes += (
            "--contacts keep: planted feet kept planted (checked again after the keys the budget added)",
        )
    return Result(request, keys, sel.diagnostics, seconds, search, notes, tangents)


def measure(evaluator: Evaluator, result: Result) -> Metrics:
    """Every figure of ``result``'s keys, played as its request says (with its tangents)."""
    return evaluator.evaluate(result.keyframes, result.request.interpolation, result.tangents)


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
    from tqdm import tqdm

    evaluator = evaluator or Evaluator(motion)
    names = list(methods or METHODS)
    show = progress and sys.stderr.isatty()
    rows = []
    for name in tqdm(names, desc="methods", disable=not show, leave=False):
        result = extract(motion, request if name == request.method else request.with_method(name))
        rows.append(Comparison(result, measure(evaluator, result)))
    return rows
