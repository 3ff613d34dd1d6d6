"""The animator's rig as keyposer reads it: the armature's rest pose and its action, frame by frame.

Blender plays a pose bone as ``matrix = parent.matrix @ rest_rel @ basis`` (armature space), with
``rest_rel = parent.bone.matrix_local^-1 @ bone.matrix_local`` (the rest pose, roll included) and
``basis = T(location) R(rotation) S(scale)`` from the bone's channels. keyposer's skeleton plays
``R_j = R_parent q_j`` and ``p_j = p_parent + R_parent offset_j``; so a bone becomes a joint with
``q_j = rot(rest_rel) q_basis`` and ``offset_j = trans(rest_rel) + rot(rest_rel) location`` (animated
offsets where a bone other than the root has location keys), and each leaf bone's tail an end site
``(0, length, 0)`` in its own frame. The error points are the bone heads and the leaf tails.

The channels are read as the F-curves hold them (``location``, ``rotation_quaternion``,
``rotation_euler`` in the bone's order, ``rotation_axis_angle``), one value per frame of the range,
and made continuous first: one quaternion hemisphere from frame to frame, Euler triples made
compatible frame to frame (of the two Euler triples of each rotation, the one nearest the
frame before, with no 2 pi jumps: ``Matrix.to_euler(order, previous)``, as Blender's Euler filter), so that a sparse curve does
not interpolate across a flip that every frame being keyed hid. Legacy actions (Blender 4.2, 4.3)
and slotted actions (4.4 and later) are read through one function, :func:`action_fcurves`.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import bpy
import numpy as np
from mathutils import Euler

ROTATION_PATHS = ("rotation_quaternion", "rotation_euler", "rotation_axis_angle")
SUPPORTED_PATHS = ("location", *ROTATION_PATHS, "scale")


class RigError(ValueError):
    """The rig or its action cannot be reduced (the message says why)."""


def action_fcurves(obj: bpy.types.Object, action: bpy.types.Action | None = None):
    """The F-curves ``obj`` plays from ``action`` (its assigned one by default): a slotted action's
    channelbag for the object's slot (4.4 and later), else the legacy ``action.fcurves``."""
    action = action or obj.animation_data.action
    if hasattr(action, "slots"):
        from bpy_extras import anim_utils

        slot = obj.animation_data.action_slot if action == obj.animation_data.action else None
        if slot is None and len(action.slots):
            slot = action.slots[0]
        bag = anim_utils.action_get_channelbag_for_slot(action, slot) if slot is not None else None
        return list(bag.fcurves) if bag is not None else []
    return list(action.fcurves)


def assign_action(obj: bpy.types.Object, action: bpy.types.Action) -> None:
    """``action`` played by ``obj``: assigned, and on a slotted action (4.4 and later) its first slot
    (the one keyposer's actions have; the importer's too)."""
    obj.animation_data.action = action
    if hasattr(action, "slots") and len(action.slots):
        obj.animation_data.action_slot = action.slots[0]


@dataclass
class Curve:
    """One animated channel: its F-curve's address and where it sits in the bone's channels."""

    data_path: str
    index: int
    bone: str
    prop: str  # location | rotation_quaternion | rotation_euler | rotation_axis_angle | scale
    group: str | None


@dataclass
class Take:
    """What keyposer reads of the rig: the skeleton and its motion, and the curves behind them."""

    motion: object  # keyposer.Motion
    frames: np.ndarray  # (N,) the scene frames read
    curves: list[Curve]
    values: np.ndarray  # (N, C) every curve at every frame, continuous
    bone_names: list[str]
    notes: list[str] = field(default_factory=list)


def frame_span(scene: bpy.types.Scene, action: bpy.types.Action, which: str) -> tuple[int, int]:
    """The frames to reduce: the action's (``ACTION``), the scene's or its preview range."""
    if which == "SCENE":
        return scene.frame_start, scene.frame_end
    if which == "PREVIEW":
        if not scene.use_preview_range:
            raise RigError("the scene has no preview range: choose the scene's or the action's frames")
        return scene.frame_preview_start, scene.frame_preview_end
    start, end = action.frame_range
    return math.floor(start), math.ceil(end)


