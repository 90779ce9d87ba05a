"""Sweep -> plan: parameter points, the observables each needs, and tasks.

The scenes decide the work.  Each scene declares what it reads (:func:`pipeline.scene_registry.scenes`); a point is
simulated only if some scene needs it, and only the observables and depths some scene reads are
accumulated.  In particular the periodic mean weight, exactly ``w0 (t + 1)`` by conservation, is
never simulated for its own sake, and no histogram is made unless a distribution scene asks.
Monte Carlo that only a stationary window reads (P(v), the profile) starts, with walls, at the
exact stationary mean instead of the paper's empty top layer (:func:`initial_layer`): no transient
of the mean to wait out, the window about half as deep.
"""

from __future__ import annotations

import hashlib
import json
import math
from dataclasses import dataclass, field, replace
from functools import cached_property, lru_cache

import numpy as np

from . import rates
from .errors import PlanError
from .scene_registry import SCENES, scenes as registered_scenes
from .model.continuum import continuum_lattice
from .model.records import (BLOCK, BLOCK_BYTES_PER_BEAD, DIRICHLET_SAMPLER, SPACING_N, SPACINGS_SAMPLER, Histogram,
                            Observables, check_weights)
from .model.lattice import LATTICE_SHAPE, Lattice, make_lattice
from .model.qdist import AxisEntry, QDist
from .spec import Sweep, boundary_label, q_dist_label, q_dist_of

SCHEMA_VERSION = 5
"""Bump when a task file's content would change for the same task (kernel, statistics, layout)."""

# What each scene reads, which boundaries it needs simulated (periodic W(t) is exact, so only the
# distribution scene simulates periodic points) and what the exact method gives it: the registry.
REALISATION_PROFILE_LIMIT = 4_000_000
"""Keep every realisation's window profile (for bootstrap errors of profile fits) up to this many
numbers per point (32 MB); beyond it only sums are kept and fit errors assume independent sites."""
REALISATION_PROFILE_DATASET_BYTES = 2**30
"""...and only while the dataset's array of them, dense over the axes' product with the largest
realisation count and layer of any point, stays within this (1 GiB); else no point keeps them."""


def kernel_rate(lattice: str, q_dist: QDist, precision: str = "float64") -> float:
    """Site-updates per second of one worker for this lattice, q-distribution and precision, as
    calibrated on this machine (:mod:`pipeline.rates`, ``python -m pipeline bench rates``)."""
    return rates.kernel_rate(lattice, q_dist.name, precision)


@dataclass(frozen=True)
class Point:
    """One parameter point of the sweep."""

    lattice: str
    L: int
    boundary: tuple[str, ...]
    q_dist: AxisEntry  # QDist, or Noise: the continuum model of eq. 7 on this lattice's geometry
    w0: float

    @property
    def continuum(self) -> bool:
        return self.q_dist.model == "continuum"

    @property
    def boundary_label(self) -> str:
        return boundary_label(self.boundary)

    @property
    def is_absorbing(self) -> bool:
        return "absorbing" in self.boundary

    def key(self) -> tuple:
        """Canonical identity (streams, hashes): everything that defines the model."""
        return (self.q_dist.model, self.lattice, self.L, self.boundary, *self.q_dist.identity(), float(self.w0))

    def build_lattice(self) -> Lattice:
        """The q-model lattice, or for a continuum point its grid (one parity, see continuum.py)."""
        if self.continuum:
            return continuum_lattice(self.lattice, self.L, self.boundary)
        return make_lattice(self.lattice, self.L, self.boundary)


@dataclass(frozen=True, kw_only=True)
class PointPlan:
    point: Point
    realisations: int
    observables: Observables
    scenes: tuple[str, ...]
    window: tuple[int, int] | None
    sites: float
    keep_realisation_profiles: bool = False
    exact_needs: frozenset = frozenset()
    exact_scenes: tuple[str, ...] = ()
    schedule: tuple[int, ...] = ()  # depths of depth-resolved scenes, whatever the method
    reference_needs: frozenset = frozenset()  # exact values the Monte Carlo scenes are compared with
    covariance_depth: int = 0  # the covariance march stops at this depth (cost)
    method_costs: tuple = ()  # (scene, exact CPU-s, Monte Carlo CPU-s) of each method: auto decision
    initial: str = "empty"  # the Monte Carlo top layer: see :data:`INITIAL_LAYERS`
    mc_window: tuple[int, int] | None = None  # the window Monte Carlo samples, if not ``window``

    @property
    def sampled_window(self) -> tuple[int, int] | None:
        """The window the Monte Carlo samples (histogram, profile, W in the window): ``window``, the
        stationary window of the protocol (which fixes the fit ranges and the exact scenes'
        depths), or with ``initial`` ``stationary_mean`` an earlier one (:func:`window_for`)."""
        return self.mc_window if self.mc_window is not None else self.window

    @property
    def site_updates(self) -> float:
        if not self.mc_scenes:
            return 0.0
        return self.sites * self.observables.depth_max * self.realisations

    @property
    def mc_scenes(self) -> tuple[str, ...]:
        return tuple(s for s in self.scenes if s not in self.exact_scenes)


