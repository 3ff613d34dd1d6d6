"""The cubic Hermite playback model (hermite.py): glTF CUBICSPLINE semantics, least-squares tangents."""

from __future__ import annotations

import itertools
import json

import numpy as np
import pytest
from click.testing import CliRunner

import keyposer
from helpers import chain_motion
from keyposer.cli import main
from keyposer.hermite import channels, fit_tangents, play, reconstruct_hermite_each
from keyposer.objectives.hermite_curve import HermiteSegmentCosts


def gltf_cubicspline(times, values, tangents, t):
    """A sampler written from the glTF 2.0 specification (Appendix C), independent of hermite.py:
    p = (2s^3 - 3s^2 + 1) v_k + (s^3 - 2s^2 + s) td b_k + (-2s^3 + 3s^2) v_k+1 + (s^3 - s^2) td a_k+1."""
    out = np.empty((len(t), values.shape[1]))
    for i, ti in enumerate(t):
        if ti <= times[0]:
            out[i] = values[0]
            continue
        if ti >= times[-1]:
            out[i] = values[-1]
            continue
        k = int(np.searchsorted(times, ti, side="right") - 1)
        td = times[k + 1] - times[k]
        s = (ti - times[k]) / td
        out[i] = (
            (2 * s**3 - 3 * s**2 + 1) * values[k]
            + (s**3 - 2 * s**2 + s) * td * tangents[k]
            + (-2 * s**3 + 3 * s**2) * values[k + 1]
            + (s**3 - s**2) * td * tangents[k + 1]
        )
    return out


def cubic_markers(n=200, fps=50.0):
    t = np.arange(n) / fps
    coef = np.random.default_rng(0).normal(size=(4, 5, 3))
    pos = sum(coef[p] * t[:, None, None] ** p for p in range(4))
    return keyposer.MarkerMotion.from_arrays(pos, fps, unit="m")


def test_the_model_is_gltf_cubicspline_with_equal_in_and_out_tangents():
    m = cubic_markers()
    keys = np.array([0, 13, 40, 41, 90, 150, 199])
    tangents = np.random.default_rng(1).normal(size=(len(keys), 15))
    ours = play(m, keys, tangents)
    theirs = gltf_cubicspline(keys / m.fps, channels(m)[keys], tangents, np.arange(m.n_frames) / m.fps)
    assert np.allclose(ours, theirs, atol=1e-12)


def test_a_cubic_motion_is_rebuilt_exactly_from_sparse_keys():
    m = cubic_markers()
    keys = np.array([0, 70, 199])
    rebuilt = keyposer.reconstruct(m, keys, "hermite")
    assert np.allclose(rebuilt.positions, m.positions, atol=1e-8)
    assert keyposer.evaluate(m, keys, "hermite").mean_position_error < 1e-9 * m.height()
    assert keyposer.evaluate(m, keys, "slerp").mean_position_error > 1e-3


def test_fitted_tangents_are_the_least_squares_optimum():
    m = chain_motion(n_frames=150, n_joints=4, seed=2)
    keys = np.array([0, 20, 45, 90, 149])
    y = channels(m)
    best = fit_tangents(m, keys)

    def sse(tangents):
        return float(((play(m, keys, tangents) - y) ** 2).sum())

    base = sse(best)
    rng = np.random.default_rng(3)
    for _ in range(20):
        assert sse(best + 1e-3 * rng.normal(size=best.shape)) >= base - 1e-12


def test_keys_are_hit_exactly_and_every_frame_as_a_key_gives_no_error():
    m = chain_motion(n_frames=80, n_joints=5, seed=5)
    keys = np.array([0, 9, 33, 60, 79])
    rebuilt = keyposer.reconstruct(m, keys, "hermite")
    assert np.allclose(rebuilt.fk()[keys], m.fk()[keys], atol=1e-12)
    assert np.allclose(np.linalg.norm(rebuilt.rotations, axis=-1), 1.0)
    assert keyposer.evaluate(m, np.arange(80), "hermite").mean_position_error < 1e-12


