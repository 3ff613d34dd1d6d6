"""Readers and writers, one module per format; :func:`load` picks by extension."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MotionFileError
from ..motion import AnyMotion, Motion
from .asfamc import find_asf, read_asf, read_asfamc
from .bvh import read_bvh, write_bvh
from .plausible import check_fps, check_motion, with_guessed_unit

BLENDER_SUFFIXES = (".fbx", ".glb", ".gltf")  # read through Blender's importers (blender_files.py)

MOTION_SUFFIXES = (".bvh", ".amc", ".c3d", *BLENDER_SUFFIXES)


def load(
    path: str | Path,
    asf: str | Path | None = None,
    fps: float | None = None,
    unit: str | None = None,
) -> AnyMotion:
    """Read a motion file into a :class:`Motion` (a skeleton) or a :class:`MarkerMotion` (C3D).

    Args:
        path: a ``.bvh`` file, an ``.amc`` file (its ASF skeleton is found
            beside it unless ``asf`` is given), a ``.c3d`` marker file, or an ``.fbx``,
            ``.glb`` or ``.gltf`` file's animated armature, read through Blender's own
            importers (``keyposer[blender]``: ``io/blender_files.py``).
        asf: the ASF skeleton for an AMC file.
        fps: frame rate; overrides the BVH ``Frame Time`` and an FBX or glTF file's own, and
            sets the AMC rate (AMC files carry none; the default is CMU's 120 Hz).
        unit: the length unit of a BVH file (``"cm"``, ``"mm"``, ``"m"``,
            ``"inch"``), which BVH does not record; ``"auto"``: the one unit in which the
            body height is a person's (``plausible.with_guessed_unit``; a file that gives its
            unit keeps it), said among the motion's warnings.

    Raises:
        MotionFileError: the file is missing, unreadable or malformed; the
            message names the file, the line or frame, and what is wrong.
    """
    path = Path(path)
    if fps is not None:
        fps = check_fps(path, fps)
    if path.is_dir():
        raise MotionFileError(path, "is a folder, not a motion file (batch takes folders)")
    if not path.is_file():
        raise MotionFileError(path, "no such file" if not path.exists() else "not a regular file")
    suffix = path.suffix.lower()
    if asf is not None and suffix != ".amc":
        raise MotionFileError(path, "--asf gives the skeleton of an .amc file; this file is not one")
    if unit == "auto":  # read as the file says, then a person's height where it says no unit
        motion, note = with_guessed_unit(load(path, asf=asf, fps=fps))
        motion.warnings.append(note)
        return motion
    if unit is not None and suffix in (".amc", ".c3d", *BLENDER_SUFFIXES):
        raise MotionFileError(path, f"--unit is for BVH files, which do not say theirs; {suffix} files do")
    if suffix == ".bvh":
        return check_motion(read_bvh(path, fps=fps, unit=unit))
    if suffix == ".amc":
        return check_motion(read_asfamc(path, asf=asf, fps=fps))
    if suffix == ".c3d":
        from .c3d import read_c3d

        return check_motion(read_c3d(path, fps=fps))
    if suffix in BLENDER_SUFFIXES:
        from .blender_files import read_blender_file

        return check_motion(read_blender_file(path, fps=fps))
    if suffix == ".asf":
        raise MotionFileError(path, "an ASF file is a skeleton without motion: give its .amc file")
    raise MotionFileError(
        path,
        f"unknown motion format {suffix or '(no extension)'!r}: keyposer reads .bvh, .amc (with .asf), .c3d, and .fbx, .glb, .gltf through Blender",
    )


def find_motion_files(folders: Iterable[str | Path]) -> list[Path]:
    """Every motion file (.bvh, .amc, .c3d, .fbx, .glb, .gltf) below ``folders``, recursively, in a stable order.

    ASF files are skeletons, not motions: they are found with their AMC files
    when those are read.
    """
    found: list[Path] = []
    for folder in folders:
        found += sorted(
            p for p in Path(folder).rglob("*") if p.suffix.lower() in MOTION_SUFFIXES and p.is_file()
        )
    return found


@dataclass(frozen=True)
class Reading:
    """How to read motion files beyond what they say themselves (the CLI's ``--asf``,
    ``--fps``, ``--unit`` and ``--frames``), for one file or a whole batch.

    ``frames`` is ``"START:END"``: only frames ``START`` to ``END - 1`` (as Python slices
    count; ``START:`` to the end), numbered from 0 as read; the motion's ``first_frame``
    keeps the file's own number of its frame 0, so key files report both.
    ``skip_rest_pose`` then drops a leading rest-pose lead-in (``rest_pose.py``),
    with a warning that says which frames. ``joints`` and ``ignore_joints`` are
    comma-separated name patterns (shell style, any case) of the error points to
    measure at, or to leave out (fingers, toes, a prop): every method that selects
    on positions, and every error figure, then see only those; a skeleton keeps all
    its joints, a C3D file drops the markers left out.
    """

    asf: str | None = None
    fps: float | None = None
    unit: str | None = None
    frames: str | None = None
    skip_rest_pose: bool = False
    joints: str | None = None
    ignore_joints: str | None = None

    def load(self, path: str | Path) -> AnyMotion:
        return self.read(path)[0]

    def read(self, path: str | Path) -> tuple[AnyMotion, list[str]]:
        """The motion, and what these options dropped or changed (also among its warnings)."""
        motion = load(path, asf=self.asf, fps=self.fps, unit=self.unit)
        done: list[str] = []
        if self.unit == "auto" and motion.unit is not None:  # which unit (the note load() left)
            done.append(motion.warnings.pop())
        if self.frames is not None:
            start, end = frame_range(self.frames, motion.n_frames, motion.source)
            done.append(
                f"read only frames {start} to {end - 1} of {motion.n_frames} (--frames {self.frames})"
            )
            motion = _part(motion, start, end)
        if self.skip_rest_pose:
            from ..rest_pose import rest_pose_lead_in

            lead = rest_pose_lead_in(motion)
            if lead:
                first = motion.first_frame
                done.append(
                    f"dropped a rest-pose lead-in: frames {first} to {first + lead - 1} of the file (--skip-rest-pose)"
                )
                motion = _part(motion, lead, motion.n_frames)
        if self.joints is not None or self.ignore_joints is not None:
            motion, what = _error_points(motion, self.joints, self.ignore_joints)
            done.append(what)
        motion.warnings.extend(done)
        return motion, done

    def to_dict(self) -> dict[str, Any]:
        return {
            "asf": self.asf,
            "fps": self.fps,
            "unit": self.unit,
            "frames": self.frames,
            "skip_rest_pose": self.skip_rest_pose,
            "joints": self.joints,
            "ignore_joints": self.ignore_joints,
        }


def _patterns(text: str, option: str, source: object) -> list[str]:
    patterns = [p.strip() for p in text.split(",") if p.strip()]
    if not patterns:
        raise MotionFileError(source, f"{option} {text!r}: give one or more name patterns, comma-separated")
    return patterns


def _error_points(motion: AnyMotion, joints: str | None, ignore: str | None) -> tuple[AnyMotion, str]:
    """``motion`` measured only at the error points ``joints`` matches (``PATTERN=W`` gives them
    weight ``W``; a point several patterns match takes the last one's) and ``ignore`` does not."""
    names = motion.point_names

    def matching(pattern: str, option: str) -> list[int]:
        hits = motion.points_matching(pattern)
        if not hits:
            raise MotionFileError(
                motion.source,
                f"{option} {pattern!r} matches no error point (the points: {', '.join(motion.point_names[:8])}, ...)",
            )
        return hits

    weight = np.ones(len(names)) if joints is None else np.zeros(len(names))
    for item in _patterns(joints, "--joints", motion.source) if joints is not None else []:
        pattern, sep, value = item.partition("=")
        try:
            w = float(value) if sep else 1.0
        except ValueError:
            w = float("nan")
        if not (np.isfinite(w) and w >= 0):
            raise MotionFileError(motion.source, f"--joints {item!r}: a weight is a number >= 0")
        weight[matching(pattern.strip(), "--joints")] = w
    if ignore is not None:
        for pattern in _patterns(ignore, "--ignore-joints", motion.source):
            weight[matching(pattern, "--ignore-joints")] = 0.0
    keep = np.flatnonzero(weight > 0)
    if not len(keep):
        raise MotionFileError(motion.source, "--joints/--ignore-joints leave no error point to measure at")
    weights = None if np.all(weight[keep] == 1.0) else weight[keep]
    what = (
        f"measured at {len(keep)} of {len(names)} error points"
        + ("" if weights is None else ", weighted")
        + " (--joints/--ignore-joints)"
    )
    return motion.with_error_points(keep, weights), what


def _part(motion: AnyMotion, start: int, end: int) -> AnyMotion:
    """Frames ``start`` to ``end - 1`` of ``motion``, numbered as the file numbers them."""
    part = motion[start:end]
    part.first_frame = motion.first_frame + start
    return part


def frame_range(text: str, n_frames: int, source: object = None) -> tuple[int, int]:
    """``"START:END"`` (END excluded, either may be left out) as checked bounds within ``n_frames``."""
    start_text, sep, end_text = str(text).partition(":")
    try:
        start = int(start_text) if start_text.strip() else 0
        end = int(end_text) if end_text.strip() else n_frames
    except ValueError:
        raise MotionFileError(source, f"--frames {text!r} is not START:END (whole frame numbers)") from None
    if not sep or start < 0 or end > n_frames or end - start < 2:
        raise MotionFileError(
            source, f"--frames {text!r}: need 0 <= START < END <= {n_frames} with at least 2 frames between"
        )
    return start, end


def save_bvh(motion: Motion, path: str | Path, frames=None) -> None:
    """Write ``motion`` as BVH (all frames, or only ``frames``), atomically."""
    write_bvh(motion, path, frames=frames)


__all__ = [
    "MOTION_SUFFIXES",
    "Reading",
    "find_asf",
    "find_motion_files",
    "load",
    "read_asf",
    "read_asfamc",
    "read_bvh",
    "save_bvh",
    "write_bvh",
]
