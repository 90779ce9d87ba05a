"""Exact first and second moments of the q-model: no Monte Carlo noise.

Derivation.  Write eq. 1 for one layer as ``w' = w0 1 + Q w`` with ``Q_ij = q_ij`` (bead ``j``
of layer t sends the fraction ``q_ij`` to bead ``i`` of layer t+1; the wall is dropped).  The
fractions of layer t are drawn after, and independently of, the weights of layer t, so with
``A = E[Q]`` (``A_ij = 1/N`` where ``j`` rests on ``i``), ``m = E[w]`` and the centred covariance
``K = E[w w^T] - m m^T``::

    m' = w0 1 + A m                                                   (first moments)
    E[q_ij q_kl] = E[q_ij] E[q_kl]                 for j != l   (different beads: independent)
    E[q_ij q_kj] = s2 (i = k)   or   s11 (i != k)  for one bead j sending to i and k
    K' = A K A^T + sum_j (K_jj + m_j^2) D_j                           (second moments)

where ``D_j`` is supported on the beads below ``j`` with ``(D_j)_ii = s2 - 1/N^2`` and
``(D_j)_ik = s11 - 1/N^2`` (``s2 = E[q^2]``, ``s11 = E[q_k q_l]``: :meth:`QDist.second_moments`).
``w0`` drops out of the centred recursion: a deterministic load adds no variance.  Working on
``K`` rather than ``E[w w^T]`` keeps the variance's precision when the mean is ``~L^2`` and the
variance ``~L^3``.  From ``(m, K)``: ``W = mean(m)`` (eq. c1), ``Delta W^2 = 1^T K 1 / n^2``,
mean local variance ``tr K / n``, nearest-neighbour covariance, absorbed weight ``= injected -
sum m``.

Stationary state (absorbing walls).  Over one period of the layer parities (two layers for the
alternating lattices, ``B = A_1 A_0``; one otherwise) the means solve the linear system
``(I - B) m = w0 (1 + A_1 1)``, and ``K`` the linear system ``(I - L) K = c`` with ``L`` the
linear part of the period map.  ``L = T + N`` with ``T(K) = B K B^T`` and ``N`` the (diagonal-
fed) noise part; ``B`` is symmetric here (``A_1 = A_0^T``), so ``(I - T)^{-1}`` is exact in the
eigenbasis of ``B``.  The noise is fed by the diagonals only, so the unknowns of the solve are
the diagonals of the stationary covariances at each parity (``sum_p n_p`` numbers; GMRES on
them converges in tens of iterations), ``K`` following from them in that eigenbasis.  This
avoids marching ~20 L^2 layers and the ``1e-16 L^2`` stall of time stepping near the fixed point.

Memory: ``K`` is ``n x n`` (``n`` beads per layer): every lattice and boundary in d = 1, and in
d = 2 up to ``n ~ 5000`` beads (L ~ 70; ``K`` then takes 200 MB).  The stationary state reaches
further where the lattice has structure: the box's mean maps are Kronecker products of two chain
maps, box3's and box4's of three and four (their product eigenbasis, :data:`MAX_SEPARABLE_SITES`;
:func:`_stationary_product`), the disk has the square's eight
symmetries (its adapted basis, :mod:`.symmetry`, :data:`MAX_SYMMETRIC_SITES`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import lru_cache
from typing import TYPE_CHECKING

import numpy as np

from . import symmetry
from .lattice import HYPERCUBES, Lattice
from .qdist import QDist
from .records import check_weights

if TYPE_CHECKING:
    from scipy import sparse

# SciPy's sparse module is imported where a solve runs: planning a sweep asks this module about
# reach and cost only, and loads neither it nor a compiler.

MAX_EXACT_SITES = 5000
MAX_SEPARABLE_SITES = 16384
"""Beads per layer up to which the stationary state of a separable lattice (the box, box3, box4:
their mean maps are Kronecker products of d chain maps) is solved in its product eigenbasis
(:func:`stationary`): ``O(n^2 d L)`` work, four ``n x n`` arrays at most (n = 16384: 2.1 GB each;
box L <= 128, box3 L <= 25, box4 L <= 11)."""
MAX_SYMMETRIC_SITES = 16000
"""Beads per layer up to which the stationary state of a D4-symmetric lattice (the disk, R <= 71)
is solved in its symmetry-adapted basis (:func:`_stationary_symmetric`): ``O(n^3 / 50)`` work, two
``n x n`` covariances at the end (R = 64: 1.3 GB each)."""


@dataclass(frozen=True)
class Moments:
    """Exact moments of one layer: ``mean`` ``(n,)`` and centred covariance ``cov`` ``(n, n)``."""

    depth: int
    mean: np.ndarray
    cov: np.ndarray
    absorbed: float  # mean cumulative absorbed weight (nan where not tracked)

    @property
    def mean_weight(self) -> float:
        """``W`` (eq. c1)."""
        return float(self.mean.mean())

    @property
    def weight_variance(self) -> float:
        """``Delta W^2``: variance of the spatially averaged weight."""
        n = self.mean.size
        return float(self.cov.sum() / n**2)

    @property
    def mean_local_variance(self) -> float:
        return float(np.trace(self.cov) / self.mean.size)

    @property
    def local_variance(self) -> np.ndarray:
        return np.diag(self.cov).copy()

    @property
    def nn_covariance(self) -> float:
        """Mean covariance of beads ``i`` and ``i + 1`` (array neighbours of one layer)."""
        return float(np.mean(np.diag(self.cov, 1))) if self.mean.size > 1 else math.nan

    @property
    def nn_correlation(self) -> float:
        d = np.diag(self.cov)
        c = np.diag(self.cov, 1)
        with np.errstate(invalid="ignore", divide="ignore"):
            return float(np.mean(c / np.sqrt(d[:-1] * d[1:])))


def mean_maps(lattice: Lattice) -> list[sparse.csr_matrix]:
    """``A_p = E[Q]`` for each layer parity: ``(A_p)_ij = 1/N`` where bead ``j`` rests on ``i``
    (sparse, ``n_{p+1} x n_p``; the wall is dropped)."""
    from scipy import sparse

    P, sink = lattice.n_parity, lattice.n_sites
    out = []
    for p in range(P):
        n_src, n_dst = int(lattice.n_active[p]), int(lattice.n_active[(p + 1) % P])
        tg = lattice.targets[p, :n_src]
        rows, cols = np.nonzero(tg < sink)
        out.append(sparse.csr_matrix((np.full(rows.size, 1.0 / lattice.N), (tg[rows, cols], rows)),
                                     shape=(n_dst, n_src)))
    return out


def period_map(A: list, n0: int, w0: float):
    """``(B, c)``: the means over one period of the layer parities, ``m(t + P) = c + B m(t)``
    (``B = A_{P-1} .. A_0`` sparse, ``c`` the grain weight carried down the period)."""
    from scipy import sparse

    B = sparse.identity(n0, format="csr")
    c = np.zeros(n0)
    for a in A:
        B = a @ B
        c = w0 + a @ c
    return B, c


def shift_offsets(lattice: Lattice) -> np.ndarray | None:
    """``offsets[p, s]`` (``P x N``) if, at every parity ``p``, bead ``k`` of the layer below rests
    on exactly the beads ``k + offsets[p, s]`` that lie in the layer, all layers having one width
    (the chains with walls), else ``None``.  Such a lattice's covariance marches by
    :func:`~.exact_kernels.shift_march` (contiguous reads: ~10x less time per layer)."""
    P, sink, N = lattice.n_parity, lattice.n_sites, lattice.N
    n = int(lattice.n_active[0])
    if any(int(lattice.n_active[p]) != n for p in range(P)) or not 2 <= N <= 4:
        return None
    out = []
    for p in range(P):
        tg = lattice.targets[p, :n]
        j, _ = np.nonzero(tg < sink)
        k = tg[tg < sink]
        offs = np.unique(j - k)
        if offs.size != N:
            return None
        want = np.arange(n)[:, None] + offs[None, :]
        inside = (want >= 0) & (want < n)
        edges = set(zip(k.tolist(), j.tolist()))  # (bead below, bead it rests on)
        expected = {(a, a + int(offs[c])) for a, c in zip(*np.nonzero(inside))}
        if len(edges) != k.size or edges != expected:
            return None
        out.append(offs)
    return np.array(out, dtype=np.int64)


def march_path(lattice: Lattice) -> str:
    """Which loop marches ``lattice``'s covariance (:meth:`LayerMaps.march`): ``pairs`` (two sources
    on one side, the parities on opposite sides: the chain with walls, two layers per pass, one
    triangle), ``shift`` (other :func:`shift_offsets` lattices: chain3 with walls, a full matrix
    and a second buffer) or ``general`` (a sparse layer step from Python)."""
    shifts = shift_offsets(lattice)
    if shifts is None:
        return "general"
    return "pairs" if _one_sided(shifts) else "shift"


def _one_sided(shifts: np.ndarray) -> bool:
    """Two sources per bead, both on one side at every parity: the march runs in place."""
    return shifts.shape[1] == 2 and all(o.max() <= 0 or o.min() >= 0 for o in shifts)


class LayerMaps:
    """The lattice's mean maps ``A_p`` (sparse, ``n_{p+1} x n_p``) and noise injection ``S_p``."""

    def __init__(self, lattice: Lattice, q_dist: QDist, max_sites: int = MAX_EXACT_SITES):
        if lattice.n_sites > max_sites:
            raise ValueError(f"exact moments need an n x n covariance; n = {lattice.n_sites} beads "
                             f"exceeds {max_sites} (~{max_sites**2 * 8 / 2**30:.1f} GiB)")
        self.lat = lattice
        N = lattice.N
        s2, s11 = q_dist.second_moments(N)
        self.d_diag, self.d_off = s2 - 1.0 / N**2, s11 - 1.0 / N**2
        P = lattice.n_parity
        self.n = [int(lattice.n_active[p]) for p in range(P)]
        self.A, self.pairs = mean_maps(lattice), []
        sink = lattice.n_sites
        for p in range(P):
            n_src = self.n[p]
            tg = lattice.targets[p, :n_src]
            # (source, target_a, target_b, weight) entries of S_p
            src, ta, tb, wt = [], [], [], []
            for j in range(n_src):
                t = [int(x) for x in tg[j] if x < sink]
                for a in t:
                    for b in t:
                        src.append(j), ta.append(a), tb.append(b)
                        wt.append(self.d_diag if a == b else self.d_off)
            self.pairs.append((np.array(src, dtype=np.int64), np.array(ta, dtype=np.int64),
                               np.array(tb, dtype=np.int64), np.array(wt)))
        # source beads of every bead below (for the Numba march), -1 padded
        self.sources = []
        for p in range(P):
            n_src, n_dst = self.n[p], self.n[(p + 1) % P]
            srcs = np.full((n_dst, N), -1, dtype=np.int64)
            fill = np.zeros(n_dst, dtype=np.int64)
            for j in range(n_src):
                for i in lattice.targets[p, j]:
                    if i < sink:
                        srcs[i, fill[i]] = j
                        fill[i] += 1
            self.sources.append(srcs)
        self.inv_n = 1.0 / N
        self._buffers: dict = {}
        self.shifts = shift_offsets(lattice)

    def march(self, p0: int, layers: int, m: np.ndarray, K: np.ndarray, w0: float):
        """``layers`` layers from parity ``p0``.  A lattice with :func:`shift_offsets` marches by
        shifts (:mod:`.exact_kernels`): the chain two layers per pass in place (``shift_march_pairs``,
        an odd layer by ``shift_march_in_place``), others with a second buffer (``shift_march``);
        any other lattice by :meth:`step`, layer by layer."""
        from .exact_kernels import mirror_triangle, shift_march, shift_march_in_place, shift_march_pairs

        if self.shifts is None or layers == 0:
            for t in range(layers):
                m, K = self.step((p0 + t) % len(self.n), m, K, w0)
            return m, K
        n, pad = self.n[0], int(np.abs(self.shifts).max())
        one_sided = _one_sided(self.shifts)
        if "shift" not in self._buffers:  # reused by every later call: no allocation per segment
            size = max(len(x[0]) for x in self.pairs)
            noise = [np.zeros((len(self.n), size), dtype=d) for d in (np.int64, np.int64, np.int64, float)]
            for p, entries in enumerate(self.pairs):
                for table, x in zip(noise, entries):
                    table[p, :x.size] = x
            counts = np.array([x[0].size for x in self.pairs], dtype=np.int64)
            Ks = [np.zeros((n + 2 * pad,) * 2) for _ in range(1 if one_sided else 2)]
            self._buffers["shift"] = (Ks, [np.zeros(n + 2 * pad) for _ in range(2)], noise, counts)
        Ks, ms, (pj, pa, pb, pw), counts = self._buffers["shift"]
        inner = slice(pad, pad + n)
        Ks[0][inner, inner], ms[0][inner] = K, m
        if one_sided:
            Kr = Ks[0]
            P = len(self.n)
            a, b = self.shifts[0], self.shifts[-1]
            opposite = P == 2 and ((a.max() <= 0 <= b.min()) or (b.max() <= 0 <= a.min()))
            pairs = layers // 2 if opposite else 0  # the two parities' sources on opposite sides
            mr = ms[0]
            if pairs:
                d = 1 if self.shifts[p0].max() <= 0 else -1  # the rows' direction: the triangle made
                if ("rows", d) not in self._buffers:  # that triangle's noise entries by row
                    keep = [d * (x[2] - x[1]) >= 0 for x in self.pairs]
                    order = [np.argsort(x[1][k], kind="stable") for x, k in zip(self.pairs, keep)]
                    row_start = np.array([np.searchsorted(x[1][k][o], np.arange(n + 1))
                                          for x, k, o in zip(self.pairs, keep, order)])
                    by_row = [np.zeros_like(t) for t in (pj, pb, pw)]
                    for q, (x, k, o) in enumerate(zip(self.pairs, keep, order)):
                        for table, src in zip(by_row, (x[0], x[2], x[3])):
                            table[q, :o.size] = src[k][o]
                    self._buffers["rows", d] = (row_start, *by_row)
                if "ring" not in self._buffers:
                    self._buffers["ring"] = (np.zeros(n + 2 * pad), np.zeros(n + 2 * pad), np.zeros((2, n + 2 * pad)))
                row_start, rj, rb, rw = self._buffers["rows", d]
                m1, m2, ring = self._buffers["ring"]
                mr = shift_march_pairs(Kr, mr, m1, m2, np.empty(n), np.empty(n), ring, self.shifts, row_start,
                                        rj, rb, rw, pad, n, float(w0), self.inv_n, p0, pairs)
                mirror_triangle(Kr, pad, n, d == 1)
            if layers % 2 or not pairs:
                other = ms[1] if mr is ms[0] else ms[0]
                mr = shift_march_in_place(Kr, mr, other, np.empty(n), np.empty(n), self.shifts, pj, pa, pb, pw,
                                           counts, pad, n, float(w0), self.inv_n, (p0 + 2 * pairs) % P,
                                           layers - 2 * pairs)
        else:
            Kr, _, mr, _ = shift_march(Ks[0], Ks[1], ms[0], ms[1], self.shifts, pj, pa, pb, pw, counts, pad,
                                        n, float(w0), self.inv_n, p0, layers)
        return mr[inner].copy(), Kr[inner, inner].copy()

    def noise(self, p: int, v: np.ndarray) -> np.ndarray:
        """``S_p(v) = sum_j v_j D_j`` as a dense ``n_{p+1} x n_{p+1}`` matrix."""
        return self.sparse_noise(p, v).toarray()

    def sparse_noise(self, p: int, v: np.ndarray) -> sparse.csr_matrix:
        """``S_p(v)`` as a sparse matrix (each bead's entries summed)."""
        from scipy import sparse

        src, ta, tb, wt = self.pairs[p]
        n_dst = self.n[(p + 1) % len(self.n)]
        return sparse.csr_matrix((wt * v[src], (ta, tb)), shape=(n_dst, n_dst))

    def step(self, p: int, m: np.ndarray, K: np.ndarray, w0: float):
        """One layer of parity ``p``: ``(m, K) -> (m', K')`` (Numba, ``O(n^2 N)``)."""
        from .exact_kernels import covariance_step

        n_dst = self.n[(p + 1) % len(self.n)]
        key = (n_dst, K.shape[0])
        if key not in self._buffers:  # reused layer after layer: no allocation in the march
            self._buffers[key] = (np.empty((n_dst, K.shape[0])), np.empty((K.shape[0], n_dst)))
        scratch, scratch_t = self._buffers[key]
        out = np.empty((n_dst, n_dst))
        pj, pa, pb, pw = self.pairs[p]
        covariance_step(np.ascontiguousarray(K), m, self.sources[p], self.inv_n, pj, pa, pb, pw,
                         out, scratch, scratch_t)
        return w0 + self.A[p] @ m, out


