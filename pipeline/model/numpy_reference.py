"""A straightforward vectorised NumPy q-model (eqs. 1-2): the baseline the kernel is measured
against, and an independent implementation for cross-checks.

Realisations are rows; one layer is a handful of whole-array operations.  Gather form: each bead
of layer t+1 sums the shares sent to it (``sources``: the inverse of ``Lattice.targets``).
"""

from __future__ import annotations

import numpy as np

from .lattice import Lattice
from .qdist import QDist


def draw_fractions(rng: np.random.Generator, q_dist: QDist, shape: tuple[int, ...], N: int) -> np.ndarray:
    """Fractions ``(N, *shape)`` summing to 1 along the first axis (each neighbour's a contiguous
    block, as the scatter reads them)."""
    if q_dist.name == "fixed":
        return np.full((N, *shape), 1.0 / N)
    if q_dist.name in ("singular", "two_valued"):
        p = 1.0 if q_dist.name == "singular" else float(q_dist.param)
        pick = rng.integers(0, N, size=shape)
        return np.where(np.arange(N).reshape(N, *([1] * len(shape))) == pick, p, (1.0 - p) / (N - 1))
    if q_dist.name == "weak":
        eps = float(q_dist.param)
        q = draw_fractions(rng, QDist("uniform"), shape, N)
        q *= eps
        q += (1.0 - eps) / N
        return q
    alpha = 1.0 if q_dist.name == "uniform" else float(q_dist.alpha)
    if N == 2 and alpha == 1.0:
        u = rng.random((2, *shape))
        np.subtract(1.0, u[0], out=u[1])
        return u
    # uniform on the simplex: normalised exponentials (NumPy's ziggurat); Dirichlet: Gamma(alpha)
    g = rng.standard_exponential((N, *shape)) if alpha == 1.0 else rng.standard_gamma(alpha, (N, *shape))
    g /= g.sum(axis=0)
    return g


def mean_weight(lattice: Lattice, q_dist: QDist, w0: float, depth: int, realisations: int,
                rng: np.random.Generator, dtype=np.float64) -> np.ndarray:
    """Each realisation's spatial mean weight ``W_r(depth)`` (eq. c1), shape ``(R,)``.

    Layout ``(site, realisation)`` so that scattering a share moves whole contiguous rows; for
    a fixed neighbour slot ``k`` the map ``j -> targets[p, j, k]`` is one-to-one (apart from the
    wall row, whose content is discarded), so ``nxt[targets[:, k]] += share`` is exact.
    """
    P, n, N = lattice.targets.shape
    R = realisations
    w = np.zeros((n + 1, R), dtype=dtype)
    w[: lattice.n_active[0]] = w0
    nxt = np.empty_like(w)
    u = np.empty((n, R))
    share = np.empty((n, R), dtype=dtype)
    rest = np.empty((n, R), dtype=dtype)
    for t in range(depth):
        p = t % P
        m = int(lattice.n_active[p])
        m_next = int(lattice.n_active[(t + 1) % P])
        nxt[:m_next] = w0
        nxt[m_next:] = 0.0
        tg = lattice.targets[p, :m]
        if N == 2 and q_dist.name == "uniform":
            rng.random(out=u[:m])
            np.multiply(u[:m], w[:m], out=share[:m])
            nxt[tg[:, 0]] += share[:m]
            np.subtract(w[:m], share[:m], out=share[:m])
            nxt[tg[:, 1]] += share[:m]
        else:
            q = draw_fractions(rng, q_dist, (m, R), N)
            rest[:m] = w[:m]
            for k in range(N - 1):
                np.multiply(q[k], w[:m], out=share[:m])
                nxt[tg[:, k]] += share[:m]
                rest[:m] -= share[:m]
            nxt[tg[:, N - 1]] += rest[:m]
        w, nxt = nxt, w
    m = int(lattice.n_active[depth % P])
    return w[:m].mean(axis=0)
