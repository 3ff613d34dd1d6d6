"""The command line as a careful user meets it: one line on stderr and exit 2 for every mistake,
checked before any work; outputs that cannot or must not be written are refused, nothing half-written."""

from __future__ import annotations

import json
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import pytest

WALK = "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh"


def keyposer(*args, cwd=None, stdin=None) -> subprocess.CompletedProcess:
    return subprocess.run(
        [sys.executable, "-m", "keyposer.cli", *map(str, args)],
        capture_output=True,
        text=True,
        cwd=cwd,
        stdin=stdin,
        timeout=120,
    )


def one_line_error(r: subprocess.CompletedProcess, *words: str) -> str:
    assert r.returncode == 2, (r.returncode, r.stdout, r.stderr)
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("keyposer: error: "), r.stderr
    assert "Traceback" not in r.stderr
    for w in words:
        assert w in lines[0], (w, lines[0])
    return lines[0]


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (
            ["--set", "seeed=3", "--method", "kmeans", "--count", "5"],
            ["kmeans has no option 'seeed'", "seed"],
        ),
        (["--set", "tolerance=abc"], ["tolerance must be a finite number", "'abc'"]),
        (["--method", "isodata", "--set", "on_frames=0"], ["on_frames must be a whole number >= 1"]),
        (["--method", "optimal", "--count", "5", "--set", "max_gap=0"], ["max_gap"]),
        (["--method", "uniform"], ["needs a key count"]),
        (["--method", "nope"], ["unknown method 'nope'"]),
        (["--count", "abc"], ["'abc' is not a valid integer"]),
        (["--count", "3", "--ratio", "0.1"], ["not count and ratio"]),
        (["--max-error", "5cm"], ["unknown (use --unit)"]),
        (["--max-error", "5 parsecs"], ["is not N"]),
        (["--set", "novalue"], ["is not NAME=VALUE"]),
        (["--frobnicate"], ["No such option '--frobnicate'"]),
    ],
)
def test_extract_mistakes_are_one_line_exit_2(data, args, words):
    one_line_error(keyposer("extract", data / WALK, *args), *words)


def test_unknown_command_and_missing_argument_are_one_line(data):
    one_line_error(keyposer("frobnicate"), "No such command")
    one_line_error(keyposer("extract"), "Missing argument")


def test_methods_lists_every_method_and_every_declared_option():
    from keyposer.methods import METHODS

    r = keyposer("methods")
    assert r.returncode == 0 and all(name in r.stdout for name in METHODS)
    assert "near-optimal (the default)" in r.stdout
    for name, spec in METHODS.items():
        r = keyposer("methods", name)
        assert r.returncode == 0, r.stderr
        for f in spec.options.fields():
            assert f"  {f.name} (default" in r.stdout
    one_line_error(keyposer("methods", "nope"), "unknown method")


def test_info_on_a_folder_and_unknown_formats_say_what_is_wrong(tmp_path):
    one_line_error(keyposer("info", tmp_path), "is a folder")
    odd = tmp_path / "x.mb"
    odd.write_text("x")
    one_line_error(
        keyposer("info", odd), ".bvh, .amc (with .asf), .c3d, and .fbx, .glb, .gltf through Blender"
    )


def test_dash_means_stdout_for_one_document(data, tmp_path):
    r = keyposer("extract", data / WALK, "--count", "5", "-o", "-", cwd=tmp_path)
    assert r.returncode == 0, r.stderr
    assert json.loads(r.stdout)["keyframes"] and not (tmp_path / "-").exists()
    r = keyposer("export", data / WALK, "--positions", "-", cwd=tmp_path)
    assert r.returncode == 0 and r.stdout.startswith("frame,") and not (tmp_path / "-").exists()
    one_line_error(keyposer("reduce", data / WALK, "--count", "5", "-o", "-", cwd=tmp_path), "not -")


