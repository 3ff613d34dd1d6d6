"""The positions every objective is built from: the motion's error points, and near-optimal's
projection of them onto their principal components (a few dozen numbers per frame instead of
``3 x points``), computed once per motion."""

from __future__ import annotations

import weakref

import numpy as np

from ..motion import AnyMotion

PCA_KEEP = 1.0 - 1e-6  # variance kept by the projection


def detrended(x: np.ndarray) -> np.ndarray:
    """A copy of ``(N, D)`` positions less their least-squares linear trend over time.

    Linear interpolation (and a cubic Hermite curve) reproduces a linear trend exactly, so no
    segment's cost changes, but the prefix sums of a cost stay small (a walk's root drifts metres)
    and lose no precision. The basis ``(1, t - mean t)`` is orthogonal, so the fit is a mean and one
    matrix-vector product.
    """
    x = np.array(x, dtype=np.float64)  # a copy: detrended in place
    n = len(x)
    if n:
        x -= x.mean(axis=0)
        t = np.arange(n, dtype=np.float64)
        tc = t - t.mean()
        if n > 1:
            x -= np.outer(tc, (tc @ x) / (tc @ tc))
    return x


def reduced_positions(motion: AnyMotion, pts: np.ndarray | None = None) -> tuple[np.ndarray, int, int]:
    """Positions of the error points (``motion.selection_points()``, unless given) on their
    principal components; (x, dims, points)."""
    pts = motion.selection_points() if pts is None else pts
    x = pts.reshape(motion.n_frames, -1)
    x = x - x.mean(axis=0)
    n, width = x.shape
    if n < 3:
        return x, width, pts.shape[1]
    if width <= n:  # the components from the (3P)^2 covariance
        w, v = np.linalg.eigh(x.T @ x)
        w, v = w[::-1], v[:, ::-1]
        d = _kept(w, width)
        return x @ v[:, :d], d, pts.shape[1]
    # More coordinates than frames (a face rig, a dense marker set): the same projections
    # from the N^2 Gram matrix, x v_i = u_i sqrt(w_i), so cost stays linear in the points.
    w, u = np.linalg.eigh(x @ x.T)
    w, u = np.maximum(w[::-1], 0.0), u[:, ::-1]
    d = _kept(w, n)
    return u[:, :d] * np.sqrt(w[:d]), d, pts.shape[1]


def _kept(w: np.ndarray, most: int) -> int:
    """Components holding all but ``1 - PCA_KEEP`` of the variance (eigenvalues ``w``, descending)."""
    total = w.sum()
    d = most if total <= 0 else int(np.searchsorted(np.cumsum(w) / total, PCA_KEEP)) + 1
    return max(1, min(d, most))


# What near-optimal computes of a motion before any count: an error budget, --contacts keep and
# pins select on one motion many times. Keyed weakly: it lives as long as the motion does.
_PREPARED: weakref.WeakKeyDictionary[AnyMotion, tuple[np.ndarray, tuple[np.ndarray, int, int]]] = (
    weakref.WeakKeyDictionary()
)


def prepared(motion: AnyMotion) -> tuple[np.ndarray, tuple[np.ndarray, int, int]]:
    """The motion's selection points and their principal components (:func:`reduced_positions`),
    computed once per motion."""
    if motion not in _PREPARED:
        pts = motion.selection_points()
        _PREPARED[motion] = (pts, reduced_positions(motion, pts))
    return _PREPARED[motion]
