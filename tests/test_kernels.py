"""Every hand-optimised kernel agrees with the plain version beside it (methods/kernels.py)."""

from __future__ import annotations

import numpy as np
import pytest

from keyposer.objectives import hermite_kernels, prefix_sums, slerp_kernels
from keyposer.objectives.slerp_proxy import SegmentCosts
from keyposer.solvers import windows


@pytest.mark.parametrize(
    "shape", [(0, 3), (1,), (7,), (50, 3), (1023, 40), (1024, 8), (5000, 124), (4097, 9, 2)]
)
def test_prefix_sums_agree_with_cumsum(shape):
    a = np.random.default_rng(sum(shape)).normal(size=shape)
    fast, ref = prefix_sums.prefix_sums(a), prefix_sums.prefix_sums_reference(a)
    assert fast.shape == ref.shape == (shape[0] + 1, *shape[1:])
    assert np.allclose(fast, ref, rtol=1e-12, atol=1e-9 * max(1, shape[0]))
    assert np.all(fast[0] == 0)


def _random_windows(rng, n: int, keys: int, width: int) -> np.ndarray:
    centre = np.sort(rng.choice(np.arange(1, n - 1), size=keys, replace=False))
    cand = centre[:, None] + rng.integers(-width, width + 1, size=(keys, 2 * width + 1))
    return np.clip(cand, 0, n - 1)


@pytest.mark.parametrize("seed", range(6))
def test_layer_costs_agree_with_segment_costs(seed):
    rng = np.random.default_rng(seed)
    n, d = int(rng.integers(40, 400)), int(rng.integers(1, 30))
    costs = SegmentCosts(np.cumsum(rng.normal(size=(n, d)), axis=0))
    cand = _random_windows(rng, n, keys=int(rng.integers(3, 12)), width=int(rng.integers(1, 6)))
    for rows in (np.arange(len(cand) - 1), np.sort(rng.choice(len(cand) - 1, size=2, replace=False))):
        fast = slerp_kernels.layer_costs(costs, cand, rows)
        ref = slerp_kernels.layer_costs_reference(costs, cand, rows)
        assert np.array_equal(np.isinf(fast), np.isinf(ref))  # a >= b: no segment
        finite = np.isfinite(ref)
        scale = max(1.0, float(np.abs(ref[finite]).max()))
        assert np.allclose(fast[finite], ref[finite], rtol=1e-7, atol=1e-9 * scale)


def test_layer_costs_reference_is_the_direct_sum_of_frame_errors():
    costs = SegmentCosts(np.cumsum(np.random.default_rng(2).normal(size=(90, 7)), axis=0))
    a = np.array([[3, 4, 5], [40, 41, 42]])
    b = np.array([[10, 11, 12], [41, 60, 89]])
    cand = np.stack([a, b], axis=1).reshape(-1, a.shape[1])  # layer l: cand[2l] -> cand[2l + 1]
    for kernel in (slerp_kernels.layer_costs, slerp_kernels.layer_costs_reference):
        pc = kernel(costs, cand, np.arange(0, len(cand), 2))
        for layer in range(2):
            for i in range(3):
                for j in range(3):
                    if a[layer, i] < b[layer, j]:
                        direct = costs.frame_errors(a[layer, i], b[layer, j]).sum()
                        assert pc[layer, i, j] == pytest.approx(direct, rel=1e-7, abs=1e-7)
                    else:
                        assert np.isinf(pc[layer, i, j])


def test_kernels_agree_on_a_real_motion(real_files):
    import keyposer

    f = next(f for f in real_files if f.relative.endswith("131_01.bvh"))
    m = keyposer.load(f.path)
    x = m.points().reshape(m.n_frames, -1)
    assert np.allclose(
        prefix_sums.prefix_sums(x), prefix_sums.prefix_sums_reference(x), rtol=1e-12, atol=1e-6
    )
    costs = SegmentCosts(x)
    cand = _random_windows(np.random.default_rng(0), m.n_frames, keys=40, width=4)
    fast = slerp_kernels.layer_costs(costs, cand, np.arange(len(cand) - 1))
    ref = slerp_kernels.layer_costs_reference(costs, cand, np.arange(len(cand) - 1))
    finite = np.isfinite(ref)
    assert np.array_equal(finite, np.isfinite(fast))
    assert np.allclose(fast[finite], ref[finite], rtol=1e-6, atol=1e-9 * ref[finite].max())


@pytest.mark.parametrize("seed", range(4))
def test_hermite_pair_terms_broadcast_over_windows_agree_with_one_pair_at_a_time(seed):
    """The shared-tangent windows ask for the Hermite terms with ``a`` ``(R, W, 1)`` and ``b``
    ``(R, 1, W)`` (each key's rows gathered once) from block sums: the same terms, and the same
    free-tangent costs, as one pair at a time from the motion's own prefix sums."""
    from keyposer.objectives.hermite_curve import HermiteSegmentCosts

    rng = np.random.default_rng(seed)
    n, d = int(rng.integers(60, 400)), int(rng.integers(1, 30))
    costs = HermiteSegmentCosts(np.cumsum(rng.normal(size=(n, d)), axis=0))
    keys = np.unique(np.concatenate([[0, n - 1], rng.choice(np.arange(1, n - 1), size=8, replace=False)]))
    offs = int(rng.integers(1, 4)) * np.arange(-int(rng.integers(1, 6)), int(rng.integers(1, 6)) + 1)
    cand, _ = windows.window_candidates(keys, offs, n, np.array([], dtype=np.intp))
    a, b = cand[:-1][:, :, None], cand[1:][:, None, :]
    valid = np.broadcast_to(b > a, (len(cand) - 1, len(offs), len(offs)))
    window = costs.terms(np.minimum(a, n - 2), np.maximum(b, np.minimum(a, n - 2) + 1), local=True)
    fa, fb = np.broadcast_arrays(a, b)
    one = costs.terms(fa[valid], fb[valid])
    scale = max(1.0, float((costs.x**2).sum()))
    for name in ("residual", "G11", "G12", "G22"):
        got = np.broadcast_to(getattr(window, name), valid.shape)[valid]
        assert np.allclose(got, getattr(one, name), rtol=1e-9, atol=1e-10 * scale), name
    for name in ("g1", "g2"):
        got = np.broadcast_to(getattr(window, name), valid.shape + (d,))[valid]
        assert np.allclose(got, getattr(one, name), rtol=1e-8, atol=1e-9 * np.sqrt(scale)), name


