"""The ``keyposer`` command: a thin layer over the library.

Bad input (a malformed file, an impossible option, an output that cannot be
written) prints one line naming the file, the line or frame and what is
wrong, and exits with status 2, before any work where it can be known then.
"""

from __future__ import annotations

import functools
import io
import os
import sys
import warnings
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING, Any

import click

from . import __version__
from .choices import CONTACT_MODES, DEFAULT_METHOD, INTERPOLATIONS, METHOD_NAMES, OBJECTIVE_NAMES
from .errors import MotionFileError, RequestError

# The library loads inside the commands that use it: `--version`, `--help` and `info` start
# without scipy and the methods (tests/test_cli.py checks what each loads).
if TYPE_CHECKING:
    from .api import Comparison, Result
    from .io import Reading
    from .metrics import Metrics
    from .motion import AnyMotion
    from .request import Request

STDOUT = "-"


class _OneLineErrors(click.Group):
    """click's usage errors as keyposer's: one line on stderr, exit status 2; Ctrl-C is 130.

    Libraries' warnings are not the user's business (keyposer reports what a
    reader forgave as the motion's own warnings), and an internal error (a bug)
    is one line too, with exit status 1 (``KEYPOSER_DEBUG=1`` shows the traceback).
    """

    def main(self, *args: Any, **kwargs: Any) -> Any:  # type: ignore[override]
        kwargs["standalone_mode"] = False
        warnings.simplefilter("ignore")
        try:
            return super().main(*args, **kwargs)
        except click.UsageError as e:
            hint = f" (see keyposer {e.ctx.command.name} --help)" if e.ctx and e.ctx.command.name else ""
            click.echo(f"keyposer: error: {e.format_message()}{hint}", err=True)
            sys.exit(2)
        except click.ClickException as e:
            click.echo(f"keyposer: error: {e.format_message()}", err=True)
            sys.exit(e.exit_code)
        except click.exceptions.Exit as e:
            sys.exit(e.exit_code)
        except (click.Abort, KeyboardInterrupt):
            click.echo("keyposer: interrupted", err=True)
            sys.exit(130)
        except Exception as e:
            if os.environ.get("KEYPOSER_DEBUG"):
                raise
            what = str(e).splitlines()[0] if str(e) else ""
            click.echo(f"keyposer: internal error: {type(e).__name__}: {what} (please report it)", err=True)
            sys.exit(1)


def _fail_cleanly(fn: Callable[..., Any]) -> Callable[..., Any]:
    """keyposer's input errors as one line on stderr and exit status 2."""

    @functools.wraps(fn)
    def wrapper(*args: Any, **kwargs: Any) -> Any:
        import numpy as np

        np.seterr(all="ignore")  # numerical warnings are not the user's business
        try:
            return fn(*args, **kwargs)
        except (MotionFileError, RequestError) as e:
            click.echo(f"keyposer: error: {e}", err=True)
            sys.exit(2)

    return wrapper


# -- shared options ------------------------------------------------------------


def reading_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """How to read motion files: every command that reads one takes these, as one ``reading``."""

    @functools.wraps(fn)
    def with_reading(*args: Any, **kwargs: Any) -> Any:
        from .io import Reading

        asf = kwargs.pop("asf")
        kwargs["reading"] = Reading(
            asf=str(asf) if asf is not None else None,
            fps=kwargs.pop("fps"),
            unit=kwargs.pop("unit"),
            frames=kwargs.pop("frame_range"),
            skip_rest_pose=kwargs.pop("skip_rest_pose"),
            joints=kwargs.pop("joints"),
            ignore_joints=kwargs.pop("ignore_joints"),
        )
        return fn(*args, **kwargs)

    options = [
        click.option(
            "--asf",
            type=click.Path(dir_okay=False, path_type=Path),
            help="ASF skeleton for .amc files (default: found beside each).",
        ),
        click.option("--fps", type=float, help="Frame rate (AMC files carry none; default 120 Hz)."),
        click.option(
            "--unit",
            type=click.Choice(["mm", "cm", "m", "inch", "auto"]),
            help="Length unit of a BVH file (BVH does not say); auto: the one unit (m, cm, mm, inch or "
            "CMU's 1/0.45 inch) in which the body is a person's height (1 to 2.3 m), with a note saying which.",
        ),
        click.option(
            "--frames",
            "frame_range",
            metavar="START:END",
            help="Work on frames START to END-1 only (as read, from 0; START: to the end). Key files also give the file's own numbers.",
        ),
        click.option(
            "--skip-rest-pose",
            is_flag=True,
            help="Drop a leading rest pose (T-pose) and the jump out of it; a note says which frames.",
        ),
        click.option(
            "--joints",
            metavar="PATTERNS",
            help="Measure errors (and choose keys) only at the error points matching these name patterns, comma-separated, each optionally with a weight (e.g. '*,*finger*=0.2').",
        ),
        click.option(
            "--ignore-joints",
            metavar="PATTERNS",
            help="Leave out the error points matching these name patterns (e.g. '*finger*,*thumb*,*toe*').",
        ),
    ]
    wrapped: Callable[..., Any] = with_reading
    for option in reversed(options):
        wrapped = option(wrapped)
    return wrapped


