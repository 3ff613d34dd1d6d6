"""glTF export (reduce -o keys.glb): valid for the Khronos validator, and it plays back exactly
what keyposer measured, as read by an independent sampler (tests/gltf_sampler.py)."""

from __future__ import annotations

import json
import shutil
import subprocess
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import keyposer
from gltf_sampler import load, node_positions
from keyposer.cli import main
from keyposer.io.gltf import write_gltf

ROOT = Path(__file__).resolve().parent.parent
VALIDATOR_DIR = ROOT / "build" / "node"  # npm installs the validator here, outside the package
VALIDATOR = "gltf-validator@2.0.0-dev.3.10"

SAMPLE = [
    ("peer_tests__OlafHaag_bvh-toolbox/walk01.bvh", "cm"),
    ("cmu_bvh__yuki-koyama_bvh11/131_01.bvh", "inch"),
    ("cmu_asfamc__Visdoom_mocapPlayer/09_06-run.amc", None),
    (
        "bandai_namco__BandaiNamcoResearchInc_Bandai-Namco-Research-Motiondataset/dataset-1_kick_normal_001.bvh",
        "cm",
    ),
    ("hdm05__yz-cnsdqz_dynamic_clustering/HDM_dg_06-03_03_120.c3d", None),
]


@pytest.fixture(scope="session")
def validator() -> Path:
    """The Khronos glTF-Validator from npm, installed once into build/node (never skipped)."""
    if not (VALIDATOR_DIR / "node_modules" / "gltf-validator").is_dir():
        npm = shutil.which("npm")
        if npm is None or shutil.which("node") is None:
            pytest.fail("the glTF tests need node and npm (Debian's nodejs and npm packages)")
        VALIDATOR_DIR.mkdir(parents=True, exist_ok=True)
        r = subprocess.run(
            [
                npm,
                "install",
                "--silent",
                "--no-audit",
                "--no-fund",
                "--prefix",
                str(VALIDATOR_DIR),
                VALIDATOR,
            ],
            capture_output=True,
            text=True,
            timeout=300,
        )
        if r.returncode != 0:
            pytest.fail(f"npm install {VALIDATOR} failed: {r.stderr.strip()}")
    return VALIDATOR_DIR


def validate(validator: Path, *files: Path) -> list[dict]:
    r = subprocess.run(
        ["node", str(ROOT / "tests" / "gltf_validate.js"), str(validator), *map(str, files)],
        capture_output=True,
        text=True,
        timeout=300,
    )
    assert r.returncode == 0, r.stderr
    return [json.loads(line) for line in r.stdout.splitlines()]


def _write(data: Path, tmp_path: Path, rel: str, unit: str | None, interpolation: str, suffix=".glb"):
    motion = keyposer.load(data / rel, unit=unit)
    result = keyposer.extract(motion, "near-optimal", ratio=0.05, interpolation=interpolation)
    out = tmp_path / f"{Path(rel).stem}-{interpolation}{suffix}"
    write_gltf(motion, out, result.keyframes, interpolation, result.tangents)
    return motion, result, out


def test_exported_files_are_valid_gltf(data, tmp_path, validator):
    files = [
        _write(data, tmp_path, rel, unit, interpolation, suffix)[2]
        for rel, unit in SAMPLE
        for interpolation, suffix in (("slerp", ".glb"), ("hermite", ".glb"), ("hermite", ".gltf"))
    ]
    for report in validate(validator, *files):
        assert report["errors"] == 0 and report["warnings"] == 0, report