def test_key_sets_played_as_one_motion_give_each_set_s_own_positions_to_the_bit():
    # hermite.reconstruct_hermite_each: the moves of --contacts keep play every place they try at once
    m = chain_motion(n_frames=90, n_joints=6, seed=7)
    sets = [np.array([0, 20, 45, 89]), np.array([3, 31, 60]), np.array([10, 11, 50, 70, 80]), np.array([40]),
            np.array([5, 25, 45, 65]), np.array([7, 52]), np.array([0, 89])]  # fmt: skip
    together = reconstruct_hermite_each(m, sets).points().reshape(len(sets), m.n_frames, -1, 3)
    for keys, played in zip(sets, together, strict=True):
        assert np.array_equal(played, keyposer.reconstruct(m, keys, "hermite").points())


@pytest.mark.parametrize("interpolation", ["slerp", "hermite"])
def test_a_playback_left_unaligned_has_the_aligned_ones_positions_to_the_bit(interpolation):
    """``reconstruct(aligned=False)`` (what the error measures play): the quaternions' signs as
    played, not made consistent in time, and the same positions; the aligned playback's signs are
    consistent from frame to frame, as a Motion stores them."""
    import dataclasses

    m = chain_motion(n_frames=200, n_joints=6, seed=9)
    keys = np.array([0, 23, 61, 90, 140, 199])
    if interpolation == "slerp":  # keys stored with either sign: each segment played the short way
        flips = np.where(np.isin(np.arange(m.n_frames), keys[1::2]), -1.0, 1.0)[:, None, None]
        m = dataclasses.replace(m, rotations=m.rotations * flips)
    aligned = keyposer.reconstruct(m, keys, interpolation)
    raw = keyposer.reconstruct(m, keys, interpolation, aligned=False)
    assert np.array_equal(raw.points(), aligned.points())
    assert np.array_equal(np.abs(raw.rotations), np.abs(aligned.rotations))
    step = lambda q: np.einsum("tji,tji->tj", q[1:], q[:-1])  # noqa: E731
    assert (step(aligned.rotations) >= 0).all()
    if interpolation == "slerp":
        assert (step(raw.rotations) < 0).any()  # the signs were left as played


def test_a_key_file_carries_the_tangents_so_evaluate_plays_what_extract_measured(data, tmp_path):
    rel = data / "cmu_bvh__yuki-koyama_bvh11/131_01.bvh"
    keys = tmp_path / "keys.json"
    runner = CliRunner()
    r = runner.invoke(main, ["extract", str(rel), "--method", "optimal", "--ratio", "0.05",
                             "--interpolation", "hermite", "-o", str(keys)])  # fmt: skip
    assert r.exit_code == 0, r.output
    doc = json.loads(keys.read_text())
    assert doc["interpolation"] == "hermite" and len(doc["tangents"]) == len(doc["keyframes"])
    m = keyposer.load(rel)
    result = keyposer.extract(m, "optimal", ratio=0.05, interpolation="hermite")
    expected = keyposer.api.measure(keyposer.Evaluator(m), result).to_dict()
    r = runner.invoke(main, ["evaluate", str(rel), str(keys), "--json"])
    assert r.exit_code == 0, r.output
    measured = json.loads(r.stdout)
    assert measured["interpolation"] == "hermite"
    assert measured["mean_position_error"] == pytest.approx(expected["mean_position_error"], rel=1e-12)
    doc["tangents"][3][0] += 1.0  # evaluate uses the file's tangents, not a new fit
    keys.write_text(json.dumps(doc))
    moved = json.loads(runner.invoke(main, ["evaluate", str(rel), str(keys), "--json"]).stdout)
    assert moved["mean_position_error"] != pytest.approx(expected["mean_position_error"], rel=1e-9)
    doc["tangents"] = doc["tangents"][:-1]
    keys.write_text(json.dumps(doc))
    bad = runner.invoke(main, ["evaluate", str(rel), str(keys)])
    assert bad.exit_code == 2 and "tangents must be" in bad.output


