"""reduce, report and demo: what people take away."""

from __future__ import annotations

import json
import os
import re
import shutil
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import keyposer
from keyposer.cli import main
from keyposer.summary import COLUMNS

WALK = "peer_tests__OlafHaag_bvh-toolbox/walk01.bvh"
KICK = (
    "bandai_namco__BandaiNamcoResearchInc_Bandai-Namco-Research-Motiondataset/dataset-1_kick_normal_001.bvh"
)
ARTIFACTS = Path(__file__).resolve().parent.parent / "test-artifacts"


def run(*args):
    return CliRunner().invoke(main, [str(a) for a in args])


@pytest.mark.parametrize("rel", [WALK, KICK, "cmu_asfamc__Visdoom_mocapPlayer/09_06-run.amc"])
def test_reduce_keeps_the_hierarchy_and_only_the_keys(data, tmp_path, rel):
    out, full = tmp_path / "keys.bvh", tmp_path / "full.bvh"
    r = run("reduce", data / rel, "-o", out, "--reconstructed", full, "--method", "curve", "--count", "12")
    assert r.exit_code == 0, r.output
    original = keyposer.load(data / rel)
    reduced = keyposer.load(out)
    doc = json.loads(out.with_suffix(".keys.json").read_text())
    assert reduced.n_frames == 12 == len(doc["keyframes"])
    assert reduced.joint_names == original.joint_names
    assert np.array_equal(reduced.parents, original.parents)
    assert np.allclose(reduced.offsets, original.offsets, rtol=0, atol=1e-8)
    assert doc["file"] == str(data / rel) and doc["times_s"] == pytest.approx(
        np.array(doc["keyframes"]) / original.fps
    )
    tol = 1e-4 * original.height()
    assert np.abs(reduced.fk() - original.fk()[doc["keyframes"]]).max() < tol
    rebuilt = keyposer.load(full)
    assert rebuilt.n_frames == original.n_frames
    expected = keyposer.evaluate(original, doc["keyframes"])
    if original.format == "bvh":  # same error points: the rebuilt file's error is evaluate's figure
        measured = np.linalg.norm(rebuilt.fk() - original.fk(), axis=-1).mean()
        assert measured == pytest.approx(expected.mean_position_error, rel=1e-3, abs=tol)


@pytest.fixture(scope="module")
def report_dir(data, tmp_path_factory):
    out = tmp_path_factory.mktemp("report")
    r = run("report", data / KICK, "-o", out, "--method", "isodata", "--compare")
    assert r.exit_code == 0, r.output
    return out


def test_report_folder_has_every_file(report_dir):
    for name in (
        "index.html",
        "keys.json",
        "summary.csv",
        "error.png",
        "poses.png",
        "joint-errors.png",
        "isodata-step1.png",
        "data.js",
        "viewer.js",
    ):
        assert (report_dir / name).is_file() and (report_dir / name).stat().st_size > 0, name
    rows = (report_dir / "summary.csv").read_text().splitlines()
    assert len(rows) == 1 + len(keyposer.METHODS) and rows[0].startswith("path,format,")
    assert rows[1].split(",")[COLUMNS.index("method")] == "isodata"


def test_index_references_nothing_outside_the_folder(report_dir):
    page = (report_dir / "index.html").read_text()
    refs = re.findall(r'(?:src|href)="([^"]*)"', page)
    assert refs
    for ref in refs:
        if ref.startswith("data:"):
            continue
        assert "://" not in ref and not ref.startswith(("/", "..")), ref
        assert (report_dir / ref).resolve().is_relative_to(report_dir.resolve()) and (
            report_dir / ref
        ).is_file(), ref
    for name in ("index.html", "viewer.js"):
        assert "http" not in (report_dir / name).read_text().replace("http-equiv", ""), name


def test_names_are_escaped(data, tmp_path):
    evil = tmp_path / "<script>alert(1)<script>.bvh"  # a file name cannot hold "/"
    shutil.copy(data / WALK, evil)
    out = tmp_path / "report"
    r = run("report", evil, "-o", out, "--method", "uniform", "--count", "8")
    assert r.exit_code == 0, r.output
    page = (out / "index.html").read_text()
    assert "<script>alert(1)" not in page
    assert "&lt;script&gt;alert(1)&lt;script&gt;" in page


def test_demo_writes_the_report(tmp_path):
    r = run("demo", "-o", tmp_path)
    assert r.exit_code == 0, r.output
    assert (tmp_path / "report" / "index.html").is_file() and "open " in r.output
    m = keyposer.load(tmp_path / "example.bvh")
    keys = json.loads((tmp_path / "keys.keys.json").read_text())["keyframes"]
    assert keyposer.load(tmp_path / "keys.bvh").n_frames == len(keys)
    assert keyposer.load(tmp_path / "rebuilt.bvh").n_frames == m.n_frames


