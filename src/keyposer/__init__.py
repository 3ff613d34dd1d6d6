"""keyposer: key poses from dense human motion capture."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from .errors import MotionFileError
from .io import load, save_bvh
from .motion import Motion

try:
    __version__ = version("keyposer")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"

__all__ = ["Motion", "MotionFileError", "__version__", "load", "save_bvh"]
