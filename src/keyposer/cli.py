"""The ``keyposer`` command: a thin layer over the library.

Bad input (a malformed file, an impossible option) prints one line naming the
file, the line or frame and what is wrong, and exits with status 2.
"""

from __future__ import annotations

import contextlib
import csv
import functools
import io
import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

import click
import numpy as np

from . import __version__
from .api import Result, compare, extract
from .errors import MotionFileError
from .io import load
from .io.atomic import atomic_write_text
from .methods import METHODS
from .metrics import evaluate
from .motion import Motion
from .output import keys_document, to_jsonable
from .reconstruct import check_keyframes


def _fail_cleanly(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Turn keyposer's input errors into one line on stderr and exit status 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        try:
            return fn(*args, **kwargs)
        except MotionFileError as e:
            click.echo(f"keyposer: error: {e}", err=True)
            sys.exit(2)

    return wrapper


def motion_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """Options every command that reads a motion file takes."""
    fn = click.option(
        "--unit",
        type=click.Choice(["mm", "cm", "m", "inch"]),
        help="Length unit of a BVH file (BVH does not say).",
    )(fn)
    fn = click.option("--fps", type=float, help="Frame rate (AMC files carry none; default 120 Hz).")(fn)
    fn = click.option(
        "--asf",
        type=click.Path(dir_okay=False, path_type=Path),
        help="ASF skeleton for an .amc file (default: found beside it).",
    )(fn)
    return click.argument("file", type=click.Path(path_type=Path))(fn)


@contextlib.contextmanager
def _input_errors(source: str | None):
    """A bad option or count (ValueError, TypeError from the library) as an input error of ``source``."""
    try:
        yield
    except MotionFileError:
        raise
    except (ValueError, TypeError) as e:
        raise MotionFileError(source, str(e)) from None


def _load(file: Path, asf: Path | None, fps: float | None, unit: str | None) -> Motion:
    return load(file, asf=asf, fps=fps, unit=unit)


def motion_info(motion: Motion) -> dict[str, Any]:
    """The facts ``keyposer info`` reports (for a C3D file, "joints" are its markers)."""
    names = motion.joint_names[1:] if motion.markers else motion.joint_names
    height = motion.height()
    facts = {
        "file": motion.source,
        "format": motion.format,
        "frames": motion.n_frames,
        "fps": motion.fps,
        "duration_s": motion.duration,
        "joints": len(names),
        "joint_names": list(names),
        "end_sites": len(motion.end_sites),
        "height": height,
        "height_mm": height * motion.mm_per_unit if motion.mm_per_unit else None,
        "unit": motion.unit,
        "warnings": list(motion.warnings),
    }
    if motion.markers:
        facts.update(
            markers=len(names),
            first_frame=motion.first_frame,
            missing_samples=int((~motion.point_mask).sum()) if motion.point_mask is not None else 0,
            up_axis="XYZ"[motion.up_axis],
        )
    return facts


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="keyposer")
def main() -> None:
    """keyposer: key poses from dense motion capture (BVH, ASF/AMC, C3D)."""


@main.command()
@motion_options
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
@_fail_cleanly
def info(file: Path, asf: Path | None, fps: float | None, unit: str | None, as_json: bool) -> None:
    """Show what a motion file holds: frames, rate, joints, height, unit."""
    facts = motion_info(_load(file, asf, fps, unit))
    if as_json:
        click.echo(json.dumps(facts, indent=2))
        return
    unit_txt = facts["unit"] or "unknown unit"
    click.echo(f"{facts['file']}")
    click.echo(f"  format    {facts['format']}")
    click.echo(f"  frames    {facts['frames']} at {facts['fps']:g} fps ({facts['duration_s']:.2f} s)")
    if facts.get("markers"):
        click.echo(
            f"  markers   {facts['markers']} ({facts['missing_samples']} samples missing), first frame {facts['first_frame']}, {facts['up_axis']} up"
        )
    else:
        click.echo(f"  joints    {facts['joints']} (+{facts['end_sites']} end sites)")
    height = f"{facts['height']:.4g} ({unit_txt})"
    if facts["height_mm"]:
        height += f" = {facts['height_mm']:.0f} mm"
    click.echo(f"  height    {height}")
    for w in facts["warnings"]:
        click.echo(f"  warning   {w}")


