"""The kernel's fast paths and its uniform draws (issue: simulation engine).

The carry loops for chained targets (``chained_parities`` for N = 2, ``paired_runs`` for N = 4)
must be taken where they apply (losing them costs ~2x silently) and must give the same weights
as the plain scatter; the split draws (several uniforms from one generator output) must be
uniform and independent within their stated tolerance.
"""

import dataclasses
from pathlib import Path

import numpy as np
import pytest
from numba import njit

from pipeline.model import Observables, QDist, make_lattice, simulate
from pipeline.model import kernel as K
from pipeline.model import streams as S
from pipeline.model import fractions as F


@pytest.mark.parametrize("boundary", ["periodic", "absorbing"])
def test_chain_takes_the_carry_loop_on_both_parities(boundary):
    lat = make_lattice("chain", 7, boundary)
    chain = K.chained_parities(lat.targets, lat.n_active, lat.n_sites)
    assert chain[:, 0].tolist() == [1, 1]
    # rows the loop does not store: the bead receiving bead 0's first share, and the wall row
    assert chain[0, 2:2 + chain[0, 1]].tolist() == [0, 7]
    assert chain[1, 2:2 + chain[1, 1]].tolist() == [6, 7]


@pytest.mark.parametrize("name,L,boundary", [("box", 5, "periodic"), ("box", 5, "absorbing"),
                                             ("box", 5, ("periodic", "absorbing")),
                                             ("disk", 6, "absorbing")])
def test_d2_lattices_take_the_paired_loop(name, L, boundary):
    lat = make_lattice(name, L, boundary)
    runs, _ = K.paired_runs(lat.targets, lat.n_active, lat.n_sites)
    assert (runs[:, 0, 0] > 0).all()
    for p in range(lat.n_parity):
        k = runs[p, 0, 0]
        spans = runs[p, 1:1 + k]
        # the runs tile the layer's beads in order
        assert spans[0, 0] == 0 and spans[-1, 1] == lat.n_active[p]
        assert (spans[1:, 0] == spans[:-1, 1]).all()
    if name == "box":
        assert runs[:, 0, 0].tolist() == [L, L]  # one run per row along y


def test_other_lattices_keep_the_plain_scatter():
    lat = make_lattice("chain3", 6, "periodic")
    assert not K.chained_parities(lat.targets, lat.n_active, lat.n_sites)[:, 0].any()
    assert not K.paired_runs(lat.targets, lat.n_active, lat.n_sites)[0][:, 0, 0].any()


def _unchained(lat, order):
    """The same lattice with each bead's targets listed in another order: identical physics for
    ``fixed`` q, but the carry loops no longer apply."""
    return dataclasses.replace(lat, targets=np.ascontiguousarray(lat.targets[:, :, order]))


@pytest.mark.parametrize("name,L,boundary,order", [
    ("chain", 9, "periodic", [1, 0]), ("chain", 9, "absorbing", [1, 0]),
    ("box", 6, "periodic", [1, 0, 3, 2]), ("box", 6, "absorbing", [1, 0, 3, 2]),
    ("disk", 5, "absorbing", [1, 0, 3, 2])])
def test_carry_loops_equal_the_plain_scatter(name, L, boundary, order):
    lat = make_lattice(name, L, boundary)
    plain = _unchained(lat, order)
    assert not K.chained_parities(plain.targets, plain.n_active, plain.n_sites)[:, 0].any()
    assert not K.paired_runs(plain.targets, plain.n_active, plain.n_sites)[0][:, 0, 0].any()
    obs = Observables(depths=(1, 2, 3, 40, 41), profile_depths=(1, 40, 41))
    a = simulate(lat, QDist("fixed"), 1.0, obs, range(3), keep_final=True)
    b = simulate(plain, QDist("fixed"), 1.0, obs, range(3), keep_final=True)
    np.testing.assert_allclose(a.final_weights, b.final_weights, rtol=1e-13, atol=0)
    np.testing.assert_allclose(a.mean_weight, b.mean_weight, rtol=1e-13, atol=0)
    np.testing.assert_allclose(a.absorbed, b.absorbed, rtol=1e-12, atol=1e-12)


