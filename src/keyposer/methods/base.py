"""The one interface every key-frame method has.

A method is registered as a :class:`MethodSpec`: its name, its declared
options (a :class:`~keyposer.methods.options.MethodOptions` subclass) and its
``select(motion, count, options, interpolation) -> Selection``. ``count`` is the
number of key-frames wanted (``None``: the method chooses, for the methods that
can); ``options`` arrive validated; ``interpolation`` is how the keys will be
played, which the methods that optimise a playback objective (``plays_for``)
choose their keys for, and the others ignore. A selection is sorted, unique frame indices and
the method's typed diagnostics (a dataclass of what it found on the way).
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np

from ..motion import AnyMotion
from .options import MethodOptions


@dataclass
class Diagnostics:
    """What a method found on the way to its key-frames; each method derives its own."""

    def to_dict(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in dataclasses.fields(self)}

    def explain(self) -> str:
        """A short readable account, for ``keyposer extract --explain``."""
        return "\n".join(f"  {k}: {v}" for k, v in self.to_dict().items() if v is not None)


@dataclass
class Selection:
    keyframes: np.ndarray
    diagnostics: Diagnostics
    notes: tuple[str, ...] = ()  # what a constraint did to the keys (constraints/), for the user

    def __post_init__(self) -> None:
        self.keyframes = np.unique(np.asarray(self.keyframes, dtype=np.intp))


@dataclass(frozen=True)
class MethodSpec:
    """A key-frame method: what it is called, what it takes, and how it selects."""

    name: str
    summary: str  # one line: what it does
    options: type[MethodOptions]
    select: Callable[..., Selection]  # (motion, count, options, interpolation, **what it takes)
    chooses_count: bool = False  # can run without a count
    chooses_for_playback: bool = False  # chooses its keys for the request's interpolation
    # a faster method whose count for an error budget is close to this one's: the budget
    # search runs on it first and confirms with this method around its count
    budget_stand_in: str | None = None
    # selects with pinned frames itself: ``select(motion, count, options, interpolation, pins)``
    # (else ``pinned.py`` splits the motion at the pins and runs the method on each stretch)
    takes_pins: bool = False
    # starts from another count's keys: ``select(..., near=keys)`` (an error budget's next trial)
    warm_starts: bool = False
    # re-chooses its keys with an extra segment cost in its objective (``--contacts keep``'s
    # slide, ``contact_keys.py``): ``refiner(motion, options, pins)`` has ``objective(keys)``
    # and ``refine(keys, term)``
    refiner: Callable[..., Any] | None = None
    # the objectives (objectives/) it minimises, chosen by the request: ``select(..., objective=name)``
    # (the methods with rules of their own minimise none: they take only the default, ``mean``)
    objectives: tuple[str, ...] = ()

    def run(
        self,
        motion: AnyMotion,
        count: int | None,
        options: Any,
        interpolation: str = "slerp",
        *,
        pins: tuple[int, ...] = (),
        near: np.ndarray | None = None,
        objective: str = "mean",
    ) -> Selection:
        """``select`` with what this method takes of the rest: ``pins`` (``takes_pins``), ``near``
        (``warm_starts``; else ignored) and ``objective`` (one of ``objectives``; ``mean`` for all)."""
        extra: dict[str, Any] = {}
        if pins:
            if not self.takes_pins:
                raise ValueError(f"{self.name} does not hold pins itself (constraints/pins.py does)")
            extra["pins"] = pins
        if near is not None and self.warm_starts:
            extra["near"] = near
        if self.objectives:
            extra["objective"] = objective
        elif objective != "mean":
            raise ValueError(f"{self.name} minimises no objective of its own, so not {objective!r}")
        return self.select(motion, count, options, interpolation, **extra)

    def parse_options(self, values: dict[str, Any] | None = None) -> MethodOptions:
        return self.options.from_mapping(values)
