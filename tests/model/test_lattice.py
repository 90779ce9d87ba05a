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
                elif name == "hcp":  # oblique (a1, a2) coordinates: one of three vectors (or their negatives)
                    sign = 1 if p == 0 else -1
                    assert any(np.allclose(sign * delta, v) for v in ((1 / 3, 1 / 3), (-2 / 3, 1 / 3), (1 / 3, -2 / 3)))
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


def _cartesian(oblique):
    """(a1, a2) coordinates -> Cartesian, a1 = (1, 0), a2 = (1/2, sqrt(3)/2)."""
    return oblique @ np.array([[1.0, 0.0], [0.5, np.sqrt(3) / 2]])


@pytest.mark.parametrize("boundary", ["periodic", "absorbing", ("periodic", "absorbing")])
def test_hcp_beads_rest_on_the_three_beads_of_their_triangle(boundary):
    """Close packing: every bead of the periodic lattice rests on three beads below at distance
    1/sqrt(3) whose centroid is right under it (no drift), and holds three above; the
    displacements' variance is 1/6 per Cartesian axis, uncorrelated (Gamma = 1/12, isotropic); the
    two parities' mean maps are transposes (A_1 = A_0^T, as the exact method's symmetric period map
    needs)."""
    from pipeline.model.exact import mean_maps

    L = 6
    lat = make_lattice("hcp", L, boundary)
    assert (lat.d, lat.N, lat.n_parity, lat.gamma) == (2, 3, 2, 1 / 12)
    n = lat.n_sites
    for p in range(2):
        disp = []
        for j in range(n):
            tg = lat.targets[p, j]
            if np.any(tg == n):
                continue
            d = lat.positions[1 - p, tg] - lat.positions[p, j]
            d = (d + L / 2) % L - L / 2  # the torus: nearest image
            disp.append(_cartesian(d))
        disp = np.array(disp)
        assert disp.shape[0] == (n if boundary == "periodic" else disp.shape[0]) and disp.shape[0] > 0
        assert np.allclose(np.linalg.norm(disp, axis=2), 1 / np.sqrt(3))
        assert np.allclose(disp.mean(axis=1), 0.0)
        flat = disp.reshape(-1, 2)
        assert np.allclose(flat.T @ flat / flat.shape[0], np.eye(2) / 6)
    A = mean_maps(lat)
    assert abs(A[1] - A[0].T).max() == 0.0
    if boundary == "periodic":
        for p in range(2):
            assert np.all(np.bincount(lat.targets[p].ravel(), minlength=n) == 3)


def test_hcp_walls_are_the_rhombus_sides():
    """With walls on both axes, exactly the beads next to a side lose load: an even-layer bead at
    i = 0 or j = 0, an odd-layer one at i = L - 1 or j = L - 1 (positions 2/3 and L from walls at
    0 and L_w = L + 2/3, the first missing positions); across the channel (walls on one axis) the
    exact stationary mean of fixed q is the parabola (9/2) w0 x (L_w - x) of eq. b6 with
    Gamma = 1/12 on the distance x sqrt(3)/2, for both parities."""
    from pipeline.model import QDist
    from pipeline.model.exact import stationary

    L = 5
    lat = make_lattice("hcp", L, "absorbing")
    assert lat.wall_span == pytest.approx(L + 2 / 3)
    sink = lat.n_sites
    for p, edge in ((0, 0), (1, L - 1)):
        pos = lat.positions[p]
        loses = np.any(lat.targets[p] == sink, axis=1)
        i = np.rint(pos[:, 0] - (p + 2) / 3).astype(int)
        j = np.rint(pos[:, 1] - (p + 2) / 3).astype(int)
        assert np.array_equal(loses, (i == edge) | (j == edge))
        assert pos.min() == pytest.approx(2 / 3 if p == 0 else 1.0)
    lat = make_lattice("hcp", 7, ("absorbing", "periodic"))
    for p, m in enumerate(stationary(lat, QDist("fixed"), 1.3)):
        x = lat.positions[p, :, 0]
        np.testing.assert_allclose(m.mean, 4.5 * 1.3 * x * (lat.wall_span - x), rtol=1e-11)


def test_hcp_relaxation_depth_is_the_rhombus_eigenvalue():
    """The lattice's exact slowest mode approaches the continuum rhombus's: kappa(L) = L_w^2 /
    (Gamma tau_1) falls towards RHOMBUS_EIGENVALUE (24.8986) from above, and a quadratic in 1/L
    through L = 16, 24, 32, 48 reaches it within 5e-4 (that fit's own truncation: 24.89837, against
    24.89857 from sizes up to 128)."""
    from pipeline.model.exact import slowest_mode_depth
    from pipeline.model.lattice import RHOMBUS_EIGENVALUE

    Ls = np.array([16, 24, 32, 48])
    kappa = []
    for L in Ls:
        lat = make_lattice("hcp", int(L), "absorbing")
        kappa.append(lat.wall_span**2 / (lat.gamma * slowest_mode_depth(lat)))
        assert lat.relaxation_depth == pytest.approx(lat.wall_span**2 / (lat.gamma * RHOMBUS_EIGENVALUE))
    kappa = np.array(kappa)
    assert np.all(np.diff(kappa) < 0) and np.all(kappa > RHOMBUS_EIGENVALUE)
    limit = np.polyfit(1 / Ls, kappa, 2)[-1]
    assert abs(limit - RHOMBUS_EIGENVALUE) < 5e-4, limit
    channel = make_lattice("hcp", 24, ("periodic", "absorbing"))
    strip = (channel.wall_span * np.sqrt(3) / 2) ** 2 / (channel.gamma * np.pi**2)
    assert channel.relaxation_depth == pytest.approx(strip)
    assert slowest_mode_depth(channel) == pytest.approx(strip, rel=0.01)
