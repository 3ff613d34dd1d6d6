"""Acclaim ASF (skeleton) + AMC (motion), as the CMU database ships them.

Model: every bone becomes a joint placed at the bone's start (its parent's
end); the root is joint 0. A bone's local rotation is ``C M C^-1`` where ``C``
is the ASF ``axis`` rotation and ``M`` the AMC dof rotations, both about fixed
axes in their listed order; a child's offset is its parent bone's vector
``direction * length``. Position errors are measured at the root and at every
bone's end point (``Motion.point_joints``/``point_offsets``).

Units: the ASF ``length`` value is a multiplier on an unstated base unit. The
CMU (VICON) files say ``length 0.45`` and are documented as inches, so one
file unit is 1/0.45 inch (56.44 mm); for any other value the unit is reported
as unknown and errors are given in file units and % of body height only.
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from ..errors import MotionFileError
from ..motion import Motion
from ..rotations import euler_to_quat, quat_conj, quat_mul, sign_consistent

CMU_LENGTH = 0.45
CMU_MM_PER_UNIT = 25.4 / CMU_LENGTH
DEFAULT_AMC_FPS = 120.0

_ROT_DOFS = {"rx": "X", "ry": "Y", "rz": "Z"}
_POS_DOFS = {"tx": 0, "ty": 1, "tz": 2}


@dataclass
class Bone:
    name: str
    direction: np.ndarray
    length: float
    axis: np.ndarray  # degrees
    axis_order: str
    dofs: list[str]


@dataclass
class Skeleton:
    path: Path
    length_unit: float | None
    angle_deg: bool
    root_order: list[str]
    root_axis: str
    root_position: np.ndarray
    root_orientation: np.ndarray
    bones: dict[str, Bone] = field(default_factory=dict)
    children: dict[str, list[str]] = field(default_factory=dict)
    warnings: list[str] = field(default_factory=list)


def _num(path: Path, line_no: int, tok: str) -> float:
    try:
        v = float(tok)
    except ValueError:
        raise MotionFileError(path, f"{tok!r} is not a number", line=line_no) from None
    if not np.isfinite(v):
        raise MotionFileError(path, f"{tok!r} is not a finite number", line=line_no)
    return v


def _nums(path: Path, line_no: int, toks: list[str], count: int, what: str) -> np.ndarray:
    if len(toks) < count:
        raise MotionFileError(path, f"{what} needs {count} numbers", line=line_no)
    return np.array([_num(path, line_no, t) for t in toks[:count]])


def _read_text(path: Path) -> str:
    try:
        text = path.read_bytes().decode("utf-8-sig", errors="replace")  # a byte-order mark is no content
    except OSError as e:
        raise MotionFileError(path, f"cannot read: {e.strerror or e}") from None
    if "\r" in text:
        text = text.replace("\r\n", "\n").replace("\r", "\n")
    return text


def _axis_order(path: Path, line_no: int, tok: str) -> str:
    order = tok.upper()
    if sorted(order) != ["X", "Y", "Z"]:
        raise MotionFileError(path, f"axis order {tok!r} is not a permutation of XYZ", line=line_no)
    return order


def read_asf(path: str | Path) -> Skeleton:
    """Parse an ASF skeleton file."""
    path = Path(path)
    lines = _read_text(path).split("\n")
    sk = Skeleton(path, None, True, [], "XYZ", np.zeros(3), np.zeros(3))
    section = None
    bone: dict | None = None
    in_limits = False
    seen = set()
    for line_no, raw in enumerate(lines, start=1):
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        toks = line.split()
        key = toks[0].lower()
        if key.startswith(":"):
            section = key
            seen.add(section)
            if section in (":name", ":version"):
                continue
            if section not in (":units", ":documentation", ":root", ":bonedata", ":hierarchy", ":skin"):
                sk.warnings.append(f"{path.name} line {line_no}: section {toks[0]} ignored")
            continue
        if section == ":units":
            if key == "length" and len(toks) > 1:
                try:
                    sk.length_unit = float(toks[1])
                except ValueError:
                    sk.warnings.append(f"units length {toks[1]!r} is not a multiplier: base unit unknown")
            elif key == "angle" and len(toks) > 1:
                sk.angle_deg = not toks[1].lower().startswith("rad")
        elif section == ":root":
            if key == "order":
                sk.root_order = [t.lower() for t in toks[1:]]
                bad = [t for t in sk.root_order if t not in _ROT_DOFS and t not in _POS_DOFS]
                if bad:
                    raise MotionFileError(path, f"root order has unknown channel {bad[0]!r}", line=line_no)
            elif key == "axis":
                sk.root_axis = _axis_order(path, line_no, toks[1] if len(toks) > 1 else "")
            elif key == "position":
                sk.root_position = _nums(path, line_no, toks[1:], 3, "root position")
            elif key == "orientation":
                sk.root_orientation = _nums(path, line_no, toks[1:], 3, "root orientation")
        elif section == ":bonedata":
            if key == "begin":
                bone = {"line": line_no, "dofs": [], "axis": np.zeros(3), "order": "XYZ"}
                in_limits = False
            elif key == "end":
                if bone is None:
                    raise MotionFileError(path, "'end' without 'begin'", line=line_no)
                if "name" not in bone:
                    raise MotionFileError(path, "bone without a name", line=bone["line"])
                for req in ("direction", "length"):
                    if req not in bone:
                        raise MotionFileError(path, f"bone {bone['name']!r} has no {req}", line=bone["line"])
                d = bone["direction"]
                norm = np.linalg.norm(d)
                sk.bones[bone["name"]] = Bone(
                    bone["name"],
                    d / norm if norm > 0 else d,
                    bone["length"],
                    bone["axis"],
                    bone["order"],
                    bone["dofs"],
                )
                bone = None
            elif bone is None:
                raise MotionFileError(path, f"{toks[0]!r} outside a begin/end bone block", line=line_no)
            elif key == "name":
                bone["name"] = " ".join(toks[1:])
            elif key == "direction":
                bone["direction"] = _nums(path, line_no, toks[1:], 3, "direction")
            elif key == "length":
                bone["length"] = float(_nums(path, line_no, toks[1:], 1, "length")[0])
            elif key == "axis":
                bone["axis"] = _nums(path, line_no, toks[1:], 3, "axis")
                bone["order"] = _axis_order(path, line_no, toks[4] if len(toks) > 4 else "XYZ")
            elif key == "dof":
                dofs = [t.lower() for t in toks[1:]]
                bad = [t for t in dofs if t not in _ROT_DOFS]
                if bad:
                    raise MotionFileError(
                        path,
                        f"bone dof {bad[0]!r} is not supported (keyposer reads rx, ry, rz)",
                        line=line_no,
                    )
                bone["dofs"] = dofs
            elif key == "limits":
                in_limits = True
            elif key in ("id", "bodymass", "cofmass") or (in_limits and line.startswith("(")):
                pass
            else:
                sk.warnings.append(f"{path.name} line {line_no}: bone field {toks[0]!r} ignored")
        elif section == ":hierarchy":
            if key in ("begin", "end"):
                continue
            parent = toks[0]
            for child in toks[1:]:
                if child not in sk.bones:
                    raise MotionFileError(
                        path, f"hierarchy names bone {child!r} that :bonedata lacks", line=line_no
                    )
                sk.children.setdefault(parent, []).append(child)
            if parent != "root" and parent not in sk.bones:
                raise MotionFileError(
                    path, f"hierarchy names bone {parent!r} that :bonedata lacks", line=line_no
                )
    if ":bonedata" not in seen or ":hierarchy" not in seen:
        raise MotionFileError(path, "not an ASF skeleton (no :bonedata or :hierarchy section)")
    if bone is not None:
        raise MotionFileError(path, "bone block without 'end' (file truncated?)", line=bone["line"])
    if not sk.root_order:
        sk.root_order = ["tx", "ty", "tz", "rx", "ry", "rz"]
    return sk


def _joint_order(sk: Skeleton) -> tuple[list[str], list[int]]:
    """Depth-first order of the joints (root first) and their parent indices."""
    names, parents = ["root"], [-1]
    stack = [(c, 0) for c in reversed(sk.children.get("root", []))]
    seen = {"root"}
    while stack:
        name, parent = stack.pop()
        if name in seen:
            raise MotionFileError(sk.path, f"bone {name!r} appears twice in the hierarchy (a cycle?)")
        seen.add(name)
        names.append(name)
        parents.append(parent)
        idx = len(names) - 1
        stack.extend((c, idx) for c in reversed(sk.children.get(name, [])))
    missing = [b for b in sk.bones if b not in seen]
    if missing:
        sk.warnings.append(f"bones not reachable from root, ignored: {', '.join(missing)}")
    return names, parents


def _fixed_axes(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Rotations about fixed axes applied in ``order`` (``R = R_last ... R_first``)."""
    return euler_to_quat(angles_deg[..., ::-1], order[::-1])


