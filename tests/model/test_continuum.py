"""The continuum model, eq. 7 (issue: continuum model).  Statistical checks state their
tolerance in standard errors; exact ones use rounding tolerances."""

import math

import numpy as np
import pytest

from pipeline.analysis.fits import fit_power_law
from pipeline.model import Observables, make_lattice
from pipeline.model.continuum import (Noise, grid, modes, simulate_continuum, stable_step,
                                      stationary_mean, stationary_variances)

ADDITIVE = [Noise("white", 1.0), Noise("ou", 1.0, t_c=30.0), Noise("frozen", 0.05)]


def _window_obs(L, length=2.0, stride=None, points=40):
    lat = make_lattice("chain", L, "absorbing")
    start = int(lat.relaxation_depth * math.log(1e4))
    stop = start + int(length * L * L)
    stride = stride or max(1, L // 4)
    depths = tuple(np.linspace(start, stop - 1, points).astype(int))
    return lat, Observables(depths=depths, window=(start, stop), window_stride=stride)


def _width_per_realisation(st):
    """Per-realisation terms whose mean is the stationary width^2: the realisation's own
    (temporal) variance of each w_i about its window mean, plus its window mean's squared
    deviation from the mean profile (x R/(R-1)), averaged over beads.  Their spread gives an
    honest standard error (realisations are independent)."""
    R = st.n_realisations
    m = st.realisation_profile[:, 0]
    within = st.realisation_mean_sq - (m**2).mean(axis=1)
    between = ((m - m.mean(axis=0)) ** 2).mean(axis=1) * R / (R - 1)
    t = within + between
    return t.mean(), t.std(ddof=1) / math.sqrt(R)


def _window_profile(st):
    R = st.n_realisations
    m = st.realisation_profile[:, 0]  # (R, n)
    return m.mean(axis=0), m.std(axis=0, ddof=1) / math.sqrt(R)


@pytest.mark.parametrize("name,L", [("chain", 12), ("chain3", 12)])
def test_grid_stationary_mean_is_eq_b6_exactly(name, L):
    lat = make_lattice(name, L, "absorbing")
    g = grid(lat)
    x = g.lattice.positions[0, :, 0]
    ell = lat.wall_span
    W = stationary_mean(g, Noise("white", 1.0), 2.0)
    np.testing.assert_allclose(W, 2.0 * x * (ell - x) / (2 * lat.gamma), rtol=1e-12)


def test_disk_stationary_mean_approaches_eq_b7():
    errs = []
    for R in (6, 12, 24):
        g = grid(make_lattice("disk", R, "absorbing"))
        r2 = (g.lattice.positions[0] ** 2).sum(axis=1)
        W = stationary_mean(g, Noise("white", 1.0), 1.0)
        b7 = (R**2 - r2) / (2 * 2 * g.gamma)  # w0 L^2/(2 d Gamma) (1 - r^2/L^2)
        errs.append(abs(W.max() - b7.max()) / b7.max())
    assert errs[2] < errs[1] < errs[0] < 0.25  # the staircase wall: O(1/R)


@pytest.mark.parametrize("noise", ADDITIVE + [Noise("multiplicative", 0.3), Noise("conserved", 0.29)],
                         ids=lambda n: n.kind)
def test_stationary_mean_profile_is_eq_b6_for_every_noise(noise):
    L = 10
    lat, obs = _window_obs(L, length=4.0)
    st = simulate_continuum(lat, noise, 1.0, obs, range(200), seed=1, key=(5, 5))
    mean, se = _window_profile(st)
    x = grid(lat).lattice.positions[0, :, 0]
    b6 = 4 * x * (lat.wall_span - x)
    assert np.all(np.abs(mean - b6) < 4 * se + 1e-9 * b6), np.max(np.abs(mean - b6) / se)


@pytest.mark.parametrize("noise", ADDITIVE, ids=lambda n: n.kind)
def test_additive_stationary_variances_match_the_mode_sums(noise):
    L, R = 12, 400
    lat, obs = _window_obs(L, length=6.0, stride=L, points=60)
    st = simulate_continuum(lat, noise, 1.0, obs, range(R), seed=2, key=(1, noise.kind.__hash__() % 97))
    exact = stationary_variances(grid(lat), noise)
    # Delta W^2: per-realisation window mean of W_r^2 minus the square of the grand mean; SE from
    # the spread over realisations (realisations are independent, window samples are not)
    W = st.mean_weight
    dW2_r = ((W - W.mean()) ** 2).mean(axis=1)
    dW2, se_dW2 = dW2_r.mean(), dW2_r.std(ddof=1) / math.sqrt(R)
    assert abs(dW2 - exact["dW2"]) < 4 * se_dW2, (dW2, exact["dW2"], se_dW2)
    w2, se_w2 = _width_per_realisation(st)
    assert abs(w2 - exact["width2"]) < 4 * se_w2, (w2, exact["width2"], se_w2)
    assert se_w2 < 0.1 * w2  # the check has teeth


def test_ou_interpolates_between_white_and_frozen_mode_sums():
    g = grid(make_lattice("chain", 32, "absorbing"))
    white = stationary_variances(g, Noise("white", 1.0))["width2"]
    short = stationary_variances(g, Noise("ou", 1.0, t_c=1e-6))["width2"]
    assert abs(short / white - 1) < 1e-3
    s2 = 1.0 / (2 * 1e6)  # ou's variance for t_c = 1e6: frozen limit with sigma^2 = s2
    long_ = stationary_variances(g, Noise("ou", 1.0, t_c=1e6))["width2"]
    frozen = stationary_variances(g, Noise("frozen", math.sqrt(s2)))["width2"]
    assert abs(long_ / frozen - 1) < 1e-2


@pytest.mark.parametrize("noise,zeta,R", [(Noise("white", 1.0), 0.5, 96), (Noise("frozen", 0.01), 1.5, 600)],
                         ids=["white", "frozen"])
def test_width_exponent_is_eq_b10_or_b11(noise, zeta, R):
    """Fitted zeta of the width over L = 32, 64, 128 equals the asymptotic exponent within 3
    standard errors plus the exactly known finite-size offset of these sizes (the slope of the
    exact mode sums, which tends to the exponent as L grows).  Frozen noise is one draw per
    realisation, so its realisations scatter more: more of them."""
    Ls, w, dw, exact = [], [], [], []
    for L in (32, 64, 128):
        lat, obs = _window_obs(L, length=3.0, stride=L // 2, points=4)
        st = simulate_continuum(lat, noise, 1.0, obs, range(R), seed=4, key=(L, 1))
        v, se = _width_per_realisation(st)
        Ls.append(L), w.append(v), dw.append(se)
        exact.append(stationary_variances(grid(lat), noise)["width2"])
    fit = fit_power_law(np.array(Ls), np.array(w), np.array(dw))
    z, dz = fit["p"] / 2, fit.err("p") / 2
    z_exact = fit_power_law(np.array(Ls), np.array(exact), 1e-9 * np.array(exact))["p"] / 2
    offset = abs(z_exact - zeta)
    assert offset < 0.05  # the mode sums are already close to the asymptote here
    assert dz < 0.05  # a stated, useful uncertainty
    assert abs(z - zeta) < 3 * dz + offset, (z, dz, z_exact)
    # and the mode-sum slope approaches the exponent with size
    big = [stationary_variances(grid(make_lattice("chain", L, "absorbing")), noise)["width2"] for L in (256, 512)]
    z_big = math.log(big[1] / big[0]) / math.log(2) / 2
    assert abs(z_big - zeta) < offset


def test_exact_integrator_does_not_depend_on_the_step():
    """Frozen noise: given its draw the trajectory is deterministic, so recording at extra
    intermediate depths (smaller steps) must change nothing but rounding."""
    lat = make_lattice("chain", 16, "absorbing")
    coarse = Observables(depths=(0, 50, 700, 3000))
    fine = Observables(depths=(0, 50, 700, 3000), profile_depths=tuple(range(1, 3000, 7)))
    noise = Noise("frozen", 0.3)
    a = simulate_continuum(lat, noise, 1.0, coarse, range(8), seed=3, key=(2, 2))
    b = simulate_continuum(lat, noise, 1.0, fine, range(8), seed=3, key=(2, 2))
    np.testing.assert_allclose(a.mean_weight, b.mean_weight, rtol=1e-11)
    # white noise: equal in law; Delta W^2 at the last depth within 4 SE of each other
    noise = Noise("white", 1.0)
    a = simulate_continuum(lat, noise, 1.0, coarse, range(600), seed=3, key=(2, 3))
    b = simulate_continuum(lat, noise, 1.0, fine, range(600), seed=4, key=(2, 3))
    va, vb = a.mean_weight[:, -1].var(ddof=1), b.mean_weight[:, -1].var(ddof=1)
    se = math.sqrt(2 / 599) * math.hypot(va, vb)
    assert abs(va - vb) < 4 * se


def test_exact_integrator_stays_bounded_where_euler_blows_up():
    lat = make_lattice("chain", 16, "absorbing")
    noise = Noise("white", 1.0, gamma=6.0)  # Gamma tau / h^2 = 6 >> 1/2 at tau = 1
    g = grid(lat)
    assert stable_step(g, noise) < 0.1
    with pytest.raises(ValueError, match="stability"):
        simulate_continuum(lat, Noise("multiplicative", 0.1, gamma=6.0, step=1.0), 1.0,
                           Observables(depths=(10,)), range(1))
    obs = Observables(depths=tuple(range(100, 2000, 50)), window=(100, 2000), window_stride=19)
    st = simulate_continuum(lat, noise, 1.0, obs, range(200), seed=1, key=(3, 3))
    assert np.isfinite(st.mean_weight).all()
    exact = stationary_variances(g, noise)
    w2, se = _width_per_realisation(st)
    assert abs(w2 - exact["width2"]) < 4 * se
    # plain explicit Euler at tau = 1 on the same grid diverges
    A = g.laplacian()
    w = np.ones(g.n)
    for _ in range(200):
        w = w + 1.0 * (-6.0 * A @ w + 1.0)
    assert not np.all(np.abs(w) < 1e6)


def _euler_mean(g, noise, w0, depth, step):
    """The exact expectation of the Ito Euler scheme: the deterministic Euler recursion."""
    A = (noise.gamma or g.gamma) / noise.lam * g.laplacian()
    m = np.full(g.n, w0)
    for _ in range(int(round(depth / step))):
        m = m + step * (-A @ m + w0 / noise.lam)
    return m


@pytest.mark.parametrize("kind", ["multiplicative", "conserved"])
def test_multiplicative_scheme_mean_and_weak_order(kind):
    """Ito: the mean of the scheme is the deterministic Euler recursion (checked within 4 SE);
    that recursion converges to the exact mean with weak order 1 (halving the step halves the
    error at fixed depth)."""
    lat = make_lattice("chain", 10, "absorbing")
    g = grid(lat)
    depth = 60
    noise = Noise(kind, 0.3, step=1.0)
    R = 4000  # multiplicative weights are heavy-tailed: enough realisations for the SE to hold
    st = simulate_continuum(lat, noise, 1.0, Observables(depths=(depth,), profile_depths=(depth,)),
                            range(R), seed=8, key=(4, 4))
    mean = st.profile_w.total()[0] / R
    sd = np.sqrt(st.profile_w2.total()[0] / R - mean**2)
    expect = _euler_mean(g, noise, 1.0, depth, 1.0)
    assert np.all(np.abs(mean - expect) < 4 * sd / math.sqrt(R))
    m = modes(g, noise, 1.0)
    a0 = np.full(g.n, 1.0) @ m.vectors
    exact = m.vectors @ (np.exp(-m.rates * depth) * a0 + m.source * (-np.expm1(-m.rates * depth)) / m.rates)
    errs = [np.abs(_euler_mean(g, noise, 1.0, depth, s) - exact).max() for s in (1.0, 0.5, 0.25)]
    assert 1.7 < errs[0] / errs[1] < 2.3 and 1.7 < errs[1] / errs[2] < 2.3


def test_multiplicative_stationary_width_converges_with_the_step():
    """Stationary width of the conserved noise at steps 2, 1, 1/2: successive differences shrink
    (weak order 1), beyond their statistical errors."""
    L, R = 8, 300
    lat, obs = _window_obs(L, length=8.0, stride=8, points=10)
    vals = []
    for step in (2.0, 1.0, 0.5):
        st = simulate_continuum(lat, Noise("conserved", 0.29, step=step), 1.0, obs, range(R), seed=6, key=(6, 6))
        vals.append(_width_per_realisation(st))
    d1 = vals[0][0] - vals[1][0]
    d2 = vals[1][0] - vals[2][0]
    se1 = math.hypot(vals[0][1], vals[1][1])
    se2 = math.hypot(vals[1][1], vals[2][1])
    assert d1 > 4 * se1  # the step matters at 2 layers ...
    assert abs(d2) < abs(d1) - 2 * math.hypot(se1, se2)  # ... and less at 1/2


def test_groupings_of_realisations_give_identical_statistics():
    lat, obs = _window_obs(8, length=1.0)
    for noise in (Noise("ou", 0.5, t_c=10.0), Noise("conserved", 0.29)):
        one = simulate_continuum(lat, noise, 1.0, obs, range(10), seed=1, key=(7, 7))
        parts = simulate_continuum(lat, noise, 1.0, obs, range(4), seed=1, key=(7, 7)).merge(
            simulate_continuum(lat, noise, 1.0, obs, range(4, 10), seed=1, key=(7, 7)))
        np.testing.assert_array_equal(one.mean_weight, parts.mean_weight)
        np.testing.assert_array_equal(one.window_w.total(), parts.window_w.total())


def test_bad_noise_parameters_are_refused():
    for kw, frag in (({"kind": "pink", "sigma": 1.0}, "unknown"), ({"kind": "ou", "sigma": 1.0}, "t_c"),
                     ({"kind": "white", "sigma": 1.0, "step": 0.5}, "exactly"),
                     ({"kind": "white", "sigma": -1.0}, "sigma"), ({"kind": "white", "sigma": 1.0, "t_c": 3.0}, "t_c")):
        with pytest.raises(ValueError, match=frag):
            Noise(**kw)
