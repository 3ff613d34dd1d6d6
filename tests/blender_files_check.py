"""Run with keyposer[blender] (``build/keyposer-blender``, ``tests/test_blender_files.py``): write FBX
and glTF files from shared motion files with Blender's own exporters, read them back through
keyposer's reader (Blender's importers), and compare. Prints one line ``KEYPOSER_RESULT {json}``.

Argument: JSON ``{"out": FOLDER, "cases": [{"source": PATH}, ...], "ratios": [R, ...], "rig": BVH,
"third_party": [FBX, ...]}`` (``rig``: ``blender_rig.py``'s rig built from that file, written as
``rig.fbx``; ``third_party``: FBX files other software wrote, read as they are); an ``.amc``
source is written as BVH by keyposer first (Blender reads no ASF/AMC), then imported like a BVH.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

import bpy
import numpy as np

import keyposer
from keyposer.io import blender_files, blender_scene, save_bvh


def export(source: Path, out: Path) -> dict[str, str]:
    """``source`` imported by Blender's BVH importer, written as ``.fbx`` and ``.glb`` into ``out``."""
    bvh = source
    if source.suffix.lower() == ".amc":
        bvh = out / f"{source.stem}.bvh"
        save_bvh(keyposer.load(source), bvh)
    bpy.ops.wm.read_factory_settings(use_empty=True)
    bpy.ops.import_anim.bvh(filepath=str(bvh), update_scene_fps=True, update_scene_duration=True)
    scene = bpy.context.scene
    first, last = bpy.context.active_object.animation_data.action.frame_range
    scene.frame_start, scene.frame_end = int(first), int(last)  # the take's frames, no more
    scene.render.fps_base = 1.0  # a BVH's Frame Time 0.008333 is 120 fps (glTF would sample one frame more)
    fbx, glb = out / f"{source.stem}.fbx", out / f"{source.stem}.glb"
    bpy.ops.export_scene.fbx(
        filepath=str(fbx), add_leaf_bones=True, bake_anim_use_all_actions=False,
        bake_anim_use_nla_strips=False, bake_anim_simplify_factor=0.0,
    )  # fmt: skip
    bpy.ops.export_scene.gltf(filepath=str(glb), export_format="GLB", export_animation_mode="ACTIVE_ACTIONS")
    return {"bvh": str(bvh), "fbx": str(fbx), "glb": str(glb)}


def read(path: str) -> tuple[keyposer.Motion, float]:
    """keyposer's reading of ``path`` and how far it is from what Blender plays (of body height)."""
    motion = keyposer.load(path)
    obj = next(o for o in bpy.context.scene.objects if o.type == "ARMATURE")
    played = blender_scene.armature_points(obj, blender_files.sampled_frames(obj))
    return motion, float(np.abs(played - motion.points()).max() / motion.height())


def run_case(case: dict, out: Path, ratios: list[float]) -> dict:
    files = export(Path(case["source"]), out)
    reference = keyposer.load(files["bvh"])
    result: dict = {"source": case["source"], **files, "frames": reference.n_frames}
    for kind in ("fbx", "glb"):
        motion, vs_blender = read(files[kind])
        n = min(motion.n_frames, reference.n_frames)
        result[kind] = {
            "frames": motion.n_frames,
            "fps": motion.fps,
            "joints": motion.joint_names == reference.joint_names,
            "vs_blender": vs_blender,
            "vs_bvh": float(np.abs(motion.points()[:n] - reference.points()[:n]).max() / reference.height()),
            "warnings": motion.warnings,
        }
        same = []
        for ratio in ratios:
            for interpolation in ("slerp", "hermite"):
                ours = keyposer.extract(motion, ratio=ratio, interpolation=interpolation).keyframes
                theirs = keyposer.extract(reference, ratio=ratio, interpolation=interpolation).keyframes
                same.append(
                    {
                        "ratio": ratio,
                        "interpolation": interpolation,
                        "same": bool(np.array_equal(ours, theirs)),
                        "differ": len(np.setxor1d(ours, theirs)),
                        "keys": len(theirs),
                    }
                )
        result[kind]["keyframes"] = same
    return result


def run_third_party(path: str) -> dict:
    """A file another program wrote: keyposer's reading against what Blender plays, what else the
    file holds, and keys chosen from it."""
    motion, vs_blender = read(path)
    return {
        "path": path,
        "frames": motion.n_frames,
        "fps": motion.fps,
        "joints": motion.n_joints,
        "vs_blender": vs_blender,
        "objects": sorted({o.type for o in bpy.context.scene.objects}),
        "warnings": motion.warnings,
        "keys": len(keyposer.extract(motion, count=5).keyframes),
    }


def main() -> None:
    args = json.loads(sys.argv[-1])
    out = Path(args["out"])
    out.mkdir(parents=True, exist_ok=True)
    cases = [run_case(case, out, args["ratios"]) for case in args["cases"]]
    if args.get("rig"):  # blender_rig.py's rig, written as FBX for the command line to read
        import blender_rig

        bpy.ops.wm.read_factory_settings(use_empty=True)
        blender_rig.build(args["rig"])
        bpy.ops.export_scene.fbx(
            filepath=str(out / "rig.fbx"), add_leaf_bones=False, bake_anim_simplify_factor=0.0
        )
    third_party = [run_third_party(path) for path in args.get("third_party", [])]
    print(
        "KEYPOSER_RESULT "
        + json.dumps({"blender": bpy.app.version_string, "cases": cases, "third_party": third_party})
    )


if __name__ == "__main__":
    main()
