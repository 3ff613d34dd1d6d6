"""Key moves judged by the played error: the error keyposer reports, not a proxy of it.

`near-optimal` and `optimal` optimise a segment proxy (``objectives/slerp_proxy.py``,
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
Under hermite (and any player with fitted tangents: the Blender extension's F-curves) the
fitted tangents couple neighbouring windows a little, so the total is measured after each half-sweep and a half-sweep that raised it is
undone: the result is never worse than its start under either model.

For an objective combined by max (``--objective worst``), ``E_i(d)`` is the window's worst
frame (its sum breaking ties): the windows of a half-sweep cover every frame between the keys
held, so the worst frame of the motion never rises, and each moved key lowers the worst of its
own window, which is what lets the next sweep move the keys of the worst window further.
The sweeps move every key by the same step, and the worst frame's two keys often have no move of
that step that lowers it while keys elsewhere still move (so the step never halves). After the
sweeps a max objective therefore spends up to ``FINISH_PLAYS`` playbacks on the worst frame's
own segment ``(k_j, k_{j+1})``: each of its two keys moved by the sweeps' steps, single frames
first, then twice that and so on up to the first step (finest first: the smallest move that
lowers the worst frame is the likeliest to exist); the first move that lowers the motion's worst
frame is kept, then the same from the new worst frame. Only a lower worst frame is kept, so it
still never rises.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

STEP = 1 / 8  # the first moves, in average gaps between keys; halved until single frames
# a max objective's playbacks on its worst segment after the sweeps (module docs): under hermite on
# the corpus at 2 / 5 / 10% keys, after one sweep from the mean objective's keys, the played worst
# frame below those keys' on 92 / 94 / 94% of files (74 / 82 / 84% without), 0.93 / 0.91 / 0.92 of
# their worst; 8 playbacks: the same files, 0.92 / 0.90 / 0.90, in about a fifth more time;
# coarsest moves first: 87 / 94 / 94% with 8
FINISH_PLAYS = 4


def _window_sums(errors: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``sum_{lo < u < hi} errors_u`` for each window (NaN frames, measured nowhere, count 0)."""
    cum = np.concatenate([[0.0], np.cumsum(np.nan_to_num(errors))])
    return cum[hi] - cum[lo + 1]