def motion_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """A motion FILE argument and the reading options."""
    return click.argument("file", type=click.Path(path_type=Path))(reading_options(fn))


def request_options(fn: Callable[..., Any]) -> Callable[..., Any]:
    """What to ask of a method: which, how many key-frames, and its options."""
    fn = click.option(
        "--set",
        "settings",
        multiple=True,
        metavar="NAME=VALUE",
        help="A method option, e.g. --set spread=axis (repeatable; `keyposer methods NAME` lists them).",
    )(fn)
    fn = click.option(
        "--max-error",
        metavar="[KIND:]LIMIT,...",
        help="Fewest key-frames within every limit: mean:5mm (mean position error; the kind when none "
        "is given), joint:20mm (no point at any frame beyond it), angle:3deg (no joint rotation beyond "
        "it), slide:10mm (no foot contact slides further); lengths in file units, mm, cm, m or % of height.",
    )(fn)
    fn = click.option("--ratio", type=float, help="Keep this fraction of the frames (e.g. 0.05).")(fn)
    fn = click.option("--count", type=int, help="Exactly this many key-frames.")(fn)
    fn = interpolation_option(fn)
    fn = click.option(
        "--objective",
        type=click.Choice(OBJECTIVE_NAMES),
        default="mean",
        show_default=True,
        help="What near-optimal and optimal minimise: mean (every frame's error) or worst (the worst "
        "frame's, min-max).",
    )(fn)
    fn = click.option(
        "--keep",
        metavar="FRAMES",
        help="Frames that must be keys, comma-separated (as read, from 0); the method chooses the rest around them.",
    )(fn)
    for name, what in (
        (
            "--contacts",
            "keys that keep planted feet planted (at most 1.5x the original's slide speed): near-optimal "
            "and optimal put the slide in their objective (near-optimal's own count: the fewest keys from "
            "it up whose error stays within 5% of the unconstrained keys'); other methods and hermite get "
            "keys added where feet slide.",
        ),
        ("--holds", "a key at each end of every still stretch (0.3 s or more), so holds play back still."),
    ):
        fn = click.option(
            name, type=click.Choice(CONTACT_MODES), default="ignore", show_default=True, help=f"keep: {what}"
        )(fn)
    return click.option(
        "--method",
        default=DEFAULT_METHOD,
        show_default=True,
        help=f"Key-frame method: {', '.join(METHOD_NAMES)}.",
    )(fn)


def interpolation_option(fn: Callable[..., Any]) -> Callable[..., Any]:
    return click.option(
        "--interpolation",
        type=click.Choice(INTERPOLATIONS),
        default="slerp",
        show_default=True,
        help="How the keys play back: slerp (whole poses) or hermite (curves with fitted tangents, glTF's CUBICSPLINE).",
    )(fn)


def given_request(given: dict[str, Any]) -> Request:
    """The request the options of ``request_options`` ask for."""
    from .request import Request

    options: dict[str, str] = {}
    for item in given["settings"]:
        name, sep, value = item.partition("=")
        if not sep or not name:
            raise RequestError(f"--set {item!r} is not NAME=VALUE")
        options[name] = value
    try:
        keep = [int(f) for f in (given["keep"] or "").split(",") if f.strip()]
    except ValueError:
        raise RequestError(f"--keep {given['keep']!r}: give frame numbers separated by commas") from None
    return Request.create(
        given["method"], count=given["count"], ratio=given["ratio"], max_error=given["max_error"],
        options=options, interpolation=given["interpolation"], keep=keep, contacts=given["contacts"], holds=given["holds"],
        objective=given["objective"],
    )  # fmt: skip


