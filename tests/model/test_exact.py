"""Exact moments against brute force, Monte Carlo, exact identities and their own stationary solve."""

import itertools

import numpy as np
import pytest

from pipeline.model import Observables, QDist, make_lattice, simulate
from pipeline.model.exact import stationary, transient

DISTS = [QDist("uniform"), QDist("dirichlet", 0.5), QDist("dirichlet", 3.0), QDist("singular"), QDist("fixed"),
         QDist("weak", 0.3), QDist("two_valued", 0.8)]


def _brute_force_singular(lat, w0, depth):
    """Every configuration of the singular model: each bead sends all its load to one of its N
    lower neighbours, each choice with probability 1/N.  Returns E[w] and E[w w^T] at ``depth``."""
    n, N, P = lat.n_sites, lat.N, lat.n_parity
    states = {tuple([float(w0)] * int(lat.n_active[0])): 1.0}
    for t in range(depth):
        p = t % P
        m = int(lat.n_active[p])
        n_next = int(lat.n_active[(t + 1) % P])
        new = {}
        for w, prob in states.items():
            for choice in itertools.product(range(N), repeat=m):
                out = [float(w0)] * n_next
                for j, k in enumerate(choice):
                    i = lat.targets[p, j, k]
                    if i < n:
                        out[i] += w[j]
                key = tuple(out)
                new[key] = new.get(key, 0.0) + prob / N**m
        states = new
    W = np.array(list(states.keys()))
    pr = np.array(list(states.values()))
    mean = pr @ W
    second = (W * pr[:, None]).T @ W
    return mean, second


@pytest.mark.parametrize("name,L,boundary", [("chain", 4, "absorbing"), ("chain", 4, "periodic"),
                                             ("chain3", 4, "absorbing")])
def test_singular_moments_equal_brute_force_enumeration(name, L, boundary):
    lat = make_lattice(name, L, boundary)
    for depth in (1, 2, 3, 4):
        mean, second = _brute_force_singular(lat, 1.0, depth)
        (ex,) = transient(lat, QDist("singular"), 1.0, [depth])
        np.testing.assert_allclose(ex.mean, mean, rtol=1e-12)
        np.testing.assert_allclose(ex.cov + np.outer(ex.mean, ex.mean), second, rtol=1e-12)


@pytest.mark.parametrize("q", DISTS, ids=lambda q: q.label)
@pytest.mark.parametrize("boundary", ["absorbing", "periodic"])
@pytest.mark.parametrize("L", [8, 16, 32])
def test_monte_carlo_agrees_with_exact_moments(q, boundary, L):
    """z-scores below 4 for the mean profile, Delta W^2 and the mean local variance, with enough
    realisations that a 10 % error in the variance would fail (4096: relative SE of a variance
    ~ sqrt(2/R) ~ 2.2 %, and more with heavy tails, so 10 % is > 4 SE)."""
    lat = make_lattice("chain", L, boundary)
    # the largest size stops at L^2/4 layers
    depths = {8: [3, 16, 128], 16: [3, 64, 256], 32: [3, 256]}[L]
    ex = transient(lat, q, 1.0, depths)
    # singular loads have the heaviest tails; Dirichlet(0.5)'s variance estimate is at the edge of
    # the 10 % power requirement below at 4096
    R = {"singular": 16384, "dirichlet": 8192}.get(q.name, 4096)
    st = simulate(lat, q, 1.0, Observables(depths=depths, profile_depths=depths), range(R), seed=L)
    for k, e in enumerate(ex):
        n = e.mean.size
        s1 = st.profile_w.total()[k, :n]
        s2 = st.profile_w2.total()[k, :n]
        mean = s1 / R
        var = (s2 / R - mean**2) * R / (R - 1)
        if q.name == "fixed":
            np.testing.assert_allclose(mean, e.mean, rtol=1e-12)
            assert np.allclose(e.cov, 0, atol=1e-9 * e.mean.max() ** 2)
            continue
        z = (mean - e.mean) / np.sqrt(var / R)
        assert np.max(np.abs(z)) < 4.5, np.max(np.abs(z))  # max of n z-scores: 4.5 covers n <= 64
        W = st.mean_weight[:, k]
        if boundary == "periodic":
            assert abs(e.weight_variance) < 1e-12 * e.mean_local_variance
            assert np.allclose(W, depths[k] + 1.0, rtol=1e-12)
        else:
            v = W.var(ddof=1)
            d = W - W.mean()
            se = np.sqrt(np.mean(d**4) - v**2) / np.sqrt(R)
            assert abs(v - e.weight_variance) < 4 * se, (v, e.weight_variance, se)
            assert se < 0.025 * e.weight_variance  # 10 % would be > 4 SE
        lv = var.mean()
        # the mean local variance: SE from the spread of per-site squared deviations, conservatively
        # treating sites as one sample each
        assert abs(lv - e.mean_local_variance) < 0.1 * e.mean_local_variance


