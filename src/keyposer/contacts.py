"""Ground contacts of the feet, found in the dense motion, and how far a reconstruction slides them.

**Which points.** The error points (``Motion.point_names``: joints, ASF bone ends,
C3D markers) whose names match :attr:`ContactRule.points` (shell patterns, any
case): by default feet, toes, heels and ankles, so hands are one pattern away
(``ContactRule(points=(*FOOT_PATTERNS, "*hand*"))``).

**When a point is planted.** With ``H`` the body height, ``fps`` the frame
rate, ``y_p(t)`` the point's height along the up axis and ``v_p(t)`` its speed
(central differences, file units per second), the point's ground level is its
own low percentile ``g_p`` (:attr:`ContactRule.ground_percentile`; a heel marker
or an ankle joint never reaches the floor itself, so each point is measured
from where it rests, which also absorbs the floor's height in this take).
A contact starts where

    y_p(t) - g_p <= h_on * H   and   v_p(t) <= v_on * H per second

and lasts until ``y_p - g_p > h_off * H`` or ``v_p > v_off * H/s`` (hysteresis:
``h_off > h_on``, ``v_off > v_on``, so a noisy boundary does not flicker).
Contacts shorter than :attr:`ContactRule.min_seconds` are dropped. The
thresholds are fractions of height and per-second rates, so they hold for any
unit and any frame rate; the defaults were set on the CMU walks and checked
against the force plates and gait events of ``JA1Gait35.c3d``
(``tests/test_contacts.py``).

**How much a reconstruction slides.** For each contact interval ``[a, b]`` of
point ``p`` in the original, the reconstruction's point ``r_p(t)`` slides by

    travel = max_{t in P} |h(r_p(t) - r_p(t0))|,   t0 = min P,

where ``h`` drops the vertical component: how far the foot got, horizontally,
from where it landed; ``P`` is the contact's *planted* frames, those where
the original point is still (horizontal speed at most
:attr:`ContactRule.planted_speed` ``* H`` per second: a running foot lands at
metres per second, and those landing frames are contact but not a foot that
should stand still). Its horizontal speed ``|h(dr_p/dt)|`` over every planted
frame gives the mean and the 95th percentile. The same figures of the original
itself (mocap feet are never perfectly still) stand beside them.

**The plain definition** (:class:`PlainContactRule`), an outside check of the above
that covers the whole stance, heel strike and toe-off included: a point is planted at
frame ``t`` where

    y_p(t) - f_p <= 0.03 H   and   |h(v_p(t))| < 0.1 H per second   (in the original),

``f_p`` the point's floor, the 5th percentile of its own height over the take (so an
ankle joint, which never reaches the floor, is measured from where it rests). No
hysteresis, no minimum duration, no plane fit. The same speed figures are given over
these samples too (``FootSlide.plain_*``), and ``--contacts keep`` holds both.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np

from .motion import AnyMotion

FOOT_PATTERNS = ("*foot*", "*toe*", "*heel*", "*hee", "*ankle*", "*ank")  # *hee, *ank: C3D LHEE, RANK


@dataclass(frozen=True)
class ContactRule:
    """How contacts are detected (see the module docs for the formulas)."""

    points: tuple[str, ...] = FOOT_PATTERNS
    height_on: float = 0.025  # fraction of body height above the point's ground level
    height_off: float = 0.04
    speed_on: float = 0.5  # body heights per second
    speed_off: float = 0.8
    min_seconds: float = 0.05
    planted_speed: float = 0.05  # body heights per second: a contact frame this slow counts as planted

    def __post_init__(self) -> None:
        if not self.points or not all(isinstance(p, str) and p for p in self.points):
            raise ValueError("contact points must be one or more name patterns")
        if not (0 < self.height_on <= self.height_off and 0 < self.speed_on <= self.speed_off):
            raise ValueError("contact thresholds must be positive, each 'on' at most its 'off'")
        if self.min_seconds < 0:
            raise ValueError("min_seconds must be >= 0")


@dataclass(frozen=True)
class PlainContactRule:
    """The plain definition of a planted point (the module docs): near its floor, slow."""

    height: float = 0.03  # fraction of body height above the point's floor
    speed: float = 0.1  # body heights per second, horizontal, in the original
    floor_percentile: float = 5.0  # the point's floor: this percentile of its height over the take

    def describe(self) -> str:
        return (
            f"a foot point within {self.height:.0%} of body height of its floor (its "
            f"{self.floor_percentile:g}th-percentile height) moving under {self.speed:g} body heights "
            "per second in the original"
        )


def plain_planted(
    tracks: np.ndarray, up: int, fps: float, height: float, rule: PlainContactRule | None = None
) -> np.ndarray:
    """``(N, C)`` where each of the points ``tracks`` ``(N, C, 3)`` is planted by the plain definition."""
    rule = rule or PlainContactRule()
    if len(tracks) < 2 or not height > 0:
        return np.zeros(tracks.shape[:2], dtype=bool)
    y = tracks[..., up]
    above = y - np.percentile(y, rule.floor_percentile, axis=0)
    return (above <= rule.height * height) & (horizontal_speed(tracks, up, fps) < rule.speed * height)


@dataclass(frozen=True)
class Contacts:
    """The contacts of a motion: for each chosen point, its intervals (first and last frame)."""

    point_index: tuple[int, ...]  # into Motion.point_names
    point_names: tuple[str, ...]
    intervals: tuple[tuple[tuple[int, int], ...], ...]  # per chosen point
    n_frames: int
    up_axis: int
    fps: float
    planted: (
        np.ndarray
    )  # (N, C) contact frames where the original point is still (the slide is measured there)
    plain: np.ndarray  # (N, C) the frames each point is planted by the plain definition

    @property
    def count(self) -> int:
        return sum(len(iv) for iv in self.intervals)

    def mask(self) -> np.ndarray:
        """``(N, C)`` True where each chosen point is planted."""
        out = np.zeros((self.n_frames, len(self.point_index)), dtype=bool)
        for c, ivs in enumerate(self.intervals):
            for a, b in ivs:
                out[a : b + 1, c] = True
        return out

    def speeds(self, points: np.ndarray) -> np.ndarray:
        """``(N, C)`` horizontal speed of each contact point in ``points`` (``(N, P, 3)``, file units)."""
        return horizontal_speed(points[:, list(self.point_index)], self.up_axis, self.fps)

    def boundaries(self) -> list[int]:
        """Every contact's first and last frame, sorted (the frames ``--contacts keep`` pins)."""
        return sorted({f for ivs in self.intervals for iv in ivs for f in iv})

    def to_dict(self) -> dict[str, Any]:
        return {
            name: [[a, b] for a, b in ivs] for name, ivs in zip(self.point_names, self.intervals, strict=True)
        }


