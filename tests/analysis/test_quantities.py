"""The per-point quantities the scenes share (pipeline.analysis.scenes.quantities), on datasets built
in memory (issue 39): each estimate against the same statistic computed here from its definition,
each error against a bootstrap over whole realisations done here with the scenes' resamples, and
the choice between the exact and the Monte Carlo value by the scene's method."""

import math

import numpy as np
import pytest
import xarray as xr

from pipeline.analysis.fits import janssen
from pipeline.analysis.scenes import quantities as Q
from pipeline.analysis.scenes.points import PointData, bootstrap_indices
from pipeline.analysis.scenes.result import BOOTSTRAP

NAN = np.nan


def _methods(**scene_method):
    scenes = list(scene_method)
    return {"scene": ("scene", scenes)}, {"scene_method": ("scene", np.array([scene_method[s] for s in scenes],
                                                                             dtype=object))}


def _mc_point(R=40, depths=12, seed=0, w0=1.0, lattice="chain", L=8, methods=None, **extra) -> PointData:
    """A Monte Carlo point: ``R`` realisations of W at depths 0, 10, ... (a Janssen curve with
    W_s = 50 w0, t_s = 30, plus noise), window [60, 110)."""
    rng = np.random.default_rng(seed)
    t = 10.0 * np.arange(depths)
    W = w0 * (janssen(t, 50.0, 30.0)[None, :] + rng.normal(0, 1.0, (R, depths)) * np.sqrt(1 + t / 30))
    coords, var = _methods(**methods) if methods else ({}, {})
    ds = xr.Dataset({"depth": ("depth_index", t), "n_realisations": ((), R),
                     "realisation_weight": (("realisation", "depth_index"), W),
                     "window_start": ((), 60.0), "window_stop": ((), 110.0), "wall_span": ((), 9.0),
                     **var, **extra}, coords=coords)
    return PointData(lattice, L, "absorbing", "uniform", w0, ds)


def test_the_stationary_moments_are_the_window_averages_with_bootstrap_errors():
    """W_s: the mean over realisations and window depths; Delta W^2: the ddof = 1 variance over
    realisations, averaged over the window's depths; both errors the spread of the same statistics
    over the scenes' resamples of whole realisations."""
    p = _mc_point()
    s = Q.stationary(p)
    t, Wr = p.mc()
    win = (t >= 60) & (t < 110)
    Ww = Wr[:, win]
    assert s["W_s"] == pytest.approx(Ww.mean(), rel=1e-14)
    assert s["dW2"] == pytest.approx(np.mean([np.var(Ww[:, k], ddof=1) for k in range(Ww.shape[1])]), rel=1e-12)
    idx = bootstrap_indices(Wr.shape[0], B=BOOTSTRAP)
    bs_W = [Ww[i].mean() for i in idx]
    bs_v = [Ww[i].var(axis=0, ddof=1).mean() for i in idx]
    assert s["W_s_err"] == pytest.approx(np.std(bs_W, ddof=1), rel=1e-9)
    assert s["dW2_err"] == pytest.approx(np.std(bs_v, ddof=1), rel=1e-9)
    assert s["W_s_exact"] is None and s["dW2_exact"] is None and "exact" not in s


def test_the_stationary_moments_compare_with_the_exact_values_at_the_same_depths():
    """The exact W_s of a Monte Carlo point is the exact W(t) averaged over the same window depths
    (an empty start), or the exact stationary value (a start at the stationary mean)."""
    t = 10.0 * np.arange(12)
    exact_W = janssen(t, 50.0, 30.0)
    p = _mc_point(exact_mean_weight=("depth_index", exact_W), exact_saturation_weight=((), 50.0),
                  exact_stationary_weight_variance=((), 2.5))
    s = Q.stationary(p)
    assert s["W_s_exact"] == pytest.approx(exact_W[(t >= 60) & (t < 110)].mean(), rel=1e-14)
    assert s["W_s_exact"] != 50.0 and s["dW2_exact"] == 2.5
    st = _mc_point(exact_mean_weight=("depth_index", exact_W), exact_saturation_weight=((), 50.0),
                   exact_stationary_weight_variance=((), 2.5), initial_layer=((), "stationary_mean"))
    assert Q.stationary(st)["W_s_exact"] == 50.0


