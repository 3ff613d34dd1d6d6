"""The paper's method: synthetic structure, each rule in isolation, real files."""

from __future__ import annotations

import itertools
import warnings

import numpy as np
import pytest

import keyposer
from keyposer.methods import isodata as iso
from keyposer.motion import Motion
from keyposer.rotations import euler_to_quat


def still_poses_motion(
    poses: int = 4, hold: int = 60, move: int = 8, joints: int = 5, seed: int = 0
) -> tuple[Motion, list[range]]:
    """``poses`` still poses (``hold`` frames each) joined by fast ``move``-frame transitions."""
    rng = np.random.default_rng(seed)
    targets = rng.uniform(-70, 70, size=(poses, joints, 3))
    frames, holds, t = [], [], 0
    for p in range(poses):
        frames.append(np.repeat(targets[p][None], hold, axis=0))
        holds.append(range(t, t + hold))
        t += hold
        if p + 1 < poses:
            s = np.linspace(0, 1, move + 2)[1:-1, None, None]
            frames.append((1 - s) * targets[p] + s * targets[p + 1])
            t += move
    angles = np.concatenate(frames)
    n = len(angles)
    offsets = np.zeros((joints, 3))
    offsets[1:, 1] = 1.0
    m = Motion(
        [f"j{k}" for k in range(joints)],
        np.arange(joints) - 1,
        offsets,
        euler_to_quat(angles, "ZYX"),
        np.zeros((n, 3)),
        fps=120.0,
    )
    return m, holds


@pytest.mark.parametrize("seed", range(3))
def test_every_still_pose_holds_a_key_frame(seed):
    m, holds = still_poses_motion(seed=seed)
    keys = keyposer.extract(m, "isodata").keyframes
    for hold in holds:
        assert any(k in hold for k in keys), (list(keys), hold)


@pytest.mark.parametrize("n", [1, 2, 50])
def test_constant_or_tiny_motion_gives_only_the_end_frames(n):
    q = np.tile([0.0, 0.0, 0.0, 1.0], (n, 3, 1))
    m = Motion(["a", "b", "c"], [-1, 0, 1], np.ones((3, 3)), q, np.zeros((n, 3)), fps=120.0)
    with warnings.catch_warnings():
        warnings.simplefilter("error")  # no warning storm (numpy's included)
        with np.errstate(all="raise"):
            r = keyposer.extract(m, "isodata")
    assert list(r.keyframes) == sorted({0, n - 1})


def test_derived_values_follow_method_md():
    m, _ = still_poses_motion()
    r = keyposer.extract(m, "isodata")
    p = r.diagnostics.to_dict() | {"adjacent_distances": r.diagnostics.adjacent_distances}
    n = m.n_frames
    assert p["ON"] == 25 and p["L"] == 2
    assert p["K"] == max(2, round(n / 25))
    assert p["I"] == int(np.ceil(n / (2 * p["K"])))
    d = np.asarray(p["adjacent_distances"])
    i, j = p["DT_pair"]
    assert j == i + 1 and p["DT"] == pytest.approx(d[i]) and p["OC"] == pytest.approx(p["DT"])
    os_eq4 = np.linalg.norm(m.rotations[i] - m.rotations[j], axis=-1).sum()
    assert p["OS"] == pytest.approx(os_eq4)
    # DT is the smallest distance of the 'large change' class of the log split
    upper = iso.split_distances(d, "log")
    assert p["DT"] == pytest.approx(d[upper].min())
    assert upper.sum() == p["large_change_pairs"]


def test_two_class_split_is_the_exact_optimum():
    rng = np.random.default_rng(5)
    v = np.concatenate([rng.normal(0, 1, 40), rng.normal(8, 1, 25)])
    thr, upper = iso.two_class_split(v)
    s = np.sort(v)
    costs = [np.var(s[:k]) * k + np.var(s[k:]) * (len(s) - k) for k in range(1, len(s))]
    assert thr == s[int(np.argmin(costs)) + 1]
    assert upper.sum() == len(s) - (int(np.argmin(costs)) + 1)


def _features(n_joints: int = 2, n: int = 200, seed: int = 0) -> iso.Features:
    rng = np.random.default_rng(seed)
    q = euler_to_quat(np.cumsum(rng.normal(0, 2, size=(n, n_joints, 3)), axis=0), "ZYX")
    return iso.Features(q, np.full(n_joints, 1 / n_joints))


def test_split_only_when_both_conditions_hold():
    f = _features()
    starts = np.array([0, 50, 100, 150])
    stats = iso.Stats(
        lengths=np.full(4, 50),
        centres=np.zeros((4, 2, 4)),
        dispersion=np.array([1.0, 5.0, 5.0, 1.0]),  # mean 3: segments 1, 2 above it
        spread=np.array([9.0, 9.0, 0.1, 9.0]),  # OS 1: segments 0, 1, 3 above it
    )
    th = iso.Thresholds(dt=1.0, os=1.0, oc=1.0, pair=None)
    new, done = iso.split_step(f, starts, stats, th, on=10)
    assert done == 1
    assert len(new) == 5 and 50 < new[2] < 100  # only segment 1 (both conditions) was cut
    assert new[2] - 50 >= 10 and 100 - new[2] >= 10  # each half keeps ON frames


