"""An armature and its action in Blender (``bpy``) as a keyposer :class:`~keyposer.Motion`: the rig
the Blender extension reduces, and the armature of the ``.fbx``, ``.glb`` and ``.gltf`` files the
command line reads through Blender's own importers (``blender_files.py``).

Blender plays a pose bone as ``matrix = parent.matrix @ rest_rel @ basis`` (armature space), with
``rest_rel = parent.bone.matrix_local^-1 @ bone.matrix_local`` (the rest pose, roll included) and
``basis = T(location) R(rotation) S(scale)`` from the bone's channels. keyposer's skeleton plays
``R_j = R_parent q_j`` and ``p_j = p_parent + R_parent offset_j`` with every joint's frame the world's
in the rest pose, as BVH has it. With ``W_j`` the bone's rest orientation in the armature
(``bone.matrix_local``), the bone's world rotation ``G_j = G_parent rest_rel basis`` is ``W_j`` at rest;
``G_j W_j^-1`` is keyposer's ``R_j``, so a bone becomes a joint with ``q_j = W_j q_basis W_j^-1``,
``offset_j = head_j - head_parent`` (rest heads in the armature) plus ``W_j location`` where it has
location keys (animated offsets where a bone other than the root has them), and each leaf bone's
tail an end site ``tail_j - head_j``. keyposer's rest pose (every ``q_j`` the identity) is the
armature's rest pose, its body height the rest pose's. The error points are the bone heads (the
joints, as keyposer measures a BVH file, whose end sites are the leaf bones' tails here). An armature
with several root bones (a rig's controls beside its skeleton) gets one joint more, still, at the
armature's origin, the parent of its root bones; it is a point as the heads are.

Positions are in the scene's world, Y up as keyposer (and BVH) has it: a world point ``(x, y, z)``
(Blender: Z up) is keyposer's ``(x, z, -y)``; the object's own transform (location, rotation and a
uniform scale) is applied to the root, so floors, heights and foot contacts are the scene's.

The channels are read as the F-curves hold them (``location``, ``rotation_quaternion``,
``rotation_euler`` in the bone's order, ``rotation_axis_angle``), one value per frame read, and
made continuous first: one quaternion hemisphere from frame to frame, Euler triples made
compatible frame to frame (of the two Euler triples of each rotation, the one nearest the frame
before, with no 2 pi jumps: ``Matrix.to_euler(order, previous)``, as Blender's Euler filter), so
that a sparse curve does not interpolate across a flip that every frame being keyed hid. Scale
keys must be 1 (keyposer's skeleton does not scale); 1 but for an exporter's rounding
(:data:`SCALE_ROUNDING`) is read as 1 (the extension keys those curves as it keys the others). Legacy
actions (Blender 4.2, 4.3) and slotted actions (4.4 and later) are read through one function,
:func:`action_fcurves`.
"""

from __future__ import annotations

import math
from collections.abc import Iterator
from contextlib import contextmanager
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any

import numpy as np

from ..motion import Motion
from ..rotations import euler_to_quat, quat_conj, quat_mul, rotate_components

ROTATION_PATHS = ("rotation_quaternion", "rotation_euler", "rotation_axis_angle")
SUPPORTED_PATHS = ("location", *ROTATION_PATHS, "scale")
# an Euler triple whose every angle is within this of the last frame's (radians) is the nearest of
# its rotation's triples to it already (the other differs by about pi in two angles; 2 pi wraps more)
COMPATIBLE_STEP = np.pi / 4
# scale keys this close to 1 are an exporter's rounding (Maya's FBX bakes every bone's scale, with
# decomposition noise to 3.5e-5), read as 1: a point moves by at most this share of the limb below
SCALE_ROUNDING = 1e-4
# Blender's world (Z up) in keyposer's axes (Y up): (x, y, z) -> (x, z, -y)
Z_UP_TO_Y_UP = np.array([[1.0, 0.0, 0.0], [0.0, 0.0, 1.0], [0.0, -1.0, 0.0]])
# an Euler bone's curves are fitted on the movement they make of what hangs from the bone, plus
# this share of that in plain rotation (0.3 against 0.01, 1 and 3 on three of the rigs: the
# least played error, after the extension's moves, on all three)
ISOTROPIC = 0.3
# likewise when every Euler bone is fitted together on the points' movement (curve_tangents' "body"
# fit): 0.03 against 0.001, 0.01, 0.1 and 0.3 on 131_01, 01_01 and the dance (Euler playback over
# keyposer's hermite at the same keys after the moves: 0.3 1.10 / -, 0.1 1.05 / -, 0.03 1.00 / 0.99 /
# 1.01, 0.01 0.98 / 0.96 / 1.04, 0.001 0.98 / - / -)
BODY_ISOTROPIC = 0.03


class RigError(ValueError):
    """The rig or its action cannot be read (the message says why)."""


def action_fcurves(obj: Any, action: Any = None) -> list[Any]:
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


