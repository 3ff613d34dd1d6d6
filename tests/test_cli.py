import json
import subprocess
import sys

import numpy as np
from click.testing import CliRunner

import keyposer
from keyposer.cli import main

WALK = "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


def test_info_json_has_the_documented_keys(data):
    r = run("info", data / WALK, "--json")
    assert r.exit_code == 0, r.output
    facts = json.loads(r.output)
    for key in (
        "format",
        "frames",
        "fps",
        "duration_s",
        "joints",
        "joint_names",
        "height",
        "unit",
        "warnings",
    ):
        assert key in facts
    assert facts["frames"] == 101 and facts["joints"] == 19 and facts["format"] == "bvh"


def test_info_text_and_asf_option(data):
    amc = data / "cmu_asfamc__Visdoom_mocapPlayer/49_08_cartwheel.amc"
    r = run("info", amc, "--asf", data / "cmu_asfamc__SheffieldML_GPmat/49.asf")
    assert r.exit_code == 0 and "575 at 120 fps" in r.output and "mm" in r.output


def test_export_positions_csv(data, tmp_path):
    out = tmp_path / "pos.csv"
    r = run("export", data / WALK, "--positions", out)
    assert r.exit_code == 0, r.output
    lines = out.read_text().splitlines()
    assert lines[0].startswith("frame,Hips_x,Hips_y,Hips_z,RightUpLeg_x")
    table = np.loadtxt(out, delimiter=",", skiprows=1)
    m = keyposer.load(data / WALK)
    assert table.shape == (101, 1 + 19 * 3)
    assert np.allclose(table[:, 1:].reshape(101, 19, 3), m.fk(), atol=1e-5)


def test_bad_input_is_one_line_exit_2_no_traceback(tmp_path):
    bad = tmp_path / "bad.bvh"
    bad.write_text("HIERARCHY\nROOT a\n{\nOFFSET 0 0\n")
    proc = subprocess.run(
        [sys.executable, "-m", "keyposer.cli", "info", str(bad)], capture_output=True, text=True
    )
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().count("\n") == 0
    assert str(bad) in proc.stderr and "line 4" in proc.stderr


def test_missing_file_and_unknown_format(tmp_path):
    assert run("info", tmp_path / "nope.bvh").exit_code == 2
    other = tmp_path / "x.fbx"
    other.write_text("x")
    assert run("info", other).exit_code == 2


def test_version():
    r = run("--version")
    assert r.exit_code == 0 and keyposer.__version__ in r.output