@pytest.mark.parametrize("scene", ["table_scaling", "fig4_fluctuations"])
def test_the_exact_stationary_values_serve_where_the_scene_is_exact_or_nothing_was_simulated(scene):
    ex = {"exact_saturation_weight": ((), 50.0), "exact_stationary_weight_variance": ((), 2.5)}
    served = Q.stationary(_mc_point(methods={scene: "exact"}, **ex))
    assert served == {"W_s": 50.0, "W_s_err": 0.0, "dW2": 2.5, "dW2_err": 0.0, "exact": True,
                      "W_s_exact": 50.0, "dW2_exact": 2.5}
    assert "exact" not in Q.stationary(_mc_point(methods={scene: "monte_carlo"}, **ex))
    assert "exact" not in Q.stationary(_mc_point(methods={"fig1_mean_weight": "exact"}, **ex))
    no_mc = _mc_point(**ex)
    no_mc = PointData("chain", 8, "absorbing", "uniform", 1.0, no_mc.ds.drop_vars("realisation_weight"))
    assert Q.stationary(no_mc)["exact"] is True
    # only one of the two exact values: the Monte Carlo estimate
    assert "exact" not in Q.stationary(_mc_point(methods={scene: "exact"},
                                                 exact_saturation_weight=((), 50.0)))


def test_no_stationary_estimate_without_a_window_or_with_one_realisation():
    p = _mc_point()
    assert Q.stationary(PointData("chain", 8, "absorbing", "uniform", 1.0,
                                  p.ds.assign(window_start=((), 500.0), window_stop=((), 600.0)))) == {}
    assert Q.stationary(_mc_point(R=1)) == {}
    assert Q.stationary(_mc_point(R=2)) != {}


def _width_point(R=30, n=6, seed=1, method=None, exact_local=None):
    """Per-realisation window profiles ``m_r,i`` and mean squares, sites (parity 0) 0..n-1, the
    last site of parity 1 absent (NaN position)."""
    rng = np.random.default_rng(seed)
    prof = 5.0 + rng.normal(0, 1.0, (R, 2, n + 1))
    prof[:, :, n] = NAN  # padding site
    msq = (prof[:, :, :n] ** 2).mean(axis=(1, 2)) + rng.uniform(0.5, 1.5, R)
    pos = np.zeros((2, n + 1, 1))
    pos[:, n] = NAN
    pos[1, n - 1] = NAN  # a bead that does not exist on parity 1
    coords, var = _methods(fig4_fluctuations=method) if method else ({}, {})
    extra = {} if exact_local is None else {"exact_local_variance": (("parity", "site"), exact_local)}
    ds = xr.Dataset({"n_realisations": ((), R), "position": (("parity", "site", "axis"), pos),
                     "realisation_profile": (("realisation", "parity", "site"), prof),
                     "realisation_mean_sq": ("realisation", msq), "window_layers": ("parity", [3.0, 2.0]),
                     **var, **extra}, coords=coords)
    return PointData("chain", n, "absorbing", "uniform", 1.0, ds), prof, msq


def test_the_width_is_the_unbiased_mean_square_deviation_from_the_mean_profile():
    """width^2 = <w^2> - mean_i <m_i>^2 + mean_i Var(m_i) / R over the beads that exist (the mean
    profile estimated from the same realisations takes Var / R off each bead: added back); its
    error the spread of that estimate over the scenes' resamples."""
    p, prof, msq = _width_point()
    R = prof.shape[0]
    beads = np.isfinite(p.ds.position.values[..., 0])
    m = prof[:, beads]
    assert m.shape == (R, 11)

    def est(i):
        sub = m[i]
        return msq[i].mean() - (sub.mean(axis=0) ** 2).mean() + sub.var(axis=0, ddof=1).mean() / R

    w = Q.width2(p)
    assert w["width2"] == pytest.approx(est(np.arange(R)), rel=1e-12)
    idx = bootstrap_indices(R, B=BOOTSTRAP)
    assert w["width2_err"] == pytest.approx(np.std([est(i) for i in idx], ddof=1), rel=1e-9)
    assert w["width2_exact"] is None


def test_the_width_unbiased_in_expectation():
    """Realisations whose beads are independent N(mu_i, s^2) with <w^2> exact: the estimate's mean
    over 400 replicas (fixed seeds) is s^2 within 4 of its standard errors; the estimate without
    the Var/R term would sit s^2 / R low (here 10 standard errors)."""
    R, n, s2 = 8, 50, 4.0
    rng = np.random.default_rng(2)
    mu = rng.uniform(0, 10, n)
    vals = []
    for _ in range(400):
        prof = mu + rng.normal(0, np.sqrt(s2), (R, n))
        msq = (prof**2).mean(axis=1)
        ds = xr.Dataset({"n_realisations": ((), R), "position": (("parity", "site", "axis"), np.zeros((1, n, 1))),
                         "realisation_profile": (("realisation", "parity", "site"), prof[:, None, :]),
                         "realisation_mean_sq": ("realisation", msq)})
        vals.append(Q.width2(PointData("chain", n, "absorbing", "uniform", 1.0, ds), B=2)["width2"])
    vals = np.array(vals)
    se = vals.std(ddof=1) / np.sqrt(vals.size)
    assert abs(vals.mean() - s2) < 4 * se
    assert s2 / R > 10 * se  # the test can tell the biased estimate from this one