@pytest.mark.parametrize(
    "make_target",
    ["missing_parent", "readonly_proc", "directory", "fifo", "device", "parent_is_a_file"],
)
def test_unwritable_or_irregular_outputs_are_refused_before_any_work(data, tmp_path, make_target):
    target = {
        "missing_parent": tmp_path / "no" / "such" / "keys.json",
        "readonly_proc": Path("/proc/self/keys.json"),
        "directory": tmp_path,
        "fifo": tmp_path / "fifo",
        "device": Path("/dev/full"),
        "parent_is_a_file": tmp_path / "file.txt" / "keys.json",
    }[make_target]
    if make_target == "fifo":
        os.mkfifo(target)
    if make_target == "parent_is_a_file":
        target.parent.write_text("x")
    before = sorted(p.name for p in tmp_path.iterdir())
    for cmd in (
        ["extract", data / WALK, "--count", "5", "-o", target],
        ["export", data / WALK, "--positions", target],
        ["reduce", data / WALK, "--count", "5", "-o", tmp_path / "ok.bvh", "--reconstructed", target],
    ):
        one_line_error(keyposer(*cmd))
    assert sorted(p.name for p in tmp_path.iterdir()) == before  # nothing written, nothing half-written
    if make_target == "fifo":
        assert stat.S_ISFIFO(os.stat(target).st_mode)
    if make_target == "device":
        assert stat.S_ISCHR(os.stat(target).st_mode)


def test_a_symlink_output_is_written_through_to_its_target(data, tmp_path):
    real = tmp_path / "real.json"
    real.write_text("old")
    link = tmp_path / "link.json"
    link.symlink_to(real)
    r = keyposer("extract", data / WALK, "--count", "5", "-o", link)
    assert r.returncode == 0, r.stderr
    assert link.is_symlink() and json.loads(real.read_text())["keyframes"]


def test_inputs_are_never_overwritten(data, tmp_path):
    src = tmp_path / "walk.bvh"
    src.write_bytes((data / WALK).read_bytes())
    link = tmp_path / "alias.json"
    link.symlink_to(src)
    one_line_error(keyposer("extract", src, "--count", "5", "-o", src), "input")
    one_line_error(keyposer("extract", src, "--count", "5", "-o", link), "input")
    assert src.read_bytes() == (data / WALK).read_bytes()


def test_batch_checks_its_arguments_before_starting(data, tmp_path):
    out = tmp_path / "out"
    one_line_error(keyposer("batch", data / WALK, "-o", out, "--method", "uniform"), "needs a key count")
    one_line_error(keyposer("batch", data / WALK, "-o", out, "--set", "colour=red"), "has no option 'colour'")
    one_line_error(
        keyposer("batch", data / WALK, "-o", out, "--dask", "local", "--timeout", "3"), "--timeout"
    )
    assert not out.exists()


def test_batch_takes_the_reading_options(data, tmp_path):
    """An AMC whose skeleton lives elsewhere: --asf makes it readable in a batch too."""
    amc = data / "cmu_asfamc__Visdoom_mocapPlayer/49_08_cartwheel.amc"
    asf = data / "cmu_asfamc__SheffieldML_GPmat/49.asf"
    r = keyposer("batch", amc, "-o", tmp_path / "a", "--count", "10")
    assert r.returncode == 1  # no skeleton beside it: a failed row
    r = keyposer("batch", amc, "-o", tmp_path / "b", "--count", "10", "--asf", asf, "--fps", "60")
    assert r.returncode == 0, r.stderr
    doc = json.loads((tmp_path / "b" / (amc.name + ".keys.json")).read_text())
    assert doc["fps"] == 60 and doc["skeleton"] == str(asf)


