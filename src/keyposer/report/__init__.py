"""What people take away: the reduced BVH and a self-contained HTML report.

``write_report`` writes a folder that opens from disk with no network access:
``index.html``, ``viewer.js`` and ``data.js`` (the skeleton viewer and its
data), ``keys.json``, ``summary.csv`` and PNG figures.
"""

from __future__ import annotations

import base64
import html
import json
import sys
from dataclasses import replace
from importlib.resources import files
from pathlib import Path
from typing import Any

import numpy as np

from ..api import Comparison, Result, compare, extract, measure
from ..errors import MotionFileError
from ..io.atomic import atomic_write_text
from ..io.bvh import write_bvh
from ..keys_file import keys_document, write_json
from ..methods import METHODS
from ..methods.isodata import IsodataDiagnostics
from ..metrics import Evaluator, Metrics, error_unit
from ..motion import AnyMotion, MarkerMotion
from ..playback import reconstruct
from ..request import Request
from ..summary import summary_row, to_csv
from .figures import (
    display_points,
    error_over_time,
    isodata_step1,
    playback,
    point_errors,
    pose_sheet,
    skeleton_edges,
)

MAX_VIEWER_FRAMES = 2400  # longer motions are shown every n-th frame in the viewer


GLTF_SUFFIXES = (".glb", ".gltf")


def reduce_motion(motion: AnyMotion, result: Result, out: Path, reconstructed: Path | None = None) -> None:
    """The key poses as a file of their own (``out``), its companion ``.keys.json``, and
    optionally the full-length motion rebuilt from them (``reconstructed``, BVH), played as
    the request says (slerp, or hermite with the result's tangents).

    ``out`` ending in ``.glb`` or ``.gltf``: an animation with the keys at their own times
    (``io/gltf.py``); in ``.bvh``: the key poses one after another, a pose list.
    """
    if out.suffix.lower() in GLTF_SUFFIXES:
        from ..io.gltf import write_gltf

        write_gltf(motion, out, result.keyframes, result.request.interpolation, result.tangents)
    elif isinstance(motion, MarkerMotion):
        raise MotionFileError(
            motion.source, "C3D markers have no skeleton to write as BVH: write .glb instead"
        )
    else:
        write_bvh(motion, out, frames=result.keyframes)
    write_json(out.with_suffix(".keys.json"), keys_document(motion, result))
    if reconstructed is not None:
        if isinstance(motion, MarkerMotion):
            raise MotionFileError(motion.source, "C3D markers have no skeleton to write as BVH")
        rebuilt = reconstruct(motion, result.keyframes, result.request.interpolation, result.tangents)
        write_bvh(rebuilt, reconstructed)


def _float32_b64(a: np.ndarray) -> str:
    return base64.b64encode(np.ascontiguousarray(a, dtype="<f4").tobytes()).decode("ascii")


def viewer_data(
    motion: AnyMotion, keyframes: np.ndarray, interpolation: str = "slerp", tangents: np.ndarray | None = None
) -> dict[str, Any]:
    """What the viewer plays: positions of the original and the rebuilt motion."""
    stride = max(1, int(np.ceil(motion.n_frames / MAX_VIEWER_FRAMES)))
    # every n-th frame of a long motion, and always every key-frame and the last frame
    frames = np.union1d(np.arange(0, motion.n_frames, stride), np.append(keyframes, motion.n_frames - 1))
    original = display_points(motion[frames])
    rebuilt = display_points(reconstruct(motion, keyframes, interpolation, tangents)[frames])
    height = motion.height()
    grid = 500.0 / motion.mm_per_unit if motion.mm_per_unit else height / 4
    return {
        "fps": motion.fps,
        "stride": stride,
        "frames": frames.tolist(),
        "total_frames": motion.n_frames,
        "points": int(original.shape[1]),
        "bones": [list(e) for e in skeleton_edges(motion)],
        "dots": isinstance(motion, MarkerMotion),
        "names": list(motion.point_names if isinstance(motion, MarkerMotion) else motion.joint_names),
        "keys": [int(k) for k in keyframes],
        "height": height,
        "floor": float(original[..., 1].min()),
        "centre_point": 0 if isinstance(motion, MarkerMotion) else motion.body_root,
        "grid": grid,
        "grid_label": "0.5 m" if motion.mm_per_unit else "a quarter of the body height",
        "original": _float32_b64(original),
        "reconstructed": _float32_b64(rebuilt),
    }