ISSUE_14_FILES = [
    "cmu_bvh__facebookresearch_fairmotion/01_01.bvh",
    "cmu_bvh__assimp_via_keenon_nimblephysics/01_03.bvh",
    "cmu_bvh__yuki-koyama_bvh11/131_01.bvh",
    "bandai_namco__BandaiNamcoResearchInc_Bandai-Namco-Research-Motiondataset/dataset-1_dance-short_normal_001.bvh",
    "cmu_bvh__SheffieldML_GPmat/10_01.bvh",
]


@pytest.mark.parametrize("rel", ISSUE_14_FILES, ids=lambda r: r.split("/")[-1][:20])
def test_hermite_plays_optimal_keys_closer_than_slerp(data, rel):
    """The five files of issue 14 at optimal's 5% keys: fitted tangents beat slerp at the same keys."""
    m = keyposer.load(data / rel)
    keys = keyposer.extract(m, "optimal", ratio=0.05).keyframes
    ev = keyposer.Evaluator(m)
    slerp, hermite = ev.evaluate(keys, "slerp"), ev.evaluate(keys, "hermite")
    assert hermite.mean_position_error < 0.6 * slerp.mean_position_error


def test_the_hermite_segment_cost_is_the_best_free_tangent_cubic():
    rng = np.random.default_rng(7)
    costs = HermiteSegmentCosts(np.cumsum(rng.normal(size=(3000, 6)), axis=0))
    pairs = [(0, 2), (5, 9), (10, 40), (100, 101), (2500, 2620), (2900, 2999)]
    a, b = np.array(pairs).T
    fast = costs.cost(a, b)
    for (lo, hi), value in zip(pairs, fast, strict=True):
        s = (np.arange(lo + 1, hi) - lo) / (hi - lo)
        r = (
            costs.x[lo + 1 : hi]
            - np.outer(2 * s**3 - 3 * s**2 + 1, costs.x[lo])
            - np.outer(3 * s**2 - 2 * s**3, costs.x[hi])
        )
        basis = np.stack([s**3 - 2 * s**2 + s, s**3 - s**2], axis=1)
        brute = (
            0.0
            if hi - lo <= 3
            else float(((r - basis @ np.linalg.lstsq(basis, r, rcond=None)[0]) ** 2).sum())
        )
        energy = float((costs.x[lo : hi + 1] ** 2).sum())  # prefix sums cancel digits of this size
        assert value == pytest.approx(brute, rel=1e-6, abs=1e-6 * energy)
        assert costs.frame_errors(lo, hi).sum() == pytest.approx(brute, rel=1e-9, abs=1e-9)
    table = costs.table(8)
    assert table[10, 7] == pytest.approx(costs.cost(10, 18)[0]) and np.isinf(table[2995, 7])


def test_keys_chosen_for_hermite_play_at_least_as_well_as_keys_chosen_for_slerp(data):
    m = keyposer.load(data / "cmu_bvh__SheffieldML_GPmat/10_01.bvh")
    ev = keyposer.Evaluator(m)
    for ratio in (0.02, 0.05):
        for_slerp = keyposer.extract(m, "near-optimal", ratio=ratio)
        for_hermite = keyposer.extract(m, "near-optimal", ratio=ratio, interpolation="hermite")
        assert for_hermite.count == for_slerp.count
        played = ev.mean_error(for_hermite.keyframes, "hermite")
        assert played <= ev.mean_error(for_slerp.keyframes, "hermite") + 1e-12
    opt = keyposer.extract(m, "optimal", count=16, interpolation="hermite")
    near = keyposer.extract(m, "near-optimal", count=16, interpolation="hermite")
    free = HermiteSegmentCosts(m.selection_points().reshape(m.n_frames, -1))  # optimal's objective
    keys = near.keyframes
    assert opt.diagnostics.objective <= free.cost(keys[:-1], keys[1:]).sum() + 1e-9  # its exact optimum
    # near-optimal refines the slerp keys on the shared-tangent cost: never above where it started
    assert near.diagnostics.objective <= near.diagnostics.seed_objective


