"""The optimal key-frames for the interpolation proxy: the exact dynamic programme
(``solvers/dynamic.py``) on the request's objective (``objectives/``).

Picks the ``k`` key-frames (first and last frame included) that minimise the objective: by
default (``mean``) the total squared position error of linear interpolation of global joint
positions between consecutive key-frames (``objectives/slerp_proxy.py``; under hermite, of
free-tangent cubic segments); with ``worst``, the worst frame's error (min-max). ``O(N G k)``
time, with the segment length bounded by ``G`` (``max_gap``, or the solver's bound: never
worse than `uniform` or `curve` on its own objective).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..choices import OBJECTIVE_NAMES
from ..errors import RequestError
from ..motion import AnyMotion
from ..objectives import segment_objective
from ..solvers.dynamic import gap_bound, solve
from ..solvers.windows import Refiner
from .base import Diagnostics, MethodSpec, Selection
from .options import MethodOptions, derived, integer, option

# The programme holds about 14 numbers per frame and segment length (the costs, their shift to
# segment ends, the layer sums, the tie-break's): ~115 bytes measured, so at most ~4 GB here.
TABLE_ENTRIES = 1 << 25
BYTES_PER_ENTRY = 115


@dataclass(frozen=True)
class Options(MethodOptions):
    method = "optimal"

    max_gap: int | None = option(
        None, "longest segment between two keys, in frames", derived(integer(1), "the bound G of the docs")
    )


@dataclass
class OptimalDiagnostics(Diagnostics):
    objective: float  # the request's objective (objectives/) of the keys: what is optimal
    max_gap: int | None = None  # the bound G used


def select(
    motion: AnyMotion,
    count: int | None,
    options: Options,
    interpolation: str = "slerp",
    pins: tuple[int, ...] = (),
    objective: str = "mean",
) -> Selection:
    """The optimum of ``count`` keys on ``objective``; with ``pins`` (frames that must be keys), the
    optimum holding them."""
    assert count is not None  # the registry says optimal needs a count
    k, n = count, motion.n_frames
    if k >= n or n <= 2:
        return Selection(np.arange(n)[:k] if k < n else np.arange(n), OptimalDiagnostics(objective=0.0))
    costs = segment_objective(motion.selection_points().reshape(n, -1), interpolation, objective)
    G = options.max_gap if options.max_gap is not None else gap_bound(costs, k)
    if pins:  # every pin must be reachable: no gap between pins longer than G allows
        G = max(G, int(np.ceil(n / max(1, k - len(pins) - 1))))
    G = min(G, n - 1)
    if n * G > TABLE_ENTRIES:
        raise RequestError(
            f"optimal with {k} keys on {n} frames allows segments of up to {G} frames: its programme "
            f"would hold {n} x {G} segment costs (about {n * G * BYTES_PER_ENTRY / 1e9:.0f} GB); "
            "ask for more keys, a smaller --set max_gap, or near-optimal (within 0.1% of its objective)"
        )
    # uniform's keys are in the search space (without pins): a min-max optimum is at most their worst
    uniform = None if pins else np.round(np.linspace(0, n - 1, k)).astype(np.intp)
    keys, total = solve(costs, k, G, tuple(p for p in pins if 0 < p < n - 1), feasible=uniform)
    return Selection(keys, OptimalDiagnostics(objective=total, max_gap=G))


def _refiner(motion: AnyMotion, options: Options, pins: tuple[int, ...]) -> Any:
    """``--contacts keep``: near-optimal's refiner (``solvers/windows.Refiner``): the exact programme
    with the slide in it on a short take (its segments within two average gaps, each a playback);
    on a longer one, where that table would cost too much, near-optimal's windows move the keys."""
    return Refiner(motion, pins)


SPEC = MethodSpec(
    "optimal",
    "the exact optimum of the interpolation proxy (squared linear interpolation of positions; for hermite, "
    "free-tangent cubic segments), by dynamic programming",
    Options,
    select,
    chooses_for_playback=True,
    budget_stand_in="near-optimal",  # within 0.1% of optimal's objective: nearly the same count
    takes_pins=True,  # the exact optimum with the pins held
    refiner=_refiner,
    objectives=OBJECTIVE_NAMES,
)