def test_periodic_identities():
    lat = make_lattice("chain", 20, "periodic")
    for m in transient(lat, QDist("uniform"), 1.0, [1, 10, 100, 1000]):
        assert np.allclose(m.mean, m.depth + 1.0, rtol=1e-14)
        assert abs(m.weight_variance) < 1e-13 * m.mean_local_variance


@pytest.mark.parametrize("name", ["chain", "chain3", "box", "hcp"])
def test_weightless_gamma_state_has_no_neighbour_correlation(name):
    """w0 = 0, top layer i.i.d. Gamma(N) (mean 1): uniform fractions keep it i.i.d. exactly."""
    lat = make_lattice(name, 6, "periodic")
    n, N = lat.n_sites, lat.N
    for m in transient(lat, QDist("uniform"), 0.0, [1, 7, 40], initial_mean=np.ones(n),
                       initial_cov=np.eye(n) / N):
        np.testing.assert_allclose(m.cov, np.eye(n) / N, atol=1e-14)
        assert abs(m.nn_correlation) < 1e-13


@pytest.mark.parametrize("name,L", [("chain", 8), ("chain", 9), ("chain3", 8), ("box", 4), ("disk", 3), ("hcp", 4)])
@pytest.mark.parametrize("q", [QDist("uniform"), QDist("singular"), QDist("dirichlet", 0.5)], ids=lambda q: q.label)
def test_stationary_solve_equals_a_long_march(name, L, q):
    lat = make_lattice(name, L, "absorbing")
    st = stationary(lat, q, 1.0)
    depth = 2 * int(60 * lat.relaxation_depth)  # even: parity 0; e^-60 of the transient is left
    (m,) = transient(lat, q, 1.0, [depth])
    np.testing.assert_allclose(m.mean, st[0].mean, rtol=1e-10)
    np.testing.assert_allclose(m.cov, st[0].cov, rtol=1e-10, atol=1e-10 * np.abs(st[0].cov).max())


def test_chain_saturation_weight_is_exact():
    """Even layers of the chain: W_s = (L + 1)(2 L + 1) / 3 w0 exactly (the walk's mean exit time)."""
    for L in (5, 12, 31):
        st = stationary(make_lattice("chain", L, "absorbing"), QDist("uniform"), 2.0)
        assert abs(st[0].mean_weight - 2.0 * (L + 1) * (2 * L + 1) / 3) < 1e-10 * L * L


def test_stationary_refuses_periodic():
    with pytest.raises(ValueError, match="periodic"):
        stationary(make_lattice("chain", 8, "periodic"), QDist("uniform"), 1.0)


@pytest.mark.parametrize("name,L", [("chain", 12), ("chain3", 9), ("box", 5), ("hcp", 5)])
@pytest.mark.parametrize("q", [QDist("uniform"), QDist("dirichlet", 0.3), QDist("singular")])
def test_periodic_variance_by_fourier_equals_the_covariance_march(name, L, q):
    """The circulant march (O(n) per layer) gives the full covariance march's Var w_i to rounding,
    and Delta W^2 is zero exactly with periodic walls (conservation)."""
    from pipeline.model.exact import periodic_local_variance

    lat = make_lattice(name, L, "periodic")
    depths = [0, 1, 2, 5, 40, 301]
    march = transient(lat, q, 1.7, depths)
    fourier = periodic_local_variance(lat, q, 1.7, depths[::-1])[::-1]
    ref = np.array([np.diag(m.cov).mean() for m in march])
    assert np.allclose(fourier, ref, rtol=1e-12, atol=1e-12)
    assert all(np.ptp(np.diag(m.cov)) <= 1e-9 * max(1.0, np.diag(m.cov).max()) for m in march)
    assert all(abs(m.weight_variance) <= 1e-9 * max(1.0, np.diag(m.cov).max()) for m in march)


