"""A Blender script: import a keyposer .glb (or .gltf) with its CUBICSPLINE tangents kept.

Run it with Blender's Python, not keyposer's (``keyposer blender-script`` prints its path)::

    blender --python "$(keyposer blender-script)" -- keys.glb

Blender's glTF importer (3.x and 4.x alike) turns a CUBICSPLINE sampler into
Bezier keys but drops the tangents ("TODO manage tangent?" in its source) and
lets Blender fit automatic handles, so between keys Blender plays a curve of
its own. This script imports the file with that importer, then gives every key
the handles of the file's own curve: a cubic Hermite segment from ``(t_k, v_k)``
with out-tangent ``b_k`` to ``(t_k+1, v_k+1)`` with in-tangent ``a_k+1`` is the
Bezier segment with handles at a third of the interval,

    right handle of k:  (t_k + dt / 3,  v_k + b_k dt / 3)
    left handle of k+1: (t_k+1 - dt / 3,  v_k+1 - a_k+1 dt / 3)

(time linear in the curve parameter, so the cubic in time is the same). The
importer maps each channel into Blender's bone or object space by a fixed
rigid transform (axes, the edit bone's rest rotation, quaternion component
order); the script recovers it from the key values, as the orthogonal map that
takes the file's key values to Blender's (Procrustes, with an offset for
translations), and maps the tangents with it. Blender normalises pose
quaternions before use, as glTF does after interpolating, so what Blender plays
is what keyposer measured. Stdlib, bpy and the numpy that Blender's importer
needs; it does not import keyposer.
"""

from __future__ import annotations

import base64
import json
import struct
import sys
import warnings
from pathlib import Path

import numpy as np

_WIDTH = {"SCALAR": 1, "VEC3": 3, "VEC4": 4}
_PATHS = {"rotation": "rotation_quaternion", "translation": "location"}


def read_document(path: Path) -> tuple[dict, list[bytes]]:
    """The glTF JSON and its buffers (a .glb's binary chunk, or a .gltf's data URIs or files)."""
    data = path.read_bytes()
    if data[:4] == b"glTF":
        length, offset, chunks = struct.unpack_from("<I", data, 8)[0], 12, {}
        while offset < length:  # chunks: JSON, then BIN
            size, kind = struct.unpack_from("<II", data, offset)
            chunks[kind] = data[offset + 8 : offset + 8 + size]
            offset += 8 + size
        return json.loads(chunks[0x4E4F534A]), [chunks.get(0x004E4942, b"")]
    doc = json.loads(data)
    buffers = []
    for buffer in doc.get("buffers", []):
        uri = buffer.get("uri", "")
        if uri.startswith("data:"):
            buffers.append(base64.b64decode(uri.split(",", 1)[1]))
        else:
            buffers.append((path.parent / uri).read_bytes())
    return doc, buffers


def accessor(doc: dict, buffers: list[bytes], index: int) -> np.ndarray:
    """A float accessor as ``(count, width)``."""
    acc = doc["accessors"][index]
    view = doc["bufferViews"][acc["bufferView"]]
    width = _WIDTH[acc["type"]]
    stride = view.get("byteStride", 4 * width)
    start = view.get("byteOffset", 0) + acc.get("byteOffset", 0)
    raw = np.frombuffer(
        buffers[view["buffer"]], dtype=np.uint8, count=stride * (acc["count"] - 1) + 4 * width, offset=start
    )
    rows = np.lib.stride_tricks.as_strided(raw, (acc["count"], 4 * width), (stride, 1))
    return np.ascontiguousarray(rows).view(np.float32).reshape(acc["count"], width).astype(np.float64)


def importer_signs(values: np.ndarray) -> np.ndarray:
    """The sign the importer gives each rotation key (it flips a key whose dot product with the
    key before, as already flipped, is negative); the map to Blender's space keeps dot products."""
    signs = np.ones(len(values))
    for k in range(1, len(values)):
        signs[k] = signs[k - 1] if values[k] @ values[k - 1] * signs[k - 1] >= 0 else -signs[k - 1]
    return signs


