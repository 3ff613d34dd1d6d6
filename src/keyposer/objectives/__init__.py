"""Objectives: what a set of key-frames costs (``base.py`` is the interface every one has).

An objective is a segment cost model of one motion: what a segment between two keys costs, and
how the costs combine along the keys (a sum, or a max). The solvers (``solvers/``) find keys
that minimise any objective that gives them what they need, so an objective is chosen by the
request (``--objective``; the interpolation picks its playback model), never by a method.

- ``mean`` (``slerp_proxy.py``, under hermite ``hermite_curve.py``): the squared error of every
  frame, summed; what near-optimal, optimal and curve minimise by default;
- ``worst`` (``worst.py``): the worst frame's squared error, combined by max (min-max);
- the foot slide (``slide.py``): not chosen on its own; ``--contacts keep`` adds it to a sum.

Each kernel (``slerp_kernels.py``, ``hermite_kernels.py``, ``prefix_sums.py``) sits beside the
objective it accelerates, with the plain version it must agree with (``tests/test_kernels.py``).

**Adding an objective** is one module with a class that has ``base.SegmentObjective``'s members
(built from ``(N, D)`` positions and the interpolation), and one line in :data:`OBJECTIVES` (and
its name in ``choices.OBJECTIVE_NAMES``, which the command line lists before loading anything).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from ..choices import OBJECTIVE_NAMES
from .base import SegmentObjective, combined, value
from .hermite_curve import HermiteSegmentCosts
from .slerp_proxy import SegmentCosts
from .worst import worst_frame_costs


def _mean(x: np.ndarray, interpolation: str) -> SegmentObjective:
    return HermiteSegmentCosts(x) if interpolation == "hermite" else SegmentCosts(x)


@dataclass(frozen=True)
class ObjectiveKind:
    """An objective by name: what it minimises, how its segments combine, and how it is built."""

    name: str
    summary: str  # one line: what it minimises
    combine: str  # "sum" or "max"
    make: Callable[[np.ndarray, str], SegmentObjective]  # (positions (N, D), interpolation) -> objective


#: Every objective by name, the default first.
OBJECTIVES: dict[str, ObjectiveKind] = {
    kind.name: kind
    for kind in (
        ObjectiveKind("mean", "the squared error of every frame, summed (the mean error)", "sum", _mean),
        ObjectiveKind("worst", "the worst frame's squared error (min-max)", "max", worst_frame_costs),
    )
}

assert tuple(OBJECTIVES) == OBJECTIVE_NAMES, "choices.OBJECTIVE_NAMES must list the objectives"


def segment_objective(
    x: np.ndarray, interpolation: str = "slerp", objective: str = "mean"
) -> SegmentObjective:
    """The objective called ``objective`` of positions ``x`` ``(N, D)``, played by ``interpolation``."""
    return OBJECTIVES[objective].make(x, interpolation)


__all__ = ["OBJECTIVES", "ObjectiveKind", "SegmentObjective", "combined", "segment_objective", "value"]
