"""Build the Blender extension: ``make blender-extension`` writes ``build/blender/keyposer_reduce-VERSION.zip``.

Run by the Python of ``build/tools`` (it has pip, for ``pip download``); keyposer's wheel is built
by uv with ``.venv``'s locked build backend.

The zip holds the extension's modules (``blender/keyposer_reduce/``), its ``blender_manifest.toml``
and, as wheels, keyposer and what keyposer needs to choose keys that Blender does not bundle: scipy
and tqdm, at the versions of ``requirements/dev.lock``, for every platform that has a scipy wheel
(Linux x86-64, Windows x86-64, macOS arm64 and x86-64). NumPy is not bundled: an extension must not
replace Blender's own (1.26 in Blender 4.2 to 5.0), and keyposer runs on it.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
import sys
import tempfile
import zipfile
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
SOURCE = ROOT / "blender" / "keyposer_reduce"
LOCK = ROOT / "requirements" / "dev.lock"
BUNDLED = ("scipy", "tqdm")  # keyposer's requirements for choosing keys, besides numpy
# Blender's platform names and the wheel tags pip may pick for each (newest first)
PLATFORMS = {
    "linux-x64": [
        "manylinux_2_28_x86_64",
        "manylinux_2_27_x86_64",
        "manylinux_2_17_x86_64",
        "manylinux2014_x86_64",
    ],
    "windows-x64": ["win_amd64"],
    "macos-arm64": ["macosx_14_0_arm64", "macosx_12_0_arm64", "macosx_11_0_arm64"],
    "macos-x64": ["macosx_14_0_x86_64", "macosx_12_0_x86_64", "macosx_10_14_x86_64", "macosx_10_9_x86_64"],
}


def locked_version(package: str) -> str:
    """The version ``requirements/dev.lock`` pins for Python 3.11 (Blender's)."""
    for line in LOCK.read_text(encoding="utf-8").splitlines():
        m = re.match(rf"^{package}==([^\s;]+)(\s*;\s*(.*))?", line)
        if m and (m.group(3) is None or "< '3.12'" in m.group(3)):
            return m.group(1)
    raise SystemExit(f"{package} is not pinned in {LOCK}")


def keyposer_version() -> str:
    text = (ROOT / "src" / "keyposer" / "__init__.py").read_text(encoding="utf-8")
    return re.search(r'__version__ = "([^"]+)"', text).group(1)  # type: ignore[union-attr]


def download(package: str, version: str, tags: list[str], into: Path) -> Path | None:
    """The wheel of ``package==version`` for one platform (``tags``), or None where there is none."""
    cmd = [sys.executable, "-m", "pip", "download", "--quiet", "--disable-pip-version-check", "--no-deps",
           "--only-binary=:all:", "--python-version", "3.11", "--implementation", "cp", "-d", str(into)]  # fmt: skip
    for tag in tags:
        cmd += ["--platform", tag]
    subprocess.run([*cmd, f"{package}=={version}"], capture_output=True)  # no wheel: pip fails, none found
    name = package.replace("-", "_")
    return next((w for w in sorted(into.glob(f"{name}-{version}-*.whl")) if _fits(w.name, tags)), None)


def _fits(wheel: str, tags: list[str]) -> bool:
    """Whether the wheel file runs on one of ``tags`` (its platform tags, or ``any``)."""
    platforms = wheel[:-4].split("-")[-1].split(".")
    return platforms == ["any"] or any(tag in platforms for tag in tags)


def build(out: Path, platforms: list[str], uv: Path) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        stage = Path(tmp) / "keyposer_reduce"
        wheels = stage / "wheels"
        wheels.mkdir(parents=True)
        subprocess.run(  # keyposer's wheel, by uv with the locked build backend of .venv
            [str(uv), "build", "--quiet", "--wheel", "--no-build-isolation", "--python", str(ROOT / ".venv" / "bin" / "python"),
             "--out-dir", str(wheels), str(ROOT)],
            check=True,
        )  # fmt: skip
        for stray in wheels.iterdir():  # uv build leaves a .gitignore beside the wheel
            if stray.suffix != ".whl":
                stray.unlink()
        kept: list[str] = []
        for platform in platforms:
            got = [download(p, locked_version(p), PLATFORMS[platform], wheels) for p in BUNDLED]
            if all(got):
                kept.append(platform)
            else:
                print(
                    f"no wheels of {', '.join(p for p, w in zip(BUNDLED, got, strict=False) if not w)} for {platform}: left out"
                )
        for module in sorted(SOURCE.glob("*.py")):
            shutil.copy(module, stage / module.name)
        names = sorted(w.name for w in wheels.glob("*.whl"))
        version = keyposer_version()
        manifest = MANIFEST.format(
            version=version,
            platforms=", ".join(f'"{p}"' for p in kept),
            wheels=",\n  ".join(f'"./wheels/{n}"' for n in names),
        )
        (stage / "blender_manifest.toml").write_text(manifest, encoding="utf-8")
        target = out / f"keyposer_reduce-{version}.zip"
        with zipfile.ZipFile(target, "w", zipfile.ZIP_DEFLATED) as z:
            for path in sorted(stage.rglob("*")):
                if path.is_file():
                    z.write(path, path.relative_to(stage).as_posix())
    print(f"wrote {target} ({', '.join(kept)}; {len(names)} wheels)")
    return target


MANIFEST = """schema_version = "1.0.0"

id = "keyposer_reduce"
version = "{version}"
name = "keyposer"
tagline = "Reduce a mocap action to key poses on your own rig"
maintainer = "keyposer developers"
type = "add-on"
tags = ["Animation"]
blender_version_min = "4.2.0"
license = ["SPDX:MIT"]
platforms = [{platforms}]
wheels = [
  {wheels}
]
"""


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=ROOT / "build" / "blender")
    ap.add_argument(
        "--platforms", default=",".join(PLATFORMS), help="comma-separated: " + ", ".join(PLATFORMS)
    )
    ap.add_argument("--uv", type=Path, default=ROOT / "build" / "tools" / "bin" / "uv")
    args = ap.parse_args(argv)
    build(args.out, [p for p in args.platforms.split(",") if p], args.uv)
    return 0


if __name__ == "__main__":
    sys.exit(main())
