"""BVH: read into a :class:`~keyposer.motion.Motion`, and write one back.

The header is small and read line by line; the MOTION block is converted to
floats by one ``numpy.loadtxt`` call (the fastest numpy text-to-float path,
and it reports the row of a bad value), then turned into quaternions joint
group by joint group, vectorised over frames.
"""

from __future__ import annotations

import io
import re
import warnings as _warnings
from pathlib import Path

import numpy as np

from ..errors import MotionFileError
from ..motion import MM_PER_UNIT, Motion
from ..rotations import euler_to_quat, sign_consistent
from .atomic import atomic_write_text
from .plausible import MAX_FPS, MIN_FPS

_ROT = {"Xrotation": "X", "Yrotation": "Y", "Zrotation": "Z"}
_POS = {"Xposition": 0, "Yposition": 1, "Zposition": 2}
_MOTION_RE = re.compile(r"^[ \t]*MOTION[ \t]*$", re.MULTILINE)
_FRAMES_RE = re.compile(r"^[ \t]*Frames:[ \t]*(\S+)[ \t]*$")
_FTIME_RE = re.compile(r"^[ \t]*Frame[ \t]+Time:[ \t]*(\S+)[ \t]*$")


class _Header:
    def __init__(self) -> None:
        self.names: list[str] = []
        self.parents: list[int] = []
        self.offsets: list[list[float]] = []
        self.channels: list[tuple[str, ...]] = []
        self.end_sites: list[int] = []
        self.end_offsets: list[list[float]] = []


def _floats(path: Path, line_no: int, parts: list[str], count: int, what: str) -> list[float]:
    if len(parts) != count:
        raise MotionFileError(path, f"{what} needs {count} numbers, found {len(parts)}", line=line_no)
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise MotionFileError(
            path, f"{what} has a value that is not a number: {' '.join(parts)!r}", line=line_no
        ) from None
    if not all(np.isfinite(values)):
        raise MotionFileError(path, f"{what} has a value that is not finite", line=line_no)
    return values


def _parse_header(path: Path, lines: list[str]) -> _Header:
    """Parse the HIERARCHY section (everything before MOTION)."""
    h = _Header()
    stack: list[tuple[str, int]] = []  # ("joint", index) or ("end", parent index)
    pending: tuple[str, int] | None = None  # a ROOT/JOINT/End Site waiting for its "{"
    seen_root = False
    closed_root = False
    for line_no, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line:
            continue
        opens = line.endswith("{") and line != "{"
        if opens:
            line = line[:-1].strip()
        parts = line.split()
        key = parts[0]
        if key == "HIERARCHY":
            continue
        if key in ("ROOT", "JOINT"):
            if key == "ROOT":
                if seen_root:
                    raise MotionFileError(
                        path, "several ROOT hierarchies: keyposer reads one skeleton per file", line=line_no
                    )
                seen_root = True
                parent = -1
            else:
                if not stack or stack[-1][0] != "joint":
                    raise MotionFileError(path, "JOINT outside a ROOT or JOINT block", line=line_no)
                parent = stack[-1][1]
            name = line[len(key) :].strip()
            if not name:
                raise MotionFileError(path, f"{key} without a name", line=line_no)
            h.names.append(name)
            h.parents.append(parent)
            h.offsets.append([0.0, 0.0, 0.0])
            h.channels.append(())
            pending = ("joint", len(h.names) - 1)
        elif key == "End" and len(parts) >= 2 and parts[1] == "Site":
            if not stack or stack[-1][0] != "joint":
                raise MotionFileError(path, "End Site outside a JOINT block", line=line_no)
            h.end_sites.append(stack[-1][1])
            h.end_offsets.append([0.0, 0.0, 0.0])
            pending = ("end", len(h.end_sites) - 1)
        elif key == "{":
            if pending is None:
                raise MotionFileError(path, "'{' without a ROOT, JOINT or End Site before it", line=line_no)
            stack.append(pending)
            pending = None
            continue
        elif key == "}":
            if not stack:
                raise MotionFileError(path, "'}' without a matching '{'", line=line_no)
            stack.pop()
            if not stack:
                closed_root = True
            continue
        elif key == "OFFSET":
            if not stack:
                raise MotionFileError(path, "OFFSET outside a block", line=line_no)
            vals = _floats(path, line_no, parts[1:], 3, "OFFSET")
            kind, idx = stack[-1]
            (h.offsets if kind == "joint" else h.end_offsets)[idx] = vals
        elif key == "CHANNELS":
            if not stack or stack[-1][0] != "joint":
                raise MotionFileError(path, "CHANNELS outside a JOINT block", line=line_no)
            try:
                count = int(parts[1])
            except (IndexError, ValueError):
                raise MotionFileError(path, "CHANNELS needs a count", line=line_no) from None
            names = tuple(parts[2:])
            if count != len(names):
                raise MotionFileError(
                    path, f"CHANNELS says {count} but lists {len(names)} channels", line=line_no
                )
            bad = [c for c in names if c not in _ROT and c not in _POS]
            if bad:
                raise MotionFileError(path, f"unknown channel {bad[0]!r}", line=line_no)
            if len(set(names)) != len(names):
                raise MotionFileError(path, "a channel is listed twice", line=line_no)
            h.channels[stack[-1][1]] = names
        else:
            raise MotionFileError(path, f"unexpected {key!r} in HIERARCHY", line=line_no)
        if opens:
            if pending is None:
                raise MotionFileError(path, "'{' without a ROOT, JOINT or End Site before it", line=line_no)
            stack.append(pending)
            pending = None
    if not h.names:
        raise MotionFileError(path, "no ROOT joint: not a BVH file")
    if stack or not closed_root:
        raise MotionFileError(path, "HIERARCHY ends before all its '{' are closed (missing '}')")
    return h


