"""How good a set of key-frames is, measured as the field does.

Position errors are distances between the original and the reconstructed
global positions of the motion's error points (BVH: every ROOT and JOINT
origin, End Sites excluded; ASF: the root and every bone's end point; C3D:
the markers), averaged over the points of a frame. ``mean`` averages that over
frames, ``max_frame`` is the worst frame's mean, ``rms`` is the root mean
square over all points and frames. Heights are ``Motion.height()``: the
vertical extent of the rest pose including End Sites (frame 0 when the rest
pose is flat).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from functools import cached_property
from typing import Any

import numpy as np

from .contacts import ContactRule, Contacts, FootSlide, detect_contacts, foot_slide, slide_travel_max
from .motion import AnyMotion, MarkerMotion
from .playback import batches, check_keyframes, reconstruct, slerp_pairs
from .rotations import quat_angle

SEGMENT_FRAMES = 25_000  # frames :meth:`Evaluator.segment_worst` plays at once (memory: a few poses each)
POSITION_FIGURES = ("mean_position_error", "max_frame_position_error", "rms_position_error")


@dataclass(frozen=True)
class ErrorUnit:
    """The unit errors are shown in: ``scale`` turns file units into it."""

    label: str  # "mm", "% of body height" or "file units"
    suffix: str  # the suffix of the matching Metrics.to_dict() keys: "_mm", "_percent_height", ""
    scale: float


def error_unit(motion: AnyMotion) -> ErrorUnit:
    """Millimetres when the file's unit is known, else % of body height, else file units (height 0)."""
    if motion.mm_per_unit:
        return ErrorUnit("mm", "_mm", motion.mm_per_unit)
    height = motion.height()
    if height > 0:
        return ErrorUnit("% of body height", "_percent_height", 100.0 / height)
    return ErrorUnit("file units", "", 1.0)


@dataclass(frozen=True)
class PointErrors:
    """Each error point's figures: the joints (or the bone ends of an ASF skeleton) or markers.

    ``mean``/``max`` position errors in file units over the frames where the point was
    measured; ``worst``: the point with the largest error and its frame. Skeletons also get
    each joint's rotation error in degrees (mean and max over frames).
    """

    names: list[str]
    mean: np.ndarray  # (P,)
    max: np.ndarray  # (P,)
    worst: int  # index of the point with the largest error
    worst_frame: int
    joint_names: list[str] | None = None  # skeletons: the joints the angles are of
    angle_mean_deg: np.ndarray | None = None  # (J,)
    angle_max_deg: np.ndarray | None = None  # (J,)
    per_frame: np.ndarray | None = None  # (N, P) each point's error at each frame (0 where not measured)

    def to_dict(self, mm_per_unit: float | None, height: float) -> dict[str, Any]:
        def lengths(v: float) -> dict[str, float | None]:
            return {
                "": v,
                "_mm": v * mm_per_unit if mm_per_unit else None,
                "_percent_height": 100.0 * v / height if height > 0 else None,
            }

        points = {}
        for i, name in enumerate(self.names):
            entry: dict[str, Any] = {}
            for key, value in (("mean_position_error", self.mean[i]), ("max_position_error", self.max[i])):
                entry.update({key + suffix: x for suffix, x in lengths(float(value)).items()})
            points[name] = entry
        out: dict[str, Any] = {"points": points}
        if (
            self.joint_names is not None
            and self.angle_mean_deg is not None
            and self.angle_max_deg is not None
        ):
            out["joint_angles_deg"] = {
                name: {"mean": float(a), "max": float(b)}
                for name, a, b in zip(self.joint_names, self.angle_mean_deg, self.angle_max_deg, strict=True)
            }
        out["worst_point"] = self.names[self.worst]
        out["worst_point_frame"] = self.worst_frame
        out.update({"worst_point_error" + k: v for k, v in lengths(float(self.max[self.worst])).items()})
        return out


