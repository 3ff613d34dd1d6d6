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
tangents it shares with its neighbours. :class:`HermiteSlideCosts` stands in for
it with each segment's own best tangents (a cost of its two keys again).
"""

from __future__ import annotations

from functools import cached_property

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

    def _play(self, a: np.ndarray, b: np.ndarray) -> tuple[AnyMotion, np.ndarray, np.ndarray, np.ndarray]:
        """Frames ``a[i]..b[i]`` of each segment as slerp plays them at the contact points: the
        played frames one pair after another, each one's pair, its frame, and where each pair starts."""
        played = slerp_pairs(self.played, a, b, a, b + 1)
        return played.motion, played.pair, played.frame, played.starts

    def _over_limit(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The planted samples over the limit, weighted as the module docs say, for each segment."""
        motion, pair, frame, starts = self._play(a, b)  # the contact points alone, frames a..b
        flat = np.delete(motion.points(), self.contacts.up_axis, axis=-1)
        ends = starts + (b - a)
        diff = np.empty_like(flat)
        diff[1:-1] = 0.5 * (flat[2:] - flat[:-2])
        diff[starts] = flat[starts + 1] - flat[starts]
        diff[ends] = flat[ends] - flat[ends - 1]
        speed = np.linalg.norm(diff, axis=-1) * self.contacts.fps
        weight = np.ones(len(frame))
        weight[starts] = weight[ends] = 0.5
        over = sum(((speed > limit) * mask[frame]).sum(axis=1) for mask, limit in self.limits) * weight
        return np.bincount(pair, over, minlength=len(a))


class HermiteSlideCosts(SlideCosts):
    """:class:`SlideCosts` of segments played as cubic Hermite curves whose two end tangents are
    fitted to the segment's own frames (least squares in the player's channels, ``hermite.py``):
    the played curve shares each key's tangent with the next segment, so this stands in for its
    slide with a cost of the segment's two keys alone (under ``--contacts keep`` with hermite,
    ``constraints/contacts.py``, it moves the keys of one of the starts keys are added to).

    With ``s_u = (u - a) / (b - a)``, a channel's ``y``, ``r_u = y_u - h00(s_u) y_a - h01(s_u) y_b``
    over the frames strictly between and the 2 x 2 Gram matrix ``G`` of ``(h10, h11)`` there, the
    tangents (in units of the segment) are ``[m_a, m_b] = G^-1 [sum h10 r_u, sum h11 r_u]``, and
    the segment plays ``h00 y_a + h01 y_b + h10 m_a + h11 m_b`` (quaternions renormalised)."""

    RIDGE = 1e-12  # relative: keeps G invertible where one frame lies between (two tangents, one frame)

    @cached_property
    def _channels(self) -> np.ndarray:
        """``(N, C)`` the player's channels of the contact points' chain."""
        from ..hermite import channels  # (scipy's linear algebra: imported where used)

        return channels(self.played)

    def _play(self, a: np.ndarray, b: np.ndarray) -> tuple[AnyMotion, np.ndarray, np.ndarray, np.ndarray]:
        from ..hermite import hermite_basis, with_channels

        span = b - a
        pair = np.repeat(np.arange(len(a)), span + 1)
        starts = np.concatenate([[0], np.cumsum(span + 1)[:-1]]).astype(np.intp)
        step = np.arange(len(pair)) - starts[pair]
        frame = a[pair] + step
        h00, h10, h01, h11 = hermite_basis(step / span[pair])
        y = self._channels
        ends = h00[:, None] * y[a][pair] + h01[:, None] * y[b][pair]
        r = y[frame] - ends
        inside = ((step > 0) & (step < span[pair])).astype(np.float64)  # the ends fit themselves
        g11 = np.add.reduceat(inside * h10 * h10, starts)
        g12 = np.add.reduceat(inside * h10 * h11, starts)
        g22 = np.add.reduceat(inside * h11 * h11, starts)
        ridge = self.RIDGE * (g11 + g22)
        g11, g22 = g11 + ridge, g22 + ridge
        r1 = np.add.reduceat((inside * h10)[:, None] * r, starts, axis=0)
        r2 = np.add.reduceat((inside * h11)[:, None] * r, starts, axis=0)
        det = (g11 * g22 - g12 * g12)[:, None]
        det = np.where(det > 0, det, np.inf)  # no frame between: no tangent needed (0)
        m_a = (g22[:, None] * r1 - g12[:, None] * r2) / det
        m_b = (g11[:, None] * r2 - g12[:, None] * r1) / det
        values = ends + h10[:, None] * m_a[pair] + h11[:, None] * m_b[pair]
        return with_channels(self.played, values), pair, frame, starts
