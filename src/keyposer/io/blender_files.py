"""``.fbx``, ``.glb`` and ``.gltf`` files read through Blender's own importers
(``pip install 'keyposer[blender]'``): the file imported into an empty scene, its animated armature
read as the Blender extension reads a rig (``blender_scene.py``)."""

from __future__ import annotations

import math
import os
import sys
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import MotionFileError
from ..motion import Motion
from .blender_scene import RigError, action_fcurves, assign_action, read_take
from .plausible import height_note


def read_blender_file(path: Path, fps: float | None = None) -> Motion:
    """The animated armature of an ``.fbx``, ``.glb`` or ``.gltf`` file, imported by Blender's own
    importer into an empty scene and read as the extension reads a rig (module docs).

    The armature read is the one with the most animated bone channels (the others are named in
    the motion's warnings), its action the one assigned (else its first NLA strip's), at the
    frames :func:`sampled_frames` gives (a baked take's own frames, else every whole frame).
    ``fps`` overrides the file's frame rate (the scene's rate after import: FBX records its own;
    glTF records times in seconds, read at the rate of its most-sampled animation input).
    """
    bpy = _import_bpy(path)
    suffix = path.suffix.lower()
    with _quiet() as log:
        bpy.ops.wm.read_factory_settings(use_empty=True)
        scene = bpy.context.scene
        if suffix != ".fbx":
            scene.render.fps, scene.render.fps_base = _gltf_rate(path, fps)
        try:
            if suffix == ".fbx":
                with _lights_importable(bpy):
                    done = bpy.ops.import_scene.fbx(filepath=str(path), ignore_leaf_bones=True)
            else:
                done = bpy.ops.import_scene.gltf(filepath=str(path))
        except (RuntimeError, ValueError, KeyError, IndexError, TypeError, AttributeError) as e:
            said = _exception_line(str(e)).replace(f" '{path}'", "")  # the path is named once, first
            raise MotionFileError(path, f"Blender's importer failed: {said}") from None
    if "FINISHED" not in done:
        raise MotionFileError(path, f"Blender's importer: {_log_error(log) or 'the file was not read'}")
    obj, action, others = _animated_armature(bpy, path)
    assign_action(obj, action)
    frames = sampled_frames(obj)
    rate = scene.render.fps / scene.render.fps_base
    rate = float(round(rate)) if abs(rate - round(rate)) < 1e-4 * rate else rate  # FBX's time base
    try:
        take = read_take(obj, frames, fps or rate, 1000.0 * scene.unit_settings.scale_length)
    except RigError as e:
        raise MotionFileError(path, str(e)) from None
    motion = take.motion
    motion.source = str(path)
    motion.format = suffix.lstrip(".")
    version = ".".join(str(v) for v in bpy.app.version)
    motion.warnings.append(
        f"read armature {obj.name!r} and its action {action.name!r} ({len(frames)} frames, "
        f"{len(obj.data.bones)} bones) through Blender {version}'s importer"
        + (f"; other armatures not read: {', '.join(others)}" if others else "")
    )
    motion.warnings.extend(take.notes)
    note = height_note(motion, "as Blender reads the file")
    if note:
        motion.warnings.append(note)
    return motion


def _import_bpy(path: Path) -> Any:
    try:
        with _quiet():
            import bpy
    except ImportError:
        raise MotionFileError(
            path,
            f"reading {path.suffix.lower()} files needs Blender as a Python module: pip install 'keyposer[blender]' (Python 3.11)",
        ) from None
    return bpy


@contextmanager
def _lights_importable(bpy: Any) -> Iterator[None]:
    """FBX files with lights importable: Blender 5.0's FBX importer sets each light's
    ``cycles.cast_shadow``, which its Cycles no longer has, and fails on every file with a light
    (a camera, a mesh and a light beside the armature are common in a file another tool wrote).
    Where the setting is missing, it is given one that takes and drops the value for the import
    (keyposer reads no light), and taken away again after."""
    probe = bpy.data.lights.new("keyposer-probe", "POINT")
    cycles = getattr(probe, "cycles", None)
    settings = None if cycles is None or hasattr(cycles, "cast_shadow") else type(cycles)
    bpy.data.lights.remove(probe)
    if settings is None:
        yield
        return
    settings.cast_shadow = property(lambda self: True, lambda self, value: None)
    try:
        yield
    finally:
        del settings.cast_shadow


def _animated_armature(bpy: Any, path: Path) -> tuple[Any, Any, list[str]]:
    """The armature with the most animated bone channels, its action, the other armatures' names."""
    found = []
    for obj in bpy.context.scene.objects:
        if obj.type != "ARMATURE" or obj.animation_data is None:
            continue
        action = obj.animation_data.action
        if action is None:
            strips = [s for t in obj.animation_data.nla_tracks for s in t.strips if s.action]
            action = strips[0].action if strips else None
        if action is None:
            continue
        channels = sum(1 for fc in action_fcurves(obj, action) if fc.data_path.startswith("pose.bones["))
        found.append((channels, obj.name, obj, action))
    armatures = [o.name for o in bpy.context.scene.objects if o.type == "ARMATURE"]
    if not found or max(f[0] for f in found) == 0:
        what = f"armatures {', '.join(armatures)} have no animation" if armatures else "it has no armature"
        raise MotionFileError(path, f"no animated armature to read: {what}")
    found.sort(key=lambda f: (-f[0], f[1]))
    return found[0][2], found[0][3], [f[1] for f in found[1:]]


