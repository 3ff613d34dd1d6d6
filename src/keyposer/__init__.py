"""keyposer: key poses from dense human motion capture.

The names below load on first use (PEP 562), so that ``import keyposer`` and the command line
start without the numerical stack until a name needs it.
"""

from __future__ import annotations

import importlib
from typing import TYPE_CHECKING, Any

__version__ = "0.1.0"  # the one place it is stated (pyproject.toml reads it from here)

# every public name, and the module it lives in
_HOMES = {
    "BudgetSearch": "api", "Comparison": "api", "Result": "api", "compare": "api", "extract": "api",
    "DEFAULT_METHOD": "choices",
    "MotionFileError": "errors", "RequestError": "errors",
    "Reading": "io", "load": "io", "save_bvh": "io",
    "METHODS": "methods", "OptionError": "methods",
    "Evaluator": "metrics", "Metrics": "metrics", "evaluate": "metrics",
    "AnyMotion": "motion", "MarkerMotion": "motion", "Motion": "motion",
    "reconstruct": "playback",
    "Budget": "request", "Request": "request",
}  # fmt: skip

if TYPE_CHECKING:
    from .api import BudgetSearch, Comparison, Result, compare, extract
    from .choices import DEFAULT_METHOD
    from .errors import MotionFileError, RequestError
    from .io import Reading, load, save_bvh
    from .methods import METHODS, OptionError
    from .metrics import Evaluator, Metrics, evaluate
    from .motion import AnyMotion, MarkerMotion, Motion
    from .playback import reconstruct
    from .request import Budget, Request


def __getattr__(name: str) -> Any:
    if name not in _HOMES:
        raise AttributeError(f"module 'keyposer' has no attribute {name!r}")
    value = getattr(importlib.import_module(f".{_HOMES[name]}", __name__), name)
    globals()[name] = value  # loaded once
    return value


def __dir__() -> list[str]:
    return sorted([*globals(), *_HOMES])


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