def assign_action(obj: Any, action: Any) -> None:
    """``action`` played by ``obj``: assigned, and on a slotted action (4.4 and later) its first slot
    (the one keyposer's actions have; the importers' too)."""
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

    motion: Motion
    frames: np.ndarray  # (N,) the scene frames read
    curves: list[Curve]
    values: np.ndarray  # (N, C) every curve at every frame, continuous
    layout: RigLayout  # the rest pose, the world and each bone's channels (layout.names: the bones)
    notes: list[str] = field(default_factory=list)

    @cached_property
    def _euler_bones(self) -> tuple[np.ndarray, list[EulerBone]]:
        """The rig's points ``(N, P, 3)`` (the heads, then the leaves' tails) and its Euler bones at
        the dense pose, computed once for both fits."""
        from scipy.spatial.transform import Rotation

        glob_q = np.moveaxis(self.motion.fk_global()[0], 0, -1)  # (J, N, 4)
        points = self.motion.fk(end_sites=True)
        below = _below(self.motion)
        turn = quat_mul(np.broadcast_to(self.layout.world_q, self.layout.rest_q.shape), self.layout.rest_q)
        euler = [i for i, bone in enumerate(self.layout.bones) if len(bone.mode) == 3 and bone.rotation]
        if not euler:
            return points, []
        angles = {
            i: _channel(
                self.values, self.layout.bones[i].rotation, 3, list(self.layout.bones[i].rotation_rest)
            )
            for i in euler
        }
        jacobians: dict[int, np.ndarray] = {}
        for mode in {self.layout.bones[i].mode for i in euler}:  # the bones of one order at once
            same = [i for i in euler if self.layout.bones[i].mode == mode]
            stacked = euler_jacobian(np.concatenate([angles[i] for i in same]), mode)
            jacobians.update(zip(same, np.split(stacked, len(same)), strict=True))
        # each bone's basis in the world: G_i T_i (motion_of: q_i = T_i basis T_i^-1), all at once
        frames = quat_mul(glob_q[euler], turn[euler][:, None])  # (G, N, 4)
        to_world = Rotation.from_quat(frames.reshape(-1, 4)).as_matrix().reshape(*frames.shape[:2], 3, 3)
        bones = [
            EulerBone(i, self.layout.bones[i], angles[i], to_world[g], jacobians[i], below[i])
            for g, i in enumerate(euler)
        ]
        return points, bones

    @cached_property
    def euler_metrics(self) -> dict[int, tuple[np.ndarray, np.ndarray]]:
        """The Euler bones' rotation curves by how many of their angles are keyed ``C``: their
        columns ``(G, C)`` and metrics ``(N, G, C, C)`` (:func:`euler_bone_metric` at the dense
        pose), each bone's angles weighed by how far they move what hangs from it."""
        points, bones = self._euler_bones
        groups: dict[int, tuple[list[list[int]], list[np.ndarray]]] = {}
        for e in bones:
            axes = sorted(e.channels.rotation)
            arms = points[:, e.below] - points[:, [e.joint]]
            full = euler_bone_metric(e.angles, e.channels.mode, e.to_world, arms, e.jacobian)
            columns, metrics = groups.setdefault(len(axes), ([], []))
            columns.append([e.channels.rotation[a] for a in axes])
            metrics.append(full[:, axes][:, :, axes])
        return {c: (np.array(cols), np.stack(ms, axis=1)) for c, (cols, ms) in groups.items()}

    @cached_property
    def body_metric(self) -> BodyMetric | None:
        """The Euler curves' :class:`BodyMetric` (``None`` on a rig with no Euler bone)."""
        points, bones = self._euler_bones
        if not bones:
            return None
        columns, keyed, axes, spins, sums, squares = [], [], [], [], [], []
        for b, e in enumerate(bones):
            hanging = points[:, e.below]  # (N, q, 3)
            arms = hanging - points[:, [e.joint]]
            share = BODY_ISOTROPIC * max(2 * float(np.einsum("npk,npk->n", arms, arms).mean()), 1e-300) / 3
            for axis in sorted(e.channels.rotation):
                columns.append(e.channels.rotation[axis])
                keyed.append(3 * b + axis)
            axes.append(e.to_world @ e.jacobian)
            spins.append(share * (e.jacobian.swapaxes(1, 2) @ e.jacobian))
            sums.append(hanging.sum(axis=1))
            squares.append(hanging.swapaxes(1, 2) @ hanging)
        index = {e.joint: b for b, e in enumerate(bones)}
        pairs = []
        for b, e in enumerate(bones):  # each Euler bone with itself and every Euler bone above it
            j = e.joint
            while j >= 0:
                if j in index:
                    pairs.append((index[j], b))
                j = int(self.motion.parents[j])
        joints = [e.joint for e in bones]
        return BodyMetric(
            np.array(columns, dtype=np.intp), np.array(keyed, dtype=np.intp), np.array(pairs, dtype=np.intp),
            np.stack(axes, axis=1), points[:, joints], np.array([len(e.below) for e in bones], dtype=np.float64),
            np.stack(sums, axis=1), np.stack(squares, axis=1), np.stack(spins, axis=1),
        )  # fmt: skip


