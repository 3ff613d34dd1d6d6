"""``summary.csv``: one row per method and file, the same layout for ``batch`` and ``report``.

Lengths are in file units and, where they can be known, in mm and % of body
height (empty otherwise: the key file says why). Text cells that a spreadsheet
would run as a formula (starting ``=``, ``+``, ``-``, ``@``) are quoted with a
leading apostrophe.
"""

from __future__ import annotations

import csv
import io
from typing import Any

from .api import Comparison
from .motion import AnyMotion, Motion

COLUMNS = [
    "path",
    "format",
    "frames",
    "fps",
    "unit",
    "skeleton",
    "method",
    "interpolation",
    "key_count",
    "compression_percent",
    "mean_position_error",
    "max_frame_position_error",
    "rms_position_error",
    "mean_position_error_mm",
    "max_frame_position_error_mm",
    "mean_position_error_percent_height",
    "max_frame_position_error_percent_height",
    "worst_frame",
    "worst_point",
    "worst_point_frame",
    "worst_point_error",
    "worst_point_error_mm",
    "mean_angle_error_deg",
    "max_angle_error_deg",
    "contacts",
    "slide_travel_max",
    "slide_travel_max_mm",
    "slide_speed_p95_mm_per_s",
    "original_slide_speed_p95_mm_per_s",
    "selection_seconds",
    "status",
    "error",
    "warnings",
    "keyframes",
]
TIMING_COLUMNS = ("selection_seconds",)  # the only cells that differ between identical runs


def summary_row(motion: AnyMotion, row: Comparison) -> dict[str, Any]:
    """The summary row of one method's keys on ``motion``."""
    metrics = row.metrics.to_dict()
    out: dict[str, Any] = dict.fromkeys(COLUMNS, "")
    out.update({c: metrics[c] for c in COLUMNS if c in metrics})
    out.update({c: v for c, v in metrics.get("per_point", {}).items() if c in COLUMNS})
    points = row.metrics.per_point
    if points is not None and points.angle_max_deg is not None and len(points.angle_max_deg):
        out["max_angle_error_deg"] = float(points.angle_max_deg.max())
    slide = metrics.get("foot_slide")
    if slide is not None:  # empty cells without contacts: the key file says why
        out.update(
            contacts=slide["contacts"],
            slide_travel_max=slide["travel_max"],
            slide_travel_max_mm=slide["travel_max_mm"],
            slide_speed_p95_mm_per_s=slide["speed_p95_mm_per_s"],
            original_slide_speed_p95_mm_per_s=slide["original_speed_p95_mm_per_s"],
        )
    out.update(
        path=motion.source or "",
        format=motion.format,
        frames=motion.n_frames,
        fps=float(f"{motion.fps:.6g}"),
        unit=motion.unit or "",
        skeleton=(motion.skeleton_source if isinstance(motion, Motion) else None) or "",
        method=row.result.method,
        selection_seconds=row.result.seconds,
        status="ok",
        warnings=" | ".join(motion.warnings),
        keyframes=" ".join(str(int(k)) for k in row.result.keyframes),
    )
    return out


def failed_row(path: str, method: str, message: str, fmt: str = "") -> dict[str, Any]:
    out: dict[str, Any] = dict.fromkeys(COLUMNS, "")
    out.update(path=path, format=fmt, method=method, status="failed", error=message)
    return out


def _cell(value: Any) -> Any:
    if value is None:
        return ""
    if isinstance(value, str) and value[:1] in ("=", "+", "-", "@", "\t", "\r"):
        return "'" + value
    return value


def to_csv(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=COLUMNS, lineterminator="\n")
    writer.writeheader()
    for r in rows:
        writer.writerow({c: _cell(r.get(c)) for c in COLUMNS})
    return buf.getvalue()
