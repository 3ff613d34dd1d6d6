"""The Blender extension in real Blenders: 4.2 LTS, 4.5 LTS and 5.0 as Python modules (bpy from PyPI), each in
its own venv with the NumPy Blender bundles (``make blender-venvs``), the extension installed from
its zip (``make blender-extension``) as an animator would, with keyposer and scipy from its wheels.

Mandatory where ``KEYPOSER_REQUIRE_BPY=1`` (``make test-blender``, run by ``.ci/run``); elsewhere
skipped, with the reason, when the venvs or the zip have not been built.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
from pathlib import Path

import pytest

from corpus import data_dir
from helpers import THIRD_PARTY_FBX, bpy_part_missing, require_third_party_fbx

ROOT = Path(__file__).resolve().parent.parent
CHECK = Path(__file__).resolve().parent / "blender_extension_check.py"
EXTENSIONS = sorted((ROOT / "build" / "blender").glob("keyposer_reduce-*.zip"))
BLENDERS = {"4.2": "4.2.23", "4.5": "4.5.18", "5.0": "5.0.1"}
NUMPY = "1.26.4"  # what Blender 4.2 to 5.0 bundle (Blender's build configuration; bpy 4.5 and 5.0 require <2)
CASES = [  # an Euler rig (the BVH importer's default) and a quaternion rig
    ("cmu_bvh__yuki-koyama_bvh11/131_01.bvh", "NATIVE"),
    ("cmu_bvh__SheffieldML_GPmat/10_01.bvh", "QUATERNION"),
]
RATIO = 0.05
# in Blender's own venvs, on their locked versions: `make test-latest` (the newest allowed versions
# of keyposer's dependencies, here) would run the same thing again
pytestmark = pytest.mark.bpy
# an animator's rig (tests/blender_rig.py: foot controls beside the skeleton, scale keys rounded
# near 1, keys on the object) built from a shared BVH, through Blender's FBX exporter and importer
RIG_SOURCE = "cmu_bvh__SheffieldML_GPmat/10_01.bvh"
RIG_KEYS = 40
BUDGET = "mean:0.3%,joint:2%"  # of body height
THIRD_PARTY_KEYS = 6  # helpers.THIRD_PARTY_FBX reduced to this many keys, imported as an animator would


def _python(version: str) -> Path:
    return ROOT / "build" / f"bpy-{version}" / "bin" / "python"


def _missing(version: str) -> str | None:
    if not _python(version).exists():
        return f"no Blender {version} venv: make blender-venvs"
    if not EXTENSIONS:
        return "no extension zip: make blender-extension"
    return None


@pytest.fixture(scope="module", params=sorted(BLENDERS))
def blender_run(request, tmp_path_factory):
    version = request.param
    reason = _missing(version)
    if reason:
        bpy_part_missing(reason)
    home = tmp_path_factory.mktemp(f"blender-{version}")  # Blender's config and extensions go here
    cases = [
        {"bvh": str(data_dir() / f), "rotate_mode": mode, "ratio": RATIO, "budget": BUDGET}
        for f, mode in CASES
    ]
    rigs = [{"bvh": str(data_dir() / RIG_SOURCE), "count": RIG_KEYS}]
    rigs += [{"fbx": str(f), "count": THIRD_PARTY_KEYS} for f in THIRD_PARTY_FBX if f.is_file()]
    args = {"zip": str(EXTENSIONS[-1]), "cases": cases, "rigs": rigs}
    done = subprocess.run(
        [str(_python(version)), str(CHECK), json.dumps(args)],
        capture_output=True, text=True, timeout=900, env={**os.environ, "HOME": str(home)}, cwd=home,
    )  # fmt: skip
    lines = [line for line in done.stdout.splitlines() if line.startswith("KEYPOSER_RESULT ")]
    assert done.returncode == 0 and lines, done.stdout[-3000:] + done.stderr[-3000:]
    return version, json.loads(lines[-1].removeprefix("KEYPOSER_RESULT "))


def test_the_extension_installs_from_its_zip_and_runs_on_blenders_own_numpy(blender_run):
    version, run = blender_run
    assert run["blender"].startswith(BLENDERS[version])
    assert run["numpy"] == NUMPY
    assert "/extensions/" in run["keyposer"]  # keyposer from the extension's bundled wheel
    assert run["operator"]


def test_the_motion_read_from_the_rig_is_keyposers_reading_of_the_bvh(blender_run):
    version, run = blender_run
    for case in run["cases"]:
        assert case["fk_vs_bvh"] < 1e-5  # of body height, in keyposer's axes (Y up) for both
        assert case["height_vs_bvh"] < 1e-5  # the same up axis: the same body height
        assert case["fk_vs_blender"] < 1e-5  # the rig as keyposer reads it plays as Blender plays it
    modes = [set(c["rotation_modes"]) for c in run["cases"]]
    assert modes[1] == {"QUATERNION"} and "QUATERNION" not in modes[0]  # Euler and quaternion rigs
    assert all(c["slotted"] == (version >= "4.4") for c in run["cases"])  # legacy and slotted actions


def test_the_keys_go_to_a_new_action_as_bezier_curves_and_the_dense_one_is_kept(blender_run):
    _, run = blender_run
    for case in run["cases"]:
        assert case["result"] == ["FINISHED"]
        dense = case["actions"][0]
        assert case["actions"] == [dense, dense + ".keys"] and case["assigned"] == dense + ".keys"
        assert case["dense_fake_user"]
        assert case["same_frames_on_every_curve"]  # whole poses
        assert case["keys"] == round(RATIO * case["frames"])
        assert case["handle_types"] == ["FREE"] and case["interpolations"] == ["BEZIER"]
        assert case["groups_kept"] and case["grouped"] > 0  # each curve in its bone's group, as before


def test_the_reported_error_is_what_blender_plays(blender_run):
    _, run = blender_run
    for case in run["cases"]:
        # the operator reports mm of the scene's unit (1 unit = 1 m here); Blender evaluated apart,
        # the reduced action and the dense one both (the operator reads the dense poses from the rig)
        assert abs(case["reported_mean_mm"] / 1000 - case["blender_mean"]) <= 1e-4 * case["height"]
        assert abs(case["reported_worst_mm"] / 1000 - case["blender_worst"]) <= 1e-4 * case["height"]
        # and close to keyposer's own hermite figure for the same keys: the quaternion rig plays
        # keyposer's model (channel by channel, normalised), the Euler rig its Euler angles' curves
        assert case["blender_mean"] <= 1.3 * case["keyposer_hermite_mean"], case


def test_planted_feet_are_measured_as_blender_plays_them_and_kept_with_contacts(blender_run):
    _, run = blender_run
    for case in run["cases"]:
        assert case["slide_ratio"] is not None, case["slide_absent"]  # both takes have foot contacts
        assert "foot slide" in case["summary"]
        assert case["contacts_slide_ratio"] <= 1.5 * 1.05, case  # keyposer's limit, as Blender plays it
        few = case["few_contacts"]  # at 2% of the frames too (131_01's Euler rig: 1.72x without the
        assert few["slide_ratio"] <= 1.5 * 1.05, case  # keys added for its Euler-angle curves)
    euler = next(c for c in run["cases"] if "QUATERNION" not in c["rotation_modes"])
    assert any("as the rig's Euler-angle curves play them" in n for n in euler["few_contacts"]["notes"])


def test_a_reduced_action_is_not_reduced_again_and_selected_keys_stay_keys(blender_run):
    _, run = blender_run
    for case in run["cases"]:
        assert "already keyposer's reduction" in case["again"]
        assert case["actions_after_again"] == case["actions"]  # nothing written
        assert case["pins_kept"]


@pytest.mark.parametrize("version", sorted(BLENDERS))
def test_blenders_own_validator_accepts_the_manifest(version):
    reason = _missing(version)
    if reason:
        bpy_part_missing(reason)
    site = _python(version).parent.parent / "lib" / "python3.11" / "site-packages" / "bpy"
    validator = next(site.glob("*/scripts/addons_core/bl_pkg/cli/blender_ext.py"))
    done = subprocess.run(
        [str(_python(version)), str(validator), "validate", str(EXTENSIONS[-1])],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 0 and "Success" in done.stdout, done.stdout + done.stderr


def test_extremes_are_keyframes_and_in_betweens_breakdowns(blender_run):
    _, run = blender_run
    for case in run["cases"]:
        types = case["key_types"]
        assert case["same_types_on_every_curve"]  # a key's type is the pose's, on every curve
        assert types[0] == types[-1] == "KEYFRAME" and set(types) == {"KEYFRAME", "BREAKDOWN"}


def test_the_f_curves_played_without_blender_are_what_blender_plays(blender_run):
    _, run = blender_run
    for case in run["cases"]:  # io.blender_scene.played_motion: what the Euler polish judges keys by
        assert case["emulated_vs_blender"] < 1e-5  # of body height


def test_an_error_budget_holds_in_what_blender_plays(blender_run):
    _, run = blender_run
    for case in run["cases"]:
        budget = case["budget"]
        assert budget["mean"] <= 0.003 and budget["joint"] <= 0.02, budget  # as Blender plays the keys
        assert 2 < budget["keys"] < case["frames"]


def test_on_a_rig_with_a_constraint_the_budget_holds_in_what_blender_plays_with_it(blender_run):
    # a constraint the rig as read leaves out turns a bone by three times another's turn: keyposer's
    # own count misses the budget as Blender plays the rig, so each count tried is written and played
    # by Blender itself, with the constraint, and the trial actions are removed
    _, run = blender_run
    b = run["budget_beyond"]
    height = b["height"]
    assert b["blender_mean"] <= 0.003 * height and b["blender_worst"] <= 0.02 * height, b  # BUDGET
    found = [re.search(r"as Blender plays the keys: (\d+) keys \(keyposer's own playback met it with (\d+)\)", n)
             for n in b["notes"]]  # fmt: skip
    kept, own = next(tuple(map(int, m.groups())) for m in found if m)
    assert kept == b["keys"] > own  # the search went past keyposer's own count
    assert abs(b["reported_mean_mm"] / 1000 - b["blender_mean"]) <= 1e-4 * height, b
    dense = next(a for a in b["actions"] if not a.endswith(".keys"))
    assert b["actions"] == [dense, dense + ".keys"]  # no trial action left behind


def test_a_rig_with_controls_beside_its_skeleton_is_read_and_reduced_in_place(blender_run):
    _, run = blender_run
    rig = run["rigs"][0]
    # three root bones (the skeleton and two foot controls): one joint more, at the armature's origin
    assert rig["root_bones"] == 3 and rig["joints"] == rig["bones"] + 1
    assert any("scale keys" in n and "rounding" in n for n in rig["notes"])  # scale keys: 1, rounded
    # of body height: the rig as read plays as Blender plays it, but for the scale read as 1 (which
    # moves a point by at most its stray from 1 times what hangs below: SCALE_ROUNDING, 1e-4)
    assert rig["fk_vs_blender"] < 1e-4
    assert rig["result"] == ["FINISHED"] and rig["assigned"] == rig["dense"] + ".keys"
    assert rig["same_frames_on_every_curve"] and rig["keys"] == RIG_KEYS
    assert rig["curves"] == rig["dense_curves"]  # every animated curve kept: the bones' keyed, scale included
    # the armature object's own curves: as they were
    assert rig["other_curves"] and all(n == dense for n, dense in rig["other_curves"])
    assert rig["emulated_vs_blender"] < 1e-4
    to_units = 1 / rig["mm_per_unit"]
    assert abs(rig["reported_mean_mm"] * to_units - rig["blender_mean"]) <= 1e-4 * rig["height"], rig
    assert abs(rig["reported_worst_mm"] * to_units - rig["blender_worst"]) <= 1e-4 * rig["height"], rig
    assert 0 < rig["blender_mean"] < 0.05 * rig["height"]


def test_rigs_someone_else_made_are_read_and_reduced_in_place(blender_run):
    require_third_party_fbx()
    _, run = blender_run
    rigs = run["rigs"][1:]
    assert len(rigs) == len(THIRD_PARTY_FBX)
    for rig in rigs:
        assert rig["fk_vs_blender"] < 1e-5  # the rig as read plays as Blender plays it
        assert rig["result"] == ["FINISHED"] and rig["assigned"] == rig["dense"] + ".keys"
        assert rig["same_frames_on_every_curve"] and rig["keys"] == THIRD_PARTY_KEYS
        assert rig["curves"] == rig["dense_curves"]
        assert rig["other_curves"] and all(n == dense for n, dense in rig["other_curves"])  # the object's
        assert rig["emulated_vs_blender"] < 1e-4
        to_units = 1 / rig["mm_per_unit"]
        assert abs(rig["reported_mean_mm"] * to_units - rig["blender_mean"]) <= 1e-4 * rig["height"], rig
        assert abs(rig["reported_worst_mm"] * to_units - rig["blender_worst"]) <= 1e-4 * rig["height"], rig
        # 8.0 and 5.4 m tall at the scene's unit scale 1: said, since the errors in mm follow the scene
        assert any("in the scene at unit scale 1: not a person's" in n for n in rig["outcome_notes"]), rig


def test_a_mesh_the_rig_deforms_changes_nothing_reported_and_is_left_as_it_was(blender_run):
    # set aside while Blender plays the keys for the report (a skinned mesh would be deformed at
    # every frame), and back as it was
    _, run = blender_run
    case, skinned = run["cases"][0], run["skinned"]
    assert skinned["result"] == ["FINISHED"] and skinned["keys"] == case["keys"]
    assert skinned["reported_mean_mm"] == pytest.approx(case["reported_mean_mm"], rel=1e-9)
    assert skinned["reported_worst_mm"] == pytest.approx(case["reported_worst_mm"], rel=1e-9)
    assert skinned["mesh_hidden_after"] is False and skinned["modifier_after"] == ["ARMATURE"]
    assert skinned["frames"] >= case["frames"] and skinned["deformed"] == 0  # played, never deformed


@pytest.mark.parametrize(
    "kind, what", [("constrained", "constraints"), ("driven", "drivers"), ("nla", "NLA tracks")]
)
def test_with_constraints_drivers_or_nla_tracks_the_reported_error_is_what_blender_plays(
    blender_run, kind, what
):
    # read without its constraints, drivers and NLA tracks, the rig's keys are measured as Blender
    # plays both actions with them (the scene's unit is 1 m: reported mm / 1000)
    _, run = blender_run
    c = run[kind]
    assert abs(c["reported_mean_mm"] / 1000 - c["blender_mean"]) <= 1e-4 * c["height"], c
    assert abs(c["reported_worst_mm"] / 1000 - c["blender_worst"]) <= 1e-4 * c["height"], c
    assert any(f"chosen on the rig without its {what}" in n for n in c["notes"]), c["notes"]
    if kind == "constrained":
        assert any("bones with constraints" in n for n in c["notes"])


def test_ctrl_z_restores_the_state_before_and_redo_the_reduction(blender_run):
    _, run = blender_run
    undo = run["undo"]
    dense = undo["before"]["assigned"]
    assert undo["before"] == {"actions": [dense], "assigned": dense, "fake_users": []}
    assert undo["after"] == {
        "actions": [dense, dense + ".keys"],
        "assigned": dense + ".keys",
        "fake_users": [dense],
    }
    assert undo["undone"] == undo["before"]  # Ctrl-Z: no .keys action, the dense one assigned, as it was
    assert undo["redone"] == undo["after"]


def test_curves_that_jump_where_the_rotation_does_not_are_read_and_reduced_as_without_the_jumps(blender_run):
    _, run = blender_run
    for flip in run["flips"]:  # an Euler rig (an equivalent triple, a 2 pi turn) and a quaternion rig
        assert flip["bones_jumping"] == 2
        assert flip["blender_plays_the_same"] < 1e-5  # of body height: the jumps change no pose
        assert flip["raw_largest_step"] > 0.9  # the curves as they are jump (pi, 2 pi, or a sign)
        assert flip["read_vs_before"] < 1e-4  # read as the curves without the jumps (radians; float32 keys)
        assert flip["fk_vs_before"] < 1e-5
        assert flip["mean_mm"] <= 1.01 * flip["mean_mm_before"], flip  # reduced as the take without them
