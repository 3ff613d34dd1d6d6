"""The budget figures kept segment by segment are the whole playback's, to the last bit, and a key
added plays one piece, not the motion."""

from __future__ import annotations

import numpy as np
import pytest

import keyposer
from keyposer.constraints.budget_figures import SegmentFigures
from keyposer.metrics import Evaluator

WALK = "cmu_asfamc__Visdoom_mocapPlayer/07_01-walk.amc"
GAIT = "c3d_gait__keenon_nimblephysics/JA1Gait35.c3d"  # markers, with gaps


def _key_sets(n: int, seed: int) -> list[np.ndarray]:
    """Key sets a budget search meets: with and without the ends, sparse and dense, and one key added."""
    rng = np.random.default_rng(seed)
    sets = []
    for count in (2, 5, 17, 60):
        inner = rng.choice(np.arange(1, n - 1), count, replace=False)
        sets.append(np.unique(np.concatenate([[0, n - 1], inner])))
    sets.append(np.unique(rng.choice(n, 9, replace=False)))  # ends not keys: held frames at both ends
    sets.append(np.union1d(sets[2], [int(rng.integers(1, n - 1))]))
    return sets


@pytest.mark.parametrize("weighted", [False, True])
def test_the_figures_equal_the_whole_playbacks_on_a_skeleton(data, weighted):
    motion = keyposer.load(data / WALK)
    if weighted:  # point weights and a left-out point change every average
        keep = np.delete(np.arange(motion.points().shape[1]), 3)
        motion = motion.with_error_points(keep, np.linspace(0.2, 2.0, len(keep)))
    ev = Evaluator(motion)
    kinds = ("mean", "joint", "angle", "slide")
    figures = SegmentFigures(ev, kinds)
    for keys in _key_sets(motion.n_frames, seed=1):
        assert figures.bounded_at(keys) == ev.bounded_at(keys, kinds)


def test_the_figures_equal_the_whole_playbacks_on_markers_with_gaps(data):
    motion = keyposer.load(data / GAIT)
    assert motion.point_mask is not None and not motion.point_mask.all()
    ev = Evaluator(motion)
    figures = SegmentFigures(ev, ("joint", "mean", "slide"))
    for keys in _key_sets(motion.n_frames, seed=2):
        assert figures.bounded_at(keys) == ev.bounded_at(keys, ("joint", "mean", "slide"))


def test_a_key_added_plays_only_the_piece_it_splits(data):
    motion = keyposer.load(data / WALK)
    figures = SegmentFigures(Evaluator(motion), ("joint",))
    keys = np.linspace(0, motion.n_frames - 1, 12).astype(int)
    figures.bounded_at(keys)
    assert figures.frames_played == motion.n_frames  # each frame once
    a, b = keys[4], keys[5]
    figures.bounded_at(np.union1d(keys, [(a + b) // 2]))
    assert figures.frames_played == motion.n_frames + (b - a)  # the two halves of one piece
    figures.bounded_at(keys)
    assert figures.frames_played == motion.n_frames + (b - a)  # seen before: nothing played


def test_hermite_key_sets_are_played_whole(data):
    motion = keyposer.load(data / WALK)
    ev = Evaluator(motion)
    figures = SegmentFigures(ev, ("mean", "joint"), "hermite")
    keys = np.linspace(0, motion.n_frames - 1, 20).astype(int)
    assert figures.bounded_at(keys) == ev.bounded_at(keys, ("mean", "joint"), "hermite")
    assert figures.frames_played == 0


@pytest.mark.parametrize("kind", ["joint", "angle"])
def test_keys_added_piece_by_piece_are_the_keys_added_one_at_a_time(data, kind):
    motion = keyposer.load(data / WALK)
    ev = Evaluator(motion)
    keys = keyposer.extract(motion, "near-optimal", count=8).keyframes
    bound = 0.4 * ev.bounded(keys, (kind,))[0]  # well below: many keys to add
    one_at_a_time = keys
    while True:  # the motion's worst frame, one key a playback
        (figure,), (frame,) = ev.bounded_at(one_at_a_time, (kind,))
        if figure <= bound:
            break
        one_at_a_time = np.union1d(one_at_a_time, [frame])
    figures = SegmentFigures(ev, (kind,))
    assert figures.pieces_independent
    batched = figures.keys_within(keys, np.array([bound]), most=motion.n_frames)
    assert batched is not None and len(batched) > len(keys) + 5
    assert np.array_equal(batched, one_at_a_time)
    assert figures.keys_within(keys, np.array([bound]), most=len(batched) - 1) is None
    assert not SegmentFigures(ev, (kind, "mean")).pieces_independent