def test_merge_cap_l_and_each_segment_once():
    f = _features()
    starts = np.arange(0, 200, 20)
    stats = iso.segment_stats(f, starts, iso.Options())
    th = iso.Thresholds(dt=1e9, os=1.0, oc=1e9, pair=None)  # every pair is close enough
    for cap in (1, 2, 3):
        new, done = iso.merge_step(f, starts, stats, th, max_merges=cap)
        assert done == cap and len(new) == len(starts) - cap
    new, done = iso.merge_step(f, starts, stats, th, max_merges=100)
    assert done == len(starts) // 2  # disjoint pairs only: each segment merges at most once


def test_thresholds_are_reset_after_a_round():
    m, _ = still_poses_motion(poses=6)
    p = keyposer.extract(m, "isodata").diagnostics.to_dict()
    if p["splits"] + p["merges"]:
        assert p["resets"] >= 1 and p["threshold_history"]
    f = iso.features(m, iso.Options())
    d = iso.weighted_dist(f, f.x[:-1], f.x[1:])
    starts = np.array([0, 60, 68, 128, 136, 196])
    st = iso.segment_stats(f, starts, iso.Options())
    th = iso.reset_thresholds(f, starts, d, iso.Options())
    cd = iso.weighted_dist(f, st.centres[:-1], st.centres[1:])
    assert th.oc == pytest.approx(cd[iso.split_distances(cd, "log")].min())
    members = iso.reset_thresholds(f, starts, d, iso.Options(reset="members"))
    assert members.pair[0] + 1 not in set(starts)  # the pair lies inside one cluster


def test_iteration_limit_and_contiguous_segments():
    m, _ = still_poses_motion(poses=5)
    r = keyposer.extract(m, "isodata", options={"max_iterations": 1})
    assert r.diagnostics.iterations == 1
    for opts in ({}, {"spread": "joint-sum"}, {"reset": "members"}, {"init": "squared"}, {"split": "raw"}):
        segs = keyposer.extract(m, "isodata", options=opts).diagnostics.segments
        assert segs[0][0] == 0 and segs[-1][1] == m.n_frames - 1
        assert all(b[0] == a[1] + 1 for a, b in itertools.pairwise(segs))  # every frame in one segment


@pytest.mark.parametrize("count", [2, 3, 7, 20])
def test_count_is_exact(count):
    m, _ = still_poses_motion(poses=5)
    r = keyposer.extract(m, "isodata", count=count)
    assert len(r.keyframes) == count and r.keyframes[0] == 0 and r.keyframes[-1] == m.n_frames - 1


def test_pure_paper_output_without_end_frames():
    m, _ = still_poses_motion(poses=4)
    r = keyposer.extract(m, "isodata", options={"ends": False})
    assert len(r.keyframes) == len(r.diagnostics.segments)


def test_unknown_option_is_a_clear_error():
    m, _ = still_poses_motion()
    with pytest.raises(keyposer.RequestError, match="isodata has no option 'colour'"):
        keyposer.extract(m, "isodata", options={"colour": "red"})


@pytest.mark.corpus
def test_every_real_motion_terminates_deterministically_within_1_to_15_percent(real_files):
    for f in real_files:
        m = keyposer.load(f.path, asf=f.asf)
        if m.n_frames <= 2:
            continue
        a = keyposer.extract(m, "isodata")
        b = keyposer.extract(m, "isodata")
        assert np.array_equal(a.keyframes, b.keyframes), f.relative
        pct = 100 * a.count / m.n_frames
        assert 1.0 <= pct <= 15.0, (f.relative, pct)


def test_root_velocity_centre_is_a_mean_velocity_not_a_unit_vector():
    """With ``root_velocity``, the extra feature is a velocity: its centre is the segment's mean."""
    m, _ = still_poses_motion(poses=3)
    m = m.with_frames(m.rotations, np.cumsum(np.full((m.n_frames, 3), 0.01), axis=0))  # a steady drift
    opts = iso.Options(root_velocity=True)
    f = iso.features(m, opts)
    assert f.joints == m.n_joints and f.extra_width == 3  # a feature of its own, not a joint
    starts = np.array([0, 40, 90])
    centres = iso.segment_centres(f, starts)
    joints = centres[:, : f.n_joint_cols].reshape(len(starts), f.comps, f.joints)
    for s, (a, b) in enumerate([(0, 40), (40, 90), (90, m.n_frames)]):
        assert np.allclose(centres[s, f.n_joint_cols :], f.extra[a:b].mean(axis=0))
        assert np.allclose(np.linalg.norm(joints[s], axis=0), 1.0)  # the joints: unit quaternions
    assert f.per_joint_dot(f.x, f.x).shape == (m.n_frames, m.n_joints + 1)
    assert keyposer.extract(m, "isodata", options={"root_velocity": True}).count >= 2
