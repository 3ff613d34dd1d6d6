"""C3D marker files (biomechanics labs), on the ``c3d`` package (extra ``[c3d]``).

A C3D file holds marker positions, often with no skeleton. keyposer reads it
into a :class:`~keyposer.motion.MarkerMotion`. Missing samples (residual < 0,
or exactly at the origin: writers put missing samples at (0, 0, 0), as every
missing sample in the shared files is, and one gait trial has such a sample
with a valid residual, a 6.5 m jump of its toe marker on the last frame) are
filled by linear interpolation along time, for computing only:
``MarkerMotion.point_mask`` keeps them out of error averages. Analog channels (force
plates, EMG) are ignored, with a note.
"""

from __future__ import annotations

import warnings as _warnings
from pathlib import Path

import numpy as np

from ..errors import MotionFileError
from ..motion import MM_PER_UNIT, MarkerMotion

C3D_KEY = 0x50


def _check_header(path: Path, head: bytes, size: int) -> None:
    if size < 512 or len(head) < 512:
        raise MotionFileError(path, f"not a C3D file: {size} bytes, shorter than its 512-byte header")
    if head[1] != C3D_KEY:
        raise MotionFileError(path, f"not a C3D file: header key byte is {head[1]}, not 80")
    block = head[0]
    if block < 2 or (block - 1) * 512 + 4 > size:
        raise MotionFileError(
            path, f"bad header: the parameter block (block {block}) points past the end of the file"
        )


def fill_gaps(positions: np.ndarray, valid: np.ndarray) -> np.ndarray:
    """Linear interpolation along time of each marker's missing samples (ends held)."""
    out = positions.copy()
    t = np.arange(len(positions))
    for m in np.flatnonzero(~valid.all(axis=0)):
        ok = valid[:, m]
        for axis in range(3):
            out[~ok, m, axis] = np.interp(t[~ok], t[ok], positions[ok, m, axis])
    return out


def _distinct_notes(caught) -> list[str]:
    """The c3d package's warnings, each once with its count; its chatter about optional parts left out."""
    quiet = ("DESCRIPTIONS", "No analog data")
    counts: dict[str, int] = {}
    for w in caught:
        text = str(w.message)
        if not any(q in text for q in quiet):
            counts[text] = counts.get(text, 0) + 1
    return [f"c3d: {text}" + (f" ({n} times)" if n > 1 else "") for text, n in counts.items()]


def up_axis_of(positions: np.ndarray) -> int:
    """The axis along which the marker cloud is tallest (median over frames)."""
    return int(np.argmax(np.median(np.ptp(positions, axis=1), axis=0)))


def read_c3d(path: str | Path, fps: float | None = None) -> MarkerMotion:
    """Read a C3D file into a marker motion."""
    path = Path(path)
    try:
        import c3d
    except ImportError:
        raise MotionFileError(
            path, "reading C3D needs the c3d package: pip install 'keyposer[c3d]'"
        ) from None
    try:
        size = path.stat().st_size
        with path.open("rb") as fh:
            _check_header(path, fh.read(512), size)
            fh.seek(0)
            notes: list[str] = []
            frames: list[tuple[int, np.ndarray]] = []
            where = "in its header or parameters"
            with _warnings.catch_warnings(record=True) as caught, np.errstate(all="ignore"):
                _warnings.simplefilter("always")
                reader = c3d.Reader(fh)
                n_markers = int(reader.point_used)
                if n_markers <= 0:
                    raise MotionFileError(path, "the file holds no 3D points (markers)")
                where = f"at frame {int(reader.first_frame)}"
                for i, points, _ in reader.read_frames():
                    frames.append((int(i), points[:, :4].astype(np.float64)))
                    where = f"after frame {int(i)}"
            notes += _distinct_notes(caught)
    except MotionFileError:
        raise
    except OSError as e:
        raise MotionFileError(path, f"cannot read: {e.strerror or e}") from None
    except Exception as e:  # the c3d package on corrupt bytes raises almost anything
        detail = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise MotionFileError(path, f"corrupt or truncated C3D data {where}: {detail}") from None
    if not frames:
        raise MotionFileError(path, "the file holds no frames")
    declared = int(reader.last_frame) - int(reader.first_frame) + 1
    if len(frames) < declared:
        notes.append(
            f"header says {declared} frames but the file holds {len(frames)} complete ones (truncated?): using them"
        )
    data = np.stack([p for _, p in frames])  # (N, M, 4): x, y, z, residual
    positions, residual = data[..., :3], data[..., 3]
    finite = np.isfinite(positions).all(axis=-1)
    valid = (residual >= 0) & finite & (positions != 0).any(axis=-1)
    if not valid.any():
        raise MotionFileError(path, "every marker sample is missing (residual < 0 or at the origin)")
    labels = _labels(reader, n_markers)
    keep = valid.any(axis=0)
    if not keep.all():
        dropped = [labels[i] for i in np.flatnonzero(~keep)]
        notes.append(
            f"{len(dropped)} markers are missing in every frame and were left out: {', '.join(dropped)}"
        )
        positions, valid, labels = (
            positions[:, keep],
            valid[:, keep],
            [lab for lab, k in zip(labels, keep, strict=True) if k],
        )
    n_missing = int((~valid).sum())
    if n_missing:
        notes.append(
            f"{n_missing} of {valid.size} marker samples ({n_missing / valid.size:.2%}) are missing: "
            "filled by linear interpolation for computing, left out of errors"
        )
    if int(reader.analog_used) > 0:
        notes.append(f"{int(reader.analog_used)} analog channels ignored")
    filled = fill_gaps(positions, valid)
    unit = _unit(reader)
    rate = float(fps) if fps else float(reader.point_rate)
    if not rate > 0:
        raise MotionFileError(path, f"frame rate {reader.point_rate} is not positive (pass --fps)")
    return MarkerMotion(
        marker_names=labels,
        positions=filled,
        point_mask=valid,
        up_axis=up_axis_of(filled),
        fps=rate,
        unit=unit,
        mm_per_unit=MM_PER_UNIT.get(unit) if unit else None,
        source=str(path),
        format="c3d",
        warnings=notes,
        first_frame=int(frames[0][0]),
    )


def _labels(reader, count: int) -> list[str]:
    try:
        raw = [str(lab).strip() for lab in list(reader.point_labels)[:count]]
    except (AttributeError, UnicodeDecodeError):  # no POINT:LABELS: generic names
        raw = []
    raw += [""] * (count - len(raw))
    out, seen = [], set()
    for i, lab in enumerate(raw):
        name = lab or f"marker{i + 1}"
        if name in seen:
            name = f"{name}#{i + 1}"
        seen.add(name)
        out.append(name)
    return out


def _unit(reader) -> str | None:
    param = reader.get("POINT:UNITS")
    if param is None:
        return None
    try:
        text = param.string_value.strip().lower()
    except (AttributeError, UnicodeDecodeError):
        return None
    return {"mm": "mm", "m": "m", "cm": "cm", "millimeters": "mm", "meters": "m"}.get(text)
