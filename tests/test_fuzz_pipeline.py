"""Fuzzing the whole command line: mutated real files through extract, evaluate and info.

Whatever the bytes, a command ends with exit status 0, or 2 and exactly one
line on stderr naming the file; never a traceback, an internal error, a
library warning, or an infinite or NaN figure in what it prints.
"""

from __future__ import annotations

import json
import math
import os
from pathlib import Path

import pytest
from click.testing import CliRunner
from hypothesis import given
from hypothesis import strategies as st

from helpers import head_lines as _head
from keyposer.cli import main
from test_fuzz import FUZZ, mutate, mutation

pytestmark = pytest.mark.fuzz  # make test-corpus runs them (and CI)

CASES = int(os.environ.get("KEYPOSER_FUZZ_CASES", "300"))
PIPELINE = FUZZ.__class__(parent=FUZZ, max_examples=CASES)
METHODS = st.sampled_from(["near-optimal", "isodata", "curve", "kmeans", "uniform", "optimal"])


def _reject_constant(name: str) -> float:
    raise AssertionError(f"non-finite number {name} in the output")


def _finite(value) -> None:
    if isinstance(value, dict):
        for v in value.values():
            _finite(v)
    elif isinstance(value, list):
        for v in value:
            _finite(v)
    elif isinstance(value, float):
        assert math.isfinite(value), value


def cli(*args) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, [str(a) for a in args])
    return r.exit_code, r.stdout, r.stderr


def check(target: Path, method: str, work: Path) -> str:
    """Run the commands on one file; the outcome: "ok" or "error"."""
    keys = work / "keys.json"
    keys.unlink(missing_ok=True)
    code, out, err = cli("extract", target, "--method", method, "--count", "6", "-o", keys, "--json")
    if code == 2:
        lines = err.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith(f"keyposer: error: {target}"), err
        assert not keys.exists()  # nothing half-written
        return "error"
    assert code == 0, (code, err)
    assert "warning" not in err.lower() or err.startswith("note:"), err
    _finite(json.loads(out, parse_constant=_reject_constant))
    code, out, err = cli("evaluate", target, keys, "--json")
    assert code == 0, (code, err)
    _finite(json.loads(out, parse_constant=_reject_constant))
    code, out, err = cli("info", target, "--json")
    assert code == 0, (code, err)
    _finite(json.loads(out, parse_constant=_reject_constant))
    return "ok"


@pytest.mark.timeout(900)
@pytest.mark.parametrize(
    ("rel", "lines"),
    [
        ("peer_tests__OlafHaag_bvh-toolbox/walk01.bvh", 180),
        ("cmu_asfamc__Visdoom_mocapPlayer/09_06-run.amc", 3 + 30 * 30),
        ("hdm05__yz-cnsdqz_dynamic_clustering/HDM_dg_06-03_03_120.c3d", None),
    ],
    ids=["bvh", "amc", "c3d"],
)
def test_fuzz_the_command_line(data, work, rel, lines):
    source = data / rel
    base = source.read_bytes() if lines is None else _head(source, lines)
    target = work / source.name
    if source.suffix == ".amc":
        (work / "09-run.asf").write_bytes((source.parent / "09-run.asf").read_bytes())
    seen = {"ok": 0, "error": 0}

    @PIPELINE
    @given(st.lists(mutation, min_size=1, max_size=3), METHODS)
    def case(ops, method):
        target.write_bytes(mutate(base, ops))
        seen[check(target, method, work)] += 1

    case()
    print(f"{source.suffix} pipeline fuzz: {seen}")
    assert sum(seen.values()) >= CASES and seen["ok"] > 0 and seen["error"] > 0
