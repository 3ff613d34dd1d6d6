"""Small synthetic motions for tests (built by the tests, not read from disk)."""

from __future__ import annotations

import numpy as np

from keyposer.motion import Motion
from keyposer.rotations import euler_to_quat


def chain_motion(n_frames: int = 50, n_joints: int = 5, seed: int = 0, fps: float = 120.0) -> Motion:
    """A random smooth chain: joint k hangs 1 unit above joint k-1."""
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 1, n_frames)[:, None, None]
    freq = rng.uniform(0.5, 3.0, size=(1, n_joints, 3))
    phase = rng.uniform(0, 2 * np.pi, size=(1, n_joints, 3))
    angles = 40.0 * np.sin(2 * np.pi * freq * t + phase)
    rot = euler_to_quat(angles, "ZYX")
    offsets = np.zeros((n_joints, 3))
    offsets[1:, 1] = 1.0
    root = np.column_stack([np.linspace(0, 2, n_frames), np.ones(n_frames), np.zeros(n_frames)])
    return Motion(
        joint_names=[f"j{k}" for k in range(n_joints)],
        parents=np.arange(n_joints) - 1,
        offsets=offsets,
        rotations=rot,
        root_translation=root,
        fps=fps,
        end_sites=np.array([n_joints - 1]),
        end_offsets=np.array([[0.0, 1.0, 0.0]]),
    )


def batch_command(src, out, *args: str) -> list[str]:
    """``keyposer batch SRC -o OUT ARGS...`` as a subprocess command."""
    import sys

    return [sys.executable, "-m", "keyposer.cli", "batch", str(src), "-o", str(out), *map(str, args)]


def head_lines(path, n_lines: int) -> bytes:
    """The first ``n_lines`` lines of a file (a small, still valid, fuzzing base)."""
    return b"\n".join(path.read_bytes().split(b"\n")[:n_lines]) + b"\n"
