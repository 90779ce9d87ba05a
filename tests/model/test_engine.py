"""Physics and bookkeeping of the Monte Carlo engine (issue: simulation engine)."""

import numpy as np
import pytest
from scipy import stats

from pipeline.model import (Histogram, NonFiniteWeight, Observables, QDist, make_lattice,
                            simulate, stream_key)
from pipeline.model import exact
from pipeline.model.records import WEIGHT_RANGE, check_weights, weight_scale
from tests.conftest import PERIODIC_LATTICES, build, lattice_cases


# ---------------------------------------------------------------- plain deterministic recursions
def _axis_dests(j, parity, L, periodic, half_step=True):
    deltas = ((0, 1) if parity == 0 else (-1, 0)) if half_step else (-1, 0, 1)
    out = []
    for dj in deltas:
        i = j + dj
        if periodic:
            out.append(i % L)
        elif 0 <= i < L:
            out.append(i)
        else:
            out.append(None)
    return out


def fixed_recursion(name, L, boundary, depth, w0):
    """The fixed (q = 1/N) model written out bead by bead, independent of the lattice tables."""
    periodic = boundary == "periodic"
    if name in ("chain", "chain3"):
        N = 2 if name == "chain" else 3
        w = np.full(L, float(w0))
        for t in range(depth):
            new = np.full(L, float(w0))
            for j in range(L):
                for i in _axis_dests(j, t % 2, L, periodic, half_step=(name == "chain")):
                    if i is not None:
                        new[i] += w[j] / N
            w = new
        return w
    if name == "box":
        w = np.full((L, L), float(w0))
        for t in range(depth):
            new = np.full((L, L), float(w0))
            for a in range(L):
                for b in range(L):
                    for i in _axis_dests(a, t % 2, L, periodic):
                        for k in _axis_dests(b, t % 2, L, periodic):
                            if i is not None and k is not None:
                                new[i, k] += w[a, b] / 4
            w = new
        return w.ravel()
    if name == "disk":  # by geometry: neighbours are the points (+-1/2, +-1/2) below, inside R
        R = L
        layers = []
        for shift in (0.0, 0.5):
            g = np.arange(-R - 1, R + 1) + shift
            X, Y = np.meshgrid(g, g, indexing="ij")
            inside = X**2 + Y**2 < R**2
            layers.append(np.stack([X[inside], Y[inside]], axis=1))
        w = np.full(len(layers[0]), float(w0))
        for t in range(depth):
            src, dst = layers[t % 2], layers[(t + 1) % 2]
            new = np.full(len(dst), float(w0))
            for j, pj in enumerate(src):
                for i, pi in enumerate(dst):
                    if np.allclose(np.abs(pi - pj), 0.5):
                        new[i] += w[j] / 4
            w = new
        return w
    if name == "hcp":  # by geometry: the three beads of the next layer at distance 1/sqrt(3)
        a, b = (x.ravel() for x in np.meshgrid(np.arange(L), np.arange(L), indexing="ij"))
        w = np.full(L * L, float(w0))
        for t in range(depth):
            shift = 1 / 3 if t % 2 == 0 else -1 / 3  # odd layers sit (1/3, 1/3) beyond even ones
            dx = a[None, :] - a[:, None] + shift  # [source, destination], oblique units
            dy = b[None, :] - b[:, None] + shift
            if periodic:
                dx, dy = (dx + L / 2) % L - L / 2, (dy + L / 2) % L - L / 2
            near = np.isclose(dx**2 + dx * dy + dy**2, 1 / 3)  # |dx a1 + dy a2|^2, a1 . a2 = 1/2
            assert np.all(near.sum(axis=1) <= 3)
            w = w0 + (w[:, None] * near / 3).sum(axis=0)
        return w
    raise ValueError(name)


@pytest.mark.parametrize("name,L,boundary", lattice_cases())
def test_fixed_equals_plain_recursion(name, L, boundary):
    depth = 41
    lat = build(name, L, boundary)
    st = simulate(lat, QDist("fixed"), 1.5, Observables(profile_depths=(depth,)), range(1))
    m = lat.n_active[depth % lat.n_parity]
    got = st.profile_w.total()[0, :m]
    want = fixed_recursion(name, L, boundary, depth, 1.5)
    np.testing.assert_allclose(got, want, rtol=1e-12)