def read_take(obj: bpy.types.Object, span: tuple[int, int], fps: float, mm_per_unit: float = 1000.0) -> Take:
    """The armature ``obj``'s action over the frames ``span`` (module docs); lengths in Blender units
    (``mm_per_unit``: the scene's, 1000 times its unit scale)."""
    if obj is None or obj.type != "ARMATURE":
        raise RigError("select an armature: the active object is not one")
    if obj.animation_data is None or obj.animation_data.action is None:
        raise RigError(f"armature {obj.name} has no action to reduce")
    frames = np.arange(span[0], span[1] + 1)
    if len(frames) < 3:
        raise RigError(f"frames {span[0]} to {span[1]}: at least three frames are needed")
    bones = list(obj.data.bones)  # parents come before their children
    names = [b.name for b in bones]
    index = {name: i for i, name in enumerate(names)}
    curves, columns, notes = [], [], []
    skipped: set[str] = set()
    for fc in action_fcurves(obj):
        bone, prop = _bone_channel(fc.data_path)
        if bone is None or bone not in index or prop not in SUPPORTED_PATHS:
            skipped.add(fc.data_path)
            continue
        curves.append(Curve(fc.data_path, fc.array_index, bone, prop, fc.group.name if fc.group else None))
        columns.append(_values(fc, frames))
    if not curves:
        raise RigError(f"action {obj.animation_data.action.name} animates no bone of {obj.name}")
    if skipped:
        notes.append(f"{len(skipped)} animated properties that are not bone channels are left as they are")
    values = np.array(columns, dtype=np.float64).T  # (N, C)
    constrained = [pb.name for pb in obj.pose.bones if len(pb.constraints)]
    if constrained:
        notes.append(f"bones with constraints (read without them): {', '.join(constrained[:5])}")
    _make_continuous(obj, curves, values)
    motion = _motion(obj, bones, index, curves, values, fps, mm_per_unit)
    return Take(motion, frames, curves, values, names, notes)


def _values(fc: bpy.types.FCurve, frames: np.ndarray) -> np.ndarray:
    """The curve at every frame: its keys' values where it has one key on each of the frames (a
    mocap take as imported), else Blender's evaluation frame by frame."""
    points = fc.keyframe_points
    if len(points) >= len(frames) and not fc.modifiers:
        co = np.empty(2 * len(points))
        points.foreach_get("co", co)
        x, y = co[0::2], co[1::2]
        at = np.searchsorted(x, frames)
        if at[-1] < len(x) and np.array_equal(x[np.minimum(at, len(x) - 1)], frames):
            return y[at]
    return np.array([fc.evaluate(float(f)) for f in frames])


def _bone_channel(path: str) -> tuple[str | None, str]:
    if not path.startswith('pose.bones["'):
        return None, ""
    end = path.index('"]')
    return path[len('pose.bones["') : end], path[end + 3 :]


def _columns(curves: list[Curve], bone: str, prop: str) -> dict[int, int]:
    return {c.index: i for i, c in enumerate(curves) if c.bone == bone and c.prop == prop}


def _make_continuous(obj: bpy.types.Object, curves: list[Curve], values: np.ndarray) -> None:
    """Quaternions in one hemisphere from frame to frame, Euler triples compatible frame to frame."""
    for pb in obj.pose.bones:
        quat = _columns(curves, pb.name, "rotation_quaternion")
        if len(quat) == 4:
            cols = [quat[i] for i in range(4)]
            q = values[:, cols]
            flips = np.cumsum(np.concatenate([[0], (np.einsum("nd,nd->n", q[1:], q[:-1]) < 0)])) % 2
            values[:, cols] = np.where(flips[:, None] == 1, -q, q)
        euler = _columns(curves, pb.name, "rotation_euler")
        if euler:
            cols = [euler.get(i) for i in range(3)]
            rest = list(pb.rotation_euler)
            order = pb.rotation_mode if len(pb.rotation_mode) == 3 else "XYZ"
            prev = None
            for n in range(len(values)):
                e = Euler([values[n, c] if c is not None else rest[i] for i, c in enumerate(cols)], order)
                if prev is not None:  # of the two triples of this rotation, the one nearest the last
                    e = e.to_matrix().to_euler(order, prev)
                for i, c in enumerate(cols):
                    if c is not None:
                        values[n, c] = e[i]
                prev = e


def _channel(values: np.ndarray, cols: dict[int, int], size: int, rest: list[float]) -> np.ndarray:
    """``(N, size)`` a bone's property per frame: its curves, or the pose's value where none is keyed."""
    out = np.empty((len(values), size))
    for i in range(size):
        out[:, i] = values[:, cols[i]] if i in cols else rest[i]
    return out