@njit
def _draw_split(n, seed_state, three):
    s = seed_state.copy()
    out = np.empty((n, 3))
    for i in range(n):
        if three:
            a, b, c = S.units3(s, np.uint64(i % K.BLOCK))
        else:
            a, b = S.units2(s, np.uint64(i % K.BLOCK))
            c = 1.5
        out[i, 0] = a - 1.0  # u = m - 1, exact
        out[i, 1] = b - 1.0
        out[i, 2] = c - 1.0
    return out


@pytest.mark.parametrize("three", [False, True])
def test_split_draws_are_uniform_and_uncorrelated(three):
    from pipeline.model.engine import seed_states

    n = 400_000
    s = np.ascontiguousarray(seed_states(7, (1,), range(K.BLOCK))).ravel()
    u = _draw_split(n, s, three)[:, :3 if three else 2]
    assert (u > 0).all() and (u < 1).all()
    se_mean = np.sqrt(1 / 12 / n)
    se_var = np.sqrt((1 / 80 - 1 / 144) / n)  # Var[(u - 1/2)^2] for U(0, 1)
    assert np.all(np.abs(u.mean(axis=0) - 0.5) < 4 * se_mean)
    assert np.all(np.abs(u.var(axis=0) - 1 / 12) < 4 * se_var)
    c = np.corrcoef(u.T)
    off = c[~np.eye(c.shape[0], dtype=bool)]
    assert np.all(np.abs(off) < 4 / np.sqrt(n))
    # symmetric cells: u and 1 - u have the same law, to the grid
    assert abs(np.mean(u < 0.25) - np.mean(u > 0.75)) < 4 * np.sqrt(2 * 0.25 * 0.75 / (n * u.shape[1]))


@njit(fastmath=K.CONTRACT)
def _uniform_shares(n, seed_state, weights, N):
    """Shares from the kernel's uniform N = 3, 4 and paired N = 2 paths (compiled with the scatter
    loops' flags), beside the sorted unit draws taken from an identical copy of the stream."""
    s = seed_state.copy()
    t = seed_state.copy()
    shares = np.zeros((n, 4))
    units = np.zeros((n, 3))
    for i in range(n):
        l = np.uint64(i % K.BLOCK)
        w = weights[i]
        if N == 2:
            a, b = F._uniform_shares_pair(s, l, w, 2.0 * w)
            shares[i, 0] = a
            shares[i, 1] = b
            units[i, 0], units[i, 1] = S.units2(t, l)
        elif N == 3:
            shares[i, 0], shares[i, 1], shares[i, 2] = F._uniform_shares3(s, l, w)
            x, y = S.units2(t, l)
            units[i, 0], units[i, 1] = min(x, y), max(x, y)
        else:
            shares[i, 0], shares[i, 1], shares[i, 2], shares[i, 3] = F._uniform_shares4(s, l, w)
            x, y, z = S.units3(t, l)
            units[i, 0] = min(x, y, z)
            units[i, 2] = max(x, y, z)
            units[i, 1] = x + y + z - units[i, 0] - units[i, 2]  # exact on the unit grid
    return shares, units


