"""Readers and writers, one module per format; :func:`load` picks by extension."""

from __future__ import annotations

from pathlib import Path

from ..errors import MotionFileError
from ..motion import Motion
from .asfamc import find_asf, read_asf, read_asfamc
from .bvh import read_bvh, write_bvh

MOTION_SUFFIXES = (".bvh", ".amc", ".c3d")


def load(
    path: str | Path,
    asf: str | Path | None = None,
    fps: float | None = None,
    unit: str | None = None,
) -> Motion:
    """Read a motion file into a :class:`Motion`.

    Args:
        path: a ``.bvh`` file, an ``.amc`` file (its ASF skeleton is found
            beside it unless ``asf`` is given) or a ``.c3d`` marker file.
        asf: the ASF skeleton for an AMC file.
        fps: frame rate; overrides the BVH ``Frame Time``, and sets the AMC rate
            (AMC files carry none; the default is CMU's 120 Hz).
        unit: the length unit of a BVH file (``"cm"``, ``"mm"``, ``"m"``,
            ``"inch"``), which BVH does not record.

    Raises:
        MotionFileError: the file is missing, unreadable or malformed; the
            message names the file, the line or frame, and what is wrong.
    """
    path = Path(path)
    if fps is not None and not (fps > 0):
        raise MotionFileError(path, f"frame rate must be positive, got {fps}")
    if not path.is_file():
        raise MotionFileError(path, "no such file")
    suffix = path.suffix.lower()
    if suffix == ".bvh":
        return read_bvh(path, fps=fps, unit=unit)
    if suffix == ".amc":
        return read_asfamc(path, asf=asf, fps=fps)
    if suffix == ".c3d":
        from .c3d import read_c3d

        return read_c3d(path, fps=fps)
    if suffix == ".asf":
        raise MotionFileError(path, "an ASF file is a skeleton without motion: give its .amc file")
    raise MotionFileError(
        path, f"unknown motion format {suffix or '(no extension)'!r}: keyposer reads .bvh and .amc"
    )


def save_bvh(motion: Motion, path: str | Path, frames=None) -> None:
    """Write ``motion`` as BVH (all frames, or only ``frames``), atomically."""
    write_bvh(motion, path, frames=frames)


__all__ = [
    "MOTION_SUFFIXES",
    "find_asf",
    "load",
    "read_asf",
    "read_asfamc",
    "read_bvh",
    "save_bvh",
    "write_bvh",
]
