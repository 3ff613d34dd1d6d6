"""keyposer: key poses from dense human motion capture."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from .api import Result, extract
from .errors import MotionFileError
from .io import load, save_bvh
from .methods import METHODS
from .metrics import evaluate, frame_errors
from .motion import Motion
from .reconstruct import reconstruct

try:
    __version__ = version("keyposer")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"

__all__ = [
    "METHODS",
    "Motion",
    "MotionFileError",
    "Result",
    "__version__",
    "evaluate",
    "extract",
    "frame_errors",
    "load",
    "reconstruct",
    "save_bvh",
]
