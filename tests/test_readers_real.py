"""Every real motion file loads, with the frame counts SOURCES.md states."""

from __future__ import annotations

import csv

import numpy as np
import pytest

import keyposer
from keyposer.errors import MotionFileError
from keyposer.io import find_asf


def test_every_real_file_with_a_skeleton_loads(real_files):
    loaded = 0
    for f in real_files:
        m = keyposer.load(f.path, asf=f.asf)
        assert m.n_frames > 0 and np.isfinite(m.points()).all(), f.relative
        if isinstance(m, keyposer.MarkerMotion):
            continue  # tests/test_c3d.py checks the markers
        assert np.allclose(np.linalg.norm(m.rotations, axis=-1), 1.0), f.relative
        assert np.all(np.sum(m.rotations[1:] * m.rotations[:-1], axis=-1) >= 0), f.relative
        assert f.frames is not None, f"{f.relative} missing from SOURCES.md"
        if m.n_frames != f.frames:
            # Only where SOURCES.md notes a quirk, and always with a warning.
            assert "QUIRK" in f.notes, (f.relative, m.n_frames, f.frames)
            assert m.warnings, f.relative
            assert abs(m.n_frames - f.frames) == 1
        loaded += 1
    assert loaded >= 40


def test_quirky_files_warn(data):
    boxing = keyposer.load(data / "other_bvh__assimp_via_keenon_nimblephysics/Boxing_Toes.bvh")
    assert boxing.n_frames == 3070 and "3069" in boxing.warnings[0]
    walk = keyposer.load(data / "cmu_asfamc__Visdoom_mocapPlayer/07_12-walk.amc")
    assert walk.n_frames == 244 and "truncated" in walk.warnings[0]


def test_fk_matches_bvh_toolbox_world_positions(data):
    folder = data / "peer_tests__OlafHaag_bvh-toolbox"
    m = keyposer.load(folder / "walk01.bvh")
    with open(folder / "walk01_pos.csv", newline="") as fh:
        rows = list(csv.reader(fh))
    header = [h.strip() for h in rows[0]]
    expected = np.array([[float(x) for x in r] for r in rows[1:]])
    pos = m.fk(end_sites=True)
    names = list(m.joint_names) + [m.joint_names[k] + "_End" for k in m.end_sites]
    assert len(names) * 3 + 1 == len(header)
    for i, name in enumerate(names):
        cols = [header.index(f"{name}.{a}") for a in "xyz"]
        assert np.abs(pos[:, i] - expected[:, cols]).max() < 1e-4, name


def test_cmu_01_01_amc_agrees_with_its_bvh_conversion(data):
    """The cgspeed BVH of CMU 01_01 against the original ASF/AMC.

    The converter (1) adds a leading rest frame, and (2) drops the bone vectors
    of thorax (the BVH Neck/LeftShoulder/RightShoulder have OFFSET 0) and of
    lwrist/rwrist (LeftFingerBase/LThumb/RightFingerBase/RThumb OFFSET 0). With
    the rest frame skipped and those offsets restored from the ASF, every joint
    agrees to float precision.
    """
    amc = keyposer.load(data / "cmu_asfamc__facebookresearch_fairmotion/01_01.amc")
    bvh = keyposer.load(data / "cmu_bvh__facebookresearch_fairmotion/01_01.bvh")
    assert bvh.n_frames == amc.n_frames + 1
    dropped = (np.abs(bvh.offsets).sum(1) == 0) & (np.abs(amc.offsets).sum(1) > 0)
    assert [bvh.joint_names[k] for k in np.flatnonzero(dropped)] == [
        "Neck", "LeftShoulder", "LeftFingerBase", "LThumb", "RightShoulder", "RightFingerBase", "RThumb",
    ]  # fmt: skip
    pa, pb = amc.fk(), bvh.fk()[1:]
    affected = dropped.copy()
    for k in range(1, amc.n_joints):  # a joint below a dropped vector moves too
        affected[k] |= affected[amc.parents[k]]
    untouched = np.flatnonzero(~affected)
    assert len(untouched) == 14  # legs, hips and spine up to the thorax
    assert np.abs(pa[:, untouched] - pb[:, untouched]).max() < 1e-4
    bvh.offsets[dropped] = amc.offsets[dropped]
    err = np.linalg.norm(amc.fk() - bvh.fk()[1:], axis=-1).max()
    assert err < 1e-5 * amc.height()


def test_cmu_unit_is_known_in_mm(data):
    m = keyposer.load(data / "cmu_asfamc__facebookresearch_fairmotion/01_01.amc")
    assert m.mm_per_unit == pytest.approx(25.4 / 0.45)
    assert 1400 < m.height() * m.mm_per_unit < 1900  # an adult, in millimetres
    other = keyposer.load(data / "peer_tests__zumpchke_amcparser/walking.amc")
    assert other.mm_per_unit is None and other.unit is None


