"""What a task costs on this machine: the planner's cost model and its calibration.

A q-model task's CPU-seconds are modelled as

    blocks x depth x [ sites x 32 / rate(lattice, q_dist, precision) + c_layer ]    the kernel
    + realisations x sites x ( window layers x (c_window + c_histogram [if binned])
                              + profile depths x c_profile + recorded depths x c_record )
    + realisations x c_realisation + c_task

(``blocks`` = realisations / 32 rounded up; the kernel advances 32 at a time).  The rates and
constants are measured by ``python -m pipeline bench rates`` (:func:`calibrate`) on the machine at
hand and kept in a per-machine file (:func:`machine_file`: the user's cache folder, one file per CPU
model and core count), used from then on whenever the planner runs on that machine; the file
named by ``QMODEL_RATES`` wins over it, and without either the shipped ``pipeline/rates.json``
(measured on the machine this package is developed on) is used.  A warm Numba cache is assumed: a first compile of a
kernel specialisation (seconds) is not in the model.
"""

from __future__ import annotations

import json
import math
import os
import platform
import re
import time
from functools import lru_cache
from pathlib import Path

from .errors import InputError
from .model.exact import d4_symmetric, march_path, separable_factors
from .model.lattice import LATTICE_SHAPE, Lattice
from .model.records import BLOCK

RATES_FILE = Path(__file__).with_name("rates.json")
CALIBRATION_Q = ("uniform", "fixed", "singular", "weak(0.3)", "two_valued(0.8)", "dirichlet(1)")
CALIBRATION_SIZES = {"chain": 512, "chain3": 256, "box": 24, "disk": 14, "hcp": 24, "box3": 16, "box4": 8}
CONSTANTS = ("c_window", "c_histogram", "c_profile", "c_record", "c_layer", "c_realisation", "c_task")
MARCH_SIZES = {"pairs": ("chain", (100, 300)), "shift": ("chain3", (60, 180))}
"""The lattice and two sizes at which ``bench rates`` times each compiled path of the exact
method's covariance march (:func:`calibrate_march`); the general path keeps its coded cost."""


def origin(path: Path | None = None) -> str:
    """What the calibration at ``path`` (default: the one in use) is, in words: ``QMODEL_RATES=PATH``,
    ``this machine's calibration PATH`` or ``the shipped calibration PATH``."""
    return _origin_and_fix(rates_file() if path is None else Path(path))[0]


def _origin_and_fix(path: Path) -> tuple[str, str]:
    if os.environ.get("QMODEL_RATES"):
        return (f"QMODEL_RATES={path}", "name a file that `python -m pipeline bench rates --json FILE` wrote, "
                "or unset QMODEL_RATES")
    if path != RATES_FILE:
        return f"this machine's calibration {path}", "delete it, or measure again: python -m pipeline bench rates"
    return f"the shipped calibration {path}", "reinstall the package"


def _number(x) -> bool:
    return isinstance(x, (int, float)) and not isinstance(x, bool) and math.isfinite(x)


