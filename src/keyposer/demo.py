"""``keyposer demo``: the built-in example motion through everything a user's file goes through."""

from __future__ import annotations

import csv
from collections.abc import Callable
from pathlib import Path

import numpy as np

from .api import extract
from .io import save_bvh
from .io.bvh import read_bvh
from .methods import DEFAULT_METHOD, METHODS
from .metrics import Evaluator
from .report import reduce_motion, write_report
from .request import Request
from .synthetic import example_motion

LABELS = {"isodata": "isodata (the paper)", DEFAULT_METHOD: f"{DEFAULT_METHOD} (default)"}


def run_demo(out_dir: Path, echo: Callable[[str], object] = print) -> None:
    """Write the example motion, its report (every method compared), key poses and rebuilt motion."""
    out_dir.mkdir(parents=True, exist_ok=True)
    example = out_dir / "example.bvh"
    save_bvh(example_motion(), example)
    motion = read_bvh(example, unit="cm")  # from here on, exactly what a user's file goes through
    echo(
        f"example motion: {motion.n_frames} frames at {motion.fps:g} fps ({motion.duration:.1f} s), "
        f"{motion.n_joints} joints"
    )
    result = write_report(motion, out_dir / "report", Request(), with_others=True)
    reduce_motion(motion, result, out_dir / "keys.bvh", out_dir / "rebuilt.bvh")
    echo(f"{result.method} chose {result.count} key-frames: {' '.join(map(str, result.keyframes))}")
    with (out_dir / "report" / "summary.csv").open(encoding="utf-8") as f:
        rows = list(csv.DictReader(f))
    evaluator = Evaluator(motion)
    echo(f"\nevery method at {result.count} key-frames (mean position error in mm):")
    echo(f"  {'method':24s} {'slerp':>8s} {'worst frame':>12s} {'hermite':>8s} {'select ms':>10s}")
    for r in rows:
        keys = np.array([int(k) for k in r["keyframes"].split()])
        spec = METHODS[r["method"]]
        if spec.chooses_for_playback:  # its keys chosen for the curves that play them
            keys = extract(
                motion, Request.create(spec.name, count=result.count, interpolation="hermite")
            ).keyframes
        hermite = evaluator.evaluate(keys, "hermite").mean_position_error * (motion.mm_per_unit or 1.0)
        echo(
            f"  {LABELS.get(r['method'], r['method']):24s} {float(r['mean_position_error_mm']):8.2f} "
            f"{float(r['max_frame_position_error_mm']):12.2f} {hermite:8.2f} {float(r['selection_seconds']) * 1000:10.1f}"
        )
    echo(
        "  (slerp: whole poses joined by slerp; hermite: curves with fitted tangents through the keys, "
        "which near-optimal and optimal choose for them, at the same count; the others' own keys)"
    )
    echo(
        "  (optimal is optimal for its proxy, squared linear interpolation of positions, not for this error)"
    )
    echo(f"\nopen {out_dir / 'report' / 'index.html'} in a browser (viewer, figures, summary)")
    echo(
        f"also written: {example} (the motion), {out_dir / 'keys.bvh'} (the key poses as a pose list), "
        f"{out_dir / 'rebuilt.bvh'} (the motion rebuilt from them), {out_dir / 'report' / 'keys.glb'} "
        "(the keys as a glTF animation at their own times)"
    )
