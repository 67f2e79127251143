"""p(x_b) (eqs. 11-12): quadrature vs plain Monte Carlo, exact ring formula, map fast path."""

from __future__ import annotations

import math

import numpy as np
import pytest
from scipy import stats
from scipy.integrate import quad

from reachmap.maps import lookup, world_to_body
from reachmap.planning import _geometry as geo
from reachmap.planning.expectation import (
    QUADRATURE_ERROR_BOUND,
    QUADRATURE_ERROR_BOUND_NONE,
    MPOIModel,
    _angular_fraction,
    probability_reference,
    ring_probability_exact,
)
from reachmap.planning.regions import MapRegions
from reachmap.planning.synthetic import synthetic_reach_map


def _mc_samples(rng: np.random.Generator, center: np.ndarray, r: float, n: int,
                truncation: str) -> np.ndarray:
    """Plain Monte Carlo of N(X_w, r I), truncated by rejection (independent of MPOIModel)."""
    out = np.zeros((0, 2))
    while len(out) < n:
        s = center + rng.normal(scale=math.sqrt(r), size=(3 * n, 2))
        if truncation == "troi":
            s = s[np.hypot(s[:, 0] - center[0], s[:, 1] - center[1]) <= r]
        out = np.concatenate([out, s])
    return out[:n]


@pytest.fixture(scope="module")
def smap() -> MapRegions:
    return MapRegions(synthetic_reach_map())


@pytest.mark.parametrize("truncation", ["troi", "none"])
def test_quadrature_agrees_with_monte_carlo_1e6_on_a_map(smap: MapRegions,
                                                         truncation: str) -> None:
    rng = np.random.default_rng(42)
    model = MPOIModel(truncation=truncation)
    m = smap.map.manipulation
    troi = np.array([0.4, -0.3, 0.27])
    poses = np.array([[-0.45, -0.35, 0.1], [-0.2, -0.9, 1.3], [0.9, 0.1, 2.9],
                      [-0.8, -0.3, 0.0]])
    samples = _mc_samples(rng, troi[:2], troi[2], 1_000_000, truncation)
    p = probability_reference(smap.rm_spec(), poses, troi, model)
    for pose, pk in zip(poses, p, strict=True):
        mc = lookup(m.x, m.y, m.feasible, world_to_body(pose, samples)).mean()
        assert abs(pk - mc) < 0.005, (pose, pk, mc)
    assert 0.05 < p.max() < 0.95  # a test that can fail: not all 0 or 1


def test_quadrature_agrees_with_monte_carlo_1e6_on_rings() -> None:
    rng = np.random.default_rng(7)
    model = MPOIModel()
    spec = geo.ring_spec(0.25, 0.55)
    troi = np.array([1.0, 2.0, 0.22])
    samples = _mc_samples(rng, troi[:2], troi[2], 1_000_000, "troi")
    for rho in (0.3, 0.5, 0.62):
        pose = np.array([troi[0] - rho, troi[1], 0.4])
        d = np.hypot(samples[:, 0] - pose[0], samples[:, 1] - pose[1])
        mc = ((d >= 0.25) & (d <= 0.55)).mean()
        assert abs(probability_reference(spec, pose, troi, model)[0] - mc) < 0.005


def test_exact_ring_formula_matches_adaptive_quadrature() -> None:
    model = MPOIModel()
    for rho, r in [(0.1, 0.2), (0.35, 0.25), (0.5, 0.3), (0.8, 0.25)]:
        def f(s: float, rho: float = rho, r: float = r) -> float:
            return float(model.radial_density(np.array([s]), r)[0]
                         * _angular_fraction(np.array([s]), np.array([rho]), 0.25, 0.55)[0])
        ref = quad(f, 0, r, limit=200, points=[abs(rho - 0.25), rho + 0.25, abs(rho - 0.55)])[0]
        assert ring_probability_exact([rho], r, model, 0.25, 0.55)[0] == pytest.approx(ref,
                                                                                     abs=1e-7)


@pytest.mark.parametrize("truncation", ["troi", "none"])
def test_stated_quadrature_error_bound(truncation: str) -> None:
    """max |p_quadrature - p_exact| over random ring configurations <= the stated bound."""
    rng = np.random.default_rng(3)
    model = MPOIModel(truncation=truncation)
    errs = []
    for _ in range(300):
        r = rng.uniform(0.2, 0.3)
        a = rng.uniform(0.0, 0.5)
        b = a + rng.uniform(0.05, 0.6)
        rho, yaw = rng.uniform(0, 1.2), rng.uniform(-np.pi, np.pi)
        pose = np.array([rho * math.cos(yaw + 1), rho * math.sin(yaw + 1), yaw])
        pq = probability_reference(geo.ring_spec(a, b), pose, [0, 0, r], model)[0]
        errs.append(abs(pq - ring_probability_exact([rho], r, model, a, b)[0]))
    bound = QUADRATURE_ERROR_BOUND if truncation == "troi" else QUADRATURE_ERROR_BOUND_NONE
    assert max(errs) <= bound
    assert np.mean(errs) < 0.25 * bound