def _one_tangent_per_key_brute(x: np.ndarray, keys: np.ndarray) -> float:
    """The least-squares error of the cubic Hermite curve through ``x[keys]`` with one free tangent
    (per frame) per key and dimension: the design matrix of every frame, solved by lstsq."""
    k = len(keys)
    rows, target = [], []
    for j in range(k - 1):
        a, b = keys[j], keys[j + 1]
        for u in range(a + 1, b):
            s, L = (u - a) / (b - a), b - a
            row = np.zeros(k)
            row[j], row[j + 1] = L * (s**3 - 2 * s**2 + s), L * (s**3 - s**2)
            rows.append(row)
            target.append(x[u] - (2 * s**3 - 3 * s**2 + 1) * x[a] - (3 * s**2 - 2 * s**3) * x[b])
    if not rows:
        return 0.0
    design, target = np.array(rows), np.array(target)
    coef = np.linalg.lstsq(design, target, rcond=None)[0]
    return float(((target - design @ coef) ** 2).sum())


@pytest.mark.parametrize("seed", range(4))
def test_the_shared_tangent_cost_is_the_least_squares_curve_with_one_tangent_per_key(seed):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(40, 300))
    costs = HermiteSegmentCosts(np.cumsum(np.cumsum(rng.normal(size=(n, 5)), axis=0), axis=0))
    inner = rng.choice(np.arange(1, n - 1), size=int(rng.integers(1, 12)), replace=False)
    keys = np.unique(np.concatenate([[0, n - 1], inner, inner[:2] + 1]))  # some keys a frame apart
    keys = keys[keys < n]
    brute = _one_tangent_per_key_brute(costs.x, keys)
    assert costs.shared_cost(keys) == pytest.approx(brute, rel=1e-7, abs=1e-9 * float((costs.x**2).sum()))
    # never below the free-tangent lower bound
    assert costs.shared_cost(keys) >= costs.cost(keys[:-1], keys[1:]).sum() - 1e-6 * max(brute, 1.0)


def test_local_sums_keep_the_digits_a_long_motion_loses():
    """On 20,000 frames the prefix sums of ``(u - c)^3 X`` about the motion's centre reach 1e15:
    sums over each segment's own frames give its terms to 1e-9 where the global ones cannot."""
    rng = np.random.default_rng(3)
    costs = HermiteSegmentCosts(50 * np.sin(np.cumsum(rng.normal(scale=0.05, size=(20_000, 4)), axis=0)))
    a = rng.integers(0, 19_900, 30)
    b = a + rng.integers(2, 60, 30)
    local = costs.terms(a[:, None], b[:, None], local=True)
    assert np.abs(costs.terms(a, b).residual - local.residual[:, 0]).max() > 1e-3  # what the global sums lose
    for j in range(30):
        direct = costs.x[a[j] + 1 : b[j]]
        s = (np.arange(a[j] + 1, b[j]) - a[j]) / (b[j] - a[j])
        r = (
            direct
            - np.outer(2 * s**3 - 3 * s**2 + 1, costs.x[a[j]])
            - np.outer(3 * s**2 - 2 * s**3, costs.x[b[j]])
        )
        assert local.residual[j, 0] == pytest.approx(float((r**2).sum()), rel=1e-9, abs=1e-9)
        assert np.allclose(local.g1[j, 0], (s**3 - 2 * s**2 + s) @ r, rtol=1e-9, atol=1e-9)


