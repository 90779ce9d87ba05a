"""The square's symmetries (D4) of the disk silo and the stationary solve in its adapted basis."""

import numpy as np
import pytest
from scipy import sparse

from pipeline.model import exact as E
from pipeline.model import symmetry as S
from pipeline.model.lattice import make_lattice
from pipeline.model.qdist import QDist
from tests.model.helpers import assert_same_stationary

ROWS = ("A1", "A2", "B1", "B2", "E1", "E2")


def _full(U: S.AdaptedBasis) -> np.ndarray:
    return sparse.hstack([U.columns[k] for k in ROWS]).toarray()


def test_the_disk_is_d4_symmetric_and_the_other_lattices_are_not():
    for R in (3, 4, 7, 10):
        assert S.d4_permutations(make_lattice("disk", R, "absorbing")) is not None
    # the box's two parities are centred half a spacing apart; hcp's layers are rhombi
    for name, L, b in (("box", 6, "absorbing"), ("box", 6, ("absorbing", "periodic")), ("hcp", 6, "absorbing"),
                       ("chain", 8, "absorbing"), ("box", 6, "periodic")):
        assert S.d4_permutations(make_lattice(name, L, b)) is None


@pytest.mark.parametrize("R", [3, 6, 11])
def test_the_adapted_basis_is_orthonormal_complete_and_of_the_regular_multiplicities(R):
    """Each orbit of size 8 holds A1, A2, B1, B2 once and E twice (the regular representation),
    one of size 4 three of the 1-d representations' or E once, a fixed point A1 alone."""
    lat = make_lattice("disk", R, "absorbing")
    for perm in S.d4_permutations(lat):
        U = S.adapted_basis(perm)
        F = _full(U)
        n = perm.shape[1]
        assert F.shape == (n, n)
        np.testing.assert_allclose(F.T @ F, np.eye(n), atol=1e-13)
        assert U.columns["E1"].shape == U.columns["E2"].shape
        sizes = np.bincount(U.orbit)
        assert sizes.sum() == n and set(sizes) <= {1, 4, 8}
        # the A1 columns are the orbit indicators, normalised: invariant vectors
        A1 = U.columns["A1"].toarray()
        for g in range(8):
            np.testing.assert_allclose(A1[perm[g]], A1, atol=1e-14)
        for x, v in zip(*S.rows(U.columns["E1"])):
            assert x.size <= 2


@pytest.mark.parametrize("R", [4, 9])
def test_the_mean_maps_are_block_diagonal_with_equal_e_blocks(R):
    """Schur's lemma in the adapted basis: no coupling between representations, the same block on
    both rows of E.  A wrong partner map (or a character) breaks it."""
    lat = make_lattice("disk", R, "absorbing")
    U = [S.adapted_basis(p) for p in S.d4_permutations(lat)]
    for p, A in enumerate(E.mean_maps(lat)):
        M = _full(U[1 - p]).T @ A.toarray() @ _full(U[p])
        ends_to = np.cumsum([0] + [U[1 - p].columns[k].shape[1] for k in ROWS])
        ends_from = np.cumsum([0] + [U[p].columns[k].shape[1] for k in ROWS])
        inside = np.zeros(M.shape, dtype=bool)
        for k in range(6):
            inside[ends_to[k]:ends_to[k + 1], ends_from[k]:ends_from[k + 1]] = True
        assert np.abs(M[~inside]).max() < 1e-15
        e1 = M[ends_to[4]:ends_to[5], ends_from[4]:ends_from[5]]
        e2 = M[ends_to[5]:ends_to[6], ends_from[5]:ends_from[6]]
        np.testing.assert_allclose(e1, e2, atol=1e-15)
        np.testing.assert_allclose(S.block(U[1 - p], A, U[p], "E"), e1, atol=1e-15)


def test_diagonal_and_assemble_equal_the_dense_products():
    rng = np.random.default_rng(3)
    lat = make_lattice("disk", 6, "absorbing")
    U = S.adapted_basis(S.d4_permutations(lat)[0])
    blocks = {}
    for b in S.BLOCKS:
        m = U.columns["E1" if b == "E" else b].shape[1]
        X = rng.normal(size=(m, m))
        blocks[b] = X + X.T
    dense = sum(U.columns[k] @ (U.columns[k] @ blocks["E" if k[0] == "E" else k]).T for k in ROWS)
    np.testing.assert_allclose(S.assemble(U, blocks), dense, atol=1e-12)
    np.testing.assert_allclose(S.diagonal(U, blocks), np.diag(dense), atol=1e-12)
    A = E.mean_maps(lat)[0]
    K = rng.normal(size=(A.shape[1],) * 2)
    np.testing.assert_allclose(S.sandwich_diagonal(K, *S.rows(A)), np.diag(A @ K @ A.T.toarray()), atol=1e-13)


@pytest.mark.parametrize("R", [4, 7, 10])
@pytest.mark.parametrize("q", [QDist("uniform"), QDist("dirichlet", 0.5), QDist("two_valued", 0.8)],
                         ids=lambda q: q.label)
def test_the_disk_stationary_state_in_the_adapted_basis_equals_the_general_solve(R, q):
    lat = make_lattice("disk", R, "absorbing")
    assert E.d4_symmetric(lat)
    fast = E.stationary(lat, q, 1.0)
    assert_same_stationary(fast, E.stationary(lat, q, 1.0, structure=False))


def test_the_symmetric_reach():
    disk = make_lattice("disk", 5, "absorbing")
    assert E.max_sites(disk, True) == E.MAX_SYMMETRIC_SITES
    assert E.max_sites(disk, False) == E.MAX_EXACT_SITES  # the transient march is not reduced
