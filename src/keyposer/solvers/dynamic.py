"""The exact dynamic programme: the optimal ``k`` key-frames of any segment objective.

For an objective combined by sum (``objectives/base.py``)::

    E_m[b] = min_{b-G <= a < b} E_{m-1}[a] + cost(a, b),      E_1[0] = 0,  answer E_k[N-1]

and for one combined by max (min-max: the worst segment as low as it can be)::

    E_m[b] = min_{b-G <= a < b} max(E_{m-1}[a], cost(a, b)),  E_1[0] = 0,  answer E_k[N-1]

with ties of the max broken by the objective's ``tie_break`` sum, layer by layer (the worst is
exact; the sum among the paths of that worst is greedy). ``O(N G k)`` time from the objective's
``table(G)``. The segment length is bounded by ``G`` (:func:`gap_bound`): ``max(4 (N-1)/(k-1), the
longest gap of the `uniform` and `curve` selections at the same k)``, so both baselines lie inside
the search space and the programme is never worse than either on its own objective, while a
segment four times the average length is still allowed anywhere. Pins (frames that must be
keys) forbid the segments that pass over them: the optimum with the pins held.

A min-max programme given keys of its search space (``feasible``) runs only over the segment
lengths that have a segment at most their worst ``B``: the optimum is at most ``B``, so no
segment above it is on an optimal path, and every state of worst at most ``B`` is reached
through segments at most ``B`` alone (the same keys; the programme and its tie-break's table
over fewer lengths, where the longest segments are all above ``B``).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol

import numpy as np

from ..objectives.base import SegmentObjective
from .greedy import insertion_order


class Tabulated(Protocol):
    """What the programme reads of an objective: its table of segment costs and how they add
    (every segment objective has it; so has a table made for one request, ``windows.Refiner``)."""

    @property
    def n(self) -> int: ...

    @property
    def combine(self) -> str: ...

    @property
    def tie_break(self) -> Tabulated | None: ...

    def table(self, max_gap: int) -> np.ndarray: ...


def gap_bound(costs: SegmentObjective, k: int, greedy: np.ndarray | None = None) -> int:
    """The segment-length bound G (module docs); ``greedy``: `curve`'s k keys, if already known."""
    n = costs.n
    uniform = np.round(np.linspace(0, n - 1, k)).astype(np.intp)
    greedy = np.sort(insertion_order(costs, k)) if greedy is None else np.sort(greedy)
    longest = max(int(np.diff(uniform).max()), int(np.diff(greedy).max()))
    return int(min(n - 1, max(int(np.ceil(4 * (n - 1) / (k - 1))), longest)))


def _ending_at(table: np.ndarray, n: int, G: int, before: np.ndarray | None) -> np.ndarray:
    """``out[b, L-1] = cost(b-L, b)`` from ``table[a, L-1] = cost(a, a+L)``: the segments that end at
    ``b`` (``inf`` before the first frame, and from before ``before[b]``, the last pin before ``b``)."""
    b = np.arange(n)[:, None]
    L = np.arange(1, G + 1)[None, :]
    a = b - L
    out = np.where(a >= 0, table[np.clip(a, 0, None), L - 1], np.inf)
    if before is not None:
        out = np.where(a < before[:, None], np.inf, out)
    return out


def solve(
    costs: Tabulated,
    k: int,
    max_gap: int,
    pins: tuple[int, ...] = (),
    feasible: np.ndarray | None = None,
) -> tuple[np.ndarray, float]:
    """The optimal ``k`` key-frames with segments of at most ``max_gap`` frames, and their objective
    (a max objective's: the worst segment); with ``pins``, the optimum among the selections holding
    them (no segment may pass over a pin: segment ``(a, b)`` is allowed only when ``a >= `` the last
    pin before ``b``). ``feasible``: ``k`` keys of the search space (gaps within ``max_gap``, the
    pins among them), if known: a max objective's optimum is at most their worst segment, so no
    segment above it is on an optimal path, and the programme runs only over the lengths that
    have a segment below it (the same keys, in less time)."""
    n, G = costs.n, int(max_gap)
    before = None
    if pins:
        pinned = np.zeros(n, dtype=bool)
        pinned[list(pins)] = True
        last = np.maximum.accumulate(np.where(pinned, np.arange(n), -1))  # last pin at or before each frame
        before = np.concatenate([[-1], last[:-1]])  # the last pin strictly before b
    table = costs.table(G)
    bound = _feasible_worst(table, feasible, k, pins) if costs.combine == "max" else None
    if bound is not None:  # the lengths with a segment within it
        G = int(np.flatnonzero((table <= bound).any(axis=0))[-1]) + 1
        table = table[:, :G]
    shifted = _ending_at(table, n, G, before)
    a_idx = np.clip(np.arange(n)[:, None] - np.arange(1, G + 1)[None, :], 0, None)
    if costs.combine == "max":
        assert costs.tie_break is not None
        tie = _ending_at(costs.tie_break.table(G), n, G, before)
        return _solve_min_max(shifted, tie, a_idx, k, G)
    layers = np.empty((k, n))
    layers[0] = np.inf
    layers[0, 0] = 0.0
    buf = np.empty((n, G))
    for m in range(1, k):
        np.add(layers[m - 1][a_idx], shifted, out=buf)
        layers[m] = buf.min(axis=1)
    return _backtrack(
        layers, a_idx, G, lambda m, end: int(np.argmin(layers[m - 1][a_idx[end]] + shifted[end]))
    )