def test_the_exact_width_pools_the_beads_that_exist_and_serves_an_exact_scene():
    n = 6
    K = np.arange(2 * (n + 1), dtype=float).reshape(2, n + 1) + 1.0
    K[:, n] = NAN
    K[1, n - 1] = NAN  # not a bead: its NaN is not missing data
    p, _, _ = _width_point(exact_local=K)
    beads = np.isfinite(p.ds.position.values[..., 0])
    assert Q.exact_width2(p) == pytest.approx(K[beads].mean(), rel=1e-14)
    assert Q.width2(p)["width2_exact"] == Q.exact_width2(p) and "exact" not in Q.width2(p)
    served, _, _ = _width_point(exact_local=K, method="exact")
    assert Q.width2(served) == {"width2": Q.exact_width2(p), "width2_err": 0.0, "exact": True}
    K2 = K.copy()
    K2[0, 2] = NAN  # a bead without its exact value: no exact width
    assert Q.exact_width2(_width_point(exact_local=K2)[0]) is None
    assert Q.exact_width2(_width_point()[0]) is None


def test_no_width_without_per_realisation_profiles_or_with_one_realisation():
    p, _, _ = _width_point()
    assert Q.width2(PointData("chain", 6, "absorbing", "uniform", 1.0, p.ds.drop_vars("realisation_mean_sq"))) == {}
    assert Q.width2(PointData("chain", 6, "absorbing", "uniform", 1.0, p.ds.drop_vars("realisation_profile"))) == {}
    assert Q.width2(_width_point(R=1)[0]) == {}
    bad = p.ds.copy(deep=True)
    bad["realisation_mean_sq"][3] = NAN
    assert Q.width2(PointData("chain", 6, "absorbing", "uniform", 1.0, bad)) == {}


@pytest.mark.parametrize("w0", [1.0, 1e-3, 1e-60])
def test_the_janssen_fit_of_exact_values_recovers_the_law_in_the_stored_unit(w0):
    """Exact W(t) = w0 W_s (1 - exp(-t / t_s)) through the window's end: W_s (in units of the stored
    weights) and t_s to 1e-6, no statistical error, the fit window the depths before the window's
    end, and a systematic (half the spread over the other windows) that vanishes for an exact law."""
    Q._JANSSEN_CACHE.clear()
    t = 10.0 * np.arange(40)
    ds = xr.Dataset({"depth": ("depth_index", t), "n_realisations": ((), 0),
                     "exact_mean_weight": ("depth_index", w0 * janssen(t, 50.0, 30.0)),
                     "window_stop": ((), 300.0), "wall_span": ((), 9.0)})
    p = PointData("chain", 8, "absorbing", "uniform", w0, ds)
    f = Q.janssen_fit(p)
    assert f["W_s"] == pytest.approx(50.0 * w0, rel=1e-6) and f["t_s"] == pytest.approx(30.0, rel=1e-6)
    assert f.err("W_s") == 0 and f.err("t_s") == 0
    assert f.extra["fit_window"] == (0.0, 290.0)
    assert f.extra["systematic"]["t_s"] < 1e-6 and f.extra["systematic"]["W_s"] < 1e-6 * w0
    assert Q.janssen_fit(p) is f  # cached: the scenes read it several times


def test_the_janssen_fit_of_monte_carlo_has_bootstrap_errors_and_the_exact_prediction():
    """Monte Carlo (R = 40 realisations of a Janssen curve with noise): W_s and t_s within 4 SE of
    the law; the prediction is the same fit to the exact W(t) on the same depths; the systematic is
    half the spread of the fits over the windows t < k L_s^2 of the exact curve."""
    Q._JANSSEN_CACHE.clear()
    t = 10.0 * np.arange(12)
    p = _mc_point(w0=2.0, exact_mean_weight=("depth_index", 2.0 * janssen(t, 50.0, 30.0)))
    f = Q.janssen_fit(p)
    assert abs(f["W_s"] - 100.0) < 4 * f.err("W_s") and abs(f["t_s"] - 30.0) < 4 * f.err("t_s")
    assert 0 < f.err("t_s") < 10
    assert f.extra["exact"]["W_s"] == pytest.approx(100.0, rel=1e-6)
    assert f.extra["exact"]["t_s"] == pytest.approx(30.0, rel=1e-6)
    assert f.extra["systematic_source"] == "exact W(t)"
    assert f.extra["fit_window"] == (0.0, 100.0)  # t < window_stop = 110
    # the systematic: the exact curve's fits, the standard window beside t < L_s^2 = 81 (nine depths)
    from pipeline.analysis.fits import fit_janssen

    ref = janssen(t, 50.0, 30.0)
    alt = [fit_janssen(t[t < 110], ref[t < 110]), fit_janssen(t[t < 81], ref[t < 81])]
    want = 0.5 * (max(a["t_s"] for a in alt) - min(a["t_s"] for a in alt))
    assert f.extra["systematic"]["t_s"] == pytest.approx(want, rel=1e-6, abs=1e-9)