# -- AMC -------------------------------------------------------------------

_FIRST_TOKEN = re.compile(r"^[ \t]*(\S+)", re.MULTILINE)


def _amc_header(path: Path, lines: list[str]) -> tuple[int, bool]:
    """Index of the first data line, and whether angles are in degrees."""
    degrees = True
    for i, raw in enumerate(lines):
        s = raw.strip()
        if not s or s.startswith("#"):
            continue
        if s.startswith(":"):
            if s.upper().startswith(":RADIANS"):
                degrees = False
            continue
        return i, degrees
    raise MotionFileError(path, "AMC file has no frames")


def _frame_layout(path: Path, sk: Skeleton, lines: list[str], start: int) -> list[tuple[str, int]]:
    """Segments (name, value count) of the first frame, checked against the ASF."""
    if not lines[start].strip().isdigit():
        raise MotionFileError(path, "expected a frame number", line=start + 1)
    layout = []
    for i in range(start + 1, len(lines)):
        toks = lines[i].split()
        if not toks:
            continue
        if toks[0].isdigit() and len(toks) == 1:
            break
        name = toks[0]
        expected = len(sk.root_order) if name == "root" else None
        if name != "root":
            if name not in sk.bones:
                raise MotionFileError(
                    path, f"AMC names bone {name!r} which the ASF {sk.path.name} lacks", line=i + 1
                )
            expected = len(sk.bones[name].dofs)
        if len(toks) - 1 != expected:
            raise MotionFileError(
                path,
                f"bone {name!r} has {len(toks) - 1} values, the ASF gives it {expected} dofs",
                line=i + 1,
            )
        layout.append((name, expected))
    if not layout:
        raise MotionFileError(path, "first frame has no segments", line=start + 1)
    return layout


