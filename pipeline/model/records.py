"""What a Monte Carlo run is asked for and what it returns, without the kernel: the observables
(:class:`Observables`, :class:`Histogram`), the sufficient statistics (:class:`Statistics`), the
realisations' random streams (:func:`stream_key`, :func:`seed_states`) and the kernel's constants
that name a task (:data:`BLOCK`, :data:`DIRICHLET_SAMPLER`).

Numba-free, so that planning a sweep, checking that its tasks are done and building a report do not
load the compiler; :mod:`pipeline.model.engine` runs the kernel.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass
from typing import Sequence

import numpy as np

from .stats import DyadicSum

BLOCK = 32
"""Realisations advanced together (the SIMD lanes); a compile-time constant of the kernel's loops."""
BLOCK_BYTES_PER_BEAD = 32 * 8 * 12
"""Memory of one block of ``BLOCK`` realisations per bead of a layer, for the planner's up-front
check: two layers of state plus the window sums (4 arrays x 2 parities), with slack for the lattice
tables (measured: ~700 B per bead without a window, see tests/stress/test_numerics.py)."""

STATUS_OK = 0
STATUS_NONFINITE = 1

DIRICHLET_SAMPLER = "beta-table-1"
"""Names the kernel's Dirichlet draws (their law and their use of each lane's stream); part of a
Dirichlet task's identity, so that results of another sampler are never taken for this one's."""

SPACING_N = (8, 16)
"""Bead counts (box3, box4) whose uniform and weak fractions are the spacings of ``N - 1`` sorted
unit draws (``streams.units3``, sorted by ``fractions.odd_even_network``; ``kernel._spacings_scatter``)."""
SPACINGS_SAMPLER = "sorted-units3-1"
"""Names those draws (their law and their use of each lane's stream); part of the identity of a task
that uses them, so that results of the earlier sampler (normalised Gamma variates) are never taken
for these.  A change to the draws must rename it."""


class NonFiniteWeight(FloatingPointError):
    """A weight stopped being finite; names the realisation and the depth."""


WEIGHT_RANGE = {"float64": (1e-60, 1e60), "float32": (1e-30, 1e30)}
"""Where the weights of a run may lie, per precision: far inside the normal floating-point range,
so that their squares, their sums over beads, layers and realisations, the exact method's
covariances (``~ w0^2``) and the analysis's fourth moments (the errors of variances and their
bootstrap, ``~ w0^4``: ``1e-240 .. 1e240`` here) neither overflow nor lose precision as subnormals
(float64's normal range is ``2.2e-308 .. 1.8e308``, float32's ``1.2e-38 .. 3.4e38``; float32 runs
keep float64 sums).  At ``w0 = 1e-90`` (inside an earlier range of 1e-100 .. 1e100) the errors of
every variance underflowed to 0 and were shown as exact; at ``1e90`` they overflowed."""

FLOAT32_EXACT = 2.0**24
"""Beyond this magnitude float32 weights lose the grain weight ``w0 = 1`` to rounding."""


def weight_scale(lattice, depth_max: float) -> float:
    """The weights' scale to depth ``depth_max``, in units of ``w0``: the mean's, ``t + 1`` (eq. 1
    summed over a periodic layer), with absorbing walls at most the stationary mean's maximum
    ``L_w^2 / (8 Gamma)`` (eqs. b6, b7).  Single weights exceed it by factors of order one (the
    exponential tail of P(v)), far inside the margins of :data:`WEIGHT_RANGE`."""
    layers = float(depth_max) + 1.0
    if lattice.absorbing:
        layers = min(layers, lattice.wall_span**2 / (8 * lattice.gamma))
    return layers


