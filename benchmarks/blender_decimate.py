"""Run inside Blender (a bpy venv; ``benchmarks/run.py --only blender``): the extension against
Blender's own F-curve Decimate at the same key count, both measured as Blender plays them.

For each BVH file and rig (Euler: the importer's default; quaternion): Decimate (RATIO, 5% of the
keys of every curve) on a copy of the dense action, then the extension with that key count, each
played by Blender at every frame against the dense action (mean over frames of the mean point
distance at the bone heads, over body height); keyposer's own hermite figure for the
extension's keys; and the times: Decimate's, the extension's (reading, choosing, writing and
measuring; best of three runs, keyposer loaded before) and keyposer's own for the same request
on the BVH file (reading it and choosing).
Prints one line ``KEYPOSER_RESULT {json}``; argument: JSON ``{"zip": PATH, "files": [PATH, ...]}``.
"""

from __future__ import annotations

import importlib
import json
import sys
import time
from pathlib import Path

import bpy
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))  # the scene helpers
from blender_extension_check import clear

RATIO = 0.05
REPEAT = 3  # runs timed, the best kept (the machine is shared; keyposer is loaded before: warm_up)


def decimate(obj) -> float:
    """Blender's Graph Editor Decimate on every curve of the object's action; its seconds."""
    win = bpy.context.window_manager.windows[0]
    area = next(a for a in win.screen.areas if a.type in ("DOPESHEET_EDITOR", "GRAPH_EDITOR"))
    area.ui_type = "FCURVES"
    area.spaces.active.dopesheet.show_only_selected = False
    region = next(r for r in area.regions if r.type == "WINDOW")
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    with bpy.context.temp_override(window=win, area=area, region=region):
        bpy.ops.graph.select_all(action="SELECT")
        start = time.perf_counter()
        bpy.ops.graph.decimate(mode="RATIO", factor=1 - RATIO)  # the fraction of keys it removes
        return time.perf_counter() - start


def run_file(path: str, mode: str, ext: str) -> dict:
    import keyposer
    from keyposer.io import blender_scene as rig  # from the extension's wheel

    reduce = importlib.import_module(f"{ext}.reduce")
    clear()
    bpy.ops.import_anim.bvh(filepath=path, rotate_mode=mode)
    obj = bpy.context.active_object
    scene = bpy.context.scene
    dense = obj.animation_data.action
    span = rig.frame_span(scene, dense, "ACTION")
    first = int(span[0])
    take = rig.read_take(obj, span, scene.render.fps)
    height = take.motion.height()
    original = rig.armature_points(obj, take.frames)

    copy = dense.copy()
    rig.assign_action(obj, copy)
    decimate_s = decimate(obj)
    counts = [len(fc.keyframe_points) for fc in rig.action_fcurves(obj)]
    decimated = rig.armature_points(obj, take.frames)
    decimate_error = float(np.linalg.norm(decimated - original, axis=-1).mean() / height)
    rig.assign_action(obj, dense)
    bpy.data.actions.remove(copy)

    count = int(np.median(counts))
    times = []
    for _ in range(REPEAT):
        if obj.animation_data.action is not dense:  # the last run's keys: back to the dense action
            reduced = obj.animation_data.action
            rig.assign_action(obj, dense)
            bpy.data.actions.remove(reduced)
        start = time.perf_counter()
        bpy.ops.anim.keyposer_reduce(count=count)
        times.append(time.perf_counter() - start)
    extension_s = min(times)
    outcome = reduce.LAST[0]
    extension_error = outcome.mean_mm / 1000 / height  # the scene's unit is the metre here
    keys = np.asarray([round(p.co[0]) - first for p in rig.action_fcurves(obj)[0].keyframe_points])
    own = keyposer.Evaluator(take.motion).evaluate(keys, "hermite").mean_position_error / height

    times = []
    for _ in range(REPEAT):  # keyposer on the BVH file: read it, choose the same count
        start = time.perf_counter()
        keyposer.extract(keyposer.load(path), count=count, interpolation="hermite")
        times.append(time.perf_counter() - start)
    cli_s = min(times)
    bones = len(obj.data.bones)
    return {
        "file": path, "rig": "quaternion" if mode == "QUATERNION" else "Euler", "frames": len(take.frames),
        "bones": bones, "keys": count, "decimate_keys": [min(counts), max(counts)],
        "decimate": decimate_error, "extension": extension_error, "keyposer_hermite": own,
        "decimate_s": decimate_s, "extension_s": extension_s, "keyposer_s": cli_s,
    }  # fmt: skip


def warm_up(path: str) -> None:
    """The operator once, untimed, on the first 200 frames of ``path``: keyposer and the modules it
    uses are loaded once a Blender session, as the command line's own start is not in its time."""
    clear()
    bpy.ops.import_anim.bvh(filepath=path)
    bpy.context.scene.frame_preview_start, bpy.context.scene.frame_preview_end = 1, 200
    bpy.context.scene.use_preview_range = True
    bpy.ops.anim.keyposer_reduce(count=10, frame_range="PREVIEW")
    bpy.context.scene.use_preview_range = False


def main() -> None:
    args = json.loads(sys.argv[-1])
    bpy.ops.extensions.package_install_files(
        filepath=args["zip"], repo="user_default", enable_on_install=True
    )
    ext = "bl_ext.user_default.keyposer_reduce"
    importlib.import_module(ext)
    warm_up(args["files"][0])
    rows = [run_file(path, mode, ext) for path in args["files"] for mode in ("NATIVE", "QUATERNION")]
    print("KEYPOSER_RESULT " + json.dumps({"blender": bpy.app.version_string, "rows": rows}))


if __name__ == "__main__":
    main()