def write_report(
    motion: AnyMotion,
    out_dir: Path,
    request: Request,
    with_others: bool = False,
    progress: bool = True,
) -> Result:
    """Choose key-frames as ``request`` asks and write the report folder; returns the result.

    ``with_others``: every other method at the same key count, in the table and the error plot.
    """
    from tqdm import tqdm

    out_dir = Path(out_dir)
    out_dir.mkdir(parents=True, exist_ok=True)
    others = [m for m in METHODS if m != request.method] if with_others else []
    steps = tqdm(
        total=4 + len(others), desc="report", disable=not (progress and sys.stderr.isatty()), leave=False
    )
    result = extract(motion, request, progress=progress)
    evaluator = Evaluator(motion)
    rows = [Comparison(result, measure(evaluator, result))]
    steps.update()
    same_count = replace(request, count=result.count, ratio=None, max_error=None)  # same playback and pins
    for name in others:  # every other method at the same key count
        rows += compare(motion, same_count, methods=[name], evaluator=evaluator)
        steps.update()
    curves = {r.result.method: r.metrics.per_frame for r in rows}
    keys = {r.result.method: r.result.keyframes for r in rows}
    _remove_stale_figures(out_dir)
    figures = [("error.png", "Reconstruction error per frame")]
    error_over_time(
        motion, curves, keys, out_dir / "error.png", request.method, request.interpolation, evaluator.contacts
    )
    pose_sheet(motion, result.keyframes, out_dir / "poses.png", request.method)
    figures.append(("poses.png", "Key poses"))
    point_errors(motion, rows[0].metrics, result.keyframes, out_dir / "joint-errors.png", request.method)
    figures.append(("joint-errors.png", "Error of each joint (or marker) over time"))
    diag = result.diagnostics
    if isinstance(diag, IsodataDiagnostics) and diag.adjacent_distances is not None:
        isodata_step1(motion, diag, result.keyframes, out_dir / "isodata-step1.png")
        figures.append(("isodata-step1.png", "isodata step 1: adjacent-frame distances and segments"))
    steps.update()
    write_json(out_dir / "keys.json", keys_document(motion, result))
    if motion.mm_per_unit:  # glTF is in metres: only where the file's unit is known
        from ..io.gltf import write_gltf

        write_gltf(motion, out_dir / "keys.glb", result.keyframes, request.interpolation, result.tangents)
    atomic_write_text(out_dir / "summary.csv", to_csv([summary_row(motion, r) for r in rows]))
    data = viewer_data(motion, result.keyframes, request.interpolation, result.tangents)
    atomic_write_text(out_dir / "data.js", "window.KEYPOSER_DATA = " + json.dumps(data) + ";\n")
    atomic_write_text(
        out_dir / "viewer.js", files(__package__).joinpath("viewer.js").read_text(encoding="utf-8")
    )
    steps.update()
    # the other playback model at the same keys, side by side in the table
    other = "slerp" if request.interpolation == "hermite" else "hermite"
    alternative = {r.result.method: evaluator.evaluate(r.result.keyframes, other) for r in rows}
    page = _page(motion, result, rows, figures, data["grid_label"], (other, alternative))
    atomic_write_text(out_dir / "index.html", page)
    steps.update()
    steps.close()
    return result


OPTIONAL_OUTPUTS = (
    "error.png",
    "poses.png",
    "joint-errors.png",
    "isodata-step1.png",
    "keys.glb",
)  # not in every report


def _remove_stale_figures(out_dir: Path) -> None:
    """A report folder written again holds only this run's figures and glTF."""
    for name in OPTIONAL_OUTPUTS:
        (out_dir / name).unlink(missing_ok=True)


def _fmt(v: Any) -> str:
    if v is None:
        return "-"
    if isinstance(v, float):
        return f"{v:.4g}"
    return html.escape(str(v))