def test_the_mean_curve_follows_the_scenes_method():
    t = np.array([0.0, 10.0, 20.0])
    base = {"depth": ("depth_index", t), "n_realisations": ((), 0),
            "mean_weight": ("depth_index", [1.0, NAN, 3.0]), "mean_weight_se": ("depth_index", [0.1, 0.2, 0.3]),
            "exact_mean_weight": ("depth_index", [1.5, 2.5, 3.5])}
    mc = PointData("chain", 8, "absorbing", "uniform", 1.0, xr.Dataset(base))
    tt, W, se, tag = Q.mean_curve(mc)
    np.testing.assert_array_equal(tt, [0, 20]) and np.testing.assert_array_equal(W, [1, 3])
    np.testing.assert_array_equal(se, [0.1, 0.3])
    assert tag == ""
    coords, var = _methods(fig1_mean_weight="exact")
    ex = PointData("chain", 8, "absorbing", "uniform", 1.0, xr.Dataset({**base, **var}, coords=coords))
    tt, W, se, tag = Q.mean_curve(ex)
    np.testing.assert_array_equal(W, [1.5, 2.5, 3.5])
    assert se is None and tag == " (exact)"


def test_the_continuum_profile_asymptotes():
    """eq. b6 (d = 1: (1/(2 Gamma)) x (1 - x)), eq. b7 (the disk: (1/(4 Gamma)) (1 - r^2)), and for the
    square box and the hypercubes the parabola through their centre row (a = 0 at the walls:
    the sine series vanishes there)."""
    def point(lattice, boundary="absorbing", g=0.25, d=1):
        return PointData(lattice, 8, boundary, "uniform", 1.0,
                         xr.Dataset({"continuum_gamma": ((), g), "dimension": ((), d)}))

    assert Q.profile_asymptote(point("chain")) == {"a": 0.0, "b": 2.0, "c": 2.0}
    assert Q.profile_asymptote(point("chain3", g=1 / 6)) == pytest.approx({"a": 0.0, "b": 3.0, "c": 3.0})
    assert Q.profile_asymptote(point("disk", g=0.125)) == {"a": 2.0, "b": 0.0, "c": 2.0}
    from pipeline.model.lattice import square_box_profile

    box = Q.profile_asymptote(point("box", g=0.25, d=2))
    X = np.linspace(0, 1, 401)
    c2, c1, c0 = np.polyfit(X, square_box_profile(X, 0.5, 0.25), 2)
    assert (box["a"], box["b"], box["c"]) == pytest.approx((c0, c1, -c2), rel=1e-12)
    assert box["curve"](0.3) == pytest.approx(square_box_profile(np.array([0.3]), 0.5, 0.25)[0])
    assert abs(box["a"]) < 0.05 * box["c"] and box["b"] == pytest.approx(box["c"], rel=0.05)
    from pipeline.model.lattice import hypercube_profile

    for lat, d in (("box3", 3), ("box4", 4)):
        for boundary in ("absorbing", "+".join(["absorbing"] * d)):  # walls on every axis, spelled either way
            h = Q.profile_asymptote(point(lat, boundary=boundary, g=0.125, d=d))
            X = np.linspace(0, 1, 201)
            pts = np.full((X.size, d), 0.5)
            pts[:, 0] = X
            c2, c1, c0 = np.polyfit(X, hypercube_profile(pts, 0.125), 2)
            assert (h["a"], h["b"], h["c"]) == pytest.approx((c0, c1, -c2), rel=1e-12, abs=1e-15)
            assert h["curve"](0.0)[0] == pytest.approx(0.0, abs=1e-9) and h["curve"](0.5)[0] > 0
            assert h["b"] == pytest.approx(h["c"], rel=0.05)  # symmetric about the centre
    assert Q.profile_asymptote(point("box", boundary="absorbing+absorbing", g=0.25, d=2))["a"] == box["a"]
    assert Q.profile_asymptote(point("box", boundary="periodic+absorbing", d=2)) is None
    assert Q.profile_asymptote(point("hcp", d=2)) is None


