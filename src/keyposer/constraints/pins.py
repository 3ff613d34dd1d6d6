"""Pinned keys: frames that must be keys, the rest chosen around them by any method.

Methods that hold pins themselves (``MethodSpec.takes_pins``: `optimal`, whose
programme then forbids segments that pass over a pin, so its answer is the exact
optimum with the pins held, and `near-optimal`, which seeds as below and refines
with the pins fixed) get them directly. For the others, the pins and the two end
frames split the motion into stretches. The keys left
to choose are shared among the stretches in proportion to each one's share of
the key density of ``solvers/seeds.py`` (``|x''|^(2/5)``, where the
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
from ..methods.base import Diagnostics, MethodSpec, Selection
from ..motion import AnyMotion
from ..objectives.positions import reduced_positions
from ..objectives.slerp_proxy import SegmentCosts
from ..solvers.seeds import allocate, cumulative_density


@dataclass
class PinnedDiagnostics(Diagnostics):
    pinned: list[int]
    stretches: list[list[int]] = field(default_factory=list)  # [first, last, keys chosen between]
    parts: list[dict[str, Any]] = field(default_factory=list)  # each stretch's own diagnostics
    note: str | None = None


def select_pinned(
    spec: MethodSpec,
    motion: AnyMotion,
    count: int | None,
    options: Any,
    interpolation: str,
    pins: tuple[int, ...],
    objective: str = "mean",
) -> Selection:
    """``spec``'s keys of ``objective`` with ``pins`` among them (module docs)."""
    n = motion.n_frames
    beyond = [p for p in pins if p >= n]
    if beyond:
        raise MotionFileError(motion.source, f"--keep {beyond[0]}: the motion has frames 0 to {n - 1}")
    bounds = np.unique(np.concatenate([[0, n - 1], np.asarray(pins, dtype=np.intp)]))
    if count is None:  # the method's own count, plus the pins it did not choose itself
        own = spec.run(motion, None, options, interpolation, objective=objective).keyframes
        count = len(own) + int(np.count_nonzero(~np.isin(bounds, own)))
    k = max(int(count), len(bounds))
    if spec.takes_pins:  # the method holds the pins itself (near-optimal, optimal)
        pinned = tuple(int(p) for p in bounds)
        return spec.run(motion, k, options, interpolation, pins=pinned, objective=objective)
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
        part = spec.run(motion[int(a) : int(b) + 1], int(c) + 2, options, interpolation, objective=objective)
        keys.append(int(a) + part.keyframes)
        diag.parts.append(part.diagnostics.to_dict())
    return Selection(np.concatenate(keys), diag)
