"""The one interface every key-frame method has.

A method is a function ``select(motion, count, **options) -> Selection``:
``count`` is the number of key-frames wanted (``None``: the method chooses,
for the methods that can), options are method-specific keywords. It returns
sorted, unique frame indices and a dict of diagnostics (JSON-serialisable).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from ..motion import Motion


@dataclass
class Selection:
    keyframes: np.ndarray
    diagnostics: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        self.keyframes = np.unique(np.asarray(self.keyframes, dtype=np.intp))


class Method(Protocol):
    def __call__(self, motion: Motion, count: int | None, **options: Any) -> Selection: ...


def need_count(name: str, count: int | None) -> int:
    if count is None:
        raise ValueError(f"method {name!r} needs a key count: give --count, --ratio or --max-error")
    return count


def with_ends(keys: np.ndarray, n_frames: int) -> np.ndarray:
    return np.unique(np.concatenate([np.asarray(keys, dtype=np.intp), [0, n_frames - 1]]))


def prefix_sums(a: np.ndarray) -> np.ndarray:
    """Sums over the first axis with a leading zero row: ``p[e] - p[s]`` sums rows ``s..e-1``."""
    a = np.asarray(a, dtype=np.float64)
    out = np.empty((len(a) + 1,) + a.shape[1:])
    out[0] = 0.0
    np.cumsum(a, axis=0, out=out[1:])
    return out