@main.command()
@motion_options
@click.option(
    "--positions",
    "positions_out",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="CSV of global joint positions per frame.",
)
@_fail_cleanly
def export(file: Path, asf: Path | None, fps: float | None, unit: str | None, positions_out: Path) -> None:
    """Export global joint positions (file units) as CSV: frame,<joint>_x,<joint>_y,..."""
    motion = _load(file, asf, fps, unit)
    _refuse_overwriting_input(positions_out, [file, asf])
    pos = motion.points() if motion.markers else motion.fk()  # a C3D: its markers, not the virtual root
    names = motion.joint_names[1:] if motion.markers else motion.joint_names
    header = ["frame"] + [f"{name}_{axis}" for name in names for axis in "xyz"]
    table = np.column_stack([np.arange(motion.n_frames), pos.reshape(motion.n_frames, -1)])
    buf = io.StringIO()
    np.savetxt(
        buf,
        table,
        fmt=["%d"] + ["%.6f"] * (table.shape[1] - 1),
        delimiter=",",
        header=",".join(header),
        comments="",
    )
    atomic_write_text(positions_out, buf.getvalue())
    click.echo(
        f"wrote {positions_out} ({motion.n_frames} frames x {len(names)} {'markers' if motion.markers else 'joints'})"
    )


def method_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """How many key-frames: a count, a ratio or an error budget; and method options."""
    fn = click.option(
        "--set",
        "settings",
        multiple=True,
        metavar="KEY=VALUE",
        help="A method option, e.g. --set spread=joint-sum (repeatable; see docs/method.md).",
    )(fn)
    fn = click.option(
        "--max-error",
        help="Fewest key-frames with mean position error at most this: file units, 'Nmm' or 'N%' of height.",
    )(fn)
    fn = click.option("--ratio", type=float, help="Keep this fraction of the frames (e.g. 0.05).")(fn)
    fn = click.option("--count", type=int, help="Exactly this many key-frames.")(fn)
    return fn


