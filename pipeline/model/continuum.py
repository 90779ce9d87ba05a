"""The paper's coarse-grained equation (eq. 7) on the geometry of a q-model lattice:

    lambda dw/dt = Gamma lap(w) + w0 + eta(x, t),      w(x, 0) = w0,

an Edwards-Wilkinson equation with depth ``t`` (layers) as time, periodic or absorbing
(``w = 0`` on the wall), solved on a grid with the lattice's beads as points (spacing ``h``),
``lap`` the nearest-neighbour Laplacian.  Pure: arrays in, :class:`~pipeline.model.engine.Statistics`
out, so the dataset, scenes and report treat it exactly like the q-model.

Geometry (see :func:`grid`): ``chain``/``chain3``/``box`` axes carry ``L`` points; periodic axes
wrap with ``h = 1``; absorbing axes put the walls where the q-model's stand (``0`` and the
lattice's ``wall_span`` ``l``), the points at ``x_i = i h``, ``h = l/(L + 1)``, so that the
discrete stationary mean is eq. b6 exactly at the points, ``W(x) = w0 x (l - x)/(2 Gamma)``
(``4 w0 x (L + 1/2 - x)`` for the chain).  ``disk``: the integer points inside radius ``R``,
``h = 1``, the wall one spacing beyond the last point (eq. b7 holds up to the staircase).

Defaults from the lattice (``Lattice.gamma``): the load of one bead walks ``+-1/2`` per layer on
the chain (``N = 2``), variance 1/4 per layer, so ``lambda = 1``, ``Gamma = 1/8`` per axis (box
and disk too); ``chain3`` walks ``-1, 0, +1``, ``Gamma = 1/3``.

Noise ``eta`` (per grid point and unit depth; :class:`Noise`):

- ``white``: ``<eta_i(t) eta_j(t')> = sigma^2 delta_ij delta(t - t')``;
- ``ou``: ``sigma^2 delta_ij exp(-|t - t'|/t_c) / (2 t_c)`` (white as ``t_c -> 0`` with the same
  ``sigma``; frozen-like, with vanishing amplitude, as ``t_c -> oo``);
- ``frozen``: ``eta_i`` drawn once per realisation, ``N(0, sigma^2)``, constant in depth;
- ``multiplicative``: ``eta_i = sigma w_i xi_i``, ``xi`` white (Ito; Claudin et al. 1998);
- ``conserved``: ``eta_i = -(J_{i+1/2} - J_{i-1/2})`` summed over axes, ``J_b = sigma w_b xi_b``
  the weight moved across bond ``b`` per unit depth (Ito, grid units; ``w_b`` the mean of the
  bond's two ends, a wall counting 0).  This is the q-model's own noise structure: eq. 6 with ``sum_i Q_ij = 0`` moves weight
  between neighbours and never creates it, ``sigma^2 = Var(q)`` for the chain.

Integration.  Additive noises (``white``, ``ou``, ``frozen``) are linear: each eigenmode of the
grid Laplacian (rate ``gamma_k = Gamma mu_k / lambda``) is advanced *exactly* over any depth step
(its Gaussian transition: exponential decay, source, and the exact noise covariance; for ``ou``
the joint transition of mode and noise), so the result does not depend on the step and is
unconditionally stable.  Multiplicative noises use the simplified weak Euler scheme in real space
with step ``step`` (Ito; two-point increments, weak order 1; stable for
``Gamma step sum_k 1/h_k^2 <= lambda``, checked), and its step-size convergence is tested.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from .records import Observables, Statistics, seed_states, stream_key
from .lattice import Lattice, make_lattice
from .qdist import exact_number
from .stats import DyadicSum

NOISE_KINDS = ("white", "ou", "frozen", "multiplicative", "conserved")
ADDITIVE = ("white", "ou", "frozen")
MAX_GRID_POINTS = 6000
"""Dense eigen-decomposition limit for the exact mode integrator (n^2 memory, n^3 set-up)."""


PARAMETER_RANGE = (1e-6, 1e6)
"""Where the continuum's ``sigma``, ``gamma``, ``lambda`` (and at most ``t_c``) may lie, in units
of ``w0`` and layers: ``sigma = 1e300`` overflowed the additive integration's variances."""
MIN_STEP = 1e-3
"""Smallest Euler step of the multiplicative noises, in layers (``1e-300`` planned 1e297 CPU-s)."""


