"""The runs the golden key-frame test pins (``tests/test_golden.py``, ``make golden``)."""

from __future__ import annotations

from pathlib import Path

import keyposer
from corpus import motion_files

GOLDEN_PATH = Path(__file__).resolve().parent / "golden" / "keyframes.json"
RATIOS = (0.02, 0.05)
OWN_COUNT = ("isodata", "near-optimal")  # the methods that choose their own count
WORST = ("near-optimal", "optimal")  # the methods that minimise ``objective="worst"``


def runs() -> list[tuple[str, str, float | None, str]]:
    """(label, method, ratio, objective) of every pinned run on one file; ratio None: the method's
    own count."""
    out = [(f"{name}@own", name, None, "mean") for name in OWN_COUNT]
    out += [(f"{name}@{ratio:g}", name, ratio, "mean") for name in keyposer.METHODS for ratio in RATIOS]
    out += [(f"{name}:worst@{ratio:g}", name, ratio, "worst") for name in WORST for ratio in RATIOS]
    return out


def golden_keys() -> dict[str, dict[str, str]]:
    """``{file: {run label: "k0 k1 ..."}}`` over the whole shared corpus."""
    out: dict[str, dict[str, str]] = {}
    for f in motion_files():
        motion = keyposer.load(f.path, asf=f.asf)
        out[f.relative] = {
            label: " ".join(
                str(int(k))
                for k in keyposer.extract(motion, name, ratio=ratio, objective=objective).keyframes
            )
            for label, name, ratio, objective in runs()
        }
    return out
