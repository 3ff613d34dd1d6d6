"""The one interface every segment objective has.

A segment objective scores the keys ``k_0 < k_1 < ... < k_m`` of a motion by a cost of each
segment ``(k_j, k_{j+1})``, which depends on those two keys alone, and a rule that combines the
segments' costs along the keys::

    sum:  E(keys) = sum_j cost(k_j, k_{j+1})      (the squared error of every frame: `mean`)
    max:  E(keys) = max_j cost(k_j, k_{j+1})      (the worst frame's: `worst`)

What the solvers need of an objective (each solver says which it uses):

- ``cost(a, b)``: the costs of segments ``(a[i], b[i])``, vectorised;
- ``frame_errors(a, b)``: each frame's share of one segment's cost (the greedy insertion of
  ``solvers/greedy.py`` splits a segment at its worst frame);
- ``table(G)``: every segment up to ``G`` frames long (the exact programme, ``solvers/dynamic.py``);
- ``pair_costs(cand, rows)``: every pair of the windowed solver's candidates
  (``solvers/windows.py``); an objective with a hand-optimised kernel gives it here;
- ``combine``: ``"sum"`` or ``"max"``; a max objective names a sum objective as its ``tie_break``,
  which orders key sets of the same worst segment (so the keys away from it still go where they
  cost least);
- ``reach(a, L)`` (a max objective, optional): the segments ``(a, a+1) .. (a, a+L)`` at once (the
  threshold walk, ``solvers/threshold.py``, which near-optimal runs where an objective has it);
- ``table_work(G)``: the work of ``table(G)`` beyond the programme's own ``N G`` per key, in
  the same units (near-optimal runs the exact programme on a short motion when it is cheap);
- ``n``: the frames.

Every cost is exact for the positions it is built from (the error points, or their principal
components for near-optimal); it is a *proxy* of the error keyposer reports, which plays whole
poses (slerp of joint rotations) or fitted curves (``metrics.py`` measures that).
"""

from __future__ import annotations

from typing import Protocol

import numpy as np


class SegmentObjective(Protocol):
    """A segment cost model of one motion (module docs)."""

    @property
    def n(self) -> int: ...

    @property
    def combine(self) -> str: ...  # "sum" or "max"

    @property
    def tie_break(
        self,
    ) -> SegmentObjective | None: ...  # a max objective's sum, for key sets of the same worst

    def cost(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray: ...

    def frame_errors(self, a: int, b: int) -> np.ndarray: ...

    def table(self, max_gap: int) -> np.ndarray: ...

    def table_work(self, max_gap: int) -> float: ...

    def pair_costs(self, cand: np.ndarray, rows: np.ndarray) -> np.ndarray: ...


def combined(objective: SegmentObjective, keys: np.ndarray) -> float | tuple[float, float]:
    """The objective of ``keys`` (sorted, with the ends): a sum, or for a max objective the worst
    segment's cost with its tie-break's sum (the order the solvers compare key sets in)."""
    keys = np.asarray(keys, dtype=np.intp)
    if len(keys) < 2:
        return (0.0, 0.0) if objective.combine == "max" else 0.0
    costs = objective.cost(keys[:-1], keys[1:])
    if objective.combine == "max":
        assert objective.tie_break is not None
        return float(costs.max()), float(objective.tie_break.cost(keys[:-1], keys[1:]).sum())
    return float(costs.sum())


def as_number(total: float | tuple[float, float]) -> float:
    """An objective's value (:func:`combined`) as one number: the sum, or the worst segment's cost
    (its tie-break left out)."""
    return total[0] if isinstance(total, tuple) else float(total)


def value(objective: SegmentObjective, keys: np.ndarray) -> float:
    """The objective of ``keys`` as one number: the sum, or the worst segment's cost."""
    return as_number(combined(objective, keys))