def _initial(lattice: Lattice, w0: float, initial_mean, initial_cov):
    n = int(lattice.n_active[0])
    m = np.full(n, float(w0)) if initial_mean is None else np.asarray(initial_mean, dtype=float).copy()
    K = np.zeros((n, n)) if initial_cov is None else np.asarray(initial_cov, dtype=float).copy()
    if m.shape != (n,) or K.shape != (n, n):
        raise ValueError(f"initial moments must have shapes ({n},) and ({n}, {n})")
    return m, K


def transient(lattice: Lattice, q_dist: QDist, w0: float, depths, *, initial_mean=None,
              initial_cov=None) -> list[Moments]:
    """Exact moments at each of ``depths`` (layers), marching the recursion layer by layer.

    Cost ``O(n^2 N^2)`` per layer with the banded maps (dense BLAS here; see the module doc).
    ``initial_mean`` / ``initial_cov``: moments of the top layer (default ``w0``, no variance).
    """
    depths = sorted(set(int(t) for t in depths))
    if depths and depths[0] < 0:
        raise ValueError("depths must be >= 0")
    if initial_mean is None:
        check_weights(lattice, w0, max(depths, default=0))
    layers = LayerMaps(lattice, q_dist)
    m, K = _initial(lattice, w0, initial_mean, initial_cov)
    injected = m.sum()
    out = []
    t = 0
    P = lattice.n_parity
    for target in depths:
        if target > t:
            m, K = layers.march(t % P, target - t, m, K, w0)
            periods, rest = divmod(target - t, P)  # beads that got w0: layer u + 1 has parity (u + 1) % P
            injected += w0 * (periods * sum(layers.n) + sum(layers.n[(t + 1 + u) % P] for u in range(rest)))
            t = target
        out.append(Moments(t, m.copy(), K.copy(), float(injected - m.sum())))
    return out


