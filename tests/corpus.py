"""Where the real motion files for tests and benchmarks live.

The project never copies them into its repository: they sit in
``../shared/data`` beside the checkout (``KEYPOSER_DATA`` overrides). The one
helper here finds that folder and fails loudly when it is missing, so a green
test run has really read real files.
"""

from __future__ import annotations

import os
import re
from dataclasses import dataclass
from pathlib import Path

from keyposer.io import find_motion_files

ENV_VAR = "KEYPOSER_DATA"

# AMC files whose skeleton lives in another folder (SOURCES.md says which), and
# those that have none anywhere (subject 03: never used for error figures).
ASF_ELSEWHERE = {
    "cmu_asfamc__Visdoom_mocapPlayer/02_02-walk.amc": "cmu_asfamc__taiyoshoe_MotionCapturePy/02.asf",
    "cmu_asfamc__Visdoom_mocapPlayer/49_08_cartwheel.amc": "cmu_asfamc__SheffieldML_GPmat/49.asf",
}
NO_SKELETON = {
    "cmu_asfamc__Visdoom_mocapPlayer/03_01-walk on uneven terrain.amc",
    "cmu_asfamc__Visdoom_mocapPlayer/03_03-walk on uneven terrain.amc",
    "cmu_asfamc__Visdoom_mocapPlayer/03_04-walk on uneven terrain.amc",
}


class DataMissing(RuntimeError):
    """The shared motion data folder is not where it should be."""


def data_dir() -> Path:
    """The shared data folder: ``$KEYPOSER_DATA``, else ``shared/data`` beside a parent folder."""
    env = os.environ.get(ENV_VAR)
    if env:
        path = Path(env)
        if not (path / "SOURCES.md").is_file():
            raise DataMissing(f"{ENV_VAR}={env} is not the shared data folder (no SOURCES.md there)")
        return path
    starts = [Path.cwd(), Path(__file__).resolve().parent]
    for start in starts:
        for folder in [start, *start.parents]:
            candidate = folder / "shared" / "data"
            if (candidate / "SOURCES.md").is_file():
                return candidate
    raise DataMissing(
        "the shared motion data (../shared/data with SOURCES.md) was not found; "
        f"put it beside the checkout or set {ENV_VAR}"
    )


@dataclass(frozen=True)
class DataFile:
    """A motion file of the shared data, with its skeleton and its SOURCES.md facts."""

    path: Path
    relative: str
    asf: Path | None
    frames: int | None
    notes: str

    @property
    def format(self) -> str:
        return {".bvh": "bvh", ".amc": "asf/amc", ".c3d": "c3d"}[self.path.suffix.lower()]


def _sources_table(root: Path) -> dict[str, tuple[int | None, str]]:
    """``relative path -> (frames, notes)`` from the SOURCES.md tables."""
    facts = {}
    row = re.compile(r"^\|\s*`([^`]+)`\s*\|(.*)\|\s*$")
    for line in (root / "SOURCES.md").read_text(encoding="utf-8").splitlines():
        m = row.match(line)
        if not m:
            continue
        cells = [c.strip() for c in m.group(2).split("|")]
        frames = int(cells[3]) if len(cells) > 3 and cells[3].isdigit() else None
        facts[m.group(1)] = (frames, cells[-1] if cells else "")
    return facts


def motion_files(root: Path | None = None, with_skeleton_only: bool = True) -> list[DataFile]:
    """Every BVH, AMC and C3D file of the shared data, sorted by path."""
    root = root or data_dir()
    facts = _sources_table(root)
    out = []
    for path in find_motion_files([root]):
        rel = path.relative_to(root).as_posix()
        if with_skeleton_only and rel in NO_SKELETON:
            continue
        asf = root / ASF_ELSEWHERE[rel] if rel in ASF_ELSEWHERE else None
        frames, notes = facts.get(rel, (None, ""))
        out.append(DataFile(path, rel, asf, frames, notes))
    return out