@dataclass(frozen=True)
class EulerBone:
    """One Euler bone of a take at its dense pose."""

    joint: int
    channels: BoneChannels
    angles: np.ndarray  # (N, 3) radians, X Y Z
    to_world: np.ndarray  # (N, 3, 3) the bone's frame in the world
    jacobian: np.ndarray  # (N, 3, 3) euler_jacobian
    below: list[int]  # the points that hang from it


@dataclass(frozen=True)
class BodyMetric:
    """How far a small change of every Euler curve of a take moves the rig's points, frame by frame:
    the metric the curves are fitted in together by ``hermite.fit_coupled_tangents``
    (:func:`curve_tangents`'s body fit). For Euler bone ``a`` with angle ``i``, ``w_ai`` (its
    rotation's axis in the world per unit change of the angle: the bone's frame times
    :func:`euler_jacobian`'s column) moves every point ``p`` below the bone by ``w_ai x (p - h_a)``.
    Two bones move common points only when one hangs from the other, ``d`` below ``a``, and then

        M[ai, dj] = sum_{p below d} (w_ai x (p - h_a)) . (w_dj x (p - h_d))
                  = (w_ai . w_dj) tr Q - w_ai^T Q^T w_dj,     Q = sum_{p below d} (p - h_a)(p - h_d)^T

    with ``Q = S2 - S1 h_d^T - h_a S1^T + S0 h_a h_d^T`` from the sums over the points below ``d``
    (``S0`` their count, ``S1`` of ``p``, ``S2`` of ``p p^T``): ``O(B x depth)`` small blocks a frame,
    not ``O(P B^2)``. Each bone's own block also gets :data:`BODY_ISOTROPIC` of its average ``tr B``
    in plain rotation (``J^T J``), as :func:`euler_bone_metric`."""

    columns: np.ndarray  # (C,) the curves (take.values' columns) of the keyed angles, bone by bone
    keyed: np.ndarray  # (C,) their slots among the 3 B angles
    pairs: np.ndarray  # (Q, 2) Euler bones (a, d), d = a or below it
    axes: np.ndarray  # (N, B, 3, 3) w: each bone's angles' axes in the world (columns)
    heads: np.ndarray  # (N, B, 3)
    counts: np.ndarray  # (B,) S0
    sums: np.ndarray  # (N, B, 3) S1
    squares: np.ndarray  # (N, B, 3, 3) S2
    spins: np.ndarray  # (N, B, 3, 3) the isotropic share: share J^T J

    def __call__(self, frames: np.ndarray) -> np.ndarray:
        """``(n, C, C)`` the metric at ``frames`` (class docs)."""
        values, rows, cols = self.entries(frames)
        c = len(self.columns)
        m = np.zeros((c * c, len(frames)))
        np.add.at(m, rows * c + cols, values.T)
        return m.T.reshape(len(frames), c, c)

    def entries(self, frames: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """The metric at ``frames`` by its nonzero entries: ``(n, E)`` values, and their rows and
        columns ``(E,)`` in ``M`` (an entry listed twice adds): the blocks of every pair, those off
        the diagonal twice (``M`` is symmetric), then the isotropic shares. A third of ``M``'s
        ``C^2`` entries on a 31-bone rig: ``hermite.fit_coupled_tangents`` sums these over frames."""
        blocks = self._blocks(frames)
        rows, cols, valid = self._places
        mirrored = np.repeat(self.pairs[:, 0] != self.pairs[:, 1], 9)[valid]
        own_rows, own_cols, own_valid = self._own_places
        spins = self.spins[frames].reshape(len(frames), -1)[:, own_valid]
        values = np.concatenate([blocks, blocks[:, mirrored], spins], axis=1)
        return (
            values,
            np.concatenate([rows, cols[mirrored], own_rows]),
            np.concatenate([cols, rows[mirrored], own_cols]),
        )

    def _blocks(self, frames: np.ndarray) -> np.ndarray:
        """``(n, E0)`` the keyed entries of every pair's ``3 x 3`` block (class docs), at ``_places``.
        ``Q = Q0_d - h_a u_d^T`` with ``Q0_d = S2 - S1 h_d^T`` and ``u_d = S1 - S0 h_d`` of bone ``d``
        alone, so that a pair's block is ``W_a^T W_d (tr Q0_d - h_a . u_d) - W_a^T Q0_d^T W_d +
        (W_a^T u_d)(W_d^T h_a)^T``: every product in one ``(4 x 3) (3 x 7)`` product a pair, of
        ``[W_a^T; h_a^T]`` and ``[W_d, Q0_d^T W_d, u_d]``, each made per bone."""
        a, d = self.pairs[:, 0], self.pairs[:, 1]
        h, s1, w = self.heads[frames], self.sums[frames], self.axes[frames]  # (n, B, ...)
        q0 = self.squares[frames] - s1[..., :, None] * h[..., None, :]
        u = s1 - self.counts[None, :, None] * h
        left = np.concatenate([w.swapaxes(-1, -2), h[..., None, :]], axis=-2)  # (n, B, 4, 3)
        right = np.concatenate([w, np.matmul(q0.swapaxes(-1, -2), w), u[..., None]], axis=-1)  # (n, B, 3, 7)
        p = np.matmul(np.take(left, a, axis=1), np.take(right, d, axis=1))  # (n, Q, 4, 7)
        trace = np.take(np.einsum("nbii->nb", q0), d, axis=1) - p[..., 3, 6]  # tr Q0_d - h_a . u_d
        blocks = p[..., :3, :3] * trace[..., None, None] - p[..., :3, 3:6]
        blocks += p[..., :3, 6, None] * p[..., 3, None, :3]
        return blocks.reshape(len(frames), -1)[:, self._places[2]]

    @cached_property
    def _places(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Where each pair's ``3 x 3`` block goes in the metric of the keyed angles: rows, columns
        and which of the ``Q x 9`` entries are keyed angles of both bones."""
        return self._placed(self.pairs[:, 0], self.pairs[:, 1])

    @cached_property
    def _own_places(self) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        bones = np.arange(self.axes.shape[1])
        return self._placed(bones, bones)

    def _placed(self, a: np.ndarray, d: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        column_of = np.full(3 * self.axes.shape[1], -1)
        column_of[self.keyed] = np.arange(len(self.keyed))
        shape = (len(a), 3, 3)  # (pair, angle of a, angle of d)
        rows = np.broadcast_to(column_of[3 * a[:, None, None] + np.arange(3)[None, :, None]], shape)
        cols = np.broadcast_to(column_of[3 * d[:, None, None] + np.arange(3)[None, None, :]], shape)
        valid = ((rows >= 0) & (cols >= 0)).ravel()
        return rows.ravel()[valid], cols.ravel()[valid], valid


def _below(motion: Motion) -> list[list[int]]:
    """For each joint, the points that hang from it: its descendants' heads and the tails of the
    leaves among itself and them (indices into ``fk(end_sites=True)``)."""
    out: list[list[int]] = [[] for _ in range(motion.n_joints)]
    ends = [(int(j), motion.n_joints + e) for e, j in enumerate(motion.end_sites)]
    for k, point in [(k, k) for k in range(motion.n_joints)] + ends:
        j = int(motion.parents[k]) if point == k else k  # a head hangs from its parent, a tail from its bone
        while j >= 0:
            out[j].append(point)
            j = int(motion.parents[j])
    return out


@dataclass(frozen=True)
class BoneChannels:
    """Where one bone's channels sit among the curves, and its pose values where none is keyed."""

    mode: str  # QUATERNION | AXIS_ANGLE | an Euler order such as XYZ
    rotation: dict[int, int]  # component -> column, for the mode's property
    rotation_rest: tuple[float, ...]
    location: dict[int, int]
    location_rest: tuple[float, float, float]


@dataclass(frozen=True)
class RigLayout:
    """What of the rig does not change from frame to frame, read from Blender once: the rest pose,
    the object's place in the world and each bone's channels. :func:`motion_of` turns curve
    values into a :class:`Motion` with NumPy alone."""

    names: list[str]
    parents: np.ndarray  # (J,)
    heads: np.ndarray  # (J, 3) rest heads in the armature
    tails: np.ndarray  # (J, 3) rest tails in the armature
    rest_q: np.ndarray  # (J, 4) W_j, each bone's rest orientation in the armature
    bones: list[BoneChannels]
    world: tuple[np.ndarray, float, np.ndarray]  # world_transform: R, s, t
    world_q: np.ndarray  # (4,) R as a quaternion


def frame_span(scene: Any, action: Any, which: str) -> np.ndarray:
    """The frames to reduce: the action's (``ACTION``), the scene's or its preview range."""
    if which == "SCENE":
        start, end = scene.frame_start, scene.frame_end
    elif which == "PREVIEW":
        if not scene.use_preview_range:
            raise RigError("the scene has no preview range: choose the scene's or the action's frames")
        start, end = scene.frame_preview_start, scene.frame_preview_end
    else:
        first, last = action.frame_range
        start, end = math.floor(first), math.ceil(last)
    return np.arange(start, end + 1, dtype=np.float64)


def read_take(obj: Any, frames: np.ndarray, fps: float, mm_per_unit: float = 1000.0) -> Take:
    """The armature ``obj``'s action at the scene frames ``frames`` (module docs); lengths in
    Blender units (``mm_per_unit``: the scene's, 1000 times its unit scale)."""
    if obj is None or obj.type != "ARMATURE":
        raise RigError("select an armature: the active object is not one")
    if obj.animation_data is None or obj.animation_data.action is None:
        raise RigError(f"armature {obj.name} has no action to reduce")
    if len(frames) < 3:
        raise RigError(f"frames {frames[0]:g} to {frames[-1]:g}: at least three frames are needed")
    bones = list(obj.data.bones)  # parents come before their children
    index = {b.name: i for i, b in enumerate(bones)}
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
    for b in bones:
        if b.parent is not None and not (b.use_inherit_rotation and b.use_local_location):
            raise RigError(
                f"bone {b.name} does not inherit its parent's rotation or has its location in the parent's "
                "space (Bone > Relations): keyposer reads rigs whose bones inherit rotation and keep local locations"
            )
    if skipped:
        notes.append(f"{len(skipped)} animated properties that are not bone channels are left as they are")
    values = np.array(columns, dtype=np.float64).T  # (N, C)
    constrained = [pb.name for pb in obj.pose.bones if len(pb.constraints)]
    if constrained:
        notes.append(f"bones with constraints (read without them): {', '.join(constrained[:5])}")
    _make_continuous(obj, curves, values)
    rounded = []  # bones whose scale keys stray from 1 by an exporter's rounding only
    for b in bones:
        scale = _columns(curves, b.name, "scale")
        if not scale:
            continue
        stray = float(np.abs(_channel(values, scale, 3, list(obj.pose.bones[b.name].scale)) - 1).max())
        if stray > SCALE_ROUNDING:
            raise RigError(
                f"bone {b.name} has animated scale (up to {stray:.2g} from 1); keyposer reads rotations and locations"
            )
        if stray > 1e-6:
            rounded.append((stray, b.name))
    if rounded:
        stray, name = max(rounded)
        notes.append(
            f"the scale keys of {len(rounded)} bones are 1 but for rounding (at most {stray:.1g}, {name}): "
            "read as 1"
        )
    layout = rig_layout(obj, curves)
    motion = motion_of(layout, values, fps, mm_per_unit, f"{obj.name} ({obj.animation_data.action.name})")
    return Take(motion, frames, curves, values, layout, notes)


def euler_jacobian(angles: np.ndarray, mode: str, step: float = 1e-5) -> np.ndarray:
    """``(N, 3, 3)`` ``J`` of a bone's Euler ``angles`` ``(N, 3)`` (radians, X Y Z, Blender's
    ``mode``): its columns the rotation (a rotation vector, in the bone's own frame) per unit
    change of each angle, by central differences of the rotations :func:`basis_quaternions` gives;
    ``|J d|`` is the angle of the rotation a small change ``d`` of the angles makes."""
    order = mode[::-1]  # as basis_quaternions reads Blender's order
    pick = ["XYZ".index(a) for a in order]

    def rotation(e: np.ndarray) -> np.ndarray:
        return euler_to_quat(np.degrees(e[:, pick]), order)

    inverse = quat_conj(rotation(angles))
    columns = []
    for axis in range(3):
        shift = np.zeros(3)
        shift[axis] = step
        ahead = quat_mul(inverse, rotation(angles + shift))
        behind = quat_mul(inverse, rotation(angles - shift))
        # rotation vectors of the two small rotations (2 vec q, the hemisphere of w > 0)
        rates = (np.sign(ahead[:, 3:]) * ahead[:, :3] - np.sign(behind[:, 3:]) * behind[:, :3]) / step
        columns.append(rates)
    return np.stack(columns, axis=2)


def euler_bone_metric(
    angles: np.ndarray, mode: str, to_world: np.ndarray, arms: np.ndarray, jac: np.ndarray | None = None
) -> np.ndarray:
    """``(N, 3, 3)`` the metric a bone's Euler curves are fitted in (``hermite.fit_metric_tangents``):
    ``J^T (B + ISOTROPIC (tr B) / 3 I) J`` with ``J`` :func:`euler_jacobian` and ``B = R^T M R``:
    ``R`` ``(N, 3, 3)`` the bone's own frame in the world (``to_world``), ``M = sum_p (|r_p|^2 I -
    r_p r_p^T)`` over the ``arms`` ``r_p`` ``(N, P, 3)`` from the bone's head to every point that hangs
    from it. To first order a change ``d`` of the angles moves those points by ``sum_p |r_p x J d|^2
    = d^T J^T B J d`` (squared distance): the angles are fitted where they move the body, a twist
    about a limb's own axis least. The isotropic part (a share of the average ``tr B``; every bone
    has at least its own tail below it) keeps every angle fitted a little. ``jac``: the angles'
    :func:`euler_jacobian`, where already known."""
    jac = euler_jacobian(angles, mode) if jac is None else jac
    inertia = np.einsum("npk,npk->n", arms, arms)[:, None, None] * np.eye(3)
    inertia -= arms.swapaxes(1, 2) @ arms
    body = to_world.swapaxes(1, 2) @ inertia @ to_world  # (matmul: a sixth of three-operand einsum's time)
    body += ISOTROPIC * max(float(np.einsum("nii->n", body).mean()), 1e-300) / 3 * np.eye(3)
    return jac.swapaxes(1, 2) @ body @ jac


def curve_tangents(take: Take, keyframes: np.ndarray, fit: str = "body") -> np.ndarray:
    """``(K, C)`` the tangents (value per second) the extension writes at ``keyframes``: least
    squares on each curve (``hermite.fit_curve_tangents``), the Euler curves fitted on the movement
    they make of the body. ``fit="body"`` (what the extension writes): every Euler curve of the rig
    together, on the points' positions (``hermite.fit_coupled_tangents`` with
    :attr:`Take.body_metric`: a shoulder's error can cancel an elbow's); ``fit="bones"``: each
    bone's angles together on what hangs from it (``hermite.fit_metric_tangents`` with
    :func:`euler_bone_metric`), a fifth of the time or less, which the extension's key moves judge
    by. Either way, near gimbal lock only one combination of two angles need fit, and a twist about
    a limb's axis moves little."""
    from ..hermite import fit_coupled_tangents, fit_curve_tangents, fit_metric_tangents

    fps = take.motion.fps
    keys = np.asarray(keyframes, dtype=np.intp)
    tangents = np.empty((len(keys), take.values.shape[1]))
    together = [c for bone in take.layout.bones if len(bone.mode) == 3 for c in bone.rotation.values()]
    alone = np.setdiff1d(np.arange(take.values.shape[1]), together)
    if len(alone):
        tangents[:, alone] = fit_curve_tangents(take.values[:, alone], keys, fps)
    if not together:
        return tangents
    body = take.body_metric if fit == "body" else None
    if body is not None:
        tangents[:, body.columns] = fit_coupled_tangents(take.values[:, body.columns], keys, fps, body)
        return tangents
    for columns, metric in take.euler_metrics.values():  # every Euler bone with C angles keyed at once
        tangents[:, columns] = fit_metric_tangents(take.values[:, columns], keys, fps, metric)
    return tangents


def played_motion(take: Take, keyframes: np.ndarray, fit: str = "body") -> Motion:
    """The motion Blender plays from keys written as the extension writes them (every F-curve the
    cubic Hermite curve of its channel through the keys, with the tangents of
    :func:`curve_tangents`: Bezier handles at thirds are that curve), computed here without
    Blender: the channels played by ``keyposer.hermite.play_curves`` and read as the rig's (Euler
    angles as Euler angles, so this is what an Euler rig plays, not keyposer's quaternion hermite)."""
    from ..hermite import play_curves

    fps = take.motion.fps
    keys = np.asarray(keyframes, dtype=np.intp)
    values = play_curves(take.values, keys, curve_tangents(take, keys, fit), fps)
    return motion_of(take.layout, values, fps, take.motion.mm_per_unit, take.motion.source)


def _values(fc: Any, frames: np.ndarray) -> np.ndarray:
    """The curve at every frame: its keys' values where it has a key on each of the frames (a
    mocap take as imported), else Blender's evaluation frame by frame."""
    points = fc.keyframe_points
    if len(points) >= len(frames) and not fc.modifiers:
        co = np.empty(2 * len(points))
        points.foreach_get("co", co)
        x, y = co[0::2], co[1::2]
        at = np.minimum(np.searchsorted(x, frames - 1e-4), len(x) - 1)
        if np.abs(x[at] - frames).max() < 1e-4:
            return y[at]
    return np.array([fc.evaluate(float(f)) for f in frames])


def _bone_channel(path: str) -> tuple[str | None, str]:
    if not path.startswith('pose.bones["'):
        return None, ""
    end = path.index('"]')
    return path[len('pose.bones["') : end], path[end + 3 :]


def _columns(curves: list[Curve], bone: str, prop: str) -> dict[int, int]:
    return {c.index: i for i, c in enumerate(curves) if c.bone == bone and c.prop == prop}


def _make_continuous(obj: Any, curves: list[Curve], values: np.ndarray) -> None:
    """Quaternions in one hemisphere from frame to frame, Euler triples compatible frame to frame."""
    from mathutils import Euler

    for pb in obj.pose.bones:
        quat = _columns(curves, pb.name, "rotation_quaternion")
        if len(quat) == 4:
            cols = [quat[i] for i in range(4)]
            q = values[:, cols]
            flips = np.cumsum(np.concatenate([[0], (np.einsum("nd,nd->n", q[1:], q[:-1]) < 0)])) % 2
            values[:, cols] = np.where(flips[:, None] == 1, -q, q)
        euler = _columns(curves, pb.name, "rotation_euler")
        if euler and pb.rotation_mode not in ("QUATERNION", "AXIS_ANGLE"):
            ecols = [euler.get(i) for i in range(3)]
            keyed = [c for c in ecols if c is not None]
            steps = np.abs(np.diff(values[:, keyed], axis=0)).max(axis=1)
            jumps = np.flatnonzero(steps >= COMPATIBLE_STEP)
            if not len(jumps):  # every step small: each triple already the nearest to the last
                continue
            rest = list(pb.rotation_euler)
            order = pb.rotation_mode
            start = int(jumps[0])  # frames up to here are compatible as they are
            prev = Euler([values[start, c] if c is not None else rest[i] for i, c in enumerate(ecols)], order)
            for n in range(start + 1, len(values)):
                e = Euler([values[n, c] if c is not None else rest[i] for i, c in enumerate(ecols)], order)
                e = e.to_matrix().to_euler(order, prev)  # of its rotation's triples, the nearest the last
                for i, c in enumerate(ecols):
                    if c is not None:
                        values[n, c] = e[i]
                prev = e


def _channel(values: np.ndarray, cols: dict[int, int], size: int, rest: list[float]) -> np.ndarray:
    """``(N, size)`` a bone's property per frame: its curves, or the pose's value where none is keyed."""
    out = np.empty((len(values), size))
    for i in range(size):
        out[:, i] = values[:, cols[i]] if i in cols else rest[i]
    return out


def basis_quaternions(layout: RigLayout, values: np.ndarray) -> np.ndarray:
    """``(N, J, 4)`` every bone's basis rotation per frame, from its rotation mode's curves, in
    keyposer's layout (scalar last: ``x, y, z, w``; Blender's is ``w, x, y, z``); the Euler bones
    of one order converted together."""
    n = len(values)
    out = np.empty((n, len(layout.bones), 4))
    euler: dict[str, list[tuple[int, np.ndarray]]] = {}
    for i, bone in enumerate(layout.bones):
        size = 3 if len(bone.mode) == 3 else 4
        channel = _channel(values, bone.rotation, size, list(bone.rotation_rest))
        if bone.mode == "QUATERNION":
            out[:, i] = channel[:, [1, 2, 3, 0]] / np.linalg.norm(channel, axis=1, keepdims=True)
        elif bone.mode == "AXIS_ANGLE":
            axis = channel[:, 1:] / np.maximum(np.linalg.norm(channel[:, 1:], axis=1, keepdims=True), 1e-300)
            half = channel[:, :1] / 2
            out[:, i] = np.concatenate([np.sin(half) * axis, np.cos(half)], axis=1)
        else:
            euler.setdefault(bone.mode, []).append((i, channel))
    for mode, items in euler.items():
        # Blender's 'XYZ' turns about X first: R = Rz Ry Rx, keyposer's intrinsic order "ZYX"
        order = mode[::-1]
        angles = np.degrees(np.stack([e for _, e in items], axis=1)[..., ["XYZ".index(a) for a in order]])
        quats = euler_to_quat(angles.reshape(-1, 3), order).reshape(n, len(items), 4)
        out[:, [i for i, _ in items]] = quats
    return out


def world_transform(obj: Any) -> tuple[np.ndarray, float, np.ndarray]:
    """The object's world transform in keyposer's axes: ``p_keyposer = R @ p_armature * s + t``
    (``R`` a rotation, ``s`` its uniform scale, ``t`` its location)."""
    loc, rot, scale = obj.matrix_world.decompose()
    s = np.array(scale)
    if np.abs(s - s[0]).max() > 1e-6 * abs(s[0]) or s[0] <= 0:
        raise RigError(f"armature {obj.name} has a non-uniform or negative object scale {tuple(s)}")
    r = Z_UP_TO_Y_UP @ np.array(rot.to_matrix())
    return r, float(s[0]), Z_UP_TO_Y_UP @ np.array(loc)


def rig_layout(obj: Any, curves: list[Curve]) -> RigLayout:
    """The rig's :class:`RigLayout` (read from Blender: the armature's bones and the object)."""
    from mathutils import Matrix

    bones = list(obj.data.bones)  # parents come before their children
    index = {b.name: i for i, b in enumerate(bones)}
    parents = np.array([index[b.parent.name] if b.parent else -1 for b in bones])
    rest_q = np.zeros((len(bones), 4))
    channels = []
    for i, b in enumerate(bones):
        w, x, y, z = b.matrix_local.to_quaternion().normalized()
        rest_q[i] = (x, y, z, w)
        pb = obj.pose.bones[b.name]
        mode = pb.rotation_mode
        prop = {"QUATERNION": "rotation_quaternion", "AXIS_ANGLE": "rotation_axis_angle"}.get(
            mode, "rotation_euler"
        )
        rotation = _columns(curves, b.name, prop)
        location = _columns(curves, b.name, "location")
        channels.append(BoneChannels(mode, rotation, tuple(getattr(pb, prop)), location, tuple(pb.location)))
    names = [b.name for b in bones]
    heads = np.array([b.head_local for b in bones], dtype=np.float64).reshape(-1, 3)
    tails = np.array([b.tail_local for b in bones], dtype=np.float64).reshape(-1, 3)
    if _has_origin_joint(obj):  # several root bones (controls beside the skeleton): one joint above them
        names = [f"{obj.name} (origin)", *names]
        parents = np.concatenate([[-1], np.maximum(parents + 1, 0)])
        heads, tails = (np.concatenate([np.zeros((1, 3)), a]) for a in (heads, tails))
        rest_q = np.concatenate([[[0.0, 0.0, 0.0, 1.0]], rest_q])
        channels.insert(0, BoneChannels("QUATERNION", {}, (1.0, 0.0, 0.0, 0.0), {}, (0.0, 0.0, 0.0)))
    r, s, t = world_transform(obj)
    w, x, y, z = Matrix(r.tolist()).to_quaternion()
    return RigLayout(
        names=names,
        parents=parents,
        heads=heads,
        tails=tails,
        rest_q=rest_q,
        bones=channels,
        world=(r, s, t),
        world_q=np.array([x, y, z, w]),
    )


def _has_origin_joint(obj: Any) -> bool:
    """Whether keyposer's skeleton of ``obj`` has a joint of its own at the armature's origin: where
    the armature has several root bones (a rig's controls beside its skeleton), that joint, still,
    with no channels, is every root bone's parent, so that the rig is one skeleton."""
    return sum(b.parent is None for b in obj.data.bones) > 1


def motion_of(
    layout: RigLayout, values: np.ndarray, fps: float, mm_per_unit: float | None, source: str | None
) -> Motion:
    """The :class:`Motion` the rig plays from its curves' ``values`` ``(N, C)`` (module docs)."""
    from scipy.spatial.transform import Rotation

    n, j = len(values), len(layout.names)
    parents, heads, rest_q = layout.parents, layout.heads, layout.rest_q
    offsets = heads - np.where(parents[:, None] >= 0, heads[np.maximum(parents, 0)], 0.0)
    translations = np.broadcast_to(offsets, (n, j, 3)).copy()
    moved = False
    for i, bone in enumerate(layout.bones):
        if bone.location:
            loc = _channel(values, bone.location, 3, list(bone.location_rest))
            translations[:, i] = offsets[i] + rotate_components(rest_q[i][:, None], loc.T).T
            moved = moved or i > 0
    # the object in the world, Y up (A = its rotation then Z up to Y up, s its scale): every joint
    # frame turned by A (q -> A q A^-1, vectors -> s A v), the root placed at A s p + t; with the
    # rest orientations, each joint's rotation is (A W_j) basis_j (A W_j)^-1
    r, s, t = layout.world
    # (T q T^-1 keeps q's w and turns its vector part by T: one product by T's matrix)
    turn = Rotation.from_quat(
        quat_mul(np.broadcast_to(layout.world_q, (j, 4)), rest_q)
    ).as_matrix()  # (J, 3, 3)
    rotations = basis_quaternions(layout, values)
    rotations[..., :3] = np.einsum("jab,njb->nja", turn, rotations[..., :3])
    translations = s * translations @ r.T
    offsets = s * offsets @ r.T
    translations[:, 0] += t
    offsets[0] += t
    leaves = [i for i in range(j) if i not in set(parents.tolist())]
    tips = s * (layout.tails - heads)[leaves] @ r.T
    return Motion(
        joint_names=list(layout.names),
        parents=parents,
        offsets=offsets,
        rotations=rotations,
        root_translation=translations[:, 0].copy(),
        fps=fps,
        end_sites=np.array(leaves, dtype=np.intp),
        end_offsets=tips,
        translations=translations if moved else None,
        unit="m",
        mm_per_unit=mm_per_unit,
        source=source,
        format="blender",
    )


def armature_points(obj: Any, frames: np.ndarray) -> np.ndarray:
    """``(N, J, 3)`` what Blender plays: every bone's head (the error points), evaluated by Blender
    at each frame (``scene.frame_set``), in the world as keyposer reads it (module docs); the
    objects the armature deforms set aside meanwhile (:func:`_deformed_set_aside`)."""
    import bpy

    scene = bpy.context.scene
    pose_order = {pb.name: i for i, pb in enumerate(obj.pose.bones)}
    order = np.array([pose_order[b.name] for b in obj.data.bones])  # the armature's bone order
    out = np.empty((len(frames), len(order), 3))
    current = scene.frame_current
    heads = np.empty(len(order) * 3)
    with _deformed_set_aside(bpy, obj):
        for n, f in enumerate(frames):
            whole = math.floor(f)
            scene.frame_set(whole, subframe=float(f - whole))
            obj.pose.bones.foreach_get("head", heads)
            out[n] = heads.reshape(-1, 3)[order]
        scene.frame_set(current)
    if _has_origin_joint(obj):  # the joint at the armature's origin (rig_layout) is a point too
        out = np.concatenate([np.zeros((len(frames), 1, 3)), out], axis=1)
    r, s, t = world_transform(obj)
    return out @ (s * r.T) + t


def acting_constraints(obj: Any) -> list[Any]:
    """The constraints of the armature ``obj`` and of its bones that act (not muted, some influence)."""
    return [
        c for holder in (obj, *obj.pose.bones) for c in holder.constraints if not c.mute and c.influence > 0
    ]


@contextmanager
def _deformed_set_aside(bpy: Any, obj: Any) -> Iterator[None]:
    """The objects the armature ``obj`` deforms (an Armature modifier of theirs names it) disabled
    in the viewports while its pose is evaluated frame by frame, as they were after: a skinned
    mesh would be deformed again at every frame, many times the armature's own evaluation, while
    the armature's pose does not depend on it. The objects its pose may depend on (its bones' and
    its own constraint targets) stay, and so does any that refuses the change (evaluated as it is)."""
    targets = {c.target for c in acting_constraints(obj) if getattr(c, "target", None) is not None}
    deformed = [
        o
        for o in bpy.context.scene.objects
        if o != obj
        and o not in targets
        and not o.hide_viewport
        and any(m.type == "ARMATURE" and m.object == obj and m.show_viewport for m in o.modifiers)
    ]
    aside = []
    for o in deformed:
        try:
            o.hide_viewport = True
        except (AttributeError, RuntimeError, TypeError):
            continue
        aside.append(o)
    try:
        yield
    finally:
        for o in aside:
            o.hide_viewport = False


__all__ = [
    "BoneChannels",
    "Curve",
    "RigError",
    "RigLayout",
    "Take",
    "acting_constraints",
    "action_fcurves",
    "armature_points",
    "assign_action",
    "basis_quaternions",
    "curve_tangents",
    "euler_bone_metric",
    "euler_jacobian",
    "frame_span",
    "motion_of",
    "played_motion",
    "read_take",
    "rig_layout",
    "world_transform",
]
