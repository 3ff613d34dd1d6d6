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


RUN = "cmu_asfamc__Visdoom_mocapPlayer/09_06-run.amc"


def test_extract_json_and_evaluate_round_trip(data, tmp_path):
    keys = tmp_path / "keys.json"
    r = run("extract", data / RUN, "--method", "curve", "--count", "9", "--json", "-o", keys)
    assert r.exit_code == 0, r.output
    doc = json.loads(keys.read_text())
    for key in (
        "file",
        "format",
        "frames",
        "fps",
        "method",
        "keyframes",
        "compression_percent",
        "request",
        "diagnostics",
        "seconds",
    ):
        assert key in doc
    assert len(doc["keyframes"]) == 9 and doc["method"] == "curve" and doc["frames"] == 141
    r = run("evaluate", data / RUN, keys, "--json")
    assert r.exit_code == 0, r.output
    ev = json.loads(r.output)
    m = keyposer.load(data / RUN)
    assert ev == keyposer.evaluate(m, doc["keyframes"]).to_dict()
    for key in (
        "mean_position_error", "max_frame_position_error", "rms_position_error",
        "mean_position_error_mm", "mean_position_error_percent_height",
        "mean_angle_error_deg", "key_count", "compression_percent",
    ):  # fmt: skip
        assert key in ev


def test_extract_defaults_to_near_optimal_and_explains(data):
    r = run("extract", data / RUN, "--explain")
    assert r.exit_code == 0, r.output
    assert r.output.startswith("near-optimal:") and "objective" in r.output
    r = run("extract", data / RUN, "--method", "isodata", "--explain")
    assert r.exit_code == 0, r.output
    assert r.output.startswith("isodata:") and "step 1" in r.output and "DT =" in r.output


def test_extract_budget_and_method_settings(data):
    r = run("extract", data / RUN, "--method", "optimal", "--max-error", "2%", "--json")
    assert r.exit_code == 0, r.output
    doc = json.loads(r.output)
    assert doc["budget_search"]["tried"] and doc["request"]["max_error"] == "2%"
    args = ["--method", "isodata", "--set", "spread=axis", "--set", "reset=members", "--json"]
    r = run("extract", data / RUN, *args)
    assert r.exit_code == 0 and json.loads(r.output)["request"]["options"]["spread"] == "axis"
    bad = run("extract", data / RUN, "--method", "isodata", "--set", "spread=sideways")
    assert bad.exit_code == 2 and "spread must be one of" in bad.output


def test_compare_runs_every_method(data):
    r = run("compare", data / RUN, "--ratio", "0.05", "--json")
    assert r.exit_code == 0, r.output
    rows = json.loads(r.output)
    assert [row["method"] for row in rows] == list(keyposer.METHODS)
    assert all(row["metrics"]["key_count"] == 7 for row in rows)
    text = run("compare", data / RUN, "--count", "7")
    assert text.exit_code == 0 and "optimal" in text.output and "mm" in text.output


def test_evaluate_rejects_bad_key_files(data, tmp_path):
    bad = tmp_path / "bad.json"
    for content in ("{not json", '{"keyframes": [0, 500]}', '{"keyframes": [5, 2]}', '{"keyframes": "x"}'):
        bad.write_text(content)
        r = run("evaluate", data / RUN, bad)
        assert r.exit_code == 2, content
        assert str(bad) in r.output


def test_bench_command_writes_markdown(data, tmp_path):
    folder = tmp_path / "corpus"
    folder.mkdir()
    (folder / "walk01.bvh").write_bytes((data / WALK).read_bytes())
    out = tmp_path / "b.md"
    r = run("bench", folder, "-o", out, "--csv", tmp_path / "b.csv", "--ratios", "0.05,0.1")
    assert r.exit_code == 0, r.output
    text = out.read_text()
    assert "| 5% | optimal |" in text and "walk01.bvh" in text
    assert len((tmp_path / "b.csv").read_text().splitlines()) == 1 + 2 * len(keyposer.METHODS)


def test_docs_usage_describes_every_command_and_flag_of_the_help():
    """docs/usage.md is the full reference: every command and every flag ``--help`` shows is in it."""
    from pathlib import Path

    import click

    from keyposer.cli import main

    usage = (Path(__file__).resolve().parent.parent / "docs" / "usage.md").read_text(encoding="utf-8")
    missing = []
    for name, command in main.commands.items():
        if f"keyposer {name}" not in usage:
            missing.append(f"keyposer {name}")
        for param in command.params:
            if isinstance(param, click.Option) and not param.hidden:
                flag = max(param.opts, key=len)
                if flag not in ("--help",) and flag not in usage:
                    missing.append(f"keyposer {name} {flag}")
    assert not missing, f"docs/usage.md does not describe: {', '.join(missing)}"