def sampled_frames(obj: Any) -> np.ndarray:
    """The frames a take was sampled at: those of its most-keyed bone curve when they are one frame
    apart and every other bone curve's keys lie within them (a baked take, its keys where the file
    put them, a little off whole frames after FBX's time base; a constant channel may keep only its
    ends), else every whole frame from the first key to the last (keys an exporter left out where
    the curves are smooth: the frames between are what Blender plays there)."""
    keys = []
    for fc in action_fcurves(obj):
        if fc.data_path.startswith("pose.bones[") and len(fc.keyframe_points):
            co = np.empty(2 * len(fc.keyframe_points))
            fc.keyframe_points.foreach_get("co", co)
            keys.append(co[0::2])
    densest = max(keys, key=len)
    first, last = min(k[0] for k in keys), max(k[-1] for k in keys)
    one_apart = bool(np.abs(np.diff(densest) - 1.0).max(initial=0.0) <= 1e-3)
    if len(densest) >= 3 and one_apart and densest[0] - 1e-4 <= first and last <= densest[-1] + 1e-4:
        return densest.astype(np.float64)
    return np.arange(math.floor(first), math.ceil(last) + 1, dtype=np.float64)


#: frame rates a glTF file's key times are tried on when they are not evenly spaced (keys at
#: their own times, as keyposer's ``reduce -o keys.glb`` writes them), the lowest first
COMMON_RATES = (
    24000 / 1001,
    24.0,
    25.0,
    30000 / 1001,
    30.0,
    48.0,
    50.0,
    60000 / 1001,
    60.0,
    100.0,
    120.0,
    240.0,
)


def _gltf_rate(path: Path, fps: float | None) -> tuple[int, float]:
    """The scene rate (``fps``, ``fps_base``) to import a glTF file at: ``fps``; else the rate of the
    animation input with the most samples (its samples over its time span) when every input's key
    times lie on whole frames of it (a sampled take); else the lowest of :data:`COMMON_RATES` on
    whose frames they all lie (keys at their own times); else that first rate, or 24."""
    import pygltflib

    rate = fps
    if rate is None:
        try:
            doc = pygltflib.GLTF2().load(str(path))
        except Exception as e:  # pygltflib raises what its parser meets (JSON, struct, KeyError...)
            raise MotionFileError(path, f"not a glTF file keyposer can read: {_first_line(str(e))}") from None
        inputs = {s.input for a in (doc.animations if doc else []) for s in a.samplers}
        timed = [
            doc.accessors[i]
            for i in inputs
            if i is not None and i < len(doc.accessors) and doc.accessors[i].max
        ]
        spans = [(a.count, float(a.max[0]) - float(a.min[0])) for a in timed if a.min]
        count, span = max(spans, default=(0, 0.0))
        if count > 2 and span > 0:
            rate = (count - 1) / span
            times = _key_times(doc, timed)
            if times is not None and not _on_frames(times, rate):
                rate = next((r for r in COMMON_RATES if _on_frames(times, r)), rate)
    rate = rate or 24.0
    whole = max(1, round(rate))
    return whole, whole / rate


def _key_times(doc: Any, accessors: list[Any]) -> list[np.ndarray] | None:
    """The key times (seconds) of the animation inputs ``accessors``, or None where they cannot be
    read here (a buffer outside the file, a type other than float)."""
    try:
        blob = doc.binary_blob()
        if blob is None:
            return None
        out = []
        for a in accessors:
            view = doc.bufferViews[a.bufferView]
            if a.componentType != 5126 or a.type != "SCALAR" or view.byteStride not in (None, 4):
                return None
            start = (view.byteOffset or 0) + (a.byteOffset or 0)
            out.append(np.frombuffer(blob, dtype="<f4", count=a.count, offset=start).astype(np.float64))
        return out
    except (AttributeError, IndexError, TypeError, ValueError):
        return None


def _on_frames(times: list[np.ndarray], rate: float) -> bool:
    """Whether every key time is a whole frame at ``rate`` (to float32's rounding of the seconds)."""
    for t in times:
        frames = t * rate
        if len(frames) and np.abs(frames - np.round(frames)).max() > 1e-3 + 1e-6 * np.abs(frames).max():
            return False
    return True


@contextmanager
def _quiet() -> Iterator[Any]:
    """Blender's importers print to the process's stdout and stderr (from C and from Python): to a
    log file while they run, so that keyposer's own output stays its own."""
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with tempfile.TemporaryFile(mode="w+", encoding="utf-8", errors="replace") as log:
        os.dup2(log.fileno(), 1)
        os.dup2(log.fileno(), 2)
        try:
            yield log
        finally:
            sys.stdout.flush()
            sys.stderr.flush()
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])


def _log_error(log: Any) -> str | None:
    log.seek(0)
    lines = [line.strip() for line in log.read().splitlines() if line.strip()]
    errors = [line for line in lines if line.lower().startswith("error")]
    return errors[-1] if errors else None


def _exception_line(text: str) -> str:
    """What an importer's error says: the exception of a Python traceback Blender passes on (its
    last line before Blender's ``Location:``), else the message's first line."""
    lines = [line.strip() for line in text.splitlines() if line.strip() and not line.startswith("Location:")]
    if any("Traceback" in line for line in lines):
        return lines[-1]
    return _first_line(text).removeprefix("Error: ")


def _first_line(text: str) -> str:
    lines = [line.strip() for line in text.splitlines() if line.strip()]
    return lines[0] if lines else "failed"


__all__ = ["read_blender_file", "sampled_frames"]