def test_a_family_law_of_exact_values_has_no_statistical_error():
    Ls = np.array([8.0, 16.0, 32.0])
    y = 3.0 * Ls**1.5
    f, w = Q.family_law(Ls, y, [0.0, 0.0, 0.0])
    assert f["p"] == pytest.approx(1.5, rel=1e-12) and f.err("p") == 0
    np.testing.assert_allclose(w, 1e-9 * y)
    g, w = Q.family_law(Ls, y * [1.01, 0.99, 1.0], [0.03 * y[0], 0.03 * y[1], 0.0])
    assert g.err("p") > 0 and np.isnan(w[2])  # a value without an error is left out of the fit
    assert Q.exact_power(Ls, list(y), 0.01 * y) == pytest.approx(1.5, rel=1e-12)
    assert Q.exact_power(Ls, None, 0.01 * y) is None
    assert Q.exact_power(Ls, [1.0, None, 2.0], 0.01 * y) is None
    assert Q.exact_power(Ls, [1.0, math.nan, 2.0], 0.01 * y) is None


def test_the_bootstrap_errors_use_the_resamples_asked_for():
    """``B`` resamples when given (the accuracy loop asks for fewer), the scenes' count otherwise."""
    p = _mc_point()
    t, Wr = p.mc()
    Ww = Wr[:, (t >= 60) & (t < 110)]
    idx = bootstrap_indices(Wr.shape[0], B=37)
    assert Q.stationary(p, B=37)["W_s_err"] == pytest.approx(np.std([Ww[i].mean() for i in idx], ddof=1), rel=1e-9)
    w, prof, msq = _width_point()
    R = prof.shape[0]
    m = prof[:, np.isfinite(w.ds.position.values[..., 0])]
    idx = bootstrap_indices(R, B=37)
    est = [msq[i].mean() - (m[i].mean(0) ** 2).mean() + m[i].var(0, ddof=1).mean() / R for i in idx]
    assert Q.width2(w, B=37)["width2_err"] == pytest.approx(np.std(est, ddof=1), rel=1e-9)


def test_the_width_reads_two_realisations_and_only_parities_with_window_layers():
    assert Q.width2(_width_point(R=2)[0])["width2"] > 0
    p, prof, msq = _width_point()
    one = PointData("chain", 6, "absorbing", "uniform", 1.0, p.ds.assign(window_layers=("parity", [3.0, 0.0])))
    m = prof[:, 0, :6]  # parity 1 had no window layer: its sites are not in the width
    R = prof.shape[0]
    want = msq.mean() - (m.mean(0) ** 2).mean() + m.var(0, ddof=1).mean() / R
    assert Q.width2(one)["width2"] == pytest.approx(want, rel=1e-12)


def _janssen_point(w0, seed, exact=True, method=None, wall_span=10.0, stop=110.0):
    t = 10.0 * np.arange(12)
    p = _mc_point(w0=w0, seed=seed, methods=method,
                  **({"exact_mean_weight": ("depth_index", w0 * janssen(t, 50.0, 30.0))} if exact else {}))
    ds = p.ds.assign(wall_span=((), wall_span))
    ds = ds.assign(window_stop=((), stop)) if stop is not None else ds.drop_vars("window_stop")
    return PointData("chain", 8, "absorbing", "uniform", w0, ds)


def test_the_janssen_fit_is_in_the_stored_unit_and_its_own_for_each_point():
    """The same realisations stored in units twice as large: W_s and its error twice, t_s and its
    error the same; two points that differ only in their realisations get their own fits (the cache
    knows them apart); the same point twice gives the same numbers (fixed resampling seed)."""
    Q._JANSSEN_CACHE.clear()
    one, two = Q.janssen_fit(_janssen_point(1.0, 4)), Q.janssen_fit(_janssen_point(2.0, 4))
    assert two["W_s"] == pytest.approx(2 * one["W_s"], rel=1e-9)
    assert two.err("W_s") == pytest.approx(2 * one.err("W_s"), rel=1e-9)
    assert two["t_s"] == pytest.approx(one["t_s"], rel=1e-9) and two.err("t_s") == pytest.approx(one.err("t_s"), rel=1e-9)
    other = Q.janssen_fit(_janssen_point(1.0, 5))
    assert other["W_s"] != one["W_s"]
    Q._JANSSEN_CACHE.clear()
    again = Q.janssen_fit(_janssen_point(1.0, 4))
    assert again is not one and again.errors == one.errors and again.params == one.params
    ex = Q.janssen_fit(_janssen_point(1.0, 4), B=20)  # a different resample count is another fit
    assert ex.err("t_s") != one.err("t_s")


