"""The figures an error budget bounds, kept segment by segment so that a search over key sets
plays each slerp segment once.

Under slerp (and the linear playback of markers) the rebuilt frame ``t`` with
``k_s <= t < k_{s+1}`` depends on the two keys ``k_s, k_{s+1}`` alone
(``playback.py``). Its figures do too: the frame's mean point error ``e_t``,
its worst point ``j_t``, its worst joint rotation ``g_t`` and the rebuilt
contact points ``r_t`` (what a ``slide`` budget measures). Call the frames a pair
plays its *piece*: ``[k_s, k_{s+1})``, the first piece also holding the frames
before the first key and the last one every frame from its first key on. Then
for a key set ``K``

    mean(K)  = nanmean_t e_t,      joint(K) = max_t j_t,      angle(K) = max_t g_t,
    slide(K) = the worst contact's travel of r (``contacts.slide_travel_max``),

where each frame's figures come from its own piece. :class:`SegmentFigures`
remembers every piece it has played, so the next key set of a budget search
(a count tried after another, a key added where the worst figure peaks) plays
only the pieces it has not seen: adding one key plays one piece's frames, not
the motion's. The figures are then reduced over whole-motion curves as
:meth:`Evaluator.bounded_at` reduces them, so they are the same numbers to the
last bit (``tests/test_budget_figures.py``).

Hermite playback has no such form (a segment's curve depends on the tangents
it shares with its neighbours, fitted to the whole key set): there each key
set is played whole, as before.
"""

from __future__ import annotations

import numpy as np

from ..contacts import slide_travel_max
from ..metrics import Evaluator, budget_figures
from ..playback import PlayedPairs, batches, check_keyframes, slerp_pairs

FRAMES_PER_BATCH = 100_000  # frames of new pieces played at once (memory: a few arrays of poses)

Piece = tuple[int, int, int, int]  # (first frame, end frame, key a, key b): frames first..end-1 from a, b