def _outputs(paths: list[Path | None], inputs: list[Path | str | None]) -> None:
    """Every output checked before any work; ``-`` (stdout) needs no check."""
    from .io.atomic import check_output

    for p in paths:
        if p is not None and str(p) != STDOUT:
            check_output(p, inputs)


def _load(reading: Reading, file: Path) -> AnyMotion:
    """``file`` read as ``reading`` says, with a note for what its options dropped or changed."""
    from .io.plausible import ZERO_HEIGHT

    motion, done = reading.read(file)
    _notes(done)
    if ZERO_HEIGHT in motion.warnings:
        click.echo(f"warning: {ZERO_HEIGHT}", err=True)
    return motion


def _notes(notes: tuple[str, ...] | list[str]) -> None:
    for note in notes:
        click.echo(f"note: {note}", err=True)


# -- the commands ----------------------------------------------------------------


@click.group(cls=_OneLineErrors, context_settings={"help_option_names": ["-h", "--help"]})
@click.version_option(__version__, prog_name="keyposer")
def main() -> None:
    """keyposer: key poses from dense motion capture (BVH, ASF/AMC, C3D)."""


def motion_info(motion: AnyMotion) -> dict[str, Any]:
    """The facts ``keyposer info`` reports: a skeleton's joints, or a C3D file's markers."""
    from .motion import MarkerMotion

    height = motion.height()
    facts: dict[str, Any] = {
        "file": motion.source,
        "format": motion.format,
        "frames": motion.n_frames,
        "fps": motion.fps,
        "duration_s": motion.duration,
        "height": height,
        "height_mm": height * motion.mm_per_unit if motion.mm_per_unit else None,
        "unit": motion.unit,
        "warnings": list(motion.warnings),
    }
    if isinstance(motion, MarkerMotion):
        facts.update(
            markers=motion.n_markers,
            marker_names=motion.marker_names,
            first_frame=motion.first_frame,
            missing_samples=int((~motion.point_mask).sum()) if motion.point_mask is not None else 0,
            up_axis="XYZ"[motion.up_axis],
        )
    else:
        facts.update(
            skeleton=motion.skeleton_source,
            joints=motion.n_joints,
            joint_names=list(motion.joint_names),
            end_sites=len(motion.end_sites),
        )
    return facts


@main.command()
@motion_options
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
@_fail_cleanly
def info(file: Path, reading: Reading, as_json: bool) -> None:
    """Show what a motion file holds: frames, rate, joints or markers, height, unit."""
    from .keys_file import dumps

    facts = motion_info(_load(reading, file))
    if as_json:
        click.echo(dumps(facts), nl=False)
        return
    unit_txt = facts["unit"] or "unknown unit"
    click.echo(f"{facts['file']}")
    click.echo(f"  format    {facts['format']}")
    if facts.get("skeleton"):
        click.echo(f"  skeleton  {facts['skeleton']}")
    click.echo(f"  frames    {facts['frames']} at {facts['fps']:g} fps ({facts['duration_s']:.2f} s)")
    if facts.get("markers"):
        click.echo(
            f"  markers   {facts['markers']} ({facts['missing_samples']} samples missing), "
            f"first frame {facts['first_frame']}, {facts['up_axis']} up"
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
    help="CSV of global joint (or marker) positions per frame; - for stdout.",
)
@_fail_cleanly
def export(file: Path, reading: Reading, positions_out: Path) -> None:
    """Export global joint positions (file units) as CSV: frame,<joint>_x,<joint>_y,...

    Frames are numbered as the file numbers them (a C3D file may start at 833).
    For a C3D file, a sample the file marks as missing is an empty cell.
    """
    import numpy as np

    from .io.atomic import atomic_write_text
    from .motion import MarkerMotion

    _outputs([positions_out], [file, reading.asf])
    motion = _load(reading, file)
    markers = isinstance(motion, MarkerMotion)
    pos = motion.points() if isinstance(motion, MarkerMotion) else motion.fk()
    names = motion.marker_names if isinstance(motion, MarkerMotion) else motion.joint_names
    header = ["frame"] + [f"{name}_{axis}" for name in names for axis in "xyz"]
    values = pos.reshape(motion.n_frames, -1)
    if motion.point_mask is not None:  # gaps were filled for computing: not measured, so not exported
        values = np.where(np.repeat(motion.point_mask, 3, axis=1), values, np.nan)
    table = np.column_stack([motion.first_frame + np.arange(motion.n_frames), values])
    buf = io.StringIO()
    np.savetxt(
        buf,
        table,
        fmt=["%d"] + ["%.6f"] * (table.shape[1] - 1),
        delimiter=",",
        header=",".join(header),
        comments="",
    )
    text = buf.getvalue().replace(",nan", ",")
    if str(positions_out) == STDOUT:
        click.echo(text, nl=False)
        return
    atomic_write_text(positions_out, text)
    what = "markers" if markers else "joints"
    click.echo(f"wrote {positions_out} ({motion.n_frames} frames x {len(names)} {what})")