def mean_transient(lattice: Lattice, w0: float, depths) -> list[tuple[int, np.ndarray, float]]:
    """``(depth, mean profile, mean absorbed)`` at each of ``depths``: the first moments alone,
    ``m' = w0 + A m``, at ``O(n N)`` per layer (no covariance)."""
    depths = sorted(set(int(t) for t in depths))
    check_weights(lattice, w0, max(depths, default=0))
    A = mean_maps(lattice)
    P = lattice.n_parity
    m = np.full(int(lattice.n_active[0]), float(w0))
    injected = m.sum()
    out, t = [], 0
    for target in depths:
        while t < target:
            m = w0 + A[t % P] @ m
            injected += w0 * m.size
            t += 1
        out.append((t, m.copy(), float(injected - m.sum())))
    return out


def stationary(lattice: Lattice, q_dist: QDist, w0: float, *, rtol: float = 1e-13,
               structure: bool = True) -> list[Moments]:
    """The stationary state with absorbing walls: one :class:`Moments` per layer parity.

    Direct solves (see the module doc); ``depth`` is the parity and ``absorbed`` the mean load
    absorbed per layer of that parity.  ``structure=False`` takes the general solve even where
    the box's product eigenbasis or the disk's symmetries apply (benchmarks compare with it).
    """

    if not lattice.absorbing:
        raise ValueError("no stationary state with periodic boundaries (W grows as w0 (t + 1))")
    check_weights(lattice, w0, math.inf)
    factors = separable_factors(lattice) if structure else None
    perms = _d4_permutations(lattice.name, lattice.L, tuple(lattice.boundary)) if structure and not factors else None
    layers = LayerMaps(lattice, q_dist, max_sites(lattice, True) if structure else MAX_EXACT_SITES)
    if factors:
        return (_stationary_separable if len(factors[0]) == 2 else _stationary_product)(layers, factors, w0, rtol)
    if perms is not None:
        return _stationary_symmetric(layers, perms, w0, rtol)
    P = lattice.n_parity
    A = layers.A
    n0 = layers.n[0]
    # period map of the means: m -> w0 (1 + A_{P-1} 1 ...) + B m
    B, c = period_map(A, n0, w0)
    m0 = np.linalg.solve(np.eye(n0) - B.toarray(), c)
    means = [m0]
    for p in range(P - 1):
        means.append(w0 + A[p] @ means[-1])

    # The noise enters only through the diagonals v_p of the covariances at each parity of
    # the cycle, so solve for those (sum_p n_p unknowns) instead of for K (n^2 unknowns):
    #   K_0 = (I - T)^{-1} R(v),  R(v) = sum_p (A_{P-1}..A_{p+1}) S_p(v_p + m_p^2) (...)^T,
    #   K_p = A_{p-1} K_{p-1} A_{p-1}^T + S_{p-1}(v_{p-1} + m_{p-1}^2),  v_p = diag K_p.
    Bd = B.toarray()
    lam, V = np.linalg.eigh(0.5 * (Bd + Bd.T))
    H = 1.0 / (1.0 - np.outer(lam, lam))
    sizes = [layers.n[p] for p in range(P)]
    offsets = np.concatenate([[0], np.cumsum(sizes)])

    def propagate(X: np.ndarray, p_from: int) -> np.ndarray:
        for q in range(p_from, P):
            X = A[q] @ (A[q] @ X).T
        return X

    def cycle(v: np.ndarray, with_source: bool) -> tuple[list[np.ndarray], np.ndarray]:
        """Covariances at each parity of the stationary cycle, given the diagonals ``v``."""
        vs = [v[offsets[p]:offsets[p + 1]] + (means[p] ** 2 if with_source else 0.0) for p in range(P)]
        R = np.zeros((n0, n0))
        for p in range(P):
            R += propagate(layers.noise(p, vs[p]), p + 1)
        K0 = V @ ((V.T @ R @ V) * H) @ V.T
        Ks = [0.5 * (K0 + K0.T)]
        for p in range(P - 1):
            Kp = A[p] @ (A[p] @ Ks[-1]).T
            Ks.append(0.5 * (Kp + Kp.T) + layers.noise(p, vs[p]))
        return Ks, np.concatenate([np.diag(K) for K in Ks])

    v = _solve_diagonals(cycle, offsets[-1], rtol)
    return _cycle_moments(means, cycle(v, True)[0], layers, w0)


