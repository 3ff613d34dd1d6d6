"""``keyposer bench``: every method on every motion of some folders, at several key ratios.

Errors are compared as % of body height so that files of different units and
sizes compare; summaries use the geometric mean over files of each method's
ratio to ``optimal`` (the exact optimum of the interpolation proxy). The
project's own corpus tables (``make bench``, ``docs/benchmarks.md``) build on
this in ``benchmarks/``.
"""

from __future__ import annotations

import csv
import io
import platform
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .api import extract, measure
from .errors import MotionFileError
from .io import Reading
from .methods import METHODS
from .metrics import Evaluator
from .motion import AnyMotion
from .request import Request

#: Called once per motion that loaded, for tables of one's own: (motion, evaluator, label).
PerMotion = Callable[[AnyMotion, Evaluator, str], None]


@dataclass
class BenchReport:
    rows: list[dict[str, Any]]  # one per file, ratio and method (run_file)
    skipped: list[str]  # files that could not be read, with the reason
    seconds: float
    methods: list[str]
    ratios: list[float]
    command: str = ""
    extra: dict[str, Any] = field(default_factory=dict)


def run_file(
    motion: AnyMotion, evaluator: Evaluator, requests: list[Request], methods, label: str
) -> list[dict[str, Any]]:
    """Every method at every ratio on one motion: one row each."""
    rows = []
    for request in requests:
        for name in methods:
            res = extract(motion, request.with_method(name))
            m = measure(evaluator, res).to_dict()
            slide = m["foot_slide"]
            rows.append(
                {
                    "file": label,
                    "frames": motion.n_frames,
                    "fps": motion.fps,
                    "ratio": request.ratio,
                    "method": name,
                    "key_count": m["key_count"],
                    "mean_error_pct": m["mean_position_error_percent_height"],
                    "max_frame_error_pct": m["max_frame_position_error_percent_height"],
                    "mean_error_mm": m["mean_position_error_mm"],
                    "angle_deg": m["mean_angle_error_deg"],
                    "worst_point_error_pct": m["per_point"]["worst_point_error_percent_height"],
                    # planted feet: the reconstruction's contact speed (p95) over the original's own
                    "slide_p95_vs_original": None
                    if slide is None or not slide["original_speed_p95"] > 0
                    else slide["speed_p95"] / slide["original_speed_p95"],
                    "seconds": res.seconds,
                    "keys_per_second": m["key_count"] / max(motion.duration, 1e-9),
                }
            )
    return rows


def run_corpus(
    files: list[Path],
    requests: list[Request],
    reading: Reading = Reading(),
    methods: list[str] | None = None,
    progress: bool = False,
    label: Callable[[Path], str] = str,
    per_motion: PerMotion | None = None,
    asf_for: Callable[[Path], str | None] = lambda p: None,
) -> BenchReport:
    """The benchmark over ``files``: ``requests`` give the ratios (their method is replaced by each of ``methods``)."""
    from tqdm import tqdm

    methods = list(methods or METHODS)
    report = BenchReport([], [], 0.0, methods, [r.ratio for r in requests if r.ratio is not None])
    start = time.perf_counter()
    for path in tqdm(files, desc="files", disable=not (progress and sys.stderr.isatty())):
        name = label(path)
        try:
            asf = asf_for(path)
            motion = (replace(reading, asf=asf) if asf else reading).load(path)
            evaluator = Evaluator(motion)
            if not evaluator.height > 0:
                raise MotionFileError(path, "body height 0: errors in % of height cannot be compared")
            report.rows += run_file(motion, evaluator, requests, methods, name)
            if per_motion is not None:
                per_motion(motion, evaluator, name)
        except MotionFileError as e:
            report.skipped.append(str(e))
    report.seconds = time.perf_counter() - start
    return report


def geomean(values) -> float:
    v = np.asarray(list(values), dtype=np.float64)
    return float(np.exp(np.mean(np.log(v)))) if len(v) else float("nan")


def by_method(report: BenchReport, ratio: float) -> dict[str, dict[str, dict[str, Any]]]:
    """``{method: {file: row}}`` of one ratio."""
    by: dict[str, dict[str, dict[str, Any]]] = {}
    for r in report.rows:
        if r["ratio"] == ratio:
            by.setdefault(r["method"], {})[r["file"]] = r
    return by


