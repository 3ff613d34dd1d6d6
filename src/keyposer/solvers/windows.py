"""The windowed solver: every key may move within a window around where it is, all keys jointly,
and the best such configuration is found exactly by a programme over the windows.

Works on any segment objective (``objectives/base.py``): its ``pair_costs`` give the cost of
every pair of candidates of two neighbouring keys, and its ``combine`` how they add along the
keys: ``sum`` (min-plus: the programme is exact over the windows) or ``max`` (min-max, ties
between equal worst segments broken by the objective's ``tie_break`` sum, layer by layer, so
the keys away from the worst segment still move to where they cost least). A pass recomputes
only the pairs next to a key that moved. Passes repeat until the objective stops falling, so
the result is never worse than the keys it starts from (they lie inside every window).

Coarse windows first (``+-1.5`` average gaps in steps of a quarter gap), which move keys to
where the motion needs them, then fine ones (single frames, ``+-`` one coarse step). Each pass
costs ``O(k W^2 d)`` with about 13 candidates ``W`` per key: linear in the length of the motion
for a fixed key ratio. The hermite curve's shared tangents are no sum of pair costs and have
windows of their own (``shared_tangents.py``), built from the same pieces.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import Protocol

import numpy as np

from ..motion import AnyMotion
from ..objectives.base import SegmentObjective, as_number, combined
from ..objectives.positions import prepared
from ..objectives.slerp_proxy import SegmentCosts
from .dynamic import solve

LAYER_CHUNK = 512  # layers whose pair costs are held in memory at once
COARSE_REACH = 1.5  # average gaps a key may move in the coarse passes
CONTACT_REACH = 0.25  # likewise, when --contacts keep moves the keys with the slide in the objective
CONTACT_STEPS = 8  # and its steps per average gap (the fine passes reach one step)
FINE_HALF = 32  # candidates a side at most in the fine passes (their pairs cost O(k W^2) memory)
CONTACT_FINE_HALF = 8  # with the slide in the objective (a pair's slide is a playback of its frames)
# with the slide in the objective on a short take, the exact programme (Refiner): at most this many
# table entries k x N x G, and this many poses played for the slide's table (every segment of at
# most EXACT_TERM_GAPS average gaps with a planted sample in it; the given keys' longer segments
# are added one by one)
EXACT_TERM_ENTRIES = 2e7
EXACT_TERM_WORK = 6e6
EXACT_TERM_GAPS = 2


Total = float | tuple[float, float]  # an objective's value; (worst, tie-break sum) for a max objective


def _lower(new: Total, old: Total) -> bool:
    """``new`` is lower than ``old`` by more than rounding (a pair: the worst first, then the sum)."""
    if isinstance(new, tuple) and isinstance(old, tuple):
        if new[0] < old[0] - 1e-12 * max(abs(old[0]), 1.0):
            return True
        return new[0] <= old[0] and new[1] < old[1] - 1e-12 * max(abs(old[1]), 1.0)
    assert not isinstance(new, tuple) and not isinstance(old, tuple)
    return new < old - 1e-12 * max(old, 1.0)


def passes_until_no_gain(
    best: Callable[[np.ndarray], tuple[np.ndarray, Total]], keys: np.ndarray, total: Total, max_passes: int
) -> tuple[np.ndarray, Total, int]:
    """Windowed passes (``best``: keys -> moved keys and their objective) while the objective falls;
    (keys, objective, passes run)."""
    passes = 0
    for _ in range(max_passes):
        passes += 1
        new, new_total = best(keys)
        if not _lower(new_total, total) or np.array_equal(new, keys):
            break
        keys, total = new, new_total
    return keys, total, passes


def backtrack(
    cand: np.ndarray, back: np.ndarray, final: np.ndarray, last: int | None = None
) -> tuple[np.ndarray, float]:
    """The keys of a windowed programme's best path: ``back[m, c]`` the candidate of key ``m`` before
    candidate ``c`` of key ``m + 1``, ``final`` the total of each candidate of the last key
    (``last``: the candidate to end at, else the one of lowest total)."""
    k = len(cand)
    path = np.empty(k, dtype=np.intp)
    path[-1] = int(np.argmin(final)) if last is None else last
    for m in range(k - 1, 0, -1):
        path[m - 1] = back[m - 1, path[m]]
    return cand[np.arange(k), path], float(final[path[-1]])


def window_candidates(
    keys: np.ndarray, offs: np.ndarray, n: int, pins: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """``(k, W)`` candidate frames ``keys + offs`` (clipped to the motion) and which are allowed:
    inside the motion, the end frames and ``pins`` only where they are."""
    cand = keys[:, None] + offs[None, :]
    ok = (cand >= 1) & (cand <= n - 2)
    ok[0] = ok[-1] = offs == 0
    ok[np.isin(keys, pins)] = offs == 0
    return np.clip(cand, 0, n - 1), ok


class PairTerm(Protocol):
    """An extra segment cost added to the objective (``--contacts keep``: the weighted slide), with
    its table for the exact programme (``table[a, L-1] = cost(a, a + L)``) and what that costs."""

    def cost(self, a: np.ndarray, b: np.ndarray) -> np.ndarray: ...

    def table(self, max_gap: int) -> np.ndarray: ...

    def table_work(self, max_gap: int) -> float: ...


class _Windows:
    """Candidate frames (``+-half_width`` steps of ``step`` frames around each key) and their pair costs,
    kept between passes: a transition's costs depend only on its two keys, so a
    pass recomputes only the transitions next to a key that moved."""

    def __init__(
        self,
        costs: SegmentObjective,
        half_width: int,
        step: int = 1,
        pins: tuple[int, ...] = (),
        term: PairTerm | None = None,
    ):
        self.costs = costs
        self.term = term
        self.offs = step * np.arange(-half_width, half_width + 1)
        self.keys: np.ndarray | None = None
        self.pins = np.asarray(pins, dtype=np.intp)
        # the objective's pair costs, and its tie-break's (a max objective's sum)
        self.tables = [costs] + ([costs.tie_break] if costs.tie_break is not None else [])
        self.pairs = [np.empty((0, len(self.offs), len(self.offs))) for _ in self.tables]

    def pair_costs(self, keys: np.ndarray) -> tuple[np.ndarray, list[np.ndarray]]:
        cand, ok = window_candidates(keys, self.offs, self.costs.n, self.pins)
        k = len(keys)
        if self.keys is None or len(self.keys) != k or len(self.pairs[0]) != k - 1:
            todo = np.arange(k - 1)
            self.pairs = [np.empty((k - 1, len(self.offs), len(self.offs))) for _ in self.tables]
        else:
            moved = keys != self.keys
            todo = np.flatnonzero(moved[:-1] | moved[1:])
        # a layer between two keys that stay has one pair: its cost alone (the same for every path
        # through it, so the keys found are those of the full table's)
        held = ok.sum(axis=1) == 1
        centre = int(np.flatnonzero(self.offs == 0)[0])
        fixed = todo[held[todo] & held[todo + 1]]
        todo = todo[~(held[todo] & held[todo + 1])]
        if len(fixed):
            a, b = cand[fixed, centre], cand[fixed + 1, centre]
            extra = self.term.cost(a, b) if self.term is not None else 0.0
            for objective, pair in zip(self.tables, self.pairs, strict=True):
                pair[fixed] = np.inf
                pair[fixed, centre, centre] = objective.cost(a, b) + (
                    extra if objective is self.costs else 0.0
                )
        # the frames a window leaves out costed as the key's own (masked below; an objective that
        # costs each distinct pair once costs those once)
        costed = np.where(ok, cand, keys[:, None])
        for lo in range(0, len(todo), LAYER_CHUNK):
            rows = todo[lo : lo + LAYER_CHUNK]
            for objective, pair in zip(self.tables, self.pairs, strict=True):
                pc = objective.pair_costs(costed, rows)
                pc[~ok[rows]] = np.inf
                pc.transpose(0, 2, 1)[~ok[rows + 1]] = np.inf
                if self.term is not None:
                    a, b = np.broadcast_arrays(cand[rows][:, :, None], cand[rows + 1][:, None, :])
                    finite = np.isfinite(pc)
                    pc[finite] += self.term.cost(a[finite], b[finite])
                pair[rows] = pc
        self.keys = keys.copy()
        return cand, self.pairs


def windowed_dp(windows: _Windows, keys: np.ndarray) -> tuple[np.ndarray, Total]:
    """The best keys with each key within its window around its current frame."""
    if windows.costs.combine == "max":
        return _windowed_min_max(windows, keys)
    k = len(keys)
    cand, (pair,) = windows.pair_costs(keys)
    width = cand.shape[1]
    cols = np.arange(width)
    best = np.where(windows.offs == 0, 0.0, np.inf)
    back = np.empty((k - 1, width), dtype=np.intp)
    tot = np.empty((width, width))
    for m in range(k - 1):  # min-plus recursion, layer by layer
        np.add(best[:, None], pair[m], out=tot)
        i = tot.argmin(axis=0)
        back[m] = i
        best = tot[i, cols]
    return backtrack(cand, back, best)


def _windowed_min_max(windows: _Windows, keys: np.ndarray) -> tuple[np.ndarray, Total]:
    """:func:`windowed_dp` for an objective combined by max: the worst segment as low as the
    windows allow, exactly; among the predecessors that give a candidate the same worst, the one of
    lowest tie-break sum (greedy, layer by layer: the sum is not minimised exactly)."""
    k = len(keys)
    cand, (worst, tie) = windows.pair_costs(keys)
    width = cand.shape[1]
    cols = np.arange(width)
    best = np.where(windows.offs == 0, 0.0, np.inf)
    best_sum = best.copy()
    back = np.empty((k - 1, width), dtype=np.intp)
    for m in range(k - 1):  # min-max recursion, layer by layer
        tot = np.maximum(best[:, None], worst[m])
        sums = best_sum[:, None] + tie[m]
        sums[tot > tot.min(axis=0)] = np.inf
        i = sums.argmin(axis=0)
        back[m] = i
        best, best_sum = tot[i, cols], sums[i, cols]
    ends = np.flatnonzero(best == best.min())
    last = int(ends[np.argmin(best_sum[ends])])
    keys, total = backtrack(cand, back, best, last)
    return keys, (total, float(best_sum[last]))


def _passes(
    costs: SegmentObjective,
    keys: np.ndarray,
    total: Total,
    half_width: int,
    step: int,
    max_passes: int,
    pins: tuple[int, ...] = (),
    term: PairTerm | None = None,
) -> tuple[np.ndarray, Total, int]:
    """Windowed DP passes with one window shape until the objective stops falling."""
    windows = _Windows(costs, half_width, step, pins, term)
    return passes_until_no_gain(lambda keys: windowed_dp(windows, keys), keys, total, max_passes)


def refine(
    costs: SegmentObjective,
    keys: np.ndarray,
    max_passes: int = 20,
    pins: tuple[int, ...] = (),
    coarse_reach: float = COARSE_REACH,
    steps_per_gap: int = 4,
    term: PairTerm | None = None,
    fine_reach: float = 1.0,
    fine_half: int = FINE_HALF,
) -> tuple[np.ndarray, int, float]:
    """Coarse, then fine, windowed DP passes; (keys, passes, objective); ``pins`` (among ``keys``) stay;
    ``term`` adds its cost to every segment's (objectives that add by sum only). The objective
    returned is the worst segment's cost for an objective combined by max.

    Coarse: every key may move ``+-coarse_reach`` average gaps (1.5) in steps of
    ``1/steps_per_gap`` of a gap (a quarter: about 13 candidates per key), which
    lets keys migrate to where the motion needs them. Fine: ``+-fine_reach`` steps (one) in
    single frames; where a step is longer than ``fine_half`` frames (``FINE_HALF``; a few keys on
    a long take, whose windows would hold ``k W^2`` pairs of ``W`` = half a gap), ``+-`` one step in
    steps of ``step / fine_half`` first, and so on down to single frames. Each stage runs
    until no key moves; each pass is never worse than the one before.
    """
    keys = np.asarray(keys, dtype=np.intp)
    k = len(keys)
    if term is not None and costs.combine != "sum":
        raise ValueError("an extra segment cost adds only to an objective combined by sum")
    total = combined(costs, keys)
    if term is not None and k > 1:
        total = as_number(total) + float(term.cost(keys[:-1], keys[1:]).sum())
    if k < 3:
        return keys, 0, as_number(total)
    gap = max(2, math.ceil((costs.n - 1) / (k - 1)))
    step = max(1, gap // steps_per_gap)
    reach = math.ceil(coarse_reach * gap / step)
    keys, total, passes = _passes(costs, keys, total, reach, step, max_passes, pins, term)
    for half_width, finer in fine_stages(step, fine_reach, fine_half):
        keys, total, fine = _passes(costs, keys, total, half_width, finer, max_passes, pins, term)
        passes += fine
    return keys, passes, as_number(total)


def fine_stages(step: int, reach: float = 1.0, most: int = FINE_HALF) -> list[tuple[int, int]]:
    """The fine windows after coarse ones of ``step`` frames, as (half width in candidates, frames
    a candidate): ``+-reach`` steps in single frames, and where that is more than ``most``
    candidates a side, in steps of ``span / most`` first, and so on down to single frames."""
    stages = []
    while step > 1:
        span = max(1, math.ceil(reach * step))
        finer = math.ceil(span / most)
        stages.append((math.ceil(span / finer), finer))
        step = finer
    return stages


class _Table:
    """A table of segment costs, as a summed objective for the exact programme."""

    combine = "sum"
    tie_break = None

    def __init__(self, table: np.ndarray):
        self.n, self._table = table.shape[0], table

    def table(self, max_gap: int) -> np.ndarray:
        return self._table[:, :max_gap]


class Refiner:
    """near-optimal's slerp objective, and its refinement with an extra segment cost in it: how
    ``--contacts keep`` re-chooses near-optimal's keys with the slide in the objective
    (``constraints/contacts.py``). ``pins`` stay where they are.

    On a short take (the term's table within :data:`EXACT_TERM_WORK` poses and the programme
    within :data:`EXACT_TERM_ENTRIES`) the keys are the exact optimum of the objective plus the
    term at their count (``solvers/dynamic.py``) over the segments of up to
    :data:`EXACT_TERM_GAPS` average gaps and the given keys' own longer ones (so the given keys
    are in the search space: never worse than them); elsewhere the windows move them. (On the
    shared walks, the windows from the method's keys met the goal within the error allowance
    only at more keys: 883 against 850 over 21 files.)"""

    def __init__(self, motion: AnyMotion, pins: tuple[int, ...] = (), max_passes: int = 20):
        self.costs = SegmentCosts(prepared(motion)[1][0])
        self.max_passes = max_passes
        self.pins = pins
        self._tables: dict[int, np.ndarray] = {}  # the objective's table by gap bound

    def objective(self, keys: np.ndarray) -> float:
        """The proxy of ``objectives/slerp_proxy.py`` summed over the segments of ``keys``."""
        return float(self.costs.cost(keys[:-1], keys[1:]).sum()) if len(keys) > 1 else 0.0

    def refine(
        self, keys: np.ndarray, term: PairTerm, hold: tuple[int, ...] = (), exact: bool = True
    ) -> np.ndarray:
        """``keys`` moved to lower the objective plus ``term`` (on a short take the exact optimum at
        their count, every key but the pins free; else coarse, then fine windows, where the keys
        in ``hold`` stay where they are, as the pins do); ``exact=False``: the windows wherever."""
        best = self._exact(np.asarray(keys, dtype=np.intp), term) if exact else None
        if best is not None:
            return best
        return refine(
            self.costs,
            keys,
            self.max_passes,
            tuple(sorted(set(self.pins) | set(hold))),
            coarse_reach=CONTACT_REACH,
            steps_per_gap=CONTACT_STEPS,
            term=term,
            fine_half=CONTACT_FINE_HALF,
        )[0]

    def _exact(self, keys: np.ndarray, term: PairTerm) -> np.ndarray | None:
        """The exact programme's keys where the take is short enough (the class docs), else None."""
        k, n = len(keys), self.costs.n
        if k < 3:
            return None
        short = min(n - 1, math.ceil(EXACT_TERM_GAPS * (n - 1) / (k - 1)))
        gaps = np.diff(keys)
        G = max(short, int(gaps.max()))
        if k * n * G > EXACT_TERM_ENTRIES or term.table_work(short) > EXACT_TERM_WORK:
            return None
        if short not in self._tables:
            self._tables[short] = self.costs.table(short)
        table = np.full((n, G), np.inf)
        table[:, :short] = self._tables[short] + term.table(short)
        # the given keys' longer segments too: they stay in the search space
        a, b = keys[:-1][gaps > short], keys[1:][gaps > short]
        table[a, b - a - 1] = self.costs.cost(a, b) + term.cost(a, b)
        pins = tuple(p for p in self.pins if 0 < p < n - 1)
        return solve(_Table(table), k, G, pins)[0]
