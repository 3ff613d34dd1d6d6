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
from .methods.isodata import Options as IsodataOptions
from .metrics import Evaluator
from .reconstruct import double_rate

RATIOS = (0.02, 0.05, 0.1)


def discover(folders: list[Path] | tuple[Path, ...]) -> tuple[list[tuple[Path, Path | None]], list[str]]:
    """Every .bvh, .amc and .c3d below ``folders``; AMC files without a skeleton are skipped."""
    files, skipped = [], []
    for folder in folders:
        for path in sorted(Path(folder).rglob("*")):
            suffix = path.suffix.lower()
            if suffix in (".bvh", ".c3d"):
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
    readings: list[dict[str, Any]] = field(default_factory=list)
    own: list[dict[str, Any]] = field(default_factory=list)


# The METHOD.md readings of the ISODATA rules that are published side by side.
READINGS = [
    {"spread": "axis", "reset": "centres"},
    {"spread": "joint-sum", "reset": "centres"},
    {"spread": "axis", "reset": "members"},
    {"spread": "joint-sum", "reset": "members"},
]


def _reading_label(spread: str, reset: str) -> str:
    return f"spread={spread}, reset={reset}"


def isodata_readings(motion, evaluator, label: str) -> list[dict[str, Any]]:
    """How often each ISODATA rule fires under each reading, and the error it gives."""
    out = []
    for reading in READINGS:
        res = extract(motion, "isodata", **reading)
        p = res.params
        if "K" not in p:
            continue
        uni = extract(motion, "uniform", count=res.count)
        out.append(
            {
                "file": label,
                "reading": _reading_label(reading["spread"], reading["reset"]),
                "key_count": res.count,
                "keys_per_second": res.count / max(motion.duration, 1e-9),
                "iterations": p["iterations"],
                "splits": p["splits"],
                "merges": p["merges"],
                "absorptions": p["absorptions"],
                "resets": p["resets"],
                "boundary_moves": p["boundary_moves"],
                "error_vs_uniform": evaluator.mean_error(res.keyframes)
                / max(evaluator.mean_error(uni.keyframes), 1e-300),
            }
        )
    return out


def own_counts(motion, evaluator, label: str, description: str) -> dict[str, Any]:
    """The parameter-free counts of isodata and near-optimal, and near-optimal's frame-rate check."""
    iso = extract(motion, "isodata")
    near = extract(motion, "near-optimal")
    fast = double_rate(motion)
    near_fast = extract(fast, "near-optimal")
    nearest = np.abs(near_fast.keyframes[:, None] / fast.fps - near.keyframes[None, :] / motion.fps).min(
        axis=1
    )
    dur = max(motion.duration, 1e-9)
    return {
        "file": label,
        "description": description,
        "fps": motion.fps,
        "frames": motion.n_frames,
        "isodata_keys_per_second": iso.count / dur,
        "near_keys": near.count,
        "near_keys_per_second": near.count / dur,
        "near_error_pct": evaluator.evaluate(near.keyframes)["mean_position_error_percent_height"],
        "near_seconds": near.seconds,
        "double_rate_kps_ratio": (near_fast.count / max(fast.duration, 1e-9)) / (near.count / dur),
        "double_rate_within_2_frames": float(np.mean(nearest * motion.fps <= 2 + 1e-9)),
    }


