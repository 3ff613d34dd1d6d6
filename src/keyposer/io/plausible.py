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
    if motion.n_frames and not (np.any(motion.offsets) or np.any(motion.end_offsets)):
        motion.warnings.append(ZERO_HEIGHT)
    return motion


#: The warning of a skeleton whose offsets are all zero: every joint sits at the root.
ZERO_HEIGHT = (
    "every joint OFFSET is zero (body height 0): errors in % of height cannot be given, and "
    "near-optimal's own count measures its tolerance against the extent of the motion's travel instead"
)


#: ``--unit auto``: the units a BVH file may be in, and the body heights taken for a person's
#: (a child's to a tall adult's standing height). CMU's conversions keep its ASF scale, 1/0.45 inch.
AUTO_UNITS_MM = {"m": 1000.0, "cm": 10.0, "mm": 1.0, "inch": 25.4, "inch/0.45": 25.4 / 0.45}
HUMAN_HEIGHT_MM = (1000.0, 2300.0)


def height_note(motion: AnyMotion, reading: str) -> str | None:
    """A note when ``motion``'s body height is not a person's (:data:`HUMAN_HEIGHT_MM`), in the
    words of how it was read (``reading``: "as Blender reads the file", "in the scene"): errors in mm
    follow that height, and a unit is often not what the file's author meant (a character 25 m
    tall at Blender's scale 1). None where the height is a person's, or where mm are not known."""
    if motion.mm_per_unit is None:
        return None
    height_mm = motion.height() * motion.mm_per_unit
    low, high = HUMAN_HEIGHT_MM
    if height_mm <= 0 or low <= height_mm <= high:
        return None
    return (
        f"body height {height_mm / 1000:.3g} m {reading}: not a person's "
        f"({low / 1000:g} to {high / 1000:g} m); another figure's, or a unit other than the file meant"
    )


def with_guessed_unit(motion: AnyMotion) -> tuple[AnyMotion, str]:
    """``--unit auto``: ``motion`` with the one unit of :data:`AUTO_UNITS_MM` in which its body
    height is a person's (:data:`HUMAN_HEIGHT_MM`), and a note saying which; a motion whose file
    gave its unit is returned as it is. A height that fits no unit, or more than one, is an error."""
    if motion.mm_per_unit is not None:
        return motion, f"--unit auto: the file gives its unit ({motion.unit})"
    height = motion.height()
    if not height > 0:
        raise MotionFileError(
            motion.source, "--unit auto: the body height is 0, so it tells no unit: give --unit"
        )
    low, high = HUMAN_HEIGHT_MM
    fits = [unit for unit, mm in AUTO_UNITS_MM.items() if low <= height * mm <= high]
    if len(fits) != 1:
        readings = ", ".join(f"{height * mm / 1000:.3g} m in {unit}" for unit, mm in AUTO_UNITS_MM.items())
        what = "no unit" if not fits else f"more than one unit ({' or '.join(fits)})"
        raise MotionFileError(
            motion.source,
            f"--unit auto: the body height {height:.4g} gives a person's height "
            f"({low / 1000:g} to {high / 1000:g} m) in {what} ({readings}): give --unit",
        )
    unit = fits[0]
    motion.unit, motion.mm_per_unit = unit, AUTO_UNITS_MM[unit]
    return (
        motion,
        f"--unit auto: read as {unit} (body height {height:.4g} = {height * motion.mm_per_unit / 1000:.2f} m)",
    )