def _checked(cal, path: str) -> dict:
    """``cal`` if it is a calibration the cost model can use, else ``ValueError`` naming what is wrong."""
    def positive(x) -> bool:
        return _number(x) and x > 0

    if not isinstance(cal, dict):
        raise ValueError("not a JSON object")
    for key in ("kernel", "constants", "machine", "measured"):
        if key not in cal:
            raise ValueError(f"no {key!r}")
    def rate(x) -> bool:  # site-updates per second: a machine that does 5e-324 or 1e300 is no machine
        return _number(x) and RATE_RANGE[0] <= x <= RATE_RANGE[1]

    kernel = cal["kernel"]
    if not isinstance(kernel, dict):
        raise ValueError(f"kernel = {kernel!r} is not an object of lattices")
    for lattice, by_q in kernel.items():
        if not isinstance(by_q, dict):
            raise ValueError(f"kernel.{lattice} = {by_q!r} is not an object of q-distributions")
        for q, by_p in by_q.items():
            if not isinstance(by_p, dict):
                raise ValueError(f"kernel.{lattice}.{q} = {by_p!r} is not an object of precisions")
            for precision, r in by_p.items():
                if not rate(r):
                    raise ValueError(f"kernel.{lattice}.{q}.{precision} = {r!r} is not a rate in "
                                     f"[{RATE_RANGE[0]:g}, {RATE_RANGE[1]:g}] site-updates/s")
    if not rate(kernel.get("chain", {}).get("uniform", {}).get("float64")):
        raise ValueError("no kernel rate for chain, uniform, float64 (the fallback of every other)")
    constants = cal["constants"]
    for k in CONSTANTS:
        v = constants.get(k) if isinstance(constants, dict) else None
        if not (_number(v) and 0 <= v <= MAX_CONSTANT):
            raise ValueError(f"constants.{k} = {v!r} is not a number in [0, {MAX_CONSTANT:g}]")
    march = cal.get("march", {})  # optional: calibrations before it keep the coded march costs
    if not isinstance(march, dict):
        raise ValueError(f"march = {march!r} is not an object")
    for path, c in march.items():
        if not isinstance(c, dict) or not (positive(c.get("bead2")) and c["bead2"] <= MAX_CONSTANT):
            raise ValueError(f"march.{path}.bead2 = {c.get('bead2') if isinstance(c, dict) else c!r} is not a "
                             f"positive number of seconds (at most {MAX_CONSTANT:g})")
        for k in ("bead", "layer"):
            if k in c and not (_number(c[k]) and 0 <= c[k] <= MAX_CONSTANT):
                raise ValueError(f"march.{path}.{k} = {c[k]!r} is not a number in [0, {MAX_CONSTANT:g}]")
    return cal


RATE_RANGE = (1e3, 1e13)
"""Kernel rates a calibration may state, in site-updates per second (measured: 1e8 .. 4e9)."""
MAX_CONSTANT = 1e4
"""Largest per-task or per-bead cost, in seconds, a calibration may state."""


@lru_cache(maxsize=4)
def _load(path: str) -> dict:
    from .inputs import read_text_file

    try:
        # a regular file of at most 1 MiB: /dev/zero read without bound, a FIFO blocked for ever
        return _checked(json.loads(read_text_file(path, what="calibration file")), path)
    except (OSError, ValueError) as e:  # JSONDecodeError, UnicodeDecodeError and InputError are ValueErrors
        where, fix = _origin_and_fix(Path(path))
        raise InputError(f"{where}: not a usable calibration of the cost model ({type(e).__name__}: {e}); "
                         f"{fix}") from None


def machine_file() -> Path:
    """Where ``bench rates`` keeps this machine's calibration: in ``$QMODEL_CACHE``, else
    ``$XDG_CACHE_HOME/qmodel`` (default ``~/.cache/qmodel``), ``rates-<cpu model>-<cores>.json``."""
    cache = Path(os.environ.get("QMODEL_CACHE") or Path(os.environ.get("XDG_CACHE_HOME") or Path.home() / ".cache")
                 / "qmodel")
    slug = re.sub(r"[^A-Za-z0-9]+", "-", _cpu_model()).strip("-").lower() or "cpu"
    return cache / f"rates-{slug}-{os.cpu_count()}.json"


def rates_file() -> Path:
    """The calibration in use: ``QMODEL_RATES`` if set, else this machine's (:func:`machine_file`)
    if it was measured, else the shipped ``rates.json``."""
    env = os.environ
    return _resolved(env.get("QMODEL_RATES"), env.get("QMODEL_CACHE"), env.get("XDG_CACHE_HOME"))


@lru_cache(maxsize=8)
def _resolved(named, cache, xdg) -> Path:
    # cached by the variables that decide it: the planner asks per task, and the answer is a stat;
    # write() clears it, so a calibration just kept is the one used
    if named:
        return Path(named)
    try:
        mine = machine_file()
    except (RuntimeError, KeyError):  # no home folder to find a cache in
        return RATES_FILE
    return mine if mine.is_file() else RATES_FILE


def rates() -> dict:
    """The calibration in use (:func:`rates_file`)."""
    return _load(str(rates_file()))


def march_cost() -> dict:
    """The exact method's covariance march cost per path (``bead2``, ``bead``, ``layer``:
    :func:`covariance_layer_seconds`): the calibration's ``march`` section
    where it has one, the coded :data:`MARCH_COST` for the rest."""
    measured = rates().get("march", {})
    return {path: {**c, **measured.get(path, {})} for path, c in MARCH_COST.items()}