def test_the_janssen_fit_serves_the_exact_curve_where_the_scene_is_exact():
    Q._JANSSEN_CACHE.clear()
    f = Q.janssen_fit(_janssen_point(1.0, 4, method={"fig3_transient": "exact"}))
    assert f.err("t_s") == 0 and f["t_s"] == pytest.approx(30.0, rel=1e-6) and "exact" not in f.extra
    g = Q.janssen_fit(_janssen_point(1.0, 4, method={"fig3_transient": "exact"}), scene="fig1_mean_weight")
    assert g.err("t_s") > 0  # another scene, Monte Carlo: the realisations


def test_the_janssen_systematic_is_half_the_spread_over_the_windows():
    """Without an exact curve, the systematic is half the spread of the fits to the data's mean
    W(t) over the windows t < k L_s^2 (k = 1, 2, 4) that hold at least four depths and fewer than
    the standard window, beside the standard fit; here L_s = 10: the window t < 100 (10 depths)
    counts, t < 200 and t < 400 are the standard window (t < 110, 11 depths) and do not."""
    from pipeline.analysis.fits import fit_janssen

    Q._JANSSEN_CACHE.clear()
    p = _janssen_point(1.0, 6, exact=False)
    f = Q.janssen_fit(p)
    t, Wr = p.mc()
    mean = Wr.mean(axis=0)
    alt = [f, fit_janssen(t[t < 100], mean[t < 100])]
    for q in ("W_s", "t_s"):
        want = 0.5 * (max(a[q] for a in alt) - min(a[q] for a in alt))
        assert f.extra["systematic"][q] == pytest.approx(want, rel=1e-6), q
    assert f.extra["systematic_source"] == "the data's mean W(t)"
    assert f.extra["systematic"]["t_s"] > 0
    # four depths are enough for a window, three are not: L_s = 6 (windows t < 36: 0 ... 30, four
    # depths; t < 72: eight), L_s = 5 (t < 25: three, left out; t < 50: five; t < 100: ten)
    for span, windows in ((6.0, (36, 72)), (5.0, (50, 100))):
        Q._JANSSEN_CACHE.clear()
        g = Q.janssen_fit(_janssen_point(1.0, 6, exact=False, wall_span=span))
        alt = [g] + [fit_janssen(t[t < w], mean[t < w]) for w in windows]
        assert g.extra["systematic"]["t_s"] == pytest.approx(
            0.5 * (max(a["t_s"] for a in alt) - min(a["t_s"] for a in alt)), rel=1e-6), span


def test_without_a_window_the_janssen_fit_reads_every_depth():
    Q._JANSSEN_CACHE.clear()
    f = Q.janssen_fit(_janssen_point(1.0, 4, stop=None))
    assert f.extra["fit_window"] == (0.0, 110.0)


def test_the_janssen_law():
    from pipeline.analysis.fits import Fit

    f = Fit({"W_s": 4.0, "t_s": 2.0}, {})
    np.testing.assert_allclose(Q.janssen_law(np.array([0.0, 2.0, 1e9]), f), [0.0, 4.0 * (1 - math.exp(-1)), 4.0])


def test_the_scale_is_named_as_the_lattice_defines_it():
    assert "R_eff = sqrt(n / pi) + 1/2" in Q.scale_words("disk")
    for lat in ("chain", "box", "box3"):
        assert Q.scale_words(lat).startswith("L_s = L_w") and "R_eff" not in Q.scale_words(lat)


def test_a_family_law_weights_exact_values_alike_and_keeps_small_errors():
    """Exact values that are not a power law: the slope is the equally weighted line in log-log;
    Monte Carlo errors below 1 (weights in units of w0^2 can be tiny) are kept."""
    Ls = np.array([8.0, 16.0, 32.0, 64.0])
    y = Ls**2 * (1 + 3 / Ls)
    f, _ = Q.family_law(Ls, y, np.zeros(4))
    assert f["p"] == pytest.approx(np.polyfit(np.log(Ls), np.log(y), 1)[0], rel=1e-7)
    small = 1e-3 * y / y.max()
    g, w = Q.family_law(Ls, small, 0.01 * small)
    assert np.all(np.isfinite(w)) and g["p"] == pytest.approx(f["p"], rel=1e-7)


def _width_family():
    """Three sizes, each with its per-realisation profiles and an exact width."""
    fam = []
    for k, n in enumerate((4, 6, 8)):
        base, _, _ = _width_point(n=n, seed=k)
        K = np.full((2, n + 1), 0.5 + 0.1 * n)
        fam.append(PointData("chain", n, "absorbing", "uniform", 1.0,
                             base.ds.assign(exact_local_variance=(("parity", "site"), K), wall_span=((), n + 1.0))))
    return fam


