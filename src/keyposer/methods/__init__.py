"""Key-frame methods, all behind one interface (see ``base.py``).

Adding a method is one module with a ``select(motion, count, **options)``
function plus one line in ``METHODS``. A module may also offer
``explain(params) -> str`` for ``keyposer extract --explain``.
"""

from __future__ import annotations

import sys
from typing import Any

from . import curve, isodata, kmeans, near_optimal, optimal, uniform
from .base import Method, Selection

METHODS: dict[str, Method] = {
    "isodata": isodata.select,
    "uniform": uniform.select,
    "curve": curve.select,
    "kmeans": kmeans.select,
    "optimal": optimal.select,
    "near-optimal": near_optimal.select,
}


def explain(name: str, params: dict[str, Any]) -> str:
    """A short readable trace of how method ``name`` chose its key-frames."""
    module = sys.modules[METHODS[name].__module__]
    if hasattr(module, "explain"):
        return module.explain(params)
    lines = [f"{name}:"]
    for key, value in params.items():
        if key == "budget_search":
            for step in value:
                lines.append(f"  tried {step['count']} keys: mean error {step['mean_position_error']:.4g}")
        else:
            lines.append(f"  {key}: {value}")
    return "\n".join(lines)


__all__ = ["METHODS", "Method", "Selection", "explain"]