def _parse_data(path: Path, data: str, first_line: int, width: int, warnings: list[str]) -> np.ndarray:
    """The MOTION rows as an ``(N, width)`` float array."""
    try:
        with _warnings.catch_warnings():
            _warnings.simplefilter("ignore", UserWarning)  # "input contained no data"
            values = np.loadtxt(io.StringIO(data), dtype=np.float64, ndmin=2, comments=None)
    except ValueError:
        values = _parse_data_slowly(path, data, first_line, width, warnings)
    if values.size == 0:
        raise MotionFileError(path, "MOTION block has no frames", line=first_line)
    if values.shape[1] != width:
        raise MotionFileError(
            path,
            f"CHANNELS declare {width} values per frame but the data rows have {values.shape[1]}",
            line=first_line,
        )
    bad = ~np.isfinite(values)
    if bad.any():
        row = int(np.argmax(bad.any(axis=1)))
        raise MotionFileError(
            path, f"frame {row} has a value that is not finite (NaN or infinity)", line=first_line + row
        )
    return values


def _parse_data_slowly(path: Path, data: str, first_line: int, width: int, warnings: list[str]) -> np.ndarray:
    """Error path: find the offending row, forgive only a truncated last row."""
    rows = data.split("\n")
    counts = [len(r.split()) for r in rows]
    filled = [i for i, c in enumerate(counts) if c]
    if not filled:
        return np.zeros((0, width))
    last = filled[-1]
    for i in filled:
        if counts[i] != width and i != last:
            raise MotionFileError(
                path, f"data row has {counts[i]} values, CHANNELS declare {width}", line=first_line + i
            )
    keep = filled
    if counts[last] < width:
        warnings.append(
            f"last data row (line {first_line + last}) is truncated "
            f"({counts[last]} of {width} values): dropped"
        )
        keep = filled[:-1]
    elif counts[last] > width:
        raise MotionFileError(
            path, f"data row has {counts[last]} values, CHANNELS declare {width}", line=first_line + last
        )
    if not keep:
        return np.zeros((0, width))
    out = np.empty((len(keep), width))
    for r, i in enumerate(keep):
        try:
            out[r] = [float(v) for v in rows[i].split()]
        except ValueError:
            raise MotionFileError(
                path, "data row has a value that is not a number", line=first_line + i
            ) from None
    return out


