"""The corpus benchmark: every method on every motion at several key ratios.

Used by ``keyposer bench DIR...`` and by ``make bench`` (which runs it on the
shared data and writes ``docs/benchmarks.md``). Errors are compared as % of
body height so that files of different units and sizes compare; summaries use
the geometric mean over files of each method's ratio to ``optimal``.
"""

from __future__ import annotations

import csv
import io
import platform
import sys
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .api import extract
from .errors import MotionFileError
from .io import find_asf, load
from .methods import METHODS
from .metrics import Evaluator

RATIOS = (0.02, 0.05, 0.1)


@dataclass
class Corpus:
    """Motion files to benchmark (with their skeletons), and what was left out."""

    files: list[tuple[Path, Path | None]]
    skipped: list[str] = field(default_factory=list)


def discover(folders: list[Path] | tuple[Path, ...]) -> tuple[list[tuple[Path, Path | None]], list[str]]:
    """Every .bvh and .amc below ``folders``; AMC files without a skeleton are skipped."""
    files, skipped = [], []
    for folder in folders:
        for path in sorted(Path(folder).rglob("*")):
            suffix = path.suffix.lower()
            if suffix == ".bvh":
                files.append((path, None))
            elif suffix == ".amc":
                try:
                    files.append((path, find_asf(path)))
                except MotionFileError as e:
                    skipped.append(str(e))
    return files, skipped


@dataclass
class Report:
    rows: list[dict[str, Any]]
    skipped: list[str]
    seconds: float
    methods: list[str]
    ratios: list[float]


def run_file(path: Path, asf: Path | None, ratios, methods, label: str | None = None) -> list[dict[str, Any]]:
    motion = load(path, asf=asf)
    evaluator = Evaluator(motion)
    rows = []
    for ratio in ratios:
        for name in methods:
            res = extract(motion, name, ratio=ratio)
            m = evaluator.evaluate(res.keyframes)
            rows.append(
                {
                    "file": label or str(path),
                    "frames": motion.n_frames,
                    "fps": motion.fps,
                    "ratio": ratio,
                    "method": name,
                    "key_count": m["key_count"],
                    "mean_error_pct": m["mean_position_error_percent_height"],
                    "max_frame_error_pct": m["max_frame_position_error_percent_height"],
                    "mean_error_mm": m.get("mean_position_error_mm"),
                    "angle_deg": m["mean_angle_error_deg"],
                    "seconds": res.seconds,
                    "keys_per_second": m["key_count"] / max(motion.duration, 1e-9),
                }
            )
    return rows


def run_corpus(
    files: list[tuple[Path, Path | None]],
    ratios=RATIOS,
    methods: list[str] | None = None,
    progress: bool = False,
    skipped: list[str] | None = None,
    root: Path | None = None,
) -> Report:
    from tqdm import tqdm

    methods = list(methods or METHODS)
    rows: list[dict[str, Any]] = []
    skipped = list(skipped or [])
    start = time.perf_counter()
    for path, asf in tqdm(files, desc="files", disable=not (progress and sys.stderr.isatty())):
        label = path.relative_to(root).as_posix() if root else str(path)
        try:
            rows += run_file(path, asf, ratios, methods, label)
        except MotionFileError as e:
            skipped.append(str(e))
    return Report(rows, skipped, time.perf_counter() - start, methods, list(ratios))


def geomean(values) -> float:
    v = np.asarray(list(values), dtype=np.float64)
    return float(np.exp(np.mean(np.log(v)))) if len(v) else float("nan")


