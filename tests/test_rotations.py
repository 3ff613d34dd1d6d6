import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from keyposer.rotations import (
    euler_to_quat,
    quat_angle,
    quat_mul,
    rotate_components,
    sign_consistent,
    slerp,
)


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_matches_scipy_intrinsic(order):
    rng = np.random.default_rng(1)
    angles = rng.uniform(-180, 180, size=(200, 3))
    ours = euler_to_quat(angles, order)
    ref = Rotation.from_euler(order, angles, degrees=True).as_quat()
    assert np.allclose(np.abs(np.sum(ours * ref, axis=1)), 1.0, atol=1e-12)


def test_product_and_rotation_match_scipy():
    rng = np.random.default_rng(2)
    a, b = Rotation.random(100, random_state=3), Rotation.random(100, random_state=4)
    prod = Rotation.from_quat(quat_mul(a.as_quat(), b.as_quat()))
    assert np.allclose((prod * (a * b).inv()).magnitude(), 0.0, atol=1e-7)
    v = rng.normal(size=(100, 3))
    ours = rotate_components(a.as_quat().T, v.T).T
    assert np.allclose(ours, a.apply(v), atol=1e-12)


def test_slerp_matches_scipy():
    r = Rotation.random(2, random_state=5)
    times = np.linspace(0, 1, 11)
    ref = Slerp([0, 1], r)(times).as_quat()
    q0 = np.broadcast_to(r[0].as_quat(), (11, 4))
    q1 = np.broadcast_to(r[1].as_quat(), (11, 4))
    ours = slerp(q0, q1, times)
    assert np.allclose(quat_angle(ours, ref), 0.0, atol=1e-6)


def test_sign_consistent_removes_flips():
    q = Rotation.from_euler("z", np.linspace(0, 720, 100)[:, None], degrees=True).as_quat()
    flipped = q * np.where(np.arange(100) % 3 == 0, -1.0, 1.0)[:, None]
    fixed = sign_consistent(flipped)
    assert np.all(np.sum(fixed[1:] * fixed[:-1], axis=1) > 0)
    assert np.allclose(quat_angle(fixed, q), 0.0, atol=1e-7)


def test_slerp_between_keys_agrees_with_slerp_frame_by_frame():
    from keyposer.playback import interpolation_weights
    from keyposer.rotations import normalize, slerp_between_keys

    rng = np.random.default_rng(3)
    q = sign_consistent(normalize(np.cumsum(rng.normal(size=(200, 6, 4)) * 0.2, axis=0)))
    q[50:60] = q[50]  # nearly equal keys: the normalised linear branch
    for keys in (np.array([0, 10, 55, 57, 199]), np.array([30]), np.array([5, 190]), np.arange(0, 200, 7)):
        segment, frac = interpolation_weights(keys, 200)
        a, b = keys[segment], keys[np.minimum(segment + 1, len(keys) - 1)]
        fast = slerp_between_keys(q[keys], segment, frac)
        ref = slerp(q[a], q[b], np.broadcast_to(frac[:, None], a.shape + (6,)))
        assert np.allclose(fast, ref, atol=1e-12)
