"""A fast start (each command loads only what it uses), `--unit auto`, and skeletons of height 0."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

import keyposer
from keyposer.choices import METHOD_NAMES
from keyposer.io.plausible import ZERO_HEIGHT

WALK = "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh"  # in cm
CMU_BVH = "cmu_bvh__yuki-koyama_bvh11/131_01.bvh"  # CMU's 1/0.45 inch
PYMO = "other_bvh__omimo_PyMO/AV_8Walk_Meredith_HVHA_Rep1.bvh"  # inches


def _loaded_by(*args: str) -> set[str]:
    """The modules a fresh interpreter has loaded after running ``keyposer ARGS``."""
    code = (
        "import sys\nfrom keyposer.cli import main\n"
        f"try:\n    main({list(args)!r})\nexcept SystemExit:\n    pass\n"
        "print(' '.join(sorted(sys.modules)), file=sys.stderr)"
    )
    r = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, timeout=60)
    return set(r.stderr.split())


@pytest.mark.parametrize("args", [["--version"], ["--help"], ["extract", "--help"]])
def test_version_and_help_load_neither_numpy_nor_the_library(args):
    loaded = _loaded_by(*args)
    assert "keyposer.cli" in loaded
    assert not {"numpy", "scipy", "keyposer.api", "keyposer.methods"} & loaded


def test_info_loads_the_readers_but_not_scipy_or_the_methods(data):
    loaded = _loaded_by("info", str(data / WALK))
    assert "keyposer.io.bvh" in loaded
    assert not {"scipy", "keyposer.api", "keyposer.methods"} & loaded


def test_the_lazy_package_gives_every_public_name_and_the_function_reconstruct():
    import keyposer.metrics  # loads keyposer.playback, reconstruct's home: the name stays the function

    assert callable(keyposer.reconstruct) and keyposer.reconstruct.__module__ == "keyposer.playback"
    for name in keyposer.__all__:
        assert getattr(keyposer, name) is not None
    assert tuple(keyposer.METHODS) == METHOD_NAMES
    with pytest.raises(AttributeError):
        keyposer.no_such_name  # noqa: B018


@pytest.mark.parametrize(
    ("file", "unit", "metres"), [(WALK, "cm", 1.85), (CMU_BVH, "inch/0.45", 1.37), (PYMO, "inch", 1.54)]
)
def test_unit_auto_reads_a_persons_height_and_says_which_unit(data, file, unit, metres):
    motion, notes = keyposer.Reading(unit="auto").read(data / file)
    assert motion.unit == unit and notes == [
        f"--unit auto: read as {unit} (body height {motion.height():.4g} = {metres:.2f} m)"
    ]
    assert motion.height() * motion.mm_per_unit / 1000 == pytest.approx(metres, abs=0.005)
    assert keyposer.load(data / file, unit="auto").unit == unit


def test_unit_auto_keeps_a_files_own_unit(data):
    amc = data / "cmu_asfamc__Visdoom_mocapPlayer/07_01-walk.amc"
    motion, notes = keyposer.Reading(unit="auto").read(amc)
    assert motion.unit == "inch/0.45" and notes == ["--unit auto: the file gives its unit (inch/0.45)"]


def _bvh(tmp_path, scale: float) -> str:
    """A two-joint BVH whose offsets are ``scale`` times a 1.7-unit-tall body (0: all zero)."""
    lines = ["HIERARCHY", "ROOT Hips", "{", "  OFFSET 0 0 0",
             "  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation",
             "  JOINT Head", "  {", f"    OFFSET 0 {0.9 * scale} 0", "    CHANNELS 3 Zrotation Xrotation Yrotation",
             "    End Site", "    {", f"      OFFSET 0 {0.8 * scale} 0", "    }", "  }", "}",
             "MOTION", "Frames: 150", "Frame Time: 0.0083333"]  # fmt: skip
    t = np.linspace(0, 1, 150)
    for ti in t:
        values = [
            10 * ti,
            90 + 5 * np.sin(6 * ti),
            0,
            30 * np.sin(4 * ti),
            10 * ti,
            0,
            20 * np.cos(3 * ti),
            0,
            0,
        ]
        lines.append(" ".join(f"{v:.4f}" for v in values))
    path = tmp_path / f"body{scale:g}.bvh"
    path.write_text("\n".join(lines) + "\n")
    return str(path)


def test_unit_auto_refuses_a_height_that_fits_no_unit_or_two(tmp_path):
    for scale in (0.0, 5000.0, 23.5):  # 0; 8,500 units (8.5 m even in mm); 40 units: inch or CMU's
        r = subprocess.run([sys.executable, "-m", "keyposer.cli", "info", _bvh(tmp_path, scale), "--unit", "auto"],
                           capture_output=True, text=True, timeout=60)  # fmt: skip
        assert r.returncode == 2 and r.stderr.count("\n") == 1, r.stderr
        assert "--unit auto" in r.stderr and "give --unit" in r.stderr


def test_a_skeleton_of_height_zero_warns_and_counts_by_the_motions_extent(tmp_path):
    path = _bvh(tmp_path, 0.0)
    out = tmp_path / "keys.json"
    r = subprocess.run([sys.executable, "-m", "keyposer.cli", "extract", path, "-o", str(out)],
                       capture_output=True, text=True, timeout=60)  # fmt: skip
    assert r.returncode == 0 and f"warning: {ZERO_HEIGHT}" in r.stderr.splitlines()
    keys = json.loads(out.read_text())
    assert ZERO_HEIGHT in keys["warnings"]
    assert "the motion's extent" in keys["diagnostics"]["rule"]
    assert 2 < len(keys["keyframes"]) < 150 / 3  # not every frame
    tall = keyposer.extract(keyposer.load(_bvh(tmp_path, 1.0)))  # a body: counted by its height
    assert tall.diagnostics.rule.endswith("x height")