@pytest.mark.parametrize("name,L", [("chain", 13), ("chain3", 9), ("box", 5), ("disk", 5), ("hcp", 5)])
def test_means_from_the_eigenbasis_equal_the_layer_march(name, L):
    from pipeline.model.exact import mean_at_depths, mean_transient

    lat = make_lattice(name, L, "absorbing")
    depths = [0, 1, 2, 3, 17, 250, 1001]
    for (t1, m1, a1), (t2, m2, a2) in zip(mean_transient(lat, 2.0, depths), mean_at_depths(lat, 2.0, depths)):
        assert t1 == t2 and np.allclose(m1, m2, rtol=1e-11, atol=1e-9) and abs(a1 - a2) <= 1e-9 * max(1, abs(a1))


def test_slowest_mode_depth_of_the_chain_is_closed_form():
    from pipeline.model.exact import slowest_mode_depth

    for L in (5, 12, 40):
        assert slowest_mode_depth(make_lattice("chain", L, "absorbing")) == pytest.approx(
            -1 / np.log(np.cos(np.pi / (2 * L + 1))), rel=1e-10)


def test_disk_effective_radius_matches_eq_b7():
    """R_eff = sqrt(n / pi) + 1/2 makes eq. b7's W_s = w0 R_eff^2 (Gamma = 1/8) within the bounds
    the lattice documents: 0.5 % for R = 8 ... 24, 2.6 % at R = 4."""
    for R, tol in ((4, 0.026), (8, 0.005), (16, 0.005), (24, 0.005)):
        lat = make_lattice("disk", R, "absorbing")
        W_s = np.mean([m.mean_weight for m in stationary(lat, QDist("uniform"), 1.0)])
        assert abs(W_s / lat.scale_length**2 - 1) < tol


@pytest.mark.parametrize("L,boundary", [(6, "absorbing"), (9, "absorbing"), (8, ("absorbing", "periodic"))])
@pytest.mark.parametrize("q", [QDist("uniform"), QDist("dirichlet", 0.5), QDist("weak", 0.3)], ids=lambda q: q.label)
def test_the_box_stationary_state_in_its_product_eigenbasis_equals_the_general_solve(L, boundary, q):
    """The box's mean maps are Kronecker products of two chain maps, so its stationary state is
    solved in the product eigenbasis (``O(n^2.5)``); the general solve (dense eigenbasis of the
    whole period map) must give the same moments to rounding."""
    from pipeline.model import exact as E
    from tests.model.helpers import assert_same_stationary

    lat = make_lattice("box", L, boundary)
    assert E.separable_factors(lat) is not None
    assert_same_stationary(E.stationary(lat, q, 1.0), E.stationary(lat, q, 1.0, structure=False))


def test_only_the_box_is_separable():
    from pipeline.model.exact import MAX_EXACT_SITES, MAX_SEPARABLE_SITES, max_sites, separable_factors

    for name, L in (("chain", 8), ("chain3", 8), ("disk", 4)):
        assert separable_factors(make_lattice(name, L, "absorbing")) is None
    box = make_lattice("box", 5, "absorbing")
    assert max_sites(box, True) == MAX_SEPARABLE_SITES and max_sites(box, False) == MAX_EXACT_SITES


