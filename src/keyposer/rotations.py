"""Vectorised unit-quaternion helpers (scalar-last ``x, y, z, w``, as scipy).

Written with numpy rather than scipy's ``Rotation`` where it matters for speed:
``Rotation.from_euler`` costs about a microsecond per rotation and its ``Slerp``
is one-dimensional, while these work on arrays of any shape at once (the tests
check them against scipy).
"""

from __future__ import annotations

import numpy as np

AXES = "XYZ"


def quat_mul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Hamilton product ``a * b`` (apply ``b`` first, then ``a``), broadcasting."""
    return np.stack(tuple(quat_mul_components(np.moveaxis(a, -1, 0), np.moveaxis(b, -1, 0))), axis=-1)


def quat_mul_components(a, b, out: np.ndarray | None = None) -> np.ndarray:
    """``a * b`` for quaternions given component-first, ``(x, y, z, w)`` along axis 0.

    The component-first layout ("structure of arrays") keeps every term a
    contiguous elementwise operation: this is what forward kinematics runs on.
    """
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    if out is None:
        out = np.empty((4,) + np.broadcast_shapes(np.shape(ax), np.shape(bx)))
    out[0] = aw * bx + ax * bw + ay * bz - az * by
    out[1] = aw * by - ax * bz + ay * bw + az * bx
    out[2] = aw * bz + ax * by - ay * bx + az * bw
    out[3] = aw * bw - ax * bx - ay * by - az * bz
    return out


def rotate_components(q, v) -> np.ndarray:
    """Vectors ``v`` (components first, ``(3, ...)``) rotated by unit quaternions ``q`` (``(4, ...)``).

    ``v' = v + w t + u x t`` with ``t = 2 u x v`` (``u`` the vector part): no
    rotation matrices needed.
    """
    x, y, z, w = q
    vx, vy, vz = v
    tx = 2.0 * (y * vz - z * vy)
    ty = 2.0 * (z * vx - x * vz)
    tz = 2.0 * (x * vy - y * vx)
    return np.stack(
        (
            vx + w * tx + (y * tz - z * ty),
            vy + w * ty + (z * tx - x * tz),
            vz + w * tz + (x * ty - y * tx),
        )
    )


def quat_conj(q: np.ndarray) -> np.ndarray:
    out = q.copy()
    out[..., :3] *= -1.0
    return out


def elementary_quat(axis: str, angle_rad: np.ndarray) -> np.ndarray:
    """Rotation about one coordinate axis (``'X'``, ``'Y'`` or ``'Z'``)."""
    half = 0.5 * np.asarray(angle_rad, dtype=np.float64)
    q = np.zeros(half.shape + (4,))
    q[..., AXES.index(axis.upper())] = np.sin(half)
    q[..., 3] = np.cos(half)
    return q


def euler_to_quat(angles_deg: np.ndarray, order: str) -> np.ndarray:
    """Euler angles to quaternions; ``angles_deg[..., i]`` turns about ``order[i]``.

    The rotation is ``R = R_order[0] @ R_order[1] @ ...`` (intrinsic axes, the
    BVH convention: ``Zrotation Yrotation Xrotation`` is ``Rz Ry Rx``). For the
    fixed-axis (extrinsic) convention of ASF dofs pass the reversed order and
    reversed angles.

    Each step multiplies by one elementary rotation ``(c, s e_k)`` on the four
    component arrays: ``(w, v) (c, s e_k) = (w c - s v_k, c v + s (w e_k + v x e_k))``.
    """
    half = 0.5 * np.deg2rad(np.asarray(angles_deg, dtype=np.float64))
    shape = half.shape[:-1]
    w = np.ones(shape)
    v = [np.zeros(shape), np.zeros(shape), np.zeros(shape)]
    for i, axis in enumerate(order):
        k = AXES.index(axis.upper())
        c, s = np.cos(half[..., i]), np.sin(half[..., i])
        k1, k2 = (k + 1) % 3, (k + 2) % 3
        # v x e_k has components: [k] 0, [k1] v[k2], [k2] -v[k1]
        new_w = w * c - s * v[k]
        new_vk = c * v[k] + s * w
        new_vk1 = c * v[k1] + s * v[k2]
        new_vk2 = c * v[k2] - s * v[k1]
        w = new_w
        v[k], v[k1], v[k2] = new_vk, new_vk1, new_vk2
    out = np.empty(shape + (4,))
    out[..., 0], out[..., 1], out[..., 2], out[..., 3] = v[0], v[1], v[2], w
    return out


def norms(q: np.ndarray) -> np.ndarray:
    """``|q|`` over the last axis, kept: ``np.linalg.norm(q, axis=-1, keepdims=True)`` to the last bit
    (the squares summed in the same order), at a fifth of its time."""
    total = q[..., 0] * q[..., 0]
    for i in range(1, q.shape[-1]):
        total += q[..., i] * q[..., i]
    return np.sqrt(total)[..., None]


def normalize(q: np.ndarray) -> np.ndarray:
    return q / norms(q)


def sign_consistent(q: np.ndarray) -> np.ndarray:
    """Flip ``q[t]`` to ``-q[t]`` where that is closer to ``q[t-1]`` (axis 0 is time).

    The flips compose along time, so the sign of each frame is the cumulative
    product of the signs of the raw adjacent dot products.
    """
    if len(q) < 2:
        return q.copy()
    dots = np.einsum("t...i,t...i->t...", q[1:], q[:-1])
    steps = np.where(dots < 0.0, -1.0, 1.0)
    signs = np.concatenate([np.ones((1,) + steps.shape[1:]), np.cumprod(steps, axis=0)])
    return q * signs[..., None]


def slerp(q0: np.ndarray, q1: np.ndarray, t: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation, broadcasting; ``t`` has ``q``'s shape less the last axis.

    Takes the short way round (flips ``q1`` when ``q0 . q1 < 0``) and falls
    back to normalised linear interpolation for nearly equal rotations.
    """
    t = np.asarray(t, dtype=np.float64)[..., None]
    dot = np.sum(q0 * q1, axis=-1, keepdims=True)
    q1 = np.where(dot < 0.0, -q1, q1)
    dot = np.abs(dot)
    close = dot > 0.9995
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    sin_theta = np.sin(theta)
    safe = np.where(close, 1.0, sin_theta)
    w0 = np.where(close, 1.0 - t, np.sin((1.0 - t) * theta) / safe)
    w1 = np.where(close, t, np.sin(t * theta) / safe)
    return normalize(w0 * q0 + w1 * q1)