def check_weights(lattice, w0: float, depth_max: float, precision: str = "float64") -> None:
    """Refuse a run whose weights leave :data:`WEIGHT_RANGE` (``w0`` too small or too large: every
    weight is ``w0`` times those of ``w0 = 1``, so ``w0`` only sets the unit) or, in float32, outgrow
    its mantissa (more than 2^24 grain weights: rounding eats ``w0``).  ``ValueError`` names the
    field (``w0`` or ``precision``) and the value."""
    if w0 == 0:  # weightless layer: the weights are those given at the top, not bounded here
        return
    scale = weight_scale(lattice, depth_max)
    lo, hi = WEIGHT_RANGE[precision]
    if precision == "float32" and scale > FLOAT32_EXACT:
        raise ValueError(f"precision: float32 is unsafe here: weights reach ~{scale * abs(w0):.3g} = "
                         f"{scale:.3g} w0 > 2^24 w0 at depth {depth_max}; use float64")
    if not lo <= abs(w0) <= hi / scale:
        raise ValueError(f"w0: {w0!r} puts the weights at ~{abs(w0):.3g} .. {abs(w0) * scale:.3g}, outside "
                         f"[{lo:g}, {hi:g}], the range in which {precision} holds their squares and sums "
                         f"without overflow or loss of precision; every weight is w0 times those of "
                         f"w0 = 1, so choose a unit of weight that puts w0 near 1")


@dataclass(frozen=True)
class Histogram:
    """Uniform bins of the normalised weight ``v`` on ``[lo, hi)`` (plus under/overflow).

    ``v = w * scale / (t + 1)`` when ``per_depth`` (periodic walls: ``scale = 1/w0``),
    else ``v = w * scale`` (absorbing walls: ``scale = 1/(w0 L^2)``).
    """

    lo: float
    hi: float
    n_bins: int
    scale: float
    per_depth: bool

    @property
    def edges(self) -> np.ndarray:
        return np.linspace(self.lo, self.hi, self.n_bins + 1)


@dataclass(frozen=True)
class Observables:
    """What to accumulate.  Anything left empty costs nothing.

    - ``depths``: depths ``t`` (layers) at which each realisation's ``W_r(t)`` (eq. c1), absorbed
      weight and conservation residual are kept;
    - ``profile_depths``: depths at which ``sum_r w_i`` and ``sum_r w_i^2`` are accumulated;
    - ``window``: ``(start, stop)`` depths, ``stop`` exclusive, over which the profile (and
      ``histogram``, if given) is averaged, sampling every ``window_stride``-th layer (successive
      layers are strongly correlated; an odd stride samples both layer parities).
    """

    depths: tuple[int, ...] = ()
    profile_depths: tuple[int, ...] = ()
    window: tuple[int, int] | None = None
    histogram: Histogram | None = None
    window_stride: int = 1

    def __post_init__(self):
        for name in ("depths", "profile_depths"):
            v = tuple(sorted(set(int(x) for x in getattr(self, name))))
            if v and v[0] < 0:
                raise ValueError(f"{name} must be >= 0, got {v[0]}")
            object.__setattr__(self, name, v)
        if self.window is not None:
            a, b = (int(x) for x in self.window)
            if not 0 <= a < b:
                raise ValueError(f"window must satisfy 0 <= start < stop, got {self.window!r}")
            object.__setattr__(self, "window", (a, b))
        if int(self.window_stride) < 1:
            raise ValueError(f"window_stride must be >= 1, got {self.window_stride!r}")
        if self.histogram is not None and self.window is None:
            raise ValueError("a histogram is accumulated over a window; give window=(start, stop)")

    @property
    def depth_max(self) -> int:
        """Deepest layer any observable reads; the kernel stops there."""
        m = max(self.depths + self.profile_depths + (0,))
        if self.window is not None:
            m = max(m, self.window[1] - 1)
        return m