@dataclass(frozen=True)
class Metrics:
    """Every figure of one key-frame set; position errors in file units (see the module docs)."""

    key_count: int
    frames: int
    mean_position_error: float
    max_frame_position_error: float
    rms_position_error: float
    worst_frame: int  # the frame of max_frame_position_error
    mean_angle_error_deg: float | None  # None for markers: they have no rotations
    unit: str | None
    mm_per_unit: float | None
    height: float
    per_frame: np.ndarray  # (N,) mean point distance per frame (file units); NaN where nothing was measured
    interpolation: str = "slerp"  # the playback model the keys were measured under
    per_point: PointErrors | None = None  # each error point's (joint's or marker's) own figures
    slide: FootSlide | None = None  # how far planted feet slide (contacts.py); None: see slide_absent_because
    slide_absent_because: str | None = None

    @property
    def compression_percent(self) -> float:
        return 100.0 * self.key_count / self.frames

    def in_unit(self, figure: str, unit: ErrorUnit) -> float:
        """A position figure (``"mean_position_error"``...) in ``unit``."""
        return float(getattr(self, figure)) * unit.scale

    def to_dict(self) -> dict[str, Any]:
        """The figures as JSON (``evaluate --json``): file units, and mm and % of height where they
        can be known; a figure that cannot is ``None`` with the reason beside it."""
        out: dict[str, Any] = {
            "key_count": self.key_count,
            "frames": self.frames,
            "compression_percent": self.compression_percent,
            "worst_frame": self.worst_frame,
        }
        for name in POSITION_FIGURES:
            value = float(getattr(self, name))
            out[name] = value
            out[f"{name}_mm"] = value * self.mm_per_unit if self.mm_per_unit else None
            out[f"{name}_percent_height"] = 100.0 * value / self.height if self.height > 0 else None
        if not self.mm_per_unit:
            out["mm_absent_because"] = "the file's length unit is unknown (give --unit)"
        if not self.height > 0:
            out["percent_height_absent_because"] = "the body height is 0 (a single point, or no extent)"
        out["mean_angle_error_deg"] = self.mean_angle_error_deg
        if self.mean_angle_error_deg is None:
            out["angle_absent_because"] = "markers have no rotations"
        out["unit"] = self.unit
        out["height"] = self.height
        out["interpolation"] = self.interpolation
        if self.per_point is not None:
            out["per_point"] = self.per_point.to_dict(self.mm_per_unit, self.height)
        out["foot_slide"] = None if self.slide is None else self.slide.to_dict(self.mm_per_unit)
        if self.slide is None:
            out["foot_slide_absent_because"] = self.slide_absent_because
        return out


