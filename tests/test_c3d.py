"""C3D marker files: the shared files as SOURCES.md describes them, ezc3d as the oracle."""

from __future__ import annotations

import re
import warnings

import numpy as np
import pytest
from click.testing import CliRunner

import keyposer
from keyposer.cli import main
from keyposer.errors import MotionFileError

HDM = "hdm05__yz-cnsdqz_dynamic_clustering/HDM_dg_06-03_03_120"


def c3d_facts(data):
    """``relative path -> (markers, frames, fps, first frame)`` from SOURCES.md."""
    facts = {}
    for line in (data / "SOURCES.md").read_text().splitlines():
        m = re.match(r"^\|\s*`([^`]+\.c3d)`\s*\|(.*)\|\s*$", line)
        if not m:
            continue
        cells = [c.strip() for c in m.group(2).split("|")]
        notes = cells[-1]
        first = re.search(r"frames (\d+)-(\d+)", notes)
        facts[m.group(1)] = (
            int(re.search(r"(\d+) 3D points", notes).group(1)),
            int(cells[3]),
            float(cells[4]),
            int(first.group(1)),
        )
    return facts


def test_shared_c3d_files_match_sources_md(data):
    facts = c3d_facts(data)
    assert len(facts) == 7
    for rel, (markers, frames, fps, first) in facts.items():
        m = keyposer.load(data / rel)
        left_out = [w for w in m.warnings if "missing in every frame" in w]
        dropped = int(left_out[0].split()[0]) if left_out else 0
        assert (
            isinstance(m, keyposer.MarkerMotion)
            and m.format == "c3d"
            and m.unit == "mm"
            and m.mm_per_unit == 1.0
        ), rel
        assert m.n_markers + dropped == markers, rel
        assert (m.n_frames, m.fps, m.first_frame) == (frames, fps, first), rel
        assert 1000 < m.height() < 2000, (rel, m.height())  # a person, in mm
        if rel.endswith(("JA1Gait35.c3d", "trial2.c3d")):
            assert any("analog channels ignored" in w for w in m.warnings), rel


def test_positions_agree_with_ezc3d(data):
    ezc3d = pytest.importorskip("ezc3d")
    for rel in c3d_facts(data):
        m = keyposer.load(data / rel)
        ref = ezc3d.c3d(str(data / rel))
        labels = [s.strip() for s in ref["parameters"]["POINT"]["LABELS"]["value"]]
        pts = ref["data"]["points"][:3].transpose(2, 1, 0)  # (N, M, 3)
        ours = m.points()
        for j, name in enumerate(m.marker_names):
            k = labels.index(name)
            valid = m.point_mask[:, j]
            expected = pts[valid, k]
            tol = 1e-6 * np.abs(expected).max() + 1e-3  # float32 storage, and int16 files' scale
            assert np.abs(ours[valid, j] - expected).max() <= tol, (rel, name)


def test_gaps_are_filled_for_computing_and_left_out_of_errors(data):
    m = keyposer.load(data / "c3d_gait__keenon_nimblephysics/nick_freeform_001.c3d")
    mask = m.point_mask
    assert not mask.all() and np.isfinite(m.points()).all()
    assert any("missing in every frame" in w for w in m.warnings)
    # every frame as a key: zero error wherever a sample was measured
    assert keyposer.evaluate(m, np.arange(m.n_frames)).to_dict()["mean_position_error"] == pytest.approx(
        0, abs=1e-9
    )
    ev = keyposer.evaluate(m, [0, m.n_frames - 1]).to_dict()
    assert ev["mean_angle_error_deg"] is None and ev["mean_position_error_mm"] > 0


def test_a_sample_at_the_origin_is_missing_whatever_its_residual(data, tmp_path):
    """JA1Gait35's RTOE sits at (0, 0, 0) on its last frame with a valid residual: a dropout."""
    m = keyposer.load(data / "c3d_gait__keenon_nimblephysics/JA1Gait35.c3d")
    toe = m.marker_names.index("RTOE")
    assert not m.point_mask[-1, toe] and m.point_mask[:-1, toe].all()
    assert np.abs(m.positions[-1, toe] - m.positions[-2, toe]).max() < 20  # held, not a 6.5 m jump
    frames = [np.array([[100.0, 200.0, 300.0, 0.0, 0.0], [1.0, 2.0, 3.0, 0.0, 0.0]]) for _ in range(4)]
    frames[2] = np.array([[0.0, 0.0, 0.0, 0.0, 0.0], [1.0, 2.0, 3.0, 0.0, 0.0]])
    path = tmp_path / "origin.c3d"
    _write_c3d(path, frames)
    m = keyposer.load(path)
    assert m.point_mask[:, 0].tolist() == [True, True, False, True] and m.point_mask[:, 1].all()
    assert m.positions[2, 0].tolist() == pytest.approx([100.0, 200.0, 300.0])