def _stationary_symmetric(layers: "LayerMaps", perms, w0: float, rtol: float) -> list[Moments]:
    """:func:`stationary` for a D4-symmetric lattice (the disk): the same cycle and GMRES on the
    diagonals, in the symmetry-adapted basis (:mod:`.symmetry`), where every map of the cycle is
    five dense blocks of about ``n/8 .. n/4`` beads; the unknowns are the diagonals on one bead
    per orbit (the stationary state is D4-invariant).  ``O(n^3 / 50)`` work, the full ``K`` only at
    the end."""
    from .exact_kernels import symmetrise

    A, P = layers.A, len(layers.n)
    U = [symmetry.adapted_basis(perms[p]) for p in range(P)]
    Ab = [{b: symmetry.block(U[(p + 1) % P], A[p], U[p], b) for b in symmetry.BLOCKS} for p in range(P)]
    eig, H = {}, {}
    for b in symmetry.BLOCKS:
        Bb = np.eye(Ab[0][b].shape[1])
        for p in range(P):
            Bb = Ab[p][b] @ Bb
        lam, V = np.linalg.eigh(0.5 * (Bb + Bb.T))
        eig[b], H[b] = (lam, V), 1.0 / (1.0 - np.outer(lam, lam))
    # the means are invariant: the A1 block alone
    c = np.zeros(layers.n[0])
    for p in range(P):
        c = w0 + A[p] @ c
    lam, V = eig["A1"]
    C = U[0].columns["A1"]
    means = [C @ (V @ ((V.T @ (C.T @ c)) / (1.0 - lam)))]
    for p in range(P - 1):
        means.append(w0 + A[p] @ means[-1])
    reps = [u.representative for u in U]
    sizes = [r.size for r in reps]
    offsets = np.concatenate([[0], np.cumsum(sizes)])

    def noise_blocks(p: int, v: np.ndarray) -> dict[str, np.ndarray]:
        S = layers.sparse_noise(p, v)
        return {b: symmetry.block(U[(p + 1) % P], S, U[(p + 1) % P], b) for b in symmetry.BLOCKS}

    def cycle(v: np.ndarray, with_source: bool) -> tuple[list[dict], np.ndarray]:
        vs = [v[offsets[p]:offsets[p + 1]][U[p].orbit] + (means[p] ** 2 if with_source else 0.0) for p in range(P)]
        S = [noise_blocks(p, vs[p]) for p in range(P)]
        Ks = [{}]
        for b in symmetry.BLOCKS:
            R = np.zeros_like(H[b])
            for p in range(P):
                X = S[p][b]
                for q in range(p + 1, P):
                    X = Ab[q][b] @ X @ Ab[q][b].T
                R += X
            lam, V = eig[b]
            K0 = V @ ((V.T @ R @ V) * H[b]) @ V.T
            Ks[0][b] = 0.5 * (K0 + K0.T)
        for p in range(P - 1):
            Ks.append({b: Ab[p][b] @ Ks[p][b] @ Ab[p][b].T + S[p][b] for b in symmetry.BLOCKS})
        diags = [symmetry.diagonal(U[p], Ks[p])[reps[p]] for p in range(P)]
        return Ks, np.concatenate(diags)

    v = _solve_diagonals(cycle, offsets[-1], rtol)
    blocks = cycle(v, True)[0]
    covariances = []
    for p in range(P):
        K = symmetry.assemble(U[p], blocks[p])
        symmetrise(K)
        covariances.append(K)
        blocks[p] = None
    return _cycle_moments(means, covariances, layers, w0)


