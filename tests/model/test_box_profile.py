"""The square box's stationary mean profile: the continuum solution of eq. 7 in the square (a
double sine series, ``Lattice.predicted_profile``) against its known centre value, and the exact
discrete profile of the box (the exact method's stationary solve) converging to it like 1/L^2."""

import numpy as np
import pytest

from pipeline.model import QDist, make_lattice
from pipeline.model.exact import stationary
from pipeline.model.lattice import square_box_profile

TORSION_CENTRE = 0.0736713532814  # lap u = -1 on the unit square, u = 0 on its edges: u(1/2, 1/2)


def test_the_series_has_the_squares_centre_value_its_symmetries_and_zero_walls():
    assert abs(square_box_profile(0.5, 0.5, 1.0) - TORSION_CENTRE) < 1e-8
    X, Y = np.meshgrid(np.linspace(0.05, 0.95, 7), np.linspace(0.1, 0.9, 5))
    u = square_box_profile(X, Y, 1.0)
    np.testing.assert_allclose(u, square_box_profile(Y, X, 1.0), rtol=1e-12)       # x <-> y
    np.testing.assert_allclose(u, square_box_profile(1 - X, Y, 1.0), rtol=1e-10)   # mirror
    assert np.max(np.abs(square_box_profile(np.array([0.0, 1.0]), 0.3, 1.0))) < 1e-12
    # Gamma scales it as 1 / Gamma
    np.testing.assert_allclose(square_box_profile(X, Y, 1 / 8), 8 * u, rtol=1e-12)


@pytest.mark.parametrize("L", [8, 16])
def test_the_exact_box_profile_converges_to_the_continuum_series(L):
    """max over every site of |exact - continuum| / L_w^2, at L and 2L: the discrete Laplacian's
    O(h^2) error, 0.23 / L_w^2 at both L = 8 and 16 (largest next to the walls), so below
    0.3 / L_w^2 and falling about fourfold when L doubles."""
    devs = []
    for size in (L, 2 * L):
        lat = make_lattice("box", size, "absorbing")
        dev = 0.0
        for m in stationary(lat, QDist("uniform"), 1.0):
            p = m.depth % lat.n_parity
            x = lat.positions[p, : m.mean.size]
            dev = max(dev, float(np.max(np.abs(m.mean - lat.predicted_profile(x, 1.0)))) / lat.wall_span**2)
        devs.append(dev)
        assert dev < 0.3 / lat.wall_span**2, (size, dev)
    assert 3.0 < devs[0] / devs[1] < 5.0, devs
