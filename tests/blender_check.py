"""Run inside Blender (``blender -b --factory-startup --python-exit-code 1 --python THIS -- ARGS``):
import a glTF file with Blender's own importer and report what Blender plays.

ARGS: FILE.glb FPS OUT.json IMPORT FRAME... Prints nothing; writes OUT.json with the key frames
of every F-curve of the imported action(s), their interpolation modes, and the world position of
every bone's head (or every animated object, for markers) at each FRAME (scene frames, at FPS).
IMPORT is ``plain`` (Blender's importer alone) or the path of keyposer's Blender script
(``keyposer blender-script`` prints it), loaded by path as a user runs it.
"""

import importlib.util
import json
import sys
from pathlib import Path

import bpy
import numpy

# Blender 3.4's glTF importer uses numpy.bool, which Debian's numpy 1.24 no longer has: give it
# back for this process (the installed add-on stays as it is).
if not hasattr(numpy, "bool"):
    numpy.bool = numpy.bool_

args = sys.argv[sys.argv.index("--") + 1 :]
path, fps, out, mode = args[0], float(args[1]), args[2], args[3]
frames = [float(f) for f in args[4:]]

bpy.ops.wm.read_factory_settings(use_empty=True)
scene = bpy.context.scene
scene.render.fps = max(1, round(fps))
scene.render.fps_base = scene.render.fps / fps  # scene rate = render.fps / fps_base = FPS
if mode != "plain":
    spec = importlib.util.spec_from_file_location("blender_tangents", Path(mode))
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    module.import_with_tangents(path)
else:
    bpy.ops.import_scene.gltf(filepath=path)

keys, modes = set(), set()
for action in bpy.data.actions:
    for curve in action.fcurves:
        for point in curve.keyframe_points:
            keys.add(round(point.co.x, 6))
            modes.add(point.interpolation)

positions = {}
for frame in frames:
    whole = int(frame // 1)
    scene.frame_set(whole, subframe=frame - whole)
    bpy.context.view_layer.update()
    for obj in scene.objects:
        if obj.type == "ARMATURE":
            for bone in obj.pose.bones:
                head = obj.matrix_world @ bone.head
                positions.setdefault(bone.name, []).append([head.x, head.y, head.z])
        elif obj.animation_data is not None:
            loc = obj.matrix_world.translation
            positions.setdefault(obj.name, []).append([loc.x, loc.y, loc.z])

with open(out, "w") as fh:
    json.dump({"key_frames": sorted(keys), "interpolations": sorted(modes), "positions": positions}, fh)
