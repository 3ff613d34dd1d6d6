"""The one interface every key-frame method has.

A method is a function ``select(motion, count, **options) -> Selection``:
``count`` is the number of key-frames wanted (``None``: the method chooses,
for the methods that can), options are method-specific keywords. It returns
sorted, unique frame indices and a dict of diagnostics (JSON-serialisable).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..motion import Motion


@dataclass
class Selection:
    keyframes: np.ndarray
    diagnostics: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.keyframes = np.unique(np.asarray(self.keyframes, dtype=np.intp))


class Method(Protocol):
    def __call__(self, motion: Motion, count: int | None, **options: Any) -> Selection: ...


def need_count(name: str, count: int | None) -> int:
    if count is None:
        raise ValueError(f"method {name!r} needs a key count: give --count, --ratio or --max-error")
    return count


def with_ends(keys: np.ndarray, n_frames: int) -> np.ndarray:
    return np.unique(np.concatenate([np.asarray(keys, dtype=np.intp), [0, n_frames - 1]]))


def prefix_sums(a: np.ndarray) -> np.ndarray:
    """Sums over the first axis with a leading zero row: ``p[e] - p[s]`` sums rows ``s..e-1``.

    numpy's ``cumsum`` along the first axis adds one element at a time (about
    3 ns each); for a wide array it is faster to scan blocks of ``sqrt(N)``
    rows side by side, each step one vectorised row addition, then add each
    block's offset: about 1.8x faster on 5,000 x 124.
    """
    a = np.asarray(a, dtype=np.float64)
    n = len(a)
    out = np.empty((n + 1,) + a.shape[1:])
    out[0] = 0.0
    width = a[0].size if n else 0
    if a.ndim == 1 or n < 1024 or width < 8:
        np.cumsum(a, axis=0, out=out[1:])
        return out
    flat, dst = a.reshape(n, width), out.reshape(n + 1, width)
    size = math.isqrt(n)  # rows per block
    blocks = n // size
    body = dst[1 : 1 + blocks * size].reshape(blocks, size, width)
    src = flat[: blocks * size].reshape(blocks, size, width)
    body[:, 0] = src[:, 0]
    for j in range(1, size):  # every block at once, one row at a time
        np.add(body[:, j - 1], src[:, j], out=body[:, j])
    offsets = np.cumsum(body[:, -1], axis=0)  # the sum of each block and those before it
    body[1:] += offsets[:-1, None, :]
    tail = blocks * size
    if tail < n:
        np.cumsum(flat[tail:], axis=0, out=dst[1 + tail :])
        dst[1 + tail :] += dst[tail]
    return out
