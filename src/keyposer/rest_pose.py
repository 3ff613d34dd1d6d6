"""A rest-pose lead-in: the T-pose (or rest pose) many takes start with, and the jump out of it.

CMU's BVH conversions start with one frame of the skeleton's rest pose (every
joint rotation near identity), then jump, in one frame or a few blended ones,
to where the take really starts. Those frames are not motion: a key-frame
method spends keys on them (01_03 gets keys at frames 0 and 1).

With ``a(t)`` the mean angle of the non-root joints' local rotations from
identity and ``s(t)`` the mean distance the error points move from frame ``t`` to
``t + 1``, the lead-in is

* the leading frames with ``a(t) <` :data:`REST_ANGLE_DEG` (the rest pose held;
  none: no lead-in), then
* the frames after it while ``s(t) > `` :data:`JUMP_FACTOR` ``* median(s)``
  (the jump or blend out of it),

at most :data:`MAX_LEAD_IN_SECONDS` and a quarter of the take.
"""

from __future__ import annotations

import numpy as np

from .motion import AnyMotion, Motion
from .rotations import quat_angle

REST_ANGLE_DEG = 5.0
JUMP_FACTOR = 5.0
MAX_LEAD_IN_SECONDS = 1.0


def rest_pose_lead_in(motion: AnyMotion) -> int:
    """How many leading frames are a rest-pose lead-in (0 when there is none; markers have none)."""
    n = motion.n_frames
    if not isinstance(motion, Motion) or n < 8 or motion.n_joints < 2:
        return 0
    most = int(min(n // 4, max(1, round(MAX_LEAD_IN_SECONDS * motion.fps))))
    head = motion[: most + 1]
    identity = np.zeros_like(head.rotations[:, 1:])
    identity[..., 3] = 1.0
    angle = np.degrees(quat_angle(head.rotations[:, 1:], identity)).mean(axis=1)
    if angle[0] >= REST_ANGLE_DEG:
        return 0
    f = 0
    while f + 1 < most and angle[f + 1] < REST_ANGLE_DEG:
        f += 1
    pts = motion.points()
    steps = np.linalg.norm(np.diff(pts, axis=0), axis=-1).mean(axis=1)
    jump = JUMP_FACTOR * float(np.median(steps))
    f += 1
    while f < most and steps[f] > jump:
        f += 1
    return f