class _Stored:
    """A unit of work named by its identity: ``hash`` (of :meth:`identity`) and the file it is
    stored in, ``<FILE_PREFIX>-<hash>.nc``; the one place identity, hash and file name meet."""

    FILE_PREFIX = ""

    def identity(self) -> dict:  # pragma: no cover - each kind of task defines its own
        raise NotImplementedError

    @property
    def hash(self) -> str:
        return _identity_hash(self.identity())

    @property
    def filename(self) -> str:
        return f"{self.FILE_PREFIX}-{self.hash[:32]}.nc"


@dataclass(frozen=True)
class ExactTask(_Stored):
    """The exact moments one point needs: for the scenes served by the exact method
    (the registry's ``Scene.exact``) and as the predictions its Monte Carlo scenes are compared with
    (:func:`reference_needs`).  ``window``/``stride``: the sampled window layers (periodic
    ``v`` variance); ``covariance_depth``: the covariance march stops there."""

    point: Point
    needs: frozenset
    depths: tuple[int, ...]
    window: tuple[int, int] | None = None
    stride: int = 1
    covariance_depth: int = 0
    FILE_PREFIX = "exact"

    def identity(self) -> dict:
        return {"schema": SCHEMA_VERSION, "kind": "exact", "point": list(map(_jsonable, self.point.key())),
                "needs": sorted(self.needs), "depths": list(self.depths),
                "window": list(self.window) if self.window else None, "stride": self.stride,
                "covariance_depth": self.covariance_depth}

    @property
    def seconds(self) -> float:
        """Estimated CPU-seconds (the exact method's cost model, as the planner prices it)."""
        if self.point.continuum:
            return 0.0
        return _exact_cost(set(self.needs), self.point.build_lattice(), float(max(self.depths, default=0)),
                           self.covariance_depth)


@dataclass(frozen=True)
class Task(_Stored):
    """A block of realisations of one point: the unit of work, of storage and of resume."""

    point: Point
    observables: Observables
    start: int
    stop: int
    seed: int
    precision: str
    keep_realisation_profiles: bool = False
    seconds: float = field(default=0.0, compare=False)  # estimated CPU-seconds (scheduling only)
    initial: str = "empty"  # the top layer: w0 everywhere, or the exact stationary mean profile
    FILE_PREFIX = "task"

    def identity(self) -> dict:
        o = self.observables
        return {
            "schema": SCHEMA_VERSION, "point": list(map(_jsonable, self.point.key())),
            "depths": list(o.depths), "profile_depths": list(o.profile_depths),
            "window": list(o.window) if o.window else None, "window_stride": o.window_stride,
            "histogram": None if o.histogram is None else [o.histogram.lo, o.histogram.hi,
                                                           o.histogram.n_bins, o.histogram.scale,
                                                           o.histogram.per_depth],
            "realisations": [self.start, self.stop], "seed": self.seed, "precision": self.precision,
            "realisation_profiles": self.keep_realisation_profiles,
            **({"dirichlet_sampler": DIRICHLET_SAMPLER} if getattr(self.point.q_dist, "name", None) == "dirichlet"
               else {}),
            **({"spacings_sampler": SPACINGS_SAMPLER} if _draws_spacings(self.point) else {}),
            **({"initial": self.initial} if self.initial != "empty" else {}),  # the paper's start: hashes as before
        }

    @property
    def site_updates(self) -> float:
        return _sites_per_layer(self.point) * self.observables.depth_max * (self.stop - self.start)


def _draws_spacings(point: Point) -> bool:
    """Whether the point's fractions are the kernel's sorted spacings (uniform or weak q on box3,
    box4), whose sampler then names its tasks (hashes of every other task as before)."""
    return (getattr(point.q_dist, "name", None) in ("uniform", "weak")
            and LATTICE_SHAPE.get(point.lattice, (0, 0))[1] in SPACING_N)


@dataclass
class Plan:
    sweep: Sweep
    points: list[PointPlan]
    skipped: list[tuple[Point, str]] = field(default_factory=list)

    # computed once: a plan is not changed after planning, and the runner, the merge and the
    # command line each read these lists several times
    @cached_property
    def tasks(self) -> list[Task]:
        return [t for pp in self.points if pp.mc_scenes for t in tasks_for(pp, self.sweep)]

    @cached_property
    def exact_tasks(self) -> list[ExactTask]:
        """Each point's exact moments: one task, or two where the covariance march is long enough
        (:data:`SPLIT_MARCH_SECONDS`) that the rest (the stationary solve, the means) is worth
        running beside it on another worker (fig.yaml's L = 400: the march is the sweep's longest
        task).  A point's tasks share their depths; the runner merges their arrays."""
        out = []
        for pp in self.points:
            needs = pp.exact_needs | pp.reference_needs
            if not needs:
                continue
            task = ExactTask(pp.point, needs, pp.schedule, pp.window, pp.observables.window_stride,
                             pp.covariance_depth)
            rest = needs - {"covariance"}
            if "covariance" in needs and rest - {"means"} and not pp.point.continuum:
                lat = pp.point.build_lattice()
                march = _exact_cost({"covariance"}, lat, float(pp.covariance_depth), pp.covariance_depth)
                if march >= SPLIT_MARCH_SECONDS and _exact_cost(set(rest), lat, float(max(pp.schedule, default=0))) \
                        >= SPLIT_REST_SECONDS:
                    out += [replace(task, needs=frozenset({"covariance"})),
                            replace(task, needs=frozenset(rest), covariance_depth=0)]
                    continue
            out.append(task)
        return out

    @property
    def site_updates(self) -> float:
        return sum(pp.site_updates for pp in self.points)


