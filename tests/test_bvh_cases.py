"""BVH edge cases, each on a tiny file written by the test."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

import keyposer
from keyposer.errors import MotionFileError

HEADER = """HIERARCHY
ROOT {root}
{{
\tOFFSET 0 10 0
\tCHANNELS 6 Xposition Yposition Zposition {root_rot}
\tJOINT {child}
\t{{
\t\tOFFSET\t0\t5\t0
\t\tCHANNELS {child_n} {child_ch}
\t\tEnd Site
\t\t{{
\t\t\tOFFSET 0 2 0
\t\t}}
\t}}
}}
MOTION
Frames: {frames}
Frame Time: {ftime}
"""


def bvh(
    tmp_path,
    rows,
    root="Hips",
    child="Chest",
    root_rot="Zrotation Xrotation Yrotation",
    child_ch="Yrotation Zrotation Xrotation",
    frames=None,
    ftime=".0083333",
    newline="\n",
    name="t.bvh",
):
    child_n = len(child_ch.split())
    text = HEADER.format(
        root=root, child=child, root_rot=root_rot, child_ch=child_ch, child_n=child_n,
        frames=len(rows) if frames is None else frames, ftime=ftime,
    )  # fmt: skip
    text += "\n".join(" ".join(str(v) for v in r) for r in rows) + "\n"
    path = tmp_path / name
    path.write_bytes(text.replace("\n", newline).encode())
    return path


ROWS = [[1, 2, 3, 10, 20, 30, 5, 15, 25], [1.5, 2, 3, 12, 22, 32, 6, 16, 26]]


def test_channel_order_and_frame_time(tmp_path):
    m = keyposer.load(bvh(tmp_path, ROWS))
    assert m.fps == pytest.approx(1 / 0.0083333)
    assert m.n_frames == 2 and m.joint_names == ["Hips", "Chest"]
    # root rotation: Zrotation Xrotation Yrotation = intrinsic ZXY
    ref = Rotation.from_euler("ZXY", [10, 20, 30], degrees=True).as_quat()
    assert abs(np.dot(m.rotations[0, 0], ref)) == pytest.approx(1.0)
    ref = Rotation.from_euler("YZX", [5, 15, 25], degrees=True).as_quat()
    assert abs(np.dot(m.rotations[0, 1], ref)) == pytest.approx(1.0)
    assert np.allclose(m.root_translation[1], [1.5, 2, 3])
    pos = m.fk(end_sites=True)
    r0 = Rotation.from_euler("ZXY", [10, 20, 30], degrees=True)
    assert np.allclose(pos[0, 1], [1, 2, 3] + r0.apply([0, 5, 0]))


def test_position_channels_on_a_joint_replace_its_offset(tmp_path):
    rows = [[0, 0, 0, 0, 0, 0, 7, 8, 9, 0, 0, 0]]
    m = keyposer.load(
        bvh(tmp_path, rows, child_ch="Xposition Yposition Zposition Zrotation Yrotation Xrotation")
    )
    assert np.allclose(m.fk()[0, 1], [7, 8, 9])
    out = tmp_path / "w.bvh"
    keyposer.save_bvh(m, out)
    assert np.allclose(keyposer.load(out).fk(), m.fk())


def test_crlf_lf_mixed_tabs_and_odd_names(tmp_path):
    p = bvh(tmp_path, ROWS, root="mixamorig:Hips", child="Left Upper Arm", newline="\r\n")
    text = p.read_bytes().replace(b"MOTION\r\n", b"MOTION\n")  # one LF-only line among CRLF
    p.write_bytes(text.replace(b"Frames: 2", b"Frames:\t2"))
    m = keyposer.load(p)
    assert m.joint_names == ["mixamorig:Hips", "Left Upper Arm"] and m.n_frames == 2


def test_header_count_disagreeing_with_data_warns(tmp_path):
    m = keyposer.load(bvh(tmp_path, ROWS, frames=5))
    assert m.n_frames == 2 and "Frames: 5" in m.warnings[0]


def test_truncated_last_row_is_dropped_with_warning(tmp_path):
    rows = [*ROWS, [1, 2, 3, 4]]
    m = keyposer.load(bvh(tmp_path, rows, frames=3))
    assert m.n_frames == 2
    assert any("truncated" in w for w in m.warnings)


def test_huge_declared_frame_count_does_not_allocate(tmp_path):
    m = keyposer.load(bvh(tmp_path, ROWS, frames=1_000_000_000))
    assert m.n_frames == 2


def test_several_roots_is_a_clear_error(tmp_path):
    p = bvh(tmp_path, ROWS)
    text = p.read_text().replace("MOTION", "ROOT Other\n{\n\tOFFSET 0 0 0\n\tCHANNELS 0\n}\nMOTION")
    p.write_text(text)
    with pytest.raises(MotionFileError, match="several ROOT"):
        keyposer.load(p)


@pytest.mark.parametrize(
    ("mutate", "message"),
    [
        (lambda t: t[: t.index("MOTION")], "no MOTION"),
        (lambda t: t[: len(t) // 3], "line 5: unknown channel 'Yrot'"),
        (lambda t: t.replace("2 3 10", "2 abc 10", 1), "not a number"),
        (lambda t: t.replace("2 3 10", "2 nan 10", 1), "not finite"),
        (lambda t: t.replace("\t}\n}", "\t}\n", 1), "missing '}'"),
        (lambda t: t.replace("CHANNELS 6", "CHANNELS 5", 1), "CHANNELS says 5"),
        (lambda t: t.replace(" 25\n", " 25 99\n", 1), "values"),
        (lambda t: t.split("Frame Time: .0083333\n")[0] + "Frame Time: .0083333\n", "no frames"),
        (lambda t: t.replace("Frame Time: .0083333", "Frame Time: 0"), "positive"),
        (lambda t: t.replace("OFFSET 0 10 0", "OFFSET 0 x 0"), "not a number"),
        (lambda t: "hello world\n", "not a BVH"),
    ],
)
def test_malformed_bvh_gives_one_clear_error(tmp_path, mutate, message):
    p = bvh(tmp_path, ROWS)
    p.write_text(mutate(p.read_text()))
    with pytest.raises(MotionFileError, match=message) as e:
        keyposer.load(p)
    assert str(p) in str(e.value)


def test_a_chain_deeper_than_the_recursion_limit_writes_and_reads_back(tmp_path):
    import sys

    import keyposer
    from keyposer import Motion

    joints = sys.getrecursionlimit() + 500
    offsets = np.tile([0.0, 1.0, 0.0], (joints, 1))
    offsets[5, 0] = 1.5e-11  # conversion noise: written as 0
    m = Motion.from_arrays(
        np.arange(joints) - 1, offsets, np.zeros((3, 3)), 120, euler_degrees=np.zeros((3, joints, 3))
    )
    path = tmp_path / "deep.bvh"
    keyposer.save_bvh(m, path)
    text = path.read_text()
    assert "e-11" not in text and "Frame Time: 0.00833333333333" in text
    back = keyposer.load(path)
    assert back.n_joints == joints and np.array_equal(back.parents, m.parents)
    assert back.fps == pytest.approx(120, rel=1e-10)
