import numpy as np
import pytest
from scipy.spatial.transform import Rotation, Slerp

from keyposer.rotations import (
    euler_to_quat,
    quat_angle,
    quat_mul,
    quat_to_matrix,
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


def test_matrix_and_product_match_scipy():
    rng = np.random.default_rng(2)
    a, b = Rotation.random(100, random_state=3), Rotation.random(100, random_state=4)
    assert np.allclose(quat_to_matrix(a.as_quat()), a.as_matrix(), atol=1e-12)
    prod = quat_mul(a.as_quat(), b.as_quat())
    assert np.allclose(quat_to_matrix(prod), (a * b).as_matrix(), atol=1e-12)
    assert rng is not None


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
