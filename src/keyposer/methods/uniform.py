"""Evenly spaced key-frames, the first and last frame included."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..motion import AnyMotion
from .base import Diagnostics, MethodSpec, Selection
from .options import MethodOptions


@dataclass(frozen=True)
class Options(MethodOptions):
    method = "uniform"


@dataclass
class UniformDiagnostics(Diagnostics):
    spacing_frames: float


def select(motion: AnyMotion, count: int | None, options: Options, interpolation: str = "slerp") -> Selection:
    assert count is not None  # the registry says uniform needs a count
    n = motion.n_frames
    keys = np.round(np.linspace(0, n - 1, count)).astype(np.intp) if count > 1 else np.array([0])
    return Selection(keys, UniformDiagnostics(spacing_frames=(n - 1) / max(count - 1, 1)))


SPEC = MethodSpec("uniform", "evenly spaced key-frames (the baseline to beat)", Options, select)