@pytest.mark.parametrize("method", sorted(keyposer.METHODS))
def test_every_method_works_on_markers(data, method):
    m = keyposer.load(data / (HDM + ".c3d"))
    r = keyposer.extract(m, method, count=12)
    assert len(r.keyframes) == 12 and r.keyframes[0] == 0 and r.keyframes[-1] == m.n_frames - 1


def test_amc_and_c3d_of_the_same_clip_give_key_frames_at_similar_times(data):
    """HDM05 clip as ASF/AMC and as C3D: measured agreement, asserted loosely.

    At 10 keys near-optimal picks frames within one frame of each other in the
    two files (measured); the test allows three. isodata agrees less (median 5
    frames, worst 45: rotations and marker positions are different features),
    and is not asserted.
    """
    amc = keyposer.load(data / (HDM + ".amc"))
    c3d = keyposer.load(data / (HDM + ".c3d"))
    assert amc.n_frames == c3d.n_frames == 202
    ka = keyposer.extract(amc, "near-optimal", count=10).keyframes
    kc = keyposer.extract(c3d, "near-optimal", count=10).keyframes
    assert np.abs(kc - ka).max() <= 3, (ka, kc)


def _write_c3d(path, frames, rate=100.0):
    import c3d

    writer = c3d.Writer(point_rate=rate)
    writer.add_frames([(p, np.array([[]])) for p in frames])
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        with open(path, "wb") as fh:
            writer.write(fh)


@pytest.mark.parametrize(
    ("make", "message"),
    [
        ("bad_key", "header key byte"),
        ("past_end", "parameter block"),
        ("tiny", "shorter than its 512-byte header"),
        ("no_markers", "no 3D points"),
        ("all_missing", "every marker sample is missing"),
    ],
)
def test_broken_c3d_files_give_one_clear_error(data, tmp_path, make, message):
    path = tmp_path / "bad.c3d"
    good = (data / (HDM + ".c3d")).read_bytes()
    if make == "bad_key":
        path.write_bytes(good[:1] + b"\x00" + good[2:])
    elif make == "past_end":
        path.write_bytes(bytes([200]) + good[1:600])
    elif make == "tiny":
        path.write_bytes(good[:100])
    elif make == "no_markers":
        _write_c3d(path, [np.zeros((0, 5))] * 5)
    elif make == "all_missing":
        p = np.zeros((3, 5))
        p[:, 3] = -1
        _write_c3d(path, [p] * 5)
    else:
        path.write_bytes(good[: len(good) // 2])
    with pytest.raises(MotionFileError, match=message) as e:
        keyposer.load(path)
    assert str(path) in str(e.value)
    r = CliRunner().invoke(main, ["info", str(path)])
    assert r.exit_code == 2 and "Traceback" not in r.output


def test_truncated_c3d_keeps_its_complete_frames_and_warns(data, tmp_path):
    good = (data / (HDM + ".c3d")).read_bytes()
    path = tmp_path / "cut.c3d"
    path.write_bytes(good[: len(good) // 2])
    m = keyposer.load(path)
    assert 0 < m.n_frames < 202 and any("truncated" in w for w in m.warnings)


def test_cli_and_batch_take_c3d(data, tmp_path):
    c3d = data / (HDM + ".c3d")
    r = CliRunner().invoke(main, ["info", str(c3d), "--json"])
    assert r.exit_code == 0 and '"first_frame": 2925' in r.output and '"markers": 44' in r.output
    out = tmp_path / "report"
    r = CliRunner().invoke(main, ["report", str(c3d), "-o", str(out), "--method", "near-optimal"])
    assert r.exit_code == 0, r.output
    assert (out / "poses.png").is_file() and '"dots": true' in (out / "data.js").read_text()
    from keyposer.batch import run_batch

    res = run_batch(
        [data / "cmu_c3d__keenon_nimblephysics", data / "c3d_gait__keenon_nimblephysics"],
        tmp_path / "b",
        keyposer.Request("isodata"),
        workers=1,
    )
    assert [r["status"] for r in res.rows] == ["ok"] * 6, [r["error"] for r in res.rows]