def horizontal_speed(tracks: np.ndarray, up: int, fps: float) -> np.ndarray:
    """Speed along the floor (the up axis dropped) of ``(N, ..., 3)`` tracks: ``(N, ...)``, file
    units per second, by central differences (zero for a single frame)."""
    flat = np.delete(tracks, up, axis=-1)
    if len(flat) < 2:
        return np.zeros(flat.shape[:-1])
    return np.linalg.norm(np.gradient(flat, axis=0), axis=-1) * fps


def contact_points(motion: AnyMotion, rule: ContactRule) -> list[int]:
    """Indices of the error points whose names match the rule's patterns."""
    return sorted({i for pattern in rule.points for i in motion.points_matching(pattern)})


def _ground(track: np.ndarray, up: int, slow: np.ndarray, near: float) -> np.ndarray:
    """The height of the ground under a point at every frame: a plane through its lowest slow samples.

    Least squares of ``y = c0 + c1 x + c2 z`` over the slow samples, refitted three times on those
    at most ``near`` above the last plane (mocap floors tilt by a few centimetres across a room).
    """
    horizontal = [a for a in range(3) if a != up]
    design = np.column_stack([np.ones(len(track)), track[:, horizontal]])
    y = track[:, up]
    chosen = slow if slow.sum() >= 3 else np.ones(len(y), dtype=bool)
    ground = np.full(len(y), np.percentile(y[chosen], 5))
    for _ in range(3):
        coef, *_ = np.linalg.lstsq(design[chosen], y[chosen], rcond=1e-9)
        ground = design @ coef
        low = chosen & (y <= ground + near)
        if low.sum() < 3:
            break
        chosen = low
    return ground