@pytest.mark.parametrize("N", [2, 3, 4])
def test_uniform_shares_are_exact_products_of_the_sorted_draws(N):
    """Every cumulative share is the exactly rounded ``u_(k) w`` (one FMA: ``m w - w`` with
    ``m = 1 + u``), every share is >= 0 and a bead passes on its load to within one rounding
    per share.  Fails if the FMA is not fused (then ``m w`` is rounded first) or a draw is
    sorted wrongly."""
    from pipeline.model.engine import seed_states

    n = 20_000
    rng = np.random.default_rng(3)
    w = rng.gamma(2.0, 1.0, n) * 10.0 ** rng.uniform(-30, 30, n)
    s = np.ascontiguousarray(seed_states(5, (2,), range(K.BLOCK))).ravel()
    shares, units = _uniform_shares(n, s, w, N)
    u = units - 1.0  # exact: m in [1, 2)
    if N == 2:
        assert np.array_equal(shares[:, 0], u[:, 0] * w)
        assert np.array_equal(shares[:, 1], u[:, 1] * (2.0 * w))
        return
    k = N - 1
    cumulative = np.cumsum(shares[:, :k], axis=1)
    first = shares[:, 0]
    assert np.array_equal(first, u[:, 0] * w)
    assert (shares[:, :N] >= 0).all()
    # cumulative shares telescope: c_k = u_(k) w up to the roundings of the differences
    np.testing.assert_allclose(cumulative, u[:, :k] * w[:, None], rtol=4 * 2.0**-52 * k, atol=0)
    np.testing.assert_allclose(shares[:, :N].sum(axis=1), w, rtol=2 * N * 2.0**-52, atol=0)


def test_specialised_entry_gives_the_dispatchers_result():
    """``call_run_block`` reaches the same compiled specialisation as Numba's dispatcher (same
    weights, bit for bit, every block after the first) and keeps one per argument types."""
    lat = make_lattice("box", 5, "absorbing")
    obs = Observables(depths=(1, 30))
    a = simulate(lat, QDist("uniform"), 1.0, obs, range(70), keep_final=True)  # 3 blocks
    key_count = len(K._SPECIALISED)
    assert key_count >= 1
    original = K.call_run_block
    try:
        K.call_run_block = K.run_block  # the dispatcher, every call
        b = simulate(lat, QDist("uniform"), 1.0, obs, range(70), keep_final=True)
    finally:
        K.call_run_block = original
    assert np.array_equal(a.final_weights, b.final_weights)
    assert np.array_equal(a.mean_weight, b.mean_weight)
    simulate(make_lattice("chain", 6, "periodic"), QDist("fixed"), 1.0, obs, range(3))
    assert any(key[-2:] == (QDist("fixed").code, 2) for key in K._SPECIALISED)


@njit
def _gamma_sample(n, seed_state, alpha, in_logs):
    s = seed_state.copy()
    lg = np.empty(3)
    out = np.empty(3 * n)
    for i in range(n):
        F._gamma_variates(s, np.uint64(i % K.BLOCK), alpha, 3, lg, in_logs)
        out[3 * i:3 * i + 3] = lg
    return out


@njit
def _normal_sample(n, seed_state):
    s = seed_state.copy()
    out = np.empty((n, 2))
    for i in range(n):
        out[i, 0], out[i, 1] = S.normal_pair(s, np.uint64(i % K.BLOCK))
    return out


def test_normal_pairs_are_independent_standard_normals():
    from scipy import stats

    from pipeline.model.engine import seed_states

    n = 200_000
    z = _normal_sample(n, np.ascontiguousarray(seed_states(11, (3,), range(K.BLOCK))).ravel())
    assert np.all(np.abs(z.mean(axis=0)) < 4 / np.sqrt(n))
    assert np.all(np.abs(z.var(axis=0) - 1) < 4 * np.sqrt(2 / n))
    assert abs(np.corrcoef(z.T)[0, 1]) < 4 / np.sqrt(n)
    assert abs(np.corrcoef(z[:, 0] ** 2, z[:, 1] ** 2)[0, 1]) < 4 / np.sqrt(n)  # not just uncorrelated
    assert stats.kstest(z.ravel(), "norm").pvalue > 1e-4