def _amc_values_fast(body: str, layout: list[tuple[str, int]]) -> np.ndarray | None:
    """All frames at once when every frame has the first frame's layout, else None."""
    per_frame = 1 + sum(1 + c for _, c in layout)
    tokens = body.split()
    if not tokens or len(tokens) % per_frame:
        return None
    table = np.array(tokens, dtype=object).reshape(-1, per_frame)
    col = 1
    num_cols: list[int] = []
    for name, count in layout:
        if not np.all(table[:, col] == name):
            return None
        num_cols.extend(range(col + 1, col + 1 + count))
        col += 1 + count
    try:
        np.asarray(table[:, 0], dtype=np.int64)
        return np.asarray(table[:, num_cols], dtype=np.float64)
    except (ValueError, OverflowError):  # the slow path finds the line at fault
        return None


def _amc_values_slow(
    path: Path, lines: list[str], start: int, layout: list[tuple[str, int]], warnings: list[str]
) -> np.ndarray:
    """Frame by frame, for files that are irregular: finds the line at fault.

    A last frame that stops early is dropped with a warning; any other
    irregularity is an error naming its line.
    """
    names = [n for n, _ in layout]
    counts = dict(layout)
    frames: list[list[float]] = []
    current: dict[str, list[float]] | None = None
    current_line = 0

    def close(final: bool) -> None:
        if current is None:
            return
        if list(current) != names:
            missing = [n for n in names if n not in current]
            if final and missing and list(current) == names[: len(current)]:
                warnings.append(
                    f"last frame (line {current_line}) is truncated (no {', '.join(missing)}): dropped"
                )
                return
            what = f"lacks {', '.join(missing)}" if missing else "has its segments out of order"
            raise MotionFileError(path, f"frame {what}", line=current_line)
        frames.append([v for n in names for v in current[n]])

    for i in range(start, len(lines)):
        toks = lines[i].split()
        if not toks:
            continue
        if len(toks) == 1 and toks[0].isdigit():
            close(False)
            current, current_line = {}, i + 1
            continue
        if current is None:
            raise MotionFileError(path, "expected a frame number", line=i + 1)
        name = toks[0]
        if name not in counts:
            raise MotionFileError(
                path,
                f"AMC names bone {name!r} which the ASF lacks or the first frame did not have",
                line=i + 1,
            )
        if name in current:
            raise MotionFileError(path, f"bone {name!r} appears twice in one frame", line=i + 1)
        if len(toks) - 1 != counts[name]:
            raise MotionFileError(
                path, f"bone {name!r} has {len(toks) - 1} values, expected {counts[name]}", line=i + 1
            )
        current[name] = [_num(path, i + 1, t) for t in toks[1:]]
    close(True)
    if not frames:
        raise MotionFileError(path, "AMC file has no complete frame")
    return np.asarray(frames, dtype=np.float64)


