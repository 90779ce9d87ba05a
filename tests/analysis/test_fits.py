"""Fits recover known parameters from synthetic data with known noise, and their reported
uncertainties match the scatter of repeated experiments (neither too small nor absurdly large)."""

import numpy as np
import pytest

from pipeline.analysis.fits import (fit_collapse, fit_tail, fit_power_law, fit_profile,
                                    janssen, janssen_with_bootstrap, zeta_with_bootstrap)


def _calibration(estimates, errors, true):
    est, err = np.asarray(estimates), np.asarray(errors)
    z = (est - true) / err
    return abs(est.mean() - true) / (est.std(ddof=1) / np.sqrt(len(est))), est.std(ddof=1) / err.mean(), z


def test_profile_fit_recovers_coefficients_with_calibrated_errors():
    rng = np.random.default_rng(1)
    x = np.linspace(0.02, 0.98, 60)
    a, b, c, sigma = 0.01, 3.9, 3.95, 0.01
    fits = [fit_profile(x, a + b * x - c * x * x + rng.normal(0, sigma, x.size), np.full(x.size, sigma)) for _ in range(300)]
    for k, true in (("a", a), ("b", b), ("c", c)):
        bias_z, ratio, z = _calibration([f[k] for f in fits], [f.err(k) for f in fits], true)
        assert bias_z < 4
        assert 0.8 < ratio < 1.25, (k, ratio)  # reported error = actual scatter within 25 %
        assert np.mean(np.abs(z) < 2) > 0.9


def test_profile_bootstrap_is_the_weighted_fit_of_each_resample():
    """Each row of ``fit_profile_bootstrap`` is exactly ``fit_profile`` of that profile, with its
    1/se^2 weights (errors that vary by a factor 20 along the profile, so weights matter)."""
    from pipeline.analysis.fits import fit_profile_bootstrap

    rng = np.random.default_rng(7)
    x = np.linspace(0.02, 0.98, 40)
    se = 0.002 * (1 + 19 * x**2)
    rows = 0.01 + 3.9 * x - 3.95 * x * x + rng.normal(0, 1, (5, x.size)) * se
    rows[:, 3] += 0.5 * se[3] * 40  # an outlier at a precise site moves a weighted fit more
    boot = fit_profile_bootstrap(x, rows, se)
    for k in range(rows.shape[0]):
        f = fit_profile(x, rows[k], se)
        np.testing.assert_allclose(boot[k], [f["a"], f["b"], f["c"]], rtol=1e-6, atol=1e-9)  # curve_fit stops at ~1e-8
    unweighted = fit_profile(x, rows[0], np.full(x.size, se.mean()))
    assert abs(unweighted["b"] - boot[0, 1]) > 1e-3  # the weights change the answer


def test_profile_bootstrap_spread_is_the_fit_error():
    """Over resamples of noisy profiles, the spread of the bootstrap's (a, b, c) equals the
    weighted fit's reported errors (0.85-1.18 over 400 rows: ~4.5 standard errors of a ratio)."""
    from pipeline.analysis.fits import fit_profile_bootstrap

    rng = np.random.default_rng(8)
    x = np.linspace(0.02, 0.98, 50)
    se = 0.003 * (1 + 9 * x)
    rows = 0.01 + 3.9 * x - 3.95 * x * x + rng.normal(0, 1, (400, x.size)) * se
    boot = fit_profile_bootstrap(x, rows, se)
    f = fit_profile(x, rows[0], se)
    for k, name in enumerate("abc"):
        ratio = boot[:, k].std(ddof=1) / f.err(name)
        assert 0.85 < ratio < 1.18, (name, ratio)


def test_janssen_bootstrap_recovers_parameters():
    """Reported bootstrap errors equal the scatter of 100 repeated experiments within 0.8-1.25
    (the ratio's own standard error is ~7 %: a doubled or sqrt(2) error fails)."""
    rng = np.random.default_rng(2)
    t = np.concatenate([np.geomspace(1, 3000, 40), np.linspace(3000, 6000, 20)])
    W_s, t_s, R = 500.0, 700.0, 400
    ests, errs = [], []
    for _ in range(100):
        Wr = janssen(t, W_s, t_s)[None, :] + rng.normal(0, 30.0, (R, 1)) * (t / t.max())[None, :] ** 0.5
        f = janssen_with_bootstrap(t, Wr, B=60, seed=int(rng.integers(1 << 30)))
        ests.append([f["W_s"], f["t_s"]])
        errs.append([f.err("W_s"), f.err("t_s")])
    ests, errs = np.array(ests), np.array(errs)
    for k, true in enumerate((W_s, t_s)):
        bias_z, ratio, _ = _calibration(ests[:, k], errs[:, k], true)
        assert bias_z < 4
        assert 0.8 < ratio < 1.25, ratio


@pytest.mark.parametrize("zeta", [0.5, 1.5])
def test_collapse_recovers_a_known_zeta(zeta):
    rng = np.random.default_rng(3)
    f = lambda tau: 0.1 * (1 - np.exp(-tau / 0.3)) ** 2  # noqa: E731
    items = []
    for L in (20, 40, 80, 160):
        t = np.unique(np.round(np.geomspace(1, 3 * L * L, 50)))
        sd = np.sqrt(L ** (2 * zeta) * f(t / L**2))
        Wr = rng.normal(0, 1, (800, 1)) * sd[None, :] + rng.normal(0, 0.05, (800, t.size)) * sd[None, :]
        items.append((t, Wr, float(L)))
    res = zeta_with_bootstrap(items, B=40, seed=4)
    assert abs(res["zeta"] - zeta) < 4 * res.err("zeta")
    assert res.err("zeta") < 0.05


def test_collapse_cost_is_minimal_at_the_true_exponent():
    tau = np.geomspace(0.01, 3, 60)
    curves = [(tau, L**3.0 * (1 - np.exp(-tau)), float(L)) for L in (10, 20, 40)]
    z, _ = fit_collapse(curves)
    assert abs(z - 1.5) < 1e-4