CHROMIUM = shutil.which("chromium") or shutil.which("chromium-browser")


def _browser_or_skip():
    required = os.environ.get("KEYPOSER_REQUIRE_BROWSER") == "1"
    if CHROMIUM is None:
        if required:
            pytest.fail("KEYPOSER_REQUIRE_BROWSER=1 but no chromium on PATH (apt-get install chromium)")
        pytest.skip("no chromium on PATH: install Debian's chromium to run the browser test")
    try:
        from playwright.sync_api import sync_playwright
    except ImportError:
        if required:
            pytest.fail("KEYPOSER_REQUIRE_BROWSER=1 but playwright is not installed")
        pytest.skip("playwright is not installed")
    return sync_playwright


def test_viewer_in_headless_chromium(report_dir):
    sync_playwright = _browser_or_skip()
    errors: list[str] = []
    args = [
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
        "--disable-background-networking", "--disable-component-update", "--disable-sync",
    ]  # fmt: skip
    with sync_playwright() as p:
        browser = p.chromium.launch(executable_path=CHROMIUM, args=args)
        page = browser.new_page(viewport={"width": 1000, "height": 1400})
        page.on("console", lambda msg: errors.append(msg.text) if msg.type == "error" else None)
        page.on("pageerror", lambda exc: errors.append(str(exc)))
        page.goto((report_dir / "index.html").resolve().as_uri())
        page.wait_for_function("window.keyposerViewer !== undefined")
        canvas = page.locator("#viewer")
        before = canvas.screenshot()
        page.click("#play")
        page.wait_for_function("window.keyposerViewer.state.index > 5", timeout=10000)
        page.click("#play")  # pause
        after = canvas.screenshot()
        assert before != after, "the viewer did not draw anything new while playing"
        page.eval_on_selector("#frame", "el => { el.value = '200'; el.dispatchEvent(new Event('input')); }")
        assert page.inner_text("#frame-label").startswith("frame 200 ")
        page.keyboard.press(".")  # the next key-frame
        assert page.inner_text("#frame-label").endswith("key-frame")
        page.select_option("#mode", "overlay")
        page.eval_on_selector("#yaw", "el => { el.value = '120'; el.dispatchEvent(new Event('input')); }")
        ARTIFACTS.mkdir(exist_ok=True)
        page.screenshot(path=str(ARTIFACTS / "report-viewer.png"), full_page=True)
        browser.close()
    assert errors == [], errors


def test_the_viewer_of_a_long_motion_can_show_every_key(data):
    """Past MAX_VIEWER_FRAMES frames the viewer shows every n-th frame, and every key-frame."""
    from keyposer.report import MAX_VIEWER_FRAMES, viewer_data

    m = keyposer.load(data / "cmu_bvh__assimp_via_keenon_nimblephysics/01_03.bvh")
    assert m.n_frames > MAX_VIEWER_FRAMES
    keys = keyposer.extract(m, "uniform", count=333).keyframes  # mostly odd frames, off the stride
    d = viewer_data(m, keys)
    assert d["stride"] == 2 and set(keys) <= set(d["frames"]) and d["frames"][-1] == m.n_frames - 1
    assert d["frames"] == sorted(set(d["frames"]))


def test_a_rewritten_report_folder_keeps_no_stale_figure(data, tmp_path):
    out = tmp_path / "r"
    assert run("report", data / WALK, "-o", out, "--method", "isodata").exit_code == 0
    assert (out / "isodata-step1.png").is_file()
    assert run("report", data / WALK, "-o", out, "--method", "uniform", "--count", "9").exit_code == 0
    assert not (out / "isodata-step1.png").exists()
    page = (out / "index.html").read_text()
    assert str(data) not in page  # no absolute path of the input in the page


def test_the_report_offers_the_keys_as_gltf_when_the_unit_is_known(data, tmp_path):
    out = tmp_path / "r"
    r = run("report", data / WALK, "-o", out, "--unit", "cm", "--interpolation", "hermite", "--count", "9")
    assert r.exit_code == 0, r.output
    page = (out / "index.html").read_text()
    assert (out / "keys.glb").is_file() and 'href="keys.glb" download' in page and "(hermite)" in page
    assert run("report", data / WALK, "-o", out, "--count", "9").exit_code == 0  # unit unknown now
    assert not (out / "keys.glb").exists() and "give the file's unit" in (out / "index.html").read_text()


def test_every_compared_method_plays_as_the_report_asks(data, tmp_path):
    out = tmp_path / "r"
    r = run("report", data / WALK, "-o", out, "--count", "9", "--interpolation", "hermite", "--compare")
    assert r.exit_code == 0, r.output
    rows = (out / "summary.csv").read_text().splitlines()
    col = rows[0].split(",").index("interpolation")
    assert {line.split(",")[col] for line in rows[1:]} == {"hermite"} and len(rows) == 1 + len(
        keyposer.METHODS
    )