def summary(report: BenchReport, reference: str = "optimal") -> list[dict[str, Any]]:
    """Per ratio and method: mean error, ratio to the reference, and timing."""
    out = []
    for ratio in report.ratios:
        by = by_method(report, ratio)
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
                    "worst_point_error_pct": float(
                        np.mean([r["worst_point_error_pct"] for r in rows.values()])
                    ),
                    "slide_vs_original": geomean(
                        r["slide_p95_vs_original"] for r in rows.values() if r["slide_p95_vs_original"]
                    ),
                    "error_vs_ref": geomean(err_ratios),
                    "worst_error_vs_ref": max(err_ratios) if err_ratios else float("nan"),
                    "seconds": float(np.sum([r["seconds"] for r in rows.values()])),
                    "time_vs_ref": geomean(time_ratios),
                }
            )
    return out


def _finite(value: float) -> str:
    return f"{value:.2f}" if np.isfinite(value) else "- (no contacts)"


def markdown(report: BenchReport, command: str, sections: str = "") -> str:
    """The summary table, then ``sections`` (tables of one's own), then one table per file."""
    out = io.StringIO()
    w = out.write
    n_files = len({r["file"] for r in report.rows})
    w("# Benchmarks: key-frame methods on a motion corpus\n\n")
    w(f"Produced by `{command}` on {platform.machine()} (Python {platform.python_version()}), ")
    w(f"{n_files} motion files, {report.seconds:.0f} s in all.\n\n")
    w("Errors are mean per-point position errors of the slerp reconstruction, in **% of body height**; ")
    w("`worst point` is the largest error of any point at any frame; `foot slide` is the 95th percentile ")
    w("of planted contact points' horizontal speed over the original's own (files with contacts); ")
    w(
        "`worst frame` is the mean over files of each file's worst frame. Ratios to `optimal` (the exact optimum "
    )
    w(
        "of the interpolation proxy: squared linear interpolation of positions, not the slerp error shown) are "
    )
    w("geometric means over files; time is key-frame selection only (after parsing), summed over files.\n\n")
    w("## Summary\n\n")
    w(
        "| keys | method | mean error (% height) | worst frame (% height) | worst point (% height) "
        "| foot slide p95 / original (geo-mean) | error / optimal (geo-mean) "
        "| worst file / optimal | selection s | time / optimal |\n"
    )
    w("|---|---|---|---|---|---|---|---|---|---|\n")
    for s in summary(report):
        w(
            f"| {s['ratio']:.0%} | {s['method']} | {s['mean_error_pct']:.3f} | {s['max_frame_error_pct']:.3f} | "
            f"{s['worst_point_error_pct']:.3f} | {_finite(s['slide_vs_original'])} | "
            f"{s['error_vs_ref']:.3f} | {s['worst_error_vs_ref']:.3f} | {s['seconds']:.2f} | {s['time_vs_ref']:.3f} |\n"
        )
    w(sections)
    w("\n## Per file\n\n")
    for f in sorted({r["file"] for r in report.rows}):
        rows = [r for r in report.rows if r["file"] == f]
        w(f"### `{f}`\n\n{rows[0]['frames']} frames at {rows[0]['fps']:g} fps\n\n")
        w(
            "| keys | method | count | mean error (% h) | worst frame (% h) | worst point (% h) "
            "| mean error (mm) | angle (deg) | slide p95 / original | keys/s | select ms |\n"
        )
        w("|---|---|---|---|---|---|---|---|---|---|---|\n")
        for r in rows:
            mm = f"{r['mean_error_mm']:.2f}" if r["mean_error_mm"] is not None else "-"
            angle = "-" if r["angle_deg"] is None else format(r["angle_deg"], ".2f")
            slide = "-" if r["slide_p95_vs_original"] is None else format(r["slide_p95_vs_original"], ".2f")
            w(
                f"| {r['ratio']:.0%} | {r['method']} | {r['key_count']} | {r['mean_error_pct']:.3f} | "
                f"{r['max_frame_error_pct']:.3f} | {r['worst_point_error_pct']:.3f} | {mm} | {angle} | {slide} | "
                f"{r['keys_per_second']:.2f} | {r['seconds'] * 1000:.1f} |\n"
            )
        w("\n")
    if report.skipped:
        w("## Not benchmarked\n\n")
        for reason in report.skipped:
            w(f"- {reason}\n")
    return out.getvalue()


def write_reports(report: BenchReport, md_path: Path, csv_path: Path | None, command: str) -> None:
    from .io.atomic import atomic_write_text

    atomic_write_text(md_path, markdown(report, command))
    if csv_path:
        buf = io.StringIO()
        writer = csv.DictWriter(buf, fieldnames=list(report.rows[0]) if report.rows else ["file"])
        writer.writeheader()
        writer.writerows(report.rows)
        atomic_write_text(csv_path, buf.getvalue())
