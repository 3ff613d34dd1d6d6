"""Curve simplification: greedily add the frame that is worst reconstructed.

Start from the two end frames; repeatedly split the segment holding the frame
whose interpolation error (squared distance of its global joint positions from
the linear interpolation between the segment's key-frames) is largest, at that
frame: the greedy insertion of ``solvers/greedy.py`` on the slerp proxy
(``objectives/slerp_proxy.py``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..motion import AnyMotion
from ..objectives.slerp_proxy import SegmentCosts
from ..solvers.greedy import insertion_order
from .base import Diagnostics, MethodSpec, Selection
from .options import MethodOptions


@dataclass(frozen=True)
class Options(MethodOptions):
    method = "curve"


@dataclass
class CurveDiagnostics(Diagnostics):
    objective: float  # the slerp proxy (objectives/slerp_proxy.py), summed over segments


def select(motion: AnyMotion, count: int | None, options: Options, interpolation: str = "slerp") -> Selection:
    assert count is not None  # the registry says curve needs a count
    costs = SegmentCosts.of_motion(motion)
    keys: np.ndarray = np.sort(np.asarray(insertion_order(costs, count)[:count], dtype=np.intp))
    return Selection(keys, CurveDiagnostics(objective=float(sum(costs.cost(keys[:-1], keys[1:])))))


SPEC = MethodSpec("curve", "greedy curve simplification: add the worst-rebuilt frame", Options, select)
