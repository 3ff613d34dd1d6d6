"""The reduced action: every animated curve keyed at the chosen frames, as Bezier curves that play
the fitted cubic Hermite curve of each channel.

Between keys ``a < b`` (``h = b - a`` frames) with values ``y_a, y_b`` and tangents ``m_a, m_b``
(value per frame), a Bezier segment with control points ``(a, y_a)``, ``(a + h/3, y_a + m_a h/3)``,
``(b - h/3, y_b - m_b h/3)``, ``(b, y_b)`` has its time linear in the curve's parameter, so it *is*
the cubic Hermite curve of those values and tangents. The handles are ``FREE`` (Blender would
recompute ``AUTO`` ones). The tangents are fitted by least squares to the dense channels
themselves, as the F-curves hold them (``keyposer.io.blender_scene.curve_tangents``): quaternion
components and locations each on its own, a bone's Euler angles together on the movement they
make of what hangs from the bone (near gimbal lock two angles turn about one axis, and only one
combination of them need fit; a twist about a limb's axis moves little).

Key types (:func:`key_types`): a key is a ``KEYFRAME`` (an extreme) where the motion turns back at
it, a ``BREAKDOWN`` where it only shapes the way between its neighbours. With ``p`` the error
points at keys ``k_{i-1} < k_i < k_{i+1}``, ``a = p(k_i) - p(k_{i-1})`` and ``b = p(k_{i+1}) - p(k_i)``:
key ``i`` is an extreme when, for some point that moves at least 2% of body height into or out of
it, ``a . b < 0`` (the point reverses); the first and last keys are extremes.
"""

from __future__ import annotations

import bpy
import numpy as np

from keyposer.io.blender_scene import Take, action_fcurves, assign_action

DENSE_PROPERTY = "keyposer_dense"  # on a reduced action: the name of the dense action it reduces


def new_action(obj: bpy.types.Object, name: str):
    """A new action for ``obj`` and a function that adds an F-curve to it: legacy ``action.fcurves``
    (Blender 4.2, 4.3), else a layer, a keyframe strip and the object's slot's channelbag (4.4+),
    each curve's group made once and set (its ``fcurves.new`` takes a group's name only from 5.0 on)."""
    action = bpy.data.actions.new(name)
    if not hasattr(action, "slots"):
        return action, lambda path, index, group: action.fcurves.new(
            path, index=index, action_group=group or ""
        )
    slot = action.slots.new(id_type="OBJECT", name=obj.name)
    strip = action.layers.new("Layer").strips.new(type="KEYFRAME")
    bag = strip.channelbag(slot, ensure=True)
    groups: dict[str, bpy.types.ActionGroup] = {}

    def add(path: str, index: int, group: str | None) -> bpy.types.FCurve:
        fcurve = bag.fcurves.new(path, index=index)
        if group:
            if group not in groups:
                groups[group] = bag.groups.new(group)
            fcurve.group = groups[group]
        return fcurve

    return action, add


EXTREME_MOVE = 0.02  # of body height: a point that moves less is not a turn of the motion


def key_types(points: np.ndarray, keys: np.ndarray, height: float) -> list[str]:
    """``KEYFRAME`` or ``BREAKDOWN`` for each key (module docs); ``points`` ``(N, P, 3)``."""
    at = points[keys]  # (K, P, 3)
    into, out = at[1:-1] - at[:-2], at[2:] - at[1:-1]
    moving = np.maximum(np.linalg.norm(into, axis=-1), np.linalg.norm(out, axis=-1)) >= EXTREME_MOVE * height
    turns = (np.einsum("kpd,kpd->kp", into, out) < 0) & moving
    inner = ["KEYFRAME" if t else "BREAKDOWN" for t in turns.any(axis=1)]
    return ["KEYFRAME", *inner, "KEYFRAME"] if len(keys) > 1 else ["KEYFRAME"] * len(keys)


def write_keys(obj: bpy.types.Object, take: Take, keys: np.ndarray, fps: float, name: str):
    """The reduced action (module docs), assigned to ``obj``; the curves the take did not read
    (properties that are not bone channels) are copied as they are."""
    from keyposer.io.blender_scene import curve_tangents

    dense = obj.animation_data.action
    read = {(c.data_path, c.index) for c in take.curves}
    kept = [fc for fc in action_fcurves(obj) if (fc.data_path, fc.array_index) not in read]
    action, add_curve = new_action(obj, name)
    frames = take.frames[keys].astype(np.float64)
    tangents = curve_tangents(take, keys) / fps  # per frame
    types = key_types(take.motion.points(), keys, take.motion.height())
    gaps = np.diff(frames)
    before = np.concatenate([[gaps[0]], gaps]) / 3  # handle lengths in frames
    after = np.concatenate([gaps, [gaps[-1]]]) / 3
    for c, curve in enumerate(take.curves):
        y, m = take.values[keys, c], tangents[:, c]
        points = add_curve(curve.data_path, curve.index, curve.group).keyframe_points
        points.add(len(frames))
        points.foreach_set("co", np.column_stack([frames, y]).ravel())
        points.foreach_set("handle_left", np.column_stack([frames - before, y - m * before]).ravel())
        points.foreach_set("handle_right", np.column_stack([frames + after, y + m * after]).ravel())
        for p, kind in zip(points, types, strict=True):
            p.interpolation = "BEZIER"
            p.handle_left_type = p.handle_right_type = "FREE"
            p.type = kind
    for fc in kept:  # copied as they are
        points = add_curve(fc.data_path, fc.array_index, fc.group.name if fc.group else None).keyframe_points
        n = len(fc.keyframe_points)
        points.add(n)
        for prop in ("co", "handle_left", "handle_right"):
            buf = np.empty(2 * n)
            fc.keyframe_points.foreach_get(prop, buf)
            points.foreach_set(prop, buf)
        for new, old in zip(points, fc.keyframe_points, strict=True):
            new.interpolation, new.handle_left_type, new.handle_right_type = (
                old.interpolation,
                old.handle_left_type,
                old.handle_right_type,
            )
    action[DENSE_PROPERTY] = dense.name
    assign_action(obj, action)
    return action


__all__ = ["DENSE_PROPERTY", "new_action", "write_keys"]
