"""Method options, declared once.

Each method's options are a frozen dataclass deriving from
:class:`MethodOptions`, every field made with :func:`option`: its default,
one line of help, and the :class:`Rule` a value must follow. From that one
declaration come validation (unknown names and bad values fail before any
work, naming the option and what it allows), conversion of the text of
``--set NAME=VALUE``, and ``keyposer extract --method NAME --help-options``.
"""

from __future__ import annotations

import dataclasses
import json
import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any, ClassVar, Self


@dataclass(frozen=True)
class Rule:
    """What a value must be: ``describe`` says it in words, ``convert`` turns a raw value
    (a Python value, or the text given on the command line) into a valid one or raises ValueError."""

    describe: str
    convert: Callable[[Any], Any]


def _text_to_json(value: Any) -> Any:
    if isinstance(value, str):
        try:
            return json.loads(value)
        except json.JSONDecodeError:
            return value
    return value


def integer(low: int | None = None, high: int | None = None) -> Rule:
    bounds = _bounds_text(low, high)

    def convert(value: Any) -> int:
        value = _text_to_json(value)
        if isinstance(value, bool) or not isinstance(value, int | float) or not float(value).is_integer():
            raise ValueError
        value = int(value)
        if (low is not None and value < low) or (high is not None and value > high):
            raise ValueError
        return value

    return Rule(f"a whole number{bounds}", convert)


def number(low: float | None = None, high: float | None = None, *, low_open: bool = False) -> Rule:
    bounds = _bounds_text(low, high, low_open)

    def convert(value: Any) -> float:
        value = _text_to_json(value)
        if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
            raise ValueError
        value = float(value)
        if low is not None and (value < low or (low_open and value == low)):
            raise ValueError
        if high is not None and value > high:
            raise ValueError
        return value

    return Rule(f"a finite number{bounds}", convert)


def choice(*allowed: str) -> Rule:
    def convert(value: Any) -> str:
        if value not in allowed:
            raise ValueError
        return str(value)

    return Rule("one of " + ", ".join(allowed), convert)


def boolean() -> Rule:
    words = {"true": True, "false": False, "1": True, "0": False, "yes": True, "no": False}

    def convert(value: Any) -> bool:
        if isinstance(value, bool):
            return value
        if isinstance(value, str) and value.lower() in words:
            return words[value.lower()]
        raise ValueError

    return Rule("true or false", convert)


def derived(rule: Rule, how: str) -> Rule:
    """``rule``, or ``None`` (``auto`` on the command line): the method derives the value (``how``)."""

    def convert(value: Any) -> Any:
        if value is None or (isinstance(value, str) and value.lower() in ("auto", "none")):
            return None
        return rule.convert(value)

    return Rule(f"{rule.describe}, or auto ({how})", convert)


def either(*rules: Rule) -> Rule:
    def convert(value: Any) -> Any:
        for rule in rules:
            try:
                return rule.convert(value)
            except ValueError:
                continue
        raise ValueError

    return Rule(" or ".join(r.describe for r in rules), convert)


def _bounds_text(low: float | None, high: float | None, low_open: bool = False) -> str:
    if low is not None and high is not None:
        return f" from {low:g} to {high:g}" + (f" (not {low:g})" if low_open else "")
    if low is not None:
        return f" {'>' if low_open else '>='} {low:g}"
    if high is not None:
        return f" <= {high:g}"
    return ""


def option(default: Any, help: str, rule: Rule) -> Any:
    """A method option: a dataclass field with its help and rule."""
    if isinstance(default, dict | list):
        raise TypeError("option defaults must be immutable")
    return dataclasses.field(default=default, metadata={"help": help, "rule": rule})


class OptionError(ValueError):
    """An unknown method option or a value its rule does not allow."""


@dataclass(frozen=True)
class MethodOptions:
    """The base of every method's options (a method with none uses it as it is)."""

    method: ClassVar[str] = ""

    @classmethod
    def fields(cls) -> tuple[dataclasses.Field, ...]:
        return dataclasses.fields(cls)

    @classmethod
    def from_mapping(cls, values: Mapping[str, Any] | None = None) -> Self:
        """Validated options from names and raw values (``-`` in a name reads as ``_``)."""
        known = {f.name: f for f in cls.fields()}
        parsed: dict[str, Any] = {}
        for raw_name, raw in (values or {}).items():
            name = str(raw_name).replace("-", "_")
            if name not in known:
                allowed = ", ".join(known) if known else "none"
                raise OptionError(f"{cls.method} has no option {raw_name!r} (its options: {allowed})")
            rule: Rule = known[name].metadata["rule"]
            try:
                parsed[name] = rule.convert(raw)
            except (ValueError, TypeError):
                raise OptionError(
                    f"{cls.method} option {name} must be {rule.describe}, got {raw!r}"
                ) from None
        return cls(**parsed)

    def to_dict(self) -> dict[str, Any]:
        """The options as plain JSON values."""
        out = {}
        for f in self.fields():
            value = getattr(self, f.name)
            out[f.name] = dict(value) if isinstance(value, Mapping) else value
        return out

    @classmethod
    def help_lines(cls) -> list[str]:
        """One entry per option: name, default, what it allows and what it does."""
        lines = []
        for f in cls.fields():
            rule: Rule = f.metadata["rule"]
            default = "auto" if f.default is None else json.dumps(f.default)
            lines.append(f"{f.name} (default {default}): {f.metadata['help']}; {rule.describe}")
        return lines