def read_amc(path: str | Path, skeleton: Skeleton, fps: float | None = None) -> Motion:
    """Read an AMC motion onto an ASF skeleton (``fps`` defaults to 120, CMU's rate)."""
    path = Path(path)
    text = _read_text(path)
    lines = text.split("\n")
    start, degrees = _amc_header(path, lines)
    layout = _frame_layout(path, skeleton, lines, start)
    warnings = list(skeleton.warnings)
    body = "\n".join(lines[start:])
    values = _amc_values_fast(body, layout)
    if values is None:
        values = _amc_values_slow(path, lines, start, layout, warnings)
    bad = ~np.isfinite(values)
    if bad.any():
        frame = int(np.argmax(bad.any(axis=1)))
        raise MotionFileError(path, "a value is not finite (NaN or infinity)", frame=frame)
    return _to_motion(path, skeleton, layout, values, degrees, fps, warnings)


def _to_motion(
    path: Path,
    sk: Skeleton,
    layout: list[tuple[str, int]],
    values: np.ndarray,
    degrees: bool,
    fps: float | None,
    warnings: list[str],
) -> Motion:
    names, parents = _joint_order(sk)
    n, j = values.shape[0], len(names)
    col_of: dict[str, int] = {}
    col = 0
    for name, count in layout:
        col_of[name] = col
        col += count
    to_deg = 1.0 if degrees else 180.0 / np.pi
    axis_scale = 1.0 if sk.angle_deg else 180.0 / np.pi

    offsets = np.zeros((j, 3))
    vectors = np.zeros((j, 3))
    c_quats = np.zeros((j, 4))
    c_quats[:, 3] = 1.0
    for k, name in enumerate(names[1:], start=1):
        b = sk.bones[name]
        vectors[k] = b.direction * b.length
        c_quats[k] = _fixed_axes(b.axis * axis_scale, b.axis_order)
    for k in range(1, j):
        offsets[k] = vectors[parents[k]]  # the root's "vector" is zero

    m_quats = np.zeros((n, j, 4))
    m_quats[..., 3] = 1.0
    # Root: translation and rotation channels in the ASF's root order.
    root_translation = np.broadcast_to(sk.root_position, (n, 3)).copy()
    if "root" in col_of:
        base = col_of["root"]
        rot_axes = "".join(_ROT_DOFS[c] for c in sk.root_order if c in _ROT_DOFS)
        rot_cols = [base + i for i, c in enumerate(sk.root_order) if c in _ROT_DOFS]
        for i, c in enumerate(sk.root_order):
            if c in _POS_DOFS:
                root_translation[:, _POS_DOFS[c]] += values[:, base + i]
        if rot_axes:
            m_quats[:, 0] = _fixed_axes(values[:, rot_cols] * to_deg, rot_axes)
    c_quats[0] = _fixed_axes(sk.root_orientation * axis_scale, sk.root_axis)
    # Bones, grouped by dof order so each group converts in one call.
    groups: dict[str, list[int]] = {}
    absent = []
    for k, name in enumerate(names[1:], start=1):
        dofs = sk.bones[name].dofs
        if not dofs:
            continue
        if name not in col_of:
            absent.append(name)
            continue
        groups.setdefault("".join(_ROT_DOFS[d] for d in dofs), []).append(k)
    if absent:
        warnings.append(f"AMC has no values for bones {', '.join(absent)}: held at rest")
    for order, joints in groups.items():
        cols = np.array([[col_of[names[k]] + i for i in range(len(order))] for k in joints])
        m_quats[:, joints] = _fixed_axes(values[:, cols] * to_deg, order)
    rotations = quat_mul(c_quats[None], quat_mul(m_quats, quat_conj(c_quats)[None]))

    leaves = [k for k in range(1, j) if k not in set(parents)]
    unit_known = sk.length_unit is not None and abs(sk.length_unit - CMU_LENGTH) < 1e-9
    return Motion(
        joint_names=names,
        parents=np.asarray(parents),
        offsets=offsets,
        rotations=sign_consistent(rotations),
        root_translation=root_translation,
        fps=float(fps) if fps else DEFAULT_AMC_FPS,
        end_sites=np.asarray(leaves, dtype=np.intp),
        end_offsets=vectors[leaves].reshape(-1, 3),
        unit="inch/0.45" if unit_known else None,
        mm_per_unit=CMU_MM_PER_UNIT if unit_known else None,
        source=str(path),
        format="asf/amc",
        point_joints=np.arange(j, dtype=np.intp),
        point_offsets=vectors,
        warnings=warnings,
    )