def test_the_shared_tangent_windows_return_the_exact_cost_of_their_keys_and_never_climb():
    from keyposer.solvers.shared_tangents import SharedTangentWindows, refine_shared

    rng = np.random.default_rng(11)
    n = 400
    costs = HermiteSegmentCosts(np.cumsum(np.cumsum(rng.normal(size=(n, 6)), axis=0), axis=0))
    keys = np.unique(np.concatenate([[0, n - 1], rng.choice(np.arange(1, n - 1), size=14, replace=False)]))
    start = costs.shared_cost(keys)
    pins = (int(keys[5]),)
    windows = SharedTangentWindows(costs, half_width=3, step=2, pins=pins)
    path = windows.current(keys)
    cost, tangents = path.cost, path.tangents
    assert cost == pytest.approx(start, rel=1e-9)
    # the tangents it finds play the curve whose error that is
    played = 0.0
    for j, (a, b) in enumerate(itertools.pairwise(keys)):
        s = (np.arange(a + 1, b) - a) / (b - a)
        curve = (
            np.outer(2 * s**3 - 3 * s**2 + 1, costs.x[a])
            + np.outer(3 * s**2 - 2 * s**3, costs.x[b])
            + (b - a) * (np.outer(s**3 - 2 * s**2 + s, tangents[j]) + np.outer(s**3 - s**2, tangents[j + 1]))
        )
        played += float(((costs.x[a + 1 : b] - curve) ** 2).sum())
    assert played == pytest.approx(start, rel=1e-7)
    moved, total = windows.best(keys)
    assert total == pytest.approx(costs.shared_cost(moved), rel=1e-9)
    assert pins[0] in moved and moved[0] == 0 and moved[-1] == n - 1 and np.all(np.diff(moved) > 0)
    refined, _, objective, start_again = refine_shared(costs, keys, max_passes=20, pins=pins)
    assert start_again == pytest.approx(start, rel=1e-9)
    assert objective == pytest.approx(costs.shared_cost(refined), rel=1e-9)
    assert objective <= start and pins[0] in refined


def test_the_states_from_either_end_meet_at_every_key_in_the_shared_cost():
    """``Path``'s forward state (segments before a key) and backward state (segments after it),
    added and minimised over the key's tangent, give the whole cost at every key."""
    from keyposer.solvers.shared_tangents import SharedTangentWindows

    rng = np.random.default_rng(4)
    n = 600
    costs = HermiteSegmentCosts(np.cumsum(np.cumsum(rng.normal(size=(n, 5)), axis=0), axis=0))
    keys = np.unique(np.concatenate([[0, 1, n - 1], rng.choice(np.arange(2, n - 1), size=40, replace=False)]))
    path = SharedTangentWindows(costs, half_width=2).current(keys)
    assert path.cost == pytest.approx(costs.shared_cost(keys), rel=1e-9)
    f, b = path.forward, path.backward
    at_each_key = (
        f.gamma + b.gamma - np.einsum("kd,kd->k", f.beta + b.beta, f.beta + b.beta) / (f.alpha + b.alpha)
    )
    assert np.allclose(at_each_key, path.cost, rtol=1e-9)
    # and the tangent that minimises it there is the key's tangent
    assert np.allclose((f.beta + b.beta) / (f.alpha + b.alpha)[:, None], path.tangents, rtol=1e-6, atol=1e-9)


def test_passes_in_blocks_return_the_exact_cost_of_their_keys_and_hold_pins_and_ends():
    """Enough keys for many blocks: every pass (the first in longer blocks, then blocks whose
    boundaries move) returns the shared cost of the keys it returns, never more than it was given."""
    from keyposer.solvers import shared_tangents

    rng = np.random.default_rng(12)
    n = 3000
    costs = HermiteSegmentCosts(np.cumsum(rng.normal(size=(n, 4)), axis=0))
    keys = np.unique(np.concatenate([[0, n - 1], rng.choice(np.arange(1, n - 1), size=90, replace=False)]))
    pins = (int(keys[17]), int(keys[50]))
    windows = shared_tangents.SharedTangentWindows(costs, half_width=3, step=2, pins=pins)
    assert len(keys) > 2 * shared_tangents.FIRST_BLOCK
    total, start = windows.current(keys).cost, keys
    for _ in range(5):
        moved, new_total = windows.best(keys)
        assert new_total == pytest.approx(costs.shared_cost(moved), rel=1e-9)
        assert new_total <= total + 1e-9 * total
        assert set(pins) <= set(moved.tolist()) and moved[0] == 0 and moved[-1] == n - 1
        assert np.all(np.diff(moved) > 0) and np.all(np.abs(moved - keys) <= 6)
        keys, total = moved, new_total
    assert np.sum(keys != start) > 20 and total < 0.99 * costs.shared_cost(start)