@pytest.mark.parametrize("alpha,in_logs", [(0.3, False), (1.0, False), (3.0, False), (0.02, True)])
def test_gamma_variates_follow_the_gamma_law(alpha, in_logs):
    """Mean and variance alpha within 4 SE; KS against Gamma(alpha) passes at p > 1e-4 (about
    4 sigma, as the moment checks; for tiny alpha the logs against the log-Gamma law, whose CDF is
    ``P(alpha, e^y)``), and a shape 5 % (logs: 30 %) wrong fails it."""
    from scipy import stats

    from pipeline.model.engine import seed_states

    n = 60_000
    g = _gamma_sample(n, np.ascontiguousarray(seed_states(12, (4,), range(K.BLOCK))).ravel(),
                      alpha, in_logs)
    if in_logs:
        from scipy.special import gammainc

        assert stats.kstest(g, lambda y: gammainc(alpha, np.exp(y))).pvalue > 1e-4
        assert stats.kstest(g, lambda y: gammainc(1.3 * alpha, np.exp(y))).pvalue < 1e-4
        return
    m = 3 * n
    assert abs(g.mean() - alpha) < 4 * np.sqrt(alpha / m)
    assert abs(g.var() - alpha) < 4 * np.sqrt((6 * alpha + 2 * alpha**2) / m)  # Var of (G - a)^2
    assert stats.kstest(g, stats.gamma(alpha).cdf).pvalue > 1e-4
    assert stats.kstest(g, stats.gamma(1.05 * alpha).cdf).pvalue < 1e-4


@njit
def _dirichlet_beads(n, seed_state, lg, N):
    """``n`` beads' fractions (all N, the last as the remainder) of every lane, read from slots
    0 and 1 of ``lg`` after ``fractions.prepare_fractions`` as the scatter loops do."""
    s = seed_state.copy()
    out = np.empty((n, 2, N, K.BLOCK))
    lg[F.CHUNK_COUNT_SLOT] = F.CHUNK_BEADS
    for i in range(n):
        F._next_dirichlet(s, lg, N, 0)
        F._next_dirichlet(s, lg, N, 1)
        for slot in range(2):
            for l in range(K.BLOCK):
                rest = 1.0
                for k in range(N - 1):
                    x = lg[(slot * N + k) * K.BLOCK + l]
                    out[i, slot, k, l] = x
                    rest -= x
                out[i, slot, N - 1, l] = rest
    return out


@pytest.mark.parametrize("alpha,N", [(0.7, 3), (2.5, 2), (0.02, 4), (40.0, 4)])
def test_dirichlet_beads_hold_each_lanes_fractions(alpha, N):
    """The per-bead Dirichlet draw (``_next_dirichlet``: chunks of table draws, read by the loops)
    fills both slots for every lane with fractions that follow Dirichlet(alpha): every component's
    marginal is Beta(alpha, (N - 1) alpha) (the empirical CDF on a grid of quantiles
    within 4 binomial SE of it, a 20 % wrong shape outside), and KS p > 1e-4 where alpha is not
    tiny (for alpha = 0.02, 3 % of fractions round to exactly 1.0 in float64, a step KS reads as a
    misfit); E[q_k q_l] as ``QDist.second_moments`` within 4 SE; the two slots independent."""
    from scipy import stats

    from pipeline.model.engine import kernel_tables, seed_states

    lg = kernel_tables(QDist("dirichlet", alpha), N)
    q = _dirichlet_beads(3000, np.ascontiguousarray(seed_states(21, (5,), range(K.BLOCK))).ravel(), lg, N)
    assert (q >= -1e-15).all()
    law = stats.beta(alpha, (N - 1) * alpha)
    wrong = stats.beta(1.2 * alpha, (N - 1) * 1.2 * alpha)
    x = law.ppf(np.linspace(0.05, 0.95, 19))
    # the last fraction is the remainder 1 - sum (as the kernel's last share): where it is tinier
    # than rounding (alpha = 0.02) only the drawn ones can follow the law's far quantiles
    for k in range(N if alpha >= 0.05 else N - 1):
        comp = q[:, :, k, :].ravel()
        emp = (comp[:, None] <= x[None, :]).mean(axis=0)
        n = comp.size

        def z(dist):
            F = dist.cdf(x)
            return np.max(np.abs(emp - F) / np.sqrt(F * (1 - F) / n))

        assert z(law) < 4 and z(wrong) > 4, (k, z(law), z(wrong))
        if alpha >= 0.05:
            assert stats.kstest(comp, law.cdf).pvalue > 1e-4
    _, s11 = QDist("dirichlet", alpha).second_moments(N)
    prod = (q[:, :, 0, :] * q[:, :, N - 1, :]).ravel()
    assert abs(prod.mean() - s11) < 4 * prod.std() / np.sqrt(prod.size)
    a, b = q[:, 0, 0, :].ravel(), q[:, 1, 0, :].ravel()
    assert abs(np.corrcoef(a, b)[0, 1]) < 4 / np.sqrt(a.size)