@main.command("blender-script")
def blender_script() -> None:
    """Print the path of a Blender script that imports a keyposer .glb with its hermite tangents.

    Blender's glTF importer drops CUBICSPLINE tangents; run the script with Blender's own Python:
    blender --python "$(keyposer blender-script)" -- keys.glb
    """
    from .io import blender_tangents

    click.echo(blender_tangents.__file__)


@main.command()
@click.argument("name", required=False)
def methods(name: str | None) -> None:
    """List the key-frame methods, or the options of method NAME (for --set NAME=VALUE)."""
    from .methods import METHODS

    if name is None:
        for spec in METHODS.values():
            count = "chooses its own count" if spec.chooses_count else "needs --count, --ratio or --max-error"
            default = " (the default)" if spec.name == DEFAULT_METHOD else ""
            click.echo(f"{spec.name}{default}: {spec.summary}; {count}")
        return
    if name not in METHODS:
        raise click.UsageError(f"unknown method {name!r}; choose from {', '.join(METHODS)}")
    spec = METHODS[name]
    click.echo(f"{spec.name}: {spec.summary}")
    lines = spec.options.help_lines()
    click.echo("options (--set NAME=VALUE):" if lines else "no options")
    for line in lines:
        click.echo(f"  {line}")


@main.command("extract")
@motion_options
@request_options
@click.option("--json", "as_json", is_flag=True, help="Print the key-frame JSON.")
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Write the key-frame JSON here (- for stdout).",
)
@click.option("--explain", is_flag=True, help="Print how the method arrived at its key-frames.")
@_fail_cleanly
def extract_cmd(file, as_json, output, explain, **given: Any) -> None:
    """Choose the key-frames of a motion file."""
    from .api import extract
    from .io.atomic import atomic_write_text
    from .keys_file import dumps, keys_document

    request, reading = given_request(given), given["reading"]
    _outputs([output], [file, reading.asf])
    motion = _load(reading, file)
    result = extract(motion, request, progress=True)
    doc = keys_document(motion, result)
    _notes(result.notes)
    if output is not None and str(output) == STDOUT:
        click.echo(dumps(doc), nl=False)
        return
    if output is not None:
        atomic_write_text(output, dumps(doc))
    if as_json:
        click.echo(dumps(doc), nl=False)
    else:
        keys = "key-frame" if result.count == 1 else "key-frames"
        click.echo(
            f"{result.method}: {result.count} {keys} of {motion.n_frames} "
            f"({doc['compression_percent']:.2f}%) in {result.seconds * 1000:.1f} ms"
        )
        click.echo("frames: " + " ".join(str(k) for k in doc["keyframes"]))
        if output is not None:
            click.echo(f"wrote {output}")
    if explain:
        click.echo(explain_text(result))


def explain_text(result: Result) -> str:
    """A short readable trace of a method's diagnostics and of any budget search."""
    text = result.diagnostics.explain()
    if not text.startswith(result.method):
        text = f"{result.method}:\n{text}"
    if result.budget_search is not None:
        search = result.budget_search
        tried = ", ".join(f"{c}: " + "/".join(f"{e:.4g}" for e in figures) for c, figures in search.tried)
        kinds = "/".join(search.budget.kinds)
        text += f"\n  budget {search.budget}: counts tried ({kinds}; file units, angles in degrees): {tried}"
        if search.added_at_worst_frames:
            text += f"; then {search.added_at_worst_frames} key(s) added where the worst figure peaked"
    return text


