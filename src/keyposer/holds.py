"""Holds: stretches where the whole body stands still, which ``--holds keep`` pins at both ends.

With ``s(t)`` the mean speed of the error points at frame ``t`` (central
differences, file units per second) and ``H`` the body height, a hold is a run of
at least :data:`MIN_SECONDS` where ``s(t) <=`` :data:`STILL_SPEED` ``* H`` per
second. Between its two end keys a still pose plays back still under either
interpolation, so a key at each end is what keeps it still (a key-frame method
on its own may put one key in the middle, and the pose then drifts into and out
of it).
"""

from __future__ import annotations

import numpy as np

from .motion import AnyMotion

STILL_SPEED = 0.03  # body heights per second: about 5 cm/s for an adult
MIN_SECONDS = 0.3


def find_holds(motion: AnyMotion, points: np.ndarray | None = None) -> list[tuple[int, int]]:
    """The holds of ``motion``: (first frame, last frame) of each still stretch."""
    n, height = motion.n_frames, motion.height()
    if n < 3 or not height > 0:
        return []
    pts = motion.points() if points is None else points
    speed = np.linalg.norm(np.gradient(pts, axis=0), axis=-1).mean(axis=1) * motion.fps
    still = np.concatenate([[0], (speed <= STILL_SPEED * height).astype(np.int8), [0]])
    edges = np.flatnonzero(np.diff(still))
    shortest = max(2, int(np.ceil(MIN_SECONDS * motion.fps)))
    return [(int(a), int(b) - 1) for a, b in zip(edges[::2], edges[1::2], strict=True) if b - a >= shortest]