def _noisy_collapse_items(seed, R=60):
    rng = np.random.default_rng(seed)
    items = []
    for L in (16, 24, 40):
        t = np.unique(np.round(np.geomspace(1, 2.5 * L * L, 30)))
        sd = np.sqrt(L**2.8 * (1 - np.exp(-t / (0.4 * L * L))))
        Wr = 5.0 * L * L + rng.normal(0, 1, (R, t.size)) * sd[None, :]  # a large mean, as W(t)
        items.append((t, Wr, float(L)))
    return items


@pytest.mark.parametrize("seed", [1, 2, 3])
def test_the_closed_form_collapse_is_the_minimum_of_the_collapse_cost(seed):
    """The cost is quadratic in zeta: its closed-form minimum equals a numerical minimisation of
    :func:`collapse_cost` (to the minimiser's tolerance) and no nearby zeta does better."""
    from scipy import optimize

    from pipeline.analysis.fits import collapse_cost, variance_curves

    curves = variance_curves(_noisy_collapse_items(seed))
    z, grid = fit_collapse(curves)
    res = optimize.minimize_scalar(lambda x: collapse_cost(x, curves, grid), bounds=(-1, 4),
                                   method="bounded", options={"xatol": 1e-9})
    assert abs(z - res.x) < 1e-7
    for dz in (1e-4, -1e-4):
        assert collapse_cost(z, curves, grid) < collapse_cost(z + dz, curves, grid)


def test_a_collapse_of_one_size_is_refused_and_the_bounds_hold():
    tau = np.geomspace(0.01, 3, 30)
    with pytest.raises(ValueError, match="two sizes"):
        fit_collapse([(tau, 1 - np.exp(-tau), 10.0), (tau, 2 - np.exp(-tau), 10.0)])
    z, _ = fit_collapse([(tau, L**12.0 * (1 - np.exp(-tau)), float(L)) for L in (10, 20)])
    assert z == 4.0  # the true 6 lies beyond the searched range


@pytest.mark.parametrize("seed", [4, 5])
def test_the_vectorised_zeta_bootstrap_equals_one_fit_per_resample(seed):
    """The same resamples (same random stream) fitted one at a time with :func:`fit_collapse`."""
    from pipeline.analysis.fits import variance_curves

    items = _noisy_collapse_items(seed)
    B = 30
    res = zeta_with_bootstrap(items, B=B, seed=seed)
    rng = np.random.default_rng(seed)
    one = []
    for _ in range(B):
        idx = [rng.integers(0, Wr.shape[0], Wr.shape[0]) for _, Wr, _ in items]
        one.append(fit_collapse(variance_curves(items, idx), (0.05, 2.0))[0])
    assert res["zeta"] == pytest.approx(fit_collapse(variance_curves(items))[0], abs=0)
    assert res.err("zeta") == pytest.approx(float(np.std(one, ddof=1)), rel=1e-9)


def test_a_resample_with_a_vanishing_variance_is_fitted_on_its_own():
    """Two realisations that agree at one depth: a resample drawing one of them twice has zero
    variance at every depth and is left out; the others keep every point (as fit by fit)."""

    items = _noisy_collapse_items(6, R=3)
    t, Wr, L = items[1]
    Wr[1, 5] = Wr[0, 5]  # depth 5: a resample of realisations {0, 1} only has zero variance there
    for tau_range in ((0.05, 2.0), (0.1, 1.2)):  # a range of its own: the resamples fitted alone use it too
        res = zeta_with_bootstrap(items, B=40, seed=8, tau_range=tau_range)
        one = _one_fit_per_resample(items, 40, 8, tau_range)
        assert res.err("zeta") == pytest.approx(float(np.std(one, ddof=1)), rel=1e-9)


def _one_fit_per_resample(items, B, seed, tau_range):
    """zeta of each resample fitted on its own (the bootstrap's random stream), leaving out those
    that :func:`fit_collapse` refuses."""
    from pipeline.analysis.fits import variance_curves

    rng = np.random.default_rng(seed)
    one = []
    for _ in range(B):
        idx = [rng.integers(0, W.shape[0], W.shape[0]) for _, W, _ in items]
        try:
            one.append(fit_collapse(variance_curves(items, idx), tau_range)[0])
        except ValueError:
            pass
    return one


def test_exponential_tail_rate():
    rng = np.random.default_rng(5)
    lam = 1.8
    ests, errs = [], []
    for _ in range(50):
        v = rng.exponential(1 / lam, 200_000)
        edges = np.linspace(0, 5, 51)
        c, _ = np.histogram(v, edges)
        f = fit_tail(0.5 * (edges[1:] + edges[:-1]), c, 1.0, v_max=4.0)
        ests.append(f["lambda"]), errs.append(f.err("lambda"))
    bias_z, ratio, _ = _calibration(ests, errs, lam)
    assert bias_z < 4 and 0.7 < ratio < 1.4


def test_tail_fit_is_the_poisson_likelihood_not_least_squares_on_log_counts():
    """Sparse tail bins: the likelihood fit is unbiased where a fit to log counts is biased by
    about -1/(2n) per bin (tolerance: 4 standard errors of the mean over 400 experiments)."""
    rng = np.random.default_rng(7)
    lam, edges = 2.0, np.linspace(0, 6, 61)
    centres = 0.5 * (edges[1:] + edges[:-1])
    p = np.diff(-np.exp(-lam * edges))
    # the law's own best exponential over the same bins (binning moves it from lam slightly)
    exact = fit_tail(centres, 2000 * p, 1.0, v_max=4.0)["lambda"]
    est = np.array([fit_tail(centres, rng.poisson(2000 * p), 1.0, v_max=4.0)["lambda"] for _ in range(400)])
    assert abs(est.mean() - exact) < 4 * est.std(ddof=1) / np.sqrt(est.size)


