"""The ``keyposer`` command: a thin layer over the library.

Bad input (a malformed file, an impossible option) prints one line naming the
file, the line or frame and what is wrong, and exits with status 2.
"""

from __future__ import annotations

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
from .errors import MotionFileError
from .io import load
from .io.atomic import atomic_write_text
from .motion import Motion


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


def _load(file: Path, asf: Path | None, fps: float | None, unit: str | None) -> Motion:
    return load(file, asf=asf, fps=fps, unit=unit)


def motion_info(motion: Motion) -> dict[str, Any]:
    """The facts ``keyposer info`` reports."""
    return {
        "file": motion.source,
        "format": motion.format,
        "frames": motion.n_frames,
        "fps": motion.fps,
        "duration_s": motion.duration,
        "joints": motion.n_joints,
        "joint_names": list(motion.joint_names),
        "end_sites": len(motion.end_sites),
        "height": motion.height(),
        "height_mm": motion.height() * motion.mm_per_unit if motion.mm_per_unit else None,
        "unit": motion.unit,
        "warnings": list(motion.warnings),
    }


@click.group(context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="keyposer")
def main() -> None:
    """keyposer: key poses from dense motion capture (BVH, ASF/AMC)."""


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
    pos = motion.fk()
    header = ["frame"] + [f"{name}_{axis}" for name in motion.joint_names for axis in "xyz"]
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
    click.echo(f"wrote {positions_out} ({motion.n_frames} frames x {motion.n_joints} joints)")


def _refuse_overwriting_input(out: Path, inputs: list[Path | None]) -> None:
    for p in inputs:
        if p is not None and out.exists() and out.resolve() == Path(p).resolve():
            raise MotionFileError(out, "refusing to overwrite an input file")


if __name__ == "__main__":  # pragma: no cover
    main()