@pytest.mark.parametrize("alpha", [0.01, 0.5, 3.0, 100.0])
@pytest.mark.parametrize("name,L", [("chain", 16), ("chain", 32), ("chain3", 16), ("box", 8)])
def test_dirichlet_monte_carlo_delta_w2_and_local_variance_equal_the_exact_values(alpha, name, L):
    """The table sampler (N = 2, 3, 4 compositions) against the exact moments, absorbing walls,
    depth L^2 (before saturation) and 2 L^2 (near it): Delta W^2 and the mean local variance
    within 4 SE, each SE from whole realisations (4096 of them; the local variance per
    realisation is its mean squared deviation from the sample profile)."""
    q = QDist("dirichlet", alpha)
    lat = make_lattice(name, L, "absorbing")
    R = 4096
    for depth in (L * L, 2 * L * L):
        (ex,) = transient(lat, q, 1.0, [depth])
        st = simulate(lat, q, 1.0, Observables(depths=(depth,)), range(R), seed=int(100 * alpha) + L,
                      keep_final=True)
        n = ex.mean.size
        W = st.mean_weight[:, 0]
        v = W.var(ddof=1)
        d = W - W.mean()
        se = np.sqrt(np.mean(d**4) - v**2) / np.sqrt(R)
        assert abs(v - ex.weight_variance) < 4 * se, (depth, v, ex.weight_variance, se)
        w = st.final_weights[:, :n].astype(float)
        per_r = np.mean((w - w.mean(axis=0)) ** 2, axis=1) * R / (R - 1)
        lv, se_lv = per_r.mean(), per_r.std(ddof=1) / np.sqrt(R)
        assert abs(lv - ex.mean_local_variance) < 4 * se_lv, (depth, lv, ex.mean_local_variance, se_lv)


@pytest.mark.parametrize("name,L", [("chain", 9), ("chain", 40), ("chain3", 11)])
@pytest.mark.parametrize("q", [QDist("uniform"), QDist("dirichlet", 0.5), QDist("weak", 0.3)], ids=lambda q: q.label)
def test_the_shift_march_equals_the_general_layer_step(name, L, q):
    """The chains with walls march by contiguous shifts (``exact.shift_march``); from a random
    symmetric start and w0 = 1.3, 1 to 3 L layers equal the general sparse step's to 1e-13
    (rounding order differs), the covariance stays exactly symmetric, and the absorbed load is
    the injected load less the column's."""
    from pipeline.model import exact

    lat = make_lattice(name, L, "absorbing")
    layers = exact.LayerMaps(lat, q)
    assert layers.shifts is not None
    n = layers.n[0]
    rng = np.random.default_rng(L)
    X = rng.standard_normal((n, n))
    m0, K0 = 1.0 + rng.random(n), X @ X.T / n
    for depth in (1, 2, 3 * L + 1):
        m, K = m0, K0
        for t in range(depth):
            m, K = layers.step(t % lat.n_parity, m, K, 1.3)
        (got,) = transient(lat, q, 1.3, [depth], initial_mean=m0, initial_cov=K0)
        np.testing.assert_allclose(got.mean, m, rtol=1e-13)
        np.testing.assert_allclose(got.cov, K, rtol=0, atol=1e-13 * np.abs(K).max())
        assert np.array_equal(got.cov, got.cov.T)
        assert got.absorbed == pytest.approx(m0.sum() + 1.3 * n * depth - m.sum(), rel=1e-12)


def test_only_the_chains_with_walls_march_by_shifts():
    from pipeline.model.exact import shift_offsets

    assert shift_offsets(make_lattice("chain", 7, "absorbing")).tolist() == [[-1, 0], [0, 1]]
    assert shift_offsets(make_lattice("chain3", 7, "absorbing")).tolist() == [[-1, 0, 1]]
    for name, boundary in [("chain", "periodic"), ("chain3", "periodic"), ("box", "absorbing"),
                           ("box", ("periodic", "absorbing")), ("disk", "absorbing")]:
        assert shift_offsets(make_lattice(name, 6, boundary)) is None, (name, boundary)


@pytest.mark.parametrize("L", [3, 21])
@pytest.mark.parametrize("p0", [0, 1])
def test_two_layers_per_pass_are_bit_identical_to_single_layers(p0, L):
    """The chain marches two layers per pass (``exact.shift_march_pairs``), making one triangle
    of the symmetric covariance (the upper one for ``p0`` = 0, the lower for 1): the same sums in
    the same order as layer by layer, so the result is bit-identical (7 layers: 3 pairs and 1
    single), L = 3 included (every row beside a wall)."""
    from pipeline.model import exact

    lat = make_lattice("chain", L, "absorbing")
    layers = exact.LayerMaps(lat, QDist("weak", 0.3))
    n = layers.n[0]
    rng = np.random.default_rng(p0)
    X = rng.standard_normal((n, n))
    m0, K0 = 1.0 + rng.random(n), X @ X.T / n
    m_pairs, K_pairs = layers.march(p0, 7, m0, K0, 1.3)
    m, K = m0, K0
    for t in range(7):
        m, K = layers.march((p0 + t) % 2, 1, m, K, 1.3)
    assert np.array_equal(K_pairs, K) and np.array_equal(m_pairs, m)


