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
