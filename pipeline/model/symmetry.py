"""The eight symmetries of the square (the group D4) of a lattice's layers, and the basis that
block-diagonalises every map that commutes with them.

A lattice is D4-symmetric when every layer parity's bead positions are invariant under the
rotations by multiples of 90 degrees and the four mirrors about one common centre, and the
supports commute with them (``g`` maps the beads under ``j`` onto the beads under ``g j``).  The
disk silo is (centre 0: integer sites on even layers, half-integer ones on odd layers); the box is
not (its two parities' sets are centred half a spacing apart).

Then the mean maps ``A_p`` commute with the permutation representation ``Pi_g`` (``Pi_g e_x =
e_{g x}``), and so does the noise ``S_p(v)`` for a D4-invariant ``v``.  In the symmetry-adapted
basis ``U`` (orthonormal, grouped by irreducible representation: the four one-dimensional ``A1,
A2, B1, B2`` and the two rows ``E1, E2`` of the two-dimensional ``E``) such a map is block
diagonal, with the same block on ``E1`` and ``E2`` (Schur's lemma), so the stationary solve
(:func:`pipeline.model.exact.stationary`) works on five blocks of about ``n/8, n/8, n/8, n/8, n/4``
beads instead of one of ``n``.  ``U``'s columns come orbit by orbit from the projections
``P_chi = (1/8) sum_g chi(g) Pi_g``, ``P_E11 = (1/4) sum_g D_11(g) Pi_g`` and the partner map
``P_E21`` (``D(g)`` the 2 x 2 matrix of ``g``: the vector representation is ``E``).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from .lattice import Lattice

if TYPE_CHECKING:
    from scipy import sparse

D4_MATRICES = np.array([
    [[1, 0], [0, 1]], [[0, -1], [1, 0]], [[-1, 0], [0, -1]], [[0, 1], [-1, 0]],  # rotations
    [[-1, 0], [0, 1]], [[1, 0], [0, -1]], [[0, 1], [1, 0]], [[0, -1], [-1, 0]],  # mirrors
], dtype=float)
"""The eight elements of D4 as orthogonal 2 x 2 matrices acting on ``x - centre``."""

_DET = np.round(np.linalg.det(D4_MATRICES))
_AXIAL = np.where(D4_MATRICES[:, 0, 1] == 0, 1.0, -1.0)  # +1 on E, C2 and the axis mirrors
CHARACTERS = {"A1": np.ones(8), "A2": _DET, "B1": _AXIAL, "B2": _AXIAL * _DET}
"""Characters of D4's one-dimensional representations on :data:`D4_MATRICES`."""
BLOCKS = ("A1", "A2", "B1", "B2", "E")
"""The distinct blocks of a D4-invariant map; ``E`` stands for both of its rows."""


@dataclass(frozen=True)
class AdaptedBasis:
    """The symmetry-adapted basis of one layer parity (``n`` beads).

    ``columns[b]``: sparse ``n x m_b`` orthonormal columns of block ``b`` (``E1``, ``E2`` the two
    rows of ``E``, column ``k`` of ``E2`` the partner of column ``k`` of ``E1``); ``orbit``: each
    bead's orbit ``(n,)``; ``representative``: one bead per orbit."""

    columns: dict[str, sparse.csr_matrix]
    orbit: np.ndarray
    representative: np.ndarray
    rows: dict[str, tuple[np.ndarray, np.ndarray]]  # each block's columns by row (:func:`rows`)


def _positions_key(x: np.ndarray) -> list[tuple[float, float]]:
    return [tuple(r) for r in np.round(x, 6).tolist()]


def d4_permutations(lattice: Lattice) -> list[np.ndarray] | None:
    """``perm[p][g]``: the bead of parity ``p`` that bead ``i`` is mapped to by ``D4_MATRICES[g]``
    (``(8, n_p)`` per parity), or ``None`` where the lattice is not D4-symmetric (module doc)."""
    if lattice.d != 2 or not lattice.absorbing:
        return None
    P, sink = lattice.n_parity, lattice.n_sites
    pos = [lattice.positions[p, : int(lattice.n_active[p])] for p in range(P)]
    centre = pos[0].mean(axis=0)
    if any(np.abs(x.mean(axis=0) - centre).max() > 1e-9 for x in pos):
        return None
    perms = []
    for x in pos:
        index = {k: i for i, k in enumerate(_positions_key(x))}
        perm = np.empty((8, len(x)), dtype=np.int64)
        for g, M in enumerate(D4_MATRICES):
            keys = _positions_key((x - centre) @ M.T + centre)
            found = [index.get(k, -1) for k in keys]
            if min(found) < 0:
                return None
            perm[g] = found
        perms.append(perm)
    for p in range(P):
        n_src = int(lattice.n_active[p])
        tg = lattice.targets[p, :n_src]
        below = np.append(perms[(p + 1) % P], np.full((8, 1), sink), axis=1)  # the sink maps to itself
        for g in range(8):
            mapped = np.sort(below[g][np.where(tg < sink, tg, -1)], axis=1)  # g applied to j's supports
            moved = np.sort(tg[perms[p][g]], axis=1)  # the supports of g j
            if not np.array_equal(mapped, moved):
                return None
    return perms