@dataclass(frozen=True)
class Noise:
    """One noise hypothesis of eq. 7 (see the module doc for each ``kind``).

    ``sigma``: strength (``white``/``ou``/``frozen``: in ``w0`` units per grid point, ``white``
    per square root of a layer; multiplicative kinds: dimensionless).  ``t_c``: correlation depth
    of ``ou``.  ``gamma``, ``lam``: ``Gamma`` and ``lambda`` of eq. 7 (``gamma=None``: the
    lattice's).  ``step``: depth step of the multiplicative scheme (layers; additive kinds are
    exact and take none).
    """

    kind: str
    sigma: float
    t_c: float | None = None
    gamma: float | None = None
    lam: float = 1.0
    step: float | None = None

    def __post_init__(self):
        if self.kind not in NOISE_KINDS:
            raise ValueError(f"unknown continuum noise {self.kind!r}; known: {list(NOISE_KINDS)}")
        for name in ("sigma", "lam"):
            v = getattr(self, name)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise ValueError(f"continuum {name} must be finite and > 0, got {v!r}")
            if not PARAMETER_RANGE[0] <= v <= PARAMETER_RANGE[1]:
                raise ValueError(f"continuum {name} must lie in [{PARAMETER_RANGE[0]:g}, {PARAMETER_RANGE[1]:g}], "
                                 f"got {v!r} (in units of w0 and layers; beyond, the weights' moments leave float64)")
        if self.gamma is not None and not (math.isfinite(self.gamma)
                                           and PARAMETER_RANGE[0] <= self.gamma <= PARAMETER_RANGE[1]):
            raise ValueError(f"continuum gamma must lie in [{PARAMETER_RANGE[0]:g}, {PARAMETER_RANGE[1]:g}], "
                             f"got {self.gamma!r}")
        if (self.kind == "ou") != (self.t_c is not None):
            raise ValueError(f"t_c is required for ou noise and only for it (kind {self.kind!r}, "
                             f"t_c = {self.t_c!r})")
        if self.t_c is not None and not (math.isfinite(self.t_c) and 0 < self.t_c <= PARAMETER_RANGE[1]):
            raise ValueError(f"t_c must be finite, > 0 and <= {PARAMETER_RANGE[1]:g} layers, got {self.t_c!r}")
        if self.step is not None:
            if self.kind in ADDITIVE:
                raise ValueError(f"{self.kind} noise is integrated exactly; it takes no step")
            if not (math.isfinite(self.step) and MIN_STEP <= self.step):
                raise ValueError(f"step must be finite and >= {MIN_STEP:g} layers, got {self.step!r} (the Euler "
                                 f"scheme takes 1/step steps per layer)")

    model: ClassVar[str] = "continuum"  # a q_dist axis entry (qdist.AxisEntry), not a q-distribution

    @property
    def parameters(self) -> tuple:
        """Everything besides the kind that defines the model."""
        return (self.sigma, self.t_c, self.gamma, self.lam, self.step)

    def identity(self) -> tuple:
        return (self.kind, self.parameters)

    @property
    def additive(self) -> bool:
        return self.kind in ADDITIVE

    @property
    def label(self) -> str:
        parts = [f"sigma={exact_number(self.sigma)}"]
        if self.t_c is not None:
            parts.append(f"t_c={exact_number(self.t_c)}")
        if self.gamma is not None:
            parts.append(f"Gamma={exact_number(self.gamma)}")
        if self.lam != 1.0:
            parts.append(f"lambda={exact_number(self.lam)}")
        if self.step is not None:
            parts.append(f"step={exact_number(self.step)}")
        return f"EW-{self.kind}({', '.join(parts)})"

    def stream_key(self) -> tuple[int, ...]:
        return stream_key("continuum", self.kind, *self.parameters)