def kernel_rate(lattice: str, q_name: str, precision: str = "float64") -> float:
    """Calibrated kernel site-updates per second of one worker; a q-distribution or precision not
    calibrated falls back to uniform q, then to float64."""
    table = rates()["kernel"]
    scale = 1.0
    if lattice not in table:  # not calibrated (bench rates measures it): the box's, per share moved
        ref = "box" if table.get("box", {}).get("uniform", {}).get("float64") else "chain"
        scale = LATTICE_SHAPE[ref][1] / LATTICE_SHAPE.get(lattice, LATTICE_SHAPE[ref])[1]
        lattice = ref
    by_q = table[lattice]
    by_p = by_q.get(q_name) or by_q["uniform"]
    return scale * float(by_p.get(precision) or by_p["float64"])


def _terms(sites: float, depth: int, realisations: int, window_layers: int = 0, histogram: bool = False,
           profile_depths: int = 0, recorded_depths: int = 0) -> list[float]:
    """What multiplies each of :data:`CONSTANTS` in a task's cost (the model in the module docstring)."""
    per_r = realisations * sites
    return [per_r * window_layers, per_r * window_layers * histogram, per_r * profile_depths,
            per_r * recorded_depths, -(-realisations // BLOCK) * max(depth, 1), realisations, 1.0]


def _kernel_seconds(rate: float, sites: float, depth: int, realisations: int) -> float:
    return -(-realisations // BLOCK) * BLOCK * sites * max(depth, 1) / rate


def task_seconds(lattice: str, q_name: str, precision: str, sites: float, depth: int, realisations: int,
                 *, window_layers: int = 0, histogram: bool = False, profile_depths: int = 0,
                 recorded_depths: int = 0) -> float:
    """Estimated CPU-seconds of a task (the model in the module docstring)."""
    c = rates()["constants"]
    terms = _terms(sites, depth, realisations, window_layers, histogram, profile_depths, recorded_depths)
    return (_kernel_seconds(kernel_rate(lattice, q_name, precision), sites, depth, realisations)
            + sum(c[k] * t for k, t in zip(CONSTANTS, terms)))


# ------------------------------------------------------------------------------ calibration
@lru_cache(maxsize=1)
def _cpu_model() -> str:
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def fastest_cpu_seconds(fn, repeats: int) -> float:
    """The least CPU-seconds of this process over ``repeats`` calls of ``fn``."""
    best = float("inf")
    for _ in range(repeats):
        c0 = time.process_time()
        fn()
        best = min(best, time.process_time() - c0)
    return best


def calibrate(*, quick: bool = False, log=print) -> dict:
    """Measure the kernel rates and the model's constants in this process (one core).

    Kernel rates: each lattice x :data:`CALIBRATION_Q` x precision, a bare run (one recorded
    depth), the fastest of five.  Constants: uniform q on the chain, runs that add one kind of
    observation at a time, least squares over all of them (the fit's relative residuals are
    reported as ``fit_residual_max``)."""
    kernel = calibrate_kernel(quick=quick, log=log)
    constants, resid = calibrate_constants(kernel["chain"]["uniform"]["float64"], quick=quick, log=log)
    return {"machine": {"cpu": _cpu_model(), "processor": platform.processor() or platform.machine(),
                        "node": platform.node(), "cpu_count": os.cpu_count()},
            "measured": time.strftime("%Y-%m-%d"), "quick": quick, "kernel": kernel,
            "constants": constants, "fit_residual_max": resid, "march": calibrate_march(quick=quick, log=log)}


def march_setup(name: str, L: int):
    """``(lattice, its layer maps, a start)`` for timing the covariance march of lattice ``name`` of
    size ``L`` with walls, uniform q: eight layers of transient compile the march and end in a state
    with variance, from which the timings march (``bench rates`` and ``bench exact``)."""
    from .model import QDist, make_lattice
    from .model import exact

    lat = make_lattice(name, L, "absorbing")
    q = QDist("uniform")
    (start,) = exact.transient(lat, q, 1.0, [8])
    return lat, exact.LayerMaps(lat, q), start


def calibrate_march(*, quick: bool = False, log=print) -> dict:
    """The covariance march's ``bead2`` and ``bead`` coefficients per compiled path
    (:data:`MARCH_SIZES`): the least CPU time per layer at two sizes, ``t(n) = bead2 n^2 + bead n``
    solved through both (``bead`` kept >= 0, ``bead2`` > 0)."""
    repeats = 1 if quick else 3
    out = {}
    for path, (name, sizes) in MARCH_SIZES.items():
        per_layer = []
        for L in ((s // 4 for s in sizes) if quick else sizes):
            lat, layers, start = march_setup(name, L)
            n_layers = 2 * max(50, int((2e6 if quick else 5e7) / lat.n_sites**2 / 2))
            dt = fastest_cpu_seconds(lambda: layers.march(0, n_layers, start.mean, start.cov, 1.0), repeats)
            per_layer.append((float(lat.n_sites), dt / n_layers))
        (n1, t1), (n2, t2) = per_layer
        bead = max(0.0, (t1 * n2**2 - t2 * n1**2) / (n1 * n2**2 - n2 * n1**2))
        bead2 = (t2 - bead * n2) / n2**2
        if not bead2 > 0:  # a noisy pair of timings: the larger size alone, all of it per bead^2
            bead, bead2 = 0.0, t2 / n2**2
        out[path] = {"bead2": bead2, "bead": bead, "layer": 0.0}
        log(f"  march {path} ({name}): {bead2:.3g} s per bead^2 + {bead:.3g} s per bead, per layer")
    return out


def calibrate_kernel(*, quick: bool = False, log=print) -> dict:
    """Kernel site-updates/s by lattice, q-distribution name and precision (see :func:`calibrate`)."""
    from .model import Observables, make_lattice, parse_q_dist, simulate

    repeats = 1 if quick else 5
    target = 3e6 if quick else 1e8
    kernel: dict = {}
    for name, L in CALIBRATION_SIZES.items():
        lat = make_lattice(name, max(3, L // 4) if quick else L, "absorbing")
        kernel[name] = {}
        for label in CALIBRATION_Q:
            q = parse_q_dist(label)
            kernel[name][q.name] = {}
            for precision in ("float64", "float32"):
                cost = 10.0 if q.name == "dirichlet" else 1.0
                depth = max(8, int(target / cost / (lat.sites_per_layer * 64)))
                obs = Observables(depths=(depth,))
                simulate(lat, q, 1.0, Observables(depths=(2,)), range(BLOCK), dtype=precision)  # compile
                dt = fastest_cpu_seconds(lambda: simulate(lat, q, 1.0, obs, range(64), dtype=precision), repeats)
                kernel[name][q.name][precision] = lat.sites_per_layer * depth * 64 / dt
                log(f"  {name:6s} {label:16s} {precision}: {kernel[name][q.name][precision]:.3g} site-updates/s")
    return kernel


def calibrate_constants(rate: float, *, quick: bool = False, log=print) -> tuple[dict, float]:
    """The model's constants, given the chain's uniform kernel ``rate`` (see :func:`calibrate`):
    the runs of :func:`constant_runs`, measured, fitted by :func:`fit_constants`."""
    from .model import parse_q_dist, simulate

    repeats = 1 if quick else 3
    q = parse_q_dist("uniform")
    configs = constant_runs(quick)
    seconds = []
    for lat, R, obs in configs:
        simulate(lat, q, 1.0, obs, range(BLOCK))
        seconds.append(fastest_cpu_seconds(lambda: simulate(lat, q, 1.0, obs, range(R)), repeats))
    constants, rel = fit_constants(rate, configs, seconds)
    for (lat, R, obs), r in zip(configs, rel):
        log(f"    fit: {lat.name} L={lat.L} R={R} window={obs.window} histogram={obs.histogram is not None} "
            f"profiles={len(obs.profile_depths)} records={len(obs.depths)}: residual {r:.1%}")
    for k, v in constants.items():
        log(f"  {k}: {v:.3g} s")
    resid = max(rel)
    log(f"  largest residual of the fit: {resid:.1%} of a run's seconds")
    return constants, resid


def constant_runs(quick: bool = False) -> list:
    """The calibration runs of the constants, ``(lattice, realisations, Observables)``: uniform q
    on the chain, each adding one kind of observation, and small layers where the per-layer cost
    shows."""
    from .model import Histogram, Observables, make_lattice

    big = make_lattice("chain", 64 if quick else 256, "absorbing")
    depth = 400 if quick else 4000
    hist = Histogram(lo=0.0, hi=4.0, n_bins=60, scale=1.0 / (big.L * big.L), per_depth=False)
    many = tuple(range(10, depth, depth // 40))
    configs = []
    for R in (32, 256):
        for obs in (Observables(depths=(depth,)),
                    Observables(depths=(depth,), window=(depth // 2, depth)),
                    Observables(depths=(depth,), window=(depth // 2, depth), histogram=hist),
                    Observables(depths=(depth,), profile_depths=many),
                    Observables(depths=many)):
            configs.append((big, R, obs))
    configs.append((big, 1024, Observables(depths=(4,))))
    for L in (8, 16, 32):
        configs.append((make_lattice("chain", L, "absorbing"), 64, Observables(depths=(depth * 64 // L,))))
    return configs


def design_row(lattice, realisations: int, obs) -> list[float]:
    """:func:`_terms` of one run ``(lattice, realisations, Observables)``."""
    win = (obs.window[1] - obs.window[0]) // obs.window_stride if obs.window else 0
    return _terms(lattice.sites_per_layer, obs.depth_max, realisations, win, obs.histogram is not None,
                  len(obs.profile_depths), len(obs.depths))


def fit_constants(rate: float, configs: list, seconds: list[float],
                  constants: tuple[str, ...] = CONSTANTS) -> tuple[dict, list[float]]:
    """Least-squares constants (clipped at 0) from runs and their measured CPU-seconds, the kernel
    term at ``rate`` taken off first; also each run's misfit relative to its seconds.  ``constants``
    names the terms fitted (the others are held at 0)."""
    import numpy as np

    A = np.array([design_row(*c) for c in configs], dtype=float)[:, [CONSTANTS.index(k) for k in constants]]
    b = np.array([dt - _kernel_seconds(rate, lat.sites_per_layer, obs.depth_max, R)
                  for (lat, R, obs), dt in zip(configs, seconds)])
    coef = np.maximum(np.linalg.lstsq(A, b, rcond=None)[0], 0.0)
    fitted = dict.fromkeys(CONSTANTS, 0.0) | dict(zip(constants, map(float, coef)))
    rel = np.abs(A @ coef - b) / np.asarray(seconds, dtype=float)
    return fitted, [float(r) for r in rel]


def write(calibration: dict, path: str | Path) -> Path:
    """Write a calibration atomically (what :func:`rates` reads)."""
    from .store import atomic_path

    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(calibration, indent=1, sort_keys=True) + "\n")
    _load.cache_clear()
    _resolved.cache_clear()
    return path


# The exact method's price list (the planner's, beside the kernel's above): what a march, a means
# solve and a stationary solve of a lattice cost, from its size and structure alone.

MARCH_COST = {"pairs": {"bead2": 1.75e-10, "bead": 3.1e-8, "layer": 0.0},
              "shift": {"bead2": 1.63e-9, "bead": 8.7e-8, "layer": 0.0},
              "general": {"bead2": 2.5e-9, "bead": 0.0, "layer": 2e-5}}
"""CPU-seconds of one layer of the covariance march per bead^2, per bead and per layer, by the
march's path (:func:`pipeline.model.exact.march_path`), at the speed of the shipped calibration (``pipeline/rates.json``);
``python -m pipeline bench rates`` measures them on the machine at hand (its ``march`` section).
Measured here (the chain and chain3 with walls alternating, L = 50-400): the pairs' per-bead term
(a row's set-up) is 27 % of a layer at L = 400 and 70 % at L = 50; chain3's march is 7.5x the
chain's per layer at L = 400 (a full matrix with two buffers, three sources per bead).  The general
path's ``bead2`` is per source of a bead (times N): 2.4-2.5e-9 measured for the periodic chain
(N = 2) and the box and disk (N = 4), 3.1e-9 for hcp (N = 3), at L = 8-400."""


def covariance_layer_seconds(lattice: Lattice, cost: dict | None = None) -> float:
    """Estimated CPU-seconds of one layer of the covariance march, means included:
    ``bead2 n^2 + bead n + layer`` with the coefficients of its :func:`~pipeline.model.exact.march_path` in ``cost``
    (default :data:`MARCH_COST`; the planner passes the calibration's, :func:`march_cost`);
    on the general path ``bead2`` is per source, times the lattice's N (its gathers sum N rows)."""
    n = float(lattice.n_sites)
    path = march_path(lattice)
    c = (cost or MARCH_COST)[path]
    per_bead2 = c["bead2"] * (lattice.N if path == "general" else 1)
    return n * n * per_bead2 + n * c["bead"] + c["layer"]


STATIONARY_COST = {"general": (6e-9, 3.0, 12.0), "separable": (8.0e-8, 2.25, 4.5), "symmetric": (5.8e-10, 2.8, 4.6),
                   "box3": (3.24e-8, 2.3, 4.6), "box4": (4.03e-9, 2.5, 4.6)}
"""Seconds ``a n^k`` and peak bytes ``b n^2 8`` of a stationary solve on ``n`` beads per layer (wall,
2 cores).  Separable (the box), measured at L = 48, 64, 96, 128: 3.1, 12.0 (17.3 in a slower hour),
66.6, 276 s, and 0.71 GB at L = 64, 8.6 GB at L = 128; symmetric (the disk), at R = 32, 48, 64: 6.2,
40, 185 s and 0.69, 1.9, 5.2 GB.  The hypercubes in their product eigenbasis: box3 at L = 12, 16, 20,
24: 2.4, 8.3, 34.1, 119.7 s (peak RSS 6.9 GB at L = 24); box4 at L = 6, 8, 9, 11: 0.9, 11.9, 14.1,
104.9 s (7.6 GB at L = 11)."""
STATIONARY_SMALL = {"general": (0.008, 0.0), "separable": (0.01, 3.5e-4), "symmetric": (0.04, 2.5e-4),
                    "box3": (0.01, 3.5e-4), "box4": (0.01, 3.5e-4)}
"""Seconds ``fixed + per_bead n`` a stationary solve adds to ``a n^k`` (the set-up: the maps, the
symmetry basis), which dominate small sizes: measured (warm, wall, two runs) box L = 16, 24, 32:
0.12-0.14, 0.47-0.54, 0.68-0.98 s where ``a n^k`` gives 0.02, 0.13, 0.48; disk R = 8, 16, 24:
0.07-0.11, 0.34-0.48, 1.4-1.7 s against 0.002, 0.08, 0.76."""


def stationary_fits(lattice: Lattice, memory_bytes: float | None) -> bool:
    """Whether :func:`stationary_estimate`'s memory is within ``memory_bytes`` (the planner and
    ``exact --stationary`` pass 80 % of this machine's, :mod:`pipeline.machine`; True where it is
    unknown, None)."""
    return memory_bytes is None or stationary_estimate(lattice)[1] <= memory_bytes


def stationary_estimate(lattice: Lattice) -> tuple[float, float]:
    """``(seconds, bytes)`` a :func:`pipeline.model.exact.stationary` solve of ``lattice`` is expected to take."""
    separable = separable_factors(lattice) is not None
    kind = (lattice.name if separable and lattice.name in ("box3", "box4") else "separable" if separable else
            "symmetric" if d4_symmetric(lattice) else "general")
    a, k, b = STATIONARY_COST[kind]
    fixed, per_bead = STATIONARY_SMALL[kind]
    n = float(lattice.n_sites)
    return fixed + per_bead * n + a * n**k, b * n * n * 8.0


MEANS_COST = {"eigen_per_bead3": 1e-9, "eigen_fixed": 0.05, "layer": 2e-5, "per_bead_layer": 2e-9}
"""CPU-seconds of the means (:func:`pipeline.model.exact.mean_at_depths`): its eigenbasis (``n^3``) with walls, else
the layer march (per layer, per bead and layer); measured on this machine (``n = 100 .. 2000``)."""


def means_seconds(lattice: Lattice, depth: float, max_dense: int = 2500) -> float:
    """Estimated CPU-seconds of :func:`pipeline.model.exact.mean_at_depths` down to ``depth``."""
    c = MEANS_COST
    n = float(lattice.n_active[0])
    if lattice.absorbing and n <= max_dense:
        return c["eigen_fixed"] + c["eigen_per_bead3"] * n**3
    return depth * (c["layer"] + lattice.n_sites * c["per_bead_layer"])
