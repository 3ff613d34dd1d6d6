"""Run inside Blender (a bpy venv, ``tests/test_blender_extension.py``): install the extension from
its zip as an animator would, import shared BVH files with Blender's own importer, reduce them with
the operator, and measure what Blender plays. Prints one line ``KEYPOSER_RESULT {json}``.

Argument: JSON ``{"zip": PATH, "cases": [{"bvh": PATH, "rotate_mode": "NATIVE" | "QUATERNION",
"ratio": R}, ...], "rigs": [{"bvh": PATH, "count": K}, ...]}`` (rigs: ``blender_rig.py``'s, from BVH files).
"""

from __future__ import annotations

import importlib
import json
import sys

import bpy
import numpy as np


def clear() -> None:
    """An empty scene (``read_factory_settings`` would disable the extension again)."""
    for obj in list(bpy.data.objects):
        bpy.data.objects.remove(obj)
    for action in list(bpy.data.actions):
        bpy.data.actions.remove(action)
    for arm in list(bpy.data.armatures):
        bpy.data.armatures.remove(arm)


FEW_KEYS = 0.02  # of the frames, with contacts kept


def played(rig, obj, action, frames) -> np.ndarray:
    """Blender's own evaluation of ``action`` on ``obj`` (bone heads, every frame)."""
    rig.assign_action(obj, action)
    return rig.armature_points(obj, frames)


def keyed_frames(rig, obj) -> list[list[float]]:
    return [sorted({round(p.co[0], 3) for p in fc.keyframe_points}) for fc in rig.action_fcurves(obj)]


def curve_groups(rig, obj) -> dict:
    """Each F-curve of the object's action by its channel: the name of its group (a bone's), or None."""
    return {
        (fc.data_path, fc.array_index): fc.group.name if fc.group else None for fc in rig.action_fcurves(obj)
    }


