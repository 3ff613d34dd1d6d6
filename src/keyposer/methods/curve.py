"""Curve simplification: greedily add the frame that is worst reconstructed.

Start from the two end frames; repeatedly split the segment holding the frame
whose interpolation error (squared distance of its global joint positions from
the linear interpolation between the segment's key-frames) is largest, at that
frame. Only the two new segments are evaluated after each split (a heap holds
each segment's worst frame), so the cost is ``O(N D log k)`` for balanced
splits and ``O(N D k)`` at worst.
"""

from __future__ import annotations

import heapq
from dataclasses import dataclass

import numpy as np

from ..motion import AnyMotion
from .base import Diagnostics, MethodSpec, Selection
from .hermite_segments import HermiteSegmentCosts
from .options import MethodOptions
from .segments import SegmentCosts


@dataclass(frozen=True)
class Options(MethodOptions):
    method = "curve"


@dataclass
class CurveDiagnostics(Diagnostics):
    objective: float  # the interpolation proxy of segments.py, summed over segments


def insertion_order(
    costs: SegmentCosts | HermiteSegmentCosts, count: int, stop_below: float | None = None
) -> list[int]:
    """Frames in the order the greedy adds them (the two ends first).

    Stops at ``count`` frames, or as soon as the total cost of all segments is
    at most ``stop_below``.
    """
    n = costs.n
    order = [0, n - 1] if n > 1 else [0]
    heap: list[tuple[float, int, int, int, float]] = []

    def push(a: int, b: int) -> float:
        if b - a < 2:
            return 0.0
        err = costs.frame_errors(a, b)
        i = int(np.argmax(err))
        total = float(err.sum())
        # (-error, frame) orders ties by frame index: deterministic
        heapq.heappush(heap, (-float(err[i]), a + i, a, b, total))
        return total

    total = push(0, n - 1)
    while len(order) < count and heap and not (stop_below is not None and total <= stop_below):
        _, t, a, b, seg_total = heapq.heappop(heap)
        order.append(t)
        total += push(a, t) + push(t, b) - seg_total
    return order


def select(motion: AnyMotion, count: int | None, options: Options, interpolation: str = "slerp") -> Selection:
    assert count is not None  # the registry says curve needs a count
    costs = SegmentCosts.of_motion(motion)
    keys = np.sort(insertion_order(costs, count)[:count])
    return Selection(keys, CurveDiagnostics(objective=float(sum(costs.cost(keys[:-1], keys[1:])))))


SPEC = MethodSpec("curve", "greedy curve simplification: add the worst-rebuilt frame", Options, select)