@pytest.mark.parametrize("name,L", [("chain", 12), ("chain3", 12)])
def test_fixed_stationary_profile_is_exact_parabola(name, L):
    """The fixed model's stationary profile is the walk's exit time: W(x) = w0 x (span - x)/(2 Gamma)."""
    lat = make_lattice(name, L, "absorbing")
    depth = 40 * L * L
    st = simulate(lat, QDist("fixed"), 1.0, Observables(profile_depths=(depth, depth + 1)), range(1))
    tot = st.profile_w.total()
    for k, t in enumerate((depth, depth + 1)):
        p = t % lat.n_parity
        x = lat.positions[p, : lat.n_active[p]]
        np.testing.assert_allclose(tot[k, : lat.n_active[p]], lat.predicted_profile(x, 1.0), rtol=1e-10)


# ---------------------------------------------------------------- conservation
@pytest.mark.parametrize("name,L,boundary", lattice_cases([("chain", 8), ("chain", 9), ("chain3", 8), ("chain3", 9),
                                                           ("box", 4), ("box", 5), ("disk", 3)]))
def test_conservation_to_rounding_at_depth_1e5(name, L, boundary):
    """Odd sizes included: an odd chain has an unchained bead that takes the generic N = 2 path."""
    lat = build(name, L, boundary)
    depths = (10, 1000, 100_000)
    st = simulate(lat, QDist("uniform"), 1.0, Observables(depths=depths), range(32), seed=3)
    assert np.max(np.abs(st.residual)) < 1e-12
    if boundary == "absorbing":
        assert np.all(st.absorbed[:, -1] > 0)
    else:
        assert np.all(st.absorbed == 0)
        # periodic: sum_i w_i(t) = L^d (t + 1) w0 exactly up to rounding
        np.testing.assert_allclose(st.mean_weight, np.broadcast_to(np.array(depths) + 1.0, st.mean_weight.shape), rtol=1e-12)


@pytest.mark.parametrize("q", [QDist("dirichlet", 1e-3), QDist("dirichlet", 1e3), QDist("singular")])
def test_extreme_distributions_stay_finite_and_conserve(q):
    lat = make_lattice("chain", 16, "absorbing")
    st = simulate(lat, q, 1.0, Observables(depths=(100, 2000)), range(32), seed=5)
    assert np.all(np.isfinite(st.mean_weight))
    assert np.max(np.abs(st.residual)) < 1e-12


def test_weightless_model_with_zero_top_layer_stays_zero():
    lat = make_lattice("chain", 16, "periodic")
    st = simulate(lat, QDist("uniform"), 0.0, Observables(depths=(50,)), range(3),
                  initial_weights=np.zeros((3, 16)))
    assert np.all(st.mean_weight == 0)


# ---------------------------------------------------------------- statistics of the fractions
@pytest.mark.parametrize("name,L,boundary", [("chain", 6, "periodic"), ("chain", 7, "periodic"),
                                             ("chain", 7, "absorbing"), ("chain3", 6, "periodic"),
                                             ("box", 4, "periodic")])
@pytest.mark.parametrize("q", [QDist("uniform"), QDist("dirichlet", 0.5), QDist("dirichlet", 3.0), QDist("singular"),
                               QDist("fixed"), QDist("weak", 0.4), QDist("two_valued", 0.8)], ids=lambda q: q.label)
def test_one_layer_variance_matches_second_moments(name, L, boundary, q):
    """w0 = 0, top layer 1: w_i(1) is a sum of N independent fractions, Var = N (E[q^2] - 1/N^2)
    (absorbing: a bead at the wall receives from fewer beads; its law is then the exact sum of
    the shares it gets, checked through the mean only).

    Each site is tested on its own over R = 50 000 independent realisations, so the variance is
    known to ~0.6 % (a Dirichlet alpha off by 10 % moves it by 5-8 %); tolerance 4.5 standard
    errors per site (Bonferroni over <= 16 sites)."""
    lat = make_lattice(name, L, boundary)
    R = 50_000
    st = simulate(lat, q, 0.0, Observables(depths=(1,)), range(R), seed=11,
                  initial_weights=np.ones((R, lat.n_sites)), keep_final=True)
    N = lat.N
    eq2, _ = q.second_moments(N)
    var_true = N * (eq2 - 1 / N**2)
    inner = range(lat.n_sites) if boundary == "periodic" else range(1, lat.n_sites - 1)
    for i in inner:
        x = st.final_weights[:, i].astype(float)
        assert abs(x.mean() - 1) < 4.5 * max(np.sqrt(var_true / R), 1e-15), i
        if var_true == 0:
            assert np.allclose(x, 1.0, rtol=1e-14)
            continue
        v = x.var(ddof=1)
        m4 = np.mean((x - x.mean()) ** 4)
        se = np.sqrt(max(m4 - v**2, 1e-30) / R)
        assert abs(v - var_true) < 4.5 * se, (i, v, var_true, se)