@dataclass(frozen=True, eq=False)
class Grid:
    """The grid of one geometry: ``n`` points, neighbour table ``nb`` ``(n, 2d)`` (value ``n``:
    the wall, held at 0) with weights ``1/h^2`` per neighbour, and ``lattice``: a one-parity
    :class:`Lattice` carrying the grid's positions (for the dataset and profiles)."""

    lattice: Lattice
    nb: np.ndarray
    nb_weight: np.ndarray
    gamma: float  # the lattice's Gamma (lambda = 1)

    @property
    def n(self) -> int:
        return int(self.nb.shape[0])

    def laplacian(self) -> np.ndarray:
        """``-lap`` as a dense symmetric positive (semi-)definite ``n x n`` matrix."""
        n = self.n
        A = np.zeros((n, n))
        rows = np.repeat(np.arange(n), self.nb.shape[1])
        cols = self.nb.ravel()
        wts = self.nb_weight.ravel()
        np.add.at(A, (np.arange(n), np.arange(n)), self.nb_weight.sum(axis=1))
        inside = cols < n
        np.add.at(A, (rows[inside], cols[inside]), -wts[inside])
        return A


def _axis(L: int, boundary: str, span: float):
    """Points, neighbours (left, right) and spacing of one axis."""
    i = np.arange(L)
    if boundary == "periodic":
        return (i + 1.0), np.stack([(i - 1) % L, (i + 1) % L], axis=1), 1.0
    h = span / (L + 1)
    left = np.where(i == 0, -1, i - 1)
    right = np.where(i == L - 1, -1, i + 1)
    return (i + 1.0) * h, np.stack([left, right], axis=1), h


GRID_LATTICES = ("chain", "chain3", "box", "disk")
"""The lattices whose geometry has a continuum grid (:func:`grid`); the spec refuses the others."""


def grid(lattice: Lattice) -> Grid:
    """The continuum grid of ``lattice``'s geometry and boundary (see the module doc)."""
    name, L, d = lattice.name, lattice.L, lattice.d
    if name in ("chain", "chain3"):
        x, nb, h = _axis(L, lattice.boundary[0], lattice.wall_span)
        pos = x[:, None]
        w = np.full(nb.shape, 1.0 / h**2)
    elif name == "box":
        ax = [_axis(L, b, lattice.wall_span) for b in lattice.boundary]
        (x, nbx, hx), (y, nby, hy) = ax
        I, J = np.meshgrid(np.arange(L), np.arange(L), indexing="ij")
        I, J = I.ravel(), J.ravel()
        lx, rx = nbx[I, 0], nbx[I, 1]
        ly, ry = nby[J, 0], nby[J, 1]
        nb = np.stack([np.where(lx < 0, -1, lx * L + J), np.where(rx < 0, -1, rx * L + J),
                       np.where(ly < 0, -1, I * L + ly), np.where(ry < 0, -1, I * L + ry)], axis=1)
        pos = np.stack([x[I], y[J]], axis=1)
        w = np.tile([1 / hx**2, 1 / hx**2, 1 / hy**2, 1 / hy**2], (L * L, 1))
    elif name == "disk":
        n0 = int(lattice.n_active[0])
        pos = lattice.positions[0, :n0].copy()
        index = {(round(a), round(b)): k for k, (a, b) in enumerate(pos)}
        nb = np.array([[index.get((round(a) + da, round(b) + db), -1)
                        for da, db in ((-1, 0), (1, 0), (0, -1), (0, 1))] for a, b in pos])
        w = np.ones(nb.shape)
    else:
        raise ValueError(f"no continuum grid for lattice {name!r}")
    n = pos.shape[0]
    nb = np.where(nb < 0, n, nb).astype(np.int64)
    grid_lat = Lattice(name, d, 2 * d, L, lattice.boundary, nb[None], np.array([n]), pos[None],
                       lattice.gamma, lattice.wall_span,
                       description=f"continuum grid of {name} (one parity, neighbour table)")
    return Grid(grid_lat, nb, w, lattice.gamma)


def continuum_lattice(name: str, L: int, boundary) -> Lattice:
    """The grid's one-parity lattice (positions) for lattice ``name``."""
    return grid(make_lattice(name, L, boundary)).lattice


