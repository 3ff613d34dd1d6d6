"""What a motion must be for keyposer to measure it: a physical rate and physical sizes.

Every reader's motion passes :func:`check_motion` (``load`` calls it), so that
no later sum of squares overflows and every reported figure is finite: a file
that fails names the frame and the joint or marker at fault.
"""

from __future__ import annotations

import numpy as np

from ..errors import MotionFileError
from ..motion import AnyMotion, MarkerMotion

MIN_FPS, MAX_FPS = 0.01, 1e6  # frames per second: a time-lapse to a high-speed camera
MAX_COORDINATE = 1e9  # file units, any unit: beyond it, squares of sums lose all precision
MAX_MARKER_MM = 1e6  # a marker further than 1 km from the origin is not a capture
MAX_MARKER_SPEED = 100.0  # m/s between two frames: faster than any captured body part
CORRUPT_SHARE = 0.01  # this share of samples that fast: the data is garbage, not a glitch


def check_fps(source: object, fps: float) -> float:
    """``fps`` as a float, or a :class:`MotionFileError` when it is no physical frame rate."""
    try:
        value = float(fps)
    except (TypeError, ValueError, OverflowError):
        raise MotionFileError(source, f"frame rate {fps!r} is not a number") from None
    if not (MIN_FPS <= value <= MAX_FPS):
        raise MotionFileError(
            source,
            f"frame rate {value:g} Hz is outside {MIN_FPS:g} to {MAX_FPS:g} Hz (check Frame Time or --fps)",
        )
    return value


def _first_beyond(values: np.ndarray, limit: float) -> tuple[int, ...] | None:
    """Index of the first value that is not finite or beyond ``limit`` in magnitude."""
    with np.errstate(invalid="ignore"):
        bad = ~(np.abs(values) <= limit)
    if not bad.any():
        return None
    return tuple(int(i) for i in np.unravel_index(int(np.argmax(bad)), values.shape))


def _check_speeds(motion: MarkerMotion) -> None:
    """Garbage within range (a shifted byte in integer C3D data) shows as impossible speeds."""
    assert motion.mm_per_unit
    step = np.linalg.norm(np.diff(motion.positions, axis=0), axis=-1)  # (N-1, M) file units per frame
    speed = step * (motion.mm_per_unit / 1000.0) * motion.fps  # m/s
    if motion.point_mask is not None:
        speed = np.where(motion.point_mask[1:] & motion.point_mask[:-1], speed, 0.0)
    fast = speed > MAX_MARKER_SPEED
    if not fast.any():
        return
    frames = motion.first_frame + 1 + np.flatnonzero(fast.any(axis=1))
    share = fast.mean()
    if share >= CORRUPT_SHARE:
        raise MotionFileError(
            motion.source,
            f"{share:.0%} of all marker samples move faster than {MAX_MARKER_SPEED:g} m/s, the first here: corrupt data?",
            frame=int(frames[0]),
        )
    shown = ", ".join(str(int(f)) for f in frames[:5]) + (", ..." if len(frames) > 5 else "")
    motion.warnings.append(
        f"{int(fast.sum())} marker samples move faster than {MAX_MARKER_SPEED:g} m/s (frames {shown}): glitches?"
    )


def check_motion(motion: AnyMotion) -> AnyMotion:
    """``motion`` if its rate and every length are physical; else the place at fault."""
    src = motion.source
    motion.fps = check_fps(src, motion.fps)
    if isinstance(motion, MarkerMotion):
        limit = MAX_COORDINATE
        if motion.mm_per_unit:
            limit = min(limit, MAX_MARKER_MM / motion.mm_per_unit)
        at = _first_beyond(motion.positions, limit)
        if at is not None:
            frame, marker, _ = at
            value = motion.positions[at]
            raise MotionFileError(
                src,
                f"marker {motion.marker_names[marker]} is at {value:.3g} {motion.unit or 'file units'}, "
                f"beyond {limit:g} from the origin: corrupt data?",
                frame=motion.first_frame + frame,
            )
        if motion.mm_per_unit and motion.n_frames > 1:
            _check_speeds(motion)
        return motion
    for what, values, names in (
        ("OFFSET", motion.offsets, motion.joint_names),
        ("End Site offset", motion.end_offsets, [motion.joint_names[j] for j in motion.end_sites]),
    ):
        at = _first_beyond(values, MAX_COORDINATE)
        if at is not None:
            raise MotionFileError(
                src, f"{what} of {names[at[0]]} is {values[at]:.3g}, beyond {MAX_COORDINATE:g} file units"
            )
    at = _first_beyond(motion.root_translation, MAX_COORDINATE)
    if at is not None:
        raise MotionFileError(
            src,
            f"root position {motion.root_translation[at]:.3g} is beyond {MAX_COORDINATE:g} file units",
            frame=motion.first_frame + at[0],
        )
    if motion.translations is not None:
        at = _first_beyond(motion.translations, MAX_COORDINATE)
        if at is not None:
            raise MotionFileError(
                src,
                f"position of {motion.joint_names[at[1]]} is {motion.translations[at]:.3g}, "
                f"beyond {MAX_COORDINATE:g} file units",
                frame=motion.first_frame + at[0],
            )
    return motion
