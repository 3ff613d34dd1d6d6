"""The optimal key-frames for the interpolation proxy, by dynamic programming.

Picks the ``k`` key-frames (first and last frame included) that minimise the
total squared position error of linear interpolation of global joint
positions between consecutive key-frames (``segments.py``)::

    E_m[b] = min_{b-G <= a < b} E_{m-1}[a] + cost(a, b),   E_1[0] = 0,  answer E_k[N-1]

in ``O(N G k)`` time. The segment length is bounded by ``G``, which is
``max(4 (N-1)/(k-1), the longest gap of the `uniform` and `curve` selections
at the same k)`` (or ``max_gap`` when given): so both baselines lie inside the
search space and `optimal` is never worse than either on its own objective,
while a segment four times the average length is still allowed anywhere.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from ..motion import AnyMotion
from .base import Diagnostics, MethodSpec, Selection
from .curve import insertion_order
from .hermite_segments import HermiteSegmentCosts
from .options import MethodOptions, derived, integer, option
from .segments import SegmentCosts


@dataclass(frozen=True)
class Options(MethodOptions):
    method = "optimal"

    max_gap: int | None = option(
        None, "longest segment between two keys, in frames", derived(integer(1), "the bound G of the docs")
    )


@dataclass
class OptimalDiagnostics(Diagnostics):
    objective: float  # the interpolation proxy of segments.py, summed over segments: what is optimal
    max_gap: int | None = None  # the bound G used


def gap_bound(costs: SegmentCosts | HermiteSegmentCosts, k: int, greedy: np.ndarray | None = None) -> int:
    """The segment-length bound G (module docs); ``greedy``: `curve`'s k keys, if already known."""
    n = costs.n
    uniform = np.round(np.linspace(0, n - 1, k)).astype(np.intp)
    greedy = np.sort(insertion_order(costs, k)) if greedy is None else np.sort(greedy)
    longest = max(int(np.diff(uniform).max()), int(np.diff(greedy).max()))
    return int(min(n - 1, max(int(np.ceil(4 * (n - 1) / (k - 1))), longest)))


def solve(
    costs: SegmentCosts | HermiteSegmentCosts, k: int, max_gap: int, pins: tuple[int, ...] = ()
) -> tuple[np.ndarray, float]:
    """The optimal ``k`` key-frames with segments of at most ``max_gap`` frames; with ``pins``,
    the optimum among the selections holding them (no segment may pass over a pin: segment
    ``(a, b)`` is allowed only when ``a >= `` the last pin before ``b``)."""
    n, G = costs.n, int(max_gap)
    table = costs.table(G)  # table[a, L-1] = cost(a, a+L)
    # shifted[b, L-1] = cost(b-L, b): the segments that end at b
    b = np.arange(n)[:, None]
    L = np.arange(1, G + 1)[None, :]
    a = b - L
    shifted = np.where(a >= 0, table[np.clip(a, 0, None), L - 1], np.inf)
    if pins:
        pinned = np.zeros(n, dtype=bool)
        pinned[list(pins)] = True
        last = np.maximum.accumulate(np.where(pinned, np.arange(n), -1))  # last pin at or before each frame
        before = np.concatenate([[-1], last[:-1]])  # the last pin strictly before b
        shifted = np.where(a < before[:, None], np.inf, shifted)
    a_idx = np.clip(a, 0, None)
    layers = np.empty((k, n))
    layers[0] = np.inf
    layers[0, 0] = 0.0
    buf = np.empty((n, G))
    for m in range(1, k):
        np.add(layers[m - 1][a_idx], shifted, out=buf)
        layers[m] = buf.min(axis=1)
    total = float(layers[k - 1, n - 1])
    if not np.isfinite(total):
        raise ValueError(f"no selection of {k} key-frames with gaps of at most {G} frames")
    # backtrack, recomputing each step's argmin only along the path
    keys = [n - 1]
    for m in range(k - 1, 0, -1):
        end = keys[-1]
        cand = layers[m - 1][a_idx[end]] + shifted[end]
        keys.append(int(a_idx[end, int(np.argmin(cand))]))
    return np.array(keys[::-1], dtype=np.intp), total


def segment_costs(x: np.ndarray, interpolation: str) -> SegmentCosts | HermiteSegmentCosts:
    """The segment objective of a playback model, for ``(N, D)`` positions ``x``."""
    return HermiteSegmentCosts(x) if interpolation == "hermite" else SegmentCosts(x)


def select(
    motion: AnyMotion,
    count: int | None,
    options: Options,
    interpolation: str = "slerp",
    pins: tuple[int, ...] = (),
) -> Selection:
    """The optimum of ``count`` keys; with ``pins`` (frames that must be keys), the optimum holding them."""
    assert count is not None  # the registry says optimal needs a count
    k, n = count, motion.n_frames
    if k >= n or n <= 2:
        return Selection(np.arange(n)[:k] if k < n else np.arange(n), OptimalDiagnostics(objective=0.0))
    costs = segment_costs(motion.selection_points().reshape(n, -1), interpolation)
    G = options.max_gap if options.max_gap is not None else gap_bound(costs, k)
    if pins:  # every pin must be reachable: no gap between pins longer than G allows
        G = max(G, int(np.ceil(n / max(1, k - len(pins) - 1))))
    keys, total = solve(costs, k, min(G, n - 1), tuple(p for p in pins if 0 < p < n - 1))
    return Selection(keys, OptimalDiagnostics(objective=total, max_gap=G))


def _refiner(motion: AnyMotion, options: Options, pins: tuple[int, ...]) -> Any:
    """``--contacts keep``: the exact programme has no room for the slide (its cost for every pair
    of frames would be a playback each), so near-optimal's windows move these keys with it."""
    from .near_optimal import Refiner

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
)
