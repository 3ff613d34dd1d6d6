"""The worst-frame objective (``--objective worst``): min-max keys, on every solver and constraint."""

from __future__ import annotations

import ast
import dataclasses
import itertools
from pathlib import Path

import numpy as np
import pytest

import keyposer
from helpers import chain_motion
from keyposer.errors import RequestError
from keyposer.objectives import segment_objective, value
from keyposer.objectives.worst import WorstFrameCosts
from keyposer.solvers.dynamic import _feasible_worst, gap_bound, solve
from keyposer.solvers.threshold import Reaching
from keyposer.solvers.windows import refine


@pytest.mark.parametrize("interpolation", ["slerp", "hermite"])
def test_a_segments_cost_is_its_worst_frames_error(interpolation):
    x = np.cumsum(np.random.default_rng(3).normal(size=(120, 9)), axis=0)
    costs = WorstFrameCosts(x, interpolation)
    a = np.array([0, 3, 10, 10, 50, 100, 7])
    b = np.array([1, 9, 11, 40, 99, 119, 8])
    expected = [costs.frame_errors(int(i), int(j)).max() for i, j in zip(a, b, strict=True)]
    assert np.allclose(costs.cost(a, b), expected, rtol=1e-12, atol=0)
    table = costs.table(30)  # the exact programme's table: under slerp from the band of the Gram matrix
    starts, lengths = np.repeat(np.arange(120), 30), np.tile(np.arange(1, 31), 120)
    inside = starts + lengths < 120
    starts, lengths = starts[inside], lengths[inside]
    each = costs.cost(starts, starts + lengths)  # every segment the table holds, costed on its own
    assert np.array_equal(table[starts, lengths - 1], each)  # the same numbers to the last bit
    assert np.isinf(table[119, 0]) and np.isinf(table[100, 29])


def test_segments_past_the_bands_width_and_pairs_costed_apart_cost_the_same(monkeypatch):
    """Under slerp a segment longer than the Gram band may hold (``BAND`` numbers) is played from
    the positions; and a pair's cost does not hang on the pairs costed with it (the windows cost
    each distinct pair once)."""
    from keyposer.objectives import worst

    x = np.cumsum(np.random.default_rng(4).normal(size=(300, 8)), axis=0)
    a = np.array([0, 5, 5, 40, 100, 200, 3])
    b = np.array([299, 90, 200, 41, 290, 260, 250])
    banded = WorstFrameCosts(x).cost(a, b)
    monkeypatch.setattr(worst, "BAND", 300 * 50)  # segments over 50 frames played directly
    narrow = WorstFrameCosts(x)
    assert narrow.widest == 50
    assert np.allclose(narrow.cost(a, b), banded, rtol=1e-9, atol=1e-12)
    assert narrow._band.shape[1] <= 51  # the band never widened past its limit
    costs = WorstFrameCosts(x)
    starts = np.arange(0, 200, 3)
    together = costs.cost(starts, starts + 57)
    alone = [costs.cost(s, s + 57)[0] for s in starts]
    assert np.array_equal(together, alone)


@pytest.mark.parametrize("interpolation", ["slerp", "hermite"])
def test_the_exact_programme_finds_the_min_max_optimum(interpolation):
    x = np.cumsum(np.random.default_rng(5).normal(size=(16, 6)), axis=0)
    costs = WorstFrameCosts(x, interpolation)
    for k in (3, 4, 5):
        brute = min(
            value(costs, np.array((0, *inner, 15))) for inner in itertools.combinations(range(1, 15), k - 2)
        )
        keys, worst = solve(costs, k, 15)
        assert len(keys) == k and keys[0] == 0 and keys[-1] == 15
        assert worst == pytest.approx(brute, rel=1e-9) and value(costs, keys) == pytest.approx(
            worst, rel=1e-9
        )
        held, _ = solve(costs, k, 15, pins=(7,))  # the optimum with a pin held
        assert 7 in held
        uniform = np.round(np.linspace(0, 15, k)).astype(np.intp)  # bounds the optimum: the same keys
        assert np.array_equal(solve(costs, k, 15, feasible=uniform)[0], keys)