def test_tail_bootstrap_error_sees_correlated_counts():
    """Counts that come in correlated clumps (each realisation's beads share one scale factor):
    the bootstrap over realisations matches the scatter over experiments, the Poisson error does not."""
    from pipeline.analysis.fits import tail_with_bootstrap

    rng = np.random.default_rng(8)
    edges = np.linspace(0, 5, 51)
    centres = 0.5 * (edges[1:] + edges[:-1])
    ests, errs, perrs = [], [], []
    for _ in range(40):
        rc = []
        for _ in range(200):  # 200 realisations, 400 correlated samples each
            lam = 1.8 * rng.gamma(10, 1 / 10)
            rc.append(np.histogram(rng.exponential(1 / lam, 400), edges)[0])
        f = tail_with_bootstrap(centres, np.array(rc), 1.0, 4.0, B=100, seed=int(rng.integers(1 << 30)))
        ests.append(f["lambda"]), errs.append(f.err("lambda")), perrs.append(f.extra["poisson_error"])
    scatter = np.std(ests, ddof=1)
    assert 0.75 < scatter / np.mean(errs) < 1.33
    assert scatter / np.mean(perrs) > 1.5


def test_power_law_exponent():
    L = np.array([50.0, 100, 200, 400])
    y = 0.7 * L**1.5
    f = fit_power_law(L, y * (1 + np.array([0.01, -0.01, 0.005, -0.005])), 0.01 * y)
    assert abs(f["p"] - 1.5) < 4 * f.err("p") and f.err("p") < 0.02


def test_local_exponents_and_their_covariance_match_simulated_noise():
    """``a_i = ln(y_{i+1}/y_i) / ln(L_{i+1}/L_i)``: exact for a pure power law; with independent
    noise on each size, the stated covariance (tridiagonal, negative neighbours) equals the
    sample covariance of 20 000 replicas within 5 % (4 SE of a variance at this count is ~4 %)."""
    from pipeline.analysis.fits import local_exponents

    L = np.array([8.0, 12.0, 16.0, 24.0, 32.0])
    Lbar, a, cov = local_exponents(L, 3.0 * L**1.5, np.zeros(5))
    np.testing.assert_allclose(a, 1.5, rtol=1e-13)
    np.testing.assert_allclose(Lbar, np.sqrt(L[1:] * L[:-1]))
    assert not cov.any()
    y, se = 3.0 * L**1.5, 0.01 * 3.0 * L**1.5
    _, _, cov = local_exponents(L, y, se)
    rng = np.random.default_rng(7)
    samples = np.array([local_exponents(L, y + se * rng.standard_normal(5), se)[1] for _ in range(20000)])
    emp = np.cov(samples.T)
    np.testing.assert_allclose(np.diag(emp), np.diag(cov), rtol=0.05)
    np.testing.assert_allclose(np.diag(emp, 1), np.diag(cov, 1), rtol=0.08)
    assert np.all(np.diag(cov, 1) < 0)


def test_extrapolation_in_inverse_size_recovers_the_limit_with_honest_errors():
    """Local exponents ``a_inf + c / Lbar (+ e / Lbar^2)`` are extrapolated to ``a_inf`` exactly
    (quadratic with five or more exponents); from noisy power laws with 1/L corrections
    (``y = L^2 (1 + 3/L)``, 2 % noise per size, 400 fixed seeds) the limit lies within 1 SE in
    68 % +- 7 % (3 SE of a binomial fraction) of the replicas, unbiased within 4 SE of the mean,
    for the quadratic (6 sizes) and the linear (4 sizes) rule."""
    from pipeline.analysis.fits import extrapolate_in_inverse_size, local_exponents

    Lbar = np.array([10.0, 14.0, 20.0, 28.0, 40.0, 56.0])
    f = extrapolate_in_inverse_size(Lbar, 1.0 - 1.7 / Lbar + 9.0 / Lbar**2, np.zeros((6, 6)))
    assert f["a_inf"] == pytest.approx(1.0, abs=1e-10) and f.extra["degree"] == 2 and f.extra["n"] == 5
    assert f.err("a_inf") == 0 and f.extra["systematic"] > 0.005  # the line misses the curvature (0.009)
    g = extrapolate_in_inverse_size(Lbar[:4], 1.0 - 1.7 / Lbar[:4], np.zeros((4, 4)))
    assert g["a_inf"] == pytest.approx(1.0, abs=1e-12) and g.extra["degree"] == 1 and g.extra["systematic"] < 1e-12
    assert np.isnan(extrapolate_in_inverse_size(Lbar[:2], 1.0 - 1.7 / Lbar[:2], np.zeros((2, 2))).extra["systematic"])
    # a steep correction (~ Lbar^-8) that only the smallest of six sizes shows: the largest five and
    # the lines over four and three are exact, so only the quadratic over all six tells that the
    # expansion has not converged there; the systematic says so (the line over four alone said 0)
    a = 1.0 - 1.7 / Lbar + np.where(Lbar == Lbar[0], 0.05, 0.0)
    h = extrapolate_in_inverse_size(Lbar, a, np.zeros((6, 6)))
    quad6 = np.linalg.lstsq(np.vander(1 / Lbar, 3, increasing=True), a, rcond=None)[0][0]
    assert h["a_inf"] == pytest.approx(1.0, abs=1e-10)
    assert h.extra["systematic"] == pytest.approx(abs(quad6 - 1.0), rel=1e-9) and h.extra["systematic"] > 0.01

    for L in (np.array([16.0, 32.0, 64.0, 128.0, 256.0, 512.0]), np.array([16.0, 32.0, 64.0, 128.0])):
        y = L**2 * (1 + 3 / L)
        se = 0.02 * y
        rng = np.random.default_rng(11)
        z = []
        for _ in range(400):
            Lb, a, cov = local_exponents(L, y + se * rng.standard_normal(L.size), se)
            h = extrapolate_in_inverse_size(Lb, a, cov)
            z.append((h["a_inf"] - 2.0) / h.err("a_inf"))
        z = np.array(z)
        assert 0.61 < np.mean(np.abs(z) < 1) < 0.75, (L.size, np.mean(np.abs(z) < 1))
        assert abs(z.mean()) < 4 / np.sqrt(z.size), (L.size, z.mean())


