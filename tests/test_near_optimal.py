"""keyposer's near-optimal method."""

from __future__ import annotations

import numpy as np
import pytest

import keyposer
from helpers import chain_motion
from keyposer.objectives.positions import reduced_positions
from keyposer.objectives.slerp_proxy import SegmentCosts
from keyposer.playback import double_rate
from keyposer.solvers.dynamic import gap_bound, solve
from keyposer.solvers.greedy import insertion_order
from keyposer.solvers.seeds import density_seed, reseed
from keyposer.solvers.windows import refine


def objective(costs, keys):
    return float(costs.cost(keys[:-1], keys[1:]).sum())


@pytest.mark.parametrize("seed", range(5))
def test_never_worse_than_its_seed_and_close_to_optimal(seed):
    m = chain_motion(n_frames=160, n_joints=6, seed=seed)
    x, _, _ = reduced_positions(m)
    costs = SegmentCosts(x)
    for k in (4, 9, 20):
        seed_keys = np.sort(insertion_order(costs, k)[:k])
        keys, _, total = refine(costs, seed_keys)
        assert total <= objective(costs, seed_keys) + 1e-9
        assert total == pytest.approx(objective(costs, keys), rel=1e-8, abs=1e-8)
        _, best = solve(costs, k, max_gap=159)
        assert best <= total + 1e-9 and total <= 1.15 * best + 1e-9


def test_deterministic_exact_count_and_budget():
    m = chain_motion(n_frames=400, n_joints=6, seed=7)
    a = keyposer.extract(m, "near-optimal", count=17)
    b = keyposer.extract(m, "near-optimal", count=17)
    assert np.array_equal(a.keyframes, b.keyframes) and a.count == 17
    own = keyposer.extract(m, "near-optimal")
    assert np.array_equal(own.keyframes, keyposer.extract(m, "near-optimal").keyframes)
    r = keyposer.extract(m, "near-optimal", max_error="0.5%")
    assert keyposer.evaluate(m, r.keyframes).to_dict()["mean_position_error_percent_height"] <= 0.5


@pytest.mark.corpus
def test_own_count_does_not_depend_on_the_frame_rate(real_files):
    """Every real motion, and the same motion resampled to twice the rate.

    Keys per second agree within 25% on every file. Key times: on average at
    least 90% of the keys lie within two frames (at the original rate) of a key
    of the other run. Not every key on every file: on periodic motions (a run)
    the objective is nearly flat along the phase and even the exact optimum
    shifts by a few frames between the two rates (docs/benchmarks.md).
    """
    within = []
    for f in real_files:
        m = keyposer.load(f.path, asf=f.asf)
        if m.n_frames < 60:
            continue
        fast = double_rate(m)
        slow_keys = keyposer.extract(m, "near-optimal").keyframes
        fast_keys = keyposer.extract(fast, "near-optimal").keyframes
        kps_slow = len(slow_keys) / m.duration
        kps_fast = len(fast_keys) / fast.duration
        assert abs(kps_fast / kps_slow - 1) <= 0.25, (f.relative, kps_slow, kps_fast)
        nearest = np.abs(fast_keys[:, None] / fast.fps - slow_keys[None, :] / m.fps).min(axis=1) * m.fps
        within.append(np.mean(nearest <= 2 + 1e-9))
    assert np.mean(within) >= 0.9, np.mean(within)


def test_own_count_adapts_to_the_motion(data):
    """Fast, complex motions get more key-frames per second than slow ones."""

    def kps(rel, asf=None):
        m = keyposer.load(data / rel, asf=None if asf is None else data / asf)
        return keyposer.extract(m, "near-optimal").count / m.duration

    slow = [
        kps("cmu_asfamc__SheffieldML_GPmat/49_18.amc"),  # balance on one leg
        kps(
            "bandai_namco__BandaiNamcoResearchInc_Bandai-Namco-Research-Motiondataset/dataset-1_bow_normal_001.bvh"
        ),
        kps("cmu_asfamc__SheffieldML_GPmat/35_01.amc"),  # walk
    ]
    fast = [
        kps("cmu_asfamc__Visdoom_mocapPlayer/09_06-run.amc"),
        kps("cmu_asfamc__gsimchoni_mocap/charleston1.amc"),
        kps("cmu_asfamc__Visdoom_mocapPlayer/49_08_cartwheel.amc", "cmu_asfamc__SheffieldML_GPmat/49.asf"),
    ]
    assert max(slow) < min(fast), (slow, fast)


