"""PNG figures for the report (matplotlib, Agg backend: no display needed)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from ..contacts import Contacts
from ..methods.isodata import IsodataDiagnostics
from ..metrics import Metrics, error_unit
from ..motion import AnyMotion, MarkerMotion

MAX_POSES = 48  # a pose sheet shows at most this many key poses


def _pyplot():
    try:
        import matplotlib
    except ImportError:  # pragma: no cover - the extra is part of make setup
        raise ImportError("figures need matplotlib: pip install 'keyposer[report]'") from None
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: Path) -> None:
    import io

    from ..io.atomic import atomic_write_bytes

    buf = io.BytesIO()
    fig.savefig(buf, format="png", dpi=110, bbox_inches="tight")  # legends outside the axes included
    _pyplot().close(fig)
    atomic_write_bytes(path, buf.getvalue())


LINE_STYLES = ["-", "--", "-.", ":", (0, (5, 1, 1, 1)), (0, (3, 1, 1, 1, 1, 1))]


def playback(motion: AnyMotion, interpolation: str = "slerp") -> str:
    """How key-frames are played back, in words, for captions."""
    if interpolation == "hermite":
        return "cubic Hermite curves with fitted tangents between key-frames"
    if isinstance(motion, MarkerMotion):
        return "linear interpolation of marker positions between key-frames"
    return "slerp of joint rotations between key-frames"


def error_over_time(
    motion: AnyMotion,
    curves: dict[str, np.ndarray],
    keys: dict[str, np.ndarray],
    path: Path,
    chosen: str,
    interpolation: str = "slerp",
    contacts: Contacts | None = None,
) -> None:
    """Per-frame reconstruction error, one line per method (``chosen`` drawn thickest),
    each method's key-frames as a row of ticks under the curves and, when the motion has
    ground contacts, a contact timeline under those (one row per contact point)."""
    plt = _pyplot()
    unit = error_unit(motion)
    t = np.arange(motion.n_frames) / motion.fps
    lanes = list(contacts.point_names) if contacts is not None and contacts.count else []
    ratios = [4, 0.35 * len(curves)] + ([0.3 * len(lanes)] if lanes else [])
    fig, axes = plt.subplots(
        len(ratios), 1, figsize=(10, 3.2 + 0.22 * (len(curves) + len(lanes))), sharex=True,
        gridspec_kw={"height_ratios": ratios, "hspace": 0.06},
    )  # fmt: skip
    ax, rug = axes[0], axes[1]
    order = [chosen] + [name for name in curves if name != chosen]
    for row, name in enumerate(order):
        curve = curves[name]
        style = LINE_STYLES[row % len(LINE_STYLES)]  # identical curves (optimal, near-optimal) stay visible
        mine = name == chosen
        label = f"{name} ({len(keys[name])} keys)" + (" - chosen" if mine else "")
        line = ax.plot(
            t, curve * unit.scale, lw=2.2 if mine else 1.1, ls=style, label=label, zorder=3 if mine else 2
        )[0]
        rug.vlines(keys[name] / motion.fps, row + 0.15, row + 0.85, color=line.get_color(), lw=1.0)
    ax.set_ylabel(f"mean position error ({unit.label})")
    ax.set_title(f"Reconstruction error per frame ({playback(motion, interpolation)})")
    ax.set_xlim(0, max(t[-1], 1e-9))
    ax.set_ylim(bottom=0)
    ax.grid(alpha=0.3)
    ax.legend(loc="upper left", bbox_to_anchor=(1.01, 1.0), fontsize=8, borderaxespad=0)
    rug.set_yticks(np.arange(len(order)) + 0.5, order, fontsize=7)
    rug.set_ylim(len(order), 0)
    rug.tick_params(axis="y", length=0)
    if lanes and contacts is not None:
        lane = axes[2]
        for row, intervals in enumerate(contacts.intervals):
            spans = [(a / motion.fps, (b + 1 - a) / motion.fps) for a, b in intervals]
            lane.broken_barh(spans, (row + 0.2, 0.6), color="0.35")
        lane.set_yticks(np.arange(len(lanes)) + 0.5, lanes, fontsize=7)
        lane.set_ylim(len(lanes), 0)
        lane.tick_params(axis="y", length=0)
        lane.set_xlabel("time (s); ticks: each method's key-frames; bars: ground contacts of the original")
    else:
        rug.set_xlabel("time (s); ticks: each method's key-frames")
    fig.align_ylabels(list(axes))
    save(fig, path)


def point_errors(motion: AnyMotion, metrics: Metrics, keys: np.ndarray, path: Path, method: str) -> None:
    """A heat strip: each error point's (joint's or marker's) error over time, key-frames marked."""
    plt = _pyplot()
    p = metrics.per_point
    assert p is not None and p.per_frame is not None
    unit = error_unit(motion)
    data = p.per_frame.T * unit.scale  # (P, N)
    rows = len(p.names)
    fig, ax = plt.subplots(figsize=(10, 1.2 + 0.14 * rows))
    extent = (0.0, max(motion.n_frames - 1, 1) / motion.fps, rows - 0.5, -0.5)
    image = ax.imshow(data, aspect="auto", interpolation="nearest", cmap="magma", extent=extent)
    for k in keys:
        ax.axvline(k / motion.fps, color="#7fdbff", lw=0.5, alpha=0.6)
    ax.set_yticks(np.arange(rows), p.names, fontsize=max(4, min(7, 400 // max(rows, 1))))
    ax.set_xlabel("time (s); cyan lines: key-frames")
    worst = p.names[p.worst]
    ax.set_title(
        f"Error of each {'marker' if isinstance(motion, MarkerMotion) else 'joint'} over time ({method}); "
        f"worst: {worst} at frame {p.worst_frame}, {p.max[p.worst] * unit.scale:.3g} {unit.label}",
        fontsize=9,
    )
    fig.colorbar(image, ax=ax, label=f"position error ({unit.label})", pad=0.01)
    save(fig, path)


def _camera(yaw_deg: float = 35.0, pitch_deg: float = 12.0) -> np.ndarray:
    """A fixed view: rows are the screen x and y axes in world coordinates (Y up)."""
    yaw, pitch = np.radians(yaw_deg), np.radians(pitch_deg)
    right = np.array([np.cos(yaw), 0.0, -np.sin(yaw)])
    forward = np.array([np.sin(yaw) * np.cos(pitch), -np.sin(pitch), np.cos(yaw) * np.cos(pitch)])
    up = np.cross(forward, right)
    return np.stack([right, up])


def display_points(motion: AnyMotion) -> np.ndarray:
    """``(N, P, 3)`` what figures draw, Y up: joints and End Sites, or a C3D's markers."""
    pts = motion.points() if isinstance(motion, MarkerMotion) else motion.fk(end_sites=True)
    if motion.up_axis == 2:  # Z up -> Y up (a rotation about X)
        pts = np.stack([pts[..., 0], pts[..., 2], -pts[..., 1]], axis=-1)
    elif motion.up_axis == 0:
        pts = np.stack([-pts[..., 1], pts[..., 0], pts[..., 2]], axis=-1)
    return pts


def display_centre(motion: AnyMotion, pts: np.ndarray) -> np.ndarray:
    """``(N, 3)`` the point each drawing centres on: the body's root (below a dummy root), or a
    marker cloud's centroid."""
    return pts.mean(axis=1) if isinstance(motion, MarkerMotion) else pts[:, motion.body_root]


def skeleton_edges(motion: AnyMotion) -> list[tuple[int, int]]:
    """Bones as pairs of indices into ``display_points``; none for a marker cloud."""
    if isinstance(motion, MarkerMotion):
        return []
    above = set(motion.dummy_chain)  # no bone from a dummy root at the origin to the body
    edges = [(int(p), k) for k, p in enumerate(motion.parents) if p >= 0 and p not in above]
    edges += [(int(j), motion.n_joints + e) for e, j in enumerate(motion.end_sites)]
    return edges


def pose_sheet(motion: AnyMotion, keys: np.ndarray, path: Path, method: str) -> None:
    """The key poses as stick figures in a grid, one camera and one scale for all."""
    plt = _pyplot()
    keys = np.asarray(keys)
    shown = (
        keys
        if len(keys) <= MAX_POSES
        else keys[np.round(np.linspace(0, len(keys) - 1, MAX_POSES)).astype(int)]
    )
    pts = display_points(motion[shown])
    cam = _camera()
    edges = skeleton_edges(motion)
    # each pose centred on its root (a cloud: its centroid) over the floor, so a walk stays in its cell
    centred = pts - np.array([1.0, 0.0, 1.0]) * display_centre(motion, pts)[:, None, :]
    screen = np.einsum("fpk,sk->fps", centred, cam)
    lo, hi = screen.reshape(-1, 2).min(0), screen.reshape(-1, 2).max(0)
    span = float((hi - lo).max()) * 1.08
    mid = (lo + hi) / 2
    cols = min(8, len(shown))
    rows = int(np.ceil(len(shown) / cols))
    fig, axes = plt.subplots(rows, cols, figsize=(1.6 * cols, 2.1 * rows), squeeze=False)
    for ax in axes.ravel():
        ax.set_axis_off()
    for i, frame in enumerate(shown):
        ax = axes.ravel()[i]
        s = screen[i]
        for a, b in edges:
            ax.plot(
                [s[a, 0], s[b, 0]], [s[a, 1], s[b, 1]], "-", color="#1f4e79", lw=1.4, solid_capstyle="round"
            )
        if isinstance(motion, MarkerMotion):
            ax.plot(s[:, 0], s[:, 1], ".", color="#1f4e79", ms=3)
        else:
            ax.plot(s[0, 0], s[0, 1], "o", color="#c0392b", ms=2.5)
        ax.set_xlim(mid[0] - span / 2, mid[0] + span / 2)
        ax.set_ylim(mid[1] - span / 2, mid[1] + span / 2)
        ax.set_aspect("equal")
        ax.set_title(f"frame {int(frame)}\n{frame / motion.fps:.2f} s", fontsize=7)
    unit = motion.unit or "file units"
    extent = span if not motion.mm_per_unit else span * motion.mm_per_unit / 1000.0
    extent_txt = f"{extent:.2f} m" if motion.mm_per_unit else f"{span:.3g} {unit}"
    note = f" (every {len(keys) / len(shown):.1f}th of {len(keys)})" if len(shown) < len(keys) else ""
    fig.suptitle(
        f"Key {'marker clouds' if isinstance(motion, MarkerMotion) else 'poses'} chosen by {method}{note}; "
        f"same camera and scale in every cell (cell = {extent_txt})",
        fontsize=9,
    )
    fig.tight_layout(rect=(0, 0, 1, 0.96))
    save(fig, path)


def isodata_step1(motion: AnyMotion, diag: IsodataDiagnostics, keys: np.ndarray, path: Path) -> None:
    """The adjacent-frame distances, the two-class threshold DT and the final segments."""
    plt = _pyplot()
    assert diag.adjacent_distances is not None and diag.segments is not None and diag.DT is not None
    d = np.asarray(diag.adjacent_distances)
    t = (np.arange(len(d)) + 0.5) / motion.fps
    fig, ax = plt.subplots(figsize=(10, 3.6))
    for i, (start, end) in enumerate(diag.segments):
        ax.axvspan(start / motion.fps, (end + 1) / motion.fps, color="#d6e4f0" if i % 2 else "#f3e5d8", lw=0)
    ax.semilogy(
        t, np.maximum(d, 1e-12), lw=1.0, color="#1f4e79", label="distance between adjacent frames (eq. 5)"
    )
    ax.axhline(diag.DT, color="#c0392b", lw=1.2, ls="--", label=f"DT = {diag.DT:.3g} (two-class threshold)")
    for k in keys:
        ax.axvline(k / motion.fps, color="#555555", lw=0.6, alpha=0.6)
    ax.set_xlabel("time (s)")
    unit = motion.unit or "file units"
    ax.set_ylabel(
        f"mean squared marker distance ({unit}²)"
        if isinstance(motion, MarkerMotion)
        else "weighted squared quaternion distance (unitless)"
    )
    ax.set_title(f"isodata step 1: {len(diag.segments)} final segments shaded, key-frames as grey lines")
    ax.set_xlim(0, len(d) / motion.fps)
    ax.legend(loc="lower left", fontsize=8, framealpha=0.9)
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    save(fig, path)