def test_a_power_law_through_two_sizes_propagates_the_log_errors_in_quadrature():
    """``y = A L^p`` through two points: the error of ``p`` is ``hypot(se1/y1, se2/y2) / ln(L2/L1)``,
    checked against a Monte Carlo of the formula itself (the two values drawn within their errors,
    fixed seed; the spread of the slopes within 3 % of the stated error: 4000 draws know it to
    ~1.1 %); adding the log-errors linearly is ~40 % too large here."""
    from pipeline.analysis.fits import fit_power_law

    L, y, se = np.array([16.0, 32.0]), np.array([100.0, 400.0]), np.array([3.0, 8.0])
    f = fit_power_law(L, y, se)
    assert f["p"] == pytest.approx(2.0, rel=1e-12) and f.extra["n"] == 2
    rng = np.random.default_rng(11)
    draws = y + se * rng.standard_normal((4000, 2))
    slopes = np.log(draws[:, 1] / draws[:, 0]) / np.log(2.0)
    assert f.err("p") == pytest.approx(slopes.std(ddof=1), rel=0.03)
    assert f.err("p") == pytest.approx(np.hypot(0.03, 0.02) / np.log(2.0), rel=1e-12)


# --- against independent references (mutation run, tests/mutation.md) ---------------------------

def test_local_exponents_covariance_is_the_delta_method_of_the_log_ratios():
    """With unequal relative errors per size, the covariance of the local exponents is the delta
    method's ``J diag((se/y)^2) J^T`` (``J``: +-1/ln(L_{i+1}/L_i) on the two sizes of each
    exponent), the whole symmetric matrix, built here independently of the code's loop."""
    from pipeline.analysis.fits import local_exponents

    L = np.array([8.0, 12.0, 16.0, 24.0, 32.0, 48.0])
    y = 3.0 * L**1.5
    se = y * np.array([0.01, 0.03, 0.005, 0.02, 0.04, 0.015])
    _, _, cov = local_exponents(L, y, se)
    r = np.log(L[1:] / L[:-1])
    J = np.zeros((5, 6))
    J[np.arange(5), np.arange(5)] = -1 / r
    J[np.arange(5), np.arange(1, 6)] = 1 / r
    np.testing.assert_allclose(cov, J @ np.diag((se / y) ** 2) @ J.T, rtol=1e-12, atol=0)


def _polyfit_limit(x, a, degree, sigma=None):
    """The intercept of a (weighted) polynomial fit in x = 1/Lbar, and its error (numpy's polyfit)."""
    if sigma is None:
        return float(np.polyfit(x, a, degree)[-1]), 0.0
    c, cov = np.polyfit(x, a, degree, w=1 / sigma, cov="unscaled")
    return float(c[-1]), float(np.sqrt(cov[-1, -1]))


@pytest.mark.parametrize("n", [1, 2, 3, 4, 5, 7])
def test_extrapolation_follows_its_documented_rule_against_polyfit(n):
    """For every count of exponents the limit, its error, the systematic, ``n``, ``degree`` and
    ``L_min`` are those the docstring states, computed here with ``numpy.polyfit`` on the selected
    exponents: exponents with a cubic term (so that each rule gives its own answer) and independent
    errors that differ per size (so that the weights matter)."""
    from pipeline.analysis.fits import extrapolate_in_inverse_size

    Lbar = np.array([6.0, 9.0, 13.0, 19.0, 27.0, 38.0, 54.0])[-n:]
    x = 1 / Lbar
    a = 1.0 - 1.7 * x + 9.0 * x**2 + 40.0 * x**3
    sigma = np.array([0.004, 0.002, 0.003, 0.001, 0.0025, 0.0015, 0.002])[-n:]
    for cov, s in ((np.zeros((n, n)), None), (np.diag(sigma**2), sigma)):
        f = extrapolate_in_inverse_size(Lbar, a, cov)
        if n == 1:
            assert np.isnan(f["a_inf"]) and np.isnan(f.err("a_inf")) and f.extra["n"] == 1
            assert f.extra["degree"] == 0 and np.isnan(f.extra["systematic"])
            continue
        k, degree = (5, 2) if n >= 5 else (n, 1)
        sel = slice(n - k, n)
        value, err = _polyfit_limit(x[sel], a[sel], degree, None if s is None else s[sel])
        assert f["a_inf"] == pytest.approx(value, rel=1e-9, abs=1e-12)
        assert f.err("a_inf") == pytest.approx(err, rel=1e-6, abs=1e-15)
        assert (f.extra["n"], f.extra["degree"], f.extra["L_min"]) == (k, degree, Lbar[n - k])
        if n == 2:
            assert np.isnan(f.extra["systematic"])
            continue
        j = 4 if n >= 5 else n - 1  # the line over the largest four, or without the smallest size
        other, _ = _polyfit_limit(x[n - j:], a[n - j:], 1, None if s is None else s[n - j:])
        assert f.extra["systematic"] == pytest.approx(abs(value - other), rel=1e-8, abs=1e-13)
        assert f.extra["systematic"] > 1e-4  # the cubic term: each rule answers differently


def test_exact_exponents_among_noisy_ones_pin_the_extrapolation():
    """Exact exponents (variance 0) among noisy ones are known far better than the noisy: with two
    exact exponents and one noisy far off their line, the limit is the line through the exact
    two (the regularisation that makes the covariance invertible stays below the noisy variance,
    whatever its scale; here 1e-6)."""
    from pipeline.analysis.fits import extrapolate_in_inverse_size

    Lbar = np.array([10.0, 20.0, 40.0])
    a = np.array([1.0 - 1.7 / 10 + 0.1, 1.0 - 1.7 / 20, 1.0 - 1.7 / 40])  # the first is noisy and off
    cov = np.diag([1e-6, 0.0, 0.0])
    f = extrapolate_in_inverse_size(Lbar, a, cov)
    assert f["a_inf"] == pytest.approx(1.0, abs=1e-6)


