"""What a user asks for: a method and its options, how many key-frames, and how they play back.

A :class:`Request` is built once (by the library, the CLI, ``batch`` and
``report`` alike) and validated as it is built, so a bad count, an unknown
option or a method that needs a count it was not given fails before any file
is read. It holds only what was asked; what was found is a
:class:`~keyposer.api.Result`.
"""

from __future__ import annotations

import math
import re
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from . import __version__
from .choices import CONTACT_MODES, INTERPOLATIONS, OBJECTIVE_NAMES
from .errors import MotionFileError, RequestError
from .methods import DEFAULT_METHOD, METHODS, MethodOptions, MethodSpec, method_spec
from .motion import AnyMotion

#: Lengths an error budget may be given in, as millimetres per unit.
BUDGET_UNITS_MM = {"mm": 1.0, "cm": 10.0, "m": 1000.0}


#: What a budget can bound: the mean error (the default), the worst point, the worst joint
#: rotation, and the worst foot slide (``contacts.py``).
BUDGET_KINDS = ("mean", "joint", "angle", "slide")
_LENGTH = r"([-+0-9.eE]+|inf|nan)\s*(mm|cm|m|%)?"
_ANGLE = r"([-+0-9.eE]+|inf|nan)\s*(deg)?"


@dataclass(frozen=True)
class Limit:
    """One bound of a budget.

    ``kind``: ``mean`` (mean position error over points and frames), ``joint`` (no error point,
    at any frame, beyond it), ``angle`` (no joint rotation error beyond it, degrees) or ``slide``
    (no foot contact slides further, ``contacts.py``). ``unit``: ``"file"`` (the file's own
    length unit), ``"mm"``, ``"cm"``, ``"m"``, ``"%"`` (of body height) or ``"deg"``.
    """

    kind: str
    value: float
    unit: str

    def in_measured_units(self, motion: AnyMotion) -> float:
        """The bound in what the measurement gives: file units for lengths, degrees for angles."""
        if self.unit in ("deg", "file"):  # already what is measured
            return self.value
        if self.unit == "%":
            height = motion.height()
            if not height > 0:
                raise MotionFileError(
                    motion.source, "an error budget in % of height needs a body height above 0"
                )
            return self.value / 100.0 * height
        if not motion.mm_per_unit:
            raise MotionFileError(
                motion.source,
                f"an error budget in {self.unit} needs the file's length unit, which is unknown (use --unit)",
            )
        return self.value * BUDGET_UNITS_MM[self.unit] / motion.mm_per_unit

    def __str__(self) -> str:
        return f"{self.kind}:{self.value:g}" + ("" if self.unit == "file" else self.unit)


@dataclass(frozen=True)
class Budget:
    """An error budget: the fewest key-frames whose figures are all within their limits."""

    limits: tuple[Limit, ...]

    @classmethod
    def parse(cls, spec: float | str) -> Budget:
        """``5`` (file units), ``"5mm"``, ``"1%"`` (the mean), or kinds: ``"joint:20mm,angle:3deg"``."""
        if isinstance(spec, bool):
            raise RequestError(f"error budget {spec!r} is not a number")
        if isinstance(spec, int | float):
            return cls((_limit("mean", f"{spec!r}", spec),))
        parts = [p.strip() for p in str(spec).split(",")]
        limits: list[Limit] = []
        for part in parts:
            kind, _, text = part.rpartition(":")
            kind = kind.strip().lower() or "mean"
            if kind not in BUDGET_KINDS:
                raise RequestError(
                    f"error budget {part!r}: unknown kind {kind!r} (kinds: {', '.join(BUDGET_KINDS)})"
                )
            if any(limit.kind == kind for limit in limits):
                raise RequestError(f"error budget {spec!r} gives {kind} twice")
            limits.append(_limit(kind, part, text))
        return cls(tuple(limits))

    @property
    def kinds(self) -> tuple[str, ...]:
        return tuple(limit.kind for limit in self.limits)

    def __str__(self) -> str:
        if len(self.limits) == 1 and self.limits[0].kind == "mean":  # today's spelling, unchanged
            return str(self.limits[0]).removeprefix("mean:")
        return ",".join(str(limit) for limit in self.limits)


def _limit(kind: str, part: str, text: Any) -> Limit:
    """One limit from its text (or number)."""
    if isinstance(text, int | float) and not isinstance(text, bool):
        value, unit = float(text), "deg" if kind == "angle" else "file"
    else:
        pattern = _ANGLE if kind == "angle" else _LENGTH
        m = re.fullmatch(r"\s*" + pattern + r"\s*", str(text), re.IGNORECASE)
        try:
            value = float(m.group(1)) if m else math.nan
        except ValueError:
            m, value = None, math.nan
        if m is None:
            allowed = "N deg" if kind == "angle" else "N (file units), N mm, N cm, N m or N%"
            raise RequestError(f"error budget {part!r} is not {allowed}")
        unit = (m.group(2) or ("deg" if kind == "angle" else "file")).lower()
    if not (math.isfinite(value) and value > 0):
        raise RequestError(f"error budget must be a positive finite number, got {part!r}")
    return Limit(kind, value, unit)


def _whole(name: str, value: Any, low: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | float) or not float(value).is_integer():
        raise RequestError(f"{name} must be a whole number, got {value!r}")
    if value < low:
        raise RequestError(f"{name} must be at least {low}, got {value!r}")
    return int(value)


