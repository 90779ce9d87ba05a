"""The Dirichlet sampler's Beta tables (``pipeline.model.beta_table``) and the kernel's draws from
them: the tables' CDF error against the exact Beta law over the whole shape range the sweeps use,
and 10^7 kernel draws per case against the law (probability integral transform in log space, so
that tails far below float64's range count too).  Fixed seeds; KS at p > 1e-4 (about 4 sigma),
moments within 4 SE, a law 3 % off in shape rejected."""

import numpy as np
import pytest
from numba import njit
from scipy import stats

from pipeline.model import beta_table as BT
from pipeline.model import kernel as K
from pipeline.model import streams as S
from pipeline.model import fractions as F
from pipeline.model.engine import seed_states

ALPHAS = (1e-3, 1e-2, 0.1, 0.5, 1.0, 3.0, 10.0, 100.0, 1e3)


def test_the_stated_bound_is_below_what_the_issue_allows():
    assert BT.KOLMOGOROV_BOUND < 1e-9


@pytest.mark.parametrize("alpha", ALPHAS)
@pytest.mark.parametrize("N", [2, 3, 4])
def test_every_table_is_within_its_error_bound(alpha, N):
    for a, b in BT.dirichlet_betas(N, alpha):
        assert BT.cdf_error(a, b) < BT.TABLE_ERROR_BOUND, (a, b)


@pytest.mark.parametrize("a,b", [(1e-3, 1e-3), (0.5, 1.0), (100.0, 200.0)])
def test_the_error_measure_sees_a_wrong_table(a, b):
    """The check is not vacuous: the table of a shape 0.1 % off is far outside the bound."""
    wrong = BT.beta_table(a * 1.001, b * 1.001)
    assert BT.cdf_error(a, b, table=wrong) > 100 * BT.TABLE_ERROR_BOUND


@njit
def _draw_log2(n, s, tab):
    left = np.empty(n, dtype=np.bool_)
    y = np.empty(n)
    r = F._side_offset(tab, 0)
    us = tab[0]
    for i in range(n):
        l = np.uint64(i % K.BLOCK)
        left[i], y[i] = F._beta_log2(tab, 0, r, us, S.next_bits(s, l) >> np.uint64(32))
    return left, y


@njit
def _exp2(y):
    out = np.empty_like(y)
    for i in range(y.size):
        out[i] = F._exp2_nonpositive(y[i])
    return out


def _pit(a, b, left, y):
    """F(X) of each draw, from whichever of X, 1 - X it computed (in logs)."""
    return np.where(left, BT.cdf_of_log2(a, b, y), 1.0 - BT.cdf_of_log2(b, a, y))


@pytest.mark.parametrize("a,b", [(1e-3, 1e-3), (0.01, 0.02), (0.5, 0.5), (3.0, 6.0), (300.0, 300.0)])
def test_ten_million_kernel_draws_follow_the_beta_law(a, b):
    n = 10_000_000
    s = np.ascontiguousarray(seed_states(31, (int(a * 1000), int(b * 1000)), range(K.BLOCK))).ravel()
    left, y = _draw_log2(n, s, BT.beta_table(a, b))
    assert stats.kstest(_pit(a, b, left, y), "uniform").pvalue > 1e-4
    # a law 3 % off in shape, seen in a fifth of the draws already
    m = n // 5
    assert stats.kstest(_pit(1.03 * a, 1.03 * b, left[:m], y[:m]), "uniform").pvalue < 1e-4
    p = _exp2(y)
    x = np.where(left, p, 1.0 - p)
    m, v = a / (a + b), a * b / ((a + b) ** 2 * (a + b + 1))
    assert abs(x.mean() - m) < 4 * np.sqrt(v / n)
    d2 = (x - m) ** 2
    assert abs(d2.mean() - v) < 4 * d2.std() / np.sqrt(n)


def test_exp2_is_within_two_ulp_and_flushes_below_the_normal_range():
    y = np.concatenate([-np.random.default_rng(3).uniform(0, 1100, 1_000_000), [0.0, -0.5, -1.0, -1022.0, -1023.0]])
    got = _exp2(y)
    ref = np.exp2(y)
    normal = ref >= 2.0**-1022
    assert np.max(np.abs(got[normal] - ref[normal]) / ref[normal]) < 2 * 2.0**-52
    assert np.all(got[y < -1022.5] == 0.0)
    assert np.all(got[~normal] <= 2.0**-1022)