class Evaluator:
    """Evaluates many key-frame sets against one motion, computing its FK once.

    Samples the motion marks as not measured (``MarkerMotion.point_mask``: C3D gaps)
    are left out of every average; frames with no measured point are left out
    of the per-frame figures.
    """

    def __init__(
        self, motion: AnyMotion, contact_rule: ContactRule | None = None, points: np.ndarray | None = None
    ):
        self.motion = motion
        self.points = motion.points() if points is None else points  # (its points(), if known)
        self.mask = motion.point_mask
        self.weights = motion.point_weights
        self.contact_rule = contact_rule or ContactRule()
        self._contacts: Contacts | None = None

    @cached_property
    def height(self) -> float:
        """The motion's body height (found once, when a figure needs it)."""
        return self.motion.height()

    @property
    def contacts(self) -> Contacts:
        """The original's ground contacts (found once)."""
        if self._contacts is None:
            self._contacts = detect_contacts(self.motion, self.contact_rule, self.points)
        return self._contacts

    def foot_slide(self, rec_points: np.ndarray) -> tuple[FootSlide | None, str | None]:
        """How far the points ``rec_points`` ``(N, P, 3)`` (a playback of the error points, from
        keyposer or another tool) slide the original's planted feet; or None and the reason."""
        contacts = self.contacts
        if not contacts.point_index:
            return (
                None,
                f"no error point matches the contact patterns ({', '.join(self.contact_rule.points)})",
            )
        if contacts.count == 0:
            return None, "no ground contact was found"
        return foot_slide(contacts, self.points, rec_points), None

    def bounded(
        self,
        keyframes: np.ndarray | list[int],
        kinds: tuple[str, ...],
        interpolation: str = "slerp",
    ) -> tuple[float, ...]:
        """The figures an error budget bounds (``request.BUDGET_KINDS``), from one reconstruction:
        ``mean`` and ``joint`` (the worst point at any frame) in file units, ``angle`` (the worst
        joint rotation) in degrees, ``slide`` (the worst contact's travel, 0 without contacts)."""
        return self.bounded_at(keyframes, kinds, interpolation)[0]

    def bounded_at(
        self,
        keyframes: np.ndarray | list[int],
        kinds: tuple[str, ...],
        interpolation: str = "slerp",
    ) -> tuple[tuple[float, ...], tuple[int | None, ...]]:
        """:meth:`bounded`'s figures, and the frame where each peaks: the worst frame mean, the
        worst point's or the worst rotation's frame (``None`` for ``slide``: no single frame)."""
        rec = reconstruct(self.motion, keyframes, interpolation, aligned=False)
        rec_points = rec.points()
        dist = np.linalg.norm(rec_points - self.points, axis=-1)
        curves = self.budget_curves(dist, slice(None), rec, kinds)
        return budget_figures(kinds, curves, lambda: slide_travel_max(self.contacts, rec_points))

    def budget_curves(
        self, dist: np.ndarray, frames: slice | np.ndarray, rec: AnyMotion, kinds: tuple[str, ...]
    ) -> list[np.ndarray]:
        """Per-frame curves of the budget kinds other than ``slide``, in ``kinds``' order, for the
        original's ``frames`` played as ``rec`` (``dist``: its point distances): ``mean``, each
        frame's mean point error; ``joint``, its worst point's; ``angle``, its worst rotation's (deg)."""
        mask = None if self.mask is None else self.mask[frames]
        curves = []
        for kind in kinds:
            if kind == "slide":
                continue
            if kind == "mean":
                curves.append(self._per_frame(dist, frames))
            elif kind == "joint":
                curves.append((dist if mask is None else np.where(mask, dist, 0.0)).max(axis=1))
            elif kind == "angle":
                if isinstance(rec, MarkerMotion) or isinstance(self.motion, MarkerMotion):
                    raise ValueError("an angle budget needs joint rotations; markers have none")
                curves.append(
                    np.degrees(quat_angle(rec.rotations, self.motion.rotations[frames])).max(axis=1)
                )
            else:
                raise ValueError(f"unknown budget kind {kind!r}")
        return curves

    def _per_frame(self, dist: np.ndarray, frames: slice | np.ndarray = slice(None)) -> np.ndarray:
        """Each frame's (weighted) mean over its measured points (``dist``: the original's ``frames``)."""
        if self.mask is None and self.weights is None:
            return dist.mean(axis=1)
        w = self._sample_weights(dist.shape, frames)
        counts = w.sum(axis=1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return np.where(counts > 0, (dist * w).sum(axis=1) / counts, np.nan)

    def _sample_weights(self, shape: tuple[int, ...], frames: slice | np.ndarray = slice(None)) -> np.ndarray:
        """``(N, P)`` how much each sample of ``frames`` counts: its point's weight, 0 where not measured."""
        w = np.ones(shape) if self.weights is None else np.broadcast_to(self.weights, shape).copy()
        return w if self.mask is None else w * self.mask[frames]

    def frame_errors(
        self,
        keyframes: np.ndarray | list[int],
        interpolation: str = "slerp",
        tangents: np.ndarray | None = None,
    ) -> np.ndarray:
        """``(N,)`` per-frame mean point distance (file units); NaN where nothing was measured."""
        rec = reconstruct(self.motion, keyframes, interpolation, tangents, aligned=False)
        return self._per_frame(np.linalg.norm(rec.points() - self.points, axis=-1))

    def played_frame_errors(self, rec_points: np.ndarray, frames: slice = slice(None)) -> np.ndarray:
        """:meth:`frame_errors` of a playback of the error points at the original's ``frames``
        (``rec_points``: ``(F, P, 3)``, from keyposer or another player)."""
        return self._per_frame(np.linalg.norm(rec_points - self.points[frames], axis=-1), frames)

    def segment_worst(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """The worst frame of each slerp segment ``(a[i], b[i])`` (``a < b``): the largest
        :meth:`frame_errors` of the frames strictly between, 0 with none between (or none measured).
        A slerp frame depends on the keys either side of it alone, so these are the figures of
        every key set with those two keys neighbours, played a segment at a time."""
        a, b = np.asarray(a, dtype=np.intp), np.asarray(b, dtype=np.intp)
        out = np.zeros(len(a))
        inside = np.flatnonzero(b - a > 1)
        for part in batches(b[inside] - a[inside] - 1, SEGMENT_FRAMES):
            pick = inside[part]
            lo, hi = a[pick], b[pick]
            played = slerp_pairs(self.motion, lo, hi, lo + 1, hi)
            dist = np.linalg.norm(played.motion.points() - self.points[played.frame], axis=-1)
            errors = np.nan_to_num(self._per_frame(dist, played.frame))
            out[pick] = np.maximum.reduceat(errors, played.starts)
        return out

    def mean_error(self, keyframes: np.ndarray | list[int], interpolation: str = "slerp") -> float:
        return float(np.nanmean(self.frame_errors(keyframes, interpolation)))

    def evaluate(
        self,
        keyframes: np.ndarray | list[int],
        interpolation: str = "slerp",
        tangents: np.ndarray | None = None,
    ) -> Metrics:
        """Every figure and the per-frame curve, from one reconstruction under ``interpolation``
        (``hermite``: with ``tangents`` when given, else fitted)."""
        m = self.motion
        keys = check_keyframes(keyframes, m.n_frames)
        rec = reconstruct(m, keys, interpolation, tangents, aligned=False)
        rec_points = rec.points()
        dist = np.linalg.norm(rec_points - self.points, axis=-1)  # (N, P)
        per_frame = self._per_frame(dist)
        w = self._sample_weights(dist.shape)
        angle, angles = None, None
        if not isinstance(m, MarkerMotion) and not isinstance(rec, MarkerMotion):
            angles = np.degrees(quat_angle(rec.rotations, m.rotations))  # (N, J)
            angle = float(angles.mean())
        per_point = self._per_point(dist, angles)
        slide, slide_absent = self.foot_slide(rec_points)
        return Metrics(
            key_count=len(keys),
            frames=m.n_frames,
            mean_position_error=float(np.nanmean(per_frame)),
            max_frame_position_error=float(np.nanmax(per_frame)),
            rms_position_error=float(np.sqrt((w * dist**2).sum() / w.sum())),
            worst_frame=int(np.nanargmax(per_frame)),
            mean_angle_error_deg=angle,
            unit=m.unit,
            mm_per_unit=m.mm_per_unit,
            height=self.height,
            per_frame=per_frame,
            interpolation=interpolation,
            per_point=per_point,
            slide=slide,
            slide_absent_because=slide_absent,
        )

    def _per_point(self, dist: np.ndarray, angles: np.ndarray | None) -> PointErrors:
        m = self.motion
        if self.mask is None:
            mean, masked = dist.mean(axis=0), dist
        else:
            masked = np.where(self.mask, dist, 0.0)
            counts = self.mask.sum(axis=0)
            mean = np.where(counts > 0, masked.sum(axis=0) / np.maximum(counts, 1), 0.0)
        most = masked.max(axis=0)
        worst = int(np.argmax(most))
        joints = None if isinstance(m, MarkerMotion) else list(m.joint_names)
        return PointErrors(
            names=list(m.point_names),
            mean=mean,
            max=most,
            worst=worst,
            worst_frame=int(np.argmax(masked[:, worst])),
            joint_names=joints,
            angle_mean_deg=None if angles is None else angles.mean(axis=0),
            angle_max_deg=None if angles is None else angles.max(axis=0),
            per_frame=masked,
        )


def budget_figures(
    kinds: tuple[str, ...], curves: list[np.ndarray], slide: Callable[[], float]
) -> tuple[tuple[float, ...], tuple[int | None, ...]]:
    """The figures a budget bounds, from the per-frame ``curves`` of its kinds other than ``slide``
    (:meth:`Evaluator.budget_curves`, in ``kinds``' order) and ``slide()``, the worst contact's
    travel; and where each peaks (``None`` for ``slide``: no single frame). ``mean`` averages its
    curve over the frames measured, the others take its largest value."""
    figures: list[float] = []
    frames: list[int | None] = []
    curve_of = iter(curves)
    for kind in kinds:
        if kind == "slide":
            figures.append(slide())
            frames.append(None)
            continue
        curve = next(curve_of)
        figures.append(float(np.nanmean(curve)) if kind == "mean" else float(curve.max()))
        frames.append(int(np.argmax(np.nan_to_num(curve))))
    return tuple(figures), tuple(frames)


def evaluate(
    motion: AnyMotion,
    keyframes: np.ndarray | list[int],
    interpolation: str = "slerp",
    tangents: np.ndarray | None = None,
) -> Metrics:
    """All error figures of ``keyframes`` for ``motion``, played by ``interpolation``."""
    return Evaluator(motion).evaluate(keyframes, interpolation, tangents)