def test_unknown_option():
    with pytest.raises(keyposer.RequestError, match="near-optimal has no option 'colour'"):
        keyposer.extract(chain_motion(), "near-optimal", count=4, options={"colour": 1})


def test_density_seed_gives_k_distinct_keys_with_the_ends():
    m = chain_motion(n_frames=300, n_joints=4, seed=3)
    rot = m.rotations.copy()
    rot[:120] = rot[0]  # a still stretch: no density there at all
    still = m.with_frames(rot, m.root_translation * 0)
    for motion in (m, still):
        costs = SegmentCosts(reduced_positions(motion)[0])
        for k in (3, 10, 150, 299, 300):
            keys = density_seed(costs, k)
            assert len(keys) == k and keys[0] == 0 and keys[-1] == 299
            assert np.all(np.diff(keys) > 0)


def test_a_long_motion_uses_the_windows_and_stays_close_to_optimal(data):
    m = keyposer.load(data / "cmu_bvh__assimp_via_keenon_nimblephysics/01_03.bvh")  # 4,511 frames
    for k in (90, 226):  # 2% and 5%
        r = keyposer.extract(m, "near-optimal", count=k)
        assert r.diagnostics.exact is False  # past the exact programme's budget
        assert r.diagnostics.objective <= r.diagnostics.seed_objective + 1e-9
        costs = SegmentCosts(reduced_positions(m)[0])
        _, best = solve(costs, k, gap_bound(costs, k))
        assert best <= r.diagnostics.objective + 1e-9
        assert r.diagnostics.objective <= 1.05 * best


def test_on_a_short_motion_it_returns_optimal_s_selection(data):
    """Where the exact programme is the cheaper one, near-optimal says so and is optimal."""
    m = keyposer.load(
        data / "cmu_asfamc__SheffieldML_GPmat/35_01.amc", asf=data / "cmu_asfamc__SheffieldML_GPmat/35.asf"
    )
    for ratio in (0.02, 0.05, 0.1):
        r = keyposer.extract(m, "near-optimal", ratio=ratio)
        assert r.diagnostics.exact is True
        assert np.array_equal(r.keyframes, keyposer.extract(m, "optimal", ratio=ratio).keyframes)


def test_wide_skeletons_project_through_the_frame_gram_matrix():
    """More coordinates than frames (1,000 joints, 60 frames): the projection comes from the
    N x N Gram matrix, never a (3 x points)^2 one, and keeps the segment costs."""
    m = chain_motion(n_frames=60, n_joints=1000, seed=4)
    x, dims, points = reduced_positions(m)
    assert points == 1000 and x.shape == (60, dims) and dims <= 60
    full = SegmentCosts(m.points().reshape(60, -1))
    small = SegmentCosts(x)
    a, b = np.array([0, 3, 10, 20]), np.array([9, 40, 59, 21])
    assert small.cost(a, b) == pytest.approx(full.cost(a, b), rel=1e-5)
    r = keyposer.extract(m, "near-optimal", count=6)
    assert np.array_equal(r.keyframes, keyposer.extract(m, "optimal", count=6).keyframes)


