"""Reduce the active armature's action in place: read the rig, choose keys with keyposer, write them
as a new action, and measure what Blender plays.

The dense action is kept (a fake user: it survives saving with no user) and named on the new one
(``<name>.keys``, :data:`keys.DENSE_PROPERTY`); reducing a reduced action is refused, so errors never
compound. The keys are chosen by keyposer on the rig's skeleton, played by hermite (the curves
Blender plays), and the figures reported are Blender's own: every bone's head, evaluated by
Blender at every frame, against the dense action's (whose poses keyposer
reads as Blender plays them).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import bpy
import numpy as np

from keyposer.io.blender_scene import (
    RigError,
    acting_constraints,
    action_fcurves,
    armature_points,
    frame_span,
    read_take,
)
from keyposer.io.plausible import height_note

from .keys import DENSE_PROPERTY, write_keys

LAST: list[Outcome] = []  # the last reduction's outcome (the redo panel shows it; tests read it)


@dataclass(frozen=True)
class Settings:
    """What the animator asked (the operator's properties)."""

    count: int | None = None
    ratio: float | None = None
    max_error: str | None = None
    method: str = "near-optimal"
    objective: str = "mean"
    contacts: bool = False
    keep_selected: bool = False
    frame_range: str = "ACTION"  # ACTION | SCENE | PREVIEW


@dataclass
class Outcome:
    """What the reduction did, in Blender's own measure."""

    dense: str  # the dense action's name (kept)
    reduced: str  # the new action's name
    keys: int
    frames: int
    mean_mm: float  # mean over frames of the mean over points of the distance, in mm
    worst_mm: float  # the worst point at any frame, in mm
    worst_point: str
    # planted feet: the 95th percentile of the contact points' speed, over the original's own
    slide_ratio: float | None = None
    slide_absent: str | None = None  # why there is no slide figure
    notes: list[str] = field(default_factory=list)

    def summary(self) -> str:
        slide = (
            f"foot slide {self.slide_ratio:.2f}x the original's"
            if self.slide_ratio is not None
            else (f"foot slide not measured: {self.slide_absent}")
        )
        return (
            f"keyposer: {self.keys} keys of {self.frames} frames; error {self.mean_mm:.2f} mm mean, "
            f"{self.worst_mm:.2f} mm worst ({self.worst_point}); {slide}; dense action kept as {self.dense}"
        )


def selected_frames(obj: bpy.types.Object, frames: np.ndarray) -> list[int]:
    """The frames (indices into ``frames``) at which the dense action has selected keys."""
    chosen: set[int] = set()
    for fc in action_fcurves(obj):
        for p in fc.keyframe_points:
            if p.select_control_point:
                chosen.add(round(p.co[0]))
    first = int(frames[0])
    return sorted(f - first for f in chosen if first <= f <= int(frames[-1]))


def reduce_action(context: bpy.types.Context, settings: Settings) -> Outcome:
    """Reduce the active armature's action (module docs); a :class:`RigError` says why not."""
    import keyposer

    obj = context.active_object
    if obj is None or obj.type != "ARMATURE":
        raise RigError("select an armature: the active object is not one")
    dense = obj.animation_data.action if obj.animation_data else None
    if dense is None:
        raise RigError(f"armature {obj.name} has no action to reduce")
    if DENSE_PROPERTY in dense:
        raise RigError(
            f"{dense.name} is already keyposer's reduction of {dense[DENSE_PROPERTY]}: assign that "
            "action again to reduce it with other settings"
        )
    given = [n for n in ("count", "ratio", "max_error") if getattr(settings, n)]
    if len(given) > 1:
        raise RigError(f"give one of count, ratio or max error, not {' and '.join(given)}")
    scene = context.scene
    fps = scene.render.fps / scene.render.fps_base
    take = read_take(
        obj, frame_span(scene, dense, settings.frame_range), fps, 1000.0 * scene.unit_settings.scale_length
    )
    motion = take.motion
    pins = selected_frames(obj, take.frames) if settings.keep_selected else []
    # the dense action's poses: the rig as read plays them as Blender does (to 1e-6 of body height,
    # tests/test_blender_extension.py), so only the reduced action is played by Blender here; but a
    # rig is read without its constraints, drivers and NLA tracks, which Blender plays: where it has
    # any, its dense action is played by Blender too, what is reported is Blender's playback of both,
    # and a budget's trial counts are played by Blender with them
    original = motion.points()
    beyond = _beyond_the_action(obj)
    dense_played = armature_points(obj, take.frames) if beyond else original
    choose = _for_curves(take, settings, pins, original)
    result = choose(None)
    # the errors are given in the scene's mm: say so where its figure is not a person's height
    tall = height_note(motion, f"in the scene at unit scale {scene.unit_settings.scale_length:g}")
    notes = take.notes + ([tall] if tall else []) + list(result.notes)
    if settings.max_error:  # the budget as Blender plays the keys, not only as keyposer plays them
        judge = (
            _played_by_blender(obj, take, fps, dense, dense_played)
            if beyond
            else lambda keys: _played_distances(take, keys, original)
        )
        result, note = _within_played_budget(take, settings, choose, judge, result)
        notes += [note] if note else []
    dense.use_fake_user = True
    reduced = write_keys(obj, take, result.keyframes, fps, f"{dense.name}.keys")
    played = armature_points(obj, take.frames)
    dist_mm = np.linalg.norm(played - dense_played, axis=-1) * motion.mm_per_unit  # (N, P) in mm
    worst = np.unravel_index(int(np.argmax(dist_mm)), dist_mm.shape)
    slide, absent = keyposer.Evaluator(motion, points=dense_played).foot_slide(
        played
    )  # planted feet, as Blender plays them
    if beyond:
        what = " and ".join(beyond)
        notes.append(
            f"the keys were chosen on the rig without its {what}; the error is Blender's playback "
            "with them, of the reduced action against the dense one"
        )
    ratio = None
    if slide is not None and slide.original_speed_p95 > 0:
        ratio = slide.speed_p95 / slide.original_speed_p95
    elif slide is not None:
        absent = "the original's planted feet do not move at all"
    outcome = Outcome(
        dense.name, reduced.name, len(result.keyframes), len(take.frames),
        float(dist_mm.mean(axis=1).mean()), float(dist_mm.max()), take.layout.names[worst[1]], ratio, absent,
        notes,
    )  # fmt: skip
    LAST[:] = [outcome]
    return outcome


def _beyond_the_action(obj: bpy.types.Object) -> list[str]:
    """What Blender plays on the armature besides its action, which the rig as read leaves out:
    constraints that act (on it or its bones: not muted, some influence), drivers that act on its
    pose, NLA tracks that play (not muted, with a strip)."""
    found = []
    if acting_constraints(obj):
        found.append("constraints")
    data = obj.animation_data
    if data is not None and any(not d.mute and d.data_path.startswith("pose.bones[") for d in data.drivers):
        found.append("drivers")
    if data is not None and any(not t.mute and len(t.strips) for t in data.nla_tracks):
        found.append("NLA tracks")
    return found


def _choose(motion, settings: Settings, pins: list[int], count: int | None = None):
    """keyposer's keys for the request (at ``count`` keys instead, when given), played by hermite."""
    import keyposer
    from keyposer.errors import MotionFileError, RequestError

    try:
        return keyposer.extract(
            motion,
            settings.method,
            count=count or settings.count or None,
            ratio=None if count else settings.ratio or None,
            max_error=None if count else settings.max_error or None,
            interpolation="hermite",
            keep=pins,
            contacts="keep" if settings.contacts else "ignore",
            objective=settings.objective,
        )
    except MotionFileError as e:  # the request does not fit the take (the take is named by the report)
        raise RigError(e.without_path()) from None
    except RequestError as e:
        raise RigError(str(e)) from None


# keys for an Euler rig's own curves: one move sweep (about 6 playbacks of the take); the keys
# written with the body fit. Euler playback over keyposer's hermite of the same keys (5%) on 01_01,
# 01_03, 131_01, the dance and 10_01: 1.004 / 1.003 / 1.006 / 1.034 / 1.001; with two exchanges
# after it as well (a key from where it costs least to the worst segment, about 3 playbacks each)
# 0.979 / 1.003 / 1.006 / 1.029 / 0.998 in 1.13x the time (01_01, 2,752 frames: 1.99 against 1.74 s
# in Blender 5.0, when the command line takes 0.61 s for the same request on the BVH)
EULER_SWEEPS = 1


def _played_distances(take, keys: np.ndarray, original: np.ndarray, fit: str = "body") -> np.ndarray:
    """``(N, P)`` how far what Blender plays from ``keys`` (written by ``keys.py``) is from the dense
    poses, in Blender units: the rig's F-curves played without Blender (``played_motion``, equal to
    Blender's own evaluation to 1e-5 of body height: tests/test_blender_extension.py). ``fit``:
    ``"body"``, the tangents written; ``"bones"``, each Euler bone's fitted alone (the key moves'
    quicker judge: ``io.blender_scene.curve_tangents``)."""
    from keyposer.io.blender_scene import played_motion

    return np.linalg.norm(played_motion(take, keys, fit).points() - original, axis=-1)


def _played_by_blender(obj: bpy.types.Object, take, fps: float, dense, dense_played: np.ndarray):
    """``distances(keys)``: ``(N, P)`` how far Blender's own playback of ``keys`` (written as
    ``keys.py`` writes them, played with the rig's constraints, drivers and NLA tracks) is from its
    playback of the dense action, in Blender units; each trial's action removed, the dense one
    assigned again (a budget on a rig with what the rig as read leaves out: :func:`reduce_action`)."""
    from keyposer.io.blender_scene import assign_action

    def distances(keys: np.ndarray) -> np.ndarray:
        trial = write_keys(obj, take, keys, fps, f"{dense.name}.trial")
        try:
            return np.linalg.norm(armature_points(obj, take.frames) - dense_played, axis=-1)
        finally:
            assign_action(obj, dense)
            bpy.data.actions.remove(trial)

    return distances


def _for_curves(take, settings: Settings, pins: list[int], original: np.ndarray):
    """``choose(count)``: keyposer's keys for the request (at ``count`` keys when given), chosen for
    the curves Blender plays. On a rig with Euler bones those are Euler-angle curves, not keyposer's
    quaternion hermite: the keys are then moved on that playback itself (``solvers.polish``: a sweep
    of key moves that lower the played error, judged on :func:`_played_distances` with each bone's
    curves fitted alone, a fifth of the time of the body fit that is written, and keys moved so
    played as well, written with the body fit, as keys moved by the body fit itself), pins held; with
    planted feet kept they are not moved (a move could undo a key the feet needed), but keys are
    added where the feet still slide as those curves play them (:func:`_feet_on_curves`)."""
    from keyposer.objectives import OBJECTIVES
    from keyposer.solvers.polish import polish

    euler = any(len(bone.mode) == 3 and bone.rotation for bone in take.layout.bones)
    combine = OBJECTIVES[settings.objective].combine
    feet = _feet_on_curves(take) if euler and settings.contacts else None  # once for every count

    def errors(keys: np.ndarray) -> np.ndarray:
        return _played_distances(take, keys, original, "bones").mean(axis=1)

    def choose(count: int | None):
        result = _choose(take.motion, settings, pins, count)
        if euler and not settings.contacts:
            keys, _ = polish(errors, result.keyframes, EULER_SWEEPS, tuple(pins), combine)
            note = "keys moved for the rig's Euler-angle curves, as Blender plays them"
            result = replace(result, keyframes=keys, tangents=None, notes=(*result.notes, note))
        elif feet is not None:
            result = feet(result)
        return result

    return choose


def _feet_on_curves(take):
    """``planted(result)``: ``result`` (keyposer's keys with planted feet kept, as its quaternion
    hermite plays them) with keys added where the feet still slide as the rig's Euler-angle curves
    play them (``constraints.contacts.add_keys_where_feet_slide`` on ``io.blender_scene.played_motion``,
    the curves written): those curves are not keyposer's quaternion curves, and feet they play
    slid up to 2.6x the original's (01_01 at 2% of its frames, 1.5x allowed). The contacts are
    found once, for every count a budget tries."""
    import keyposer
    from keyposer.constraints.contacts import ContactGoal, add_keys_where_feet_slide
    from keyposer.io.blender_scene import played_motion

    goal = ContactGoal(take.motion, keyposer.Evaluator(take.motion))

    def planted(result):
        if not goal.limits:
            return result
        keys, added = add_keys_where_feet_slide(
            goal, result.keyframes, lambda k: goal.speeds_of(played_motion(take, k).points())
        )
        if not added:
            return result
        note = f"{added} keys added where planted feet slid as the rig's Euler-angle curves play them"
        return replace(result, keyframes=keys, tangents=None, notes=(*result.notes, note))

    return planted


def _position_limits(settings: Settings) -> list:
    """The budget's limits that Blender's playback is judged by (``mean:``, ``joint:``; none without
    a budget)."""
    from keyposer.request import Budget

    if not settings.max_error:
        return []
    return [lim for lim in Budget.parse(settings.max_error).limits if lim.kind in ("mean", "joint")]


def _over_budget(limits: list, motion, dist: np.ndarray) -> list[str]:
    """The ``limits`` (:func:`_position_limits`) that distances ``dist`` ``(N, P)`` (Blender units)
    exceed, as they are written in the request."""
    figures = {"mean": float(dist.mean(axis=1).mean()), "joint": float(dist.max())}
    return [str(lim) for lim in limits if figures[lim.kind] > lim.in_measured_units(motion)]


def _within_played_budget(take, settings: Settings, choose, distances, result):
    """The fewest keys (keyposer's choice at each count) whose Blender playback meets the budget's
    position limits (``mean:``, ``joint:``; ``angle:`` and ``slide:`` stay keyposer's own measure),
    and a note when that is more than keyposer's own playback needed: keyposer's keys when they
    meet them, else 1.25x the keys until they do, then the count bisected to within 2% of the
    fewest that do. Each trial is judged on ``distances(keys)`` ``(N, P)``: :func:`_played_distances`,
    or on a rig with constraints, drivers or NLA tracks :func:`_played_by_blender`."""
    motion, n, limits = take.motion, len(take.frames), _position_limits(settings)

    def meets(selection) -> bool:
        return not _over_budget(limits, motion, distances(selection.keyframes))

    if meets(result):
        return result, None
    first = low = high = len(result.keyframes)  # keyposer's count: over the budget in Blender
    chosen = None
    while chosen is None and high < n:
        low, high = high, min(n, int(np.ceil(high * 1.25)) + 1)
        attempt = choose(high)
        chosen = attempt if meets(attempt) else None
    if chosen is None:
        raise RigError(f"no key count meets {settings.max_error} as Blender plays the keys")
    while high - low > max(1, high // 50):
        mid = (low + high) // 2
        attempt = choose(mid)
        low, high, chosen = (low, mid, attempt) if meets(attempt) else (mid, high, chosen)
    note = (
        f"{settings.max_error} as Blender plays the keys: {len(chosen.keyframes)} keys "
        f"(keyposer's own playback met it with {first})"
    )
    return chosen, note


__all__ = ["LAST", "Outcome", "Settings", "reduce_action", "selected_frames"]