def _figure(metrics: Metrics, name: str) -> str:
    d = metrics.to_dict()
    line = f"  {name:26s} {d[name]:.4g} ({metrics.unit or 'file units'})"
    if d[f"{name}_mm"] is not None:
        line += f" = {d[name + '_mm']:.2f} mm"
    if d[f"{name}_percent_height"] is not None:
        line += f" = {d[name + '_percent_height']:.3f}% of height"
    return line


@main.command("evaluate")
@motion_options
@click.argument("keys", type=click.Path(dir_okay=False, path_type=Path))
@click.option(
    "--interpolation",
    type=click.Choice(INTERPOLATIONS),
    help="Play the keys this way instead of as the key file says (hermite: tangents fitted anew).",
)
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of text.")
@_fail_cleanly
def evaluate_cmd(file, reading, keys, interpolation, as_json) -> None:
    """Measure how well key-frames (a KEYS.json from extract) reconstruct the motion.

    The keys play back as the key file says (hermite with its own tangents), unless
    --interpolation asks for another model.
    """
    from .keys_file import dumps, read_keys
    from .metrics import POSITION_FIGURES, evaluate

    motion = _load(reading, file)
    keys_file = read_keys(keys, motion)
    _notes(keys_file.notes)
    model = interpolation or keys_file.interpolation
    tangents = keys_file.tangents if model == keys_file.interpolation else None
    metrics = evaluate(motion, keys_file.keyframes, model, tangents)
    if as_json:
        click.echo(dumps(metrics.to_dict()), nl=False)
        return
    click.echo(
        f"{metrics.key_count} key-frames of {metrics.frames} ({metrics.compression_percent:.2f}%), "
        f"{metrics.interpolation} playback"
    )
    for name in POSITION_FIGURES:
        click.echo(_figure(metrics, name))
    click.echo(f"  {'worst_frame':26s} {metrics.worst_frame}")
    if metrics.per_point is not None:
        p = metrics.per_point
        worst = metrics.to_dict()["per_point"]
        line = f"  {'worst_point':26s} {p.names[p.worst]} at frame {p.worst_frame}: {worst['worst_point_error']:.4g} ({metrics.unit or 'file units'})"
        if worst["worst_point_error_mm"] is not None:
            line += f" = {worst['worst_point_error_mm']:.2f} mm"
        click.echo(line)
    if metrics.mean_angle_error_deg is not None:  # markers have no rotations
        click.echo(f"  {'mean_angle_error_deg':26s} {metrics.mean_angle_error_deg:.3f} deg")
    click.echo(f"  {'foot_slide':26s} {_slide_text(metrics)}")


def _slide_text(metrics: Metrics) -> str:
    """The foot-slide figures in a line: the worst contact's travel and the contact speeds."""
    s = metrics.slide
    if s is None:
        return f"- ({metrics.slide_absent_because})"
    if metrics.mm_per_unit:
        k, length, speed = metrics.mm_per_unit, "mm", "mm/s"
    else:
        k, length, speed = 1.0, metrics.unit or "file units", f"{metrics.unit or 'file units'}/s"
    return (
        f"{s.contacts} contacts: worst travel {s.travel_max * k:.3g} {length} (original {s.original_travel_max * k:.3g}), "
        f"speed p95 {s.speed_p95 * k:.3g} {speed} (original {s.original_speed_p95 * k:.3g})"
        + (
            f"; by the plain definition, speed p95 {s.plain_speed_p95 * k:.3g} {speed} "
            f"(original {s.plain_original_speed_p95 * k:.3g})"
            if s.plain_speed_p95 is not None and s.plain_original_speed_p95 is not None
            else ""
        )
    )