def _solve_diagonals(cycle, n: int, rtol: float) -> np.ndarray:
    """The stationary diagonals ``v = diag(cycle(v))`` (``n`` unknowns), by GMRES."""
    from scipy.sparse import linalg as spla

    _, rhs = cycle(np.zeros(n), True)
    op = spla.LinearOperator((n, n), matvec=lambda v: v - cycle(v, False)[1], dtype=float)
    v, info = spla.gmres(op, rhs, x0=rhs, rtol=rtol, atol=0.0, restart=200, maxiter=20)
    if info != 0:
        raise RuntimeError(f"stationary covariance solve did not converge (gmres info {info})")
    return v


def _cycle_moments(means, covariances, layers: "LayerMaps", w0: float) -> list[Moments]:
    """One :class:`Moments` per parity; ``absorbed``: the mean load absorbed per layer of that
    parity, what comes in (``w0 n``) minus what stays."""
    P = len(means)
    res = []
    for p in range(P):
        q = (p + 1) % P
        absorbed = float(means[p].sum() + w0 * layers.n[q] - means[q].sum())
        res.append(Moments(p, means[p], covariances[p], absorbed))
    return res


def site_limit(name: str, no_march: bool) -> int:
    """:func:`max_sites` from the lattice's name alone (no arrays built): for refusing a size
    before its lattice is allocated (``exact --L 1e9`` allocated 7.45 GiB first)."""
    if no_march and name in ("box", "box3", "box4"):
        return MAX_SEPARABLE_SITES
    if no_march and name == "disk":
        return MAX_SYMMETRIC_SITES
    return MAX_EXACT_SITES


def max_sites(lattice: Lattice, no_march: bool) -> int:
    """Beads per layer up to which the exact method takes this lattice.  Without the covariance
    march (``no_march``: the stationary state and the means, which march only ``m``), a separable
    lattice reaches :data:`MAX_SEPARABLE_SITES` and a D4-symmetric one :data:`MAX_SYMMETRIC_SITES`;
    everything else stops at :data:`MAX_EXACT_SITES`."""
    if no_march and separable_factors(lattice) is not None:
        return MAX_SEPARABLE_SITES
    if no_march and d4_symmetric(lattice):
        return MAX_SYMMETRIC_SITES
    return MAX_EXACT_SITES


def d4_symmetric(lattice: Lattice) -> bool:
    """Whether the stationary solve runs in the D4-adapted basis (:mod:`.symmetry`: the disk)."""
    return _d4_permutations(lattice.name, lattice.L, tuple(lattice.boundary)) is not None


@lru_cache(maxsize=16)  # the planner asks once per scene and point; the lattice is rebuilt from the same key
def _d4_permutations(name: str, L: int, boundary: tuple[str, ...]):
    from .lattice import make_lattice

    return symmetry.d4_permutations(make_lattice(name, L, boundary))


def separable_factors(lattice: Lattice) -> list[tuple[np.ndarray, ...]] | None:
    """For the box and its hypercubic silos (every axis a chain), the chain maps ``(A_x, A_y, ...)``
    of each parity with ``A_p = A_x (x) A_y (x) ...`` exactly (checked), else ``None``."""
    if lattice.name not in ("box", "box3", "box4") or lattice.n_parity != 2:
        return None
    if lattice.name == "box":
        return _box_factors(lattice.L, tuple(lattice.boundary))
    return _hypercube_factors(lattice.name, lattice.L, tuple(lattice.boundary))


@lru_cache(maxsize=16)
def _hypercube_factors(name: str, L: int, boundary: tuple[str, ...]):
    """:func:`separable_factors` of ``box3``/``box4``: one chain map per axis and parity."""
    from scipy import sparse
    from .lattice import make_lattice

    d = HYPERCUBES[name]
    per_axis = boundary * d if len(boundary) == 1 else boundary
    chains = [mean_maps(make_lattice("chain", L, b)) for b in per_axis]
    A = mean_maps(make_lattice(name, L, boundary))
    out = []
    for p in range(2):
        K = chains[0][p]
        for c in chains[1:]:
            K = sparse.kron(K, c[p], format="csr")
        if K.shape != A[p].shape or abs(K - A[p]).max() > 0:
            return None
        out.append(tuple(c[p].toarray() for c in chains))
    return out


@lru_cache(maxsize=16)  # the planner asks once per scene and point; the lattice is rebuilt from the same key
def _box_factors(L: int, boundary: tuple[str, ...]):
    from scipy import sparse
    from .lattice import make_lattice

    lattice = make_lattice("box", L, boundary)
    bx, by = (boundary * 2)[:2] if len(boundary) == 1 else boundary[:2]
    Ax, Ay = mean_maps(make_lattice("chain", L, bx)), mean_maps(make_lattice("chain", L, by))
    A = mean_maps(lattice)
    out = []
    for p in range(2):
        K = sparse.kron(Ax[p], Ay[p], format="csr")
        if K.shape != A[p].shape or abs(K - A[p]).max() > 0:
            return None
        out.append((Ax[p].toarray(), Ay[p].toarray()))
    return out


