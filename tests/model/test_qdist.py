"""The q-distributions' laws: the kernel's fractions for weak disorder and two-valued q, drawn
through the very share functions the scatter loops inline, against their stated laws; and the
second moments the exact method uses, against the constraint of eq. 2.  Fixed seeds; tolerances
in standard errors (4 SE per moment), KS distances against a stated critical value."""

import numpy as np
import pytest
from numba import literally, njit

from pipeline.model import kernel as K
from pipeline.model import fractions as F
from pipeline.model.engine import seed_states
from pipeline.model.qdist import Q_DISTS, TWO_VALUED, WEAK, PARAMETERS, QDist, parse_q_dist

N_DRAWS = 2_000_000


@njit(fastmath=K.CONTRACT)
def _draw_shares(n, s, dist, N, param, out):
    """``n`` splits of a unit load through ``fractions.bead_shares`` (``dist``, ``N`` compile-time)."""
    lg = np.zeros(8 * K.BLOCK)
    for i in range(n):
        l = np.uint64(i % K.BLOCK)
        sh = F.bead_shares(literally(dist), literally(N), s, l, param, lg, 1.0)
        for k in range(N):
            out[i, k] = sh[k]


@njit(fastmath=K.CONTRACT)
def _draw_pairs(n, s, dist, param, out):
    """First shares of two unit loads through ``fractions.pair_shares`` (the N = 2 paired loops)."""
    lg = np.zeros(8 * K.BLOCK)
    for i in range(n):
        l = np.uint64(i % K.BLOCK)
        a, b = F.pair_shares(literally(dist), s, l, param, lg, 1.0, 1.0)
        out[i, 0] = a
        out[i, 1] = b


def _stream(seed):
    return np.ascontiguousarray(seed_states(seed, (1,), range(K.BLOCK))).ravel()


def _shares(q: QDist, N: int, seed=3):
    out = np.zeros((N_DRAWS, N))
    _draw_shares(N_DRAWS, _stream(seed), q.code, N, q.kernel_alpha, out)
    return out


def _ks_uniform(x, lo, hi):
    """Kolmogorov-Smirnov distance of the sample ``x`` from U(lo, hi)."""
    x = np.sort(x)
    n = x.size
    cdf = np.clip((x - lo) / (hi - lo), 0, 1)
    i = np.arange(1, n + 1)
    return max(np.max(i / n - cdf), np.max(cdf - (i - 1) / n))


KS_CRITICAL = 2.0  # times 1/sqrt(n): P(D > 2/sqrt(n)) ~ 7e-4 under the stated law


@pytest.mark.parametrize("eps", [0.05, 0.4, 0.9])
def test_weak_fractions_for_two_neighbours_are_uniform_on_their_interval(eps):
    q = QDist("weak", eps)
    lo, hi = (1 - eps) / 2, (1 + eps) / 2
    single = _shares(q, 2)[:, 0]
    pairs = np.zeros((N_DRAWS, 2))
    _draw_pairs(N_DRAWS, _stream(5), WEAK, eps, pairs)
    for x in (single, pairs[:, 0], pairs[:, 1]):
        assert x.min() >= lo and x.max() <= hi
        assert _ks_uniform(x, lo, hi) < KS_CRITICAL / np.sqrt(x.size)
        # a wrong law is rejected: uniform on an interval 2 % wider
        assert _ks_uniform(x, lo - 0.01 * eps, hi + 0.01 * eps) > 5 * KS_CRITICAL / np.sqrt(x.size)
    assert abs(np.corrcoef(pairs[:, 0], pairs[:, 1])[0, 1]) < 4 / np.sqrt(N_DRAWS)


