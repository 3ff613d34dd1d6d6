"""keyposer[blender]: ``.fbx``, ``.glb`` and ``.gltf`` read through Blender's own importers, on the
command line and in the library, in a venv made as a user makes one (``pip install
'keyposer[blender]'``: Blender 5.0 from PyPI, locked in requirements/blender-extra.lock;
``make blender-venvs``). The FBX and glTF files are written by Blender's own exporters from shared
BVH and ASF/AMC files into a temporary folder, never committed.

Mandatory where ``KEYPOSER_REQUIRE_BPY=1`` (``make test-blender``, run by ``.ci/run``); elsewhere
skipped, with the reason, when the venv has not been built. Without Blender installed, reading an
FBX file is a one-line error naming the extra (tested in every run).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

from corpus import data_dir
from helpers import THIRD_PARTY_FBX, bpy_part_missing, require_third_party_fbx

ROOT = Path(__file__).resolve().parent.parent
CHECK = Path(__file__).resolve().parent / "blender_files_check.py"
VENV = ROOT / "build" / "keyposer-blender"
SOURCES = [  # Euler BVH at 120 fps, 43 bones; ASF/AMC (written as BVH by keyposer first); 30 fps
    "cmu_bvh__SheffieldML_GPmat/10_01.bvh",
    "cmu_asfamc__Visdoom_mocapPlayer/07_01-walk.amc",
    "bandai_namco__BandaiNamcoResearchInc_Bandai-Namco-Research-Motiondataset/dataset-1_walk_normal_001.bvh",
]
RATIOS = [0.02, 0.05, 0.1]
pytestmark = pytest.mark.bpy  # in the keyposer[blender] venv, locked: not again by `make test-latest`
HOME = ROOT / "build" / "blender-files-home"  # no extension installed there (see _run)
# helpers.THIRD_PARTY_FBX: (frames, fps) as Blender 4.2 and 5.0 import them (the action's frame range)
THIRD_PARTY = {"animation_with_skeleton.fbx": (21, 24.0), "huesitos.fbx": (40, 25.0)}


def _venv() -> Path:
    if not (VENV / "bin" / "python").exists():
        bpy_part_missing("no keyposer[blender] venv: make blender-venvs")
    return VENV / "bin"


def _run(command: list[str], **kwargs) -> subprocess.CompletedProcess:
    """``command`` with a home of its own: Blender adds the user's extensions (their bundled
    wheels, keyposer's among them where the extension is installed) to the path of every ``bpy``,
    and these tests are of the venv's keyposer, as a user without the extension has it."""
    return subprocess.run(command, env={**os.environ, "HOME": str(HOME)}, **kwargs)


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    bin_dir = _venv()
    out = tmp_path_factory.mktemp("blender-files")
    HOME.mkdir(parents=True, exist_ok=True)
    cases = [{"source": str(data_dir() / s)} for s in SOURCES]
    third_party = [str(f) for f in THIRD_PARTY_FBX if f.is_file()]
    args = {"out": str(out), "cases": cases, "ratios": RATIOS, "rig": str(data_dir() / SOURCES[0])}
    done = _run(
        [str(bin_dir / "python"), str(CHECK), json.dumps({**args, "third_party": third_party})],
        capture_output=True, text=True, timeout=900, cwd=out,
    )  # fmt: skip
    lines = [line for line in done.stdout.splitlines() if line.startswith("KEYPOSER_RESULT ")]
    assert done.returncode == 0 and lines, done.stdout[-3000:] + done.stderr[-3000:]
    return bin_dir, out, json.loads(lines[-1].removeprefix("KEYPOSER_RESULT "))