@pytest.mark.parametrize("q", [QDist("uniform"), QDist("dirichlet", 0.5)], ids=["uniform", "dirichlet(0.5)"])
@pytest.mark.parametrize("name,L,boundary,order", [
    ("chain", 9, "periodic", [1, 0]), ("chain", 9, "absorbing", [1, 0]),
    ("box", 5, "periodic", [1, 0, 3, 2]), ("disk", 4, "absorbing", [1, 0, 3, 2])])
def test_the_plain_scatter_conserves_and_splits_with_the_right_variance(name, L, boundary, order, q):
    """The generic per-bead path with random fractions (the carry loops' equality above uses
    fixed q, which cannot tell a bead's second share ``w - first`` from a fresh draw): every
    layer conserves the load to rounding, and one bead's split has Var = N (E q^2 - 1/N^2)
    (w0 = 0, a top layer of ones; each inner site over R = 20 000 realisations, 4.5 SE)."""
    plain = _unchained(make_lattice(name, L, boundary), order)
    assert not K.chained_parities(plain.targets, plain.n_active, plain.n_sites)[:, 0].any()
    st = simulate(plain, q, 1.0, Observables(depths=(1, 10, 200)), range(64), seed=4)
    assert np.max(np.abs(st.residual)) < 1e-12
    if boundary == "periodic":
        np.testing.assert_allclose(st.mean_weight, np.broadcast_to([2.0, 11.0, 201.0], st.mean_weight.shape),
                                   rtol=1e-12)
    R = 20_000
    one = simulate(plain, q, 0.0, Observables(depths=(1,)), range(R), seed=9,
                   initial_weights=np.ones((R, plain.n_sites)), keep_final=True)
    eq2, _ = q.second_moments(plain.N)
    var_true = plain.N * (eq2 - 1 / plain.N**2)
    n_in = plain.n_active[1 % plain.n_parity]
    incoming = np.zeros(plain.n_sites + 1, dtype=int)
    for t in plain.targets[0, : plain.n_active[0]].ravel():
        incoming[t] += 1
    full = [i for i in range(n_in) if incoming[i] == plain.N]  # beads fed by N beads above
    assert full
    for i in full:
        x = one.final_weights[:, i]
        v = x.var(ddof=1)
        se = np.sqrt(max(np.mean((x - x.mean()) ** 4) - v**2, 1e-30) / R)
        assert abs(x.mean() - 1) < 4.5 * np.sqrt(var_true / R), i
        assert abs(v - var_true) < 4.5 * se, (i, v, var_true, se)


def test_a_cached_kernel_is_stamped_by_every_file_it_inlines(tmp_path, monkeypatch):
    """Numba keys a cached kernel by its own file only; ``run_block`` inlines ``streams.py`` and
    ``fractions.py``, so every kernel of ``model/`` is stamped by all of ``model/``'s sources: an
    edit to one sibling file changes the stamp (the kernel recompiles), an untouched tree keeps it."""
    from numba.core import caching

    from pipeline.model import numba_env

    numba_env.harden_cache()
    locator = caching.InTreeCacheLocator(K.run_block.py_func, str(Path(K.__file__)))
    assert locator.get_source_stamp() == numba_env.model_stamp()
    copy = tmp_path / "model"
    copy.mkdir()
    for f in Path(K.__file__).parent.glob("*.py"):
        (copy / f.name).write_bytes(f.read_bytes())
    monkeypatch.setattr(numba_env, "_MODEL", copy)
    before = numba_env.model_stamp()
    assert numba_env.model_stamp() == before
    (copy / "fractions.py").write_text((copy / "fractions.py").read_text() + "\n# an edit\n")
    assert numba_env.model_stamp() != before


