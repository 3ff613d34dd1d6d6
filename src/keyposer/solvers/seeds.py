"""Where the solvers start: key-frames spread by the asymptotically optimal key density of linear
interpolation (:func:`density_seed`), around pinned frames (:func:`pinned_seed`), or another
count's keys brought to this count (:func:`reseed`, an error budget's next trial). Each works on
any segment objective's ``cost``."""

from __future__ import annotations

import numpy as np

from ..objectives.base import SegmentObjective


def with_ends(keys: np.ndarray, n_frames: int) -> np.ndarray:
    return np.unique(np.concatenate([np.asarray(keys, dtype=np.intp), [0, n_frames - 1]]))


def allocate(shares: np.ndarray, room: np.ndarray, total: int) -> np.ndarray:
    """``total`` keys over stretches in proportion to ``shares``, at most ``room`` each: each round
    shares what is left among the stretches with room (whole keys), the largest share taking a
    single key when no stretch's share reaches a whole one."""
    give = np.zeros(len(shares), dtype=np.intp)
    total = int(min(total, room.sum()))
    while give.sum() < total:
        open_ = give < room
        weights = np.where(open_, shares, 0.0)
        if weights.sum() <= 0:
            weights = open_.astype(np.float64)
        ideal = weights / weights.sum() * (total - give.sum())
        step = np.minimum(np.floor(ideal).astype(np.intp), room - give)
        if step.sum() == 0:
            step[int(np.argmax(np.where(open_, ideal, -1.0)))] = 1
        give += step
    return give


def cumulative_density(costs: SegmentObjective, k: int) -> np.ndarray:
    """``(N,)`` the cumulative key density of ``density_seed`` for ``k`` keys (trapezoids over frames)."""
    n = costs.n
    h = max(1, round((n - 1) / (k - 1) / 2))
    t = np.arange(n)
    local = costs.cost(np.clip(t - h, 0, n - 1), np.clip(t + h, 0, n - 1))
    rho = local**0.2
    rho += 1e-9 * rho.max() + 1e-300  # still stretches still get a few keys, evenly
    return np.concatenate([[0.0], np.cumsum(0.5 * (rho[1:] + rho[:-1]))])


def density_seed(costs: SegmentObjective, k: int) -> np.ndarray:
    """``k`` keys spaced by the asymptotically optimal density of linear interpolation.

    A segment of length ``h`` around frame ``t`` costs about ``|x''(t)|^2 h^5``,
    so the total error for a key density ``rho`` is smallest with ``rho``
    proportional to ``|x''|^(2/5)``. ``|x''(t)|^2`` is read off the cost of the
    segment ``t - h .. t + h`` with ``h`` half an average gap (which smooths
    the noise of a second difference at the scale the keys can resolve); the
    keys are then the quantiles of the cumulative density. ``O(N D)``.
    """
    n = costs.n
    cum = cumulative_density(costs, k)
    keys = np.searchsorted(cum, cum[-1] * np.arange(k) / (k - 1))
    # strictly increasing, first and last frame included
    i = np.arange(k)
    keys = np.minimum(np.maximum.accumulate(np.clip(keys, 0, n - 1) - i), n - k) + i
    keys[0], keys[-1] = 0, n - 1
    return keys.astype(np.intp)


def reseed(costs: SegmentObjective, keys: np.ndarray, k: int, pins: tuple[int, ...] = ()) -> np.ndarray:
    """``keys`` (another count's refined keys, with the ends) brought to ``k`` keys, the seed of a
    warm start: to add keys, the segments of highest cost split at their middles; to drop keys,
    those whose removal raises the cost least, ``cost(a, c) - cost(a, b) - cost(b, c)`` for a key
    ``b`` between ``a`` and ``c``, no two neighbours in one round, never an end or a pin."""
    keys = with_ends(keys, costs.n)
    k = max(k, len(set(pins) | {0, costs.n - 1}))
    held = np.isin(keys, np.asarray(pins, dtype=np.intp))
    while len(keys) < k:
        cost = np.where(np.diff(keys) >= 2, costs.cost(keys[:-1], keys[1:]), -np.inf)
        split = np.argsort(-cost, kind="stable")[: min(k - len(keys), int(np.isfinite(cost).sum()))]
        if not len(split):
            break
        keys = np.union1d(keys, (keys[split] + keys[split + 1]) // 2)
        held = np.isin(keys, np.asarray(pins, dtype=np.intp))
    while len(keys) > k:
        a, b, c = keys[:-2], keys[1:-1], keys[2:]
        rise = costs.cost(a, c) - costs.cost(a, b) - costs.cost(b, c)
        rise[held[1:-1]] = np.inf
        drop = np.zeros(len(keys), dtype=bool)
        for i in np.argsort(rise, kind="stable")[: len(keys) - k]:
            if np.isfinite(rise[i]) and not (drop[i] or drop[i + 2]):  # keys[i + 1], its neighbours kept
                drop[i + 1] = True
        if not drop.any():
            break
        keys, held = keys[~drop], held[~drop]
    return keys


def pinned_seed(costs: SegmentObjective, k: int, pins: tuple[int, ...]) -> np.ndarray:
    """``k`` keys holding ``pins``: the pins and the ends, the rest spread by the key density."""
    n = costs.n
    bounds = np.unique(np.concatenate([[0, n - 1], np.asarray(pins, dtype=np.intp)]))
    k = max(k, len(bounds))
    cum = cumulative_density(costs, k)
    give = allocate(cum[bounds[1:]] - cum[bounds[:-1]], np.diff(bounds) - 1, k - len(bounds))
    keys = [bounds]
    for a, b, c in zip(bounds[:-1], bounds[1:], give, strict=True):
        if c:  # c keys at the density's quantiles inside (a, b)
            inner = np.searchsorted(cum, cum[a] + (cum[b] - cum[a]) * np.arange(1, c + 1) / (c + 1))
            inner = np.clip(inner, a + 1, b - 1)
            inner = np.minimum(np.maximum.accumulate(inner - np.arange(c)), b - c) + np.arange(c)
            keys.append(inner)
    return np.unique(np.concatenate(keys)).astype(np.intp)
