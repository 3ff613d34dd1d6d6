"""The motion model: what every reader produces and every method and metric consumes.

Two kinds of motion, one type each:

- :class:`Motion`, a skeleton: joints in topological order (a parent always
  comes before its children), per-frame local rotations and root translation;
  forward kinematics is one pass over the joints, vectorised over frames.
- :class:`MarkerMotion`, a cloud of markers (C3D): per-frame positions, and
  which samples were measured.

Both offer what the key-frame methods need (``n_frames``, ``fps``,
``points()``, ``point_names``, ``height()``, frame selection); code branches on
the kind once, where the difference matters (reconstruction, features,
drawing, BVH output). ``AnyMotion`` is either.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from .rotations import euler_to_quat, quat_mul_components, rotate_components, sign_consistent

#: Millimetres per file unit for the unit names keyposer knows.
MM_PER_UNIT = {"mm": 1.0, "cm": 10.0, "m": 1000.0, "inch": 25.4}


@dataclass(eq=False, kw_only=True)
class MotionFacts:
    """What every motion carries besides its frames.

    Attributes:
        fps: frames per second.
        unit: length unit of the file when known (``"cm"``, ``"mm"``, ``"m"``,
            ``"inch"`` or a description such as ``"inch/0.45"``), else ``None``.
        mm_per_unit: millimetres per file unit when known.
        source: the file the motion came from.
        format: ``"bvh"``, ``"asf/amc"``, ``"c3d"``, ``"arrays"`` or ``"synthetic"``.
        warnings: what the reader had to forgive (a dropped truncated frame...).
        first_frame: the file's number for frame 0 (C3D files may start at 833).
        point_weights: ``(P,)`` how much each error point counts (``--joints NAME=W``), or
            ``None`` when all count the same: error averages are weighted by it, and the
            methods that select on positions see each point scaled by its square root.
    """

    fps: float
    unit: str | None = None
    mm_per_unit: float | None = None
    source: str | None = None
    format: str = "synthetic"
    warnings: list[str] = field(default_factory=list)
    first_frame: int = 0
    point_weights: np.ndarray | None = None

    @property
    def duration(self) -> float:
        """Seconds from the first to the last frame."""
        n = self.n_frames  # type: ignore[attr-defined]
        return (n - 1) / self.fps if n else 0.0

    def points_matching(self, pattern: str) -> list[int]:
        """Indices of the error points whose names match a shell pattern (``*toe*``), in any case."""
        import fnmatch

        names = self.point_names  # type: ignore[attr-defined]
        return [i for i, name in enumerate(names) if fnmatch.fnmatch(name.lower(), pattern.lower())]

    def selection_points(self) -> np.ndarray:
        """``points()`` as the methods that select on positions see them: each point scaled by the
        square root of its weight, so squared errors count by weight."""
        pts = self.points()  # type: ignore[attr-defined]
        if self.point_weights is None:
            return pts
        return pts * np.sqrt(self.point_weights)[None, :, None]


def _names(names: list[str] | None, prefix: str, count: int) -> list[str]:
    return list(names) if names is not None else [f"{prefix}{k}" for k in range(count)]


def _array_facts(fps: float, unit: str | None) -> dict:
    """The MotionFacts of a motion made from arrays."""
    if unit is not None and unit not in MM_PER_UNIT:
        raise ValueError(f"unit must be one of {', '.join(MM_PER_UNIT)}, got {unit!r}")
    fps = float(fps)
    if not (np.isfinite(fps) and fps > 0):
        raise ValueError(f"fps must be a positive number, got {fps}")
    return {
        "fps": fps,
        "unit": unit,
        "mm_per_unit": MM_PER_UNIT.get(unit) if unit else None,
        "format": "arrays",
    }


@dataclass(eq=False)
class Motion(MotionFacts):
    """A skeletal motion of ``N`` frames and ``J`` joints (see :class:`MotionFacts` for the rest).

    Attributes:
        joint_names: ``J`` names, in topological order.
        parents: ``(J,)`` parent index of each joint, ``-1`` for the root(s).
        offsets: ``(J, 3)`` joint origin in its parent's frame (file units).
        rotations: ``(N, J, 4)`` local rotations, unit quaternions ``x, y, z, w``,
            sign-consistent over time.
        root_translation: ``(N, 3)`` position of the root joint (file units).
        end_sites: ``(E,)`` joint index each End Site hangs from.
        end_offsets: ``(E, 3)`` End Site offsets in that joint's frame.
        translations: ``(N, J, 3)`` per-frame local joint offsets when the file
            animates them (BVH position channels on non-root joints), else ``None``.
        channels: BVH channel names per joint, kept so a written BVH keeps the
            original layout.
        point_joints, point_offsets: the points at which position errors are
            measured (``p = pos[joint] + R[joint] @ offset``); by default every
            joint origin. ASF motions use the root and every bone's end point.
        skeleton_source: the ASF skeleton file of an AMC motion.
    """

    joint_names: list[str]
    parents: np.ndarray
    offsets: np.ndarray
    rotations: np.ndarray
    root_translation: np.ndarray
    end_sites: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=np.intp))
    end_offsets: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    translations: np.ndarray | None = None
    channels: list[tuple[str, ...]] | None = None
    point_joints: np.ndarray | None = None
    point_offsets: np.ndarray | None = None
    skeleton_source: str | None = None

    up_axis = 1  # Y, in BVH and ASF
    point_mask = None  # every sample of a skeleton is known

    def __post_init__(self) -> None:
        self.parents = np.asarray(self.parents, dtype=np.intp)
        self.offsets = np.asarray(self.offsets, dtype=np.float64).reshape(-1, 3)
        self.rotations = np.asarray(self.rotations, dtype=np.float64)
        self.root_translation = np.asarray(self.root_translation, dtype=np.float64)
        self.end_sites = np.asarray(self.end_sites, dtype=np.intp).reshape(-1)
        self.end_offsets = np.asarray(self.end_offsets, dtype=np.float64).reshape(-1, 3)
        if self.rotations.ndim != 3 or self.rotations.shape[-1] != 4:
            raise ValueError("rotations must be (N, J, 4) quaternions")
        n, j = self.rotations.shape[:2]
        if len(self.joint_names) != j or self.parents.shape != (j,) or self.offsets.shape != (j, 3):
            raise ValueError("joint_names, parents, offsets and rotations disagree on J")
        if np.any(self.parents >= np.arange(j)):
            raise ValueError("joints must be in topological order (parent before child)")
        if self.root_translation.shape != (n, 3):
            raise ValueError("root_translation must be (N, 3)")
        if self.translations is not None and self.translations.shape != (n, j, 3):
            raise ValueError("translations must be (N, J, 3)")

    @classmethod
    def from_arrays(
        cls,
        parents: np.ndarray | list[int],
        offsets: np.ndarray,
        root_translation: np.ndarray,
        fps: float,
        *,
        quaternions: np.ndarray | None = None,
        euler_degrees: np.ndarray | None = None,
        euler_order: str = "ZYX",
        joint_names: list[str] | None = None,
        unit: str | None = None,
    ) -> Motion:
        """A skeletal motion from numpy arrays, for data that is not in a file.

        Args:
            parents: ``(J,)`` parent of each joint, ``-1`` for the root; parents first.
            offsets: ``(J, 3)`` each joint's origin in its parent's frame.
            root_translation: ``(N, 3)`` the root's position per frame.
            fps: frames per second.
            quaternions: ``(N, J, 4)`` local rotations as ``x, y, z, w``; or
            euler_degrees: ``(N, J, 3)`` local rotations as Euler angles in degrees,
                ``euler_degrees[..., i]`` about axis ``euler_order[i]``, intrinsic
                (``"ZYX"`` is ``Rz Ry Rx``, BVH's ``Zrotation Yrotation Xrotation``).
            joint_names: ``J`` names (default ``joint0``, ``joint1``...).
            unit: the length unit (``"mm"``, ``"cm"``, ``"m"``, ``"inch"``), if known.
        """
        if (quaternions is None) == (euler_degrees is None):
            raise ValueError("give the rotations once: quaternions or euler_degrees")
        if quaternions is not None:
            q = np.asarray(quaternions, dtype=np.float64)
            norm = np.linalg.norm(q, axis=-1, keepdims=True)
            if q.shape[-1:] != (4,) or not np.all(np.isfinite(q)) or np.any(norm == 0):
                raise ValueError("quaternions must be (N, J, 4), finite and non-zero")
            q = q / norm
        else:
            order = euler_order.upper()
            if sorted(order) != ["X", "Y", "Z"]:
                raise ValueError(f"euler_order must be an order of X, Y and Z, got {euler_order!r}")
            q = euler_to_quat(np.asarray(euler_degrees, dtype=np.float64), order)
        parents = np.asarray(parents, dtype=np.intp)
        return cls(
            joint_names=_names(joint_names, "joint", len(parents)),
            parents=parents,
            offsets=offsets,
            rotations=sign_consistent(q),
            root_translation=root_translation,
            **_array_facts(fps, unit),
        )

    # -- shape -------------------------------------------------------------
    @property
    def n_frames(self) -> int:
        return int(self.rotations.shape[0])

    @property
    def n_joints(self) -> int:
        return int(self.rotations.shape[1])

    # -- kinematics --------------------------------------------------------
    def local_offsets(self) -> np.ndarray:
        """``(N, J, 3)`` or ``(1, J, 3)`` local joint offsets used by FK."""
        if self.translations is not None:
            return self.translations
        return self.offsets[None]

    def fk_global(self) -> tuple[np.ndarray, np.ndarray]:
        """Global rotations ``(4, J, N)`` (quaternion components) and positions ``(3, J, N)``.

        Component-first ("structure of arrays"): the loop runs over joints and
        each step is a few dozen elementwise operations on contiguous
        per-frame arrays, composing quaternions and rotating the offset with
        them directly. That is about three times faster than batched 3x3
        matrix products, and agrees with them to 1e-13 of the motion's size.
        """
        n, j = self.n_frames, self.n_joints
        local = np.ascontiguousarray(self.rotations.transpose(2, 1, 0))
        if self.translations is not None:  # per-frame offsets
            offs = np.ascontiguousarray(self.translations.transpose(2, 1, 0))
        else:
            offs = self.offsets.T[:, :, None]
        glob_q = np.empty_like(local)
        glob_p = np.empty((3, j, n))
        for k in range(j):
            p = self.parents[k]
            if p < 0:
                glob_q[:, k] = local[:, k]
                glob_p[:, k] = self.root_translation.T
            else:
                quat_mul_components(glob_q[:, p], local[:, k], out=glob_q[:, k])
                np.add(glob_p[:, p], rotate_components(glob_q[:, p], offs[:, k]), out=glob_p[:, k])
        return glob_q, glob_p

    def fk(self, end_sites: bool = False) -> np.ndarray:
        """Global joint positions ``(N, J, 3)``; with ``end_sites`` also ``(N, J+E, 3)``.

        End Site positions follow the joints, in the order of ``end_sites``.
        """
        glob_q, glob_p = self.fk_global()
        if end_sites and len(self.end_sites):
            ends = _attached(glob_q, glob_p, self.end_sites, self.end_offsets)
            glob_p = np.concatenate([glob_p, ends], axis=1)
        return np.ascontiguousarray(glob_p.transpose(2, 1, 0))

    @property
    def point_names(self) -> list[str]:
        """A name for each error point (``points()``)."""
        if self.point_joints is None or self.point_offsets is None:
            return list(self.joint_names)
        return [
            self.joint_names[j] if not np.any(off) else f"{self.joint_names[j]} end"
            for j, off in zip(self.point_joints, self.point_offsets, strict=True)
        ]

    def _attachments(self) -> tuple[np.ndarray, np.ndarray]:
        """Each error point's joint and its offset in that joint's frame (default: the joint origins)."""
        joints = np.arange(self.n_joints) if self.point_joints is None else self.point_joints
        offsets = np.zeros((self.n_joints, 3)) if self.point_offsets is None else self.point_offsets
        return joints, offsets

    def points(self) -> np.ndarray:
        """``(N, P, 3)`` positions of the points position errors are measured at."""
        if self.point_joints is None or self.point_offsets is None:
            return self.fk()
        pts = _attached(*self.fk_global(), self.point_joints, self.point_offsets)
        return np.ascontiguousarray(pts.transpose(2, 1, 0))

    def only_points(self, index: list[int]) -> Motion:
        """The motion measured at the error points ``index`` alone, with only the joints that carry
        them and their ancestors (its ``points()`` is ``points()[:, index]``, for less FK)."""
        joints, offsets = self._attachments()
        chain: set[int] = set()
        for k in joints[index]:
            while k >= 0 and k not in chain:
                chain.add(int(k))
                k = self.parents[k]
        keep = np.array(sorted(chain), dtype=np.intp)  # parents still come first
        new_index = np.full(self.n_joints, -1, dtype=np.intp)
        new_index[keep] = np.arange(len(keep))
        parents = self.parents[keep]
        return replace(
            self,
            joint_names=[self.joint_names[k] for k in keep],
            parents=np.where(parents >= 0, new_index[np.maximum(parents, 0)], -1),
            offsets=self.offsets[keep],
            rotations=self.rotations[:, keep],
            translations=None if self.translations is None else self.translations[:, keep],
            end_sites=np.zeros(0, dtype=np.intp),
            end_offsets=np.zeros((0, 3)),
            channels=None,
            point_joints=new_index[joints[index]],
            point_offsets=offsets[index],
            point_weights=None,
            warnings=list(self.warnings),
        )

    # -- derived facts -----------------------------------------------------
    def rest_points(self) -> np.ndarray:
        """Joint and End Site positions of the rest pose (identity rotations), ``(J+E, 3)``."""
        rest = replace(
            self,
            rotations=np.tile(np.array([0.0, 0.0, 0.0, 1.0]), (1, self.n_joints, 1)),
            root_translation=np.zeros((1, 3)),
            translations=None,
            warnings=[],
        )
        return rest.fk(end_sites=True)[0]

    @property
    def body_root(self) -> int:
        """The first joint that moves: the root, or below a *dummy root* chain.

        Some skeletons (Bandai Namco's ``joint_Root``) hang the body under a root that
        stays at the origin; the body starts at the first joint, going down from the
        root through joints with one child each, whose local rotation and offset
        never change but whose child's do (or that has more than one child). Height,
        floor, viewer and pose sheet follow this joint; no bone is drawn above it.
        """
        j = 0
        while True:
            kids = np.flatnonzero(self.parents == j)
            static = np.ptp(self.rotations[:, j], axis=0).max(initial=0.0) == 0.0
            if j == 0:
                static = static and np.ptp(self.root_translation, axis=0).max(initial=0.0) == 0.0
            elif self.translations is not None:
                static = static and np.ptp(self.translations[:, j], axis=0).max(initial=0.0) == 0.0
            if len(kids) != 1 or not static or self.n_frames < 2:
                return j
            j = int(kids[0])

    @property
    def dummy_chain(self) -> list[int]:
        """The joints above :attr:`body_root` (a dummy root chain; none for most skeletons)."""
        chain, j = [], self.body_root
        while self.parents[j] >= 0:
            j = int(self.parents[j])
            chain.append(j)
        return chain

    def height(self) -> float:
        """Skeleton height in file units, along ``up_axis`` (Y for BVH and ASF).

        The vertical extent of the rest pose including End Sites. When the rest
        pose is not standing (its vertical extent is under 0.75 of its widest
        horizontal extent: a skeleton lying down, or one whose spine OFFSETs
        point sideways as in the Bandai Namco files), the motion's own upright
        height instead: the 95th percentile over frames of the vertical distance
        from the lowest point of the body (below :attr:`body_root`) to the top of
        its head (the joints named ``head`` and their End Sites; every point when
        none is), the frames where the body stands up. A head that ends at its
        joint (End Sites of zero length: the file has no head top) stops at the top
        of the neck, which stands at 0.87 of stature (Winter, *Biomechanics and
        Motor Control of Human Movement*, segment proportions): the figure is
        divided by 0.87. A T-pose (arm span about equal to height) counts as
        standing.
        """
        rest = self.rest_points()
        extent = np.ptp(rest, axis=0)
        up = self.up_axis
        horizontal = [extent[a] for a in range(3) if a != up]
        if extent[up] > 0 and extent[up] >= 0.75 * max(horizontal):
            return float(extent[up])
        if self.n_frames == 0:
            return float(extent.max())
        h, head_top_missing = self._upright_height()
        if head_top_missing:
            h /= 0.87
        return h if h > 0 else float(extent.max())

    def _upright_height(self) -> tuple[float, bool]:
        """The 95th percentile of the body's lowest-point-to-head-top height over (up to 400) frames,
        and whether the head ends at its joint (see :meth:`height`)."""
        frames = np.unique(np.linspace(0, self.n_frames - 1, min(self.n_frames, 400)).astype(np.intp))
        heights = self[frames].fk(end_sites=True)[:, :, self.up_axis]  # (F, J + E)
        body = np.ones(heights.shape[1], dtype=bool)
        body[self.dummy_chain] = False  # the dummy root chain is not the body
        heads = [k for k, name in enumerate(self.joint_names) if "head" in name.lower()]
        ends = [self.n_joints + e for e, k in enumerate(self.end_sites) if k in heads]
        top = heights[:, heads + ends].max(axis=1) if heads else heights[:, body].max(axis=1)
        lowest = heights[:, body].min(axis=1)
        missing = bool(heads) and not any(np.any(self.end_offsets[e - self.n_joints]) for e in ends)
        return float(np.percentile(top - lowest, 95)), missing

    def subtree_sizes(self) -> np.ndarray:
        """Number of joints in each joint's subtree, itself included."""
        return self._subtree_sums(np.ones(self.n_joints, dtype=np.intp))

    def subtree_point_weights(self) -> np.ndarray:
        """``(J,)`` the total weight of the error points attached in each joint's subtree, itself
        included. By default every joint carries one point of weight 1, so this is
        :meth:`subtree_sizes`; ``--joints``/``--ignore-joints`` leave out and weigh points."""
        joints = self._attachments()[0]
        weights = np.ones(len(joints)) if self.point_weights is None else self.point_weights
        return self._subtree_sums(np.bincount(joints, weights=weights, minlength=self.n_joints))

    def _subtree_sums(self, own: np.ndarray) -> np.ndarray:
        """``own`` (per joint) summed over each joint's subtree (parents come before children)."""
        out = own.copy()
        for k in range(self.n_joints - 1, 0, -1):
            if self.parents[k] >= 0:
                out[self.parents[k]] += out[k]
        return out

    # -- frames ------------------------------------------------------------
    def __getitem__(self, frames: slice | np.ndarray | list[int]) -> Motion:
        """A motion made of the chosen frames (a slice or an index array)."""
        idx = frames if isinstance(frames, slice) else np.asarray(frames, dtype=np.intp)
        return replace(
            self,
            rotations=self.rotations[idx],
            root_translation=self.root_translation[idx],
            translations=None if self.translations is None else self.translations[idx],
            warnings=list(self.warnings),
        )

    def with_error_points(self, keep: np.ndarray, weights: np.ndarray | None = None) -> Motion:
        """The same motion measured only at the error points ``keep`` (indices into ``point_names``),
        each counting by ``weights`` when given."""
        joints, offsets = self._attachments()
        keep = np.asarray(keep, dtype=np.intp)
        return replace(
            self,
            point_joints=joints[keep],
            point_offsets=offsets[keep],
            point_weights=None if weights is None else np.asarray(weights, dtype=np.float64),
            warnings=list(self.warnings),
        )

    def with_frames(
        self,
        rotations: np.ndarray,
        root_translation: np.ndarray,
        translations: np.ndarray | None = None,
        aligned: bool = True,
    ) -> Motion:
        """The same skeleton with new per-frame data; ``aligned``: the quaternions' signs made
        consistent in time (as a Motion stores them), else kept as given (the same positions to the
        bit: a rotated vector does not hang on its quaternion's sign; for playbacks only measured)."""
        return replace(
            self,
            rotations=sign_consistent(rotations) if aligned else rotations,
            root_translation=root_translation,
            translations=translations,
            warnings=list(self.warnings),
        )

    def __repr__(self) -> str:
        return (
            f"Motion({self.format}, {self.n_frames} frames, {self.n_joints} joints, "
            f"{self.fps:g} fps, source={self.source!r})"
        )


@dataclass(eq=False)
class MarkerMotion(MotionFacts):
    """A motion of ``M`` markers over ``N`` frames (see :class:`MotionFacts` for the rest).

    Attributes:
        marker_names: ``M`` labels.
        positions: ``(N, M, 3)`` marker positions (file units); samples the file
            lacks are filled (linear interpolation along time) for computing.
        point_mask: ``(N, M)`` which samples were measured (the others are left
            out of error averages), or ``None`` when all were.
        up_axis: the vertical axis (0, 1 or 2: C3D files say Z or Y).
    """

    marker_names: list[str]
    positions: np.ndarray
    point_mask: np.ndarray | None = None
    up_axis: int = 2

    def __post_init__(self) -> None:
        self.positions = np.asarray(self.positions, dtype=np.float64)
        if self.positions.ndim != 3 or self.positions.shape[-1] != 3:
            raise ValueError("positions must be (N, M, 3)")
        if len(self.marker_names) != self.positions.shape[1]:
            raise ValueError("marker_names and positions disagree on M")
        if self.point_mask is not None:
            self.point_mask = np.asarray(self.point_mask, dtype=bool)
            if self.point_mask.shape != self.positions.shape[:2]:
                raise ValueError("point_mask must be (N, M)")
        if self.up_axis not in (0, 1, 2):
            raise ValueError("up_axis must be 0, 1 or 2")

    @classmethod
    def from_arrays(
        cls,
        positions: np.ndarray,
        fps: float,
        *,
        marker_names: list[str] | None = None,
        measured: np.ndarray | None = None,
        up_axis: int = 1,
        unit: str | None = None,
    ) -> MarkerMotion:
        """A marker motion from a ``(N, M, 3)`` array (``measured``: the ``(N, M)`` samples that were)."""
        positions = np.asarray(positions, dtype=np.float64)
        return cls(
            marker_names=_names(marker_names, "marker", positions.shape[1] if positions.ndim == 3 else 0),
            positions=positions,
            point_mask=measured,
            up_axis=up_axis,
            **_array_facts(fps, unit),
        )

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_markers(self) -> int:
        return int(self.positions.shape[1])

    @property
    def point_names(self) -> list[str]:
        return list(self.marker_names)

    def points(self) -> np.ndarray:
        """``(N, M, 3)`` the marker positions."""
        return self.positions

    def height(self) -> float:
        """The median over frames of the cloud's vertical extent (file units)."""
        if self.n_frames == 0:
            return 0.0
        return float(np.median(np.ptp(self.positions[..., self.up_axis], axis=1)))

    def __getitem__(self, frames: slice | np.ndarray | list[int]) -> MarkerMotion:
        idx = frames if isinstance(frames, slice) else np.asarray(frames, dtype=np.intp)
        return replace(
            self,
            positions=self.positions[idx],
            point_mask=None if self.point_mask is None else self.point_mask[idx],
            warnings=list(self.warnings),
        )

    def with_error_points(self, keep: np.ndarray, weights: np.ndarray | None = None) -> MarkerMotion:
        """Only the markers ``keep`` (a marker cloud has no other points to measure at), each
        counting by ``weights`` when given."""
        keep = np.asarray(keep, dtype=np.intp)
        return replace(
            self,
            marker_names=[self.marker_names[k] for k in keep],
            positions=self.positions[:, keep],
            point_mask=None if self.point_mask is None else self.point_mask[:, keep],
            point_weights=None if weights is None else np.asarray(weights, dtype=np.float64),
            warnings=list(self.warnings),
        )

    def only_points(self, index: list[int]) -> MarkerMotion:
        """The markers ``index`` alone (as :meth:`Motion.only_points`)."""
        return self.with_error_points(np.asarray(index, dtype=np.intp))

    def with_positions(self, positions: np.ndarray) -> MarkerMotion:
        """The same markers with new per-frame positions (all of them computed, none missing)."""
        return replace(self, positions=positions, point_mask=None, warnings=list(self.warnings))

    def __repr__(self) -> str:
        return f"MarkerMotion({self.format}, {self.n_frames} frames, {self.n_markers} markers, {self.fps:g} fps, source={self.source!r})"


#: A motion of either kind.
AnyMotion = Motion | MarkerMotion


def _attached(glob_q: np.ndarray, glob_p: np.ndarray, joints: np.ndarray, offsets: np.ndarray) -> np.ndarray:
    """Points fixed in the frames of ``joints`` at ``offsets`` ``(P, 3)``: positions ``(3, P, N)``."""
    return glob_p[:, joints] + rotate_components(glob_q[:, joints], offsets.T[:, :, None])