def test_a_perfect_collapse_costs_nothing():
    """``collapse_cost`` is the mean over the grid of the variance across sizes: zero at the true
    exponent of curves ``L^(2 zeta) f(t/L^2)`` however much ``f`` varies along the grid, and
    positive away from it."""
    from pipeline.analysis.fits import collapse_cost

    grid = np.linspace(np.log(0.05), np.log(2.0), 40)
    curves = []
    for L in (16.0, 32.0, 64.0):
        tau = np.geomspace(0.01, 4.0, 200)
        curves.append((tau, L**3.0 * tau * (1 + tau) ** -1.5, L))
    assert collapse_cost(1.5, curves, grid) < 1e-20
    assert collapse_cost(1.4, curves, grid) > 1e-3


def test_a_profile_point_without_an_error_or_value_is_left_out_of_the_bootstrap_fits():
    """Sites whose ``se`` is 0 or not finite, or where a resample is not finite, are left out:
    the rows equal the fits of the profile without them."""
    from pipeline.analysis.fits import fit_profile_bootstrap

    rng = np.random.default_rng(3)
    x = np.linspace(0.02, 0.98, 30)
    se = np.full(x.size, 0.01)
    rows = 0.01 + 3.9 * x - 3.95 * x * x + rng.normal(0, 0.01, (3, x.size))
    keep = np.ones(x.size, bool)
    keep[[4, 11, 20]] = False
    se_bad, rows_bad = se.copy(), rows.copy()
    se_bad[4], se_bad[11] = 0.0, np.nan
    rows_bad[:, 20] = np.nan
    np.testing.assert_allclose(fit_profile_bootstrap(x, rows_bad, se_bad),
                               fit_profile_bootstrap(x[keep], rows[:, keep], se[keep]), rtol=1e-12)


def test_a_depth_without_a_value_is_left_out_of_the_janssen_fit():
    t = np.geomspace(1, 3000, 30)
    W = janssen(t, 500.0, 700.0) * (1 + 0.01 * np.sin(t))
    from pipeline.analysis.fits import fit_janssen

    Wn = W.copy()
    Wn[7] = np.nan
    keep = np.arange(t.size) != 7
    f, g = fit_janssen(t, Wn), fit_janssen(t[keep], W[keep])
    assert (f["W_s"], f["t_s"]) == pytest.approx((g["W_s"], g["t_s"]), rel=1e-10)


def _bootstrap_reference(model, t, Wr, B, seed, p0):
    """Each resample's least-squares fit by scipy (tight tolerances), for the bootstrap errors."""
    from scipy.optimize import curve_fit

    from pipeline.analysis.fits import bootstrap_weights

    Y = bootstrap_weights(Wr.shape[0], B, seed) @ Wr / Wr.shape[0]
    return np.array([curve_fit(model, t, y, p0=p0, xtol=1e-15, ftol=1e-15, gtol=1e-15, maxfev=100000)[0]
                     for y in Y])


def test_the_janssen_bootstrap_is_the_spread_of_each_resamples_least_squares_fit():
    """``janssen_with_bootstrap``'s errors are the standard deviations (ddof 1) of the resamples'
    own least-squares fits, W_s and t_s each its own column, reproduced with scipy's curve_fit; the
    fit window is the depths'."""
    rng = np.random.default_rng(5)
    t = np.concatenate([np.geomspace(1, 3000, 30), np.linspace(3000, 6000, 10)])
    R, B, seed = 60, 40, 17
    Wr = (janssen(t, 500.0, 700.0)[None, :] + rng.normal(0, 30.0, (R, 1)) * (t / t.max()) ** 0.5
          + rng.normal(0, 5.0, (R, t.size)))
    f = janssen_with_bootstrap(t, Wr, B=B, seed=seed)
    ref = _bootstrap_reference(janssen, t, Wr, B, seed, (f["W_s"], f["t_s"]))
    assert f.err("W_s") == pytest.approx(ref[:, 0].std(ddof=1), rel=1e-6)
    assert f.err("t_s") == pytest.approx(ref[:, 1].std(ddof=1), rel=1e-6)
    assert f.extra["fit_window"] == (1.0, 6000.0)


def test_the_slowest_mode_bootstrap_is_the_spread_of_each_resamples_least_squares_fit():
    """The same for ``W(t) = W_s - A exp(-t / tau_1)``: the error of ``tau_1`` is the standard
    deviation (ddof 1) of the resamples' own fits (scipy), and the central fit is the mean curve's."""
    from scipy.optimize import curve_fit

    from pipeline.analysis.fits import slowest_mode_with_bootstrap

    def late(t, W_s, A, tau):
        return W_s - A * np.exp(-t / tau)

    rng = np.random.default_rng(6)
    t = np.linspace(400.0, 3000.0, 25)
    R, B, seed = 50, 40, 23
    Wr = late(t, 500.0, 300.0, 650.0)[None, :] + rng.normal(0, 4.0, (R, t.size)) + rng.normal(0, 10.0, (R, 1))
    f = slowest_mode_with_bootstrap(t, Wr, 500.0, B, seed)
    central = curve_fit(late, t, Wr.mean(axis=0), p0=(500.0, 300.0, 600.0), xtol=1e-15, ftol=1e-15, gtol=1e-15)[0]
    assert (f["W_s"], f["A"], f["tau_1"]) == pytest.approx(tuple(central), rel=1e-7)
    from pipeline.analysis.fits import fit_slowest_mode

    alone = fit_slowest_mode(t, Wr.mean(axis=0), 500.0)
    assert set(alone.errors) == {"tau_1"} and np.isnan(alone.err("tau_1"))  # no error without a bootstrap
    assert alone.extra["fit_window"] == (400.0, 3000.0)
    ref = _bootstrap_reference(late, t, Wr, B, seed, central)
    assert f.err("tau_1") == pytest.approx(ref[:, 2].std(ddof=1), rel=1e-6)


