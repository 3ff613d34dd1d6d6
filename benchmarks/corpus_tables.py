"""The project's own corpus tables, on top of ``keyposer.bench``: near-optimal against its
targets, the ISODATA rules under each reading of METHOD.md, and the counts the methods choose
themselves (with a frame-rate check). Used by ``benchmarks/run.py`` for ``docs/benchmarks.md``.
"""

from __future__ import annotations

import io
import math
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from keyposer import Evaluator, Motion, extract
from keyposer.bench import BenchReport, by_method, geomean
from keyposer.methods.isodata import IsodataDiagnostics
from keyposer.methods.isodata import Options as IsodataOptions
from keyposer.playback import double_rate


@dataclass
class CorpusTables:
    """Per-motion rows of the extra tables, filled by :meth:`add` (a ``per_motion`` hook of run_corpus)."""

    descriptions: dict[str, str] = field(default_factory=dict)
    readings: list[dict[str, Any]] = field(default_factory=list)
    own: list[dict[str, Any]] = field(default_factory=list)
    smooth: list[dict[str, Any]] = field(default_factory=list)

    def add(self, motion: Motion, evaluator: Evaluator, label: str) -> None:
        if motion.n_frames >= 10:
            self.readings += isodata_readings(motion, evaluator, label)
            self.own.append(own_counts(motion, evaluator, label, self.descriptions.get(label, label)))
            self.smooth += smooth_keys(motion, evaluator, label)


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
        res = extract(motion, "isodata", options=reading)
        p = res.diagnostics
        assert isinstance(p, IsodataDiagnostics)
        if p.K is None:
            continue
        uni = extract(motion, "uniform", count=res.count)
        out.append(
            {
                "file": label,
                "reading": _reading_label(reading["spread"], reading["reset"]),
                "key_count": res.count,
                "keys_per_second": res.count / max(motion.duration, 1e-9),
                "iterations": p.iterations,
                "splits": p.splits,
                "merges": p.merges,
                "absorptions": p.absorptions,
                "resets": p.resets,
                "boundary_moves": p.boundary_moves,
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
        "near_error_pct": evaluator.evaluate(near.keyframes).to_dict()["mean_position_error_percent_height"],
        "near_seconds": near.seconds,
        "double_rate_kps_ratio": (near_fast.count / max(fast.duration, 1e-9)) / (near.count / dur),
        "double_rate_within_2_frames": float(np.mean(nearest * motion.fps <= 2 + 1e-9)),
    }


SMOOTH_RATIOS = (0.02, 0.05, 0.1)
TIMING_REPEATS = 3  # runs of each selection timed for the hermite / slerp time ratio
POLISH = {"polish": 1}  # near-optimal's played-error polish, measured against none


def smooth_keys(motion, evaluator, label: str) -> list[dict[str, Any]]:
    """Issue 14's measures: near-optimal's keys played by hermite against slerp, at k and 2k keys."""
    out = []
    h = evaluator.height
    for ratio in SMOOTH_RATIOS:
        keys = extract(motion, "near-optimal", ratio=ratio).keyframes
        if len(keys) < 3:
            continue
        double = extract(motion, "near-optimal", count=min(motion.n_frames, 2 * len(keys))).keyframes
        slerp_time = hermite_time = math.inf
        for _ in range(TIMING_REPEATS):  # interleaved, best of each: this machine is shared
            slerp_time = min(slerp_time, extract(motion, "near-optimal", count=len(keys)).seconds)
            chosen = extract(motion, "near-optimal", count=len(keys), interpolation="hermite")
            hermite_time = min(hermite_time, chosen.seconds)
        slerp, hermite = evaluator.evaluate(keys, "slerp"), evaluator.evaluate(keys, "hermite")
        slerp2 = evaluator.evaluate(double, "slerp")
        chosen_metrics = evaluator.evaluate(chosen.keyframes, "hermite")
        polished = {
            model: extract(motion, "near-optimal", count=len(keys), interpolation=model, options=POLISH)
            for model in ("slerp", "hermite")
        }
        out.append(
            {
                "file": label,
                "ratio": ratio,
                "keys": len(keys),
                "slerp": slerp.mean_position_error / h,
                "hermite": hermite.mean_position_error / h,
                "slerp_2k": slerp2.mean_position_error / h,
                "slerp_worst": slerp.max_frame_position_error / h,
                "hermite_worst": hermite.max_frame_position_error / h,
                "chosen": chosen_metrics.mean_position_error / h,
                "chosen_worst": chosen_metrics.max_frame_position_error / h,
                "chosen_time_ratio": hermite_time / max(slerp_time, 1e-9),
                "slerp_polished": evaluator.mean_error(polished["slerp"].keyframes) / h,
                "slerp_polished_time_ratio": polished["slerp"].seconds / max(slerp_time, 1e-9),
                "hermite_polished": evaluator.mean_error(polished["hermite"].keyframes, "hermite") / h,
                "hermite_polished_time_ratio": polished["hermite"].seconds / max(slerp_time, 1e-9),
            }
        )
    return out


def near_optimal_targets(report: BenchReport, name: str = "near-optimal") -> list[dict[str, Any]]:
    """Issue-5 targets per ratio: error vs optimal, share of files beating curve/uniform, worst frame."""
    out = []
    for ratio in report.ratios:
        by = by_method(report, ratio)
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


def sections(report: BenchReport, tables: CorpusTables) -> str:
    """The Markdown of the extra tables, to go after the summary."""
    out = io.StringIO()
    w = out.write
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
    if tables.readings:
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
        for reading in dict.fromkeys(r["reading"] for r in tables.readings):
            rows = [r for r in tables.readings if r["reading"] == reading]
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
        for r in tables.readings:
            if r["reading"] == default:
                w(
                    f"| `{r['file']}` | {r['key_count']} | {r['keys_per_second']:.2f} | {r['iterations']} | {r['splits']} | "
                    f"{r['merges']} | {r['absorptions']} | {r['resets']} | {r['boundary_moves']} | {r['error_vs_uniform']:.3f} |\n"
                )
    if tables.own:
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
        for r in sorted(tables.own, key=lambda r: r["near_keys_per_second"]):
            w(
                f"| `{r['file']}` | {r['description']} | {r['fps']:g} | {r['frames']} | {r['isodata_keys_per_second']:.2f} | "
                f"{r['near_keys_per_second']:.2f} | {r['near_error_pct']:.3f} | {r['double_rate_kps_ratio']:.3f} | "
                f"{r['double_rate_within_2_frames']:.0%} |\n"
            )
        ratios = [r["double_rate_kps_ratio"] for r in tables.own]
        within = [r["double_rate_within_2_frames"] for r in tables.own]
        w(
            f"\nAt twice the rate: keys/s ratio {min(ratios):.3f} to {max(ratios):.3f}; keys within two frames: "
            f"{np.mean(within):.0%} on average, all of them on {sum(x >= 1 for x in within)} of {len(within)} files.\n"
        )
    if tables.smooth:
        w("\n## Smooth keys: the same keys played by hermite (issue 14)\n\n")
        w(
            "`near-optimal`'s keys played back by the cubic Hermite model with fitted tangents, against slerp "
            "`near-optimal` at the same keys and at twice the keys (equal stored numbers: a hermite key stores a "
            "tangent per channel too). *slerp keys*: chosen for slerp; *hermite keys*: `near-optimal "
            "--interpolation hermite`, chosen for the curve. Ratios are geometric means over files; shares count "
            "files. Targets (issue 14): hermite / slerp <= 0.35; worst frame below slerp's on >= 90%; hermite(k) "
            "no worse than slerp(2k); selection within 3x of slerp near-optimal's time (each timed 3 times, "
            "interleaved, best of each; the median over files of the ratio).\n\n"
        )
        w(
            "| keys | files | hermite / slerp (slerp keys) | hermite / slerp (hermite keys) | hermite keys / slerp keys, "
            "played by hermite | hermite keys worse than slerp keys, played by hermite | hermite worst frame below "
            "slerp's (slerp keys / hermite keys) | hermite(k) / slerp(2k) (hermite keys) | "
            "hermite(k) better than slerp(2k) | hermite selection time / slerp's (median; files within 3x) |\n"
        )
        w("|---|---|---|---|---|---|---|---|---|---|\n")
        for ratio in SMOOTH_RATIOS:
            rows = [r for r in tables.smooth if r["ratio"] == ratio and r["slerp"] > 0 and r["slerp_2k"] > 0]
            if not rows:
                continue
            w(
                f"| {ratio:.0%} | {len(rows)} | {geomean([r['hermite'] / r['slerp'] for r in rows]):.3f} | "
                f"{geomean([max(r['chosen'], 1e-300) / r['slerp'] for r in rows]):.3f} | "
                f"{geomean([max(r['chosen'], 1e-300) / max(r['hermite'], 1e-300) for r in rows]):.3f} | "
                f"{np.mean([r['chosen'] > r['hermite'] * (1 + 1e-9) for r in rows]):.0%} | "
                f"{np.mean([r['hermite_worst'] < r['slerp_worst'] for r in rows]):.0%} / "
                f"{np.mean([r['chosen_worst'] < r['slerp_worst'] for r in rows]):.0%} | "
                f"{geomean([max(r['chosen'], 1e-300) / r['slerp_2k'] for r in rows]):.3f} | "
                f"{np.mean([r['chosen'] < r['slerp_2k'] for r in rows]):.0%} | "
                f"{np.median([r['chosen_time_ratio'] for r in rows]):.1f}x; "
                f"{np.mean([r['chosen_time_ratio'] <= 3 for r in rows]):.0%} |\n"
            )
        w(
            "\n`near-optimal --set polish=1` (one sweep of key moves judged by the played error, "
            "`solvers/polish.py`) against no polish at the same count; time against unpolished slerp "
            "near-optimal's (one run each, median over files):\n\n"
            "| keys | files | slerp: polished / not | slerp polished: time | hermite (hermite keys): polished / not "
            "| hermite polished / slerp near-optimal | hermite polished: time |\n|---|---|---|---|---|---|---|\n"
        )
        for ratio in SMOOTH_RATIOS:
            rows = [r for r in tables.smooth if r["ratio"] == ratio and r["slerp"] > 0 and r["chosen"] > 0]
            if rows:
                w(
                    f"| {ratio:.0%} | {len(rows)} | {geomean([r['slerp_polished'] / r['slerp'] for r in rows]):.3f} | "
                    f"{np.median([r['slerp_polished_time_ratio'] for r in rows]):.1f}x | "
                    f"{geomean([max(r['hermite_polished'], 1e-300) / r['chosen'] for r in rows]):.3f} | "
                    f"{geomean([max(r['hermite_polished'], 1e-300) / r['slerp'] for r in rows]):.3f} | "
                    f"{np.median([r['hermite_polished_time_ratio'] for r in rows]):.1f}x |\n"
                )
        w(
            "\nThe five files of issue 14 at 5% (mean error / body height; Blender's Decimate column is issue 14's measurement):\n\n"
        )
        w(
            "| file | slerp | hermite (slerp keys) | hermite (hermite keys) | Blender Decimate (issue 14) |\n|---|---|---|---|---|\n"
        )
        for name, blender in ISSUE_14_BLENDER.items():
            rows = [r for r in tables.smooth if r["file"] == name and r["ratio"] == 0.05]
            if rows:
                r = rows[0]
                w(
                    f"| `{name}` | {r['slerp']:.2e} | {r['hermite']:.2e} | {r['chosen']:.2e} | {blender:.1e} |\n"
                )
    return out.getvalue()


ISSUE_14_BLENDER = {
    "cmu_bvh__facebookresearch_fairmotion/01_01.bvh": 2.8e-3,
    "cmu_bvh__assimp_via_keenon_nimblephysics/01_03.bvh": 9.4e-3,
    "cmu_bvh__yuki-koyama_bvh11/131_01.bvh": 2.5e-3,
    "bandai_namco__BandaiNamcoResearchInc_Bandai-Namco-Research-Motiondataset/dataset-1_dance-short_normal_001.bvh": 3.9e-2,
    "cmu_bvh__SheffieldML_GPmat/10_01.bvh": 3.0e-3,
}
