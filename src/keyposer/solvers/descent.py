"""The played worst frame lowered segment by segment: a max objective's keys under slerp, judged
by the motion as it plays, not by the proxy.

Under slerp a frame between keys ``a < b`` is played from those two keys alone, so the played
worst frame of the motion is a max over segments, each exact on its own::

    W(keys) = max_j w(k_j, k_{j+1}),      w(a, b) = max_{a<u<b} e_u(a, b)

(``e_u``: frame ``u``'s mean point error, ``metrics.Evaluator.segment_worst``). The proxy's
min-max keys (``objectives/worst.py``: linear interpolation of positions, squared) are near
these, but the proxy is not what plays: on rotating limbs slerp's arc is not the positions'
chord, and its worst segment is often not the played one. Each round takes the played worst
segment ``j`` and moves one of its two keys ``i`` (``k_j`` or ``k_{j+1}``, not a pin) to the
place ``p`` between its neighbours that lowers the larger of its two segments most. Every place
is screened by the proxy ``c`` calibrated on each segment by what its playback showed::

    w(k_{i-1}, p) ~ rho_{i-1} sqrt(c(k_{i-1}, p)),    rho_s = w_s / sqrt(c_s)  (the segment's now)

(the proxy's shape along a segment is right where its scale is not), and the ``TOP`` best of
each key are played, both their segments, in one batch; the best that lowers ``w_j`` is kept,
its two segments' ``w`` and ``rho`` updated. A round plays about ``4 TOP`` average gaps of
frames (a full playback is ``K`` of them); rounds stop when no place lowers the worst segment,
or after ``rounds``. Only a lower worst segment is kept: ``W`` never rises.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Protocol, runtime_checkable

import numpy as np

TOP = 2  # places played a key a round (docs/benchmarks.md: 1 and 4 measured)


@runtime_checkable
class Around(Protocol):
    """What the descent reads of the proxy: each segment's cost, and a key's two segments at every
    place between its neighbours at once (``objectives/worst.py``)."""

    def cost(self, a: np.ndarray | int, b: np.ndarray | int) -> np.ndarray: ...

    def around(self, lo: int, hi: int) -> tuple[np.ndarray, np.ndarray]: ...


def lower_worst_segment(
    segment_worst: Callable[[np.ndarray, np.ndarray], np.ndarray],
    proxy: Around,
    keyframes: np.ndarray,
    pins: tuple[int, ...] = (),
    rounds: int | None = None,
) -> tuple[np.ndarray, int]:
    """``keyframes`` after rounds of moves of the played worst segment's keys (module docs);
    (keys, frames played). ``segment_worst(a, b)``: each segment's played worst frame
    (``Evaluator.segment_worst``); ``proxy``: the objective the keys were chosen on (its ``cost``);
    ``rounds``: at most this many (default: one per key)."""
    keys = np.array(keyframes, dtype=np.intp)
    if len(keys) < 3:
        return keys, 0
    movable = ~np.isin(keys, np.asarray(pins, dtype=np.intp))
    movable[[0, -1]] = False
    played = segment_worst(keys[:-1], keys[1:])
    frames = int(keys[-1] - keys[0] - (len(keys) - 1))
    scale = _scales(played, proxy.cost(keys[:-1], keys[1:]))
    for _ in range(len(keys) if rounds is None else rounds):
        j = int(np.argmax(played))
        worst = played[j]
        if worst <= 0:
            break
        places = [(i, p) for i in (j, j + 1) if movable[i] for p in _screened(proxy, keys, scale, i)]
        if not places:
            break
        i_s = np.array([i for i, _ in places], dtype=np.intp)
        p_s = np.array([p for _, p in places], dtype=np.intp)
        a = np.stack([keys[i_s - 1], p_s], axis=1).ravel()
        b = np.stack([p_s, keys[i_s + 1]], axis=1).ravel()
        found = segment_worst(a, b).reshape(-1, 2)
        frames += int((b - a - 1).sum())
        best = int(np.argmin(found.max(axis=1)))
        if found[best].max() >= worst:
            break
        i = int(i_s[best])
        keys[i] = p_s[best]
        played[i - 1 : i + 1] = found[best]
        scale[i - 1 : i + 1] = _scales(found[best], proxy.cost(keys[i - 1 : i + 1], keys[i : i + 2]))
    return keys, frames


def _scales(played: np.ndarray, proxy: np.ndarray) -> np.ndarray:
    """``rho = w / sqrt(c)`` of each segment (1 where the proxy sees no error: it has no scale)."""
    root = np.sqrt(np.maximum(proxy, 0.0))
    return np.divide(played, root, out=np.ones_like(played), where=root > 0)


def _screened(proxy: Around, keys: np.ndarray, scale: np.ndarray, i: int) -> list[int]:
    """The :data:`TOP` places of key ``i`` between its neighbours (its own left out) of least
    predicted played worst, the larger of its two segments' (module docs)."""
    lo, hi = int(keys[i - 1]), int(keys[i + 1])
    if hi - lo < 3:  # no place but its own
        return []
    left, right = proxy.around(lo, hi)
    predicted = np.maximum(
        scale[i - 1] * np.sqrt(np.maximum(left, 0.0)), scale[i] * np.sqrt(np.maximum(right, 0.0))
    )
    predicted[keys[i] - lo - 1] = np.inf  # its own place
    order = np.argsort(predicted, kind="stable")[:TOP]
    return [lo + 1 + int(q) for q in order if np.isfinite(predicted[q])]