def test_the_zeta_bootstrap_fits_regular_resamples_at_once():
    """Resamples whose variance is positive at every depth go through the closed form together;
    only the central fit calls :func:`fit_collapse` (a resample fitted on its own costs ~1 ms, so
    the fallback taken for every resample is a 1000-resample run slowed 100-fold)."""
    import pipeline.analysis.fits as fits

    real = fits.fit_collapse
    for scale in (1.0, 1e-3):  # variances far above and far below 1 (weights in units of w0 or not)
        items = [(t, scale * Wr, L) for t, Wr, L in _noisy_collapse_items(4)]
        calls = []

        def counted(*a, **k):
            calls.append(1)
            return real(*a, **k)

        try:
            fits.fit_collapse = counted
            fits.zeta_with_bootstrap(items, B=30, seed=4)
        finally:
            fits.fit_collapse = real
        assert len(calls) == 1, scale


def test_the_zeta_bootstrap_with_unequal_realisations_and_its_own_range():
    """Sizes with different realisation counts (the unbiased variance per size matters: a biased
    one moves each size by its own factor) and a fit range other than the default: the error is
    the spread of one fit per resample over that range, and the range reported is the grid's."""
    from pipeline.analysis.fits import variance_curves

    items = _noisy_collapse_items(9)
    items = [(t, Wr[:R], L) for (t, Wr, L), R in zip(items, (12, 40, 25))]
    B, seed, rng_range = 30, 9, (0.1, 1.5)
    res = zeta_with_bootstrap(items, B=B, seed=seed, tau_range=rng_range)
    zeta, grid = fit_collapse(variance_curves(items), rng_range)
    assert res["zeta"] == zeta
    one = _one_fit_per_resample(items, B, seed, rng_range)
    assert len(one) == B and res.err("zeta") == pytest.approx(float(np.std(one, ddof=1)), rel=1e-9)
    assert res.extra["tau_range"] == pytest.approx((np.exp(grid[0]), np.exp(grid[-1])), rel=1e-14)
    # the unbiased variance per size (here computed independently): with ddof = 0 the three sizes'
    # factors (R-1)/R differ, and zeta moves
    unbiased = [(t / L**2, Wr.var(axis=0, ddof=1), L) for t, Wr, L in items]
    assert zeta == pytest.approx(fit_collapse(unbiased, rng_range)[0], rel=1e-13)
    biased = [(t / L**2, Wr.var(axis=0), L) for t, Wr, L in items]
    assert abs(fit_collapse(biased, rng_range)[0] - zeta) > 1e-4


def test_a_depth_where_every_realisation_agrees_is_left_out_of_the_collapse():
    """A depth whose variance over the realisations is 0 has no log: it is dropped from that size's
    curve (depth 0 too), and zeta equals that of the curves without it."""
    from pipeline.analysis.fits import variance_curves

    items = _noisy_collapse_items(5)
    t, Wr, L = items[0]
    j = int(np.searchsorted(t, 0.5 * L * L))
    Wr[:, j] = 1024.0  # equal values whose mean is exact, so the variance is exactly 0
    t0 = np.concatenate([[0.0], t])
    depth0 = 7.0 + np.arange(Wr.shape[0])[:, None]  # depth 0 is never read, whatever its variance
    items0 = [(t0, np.concatenate([depth0, Wr], axis=1), L)] + items[1:]
    curves = variance_curves(items0)
    assert curves[0][0].size == t.size - 1 and np.all(curves[0][1] > 0)
    keep = np.arange(t.size) != j
    without = [(t[keep], Wr[:, keep], L)] + items[1:]
    assert fit_collapse(curves)[0] == pytest.approx(fit_collapse(variance_curves(without))[0], rel=1e-13)


def test_a_power_law_fit_keeps_every_positive_point_and_matches_weighted_polyfit():
    """``y = A L^p`` through three or more sizes is the weighted line in log-log (sigma = se/y):
    p, A, their errors (absolute sigma, not rescaled by chi^2) and chi^2/dof as numpy's polyfit
    gives them; values and errors below 1 count, non-positive values and errors do not; with fewer
    than two usable sizes, nothing is fitted; through two, A is the line's."""
    L = np.array([8.0, 12.0, 16.0, 24.0, 32.0, 48.0, 64.0])
    rng = np.random.default_rng(12)
    y = 0.01 * L**1.5 * (1 + 0.02 * rng.standard_normal(L.size))
    se = 0.01 * 0.03 * L**1.5  # below 1, as y
    f = fit_power_law(L, y, se)
    lx, ly, ls = np.log(L), np.log(y), se / y
    c, cov = np.polyfit(lx, ly, 1, w=1 / ls, cov="unscaled")
    assert (f["p"], f["A"]) == pytest.approx((c[0], np.exp(c[1])), rel=1e-8)
    assert f.err("p") == pytest.approx(np.sqrt(cov[0, 0]), rel=1e-6)
    assert f.err("A") == pytest.approx(np.exp(c[1]) * np.sqrt(cov[1, 1]), rel=1e-6)
    chi2 = np.sum(((ly - np.polyval(c, lx)) / ls) ** 2) / (L.size - 2)
    assert abs(chi2 - 1) > 0.1 and f.extra["chi2_per_dof"] == pytest.approx(chi2, rel=1e-6)
    assert f.extra["n"] == L.size
    three = fit_power_law(L[:3], y[:3], se[:3])  # one degree of freedom: chi^2 / 1
    c3 = np.polyfit(lx[:3], ly[:3], 1, w=1 / ls[:3])
    assert three.extra["chi2_per_dof"] == pytest.approx(np.sum(((ly[:3] - np.polyval(c3, lx[:3])) / ls[:3]) ** 2),
                                                        rel=1e-6)
    # points without a positive value or a positive finite error are left out
    y2, se2 = y.copy(), se.copy()
    y2[1], se2[3], se2[5] = -1.0, 0.0, np.nan
    keep = np.array([True, False, True, False, True, False, True])
    g, h = fit_power_law(L, y2, se2), fit_power_law(L[keep], y[keep], se[keep])
    assert (g["p"], g.err("p"), g.extra["n"]) == pytest.approx((h["p"], h.err("p"), 4), rel=1e-10)
    # two sizes: the line through them, A included
    two = fit_power_law(L[:2], y[:2], se[:2])
    assert two["A"] == pytest.approx(y[0] / L[0] ** two["p"], rel=1e-12) and np.isnan(two.err("A"))
    # fewer than two: nothing
    one = fit_power_law(L, np.where(np.arange(L.size) == 2, y, 0.0), se)
    assert one.extra["n"] == 1 and all(np.isnan([one["p"], one["A"], one.err("p"), one.err("A")]))