@dataclass(kw_only=True)  # keywords only: 18 fields, one mis-ordered argument would fail silently
class Statistics:
    """Sufficient statistics of a set of realisations of one parameter point.

    Per realisation (rows in ``realisations`` order): ``mean_weight`` ``W_r(t)`` (R x n_depths),
    ``absorbed`` (cumulative absorbed weight), ``residual`` (relative conservation residual).
    Summed over realisations (:class:`DyadicSum`): ``profile_w``, ``profile_w2``
    (n_profile_depths x n_sites); ``window_w``, ``window_w2`` (parity x n_sites, summed over the
    window's layers too).  ``window_layers[p]``: layers of parity ``p`` in the window.
    ``window_rmean2``: sum over realisations of the square of each realisation's window-average
    of ``w_i`` (parity x n_sites), for the standard error of the window profile.
    ``histogram``: counts (n_bins + 2, under- and overflow first and last).
    """

    realisations: np.ndarray
    depths: np.ndarray
    mean_weight: np.ndarray
    absorbed: np.ndarray
    residual: np.ndarray
    profile_depths: np.ndarray
    profile_w: DyadicSum
    profile_w2: DyadicSum
    window_layers: np.ndarray
    window_w: DyadicSum
    window_w2: DyadicSum
    window_rmean2: DyadicSum
    histogram: np.ndarray
    final_weights: np.ndarray | None = None
    site_updates: int = 0
    realisation_profile: np.ndarray | None = None  # (R, parity, n_sites) window averages, if kept
    realisation_mean_sq: np.ndarray | None = None  # (R,) window average of the site mean of w^2, if kept
    realisation_histogram: np.ndarray | None = None  # (R, n_bins + 2) each realisation's counts

    @property
    def n_realisations(self) -> int:
        return int(self.realisations.size)

    def merge(self, other: "Statistics") -> "Statistics":
        """Statistics of the union of two disjoint realisation sets (same observables)."""
        if not (np.array_equal(self.depths, other.depths)
                and np.array_equal(self.profile_depths, other.profile_depths)
                and np.array_equal(self.window_layers, other.window_layers)):
            raise ValueError("cannot merge statistics of different observables")
        if np.intersect1d(self.realisations, other.realisations).size:
            raise ValueError("cannot merge statistics that share realisations")
        r = np.concatenate([self.realisations, other.realisations])
        order = np.argsort(r, kind="stable")

        def cat(a, b):
            return np.concatenate([a, b])[order]

        fw = rp = ms = rh = None
        if self.final_weights is not None and other.final_weights is not None:
            fw = cat(self.final_weights, other.final_weights)
        if self.realisation_profile is not None and other.realisation_profile is not None:
            rp = cat(self.realisation_profile, other.realisation_profile)
        if self.realisation_mean_sq is not None and other.realisation_mean_sq is not None:
            ms = cat(self.realisation_mean_sq, other.realisation_mean_sq)
        if self.realisation_histogram is not None and other.realisation_histogram is not None:
            rh = cat(self.realisation_histogram, other.realisation_histogram)
        return Statistics(
            realisations=r[order], depths=self.depths, mean_weight=cat(self.mean_weight, other.mean_weight),
            absorbed=cat(self.absorbed, other.absorbed), residual=cat(self.residual, other.residual),
            profile_depths=self.profile_depths, profile_w=self.profile_w.merge(other.profile_w),
            profile_w2=self.profile_w2.merge(other.profile_w2), window_layers=self.window_layers,
            window_w=self.window_w.merge(other.window_w), window_w2=self.window_w2.merge(other.window_w2),
            window_rmean2=self.window_rmean2.merge(other.window_rmean2),
            histogram=self.histogram + other.histogram, final_weights=fw,
            site_updates=self.site_updates + other.site_updates, realisation_profile=rp,
            realisation_mean_sq=ms, realisation_histogram=rh,
        )


def stream_key(*parts: object) -> tuple[int, int]:
    """Stable 128-bit key (two uint64) naming a parameter point's family of random streams."""
    h = hashlib.sha256(repr(parts).encode()).digest()
    return int.from_bytes(h[:8], "little"), int.from_bytes(h[8:16], "little")


def seed_states(seed: int, key: Sequence[int], realisations: np.ndarray) -> np.ndarray:
    """xoshiro256+ states ``(4, R)`` uint64: realisation ``r`` of stream family ``key`` under sweep
    seed ``seed`` always gets ``SeedSequence(seed, spawn_key=(*key, r))``'s state."""
    out = np.empty((4, len(realisations)), dtype=np.uint64)
    for n, r in enumerate(realisations):
        st = np.random.SeedSequence(int(seed), spawn_key=(*map(int, key), int(r)))
        out[:, n] = st.generate_state(4, np.uint64)
        if not out[:, n].any():  # pragma: no cover - probability 2^-256
            out[0, n] = 1
    return out