def parse_settings(settings: tuple[str, ...]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for item in settings:
        key, sep, value = item.partition("=")
        if not sep or not key:
            raise click.BadParameter(f"{item!r} is not KEY=VALUE", param_hint="--set")
        try:
            out[key.replace("-", "_")] = json.loads(value)
        except json.JSONDecodeError:
            out[key.replace("-", "_")] = value
    return out


def _extract(motion: Motion, method: str, count, ratio, max_error, settings) -> Result:
    with _input_errors(motion.source):
        return extract(
            motion, method, count=count, ratio=ratio, max_error=max_error, **parse_settings(settings)
        )


@main.command("extract")
@motion_options
@click.option(
    "--method",
    default="isodata",
    show_default=True,
    type=click.Choice(list(METHODS)),
    help="Key-frame method.",
)
@method_options
@click.option("--json", "as_json", is_flag=True, help="Print the key-frame JSON.")
@click.option(
    "-o", "--output", type=click.Path(dir_okay=False, path_type=Path), help="Write the key-frame JSON here."
)
@click.option("--explain", is_flag=True, help="Print how the method arrived at its key-frames.")
@_fail_cleanly
def extract_cmd(
    file, asf, fps, unit, method, count, ratio, max_error, settings, as_json, output, explain
) -> None:
    """Choose the key-frames of a motion file."""
    motion = _load(file, asf, fps, unit)
    result = _extract(motion, method, count, ratio, max_error, settings)
    doc = keys_document(motion, result)
    if output:
        _refuse_overwriting_input(output, [file, asf])
        atomic_write_text(output, json.dumps(doc, indent=2) + "\n")
    if as_json:
        click.echo(json.dumps(doc, indent=2))
    else:
        click.echo(
            f"{method}: {result.count} key-frames of {motion.n_frames} "
            f"({doc['compression_percent']:.2f}%) in {result.seconds * 1000:.1f} ms"
        )
        click.echo("frames: " + " ".join(str(k) for k in doc["keyframes"]))
        if output:
            click.echo(f"wrote {output}")
    if explain:
        click.echo(explain_text(result))


def explain_text(result: Result) -> str:
    """A short readable trace of a method's diagnostics."""
    from .methods import explain

    return explain(result.method, result.params)


def read_keys(path: Path, n_frames: int) -> np.ndarray:
    try:
        doc = json.loads(path.read_text(encoding="utf-8"))
    except OSError as e:
        raise MotionFileError(path, f"cannot read: {e.strerror or e}") from None
    except (json.JSONDecodeError, UnicodeDecodeError) as e:
        raise MotionFileError(path, f"not JSON: {e}") from None
    keys = doc.get("keyframes") if isinstance(doc, dict) else doc
    if not isinstance(keys, list) or not all(isinstance(k, int) and not isinstance(k, bool) for k in keys):
        raise MotionFileError(path, "expected a list of integer frame numbers under 'keyframes'")
    try:
        return check_keyframes(keys, n_frames)
    except ValueError as e:
        raise MotionFileError(path, f"{e} (the motion has {n_frames} frames)") from None


def _num(v: float | None) -> str:
    return "-" if v is None else f"{v:.3f}"


def _error_columns(motion: Motion) -> tuple[str, str]:
    """Which position-error figures to show: mm when the unit is known."""
    return ("_mm", "mm") if motion.mm_per_unit else ("_percent_height", "% height")


@main.command("evaluate")
@motion_options
@click.argument("keys", type=click.Path(dir_okay=False, path_type=Path))
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
@_fail_cleanly
def evaluate_cmd(file, asf, fps, unit, keys, as_json) -> None:
    """Measure how well key-frames (a KEYS.json from extract) reconstruct the motion."""
    motion = _load(file, asf, fps, unit)
    metrics = evaluate(motion, read_keys(keys, motion.n_frames))
    if as_json:
        click.echo(json.dumps(metrics, indent=2))
        return
    unit_txt = motion.unit or "file units"
    click.echo(
        f"{metrics['key_count']} key-frames of {metrics['frames']} ({metrics['compression_percent']:.2f}%)"
    )
    for name in ("mean_position_error", "max_frame_position_error", "rms_position_error"):
        line = f"  {name:26s} {metrics[name]:.4g} ({unit_txt})"
        if f"{name}_mm" in metrics:
            line += f" = {metrics[name + '_mm']:.2f} mm"
        line += f" = {metrics[name + '_percent_height']:.3f}% of height"
        click.echo(line)
    if metrics["mean_angle_error_deg"] is not None:  # markers have no rotations
        click.echo(f"  {'mean_angle_error_deg':26s} {metrics['mean_angle_error_deg']:.3f} deg")


@main.command("compare")
@motion_options
@click.option("--count", type=int, help="Key-frames per method.")
@click.option("--ratio", type=float, help="Fraction of frames per method.")
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
@_fail_cleanly
def compare_cmd(file, asf, fps, unit, count, ratio, as_json) -> None:
    """Every method at the same key count, side by side."""
    if (count is None) == (ratio is None):
        raise MotionFileError(file, "compare needs exactly one of --count or --ratio")
    motion = _load(file, asf, fps, unit)
    with _input_errors(motion.source):
        rows = compare(motion, count=count, ratio=ratio, progress=not as_json)
    if as_json:
        click.echo(json.dumps(to_jsonable(rows), indent=2))
        return
    suffix, label = _error_columns(motion)
    click.echo(f"{motion.source}: {motion.n_frames} frames, errors in {label}")
    click.echo(
        f"{'method':14s} {'keys':>5s} {'mean':>9s} {'worst frame':>12s} {'angle deg':>10s} {'select s':>9s}"
    )
    for r in rows:
        m = r["metrics"]
        click.echo(
            f"{r['method']:14s} {m['key_count']:5d} {m['mean_position_error' + suffix]:9.3f} "
            f"{m['max_frame_position_error' + suffix]:12.3f} {_num(m['mean_angle_error_deg']):>10s} {r['seconds']:9.4f}"
        )


@main.command("bench")
@click.argument(
    "folders", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False, path_type=Path)
)
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    default=Path("benchmarks.md"),
    show_default=True,
)
@click.option(
    "--csv", "csv_out", type=click.Path(dir_okay=False, path_type=Path), help="Also write every row as CSV."
)
@click.option("--ratios", default="0.02,0.05,0.1", show_default=True, help="Key-frame ratios to compare at.")
@_fail_cleanly
def bench_cmd(folders, output, csv_out, ratios) -> None:
    """Every method on every motion in FOLDERS at several key ratios (Markdown + CSV)."""
    from .benchmark import discover, run_corpus, write_reports

    files, skipped = discover(folders)
    try:
        ratio_list = [float(r) for r in ratios.split(",")]
    except ValueError:
        raise click.BadParameter(
            f"{ratios!r} is not a comma-separated list of numbers", param_hint="--ratios"
        ) from None
    report = run_corpus(files, ratio_list, progress=True, skipped=skipped)
    write_reports(report, output, csv_out, command="keyposer bench " + " ".join(str(f) for f in folders))
    click.echo(f"wrote {output}" + (f" and {csv_out}" if csv_out else ""))