@pytest.mark.parametrize("name,L,boundary", [("chain", 12, "periodic"), ("chain", 12, "absorbing"),
                                             ("box", 4, "periodic"), ("box", 4, "absorbing"),
                                             ("disk", 3, "absorbing")])
def test_uniform_mean_profile_equals_fixed(name, L, boundary):
    """E[q] = 1/N, and q(t) is independent of w(t): the mean is the fixed model's, exactly.

    Per-site z-score below 4 at every site (fixed seed, 2048 realisations)."""
    lat = make_lattice(name, L, boundary)
    depth = 3 * L * L + 1
    R = 2048
    st = simulate(lat, QDist("uniform"), 1.0, Observables(profile_depths=(depth,)), range(R), seed=7)
    m = lat.n_active[depth % lat.n_parity]
    mean = st.profile_w.total()[0, :m] / R
    var = st.profile_w2.total()[0, :m] / R - mean**2
    se = np.sqrt(var * R / (R - 1) / R)
    exact = fixed_recursion(name, L, boundary, depth, 1.0)
    z = (mean - exact) / se
    assert np.max(np.abs(z)) < 4, z


@pytest.mark.parametrize("name,L", PERIODIC_LATTICES)
@pytest.mark.parametrize("q", [QDist("dirichlet", 0.5), QDist("dirichlet", 1.0), QDist("dirichlet", 3.0), QDist("uniform")])
def test_gamma_law_is_invariant(name, L, q):
    """Beta-gamma algebra: periodic, w0 = 0, top layer i.i.d. Gamma(N alpha) (mean 1) stays
    i.i.d. Gamma(N alpha) at every depth.  KS after 200 layers passes (p > 0.01) and a wrong
    shape fails (p < 0.01)."""
    lat = make_lattice(name, L * 4 if name != "box" else L * 2, "periodic")
    N = lat.N
    shape = q.stationary_gamma_shape(N)
    R = 64
    rng = np.random.default_rng(99)
    top = rng.gamma(shape, 1.0 / shape, size=(R, lat.n_sites))
    st = simulate(lat, q, 0.0, Observables(depths=(200,)), range(R), seed=13,
                  initial_weights=top, keep_final=True)
    w = st.final_weights.ravel()
    assert stats.kstest(w, stats.gamma(shape, scale=1 / shape).cdf).pvalue > 0.01
    wrong = 1.25 * shape
    assert stats.kstest(w, stats.gamma(wrong, scale=1 / wrong).cdf).pvalue < 0.01


# ---------------------------------------------------------------- streams and merging
def _obs():
    return Observables(depths=(0, 5, 50, 99), profile_depths=(7, 60), window=(40, 100),
                       histogram=Histogram(0.0, 4.0, 20, 1.0 / 400, False))


def test_merged_statistics_are_bit_identical_across_groupings():
    lat = make_lattice("chain", 20, "absorbing")
    q = QDist("uniform")
    key = stream_key("test")
    whole = simulate(lat, q, 1.0, _obs(), range(100), seed=42, key=key)
    parts = [simulate(lat, q, 1.0, _obs(), range(10 * k, 10 * k + 10), seed=42, key=key) for k in range(10)]
    # merge in a scrambled order: the result must not depend on it
    order = [3, 0, 7, 1, 9, 2, 8, 4, 6, 5]
    merged = parts[order[0]]
    for k in order[1:]:
        merged = merged.merge(parts[k])
    for a, b in [(whole.mean_weight, merged.mean_weight), (whole.absorbed, merged.absorbed),
                 (whole.profile_w.total(), merged.profile_w.total()),
                 (whole.profile_w2.total(), merged.profile_w2.total()),
                 (whole.window_w.total(), merged.window_w.total()),
                 (whole.window_w2.total(), merged.window_w2.total()),
                 (whole.histogram, merged.histogram)]:
        assert np.array_equal(a, b)
    assert np.array_equal(merged.realisations, np.arange(100))