def run_case(case: dict, ext: str) -> dict:
    import keyposer
    from keyposer.io import blender_scene as rig  # from the extension's wheel

    reduce = importlib.import_module(f"{ext}.reduce")
    clear()
    bpy.ops.import_anim.bvh(filepath=case["bvh"], rotate_mode=case["rotate_mode"])
    obj = bpy.context.active_object
    scene = bpy.context.scene
    dense = obj.animation_data.action
    out: dict = {"rotation_modes": sorted({pb.rotation_mode for pb in obj.pose.bones})}
    out["slotted"] = hasattr(dense, "slots")

    # the motion the extension reads, against keyposer's reading of the same BVH file
    span = rig.frame_span(scene, dense, "ACTION")
    first = int(span[0])
    take = rig.read_take(obj, span, scene.render.fps)
    ours = take.motion.points()
    reference = keyposer.load(case["bvh"])
    ref = reference.fk()
    joints = [take.layout.names.index(name) for name in reference.joint_names]
    n = min(len(ref), len(ours))  # both Y up: keyposer reads Blender's world (Z up) as BVH's axes
    out["fk_vs_bvh"] = float(np.abs(ref[:n] - ours[:n, joints]).max() / reference.height())
    out["height_vs_bvh"] = abs(take.motion.height() / reference.height() - 1)
    dense_played = played(rig, obj, dense, take.frames)
    out["fk_vs_blender"] = float(np.abs(dense_played - ours).max() / take.motion.height())
    out["height"] = take.motion.height()
    out["frames"] = len(take.frames)

    # the operator, and Blender's own measure of what it wrote
    groups = curve_groups(rig, obj)
    result = bpy.ops.anim.keyposer_reduce(ratio=case["ratio"])
    outcome = reduce.LAST[0]
    reduced = obj.animation_data.action
    out["result"] = sorted(result)
    out["actions"] = sorted(a.name for a in bpy.data.actions)
    out["assigned"] = reduced.name
    out["dense_fake_user"] = bool(dense.use_fake_user)
    frames = keyed_frames(rig, obj)
    out["curves"] = len(frames)
    # every curve in its bone's group, as in the Dope Sheet
    out["groups_kept"] = curve_groups(rig, obj) == groups
    out["grouped"] = sum(g is not None for g in groups.values())
    out["same_frames_on_every_curve"] = all(f == frames[0] for f in frames)
    out["keys"] = len(frames[0])
    out["handle_types"] = sorted(
        {
            t
            for fc in rig.action_fcurves(obj)
            for p in fc.keyframe_points
            for t in (p.handle_left_type, p.handle_right_type)
        }
    )
    types = [[p.type for p in fc.keyframe_points] for fc in rig.action_fcurves(obj)]
    out["key_types"] = types[0]
    out["same_types_on_every_curve"] = all(t == types[0] for t in types)
    out["interpolations"] = sorted(
        {p.interpolation for fc in rig.action_fcurves(obj) for p in fc.keyframe_points}
    )
    reduced_played = played(rig, obj, reduced, take.frames)
    written = np.asarray([round(f) - first for f in frames[0]])
    emulated = rig.played_motion(take, written).points()  # Blender's F-curves, played without it
    out["emulated_vs_blender"] = float(np.abs(emulated - reduced_played).max() / take.motion.height())
    dist = np.linalg.norm(reduced_played - dense_played, axis=-1)
    out["blender_mean"] = float(dist.mean(axis=1).mean())  # Blender units
    out["reported_mean_mm"] = outcome.mean_mm
    out["reported_worst_mm"] = outcome.worst_mm
    out["blender_worst"] = float(dist.max())
    out["slide_ratio"], out["slide_absent"] = outcome.slide_ratio, outcome.slide_absent
    out["summary"] = outcome.summary()
    # with contacts kept: planted feet within 1.5x the original's speed, as Blender plays them
    rig.assign_action(obj, dense)
    bpy.data.actions.remove(reduced)
    bpy.ops.anim.keyposer_reduce(ratio=case["ratio"], contacts=True)
    out["contacts_slide_ratio"] = reduce.LAST[0].slide_ratio
    reduced = obj.animation_data.action
    # keyposer's own hermite figure for the same keys, on the motion it read
    keys = np.asarray([round(f) - first for f in frames[0]])
    evaluator = keyposer.Evaluator(take.motion)
    out["keyposer_hermite_mean"] = float(evaluator.evaluate(keys, "hermite").mean_position_error)

    # again on the reduced action: refused, nothing changed
    try:
        bpy.ops.anim.keyposer_reduce(ratio=case["ratio"])
        out["again"] = "ran"
    except RuntimeError as e:
        out["again"] = str(e)
    out["actions_after_again"] = sorted(a.name for a in bpy.data.actions)

    # selected keys stay keys: select three keys of the dense action, reduce it again
    rig.assign_action(obj, dense)
    pins = [first + 101, first + 333, first + 517]
    for fc in rig.action_fcurves(obj):
        for p in fc.keyframe_points:
            p.select_control_point = round(p.co[0]) in pins
    bpy.data.actions.remove(reduced)
    bpy.ops.anim.keyposer_reduce(ratio=case["ratio"], keep_selected=True)
    kept = {round(f) for f in keyed_frames(rig, obj)[0]}
    out["pins_kept"] = all(p in kept for p in pins)

    # an error budget holds in what Blender plays, not only in keyposer's own playback
    bpy.data.actions.remove(obj.animation_data.action)
    rig.assign_action(obj, dense)
    bpy.ops.anim.keyposer_reduce(max_error=case["budget"])
    dist = np.linalg.norm(played(rig, obj, obj.animation_data.action, take.frames) - dense_played, axis=-1)
    height = take.motion.height()
    out["budget"] = {
        "keys": reduce.LAST[0].keys,
        "mean": float(dist.mean(axis=1).mean() / height),
        "joint": float(dist.max() / height),
        "notes": reduce.LAST[0].notes,
    }

    # few keys with contacts kept (2%: where an Euler rig's curves slide the feet that keyposer's
    # quaternion curves keep planted)
    bpy.data.actions.remove(obj.animation_data.action)
    rig.assign_action(obj, dense)
    bpy.ops.anim.keyposer_reduce(ratio=FEW_KEYS, contacts=True)
    out["few_contacts"] = {"slide_ratio": reduce.LAST[0].slide_ratio, "notes": reduce.LAST[0].notes}
    return out