def basis_quaternions(pb: bpy.types.PoseBone, curves: list[Curve], values: np.ndarray) -> np.ndarray:
    """``(N, 4)`` the bone's basis rotation per frame, from its rotation mode's curves, in keyposer's
    layout (scalar last: ``x, y, z, w``; Blender's is ``w, x, y, z``)."""
    from keyposer.rotations import euler_to_quat

    mode = pb.rotation_mode
    if mode == "QUATERNION":
        q = _channel(
            values, _columns(curves, pb.name, "rotation_quaternion"), 4, list(pb.rotation_quaternion)
        )
        return q[:, [1, 2, 3, 0]] / np.linalg.norm(q, axis=1, keepdims=True)
    if mode == "AXIS_ANGLE":
        aa = _channel(
            values, _columns(curves, pb.name, "rotation_axis_angle"), 4, list(pb.rotation_axis_angle)
        )
        axis = aa[:, 1:] / np.maximum(np.linalg.norm(aa[:, 1:], axis=1, keepdims=True), 1e-300)
        half = aa[:, :1] / 2
        return np.concatenate([np.sin(half) * axis, np.cos(half)], axis=1)
    e = _channel(values, _columns(curves, pb.name, "rotation_euler"), 3, list(pb.rotation_euler))
    # Blender's 'XYZ' turns about X first: R = Rz Ry Rx, keyposer's intrinsic order "ZYX"
    order = mode[::-1]
    angles = np.degrees(e[:, ["XYZ".index(a) for a in order]])
    return euler_to_quat(angles, order)


def _motion(obj, bones, index, curves, values, fps, mm_per_unit):
    import keyposer
    from keyposer.rotations import quat_mul, rotate_components

    n, j = len(values), len(bones)
    parents = np.array([index[b.parent.name] if b.parent else -1 for b in bones])
    offsets = np.zeros((j, 3))
    rest_q = np.zeros((j, 4))
    for i, b in enumerate(bones):
        rel = b.matrix_local if b.parent is None else b.parent.matrix_local.inverted() @ b.matrix_local
        offsets[i] = rel.translation
        w, x, y, z = rel.to_quaternion().normalized()
        rest_q[i] = (x, y, z, w)
    rotations = np.empty((n, j, 4))
    translations = np.broadcast_to(offsets, (n, j, 3)).copy()
    moved = False
    for i, b in enumerate(bones):
        pb = obj.pose.bones[b.name]
        if _columns(curves, b.name, "scale"):
            scale = _channel(values, _columns(curves, b.name, "scale"), 3, list(pb.scale))
            if np.abs(scale - 1).max() > 1e-6:
                raise RigError(f"bone {b.name} has animated scale; keyposer reads rotations and locations")
        rotations[:, i] = quat_mul(np.broadcast_to(rest_q[i], (n, 4)), basis_quaternions(pb, curves, values))
        loc_cols = _columns(curves, b.name, "location")
        if loc_cols:
            loc = _channel(values, loc_cols, 3, list(pb.location))
            translations[:, i] = offsets[i] + rotate_components(rest_q[i][:, None], loc.T).T
            moved = moved or i > 0
    leaves = [i for i in range(j) if not bones[i].children]
    tips = np.array([[0.0, bones[i].length, 0.0] for i in leaves]).reshape(-1, 3)
    return keyposer.Motion(
        joint_names=[b.name for b in bones],
        parents=parents,
        offsets=offsets,
        rotations=rotations,
        root_translation=translations[:, 0].copy(),
        fps=fps,
        end_sites=np.array(leaves, dtype=np.intp),
        end_offsets=tips,
        translations=translations if moved else None,
        # the error points: every bone's head, then every leaf bone's tail (armature_points' order)
        point_joints=np.concatenate([np.arange(j), leaves]).astype(np.intp),
        point_offsets=np.concatenate([np.zeros((j, 3)), tips]),
        unit="m",
        mm_per_unit=mm_per_unit,
        source=f"{obj.name} ({obj.animation_data.action.name})",
        format="blender",
    )


def armature_points(obj: bpy.types.Object, frames: np.ndarray) -> np.ndarray:
    """``(N, P, 3)`` what Blender plays: every bone's head and every leaf bone's tail in armature
    space, evaluated by Blender at each frame (``scene.frame_set``)."""
    scene = bpy.context.scene
    bones = list(obj.data.bones)
    leaves = [i for i, b in enumerate(bones) if not b.children]
    pose_order = {pb.name: i for i, pb in enumerate(obj.pose.bones)}
    order = np.array([pose_order[b.name] for b in bones])  # the armature's bone order
    out = np.empty((len(frames), len(bones) + len(leaves), 3))
    current = scene.frame_current
    heads = np.empty(len(bones) * 3)
    tails = np.empty(len(bones) * 3)
    for n, f in enumerate(frames):
        scene.frame_set(int(f))
        obj.pose.bones.foreach_get("head", heads)
        obj.pose.bones.foreach_get("tail", tails)
        out[n, : len(bones)] = heads.reshape(-1, 3)[order]
        out[n, len(bones) :] = tails.reshape(-1, 3)[order][leaves]
    scene.frame_set(current)
    return out


__all__ = [
    "Curve",
    "RigError",
    "Take",
    "action_fcurves",
    "armature_points",
    "assign_action",
    "frame_span",
    "read_take",
]