def test_streams_depend_on_seed_and_key_only():
    lat = make_lattice("chain", 20, "periodic")
    q = QDist("uniform")
    o = Observables(profile_depths=(30,))
    a = simulate(lat, q, 1.0, o, [5], seed=1, key=(1, 2))
    b = simulate(lat, q, 1.0, o, range(40), seed=1, key=(1, 2))
    c = simulate(lat, q, 1.0, o, [5], seed=2, key=(1, 2))
    d = simulate(lat, q, 1.0, o, [5], seed=1, key=(1, 3))
    # realisation 5 alone equals realisation 5 inside a block of 40: its final layer, bit for bit
    a = simulate(lat, q, 1.0, o, [5], seed=1, key=(1, 2), keep_final=True)
    b = simulate(lat, q, 1.0, o, range(40), seed=1, key=(1, 2), keep_final=True)
    assert np.array_equal(a.final_weights[0], b.final_weights[5])
    assert not np.array_equal(b.final_weights[5], b.final_weights[6])  # and realisations differ
    assert not np.array_equal(a.profile_w.total(), c.profile_w.total())
    assert not np.array_equal(a.profile_w.total(), d.profile_w.total())


@pytest.mark.parametrize("name,L", [("chain", 20), ("chain3", 12), ("box", 5)])
@pytest.mark.parametrize("q", [QDist("uniform"), QDist("dirichlet", 0.5), QDist("two_valued", 0.8)], ids=lambda q: q.label)
def test_a_realisation_is_the_same_alone_and_in_any_block(name, L, q):
    """Realisation r's final layer, bit for bit, alone and as lane r - 32 k of a block of others
    (Dirichlet draws its fractions in chunks: a block never reads another block's)."""
    lat = make_lattice(name, L, "absorbing")
    o = Observables(depths=(3 * L * L,))
    many = simulate(lat, q, 1.0, o, range(70), seed=4, keep_final=True)
    for r in (5, 37, 69):
        alone = simulate(lat, q, 1.0, o, [r], seed=4, keep_final=True)
        assert np.array_equal(alone.final_weights[0], many.final_weights[r]), r
    assert not np.array_equal(many.final_weights[37], many.final_weights[38])


def test_overlapping_merge_is_refused():
    lat = make_lattice("chain", 10, "periodic")
    a = simulate(lat, QDist("uniform"), 1.0, _obs(), range(0, 10))
    b = simulate(lat, QDist("uniform"), 1.0, _obs(), range(5, 15))
    with pytest.raises(ValueError, match="share realisations"):
        a.merge(b)


# ---------------------------------------------------------------- precision
def test_float32_agrees_with_float64_within_rounding():
    lat = make_lattice("chain", 50, "absorbing")
    depths = (10, 100, 1000, 3000)
    o = Observables(depths=depths)
    a = simulate(lat, QDist("uniform"), 1.0, o, range(32), seed=4, dtype=np.float64)
    b = simulate(lat, QDist("uniform"), 1.0, o, range(32), seed=4, dtype=np.float32)
    rel = np.abs(b.mean_weight - a.mean_weight) / a.mean_weight
    eps32 = 2.0**-24
    # worst case: one relative rounding per layer accumulates linearly
    assert np.all(rel <= np.array(depths) * eps32)
    assert np.any(rel > 0)  # the float32 run really is float32
    assert np.max(np.abs(b.residual)) < 1e-5


def test_float32_refused_where_weights_outgrow_its_mantissa():
    lat = make_lattice("chain", 50, "periodic")
    with pytest.raises(ValueError, match="^precision: float32 is unsafe"):
        check_weights(lat, 1.0, 2**25, "float32")
    check_weights(lat, 1.0, 2**24 - 2, "float32")
    check_weights(lat, 1.0, 2**25, "float64")
    check_weights(make_lattice("chain", 50, "absorbing"), 1.0, 2**25, "float32")  # saturates at ~L^2
    with pytest.raises(ValueError, match="float32 is unsafe"):
        simulate(lat, QDist("uniform"), 1.0, Observables(depths=(2**25,)), range(1), dtype=np.float32)