def _landing(above: np.ndarray, start: int, near: float) -> int:
    """The frame a contact really began: a point lands still moving (a running foot meets the
    ground at metres per second and stops within a few frames), so walk back from ``start``
    over the frames where it was coming down within ``near`` of the ground."""
    t = start
    while t > 0 and above[t - 1] <= near and above[t - 1] > above[t]:
        t -= 1
    return t


def _landed(found: tuple, above: np.ndarray, near: float) -> tuple[tuple[int, int], ...]:
    """``found`` with each start moved back to its landing (never into the contact before,
    which it joins when they meet)."""
    out: list[tuple[int, int]] = []
    for a, b in found:
        start = _landing(above, a, near)
        if out and start <= out[-1][1] + 1:
            out[-1] = (out[-1][0], b)
        else:
            out.append((start, b))
    return tuple(out)


def _intervals(low: np.ndarray, still: np.ndarray, high: np.ndarray, fast: np.ndarray, shortest: int):
    """Hysteresis over frames: enter where low and still, leave where high or fast."""
    out = []
    start = None
    for t in range(len(low)):
        if start is None:
            if low[t] and still[t]:
                start = t
        elif high[t] or fast[t]:
            if t - start >= shortest:
                out.append((start, t - 1))
            start = None
    if start is not None and len(low) - start >= shortest:
        out.append((start, len(low) - 1))
    return tuple(out)


def detect_contacts(
    motion: AnyMotion, rule: ContactRule | None = None, points: np.ndarray | None = None
) -> Contacts:
    """The ground contacts of ``motion``'s matching points (``points``: its ``points()`` if known)."""
    rule = rule or ContactRule()
    chosen = contact_points(motion, rule)
    pts = motion.points() if points is None else points
    n, up, height, fps = motion.n_frames, motion.up_axis, motion.height(), motion.fps
    intervals: list[tuple[tuple[int, int], ...]] = []
    planted = np.zeros((n, len(chosen)), dtype=bool)
    shortest = max(1, int(np.ceil(rule.min_seconds * fps)))
    for c, p in enumerate(chosen):
        track = pts[:, p, :]
        if n < 2 or not height > 0:
            intervals.append(())
            continue
        y = track[:, up]
        speed = np.linalg.norm(np.gradient(track, axis=0), axis=-1) * fps
        above = y - _ground(track, up, speed <= rule.speed_off * height, rule.height_on * height)
        found = _intervals(
            above <= rule.height_on * height,
            speed <= rule.speed_on * height,
            above > rule.height_off * height,
            speed > rule.speed_off * height,
            shortest,
        )
        intervals.append(_landed(found, above, rule.height_off * height))
        still = horizontal_speed(track, up, fps) <= rule.planted_speed * height
        for a, b in intervals[-1]:
            planted[a : b + 1, c] = still[a : b + 1]
    names = motion.point_names
    plain = plain_planted(pts[:, chosen], up, fps, height)
    return Contacts(
        tuple(chosen), tuple(names[p] for p in chosen), tuple(intervals), n, up, fps, planted, plain
    )


