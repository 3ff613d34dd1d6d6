"""A request's constraints composed around its method: the keys at a count with the pins held,
the objective minimised and planted feet kept planted (``api.extract`` asks this for one count,
an error budget's search for many)."""

from __future__ import annotations

from collections.abc import Callable
from typing import Any

import numpy as np

from ..holds import find_holds
from ..methods.base import MethodSpec, Selection
from ..metrics import Evaluator
from ..motion import AnyMotion
from ..objectives import OBJECTIVES
from ..request import Request
from .contacts import ContactGoal, keep_contacts
from .pins import select_pinned


def pinned_frames(motion: AnyMotion, request: Request) -> tuple[tuple[int, ...], tuple[str, ...]]:
    """The frames that must be keys: the request's own, and with ``holds="keep"`` each hold's ends;
    and a note of the holds found."""
    if request.holds != "keep":
        return request.keep, ()
    holds = find_holds(motion)
    ends = {f for a, b in holds for f in (a, b)}
    note = f"--holds keep: {len(holds)} still stretch{'es' if len(holds) != 1 else ''} found, their {len(ends)} end frames pinned"
    return tuple(sorted(set(request.keep) | ends)), (note,)


class Selector:
    """The keys of ``request`` at any count: its method (or another, an error budget's stand-in)
    on its objective, with ``pins`` held and, with ``goal``, planted feet kept planted."""

    def __init__(
        self, motion: AnyMotion, request: Request, pins: tuple[int, ...], evaluator: Evaluator | None
    ):
        self.motion, self.request, self.pins = motion, request, pins
        # --contacts keep: one goal for every selection (an error budget's counts share its slide costs)
        self.goal = ContactGoal(motion, evaluator) if request.contacts == "keep" and evaluator else None

    def at(
        self,
        count: int | None,
        near: np.ndarray | None = None,
        method: MethodSpec | None = None,
    ) -> Selection:
        """The keys at ``count`` (``None``: the method's own); ``near``: another count's keys to
        start from; ``method``: another method than the request's, with its default options."""
        method = method or self.request.spec
        options = self.request.options if method.name == self.request.method else method.options()
        sel = self._chosen(method, count, options, near)
        if self.goal is None:
            return sel
        refiner = method.refiner
        # the slide joins the objective where the objective is a sum; else keys are added
        if OBJECTIVES[self.request.objective].combine != "sum":
            refiner = None
        make_refiner: Callable[[], Any] | None = None
        if refiner is not None:
            make_refiner = lambda: refiner(self.motion, options, self.pins)  # noqa: E731
        keys, note = keep_contacts(
            self.goal, sel.keyframes, self.request.interpolation, make_refiner,
            (lambda k: self._chosen(method, k, options).keyframes) if count is None else None, self.pins,
        )  # fmt: skip
        return Selection(keys, sel.diagnostics, (note,))

    def keeps(self, keys: np.ndarray) -> bool:
        """Whether ``keys`` keep what the constraints ask beyond the count (planted feet)."""
        return self.goal is None or self.goal.met(keys, self.request.interpolation)

    def _chosen(
        self, method: MethodSpec, count: int | None, options: Any, near: np.ndarray | None = None
    ) -> Selection:
        interpolation, objective = self.request.interpolation, self.request.objective
        if near is not None and method.warm_starts:  # from another count's keys (a budget's trials)
            return method.run(
                self.motion, count, options, interpolation, pins=self.pins, near=near, objective=objective
            )
        if self.pins:  # pinned keys: the method chooses around them (pins.py)
            return select_pinned(method, self.motion, count, options, interpolation, self.pins, objective)
        return method.run(self.motion, count, options, interpolation, objective=objective)