@pytest.mark.parametrize("interpolation", ["slerp", "hermite"])
def test_polish_lowers_the_played_error_and_holds_ends_and_pins(interpolation):
    from keyposer.metrics import Evaluator

    m = chain_motion(n_frames=300, n_joints=6, seed=3)
    ev = Evaluator(m)
    plain = keyposer.extract(m, "near-optimal", count=14, interpolation=interpolation)
    polished = keyposer.extract(
        m, "near-optimal", count=14, interpolation=interpolation, options={"polish": 4}
    )
    assert len(polished.keyframes) == 14 and polished.diagnostics.polish_playbacks > 1
    assert ev.mean_error(polished.keyframes, interpolation) < ev.mean_error(plain.keyframes, interpolation)
    pinned = keyposer.extract(
        m, "near-optimal", count=14, interpolation=interpolation, keep=[50, 201], options={"polish": 4}
    )
    assert {0, 50, 201, 299} <= set(pinned.keyframes.tolist())


def test_polish_under_slerp_ends_where_no_single_frame_move_helps():
    """Slerp is local: once the single-frame sweeps stop, moving any one key by a frame either
    way (the others held) cannot lower the played error."""
    from keyposer.metrics import Evaluator
    from keyposer.solvers.polish import polish

    m = chain_motion(n_frames=200, n_joints=5, seed=11)
    ev = Evaluator(m)
    start = keyposer.extract(m, "uniform", count=9).keyframes
    keys, _ = polish(lambda k: ev.frame_errors(k, "slerp"), start, sweeps=200)
    best = ev.mean_error(keys)
    assert best < ev.mean_error(start)
    for i in range(1, len(keys) - 1):
        for d in (-1, 1):
            trial = keys.copy()
            trial[i] += d
            if keys[i - 1] < trial[i] < keys[i + 1]:
                assert ev.mean_error(trial) >= best - 1e-12 * best, (i, d)


def test_reseed_brings_another_counts_keys_to_any_count_keeping_ends_and_pins():
    motion = chain_motion(n_frames=400, n_joints=5, seed=7)
    costs = SegmentCosts(reduced_positions(motion)[0])
    keys = keyposer.extract(motion, "near-optimal", count=20).keyframes
    pins = (int(keys[5]), int(keys[6]))
    for k in (8, 19, 20, 21, 45):
        seeded = reseed(costs, keys, k, pins)
        assert len(seeded) == k and np.all(np.diff(seeded) > 0)
        assert seeded[0] == 0 and seeded[-1] == motion.n_frames - 1 and set(pins) <= set(seeded)
    # dropping removes the keys whose removal raises the cost least: never dearer than dropping at random
    fewer = reseed(costs, keys, 15)
    total = float(costs.cost(fewer[:-1], fewer[1:]).sum())
    rng = np.random.default_rng(0)
    for _ in range(5):
        drop = rng.choice(np.arange(1, len(keys) - 1), 5, replace=False)
        other = np.delete(keys, drop)
        assert total <= float(costs.cost(other[:-1], other[1:]).sum()) + 1e-9


@pytest.mark.parametrize(
    ("interpolation", "objective"), [("slerp", "mean"), ("hermite", "mean"), ("slerp", "worst")]
)
def test_a_few_keys_on_a_long_motion_keep_the_windows_small(monkeypatch, interpolation, objective):
    """The fine windows reach +-a coarse step, half a gap on a long motion with 3 keys: in steps
    first, never more than FINE_HALF candidates a side (their pairs would hold k W^2 numbers:
    gigabytes for 3 keys on 22,000 frames)."""
    from keyposer.solvers import shared_tangents, windows

    widths = []
    for module, name in ((windows, "_Windows"), (shared_tangents, "SharedTangentWindows")):
        original = getattr(module, name)

        def recording(costs, half_width, step=1, *args, _original=original, **kwargs):
            widths.append(2 * half_width + 1)
            return _original(costs, half_width, step, *args, **kwargs)

        monkeypatch.setattr(module, name, recording)
    motion = chain_motion(n_frames=3000, n_joints=5, seed=4)
    found = keyposer.extract(motion, count=3, interpolation=interpolation, objective=objective)
    assert found.count == 3 and widths
    assert max(widths[1:]) <= 2 * windows.FINE_HALF + 1 < 3000 / 2  # the coarse stage's are few
