"""ASF/AMC malformed inputs, made from a real CMU pair by the test."""

from __future__ import annotations

import pytest

import keyposer
from keyposer.errors import MotionFileError

RUN = "cmu_asfamc__Visdoom_mocapPlayer"


@pytest.fixture
def pair(data, tmp_path):
    asf = tmp_path / "09.asf"
    amc = tmp_path / "09_06.amc"
    asf.write_bytes((data / RUN / "09-run.asf").read_bytes())
    amc.write_bytes((data / RUN / "09_06-run.amc").read_bytes())
    return asf, amc


def test_copy_loads(pair):
    m = keyposer.load(pair[1])
    assert m.n_frames == 141 and m.fps == 120.0
    assert keyposer.load(pair[1], fps=60).fps == 60


@pytest.mark.parametrize(
    ("target", "mutate", "message"),
    [
        ("amc", lambda t: t.replace("lfemur", "lfemurX", 5), "lacks"),
        ("amc", lambda t: t.replace("ltibia ", "ltibia abc ", 1), "values|not a number"),
        ("amc", lambda t: t.replace("\n20\n", "\n20\nrhumerus 1 2 3\n", 1), "twice"),
        ("amc", lambda t: t.replace("rtibia ", "rtibia nan ", 3), "values|not finite"),
        ("amc", lambda t: t.split("\n1\n")[0], "no frames"),
        ("amc", lambda t: t.replace("\n50\n", "\nfifty\n", 1), "frame|bone"),
        ("asf", lambda t: t.replace(":hierarchy", ":hierarchyX"), "no :bonedata or :hierarchy"),
        ("asf", lambda t: t.replace("length 7.", "length x7.", 1), "not a number"),
        ("asf", lambda t: t.replace("lfemur ltibia", "lfemur ltibiaX", 1), "lacks"),
        ("asf", lambda t: t[: t.index(":hierarchy") - 200], "no :bonedata or :hierarchy|without 'end'"),
    ],
)
def test_malformed_pair_gives_one_clear_error(pair, target, mutate, message):
    asf, amc = pair
    path = asf if target == "asf" else amc
    path.write_text(mutate(path.read_text()))
    with pytest.raises(MotionFileError, match=message) as e:
        keyposer.load(amc)
    assert path.name in str(e.value)


def test_missing_frame_in_the_middle_is_an_error_naming_the_line(pair):
    amc = pair[1]
    lines = amc.read_text().split("\n")
    at = lines.index("50")
    del lines[at + 3]
    amc.write_text("\n".join(lines))
    with pytest.raises(MotionFileError, match=r"line \d+: frame lacks"):
        keyposer.load(amc)