@dataclass(frozen=True, eq=False)
class Modes:
    """Eigen-decomposition of ``-lap``: ``rates`` ``gamma_k = Gamma mu_k / lambda`` (n), columns
    of ``vectors`` orthonormal (n x n), ``source`` ``w0/lambda`` projected on each mode."""

    rates: np.ndarray
    vectors: np.ndarray
    source: np.ndarray


def modes(g: Grid, noise: Noise, w0: float) -> Modes:
    if g.n > MAX_GRID_POINTS:
        raise ValueError(f"the exact mode integrator handles up to {MAX_GRID_POINTS} grid points; "
                         f"this grid has {g.n}")
    mu, V = np.linalg.eigh(g.laplacian())
    mu = np.maximum(mu, 0.0)  # the periodic zero mode, to rounding
    gam = (noise.gamma or g.gamma) / noise.lam
    return Modes(gam * mu, V, (w0 / noise.lam) * V.sum(axis=0))


def _e1(c: np.ndarray, tau: float) -> np.ndarray:
    """``(1 - exp(-c tau))/c``, equal to ``tau`` at ``c = 0``, without cancellation."""
    x = c * tau
    small = x < 1e-8
    with np.errstate(divide="ignore", invalid="ignore"):
        val = -np.expm1(-x) / np.where(small, 1.0, c)
    return np.where(small, tau * (1 - x / 2), val)


def _additive_step(m: Modes, noise: Noise, tau: float):
    """Exact transition of every mode over depth ``tau``: returns ``(decay, shift, chol)``.

    White: ``a' = e a + f E1(g) + N(0, s2 E1(2g))``.  Frozen: ``a' = e a + (f + xi/lam) E1(g)``.
    OU (``b = 1/t_c``, ``s2 = sigma^2/(2 t_c)``): the pair ``(a, xi)`` moves by
    ``[[e, K/lam], [0, e_b]]`` plus Gaussian noise of covariance ``P - Phi P Phi^T`` with ``P`` the
    pair's stationary covariance (``gamma = 0``: the direct integrals).  ``chol`` is the
    lower Cholesky factor of that covariance per mode.
    """
    g, lam, s = m.rates, noise.lam, noise.sigma
    e = np.exp(-g * tau)
    shift = m.source * _e1(g, tau)
    if noise.kind == "white":
        return e, shift, np.sqrt(s**2 / lam**2 * _e1(2 * g, tau))
    if noise.kind == "frozen":
        return e, shift, _e1(g, tau) / lam  # multiplies the frozen xi_k
    b = 1.0 / noise.t_c
    s2 = s**2 / (2 * noise.t_c)
    q = 2 * b * s2
    K = np.exp(-np.minimum(g, b) * tau) * _e1(np.abs(g - b), tau)
    eb = math.exp(-b * tau)
    pos = g > 0
    gp = np.where(pos, g, 1.0)
    Paa, Pax, Pxx = s2 / (lam**2 * gp * (gp + b)), s2 / (lam * (gp + b)), s2
    Qaa = Paa - (e**2 * Paa + 2 * e * K / lam * Pax + (K / lam) ** 2 * Pxx)
    Qax = Pax - (e * eb * Pax + K / lam * eb * Pxx)
    Qxx = Pxx * (1 - eb**2)
    # zero mode (periodic): the integrals directly, K0(v) = E1(b, v)
    e1b, e12b = float(_e1(np.array(b), tau)), float(_e1(np.array(2 * b), tau))
    Qaa = np.where(pos, Qaa, q / (lam**2 * b**2) * (tau - 2 * e1b + e12b))
    Qax = np.where(pos, Qax, q / (lam * b) * (e1b - e12b))
    l11 = np.sqrt(np.maximum(Qaa, 0.0))
    l21 = np.where(l11 > 0, Qax / np.where(l11 > 0, l11, 1.0), 0.0)
    l22 = np.sqrt(np.maximum(Qxx - l21**2, 0.0))
    return e, shift, (K / lam, eb, l11, l21, l22)


def event_depths(obs: Observables) -> tuple[np.ndarray, np.ndarray]:
    """Depths at which anything is recorded (sorted), and the window's sample depths."""
    win = np.arange(obs.window[0], obs.window[1], obs.window_stride) if obs.window else np.zeros(0, int)
    ev = np.union1d(np.union1d(np.array(obs.depths, dtype=int), np.array(obs.profile_depths, dtype=int)), win)
    return ev.astype(np.int64), win.astype(np.int64)