@pytest.mark.parametrize("interpolation", ["slerp", "hermite"])
@pytest.mark.parametrize(
    ("rel", "unit"), SAMPLE, ids=lambda v: Path(v).stem[:18] if isinstance(v, str) else str(v)
)
def test_a_player_samples_what_keyposer_measured(data, tmp_path, rel, unit, interpolation):
    """Every original frame, sampled from the file per the glTF spec: global positions equal
    keyposer's reconstruction (metres, Y up) to 1e-6 of body height.

    Each frame is sampled at its place between the file's own (float32) key times, which
    is where keyposer measured it. A player whose clock reads the frame's time in seconds
    lands up to one float32 step of the key times off that place (1e-6 s at 10 s): on the
    kick's fast right foot that moves the foot by up to 3.4e-6 m, within 1e-5 of its height.
    """
    from gltf_sampler import accessor

    motion, result, out = _write(data, tmp_path, rel, unit, interpolation)
    doc = load(out)
    stored = accessor(doc, doc.animations[0].samplers[0].input)[:, 0]
    frames = np.arange(motion.n_frames)
    keys = result.keyframes
    seg = np.clip(np.searchsorted(keys, frames, side="right") - 1, 0, len(keys) - 2)
    frac = np.clip((frames - keys[seg]) / (keys[seg + 1] - keys[seg]), 0, 1)
    times = stored[seg] + frac * (stored[seg + 1] - stored[seg])
    sampled = node_positions(doc, times)
    rebuilt = keyposer.reconstruct(motion, result.keyframes, interpolation, result.tangents)
    scale = motion.mm_per_unit / 1000.0
    if isinstance(motion, keyposer.MarkerMotion):
        from keyposer.io.gltf import _to_y_up

        expected = _to_y_up(rebuilt.positions * scale, motion.up_axis)
        got = np.stack([sampled[name] for name in motion.marker_names], axis=1)
    else:
        expected = rebuilt.fk() * scale
        got = np.stack([sampled[name] for name in motion.joint_names], axis=1)
    height_m = motion.height() * scale
    assert np.abs(got - expected).max() <= 1e-6 * height_m
    assert np.allclose(stored, keys / motion.fps, rtol=1e-7, atol=0)  # the keys' own times, in seconds
    clock = node_positions(doc, (frames / motion.fps).astype(np.float32).astype(np.float64))
    clock_got = np.stack(
        [
            clock[name]
            for name in (
                motion.marker_names if isinstance(motion, keyposer.MarkerMotion) else motion.joint_names
            )
        ],
        axis=1,
    )
    assert np.abs(clock_got - expected).max() <= 1e-5 * height_m


def test_reduce_writes_glb_with_its_key_file_and_says_what_bvh_is(data, tmp_path):
    run = CliRunner().invoke
    rel = data / "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh"
    r = run(
        main,
        [
            "reduce",
            str(rel),
            "--unit",
            "cm",
            "--count",
            "9",
            "--interpolation",
            "hermite",
            "-o",
            str(tmp_path / "k.glb"),
        ],
    )
    assert r.exit_code == 0, r.output
    assert "keys at their own times, hermite playback" in r.output
    doc = json.loads((tmp_path / "k.keys.json").read_text())
    assert doc["interpolation"] == "hermite" and len(doc["keyframes"]) == 9
    r = run(main, ["reduce", str(rel), "--count", "9", "-o", str(tmp_path / "k.bvh")])
    assert r.exit_code == 0 and "pose list" in r.output and "k.glb" in r.output
    r = run(main, ["reduce", str(rel), "--count", "9", "-o", str(tmp_path / "x.glb")])
    assert r.exit_code == 2 and "give --unit" in r.output and not (tmp_path / "x.glb").exists()


def test_cubic_tangents_follow_the_stored_key_times(tmp_path):
    """A player scales a CUBICSPLINE tangent by the interval between the float32 key times; the
    writer compensates (io/gltf.py), so a fast channel keyed at short intervals late in a take plays
    keyposer's curve (uncompensated, this marker's played curve is off by 6e-6 m, 3e-6 of height).
    """
    fps, n = 250.0, 3200
    t = np.arange(n) / fps
    fast = np.stack([1000 * np.cos(2 * np.pi * 4 * t), 900 + 0 * t, 1000 * np.sin(2 * np.pi * 4 * t)], -1)
    feet, head = np.zeros((n, 3)), np.tile([0.0, 1800.0, 0.0], (n, 1))
    motion = keyposer.MarkerMotion.from_arrays(np.stack([fast, feet, head], 1), fps, unit="mm")
    keys = np.array([0, 1600, 3150, 3157, 3163, 3170, 3176, 3199])
    out = tmp_path / "fast.glb"
    write_gltf(motion, out, keys, "hermite")
    doc = load(out)
    frames = np.arange(keys[0], keys[-1] + 1)
    seg = np.clip(np.searchsorted(keys, frames, side="right") - 1, 0, len(keys) - 2)
    frac = (frames - keys[seg]) / (keys[seg + 1] - keys[seg])
    from gltf_sampler import accessor

    stored = accessor(doc, doc.animations[0].samplers[0].input)[:, 0].astype(np.float64)
    sampled = node_positions(doc, stored[seg] + frac * (stored[seg + 1] - stored[seg]))
    expected = keyposer.reconstruct(motion, keys, "hermite").positions[frames, 0] / 1000.0
    assert np.abs(sampled["marker0"] - expected).max() <= 1e-6 * 1.8
