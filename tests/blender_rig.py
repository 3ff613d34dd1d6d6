"""Run inside Blender (imported by the check scripts): a rig as an animator's rig is, not as a BVH
importer makes one, built in the scene from a shared BVH file. Two foot controls beside the
skeleton (three root bones, each control animated), scale keys of 1 but for an exporter's rounding
(Maya's FBX exporter writes every bone's scale so, to 4e-5), and keys on the armature object itself.
Nothing is written to the repository: the rig lives in the scene, or in a temporary FBX file."""

from __future__ import annotations

import bpy
import numpy as np

CONTROLS = ("LeftFootCtrl", "RightFootCtrl")
ROUNDED = 3e-5  # the largest stray of the rounded scale keys from 1
SCALED_BONES = 3  # bones below the root whose scale is keyed


def build(bvh: str, rotate_mode: str = "QUATERNION") -> object:
    """The rig, active: ``bvh`` imported, then the controls, the rounded scale and the object's keys."""
    bpy.ops.import_anim.bvh(filepath=bvh, rotate_mode=rotate_mode)
    obj = bpy.context.active_object
    bpy.context.view_layer.objects.active = obj
    first, last = (int(f) for f in obj.animation_data.action.frame_range)
    bpy.ops.object.mode_set(mode="EDIT")
    for n, name in enumerate(CONTROLS):
        bone = obj.data.edit_bones.new(name)
        bone.head, bone.tail = (0.2 - 0.4 * n, 0.0, 0.0), (0.2 - 0.4 * n, 0.1, 0.0)  # no parent: a root
    bpy.ops.object.mode_set(mode="OBJECT")
    rng = np.random.default_rng(5)
    scaled = [pb for pb in obj.pose.bones if pb.parent is not None][:SCALED_BONES]
    for frame in range(first, last + 1):
        for n, name in enumerate(CONTROLS):
            control = obj.pose.bones[name]
            control.location = (0.0, 0.05 * np.sin(frame / 20 + n), 0.0)
            control.keyframe_insert("location", frame=frame)
        for pb in scaled:
            pb.scale = tuple(1 + rng.uniform(-ROUNDED, ROUNDED, 3))
            pb.keyframe_insert("scale", frame=frame)
    obj.keyframe_insert("location", frame=first)  # the armature object's own curves
    obj.keyframe_insert("location", frame=last)
    return obj