def simulate_continuum(lattice: Lattice, noise: Noise, w0: float, observables: Observables,
                       realisations, *, seed: int = 0, key=(0, 0)) -> Statistics:
    """Realisations of eq. 7 on ``lattice``'s grid; the same :class:`Statistics` as the q-model.

    Realisation ``r`` draws from its own stream of ``SeedSequence(seed, spawn_key=(*key, r))``
    (additive noises: NumPy's PCG64; multiplicative: xoshiro256+ as the q-model) in a fixed
    order, so any grouping of realisations gives identical results.  Recorded per
    realisation: the spatial mean ``W_r(t)``; ``absorbed`` is what left through the walls,
    ``w0 n t / lambda + w0 n - sum_i w_i`` (periodic: 0 up to rounding), residual 0 (the balance is
    the definition here).  Profiles, window sums and histogram as in the q-model (one parity).
    """
    if not math.isfinite(w0) or w0 < 0:
        raise ValueError(f"w0 must be finite and >= 0, got {w0!r}")
    realisations = np.asarray(list(realisations), dtype=np.int64)
    if realisations.size == 0:
        raise ValueError("no realisations to run")
    g = grid(lattice)
    events, win = event_depths(observables)
    record = _Recorder(observables, noise, w0, realisations, g.n, win)
    w = np.full((realisations.size, g.n), float(w0))
    if 0 in events:
        record(0, w)
    if noise.additive:  # NumPy streams, one per realisation
        gens = [np.random.Generator(np.random.PCG64(np.random.SeedSequence(int(seed), spawn_key=(*map(int, key), int(r)))))
                for r in realisations]
        _run_additive(g, noise, w0, events, gens, w, record)
    else:  # xoshiro256+ states for the Numba integrator, seeded exactly as the q-model's
        _run_multiplicative(g, noise, w0, events, seed_states(seed, key, realisations), w, record)
    if not np.all(np.isfinite(record.mean_w)):
        from .records import NonFiniteWeight

        raise NonFiniteWeight(f"non-finite weight in the continuum model ({noise.label}, "
                              f"lattice {lattice.name}, L = {lattice.L})")
    return record.statistics(int(events[-1]) if events.size else 0)