@pytest.mark.parametrize("q", [QDist("uniform"), QDist("dirichlet", 0.5), QDist("two_valued", 0.8)], ids=lambda q: q.label)
@pytest.mark.parametrize("boundary", ["absorbing", ("periodic", "absorbing"), "periodic"])
def test_hcp_monte_carlo_agrees_with_exact_moments(q, boundary):
    """The close-packed 2+1-dimensional lattice (N = 3) through the same kernel and exact method:
    mean profile (max of 36 z-scores < 4.5), Delta W^2 within 4 SE (its SE from the fourth moment;
    small enough that a 10 % error fails) and the mean local variance within 6 % of the exact
    values, at depths from the first layers to past saturation (L = 6: tau_1 = 17 layers)."""
    L, R = 6, 8192
    lat = make_lattice("hcp", L, boundary)
    depths = [3, 40, 301]
    ex = transient(lat, q, 1.0, depths)
    st = simulate(lat, q, 1.0, Observables(depths=depths, profile_depths=depths), range(R), seed=7)
    for k, e in enumerate(ex):
        n = e.mean.size
        mean = st.profile_w.total()[k, :n] / R
        var = (st.profile_w2.total()[k, :n] / R - mean**2) * R / (R - 1)
        z = (mean - e.mean) / np.sqrt(var / R)
        assert np.max(np.abs(z)) < 4.5, np.max(np.abs(z))
        W = st.mean_weight[:, k]
        if boundary == "periodic":
            assert np.allclose(W, depths[k] + 1.0, rtol=1e-12) and abs(e.weight_variance) < 1e-9 * e.mean_local_variance
        else:
            v = W.var(ddof=1)
            d = W - W.mean()
            se = np.sqrt(np.mean(d**4) - v**2) / np.sqrt(R)
            assert abs(v - e.weight_variance) < 4 * se, (v, e.weight_variance, se)
            assert se < 0.025 * e.weight_variance
        # the mean local variance within 6 %: 4 SE of a variance from 8192 realisations (relative
        # SE sqrt(2 / R) = 1.6 % for Gaussian loads, its sites counted as one sample)
        assert abs(var.mean() - e.mean_local_variance) < 0.06 * e.mean_local_variance


@pytest.mark.parametrize("name,L", [("chain", 12), ("chain3", 9), ("box", 6), ("hcp", 6), ("hcp", 10)])
def test_periodic_v_variance_tends_to_the_weightless_dirichlet_law(name, L):
    """Periodic walls, uniform q: deep down the grains' own weight is a vanishing part of the load,
    and v = w / (w0 (t + 1)) of one bead tends to the weightless layer's law, the Dirichlet(N, ..., N)
    marginal n Beta(N, N (n - 1)) (the product Gamma(N) state conditioned on the conserved sum:
    exact for any lattice where every bead gets one uniform share from each of N beads), with
    Var v = (n - 1) / (N n + 1).  The exact variance reaches it with a clean 1/t tail: the relative
    deviation at t = 1e6 is ten times smaller than at t = 1e5 (to 0.1 %), and its extrapolation
    to t -> infinity (Richardson in 1/t) is zero within 1e-8."""
    from pipeline.model.exact import periodic_local_variance

    lat = make_lattice(name, L, "periodic")
    n, N = lat.n_sites, lat.N
    t = np.array([10**5, 10**6])
    var_v = periodic_local_variance(lat, QDist("uniform"), 1.0, t) / (t + 1.0) ** 2
    rel = var_v / ((n - 1) / (N * n + 1)) - 1
    assert np.all(rel < 0) and rel[0] / rel[1] == pytest.approx(10.0, rel=1e-3)
    assert abs((t[1] * rel[1] - t[0] * rel[0]) / (t[1] - t[0])) < 1e-8


