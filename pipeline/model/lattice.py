"""Lattices of the q-model: which beads of layer t+1 each bead of layer t rests on.

A lattice is data, not code: the kernel only ever sees the arrays of :class:`Lattice`, so adding a
lattice means adding one builder to :data:`LATTICES`, never touching the kernel.

Conventions (positions in bead spacings, depth ``t`` in layers, top layer ``t = 0``):

``chain`` (d = 1, N = 2) -- the paper's rotated square lattice.
    Every layer has ``L`` beads.  Beads of even layers sit at ``x = j + 1``, beads of odd layers at
    ``x = j + 1/2`` (``j = 0 .. L-1``); each bead passes its load to the two beads half a spacing to
    either side in the layer below.  Layers alternate their offset, so the frame does not drift
    with depth.  With absorbing walls the walls stand at ``x = 0`` and ``x = L + 1/2``: the left
    wall takes what odd layers pass to ``j = -1``, the right wall what even layers pass to
    ``j = L``.  The load of a bead performs a walk of steps +-1/2 (variance 1/4 per layer), so
    ``lambda = 1``, ``Gamma = 1/8`` in eq. 7 and the stationary mean profile of eq. b6 is
    ``W(x) = 4 w0 x (L + 1/2 - x)`` -- which is exact for ``fixed`` (and, by linearity, for any
    q-distribution with ``E[q] = 1/2``), since it is the mean exit time of that walk.  In the
    scaled variable ``x/L`` this is ``4 x/L (1 - x/L) L^2 (1 + O(1/L))``: the paper's
    ``b = c = 4``.
``chain3`` (d = 1, N = 3)
    Beads at ``x = j + 1``; each bead passes to the beads directly below at offsets -1, 0, +1
    (variance 2/3 per layer: ``Gamma = 1/3``).  Walls at ``x = 0`` and ``x = L + 1``; the exact
    stationary mean profile is ``W(x) = (3/2) w0 x (L + 1 - x)``.
``box`` (d = 2, N = 4)
    ``L x L`` beads per layer, stacked body-centred: each bead passes to the four beads at offsets
    ``(+-1/2, +-1/2)`` below.  Along each axis positions alternate as for ``chain``; each axis is
    periodic or absorbing on its own (a channel mixes them).  ``Gamma = 1/8`` per axis.
``box3``, ``box4`` (d = 3, N = 8; d = 4, N = 16) -- the box's hypercubic generalisation.
    ``L^d`` beads per layer; each bead passes to the ``2^d`` beads at offsets ``+-1/2`` on every
    axis below, the layers alternating their offset; each axis periodic or absorbing on its own,
    walls at ``0`` and ``L + 1/2`` as for the chain.  ``Gamma = 1/8`` per axis; the stationary
    mean profile with walls on every axis is the product sine series of
    :func:`hypercube_profile` (``square_box_profile`` in d = 2).
``hcp`` (d = 2, N = 3) -- close-packed triangular layers, as Coppersmith et al. (PRE 53, 4673,
    1996) simulate in 2+1 dimensions.
    ``L x L`` beads per layer on a triangular lattice of unit spacing (axes ``a1 = (1, 0)``,
    ``a2 = (1/2, sqrt(3)/2)``), stacked ABAB (hexagonal close packing): each bead rests on the
    three beads of the layer below whose triangle it sits on.  Positions are stored in *oblique*
    coordinates, along ``a1`` and ``a2`` (the rhombus's own axes): even layers at
    ``(i + 2/3, j + 2/3)``, odd layers at ``(i + 1, j + 1)``.  An even-layer bead passes to the
    beads ``(i, j), (i - 1, j), (i, j - 1)`` below (displacements ``(1/3, 1/3), (-2/3, 1/3),
    (1/3, -2/3)``), an odd-layer bead to ``(i, j), (i + 1, j), (i, j + 1)`` (their negatives), so
    ``A_1 = A_0^T`` as for the chain.  Each displacement has length ``1/sqrt(3)``; their variance
    is 1/6 per Cartesian axis: ``Gamma = 1/12``.  Each axis is periodic (a rhombic torus) or
    absorbing, with walls at oblique ``x = 0`` and ``x = L + 2/3``, the first missing positions (as
    for the chain): a 60-degree rhombic silo of side ``L_w = L + 2/3``.  There the channel's
    (walls on one axis) exact stationary mean is the parabola ``(9/2) w0 x (L_w - x)``, which
    vanishes on the walls (eq. b6 across the strip: ``Gamma = 1/12`` on the distance ``x sqrt(3)/2``
    from the wall); the rhombus's has no closed form, and the exact method's is its prediction.
``disk`` (d = 2, N = 4) -- the cylindrical silo of eq. b7.
    The ``box`` stacking restricted to beads strictly within radius ``R`` (the sweep's ``L``) of
    the axis: even layers at integer points ``(i, j)``, odd layers at ``(i + 1/2, j + 1/2)``.  Load
    passed to a point outside the disk is absorbed by the wall.  Prediction (eq. b7 with
    ``Gamma = 1/8``): ``W(r) = 2 w0 (R^2 - r^2)``.

Arrays (``P`` parities, ``n`` = most beads in a layer, ``N`` beads below each bead):

``targets[p, j, k]`` (int64, ``P x n x N``)
    index, in the layer below, of the ``k``-th bead that bead ``j`` of a layer of parity ``p``
    passes to; the value ``n`` is the wall (the *sink*, absorbed load).
``n_active[p]``
    beads in layers of parity ``p`` (``<= n``; beads ``j >= n_active[p]`` do not exist).
``positions[p, j, :]`` (float64, ``P x n x d``)
    bead positions, for profiles.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

BOUNDARIES = ("periodic", "absorbing")


@dataclass(frozen=True, eq=False)
class Lattice:
    """One lattice geometry with its boundary, as the arrays the kernel reads (see module doc)."""

    name: str
    d: int
    N: int
    L: int
    boundary: tuple[str, ...]
    targets: np.ndarray
    n_active: np.ndarray
    positions: np.ndarray
    gamma: float  # Gamma of eq. 7 per axis, lambda = 1
    wall_span: float  # distance between opposite walls (diameter for the disk), bead spacings
    description: str = field(default="")

    @property
    def n_parity(self) -> int:
        return int(self.targets.shape[0])

    @property
    def n_sites(self) -> int:
        """Array length of a layer (the most beads any layer has); the sink is index ``n_sites``."""
        return int(self.targets.shape[1])

    @property
    def sites_per_layer(self) -> float:
        """Mean number of beads per layer, ``L^d`` for box lattices."""
        return float(np.mean(self.n_active))

    @property
    def absorbing(self) -> bool:
        return "absorbing" in self.boundary

    @property
    def scale_length(self) -> float:
        """``L_s``, the one length every scene scales by: the wall span ``L_w`` (chain, chain3, box;
        walls where the mean profile vanishes), or for the disk, whose staircase wall has no single
        radius, ``R_eff = sqrt(n / pi) + 1/2``: the radius of a disk of the layer's area (``n`` beads,
        one per unit area) plus half a spacing, the gap between the outermost beads and the wall
        (as for the chain).  With it eq. b7's ``W_s = w0 R_eff^2`` is within 0.5 % of the exact W_s for
        R = 8 ... 24 (0.18, 0.42, 0.28 %) and 2.6 % at R = 4 (``sqrt(n / pi)`` alone: 7 % and 30 %)."""
        if self.name == "disk":
            return math.sqrt(self.sites_per_layer / math.pi) + 0.5
        return self.wall_span

    @property
    def relaxation_depth(self) -> float:
        """Layers per e-fold of the slowest mode of the mean with absorbing walls (eq. 7).

        ``tau = 1 / (Gamma k_1^2)``: ``k_1 = pi / span`` per absorbing axis (so ``8 L^2 / pi^2``
        for ``chain``), ``j_01 / R`` for the disk (``j_01`` the first zero of ``J_0``);
        ``k_1^2 = kappa / L_w^2`` in the rhombus of ``hcp`` (:data:`RHOMBUS_EIGENVALUE`), ``k_1 = pi / h``
        across its strip (one axis periodic: walls ``h = L_w sqrt(3)/2`` apart).
        Periodic lattices never become stationary: ``inf``.
        """
        if not self.absorbing:
            return math.inf
        if self.name == "disk":
            return (self.wall_span / 2) ** 2 / (self.gamma * 2.404825557695773**2)
        if self.name == "hcp":
            if all(b == "absorbing" for b in self.boundary):
                return self.wall_span**2 / (self.gamma * RHOMBUS_EIGENVALUE)
            # a strip between parallel walls L_w sqrt(3)/2 apart, periodic along them
            return 0.75 * self.wall_span**2 / (self.gamma * math.pi**2)
        k2 = sum((math.pi / self.wall_span) ** 2 for b in self.boundary if b == "absorbing")
        return 1.0 / (self.gamma * k2)

    def predicted_profile(self, x: np.ndarray, w0: float) -> np.ndarray:
        """Continuum stationary mean profile (eq. b6 / b7) at positions ``x`` (``... x d``)."""
        if not self.absorbing:
            raise ValueError("a stationary profile exists only with absorbing walls")
        if self.name == "hcp":
            raise ValueError("the rhombic silo's stationary profile has no closed form; the exact "
                             "method's stationary mean is its prediction")
        if self.name == "disk":
            R = self.wall_span / 2
            return w0 / (2 * self.d * self.gamma) * (R**2 - np.sum(x**2, axis=-1))
        if self.d != 1:
            if set(self.boundary) != {"absorbing"}:
                raise ValueError("the box's stationary profile is given here for absorbing walls on every axis")
            L = self.wall_span
            if self.d == 2:
                return w0 * L * L * square_box_profile(x[..., 0] / L, x[..., 1] / L, self.gamma)
            return w0 * L * L * hypercube_profile(x / L, self.gamma)
        x1 = x[..., 0]
        return w0 / (2 * self.gamma) * x1 * (self.wall_span - x1)


def square_box_profile(X, Y, gamma: float, terms: int = 399) -> np.ndarray:
    """Eq. 7's stationary profile in the square with absorbing walls, ``Gamma lap w = -w0``, ``w = 0``
    on the walls, as ``w / (w0 L_w^2)`` at ``(X, Y) = (x, y) / L_w``: the double sine series
    ``(1/Gamma) sum_{m, n odd} 16 sin(m pi X) sin(n pi Y) / (pi^4 m n (m^2 + n^2))`` (odd
    ``m, n <= terms``; at the centre ``0.0736713533 / Gamma``, truncation < 1e-8 / Gamma)."""
    X, Y = np.broadcast_arrays(np.asarray(X, dtype=float), np.asarray(Y, dtype=float))
    k = np.arange(1, terms + 1, 2, dtype=float)
    coef = 16.0 / (np.pi**4 * k[:, None] * k[None, :] * (k[:, None] ** 2 + k[None, :] ** 2))
    sx = np.sin(np.pi * np.multiply.outer(X.ravel(), k))
    sy = np.sin(np.pi * np.multiply.outer(Y.ravel(), k))
    return (np.sum((sx @ coef) * sy, axis=1) / gamma).reshape(X.shape)


def hypercube_profile(X, gamma: float, terms: int | None = None) -> np.ndarray:
    """Eq. 7's stationary profile in the d-cube with absorbing walls, ``Gamma lap w = -w0``, ``w = 0``
    on the walls, as ``w / (w0 L_w^2)`` at ``X = x / L_w`` (``... x d``): the product sine series
    ``(1/Gamma) sum_{m odd} (4/pi)^d prod_a sin(m_a pi X_a) / m_a / (pi^2 sum_a m_a^2)`` (d = 1:
    ``X (1 - X) / (2 Gamma)``; d = 2: :func:`square_box_profile`).  ``terms``: odd ``m_a <= terms``; the
    defaults (79 in d = 3, 39 in d = 4) put the centre within 1e-5 (d = 3) and 1e-4 (d = 4) relative of
    a sum with twice the terms (``tests/model/test_hypercube.py``)."""
    X = np.asarray(X, dtype=float)
    d = X.shape[-1]
    terms = terms if terms is not None else {1: 999, 2: 399, 3: 79}.get(d, 39)
    k = np.arange(1, terms + 1, 2, dtype=float)
    flat = X.reshape(-1, d)
    out = np.zeros(flat.shape[0])
    grids = np.meshgrid(*([k] * d), indexing="ij")
    coef = (4.0 / np.pi) ** d / (np.prod(grids, axis=0) * np.pi**2 * np.sum(np.square(grids), axis=0))
    for start in range(0, flat.shape[0], 256):  # in chunks: the sines are (points x terms) per axis
        sines = [np.sin(np.pi * np.multiply.outer(flat[start:start + 256, a], k)) for a in range(d)]
        t = np.tensordot(sines[-1], coef, axes=([1], [d - 1]))  # (points, m_0 .. m_{d-2})
        for a in range(d - 2, -1, -1):
            t = np.einsum("pm,p" + "abc"[:a] + "m->p" + "abc"[:a], sines[a], t)
        out[start:start + 256] = t
    return (out / gamma).reshape(X.shape[:-1])


def _axis_tables(L: int, boundary: str, half_step: bool):
    """Per-axis targets and positions of a chain axis.

    Returns ``(offsets[p] -> list of target index arrays, positions[p])``.  With ``half_step`` the
    axis alternates (``chain``/``box``): parity 0 passes to ``(j, j+1)``, parity 1 to ``(j-1, j)``.
    Without, one parity passing to ``(j-1, j, j+1)``.  Indices out of range are ``-1`` for an
    absorbing axis and wrapped for a periodic one.
    """
    j = np.arange(L)
    if half_step:
        deltas = [(0, 1), (-1, 0)]
        pos = [j + 1.0, j + 0.5]
    else:
        deltas = [(-1, 0, 1)]
        pos = [j + 1.0]
    tables = []
    for dl in deltas:
        cols = []
        for dj in dl:
            t = j + dj
            if boundary == "periodic":
                t = t % L
            else:
                t = np.where((t < 0) | (t >= L), -1, t)
            cols.append(t)
        tables.append(cols)
    return tables, pos


def _check_boundary(boundary: tuple[str, ...], d: int) -> tuple[str, ...]:
    if len(boundary) == 1:
        boundary = boundary * d
    if len(boundary) != d or any(b not in BOUNDARIES for b in boundary):
        raise ValueError(f"boundary must be one of {BOUNDARIES} per axis (d = {d}), got {boundary!r}")
    return boundary


def chain(L: int, boundary: tuple[str, ...] = ("absorbing",)) -> Lattice:
    """d = 1, N = 2 rotated square lattice (the paper's case); see the module doc."""
    (b,) = _check_boundary(tuple(boundary), 1)
    tables, pos = _axis_tables(L, b, half_step=True)
    targets = np.stack([np.stack(cols, axis=1) for cols in tables])
    return _finish("chain", 1, 2, L, (b,), targets, np.array([L, L]),
                   np.stack(pos)[:, :, None], gamma=1 / 8, wall_span=L + 0.5)


def chain3(L: int, boundary: tuple[str, ...] = ("absorbing",)) -> Lattice:
    """d = 1, N = 3: each bead passes to the three beads directly below."""
    (b,) = _check_boundary(tuple(boundary), 1)
    tables, pos = _axis_tables(L, b, half_step=False)
    targets = np.stack([np.stack(cols, axis=1) for cols in tables])
    return _finish("chain3", 1, 3, L, (b,), targets, np.array([L]),
                   np.stack(pos)[:, :, None], gamma=1 / 3, wall_span=L + 1.0)


def box(L: int, boundary: tuple[str, ...] = ("absorbing",)) -> Lattice:
    """d = 2, N = 4 body-centred stacking of ``L x L`` layers; boundary per axis (x, y)."""
    bx, by = _check_boundary(tuple(boundary), 2)
    tx, px = _axis_tables(L, bx, half_step=True)
    ty, py = _axis_tables(L, by, half_step=True)
    targets = np.empty((2, L * L, 4), dtype=np.int64)
    positions = np.empty((2, L * L, 2))
    for p in range(2):
        k = 0
        for ix in tx[p]:
            for iy in ty[p]:
                t = ix[:, None] * L + iy[None, :]
                wall = (ix[:, None] < 0) | (iy[None, :] < 0)
                targets[p, :, k] = np.where(wall, -1, t).ravel()
                k += 1
        positions[p, :, 0] = np.repeat(px[p], L)
        positions[p, :, 1] = np.tile(py[p], L)
    return _finish("box", 2, 4, L, (bx, by), targets, np.array([L * L, L * L]),
                   positions, gamma=1 / 8, wall_span=L + 0.5)


def _hypercube(L: int, boundary: tuple[str, ...], d: int, name: str) -> Lattice:
    """d-dimensional body-centred stacking of ``L^d`` layers (``box3``, ``box4``): ``N = 2^d`` beads
    below, offset by +-1/2 on every axis, each axis as the chain's; boundary per axis.  Bead ``j``
    of a layer is at grid index ``j = sum_a i_a L^(d-1-a)``, and its targets run through the axes'
    choices in order (the box's own order in d = 2)."""
    bs = _check_boundary(tuple(boundary), d)
    axes = [_axis_tables(L, b, half_step=True) for b in bs]
    n, N = L**d, 2**d
    targets = np.empty((2, n, N), dtype=np.int64)
    positions = np.empty((2, n, d))
    for p in range(2):
        for k, choice in enumerate(itertools.product(*[axes[a][0][p] for a in range(d)])):
            index = np.zeros([L] * d, dtype=np.int64)
            wall = np.zeros([L] * d, dtype=bool)
            for a, ix in enumerate(choice):
                shape = [1] * d
                shape[a] = L
                index = index + ix.reshape(shape) * L ** (d - 1 - a)
                wall = wall | (ix.reshape(shape) < 0)
            targets[p, :, k] = np.where(wall, -1, index).ravel()
        for a, g in enumerate(np.meshgrid(*[axes[a][1][p] for a in range(d)], indexing="ij")):
            positions[p, :, a] = g.ravel()
    return _finish(name, d, N, L, bs, targets, np.array([n, n]), positions, gamma=1 / 8, wall_span=L + 0.5)


def box3(L: int, boundary: tuple[str, ...] = ("absorbing",)) -> Lattice:
    """d = 3, N = 8 hypercubic silo of ``L^3`` layers; boundary per axis (x, y, z)."""
    return _hypercube(L, boundary, 3, "box3")


def box4(L: int, boundary: tuple[str, ...] = ("absorbing",)) -> Lattice:
    """d = 4, N = 16 hypercubic silo of ``L^4`` layers; boundary per axis."""
    return _hypercube(L, boundary, 4, "box4")


RHOMBUS_EIGENVALUE = 24.8986
"""``kappa``: the first Dirichlet eigenvalue of the 60-degree rhombus of unit side
(``-lap u = kappa u``).  From ``hcp``'s own slowest mode, ``kappa(L) = L_w^2 / (Gamma tau_1)`` with
the exact ``tau_1`` (:func:`pipeline.model.exact.slowest_mode_depth`): 24.9495, 24.9113, 24.9018,
24.8994 at L = 16, 32, 64, 128, extrapolated in ``1/L`` (quadratic or cubic, from L = 16, 32 or
48): 24.89850 ... 24.89859.  Between the equilateral triangle's ``16 pi^2 / 3 = 52.6`` (a subset)
and the Faber-Krahn bound ``pi j_01^2 / (sqrt(3)/2) = 21.0``."""


def hcp(L: int, boundary: tuple[str, ...] = ("absorbing",)) -> Lattice:
    """d = 2, N = 3: triangular layers in ABAB (hexagonal close-packed) stacking; boundary per
    oblique axis (see the module doc)."""
    bx, by = _check_boundary(tuple(boundary), 2)
    i, j = (a.ravel() for a in np.meshgrid(np.arange(L), np.arange(L), indexing="ij"))
    steps = (((0, 0), (-1, 0), (0, -1)), ((0, 0), (1, 0), (0, 1)))
    targets = np.empty((2, L * L, 3), dtype=np.int64)
    positions = np.empty((2, L * L, 2))
    for p, step in enumerate(steps):
        for k, (di, dj) in enumerate(step):
            ti, tj = i + di, j + dj
            wall = np.zeros(ti.shape, dtype=bool)
            for t, b in ((ti, bx), (tj, by)):
                if b == "absorbing":
                    wall |= (t < 0) | (t >= L)
            targets[p, :, k] = np.where(wall, -1, (ti % L) * L + tj % L)
        positions[p, :, 0] = i + (p + 2) / 3
        positions[p, :, 1] = j + (p + 2) / 3
    return _finish("hcp", 2, 3, L, (bx, by), targets, np.full(2, L * L), positions,
                   gamma=1 / 12, wall_span=L + 2 / 3)


def disk(R: int, boundary: tuple[str, ...] = ("absorbing",)) -> Lattice:
    """d = 2, N = 4 cylindrical silo of radius ``R``, absorbing cylindrical wall (eq. b7)."""
    if tuple(boundary) not in (("absorbing",), ("absorbing", "absorbing")):
        raise ValueError(f"the disk silo has an absorbing wall only, got boundary {boundary!r}")
    shifts = (0.0, 0.5)
    pts, index = [], []
    for s in shifts:
        g = np.arange(-R - 1, R + 1) + s
        X, Y = np.meshgrid(g, g, indexing="ij")
        inside = X**2 + Y**2 < R**2
        p = np.stack([X[inside], Y[inside]], axis=1)
        pts.append(p)
        index.append({(round(2 * a), round(2 * b)): n for n, (a, b) in enumerate(p)})
    n_max = max(len(p) for p in pts)
    targets = np.full((2, n_max, 4), -1, dtype=np.int64)
    positions = np.full((2, n_max, 2), np.nan)
    for p in range(2):
        below = index[1 - p]
        for j, (a, b) in enumerate(pts[p]):
            for k, (da, db) in enumerate(((-0.5, -0.5), (-0.5, 0.5), (0.5, -0.5), (0.5, 0.5))):
                targets[p, j, k] = below.get((round(2 * (a + da)), round(2 * (b + db))), -1)
        positions[p, : len(pts[p])] = pts[p]
    return _finish("disk", 2, 4, R, ("absorbing",), targets,
                   np.array([len(p) for p in pts]), positions, gamma=1 / 8, wall_span=2.0 * R)


def _finish(name, d, N, L, boundary, targets, n_active, positions, gamma, wall_span) -> Lattice:
    n_max = int(targets.shape[1])
    targets = np.where(targets < 0, n_max, targets).astype(np.int64)
    # Beads that do not exist in a layer pass nothing; point them at the sink for safety.
    for p in range(targets.shape[0]):
        targets[p, int(n_active[p]):, :] = n_max
    return Lattice(name, d, N, int(L), tuple(boundary), np.ascontiguousarray(targets),
                   np.asarray(n_active, dtype=np.int64), np.ascontiguousarray(positions),
                   float(gamma), float(wall_span))


LATTICES: dict[str, Callable[..., Lattice]] = {"chain": chain, "chain3": chain3, "box": box, "disk": disk,
                                               "hcp": hcp, "box3": box3, "box4": box4}
"""Registry: lattice name -> builder ``f(L, boundary) -> Lattice``."""

LATTICE_SHAPE = {"chain": (1, 2), "chain3": (1, 3), "box": (2, 4), "disk": (2, 4), "hcp": (2, 3), "box3": (3, 8),
                 "box4": (4, 16)}
"""Lattice name -> ``(d, N)``."""

HYPERCUBES = {"chain": 1, "box": 2, "box3": 3, "box4": 4}
"""The lattices whose means maps are Kronecker products of ``d`` chain maps, by ``d``."""


def approx_sites(name: str, L: int) -> float:
    """Beads per layer of lattice ``name`` at size ``L``, from the name alone (no arrays built):
    ``L`` in d = 1, ``L^2`` for the box and hcp, ``pi R^2`` for the disk; for refusing a size
    before its arrays are allocated."""
    if name not in LATTICES:
        raise ValueError(f"unknown lattice {name!r}; known: {sorted(LATTICES)}")
    if name == "disk":
        return math.pi * float(L) ** 2
    return float(L) ** LATTICE_SHAPE[name][0]


def make_lattice(name: str, L: int, boundary: str | tuple[str, ...]) -> Lattice:
    """Build lattice ``name`` of linear size ``L`` (radius for ``disk``) with ``boundary``."""
    if name not in LATTICES:
        raise ValueError(f"unknown lattice {name!r}; known: {sorted(LATTICES)}")
    if int(L) != L or L < 3:
        raise ValueError(f"L must be an integer >= 3, got {L!r}")
    if isinstance(boundary, str):
        boundary = (boundary,)
    return LATTICES[name](int(L), tuple(boundary))
