"""The greedy insertion of curve simplification, on any segment objective.

Start from the two end frames; repeatedly split the segment holding the frame whose error
(``frame_errors``: its share of the segment's cost) is largest, at that frame. Only the two new
segments are evaluated after each split (a heap holds each segment's worst frame), so the cost
is ``O(N D log k)`` for balanced splits and ``O(N D k)`` at worst. `curve` is this rule; the
exact programme takes its gap bound from it, near-optimal its own count.
"""

from __future__ import annotations

import heapq

import numpy as np

from ..objectives.base import SegmentObjective


def insertion_order(costs: SegmentObjective, count: int, stop_below: float | None = None) -> list[int]:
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
