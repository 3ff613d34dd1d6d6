"""The key-frame JSON documents keyposer writes (``extract -o``, ``reduce``, ``report``)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import numpy as np

from .api import Result
from .io.atomic import atomic_write_text
from .motion import Motion


def keys_document(motion: Motion, result: Result) -> dict[str, Any]:
    """The key-frame JSON: ``extract -o``, ``reduce`` and ``report`` write it, ``evaluate`` reads it."""
    params = {k: v for k, v in result.params.items() if k != "adjacent_distances"}
    return {
        "file": motion.source,
        "format": motion.format,
        "frames": motion.n_frames,
        "fps": motion.fps,
        "method": result.method,
        "keyframes": [int(k) for k in result.keyframes],
        "times_s": [float(k) / motion.fps for k in result.keyframes],
        "compression_percent": 100.0 * result.count / motion.n_frames,
        "params": to_jsonable(params),
        "seconds": result.seconds,
    }


def to_jsonable(value: Any) -> Any:
    if isinstance(value, dict):
        return {str(k): to_jsonable(v) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [to_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return to_jsonable(value.tolist())
    if isinstance(value, np.integer):
        return int(value)
    if isinstance(value, np.floating):
        return float(value)
    return value


def write_json(path: Path, doc: Any) -> None:
    atomic_write_text(path, json.dumps(to_jsonable(doc), indent=2) + "\n")