@pytest.mark.parametrize(
    ("amc", "asf"),
    [
        ("cmu_asfamc__Visdoom_mocapPlayer/07_01-walk.amc", "07-walk.asf"),
        ("cmu_asfamc__facebookresearch_fairmotion/01_01.amc", "01.asf"),
        ("cmu_asfamc__gsimchoni_mocap/charleston2.amc", "charleston.asf"),
        ("other_asfamc__nabirdinani_Motion-Capture/Forrest.Wave.AMC", "Forrest.ASF"),
        ("peer_tests__zumpchke_amcparser/walking.amc", "skeleton.asf"),
        ("hdm05__yz-cnsdqz_dynamic_clustering/HDM_dg_06-03_03_120.amc", "HDM_dg.asf"),
    ],
)
def test_skeleton_found_beside_amc(data, amc, asf):
    assert find_asf(data / amc).name == asf


def test_missing_skeleton_names_what_was_tried(data):
    with pytest.raises(MotionFileError, match="no skeleton found: tried same name") as e:
        keyposer.load(data / "cmu_asfamc__Visdoom_mocapPlayer/03_01-walk on uneven terrain.amc")
    assert "--asf" in str(e.value)


@pytest.mark.parametrize(
    "rel",
    [
        "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh",
        "bandai_namco__BandaiNamcoResearchInc_Bandai-Namco-Research-Motiondataset/dataset-1_bow_normal_001.bvh",
        "peer_tests__20tab_bvh-python/test_freebvh.bvh",
        "cmu_asfamc__Visdoom_mocapPlayer/09_06-run.amc",
    ],
)
def test_write_read_round_trip(data, tmp_path, rel):
    m = keyposer.load(data / rel)
    out = tmp_path / "out.bvh"
    keyposer.save_bvh(m, out)
    back = keyposer.load(out)
    assert back.n_frames == m.n_frames and back.joint_names == m.joint_names
    tol = 1e-4 * m.height()
    assert np.abs(back.fk(end_sites=True) - m.fk(end_sites=True)).max() < tol
    # a chosen subset of frames, in order
    frames = np.array([0, 3, m.n_frames - 1])
    keyposer.save_bvh(m, out, frames=frames)
    sub = keyposer.load(out)
    assert sub.n_frames == 3
    assert np.abs(sub.fk() - m.fk()[frames]).max() < tol


def test_bandai_heights_are_plausible_and_the_body_starts_below_the_dummy_root(data):
    """Bandai's rest pose lies sideways and its head End Site has zero length: the height comes from
    the motion (the body standing up) with the head top restored, and the static joint_Root is no body."""
    from keyposer.report.figures import display_centre, display_points, skeleton_edges

    files = sorted(
        (data / "bandai_namco__BandaiNamcoResearchInc_Bandai-Namco-Research-Motiondataset").glob("*.bvh")
    )
    assert len(files) >= 8
    heights = []
    for path in files:
        m = keyposer.load(path)
        assert m.joint_names[m.body_root] == "Hips"
        edges = skeleton_edges(m)
        assert all(p != 0 for p, _ in edges)  # no bone from joint_Root (at the origin) to the hips
        pts = display_points(m[:3])
        assert np.allclose(display_centre(m, pts), pts[:, m.body_root])
        heights.append(m.height())
    # Bandai's files are in centimetres: every height within 5% of an adult stature (150-190 cm)
    assert all(0.95 * 150 <= h <= 1.05 * 190 for h in heights), heights
    assert max(heights) / min(heights) < 1.1  # the same kind of actor, whatever the take


def test_skeletons_without_a_dummy_root_start_at_their_root(data):
    m = keyposer.load(data / "cmu_bvh__SheffieldML_GPmat/10_01.bvh")
    assert m.body_root == 0


def test_skip_rest_pose_drops_the_t_pose_and_the_jump_out_of_it(data, tmp_path):
    import json

    from click.testing import CliRunner

    from keyposer.cli import main
    from keyposer.io import Reading
    from keyposer.rest_pose import rest_pose_lead_in

    cases = {  # CMU BVH conversions: a T-pose frame, then a jump (01_03) or a 4-frame blend (10_01)
        "cmu_bvh__assimp_via_keenon_nimblephysics/01_03.bvh": 1,
        "cmu_bvh__SheffieldML_GPmat/10_01.bvh": 5,
    }
    for rel, lead in cases.items():
        m = keyposer.load(data / rel)
        assert rest_pose_lead_in(m) == lead
        part = Reading(skip_rest_pose=True).load(data / rel)
        assert part.n_frames == m.n_frames - lead and part.first_frame == lead
        assert f"frames 0 to {lead - 1}" in part.warnings[-1]
    for rel in ("cmu_bvh__yuki-koyama_bvh11/131_01.bvh", "cmu_asfamc__Visdoom_mocapPlayer/07_01-walk.amc"):
        assert rest_pose_lead_in(keyposer.load(data / rel)) == 0  # no T-pose: nothing dropped
    keys = tmp_path / "k.json"
    run = CliRunner().invoke(
        main,
        [
            "extract",
            str(data / "cmu_bvh__assimp_via_keenon_nimblephysics/01_03.bvh"),
            "--skip-rest-pose",
            "-o",
            str(keys),
        ],
    )
    assert run.exit_code == 0 and "dropped a rest-pose lead-in: frames 0 to 0" in run.output
    doc = json.loads(keys.read_text())
    assert doc["first_frame"] == 1 and doc["file_frame_numbers"][0] == 1
    assert any("rest-pose" in w for w in doc["warnings"])