def test_curve_tangents_are_the_models_fit_on_any_curves():
    """``fit_curve_tangents`` / ``play_curves`` (the Blender extension's F-curves) are the model's own
    fit and playback on the channels given."""
    from keyposer.hermite import channels, fit_curve_tangents, fit_tangents, play, play_curves

    motion = chain_motion(n_frames=120, n_joints=4, seed=5)
    keys = np.array([0, 9, 30, 31, 70, 119])
    tangents = fit_curve_tangents(channels(motion), keys, motion.fps)
    assert np.array_equal(tangents, fit_tangents(motion, keys))
    assert np.array_equal(
        play_curves(channels(motion), keys, tangents, motion.fps), play(motion, keys, tangents)
    )


def test_metric_tangents_minimise_the_weighted_error_and_are_the_plain_fit_with_the_identity():
    """``fit_metric_tangents`` (a bone's Euler angles fitted together on the rotation they play):
    with the identity metric it is ``fit_curve_tangents``; with any metric its weighted error is
    the least (no small change of the tangents lowers it) and below the plain fit's."""
    from keyposer.hermite import fit_curve_tangents, fit_metric_tangents, play_curves

    rng = np.random.default_rng(3)
    n, groups, fps = 240, 3, 30.0
    values = np.cumsum(rng.normal(size=(n, groups, 3)), axis=0) * 0.05
    keys = np.array([0, 17, 40, 41, 100, 160, 239])
    identity = np.broadcast_to(np.eye(3), (n, groups, 3, 3))
    plain = fit_curve_tangents(values.reshape(n, -1), keys, fps).reshape(len(keys), groups, 3)
    assert np.allclose(fit_metric_tangents(values, keys, fps, identity), plain, atol=1e-12)

    jac = rng.normal(size=(n, groups, 3, 3)) * np.array([1.0, 0.05, 1.0])  # one direction barely counts
    metric = np.einsum("ngki,ngkj->ngij", jac, jac)

    def weighted_error(tangents: np.ndarray) -> float:
        flat = tangents.reshape(len(keys), -1)
        r = (play_curves(values.reshape(n, -1), keys, flat, fps) - values.reshape(n, -1)).reshape(
            n, groups, 3
        )
        return float(np.einsum("ngi,ngij,ngj->", r, metric, r))

    best = fit_metric_tangents(values, keys, fps, metric)
    assert weighted_error(best) < weighted_error(plain)
    for _ in range(20):
        nudge = rng.normal(size=best.shape) * 1e-3
        assert weighted_error(best + nudge) >= weighted_error(best)