def rigid_map(source: np.ndarray, target: np.ndarray, offset: bool) -> tuple[np.ndarray, np.ndarray]:
    """The orthogonal ``M`` (and offset ``c``) with ``target ~ source @ M.T + c`` (Procrustes)."""
    ms = source.mean(axis=0) if offset else np.zeros(source.shape[1])
    mt = target.mean(axis=0) if offset else np.zeros(target.shape[1])
    u, _, vt = np.linalg.svd((target - mt).T @ (source - ms))
    m = u @ vt
    return m, mt - ms @ m.T


def _curves(name: str, prop: str, width: int):
    """The F-curves (by component) the importer made for node ``name``'s ``prop``: in the action of
    the armature that has a pose bone of that name, or of the object of that name."""
    import bpy

    for obj in bpy.data.objects:
        if obj.type == "ARMATURE" and name in obj.pose.bones:
            path = f'pose.bones["{bpy.utils.escape_identifier(name)}"].{prop}'
            break
    else:
        obj, path = bpy.data.objects.get(name), prop
    action = None if obj is None or obj.animation_data is None else obj.animation_data.action
    if action is None:
        return None
    found = [action.fcurves.find(path, index=i) for i in range(width)]
    return found if all(c is not None for c in found) else None


def set_tangents(path: Path) -> int:
    """Give the imported action's keys the file's CUBICSPLINE tangents; the channels done."""
    doc, buffers = read_document(path)
    done = 0
    for animation in doc.get("animations", []):
        for channel in animation["channels"]:
            sampler = animation["samplers"][channel["sampler"]]
            kind = channel["target"].get("path")
            if sampler.get("interpolation") != "CUBICSPLINE" or kind not in _PATHS:
                continue
            name = doc["nodes"][channel["target"]["node"]].get("name", "")
            width = 4 if kind == "rotation" else 3
            curves = _curves(name, _PATHS[kind], width)
            if curves is None:
                print(f"keyposer: no Blender curve for {name} {kind}; left as imported", file=sys.stderr)
                continue
            times = accessor(doc, buffers, sampler["input"])[:, 0]
            trip = accessor(doc, buffers, sampler["output"]).reshape(len(times), 3, width)
            if len(times) < 2:
                continue
            a, v, b = trip[:, 0], trip[:, 1], trip[:, 2]
            signs = importer_signs(v) if kind == "rotation" else np.ones(len(times))
            points = [c.keyframe_points for c in curves]
            if any(len(p) != len(times) for p in points):
                print(f"keyposer: {name} {kind} has other keys in Blender; left as imported", file=sys.stderr)
                continue
            frames = np.array([kp.co[0] for kp in points[0]])
            blender = np.array([[kp.co[1] for kp in p] for p in points]).T  # (K, width)
            m, _ = rigid_map(v * signs[:, None], blender, offset=kind == "translation")
            a_bl, b_bl = (a * signs[:, None]) @ m.T, (b * signs[:, None]) @ m.T
            dt = np.diff(times)  # seconds: the tangents are per second of the file's times
            df = np.diff(frames)
            for i, p in enumerate(points):
                for k, kp in enumerate(p):
                    kp.handle_left_type = kp.handle_right_type = "FREE"
                    before = k - 1 if k > 0 else 0
                    after = k if k < len(times) - 1 else len(times) - 2
                    value = blender[k, i]
                    kp.handle_left = (frames[k] - df[before] / 3, value - a_bl[k, i] * dt[before] / 3)
                    kp.handle_right = (frames[k] + df[after] / 3, value + b_bl[k, i] * dt[after] / 3)
            done += 1
    return done


def import_with_tangents(path: str | Path) -> int:
    """Blender's glTF import of ``path``, then :func:`set_tangents`; the channels given tangents."""
    import bpy

    with warnings.catch_warnings():  # Blender 3.4's importer uses numpy.bool, gone from numpy 1.24
        warnings.simplefilter("ignore")
        if not hasattr(np, "bool"):
            np.bool = np.bool_  # type: ignore[attr-defined,misc]
    bpy.ops.import_scene.gltf(filepath=str(path))
    return set_tangents(Path(path))


if __name__ == "__main__":
    args = sys.argv[sys.argv.index("--") + 1 :] if "--" in sys.argv else []
    if len(args) != 1:
        sys.exit('usage: blender --python "$(keyposer blender-script)" -- keys.glb')
    count = import_with_tangents(args[0])
    print(f"keyposer: imported {args[0]} with the tangents of {count} CUBICSPLINE channels")