# -- finding the skeleton --------------------------------------------------

_SUBJECT = re.compile(r"^([^_\-. ]+)")


def find_asf(amc: str | Path) -> Path:
    """The ASF skeleton for an AMC file, found beside it (see :func:`find_asf_and_rule`)."""
    return find_asf_and_rule(amc)[0]


def find_asf_and_rule(amc: str | Path) -> tuple[Path, str | None]:
    """The ASF skeleton for an AMC file, found beside it, and a warning when the rule was weak.

    Tried in order: the same file name; the one ASF with the same subject
    prefix (CMU: ``07_01-walk.amc`` -> ``07-walk.asf``); the ASF whose name is
    the longest prefix of the AMC's (``charleston1.amc`` -> ``charleston.asf``);
    the only ASF in the folder, with a warning, unless both names carry CMU
    subject numbers that differ (``03_01.amc`` is never paired with ``07.asf``).
    """
    amc = Path(amc)
    folder = amc.parent if str(amc.parent) else Path(".")
    try:
        asfs = sorted(p for p in folder.iterdir() if p.suffix.lower() == ".asf" and p.is_file())
    except OSError as e:
        raise MotionFileError(
            amc, f"cannot list the folder to find its ASF skeleton: {e.strerror or e}"
        ) from None
    stem = amc.stem.lower()
    same = [p for p in asfs if p.stem.lower() == stem]
    if same:
        return same[0], None
    subject = _SUBJECT.match(stem)
    if subject:
        matches = [
            p for p in asfs if (m := _SUBJECT.match(p.stem.lower())) and m.group(1) == subject.group(1)
        ]
        if len(matches) == 1:
            return matches[0], None
    prefixes = [p for p in asfs if stem.startswith(p.stem.lower())]
    if prefixes:
        return max(prefixes, key=lambda p: len(p.stem)), None
    other = _SUBJECT.match(asfs[0].stem.lower()) if len(asfs) == 1 else None
    cmu_mismatch = (
        subject is not None
        and other is not None
        and subject.group(1).isdigit()
        and other.group(1).isdigit()
        and subject.group(1) != other.group(1)
    )
    if len(asfs) == 1 and not cmu_mismatch:
        return asfs[0], (
            f"skeleton {asfs[0].name} paired only because it is the one ASF in the folder; "
            "pass --asf to be sure"
        )
    tried = (
        f"same name ({amc.stem}.asf), same subject prefix "
        f"({subject.group(1) if subject else '?'}*.asf), an ASF named as a prefix of the file, "
        f"the only ASF in {folder}"
    )
    found = f"found {len(asfs)} ASF files there" if asfs else "found no ASF file there"
    if cmu_mismatch:
        found = f"the one ASF there, {asfs[0].name}, is another CMU subject's"
    raise MotionFileError(amc, f"no skeleton found: tried {tried}; {found}. Pass one with --asf PATH")


def read_asfamc(amc: str | Path, asf: str | Path | None = None, fps: float | None = None) -> Motion:
    """Read an AMC file with its ASF (found beside it unless given)."""
    weak = None
    if asf is not None:
        asf_path = Path(asf)
    else:
        asf_path, weak = find_asf_and_rule(amc)
    motion = read_amc(amc, read_asf(asf_path), fps=fps)
    motion.skeleton_source = str(asf_path)
    if weak:
        motion.warnings.append(weak)
    return motion
