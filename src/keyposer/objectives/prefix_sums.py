"""Prefix sums over frames, the building block of every segment objective's ``O(D)`` cost, with the
plain version the fast one must agree with (``tests/test_kernels.py``)."""

from __future__ import annotations

import math

import numpy as np


def prefix_sums_reference(a: np.ndarray) -> np.ndarray:
    """Sums over the first axis with a leading zero row: ``p[e] - p[s]`` sums rows ``s..e-1``."""
    a = np.asarray(a, dtype=np.float64)
    out = np.zeros((len(a) + 1,) + a.shape[1:])
    np.cumsum(a, axis=0, out=out[1:])
    return out


def prefix_sums(a: np.ndarray) -> np.ndarray:
    """:func:`prefix_sums_reference`, computed by blocks on wide arrays.

    numpy's ``cumsum`` along the first axis adds one element at a time; for a
    wide array it is faster to scan blocks of ``sqrt(N)`` rows side by side
    (each step one vectorised row addition), then add each block's offset.
    """
    a = np.asarray(a, dtype=np.float64)
    n = len(a)
    width = a[0].size if n else 0
    if a.ndim == 1 or n < 1024 or width < 8:
        return prefix_sums_reference(a)
    out = np.empty((n + 1,) + a.shape[1:])
    out[0] = 0.0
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