def _left_kron(X: np.ndarray, U: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``(U (x) W)^T X`` for ``X`` ``(nx ny, m)``: one wide BLAS product per factor on reshaped
    views (the rows of ``X`` seen as ``(nx, ny)``)."""
    nx, ny = U.shape[0], W.shape[0]
    m = X.shape[1]
    Z = (U.T @ np.ascontiguousarray(X).reshape(nx, ny * m)).reshape(nx, ny, m)
    return np.matmul(W.T, Z).reshape(nx * ny, m)


def _to_basis(X: np.ndarray, U: np.ndarray, W: np.ndarray) -> np.ndarray:
    """``(U (x) W)^T X (U (x) W)`` for a symmetric ``X`` ``(nx ny, nx ny)`` (``O(n^2.5)``
    instead of ``O(n^3)``): the left product twice, with one transposed copy between (wide
    products run at BLAS speed, tall ones on this layout did not: 0.45 s against 0.08 s at
    L = 64)."""
    return _left_kron(np.ascontiguousarray(_left_kron(X, U, W).T), U, W)


def _stationary_separable(layers: "LayerMaps", factors, w0: float, rtol: float) -> list[Moments]:
    """:func:`stationary` for a separable lattice: the period map ``B = B_x (x) B_y`` has the
    eigenbasis ``V_x (x) V_y`` (each ``B_.`` symmetric), so every solve in it is a division and
    every change of basis four small matrix products; the same unknowns (the diagonals) and the
    same GMRES as the general path."""
    from .exact_kernels import divide_by_one_minus_outer, symmetrise

    A = layers.A
    P = 2
    Bx = factors[1][0] @ factors[0][0]
    By = factors[1][1] @ factors[0][1]
    lx, Vx = np.linalg.eigh(0.5 * (Bx + Bx.T))
    ly, Vy = np.linalg.eigh(0.5 * (By + By.T))
    lam = np.outer(lx, ly).ravel()  # eigenvalues of B, in the order of V_x (x) V_y
    nx, ny = lx.size, ly.size
    c = w0 + A[1] @ np.full(layers.n[1], float(w0))  # one period of the sources from m = 0
    ct = (Vx.T @ c.reshape(nx, ny) @ Vy).ravel() / (1.0 - lam)
    m0 = (Vx @ ct.reshape(nx, ny) @ Vy.T).ravel()
    means = [m0, w0 + A[0] @ m0]
    sizes = [layers.n[p] for p in range(P)]
    offsets = np.concatenate([[0], np.cumsum(sizes)])
    AVx, AVy = factors[0][0] @ Vx, factors[0][1] @ Vy  # A_0 M = (A_x V_x) (x) (A_y V_y)
    basis = {"M": np.kron(Vx, Vy)}  # the eigenbasis itself, dropped before the final K's are made

    def kron_diagonal(Z: np.ndarray, U: np.ndarray, W: np.ndarray) -> np.ndarray:
        """``diag(Z (U (x) W)^T)``: row ``(i, j)`` of ``Z`` against ``U[i] (x) W[j]``, ``O(n^2)``."""
        T = np.einsum("ijcd,jd->ijc", Z.reshape(nx, ny, nx, ny), W)
        return np.einsum("ijc,ic->ij", T, U).ravel()

    def cycle(v: np.ndarray, with_source: bool, final: bool = False) -> tuple[list[np.ndarray], np.ndarray]:
        """As in :func:`stationary`, with ``K_0 = M Y M^T`` and ``K_1 = G Y G^T + S_0`` (``G = A_0 M``),
        ``Y = (M^T R M) / (1 - lam lam^T)``: the noise ``R`` and its propagation stay sparse
        (``M^T R M`` is one Kronecker product after the sparse ``R M``), and the iterations read
        only the diagonals, ``diag(M Y M^T)`` and ``diag(G Y G^T)``, each one Kronecker product
        and an ``O(n^2)`` contraction.  At most four ``n x n`` arrays at once (L = 128: 8.6 GB).
        The ``final`` call (once) makes ``K_0`` and ``K_1 = A_0 K_0 A_0^T + S_0`` themselves,
        symmetrised in place, after dropping ``M``."""
        vs = [v[offsets[p]:offsets[p + 1]] + (means[p] ** 2 if with_source else 0.0) for p in range(P)]
        S0 = layers.sparse_noise(0, vs[0])
        R = layers.sparse_noise(1, vs[1]) + A[1] @ S0 @ A[1].T
        Y = _left_kron(R @ basis["M"], Vx, Vy)
        divide_by_one_minus_outer(Y, lam)
        if not final:
            d0 = kron_diagonal(_left_kron(Y, Vx.T, Vy.T), Vx, Vy)
            d1 = kron_diagonal(_left_kron(Y, AVx.T, AVy.T), AVx, AVy) + S0.diagonal()
            return [], np.concatenate([d0, d1])
        del basis["M"]
        K0 = _to_basis(Y, Vx.T, Vy.T)
        del Y
        symmetrise(K0)
        K1 = _to_basis(K0, factors[0][0].T, factors[0][1].T)  # A_0 K_0 A_0^T
        return _last_cycle(K0, K1, S0)

    v = _solve_diagonals(cycle, offsets[-1], rtol)
    return _cycle_moments(means, cycle(v, True, final=True)[0], layers, w0)


def _last_cycle(K0: np.ndarray, K1: np.ndarray, S0) -> tuple[list[np.ndarray], np.ndarray]:
    """The stationary cycle's covariances ``[K_0, K_1]`` and their diagonals, from ``K_0`` and
    ``K_1 = A_0 K_0 A_0^T`` (symmetrised here, in place) plus the sparse noise ``S_0``."""
    from .exact_kernels import symmetrise

    symmetrise(K1)
    S = S0.tocoo()
    np.add.at(K1, (S.row, S.col), S.data)
    return [K0, K1], np.concatenate([np.diag(K0), np.diag(K1)])


def _kron_left(X: np.ndarray, Us) -> np.ndarray:
    """``(U_0 (x) U_1 (x) ...)^T X`` for ``X`` ``(n_0 n_1 ..., m)``: one product per factor, along its
    axis of the rows of ``X`` seen as ``(n_0, n_1, ...)`` (:func:`_left_kron` in d factors)."""
    m = X.shape[1]
    Z = Us[0].T @ np.ascontiguousarray(X).reshape(Us[0].shape[0], -1)
    lead = Us[0].shape[1]
    for U in Us[1:]:
        Z = np.matmul(U.T, Z.reshape(lead, U.shape[0], -1))
        lead *= U.shape[1]
    return Z.reshape(-1, m)


def _kron_diagonal(Z: np.ndarray, Us) -> np.ndarray:
    """``diag(Z (U_0 (x) U_1 (x) ...)^T)``: row ``(i_0, i_1, ...)`` of ``Z`` against ``U_0[i_0] (x) U_1[i_1]
    (x) ...``, contracting one axis at a time (``O(n^2 d n_a)``)."""
    d = len(Us)
    rows, cols = "ijkl"[:d], "cdef"[:d]
    T = Z.reshape(*(U.shape[0] for U in Us), *(U.shape[1] for U in Us))
    for a in range(d - 1, -1, -1):
        T = np.einsum(f"{rows}{cols[:a + 1]},{rows[a]}{cols[a]}->{rows}{cols[:a]}", T, Us[a])
    return T.ravel()


def _stationary_product(layers: "LayerMaps", factors, w0: float, rtol: float) -> list[Moments]:
    """:func:`stationary` of a hypercubic silo (``box3``, ``box4``): as :func:`_stationary_separable`
    in d factors, the period map ``B = B_0 (x) B_1 (x) ...`` diagonal in ``V_0 (x) V_1 (x) ...``, so
    every change of basis is d small products per row block (``O(d n^2 L)`` instead of ``O(n^3)``).
    The same unknowns (the diagonals), GMRES and final step as the box's."""
    from functools import reduce

    from .exact_kernels import divide_by_one_minus_outer, symmetrise

    A = layers.A
    P, d = 2, len(factors[0])
    eigen = [np.linalg.eigh(0.5 * (B + B.T)) for B in (factors[1][a] @ factors[0][a] for a in range(d))]
    Vs = [V for _, V in eigen]
    VsT = [V.T for V in Vs]
    lam = reduce(np.multiply.outer, [lv for lv, _ in eigen]).ravel()  # in the order of V_0 (x) V_1 ...
    c = w0 + A[1] @ np.full(layers.n[1], float(w0))  # one period of the sources from m = 0
    m0 = _kron_left((_kron_left(c[:, None], Vs)[:, 0] / (1.0 - lam))[:, None], VsT)[:, 0]
    means = [m0, w0 + A[0] @ m0]
    offsets = np.concatenate([[0], np.cumsum([layers.n[p] for p in range(P)])])
    AVs = [factors[0][a] @ Vs[a] for a in range(d)]  # A_0 M = (A_0 V_0) (x) (A_1 V_1) ...

    def cycle(v: np.ndarray, with_source: bool, final: bool = False) -> tuple[list[np.ndarray], np.ndarray]:
        vs = [v[offsets[p]:offsets[p + 1]] + (means[p] ** 2 if with_source else 0.0) for p in range(P)]
        S0 = layers.sparse_noise(0, vs[0])
        R = layers.sparse_noise(1, vs[1]) + A[1] @ S0 @ A[1].T
        # M^T R M by the factors (2 d BLAS products on R made dense) rather than the sparse R times
        # the dense M: R has 3^d entries a row (81 in d = 4), and csr times dense is scalar code
        # (box4 L = 7: 11 of 17 s before)
        Y = _kron_left(np.ascontiguousarray(_kron_left(R.toarray(), Vs).T), Vs)
        divide_by_one_minus_outer(Y, lam)
        if not final:
            d0 = _kron_diagonal(_kron_left(Y, VsT), Vs)
            d1 = _kron_diagonal(_kron_left(Y, [G.T for G in AVs]), AVs) + S0.diagonal()
            return [], np.concatenate([d0, d1])
        K0 = _kron_left(np.ascontiguousarray(_kron_left(Y, VsT).T), VsT)  # M Y M^T
        del Y
        symmetrise(K0)
        A0T = [F.T for F in factors[0]]
        K1 = _kron_left(np.ascontiguousarray(_kron_left(K0, A0T).T), A0T)  # A_0 K_0 A_0^T
        return _last_cycle(K0, K1, S0)

    v = _solve_diagonals(cycle, offsets[-1], rtol)
    return _cycle_moments(means, cycle(v, True, final=True)[0], layers, w0)


def mean_at_depths(lattice: Lattice, w0: float, depths, max_dense: int = 2500) -> list[tuple[int, np.ndarray, float]]:
    """:func:`mean_transient` at any depths in ``O(n^2)`` each, from the eigenbasis of the period map.

    With absorbing walls the means over one period of the parities obey
    ``m(P k) = m_s + B^k (m(0) - m_s)`` (``B = A_{P-1} .. A_0`` symmetric, ``m_s`` its fixed point),
    so a depth costs one product with ``V diag(lambda^k) V^T`` instead of ``t`` layers.  Periodic
    lattices and layers of more than ``max_dense`` beads go through the layer march instead.
    """

    depths = sorted(set(int(t) for t in depths))
    n0 = int(lattice.n_active[0])
    if not lattice.absorbing or n0 > max_dense or not depths:
        return mean_transient(lattice, w0, depths)
    A = mean_maps(lattice)
    P = lattice.n_parity
    B, c = period_map(A, n0, w0)
    Bd = B.toarray()
    lam, V = np.linalg.eigh(0.5 * (Bd + Bd.T))
    m_s = V @ ((V.T @ c) / (1.0 - lam))
    m0 = np.full(n0, float(w0))
    coef = V.T @ (m0 - m_s)
    injected_per_period = w0 * sum(int(lattice.n_active[(p + 1) % P]) for p in range(P))
    out = []
    for t in depths:
        k, r = divmod(t, P)
        m = m_s + V @ (lam**k * coef)
        injected = m0.sum() + k * injected_per_period
        for p in range(r):
            m = w0 + A[p] @ m
            injected += w0 * m.size
        out.append((t, m, float(injected - m.sum())))
    return out


def stationary_mean(lattice: Lattice, w0: float) -> list[np.ndarray]:
    """The stationary mean profile ``m_p`` of each layer parity with absorbing walls (weights in
    the unit of ``w0``): the fixed point of the period map ``(I - B) m_0 = c`` (module doc), one
    sparse solve; ``m_{p+1} = w0 + A_p m_p``.  The starting layer of a Monte Carlo run that starts
    stationary in the mean (:func:`stationary_start_depth`)."""
    from scipy import sparse
    from scipy.sparse import linalg as spla

    if not lattice.absorbing:
        raise ValueError("no stationary mean with periodic boundaries (W grows as w0 (t + 1))")
    A = mean_maps(lattice)
    n0 = int(lattice.n_active[0])
    B, c = period_map(A, n0, w0)
    m = [np.asarray(spla.spsolve((sparse.identity(n0, format="csc") - B).tocsc(), c), dtype=float)]
    for p in range(lattice.n_parity - 1):
        m.append(w0 + A[p] @ m[-1])
    return m


def stationary_start_depth(lattice: Lattice, q_dist: QDist, tolerance: float, horizon: float) -> float | None:
    """Depth (layers) from which a run whose top layer is the stationary mean (:func:`stationary_mean`,
    no variance) has every tracked second moment within ``tolerance`` (relative) of the stationary
    state: ``Delta W^2`` and the mean local variance, at every later depth up to ``horizon``;
    ``None`` if not within ``horizon``.

    The mean is then stationary at every depth (the first moments are linear), so only the
    covariance relaxes, ``E' = A E A^T + S(diag E)`` for its deficit ``E``: about twice as fast
    as the mean from an empty top layer (``tau / 2`` per e-fold, ``tau`` the slowest mode's depth)
    for weak noise, as slowly as the mean where ``S`` feeds the diagonal back at full strength
    (``singular`` q: ``E[q^2] = E[q]``).  Dense ``O(n^2)`` numpy per layer: for the small
    lattices the planner probes (:data:`pipeline.plan.START_PROBE_SIZE`)."""
    from scipy import sparse

    P = lattice.n_parity
    st = stationary(lattice, q_dist, 1.0, structure=False)
    layers = LayerMaps(lattice, q_dist)
    A = [a.toarray() for a in layers.A]
    noise = []  # S_p as a sparse (n'^2 x n) matrix acting on the source diagonal
    for p in range(P):
        src, ta, tb, wt = layers.pairs[p]
        n_dst = layers.n[(p + 1) % P]
        noise.append(sparse.csr_matrix((wt, (ta * n_dst + tb, src)), shape=(n_dst * n_dst, layers.n[p])))
    target_dw2 = [float(x.cov.sum()) for x in st]
    target_loc = [float(np.trace(x.cov)) for x in st]
    m = [x.mean for x in st]
    K = np.zeros((layers.n[0], layers.n[0]))
    last_out, t = 0, 0
    while t < horizon:
        p = t % P
        if target_dw2[p] > 0 and target_loc[p] > 0:
            dev = max(abs(K.sum() / target_dw2[p] - 1.0), abs(np.trace(K) / target_loc[p] - 1.0))
            if dev > tolerance:
                last_out = t + 1
        elif np.any(K):
            last_out = t + 1
        n_dst = layers.n[(p + 1) % P]
        K = A[p] @ K @ A[p].T + (noise[p] @ (np.diag(K) + m[p] ** 2)).reshape(n_dst, n_dst)
        t += 1
    return float(last_out) if last_out < horizon - P else None


def slowest_mode_depth(lattice: Lattice) -> float:
    """``tau_1``: layers per e-fold of the slowest mode of the mean with absorbing walls, exact
    for the lattice (``-P / ln lambda_1`` of the period map; chain: ``-1 / ln cos(pi / (2L + 1))``,
    the box that divided by its number of walled axes, both in closed form)."""
    from scipy.sparse import linalg as spla

    if not lattice.absorbing:
        return math.inf
    walls = sum(b == "absorbing" for b in lattice.boundary)
    if lattice.name in HYPERCUBES:
        # the box's period map is the Kronecker product of its axes' chain maps (periodic axes
        # have eigenvalue 1), so its rate is the chain's times the walled axes: no eigensolve,
        # whatever the size (an eigsh at L = 10^5 ran for minutes)
        return -1.0 / (walls * math.log(math.cos(math.pi / (2 * lattice.L + 1))))
    A = mean_maps(lattice)
    n0 = int(lattice.n_active[0])
    B, _ = period_map(A, n0, 0.0)
    if n0 <= 400:  # dense is faster only for small maps (n = 2472: 16 s dense, eigsh 0.1 s at 3228)
        lam = float(np.max(np.linalg.eigvalsh(B.toarray())))
    else:
        lam = float(spla.eigsh(B, k=1, which="LA", return_eigenvectors=False)[0])
    return -lattice.n_parity / math.log(lam)


def translation_invariant(lattice: Lattice) -> bool:
    """Periodic on every axis with every bead alike (chain, chain3, box, hcp): the covariance is
    circulant and :func:`periodic_local_variance` applies."""
    return lattice.name in ("chain", "chain3", "box", "hcp") and all(b == "periodic" for b in lattice.boundary)


def periodic_local_variance(lattice: Lattice, q_dist: QDist, w0: float, depths) -> np.ndarray:
    """Exact ``Var w_i`` (the same for every bead) at each of ``depths``, periodic walls.

    Translation invariance makes the centred covariance circulant, so the recursion of the module
    doc is diagonal in Fourier space: one multiply-add per wave vector and layer (``O(n t)``, any
    size), with ``Delta W^2 = 0`` exactly (the k = 0 mode carries no noise: ``sum_i w_i`` is
    conserved).  Returns an array in the order of ``depths``.
    """
    from .exact_kernels import circulant_march

    if not translation_invariant(lattice):
        raise ValueError(f"{lattice.name} with boundary {lattice.boundary} is not translation invariant")
    n = lattice.n_sites
    shape = (lattice.L,) * lattice.d
    N = lattice.N
    s2, s11 = q_dist.second_moments(N)
    d_diag, d_off = s2 - 1.0 / N**2, s11 - 1.0 / N**2
    A = mean_maps(lattice)
    gain, noise = [], []
    for p in range(lattice.n_parity):
        col = A[p][:, 0].toarray().ravel()  # A_p e_0: circulant's first column
        gain.append(np.abs(np.fft.fftn(col.reshape(shape))).ravel() ** 2)
        # first column of sum_j D_j: what bead 0 gets from every bead resting on it
        s = np.zeros(n)
        for j in range(n):
            tg = [int(x) for x in lattice.targets[p, j] if x < n]
            if 0 in tg:
                for b in tg:
                    s[b] += d_diag if b == 0 else d_off
        noise.append(np.real(np.fft.fftn(s.reshape(shape))).ravel())
    depths = np.asarray(depths, dtype=np.int64)
    order = np.argsort(depths, kind="stable")
    rec = depths[order]
    out = np.empty(rec.size)
    if rec.size:
        circulant_march(np.array(gain), np.array(noise), float(w0), n, int(rec[-1]), rec, out)
    res = np.empty(rec.size)
    res[order] = out
    return res