def _window_worst(errors: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    """``max_{lo < u < hi} errors_u`` for each window (0 for a window with no frame inside)."""
    e = np.nan_to_num(errors)
    out = np.zeros(len(lo))
    inside = hi > lo + 1
    if inside.any():
        # windows of one half-sweep are disjoint and in order: one reduceat over their starts
        starts = np.stack([lo[inside] + 1, hi[inside]], axis=1).ravel()
        out[inside] = np.maximum.reduceat(np.append(e, 0.0), starts)[::2]
    return out


def _half_sweep(keys: np.ndarray, movable: np.ndarray, parity: int) -> tuple[np.ndarray, ...]:
    """The movable interior keys of one parity (1: odd, 2: even; their windows are disjoint):
    their indices and their windows ``(k_{i-1}, k_{i+1})``."""
    idx = np.arange(parity, len(keys) - 1, 2)
    idx = idx[movable[idx]]
    return idx, keys[idx - 1], keys[idx + 1]


def _scores(
    errors: np.ndarray, lo: np.ndarray, hi: np.ndarray, combine: str
) -> tuple[np.ndarray, np.ndarray]:
    """Each window's objective, compared in order: its sum; for ``max`` its worst frame, then its sum."""
    sums = _window_sums(errors, lo, hi)
    if combine != "max":
        return sums, np.zeros_like(sums)
    return _window_worst(errors, lo, hi), sums


def _total(errors: np.ndarray, combine: str) -> float:
    """The played objective: the sum of the frames' errors, or the worst frame's."""
    return float(np.nanmax(errors, initial=0.0)) if combine == "max" else float(np.nansum(errors))


def _kept(new: float, old: float, combine: str) -> bool:
    """Whether a half-sweep is kept: it lowered the sum; for ``max``, it did not raise the worst
    frame (every moved window lowered its own worst: the lower maxima are what the next moves of
    the worst window need)."""
    return new <= old if combine == "max" else new < old


def polish(
    frame_errors: Callable[[np.ndarray], np.ndarray],
    keyframes: np.ndarray,
    sweeps: int,
    pins: tuple[int, ...] = (),
    combine: str = "sum",
) -> tuple[np.ndarray, int]:
    """``keyframes`` after up to ``sweeps`` sweeps (module docs); (keys, playbacks run).
    ``frame_errors(keys)`` plays the motion from ``keys`` and gives ``(N,)`` each frame's error
    (``Evaluator.frame_errors`` under an interpolation, or another player's: the Blender
    extension's F-curves). ``combine``: ``max`` lowers the worst played frame instead of the sum
    (each window's worst, its sum breaking ties)."""
    keys = np.array(keyframes, dtype=np.intp)
    base = frame_errors(keys)
    total, plays = _total(base, combine), 1
    movable = ~np.isin(keys, np.asarray(pins, dtype=np.intp))
    gap = (keys[-1] - keys[0]) / max(len(keys) - 1, 1)
    first = step = max(1, int(gap * STEP))
    for _ in range(sweeps):
        moved = False
        for parity in (1, 2):  # the second half-sweep starts from the keys the first left
            idx, lo, hi = _half_sweep(keys, movable, parity)
            if not len(idx):
                continue
            best, best_tie = _scores(base, lo, hi, combine)
            shift = np.zeros(len(idx), dtype=np.intp)
            for d in (-step, step):
                new = keys[idx] + d
                ok = (new > lo) & (new < hi)
                if not ok.any():
                    continue
                trial = keys.copy()
                trial[idx[ok]] = new[ok]
                local, local_tie = _scores(frame_errors(trial), lo, hi, combine)
                plays += 1
                better = ok & ((local < best) | ((local == best) & (local_tie < best_tie)))
                best, best_tie = np.where(better, local, best), np.where(better, local_tie, best_tie)
                shift = np.where(better, d, shift)
            if not shift.any():
                continue
            trial = keys.copy()
            trial[idx] += shift
            errors = frame_errors(trial)
            plays += 1
            if _kept(_total(errors, combine), total, combine):  # always under slerp; checked for others
                keys, base, total, moved = trial, errors, _total(errors, combine), True
        if not moved:
            if step == 1:
                break
            step //= 2  # finer moves once the coarse ones stop paying
    if combine == "max" and sweeps:
        keys, finishing = _lower_the_worst(frame_errors, keys, base, movable, first)
        plays += finishing
    return keys, plays


def _lower_the_worst(
    frame_errors: Callable[[np.ndarray], np.ndarray],
    keys: np.ndarray,
    errors: np.ndarray,
    movable: np.ndarray,
    first: int,
) -> tuple[np.ndarray, int]:
    """The keys of the worst frame's segment moved by the sweeps' steps (``first`` halved down to
    single frames), finest first, while a move lowers the worst frame (module docs), in at most
    :data:`FINISH_PLAYS` playbacks; (keys, playbacks run)."""
    steps = [first >> e for e in range(first.bit_length())][::-1]
    plays = 0
    while plays < FINISH_PLAYS:
        worst = _total(errors, "max")
        if worst <= 0:
            break
        u = int(np.nanargmax(errors))
        j = int(np.searchsorted(keys, u, side="right")) - 1  # the segment (k_j, k_{j+1}) holding u
        ends = [i for i in (j, j + 1) if 0 < i < len(keys) - 1 and movable[i]]
        trials = [
            (i, d) for s in steps for i in ends for d in (-s, s) if keys[i - 1] < keys[i] + d < keys[i + 1]
        ]
        lowered = False
        for i, d in trials[: FINISH_PLAYS - plays]:
            trial = keys.copy()
            trial[i] += d
            found = frame_errors(trial)
            plays += 1
            if _total(found, "max") < worst:
                keys, errors, lowered = trial, found, True
                break
        if not lowered:
            break
    return keys, plays