def test_the_euler_jacobian_is_the_rotation_a_small_change_of_the_angles_makes():
    """``io.blender_scene.euler_jacobian``: with ``M = J^T J``, ``d^T M d`` is the squared angle
    between the rotations of the angles and of the angles changed by ``d`` (small ``d``), in every
    Euler order, gimbal lock included (where two angles turn about one axis: one combination of
    them costs nothing)."""
    from keyposer.io.blender_scene import euler_jacobian
    from keyposer.rotations import euler_to_quat, quat_angle

    def euler_metric(angles: np.ndarray, mode: str) -> np.ndarray:
        jac = euler_jacobian(angles, mode)
        return np.einsum("nki,nkj->nij", jac, jac)

    rng = np.random.default_rng(8)
    angles = rng.uniform(-np.pi, np.pi, size=(50, 3))
    for mode in ("XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"):
        order = mode[::-1]
        pick = ["XYZ".index(a) for a in order]
        metric = euler_metric(angles, mode)
        change = rng.normal(size=(50, 3)) * 1e-4
        q0 = euler_to_quat(np.degrees(angles[:, pick]), order)
        q1 = euler_to_quat(np.degrees((angles + change)[:, pick]), order)
        predicted = np.sqrt(np.einsum("ni,nij,nj->n", change, metric, change))
        assert np.allclose(quat_angle(q0, q1), predicted, rtol=1e-3, atol=1e-10)
    locked = np.array([[0.3, np.pi / 2, -0.2]])  # XYZ with Y at 90 degrees: X and Z turn about one axis
    m = euler_metric(locked, "XYZ")[0]
    assert abs(np.linalg.det(m)) < 1e-8 and m[0, 0] > 0.5


def test_an_euler_bones_metric_is_how_far_a_small_change_of_its_angles_moves_what_hangs_from_it():
    """``io.blender_scene.euler_bone_metric``: with the bone's frame in the world ``R`` and arms
    ``r_p`` to the points below it, ``d^T W d`` is (to first order, besides its isotropic share)
    the squared distance a change ``d`` of the angles moves those points, each turned about the
    bone's head by the change of the bone's basis, ``R B(e + d) B(e)^T R^T``."""
    from scipy.spatial.transform import Rotation

    from keyposer.io.blender_scene import ISOTROPIC, euler_bone_metric, euler_jacobian
    from keyposer.rotations import euler_to_quat

    def quat_matrix(q: np.ndarray) -> np.ndarray:
        return Rotation.from_quat(q).as_matrix()

    rng = np.random.default_rng(4)
    n, mode = 40, "ZXY"
    order, pick = mode[::-1], ["XYZ".index(a) for a in mode[::-1]]  # as the rig reader reads it
    angles = rng.uniform(-1.5, 1.5, size=(n, 3))
    to_world = quat_matrix(euler_to_quat(rng.uniform(-180, 180, size=(n, 3)), "XYZ"))
    arms = rng.normal(size=(n, 5, 3))

    def basis(e: np.ndarray) -> np.ndarray:
        return quat_matrix(euler_to_quat(np.degrees(e[:, pick]), order))

    change = rng.normal(size=(n, 3)) * 1e-6
    turn = to_world @ basis(angles + change) @ np.transpose(basis(angles), (0, 2, 1))
    turn = turn @ np.transpose(to_world, (0, 2, 1))
    actual = ((np.einsum("nij,npj->npi", turn, arms) - arms) ** 2).sum(axis=(1, 2))

    inertia = np.einsum("npk,npk->n", arms, arms)[:, None, None] * np.eye(3)
    inertia -= np.einsum("npi,npj->nij", arms, arms)
    scale = np.einsum("nij,nij->n", to_world, np.einsum("nik,nkj->nij", inertia, to_world)).mean()
    jac = euler_jacobian(angles, mode)
    isotropic = ISOTROPIC * scale / 3 * np.einsum("nki,nkj->nij", jac, jac)
    metric = euler_bone_metric(angles, mode, to_world, arms) - isotropic
    predicted = np.einsum("ni,nij,nj->n", change, metric, change)
    assert np.allclose(actual, predicted, rtol=1e-4)


def test_coupled_tangents_are_the_metric_fit_of_one_group_asked_for_by_chunks():
    """``fit_coupled_tangents`` (every curve of a rig weighed together) is ``fit_metric_tangents``
    with one group, whatever the chunks the metric is asked for in."""
    from keyposer.hermite import fit_coupled_tangents, fit_metric_tangents

    rng = np.random.default_rng(8)
    n, c = 300, 7
    values = np.cumsum(rng.normal(size=(n, c)), axis=0)
    rows = rng.normal(size=(n, 12, c))
    metric = np.matmul(rows.transpose(0, 2, 1), rows)
    for keys in (np.array([0, 13, 40, 41, 90, 150, 151, 152, 220, 299]), np.array([5, 60, 290])):
        expected = fit_metric_tangents(values[:, None, :], keys, 30.0, metric[:, None])[:, 0]
        for chunk in (1, 37, 1000):
            found = fit_coupled_tangents(values, keys, 30.0, lambda frames: metric[frames], chunk=chunk)
            assert np.allclose(found, expected, rtol=1e-10, atol=1e-10 * np.abs(expected).max())