def _direct_hermite_terms(x: np.ndarray, a: int, b: int) -> tuple[float, np.ndarray, np.ndarray]:
    """A segment's residual and per-frame ``g1``, ``g2``, summed frame by frame."""
    s = (np.arange(a + 1, b) - a) / (b - a)
    r = x[a + 1 : b] - np.outer(2 * s**3 - 3 * s**2 + 1, x[a]) - np.outer(3 * s**2 - 2 * s**3, x[b])
    return float((r**2).sum()), (b - a) * ((s**3 - 2 * s**2 + s) @ r), (b - a) * ((s**3 - s**2) @ r)


@pytest.mark.parametrize("seed", range(4))
def test_hermite_window_terms_agree_with_the_reference(seed):
    """Whole windows (``(R, W, 1)`` by ``(R, 1, W)``) and single pairs (``(P, 1, 1)``), as the
    shared-tangent windows ask for them, including pairs that overlap (masked by the caller)."""
    from keyposer.objectives.hermite_curve import HermiteSegmentCosts

    rng = np.random.default_rng(seed)
    n, d = int(rng.integers(60, 2_000)), int(rng.integers(1, 30))
    costs = HermiteSegmentCosts(np.cumsum(rng.normal(size=(n, d)), axis=0))
    cand = _random_windows(rng, n, keys=int(rng.integers(3, 40)), width=int(rng.integers(1, 8)))
    a, b = np.minimum(cand[:-1], n - 2)[:, :, None], cand[1:][:, None, :]
    valid = np.broadcast_to(b > a, (len(a), a.shape[1], b.shape[2]))
    single = a[:, :, 0][valid.any(axis=2)][:, None, None]
    for first, last in ((a, b), (single, single + rng.integers(1, 30, size=single.shape))):
        last = np.minimum(last, n - 1)
        fast_g, fast = hermite_kernels.hermite_window_terms(costs, first, last)
        ref_g, ref = hermite_kernels.hermite_window_terms_reference(costs, first, last)
        ok = np.broadcast_to(last > first, fast[:, 0].shape)
        scale = float((costs.x**2).sum())  # the digits any residual here can have: 1e-16 of this
        for j in range(4):  # residual, G11, G12, G22
            assert np.allclose(fast[:, j][ok], ref[:, j][ok], rtol=1e-9, atol=1e-10 * scale)
        assert np.allclose(fast_g[ok], ref_g[ok], rtol=1e-9, atol=1e-8 * np.abs(ref_g[ok]).max())


def test_hermite_window_terms_keep_the_digits_of_short_segments_on_a_long_take():
    """20,000 frames of a smooth motion far from the origin, windows of a frame's steps (short
    segments among them): the kernel's terms are as close to sums over each segment's own frames
    as the reference's."""
    from keyposer.objectives.hermite_curve import HermiteSegmentCosts

    rng = np.random.default_rng(5)
    n = 20_000
    costs = HermiteSegmentCosts(300 + 50 * np.sin(np.cumsum(rng.normal(scale=0.03, size=(n, 6)), axis=0)))
    keys = np.unique(np.concatenate([[0, n - 1], rng.choice(np.arange(1, n - 1), size=400, replace=False)]))
    cand, _ = windows.window_candidates(keys, np.arange(-3, 4), n, np.array([], dtype=np.intp))
    a, b = np.minimum(cand[:-1], n - 2)[:, :, None], cand[1:][:, None, :]
    errors = {}
    for kernel in (
        hermite_kernels.hermite_window_terms,
        hermite_kernels.hermite_window_terms_reference,
    ):
        g, quadratic = kernel(costs, a, b)
        worst_residual = worst_g = 0.0
        for layer in range(0, len(a), 9):
            for i in range(7):
                for c in range(7):
                    first, last = int(a[layer, i, 0]), int(b[layer, 0, c])
                    if last > first:
                        residual, g1, g2 = _direct_hermite_terms(costs.x, first, last)
                        worst_residual = max(worst_residual, abs(quadratic[layer, 0, i, c] - residual))
                        worst_g = max(worst_g, float(np.abs(g[layer, i, c] - [g1, g2]).max()))
        errors[kernel] = worst_residual, worst_g
    fast, reference = (
        errors[hermite_kernels.hermite_window_terms],
        errors[hermite_kernels.hermite_window_terms_reference],
    )
    assert fast[0] <= 3 * reference[0] + 1e-9 and fast[1] <= 3 * reference[1] + 1e-9, (fast, reference)
    assert fast[0] < 1e-3 and fast[1] < 1e-3  # against residuals up to 1e5, |g| up to 5e4
