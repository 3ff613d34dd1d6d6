"""Pinned keys: frames that must be keys, the rest chosen around them by any method.

Methods that hold pins themselves (``MethodSpec.takes_pins``: `optimal`, whose
programme then forbids segments that pass over a pin, so its answer is the exact
optimum with the pins held, and `near-optimal`, which seeds as below and refines
with the pins fixed) get them directly. For the others, the pins and the two end
frames split the motion into stretches. The keys left
to choose are shared among the stretches in proportion to each one's share of
the key density of ``near_optimal.density_seed`` (``|x''|^(2/5)``, where the
motion needs keys), by largest remainders and never more than a stretch holds;
then the method chooses each stretch's keys on that stretch alone, its two
bounding pins included, so every method keeps its own rule inside the stretch.
``make bench`` measures what pins cost.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..errors import MotionFileError
from ..motion import AnyMotion
from .base import Diagnostics, MethodSpec, Selection


@dataclass
class PinnedDiagnostics(Diagnostics):
    pinned: list[int]
    stretches: list[list[int]] = field(default_factory=list)  # [first, last, keys chosen between]
    parts: list[dict[str, Any]] = field(default_factory=list)  # each stretch's own diagnostics
    note: str | None = None


def allocate(shares: np.ndarray, room: np.ndarray, total: int) -> np.ndarray:
    """``total`` keys over stretches in proportion to ``shares``, at most ``room`` each: each round
    shares what is left among the stretches with room (whole keys), the largest share taking a
    single key when no stretch's share reaches a whole one."""
    give = np.zeros(len(shares), dtype=np.intp)
    total = int(min(total, room.sum()))
    while give.sum() < total:
        open_ = give < room
        weights = np.where(open_, shares, 0.0)
        if weights.sum() <= 0:
            weights = open_.astype(np.float64)
        ideal = weights / weights.sum() * (total - give.sum())
        step = np.minimum(np.floor(ideal).astype(np.intp), room - give)
        if step.sum() == 0:
            step[int(np.argmax(np.where(open_, ideal, -1.0)))] = 1
        give += step
    return give


def select_pinned(
    spec: MethodSpec,
    motion: AnyMotion,
    count: int | None,
    options: Any,
    interpolation: str,
    pins: tuple[int, ...],
) -> Selection:
    """``spec``'s keys with ``pins`` among them (module docs)."""
    from .near_optimal import cumulative_density, reduced_positions
    from .segments import SegmentCosts

    n = motion.n_frames
    beyond = [p for p in pins if p >= n]
    if beyond:
        raise MotionFileError(motion.source, f"--keep {beyond[0]}: the motion has frames 0 to {n - 1}")
    bounds = np.unique(np.concatenate([[0, n - 1], np.asarray(pins, dtype=np.intp)]))
    if count is None:  # the method's own count, plus the pins it did not choose itself
        own = spec.select(motion, None, options, interpolation).keyframes
        count = len(own) + int(np.count_nonzero(~np.isin(bounds, own)))
    k = max(int(count), len(bounds))
    if spec.takes_pins:  # the method holds the pins itself (near-optimal, optimal)
        pinned = tuple(int(p) for p in bounds)
        return spec.select(motion, k, options, interpolation, pinned)  # type: ignore[call-arg]
    diag = PinnedDiagnostics(pinned=[int(p) for p in pins])
    if k > len(bounds):
        x, _, _ = reduced_positions(motion)
        cum = cumulative_density(SegmentCosts(x), k)
        shares = cum[bounds[1:]] - cum[bounds[:-1]]
        give = allocate(shares, np.diff(bounds) - 1, k - len(bounds))
    else:
        give = np.zeros(len(bounds) - 1, dtype=np.intp)
        if count < len(bounds):
            diag.note = f"asked for {count} keys; the pins and the end frames are {len(bounds)}"
    keys = [bounds]
    for a, b, c in zip(bounds[:-1], bounds[1:], give, strict=True):
        diag.stretches.append([int(a), int(b), int(c)])
        if c == 0:
            continue
        part = spec.select(motion[int(a) : int(b) + 1], int(c) + 2, options, interpolation)
        keys.append(int(a) + part.keyframes)
        diag.parts.append(part.diagnostics.to_dict())
    return Selection(np.concatenate(keys), diag)