def run_file(motion, evaluator: Evaluator, ratios, methods, label: str) -> list[dict[str, Any]]:
    """Every method at every ratio on one motion: one row each."""
    rows = []
    for ratio in ratios:
        for name in methods:
            res = extract(motion, name, ratio=ratio)
            m = evaluator.evaluate(res.keyframes)
            rows.append(
                {
                    "file": label,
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
    descriptions: dict[str, str] | None = None,
    extras: bool = True,
) -> Report:
    """The benchmark over ``files``; ``extras`` adds the ISODATA readings and the own counts."""
    from tqdm import tqdm

    methods = list(methods or METHODS)
    report = Report([], list(skipped or []), 0.0, methods, list(ratios))
    start = time.perf_counter()
    for path, asf in tqdm(files, desc="files", disable=not (progress and sys.stderr.isatty())):
        label = path.relative_to(root).as_posix() if root else str(path)
        try:
            motion = load(path, asf=asf)
            evaluator = Evaluator(motion)
            report.rows += run_file(motion, evaluator, ratios, methods, label)
            if extras and motion.n_frames >= 10:
                report.readings += isodata_readings(motion, evaluator, label)
                desc = (descriptions or {}).get(label, Path(label).stem)
                report.own.append(own_counts(motion, evaluator, label, desc))
        except MotionFileError as e:
            report.skipped.append(str(e))
    report.seconds = time.perf_counter() - start
    return report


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


def near_optimal_targets(report: Report, name: str = "near-optimal") -> list[dict[str, Any]]:
    """Issue-5 targets per ratio: error vs optimal, share of files beating curve/uniform, worst frame."""
    out = []
    for ratio in report.ratios:
        by: dict[str, dict[str, dict[str, Any]]] = {}
        for r in report.rows:
            if r["ratio"] == ratio:
                by.setdefault(r["method"], {})[r["file"]] = r
        if name not in by or "optimal" not in by:
            continue
        files = [f for f in by[name] if by["optimal"][f]["mean_error_pct"] > 0]
        ratios = [by[name][f]["mean_error_pct"] / by["optimal"][f]["mean_error_pct"] for f in files]
        row = {
            "ratio": ratio,
            "method": name,
            "files": len(files),
            "error_vs_optimal": geomean(ratios),
            "worst_vs_optimal": max(ratios),
        }
        for other in ("curve", "uniform"):
            if other in by:
                ours = np.array([by[name][f]["mean_error_pct"] for f in files])
                theirs = np.array([by[other][f]["mean_error_pct"] for f in files])
                # A tie is the same selection: on a file so short that the count leaves no
                # choice (2 keys: the end frames), every method returns the same frames.
                tied = np.abs(ours - theirs) <= 1e-12 * np.maximum(ours, theirs)
                row[f"tied_{other}"] = int(tied.sum())
                row[f"below_{other}"] = (
                    float(np.mean((ours < theirs)[~tied])) if (~tied).any() else float("nan")
                )
        if "curve" in by:
            row["worst_frame_vs_curve"] = geomean(
                [by[name][f]["max_frame_error_pct"] / by["curve"][f]["max_frame_error_pct"] for f in files]
            )
        out.append(row)
    return out


def markdown(report: Report, command: str) -> str:
    out = io.StringIO()
    w = out.write
    n_files = len({r["file"] for r in report.rows})
    w("# Benchmarks: key-frame methods on the shared motion corpus\n\n")
    w(f"Produced by `{command}` on {platform.machine()} (Python {platform.python_version()}), ")
    w(f"{n_files} motion files, {report.seconds:.0f} s in all.\n\n")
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
    # optimal's own row: how far the exact optimum of the proxy gets on the same targets
    targets = near_optimal_targets(report) + near_optimal_targets(report, "optimal")
    targets.sort(key=lambda t: (t["ratio"], t["method"] == "optimal"))
    if targets:
        w("\n## near-optimal against its targets\n\n")
        w(
            "Targets: error within 1.05x of `optimal` (geometric mean), no file worse than 1.15x, below `curve` and "
        )
        w(
            "`uniform` on at least 90% of files, worst-frame error no higher than `curve`'s (geometric mean of the ratio <= 1). "
            "`optimal`'s rows show how far the exact optimum of the interpolation proxy itself gets on the same measures. "
            "Shares below `curve` and `uniform` leave out the files where both return the same frames (in brackets: a file "
            "so short that the count leaves no choice, such as 2 keys, the end frames, at 2% of a 100-frame file).\n\n"
        )
        w(
            "| keys | method | files | error / optimal (geo-mean) | worst file / optimal | files below curve | files below uniform | worst frame / curve (geo-mean) |\n"
        )
        w("|---|---|---|---|---|---|---|---|\n")
        for t in targets:
            w(
                f"| {t['ratio']:.0%} | {t['method']} | {t['files']} | {t['error_vs_optimal']:.4f} | {t['worst_vs_optimal']:.3f} | "
                f"{t.get('below_curve', float('nan')):.0%} ({t.get('tied_curve', 0)} tied) | "
                f"{t.get('below_uniform', float('nan')):.0%} ({t.get('tied_uniform', 0)} tied) | "
                f"{t.get('worst_frame_vs_curve', float('nan')):.3f} |\n"
            )
    if report.readings:
        w("\n## ISODATA: how often each rule fires, under each reading of METHOD.md\n\n")
        w(
            "Parameter-free runs on every motion. `files with splits` counts the motions on which the split rule "
        )
        w(
            "fired at least once (likewise merges); error is the geometric mean over files of isodata's mean error "
        )
        w("divided by uniform sampling's at the same key count (below 1: isodata is better).\n\n")
        w(
            "| reading | files | files with splits | files with merges | splits (mean) | merges (mean) | absorptions (mean) | threshold re-sets (mean) | keys/s (median) | error / uniform |\n"
        )
        w("|---|---|---|---|---|---|---|---|---|---|\n")
        for reading in dict.fromkeys(r["reading"] for r in report.readings):
            rows = [r for r in report.readings if r["reading"] == reading]
            w(
                f"| {reading} | {len(rows)} | {sum(r['splits'] > 0 for r in rows)} | {sum(r['merges'] > 0 for r in rows)} | "
                f"{np.mean([r['splits'] for r in rows]):.1f} | {np.mean([r['merges'] for r in rows]):.1f} | "
                f"{np.mean([r['absorptions'] for r in rows]):.1f} | {np.mean([r['resets'] for r in rows]):.1f} | "
                f"{np.median([r['keys_per_second'] for r in rows]):.2f} | {geomean([r['error_vs_uniform'] for r in rows]):.3f} |\n"
            )
        default = _reading_label(IsodataOptions().spread, IsodataOptions().reset)
        w(f"\nPer motion (the default reading, {default}):\n\n")
        w(
            "| file | keys | keys/s | iterations | splits | merges | absorptions | re-sets | boundary moves | error / uniform |\n"
        )
        w("|---|---|---|---|---|---|---|---|---|---|\n")
        for r in report.readings:
            if r["reading"] == default:
                w(
                    f"| `{r['file']}` | {r['key_count']} | {r['keys_per_second']:.2f} | {r['iterations']} | {r['splits']} | "
                    f"{r['merges']} | {r['absorptions']} | {r['resets']} | {r['boundary_moves']} | {r['error_vs_uniform']:.3f} |\n"
                )
    if report.own:
        w("\n## Key counts chosen without being asked\n\n")
        w(
            "`isodata` (the paper's rules) and `near-optimal` (fewest keys with RMS interpolation error within 1% "
        )
        w(
            "of body height). The last two columns are near-optimal on the same motion resampled to twice the frame "
        )
        w(
            "rate: its keys per second relative to the original, and the share of its keys that lie within two "
        )
        w("original frames of an original key.\n\n")
        w(
            "| file | motion | fps | frames | isodata keys/s | near-optimal keys/s | near-optimal error (% h) | 2x rate: keys/s ratio | 2x rate: keys within 2 frames |\n"
        )
        w("|---|---|---|---|---|---|---|---|---|\n")
        for r in sorted(report.own, key=lambda r: r["near_keys_per_second"]):
            w(
                f"| `{r['file']}` | {r['description']} | {r['fps']:g} | {r['frames']} | {r['isodata_keys_per_second']:.2f} | "
                f"{r['near_keys_per_second']:.2f} | {r['near_error_pct']:.3f} | {r['double_rate_kps_ratio']:.3f} | "
                f"{r['double_rate_within_2_frames']:.0%} |\n"
            )
        ratios = [r["double_rate_kps_ratio"] for r in report.own]
        within = [r["double_rate_within_2_frames"] for r in report.own]
        w(
            f"\nAt twice the rate: keys/s ratio {min(ratios):.3f} to {max(ratios):.3f}; keys within two frames: "
            f"{np.mean(within):.0%} on average, all of them on {sum(x >= 1 for x in within)} of {len(within)} files.\n"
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
                f"{r['max_frame_error_pct']:.3f} | {mm} | {'-' if r['angle_deg'] is None else format(r['angle_deg'], '.2f')} | {r['keys_per_second']:.2f} | "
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
