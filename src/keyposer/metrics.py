"""How good a set of key-frames is, measured as the field does.

Position errors are distances between the original and the reconstructed
global positions of the motion's error points (BVH: every ROOT and JOINT
origin, End Sites excluded; ASF: the root and every bone's end point), averaged
over the points of a frame. ``mean`` averages that over frames, ``max_frame``
is the worst frame's mean, ``rms`` is the root mean square over all points and
frames. Heights are ``Motion.height()``: the vertical extent of the rest pose
including End Sites (frame 0 when the rest pose is flat).
"""

from __future__ import annotations

from typing import Any

import numpy as np

from .motion import Motion
from .reconstruct import check_keyframes, reconstruct
from .rotations import quat_angle


class Evaluator:
    """Evaluates many key-frame sets against one motion, computing its FK once.

    Samples the motion marks as not measured (``Motion.point_mask``: C3D gaps)
    are left out of every average; frames with no measured point are left out
    of the per-frame figures.
    """

    def __init__(self, motion: Motion):
        self.motion = motion
        self.points = motion.points()
        self.height = motion.height()
        self.mask = motion.point_mask

    def _distances(self, keyframes: np.ndarray | list[int]) -> np.ndarray:
        rec = reconstruct(self.motion, keyframes)
        return np.linalg.norm(rec.points() - self.points, axis=-1)  # (N, P)

    def _per_frame(self, dist: np.ndarray) -> np.ndarray:
        if self.mask is None:
            return dist.mean(axis=1)
        counts = self.mask.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(counts > 0, (dist * self.mask).sum(axis=1) / counts, np.nan)

    def frame_errors(self, keyframes: np.ndarray | list[int]) -> np.ndarray:
        """``(N,)`` per-frame mean point distance (file units); NaN where nothing was measured."""
        return self._per_frame(self._distances(keyframes))

    def mean_error(self, keyframes: np.ndarray | list[int]) -> float:
        return float(np.nanmean(self.frame_errors(keyframes)))

    def evaluate(self, keyframes: np.ndarray | list[int]) -> dict[str, Any]:
        m = self.motion
        keys = check_keyframes(keyframes, m.n_frames)
        rec = reconstruct(m, keys)
        dist = np.linalg.norm(rec.points() - self.points, axis=-1)  # (N, P)
        per_frame = self._per_frame(dist)
        measured = dist if self.mask is None else dist[self.mask]
        out: dict[str, Any] = {
            "key_count": len(keys),
            "frames": m.n_frames,
            "compression_percent": 100.0 * len(keys) / m.n_frames,
        }
        errs = {
            "mean_position_error": float(np.nanmean(per_frame)),
            "max_frame_position_error": float(np.nanmax(per_frame)),
            "rms_position_error": float(np.sqrt(np.mean(measured**2))),
        }
        out.update(errs)
        if m.mm_per_unit:
            out.update({f"{k}_mm": v * m.mm_per_unit for k, v in errs.items()})
        if self.height > 0:
            out.update({f"{k}_percent_height": 100.0 * v / self.height for k, v in errs.items()})
        # markers have no rotations: no angle error
        out["mean_angle_error_deg"] = (
            None if m.markers else float(np.degrees(quat_angle(rec.rotations, m.rotations)).mean())
        )
        out["unit"] = m.unit
        out["height"] = self.height
        return out


def evaluate(motion: Motion, keyframes: np.ndarray | list[int]) -> dict[str, Any]:
    """All error metrics and the compression of ``keyframes`` for ``motion``."""
    return Evaluator(motion).evaluate(keyframes)


def frame_errors(motion: Motion, keyframes: np.ndarray | list[int]) -> np.ndarray:
    """The per-frame mean position error curve (file units), for plots."""
    return Evaluator(motion).frame_errors(keyframes)