@dataclass(frozen=True)
class FootSlide:
    """How far contact points slide in a reconstruction, beside the original's own (file units).

    ``travel_*``: over contact intervals, the horizontal distance from where the point landed
    (max within the interval; ``travel_max`` the worst interval, ``travel_mean`` their mean);
    ``speed_*``: horizontal speed over contact frames (file units per second).
    """

    contacts: int
    travel_max: float
    travel_mean: float
    speed_mean: float
    speed_p95: float
    original_travel_max: float
    original_travel_mean: float
    original_speed_mean: float
    original_speed_p95: float
    # the plain definition's planted samples (module docs), None where it finds none
    plain_samples: int = 0
    plain_speed_p95: float | None = None
    plain_original_speed_p95: float | None = None

    def to_dict(self, mm_per_unit: float | None) -> dict[str, Any]:
        out: dict[str, Any] = {"contacts": self.contacts}
        for name in (
            "travel_max",
            "travel_mean",
            "speed_mean",
            "speed_p95",
            "original_travel_max",
            "original_travel_mean",
            "original_speed_mean",
            "original_speed_p95",
            "plain_speed_p95",
            "plain_original_speed_p95",
        ):
            value = getattr(self, name)
            out[name] = None if value is None else float(value)
            unit = "_mm_per_s" if "speed" in name else "_mm"
            out[name + unit] = value * mm_per_unit if mm_per_unit and value is not None else None
        out["plain_samples"] = self.plain_samples
        out["plain_definition"] = PlainContactRule().describe()
        return out


def _each_travel(contacts: Contacts, points: np.ndarray) -> list[tuple[float, int, int, int]]:
    """Each contact's travel of ``points`` (N, P, 3): the horizontal distance from where it stood,
    at its worst planted frame, with its chosen point and its first and last frame (contacts with
    no planted frame are left out)."""
    horizontal = [a for a in range(3) if a != contacts.up_axis]
    travels = []
    for c, p in enumerate(contacts.point_index):
        track = points[:, p, horizontal]
        for a, b in contacts.intervals[c]:
            frames = a + np.flatnonzero(contacts.planted[a : b + 1, c])
            if len(frames):
                travel = float(np.linalg.norm(track[frames] - track[frames[0]], axis=-1).max())
                travels.append((travel, c, a, b))
    return travels


def _travels(contacts: Contacts, points: np.ndarray) -> np.ndarray:
    """Each contact's travel of ``points`` (:func:`_each_travel`)."""
    return np.asarray([travel for travel, *_ in _each_travel(contacts, points)])


def furthest_contact(contacts: Contacts, points: np.ndarray) -> tuple[float, str, int, int] | None:
    """The contact of ``points`` that travels furthest: (travel, point name, first and last frame);
    None without contacts. Of the original, what no key-frames can slide below (a ``slide:`` budget
    under it cannot be met)."""
    travels = _each_travel(contacts, points)
    if not travels:
        return None
    travel, c, a, b = max(travels)
    return travel, contacts.point_names[c], a, b


def slide_travel_max(contacts: Contacts, points: np.ndarray) -> float:
    """The worst interval's travel of ``points`` (the figure a ``slide:`` budget bounds)."""
    travels = _travels(contacts, points)
    return float(travels.max()) if len(travels) else 0.0


def foot_slide(contacts: Contacts, original: np.ndarray, reconstructed: np.ndarray) -> FootSlide | None:
    """The slide figures of ``reconstructed`` points over ``contacts`` (``None`` when there are none)."""
    if contacts.count == 0:
        return None
    travel, own_travel = _travels(contacts, reconstructed), _travels(contacts, original)
    if len(travel) == 0:
        return None
    rebuilt_speeds, own_speeds = contacts.speeds(reconstructed), contacts.speeds(original)
    # every planted frame's speed, contact point by contact point (each point's contacts in order)
    speed, own_speed = rebuilt_speeds.T[contacts.planted.T], own_speeds.T[contacts.planted.T]
    plain = contacts.plain
    plain_p95 = own_plain_p95 = None
    if plain.any():
        plain_p95 = float(np.percentile(rebuilt_speeds[plain], 95))
        own_plain_p95 = float(np.percentile(own_speeds[plain], 95))
    return FootSlide(
        contacts=contacts.count,
        travel_max=float(travel.max()),
        travel_mean=float(travel.mean()),
        speed_mean=float(speed.mean()),
        speed_p95=float(np.percentile(speed, 95)),
        original_travel_max=float(own_travel.max()),
        original_travel_mean=float(own_travel.mean()),
        original_speed_mean=float(own_speed.mean()),
        original_speed_p95=float(np.percentile(own_speed, 95)),
        plain_samples=int(plain.sum()),
        plain_speed_p95=plain_p95,
        plain_original_speed_p95=own_plain_p95,
    )