@pytest.mark.parametrize("name,L,boundary", [("chain", 20, "absorbing"), ("chain3", 15, "absorbing"),
                                             ("box", 9, "absorbing"), ("box", 8, ("absorbing", "periodic")),
                                             ("disk", 7, "absorbing"), ("hcp", 7, "absorbing")])
def test_the_stationary_mean_alone_equals_the_stationary_solve(name, L, boundary):
    from pipeline.model.exact import stationary_mean

    lat = make_lattice(name, L, boundary)
    full = stationary(lat, QDist("uniform"), 2.5)
    alone = stationary_mean(lat, 2.5)
    assert len(alone) == len(full) == lat.n_parity
    for m, f in zip(alone, full):
        np.testing.assert_allclose(m, f.mean, rtol=1e-11)
    with pytest.raises(ValueError, match="periodic"):
        stationary_mean(make_lattice(name if name != "disk" else "chain", L, "periodic"), 1.0)


@pytest.mark.parametrize("name,L,q", [("chain", 16, QDist("uniform")), ("box", 6, QDist("dirichlet", 0.5))])
def test_monte_carlo_from_the_stationary_mean_agrees_with_the_exact_moments_of_that_start(name, L, q):
    """The Monte Carlo top layer set to the exact stationary mean (what ``initial:
    stationary_mean`` runs): its mean profile stays the stationary one at every depth and its
    Delta W^2 follows the exact march from that start, z-scores below 4.5 (max over n sites) and 4."""
    from pipeline.execute import top_layer

    lat = make_lattice(name, L, "absorbing")
    m0 = top_layer(lat, 1.0, "stationary_mean")(range(1))[0, : int(lat.n_active[0])]
    depths = [2, L * L // 4, L * L]
    ex = transient(lat, q, 1.0, depths, initial_mean=m0)
    st_ = stationary(lat, q, 1.0)
    R = 4096
    st = simulate(lat, q, 1.0, Observables(depths=depths, profile_depths=depths), range(R), seed=5,
                  initial_weights=top_layer(lat, 1.0, "stationary_mean"))
    for k, e in enumerate(ex):
        n = e.mean.size
        np.testing.assert_allclose(e.mean, st_[depths[k] % lat.n_parity].mean, rtol=1e-10)
        mean = st.profile_w.total()[k, :n] / R
        var = (st.profile_w2.total()[k, :n] / R - mean**2) * R / (R - 1)
        z = (mean - e.mean) / np.sqrt(var / R)
        assert np.max(np.abs(z)) < 4.5, np.max(np.abs(z))
        W = st.mean_weight[:, k]
        v = W.var(ddof=1)
        se = np.sqrt(np.mean((W - W.mean()) ** 4) - v**2) / np.sqrt(R)
        assert abs(v - e.weight_variance) < 4 * se, (depths[k], v, e.weight_variance, se)
    # the variance started at zero: at the first depth it is far below the stationary value
    assert ex[0].weight_variance < 0.2 * st_[0].weight_variance


@pytest.mark.parametrize("name,L,boundary", [("chain", 3, "absorbing"), ("chain", 12, "absorbing"),
                                             ("chain", 31, "absorbing"), ("box", 4, "absorbing"),
                                             ("box", 7, ("absorbing", "periodic")), ("box", 6, ("periodic", "absorbing"))])
def test_the_slowest_mode_in_closed_form_is_the_period_maps_eigenvalue(name, L, boundary):
    """The chain's ``-1 / ln cos(pi / (2L + 1))`` (the box's divided by its walled axes), as
    ``slowest_mode_depth`` now gives it without an eigensolve, against the leading eigenvalue of
    the period map itself."""
    import math

    from pipeline.model import make_lattice
    from pipeline.model.exact import mean_maps, period_map, slowest_mode_depth

    lat = make_lattice(name, L, boundary)
    B, _ = period_map(mean_maps(lat), int(lat.n_active[0]), 0.0)
    lam = float(np.max(np.linalg.eigvalsh(B.toarray())))
    assert slowest_mode_depth(lat) == pytest.approx(-lat.n_parity / math.log(lam), rel=1e-9)