@dataclass(frozen=True)
class Request:
    """A method with validated options, at most one of count, ratio and error budget, and the
    interpolation that plays the keys. Build one with :meth:`create` from loose values."""

    method: str = DEFAULT_METHOD
    count: int | None = None
    ratio: float | None = None
    max_error: Budget | None = None
    interpolation: str = "slerp"
    options: MethodOptions = field(default_factory=MethodOptions)
    keep: tuple[int, ...] = ()  # frames (as read, from 0) that must be keys
    contacts: str = "ignore"  # "keep": keys that keep planted feet planted (methods/contact_keys.py)
    holds: str = "ignore"  # "keep": a key at each end of every still stretch (holds.py)
    objective: str = "mean"  # what the keys minimise (objectives/): every frame's error, or the worst

    def __post_init__(self) -> None:
        spec = method_spec(self.method)
        given = [n for n in ("count", "ratio", "max_error") if getattr(self, n) is not None]
        if len(given) > 1:
            raise RequestError(f"give one of count, ratio or an error budget, not {' and '.join(given)}")
        if not given and not spec.chooses_count:
            raise RequestError(
                f"method {self.method} needs a key count: give a count, a ratio or an error budget"
            )
        if self.count is not None:
            object.__setattr__(self, "count", _whole("count", self.count, 1))
        if self.ratio is not None:
            r = self.ratio
            if isinstance(r, bool) or not isinstance(r, int | float) or not (0 < r <= 1):
                raise RequestError(f"ratio must be a fraction of the frames in (0, 1], got {r!r}")
        if self.interpolation not in INTERPOLATIONS:
            raise RequestError(
                f"unknown interpolation {self.interpolation!r}; choose from {', '.join(INTERPOLATIONS)}"
            )
        if self.contacts not in CONTACT_MODES:
            raise RequestError(f"contacts must be one of {', '.join(CONTACT_MODES)}, got {self.contacts!r}")
        if self.objective not in OBJECTIVE_NAMES:
            raise RequestError(
                f"objective must be one of {', '.join(OBJECTIVE_NAMES)}, got {self.objective!r}"
            )
        if self.objective != "mean" and self.objective not in spec.objectives:
            takes = [m.name for m in METHODS.values() if self.objective in m.objectives]
            raise RequestError(
                f"method {self.method} follows its own rule and minimises no objective; "
                f"--objective {self.objective} needs {' or '.join(takes)}"
            )
        if self.holds not in CONTACT_MODES:
            raise RequestError(f"holds must be one of {', '.join(CONTACT_MODES)}, got {self.holds!r}")
        keep = []
        for f in self.keep:
            if isinstance(f, bool) or not isinstance(f, int | np.integer) or f < 0:
                raise RequestError(f"--keep takes frame numbers (whole numbers >= 0), got {f!r}")
            keep.append(int(f))
        object.__setattr__(self, "keep", tuple(sorted(set(keep))))
        if type(self.options) is MethodOptions:  # the default: the method's own defaults
            object.__setattr__(self, "options", spec.options())
        elif not isinstance(self.options, spec.options):
            raise RequestError(
                f"options of {type(self.options).__name__} do not belong to method {self.method}"
            )

    @classmethod
    def create(
        cls,
        method: str | None = None,
        *,
        count: int | None = None,
        ratio: float | None = None,
        max_error: float | str | Budget | None = None,
        interpolation: str = "slerp",
        options: Mapping[str, Any] | None = None,
        keep: Iterable[int] = (),
        contacts: str = "ignore",
        holds: str = "ignore",
        objective: str = "mean",
    ) -> Request:
        """A request from loose values: option values may be text (``--set``), the budget a string."""
        try:
            spec = method_spec(method or DEFAULT_METHOD)
        except ValueError as e:
            raise RequestError(str(e)) from None
        budget = max_error if isinstance(max_error, Budget) or max_error is None else Budget.parse(max_error)
        try:
            opts = spec.parse_options(dict(options or {}))
        except ValueError as e:
            raise RequestError(str(e)) from None
        return cls(
            spec.name, count, ratio, budget, interpolation, opts, tuple(keep), contacts, holds, objective
        )

    @property
    def spec(self) -> MethodSpec:
        return method_spec(self.method)

    def with_method(self, method: str) -> Request:
        """The same count, ratio or budget for another method, with that method's default options."""
        spec = method_spec(method)
        return replace(self, method=method, options=spec.options())

    def key_count(self, n_frames: int) -> tuple[int | None, str | None]:
        """The key count this asks of a motion of ``n_frames`` frames, and a note when it was clamped
        to ``[min(2, N), N]`` (``None`` when the method chooses, or a budget decides)."""
        if self.ratio is not None:
            wanted = max(1, round(self.ratio * n_frames))
        elif self.count is not None:
            wanted = self.count
        else:
            return None, None
        k = int(min(n_frames, max(wanted, min(2, n_frames))))
        note = None
        if k > wanted:
            note = f"asked for {wanted} key-frame{'s' if wanted != 1 else ''}; {k} is the fewest (the first and last frame)"
        elif k < wanted:
            note = f"asked for {wanted} key-frames; the motion has only {n_frames} frames, so every frame is a key"
        return k, note

    def to_dict(self) -> dict[str, Any]:
        """What was asked, as JSON: key files carry it, ``batch --resume`` compares it."""
        return {
            "method": self.method,
            "count": self.count,
            "ratio": self.ratio,
            "max_error": None if self.max_error is None else str(self.max_error),
            "interpolation": self.interpolation,
            "objective": self.objective,
            "keep": list(self.keep),
            "contacts": self.contacts,
            "holds": self.holds,
            "options": dict(self.options.to_dict()),
            "keyposer_version": __version__,
        }