def _feasible_worst(
    table: np.ndarray, feasible: np.ndarray | None, k: int, pins: tuple[int, ...]
) -> float | None:
    """The worst segment of ``feasible`` by ``table`` (``table[a, L-1] = cost(a, a+L)``), where it
    is ``k`` keys of the search space: from the first frame to the last, gaps within the table,
    the pins among them."""
    if feasible is None:
        return None
    n, G = table.shape
    keys = np.asarray(feasible, dtype=np.intp)
    gaps = np.diff(keys)
    if (
        len(keys) != k
        or keys[0] != 0
        or keys[-1] != n - 1
        or gaps.min(initial=1) < 1
        or gaps.max(initial=1) > G
        or not set(pins) <= set(keys.tolist())
    ):
        return None
    return float(table[keys[:-1], gaps - 1].max())


def _backtrack(
    layers: np.ndarray, a_idx: np.ndarray, G: int, column: Callable[[int, int], int]
) -> tuple[np.ndarray, float]:
    """The keys of the best path through ``layers`` (``layers[m, b]``: the best objective of ``m + 1``
    keys ending at ``b``) and its objective; ``column(m, end)``: the predecessor's column of ``end``
    at layer ``m``, recomputed only along the path."""
    k, n = layers.shape
    total = float(layers[k - 1, n - 1])
    if not np.isfinite(total):
        raise ValueError(f"no selection of {k} key-frames with gaps of at most {G} frames")
    keys = [n - 1]
    for m in range(k - 1, 0, -1):
        keys.append(int(a_idx[keys[-1], column(m, keys[-1])]))
    return np.array(keys[::-1], dtype=np.intp), total


def _solve_min_max(
    worst: np.ndarray, tie: np.ndarray, a_idx: np.ndarray, k: int, G: int
) -> tuple[np.ndarray, float]:
    """:func:`solve` for a max objective: ``worst`` and ``tie`` the segments ending at each frame
    (:func:`_ending_at`) under the objective and its tie-break."""
    n = len(worst)
    layers, sums = np.empty((k, n)), np.empty((k, n))
    layers[0] = sums[0] = np.inf
    layers[0, 0] = sums[0, 0] = 0.0
    rows = np.arange(n)

    def step(m: int, ends: np.ndarray | slice) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """For each end frame: the best worst, its tie-break sum and the predecessor's column."""
        tot = np.maximum(layers[m - 1][a_idx[ends]], worst[ends])
        low = tot.min(axis=-1, keepdims=True)
        total = sums[m - 1][a_idx[ends]] + tie[ends]
        total[tot > low] = np.inf
        col = total.argmin(axis=-1)
        return low[..., 0], np.take_along_axis(total, col[..., None], axis=-1)[..., 0], col

    for m in range(1, k):
        # only the frames m keys reach from the first and from which k - 1 - m more reach the last
        # (the others stay inf: no path through them is complete)
        lo, hi = max(1, n - 1 - (k - 1 - m) * G), min(n, m * G + 1)
        layers[m], sums[m] = np.inf, np.inf
        if lo < hi:
            layers[m, lo:hi], sums[m, lo:hi], _ = step(m, slice(lo, hi))
    return _backtrack(layers, a_idx, G, lambda m, end: int(step(m, rows[end : end + 1])[2][0]))
