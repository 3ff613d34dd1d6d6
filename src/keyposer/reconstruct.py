"""Rebuild the full motion from its key-frames, as a playback model plays them.

``slerp`` (the default): a skeleton's joint rotations are slerped between the
enclosing key-frames and the root translation (and any animated joint
offsets) is interpolated linearly; markers are interpolated linearly.
``hermite``: every channel follows a cubic Hermite curve with fitted tangents
(``hermite.py``). Frames before the first or after the last key-frame hold
that key-frame. One vectorised pass over all frames and points.
"""

from __future__ import annotations

from dataclasses import replace
from typing import overload

import numpy as np

from .motion import AnyMotion, MarkerMotion, Motion
from .rotations import slerp, slerp_between_keys


def check_keyframes(keyframes: np.ndarray | list[int], n_frames: int) -> np.ndarray:
    """Sorted, unique, in-range key-frame indices (raises ValueError otherwise)."""
    keys = np.asarray(keyframes, dtype=np.intp).reshape(-1)
    if keys.size == 0:
        raise ValueError("no key-frames given")
    if keys.min() < 0 or keys.max() >= n_frames:
        raise ValueError(f"key-frames must lie in 0..{n_frames - 1}")
    if np.any(np.diff(keys) <= 0):
        raise ValueError("key-frames must be sorted and unique")
    return keys


def interpolation_weights(keys: np.ndarray, n_frames: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For every frame: the key before, the key after, and the fraction between them."""
    t = np.arange(n_frames)
    seg = np.clip(np.searchsorted(keys, t, side="right") - 1, 0, max(len(keys) - 2, 0))
    a = keys[seg]
    b = keys[np.minimum(seg + 1, len(keys) - 1)]
    span = np.where(b > a, b - a, 1)
    frac = np.clip((t - a) / span, 0.0, 1.0)  # holds outside the first/last key
    before_first = t < keys[0]
    b = np.where(before_first, a, b)
    return a, b, frac


INTERPOLATIONS = ("slerp", "hermite")


@overload
def reconstruct(
    motion: Motion,
    keyframes: np.ndarray | list[int],
    interpolation: str = ...,
    tangents: np.ndarray | None = ...,
) -> Motion: ...
@overload
def reconstruct(
    motion: MarkerMotion,
    keyframes: np.ndarray | list[int],
    interpolation: str = ...,
    tangents: np.ndarray | None = ...,
) -> MarkerMotion: ...


def reconstruct(
    motion: AnyMotion,
    keyframes: np.ndarray | list[int],
    interpolation: str = "slerp",
    tangents: np.ndarray | None = None,
) -> AnyMotion:
    """The full-length motion rebuilt from ``keyframes`` alone, played by ``interpolation``
    (``hermite``: with ``tangents`` from a key file, else fitted to ``motion``)."""
    keys = check_keyframes(keyframes, motion.n_frames)
    if interpolation == "hermite":
        from .hermite import reconstruct_hermite

        return reconstruct_hermite(motion, keys, tangents)
    if interpolation != "slerp":
        raise ValueError(f"unknown interpolation {interpolation!r}; choose from {', '.join(INTERPOLATIONS)}")
    a, b, frac = interpolation_weights(keys, motion.n_frames)
    if isinstance(motion, MarkerMotion):
        w3 = frac[:, None, None]
        return motion.with_positions((1 - w3) * motion.positions[a] + w3 * motion.positions[b])
    segment = np.clip(
        np.searchsorted(keys, np.arange(motion.n_frames), side="right") - 1, 0, max(len(keys) - 2, 0)
    )
    rot = slerp_between_keys(motion.rotations[keys], segment, frac)
    w = frac[:, None]
    root = (1 - w) * motion.root_translation[a] + w * motion.root_translation[b]
    trans = None
    if motion.translations is not None:
        trans = (1 - w[..., None]) * motion.translations[a] + w[..., None] * motion.translations[b]
    return motion.with_frames(rot, root, trans)


def double_rate(motion: AnyMotion) -> AnyMotion:
    """The same motion at twice the frame rate: slerp (and linear) midpoints between frames.

    Used to check that a method's choices do not depend on the frame rate.
    """
    n = motion.n_frames
    if isinstance(motion, MarkerMotion):
        pos = np.empty((2 * n - 1, motion.n_markers, 3))
        pos[0::2] = motion.positions
        pos[1::2] = 0.5 * (motion.positions[:-1] + motion.positions[1:])
        mask = None if motion.point_mask is None else np.repeat(motion.point_mask, 2, axis=0)[: 2 * n - 1]
        fast_markers = replace(motion, positions=pos, point_mask=mask, fps=2 * motion.fps)
        return fast_markers
    rot = np.empty((2 * n - 1, motion.n_joints, 4))
    rot[0::2] = motion.rotations
    rot[1::2] = slerp(motion.rotations[:-1], motion.rotations[1:], np.full((n - 1, motion.n_joints), 0.5))
    root = np.empty((2 * n - 1, 3))
    root[0::2] = motion.root_translation
    root[1::2] = 0.5 * (motion.root_translation[:-1] + motion.root_translation[1:])
    trans = None
    if motion.translations is not None:
        trans = np.empty((2 * n - 1, motion.n_joints, 3))
        trans[0::2] = motion.translations
        trans[1::2] = 0.5 * (motion.translations[:-1] + motion.translations[1:])
    fast = motion.with_frames(rot, root, trans)
    fast.fps = 2 * motion.fps
    return fast
