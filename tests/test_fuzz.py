"""Fuzzing the readers: every input ends in a Motion or a MotionFileError.

Mutations of real files (truncation at random points, flipped bytes, deleted
lines, swapped number fields) and random text, 1,000+ cases per reader (BVH,
ASF/AMC and C3D). Any
other exception, or a hang (pytest-timeout), fails the test.
"""

from __future__ import annotations

import re
import warnings
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import keyposer
from helpers import head_lines as _head
from keyposer.errors import MotionFileError

pytestmark = pytest.mark.fuzz  # make test-corpus runs them (and CI)

CASES = 1000
FUZZ = settings(
    max_examples=CASES,
    deadline=None,
    derandomize=True,
    database=None,
    suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large],
)
_NUMBER = re.compile(rb"-?\d+\.?\d*(?:e[-+]?\d+)?")

mutation = st.one_of(
    st.tuples(st.just("truncate"), st.floats(0, 1)),
    st.tuples(st.just("flip"), st.floats(0, 1), st.integers(1, 255)),
    st.tuples(st.just("delete_line"), st.floats(0, 1)),
    st.tuples(st.just("swap_numbers"), st.floats(0, 1), st.floats(0, 1)),
    st.tuples(
        st.just("insert"),
        st.floats(0, 1),
        st.sampled_from([b"{", b"}", b"nan", b"1e999", b"\n", b"x", b"-", b"\t", b"MOTION\n"]),
    ),
)


def mutate(data: bytes, ops: list[tuple]) -> bytes:
    for op in ops:
        if not data:
            break
        at = int(op[1] * (len(data) - 1))
        if op[0] == "truncate":
            data = data[:at]
        elif op[0] == "flip":
            data = data[:at] + bytes([data[at] ^ op[2]]) + data[at + 1 :]
        elif op[0] == "delete_line":
            start = data.rfind(b"\n", 0, at) + 1
            end = data.find(b"\n", at)
            data = data[:start] + (data[end + 1 :] if end >= 0 else b"")
        elif op[0] == "swap_numbers":
            spans = [m.span() for m in _NUMBER.finditer(data)]
            if len(spans) >= 2:
                a, b = sorted((int(op[1] * (len(spans) - 1)), int(op[2] * (len(spans) - 1))))
                if a != b:
                    (s1, e1), (s2, e2) = spans[a], spans[b]
                    data = data[:s1] + data[s2:e2] + data[e1:s2] + data[s1:e1] + data[e2:]
        elif op[0] == "insert":
            data = data[:at] + op[2] + data[at:]
    return data


def outcome(path: Path, **kw) -> str:
    try:
        m = keyposer.load(path, **kw)
    except MotionFileError as e:
        assert str(e), "empty error message"
        return "error"
    assert m.n_frames >= 1
    if isinstance(m, keyposer.MarkerMotion):
        assert np.isfinite(m.positions).all()
        return "motion"
    assert np.isfinite(m.rotations).all() and np.isfinite(m.root_translation).all()
    m.fk(end_sites=True)
    return "motion"


@pytest.mark.timeout(600)
def test_fuzz_bvh_reader(data, work):
    base = _head(data / "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh", 180)
    seen = {"motion": 0, "error": 0}
    target = work / "fuzz.bvh"

    @FUZZ
    @given(
        st.lists(mutation, min_size=1, max_size=4)
        | st.builds(lambda b: [("replace", b)], st.binary(max_size=300))
    )
    def case(ops):
        data_ = ops[0][1] if ops[0][0] == "replace" else mutate(base, ops)
        target.write_bytes(data_)
        seen[outcome(target)] += 1

    case()
    print(f"BVH fuzz: {sum(seen.values())} cases: {seen}")
    assert sum(seen.values()) >= CASES
    assert seen["motion"] > 0 and seen["error"] > 0


@pytest.mark.timeout(600)
def test_fuzz_asfamc_reader(data, work):
    folder = data / "cmu_asfamc__Visdoom_mocapPlayer"
    amc_base = _head(folder / "09_06-run.amc", 3 + 30 * 30)
    asf_base = (folder / "09-run.asf").read_bytes()
    seen = {"motion": 0, "error": 0}
    amc, asf = work / "09_06.amc", work / "09.asf"

    @FUZZ
    @given(st.booleans(), st.lists(mutation, min_size=1, max_size=4))
    def case(on_asf, ops):
        amc.write_bytes(amc_base if on_asf else mutate(amc_base, ops))
        asf.write_bytes(mutate(asf_base, ops) if on_asf else asf_base)
        seen[outcome(amc, asf=asf)] += 1

    case()
    print(f"ASF/AMC fuzz: {sum(seen.values())} cases: {seen}")
    assert sum(seen.values()) >= CASES
    assert seen["motion"] > 0 and seen["error"] > 0


@pytest.mark.timeout(600)
def test_fuzz_c3d_reader(data, work):
    base = (data / "hdm05__yz-cnsdqz_dynamic_clustering/HDM_dg_06-03_03_120.c3d").read_bytes()
    seen = {"motion": 0, "error": 0}
    target = work / "fuzz.c3d"
    # binary: flips near the header and parameter section matter most, so bias them there
    header_flip = st.tuples(st.just("flip"), st.floats(0, 0.05), st.integers(1, 255))

    @FUZZ
    @given(st.lists(mutation | header_flip, min_size=1, max_size=4))
    def case(ops):
        target.write_bytes(mutate(base, ops))
        seen[outcome(target)] += 1

    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the c3d package warns about odd parameters
        case()
    print(f"C3D fuzz: {sum(seen.values())} cases: {seen}")
    assert sum(seen.values()) >= CASES
    assert seen["motion"] > 0 and seen["error"] > 0
