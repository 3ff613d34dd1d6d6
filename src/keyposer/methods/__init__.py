"""Key-frame methods, all behind one interface (see ``base.py``).

Adding a method is one module that declares its ``Options``, its diagnostics
and ``select(motion, count, options)``, and exports a ``SPEC``; plus one line
in ``METHODS`` below.
"""

from __future__ import annotations

from ..choices import DEFAULT_METHOD, METHOD_NAMES
from . import curve, isodata, kmeans, near_optimal, optimal, uniform
from .base import Diagnostics, MethodSpec, Selection
from .options import MethodOptions, OptionError

#: Every method by name, in the order tables list them.
METHODS: dict[str, MethodSpec] = {
    spec.name: spec
    for spec in (isodata.SPEC, near_optimal.SPEC, uniform.SPEC, curve.SPEC, kmeans.SPEC, optimal.SPEC)
}

assert tuple(METHODS) == METHOD_NAMES, "choices.METHOD_NAMES must list the registered methods"


def method_spec(name: str) -> MethodSpec:
    """The method called ``name``; a ValueError listing the methods otherwise."""
    try:
        return METHODS[name]
    except KeyError:
        raise ValueError(f"unknown method {name!r}; choose from {', '.join(METHODS)}") from None


__all__ = [
    "DEFAULT_METHOD",
    "METHODS",
    "Diagnostics",
    "MethodOptions",
    "MethodSpec",
    "OptionError",
    "Selection",
    "method_spec",
]
