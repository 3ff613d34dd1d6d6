"""Key moves judged by the played error: the error keyposer reports, not a proxy of it.

`near-optimal` and `optimal` optimise a segment proxy (``segments.py``,
``objectives/hermite_curve.py``); what users are shown is the mean position error of
the motion *played* from the keys (``metrics.py``). This polish moves keys to
lower the played error itself, in sweeps:

With keys ``k_0 < ... < k_K`` (ends and pins held) and ``e_u(K)`` the played
error of frame ``u`` (the mean over error points of the distance to the
original), a half-sweep takes every other interior key (``i`` odd, then even)
and, for each offset ``d`` in ``{-s, +s}``, plays the motion with all those keys
moved by ``d`` at once. Under slerp a frame between ``k_{i-1}`` and ``k_{i+1}``
depends on those three keys only, and the moved keys' windows
``(k_{i-1}, k_{i+1})`` are disjoint, so each key takes the offset (or none) that
lowers

    E_i(d) = sum_{k_{i-1} < u < k_{i+1}} e_u

most, independently of the others, and the total falls with every half-sweep.
The step ``s`` starts at an eighth of the average gap between keys and halves
whenever a sweep moves no key, down to single frames. A sweep costs about 6
playbacks of the whole motion (two trials and one to confirm per half-sweep).
Under hermite the fitted tangents couple neighbouring windows a little, so the
total is measured after each half-sweep and a half-sweep that raised it is
undone: the result is never worse than its start under either model.
"""

from __future__ import annotations

import numpy as np

from ..metrics import Evaluator

STEP = 1 / 8  # the first moves, in average gaps between keys; halved until single frames


def _window_sums(errors: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``sum_{lo < u < hi} errors_u`` for each window (NaN frames, measured nowhere, count 0)."""
    cum = np.concatenate([[0.0], np.cumsum(np.nan_to_num(errors))])
    return cum[hi] - cum[lo + 1]


def polish(
    evaluator: Evaluator,
    keyframes: np.ndarray,
    interpolation: str,
    sweeps: int,
    pins: tuple[int, ...] = (),
) -> tuple[np.ndarray, int]:
    """``keyframes`` after up to ``sweeps`` sweeps (module docs); (keys, playbacks run)."""
    keys = np.array(keyframes, dtype=np.intp)
    base = evaluator.frame_errors(keys, interpolation)
    total, plays = float(np.nansum(base)), 1
    movable = ~np.isin(keys, np.asarray(pins, dtype=np.intp))
    gap = (keys[-1] - keys[0]) / max(len(keys) - 1, 1)
    step = max(1, int(gap * STEP))
    for _ in range(sweeps):
        moved = False
        for parity in (1, 2):
            idx = np.arange(parity, len(keys) - 1, 2)
            idx = idx[movable[idx]]
            if not len(idx):
                continue
            lo, hi = keys[idx - 1], keys[idx + 1]
            best = _window_sums(base, lo, hi)
            shift = np.zeros(len(idx), dtype=np.intp)
            for d in (-step, step):
                new = keys[idx] + d
                ok = (new > lo) & (new < hi)
                if not ok.any():
                    continue
                trial = keys.copy()
                trial[idx[ok]] = new[ok]
                local = _window_sums(evaluator.frame_errors(trial, interpolation), lo, hi)
                plays += 1
                better = ok & (local < best)
                best, shift = np.where(better, local, best), np.where(better, d, shift)
            if not shift.any():
                continue
            trial = keys.copy()
            trial[idx] += shift
            errors = evaluator.frame_errors(trial, interpolation)
            plays += 1
            if float(np.nansum(errors)) < total:  # always under slerp; checked for hermite's tangents
                keys, base, total, moved = trial, errors, float(np.nansum(errors)), True
        if not moved:
            if step == 1:
                break
            step //= 2  # finer moves once the coarse ones stop paying
    return keys, plays