def _identity_hash(identity: dict) -> str:
    """sha256 of the canonical (sorted-key) JSON of everything that determines a file's content."""
    blob = json.dumps(identity, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(blob.encode()).hexdigest()


@lru_cache(maxsize=256)
def _sites_per_layer(point: Point) -> float:
    return point.build_lattice().sites_per_layer


def _jsonable(x):
    if isinstance(x, tuple):
        return [_jsonable(y) for y in x]
    return x


def expand_points(sweep: Sweep) -> list[Point]:
    """Cartesian product of the axes, with ``zip`` groups varying together (:meth:`Sweep.combinations`)."""
    points = []
    for v in sweep.combinations():
        b = v["boundary"]
        boundary = (b,) if isinstance(b, str) else tuple(b)
        points.append(Point(v["lattice"], int(v["L"]), boundary, q_dist_of(v["q_dist"]), float(v["w0"])))
    return points


def _layers(value: float, unit: str, L: int) -> float:
    return value * L * L if unit == "L2" else value


def window_for(sweep: Sweep, point: Point, initial: str = "empty") -> tuple[int, int]:
    """The stationary window ``[start, stop)`` in layers.

    ``start: auto`` puts it where the slowest mode of the mean (relaxation depth ``tau`` of the
    point's own lattice and walls; periodic points: of the same lattice walled on every axis) has
    decayed below ``transient_tolerance``:
    ``start = tau ln(1 / tolerance)`` (the slowest mode carries at most all of the deficit).
    A run started at the stationary mean (``initial``, :func:`stationary_start`) has no transient
    of the mean; its window starts where its second moments are within the tolerance.
    """
    w = sweep.window
    if w.start == "auto" and initial == "stationary_mean":
        lat = point.build_lattice()  # q-model only: initial_layer gives continuum points the empty start
        x = stationary_start(point.lattice, point.L, point.boundary, point.q_dist, w.transient_tolerance)
        if x is None:
            raise PlanError(f"initial: stationary_mean: for {point.lattice} q_dist {point.q_dist.label} the "
                            f"second moments relax no faster from the stationary mean than from an empty top "
                            f"layer; use initial: empty (or auto), or give window.start")
        start = x * lat.relaxation_depth
    elif w.start == "auto":
        # the point's own walls: a channel (walls on one axis) relaxes half as fast as the silo
        # walled on every axis.  Periodic points, which never become stationary, keep the silo's
        # depth as their convention for where P(v) is sampled.
        lat = point.build_lattice() if point.is_absorbing else make_lattice(point.lattice, point.L, "absorbing")
        tau = _relaxation_depth(lat)
        if point.continuum and point.q_dist.gamma is not None:  # rates scale with Gamma/lambda
            tau *= lat.gamma * point.q_dist.lam / point.q_dist.gamma
        elif point.continuum:
            tau *= point.q_dist.lam
        start = tau * math.log(1.0 / w.transient_tolerance)
    else:
        start = _layers(w.start, w.unit, point.L)
    length = _layers(w.length, w.unit, point.L)
    _checked_depth(start + length, "window", {"start": w.start, "length": w.length}, w.unit, point)
    a = int(math.ceil(start))
    return a, a + max(1, int(round(length)))


@lru_cache(maxsize=256)
def _exact_relaxation_depth(lattice: str, L: int, boundary: tuple[str, ...]) -> float:
    from .model.exact import slowest_mode_depth

    return slowest_mode_depth(make_lattice(lattice, L, boundary))


def _relaxation_depth(lat) -> float:
    """Layers per e-fold of the slowest mode of the mean, as the auto window reads it: the
    continuum's ``1 / (Gamma k_1^2)`` (within 1.5 % of the exact rate, or longer, for chain,
    chain3, box and hcp), but exact for the disk, whose stair-step wall the continuum radius
    misses by 1-9 % (R = 64 ... 4): at R = 5 the window started with 1.2e-3 of the transient
    left against the tolerance 1e-3 (``slowest_mode_depth``: 0.01-1 s to R = 64, cached)."""
    if lat.name == "disk":
        return _exact_relaxation_depth(lat.name, lat.L, tuple(lat.boundary))
    return lat.relaxation_depth


INITIAL_LAYERS = ("auto", "empty", "stationary_mean")
"""The Monte Carlo top layer (the sweep's ``initial``): ``empty``, ``w0`` on every bead (the
paper); ``stationary_mean``, the exact stationary mean profile of the walls' problem
(:func:`pipeline.model.exact.stationary_mean`), so that the window is reached in about half the
depth (:func:`stationary_start`); ``auto``, the latter at every absorbing point whose Monte Carlo
scenes read the window only (no W(t) transient) where it is the shorter way."""
START_PROBE_SIZE = {"chain": 16, "chain3": 16, "box": 8, "hcp": 8, "disk": 6, "box3": 4, "box4": 3}
START_MARGIN = 1.05
"""The relaxation from the stationary mean is measured exactly on the same lattice, boundary and
q at a small size (:data:`START_PROBE_SIZE`, ~0.01-0.05 s), in units of the slowest mode's depth
``tau``, and carried to the point's size with ``START_MARGIN``: measured for uniform q, the
depth / tau varies by < 1 % with size (chain 3.63, 3.62, 3.59 tau at L = 16, 24, 80; box 3.65,
3.68, 3.67, 3.68 at L = 8, 12, 16, 20; hcp 3.65, 3.67 at 8, 12; disk 3.90, 3.89, 3.76 at R = 6,
8, 12; against 6.91 tau from an empty top layer at tolerance 1e-3)."""


def stationary_start(lattice: str, L: int, boundary: tuple[str, ...], q_dist: QDist,
                     tolerance: float) -> float | None:
    """Window start, in units of the relaxation depth ``tau`` of the point's lattice, of a run
    whose top layer is the stationary mean: where every second moment of the probe lattice (the
    point's own up to :data:`START_PROBE_SIZE`, else that size) is within ``tolerance`` for good
    (:func:`~pipeline.model.exact.stationary_start_depth`), times :data:`START_MARGIN`; ``None``
    if that is no earlier than the empty start's ``tau ln(1 / tolerance)`` (strong noise, e.g.
    ``singular`` q)."""
    return _probed_start(lattice, min(L, START_PROBE_SIZE[lattice]), boundary, q_dist, tolerance)


@lru_cache(maxsize=128)
def _probed_start(lattice: str, size: int, boundary: tuple[str, ...], q_dist: QDist, tolerance: float) -> float | None:
    from .model import exact

    probe = make_lattice(lattice, size, boundary)
    tau = probe.relaxation_depth
    empty = math.log(1.0 / tolerance)
    depth = exact.stationary_start_depth(probe, q_dist, tolerance, tau * empty)
    if depth is None or START_MARGIN * depth / tau >= empty:
        return None
    return START_MARGIN * depth / tau


def initial_layer(sweep: Sweep, point: Point, mc_scenes, needs: set) -> str:
    """The point's Monte Carlo top layer (:data:`INITIAL_LAYERS`) for the sweep's ``initial``."""
    if sweep.initial == "empty" or not mc_scenes:
        return "empty"
    if not point.is_absorbing or point.continuum:
        if sweep.initial == "stationary_mean":
            why = ("the continuum model is simulated from its own empty start" if point.continuum else
                   "periodic walls have no stationary mean (W = w0 (t + 1))")
            raise PlanError(f"initial: stationary_mean: {point.lattice} L = {point.L} {point.boundary_label} "
                            f"{point.q_dist.label} runs Monte Carlo, and {why}; use initial: auto, which takes "
                            f"it wherever it applies")
        return "empty"
    if "depths" in needs:
        if sweep.initial == "stationary_mean":
            shows = sorted(s for s in mc_scenes if SCENES[s].depth_resolved)
            raise PlanError(f"initial: stationary_mean: the Monte Carlo scenes {shows} of {point.lattice} "
                            f"L = {point.L} show W(t) from the paper's empty top layer; serve them exactly "
                            f"or use initial: empty (or auto)")
        return "empty"
    if sweep.initial == "stationary_mean":
        return "stationary_mean"
    if sweep.window.start != "auto" or stationary_start(point.lattice, point.L, point.boundary,
                                                        point.q_dist, sweep.window.transient_tolerance) is None:
        return "empty"
    return "stationary_mean"


def window_stride(sweep: Sweep, point: Point) -> int:
    """Sampling stride of the window (odd, so both layer parities are sampled)."""
    s = sweep.window.stride
    s = max(1, round(point.L / 8)) if s == "auto" else int(s)
    return s if s % 2 == 1 else s + 1


MAX_DEPTH = 10**13
"""The deepest layer a sweep may ask for (far below int64's 9.2e18 and float64's exact integers,
2^53 = 9.0e15; a chain of L = 3 takes ~4 CPU-days per block of realisations to get there)."""
MAX_TASK_SECONDS = 1e6
"""Most estimated CPU-seconds (11.6 days) of one task, a block of 32 realisations that cannot be
split further: beyond it a task is refused at planning, saying why, instead of starting a run of
years (``depths.max: 1e15`` in units of L^2 planned one of 2.9e10 CPU-s)."""


def _checked_depth(layers: float, field: str, value, unit: str, point: Point) -> float:
    if not layers <= MAX_DEPTH:
        raise PlanError(f"{field}: {value!r} {unit} is {layers:.3g} layers at L = {point.L}; the deepest "
                        f"layer a sweep may ask for is {MAX_DEPTH:.0e}")
    return layers


def depth_schedule(sweep: Sweep, point: Point) -> np.ndarray:
    s = sweep.depths
    t_max = _checked_depth(_layers(s.max, s.unit, point.L), "depths.max", s.max, s.unit, point)
    if s.spacing == "log":
        t = np.geomspace(1.0, max(t_max, 1.0), s.points)
    else:
        t = np.linspace(0.0, t_max, s.points)
    return np.unique(np.concatenate([[0], np.round(t)]).astype(np.int64))


def collapse_end(lat: Lattice) -> int:
    """``ceil(2 L_s^2)``: the deepest layer the collapse of ``Delta W^2(t)`` reads
    (:data:`COLLAPSE_DEPTH`).  A point whose scenes read ``Delta W^2(t)`` records it (plan_sweep),
    so that the covariance march stops there, not at the next depth of a log schedule, up to ~25 %
    deeper (fig.yaml's L = 400 marched 16 % more)."""
    return int(math.ceil(COLLAPSE_DEPTH * lat.scale_length**2))


def covariance_depth(lat: Lattice, schedule) -> int:
    """The depth the covariance march stops at: the first recorded depth at or beyond the deepest
    ``t / L_s^2`` a scene reads from the exact ``Delta W^2(t)`` (:func:`collapse_end`, the
    collapse's range, which must be covered to its end), or the schedule's end if that is sooner.
    Deeper, ``Delta W^2`` is stationary to the window's tolerance and read from the stationary state."""
    need = collapse_end(lat)
    beyond = [t for t in schedule if t >= need]
    return int(min(beyond)) if beyond else int(max(schedule, default=0))


def _exact_cost(needs: set, lat: Lattice, layers: float, march_depth: int | None = None) -> float:
    """Estimated CPU-seconds of the exact ``needs`` of a point to depth ``layers``; the covariance
    march to ``march_depth`` (default: the collapse's end, ~1.25 of it on a log schedule)."""
    from .rates import covariance_layer_seconds, means_seconds, stationary_estimate

    cost = 0.0
    if needs & {"means", "covariance"}:  # the task computes W(t) for either (execute.compute_exact)
        cost += means_seconds(lat, layers)
    if "covariance" in needs:
        if march_depth is None:
            march_depth = min(layers, 1.25 * COLLAPSE_DEPTH * lat.scale_length**2)
        cost += march_depth * covariance_layer_seconds(lat, rates.march_cost())
    if "stationary" in needs:
        cost += stationary_estimate(lat)[0]  # the box's separable solve: O(n^2.5)
    return cost


def _scene_methods(sweep: Sweep, point: Point, lat: Lattice, scenes: tuple[str, ...]
                   ) -> tuple[tuple[str, ...], tuple[tuple[str, float, float], ...]]:
    """The scenes of ``point`` done by the exact method, and for each ``auto`` scene that could be
    ``(scene, exact CPU-s, Monte Carlo CPU-s)``: the two marginal costs it was decided by.
    ``auto``: exact where the exact parts it needs beyond those the point's other exact scenes
    already compute (e.g. fig4's means come with fig1's) cost less than Monte Carlo of the scene
    at the sweep's realisations together with the exact references that Monte Carlo would be
    compared with (:func:`reference_needs`; e.g. a march affordable as fig4's reference makes
    fig4 exact)."""
    from .model.exact import max_sites

    R = sweep.realisations_for(point.L)
    schedule = tuple(depth_schedule(sweep, point).tolist())
    exact, auto = [], {}
    for s in scenes:
        opt = sweep.scenes[s]
        method = opt.method if opt is not None else "auto"
        needs = SCENES[s].exact
        limit = 0 if needs is None or point.continuum else max_sites(lat, "covariance" not in needs)
        available = (needs is not None and not point.continuum and lat.n_sites <= limit
                     and (point.is_absorbing or "stationary" not in needs))
        if method == "exact" and not available:
            why = ("the exact moments are the q-model's; continuum points are simulated" if point.continuum
                   else SCENES[s].no_exact_because if needs is None else
                   f"the {lat.n_sites}-bead layers exceed the exact method's {limit}")
            raise PlanError(f"scenes.{s}.method: exact is not available for {point.lattice} L = {point.L} "
                            f"{point.boundary_label} ({why})")
        if method == "exact":
            exact.append(s)
        elif method == "auto" and available:
            layers = float(depth_schedule(sweep, point).max())
            if SCENES[s].exact_cost_to_window:
                layers = max(layers, window_for(sweep, point)[1])
            mc = lat.sites_per_layer * layers * R / kernel_rate(point.lattice, point.q_dist, sweep.precision)
            # left to Monte Carlo, the scene still has its exact references computed (its flags
            # compare with them): those come with that choice
            refs, march = reference_needs(point, lat, (s,), schedule)
            auto[s] = (needs, layers, mc, refs, march)
    chosen = set()
    while True:  # a scene taken exactly can make another's marginal cost smaller: repeat until none changes
        bought = set().union(*(SCENES[s].exact for s in exact + sorted(chosen)))
        more = {s for s, (needs, layers, mc, refs, march) in auto.items()
                if s not in chosen and _exact_cost(set(needs) - bought, lat, layers)
                < mc + _exact_cost(set(refs) - bought, lat, layers, march)}
        if not more:
            break
        chosen |= more
    costs = []
    for s, (needs, layers, mc, refs, march) in auto.items():
        others = set().union(*(SCENES[o].exact for o in exact + sorted(chosen) if o != s))
        costs.append((s, _exact_cost(set(needs) - others, lat, layers),
                      mc + _exact_cost(set(refs) - others, lat, layers, march)))
    return tuple(s for s in scenes if s in exact or s in chosen), tuple(costs)


SPLIT_MARCH_SECONDS = 4.0
SPLIT_REST_SECONDS = 0.25
"""A point's exact moments are two tasks when its covariance march costs at least
``SPLIT_MARCH_SECONDS`` and the rest (stationary solve, means) at least ``SPLIT_REST_SECONDS``."""
REFERENCE_SECONDS = 30.0
"""Most CPU-seconds one point's covariance march may cost as a reference for a Monte Carlo scene
(beyond it the scene's collapse has no exact prediction and says so)."""
COLLAPSE_DEPTH = 2.0
"""Deepest ``t / L_s^2`` the collapse of ``Delta W^2`` reads (``fits.fit_collapse``'s range)."""


def reference_needs(point: Point, lat: Lattice, scenes, schedule) -> tuple[frozenset, int]:
    """The exact values that the Monte Carlo ``scenes`` of ``point`` are compared with, and the
    depth the covariance march stops at: means on the schedule, the stationary state, the
    transient ``Delta W^2`` (if the march is affordable) and, with periodic walls, the variance of
    ``v`` for P(v).  A flag in the report compares a measurement with these exact values at the
    point's own size and protocol, never with an asymptotic law only."""
    from .machine import usable_memory_bytes
    from .model.exact import MAX_EXACT_SITES, max_sites, translation_invariant
    from .rates import stationary_fits

    if point.continuum:
        return frozenset(), 0
    wanted = set().union(*(SCENES[s].references for s in scenes))
    needs = set()
    depth = 0
    if point.is_absorbing:
        if "means" in wanted and schedule:
            needs.add("means")
        if ("stationary" in wanted and lat.n_sites <= max_sites(lat, True)
                and stationary_fits(lat, usable_memory_bytes())):
            needs.add("stationary")
        if "covariance" in wanted and schedule and lat.n_sites <= MAX_EXACT_SITES:
            depth = covariance_depth(lat, schedule)
            if _exact_cost({"covariance"}, lat, depth, depth) <= REFERENCE_SECONDS:
                needs.add("covariance")
            else:
                depth = 0
    elif ("periodic_v" in wanted and translation_invariant(lat)
          and not point.continuum and point.q_dist.name in ("uniform", "dirichlet")):
        needs.add("periodic_v")
    return frozenset(needs), depth


def plan_sweep(sweep: Sweep) -> Plan:
    """Which points to run with which observables and methods, derived from the scenes."""
    registered_scenes()  # the scene modules register themselves on first use
    plans, skipped = [], []
    for point in expand_points(sweep):
        lat = point.build_lattice()
        boundary_kind = "absorbing" if point.is_absorbing else "periodic"
        scenes = tuple(s for s in sweep.scenes if boundary_kind in SCENES[s].boundaries)
        if not scenes:
            skipped.append((point, "no scene needs it (periodic W(t) = w0 (t+1) is exact)"))
            continue
        exact_scenes, method_costs = _scene_methods(sweep, point, lat, scenes)
        mc_scenes = [s for s in scenes if s not in exact_scenes]
        if mc_scenes and sweep.keep.realisations is False:
            raise PlanError(f"keep.realisations: false, but {point.lattice} L = {point.L} {point.boundary_label} "
                            f"runs {', '.join(mc_scenes)} by Monte Carlo, whose errors are bootstraps over "
                            f"the realisations: keep them (auto) or make those scenes exact")
        exact_needs = frozenset().union(*(SCENES[s].exact for s in exact_scenes))
        needs = set().union(*(SCENES[s].observables for s in mc_scenes))
        any_depths = any(SCENES[s].depth_resolved for s in scenes)
        initial = initial_layer(sweep, point, mc_scenes, needs)
        # the protocol's stationary window (fit ranges, the exact scenes' depths), whatever the
        # Monte Carlo start; the Monte Carlo samples its own where it starts at the stationary mean
        window = window_for(sweep, point) if (needs | set().union(*(SCENES[s].observables for s in scenes))) \
            & {"stationary", "profile", "histogram"} else None
        mc_window = window_for(sweep, point, initial) if window is not None and initial != "empty" else None
        sampled = mc_window or window
        schedule = set(depth_schedule(sweep, point).tolist()) if any_depths else set()
        if schedule and point.is_absorbing and any(
                "covariance" in (SCENES[s].exact or frozenset()) | SCENES[s].references for s in scenes):
            # Delta W^2(t) is read to the collapse's end: a depth of every method's record
            end = collapse_end(lat)
            if end <= max(schedule):
                schedule.add(end)
        if any_depths and window is not None and any(SCENES[s].window_in_schedule for s in scenes):
            a, b = window
            schedule |= set(np.unique(np.linspace(a, b - 1, sweep.window.points).round().astype(int)).tolist())
        depths = set()
        if "depths" in needs:
            depths |= schedule
        if "stationary" in needs:
            a, b = sampled
            depths |= set(np.unique(np.linspace(a, b - 1, sweep.window.points).round().astype(int)).tolist())
        hist = None
        if "histogram" in needs:
            per_depth = not point.is_absorbing
            scale = 1.0 / point.w0 if per_depth else 1.0 / (point.w0 * point.L**2)
            hist = Histogram(0.0, sweep.histogram.v_max, sweep.histogram.bins, scale, per_depth)
        obs = Observables(depths=tuple(sorted(depths)),
                          window=sampled if needs & {"profile", "histogram"} else None,
                          histogram=hist, window_stride=window_stride(sweep, point))
        R = sweep.realisations_for(point.L)
        keep = "profile" in needs and lat.n_sites * lat.n_parity * R <= REALISATION_PROFILE_LIMIT
        full_schedule = tuple(sorted(schedule | depths))
        ref, cov_depth = reference_needs(point, lat, mc_scenes, full_schedule)
        if "covariance" in exact_needs:
            # with no Monte Carlo W(t) on the point's depths, the march stops at the collapse's end,
            # a depth recorded for it (a Monte Carlo W(t) would have no value there)
            cov_depth = covariance_depth(lat, full_schedule)
        _check_weight_range(sweep, point, lat, obs.depth_max if mc_scenes else None,
                            max(full_schedule + ((window[1] - 1,) if window else ()), default=0))
        plans.append(PointPlan(point=point, realisations=R, observables=obs, scenes=scenes, window=window,
                               sites=lat.sites_per_layer, keep_realisation_profiles=keep,
                               exact_needs=exact_needs, exact_scenes=exact_scenes, schedule=full_schedule,
                               reference_needs=ref - exact_needs, covariance_depth=cov_depth,
                               method_costs=method_costs, initial=initial, mc_window=mc_window))
    plan = Plan(sweep, _profiles_within_budget(sweep, plans), skipped)
    check_blocks_fit(plan)
    _check_dataset_fits(plan)
    _check_exact_fits(plan)
    _check_task_seconds(plan)
    return plan


def _check_task_seconds(plan: Plan) -> None:
    """Refuse a task estimated beyond :data:`MAX_TASK_SECONDS` (one block of realisations, run to
    the point's deepest layer, is the smallest piece of work there is)."""
    for t in plan.tasks:
        if t.seconds > MAX_TASK_SECONDS:
            p = t.point
            raise PlanError(f"depths: one task of {p.lattice} L = {p.L} {p.boundary_label} {p.q_dist.label} "
                            f"(a block of realisations to depth {t.observables.depth_max}) is estimated at "
                            f"{t.seconds:.3g} CPU-s, beyond the {MAX_TASK_SECONDS:.0e} a task may take; "
                            f"ask for fewer layers (depths.max, window) or a smaller L")


def _check_weight_range(sweep: Sweep, point: Point, lat: Lattice, mc_depth: int | None, depth: int) -> None:
    """Refuse, before any work, a point whose weights would leave the range its arithmetic keeps
    exact (:func:`pipeline.model.records.check_weights`): the Monte Carlo state in the sweep's
    ``precision`` to ``mc_depth`` (``None``: no Monte Carlo), the exact moments (float64) to ``depth``."""
    try:
        if mc_depth is not None:
            check_weights(lat, point.w0, mc_depth, sweep.precision)
        check_weights(lat, point.w0, depth, "float64")
    except ValueError as e:
        raise PlanError(f"{e} ({point.lattice} L = {point.L} {point.boundary_label} "
                        f"{point.q_dist.label} w0 = {point.w0:g})") from None


def _profiles_within_budget(sweep: Sweep, plans: list[PointPlan]) -> list[PointPlan]:
    """:data:`REALISATION_PROFILE_DATASET_BYTES`: a sweep that zips small and large lattices, or
    many realisations with large layers, keeps no per-realisation profiles at all."""

    if not any(pp.keep_realisation_profiles for pp in plans):
        return plans
    R = max(pp.realisations for pp in plans if pp.mc_scenes)
    n = max(pp.point.build_lattice().n_sites for pp in plans)
    if 8.0 * slots(Plan(sweep, plans)) * R * 2 * n <= REALISATION_PROFILE_DATASET_BYTES:
        return plans
    return [replace(pp, keep_realisation_profiles=False) for pp in plans]


def check_blocks_fit(plan: Plan) -> None:
    """Refuse, before any work, a Monte Carlo point whose block of ``BLOCK`` realisations would
    need more than 80 % of this machine's memory (:data:`~pipeline.model.records.BLOCK_BYTES_PER_BEAD`
    per bead of a layer).  The sweep file's own limit (``spec.MAX_SITES``) is the same on every
    machine; this one is the machine's (:mod:`pipeline.machine`)."""
    from .machine import machine_memory_bytes

    ram = machine_memory_bytes()
    if ram is None:
        return
    for pp in plan.points:
        need = pp.sites * BLOCK_BYTES_PER_BEAD
        if pp.mc_scenes and need > 0.8 * ram:
            p = pp.point
            raise PlanError(f"lattice {p.lattice} with L = {p.L} has ~{pp.sites:.3g} beads per layer; a block of "
                            f"{BLOCK} realisations would need ~{need / 2**30:.1f} GiB per worker; this machine "
                            f"has {ram / 2**30:.1f} GiB")


def _check_dataset_fits(plan: Plan) -> None:
    """Refuse, before any work, a sweep whose dataset could not be built in this machine's memory
    (its arrays are dense over the axes' product: see :func:`dense_bytes`)."""
    from .machine import machine_memory_bytes

    ram = machine_memory_bytes()
    need = dense_bytes(plan)
    if ram is not None and need > 0.5 * ram:
        raise PlanError(
            f"the dataset would need ~{need / 2**30:.1f} GiB (this machine has {ram / 2**30:.1f} GiB): its "
            f"arrays are dense over the axes' product ({slots(plan)} slots for {len(plan.points)} points), "
            f"sized by the largest realisation count, schedule and layer of any point; split the sweep "
            f"(e.g. one file per lattice), or drop the scenes that keep per-realisation profiles (fig2_profile)")


def _check_exact_fits(plan: Plan) -> None:
    """Refuse, before any work, a point whose exact scenes need a stationary solve that would not fit
    in this machine's memory (:func:`pipeline.rates.stationary_fits`), with the estimate.  (A
    Monte Carlo point's reference solve that would not fit is not planned: :func:`reference_needs`.)"""
    from .machine import machine_memory_bytes, usable_memory_bytes
    from .rates import stationary_estimate, stationary_fits

    for pp in plan.points:
        if "stationary" not in pp.exact_needs:
            continue
        lat = pp.point.build_lattice()
        if not stationary_fits(lat, usable_memory_bytes()):
            seconds, need = stationary_estimate(lat)
            p = pp.point
            raise PlanError(f"L: the exact stationary solve of {p.lattice} L = {p.L} {p.boundary_label} would "
                            f"need ~{need / 2**30:.1f} GiB and ~{seconds / 60:.2g} min (this machine has "
                            f"{machine_memory_bytes() / 2**30:.1f} GiB); drop that size or give its scenes "
                            f"method: monte_carlo")


CONTINUUM_SECONDS = {"site_step": 7e-9, "mode_event": 2e-9, "site_event": 5e-8}
"""Measured costs of the continuum integrators (one core): per bead and Euler step of the (Numba)
multiplicative scheme; per bead^2 and per bead of one recorded depth of the exact mode one."""


def task_seconds(pp: PointPlan, realisations: int, precision: str = "float64") -> float:
    """Estimated CPU-seconds of a task of ``realisations`` of the point (q-model: the calibrated cost
    model of :func:`pipeline.rates.task_seconds`, kernel and observations)."""
    o = pp.observables
    p = pp.point
    if not p.continuum:
        win = (o.window[1] - o.window[0] + o.window_stride - 1) // o.window_stride if o.window else 0
        return rates.task_seconds(p.lattice, p.q_dist.name, precision, pp.sites, o.depth_max, realisations,
                                  window_layers=win, histogram=o.histogram is not None,
                                  profile_depths=len(o.profile_depths), recorded_depths=len(o.depths))
    c = CONTINUUM_SECONDS
    if p.q_dist.additive:
        events = len(o.depths) + len(o.profile_depths)
        if o.window:
            events += (o.window[1] - o.window[0]) // o.window_stride + 1
        return realisations * events * (pp.sites**2 * c["mode_event"] + pp.sites * c["site_event"])
    return realisations * pp.sites * max(o.depth_max, 1) / (p.q_dist.step or 1.0) * c["site_step"]


def seconds_per_realisation(pp: PointPlan, precision: str = "float64") -> float:
    """Estimated CPU-seconds one more realisation of the point adds (the per-task cost left out)."""
    n = 64 * BLOCK
    return (task_seconds(pp, n, precision) - task_seconds(pp, 0, precision)) / n


def tasks_for(pp: PointPlan, sweep: Sweep) -> list[Task]:
    """Blocks of realisations sized to run ~``task_seconds`` each, in multiples of the SIMD block.

    Block boundaries depend on the point and its observables only, not on the total count, so
    raising ``realisations`` later reuses every complete block already on disk.
    """
    n = math.ceil(sweep.task_seconds / seconds_per_realisation(pp, sweep.precision) / BLOCK)
    size = BLOCK * max(1, min(n, 64))
    out = []
    for a in range(0, pp.realisations, size):
        b = min(a + size, pp.realisations)
        out.append(Task(pp.point, pp.observables, a, b, sweep.seed, sweep.precision,
                        pp.keep_realisation_profiles, task_seconds(pp, b - a, sweep.precision), pp.initial))
    return out


def point_coords(plan: Plan) -> dict[str, list]:
    """The dataset's point coordinates: each axis's distinct values in the sweep's order."""
    ax = plan.sweep.axes
    return {
        "lattice": list(dict.fromkeys(ax.lattice)),
        "L": list(dict.fromkeys(ax.L)),
        "boundary": list(dict.fromkeys(boundary_label(b) for b in ax.boundary)),
        "q_dist": list(dict.fromkeys(q_dist_label(q) for q in ax.q_dist)),
        "w0": list(dict.fromkeys(float(w) for w in ax.w0)),
    }


def slots(plan: Plan) -> int:
    """Slots of the dataset's point dimensions: the product of the axes' distinct values (a zip
    group's included), every variable being dense over them."""
    return math.prod(len(v) for v in point_coords(plan).values())


def dense_bytes(plan: Plan) -> float:
    """Bytes of the largest arrays :func:`pipeline.dataset.build_dataset` will allocate for ``plan`` (estimated
    from the plan alone): every variable is dense over the :func:`slots`, with the largest
    realisation count, schedule and layer of any point (per-realisation depth records and, where
    kept, per-realisation profiles dominate)."""
    mc = [pp for pp in plan.points if pp.mc_scenes]
    n_real = max([pp.realisations for pp in mc] + [1])
    n_depth = max([len(pp.schedule) + len(pp.observables.depths) for pp in plan.points] + [1])
    n_site = max([pp.point.build_lattice().n_sites for pp in plan.points] + [1])
    keep = any(pp.keep_realisation_profiles for pp in mc)
    per_slot = n_real * (2 * n_depth + 2 + (2 * n_site if keep else 0)) + 24 * n_site + 16 * n_depth
    return 8.0 * slots(plan) * per_slot