def run_undo_case(case: dict) -> dict:
    """Ctrl-Z after the operator: the state before it, as Blender's undo stack restores it (the
    operator run as the interface runs it, with an undo step; data blocks fetched again by name,
    as undo reloads them)."""
    clear()
    bpy.ops.import_anim.bvh(filepath=case["bvh"], rotate_mode=case["rotate_mode"])
    name = bpy.context.active_object.name

    def state() -> dict:
        obj = bpy.data.objects[name]
        return {
            "actions": sorted(a.name for a in bpy.data.actions),
            "assigned": obj.animation_data.action.name,
            "fake_users": sorted(a.name for a in bpy.data.actions if a.use_fake_user),
        }

    bpy.ops.ed.undo_push(message="imported")
    before = state()
    bpy.ops.anim.keyposer_reduce("EXEC_DEFAULT", True, ratio=case["ratio"])  # True: an undo step
    after = state()
    bpy.ops.ed.undo()
    undone = state()
    bpy.ops.ed.redo()
    return {"before": before, "after": after, "undone": undone, "redone": state()}


def run_flip_case(case: dict, ext: str) -> dict:
    """Curves as imported may jump where the rotation does not (``io.blender_scene``: made
    continuous before fitting): from the middle frame on, one Euler bone's triple replaced by the
    other triple of the same rotation ``(x + pi, pi - y, z + pi)`` and another's X angle by
    ``x + 2 pi`` (or, on a quaternion rig, one bone's quaternion negated). The rig plays the same;
    the extension must read it, and reduce it, as the take without the jumps."""
    from keyposer.io import blender_scene as rig

    reduce = importlib.import_module(f"{ext}.reduce")
    clear()
    bpy.ops.import_anim.bvh(filepath=case["bvh"], rotate_mode=case["rotate_mode"])
    obj, scene = bpy.context.active_object, bpy.context.scene
    dense = obj.animation_data.action
    span = rig.frame_span(scene, dense, "ACTION")
    before = rig.read_take(obj, span, scene.render.fps)
    played_before = played(rig, obj, dense, before.frames)
    bpy.ops.anim.keyposer_reduce(ratio=case["ratio"])
    mean_before = reduce.LAST[0].mean_mm
    rig.assign_action(obj, dense)
    bpy.data.actions.remove(bpy.data.actions[dense.name + ".keys"])
    dense.use_fake_user = False
    middle = span[len(span) // 2]
    by_bone: dict[str, dict[str, list]] = {}
    for fc in rig.action_fcurves(obj):
        if fc.data_path.startswith("pose.bones[") and "rotation" in fc.data_path:
            by_bone.setdefault(fc.data_path, {})[fc.array_index] = fc
    paths = [p for p in by_bone if len(by_bone[p]) >= 3][1:3]  # two bones below the root
    for n, path in enumerate(paths):
        curves = by_bone[path]
        for k in range(len(curves[0].keyframe_points)):
            if curves[0].keyframe_points[k].co[0] < middle:
                continue
            if "quaternion" in path:
                change = {i: (lambda v: -v) for i in range(4)}
            elif n == 0:
                change = {0: lambda v: v + np.pi, 1: lambda v: np.pi - v, 2: lambda v: v + np.pi}
            else:
                change = {0: lambda v: v + 2 * np.pi}
            for i, f in change.items():
                point = curves[i].keyframe_points[k]
                point.co[1] = f(point.co[1])
                point.handle_left[1] = point.handle_right[1] = point.co[1]
    for fc in rig.action_fcurves(obj):
        fc.update()
    take = rig.read_take(obj, span, scene.render.fps)
    height = take.motion.height()
    out: dict = {"bones_jumping": len(paths)}
    out["blender_plays_the_same"] = float(
        np.abs(played(rig, obj, dense, take.frames) - played_before).max() / height
    )
    out["fk_vs_before"] = float(np.abs(take.motion.points() - before.motion.points()).max() / height)
    jumped = [fc for path in paths for fc in by_bone[path].values()]
    raw = np.array([[fc.evaluate(float(f)) for f in take.frames] for fc in jumped]).T
    out["raw_largest_step"] = float(np.abs(np.diff(raw, axis=0)).max())
    out["read_vs_before"] = float(np.abs(take.values - before.values).max())  # the curves as read
    bpy.ops.anim.keyposer_reduce(ratio=case["ratio"])
    out["mean_mm"], out["mean_mm_before"] = reduce.LAST[0].mean_mm, mean_before
    return out


def run_skinned_case(case: dict, ext: str) -> dict:
    """The rig of ``case`` with a mesh it deforms (an Armature modifier, as a skinned character
    has), reduced: what the operator reports, and the mesh's state after (the operator sets the
    mesh aside while Blender plays the keys for the report, ``io.blender_scene.armature_points``)."""
    reduce = importlib.import_module(f"{ext}.reduce")
    clear()
    bpy.ops.import_anim.bvh(filepath=case["bvh"], rotate_mode=case["rotate_mode"])
    obj = bpy.context.active_object
    bpy.ops.mesh.primitive_uv_sphere_add(segments=64, ring_count=32, radius=10)
    mesh = bpy.context.active_object
    mesh.parent = obj
    modifier = mesh.modifiers.new("skin", "ARMATURE")
    modifier.object = obj
    group = mesh.vertex_groups.new(name=obj.data.bones[0].name)  # the root bone carries the mesh
    group.add(list(range(len(mesh.data.vertices))), 1.0, "REPLACE")
    bpy.context.view_layer.objects.active = obj
    seen = {"frames": 0, "deformed": 0}  # frames Blender played, and at how many it deformed the mesh

    def spy(scene, depsgraph) -> None:
        seen["frames"] += 1
        seen["deformed"] += any(u.id.original == mesh for u in depsgraph.updates if u.is_updated_geometry)

    bpy.app.handlers.frame_change_post.append(spy)
    try:
        result = bpy.ops.anim.keyposer_reduce(ratio=case["ratio"])
    finally:
        bpy.app.handlers.frame_change_post.remove(spy)
    outcome = reduce.LAST[0]
    return {
        **seen,
        "result": sorted(result),
        "keys": outcome.keys,
        "reported_mean_mm": outcome.mean_mm,
        "reported_worst_mm": outcome.worst_mm,
        "mesh_hidden_after": mesh.hide_viewport,
        "modifier_after": [m.type for m in mesh.modifiers],
    }


def run_constrained_case(case: dict, ext: str, kind: str, budget: str | None = None) -> dict:
    """The rig of ``case`` with what the rig as read leaves out (``kind``: ``"constraint"``, an IK
    chain of two bones reaching for an empty that stands still; ``"driver"``, a driver setting one
    bone's first rotation channel from the frame; ``"nla"``, an NLA track whose strip moves a bone
    the action does not; ``"turn"``, a constraint that turns a bone by three times another's turn
    besides its own: a Transformation constraint, rotation to rotation in local space, extrapolated),
    reduced (to ``budget`` where given, else to ``case["ratio"]``): what the operator reports against
    Blender's own playback of the dense action and of the reduced one, with it."""
    from keyposer.io import blender_scene as rig

    reduce = importlib.import_module(f"{ext}.reduce")
    clear()
    bpy.ops.import_anim.bvh(filepath=case["bvh"], rotate_mode=case["rotate_mode"])
    obj, scene = bpy.context.active_object, bpy.context.scene
    dense = obj.animation_data.action
    bone = obj.pose.bones[obj.data.bones[3].name]
    if kind == "constraint":
        bpy.ops.object.empty_add(location=(0.3, 0.0, 0.0))
        ik = bone.constraints.new("IK")
        ik.target, ik.chain_count = bpy.context.active_object, 2
    elif kind == "turn":
        turn = bone.constraints.new("TRANSFORM")
        turn.target, turn.subtarget = obj, obj.data.bones[2].name
        turn.map_from = turn.map_to = "ROTATION"
        turn.target_space = turn.owner_space = "LOCAL"
        turn.use_motion_extrapolate = True
        for axis in "xyz":
            setattr(turn, f"from_min_{axis}_rot", -0.1)
            setattr(turn, f"from_max_{axis}_rot", 0.1)
            setattr(turn, f"to_min_{axis}_rot", -0.3)
            setattr(turn, f"to_max_{axis}_rot", 0.3)
    elif kind == "driver":
        channel = "rotation_quaternion" if bone.rotation_mode == "QUATERNION" else "rotation_euler"
        driver = bone.driver_add(channel, 1 if channel == "rotation_quaternion" else 0).driver
        driver.type, driver.expression = "SCRIPTED", "frame / 300"
    else:  # an action of the bone's location alone, in a strip of an NLA track below the action
        extra = bpy.data.actions.new("extra")
        rig.assign_action(obj, extra)
        for frame, x in ((1, 0.0), (400, 5.0)):
            bone.location = (x, 0.0, 0.0)
            bone.keyframe_insert("location", frame=frame)
        bone.location = (0.0, 0.0, 0.0)
        obj.animation_data.nla_tracks.new().strips.new("extra", 1, extra)
        rig.assign_action(obj, dense)
    bpy.context.view_layer.objects.active = obj
    frames = rig.frame_span(scene, dense, "ACTION")
    dense_played = played(rig, obj, dense, frames)
    if budget:
        bpy.ops.anim.keyposer_reduce(max_error=budget)
    else:
        bpy.ops.anim.keyposer_reduce(ratio=case["ratio"])
    outcome = reduce.LAST[0]
    reduced_played = played(rig, obj, obj.animation_data.action, frames)
    dist = np.linalg.norm(reduced_played - dense_played, axis=-1)
    height = rig.read_take(obj, frames, scene.render.fps).motion.height()
    return {
        "blender_mean": float(dist.mean(axis=1).mean()),
        "blender_worst": float(dist.max()),
        "reported_mean_mm": outcome.mean_mm,
        "reported_worst_mm": outcome.worst_mm,
        "height": height,
        "notes": outcome.notes,
        "keys": outcome.keys,
        "actions": sorted(a.name for a in bpy.data.actions),
    }


def run_rig_case(case: dict, ext: str) -> dict:
    """An animator's rig (``blender_rig.py``: controls beside the skeleton, rounded scale keys, keys
    on the object) built from ``case["bvh"]``, written by Blender's FBX exporter and imported back
    (or the FBX file ``case["fbx"]``, someone else's), read, reduced to ``count`` keys, and played
    by Blender."""
    import blender_rig
    from keyposer.io import blender_files
    from keyposer.io import blender_scene as rig

    reduce = importlib.import_module(f"{ext}.reduce")
    clear()
    path = case.get("fbx", "rig.fbx")
    if "fbx" not in case:
        blender_rig.build(case["bvh"])
        bpy.ops.export_scene.fbx(filepath=path, add_leaf_bones=False, bake_anim_simplify_factor=0.0)
        clear()
    with blender_files._lights_importable(bpy):  # Blender 5.0's importer fails on lights without it
        bpy.ops.import_scene.fbx(filepath=path)
    obj = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    bpy.context.view_layer.objects.active = obj
    scene = bpy.context.scene
    dense = obj.animation_data.action
    take = rig.read_take(obj, rig.frame_span(scene, dense, "ACTION"), scene.render.fps)
    height = take.motion.height()
    dense_played = played(rig, obj, dense, take.frames)
    out: dict = {"root_bones": sum(b.parent is None for b in obj.data.bones), "notes": take.notes}
    out["joints"], out["bones"] = take.motion.n_joints, len(obj.data.bones)
    out["fk_vs_blender"] = float(np.abs(dense_played - take.motion.points()).max() / height)
    out["result"] = sorted(bpy.ops.anim.keyposer_reduce(count=case["count"]))
    outcome = reduce.LAST[0]
    reduced = obj.animation_data.action
    out["assigned"], out["dense"] = reduced.name, dense.name
    curves = rig.action_fcurves(obj)
    bone_curves = [fc for fc in curves if fc.data_path.startswith("pose.bones[")]
    frames = [sorted({round(p.co[0], 3) for p in fc.keyframe_points}) for fc in bone_curves]
    out["same_frames_on_every_curve"] = all(f == frames[0] for f in frames)
    out["keys"] = len(frames[0])
    out["curves"], out["dense_curves"] = len(curves), len(rig.action_fcurves(obj, dense))
    # the armature object's own curves: left as they were (each against the dense action's curve
    # of the same path and index: the new action may hold its curves in another order)
    dense_curves = {(fc.data_path, fc.array_index): fc for fc in rig.action_fcurves(obj, dense)}
    out["other_curves"] = [
        [len(fc.keyframe_points), len(dense_curves[fc.data_path, fc.array_index].keyframe_points)]
        for fc in curves
        if not fc.data_path.startswith("pose.bones[")
    ]
    reduced_played = played(rig, obj, reduced, take.frames)
    written = np.asarray([round(f) - int(take.frames[0]) for f in frames[0]])
    emulated = rig.played_motion(take, written).points()
    out["emulated_vs_blender"] = float(np.abs(emulated - reduced_played).max() / height)
    dist = np.linalg.norm(reduced_played - dense_played, axis=-1)
    out["blender_mean"], out["blender_worst"] = float(dist.mean(axis=1).mean()), float(dist.max())
    out["reported_mean_mm"], out["reported_worst_mm"] = outcome.mean_mm, outcome.worst_mm
    out["mm_per_unit"], out["height"] = take.motion.mm_per_unit, height
    out["outcome_notes"] = outcome.notes
    return out


def main() -> None:
    args = json.loads(sys.argv[-1])
    bpy.ops.extensions.package_install_files(
        filepath=args["zip"], repo="user_default", enable_on_install=True
    )
    ext = "bl_ext.user_default.keyposer_reduce"
    importlib.import_module(ext)
    import keyposer

    out = {"blender": bpy.app.version_string, "numpy": np.__version__, "keyposer": keyposer.__file__}
    out["operator"] = hasattr(bpy.ops.anim, "keyposer_reduce")
    out["cases"] = [run_case(case, ext) for case in args["cases"]]
    out["rigs"] = [run_rig_case(case, ext) for case in args.get("rigs", [])]
    out["undo"] = run_undo_case(args["cases"][0])
    out["skinned"] = run_skinned_case(args["cases"][0], ext)
    out["constrained"] = run_constrained_case(args["cases"][0], ext, "constraint")
    out["driven"] = run_constrained_case(args["cases"][0], ext, "driver")
    out["nla"] = run_constrained_case(args["cases"][0], ext, "nla")
    out["budget_beyond"] = run_constrained_case(args["cases"][0], ext, "turn", args["cases"][0]["budget"])
    out["flips"] = [run_flip_case(case, ext) for case in args["cases"]]
    print("KEYPOSER_RESULT " + json.dumps(out))


if __name__ == "__main__":
    main()