def summary(report: Report, reference: str = "optimal") -> list[dict[str, Any]]:
    """Per ratio and method: mean error, ratio to the reference, and timing."""
    out = []
    for ratio in report.ratios:
        by = {}
        for r in report.rows:
            if r["ratio"] == ratio:
                by.setdefault(r["method"], {})[r["file"]] = r
        ref = by.get(reference, {})
        for name in report.methods:
            rows = by.get(name, {})
            files = [f for f in rows if f in ref and ref[f]["mean_error_pct"] > 0]
            err_ratios = [rows[f]["mean_error_pct"] / ref[f]["mean_error_pct"] for f in files]
            time_ratios = [rows[f]["seconds"] / ref[f]["seconds"] for f in files if ref[f]["seconds"] > 0]
            out.append(
                {
                    "ratio": ratio,
                    "method": name,
                    "files": len(rows),
                    "mean_error_pct": float(np.mean([r["mean_error_pct"] for r in rows.values()])),
                    "max_frame_error_pct": float(np.mean([r["max_frame_error_pct"] for r in rows.values()])),
                    "error_vs_ref": geomean(err_ratios),
                    "worst_error_vs_ref": max(err_ratios) if err_ratios else float("nan"),
                    "seconds": float(np.sum([r["seconds"] for r in rows.values()])),
                    "time_vs_ref": geomean(time_ratios),
                }
            )
    return out


def markdown(report: Report, command: str) -> str:
    out = io.StringIO()
    w = out.write
    w("# Benchmarks: key-frame methods on the shared motion corpus\n\n")
    w(f"Produced by `{command}` on {platform.machine()} ({platform.python_version()}), ")
    w(f"{len({r['file'] for r in report.rows})} motion files, {report.seconds:.0f} s in all.\n\n")
    w("Errors are mean per-joint position errors of the slerp reconstruction, in **% of body height**; ")
    w("`worst frame` is the mean over files of each file's worst frame. Ratios to `optimal` are geometric ")
    w("means over files; time is key-frame selection only (after parsing), summed over files.\n\n")
    w("## Summary\n\n")
    w(
        "| keys | method | mean error (% height) | worst frame (% height) | error / optimal (geo-mean) | worst file / optimal | selection s | time / optimal |\n"
    )
    w("|---|---|---|---|---|---|---|---|\n")
    for s in summary(report):
        w(
            f"| {s['ratio']:.0%} | {s['method']} | {s['mean_error_pct']:.3f} | {s['max_frame_error_pct']:.3f} | "
            f"{s['error_vs_ref']:.3f} | {s['worst_error_vs_ref']:.3f} | {s['seconds']:.2f} | {s['time_vs_ref']:.3f} |\n"
        )
    w("\n## Per file\n\n")
    files = sorted({r["file"] for r in report.rows})
    for f in files:
        rows = [r for r in report.rows if r["file"] == f]
        w(f"### `{f}`\n\n{rows[0]['frames']} frames at {rows[0]['fps']:g} fps\n\n")
        w(
            "| keys | method | count | mean error (% h) | worst frame (% h) | mean error (mm) | angle (deg) | keys/s | select ms |\n"
        )
        w("|---|---|---|---|---|---|---|---|---|\n")
        for r in rows:
            mm = f"{r['mean_error_mm']:.2f}" if r["mean_error_mm"] is not None else "-"
            w(
                f"| {r['ratio']:.0%} | {r['method']} | {r['key_count']} | {r['mean_error_pct']:.3f} | "
                f"{r['max_frame_error_pct']:.3f} | {mm} | {r['angle_deg']:.2f} | {r['keys_per_second']:.2f} | "
                f"{r['seconds'] * 1000:.1f} |\n"
            )
        w("\n")
    if report.skipped:
        w("## Not benchmarked\n\n")
        for s in report.skipped:
            w(f"- {s}\n")
    return out.getvalue()


def write_reports(report: Report, md_path: Path, csv_path: Path | None, command: str) -> None:
    from .io.atomic import atomic_write_text

    atomic_write_text(md_path, markdown(report, command))
    if csv_path:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(report.rows[0]) if report.rows else ["file"])
        writer.writeheader()
        writer.writerows(report.rows)
        atomic_write_text(csv_path, buf.getvalue())