@pytest.mark.parametrize("N", [3, 4])
@pytest.mark.parametrize("eps", [0.2, 0.8])
def test_weak_shares_have_the_stated_moments_and_bounds(N, eps):
    q = QDist("weak", eps)
    x = _shares(q, N)
    np.testing.assert_allclose(x.sum(axis=1), 1.0, rtol=0, atol=4e-16)
    assert x.min() >= (1 - eps) / N * (1 - 1e-12)
    s2, s11 = q.second_moments(N)
    var, cov = s2 - 1 / N**2, s11 - 1 / N**2
    for k in range(N):
        d = x[:, k] - 1 / N
        assert abs(d.mean()) < 4 * np.sqrt(var / N_DRAWS)
        se = np.sqrt((np.mean(d**4) - np.mean(d**2) ** 2) / N_DRAWS)
        assert abs(np.mean(d**2) - var) < 4 * se, (k, np.mean(d**2), var, se)
    prod = (x[:, 0] - 1 / N) * (x[:, 1] - 1 / N)
    assert abs(prod.mean() - cov) < 4 * prod.std() / np.sqrt(N_DRAWS)
    # the law of u is uniform on the simplex: a share's marginal is (1 - e)/N + e Beta(1, N - 1)
    u = (x[:, 0] - (1 - eps) / N) / eps
    grid = np.sort(u)
    cdf = 1 - (1 - np.clip(grid, 0, 1)) ** (N - 1)
    i = np.arange(1, grid.size + 1)
    D = max(np.max(i / grid.size - cdf), np.max(cdf - (i - 1) / grid.size))
    assert D < KS_CRITICAL / np.sqrt(grid.size)


@pytest.mark.parametrize("N", [2, 3, 4])
@pytest.mark.parametrize("p", [0.0, 0.8, 1.0])
def test_two_valued_shares_give_p_to_one_neighbour_chosen_uniformly(N, p):
    q = QDist("two_valued", p)
    x = _shares(q, N)
    r = (1 - p) / (N - 1)
    np.testing.assert_allclose(x.sum(axis=1), 1.0, rtol=0, atol=4e-16)
    is_p = np.isclose(x, p, rtol=0, atol=1e-15)
    is_r = np.isclose(x, r, rtol=0, atol=1e-15)
    assert np.all(is_p | is_r)
    if p != r:
        assert np.all(is_p.sum(axis=1) == 1)  # exactly one neighbour gets p
        f = is_p.mean(axis=0)
        assert np.all(np.abs(f - 1 / N) < 4 * np.sqrt((1 / N) * (1 - 1 / N) / N_DRAWS)), f
        # a wrong law (the first neighbour favoured by 1 %) would be seen
        assert 4 * np.sqrt((1 / N) * (1 - 1 / N) / N_DRAWS) < 0.01 / N
    if N == 2:
        pairs = np.zeros((N_DRAWS, 2))
        _draw_pairs(N_DRAWS, _stream(6), TWO_VALUED, p, pairs)
        assert np.all(np.isclose(pairs, p, atol=1e-15) | np.isclose(pairs, 1 - p, atol=1e-15))


@pytest.mark.parametrize("name", Q_DISTS)
@pytest.mark.parametrize("N", [2, 3, 4, 5])
def test_second_moments_obey_the_constraint_of_eq2(name, N):
    q = QDist(name, {"alpha": 0.7, "epsilon": 0.3, "p": 0.8}[PARAMETERS[name]] if name in PARAMETERS else None)
    s2, s11 = q.second_moments(N)
    assert abs(s2 + (N - 1) * s11 - 1 / N) < 1e-15
    assert s2 >= 1 / N**2 - 1e-15  # E[q^2] >= E[q]^2


def test_labels_parse_back_and_bad_parameters_are_refused():
    for q in (QDist("weak", 0.25), QDist("two_valued", 0.8), QDist("dirichlet", 3.0), QDist("uniform")):
        assert parse_q_dist(q.label) == q
    for name, bad in (("weak", 0.0), ("weak", 1.0), ("weak", None), ("two_valued", 1.5), ("two_valued", float("nan"))):
        with pytest.raises(ValueError, match=PARAMETERS[name]):
            QDist(name, bad)
    with pytest.raises(ValueError, match="takes no parameter"):
        QDist("uniform", 0.5)
