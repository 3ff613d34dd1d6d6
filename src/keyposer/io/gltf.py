"""glTF 2.0 (``.glb`` or ``.gltf``): the key poses at their own times, as any conforming player plays them.

One animation whose samplers hold only the key times (seconds, at the keys'
original times) and the key values: ``LINEAR`` for ``slerp`` playback (glTF's
LINEAR on a rotation is slerp), ``CUBICSPLINE`` for ``hermite`` (the fitted
tangents of ``hermite.py``, see below). A skeleton is a node
hierarchy (rest offsets as translations) skinned to a stick mesh, a thin box
per bone, so that viewers show the figure; a C3D marker motion is one animated
node per marker, each with a small cube. Units are metres and +Y is up, as
glTF requires: lengths are converted from the file's unit (which must be
known) and a Z-up or X-up marker cloud is turned to Y-up.

Consecutive LINEAR rotation keys are sign-aligned (``q_k . q_k+1 >= 0``), so
that slerp without a shortest-path rule, and slerp with one, play the same
curve.

A player scales a CUBICSPLINE tangent by the interval between the *stored*
key times, which are single precision: late in a take a short interval is off
by up to 1e-5 of itself, and on a fast channel that moves the curve by more
than single precision (4e-5 m on a gait trial's toe). So each key's in-tangent
is its tangent times ``dt / dt_stored`` of the interval before it, and its
out-tangent the same for the interval after it (``dt`` the true interval,
``dt_stored`` the one the stored times give): every player then plays
keyposer's curve to single precision, and in- and out-tangents differ by that
ratio only.

The container is pygltflib's (a well-kept library for the format); the rest is
the arrays this module lays out.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..errors import MotionFileError
from ..motion import AnyMotion, MarkerMotion, Motion
from .atomic import atomic_write_bytes

BOX_WIDTH = 0.015  # metres: the stick mesh's bones, and the markers' cubes


class _Blob:
    """The binary buffer, its views and accessors, built as arrays are added."""

    def __init__(self, gltf) -> None:
        import pygltflib as g

        self.g, self.gltf, self.data = g, gltf, bytearray()

    def add(self, array: np.ndarray, kind: str, target: int | None = None, minmax: bool = False) -> int:
        g = self.g
        a = np.ascontiguousarray(array)
        component = {
            np.dtype("float32"): g.FLOAT,
            np.dtype("uint16"): g.UNSIGNED_SHORT,
            np.dtype("uint32"): g.UNSIGNED_INT,
        }
        while len(self.data) % 4:
            self.data.append(0)
        offset = len(self.data)
        self.data += a.tobytes()
        self.gltf.bufferViews.append(
            g.BufferView(buffer=0, byteOffset=offset, byteLength=a.nbytes, target=target)
        )
        count = len(a)
        accessor = g.Accessor(
            bufferView=len(self.gltf.bufferViews) - 1,
            componentType=component[a.dtype],
            count=count,
            type=kind,
        )
        if minmax:
            flat = a.reshape(count, -1)
            accessor.min = [float(v) for v in flat.min(axis=0)]
            accessor.max = [float(v) for v in flat.max(axis=0)]
        self.gltf.accessors.append(accessor)
        return len(self.gltf.accessors) - 1


def _box(a: np.ndarray, b: np.ndarray, width: float) -> tuple[np.ndarray, np.ndarray]:
    """8 corners and 12 triangles of a thin box from ``a`` to ``b``."""
    axis = b - a
    length = float(np.linalg.norm(axis))
    u = axis / length if length > 0 else np.array([0.0, 1.0, 0.0])
    side = np.cross(u, [1.0, 0.0, 0.0] if abs(u[0]) < 0.9 else [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    up = np.cross(u, side)
    h = width / 2
    ring = np.array([side + up, side - up, -side - up, -side + up]) * h
    corners = np.concatenate([a + ring, b + ring])
    faces = np.array(
        [[0, 1, 5], [0, 5, 4], [1, 2, 6], [1, 6, 5], [2, 3, 7], [2, 7, 6], [3, 0, 4], [3, 4, 7],
         [0, 2, 1], [0, 3, 2], [4, 5, 6], [4, 6, 7]]
    )  # fmt: skip
    return corners, faces


def _metres(motion: AnyMotion) -> float:
    if not motion.mm_per_unit:
        raise MotionFileError(
            motion.source,
            "glTF is in metres, and this file's length unit is unknown: give --unit (or --unit auto)",
        )
    return motion.mm_per_unit / 1000.0


def _aligned(q: np.ndarray) -> np.ndarray:
    """Key quaternions ``(K, 4)`` flipped so that consecutive keys have a non-negative dot product."""
    dots = np.einsum("ki,ki->k", q[1:], q[:-1])
    signs = np.concatenate([[1.0], np.cumprod(np.where(dots < 0, -1.0, 1.0))])
    return q * signs[:, None]


def _stored_time_ratios(keys: np.ndarray, fps: float) -> np.ndarray:
    """``(K - 1,)`` each key interval over the one a player computes from the float32 key times."""
    stored = (keys / fps).astype(np.float32).astype(np.float64)
    return (np.diff(keys) / fps) / np.diff(stored)


def _sampler_output(values: np.ndarray, tangents: np.ndarray | None, ratios: np.ndarray) -> np.ndarray:
    """LINEAR: the values; CUBICSPLINE: in-tangent, value, out-tangent per key (module docs)."""
    if tangents is None:
        return values
    ones = np.ones(1)
    in_tangents = tangents * np.concatenate([ones, ratios])[:, None]
    out_tangents = tangents * np.concatenate([ratios, ones])[:, None]
    return np.stack([in_tangents, values, out_tangents], axis=1).reshape(-1, values.shape[1])


def gltf_document(
    motion: AnyMotion,
    keyframes: np.ndarray,
    interpolation: str = "slerp",
    tangents: np.ndarray | None = None,
):
    """The glTF document (a ``pygltflib.GLTF2`` with its binary blob set) of the keys."""
    import pygltflib as g

    from ..hermite import channels, fit_tangents

    keys = np.asarray(keyframes, dtype=np.intp)
    scale = _metres(motion)
    if interpolation == "hermite" and tangents is None:
        tangents = fit_tangents(motion, keys)
    gltf = g.GLTF2(asset=g.Asset(version="2.0", generator="keyposer"), scene=0)
    gltf.buffers, gltf.bufferViews, gltf.accessors = [], [], []
    gltf.nodes, gltf.meshes, gltf.animations, gltf.skins = [], [], [], []
    gltf.materials = [g.Material(name="stick", doubleSided=True)]
    blob = _Blob(gltf)
    times = blob.add((keys / motion.fps).astype(np.float32), "SCALAR", minmax=True)
    mode = "CUBICSPLINE" if interpolation == "hermite" else "LINEAR"
    ratios = _stored_time_ratios(keys, motion.fps)
    animation = g.Animation(name="keys", samplers=[], channels=[])

    def animate(node: int, path: str, values: np.ndarray, value_tangents: np.ndarray | None) -> None:
        out = _sampler_output(values, value_tangents, ratios).astype(np.float32)
        animation.samplers.append(
            g.AnimationSampler(
                input=times,
                output=blob.add(out, "VEC4" if path == "rotation" else "VEC3"),
                interpolation=mode,
            )
        )
        animation.channels.append(
            g.AnimationChannel(
                sampler=len(animation.samplers) - 1, target=g.AnimationChannelTarget(node=node, path=path)
            )
        )

    tan = None if tangents is None else np.asarray(tangents, dtype=np.float64)
    if isinstance(motion, MarkerMotion):
        _markers(gltf, blob, motion, keys, scale, tan, animate)
    else:
        _skeleton(gltf, blob, motion, keys, scale, tan, animate, channels(motion).shape[1])
    gltf.animations.append(animation)
    gltf.buffers.append(g.Buffer(byteLength=len(blob.data)))
    gltf.set_binary_blob(bytes(blob.data))
    return gltf


def _to_y_up(v: np.ndarray, up_axis: int) -> np.ndarray:
    """Vectors ``(..., 3)`` turned so that ``up_axis`` becomes +Y (a rotation, right-handed kept)."""
    if up_axis == 2:  # Z up: (x, y, z) -> (x, z, -y)
        return np.stack([v[..., 0], v[..., 2], -v[..., 1]], axis=-1)
    if up_axis == 0:  # X up: (x, y, z) -> (-y, x, z)
        return np.stack([-v[..., 1], v[..., 0], v[..., 2]], axis=-1)
    return v


def _markers(gltf, blob: _Blob, motion: MarkerMotion, keys, scale, tangents, animate) -> None:
    import pygltflib as g

    corners, faces = _box(
        np.array([0.0, -BOX_WIDTH / 2, 0.0]), np.array([0.0, BOX_WIDTH / 2, 0.0]), BOX_WIDTH
    )
    position = blob.add(corners.astype(np.float32), "VEC3", g.ARRAY_BUFFER, minmax=True)
    indices = blob.add(faces.reshape(-1).astype(np.uint16), "SCALAR", g.ELEMENT_ARRAY_BUFFER)
    gltf.meshes.append(
        g.Mesh(
            name="marker",
            primitives=[g.Primitive(attributes=g.Attributes(POSITION=position), indices=indices, material=0)],
        )
    )
    values = _to_y_up(motion.positions[keys] * scale, motion.up_axis)  # (K, M, 3)
    tan = None if tangents is None else _to_y_up(tangents.reshape(len(keys), -1, 3) * scale, motion.up_axis)
    for m, name in enumerate(motion.marker_names):
        gltf.nodes.append(g.Node(name=name, mesh=0, translation=[float(v) for v in values[0, m]]))
        animate(m, "translation", values[:, m], None if tan is None else tan[:, m])
    gltf.scenes = [g.Scene(name="markers", nodes=list(range(motion.n_markers)))]


def _skeleton(gltf, blob: _Blob, motion: Motion, keys, scale, tangents, animate, n_channels) -> None:
    import pygltflib as g

    j = motion.n_joints
    rest_local = motion.offsets * scale
    root_values = motion.root_translation[keys] * scale
    for k, name in enumerate(motion.joint_names):
        children = [int(c) for c in np.flatnonzero(motion.parents == k)]
        translation = root_values[0] if motion.parents[k] < 0 else rest_local[k]
        rotation = motion.rotations[keys[0], k]
        gltf.nodes.append(
            g.Node(name=name, children=children or None, translation=[float(v) for v in translation],
                   rotation=[float(v) for v in rotation])
        )  # fmt: skip
    rest_global = np.zeros((j, 3))  # the bind pose: identity rotations, offsets only
    for k in range(j):
        p = motion.parents[k]
        rest_global[k] = rest_local[k] if p < 0 else rest_global[p] + rest_local[k]
    # a thin box along every bone, bound to the bone's parent joint; End Sites close the leaves
    corners: list[np.ndarray] = []
    faces: list[np.ndarray] = []
    joints_of: list[int] = []
    segments = [
        (int(motion.parents[k]), rest_global[motion.parents[k]], rest_global[k])
        for k in range(j)
        if motion.parents[k] >= 0
    ]
    segments += [
        (int(k), rest_global[k], rest_global[k] + off * scale)
        for k, off in zip(motion.end_sites, motion.end_offsets, strict=True)
    ]
    for owner, a, b in segments:
        c, f = _box(a, b, BOX_WIDTH)
        faces.append(f + 8 * len(corners))
        corners.append(c)
        joints_of.append(owner)
    if not corners:  # a single joint: a small cube, so that something shows
        c, f = _box(rest_global[0] - [0, BOX_WIDTH / 2, 0], rest_global[0] + [0, BOX_WIDTH / 2, 0], BOX_WIDTH)
        corners, faces, joints_of = [c], [f], [0]
    vertices = np.concatenate(corners).astype(np.float32)
    joint_index = np.zeros((len(vertices), 4), dtype=np.uint16)
    joint_index[:, 0] = np.repeat(joints_of, 8)
    weights = np.zeros((len(vertices), 4), dtype=np.float32)
    weights[:, 0] = 1.0
    attributes = g.Attributes(
        POSITION=blob.add(vertices, "VEC3", g.ARRAY_BUFFER, minmax=True),
        JOINTS_0=blob.add(joint_index, "VEC4", g.ARRAY_BUFFER),
        WEIGHTS_0=blob.add(weights, "VEC4", g.ARRAY_BUFFER),
    )
    indices = blob.add(np.concatenate(faces).reshape(-1).astype(np.uint32), "SCALAR", g.ELEMENT_ARRAY_BUFFER)
    gltf.meshes.append(
        g.Mesh(name="sticks", primitives=[g.Primitive(attributes=attributes, indices=indices, material=0)])
    )
    inverse_bind = np.tile(np.eye(4, dtype=np.float32), (j, 1, 1))
    inverse_bind[:, :3, 3] = -rest_global
    # glTF matrices are column-major: write each matrix transposed
    ibm = blob.add(np.ascontiguousarray(inverse_bind.transpose(0, 2, 1)).reshape(j, 16), "MAT4")
    gltf.skins.append(g.Skin(name="skeleton", joints=list(range(j)), inverseBindMatrices=ibm, skeleton=0))
    gltf.nodes.append(g.Node(name="sticks", mesh=0, skin=0))
    roots = [int(k) for k in np.flatnonzero(motion.parents < 0)]
    gltf.scenes = [g.Scene(name="skeleton", nodes=[*roots, j])]
    # the animation: every joint's rotation, the root's translation, any animated offsets
    tan = None if tangents is None else tangents
    for k in range(j):
        q = motion.rotations[keys, k]
        if tan is None:
            animate(k, "rotation", _aligned(q), None)
        else:
            animate(k, "rotation", q, tan[:, 4 * k : 4 * k + 4])
    for root in roots:
        animate(root, "translation", root_values, None if tan is None else tan[:, 4 * j : 4 * j + 3] * scale)
    if motion.translations is not None:
        for k in range(j):
            if motion.parents[k] >= 0 and not np.all(motion.translations[:, k] == motion.offsets[k]):
                cols = slice(4 * j + 3 + 3 * k, 4 * j + 6 + 3 * k)
                values = motion.translations[keys, k] * scale
                animate(k, "translation", values, None if tan is None else tan[:, cols] * scale)
    assert tan is None or tan.shape[1] == n_channels


def write_gltf(
    motion: AnyMotion,
    path: str | Path,
    keyframes: np.ndarray,
    interpolation: str = "slerp",
    tangents: np.ndarray | None = None,
) -> None:
    """Write the keys as ``.glb`` (binary) or ``.gltf`` (JSON, buffer embedded), atomically."""
    path = Path(path)
    doc = gltf_document(motion, keyframes, interpolation, tangents)
    if path.suffix.lower() == ".glb":
        data = b"".join(doc.save_to_bytes())
    else:
        doc.convert_buffers(__import__("pygltflib").BufferFormat.DATAURI)
        data = doc.to_json().encode("utf-8")
    atomic_write_bytes(path, data)


__all__ = ["gltf_document", "write_gltf"]