@main.command("compare")
@motion_options
@click.option("--count", type=int, help="Key-frames per method.")
@click.option("--ratio", type=float, help="Fraction of frames per method.")
@interpolation_option
@click.option("--json", "as_json", is_flag=True, help="Print JSON instead of a table.")
@_fail_cleanly
def compare_cmd(file, reading, count, ratio, interpolation, as_json) -> None:
    """Every method at the same key count, side by side.

    `optimal` is the exact optimum of the interpolation proxy (squared linear
    interpolation of positions), not of the error shown here. Every method keeps its
    own selection rule; --interpolation says how all the keys are played back.
    """
    from .api import compare
    from .keys_file import dumps
    from .metrics import error_unit
    from .request import Request

    if (count is None) == (ratio is None):
        raise RequestError("compare needs exactly one of --count or --ratio")
    request = Request.create("uniform", count=count, ratio=ratio, interpolation=interpolation)
    motion = _load(reading, file)
    rows = compare(motion, request, progress=not as_json)
    if as_json:
        click.echo(dumps([_comparison_json(r) for r in rows]), nl=False)
        return
    unit_ = error_unit(motion)
    click.echo(
        f"{motion.source}: {motion.n_frames} frames, {interpolation} playback, errors in {unit_.label}"
    )
    click.echo(
        f"{'method':14s} {'keys':>5s} {'mean':>9s} {'worst frame':>12s} {'worst point':>12s} "
        f"{'angle deg':>10s} {'slide p95':>10s} {'select s':>9s}"
    )
    slide_unit = "mm/s" if motion.mm_per_unit else "file units/s"
    for r in rows:
        m = r.metrics
        angle = "-" if m.mean_angle_error_deg is None else f"{m.mean_angle_error_deg:.3f}"
        slide = "-" if m.slide is None else f"{m.slide.speed_p95 * (motion.mm_per_unit or 1.0):.1f}"
        worst = "-" if m.per_point is None else f"{m.per_point.max[m.per_point.worst] * unit_.scale:.3f}"
        click.echo(
            f"{r.result.method:14s} {m.key_count:5d} {m.in_unit('mean_position_error', unit_):9.3f} "
            f"{m.in_unit('max_frame_position_error', unit_):12.3f} {worst:>12s} {angle:>10s} {slide:>10s} "
            f"{r.result.seconds:9.4f}"
        )
    if rows and rows[0].metrics.slide is not None:
        own = rows[0].metrics.slide.original_speed_p95 * (motion.mm_per_unit or 1.0)
        click.echo(f"slide p95: contact speed, 95th percentile ({slide_unit}); the original's own: {own:.1f}")


def _comparison_json(row: Comparison) -> dict[str, Any]:
    from .keys_file import to_jsonable

    return to_jsonable(
        {
            "method": row.result.method,
            "keyframes": row.result.keyframes,
            "seconds": row.result.seconds,
            "metrics": row.metrics.to_dict(),
        }
    )


@main.command("bench")
@click.argument(
    "folders", nargs=-1, required=True, type=click.Path(exists=True, file_okay=False, path_type=Path)
)
@reading_options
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
@interpolation_option
@_fail_cleanly
def bench_cmd(folders, reading, output, csv_out, ratios, interpolation) -> None:
    """Every method on every motion in FOLDERS at several key ratios (Markdown + CSV)."""
    from .bench import run_corpus, write_reports
    from .io import find_motion_files
    from .request import Request

    try:
        ratio_list = [float(r) for r in ratios.split(",")]
        requests = [Request.create("uniform", ratio=r, interpolation=interpolation) for r in ratio_list]
    except ValueError:
        raise RequestError(
            f"--ratios {ratios!r} is not a comma-separated list of fractions in (0, 1]"
        ) from None
    _outputs([output, csv_out], [])
    files = find_motion_files(folders)
    report = run_corpus(files, requests, reading, progress=True)
    write_reports(report, output, csv_out, command="keyposer bench " + " ".join(str(f) for f in folders))
    click.echo(f"wrote {output}" + (f" and {csv_out}" if csv_out else ""))


