"""Reconstruction, metrics and the baseline methods."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

import keyposer
from helpers import chain_motion
from keyposer.methods import METHODS
from keyposer.motion import Motion
from keyposer.objectives.slerp_proxy import SegmentCosts
from keyposer.rotations import euler_to_quat
from keyposer.solvers.dynamic import solve
from keyposer.solvers.greedy import insertion_order


def test_all_frames_as_keys_give_zero_error():
    m = chain_motion(n_frames=40)
    ev = keyposer.evaluate(m, np.arange(40)).to_dict()
    assert ev["mean_position_error"] < 1e-12 and ev["mean_angle_error_deg"] < 1e-5
    assert ev["compression_percent"] == 100.0


def test_metrics_on_a_hand_computed_example():
    # one joint: root at x = 0, 1, 4 turning 0, 10, 40 degrees about Z; keys 0 and 2
    root = np.array([[0.0, 0, 0], [1.0, 0, 0], [4.0, 0, 0]])
    rot = euler_to_quat(np.array([[[0, 0, 0]], [[10, 0, 0]], [[40, 0, 0]]], dtype=float), "ZYX")
    m = Motion(["root"], [-1], np.zeros((1, 3)), rot, root, fps=10.0, mm_per_unit=10.0, unit="cm")
    ev = keyposer.evaluate(m, [0, 2]).to_dict()
    # frame 1 is rebuilt at x = 2 (error 1) and at 20 degrees (error 10)
    assert ev["mean_position_error"] == pytest.approx(1 / 3)
    assert ev["max_frame_position_error"] == pytest.approx(1.0)
    assert ev["rms_position_error"] == pytest.approx(np.sqrt(1 / 3))
    assert ev["mean_position_error_mm"] == pytest.approx(10 / 3)
    assert ev["mean_angle_error_deg"] == pytest.approx(10 / 3)
    assert ev["compression_percent"] == pytest.approx(200 / 3)
    assert list(keyposer.evaluate(m, [0, 2]).per_frame) == pytest.approx([0, 1, 0])


def test_reconstruction_holds_outside_the_keys():
    m = chain_motion(n_frames=30)
    rec = keyposer.reconstruct(m, [5, 20])
    assert np.allclose(rec.fk()[:6], m.fk()[5])
    assert np.allclose(rec.fk()[20:], m.fk()[20])
    assert np.allclose(rec.fk()[[5, 20]], m.fk()[[5, 20]])


def brute_force(costs: SegmentCosts, k: int) -> float:
    n = costs.n
    best = np.inf
    for inner in itertools.combinations(range(1, n - 1), k - 2):
        keys = np.array([0, *inner, n - 1])
        best = min(best, costs.cost(keys[:-1], keys[1:]).sum())
    return best


@pytest.mark.parametrize("seed", range(4))
def test_optimal_equals_brute_force_on_small_motions(seed):
    m = chain_motion(n_frames=13, n_joints=3, seed=seed)
    costs = SegmentCosts.of_motion(m)
    for k in (3, 4, 5):
        keys, total = solve(costs, k, max_gap=12)
        assert len(keys) == k and keys[0] == 0 and keys[-1] == 12
        assert total == pytest.approx(brute_force(costs, k), rel=1e-9, abs=1e-9)
        assert total == pytest.approx(costs.cost(keys[:-1], keys[1:]).sum(), rel=1e-9, abs=1e-9)


def test_segment_cost_table_matches_direct_sums():
    x = np.cumsum(np.random.default_rng(0).normal(size=(120, 9)), axis=0)
    costs = SegmentCosts(x)
    table = costs.table(30)
    for a in (0, 17, 89):
        for L in (1, 2, 15, 30):
            if a + L < 120:
                assert table[a, L - 1] == pytest.approx(
                    costs.frame_errors(a, a + L).sum(), rel=1e-8, abs=1e-8
                )
    assert np.isinf(table[110, 29])


def objective(motion, keys):
    costs = SegmentCosts.of_motion(motion)
    return costs.cost(keys[:-1], keys[1:]).sum()


@pytest.mark.parametrize("seed", range(3))
def test_optimal_never_worse_than_uniform_or_curve_on_its_objective(seed):
    m = chain_motion(n_frames=200, n_joints=6, seed=seed)
    for k in (5, 12, 30):
        opt = objective(m, keyposer.extract(m, "optimal", count=k).keyframes)
        for other in ("uniform", "curve"):
            assert opt <= objective(m, keyposer.extract(m, other, count=k).keyframes) + 1e-9


def test_curve_adds_the_worst_frame_first():
    # one point; frame 7 is far off the line between the ends. Once 7 is a key,
    # frame 8 lies 5*6/7 off the new line 7..14, more than frame 3 (|1 - 5*3/7|).
    x = np.zeros((15, 3))
    x[7, 1] = 5.0
    x[3, 1] = 1.0
    assert insertion_order(SegmentCosts(x), 5) == [0, 14, 7, 8, 6]


@pytest.mark.parametrize("name", sorted(METHODS))
def test_every_method_is_deterministic_and_exact(name):
    m = chain_motion(n_frames=150, n_joints=5, seed=3)
    a = keyposer.extract(m, name, count=12)
    b = keyposer.extract(m, name, count=12)
    assert np.array_equal(a.keyframes, b.keyframes)
    assert len(a.keyframes) == 12
    assert a.keyframes[0] == 0 and a.keyframes[-1] == 149
    assert np.all(np.diff(a.keyframes) > 0)


def test_ratio_and_budget_modes():
    m = chain_motion(n_frames=300, n_joints=5, seed=1)
    assert keyposer.extract(m, "uniform", ratio=0.1).count == 30
    budget = 0.01 * m.height()
    for name in ("uniform", "curve", "optimal"):
        r = keyposer.extract(m, name, max_error="1%")
        assert keyposer.evaluate(m, r.keyframes).to_dict()["mean_position_error"] <= budget
        fewer = keyposer.extract(m, name, count=r.count - 1)
        assert (
            keyposer.evaluate(m, fewer.keyframes).to_dict()["mean_position_error"] > budget
            or name == "uniform"
        )


def test_bad_method_options_are_value_errors():
    m = chain_motion()
    with pytest.raises(ValueError, match="needs a key count"):
        keyposer.extract(m, "uniform")
    with pytest.raises(ValueError, match="unknown method"):
        keyposer.extract(m, "nope", count=3)
    with pytest.raises(ValueError, match="ratio"):
        keyposer.extract(m, "uniform", ratio=1.5)


MID_SIZE = [
    "cmu_bvh__SheffieldML_GPmat/10_01.bvh",
    "cmu_bvh__SheffieldML_GPmat/11_01.bvh",
    "cmu_asfamc__Visdoom_mocapPlayer/131_04-dance.amc",
    "cmu_asfamc__SheffieldML_GPmat/35_01.amc",
    "other_asfamc__nabirdinani_Motion-Capture/Forrest.Jumping.AMC",
    "other_asfamc__nabirdinani_Motion-Capture/Forrest.Walking.AMC",
    "bandai_namco__BandaiNamcoResearchInc_Bandai-Namco-Research-Motiondataset/dataset-1_kick_normal_001.bvh",
    "cmu_bvh_iclone__DragonForgedTheArtist_IClone-CMU-Mocap/002_08.bvh",
]


@pytest.fixture(scope="module")
def mid_motions(data):
    return [keyposer.load(data / rel) for rel in MID_SIZE]


def test_real_errors_fall_with_more_keys(mid_motions):
    for m in mid_motions:
        ev = keyposer.metrics.Evaluator(m)
        for name in ("uniform", "curve", "optimal"):
            errs = [ev.mean_error(keyposer.extract(m, name, ratio=r).keyframes) for r in (0.02, 0.05, 0.1)]
            assert errs[0] > errs[1] > errs[2], (m.source, name, errs)


@pytest.mark.corpus
def test_real_budget_needs_fewer_keys_with_curve_and_optimal(mid_motions):
    """Over these files, a 1%-of-height budget costs fewer keys with curve and optimal.

    Per file this does not always hold (see docs/benchmarks.md): curve is
    greedy, and optimal optimises the linear-position proxy, not the slerp error
    the budget is measured on.
    """
    totals = {"uniform": 0, "curve": 0, "optimal": 0}
    for m in mid_motions:
        for name in totals:
            totals[name] += keyposer.extract(m, name, max_error="1%").count
    assert totals["curve"] < totals["uniform"]
    assert totals["optimal"] < totals["uniform"]


def test_per_joint_errors_name_the_worst_joint_and_its_frame():
    m = chain_motion(n_frames=60, n_joints=5, seed=9)
    keys = [0, 30, 59]
    metrics = keyposer.evaluate(m, keys)
    p = metrics.per_point
    dist = np.linalg.norm(keyposer.reconstruct(m, keys).fk() - m.fk(), axis=-1)  # (N, J)
    assert p.names == m.joint_names
    assert np.allclose(p.mean, dist.mean(axis=0)) and np.allclose(p.max, dist.max(axis=0))
    j = int(np.argmax(dist.max(axis=0)))
    assert p.worst == j and p.worst_frame == int(np.argmax(dist[:, j]))
    assert p.max[p.worst] >= metrics.max_frame_position_error  # a joint's worst beats any frame's mean
    d = metrics.to_dict()["per_point"]
    assert d["worst_point"] == m.joint_names[j] and set(d["points"]) == set(m.joint_names)
    assert set(d["joint_angles_deg"]) == set(m.joint_names)
    assert np.allclose(p.angle_mean_deg.mean(), metrics.mean_angle_error_deg)


def test_optimal_refuses_a_programme_too_large_to_hold_and_says_what_to_ask_instead():
    """3 keys on 6,000 frames allow segments of 5,999: 36 million segment costs, about 4 GB."""
    from keyposer.errors import RequestError

    motion = chain_motion(n_frames=6000, n_joints=3, seed=2)
    with pytest.raises(RequestError, match=r"6000 x 5999 segment costs .*near-optimal"):
        keyposer.extract(motion, "optimal", count=3)
    assert keyposer.extract(motion, count=3).count == 3  # near-optimal's windows: small at any count
