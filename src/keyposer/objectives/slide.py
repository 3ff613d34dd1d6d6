"""How much planted feet slide between two slerp keys: a segment cost for ``--contacts keep``.

Between key-frames ``a < b`` the slerp reconstruction ``r(t)``, ``a <= t <= b``,
depends on those two keys alone (``playback.py``), and so does the
horizontal speed of each contact point ``c`` along it,

    v_c(t) = |h(r_c(t + 1) - r_c(t - 1))| fps / 2        for a < t < b,

with one-sided differences at ``t = a`` and ``t = b`` (``h`` drops the up
axis). The cost of the segment is the number of planted samples (``Contacts.planted``:
contact frames where the original point stands still) that move faster than a
limit ``s``,

    slide(a, b) = sum_{t=a..b} w_t sum_c planted[t, c] [v_c(t) > s],   w_a = w_b = 1/2, else 1,

each key's own sample shared between its two segments (the one-sided
difference stands in for the central one across the key). Summed over the
segments of a key set it counts the planted samples over the limit, so "the
95th percentile of the planted speed is at most ``s``" is "the sum is at most
5% of the planted samples". Segments that hold no planted sample cost 0 and
are never played; the others are played once each (FK of the contact points'
points only) and remembered, so a search that revisits a pair pays nothing.

Only slerp has this form: a Hermite segment's curve also depends on the
tangents it shares with its neighbours.
"""

from __future__ import annotations

import numpy as np

from ..contacts import Contacts
from ..motion import AnyMotion
from ..playback import batches, slerp_pairs

# frames played at once (memory: a few arrays of this many poses; 100,000 was slower, and peaked
# at 2.6x the plain selection's memory on a 21,816-frame take against 1.8x)
FRAMES_PER_BATCH = 25_000


class SlideCosts:
    """:func:`cost` of segments for one motion, its contacts and speed limits (file units per
    second): one limit for all planted samples, or several, each with its own planted samples
    (``limits``: pairs of an ``(N, C)`` mask and its limit; a sample counts once for each limit
    of a mask it is in that it moves faster than)."""

    def __init__(self, motion: AnyMotion, contacts: Contacts, limit: float | list[tuple[np.ndarray, float]]):
        self.motion = motion
        # played at the contact points alone (a foot needs its leg, not its hands)
        self.played = motion.only_points(list(contacts.point_index))
        self.contacts = contacts
        masks = [(contacts.planted, float(limit))] if isinstance(limit, (int, float)) else limit
        self.limits = [(np.asarray(m, dtype=np.float64), float(v)) for m, v in masks]
        self.planted = np.maximum.reduce([m for m, _ in self.limits])  # any limit's sample
        self._planted_before = np.concatenate([[0.0], np.cumsum(self.planted.sum(axis=1))])
        self._known: dict[int, np.ndarray] = {}  # segment length -> cost by first frame (NaN: not yet)

    @property
    def samples(self) -> int:
        """The planted samples of every limit, the total that the 5% is of."""
        return int(sum(m.sum() for m, _ in self.limits))

    def cost(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray:
        """``slide(a[i], b[i])`` for each pair (``a < b``), broadcasting."""
        a, b = np.broadcast_arrays(np.asarray(a, dtype=np.intp), np.asarray(b, dtype=np.intp))
        shape = a.shape
        a, b = a.ravel(), b.ravel()
        out = self._remembered(a, b)
        todo = np.isnan(out)
        if todo.any():  # play each new pair once, remember it, read again
            pairs = np.unique(np.stack([a[todo], b[todo]], axis=1), axis=0)
            values = self._compute(pairs[:, 0], pairs[:, 1])
            gaps = pairs[:, 1] - pairs[:, 0]
            for gap in np.unique(gaps):
                self._known[int(gap)][pairs[gaps == gap, 0]] = values[gaps == gap]
            out[todo] = self._remembered(a[todo], b[todo])
        return out.reshape(shape)

    def table(self, max_gap: int) -> np.ndarray:
        """``t[a, L-1] = slide(a, a + L)`` for ``L = 1..max_gap``; ``inf`` past the end (every
        pair played once, as :meth:`cost` plays it, and remembered)."""
        n, G = self.motion.n_frames, int(max_gap)
        out = np.full((n, G), np.inf)
        a = np.repeat(np.arange(n), G)
        b = a + np.tile(np.arange(1, G + 1), n)
        inside = b < n
        out.reshape(-1)[inside] = self.cost(a[inside], b[inside])
        return out

    def table_work(self, max_gap: int) -> float:
        """The poses :meth:`table` plays: each segment with a planted sample inside, its frames."""
        n, G = self.motion.n_frames, int(max_gap)
        lengths = np.arange(1, G + 1)
        a = np.arange(n)[:, None]
        b = np.minimum(a + lengths[None, :], n - 1)
        busy = (self._planted_before[b + 1] - self._planted_before[a] > 0) & (a + lengths[None, :] < n)
        return float((busy * (lengths + 1)[None, :]).sum())

    def _remembered(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The costs known so far of the pairs (NaN where not yet played)."""
        out = np.empty(len(a))
        gaps = b - a
        for gap in np.unique(gaps):
            at = gaps == gap
            if int(gap) not in self._known:
                self._known[int(gap)] = np.full(self.motion.n_frames, np.nan)
            out[at] = self._known[int(gap)][a[at]]
        return out

    def _compute(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        values = np.zeros(len(a))
        busy = self._planted_before[b + 1] - self._planted_before[a] > 0  # planted samples inside
        rows = np.flatnonzero(busy)
        for part in batches(b[rows] - a[rows] + 1, FRAMES_PER_BATCH):
            values[rows[part]] = self._over_limit(a[rows[part]], b[rows[part]])
        return values

    def _over_limit(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The planted samples over the limit, weighted as the module docs say, for each segment."""
        played = slerp_pairs(self.played, a, b, a, b + 1)  # the contact points alone, frames a..b
        starts, frame = played.starts, played.frame
        flat = np.delete(played.motion.points(), self.contacts.up_axis, axis=-1)
        ends = starts + (b - a)
        diff = np.empty_like(flat)
        diff[1:-1] = 0.5 * (flat[2:] - flat[:-2])
        diff[starts] = flat[starts + 1] - flat[starts]
        diff[ends] = flat[ends] - flat[ends - 1]
        speed = np.linalg.norm(diff, axis=-1) * self.contacts.fps
        weight = np.ones(len(frame))
        weight[starts] = weight[ends] = 0.5
        over = sum(((speed > limit) * mask[frame]).sum(axis=1) for mask, limit in self.limits) * weight
        return np.bincount(played.pair, over, minlength=len(a))