def test_files_with_a_byte_order_mark_load(data, tmp_path):
    for rel in (
        WALK,
        "cmu_asfamc__Visdoom_mocapPlayer/07_01-walk.amc",
        "cmu_asfamc__Visdoom_mocapPlayer/07-walk.asf",
    ):
        (tmp_path / Path(rel).name).write_bytes(b"\xef\xbb\xbf" + (data / rel).read_bytes())
    for name in ("walk01.bvh", "07_01-walk.amc"):
        r = keyposer("info", tmp_path / name)
        assert r.returncode == 0, r.stderr


def test_evaluate_refuses_keys_made_for_another_motion(data, tmp_path):
    keys = tmp_path / "keys.json"
    assert keyposer("extract", data / WALK, "--count", "5", "-o", keys).returncode == 0
    other = data / "cmu_bvh__SheffieldML_GPmat/10_01.bvh"
    one_line_error(keyposer("evaluate", other, keys), "made for", "101 frames")
    renamed = tmp_path / "renamed.bvh"
    renamed.write_bytes((data / WALK).read_bytes())
    r = keyposer("evaluate", renamed, keys)
    assert r.returncode == 0 and "note:" in r.stderr and "was made for" in r.stderr


@pytest.mark.parametrize(
    ("edit", "words"),
    [
        (lambda t: re.sub(r"Frame Time:.*", "Frame Time: 1e-320", t), ["line 119", "frames per second"]),
        (lambda t: t.replace("OFFSET 0 103.511 0", "OFFSET 0 1e200 0", 1), ["OFFSET of Hips", "1e+200"]),
    ],
)
def test_absurd_numbers_are_refused_naming_where(data, tmp_path, edit, words):
    text = (data / WALK).read_text()
    bad = tmp_path / "bad.bvh"
    bad.write_text(edit(text))
    assert bad.read_text() != text
    one_line_error(keyposer("info", bad), *words)


@pytest.mark.parametrize("fps", ["inf", "1e309", "1e-300", "nan", "0"])
def test_absurd_frame_rates_are_refused(data, fps):
    one_line_error(keyposer("extract", data / WALK, "--fps", fps), "frame rate")


def test_a_count_of_one_is_clamped_with_a_note(data):
    r = keyposer("extract", data / WALK, "--count", "1")
    assert r.returncode == 0 and "note: asked for 1 key-frame; 2 is the fewest" in r.stderr


def test_an_error_stays_one_line_whatever_the_file_names_hold():
    from keyposer.errors import MotionFileError

    e = MotionFileError("odd\nname.c3d", "marker L.S\nr is beyond the limit", frame=2)
    assert "\n" not in str(e) and str(e) == "odd\\nname.c3d, frame 2: marker L.S\\nr is beyond the limit"


def test_frames_works_on_a_range_and_reports_the_file_s_own_numbers(data, tmp_path):
    rel = data / "cmu_bvh__yuki-koyama_bvh11/131_01.bvh"
    r = keyposer("extract", rel, "--frames", "100:400", "--count", "6", "-o", "-")
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["frames"] == 300 and doc["first_frame"] == 100
    assert doc["file_frame_numbers"] == [k + 100 for k in doc["keyframes"]]
    assert doc["keyframes"][0] == 0 and doc["keyframes"][-1] == 299
    r = keyposer("export", rel, "--frames", "990:", "--positions", "-")
    assert r.returncode == 0 and [line.split(",")[0] for line in r.stdout.splitlines()[1:]] == [
        "990",
        "991",
        "992",
        "993",
    ]
    for bad in ("100:99999", "abc", "5:6", "-1:10", "10"):
        one_line_error(keyposer("info", rel, "--frames", bad), "--frames")


def test_keep_mistakes_are_one_line(data):
    one_line_error(keyposer("extract", data / WALK, "--count", "8", "--keep", "3,x"), "--keep")
    one_line_error(keyposer("extract", data / WALK, "--count", "8", "--keep", "999"), "frames 0 to 100")
    r = keyposer("extract", data / WALK, "--count", "8", "--keep", "17,42", "-o", "-")
    assert r.returncode == 0 and {17, 42} <= set(json.loads(r.stdout)["keyframes"])
