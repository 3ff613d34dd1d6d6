"""k-means over per-frame pose features; a key-frame is the frame nearest each centre.

Features are the joint-weighted local quaternions (the features of the ISODATA
method); for a C3D marker motion, the marker positions relative to each
frame's centroid (``global_positions=True`` keeps them global). ``count - 2`` clusters, since the two end frames are always kept.
Seeded k-means++ then Lloyd iterations, so the result is deterministic. Written
here rather than taken from scipy because ``scipy.cluster.vq.kmeans2``'s
k-means++ recomputes all centre distances at each step (``O(N k^2 D)``, seconds
at a few hundred clusters); this one updates them incrementally (``O(N k D)``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..motion import AnyMotion
from .base import Diagnostics, MethodSpec, Selection
from .features import WEIGHTS_RULE, WeightSpec, pose_features
from .options import MethodOptions, boolean, integer, option


@dataclass(frozen=True)
class Options(MethodOptions):
    method = "kmeans"

    seed: int = option(0, "seed of the k-means++ start", integer(0))
    weights: WeightSpec = option("subtree", "joint weights of the pose features", WEIGHTS_RULE)
    global_positions: bool = option(
        False, "C3D markers: global positions instead of relative to each frame's centroid", boolean()
    )


@dataclass
class KmeansDiagnostics(Diagnostics):
    clusters: int
    iterations: int = 0  # Lloyd iterations run


def _sq_dist(x: np.ndarray, centres: np.ndarray) -> np.ndarray:
    """``(N, K)`` squared distances, by the norm expansion (BLAS, no ``(N, K, D)`` array)."""
    d = (x**2).sum(1)[:, None] - 2.0 * x @ centres.T + (centres**2).sum(1)[None]
    return np.maximum(d, 0.0)


def kmeans_pp(x: np.ndarray, k: int, rng: np.random.Generator) -> np.ndarray:
    n = len(x)
    idx = [int(rng.integers(n))]
    d2 = ((x - x[idx[0]]) ** 2).sum(1)
    for _ in range(1, k):
        total = d2.sum()
        nxt = int(rng.choice(n, p=d2 / total)) if total > 0 else int(rng.integers(n))
        idx.append(nxt)
        d2 = np.minimum(d2, ((x - x[nxt]) ** 2).sum(1))
    return x[idx].copy()


def kmeans(x: np.ndarray, k: int, seed: int = 0, max_iter: int = 100) -> tuple[np.ndarray, int]:
    """Centres ``(k, D)`` and the number of Lloyd iterations run."""
    rng = np.random.default_rng(seed)
    centres = kmeans_pp(x, k, rng)
    labels = None
    for it in range(1, max_iter + 1):
        new = np.argmin(_sq_dist(x, centres), axis=1)
        if labels is not None and np.array_equal(new, labels):
            return centres, it
        labels = new
        sums = np.zeros_like(centres)
        np.add.at(sums, labels, x)
        counts = np.bincount(labels, minlength=k)
        filled = counts > 0  # an empty cluster keeps its centre
        centres[filled] = sums[filled] / counts[filled, None]
    return centres, max_iter


def select(motion: AnyMotion, count: int | None, options: Options, interpolation: str = "slerp") -> Selection:
    assert count is not None  # the registry says kmeans needs a count
    k, n = count, motion.n_frames
    chosen = {0, n - 1}
    clusters = min(max(k - len(chosen), 0), n - len(chosen))
    if clusters <= 0:
        return Selection(np.array(sorted(chosen)[:k]), KmeansDiagnostics(clusters=0))
    x = pose_features(motion, options.weights, options.global_positions)
    centres, iterations = kmeans(x, clusters, options.seed)
    dist = _sq_dist(x, centres)
    # Nearest frame to each centre, not already taken (a frame serves one
    # centre, so the count is exact); centres with the closest frames go first.
    order = np.argsort(dist, axis=0, kind="stable")
    for c in np.argsort(dist.min(axis=0), kind="stable"):
        for t in order[:, c]:
            if int(t) not in chosen:
                chosen.add(int(t))
                break
    return Selection(np.array(sorted(chosen)), KmeansDiagnostics(clusters=clusters, iterations=iterations))


SPEC = MethodSpec("kmeans", "k-means over pose features: the frame nearest each centre", Options, select)