def _report_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    fn = method_options(fn)
    return click.option(
        "--method",
        default="isodata",
        show_default=True,
        type=click.Choice(list(METHODS)),
        help="Key-frame method.",
    )(fn)


@main.command("reduce")
@motion_options
@_report_options
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="BVH of the key poses only.",
)
@click.option(
    "--reconstructed",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Also write the full-length motion rebuilt from the keys (slerp).",
)
@_fail_cleanly
def reduce_cmd(
    file, asf, fps, unit, method, count, ratio, max_error, settings, output, reconstructed
) -> None:
    """Write a BVH holding only the key poses (and OUT.keys.json with their original frames and times)."""
    from .report import reduce_motion

    motion = _load(file, asf, fps, unit)
    for out in (output, reconstructed):
        if out is not None:
            _refuse_overwriting_input(out, [file, asf])
    result = _extract(motion, method, count, ratio, max_error, settings)
    reduce_motion(motion, result, output, reconstructed)
    click.echo(f"wrote {output} ({result.count} key poses) and {output.with_suffix('.keys.json')}")
    if reconstructed:
        click.echo(f"wrote {reconstructed} ({motion.n_frames} frames rebuilt from the key poses)")


@main.command("report")
@motion_options
@_report_options
@click.option(
    "-o",
    "--output",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder to write the report into.",
)
@click.option("--compare", is_flag=True, help="Also run every other method at the same key count.")
@_fail_cleanly
def report_cmd(file, asf, fps, unit, method, count, ratio, max_error, settings, out_dir, compare) -> None:
    """Write a self-contained report folder: index.html (viewer, figures), keys.json, summary.csv, PNGs."""
    from .report import write_report

    motion = _load(file, asf, fps, unit)
    with _input_errors(motion.source):
        result = write_report(
            motion,
            out_dir,
            method,
            count=count,
            ratio=ratio,
            max_error=max_error,
            compare=compare,
            **parse_settings(settings),
        )
    click.echo(f"{method}: {result.count} key-frames of {motion.n_frames}; open {out_dir / 'index.html'}")