def test_a_profile_site_without_a_value_or_error_is_left_out_of_the_fit():
    from pipeline.analysis.fits import fit_profile

    x = np.linspace(0.02, 0.98, 30)
    rng = np.random.default_rng(4)
    y = 0.01 + 3.9 * x - 3.95 * x * x + rng.normal(0, 0.01, x.size)
    se = np.full(x.size, 0.01)
    y2, se2, x2 = y.copy(), se.copy(), x.copy()
    y2[3], se2[8], se2[15], x2[21] = np.nan, 0.0, np.inf, np.nan
    keep = ~np.isin(np.arange(x.size), [3, 8, 15, 21])
    f, g = fit_profile(x2, y2, se2), fit_profile(x[keep], y[keep], se[keep])
    for k in "abc":
        assert f[k] == pytest.approx(g[k], rel=1e-9) and f.err(k) == pytest.approx(g.err(k), rel=1e-9)


def test_the_collapse_grid_is_40_points_over_the_common_positive_range():
    """The grid spans, in log tau, the overlap of the sizes' ranges of positive variance within
    ``tau_range`` (40 points, both ends included); a zero or missing variance is not data (its
    depth neither widens the range nor enters a curve); ranges that do not overlap, or meet at one
    depth, are refused."""
    def curve(lo, hi, L):
        tau = np.geomspace(lo, hi, 50)
        return tau, L**3 * tau**0.7, L  # a power of tau: log-log interpolation is exact

    curves = [curve(0.06, 3.0, 16.0), curve(0.1, 1.5, 32.0)]
    tau, d, L = curves[1]
    tau = np.concatenate([[0.09], tau, [1.6]])
    d = np.concatenate([[0.0], d, [0.0]])  # zero variances just outside the positive ones
    curves[1] = (tau, d, L)
    zeta, grid = fit_collapse(curves, (0.05, 2.0))
    assert grid.size == 40
    assert (grid[0], grid[-1]) == pytest.approx((np.log(0.1), np.log(1.5)), rel=1e-12)
    assert zeta == pytest.approx(1.5, abs=1e-9)
    for bad in (np.nan, 0.0):  # inside the range: left out of the curve, not read as log 0
        d_bad = d.copy()
        d_bad[10] = bad
        assert fit_collapse([curves[0], (tau, d_bad, L)], (0.05, 2.0))[0] == pytest.approx(zeta, abs=1e-9)
    with pytest.raises(ValueError, match="do not overlap"):
        fit_collapse([curve(0.06, 0.1, 16.0), curve(0.2, 1.0, 32.0)], (0.05, 2.0))
    with pytest.raises(ValueError, match="do not overlap"):
        fit_collapse([curve(0.06, 0.2, 16.0), curve(0.2, 1.0, 32.0)], (0.05, 2.0))
    with pytest.raises(ValueError, match="at least two sizes"):
        fit_collapse([curve(0.06, 1.0, 16.0), curve(0.06, 1.0, 16.0)], (0.05, 2.0))


def test_bootstrap_weights_draw_every_realisation_alike():
    """Each row is a multinomial draw of R realisations, each with probability 1/R: rows sum to R,
    and each realisation's mean multiplicity over B rows is 1 within 4 standard errors (its
    variance per row is 1 - 1/R)."""
    from pipeline.analysis.fits import bootstrap_weights

    R, B = 5, 4000
    w = bootstrap_weights(R, B, seed=3)
    assert w.shape == (B, R) and np.all(w.sum(axis=1) == R) and w.dtype == float
    se = np.sqrt((1 - 1 / R) / B)
    assert np.all(np.abs(w.mean(axis=0) - 1) < 4 * se), w.mean(axis=0)


@pytest.mark.parametrize("law", ["exponential", "power"])
def test_the_tail_fit_recovers_an_exact_law_over_its_inclusive_range(law):
    """Expected counts of an exact law (``exp(c - lambda v)`` or ``exp(c) v^-tau``) in the range
    ``[v_min, v_max]``, ends included, and counts that follow no law outside it (and at v <= 0):
    the Poisson fit returns the law's parameters, its Fisher errors and the range it used."""
    v = np.linspace(-0.5, 6.0, 27)  # a bin at v = 1.0 and at v = 4.0 exactly
    c, s = 8.0, 1.7
    x = np.log(np.where(v > 0, v, 1.0)) if law == "power" else v
    counts = np.exp(c - s * x)
    inside = (v >= 1.0) & (v <= 4.0)
    counts[~inside] = 1e6 * (1 + np.arange(v.size))[~inside] % 7  # no law at all
    f = fit_tail(v, counts, 1.0, v_max=4.0, law=law)
    name = "lambda" if law == "exponential" else "tau"
    assert (f[name], f["c"]) == pytest.approx((s, c), rel=1e-10)
    mu = np.exp(c - s * x[inside])
    X = np.stack([np.ones(inside.sum()), -x[inside]], axis=1)
    cov = np.linalg.inv(X.T @ (mu[:, None] * X))
    assert (f.err(name), f.err("c")) == pytest.approx((np.sqrt(cov[1, 1]), np.sqrt(cov[0, 0])), rel=1e-10)
    assert f.extra == {"v_min": 1.0, "v_max": 4.0, "law": law, "n_bins": int(inside.sum()),
                       "error_method": "Poisson (independent counts)"}


def test_the_tail_fit_needs_three_populated_bins():
    """Three bins with counts (expected counts below 1 included) are enough; two are refused,
    naming the range."""
    v = np.array([1.0, 1.5, 2.0, 2.5])
    assert np.isfinite(fit_tail(v, np.array([0.9, 0.5, 0.3, 0.0]), 1.0)["lambda"])
    with pytest.raises(ValueError, match=r"fewer than 3 populated bins in the tail range \[1.0, None\]"):
        fit_tail(v, np.array([0.9, 0.5, 0.0, 0.0]), 1.0)