def test_the_width_rows_per_size_and_their_exponent():
    """Per size: width^2 / L_s^4 with its error and the exact value in the same unit, labelled by
    size and family; then zeta_width = half the slope of width^2 against L_s, its prediction the
    same fit to the exact widths, asymptote 2."""
    from pipeline.analysis.scenes.points import family_of
    from pipeline.analysis.scenes.result import SceneResult

    fam = _width_family()
    Ls = np.array([p.scale_length for p in fam])
    r = SceneResult("t", "t")
    Q.width_rows(r, fam, Ls)
    per_size, (exp,) = r.rows[:-1], r.rows[-1:]
    assert [row.L for row in per_size] == [4, 6, 8]
    ws = [Q.width2(p) for p in fam]
    for row, p, w in zip(per_size, fam, ws):
        s4 = p.scale_length**4
        assert f"L = {p.L}" in row.quantity and row.key == "width2" and row.family == family_of(fam[0])
        assert row.value == pytest.approx(w["width2"] / s4, rel=1e-12)
        assert row.error == pytest.approx(w["width2_err"] / s4, rel=1e-12)
        assert row.prediction == pytest.approx(Q.exact_width2(p) / s4, rel=1e-12)
    zw, wgt = Q.family_law(Ls, [w["width2"] for w in ws], [w["width2_err"] for w in ws])
    assert exp.key == "width_zeta" and exp.asymptotic == 2.0 and exp.family == family_of(fam[0]) and exp.L is None
    assert exp.value == pytest.approx(zw["p"] / 2, rel=1e-12) and exp.error == pytest.approx(zw.err("p") / 2, rel=1e-12)
    pex = Q.exact_power(Ls, [Q.exact_width2(p) for p in fam], wgt)
    assert exp.prediction == pytest.approx(pex / 2, rel=1e-12)
    assert "zeta_width" in exp.quantity and "L-independent shape" in exp.note


def test_a_size_without_its_exact_width_has_no_prediction():
    from pipeline.analysis.scenes.result import SceneResult

    fam = _width_family()
    fam[1] = PointData("chain", fam[1].L, "absorbing", "uniform", 1.0, fam[1].ds.drop_vars("exact_local_variance"))
    r = SceneResult("t", "t")
    Q.width_rows(r, fam, np.array([p.scale_length for p in fam]))
    assert [row.prediction is None for row in r.rows] == [False, True, False, True]  # and so no exact exponent


def test_exact_widths_have_no_per_size_rows_and_no_prediction():
    """A family served exactly: only the exponent, without statistical error, and no prediction
    (it is the exact value itself); a family with a size that has no width: no rows at all."""
    from pipeline.analysis.scenes.result import SceneResult

    fam = _width_family()
    coords, var = _methods(fig4_fluctuations="exact")
    exact = [PointData(p.lattice, p.L, p.boundary, p.q_dist, p.w0, p.ds.assign_coords(**{"scene": coords["scene"]}).assign(**var))
             for p in fam]
    Ls = np.array([p.scale_length for p in exact])
    r = SceneResult("t", "t")
    Q.width_rows(r, exact, Ls)
    (row,) = r.rows
    assert row.key == "width_zeta" and row.error == 0 and row.prediction is None
    r = SceneResult("t", "t")
    gone = PointData("chain", 8, "absorbing", "uniform", 1.0, fam[2].ds.drop_vars("realisation_profile"))
    Q.width_rows(r, fam[:2] + [gone], Ls)
    assert r.rows == []


