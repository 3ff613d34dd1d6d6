"""Rebuild the full motion from its key-frames, as a playback model plays them.

``slerp`` (the default): a skeleton's joint rotations are slerped between the
enclosing key-frames and the root translation (and any animated joint
offsets) is interpolated linearly; markers are interpolated linearly.
``hermite``: every channel follows a cubic Hermite curve with fitted tangents
(``hermite.py``). Frames before the first or after the last key-frame hold
that key-frame. One vectorised pass over all frames and points.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import overload

import numpy as np

from .choices import INTERPOLATIONS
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


def interpolation_weights(keys: np.ndarray, n_frames: int) -> tuple[np.ndarray, np.ndarray]:
    """For every frame: its segment ``s`` (it lies between ``keys[s]`` and ``keys[s + 1]``) and
    the fraction of the way; frames before the first key or after the last hold it (0 or 1)."""
    t = np.arange(n_frames)
    seg = np.clip(np.searchsorted(keys, t, side="right") - 1, 0, max(len(keys) - 2, 0))
    a = keys[seg]
    b = keys[np.minimum(seg + 1, len(keys) - 1)]
    span = np.where(b > a, b - a, 1)
    return seg, np.clip((t - a) / span, 0.0, 1.0)


@overload
def reconstruct(
    motion: Motion,
    keyframes: np.ndarray | list[int],
    interpolation: str = ...,
    tangents: np.ndarray | None = ...,
    *,
    aligned: bool = ...,
) -> Motion: ...
@overload
def reconstruct(
    motion: MarkerMotion,
    keyframes: np.ndarray | list[int],
    interpolation: str = ...,
    tangents: np.ndarray | None = ...,
    *,
    aligned: bool = ...,
) -> MarkerMotion: ...


def reconstruct(
    motion: AnyMotion,
    keyframes: np.ndarray | list[int],
    interpolation: str = "slerp",
    tangents: np.ndarray | None = None,
    *,
    aligned: bool = True,
) -> AnyMotion:
    """The full-length motion rebuilt from ``keyframes`` alone, played by ``interpolation``
    (``hermite``: with ``tangents`` from a key file, else fitted to ``motion``). ``aligned=False``:
    the quaternions' signs as played, not made consistent in time (``Motion.with_frames``: the same
    positions to the bit, in less time; for a playback that is measured, not kept)."""
    keys = check_keyframes(keyframes, motion.n_frames)
    if interpolation == "hermite":
        from .hermite import reconstruct_hermite

        return reconstruct_hermite(motion, keys, tangents, aligned)
    if interpolation != "slerp":
        raise ValueError(f"unknown interpolation {interpolation!r}; choose from {', '.join(INTERPOLATIONS)}")
    rec = slerp_frames(motion, keys, *interpolation_weights(keys, motion.n_frames))
    if isinstance(rec, MarkerMotion) or not aligned:
        return rec
    return rec.with_frames(rec.rotations, rec.root_translation, rec.translations)  # signs aligned in time


def slerp_frames(motion: AnyMotion, keys: np.ndarray, segment: np.ndarray, frac: np.ndarray) -> AnyMotion:
    """The frames slerp plays (rotations slerped, root, joint offsets and markers linear): frame
    ``i`` lies ``frac[i]`` of the way from frame ``keys[segment[i]]`` to ``keys[segment[i] + 1]``.
    Rotations come as slerp gives them: each segment takes the short way, so their signs are not
    aligned from one segment to the next (:func:`reconstruct` aligns them, as a Motion stores them).

    :func:`reconstruct` passes consecutive key-frames; ``objectives/slide.py`` passes pairs.
    """
    a = keys[segment]
    b = keys[np.minimum(segment + 1, len(keys) - 1)]
    w = frac[:, None]
    if isinstance(motion, MarkerMotion):
        return motion.with_positions(
            (1 - w[..., None]) * motion.positions[a] + w[..., None] * motion.positions[b]
        )
    rot = slerp_between_keys(motion.rotations[keys], segment, frac)
    root = (1 - w) * motion.root_translation[a] + w * motion.root_translation[b]
    trans = None
    if motion.translations is not None:
        trans = (1 - w[..., None]) * motion.translations[a] + w[..., None] * motion.translations[b]
    return replace(
        motion, rotations=rot, root_translation=root, translations=trans, warnings=list(motion.warnings)
    )


@dataclass(frozen=True)
class PlayedPairs:
    """Frames played by slerp between many pairs of keys at once (:func:`slerp_pairs`)."""

    motion: AnyMotion  # the played frames, one after another, pair by pair
    pair: np.ndarray  # (F,) the pair each played frame belongs to
    frame: np.ndarray  # (F,) its frame number in the original
    starts: np.ndarray  # (pairs,) where each pair's frames begin among the played ones


def slerp_pairs(
    motion: AnyMotion, a: np.ndarray, b: np.ndarray, first: np.ndarray, end: np.ndarray
) -> PlayedPairs:
    """Frames ``first[i]`` to ``end[i] - 1`` as slerp plays them between keys ``a[i]`` and ``b[i]``
    (frames outside ``a..b`` hold the nearer key, as :func:`interpolation_weights` has them)."""
    lengths = end - first
    pair = np.repeat(np.arange(len(a)), lengths)
    starts = np.concatenate([[0], np.cumsum(lengths)[:-1]]).astype(np.intp)
    frame = first[pair] + np.arange(int(lengths.sum())) - starts[pair]
    span = np.where(b > a, b - a, 1)[pair]
    frac = np.clip((frame - a[pair]) / span, 0.0, 1.0)
    ends = np.stack([a, b], axis=1).ravel()  # keys a0, b0, a1, b1, ...: pair i is segment 2i
    return PlayedPairs(slerp_frames(motion, ends, 2 * pair, frac), pair, frame, starts)


def batches(lengths: np.ndarray, frames: int) -> list[slice]:
    """Consecutive runs of items whose ``lengths`` add up to about ``frames`` each (at least one
    item a run): how many pairs to play at once for a bounded memory."""
    out, lo, total = [], 0, np.cumsum(lengths)
    while lo < len(lengths):
        base = total[lo - 1] if lo else 0
        hi = max(lo + 1, int(np.searchsorted(total, base + frames, side="right")))
        out.append(slice(lo, hi))
        lo = hi
    return out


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
