"""keyposer: key poses from dense human motion capture."""

from __future__ import annotations

from importlib.metadata import PackageNotFoundError, version

from .api import BudgetSearch, Comparison, Result, compare, extract
from .errors import MotionFileError
from .io import Reading, load, save_bvh
from .methods import DEFAULT_METHOD, METHODS, OptionError
from .metrics import Evaluator, Metrics, evaluate
from .motion import AnyMotion, MarkerMotion, Motion
from .reconstruct import reconstruct
from .request import Budget, Request, RequestError

try:
    __version__ = version("keyposer")
except PackageNotFoundError:  # running from a source tree without installing
    __version__ = "0.0.0+unknown"

__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "AnyMotion",
    "Budget",
    "BudgetSearch",
    "Comparison",
    "Evaluator",
    "MarkerMotion",
    "Metrics",
    "Motion",
    "MotionFileError",
    "OptionError",
    "Reading",
    "Request",
    "RequestError",
    "Result",
    "__version__",
    "compare",
    "evaluate",
    "extract",
    "load",
    "reconstruct",
    "save_bvh",
]
