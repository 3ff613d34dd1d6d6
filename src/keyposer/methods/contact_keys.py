"""``--contacts keep``: more keys where planted feet slide, until they slide no more than the original.

Interpolating joint rotations between keys (slerp or Hermite) moves a planted
foot: the foot is at the end of a chain of rotations, and a straight path in
rotation space is a curved path for the foot. No choice of the same number of
keys removes that (``make bench``, "Foot contacts", measures it). So this
constraint adds keys: starting from the method's own keys, each round plays the
keys back, finds in every contact whose planted frames move faster than the
original's by the largest margin

    e(t) = max_p ( |h(dr_p/dt)| - |h(dx_p/dt)| )   over the contact's planted frames,

and adds a key at the frame of the largest ``e``, in every offending contact at
once; it stops when the 95th percentile of the reconstruction's planted speed is
at most :data:`SLIDE_RATIO` times the original's own (the contacts of
``contacts.py``), or when every frame is a key.
"""

from __future__ import annotations

import numpy as np

from ..contacts import Contacts
from ..motion import AnyMotion

SLIDE_RATIO = 1.5  # the reconstruction's planted-foot speed (p95) may be this much above the original's


def keep_contacts(
    motion: AnyMotion,
    keyframes: np.ndarray,
    contacts: Contacts,
    original_points: np.ndarray,
    interpolation: str,
) -> tuple[np.ndarray, int]:
    """``keyframes`` with keys added until planted feet slide as little as the module docs say;
    returns the keys and how many were added."""
    from ..reconstruct import reconstruct

    keys = np.unique(np.asarray(keyframes, dtype=np.intp))
    planted = contacts.planted
    if not planted.any():
        return keys, 0
    own = contacts.speeds(original_points)
    limit = SLIDE_RATIO * np.percentile(own[planted], 95)
    added = 0
    while len(keys) < motion.n_frames:
        speed = contacts.speeds(reconstruct(motion, keys, interpolation).points())
        if np.percentile(speed[planted], 95) <= limit:
            break
        excess = np.where(planted, speed - own, -np.inf).max(axis=1)  # (N,) worst contact point per frame
        is_key = np.zeros(motion.n_frames, dtype=bool)
        is_key[keys] = True
        new: set[int] = set()
        for c, intervals in enumerate(contacts.intervals):
            for a, b in intervals:
                if not planted[a : b + 1, c].any():
                    continue
                t = a + int(np.argmax(excess[a : b + 1]))
                if not (np.isfinite(excess[t]) and excess[t] > 0):
                    continue
                # a key's own speed comes from its neighbours (central differences): key those
                new.update(f for f in ((t,) if not is_key[t] else (t - 1, t + 1)) if 0 <= f < motion.n_frames)
        new -= set(keys.tolist())
        if not new:  # nothing left to gain where the feet are planted
            break
        keys = np.union1d(keys, sorted(new))
        added += len(new)
    return keys, added