def read_bvh(path: str | Path, fps: float | None = None, unit: str | None = None) -> Motion:
    """Read a BVH file.

    Args:
        path: the file.
        fps: frame rate to use instead of the file's ``Frame Time``.
        unit: the length unit of the file (``"cm"``, ``"mm"``, ``"m"``,
            ``"inch"``) when the caller knows it; BVH itself does not say.
    """
    path = Path(path)
    try:
        text = path.read_bytes().decode("utf-8-sig", errors="replace")  # a byte-order mark is no content
    except OSError as e:
        raise MotionFileError(path, f"cannot read: {e.strerror or e}") from None
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    m = _MOTION_RE.search(text)
    if m is None:
        if "HIERARCHY" not in text[:1000]:
            raise MotionFileError(path, "not a BVH file (no HIERARCHY/MOTION sections)")
        _parse_header(path, text.split("\n"))  # a fault in the header is the better message
        raise MotionFileError(path, "no MOTION section (file truncated?)")
    header_lines = text[: m.start()].split("\n")
    header = _parse_header(path, header_lines)
    motion_line = text.count("\n", 0, m.start()) + 1

    warnings: list[str] = []
    pos, line_no = m.end() + 1, motion_line
    fields: list[tuple[str, int]] = []
    while len(fields) < 2 and pos < len(text):  # "Frames:" and "Frame Time:", blank lines allowed
        nl = text.find("\n", pos)
        nl = len(text) if nl < 0 else nl
        line_no += 1
        if text[pos:nl].strip():
            fields.append((text[pos:nl], line_no))
        pos = nl + 1
    if len(fields) < 2:
        raise MotionFileError(
            path, "MOTION section ends before 'Frames:' and 'Frame Time:'", line=motion_line
        )
    (frames_line, frames_no), (time_line, time_no) = fields
    fm = _FRAMES_RE.match(frames_line)
    if fm is None:
        raise MotionFileError(path, "expected 'Frames: <count>' after MOTION", line=frames_no)
    try:
        declared = int(fm.group(1))
    except ValueError:
        raise MotionFileError(
            path, f"frame count {fm.group(1)!r} is not a whole number", line=frames_no
        ) from None
    tm = _FTIME_RE.match(time_line)
    if tm is None:
        raise MotionFileError(path, "expected 'Frame Time: <seconds>' after 'Frames:'", line=time_no)
    try:
        frame_time = float(tm.group(1))
    except ValueError:
        raise MotionFileError(path, f"frame time {tm.group(1)!r} is not a number", line=time_no) from None
    if fps is None:
        if not np.isfinite(frame_time) or frame_time <= 0:
            raise MotionFileError(
                path, f"frame time {tm.group(1)} is not a positive number of seconds", line=time_no
            )
        fps = 1.0 / frame_time
        if not (MIN_FPS <= fps <= MAX_FPS):
            raise MotionFileError(
                path,
                f"Frame Time {tm.group(1)} s is {fps:g} frames per second, outside {MIN_FPS:g} to {MAX_FPS:g} (pass --fps)",
                line=time_no,
            )
    data = text[pos:]
    width = sum(len(c) for c in header.channels)
    first_data_line = line_no + 1
    if width == 0:
        raise MotionFileError(path, "no joint has CHANNELS: nothing moves")
    values = _parse_data(path, data, first_data_line, width, warnings)
    if values.shape[0] != declared:
        warnings.append(
            f"header says Frames: {declared} but the file has {values.shape[0]} complete data rows; "
            f"using {values.shape[0]}"
        )
    unit_key = unit.lower() if unit else None
    if unit_key is not None and unit_key not in MM_PER_UNIT:
        raise MotionFileError(path, f"unknown unit {unit!r} (use one of {', '.join(MM_PER_UNIT)})")
    return _to_motion(path, header, values, float(fps), unit_key, warnings)


def _to_motion(
    path: Path, h: _Header, values: np.ndarray, fps: float, unit: str | None, warnings: list[str]
) -> Motion:
    n, j = values.shape[0], len(h.names)
    offsets = np.asarray(h.offsets, dtype=np.float64)
    rotations = np.zeros((n, j, 4))
    rotations[..., 3] = 1.0
    starts = np.cumsum([0] + [len(c) for c in h.channels])
    # Group joints by their rotation channel order: one conversion per group.
    groups: dict[str, tuple[list[int], list[list[int]]]] = {}
    moving = [k for k in range(1, j) if any(c in _POS for c in h.channels[k])]
    translations = np.broadcast_to(offsets, (n, j, 3)).copy() if moving else None
    root_translation = np.broadcast_to(offsets[0], (n, 3)).copy()
    for k, chans in enumerate(h.channels):
        order = "".join(_ROT[c] for c in chans if c in _ROT)
        cols = [int(starts[k]) + i for i, c in enumerate(chans) if c in _ROT]
        if order:
            groups.setdefault(order, ([], []))
            groups[order][0].append(k)
            groups[order][1].append(cols)
        for i, c in enumerate(chans):
            if c in _POS:
                target = root_translation if k == 0 or translations is None else translations[:, k]
                target[:, _POS[c]] = values[:, int(starts[k]) + i]
    for order, (joints, group_cols) in groups.items():
        angles = values[:, np.asarray(group_cols)]  # (N, Jg, len(order))
        rotations[:, joints] = euler_to_quat(angles, order)
    return Motion(
        joint_names=h.names,
        parents=np.asarray(h.parents),
        offsets=offsets,
        rotations=sign_consistent(rotations),
        root_translation=root_translation,
        fps=fps,
        end_sites=np.asarray(h.end_sites, dtype=np.intp),
        end_offsets=np.asarray(h.end_offsets, dtype=np.float64).reshape(-1, 3),
        translations=translations,
        unit=unit,
        mm_per_unit=MM_PER_UNIT.get(unit) if unit else None,
        source=str(path),
        format="bvh",
        channels=list(h.channels),
        warnings=warnings,
    )


# -- writing ---------------------------------------------------------------

_DEFAULT_ROT = ("Zrotation", "Yrotation", "Xrotation")
_DEFAULT_POS = ("Xposition", "Yposition", "Zposition")