@main.command("batch")
@click.argument("inputs", nargs=-1, required=True)
@click.option(
    "-o",
    "--output",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder for the outputs and summary.csv.",
)
@_report_options
@click.option("--workers", type=click.IntRange(min=1), help="Worker processes (default: the number of CPUs).")
@click.option(
    "--dask", metavar="ADDRESS|local", help="Run on a Dask scheduler at ADDRESS, or on a local cluster."
)
@click.option(
    "--resume", is_flag=True, help="Skip files whose outputs are complete and newer than the input."
)
@click.option("--reduce", is_flag=True, help="Also write each file's key poses as BVH.")
@click.option("--report", "with_report", is_flag=True, help="Also write each file's HTML report.")
def batch_cmd(
    inputs, out_dir, method, count, ratio, max_error, settings, workers, dask, resume, reduce, with_report
) -> None:
    """Key-frames for every motion file in INPUTS (files, folders, globs): one summary.csv.

    Exit status: 0 every file succeeded, 1 some failed, 2 bad arguments, 130 interrupted.
    """
    from .batch import BatchError, run_batch

    try:
        result = run_batch(
            inputs, out_dir, method, count=count, ratio=ratio, max_error=max_error, options=parse_settings(settings),
            workers=workers, dask=dask, resume=resume, reduce=reduce, report=with_report,
        )  # fmt: skip
    except BatchError as e:
        click.echo(f"keyposer: error: {e}", err=True)
        sys.exit(2)
    ok = len(result.rows) - result.failed
    line = f"{len(result.rows)} of {result.total} files: {ok} ok, {result.failed} failed"
    if result.skipped:
        line += f" ({result.skipped} up to date, not redone)"
    click.echo(line + f"; summary: {result.summary_path}")
    if result.interrupted:
        click.echo("interrupted: run the same command with --resume to finish", err=True)
        sys.exit(130)
    sys.exit(1 if result.failed else 0)


@main.command("demo")
@click.option(
    "-o",
    "--output",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    default=Path("demo-output"),
    show_default=True,
)
@_fail_cleanly
def demo_cmd(out_dir: Path) -> None:
    """Run keyposer on its built-in example motion (a walk that stops, turns and waves)."""
    from .io import save_bvh
    from .report import reduce_motion, write_report
    from .synthetic import example_motion

    out_dir.mkdir(parents=True, exist_ok=True)
    example = out_dir / "example.bvh"
    save_bvh(example_motion(), example)
    motion = load(example, unit="cm")  # from here on, exactly what a user's file goes through
    click.echo(
        f"example motion: {motion.n_frames} frames at {motion.fps:g} fps ({motion.duration:.1f} s), {motion.n_joints} joints"
    )
    result = write_report(motion, out_dir / "report", "isodata", compare=True)
    reduce_motion(motion, result, out_dir / "keys.bvh", out_dir / "rebuilt.bvh")
    click.echo(f"isodata chose {result.count} key-frames: {' '.join(map(str, result.keyframes))}")
    rows = list(csv.DictReader((out_dir / "report" / "summary.csv").open()))
    click.echo(f"\nevery method at {result.count} key-frames (position error in mm):")
    click.echo(f"  {'method':13s} {'mean':>8s} {'worst frame':>12s} {'select ms':>10s}")
    for r in rows:
        click.echo(
            f"  {r['method']:13s} {float(r['mean_position_error_mm']):8.2f} "
            f"{float(r['max_frame_position_error_mm']):12.2f} {float(r['selection_seconds']) * 1000:10.1f}"
        )
    click.echo(f"\nopen {out_dir / 'report' / 'index.html'} in a browser (viewer, figures, summary)")
    click.echo(
        f"also written: {example} (the motion), {out_dir / 'keys.bvh'} (key poses only), {out_dir / 'rebuilt.bvh'} (rebuilt)"
    )


def _refuse_overwriting_input(out: Path, inputs: list[Path | None]) -> None:
    for p in inputs:
        if p is not None and out.exists() and out.resolve() == Path(p).resolve():
            raise MotionFileError(out, "refusing to overwrite an input file")


if __name__ == "__main__":  # pragma: no cover
    main()