def adapted_basis(perm: np.ndarray) -> AdaptedBasis:
    """The symmetry-adapted basis of one parity from its permutations ``(8, n)``."""
    from scipy import sparse

    n = perm.shape[1]
    orbit = np.full(n, -1, dtype=np.int64)
    reps = []
    cols: dict[str, list] = {b: [] for b in ("A1", "A2", "B1", "B2", "E1", "E2")}
    for i in range(n):
        if orbit[i] >= 0:
            continue
        sites = np.unique(perm[:, i])
        orbit[sites] = len(reps)
        reps.append(i)
        local = {s: k for k, s in enumerate(sites)}
        images = np.array([[local[s] for s in perm[:, x]] for x in sites])  # (k, 8): g x in local index
        k = len(sites)
        for b, chi in CHARACTERS.items():
            f = np.zeros(k)
            np.add.at(f, images[0], chi)
            norm = np.linalg.norm(f)
            if norm > 1e-9:
                cols[b].append((sites, f / norm))
        # E: the image of P_11 on this orbit, orthonormalised, and its partners under P_21
        P11 = np.zeros((k, k))
        for x in range(k):
            np.add.at(P11[:, x], images[x], D4_MATRICES[:, 0, 0] / 4)
        u, s, _ = np.linalg.svd(P11)
        for f in u[:, s > 1e-9].T:
            h = np.zeros(k)
            for g in range(8):
                h[images[:, g]] += D4_MATRICES[g, 1, 0] / 4 * f
            cols["E1"].append((sites, f))
            cols["E2"].append((sites, h))
    columns = {}
    for b, vecs in cols.items():
        beads = np.concatenate([s for s, _ in vecs]) if vecs else np.zeros(0, dtype=np.int64)
        vals = np.concatenate([f for _, f in vecs]) if vecs else np.zeros(0)
        ids = np.repeat(np.arange(len(vecs)), [len(s) for s, _ in vecs])
        U = sparse.csr_matrix((vals, (beads, ids)), shape=(n, len(vecs)))
        U.eliminate_zeros()
        columns[b] = U
    return AdaptedBasis(columns, orbit, np.array(reps, dtype=np.int64), {b: rows(C) for b, C in columns.items()})


def block(U_to: AdaptedBasis, M: sparse.spmatrix, U_from: AdaptedBasis, b: str) -> np.ndarray:
    """The dense block ``U_to[b]^T M U_from[b]`` of a D4-commuting map ``M`` (``E`` read on ``E1``)."""
    key = "E1" if b == "E" else b
    return (U_to.columns[key].T @ (M @ U_from.columns[key])).toarray()


def rows(C: sparse.spmatrix) -> tuple[np.ndarray, np.ndarray]:
    """Each row's nonzero columns and values, padded to the widest row (``(n, r)`` each): for a
    block of the adapted basis at most two (a bead lies in one orbit, which holds at most two
    basis vectors of a block), for a mean map ``N``."""
    C = C.tocsr()
    width = int(np.diff(C.indptr).max(initial=0))
    idx = np.zeros((C.shape[0], max(width, 1)), dtype=np.int64)
    val = np.zeros(idx.shape)
    for i in range(C.shape[0]):
        a, b = C.indptr[i], C.indptr[i + 1]
        idx[i, : b - a], val[i, : b - a] = C.indices[a:b], C.data[a:b]
    return idx, val


def _keys(b: str) -> tuple[str, ...]:
    return ("E1", "E2") if b == "E" else (b,)


def diagonal(U: AdaptedBasis, blocks: dict[str, np.ndarray]) -> np.ndarray:
    """``diag(K)`` of the invariant ``K`` whose blocks are ``blocks`` (``E`` counted on both rows)."""
    out = np.zeros(U.orbit.size)
    for b, Kb in blocks.items():
        for key in _keys(b):
            out += sandwich_diagonal(Kb, *U.rows[key])
    return out


def sandwich_diagonal(K: np.ndarray, idx: np.ndarray, val: np.ndarray) -> np.ndarray:
    """``diag(C K C^T)`` for ``C`` given by row (:func:`rows`): ``O(n r^2)``, no ``n x n`` product."""
    out = np.zeros(idx.shape[0])
    for s in range(idx.shape[1]):
        for t in range(idx.shape[1]):
            out += val[:, s] * val[:, t] * K[idx[:, s], idx[:, t]]
    return out


def assemble(U: AdaptedBasis, blocks: dict[str, np.ndarray]) -> np.ndarray:
    """The dense ``n x n`` matrix ``sum_b U_b K_b U_b^T`` (``E`` on both rows)."""
    from .exact_kernels import add_block

    n = U.orbit.size
    out = np.zeros((n, n))
    for b, Kb in blocks.items():
        for key in _keys(b):
            idx, val = U.rows[key]
            add_block(out, np.ascontiguousarray(Kb), idx, val)
    return out