class _Recorder:
    """What the integration records at each event depth ``t`` of every realisation (``record(t, w)``,
    ``w``: ``(R, n)``): the spatial mean and what the walls absorbed, profiles, window sums and
    the histogram of ``v``; :meth:`statistics` gives them as the q-model's :class:`Statistics`."""

    def __init__(self, obs: Observables, noise: Noise, w0: float, realisations: np.ndarray, n: int, win):
        R = realisations.size
        self.obs, self.noise, self.w0, self.realisations, self.n = obs, noise, w0, realisations, n
        self.rec = np.array(obs.depths, dtype=np.int64)
        self.prof = np.array(obs.profile_depths, dtype=np.int64)
        hist = self.hist = obs.histogram
        self.hist_counts = np.zeros((R, (hist.n_bins if hist else 0) + 2), dtype=np.int64)  # per realisation
        self.mean_w = np.zeros((R, self.rec.size))
        self.absorbed = np.zeros((R, self.rec.size))
        self.prof_w = np.zeros((R, self.prof.size, n))
        self.prof_w2 = np.zeros((R, self.prof.size, n))
        self.win_w = np.zeros((R, 1, n))
        self.win_w2 = np.zeros((R, 1, n))
        self.win_layers = np.zeros(1, dtype=np.int64)
        self.in_window = set(win.tolist())
        self.rec_i = {int(t): k for k, t in enumerate(self.rec)}
        self.prof_i = {int(t): k for k, t in enumerate(self.prof)}

    def __call__(self, t, w) -> None:
        n, hist = self.n, self.hist
        if t in self.rec_i:
            tot = w.sum(axis=1)
            self.mean_w[:, self.rec_i[t]] = tot / n
            self.absorbed[:, self.rec_i[t]] = self.w0 * n * (t / self.noise.lam + 1.0) - tot
        if t in self.prof_i:
            self.prof_w[:, self.prof_i[t]] = w
            self.prof_w2[:, self.prof_i[t]] = w * w
        if t in self.in_window:
            self.win_w[:, 0] += w
            self.win_w2[:, 0] += w * w
            self.win_layers[0] += 1
            if hist is not None:
                sc = hist.scale / (t + 1.0) if hist.per_depth else hist.scale
                nbins = hist.n_bins
                v = (w * sc - hist.lo) * (nbins / (hist.hi - hist.lo))
                b = np.full(v.shape, nbins + 1, dtype=np.int64)  # overflow
                b[v < 0] = 0
                ok = (v >= 0) & (v < nbins)
                b[ok] = v[ok].astype(np.int64) + 1
                R = self.realisations.size
                rows = np.repeat(np.arange(R), n).reshape(R, n)
                np.add.at(self.hist_counts, (rows, b), 1)

    def statistics(self, depth: int) -> Statistics:
        """The recorded statistics of a run to ``depth`` layers."""
        n, prof, obs = self.n, self.prof, self.obs

        def dyadic(arr, shape):
            s = DyadicSum(shape)
            for k, r in enumerate(self.realisations):
                s.add_leaf(int(r), arr[k])
            return s

        layers = max(int(self.win_layers[0]), 1)
        win_rm2 = (self.win_w / layers) ** 2
        rprof = self.win_w / layers if obs.window else None
        rmsq = self.win_w2[:, 0].mean(axis=1) / layers if obs.window else None
        updates = int(n * depth * self.realisations.size)
        return Statistics(realisations=self.realisations, depths=self.rec.astype(np.int64), mean_weight=self.mean_w,
                          absorbed=self.absorbed, residual=np.zeros_like(self.mean_w), profile_depths=prof,
                          profile_w=dyadic(self.prof_w, (prof.size, n)), profile_w2=dyadic(self.prof_w2, (prof.size, n)),
                          window_layers=self.win_layers, window_w=dyadic(self.win_w, (1, n)),
                          window_w2=dyadic(self.win_w2, (1, n)), window_rmean2=dyadic(win_rm2, (1, n)),
                          histogram=self.hist_counts.sum(axis=0), final_weights=None, site_updates=updates,
                          realisation_profile=rprof, realisation_mean_sq=rmsq, realisation_histogram=self.hist_counts)


def _run_additive(g, noise, w0, events, gens, w, record):
    m = modes(g, noise, w0)
    V = m.vectors
    R, n = w.shape
    a = w @ V  # (R, n) mode amplitudes
    xi = None
    if noise.kind == "frozen":
        xi = np.stack([gen.standard_normal(n) for gen in gens]) * noise.sigma
    elif noise.kind == "ou":
        s = noise.sigma / math.sqrt(2 * noise.t_c)
        xi = np.stack([gen.standard_normal(n) for gen in gens]) * s  # stationary start
    cache: dict[float, tuple] = {}
    t = 0
    for t_next in events:
        t_next = int(t_next)
        if t_next == 0:
            continue
        tau = float(t_next - t)
        if tau not in cache:
            cache[tau] = _additive_step(m, noise, tau)
        e, shift, c = cache[tau]
        if noise.kind == "white":
            z = np.stack([gen.standard_normal(n) for gen in gens])
            a = e * a + shift + c * z
        elif noise.kind == "frozen":
            a = e * a + shift + c * xi
        else:
            K, eb, l11, l21, l22 = c
            z1 = np.stack([gen.standard_normal(n) for gen in gens])
            z2 = np.stack([gen.standard_normal(n) for gen in gens])
            a = e * a + shift + K * xi + l11 * z1
            xi = eb * xi + l21 * z1 + l22 * z2
        t = t_next
        record(t, a @ V.T)


def stable_step(g: Grid, noise: Noise) -> float:
    """Largest stable Euler step, ``lambda / (Gamma max_i sum_k 1/h_k^2)``: the spectral radius of
    ``-lap`` is at most twice the largest row sum (Gershgorin), and explicit Euler needs
    ``tau Gamma rho / lambda <= 2`` (``4`` layers for the chain)."""
    gam = (noise.gamma or g.gamma) / noise.lam
    return 1.0 / (gam * float(g.nb_weight.sum(axis=1).max()))