@pytest.mark.parametrize("precision", ["float64", "float32"])
def test_grain_weights_outside_the_safe_range_are_refused_naming_w0(precision):
    """Weights whose squares would overflow, or that would be subnormal, are refused before a run
    (w0 = 1e307 used to run into inf variances, 1e-310 into variances of 0)."""
    lo, hi = WEIGHT_RANGE[precision]
    absorbing, periodic = make_lattice("chain", 50, "absorbing"), make_lattice("chain", 50, "periodic")
    scale = weight_scale(absorbing, 10**9)  # the stationary mean's maximum, in units of w0
    assert scale == pytest.approx(exact.stationary(absorbing, QDist("uniform"), 1.0)[0].mean.max(), rel=0.01)
    for w0 in (lo, 1.0, 0.99 * hi / scale):
        check_weights(absorbing, w0, 10**9, precision)
    for w0 in (0.5 * lo, 1.01 * hi / scale, 1e307):
        with pytest.raises(ValueError, match=r"^w0: .* outside \["):
            check_weights(absorbing, w0, 10**9, precision)
    with pytest.raises(ValueError, match="^w0: "):  # periodic weights grow like w0 (t + 1)
        check_weights(periodic, hi / 1e3, 10**4, precision)
    check_weights(periodic, hi / 1e5, 10**4, precision)
    with pytest.raises(ValueError, match="^w0: "):
        simulate(periodic, QDist("uniform"), 0.5 * lo, Observables(depths=(10,)), range(1),
                 dtype=np.dtype(precision))


def test_non_finite_weights_stop_the_run_and_name_the_depth():
    lat = make_lattice("chain", 10, "periodic")
    with pytest.raises(NonFiniteWeight, match=r"depth \d+ in realisation\(s\) \[0, 1, 2\]"):
        simulate(lat, QDist("uniform"), 1.0, Observables(depths=tuple(range(0, 100, 10))), range(3),
                 initial_weights=np.full((3, lat.n_sites), 1.7e308))


def test_bad_arguments_are_refused():
    lat = make_lattice("chain", 10, "periodic")
    o = Observables(depths=(3,))
    with pytest.raises(ValueError, match="w0"):
        simulate(lat, QDist("uniform"), -1.0, o, range(3))
    with pytest.raises(ValueError, match="realisations"):
        simulate(lat, QDist("uniform"), 1.0, o, [3, 1])
    with pytest.raises(ValueError, match="initial_weights"):
        simulate(lat, QDist("uniform"), 1.0, o, range(2), initial_weights=np.ones((2, 3)))
    with pytest.raises(ValueError, match="alpha"):
        QDist("dirichlet", 0.0)
    with pytest.raises(ValueError, match="window"):
        Observables(window=(5, 5))


# ---------------------------------------------------------------- a new lattice is one definition
def _ring5(L, boundary):
    """A d = 1 lattice with N = 5 (offsets -2..2), defined here, outside the package."""
    from pipeline.model.lattice import _finish

    j = np.arange(L)
    cols = []
    for dj in (-2, -1, 0, 1, 2):
        t = j + dj
        cols.append(t % L if boundary == "periodic" else np.where((t < 0) | (t >= L), -1, t))
    return _finish("ring5", 1, 5, L, (boundary,), np.stack(cols, axis=1)[None], np.array([L]),
                   (j + 1.0)[None, :, None], gamma=1.0, wall_span=L + 1.0)


@pytest.mark.parametrize("q", [QDist("uniform"), QDist("dirichlet", 2.0), QDist("singular"), QDist("fixed"),
                               QDist("weak", 0.4), QDist("two_valued", 0.8)], ids=lambda q: q.label)
def test_a_lattice_with_five_neighbours_runs_on_the_generic_path(q):
    lat = _ring5(10, "absorbing")
    st = simulate(lat, q, 1.0, Observables(depths=(100, 3000)), range(32), seed=1)
    assert np.max(np.abs(st.residual)) < 1e-12 and np.all(st.absorbed[:, -1] > 0)
    per = _ring5(10, "periodic")
    R = 4000
    x = simulate(per, q, 0.0, Observables(depths=(1,)), range(R), seed=2,
                 initial_weights=np.ones((R, 10)), keep_final=True).final_weights[:, 0]
    eq2, _ = q.second_moments(5)
    var_true = 5 * (eq2 - 1 / 25)
    if var_true == 0:
        assert np.allclose(x, 1.0)
        return
    v = x.var(ddof=1)
    se = np.sqrt((np.mean((x - x.mean()) ** 4) - v**2) / R)
    assert abs(v - var_true) < 4 * se
