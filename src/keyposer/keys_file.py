"""The key-frame file (``KEYS.json``): written by ``extract -o``, ``reduce``, ``report`` and
``batch``, read by ``evaluate``. One module for both directions, so they cannot drift apart."""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from .errors import MotionFileError
from .io.atomic import atomic_write_text
from .motion import AnyMotion, Motion
from .playback import INTERPOLATIONS, check_keyframes

if TYPE_CHECKING:
    from .api import Result


def keys_document(motion: AnyMotion, result: Result) -> dict[str, Any]:
    """What was asked, what was found, and the motion it was found on."""
    return {
        "file": motion.source,
        "format": motion.format,
        "frames": motion.n_frames,
        "fps": motion.fps,
        "skeleton": motion.skeleton_source if isinstance(motion, Motion) else None,
        "request": result.request.to_dict(),
        "method": result.method,
        "keyframes": [int(k) for k in result.keyframes],  # 0 is the first frame read
        "first_frame": motion.first_frame,  # the file's own number of frame 0 (a C3D file's may be 833)
        "file_frame_numbers": [motion.first_frame + int(k) for k in result.keyframes],
        "times_s": [float(k) / motion.fps for k in result.keyframes],
        "compression_percent": 100.0 * result.count / motion.n_frames,
        "diagnostics": to_jsonable(result.diagnostics.to_dict()),
        "budget_search": None if result.budget_search is None else result.budget_search.to_dict(),
        "interpolation": result.request.interpolation,
        # hermite: per key, the tangent (value per second) of every channel (hermite.py), so that
        # evaluate plays back exactly what extract measured
        "tangents": None if result.tangents is None else result.tangents,
        "notes": list(result.notes),
        "warnings": list(motion.warnings),  # what the reader forgave, and the frames it dropped
        "seconds": result.seconds,
    }


def to_jsonable(value: Any) -> Any:
    """Plain JSON values; a non-finite float becomes ``None`` (JSON has no inf or nan)."""
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, float | np.floating):
        return float(value) if math.isfinite(value) else None
    return value


def dumps(doc: Any) -> str:
    return json.dumps(to_jsonable(doc), indent=2, allow_nan=False) + "\n"


def write_json(path: Path, doc: Any) -> None:
    atomic_write_text(path, dumps(doc))


@dataclass(frozen=True)
class KeysFile:
    """A key-frame file as read: its key-frames, checked against the motion, and the document."""

    keyframes: np.ndarray
    document: dict[str, Any]
    notes: tuple[str, ...] = ()
    interpolation: str = "slerp"
    tangents: np.ndarray | None = None


def read_keys(path: Path, motion: AnyMotion) -> KeysFile:
    """The key-frames of ``path`` for ``motion``.

    A file that records another frame count was made for another motion: an
    error. One that names another file of the same length is used, with a note.
    """
    try:
        doc = json.loads(Path(path).read_text(encoding="utf-8-sig"))
    except OSError as e:
        raise MotionFileError(path, f"cannot read: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise MotionFileError(path, f"not JSON: {e}") from None
    keys = doc.get("keyframes") if isinstance(doc, dict) else doc
    if not isinstance(keys, list) or not all(isinstance(k, int) and not isinstance(k, bool) for k in keys):
        raise MotionFileError(path, "expected a list of integer frame numbers under 'keyframes'")
    notes = []
    if isinstance(doc, dict):
        frames = doc.get("frames")
        if isinstance(frames, int) and frames != motion.n_frames:
            made_for = doc.get("file") or "another motion"
            raise MotionFileError(
                path, f"made for {made_for} of {frames} frames; {motion.source} has {motion.n_frames}"
            )
        made_for = doc.get("file")
        if made_for and motion.source and Path(str(made_for)).name != Path(motion.source).name:
            notes.append(f"{path} was made for {made_for}; used for {motion.source} (same frame count)")
    else:
        doc = {"keyframes": keys}
    try:
        checked = check_keyframes(keys, motion.n_frames)
    except ValueError as e:
        raise MotionFileError(path, f"{e} (the motion has {motion.n_frames} frames)") from None
    interpolation = doc.get("interpolation") or "slerp"
    if interpolation not in INTERPOLATIONS:
        raise MotionFileError(
            path, f"unknown interpolation {interpolation!r}; keyposer plays {', '.join(INTERPOLATIONS)}"
        )
    tangents = None
    if interpolation == "hermite" and doc.get("tangents") is not None:
        from .hermite import channels

        expected = (len(checked), channels(motion).shape[1])
        try:
            tangents = np.asarray(doc["tangents"], dtype=np.float64)
        except (TypeError, ValueError):
            raise MotionFileError(path, "tangents are not a table of numbers") from None
        if tangents.shape != expected or not np.all(np.isfinite(tangents)):
            raise MotionFileError(
                path, f"tangents must be {expected[0]} keys x {expected[1]} finite numbers for this motion"
            )
    return KeysFile(checked, doc, tuple(notes), interpolation, tangents)
