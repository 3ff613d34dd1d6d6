"""The threshold walk: min-max keys by bisection on the worst segment (a max objective's seed).

For a bound ``e`` the walk puts every key as far from the one before as a segment of cost at
most ``e`` reaches, never past a pin::

    k_0 = 0,    k_{j+1} = max { b : k_j < b <= next pin after k_j, cost(k_j, b) <= e }

(a segment between neighbouring frames costs nothing, so the walk always moves on). The segments
from a key are costed ``G`` frames ahead first, and twice as far each time the furthest of them
within ``e`` is in the second half of those costed (a motion at rest holds segments of many
average gaps), up to ``REACH x G``, ``LONGEST`` frames and the objective's ``widest`` (a reach
holds ``L^2`` numbers: with a few keys on a long take the walk finds none and the windows start
from the seed). The walk takes ``m(e)`` keys; the least ``e`` with
``m(e) <= k`` is found by bisection, from the worst segment of keys known to be ``k`` down to
``TOLERANCE`` of it: a quarter of the bound first, then the geometric mean of the bracket (the
walks of high bounds are the slow ones, their segments the longest; the walk at the start's own
bound is not taken).

Where no segment costs more than a longer one containing it (``cost(a', b') <= cost(a, b)`` for
``a <= a' < b' <= b``), and the segments are costed as far as they reach, the walk's keys are an
exact min-max optimum: by induction its ``j``-th key is at or after that of any selection of worst
segment at most ``e``, since from there a shorter segment reaches that selection's next key (the
argument of Imai and Iri's polygonal approximation). The worst-frame objective's segments are
close to that rule, not bound by it, so the walk lands near the optimum from anywhere in the
motion, where the windowed solver (``windows.py``) moves keys by at most one and a half gaps from
where they are; its passes then finish the walk's keys (and place those away from the worst
segment by the objective's tie-break, which the walk ignores).

Needs of the objective: ``combine == "max"`` and ``reach(a, L, known)``, the costs of the segments
``(a, a + 1), ..., (a, a + L)`` at once (``known``: those of the first ones, from a shorter reach of
``a``, which it need not cost again). ``O(L^2)`` a start frame for its longest segment ``L``,
each kept between walks; about a dozen walks, each stopped once it needs more than ``k`` keys.
"""

from __future__ import annotations

from typing import Protocol, runtime_checkable

import numpy as np

TOLERANCE = 2e-3  # of the bound: where the bisection stops (the windowed passes go on from there)
REACH = 8  # the longest segment the walk costs, in G (near-optimal's G, 2 average gaps: 16)
LONGEST = 1024  # and in frames: a reach costs O(L^2) time and memory (1024: 8 s at 120 Hz)


@runtime_checkable
class Reaching(Protocol):
    """What the walk reads of an objective (``objectives/worst.py`` has it)."""

    @property
    def n(self) -> int: ...

    @property
    def widest(self) -> int: ...  # the longest segment it costs from what it keeps

    def reach(self, a: int, length: int, known: np.ndarray | None = None) -> np.ndarray: ...


def walk_keys(
    costs: Reaching, k: int, bound: float, gap: int, pins: tuple[int, ...] = ()
) -> np.ndarray | None:
    """At most ``k`` keys (sorted, with the ends and ``pins``) whose worst segment is as low as the
    bisection finds below ``bound`` (the worst segment of some ``k`` keys holding the pins); ``None``
    where no walk below it needs at most ``k`` keys. ``gap``: how far ahead the segments from a key
    are costed first (``G``)."""
    n = costs.n
    stops = np.unique(np.concatenate([np.asarray(pins, dtype=np.intp), [n - 1]]))
    reached: dict[int, np.ndarray] = {}  # the costs of the segments from a frame, as far as costed

    def ahead(a: int, e: float) -> np.ndarray:
        found = reached.get(a)
        room = int(stops[np.searchsorted(stops, a, side="right")]) - a  # to the next pin or the end
        room = min(room, REACH * gap, LONGEST, costs.widest)
        while found is None or (len(found) < room and _furthest(found, e) >= len(found) // 2):
            found = costs.reach(a, min(room, gap if found is None else 2 * len(found)), found)
        reached[a] = found
        return found

    def walk(e: float) -> np.ndarray | None:
        keys, a = [0], 0
        while a < n - 1:
            a += 1 + _furthest(ahead(a, e), e)
            keys.append(a)
            if len(keys) > k:
                return None
        return np.array(keys, dtype=np.intp)

    best = None
    lo, hi = 0.0, bound
    while hi - lo > TOLERANCE * hi:
        # low bounds first: their walks stop within k keys, and their segments are the shortest
        mid = float(np.sqrt(lo * hi)) if lo > 0 else hi / 4
        found = walk(mid)
        if found is None:
            lo = mid
        else:
            hi, best = mid, found
    return best


def _furthest(costs: np.ndarray, e: float) -> int:
    """The index of the last segment of ``costs`` within ``e`` (the first, between neighbours, is)."""
    return int(np.flatnonzero(costs <= e)[-1])
