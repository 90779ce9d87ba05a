import numpy as np
import pytest

from pipeline.model import LATTICE_SHAPE, make_lattice
from tests.conftest import build, lattice_cases


@pytest.mark.parametrize("name,L,boundary", lattice_cases())
def test_tables_are_consistent(name, L, boundary):
    lat = build(name, L, boundary)
    d, N = LATTICE_SHAPE[name]
    assert (lat.d, lat.N) == (d, N)
    n = lat.n_sites
    for p in range(lat.n_parity):
        m = lat.n_active[p]
        below = lat.n_active[(p + 1) % lat.n_parity]
        t = lat.targets[p, :m]
        assert np.all((t == n) | ((t >= 0) & (t < below)))
        # a bead passes to N distinct beads (or the wall)
        for row in t:
            inner = row[row < n]
            assert len(set(inner.tolist())) == inner.size
        indeg = np.bincount(t[t < n], minlength=below)
        if boundary == "periodic":
            assert np.all(indeg == N) and not np.any(t == n)
        else:
            assert np.all(indeg <= N) and np.any(t == n)


@pytest.mark.parametrize("name,L,boundary", [c for c in lattice_cases() if c[2] == "absorbing"])
def test_neighbours_are_half_steps_below(name, L, boundary):
    """Targets are the geometric neighbours the module docstring describes (with walls, where
    distances do not wrap)."""
    lat = build(name, L, boundary)
    n = lat.n_sites
    for p in range(lat.n_parity):
        q = (p + 1) % lat.n_parity
        for j in range(lat.n_active[p]):
            for i in lat.targets[p, j]:
                if i == n:
                    continue
                delta = lat.positions[q, i] - lat.positions[p, j]
                if name == "chain3":
                    assert abs(delta[0]) in (0.0, 1.0)
                else:
                    assert np.allclose(np.abs(delta), 0.5)


def test_bad_inputs_are_refused():
    with pytest.raises(ValueError, match="unknown lattice"):
        make_lattice("hexagonal", 10, "periodic")
    with pytest.raises(ValueError, match="L must be"):
        make_lattice("chain", 2, "periodic")
    with pytest.raises(ValueError, match="boundary"):
        make_lattice("chain", 10, "reflecting")
    with pytest.raises(ValueError, match="disk"):
        make_lattice("disk", 10, "periodic")


def test_channel_mixes_boundaries():
    """Periodic along x, absorbing along y: the stationary fixed-q profile does not depend on x
    (the load wraps) and is the chain's parabola in y (the load leaves through the y walls only)."""
    from pipeline.model import Observables, QDist, simulate

    L = 6
    lat = make_lattice("box", L, ("periodic", "absorbing"))
    assert lat.boundary == ("periodic", "absorbing") and lat.absorbing
    sink = lat.n_sites
    assert (lat.targets == sink).any()
    depth = 60 * L * L
    st = simulate(lat, QDist("fixed"), 1.0, Observables(profile_depths=(depth,)), range(1))
    prof = st.profile_w.total()[0, : lat.n_active[depth % lat.n_parity]]
    pos = lat.positions[depth % lat.n_parity, : prof.size]
    x, y = pos[:, 0], pos[:, 1]
    for yv in np.unique(y):
        row = prof[y == yv]
        np.testing.assert_allclose(row, row[0], rtol=1e-10)  # translation invariant along x
    ys = np.unique(y)
    by_y = np.array([prof[y == v][0] for v in ys])
    assert by_y.max() / by_y.min() > 2  # and not along y: walls there
    # the box's mean map is a product of two chain maps: with x wrapped, the y profile is the
    # absorbing chain's of the same size and depth, bead for bead
    chain = make_lattice("chain", L, "absorbing")
    cs = simulate(chain, QDist("fixed"), 1.0, Observables(profile_depths=(depth,)), range(1))
    p = depth % chain.n_parity
    cprof = cs.profile_w.total()[0, : chain.n_active[p]]
    cpos = chain.positions[p, : cprof.size, 0]
    np.testing.assert_allclose(ys, np.sort(cpos))
    np.testing.assert_allclose(by_y, cprof[np.argsort(cpos)], rtol=1e-9)
    assert (x.max() - x.min()) > 0