@pytest.mark.parametrize("m", [7, 15, 3, 12])
def test_the_odd_even_network_sorts_every_input(m):
    """Every 0-1 input (the 0-1 principle: a comparator network that sorts all of them sorts
    every input) and random reals with ties come out sorted."""
    net = F.odd_even_network(m)
    assert (net[:, 0] < net[:, 1]).all() and net.max() < m

    def run(v):
        v = v.copy()
        for i, k in net:
            a, b = np.minimum(v[..., i], v[..., k]), np.maximum(v[..., i], v[..., k])
            v[..., i], v[..., k] = a, b
        return v

    bits = (np.arange(2**m)[:, None] >> np.arange(m)) & 1
    assert (np.diff(run(bits), axis=1) >= 0).all()
    x = np.random.default_rng(m).integers(0, 5, (1000, m)).astype(float)
    np.testing.assert_array_equal(run(x), np.sort(x, axis=1))


def _spacing_split(N, q, R):
    """One bead of load 1 per realisation split by the kernel's N = 8, 16 loop: ``(R, N)`` shares
    (each share lands on its own row, so the table's rows are the shares)."""
    from pipeline.model.engine import seed_states
    from pipeline.model.qdist import UNIFORM, WEAK

    scatter = K._SPACINGS_SCATTER[(N, WEAK if q.name == "weak" else UNIFORM)]
    eps = q.param if q.name == "weak" else 1.0
    n_src = R // K.BLOCK
    targets = np.arange(n_src * N, dtype=np.int64).reshape(1, n_src, N)
    w = np.ones(n_src * K.BLOCK)
    nxt = np.zeros((n_src * N + 1) * K.BLOCK)
    s = np.ascontiguousarray(seed_states(11, (N,), range(K.BLOCK))).ravel()
    scatter(w, nxt, targets, 0, n_src, s, eps)
    # row (j N + k), lane l: bead j's share k in lane l
    return nxt[: n_src * N * K.BLOCK].reshape(n_src, N, K.BLOCK).transpose(0, 2, 1).reshape(-1, N)


@pytest.mark.parametrize("N", [8, 16])
@pytest.mark.parametrize("q", [QDist("uniform"), QDist("weak", 0.4)], ids=["uniform", "weak(0.4)"])
def test_hypercube_shares_are_uniform_on_the_simplex(N, q):
    """The sorted-spacing shares of box3/box4 (N = 8, 16): each bead passes on its load to one
    rounding per share, no share is negative, and the law is the simplex's (weak: ``(1 - eps)/N +
    eps`` times it): every share's marginal is Beta(1, N - 1) by a Kolmogorov-Smirnov test
    (p > 1e-4), ``E q_k^2`` and ``E q_0 q_{N-1}`` as ``QDist.second_moments`` (4 SE), and the two
    ends of a bead uncorrelated with the next bead's."""
    from scipy import stats

    R = 64_000
    x = _spacing_split(N, q, R)
    assert (x >= 0).all()
    np.testing.assert_allclose(x.sum(axis=1), 1.0, rtol=0, atol=N * 2.0**-52)
    eps = q.param if q.name == "weak" else 1.0
    u = (x - (1 - eps) / N) / eps  # the underlying uniform spacings
    for k in (0, N // 2, N - 1):
        assert stats.kstest(u[:, k], stats.beta(1, N - 1).cdf).pvalue > 1e-4, k
    eq2, e11 = q.second_moments(N)
    for vals, target in ((x[:, :].ravel() ** 2, eq2), (x[:, 0] * x[:, N - 1], e11)):
        assert abs(vals.mean() - target) < 4 * vals.std() / np.sqrt(vals.size), (vals.mean(), target)
    a = x[:-K.BLOCK, 0]
    b = x[K.BLOCK:, N - 1]  # the same lane's next bead
    assert abs(np.corrcoef(a, b)[0, 1]) < 4 / np.sqrt(a.size)