def slerp_between_keys(keys: np.ndarray, segment: np.ndarray, t: np.ndarray) -> np.ndarray:
    """:func:`slerp` of whole motions, by segments: ``(N, J, 4)`` from the key rotations
    ``keys`` ``(K, J, 4)``, each frame's ``segment`` (it lies between keys ``s`` and ``s + 1``)
    and its fraction ``t`` ``(N,)`` of the way.

    The angle between two keys is the same for every frame of their segment, so
    the arc cosine and the short-way flip are computed once per segment and
    joint, not once per frame; per frame remain two sines and a weighted sum.
    Agrees with :func:`slerp` frame by frame (``tests/test_rotations.py``).
    """
    if len(keys) == 1:
        return np.broadcast_to(keys, (len(segment),) + keys.shape[1:]).copy()
    q0, q1 = keys[:-1], keys[1:]
    dot = np.einsum("kji,kji->kj", q0, q1)
    q1 = np.where((dot < 0.0)[..., None], -q1, q1)
    dot = np.abs(dot)
    close = dot > 0.9995
    theta = np.arccos(np.clip(dot, -1.0, 1.0))
    inv_sin = 1.0 / np.where(close, 1.0, np.sin(theta))
    th, inv = theta[segment], inv_sin[segment]  # (N, J)
    tt = np.asarray(t, dtype=np.float64)[:, None]
    w0 = np.sin((1.0 - tt) * th)
    w0 *= inv
    w1 = np.sin(tt * th)
    w1 *= inv
    near = close[segment] if close.any() else None
    if near is not None:  # normalised linear interpolation where the keys nearly coincide
        np.copyto(w0, 1.0 - tt, where=near)
        np.copyto(w1, np.broadcast_to(tt, w1.shape), where=near)
    # in place: the frames' quaternions are the largest arrays of a playback
    out = q0[segment]
    out *= w0[..., None]
    far = q1[segment]
    far *= w1[..., None]
    out += far
    if near is not None:
        np.divide(out, norms(out), out=out, where=near[..., None])
    return out


def quat_angle(q0: np.ndarray, q1: np.ndarray) -> np.ndarray:
    """Geodesic angle (radians) between rotations, sign-independent."""
    dot = np.abs(np.sum(q0 * q1, axis=-1))
    return 2.0 * np.arccos(np.clip(dot, 0.0, 1.0))