@pytest.mark.parametrize("interpolation", ["slerp", "hermite"])
def test_the_programme_over_the_lengths_below_a_feasible_worst_finds_the_same_keys(interpolation):
    motion = chain_motion(n_frames=500, n_joints=5, seed=3)
    costs = segment_objective(motion.selection_points().reshape(motion.n_frames, -1), interpolation, "worst")
    k, G = 25, 120
    uniform = np.round(np.linspace(0, motion.n_frames - 1, k)).astype(np.intp)
    table = costs.table(G)
    bound = _feasible_worst(table, uniform, k, ())
    assert bound == pytest.approx(value(costs, uniform), rel=1e-12)
    # the lengths are narrowed (the test compares two programmes)
    assert np.flatnonzero((table <= bound).any(axis=0))[-1] + 1 < G
    for pins in ((), (int(uniform[9]),)):
        narrow = solve(costs, k, G, pins, feasible=uniform)
        whole = solve(costs, k, G, pins)
        assert np.array_equal(narrow[0], whole[0]) and narrow[1] == whole[1]
    # keys that are not of the search space bound nothing
    assert _feasible_worst(table, uniform[1:], k, ()) is None
    assert _feasible_worst(table, uniform, k, (int(uniform[9]) + 1,)) is None
    assert _feasible_worst(table[:, :5], uniform, k, ()) is None


def test_the_windows_lower_the_worst_segment_and_never_raise_it():
    motion = chain_motion(n_frames=900, n_joints=6, seed=2)
    costs = segment_objective(motion.selection_points().reshape(motion.n_frames, -1), "slerp", "worst")
    seed = np.round(np.linspace(0, motion.n_frames - 1, 40)).astype(np.intp)
    keys, _, worst = refine(costs, seed, pins=(int(seed[7]),))
    assert worst <= value(costs, seed) and worst == pytest.approx(value(costs, keys))
    assert int(seed[7]) in keys
    _, optimum = solve(costs, 40, 200)
    assert optimum <= worst <= 1.2 * optimum  # near the exact optimum, from a uniform start


@pytest.mark.parametrize(
    "method, interpolation", [("near-optimal", "slerp"), ("optimal", "slerp"), ("optimal", "hermite")]
)
def test_worst_keys_have_a_lower_worst_segment_than_the_mean_keys(method, interpolation):
    """On the proxy each objective is built from (what is played differs: docs/benchmarks.md);
    near-optimal under hermite minimises the played worst frame instead (the test below)."""
    motion = chain_motion(n_frames=600, n_joints=6, seed=4)
    full = segment_objective(motion.selection_points().reshape(motion.n_frames, -1), interpolation, "worst")
    mean = keyposer.extract(motion, method, count=25, interpolation=interpolation)
    worst = keyposer.extract(motion, method, count=25, interpolation=interpolation, objective="worst")
    assert worst.count == 25 and worst.request.objective == "worst"
    assert value(full, worst.keyframes) < value(full, mean.keyframes), (method, interpolation)


@pytest.mark.parametrize("seed", [4, 5, 6])
def test_near_optimal_worst_under_hermite_lowers_the_played_worst_frame(seed):
    """Under hermite the segments' free tangents are not what plays (one tangent per key): the mean
    objective's keys move on the played worst frame itself, which never rises; pins held."""
    motion = chain_motion(n_frames=600, n_joints=6, seed=seed)
    evaluator = keyposer.Evaluator(motion)
    for pins in ([], [100, 333]):
        mean = keyposer.extract(motion, count=25, interpolation="hermite", keep=pins)
        worst = keyposer.extract(motion, count=25, interpolation="hermite", keep=pins, objective="worst")
        assert worst.count == 25 and set(pins) <= set(worst.keyframes.tolist())
        assert worst.diagnostics.polish_playbacks > 0
        played = [evaluator.evaluate(r.keyframes, "hermite").max_frame_position_error for r in (mean, worst)]
        assert played[1] < played[0], (seed, pins)