def _page(
    motion: AnyMotion,
    result: Result,
    rows: list[Comparison],
    figures,
    grid_label: str,
    alternative: tuple[str, dict[str, Metrics]],
) -> str:
    e = html.escape
    unit = error_unit(motion)
    name = Path(motion.source).name if motion.source else "motion"
    first = rows[0].metrics

    def err(m, figure: str) -> float:
        return m.in_unit(figure, unit)

    cols: list[tuple[str, Any]] = [
        ("method", lambda r: r.result.method),
        ("keys", lambda r: r.metrics.key_count),
        ("kept (%)", lambda r: r.metrics.compression_percent),
        (
            f"mean error ({unit.label}), {result.request.interpolation}",
            lambda r: err(r.metrics, "mean_position_error"),
        ),
        (
            f"worst frame ({unit.label}), {result.request.interpolation}",
            lambda r: err(r.metrics, "max_frame_position_error"),
        ),
        (
            f"mean error ({unit.label}), {alternative[0]}",
            lambda r: err(alternative[1][r.result.method], "mean_position_error"),
        ),
        ("angle error (deg)", lambda r: r.metrics.mean_angle_error_deg),
        ("selection (ms)", lambda r: f"{r.result.seconds * 1000:.1f}"),
    ]
    table = "".join(
        f"<tr{' class=chosen' if r.result.method == result.method else ''}>"
        + "".join(f"<td>{_fmt(get(r))}</td>" for _, get in cols)
        + "</tr>\n"
        for r in rows
    )
    head = "".join(f"<th>{e(h)}</th>" for h, _ in cols)
    figs = "".join(
        f'<figure><img src="{e(src)}" alt="{e(alt)}"><figcaption>{e(alt)}</figcaption></figure>\n'
        for src, alt in figures
    )
    mean_error = err(first, "mean_position_error")
    what = "markers" if isinstance(motion, MarkerMotion) else "joints"
    glb = (
        f'; as a glTF animation at their own times ({e(result.request.interpolation)}): <a href="keys.glb" download>keys.glb</a>'
        if motion.mm_per_unit
        else "; for a glTF animation, give the file's unit (--unit)"
    )
    return f"""<!DOCTYPE html>
<html lang="en">
<head>
<meta charset="utf-8">
<meta name="viewport" content="width=device-width, initial-scale=1">
<link rel="icon" href="data:,">
<title>keyposer report: {e(name)}</title>
<style>
body {{ font-family: system-ui, sans-serif; margin: 1.5rem auto; max-width: 980px; color: #222; padding: 0 1rem; }}
h1 {{ font-size: 1.4rem; margin-bottom: 0.2rem; }}
.meta {{ color: #555; margin-top: 0; }}
canvas#viewer {{ border: 1px solid #ccc; background: #fff; cursor: grab; width: 100%; max-width: 940px; }}
canvas#timeline {{ width: 100%; max-width: 940px; cursor: pointer; }}
.controls {{ display: flex; gap: 0.8rem; align-items: center; flex-wrap: wrap; margin: 0.4rem 0; }}
.controls input[type=range]#frame {{ flex: 1; min-width: 200px; }}
#frame-label {{ min-width: 28ch; white-space: nowrap; font-variant-numeric: tabular-nums; }}
table {{ border-collapse: collapse; margin: 1rem 0; font-size: 0.9rem; }}
th, td {{ border-bottom: 1px solid #ddd; padding: 0.25rem 0.6rem; text-align: right; }}
th:first-child, td:first-child {{ text-align: left; }}
tr.chosen td {{ font-weight: 600; background: #f3f7fb; }}
figure {{ margin: 1.2rem 0; }} figure img {{ max-width: 100%; border: 1px solid #eee; }}
figcaption {{ color: #555; font-size: 0.85rem; }}
</style>
</head>
<body>
<h1>keyposer report: <span id="file-name">{e(name)}</span></h1>
<p class="meta">{motion.n_frames} frames at {motion.fps:g} fps ({motion.duration:.2f} s),
{f"{motion.n_markers} markers" if isinstance(motion, MarkerMotion) else f"{motion.n_joints} joints"}; <strong>{e(result.method)}</strong> kept {result.count} key-frames
({first.compression_percent:.2f}% of the frames); mean position error {_fmt(mean_error)} {e(unit.label)}.</p>

<h2>Viewer</h2>
<canvas id="viewer" width="940" height="440" aria-label="skeleton viewer"></canvas>
<canvas id="timeline" width="940" height="36" aria-label="timeline; red ticks are key-frames"></canvas>
<div class="controls">
  <button id="play" type="button">Play</button>
  <input id="frame" type="range" min="0" max="0" value="0" aria-label="frame">
  <span id="frame-label"></span>
</div>
<div class="controls">
  <label>View <select id="mode"><option value="side">side by side</option><option value="overlay">overlaid</option></select></label>
  <label>Orbit <input id="yaw" type="range" min="-180" max="180" value="35" aria-label="orbit angle (degrees)"></label>
  <span>drag to orbit, scroll to zoom, space to play, comma and full stop for the previous and next key-frame; floor grid: {e(grid_label)}; red ticks on the timeline are key-frames</span>
</div>

<h2>Summary</h2>
<table><thead><tr>{head}</tr></thead><tbody>
{table}</tbody></table>
<p>Errors: distance between the original and the rebuilt {what} ({e(playback(motion, result.request.interpolation))}), averaged over {what};
the chosen method's row is bold. <code>optimal</code> is optimal for its proxy (squared linear interpolation of
positions), not for this error. Also in <a href="summary.csv">summary.csv</a>. Key-frames: <a href="keys.json">keys.json</a>{glb}.</p>

<h2>Figures</h2>
{figs}
<script src="data.js"></script>
<script src="viewer.js"></script>
</body>
</html>
"""