def _run_multiplicative(g, noise, w0, events, seeds, w, record):
    """Ito simplified weak Euler in real space (Numba, :func:`.continuum_euler.euler_segment`); one xoshiro256+
    stream per realisation, seeded as the q-model's (``seeds``: ``(4, R)`` states)."""
    from scipy import sparse

    from .continuum_euler import euler_segment  # Numba: loaded where a continuum run needs it

    gam = (noise.gamma or g.gamma) / noise.lam
    tau = noise.step if noise.step is not None else 1.0
    if tau > stable_step(g, noise) * (1 + 1e-12):
        raise ValueError(f"step {tau:g} is above the Euler stability limit {stable_step(g, noise):g} "
                         f"for Gamma = {gam * noise.lam:g} on this grid")
    R, n = w.shape
    A = sparse.csr_matrix(gam * g.laplacian())  # the drift is src - A w
    if noise.kind == "conserved":
        # bonds: each (i, k) with i < neighbour, and every wall bond once; a bond's transfer
        # leaves its first end and arrives at the second (or the wall, index n, which counts 0)
        ii = np.repeat(np.arange(n), g.nb.shape[1])
        jj = g.nb.ravel()
        keep = (jj == n) | (ii < jj)
        bi, bj = ii[keep].astype(np.int64), jj[keep].astype(np.int64)
    else:
        bi = bj = np.zeros(0, dtype=np.int64)
    conserved = noise.kind == "conserved"
    W = np.ascontiguousarray(w)
    S = np.ascontiguousarray(seeds.T)  # (R, 4)
    t = 0
    for t_next in events:
        t_next = int(t_next)
        if t_next == 0:
            continue
        steps = max(1, int(math.ceil((t_next - t) / tau - 1e-9)))
        euler_segment(W, S, A.indptr.astype(np.int64), A.indices.astype(np.int64), A.data,
                       w0 / noise.lam, noise.sigma / noise.lam, conserved, bi, bj, steps, (t_next - t) / steps)
        t = t_next
        record(t_next, W)


def stationary_mean(g: Grid, noise: Noise, w0: float) -> np.ndarray:
    """Exact stationary mean of the grid equation, ``Gamma (-lap)^{-1} w0`` (absorbing walls):
    eq. b6 at the points of an interval, eq. b7 up to the staircase on the disk."""
    return np.linalg.solve((noise.gamma or g.gamma) * g.laplacian(), np.full(g.n, float(w0)))


def stationary_variances(g: Grid, noise: Noise, w0: float = 1.0) -> dict[str, float]:
    """Analytic stationary fluctuations of an additive noise (absorbing walls), as mode sums.

    Per mode (rate ``g_k``): white ``Var a_k = sigma^2/(2 lambda^2 g_k)``; frozen
    ``sigma^2/(lambda^2 g_k^2)``; ou ``s^2/(lambda^2 g_k (g_k + 1/t_c))`` with
    ``s^2 = sigma^2/(2 t_c)``.  Returns the width ``<(1/n) sum_i (w_i - <w_i>)^2>`` =
    ``(1/n) sum_k Var a_k`` and ``Delta W^2`` = ``Var((1/n) sum_i w_i)`` =
    ``sum_k Var a_k (sum_i V_ik / n)^2``.
    """
    if not noise.additive:
        raise ValueError("mode sums exist for the additive noises only")
    m = modes(g, noise, w0)
    gk, lam, s = m.rates, noise.lam, noise.sigma
    if np.any(gk <= 0):
        raise ValueError("a zero mode (periodic walls) has no stationary variance")
    if noise.kind == "white":
        var = s**2 / (2 * lam**2 * gk)
    elif noise.kind == "frozen":
        var = s**2 / (lam**2 * gk**2)
    else:
        var = s**2 / (2 * noise.t_c) / (lam**2 * gk * (gk + 1 / noise.t_c))
    c = m.vectors.sum(axis=0) / g.n
    return {"width2": float(var.sum() / g.n), "dW2": float((var * c**2).sum())}