class _LargestBetween:
    """A max objective whose segments never cost less than one inside them: the largest weight of
    the frames strictly between the keys (the walk is exact on it)."""

    combine = "max"

    def __init__(self, weights: np.ndarray):
        self.w, self.n = weights, len(weights)
        self.widest = self.n
        self.tie_break = _Zero(self.n)

    def cost(self, a, b):
        a, b = np.atleast_1d(a), np.atleast_1d(b)
        return np.array([self.w[i + 1 : j].max() if j - i > 1 else 0.0 for i, j in zip(a, b, strict=True)])

    def reach(self, a, length, known=None):  # costs every segment again: ``known`` may be ignored
        return self.cost(np.full(length, a), a + np.arange(1, length + 1))

    def table(self, max_gap):
        a = np.repeat(np.arange(self.n), max_gap)
        b = a + np.tile(np.arange(1, max_gap + 1), self.n)
        out = np.full(len(a), np.inf)
        out[b < self.n] = self.cost(a[b < self.n], b[b < self.n])
        return out.reshape(self.n, max_gap)


class _Zero:
    def __init__(self, n):
        self.n = n

    def cost(self, a, b):
        return np.zeros(len(np.atleast_1d(a)))

    def table(self, max_gap):
        return np.zeros((self.n, max_gap))


def test_the_threshold_walk_is_the_min_max_optimum_where_segments_grow_with_their_frames():
    from keyposer.solvers.threshold import TOLERANCE, walk_keys

    costs = _LargestBetween(np.random.default_rng(11).exponential(size=90))
    for k, pins in ((4, ()), (9, ()), (15, ()), (9, (20, 61))):
        _, optimum = solve(costs, k, 89, pins)
        seed = np.round(np.linspace(0, 89, k)).astype(np.intp)
        seed = np.unique(np.concatenate([seed[: k - len(pins)], pins, [89]]))
        keys = walk_keys(costs, k, value(costs, seed), 89, pins)
        assert keys is not None and len(keys) <= k and keys[0] == 0 and keys[-1] == 89
        assert set(pins) <= set(keys.tolist())
        assert optimum <= value(costs, keys) <= optimum * (1 + 2 * TOLERANCE), (k, pins)
    assert walk_keys(costs, 3, 0.0, 89) is None  # no 3 keys with a worst segment of 0