def test_fbx_and_gltf_read_as_blender_plays_them_and_as_the_bvh_they_came_from(files):
    _, _, run = files
    assert run["blender"].startswith("5.0")
    for case in run["cases"]:
        for kind in ("fbx", "glb"):
            read = case[kind]
            assert read["frames"] == case["frames"] and read["joints"]  # the same take, bone for bone
            assert read["fps"] in (120.0, 30.0)
            assert read["vs_blender"] < 1e-5  # of body height: keyposer reads what Blender plays
            # against keyposer's reading of the BVH: glTF to 1e-5; Blender's FBX exporter itself
            # moves the take by up to 3.5e-4 of body height (its own round trip, measured in Blender)
            assert read["vs_bvh"] < (1e-5 if kind == "glb" else 1e-3)
            assert any("through Blender 5.0" in w and "armature" in w for w in read["warnings"])


def test_fbx_and_gltf_give_the_key_frames_of_the_bvh_they_came_from(files):
    _, _, run = files
    for case in run["cases"]:
        for kind in ("fbx", "glb"):
            for request in case[kind]["keyframes"]:
                if request["interpolation"] == "slerp" or request["ratio"] < 0.1:
                    assert request["same"], (case["source"], kind, request)
                else:  # hermite at 10%: near-ties between neighbouring frames may tip (see the docs)
                    assert request["differ"] <= 0.1 * request["keys"], (case["source"], kind, request)