class SegmentFigures:
    """:meth:`Evaluator.bounded_at` for many key sets of one motion, each slerp piece played once."""

    def __init__(self, evaluator: Evaluator, kinds: tuple[str, ...], interpolation: str = "slerp"):
        self.evaluator, self.kinds, self.interpolation = evaluator, kinds, interpolation
        self.n = evaluator.motion.n_frames
        self._slide_points = list(evaluator.contacts.point_index) if "slide" in kinds else []
        self._pieces: dict[Piece, tuple[np.ndarray, ...]] = {}  # every piece played, its frames' figures
        # the whole-motion curves of the last key set, and its pieces
        self._curves: list[np.ndarray] | None = None
        self._current: set[Piece] = set()
        self.frames_played = 0  # frames of pieces played so far (what the cache saved shows in it)

    def bounded_at(
        self, keyframes: np.ndarray | list[int]
    ) -> tuple[tuple[float, ...], tuple[int | None, ...]]:
        """The figures of ``keyframes`` and the frame where each peaks (``Evaluator.bounded_at``)."""
        keys = check_keyframes(keyframes, self.n)
        if self.interpolation != "slerp" or len(keys) < 2:
            return self.evaluator.bounded_at(keys, self.kinds, self.interpolation)
        return self._reduce(self.curves_at(keys))

    def curves_at(self, keyframes: np.ndarray | list[int]) -> list[np.ndarray]:
        """The whole-motion curves of ``keyframes`` (slerp, at least two keys): each kind's per frame
        (``Evaluator.budget_curves``), then, with ``slide``, the rebuilt contact points ``(N, C, 3)``.
        The arrays are reused by the next call: copy what must outlive it."""
        keys = check_keyframes(keyframes, self.n)
        pieces = _pieces(keys, self.n)
        self._play([p for p in dict.fromkeys(pieces) if p not in self._pieces])
        if self._curves is None:
            changed = pieces
            self._curves = [np.empty((self.n, *part.shape[1:])) for part in self._pieces[pieces[0]]]
        else:  # only the pieces the last key set did not have (a key added: the two it made)
            changed = list(set(pieces) - self._current)
        for piece in changed:
            first, end = piece[0], piece[1]
            for curve, part in zip(self._curves, self._pieces[piece], strict=True):
                curve[first:end] = part
        self._current = set(pieces)
        return self._curves

    @property
    def pieces_independent(self) -> bool:
        """Whether each piece's figures are its own: worst points and angles played by slerp (a
        mean and a slide are figures of the whole motion, a hermite curve's of all its keys)."""
        return self.interpolation == "slerp" and set(self.kinds) <= {"joint", "angle"}

    def keys_within(self, keyframes: np.ndarray, bounds: np.ndarray, most: int) -> np.ndarray | None:
        """``keyframes`` with keys added until every figure is within its bound (``bounds``, in
        ``kinds``' order): in every round, each piece over a bound gets a key at the frame where
        its figure furthest over its bound peaks; None once more than ``most`` keys would be needed.

        Needs :attr:`pieces_independent`: then what a key does in one piece changes no other, so
        for one kind these are the keys that adding one key at a time at the motion's worst frame
        gives, in a few batched playbacks instead of one playback a key."""
        if not self.pieces_independent:
            raise ValueError("keys are added piece by piece only where the pieces are independent")
        keys = check_keyframes(keyframes, self.n)
        bounds = np.asarray(bounds, dtype=float)
        while True:
            pieces = _pieces(keys, self.n) if len(keys) >= 2 else []
            self._play([p for p in dict.fromkeys(pieces) if p not in self._pieces])
            new = []
            for piece in pieces:
                ratio = np.max(np.stack(self._pieces[piece], axis=1) / bounds, axis=1)
                worst = int(np.argmax(ratio))
                if ratio[worst] > 1.0:
                    new.append(piece[0] + worst)
            if not new:
                return keys
            if len(keys) + len(new) > most or np.isin(new, keys).any():
                return None
            keys = np.union1d(keys, new)

    def _play(self, pieces: list[Piece]) -> None:
        """Plays the new ``pieces``, about :data:`FRAMES_PER_BATCH` frames at a time."""
        if not pieces:
            return
        first, end, a, b = (np.array(c, dtype=np.intp) for c in zip(*pieces, strict=True))
        for part in batches(end - first, FRAMES_PER_BATCH):
            self._play_batch(
                pieces[part], slerp_pairs(self.evaluator.motion, a[part], b[part], first[part], end[part])
            )

    def _play_batch(self, pieces: list[Piece], played: PlayedPairs) -> None:
        ev = self.evaluator
        rec_points = played.motion.points()
        dist = np.linalg.norm(rec_points - ev.points[played.frame], axis=-1)
        curves = ev.budget_curves(dist, played.frame, played.motion, self.kinds)
        if self._slide_points:
            curves.append(rec_points[:, self._slide_points])
        cuts = played.starts[1:]
        for piece, *split in zip(pieces, *(np.split(c, cuts) for c in curves), strict=True):
            self._pieces[piece] = tuple(split)
        self.frames_played += len(played.frame)

    def _reduce(self, curves: list[np.ndarray]) -> tuple[tuple[float, ...], tuple[int | None, ...]]:
        """The figures from whole-motion curves, as :meth:`Evaluator.bounded_at` reduces them."""

        def slide() -> float:  # the rebuilt contact points, placed where slide_travel_max reads them
            points = np.zeros((self.n, self.evaluator.points.shape[1], 3))
            points[:, self._slide_points] = curves[-1]
            return slide_travel_max(self.evaluator.contacts, points)

        return budget_figures(self.kinds, curves, slide)


def _pieces(keys: np.ndarray, n: int) -> list[Piece]:
    """The pieces of ``keys`` (sorted, unique, at least two), in frame order (the module docs)."""
    a, b = keys[:-1], keys[1:]
    first = a.copy()
    first[0] = 0
    end = b.copy()
    end[-1] = n
    return list(zip(first.tolist(), end.tolist(), a.tolist(), b.tolist(), strict=True))