def test_the_walk_reaches_each_segment_from_a_frame_at_once():
    x = np.cumsum(np.random.default_rng(12).normal(size=(200, 7)), axis=0)
    costs = segment_objective(x, "slerp", "worst")
    assert isinstance(costs, Reaching) and not isinstance(segment_objective(x, "hermite", "worst"), Reaching)
    for a, length in ((0, 1), (0, 2), (5, 40), (150, 49), (60, 120), (3, 17), (0, 199)):
        each = costs.cost(np.full(length, a), a + np.arange(1, length + 1))
        assert np.allclose(costs.reach(a, length), each, rtol=1e-9, atol=1e-12), (a, length)
        for shorter in (1, 2, length // 2, length - 1):  # a reach grown from a shorter one's costs
            if 0 < shorter < length:
                grown = costs.reach(a, length, costs.reach(a, shorter))
                assert np.array_equal(grown, costs.reach(a, length)), (a, length, shorter)


def _bursts(n_frames: int, seed: int) -> keyposer.Motion:
    """A chain that rests and moves in a few quick bursts (its frames a chain motion's, resampled)."""
    dense = chain_motion(n_frames=8 * n_frames, n_joints=6, seed=seed)
    rng = np.random.default_rng(seed)
    t = np.arange(n_frames)
    centres, widths = rng.uniform(0, n_frames, 5), rng.uniform(5, 30, 5)
    speed = 0.05 + (6 * np.exp(-0.5 * ((t[:, None] - centres) / widths) ** 2)).sum(axis=1)
    frames = np.round(np.cumsum(speed) / speed.sum() * (8 * n_frames - 1)).astype(np.intp)
    return dataclasses.replace(
        dense, rotations=dense.rotations[frames], root_translation=dense.root_translation[frames]
    )


def test_near_optimal_worst_is_near_the_exact_min_max_optimum():
    """The walk finds where the keys must be from anywhere in the motion; the windows alone, from the
    key density of the mean objective, stopped 1.44 to 1.95 times above it on these motions."""
    for seed in (1, 3, 6):
        motion = _bursts(600, seed)
        full = segment_objective(motion.selection_points().reshape(motion.n_frames, -1), "slerp", "worst")
        _, optimum = solve(full, 30, gap_bound(full, 30))
        found = keyposer.extract(motion, count=30, objective="worst")
        assert not found.diagnostics.exact
        assert value(full, found.keyframes) <= 1.05 * optimum, seed


def test_worst_with_its_own_count_pins_contacts_and_budgets():
    motion = chain_motion(n_frames=500, n_joints=5, seed=1)
    own = keyposer.extract(motion, objective="worst")
    assert own.count == keyposer.extract(motion).count  # the same own-count rule as the mean objective
    pinned = keyposer.extract(motion, ratio=0.05, keep=[33, 250], objective="worst")
    assert {33, 250} <= set(pinned.keyframes.tolist())
    budget = keyposer.extract(motion, max_error="joint:2%", objective="worst")
    (joint,) = keyposer.Evaluator(motion).bounded(budget.keyframes, ("joint",))
    assert joint <= 0.02 * motion.height() * (1 + 1e-9)
    kept = keyposer.extract(motion, ratio=0.05, contacts="keep", objective="worst")
    assert kept.count >= 25


def test_methods_with_rules_of_their_own_refuse_the_worst_objective():
    motion = chain_motion(n_frames=100)
    for method in ("uniform", "isodata", "kmeans", "curve"):
        with pytest.raises(RequestError, match="needs near-optimal or optimal"):
            keyposer.extract(motion, method, ratio=0.1, objective="worst")
    with pytest.raises(RequestError, match="objective must be one of mean, worst"):
        keyposer.extract(motion, ratio=0.1, objective="median")


def test_the_package_has_no_import_cycles():
    """Every import between keyposer's modules, at the top of a module or inside a function."""
    root = Path(keyposer.__file__).parent
    modules = {
        ".".join(p.relative_to(root.parent).with_suffix("").parts).removesuffix(".__init__"): p
        for p in root.rglob("*.py")
    }
    graph: dict[str, set[str]] = {name: set() for name in modules}
    for name, path in modules.items():
        package = name if path.name == "__init__.py" else name.rpartition(".")[0]
        for node in ast.walk(ast.parse(path.read_text())):
            targets = []
            if isinstance(node, ast.ImportFrom):
                base = package.split(".")
                if node.level:
                    base = base[: len(base) - node.level + 1]
                    target = ".".join(base + ([node.module] if node.module else []))
                else:
                    target = node.module or ""
                targets = [target] + [f"{target}.{alias.name}" for alias in node.names]
            elif isinstance(node, ast.Import):
                targets = [alias.name for alias in node.names]
            graph[name] |= {t for t in targets if t in modules and t != name}
    # a package's __init__ importing its own modules is how a package is made, not a cycle
    edges = {
        n: {t for t in ts if not (modules[n].name == "__init__.py" and t.startswith(n + "."))}
        for n, ts in graph.items()
    }
    seen: dict[str, int] = {}
    stack: list[str] = []

    def visit(node: str) -> None:
        seen[node] = 1
        stack.append(node)
        for nxt in sorted(edges[node]):
            if seen.get(nxt) == 1:
                raise AssertionError("import cycle: " + " -> ".join(stack[stack.index(nxt) :] + [nxt]))
            if nxt not in seen:
                visit(nxt)
        stack.pop()
        seen[node] = 2

    for node in sorted(edges):
        if node not in seen:
            visit(node)


def test_the_polish_on_the_played_worst_frame_never_raises_it():
    from keyposer.solvers.polish import polish

    motion = chain_motion(n_frames=400, n_joints=6, seed=8)
    evaluator = keyposer.Evaluator(motion)
    keys = keyposer.extract(motion, count=20, objective="worst").keyframes
    before = float(evaluator.frame_errors(keys).max())
    moved, plays = polish(
        lambda k: evaluator.frame_errors(k, "slerp"), keys, 3, pins=(int(keys[4]),), combine="max"
    )
    assert len(moved) == len(keys) and int(keys[4]) in moved and plays > 1
    assert float(evaluator.frame_errors(moved).max()) <= before


@pytest.mark.parametrize("interpolation", ["slerp", "hermite"])
def test_the_worst_segments_own_moves_lower_the_worst_frame_and_hold_pins(interpolation):
    """After the sweeps, a max objective moves the two keys of the worst frame's segment, finest
    first, only while the worst frame falls, within its playbacks; pinned keys stay."""
    from keyposer.solvers.polish import FINISH_PLAYS, _lower_the_worst

    motion = chain_motion(n_frames=400, n_joints=6, seed=8)
    evaluator = keyposer.Evaluator(motion)
    errors = lambda k: evaluator.frame_errors(k, interpolation)  # noqa: E731
    keys = np.linspace(0, 399, 21).round().astype(np.intp)
    start = errors(keys)
    movable = np.ones(len(keys), dtype=bool)
    movable[[0, -1]] = False
    moved, plays = _lower_the_worst(errors, keys, start, movable, 2)
    assert 1 <= plays <= FINISH_PLAYS
    assert errors(moved).max() < start.max()
    changed = np.flatnonzero(moved != keys)
    assert 1 <= len(changed) <= plays and np.all(np.abs(moved - keys) <= 2)
    segment = int(np.searchsorted(keys, int(np.argmax(start)), side="right")) - 1
    assert changed[0] in (segment, segment + 1)  # the first move: a key of the worst segment
    held = movable.copy()
    held[[segment, segment + 1]] = False  # the worst segment's keys pinned: nothing to move
    same, none = _lower_the_worst(errors, keys, start, held, 2)
    assert np.array_equal(same, keys) and none == 0


def test_a_slerp_segments_played_worst_frame_is_the_playbacks():
    """``Evaluator.segment_worst``: each segment played from its two keys alone gives the worst frame
    between them of the whole playback, markers with gaps and weighted points included."""
    rng = np.random.default_rng(1)
    positions = np.cumsum(rng.normal(size=(300, 8, 3)), axis=0)
    measured = rng.random((300, 8)) > 0.2  # C3D gaps: left out of each frame's mean
    measured[40:45] = False  # frames with no point measured: NaN, no error
    markers = keyposer.MarkerMotion.from_arrays(positions, 120.0, measured=measured, unit="mm")
    for motion in (chain_motion(n_frames=300, n_joints=6, seed=3), markers):
        evaluator = keyposer.Evaluator(motion)
        keys = np.unique(np.r_[0, rng.choice(motion.n_frames, 14), motion.n_frames - 1])
        errors = np.nan_to_num(evaluator.frame_errors(keys))
        expected = [errors[a + 1 : b].max(initial=0.0) for a, b in itertools.pairwise(keys)]
        np.testing.assert_allclose(evaluator.segment_worst(keys[:-1], keys[1:]), expected, rtol=1e-12, atol=0)


@pytest.mark.parametrize("linear", [True, False])
def test_a_keys_two_segments_at_every_place_are_their_costs(linear):
    """``around(lo, hi)``: under slerp two reaches (one on the motion played backwards; past the
    band's width, and otherwise, the segments costed one by one); the same numbers as ``cost``."""
    from keyposer.objectives.worst import LinearWorstFrameCosts

    x = np.cumsum(np.random.default_rng(2).normal(size=(200, 5)), axis=0)
    costs = LinearWorstFrameCosts(x) if linear else WorstFrameCosts(x, "hermite")
    if linear:
        costs.widest = 40  # neighbours further apart than the band: one segment at a time
    for lo, hi in ((0, 37), (60, 63), (150, 199), (10, 11)):
        p = np.arange(lo + 1, hi)
        left, right = costs.around(lo, hi)
        np.testing.assert_allclose(left, costs.cost(np.full(len(p), lo), p), rtol=1e-9, atol=1e-12)
        np.testing.assert_allclose(right, costs.cost(p, np.full(len(p), hi)), rtol=1e-9, atol=1e-12)


def test_the_worst_segments_descent_lowers_the_played_worst_frame_and_holds_pins():
    """``solvers/descent.py``: each round keeps a move only where the played worst segment falls, so
    the played worst frame never rises; pinned keys and the ends stay; with every key pinned
    nothing moves."""
    from keyposer.objectives.positions import prepared
    from keyposer.solvers.descent import lower_worst_segment

    motion = chain_motion(n_frames=500, n_joints=6, seed=8)
    evaluator = keyposer.Evaluator(motion)
    proxy = segment_objective(prepared(motion)[1][0], "slerp", "worst")
    keys = keyposer.extract(motion, count=20, objective="worst").keyframes
    pins = (int(keys[5]), int(keys[11]))
    moved, frames = lower_worst_segment(evaluator.segment_worst, proxy, keys, pins)
    played = [float(np.nanmax(evaluator.frame_errors(k))) for k in (keys, moved)]
    assert played[1] < played[0] and frames > motion.n_frames
    assert len(moved) == len(keys) and np.all(np.diff(moved) > 0)
    assert {0, motion.n_frames - 1, *pins} <= set(moved.tolist())
    same, _ = lower_worst_segment(evaluator.segment_worst, proxy, keys, tuple(int(k) for k in keys))
    assert np.array_equal(same, keys)


def test_near_optimal_worst_with_polish_under_slerp_moves_the_played_worst_segment():
    """``--objective worst --set polish=1`` under slerp: the worst segment's descent (its frames
    reported as playbacks), a played worst frame below the unpolished keys', pins held."""
    motion = chain_motion(n_frames=600, n_joints=6, seed=5)
    evaluator = keyposer.Evaluator(motion)
    plain = keyposer.extract(motion, count=25, objective="worst", keep=[200])
    polished = keyposer.extract(motion, count=25, objective="worst", keep=[200], options={"polish": 1})
    assert polished.count == 25 and 200 in polished.keyframes
    assert polished.diagnostics.polish_playbacks >= 1
    played = [evaluator.evaluate(r.keyframes).max_frame_position_error for r in (plain, polished)]
    assert played[1] < played[0]


def test_the_command_line_takes_the_objective_and_the_key_file_records_it(tmp_path):
    import json

    from click.testing import CliRunner

    from keyposer.cli import main
    from keyposer.io import save_bvh

    source = tmp_path / "chain.bvh"
    save_bvh(chain_motion(n_frames=200, n_joints=5, seed=2), source)
    out = tmp_path / "keys.json"
    run = CliRunner().invoke(
        main, ["extract", str(source), "--ratio", "0.05", "--objective", "worst", "-o", str(out)]
    )
    assert run.exit_code == 0, run.output
    assert json.loads(out.read_text())["request"]["objective"] == "worst"
    bad = CliRunner().invoke(
        main, ["extract", str(source), "--method", "uniform", "--ratio", "0.05", "--objective", "worst"]
    )
    assert bad.exit_code == 2 and "needs near-optimal or optimal" in bad.output