def test_the_body_metric_is_how_far_a_small_change_of_every_euler_curve_moves_the_points(monkeypatch):
    """``io.blender_scene.BodyMetric``: on a rig of Euler bones (three orders, one bone with two
    angles keyed, one with a quaternion), ``d^T M d`` is, to first order, the squared distance a
    change ``d`` of every Euler curve moves every point, as the rig's own playback moves it."""
    from scipy.spatial.transform import Rotation

    from keyposer.io import blender_scene as rig

    monkeypatch.setattr(rig, "BODY_ISOTROPIC", 0.0)  # the metric of the points alone
    rng = np.random.default_rng(9)
    parents = np.array([-1, 0, 1, 2, 1, 4, 0])
    heads = rng.normal(size=(7, 3))
    tails = heads + rng.normal(size=(7, 3))
    rest_q = Rotation.random(7, random_state=3).as_quat()
    modes = ["XYZ", "ZXY", "YZX", "XYZ", "QUATERNION", "ZYX", "XZY"]
    bones, col = [], 0
    for i, mode in enumerate(modes):
        size = 4 if mode == "QUATERNION" else (2 if i == 5 else 3)
        keyed = {a: col + a for a in range(size)}
        rest = (1.0, 0.0, 0.0, 0.0) if size == 4 else (0.0, 0.0, 0.0)
        if i == 5:
            keyed = {0: col, 2: col + 1}  # Y not keyed
        bones.append(rig.BoneChannels(mode, keyed, rest, {}, (0.0, 0.0, 0.0)))
        col += size
    layout = rig.RigLayout(
        [f"b{i}" for i in range(7)], parents, heads, tails, rest_q, bones,
        (np.eye(3), 1.0, np.zeros(3)), np.array([0.0, 0.0, 0.0, 1.0]),
    )  # fmt: skip
    n = 30
    values = np.cumsum(rng.normal(scale=0.1, size=(n, col)), axis=0)
    values[:, 13:17] = Rotation.random(n, random_state=4).as_quat()[:, [3, 0, 1, 2]]  # w x y z
    take = rig.Take(rig.motion_of(layout, values, 30.0, None, None), np.arange(n), [], values, layout)
    body = take.body_metric
    assert body is not None and len(body.columns) == 3 * 5 + 2
    before = take.motion.fk(end_sites=True)
    change = np.zeros_like(values)
    change[:, body.columns] = rng.normal(size=(n, len(body.columns))) * 1e-6
    after = rig.motion_of(layout, values + change, 30.0, None, None).fk(end_sites=True)
    actual = ((after - before) ** 2).sum(axis=(1, 2))
    d = change[:, body.columns]
    predicted = np.einsum("ni,nij,nj->n", d, body(np.arange(n)), d)
    assert np.allclose(actual, predicted, rtol=1e-4)
    # the body fit sums the metric's entries: the tangents of the dense metric, by chunks or not
    from keyposer.hermite import fit_coupled_tangents

    curves = values[:, body.columns]
    for keys in (np.array([0, 7, 8, 19, 29]), np.array([3, 28])):
        dense = fit_coupled_tangents(curves, keys, 30.0, lambda frames: body(frames))
        for chunk in (1, 11, 256):
            found = fit_coupled_tangents(curves, keys, 30.0, body, chunk=chunk)
            assert np.allclose(found, dense, rtol=1e-9, atol=1e-9 * np.abs(dense).max())