def test_each_absorbing_point_has_its_stationary_estimates(monkeypatch):
    """``point_estimates``: per absorbing point W_s, Delta W^2 (a variance) and width^2, each with
    its error, the exact value at the same protocol, its method and size; a point served exactly
    says so; periodic points have none; no absorbing point: the result says what is missing."""
    import sys

    P = sys.modules["pipeline.analysis.scenes.points"]  # the module (the package exports a function of its name)

    t = 10.0 * np.arange(12)
    mc = _mc_point(exact_mean_weight=("depth_index", janssen(t, 50.0, 30.0)), exact_saturation_weight=((), 50.0),
                   exact_stationary_weight_variance=((), 2.5))
    K = np.full((2, 7), 0.9)
    K[:, 6] = NAN
    K[1, 5] = NAN
    w, _, _ = _width_point(R=40, exact_local=K)
    mc = PointData("chain", 8, "absorbing", "uniform", 1.0, xr.merge([mc.ds, w.ds.drop_vars("n_realisations")]))
    served = _mc_point(methods={"table_scaling": "exact"}, exact_saturation_weight=((), 50.0),
                       exact_stationary_weight_variance=((), 2.5))
    served = PointData("chain", 12, "absorbing", "uniform", 1.0,
                       served.ds.assign(position=(("parity", "site", "axis"), np.zeros((1, 12, 1)))))
    periodic = PointData("chain", 16, "periodic", "uniform", 1.0, mc.ds)
    monkeypatch.setattr(P, "points", lambda ds, boundary=None: [periodic, mc, served])  # a periodic point is passed over
    r = Q.point_estimates(None)
    assert r.missing is None
    by = {(row.key, row.L): row for row in r.rows}
    assert set(by) == {("W_s", 8), ("dW2", 8), ("width2", 8), ("W_s", 12), ("dW2", 12)}
    s = Q.stationary(mc)
    assert by[("W_s", 8)].value == s["W_s"] and by[("W_s", 8)].error == s["W_s_err"]
    assert by[("W_s", 8)].prediction == s["W_s_exact"] and by[("W_s", 8)].method == "monte_carlo"
    assert by[("dW2", 8)].variance and by[("dW2", 8)].prediction == 2.5 and not by[("W_s", 8)].variance
    assert by[("width2", 8)].value == Q.width2(mc)["width2"] and by[("width2", 8)].variance
    assert by[("W_s", 12)].method == "exact" and by[("W_s", 12)].error == 0 and by[("dW2", 12)].value == 2.5
    assert "exact" in by[("W_s", 12)].note and "bootstrap" in by[("W_s", 8)].note
    assert all(row.family[0] == "chain" for row in r.rows) and all(f"L = {row.L}" in row.quantity for row in r.rows)
    d = by[("dW2", 8)]
    assert d.error == s["dW2_err"] and d.method == "monte_carlo" and "bootstrap" in d.note
    wd = by[("width2", 8)]
    assert wd.error == Q.width2(mc)["width2_err"] and wd.method == "monte_carlo"
    assert wd.prediction == pytest.approx(0.9)  # the exact tr K / n beside the Monte Carlo width
    assert "unbiased" in wd.note and wd.L == 8
    assert by[("dW2", 12)].method == "exact" and by[("dW2", 12)].error == 0 and "exact" in by[("dW2", 12)].note
    assert r.name == Q.STATIONARY and r.title
    # a profile-only point (no depth recorded): its exact values where it has both, else nothing
    K = np.full((2, 7), 0.7)
    K[:, 6] = NAN
    K[1, 5] = NAN
    w_ex, _, _ = _width_point(exact_local=K, method="exact")
    prof = PointData("chain", 20, "absorbing", "uniform", 1.0, w_ex.ds.assign(
        exact_saturation_weight=((), 7.0), exact_stationary_weight_variance=((), 0.5)))
    half = PointData("chain", 24, "absorbing", "uniform", 1.0, w_ex.ds.assign(exact_saturation_weight=((), 7.0)))
    calls = []

    def fake(ds, boundary="absorbing"):
        calls.append((ds, boundary))
        return [prof, half]

    monkeypatch.setattr(P, "points", fake)
    r = Q.point_estimates("the dataset")
    assert calls == [("the dataset", None)]  # every boundary: the periodic ones are skipped here
    by = {(row.key, row.L): row for row in r.rows}
    assert set(by) == {("W_s", 20), ("dW2", 20), ("width2", 20), ("width2", 24)}
    assert (by[("W_s", 20)].value, by[("W_s", 20)].error, by[("W_s", 20)].method) == (7.0, 0.0, "exact")
    assert (by[("dW2", 20)].value, by[("dW2", 20)].error) == (0.5, 0.0) and "exact" in by[("dW2", 20)].note
    assert by[("width2", 20)].method == "exact" and by[("width2", 20)].note == "exact tr K / n"
    assert by[("width2", 20)].value == pytest.approx(0.7) and by[("width2", 20)].error == 0
    monkeypatch.setattr(P, "points", lambda ds, boundary=None: [periodic])
    assert "no absorbing point" in Q.point_estimates(None).missing


def test_the_points_with_a_mean_curve(monkeypatch):
    import sys

    from pipeline.analysis.scenes.result import SceneResult

    P = sys.modules["pipeline.analysis.scenes.points"]
    t = np.array([0.0, 10.0])
    mk = lambda **v: PointData("chain", 8, "absorbing", "uniform", 1.0, xr.Dataset({"depth": ("depth_index", t), **v}))  # noqa: E731
    mc, ex, none = mk(mean_weight=("depth_index", t)), mk(exact_mean_weight=("depth_index", t)), mk()
    monkeypatch.setattr(P, "points", lambda ds, boundary=None: [mc, ex, none])
    r = SceneResult("t", "t")
    assert Q.mean_curve_points("ds", r) == [mc, ex] and r.missing is None
    monkeypatch.setattr(P, "points", lambda ds, boundary=None: [none])
    assert Q.mean_curve_points("ds", r) is None
    assert "no absorbing point with W(t)" in r.missing and "Monte Carlo or exact" in r.missing
