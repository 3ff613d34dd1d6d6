"""Evenly spaced key-frames, the first and last frame included."""

from __future__ import annotations

import numpy as np

from ..motion import Motion
from .base import Selection, need_count


def select(motion: Motion, count: int | None, **options: object) -> Selection:
    k = need_count("uniform", count)
    n = motion.n_frames
    keys = np.round(np.linspace(0, n - 1, k)).astype(np.intp) if k > 1 else np.array([0])
    return Selection(keys, {"spacing_frames": (n - 1) / max(k - 1, 1)})
