"""Small synthetic motions for tests (built by the tests, not read from disk)."""

from __future__ import annotations

import os
from pathlib import Path
from typing import NoReturn

import numpy as np
import pytest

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


# FBX files someone else made, as Debian ships them (package assimp-testmodels, 5.2.5~ds0-1: the
# Open Asset Import Library's test models, BSD-3-clause by Debian's copyright file for them,
# "Files: *, Copyright: 2006-2022, ASSIMP Development Team"): armatures animated in Blender 2.90.1
# and 2.79 and written by their FBX exporters, beside a camera, a mesh and a light; one exporter left
# out the keys of frames 14 to 20 on its densest curves. Installed by .ci/run; read where they are.
THIRD_PARTY_FBX = [
    Path("/usr/share/assimp/models/FBX") / name for name in ("animation_with_skeleton.fbx", "huesitos.fbx")
]


def bpy_part_missing(reason: str) -> NoReturn:
    """What the Blender tests need is not there: a failure where ``KEYPOSER_REQUIRE_BPY=1`` (CI,
    ``make test-blender``), else a skip with the reason."""
    if os.environ.get("KEYPOSER_REQUIRE_BPY") == "1":
        pytest.fail(reason)
    pytest.skip(reason)


def require_third_party_fbx() -> None:
    """:data:`THIRD_PARTY_FBX` are there, or :func:`bpy_part_missing` says which is not."""
    missing = [f for f in THIRD_PARTY_FBX if not f.is_file()]
    if missing:
        bpy_part_missing(f"no {missing[0]}: apt-get install assimp-testmodels")
