import numpy as np
import pytest

from pipeline.model import Observables, QDist, make_lattice, simulate
from pipeline.model.numpy_reference import mean_weight


@pytest.mark.parametrize("name,L,boundary", [("chain", 12, "absorbing"), ("chain3", 12, "absorbing"),
                                             ("box", 4, "absorbing"), ("disk", 3, "absorbing"),
                                             ("chain", 12, "periodic")])
def test_fixed_agrees_with_the_kernel(name, L, boundary):
    lat = make_lattice(name, L, boundary)
    got = mean_weight(lat, QDist("fixed"), 1.0, 37, 2, np.random.default_rng(0))
    st = simulate(lat, QDist("fixed"), 1.0, Observables(depths=(37,)), range(2))
    np.testing.assert_allclose(got, st.mean_weight[:, 0], rtol=1e-12)


@pytest.mark.parametrize("q", [QDist("uniform"), QDist("singular"), QDist("dirichlet", 2.0)])
def test_uniform_agrees_with_the_kernel_statistically(q):
    """Two independent implementations: mean W(t) agrees within 4 combined standard errors."""
    lat = make_lattice("chain3", 10, "absorbing")
    R = 1024
    a = mean_weight(lat, q, 1.0, 150, R, np.random.default_rng(1))
    b = simulate(lat, q, 1.0, Observables(depths=(150,)), range(R), seed=2).mean_weight[:, 0]
    se = np.sqrt(a.var(ddof=1) / R + b.var(ddof=1) / R)
    assert abs(a.mean() - b.mean()) < 4 * se