def test_joints_and_ignore_joints_choose_the_error_points(data):
    from keyposer.io import Reading

    path = data / "cmu_asfamc__Visdoom_mocapPlayer/07_01-walk.amc"
    full = keyposer.load(path)
    legs = Reading(joints="*femur*,*tibia*,*foot*,*toes*").load(path)
    assert 0 < len(legs.point_names) < len(full.point_names)
    assert all(any(k in n for k in ("femur", "tibia", "foot", "toes")) for n in legs.point_names)
    assert legs.n_joints == full.n_joints  # the skeleton is whole: only what is measured changes
    no_toes = Reading(ignore_joints="*toes*").load(path)
    assert [n for n in full.point_names if "toes" not in n] == no_toes.point_names
    assert np.allclose(
        no_toes.points(), full.points()[:, [i for i, n in enumerate(full.point_names) if "toes" not in n]]
    )
    # the keys are chosen for the points that matter, and only they are measured
    k = 20
    legs_keys = keyposer.extract(legs, "near-optimal", count=k).keyframes
    all_keys = keyposer.extract(full, "near-optimal", count=k).keyframes
    assert list(legs_keys) != list(all_keys)
    measured = keyposer.evaluate(legs, legs_keys)
    assert measured.per_point is not None and measured.per_point.names == legs.point_names
    with pytest.raises(MotionFileError, match="matches no error point"):
        Reading(joints="*tail*").load(path)
    with pytest.raises(MotionFileError, match="leave no error point"):
        Reading(ignore_joints="*").load(path)


def test_weighted_error_points_count_by_their_weight(data):
    from keyposer.io import Reading

    path = data / "cmu_asfamc__Visdoom_mocapPlayer/07_01-walk.amc"
    full = keyposer.load(path)
    light = Reading(joints="*,*toes*=0.25").load(path)  # every point, the toes at a quarter
    assert light.point_names == full.point_names
    w = light.point_weights
    assert w is not None and set(w[[i for i, n in enumerate(full.point_names) if "toes" in n]]) == {0.25}
    keys = keyposer.extract(full, "uniform", count=12).keyframes
    dist = np.linalg.norm(keyposer.reconstruct(full, keys).points() - full.points(), axis=-1)
    weighted = keyposer.evaluate(light, keys)
    assert weighted.mean_position_error == pytest.approx(float(((dist * w).sum(axis=1) / w.sum()).mean()))
    assert weighted.per_point.mean == pytest.approx(dist.mean(axis=0))  # each point's own figure unweighted
    assert list(keyposer.extract(light, "near-optimal", count=12).keyframes) != list(
        keyposer.extract(full, "near-optimal", count=12).keyframes
    )
    with pytest.raises(MotionFileError, match="a weight is a number"):
        Reading(joints="*toes*=-1").load(path)


def test_isodata_and_kmeans_weigh_joints_by_the_error_points_kept(data):
    """``weights=subtree`` counts the error points in each joint's subtree: by default one per
    joint (the subtree size, the paper's weights), with --joints the points kept, by weight."""
    from keyposer.io import Reading
    from keyposer.methods.features import joint_weights

    path = data / "cmu_asfamc__Visdoom_mocapPlayer/07_01-walk.amc"
    full = keyposer.load(path)
    assert np.array_equal(full.subtree_point_weights(), full.subtree_sizes())
    light = Reading(joints="*,*toes*=0.25").load(path)
    toes = [j for j, n in enumerate(full.joint_names) if "toes" in n]
    feet = [full.parents[j] for j in toes]
    # a toe joint carries only its own point, at a quarter; each foot its own and its toe's
    counted = light.subtree_point_weights()
    assert counted[toes] == pytest.approx([0.25, 0.25]) and counted[feet] == pytest.approx([1.25, 1.25])
    assert counted[0] == pytest.approx(full.n_joints - 2 * 0.75)
    assert joint_weights(light) == pytest.approx(counted / counted.sum())
    no_legs = Reading(ignore_joints="*femur*,*tibia*,*foot*,*toes*").load(path)
    legs = [
        j for j, n in enumerate(full.joint_names) if any(k in n for k in ("femur", "tibia", "foot", "toes"))
    ]
    assert np.all(joint_weights(no_legs)[legs] == 0)
    for method in ("isodata", "kmeans"):
        kept = keyposer.extract(no_legs, method, count=12).keyframes
        assert list(kept) != list(keyposer.extract(full, method, count=12).keyframes), method
