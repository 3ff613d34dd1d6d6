"""The built-in example motion: a walk that stops, turns and waves.

Synthesised here (no captured data ships with keyposer): a 22-joint humanoid
with CMU-like proportions in centimetres, 120 Hz, about 8.5 seconds. Walk
(0-3 s), slow to a stop (3-4 s), turn 90 degrees on the spot (4-5 s), wave the
right hand (5-7.5 s), lower the arm and stand (7.5-8.5 s).
"""

from __future__ import annotations

import numpy as np

from .motion import Motion
from .rotations import euler_to_quat

# name, parent, offset (cm); the rest pose is a T-pose facing +Z, Y up
SKELETON = [
    ("Hips", None, (0.0, 95.0, 0.0)),
    ("LeftUpLeg", "Hips", (9.0, -5.0, 0.0)),
    ("LeftLeg", "LeftUpLeg", (0.0, -42.0, 0.0)),
    ("LeftFoot", "LeftLeg", (0.0, -42.0, 0.0)),
    ("LeftToeBase", "LeftFoot", (0.0, -6.0, 12.0)),
    ("RightUpLeg", "Hips", (-9.0, -5.0, 0.0)),
    ("RightLeg", "RightUpLeg", (0.0, -42.0, 0.0)),
    ("RightFoot", "RightLeg", (0.0, -42.0, 0.0)),
    ("RightToeBase", "RightFoot", (0.0, -6.0, 12.0)),
    ("Spine", "Hips", (0.0, 10.0, 0.0)),
    ("Spine1", "Spine", (0.0, 15.0, 0.0)),
    ("Neck", "Spine1", (0.0, 22.0, 0.0)),
    ("Head", "Neck", (0.0, 10.0, 0.0)),
    ("LeftShoulder", "Spine1", (4.0, 18.0, 0.0)),
    ("LeftArm", "LeftShoulder", (13.0, 0.0, 0.0)),
    ("LeftForeArm", "LeftArm", (28.0, 0.0, 0.0)),
    ("LeftHand", "LeftForeArm", (25.0, 0.0, 0.0)),
    ("RightShoulder", "Spine1", (-4.0, 18.0, 0.0)),
    ("RightArm", "RightShoulder", (-13.0, 0.0, 0.0)),
    ("RightForeArm", "RightArm", (-28.0, 0.0, 0.0)),
    ("RightHand", "RightForeArm", (-25.0, 0.0, 0.0)),
]
END_SITES = {
    "LeftToeBase": (0.0, 0.0, 6.0),
    "RightToeBase": (0.0, 0.0, 6.0),
    "Head": (0.0, 16.0, 0.0),
    "LeftHand": (10.0, 0.0, 0.0),
    "RightHand": (-10.0, 0.0, 0.0),
}


def smoothstep(t: np.ndarray, start: float, end: float) -> np.ndarray:
    x = np.clip((t - start) / (end - start), 0.0, 1.0)
    return x * x * (3 - 2 * x)


def example_motion(fps: float = 120.0, seconds: float = 8.5) -> Motion:
    """The demo motion (deterministic: no randomness)."""
    names = [j[0] for j in SKELETON]
    idx = {n: i for i, n in enumerate(names)}
    parents = np.array([-1 if p is None else idx[p] for _, p, _ in SKELETON])
    offsets = np.array([o for *_, o in SKELETON])
    t = np.arange(round(seconds * fps)) / fps
    n = len(t)
    # walking amplitude: full until 3 s, gone by 4 s
    walk = 1.0 - smoothstep(t, 3.0, 4.0)
    phase = 2 * np.pi * np.cumsum(walk) / fps / 1.1  # a 1.1 s gait cycle, slowing down
    s, c = np.sin(phase), np.cos(phase)
    turn = 90.0 * smoothstep(t, 4.0, 5.0)
    raise_arm = smoothstep(t, 5.0, 5.6) * (1.0 - smoothstep(t, 7.4, 8.1))
    wave = raise_arm * np.sin(2 * np.pi * 1.8 * (t - 5.0))

    # angles[..., (z, y, x)] in degrees, rotation order ZYX
    ang = np.zeros((n, len(names), 3))

    def put(joint: str, axis: str, values: np.ndarray) -> None:
        ang[:, idx[joint], "zyx".index(axis)] += values

    put("Hips", "y", turn + 4 * walk * s)
    put("LeftUpLeg", "x", -25 * walk * s)
    put("RightUpLeg", "x", 25 * walk * s)
    put("LeftLeg", "x", walk * 35 * np.clip(np.sin(phase - 1.2), 0, None))
    put("RightLeg", "x", walk * 35 * np.clip(np.sin(phase - 1.2 + np.pi), 0, None))
    put("LeftFoot", "x", walk * 10 * c)
    put("RightFoot", "x", -walk * 10 * c)
    put("Spine1", "y", -6 * walk * s)
    put("Head", "x", 5 * smoothstep(t, 4.5, 5.5))
    # arms hang down from the T-pose; they swing against the legs while walking
    put("LeftArm", "z", -75 + 0 * t)
    put("LeftArm", "x", 18 * walk * s)
    put("LeftForeArm", "y", -15 + 0 * t)
    put("RightArm", "z", 75 - 150 * raise_arm)
    put("RightArm", "x", -18 * walk * s)
    put("RightForeArm", "y", 15 + 0 * t)
    put("RightForeArm", "z", -35 * wave - 20 * raise_arm)
    put("RightHand", "z", -15 * wave)

    forward = 120.0 * np.cumsum(walk) / fps  # 1.2 m/s while walking
    root = np.column_stack([np.zeros(n), 95.0 + 1.5 * walk * np.cos(2 * phase), forward])
    ends = [(idx[k], v) for k, v in END_SITES.items()]
    return Motion(
        joint_names=names,
        parents=parents,
        offsets=offsets,
        rotations=euler_to_quat(ang, "ZYX"),
        root_translation=root,
        fps=fps,
        end_sites=np.array([e for e, _ in ends]),
        end_offsets=np.array([v for _, v in ends]),
        unit="cm",
        mm_per_unit=10.0,
        source="keyposer built-in example (walk, stop, turn, wave)",
        format="synthetic",
    )