def _channel_layout(motion: Motion) -> list[tuple[str, ...]]:
    """Each joint's channels: the file's own when they can hold the motion, else ZYX."""
    layout = []
    for k in range(motion.n_joints):
        needs_pos = k == 0 or motion.translations is not None
        orig = motion.channels[k] if motion.channels is not None else ()
        rot = tuple(c for c in orig if c in _ROT)
        pos = tuple(c for c in orig if c in _POS)
        if len(rot) != 3:
            rot = _DEFAULT_ROT
        if needs_pos and len(pos) != 3:
            pos = _DEFAULT_POS
        if not needs_pos:
            pos = ()
        # Keep the file's order of position and rotation channels when it had both.
        if orig and orig[0] in _ROT and pos:
            layout.append(rot + pos)
        else:
            layout.append(pos + rot)
    return layout


def _euler_columns(q: np.ndarray, order: str) -> np.ndarray:
    """Quaternions (N, 4) to Euler degrees (N, 3) in ``order``, unwrapped over time."""
    from scipy.spatial.transform import Rotation

    with _warnings.catch_warnings():
        # at gimbal lock scipy sets the third angle to zero: still the same rotation
        _warnings.filterwarnings("ignore", message="Gimbal lock")
        angles = Rotation.from_quat(q).as_euler(order, degrees=True)
    return np.unwrap(angles, period=360.0, axis=0)


def bvh_text(motion: Motion, frames: np.ndarray | None = None) -> str:
    """The BVH file text of ``motion`` (all frames, or the chosen ``frames``)."""
    sub = motion if frames is None else motion[np.asarray(frames, dtype=np.intp)]
    layout = _channel_layout(motion)
    children: dict[int, list[int]] = {k: [] for k in range(motion.n_joints)}
    for k in range(1, motion.n_joints):
        children[int(motion.parents[k])].append(k)
    ends: dict[int, list[int]] = {}
    for e, k in enumerate(motion.end_sites):
        ends.setdefault(int(k), []).append(e)

    out = ["HIERARCHY"]

    # Offsets at full precision (they are the skeleton), less the rounding noise of a
    # conversion (an ASF bone's 1.5e-11 is a zero).
    noise = 1e-9 * max(float(np.abs(motion.offsets).max(initial=0.0)), 1e-300)

    def fmt(v: np.ndarray) -> str:
        return " ".join(f"{0.0 if abs(x) < noise else x:.10g}" for x in v)

    # Depth first, with a stack rather than recursion: a chain of any length is written.
    stack: list[tuple[str, int, int]] = [("open", 0, 0)]
    while stack:
        what, k, depth = stack.pop()
        pad = "\t" * depth
        if what == "close":
            for e in ends.get(k, []):
                out.append(f"{pad}\tEnd Site")
                out.append(f"{pad}\t{{")
                out.append(f"{pad}\t\tOFFSET {fmt(motion.end_offsets[e])}")
                out.append(f"{pad}\t}}")
            out.append(pad + "}")
            continue
        out.append(f"{pad}{'ROOT' if k == 0 else 'JOINT'} {motion.joint_names[k]}")
        out.append(pad + "{")
        out.append(f"{pad}\tOFFSET {fmt(motion.offsets[k])}")
        out.append(f"{pad}\tCHANNELS {len(layout[k])} {' '.join(layout[k])}")
        stack.append(("close", k, depth))
        stack += [("open", c, depth + 1) for c in reversed(children[k])]
    n = sub.n_frames
    out += ["MOTION", f"Frames: {n}", f"Frame Time: {1.0 / motion.fps:.12g}"]
    cols = []
    for k, chans in enumerate(layout):
        order = "".join(_ROT[c] for c in chans if c in _ROT)
        euler = _euler_columns(sub.rotations[:, k], order)
        if k == 0:
            pos = sub.root_translation
        elif sub.translations is not None:
            pos = sub.translations[:, k]
        else:
            pos = np.broadcast_to(motion.offsets[k], (n, 3))
        ri = 0
        for c in chans:
            if c in _ROT:
                cols.append(euler[:, ri])
                ri += 1
            else:
                cols.append(pos[:, _POS[c]])
    table = np.column_stack(cols) if cols else np.zeros((n, 0))
    buf = io.StringIO()
    np.savetxt(buf, table, fmt="%.6f", delimiter=" ")
    return "\n".join(out) + "\n" + buf.getvalue()


def write_bvh(motion: Motion, path: str | Path, frames: np.ndarray | None = None) -> None:
    """Write ``motion`` (or only ``frames`` of it) as BVH, atomically.

    ASF/AMC motions are written with their bones as joints (a joint sits at the
    start of its bone) and an End Site at the end of every leaf bone.
    """
    atomic_write_text(path, bvh_text(motion, frames))


__all__ = ["bvh_text", "read_bvh", "write_bvh"]
