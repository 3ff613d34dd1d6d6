"""The exported glTF in a real tool: Blender's own importer (Debian's blender, headless).

Blender's action keys must sit at the keys' times, and its bones must be where keyposer's
reconstruction puts the joints at frames between the keys. Mandatory in CI
(``KEYPOSER_REQUIRE_BLENDER=1``, set by ``.ci/run``, which installs Blender); elsewhere
skipped, with the reason, when Blender is not installed.
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import keyposer
from keyposer.cli import main
from keyposer.io.gltf import _to_y_up, write_gltf

SCRIPT = Path(__file__).resolve().parent / "blender_check.py"
BLENDER = shutil.which("blender")

# At the keys Blender must play the keys' values: float32 storage, 1e-5 of body height.
# Between keys: Blender plays LINEAR quaternion keys component by component, normalised
# (nlerp), where glTF and keyposer slerp; the difference peaks between keys, 0.4 mm on these
# files (2e-4 of height), asserted within 2e-3. Blender's importer drops CUBICSPLINE tangents
# (its source: "TODO manage tangent?") and fits automatic Bezier handles, so between hermite
# keys it plays a curve of its own (off by 86-248 mm here: measured, printed, not asserted);
# imported with keyposer's Blender script (`keyposer blender-script`), which gives the keys the
# file's tangents as handles, Blender plays keyposer's curve: 1.2-2.9e-7 of height measured,
# asserted within 1e-5.
AT_KEYS = 1e-5
BETWEEN_SLERP = 2e-3
BETWEEN_HERMITE = 1e-5


def _blender_or_skip() -> str:
    if BLENDER is None:
        if os.environ.get("KEYPOSER_REQUIRE_BLENDER") == "1":
            pytest.fail(
                "KEYPOSER_REQUIRE_BLENDER=1 but blender is not installed (apt-get install blender python3-numpy)"
            )
        pytest.skip("blender is not installed (Debian's blender and python3-numpy run this test)")
    return BLENDER


@pytest.mark.parametrize(
    ("interpolation", "how"), [("hermite", "tangents"), ("hermite", "plain"), ("slerp", "plain")]
)
@pytest.mark.parametrize(
    ("rel", "unit"),
    [
        ("peer_tests__OlafHaag_bvh-toolbox/walk01.bvh", "cm"),
        ("cmu_asfamc__Visdoom_mocapPlayer/09_06-run.amc", None),
        ("hdm05__yz-cnsdqz_dynamic_clustering/HDM_dg_06-03_03_120.c3d", None),
    ],
    ids=["bvh", "amc", "c3d"],
)
def test_blender_plays_the_keys_at_their_times_and_the_joints_where_keyposer_put_them(
    data, tmp_path, rel, unit, interpolation, how
):
    blender = _blender_or_skip()
    motion = keyposer.load(data / rel, unit=unit)
    result = keyposer.extract(motion, "near-optimal", count=12, interpolation=interpolation)
    out = tmp_path / "keys.glb"
    write_gltf(motion, out, result.keyframes, interpolation, result.tangents)
    keys = result.keyframes
    between = np.unique((keys[:-1] + keys[1:]) // 2)[:6]  # frames between keys, not keys
    between = between[~np.isin(between, keys)]
    at_keys = keys[1:-1][:4]
    frames = np.concatenate([at_keys, between])
    rate = max(1, round(motion.fps))  # Blender's importer places keys at time x scene fps
    importer = "plain"
    if how == "tangents":  # keyposer's Blender script, found as a user finds it
        printed = CliRunner().invoke(main, ["blender-script"])
        assert printed.exit_code == 0 and Path(printed.output.strip()).is_file(), printed.output
        importer = printed.output.strip()
    report = tmp_path / "blender.json"
    r = subprocess.run(
        [blender, "-b", "--factory-startup", "--python-exit-code", "1", "--python", str(SCRIPT), "--",
         str(out), str(motion.fps), str(report), importer, *[str(f / motion.fps * rate) for f in frames]],
        capture_output=True, text=True, timeout=300,
    )  # fmt: skip
    assert r.returncode == 0, r.stdout[-2000:] + r.stderr[-2000:]
    seen = json.loads(report.read_text())
    assert seen["interpolations"] == (["BEZIER"] if interpolation == "hermite" else ["LINEAR"])
    assert np.allclose(np.array(seen["key_frames"]) / rate, keys / motion.fps, rtol=0, atol=2e-5)
    rebuilt = keyposer.reconstruct(motion, keys, interpolation, result.tangents)
    scale = motion.mm_per_unit / 1000.0
    if isinstance(motion, keyposer.MarkerMotion):  # one animated object per marker
        expected, names = _to_y_up(rebuilt.positions[frames] * scale, motion.up_axis), motion.marker_names
    else:
        expected, names = rebuilt.fk()[frames] * scale, motion.joint_names  # glTF axes (Y up)
    expected = np.stack([expected[..., 0], -expected[..., 2], expected[..., 1]], axis=-1)  # Blender's Z up
    got = np.stack([np.array(seen["positions"][name]) for name in names], axis=1)
    off = np.abs(got - expected).max(axis=(1, 2))
    height = motion.height() * scale
    n = len(at_keys)
    print(
        f"{rel} {interpolation} ({how} import): Blender's bone heads at keys within {off[:n].max() * 1000:.4f} mm, "
        f"between keys within {off[n:].max() * 1000:.2f} mm ({off[n:].max() / height:.1e} of height)"
    )
    assert off[:n].max() <= AT_KEYS * height
    if interpolation == "slerp":
        assert off[n:].max() <= BETWEEN_SLERP * height
    elif how == "tangents":
        assert off[n:].max() <= BETWEEN_HERMITE * height