def test_map_fast_path_agrees_with_reference(smap: MapRegions) -> None:
    rng = np.random.default_rng(5)
    model = MPOIModel()
    worst = 0.0
    for _ in range(150):
        r = rng.uniform(0.2, 0.3)
        pose = np.array([rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-np.pi, np.pi)])
        t = np.array([0.3, -0.2])
        ref = probability_reference(smap.rm_spec(), pose, [*t, r], model)[0]
        fast = smap.p_at(world_to_body(pose, t)[None, :], r, model)[0]
        worst = max(worst, abs(ref - fast))
    assert worst <= QUADRATURE_ERROR_BOUND


def test_fast_path_is_exact_at_lattice_points(smap: MapRegions) -> None:
    """At a lattice point p is the cell-mass-weighted sum of the grid (no interpolation)."""
    model = MPOIModel()
    g = smap.probability_grid(0.25, model)
    m = smap.map.manipulation
    i, j = 60, 80
    pb = np.array([[m.x[i], m.y[j]]])
    rng = np.random.default_rng(0)
    s = model.sample(rng, pb[0], 0.25, 400_000)
    mc = lookup(m.x, m.y, m.feasible, s).mean()
    assert g.at(pb)[0] == pytest.approx(mc, abs=0.004)


def test_sampler_matches_the_model_distribution() -> None:
    model = MPOIModel()
    rng = np.random.default_rng(11)
    s = model.sample(rng, np.zeros(2), 0.25, 20000)
    rad = np.hypot(s[:, 0], s[:, 1])
    assert rad.max() <= 0.25
    ref = _mc_samples(rng, np.zeros(2), 0.25, 20000, "troi")
    assert stats.ks_2samp(rad, np.hypot(ref[:, 0], ref[:, 1])).pvalue > 0.001
    ang = np.arctan2(s[:, 1], s[:, 0])
    assert stats.kstest((ang + np.pi) / (2 * np.pi), "uniform").pvalue > 0.001


def test_p_batch_on_one_and_two_threads_is_identical(smap: MapRegions) -> None:
    """The reference evaluator gives the same bits on 1 and 2 threads (rows in pieces), and
    a small batch (one thread) the same bits as its rows in a large one."""
    import numba

    from reachmap.planning.expectation import _p_batch

    rng = np.random.default_rng(5)
    poses = np.ascontiguousarray(np.column_stack([rng.uniform(-1, 1, (700, 2)),
                                                  rng.uniform(-3, 3, 700)]))
    old = numba.get_num_threads()
    for spec in (smap.rm_spec(), geo.ring_spec(0.25, 0.55)):
        for model in (MPOIModel(), MPOIModel(truncation="none", sigma2=0.04)):
            u = model.nodes(0.25)
            try:
                numba.set_num_threads(1)
                one = _p_batch(spec, poses, 0.1, -0.2, u)
                numba.set_num_threads(min(2, numba.config.NUMBA_NUM_THREADS))
                two = _p_batch(spec, poses, 0.1, -0.2, u)
            finally:
                numba.set_num_threads(old)
            assert np.array_equal(one, two) and 0.0 < one.mean() < 1.0
            from helpers import rows_in_pieces

            from reachmap.planning.expectation import _p_rows

            got = rows_in_pieces(_p_rows, (spec, poses, 0.1, -0.2, u), (one,))[0]
            assert np.array_equal(got, one)
            small = probability_reference(spec, poses[:5], [0.1, -0.2, 0.25], model)
            assert np.array_equal(small, one[:5])


def test_map_convolver_is_scipy_fftconvolve_bit_for_bit(smap: MapRegions) -> None:
    """The probability grid's FFT is scipy.signal.fftconvolve's arithmetic, transform kept."""
    from scipy.signal import fftconvolve

    from reachmap.planning.expectation import MapConvolver, cell_masses, map_probability_grid

    m = smap.map.manipulation
    conv = MapConvolver(m.x, m.y, m.feasible)
    h = float(m.x[1] - m.x[0])
    widths = set()
    for r, model in ((0.2, MPOIModel()), (0.2049, MPOIModel()), (0.3, MPOIModel()),
                     (0.25, MPOIModel(truncation="none", sigma2=0.01)), (0.21, MPOIModel())):
        k = cell_masses(h, r, model)
        a = (k.shape[0] - 1) // 2
        widths.add(a)
        want = np.clip(fftconvolve(np.pad(np.asarray(m.feasible, dtype=float), a), k,
                                   mode="same"), 0.0, 1.0)
        got = conv.grid(r, model)
        assert got.p.tobytes() == want.tobytes()
        assert (got.x0, got.y0) == (float(m.x[0]) - a * h, float(m.y[0]) - a * h)
        assert map_probability_grid(m.x, m.y, m.feasible, r, model).p.tobytes() == \
            want.tobytes()
    assert sorted(conv._spectra) == sorted(widths) and len(widths) < 5  # one per width