@pytest.mark.parametrize("law", ["exponential", "power"])
def test_the_tail_bootstrap_is_the_spread_of_each_resamples_fit(law):
    """``tail_with_bootstrap``: the central fit is that of the summed histogram over ``[v_min,
    v_max]``, the error the standard deviation (ddof 1) of each resample's own :func:`fit_tail` over
    the same range, the Poisson error kept beside it, and the method named with R and B."""
    from pipeline.analysis.fits import bootstrap_weights, tail_with_bootstrap

    rng = np.random.default_rng(21)
    edges = np.linspace(0.0, 6.0, 41)
    v = 0.5 * (edges[1:] + edges[:-1])
    R, B, seed = 30, 25, 5
    rc = np.array([np.histogram(rng.exponential(1 / (1.8 * rng.gamma(10, 0.1)), 300), edges)[0]
                   for _ in range(R)])
    f = tail_with_bootstrap(v, rc, 1.0, 3.5, B=B, seed=seed, law=law)
    name = "lambda" if law == "exponential" else "tau"
    g = fit_tail(v, rc.sum(axis=0), 1.0, v_max=3.5, law=law)
    assert f[name] == g[name] and f.extra["poisson_error"] == g.err(name)
    boot = bootstrap_weights(R, B, seed) @ rc
    ref = [fit_tail(v, b, 1.0, v_max=3.5, law=law)[name] for b in boot]
    assert f.err(name) == pytest.approx(np.std(ref, ddof=1), rel=1e-8)
    assert set(f.errors) == {name, "c"} and np.isnan(f.err("c"))
    assert f.extra["error_method"] == f"bootstrap over {R} realisations ({B} resamples)"
    assert f.extra["v_max"] <= 3.5


def test_the_tail_fit_never_reads_a_bin_at_v_0():
    """``v > 0`` always (a power law's ``log v``): a bin at v = 0 is left out even with v_min = 0."""
    v = np.linspace(0.0, 4.0, 17)
    counts = np.where(v > 0, 50.0 * np.where(v > 0, v, 1.0) ** -1.3, 1e9)
    for law in ("power", "exponential"):
        f = fit_tail(v, counts, 0.0, law=law)
        assert f.extra["n_bins"] == 16 and np.isfinite(f["c"])
    assert fit_tail(v, counts, 0.0, law="power")["tau"] == pytest.approx(1.3, rel=1e-10)


def test_the_batched_least_squares_reaches_each_rows_optimum_from_a_distant_start():
    """``_gauss_newton`` (Levenberg-Marquardt over the bootstrap's rows at once) from a start far
    from every row's optimum (W_s 3x too small, t_s 5x too large) ends where scipy's least squares
    does, row by row: cost and parameters."""
    from scipy.optimize import curve_fit

    from pipeline.analysis.fits import _gauss_newton, _janssen_model

    rng = np.random.default_rng(31)
    t = np.concatenate([np.geomspace(1, 3000, 30), np.linspace(3000, 6000, 10)])
    Y = (janssen(t, 500.0, 700.0)[None, :] * (1 + 0.1 * rng.standard_normal((12, 1)))
         + rng.normal(0, 8.0, (12, t.size)))
    P = _gauss_newton(_janssen_model, t, Y, np.array([160.0, 3500.0]))
    for y, p in zip(Y, P):
        ref = curve_fit(janssen, t, y, p0=(500.0, 700.0), xtol=1e-15, ftol=1e-15, gtol=1e-15)[0]
        assert p == pytest.approx(ref, rel=1e-7)


def test_growth_laws_are_told_apart_by_their_residuals():
    """Exact values of each law (no error: relative weights) are fitted exactly by their own law
    (RMS residual < 1e-9) and worse by the other two; Monte Carlo values of ``a + b ln L`` with
    1-sigma Gaussian noise (fixed seed) leave that law an RMS residual of about one standard error
    (0.5-1.6 at 12 sizes) and a power law, with the same noise, a larger one."""
    from pipeline.analysis.fits import compare_growth_laws

    L = np.array([6.0, 8, 11, 16, 23, 32, 45, 64, 90, 128, 180, 256])
    for law, y in (("log", 1.0 + 3.0 * np.log(L)), ("power", 2.0 * L**0.7), ("constant", 5.0 + 3.0 / L)):
        fits = compare_growth_laws(L, y, np.zeros(L.size))
        assert fits[law].extra["residual"] < 1e-9, (law, fits[law].extra)
        assert min(f.extra["residual"] for k, f in fits.items() if k != law) > 1e-3, law
        assert fits[law].extra["relative_residual"] == pytest.approx(fits[law].extra["residual"], abs=1e-12)
    y = 1.0 + 3.0 * np.log(L)
    se = 0.01 * y
    noisy = y + se * np.random.default_rng(5).standard_normal(L.size)
    fits = compare_growth_laws(L, noisy, se)
    assert 0.5 < fits["log"].extra["residual"] < 1.6
    assert fits["power"].extra["residual"] > 2 * fits["log"].extra["residual"]
    assert fits["log"]["b"] == pytest.approx(3.0, abs=4 * fits["log"].err("b"))
    with pytest.raises(ValueError, match="three or more"):
        compare_growth_laws(L[:2], y[:2], se[:2])
    # exact values beside Monte Carlo ones (a family the exact method reaches only in part): relative
    # weights, finite residuals, the same as for exact values throughout
    mixed = compare_growth_laws(L, y, np.where(L > 100, se, 0.0))
    assert not any(f.extra["weighted"] for f in mixed.values()) and fits["log"].extra["weighted"]
    for law, f in compare_growth_laws(L, y, np.zeros(L.size)).items():
        assert mixed[law].extra["residual"] == pytest.approx(f.extra["residual"], rel=1e-9, abs=1e-12)