@main.command("reduce")
@motion_options
@request_options
@click.option(
    "-o",
    "--output",
    type=click.Path(dir_okay=False, path_type=Path),
    required=True,
    help="The keys: OUT.glb or OUT.gltf, an animation with the keys at their own times; "
    "or OUT.bvh, the key poses one after another (a pose list). Beside it, OUT.keys.json.",
)
@click.option(
    "--reconstructed",
    type=click.Path(dir_okay=False, path_type=Path),
    help="Also write the full-length motion rebuilt from the keys (as --interpolation plays them) as BVH.",
)
@_fail_cleanly
def reduce_cmd(file, output, reconstructed, **given: Any) -> None:
    """Write the keys as glTF (an animation at the keys' own times) or as a BVH pose list, with OUT.keys.json."""
    from .api import extract
    from .motion import MarkerMotion
    from .report import GLTF_SUFFIXES, reduce_motion

    request, reading = given_request(given), given["reading"]
    if STDOUT in (str(output), str(reconstructed)):
        raise RequestError("reduce writes several files: give file names, not -")
    if output.suffix.lower() not in (*GLTF_SUFFIXES, ".bvh"):
        raise RequestError(f"-o {output}: write .glb, .gltf or .bvh")
    _outputs([output, output.with_suffix(".keys.json"), reconstructed], [file, reading.asf])
    motion = _load(reading, file)
    markers = isinstance(motion, MarkerMotion)
    if markers and (output.suffix.lower() == ".bvh" or reconstructed is not None):
        raise MotionFileError(file, "a C3D marker motion has no skeleton to write as BVH: write OUT.glb")
    if output.suffix.lower() in GLTF_SUFFIXES and not motion.mm_per_unit:
        raise MotionFileError(
            file, "glTF is in metres, and this file's length unit is unknown: give --unit (or --unit auto)"
        )
    result = extract(motion, request, progress=True)
    _notes(result.notes)
    reduce_motion(motion, result, output, reconstructed)
    keys_json = output.with_suffix(".keys.json")
    if output.suffix.lower() in GLTF_SUFFIXES:
        click.echo(
            f"wrote {output} ({result.count} keys at their own times, {request.interpolation} playback) and {keys_json}"
        )
        if request.interpolation == "hermite":
            click.echo(
                "Blender's glTF importer drops the tangents: import with "
                f'blender --python "$(keyposer blender-script)" -- {output}'
            )
    else:
        click.echo(
            f"wrote {output} ({result.count} key poses as a pose list, one pose per frame: not an animation; "
            f"for the keys at their own times write {output.with_suffix('.glb')}) and {keys_json} (their frames and times)"
        )
    if reconstructed:
        click.echo(
            f"wrote {reconstructed} ({motion.n_frames} frames rebuilt from the keys, {request.interpolation}; "
            f"the keys alone play the same from {output.with_suffix('.glb')})"
        )


@main.command("report")
@motion_options
@request_options
@click.option(
    "-o",
    "--output",
    "out_dir",
    type=click.Path(file_okay=False, path_type=Path),
    required=True,
    help="Folder to write the report into.",
)
@click.option(
    "--compare", "with_others", is_flag=True, help="Also run every other method at the same key count."
)
@_fail_cleanly
def report_cmd(file, out_dir, with_others, **given: Any) -> None:
    """Write a self-contained report folder: index.html (viewer, figures), keys.json, summary.csv, PNGs."""
    from .io.atomic import check_output
    from .report import write_report

    request, reading = given_request(given), given["reading"]
    check_output(out_dir, [file, reading.asf], folder=True)
    motion = _load(reading, file)
    result = write_report(motion, out_dir, request, with_others=with_others)
    _notes(result.notes)
    click.echo(
        f"{result.method}: {result.count} key-frames of {motion.n_frames}; open {out_dir / 'index.html'}"
    )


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
@reading_options
@request_options
@click.option("--workers", type=click.IntRange(min=1), help="Worker processes (default: the number of CPUs).")
@click.option(
    "--dask",
    metavar="ADDRESS|local",
    help="Run on the Dask scheduler at ADDRESS (trusted: it runs code in this process's name), "
    "or on a private local cluster.",
)
@click.option(
    "--resume",
    is_flag=True,
    help="Skip files whose outputs are complete, newer than the input, and made with the same settings.",
)
@click.option(
    "--timeout",
    type=click.FloatRange(min=0, min_open=True),
    help="Seconds a file may take (failed row beyond).",
)
@click.option("--reduce", is_flag=True, help="Also write each file's key poses as BVH.")
@click.option("--report", "with_report", is_flag=True, help="Also write each file's HTML report.")
@_fail_cleanly
def batch_cmd(inputs, out_dir, workers, dask, resume, timeout, reduce, with_report, **given: Any) -> None:
    """Key-frames for every motion file in INPUTS (files, folders, globs): one summary.csv.

    Exit status: 0 every file succeeded, 1 some failed, 2 bad arguments, 130 interrupted.
    """
    from .batch import BatchError, run_batch
    from .io.atomic import check_output

    request, reading = given_request(given), given["reading"]
    check_output(out_dir, [], folder=True)
    try:
        result = run_batch(
            inputs, out_dir, request, reading, workers=workers, dask=dask, resume=resume,
            timeout=timeout, reduce=reduce, report=with_report,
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
    from .demo import run_demo
    from .io.atomic import check_output

    check_output(out_dir, [], folder=True)
    run_demo(out_dir, click.echo)


if __name__ == "__main__":  # pragma: no cover
    main()
