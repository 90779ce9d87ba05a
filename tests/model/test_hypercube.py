"""The hypercubic silos ``box3`` (d = 3, N = 8) and ``box4`` (d = 4, N = 16): the box's lattice in d
dimensions, Monte Carlo against the exact moments, the closed-form slowest mode and the product
sine profile of eq. 7 (issue 36, part 1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from pipeline.model import Observables, QDist, make_lattice, simulate
from pipeline.model import exact
from pipeline.model.lattice import _hypercube, box, hypercube_profile, square_box_profile

BOUNDARIES = [("absorbing",), ("periodic",), ("absorbing", "periodic"), ("periodic", "absorbing")]


@pytest.mark.parametrize("boundary", BOUNDARIES)
def test_the_hypercube_in_two_dimensions_is_the_box(boundary):
    for L in (3, 5, 8):
        a, b = box(L, boundary), _hypercube(L, boundary, 2, "box")
        assert np.array_equal(a.targets, b.targets) and np.array_equal(a.positions, b.positions)


@pytest.mark.parametrize("name,d", [("box3", 3), ("box4", 4)])
def test_each_bead_rests_on_two_to_the_d_beads_half_a_spacing_away_on_every_axis(name, d):
    L = 4
    periodic = make_lattice(name, L, "periodic")
    assert (periodic.d, periodic.N, periodic.n_sites) == (d, 2**d, L**d)
    for p in range(2):
        below = periodic.positions[1 - p]
        for j in range(periodic.n_sites):
            offsets = below[periodic.targets[p, j]] - periodic.positions[p, j]
            offsets = (offsets + L / 2) % L - L / 2  # around the torus
            assert sorted(map(tuple, np.round(offsets, 12))) == sorted(
                {tuple(s) for s in np.array(np.meshgrid(*[[-0.5, 0.5]] * d, indexing="ij")).reshape(d, -1).T})
        # periodic: every bead below is reached from exactly N beads above (the map conserves weight)
        assert np.array_equal(np.bincount(periodic.targets[p].ravel(), minlength=L**d), np.full(L**d, 2**d))
    walls = make_lattice(name, L, "absorbing")
    sink = walls.n_sites
    # with walls, a bead at a corner passes one of its 2^d shares inside, a bead in the middle all of them
    inside = (walls.targets[0] != sink).sum(axis=1)
    assert inside.min() == 1 and inside.max() == 2**d


@pytest.mark.parametrize("name,L", [("box3", 5), ("box4", 4)])
def test_the_slowest_mode_in_closed_form_is_the_period_maps_eigenvalue(name, L):
    """The means maps of a d-cube are Kronecker products of chain maps, so its slowest mode decays
    as the chain's, ``d`` times faster with walls on every axis; against the period map's own
    largest eigenvalue."""
    lat = make_lattice(name, L, "absorbing")
    A = exact.mean_maps(lat)
    B, _ = exact.period_map(A, int(lat.n_active[0]), 0.0)
    lam = float(np.max(np.linalg.eigvalsh(B.toarray())))
    assert exact.slowest_mode_depth(lat) == pytest.approx(-lat.n_parity / math.log(lam), rel=1e-10)


@pytest.mark.parametrize("name,L,boundary", [("box3", 6, "absorbing"), ("box3", 6, "periodic"),
                                             ("box3", 8, "absorbing"), ("box3", 8, "periodic"),
                                             ("box4", 4, "absorbing"), ("box4", 4, "periodic")])
def test_monte_carlo_agrees_with_the_exact_moments_within_four_standard_errors(name, L, boundary):
    """``W(t)`` and ``Delta W^2(t)`` (the variance over realisations of the layer's mean weight) from
    512 realisations (fixed seed) against the exact first and second moments (the general solve,
    eqs. c1-c3), at depths through the transient to near the stationary state: within 4 standard
    errors (the error of a sample variance from its fourth moment)."""
    lat = make_lattice(name, L, boundary)
    q = QDist("uniform")
    depths = (1, 4, 16, 40)
    st = simulate(lat, q, 1.0, Observables(depths=depths), range(512), seed=36)
    ex = exact.transient(lat, q, 1.0, list(depths))
    n = lat.n_sites
    for k, m in enumerate(ex):
        W = st.mean_weight[:, k]
        R = W.size
        assert abs(W.mean() - m.mean.mean()) <= 4 * W.std(ddof=1) / math.sqrt(R) + 1e-12
        dW2 = float(m.cov.sum()) / n**2
        c = W - W.mean()
        var = float(np.sum(c**2) / (R - 1))
        se = math.sqrt(max(np.mean(c**4) - np.mean(c**2) ** 2, 0.0) / R)
        # periodic: Delta W^2 = 0 exactly (the total is conserved); both then are rounding of W^2
        assert abs(var - dW2) <= 4 * se + 1e-12 * float(m.mean.mean()) ** 2, (depths[k], var, dW2, se)


def test_the_product_sine_profile_reduces_to_the_known_ones_and_solves_eq_7():
    """``hypercube_profile``: d = 1 the parabola ``X (1 - X) / (2 Gamma)``; d = 2 the square's double
    series; in d = 3 and 4 ``Gamma lap w = -w0`` (a finite-difference Laplacian at interior points,
    1 % of ``1 / Gamma``: the truncated series' own accuracy there), zero on the walls, and the
    truncation converged (the centre within 1e-5 relative of a sum with twice the terms in d = 3,
    1e-4 in d = 4, as ``hypercube_profile`` states)."""
    rng = np.random.default_rng(5)
    x = rng.random((20, 1))
    # 500 odd terms: the tail of sum 4 / (pi^3 m^3) times 1 / (2 Gamma) is below 3e-7
    np.testing.assert_allclose(hypercube_profile(x, 0.125), x[:, 0] * (1 - x[:, 0]) / 0.25, atol=3e-7)
    X = rng.random((20, 2))
    np.testing.assert_allclose(hypercube_profile(X, 0.125, 399), square_box_profile(X[:, 0], X[:, 1], 0.125),
                               rtol=1e-12)
    for d, fine, rel in ((3, 159, 1e-5), (4, 79, 1e-4)):
        c = np.full((1, d), 0.5)
        assert hypercube_profile(c, 1.0)[0] == pytest.approx(hypercube_profile(c, 1.0, fine)[0], rel=rel)
        h = 0.05
        for point in (np.full(d, 0.5), np.linspace(0.3, 0.6, d)):
            stencil = [point]
            for a in range(d):
                for s in (-h, h):
                    e = point.copy()
                    e[a] += s
                    stencil.append(e)
            w = hypercube_profile(np.array(stencil), 1.0, fine)
            laplacian = (w[1:].sum() - 2 * d * w[0]) / h**2
            assert laplacian == pytest.approx(-1.0, rel=0.01)
        wall = np.full((1, d), 0.5)
        wall[0, 0] = 0.0
        assert abs(hypercube_profile(wall, 1.0)[0]) < 1e-12


@pytest.mark.parametrize("name,L,boundary", [("box3", 4, ("absorbing",)), ("box3", 6, ("absorbing",)),
                                             ("box3", 5, ("absorbing", "absorbing", "periodic")),
                                             ("box4", 3, ("absorbing",)), ("box4", 4, ("absorbing",)),
                                             ("box4", 4, ("absorbing", "periodic", "absorbing", "periodic"))])
@pytest.mark.parametrize("q", [QDist("uniform"), QDist("dirichlet", 3.0)])
def test_the_product_solve_is_the_general_solve(name, L, boundary, q):
    """The stationary state in the d-fold product eigenbasis (``exact._stationary_product``: the
    means maps are Kronecker products of d chain maps) against the general solve of the same
    lattice (``structure=False``): means, covariances and absorbed loads to 1e-10 relative."""
    lat = make_lattice(name, L, boundary)
    factors = exact.separable_factors(lat)
    assert factors is not None and len(factors[0]) == lat.d
    fast = exact.stationary(lat, q, 1.0)
    general = exact.stationary(lat, q, 1.0, structure=False)
    for f, g in zip(fast, general):
        np.testing.assert_allclose(f.mean, g.mean, rtol=1e-10, atol=0)
        np.testing.assert_allclose(f.cov, g.cov, rtol=0, atol=1e-10 * np.abs(g.cov).max())
        assert f.absorbed == pytest.approx(g.absorbed, rel=1e-10)


def test_the_product_solver_reaches_beyond_the_general_one():
    """With no covariance march the hypercubes take the separable limit (16384 beads per layer:
    box3 to L = 25, box4 to L = 11) where the general solve stops at 5000."""
    assert exact.max_sites(make_lattice("box3", 8, "absorbing"), True) == exact.MAX_SEPARABLE_SITES
    assert exact.site_limit("box4", True) == exact.MAX_SEPARABLE_SITES
    assert exact.site_limit("box4", False) == exact.MAX_EXACT_SITES