def _extracted(bin_dir: Path, path: Path, keys: Path, *request: str) -> list[int]:
    """The key-frames ``keyposer extract PATH REQUEST -o KEYS`` wrote."""
    done = _run(
        [str(bin_dir / "keyposer"), "extract", str(path), *request, "-o", str(keys)],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0, done.stderr
    return json.loads(keys.read_text())["keyframes"]


def test_fbx_files_someone_else_made_read_as_blender_plays_them(files):
    """Debian's copies of two FBX files from the Open Asset Import Library's tests (THIRD_PARTY):
    imported with their camera, mesh and light (Blender 5.0's importer fails on lights without
    keyposer's stand-in), read at every frame of the action where the exporter left keys out, and
    within 1e-5 of body height of the pose Blender evaluates."""
    require_third_party_fbx()
    _, _, run = files
    read = {Path(r["path"]).name: r for r in run["third_party"]}
    assert set(read) == set(THIRD_PARTY) == {f.name for f in THIRD_PARTY_FBX}
    for name, (frames, fps) in THIRD_PARTY.items():
        r = read[name]
        assert (r["frames"], r["fps"]) == (frames, fps), name
        assert r["vs_blender"] <= 1e-5, name
        assert {"ARMATURE", "CAMERA", "LIGHT", "MESH"} <= set(r["objects"]), name
        assert any("armature 'Armature'" in w for w in r["warnings"]), name
        # 8.0 and 5.4 m tall in Blender's scene: said, since the errors in mm follow that scene
        assert any("body height" in w and "not a person's" in w for w in r["warnings"]), name
        assert r["keys"] == 5


def test_the_command_line_reads_fbx_and_names_what_it_read(files):
    bin_dir, out, _ = files
    fbx = out / "10_01.fbx"
    done = _run([str(bin_dir / "keyposer"), "info", str(fbx), "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    facts = json.loads(done.stdout)  # Blender's importer printed nothing into keyposer's output
    assert facts["format"] == "fbx" and facts["frames"] == 802
    assert any("armature '10_01'" in w for w in facts["warnings"])
    assert len(_extracted(bin_dir, fbx, out / "keys.json", "--ratio", "0.05")) == 40


def test_keyposers_own_keys_glb_reads_back_at_the_takes_rate_and_frames(files, tmp_path):
    """``reduce -o keys.glb`` writes the keys at their own times (not evenly spaced): read back
    through Blender, the take's rate and every frame of it (the rate is the one on whose frames
    every key time lies, not the keys' count over their span)."""
    bin_dir, _, _ = files
    source = data_dir() / SOURCES[0]  # 802 frames at 120 fps
    glb = tmp_path / "keys.glb"
    done = _run(
        [str(bin_dir / "keyposer"), "reduce", str(source), "--ratio", "0.05", "--unit", "cm", "-o", str(glb)],
        capture_output=True, text=True,
    )  # fmt: skip
    assert done.returncode == 0, done.stderr
    done = _run([str(bin_dir / "keyposer"), "info", str(glb), "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    facts = json.loads(done.stdout)
    assert facts["fps"] == 120.0 and facts["frames"] == 802, facts


def test_the_command_line_reads_a_rig_with_controls_beside_its_skeleton(files):
    # blender_rig.py's rig from 10_01 as FBX: three root bones, scale keys rounded near 1
    bin_dir, out, _ = files
    fbx = out / "rig.fbx"
    done = _run([str(bin_dir / "keyposer"), "info", str(fbx), "--json"], capture_output=True, text=True)
    assert done.returncode == 0, done.stderr
    facts = json.loads(done.stdout)
    assert facts["format"] == "fbx" and facts["frames"] == 802
    assert any("scale keys" in w and "read as 1" in w for w in facts["warnings"])
    assert len(_extracted(bin_dir, fbx, out / "rig-keys.json", "--count", "40")) == 40


def test_bad_fbx_and_gltf_files_are_one_line_errors(files, tmp_path):
    bin_dir, _, _ = files
    garbage = tmp_path / "garbage.fbx"
    garbage.write_bytes(b"Kaydara FBX Binary  \x00\x1a\x00" + b"\xff" * 64)
    not_gltf = tmp_path / "broken.glb"
    not_gltf.write_text("not a glb")
    ascii_fbx = tmp_path / "ascii.fbx"  # FBX's text form, which Blender's importer does not read
    ascii_fbx.write_text("; FBX 7.4.0 project file\nFBXHeaderExtension:  {\n}\n")
    still = tmp_path / "still.fbx"  # an armature-less file: Blender's default cube, exported
    script = (
        "import bpy; bpy.ops.wm.read_factory_settings(use_empty=True); bpy.ops.mesh.primitive_cube_add(); "
        f"bpy.ops.export_scene.fbx(filepath={str(still)!r})"
    )
    _run([str(bin_dir / "python"), "-c", script], check=True, capture_output=True)
    for path, what in [
        (garbage, "Blender's importer failed"),
        (not_gltf, "glTF"),
        (still, "no animated armature"),
        (ascii_fbx, "ASCII FBX files are not supported"),
    ]:
        done = _run([str(bin_dir / "keyposer"), "info", str(path)], capture_output=True, text=True)
        assert done.returncode == 2, (path, done.stdout, done.stderr)
        assert len(done.stderr.strip().splitlines()) == 1 and what in done.stderr
        assert done.stderr.count(str(path)) == 1  # the file named once
        assert "Traceback" not in done.stdout + done.stderr


def test_without_blender_an_fbx_file_names_the_extra_to_install(tmp_path):
    fbx = tmp_path / "take.fbx"
    fbx.write_bytes(b"Kaydara FBX Binary  \x00")
    keyposer = Path(sys.executable).parent / "keyposer"
    done = subprocess.run([str(keyposer), "info", str(fbx)], capture_output=True, text=True)
    try:
        import bpy  # noqa: F401
    except ImportError:
        assert done.returncode == 2
        assert done.stderr.strip().count("\n") == 0 and "pip install 'keyposer[blender]'" in done.stderr
    else:  # pragma: no cover - the dev venv has no Blender
        pytest.fail("the everyday venv is not meant to have bpy")


def test_a_body_height_that_is_not_a_persons_is_noted():
    """What Blender's scene makes of a file may be 25 m tall (an FBX file's unit misread, or a BVH
    imported at Blender's scale 1): the errors in mm follow it, so the reading says so."""
    from keyposer.io.plausible import height_note
    from keyposer.synthetic import example_motion

    person = example_motion(seconds=1)  # 1.68 m
    assert height_note(person, "in the scene") is None
    person.mm_per_unit = 150.0  # the same figure read 25.2 m tall
    note = height_note(person, "in the scene")
    assert note is not None and "body height 25.2 m in the scene: not a person's" in note
