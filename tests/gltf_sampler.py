"""An independent glTF 2.0 animation sampler for the tests, written from the specification.

It shares no code with ``keyposer.io.gltf``: pygltflib only parses the container;
accessors are decoded, samplers evaluated (STEP/LINEAR/CUBICSPLINE, slerp for
LINEAR rotations, renormalised CUBICSPLINE rotations) and the node hierarchy
composed (local transform T * R * S) here.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pygltflib

_COMPONENTS = {5126: np.float32, 5123: np.uint16, 5125: np.uint32, 5121: np.uint8}
_WIDTH = {"SCALAR": 1, "VEC2": 2, "VEC3": 3, "VEC4": 4, "MAT4": 16}


def load(path: Path) -> pygltflib.GLTF2:
    doc = pygltflib.GLTF2().load(str(path))
    if path.suffix.lower() == ".gltf":
        doc.convert_buffers(pygltflib.BufferFormat.BINARYBLOB)
    return doc


def accessor(doc: pygltflib.GLTF2, index: int) -> np.ndarray:
    acc = doc.accessors[index]
    view = doc.bufferViews[acc.bufferView]
    blob = doc.binary_blob()
    width = _WIDTH[acc.type]
    dtype = np.dtype(_COMPONENTS[acc.componentType])
    start = (view.byteOffset or 0) + (acc.byteOffset or 0)
    data = np.frombuffer(blob, dtype=dtype, count=acc.count * width, offset=start)
    return data.reshape(acc.count, width).astype(np.float64)


def _slerp(a: np.ndarray, b: np.ndarray, t: float) -> np.ndarray:
    d = float(np.dot(a, b))
    if d < 0:  # the shorter way
        b, d = -b, -d
    if d > 0.9995:
        q = a + t * (b - a)
    else:
        theta = np.arccos(d)
        q = (np.sin((1 - t) * theta) * a + np.sin(t * theta) * b) / np.sin(theta)
    return q / np.linalg.norm(q)


def sample(times: np.ndarray, values: np.ndarray, mode: str, path: str, t: float) -> np.ndarray:
    """One sampler at time ``t`` (held before the first key and after the last)."""
    cubic = mode == "CUBICSPLINE"
    v = values.reshape(len(times), 3, -1)[:, 1] if cubic else values
    if t <= times[0]:
        return v[0]
    if t >= times[-1]:
        return v[-1]
    k = int(np.searchsorted(times, t, side="right") - 1)
    td = times[k + 1] - times[k]
    s = (t - times[k]) / td
    if mode == "STEP":
        return v[k]
    if not cubic:
        if path == "rotation":
            return _slerp(v[k], v[k + 1], s)
        return (1 - s) * v[k] + s * v[k + 1]
    trip = values.reshape(len(times), 3, -1)  # in-tangent, value, out-tangent
    p = (
        (2 * s**3 - 3 * s**2 + 1) * trip[k, 1]
        + (s**3 - 2 * s**2 + s) * td * trip[k, 2]
        + (-2 * s**3 + 3 * s**2) * trip[k + 1, 1]
        + (s**3 - s**2) * td * trip[k + 1, 0]
    )
    return p / np.linalg.norm(p) if path == "rotation" else p


def _rotate(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    x, y, z, w = q
    m = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )
    return m @ v


def _qmul(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    ax, ay, az, aw = a
    bx, by, bz, bw = b
    return np.array(
        [
            aw * bx + ax * bw + ay * bz - az * by,
            aw * by - ax * bz + ay * bw + az * bx,
            aw * bz + ax * by - ay * bx + az * bw,
            aw * bw - ax * bx - ay * by - az * bz,
        ]
    )


def node_positions(doc: pygltflib.GLTF2, times_s: np.ndarray) -> dict[str, np.ndarray]:
    """World position ``(T, 3)`` of every named node at each time, the first animation playing."""
    anim = doc.animations[0]
    tracks = {}
    for ch in anim.channels:
        smp = anim.samplers[ch.sampler]
        tracks[(ch.target.node, ch.target.path)] = (
            accessor(doc, smp.input)[:, 0],
            accessor(doc, smp.output),
            smp.interpolation,
        )
    parent = {c: i for i, n in enumerate(doc.nodes) for c in (n.children or [])}
    order = []  # parents before children
    seen: set[int] = set()

    def visit(i: int) -> None:
        if i in seen:
            return
        if i in parent:
            visit(parent[i])
        seen.add(i)
        order.append(i)

    for i in range(len(doc.nodes)):
        visit(i)
    out = {n.name: np.zeros((len(times_s), 3)) for n in doc.nodes}
    for f, t in enumerate(times_s):
        glob_q: dict[int, np.ndarray] = {}
        glob_p: dict[int, np.ndarray] = {}
        for i in order:
            node = doc.nodes[i]
            trans = np.array(node.translation or [0.0, 0.0, 0.0])
            rot = np.array(node.rotation or [0.0, 0.0, 0.0, 1.0])
            if (i, "translation") in tracks:
                trans = sample(*tracks[(i, "translation")], "translation", t)
            if (i, "rotation") in tracks:
                rot = sample(*tracks[(i, "rotation")], "rotation", t)
            if i in parent:
                p = parent[i]
                glob_p[i] = glob_p[p] + _rotate(glob_q[p], trans)
                glob_q[i] = _qmul(glob_q[p], rot)
            else:
                glob_p[i], glob_q[i] = trans, rot
            out[node.name][f] = glob_p[i]
    return out
