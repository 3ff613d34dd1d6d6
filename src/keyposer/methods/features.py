"""Per-frame features and joint weights shared by the key-frame methods."""

from __future__ import annotations

import json
import math
from collections.abc import Mapping
from typing import Any

import numpy as np

from ..motion import AnyMotion, MarkerMotion, Motion
from .options import Rule

WeightSpec = str | Mapping[str, float]


def _weights(value: Any) -> WeightSpec:
    if isinstance(value, str) and value.lstrip().startswith("{"):
        value = json.loads(value)
    if value in ("subtree", "uniform"):
        return str(value)
    if isinstance(value, Mapping) and value:
        table = {}
        for name, w in value.items():
            if isinstance(w, bool) or not isinstance(w, int | float) or not (math.isfinite(w) and w >= 0):
                raise ValueError
            table[str(name)] = float(w)
        if sum(table.values()) <= 0:
            raise ValueError
        return table
    raise ValueError


#: The rule of every ``weights`` option (isodata, kmeans).
WEIGHTS_RULE = Rule(
    'subtree, uniform, or a table of joint weights such as {"LeftArm": 2, "RightArm": 2} '
    "(non-negative, not all zero; joints not named weigh 0)",
    _weights,
)


def joint_weights(motion: Motion, weights: WeightSpec = "subtree") -> np.ndarray:
    """Joint weights summing to 1.

    ``"subtree"`` (default): proportional to the weight of the error points in the
    joint's subtree, itself included (a rotation near the root moves more of the
    body): by default one point per joint, so the number of joints in the subtree;
    with ``--joints``/``--ignore-joints``, the points kept, by their weights, so a
    joint that moves only ignored points weighs 0 (:meth:`Motion.subtree_point_weights`);
    ``"uniform"``: equal; or a mapping from joint name to weight (joints not named
    get 0).
    """
    if isinstance(weights, str):
        if weights == "subtree":
            w = motion.subtree_point_weights().astype(np.float64)
        elif weights == "uniform":
            w = np.ones(motion.n_joints)
        else:
            raise ValueError(f"unknown joint weighting {weights!r} (use 'subtree', 'uniform' or a table)")
    else:
        unknown = set(weights) - set(motion.joint_names)
        if unknown:
            raise ValueError(f"joint weights name unknown joints: {', '.join(sorted(unknown))}")
        w = np.array([float(weights.get(n, 0.0)) for n in motion.joint_names])
        if np.any(w < 0) or w.sum() <= 0:
            raise ValueError("joint weights must be non-negative and not all zero")
    return w / w.sum()


def rotation_features(motion: Motion, weights: WeightSpec = "subtree") -> np.ndarray:
    """``(N, 4J)``: sign-consistent local quaternions scaled by sqrt(weight).

    The squared Euclidean distance between two rows is then
    ``sum_t w_t |q_t - q'_t|^2``, the weighted distance of METHOD.md.
    """
    w = joint_weights(motion, weights)
    return (motion.rotations * np.sqrt(w)[None, :, None]).reshape(motion.n_frames, -1)


def marker_features(motion: MarkerMotion, global_positions: bool = False) -> np.ndarray:
    """``(N, M, 3)`` marker positions, relative to each frame's centroid unless ``global_positions``."""
    pts = motion.selection_points()
    return pts if global_positions else pts - pts.mean(axis=1, keepdims=True)


def pose_features(
    motion: AnyMotion, weights: WeightSpec = "subtree", global_positions: bool = False
) -> np.ndarray:
    """``(N, D)`` per-frame pose features: weighted quaternions, or marker positions for a C3D motion."""
    if isinstance(motion, MarkerMotion):
        return marker_features(motion, global_positions).reshape(motion.n_frames, -1)
    return rotation_features(motion, weights)
