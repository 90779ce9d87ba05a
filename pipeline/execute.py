"""Run one task where it lands (a worker process, or this one): the kernel for a Monte Carlo
block, the exact solver for a point's exact moments; each written to its file atomically, and
read back with its hash checked.  Knows nothing of Dask, locks or sweeps."""

from __future__ import annotations

import math
import time
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from .errors import TaskFileInvalid
from .model.continuum import simulate_continuum
from .model.lattice import make_lattice
from .model.records import Statistics, stream_key
from .plan import Plan, Task
from .store import read_exact, read_task, write_netcdf, write_task

if TYPE_CHECKING:
    import xarray as xr


def compute_task(task: Task) -> Statistics:
    """The Monte Carlo statistics of one task, in memory (no files)."""
    from .model.engine import simulate  # here: checking that a sweep's tasks are done loads no kernel

    pt = task.point
    key = stream_key(*pt.key())
    if pt.continuum:  # eq. 7 on the lattice's geometry, float64 always
        return simulate_continuum(make_lattice(pt.lattice, pt.L, pt.boundary), pt.q_dist, pt.w0,
                                  task.observables, range(task.start, task.stop), seed=task.seed, key=key)
    lat = pt.build_lattice()
    return simulate(lat, pt.q_dist, pt.w0, task.observables,
                    range(task.start, task.stop), seed=task.seed, key=key,
                    dtype=np.dtype(task.precision), keep_realisation_profiles=task.keep_realisation_profiles,
                    initial_weights=top_layer(lat, pt.w0, task.initial))


def top_layer(lattice, w0: float, initial: str):
    """The top layer of every realisation for the task's ``initial`` (``plan.INITIAL_LAYERS``):
    ``None`` for ``empty`` (the kernel's ``w0`` on every bead), else ``f(realisations)`` giving
    the exact stationary mean profile (parity 0) on every realisation."""
    if initial == "empty":
        return None
    if initial != "stationary_mean":
        raise ValueError(f"unknown initial layer {initial!r}")
    from .model.exact import stationary_mean

    top = np.zeros(lattice.n_sites)
    m0 = stationary_mean(lattice, w0)[0]
    top[: m0.size] = m0
    return lambda realisations: np.broadcast_to(top, (len(realisations), top.size))


def execute_task(task: Task, path: str) -> dict:
    """Run one task and write its file (idempotent: a valid existing file is kept).

    Runs in a Dask worker; everything it needs is in ``task``.
    """
    p = Path(path)
    if p.exists():
        try:
            read_task(p, task.hash)
            return {"hash": task.hash, "skipped": True, "cpu_seconds": 0.0, "site_updates": 0}
        except TaskFileInvalid:
            p.unlink(missing_ok=True)
    t0, c0 = time.perf_counter(), time.process_time()
    pt = task.point
    st = compute_task(task)
    cpu = time.process_time() - c0
    from . import provenance

    write_task(p, task.hash, task.identity(), st,
               {**provenance.attrs(f"q-model task {task.hash[:12]}", "pipeline.execute.execute_task"),
                "wall_seconds": time.perf_counter() - t0, "cpu_seconds": cpu,
                "realisation_start": task.start, "realisation_stop": task.stop},
               {"lattice": pt.lattice, "L": pt.L, "boundary": pt.boundary_label,
                "q_dist": pt.q_dist.label, "w0": pt.w0})
    return {"hash": task.hash, "skipped": False, "cpu_seconds": cpu, "site_updates": st.site_updates}


def compute_exact(task) -> "xr.Dataset":
    """One point's exact moments (:mod:`pipeline.model.exact`) as a small dataset over ``depth``.

    ``means``: W(t) and the absorbed load on the task's depths; ``covariance``: Delta W^2(t) and the
    mean local variance up to ``covariance_depth``; ``stationary``: the stationary state;
    ``periodic_v``: the window average of ``Var v``, ``v = w / (w0 (t + 1))``, periodic walls.
    """
    from .model import exact

    lat = task.point.build_lattice()
    q, w0 = task.point.q_dist, task.point.w0
    data: dict = {}
    depths = np.array(task.depths, dtype=np.int64)
    if task.needs & {"means", "covariance"} and depths.size:
        res = exact.mean_at_depths(lat, w0, depths)
        data["exact_mean_weight"] = ("depth", np.array([m.mean() for _, m, _ in res]))
        data["exact_absorbed"] = ("depth", np.array([a for _, _, a in res]))
    if "covariance" in task.needs and depths.size:
        upto = depths[depths <= task.covariance_depth]
        var = np.full(depths.size, np.nan)
        loc = np.full(depths.size, np.nan)
        if upto.size:
            res = exact.transient(lat, q, w0, upto)
            var[: upto.size] = [m.weight_variance for m in res]
            loc[: upto.size] = [m.mean_local_variance for m in res]
        data["exact_weight_variance"] = ("depth", var)
        data["exact_mean_local_variance_t"] = ("depth", loc)
    if "stationary" in task.needs:
        st = exact.stationary(lat, q, w0)
        n = lat.n_sites
        prof = np.full((lat.n_parity, n), np.nan)
        lvar = np.full((lat.n_parity, n), np.nan)
        for k, m in enumerate(st):
            prof[k, : m.mean.size] = m.mean
            lvar[k, : m.mean.size] = m.local_variance
        data["exact_profile"] = (("parity", "site"), prof)
        data["exact_local_variance"] = (("parity", "site"), lvar)
        data["exact_saturation_weight"] = ((), float(np.mean([m.mean_weight for m in st])))
        data["exact_stationary_weight_variance"] = ((), float(np.mean([m.weight_variance for m in st])))
        data["exact_mean_local_variance"] = ((), float(np.mean([m.mean_local_variance for m in st])))
        data["exact_nn_correlation"] = ((), float(np.mean([m.nn_correlation for m in st])))
    if lat.absorbing and task.needs & {"means", "covariance", "stationary"}:
        data["exact_slowest_mode_depth"] = ((), exact.slowest_mode_depth(lat))
    if "periodic_v" in task.needs and task.window is not None:
        t = np.arange(task.window[0], task.window[1], task.stride)
        var = exact.periodic_local_variance(lat, q, w0, t) / (w0 * (t + 1.0)) ** 2
        data["exact_periodic_v_variance"] = ((), float(var.mean()))
    import xarray as xr

    ds = xr.Dataset(data, coords={"depth": depths})
    ds.attrs.update(task_hash=task.hash, method="exact")
    return ds


def execute_exact(task, path: str) -> dict:
    """Compute one point's exact moments (:func:`compute_exact`) and write them to ``path``
    (idempotent: a valid existing file is kept)."""
    p = Path(path)
    if p.exists():
        try:
            read_exact(p, task.hash)
            return {"hash": task.hash, "skipped": True, "cpu_seconds": 0.0}
        except TaskFileInvalid:
            p.unlink(missing_ok=True)
    c0 = time.process_time()
    ds = compute_exact(task)
    from . import provenance

    ds.attrs.update(provenance.attrs(f"q-model exact moments {task.hash[:12]}", "pipeline.execute.execute_exact"))
    ds.attrs["cpu_seconds"] = time.process_time() - c0
    write_netcdf(ds, p)
    return {"hash": task.hash, "skipped": False, "cpu_seconds": time.process_time() - c0}


def warm_kernels(plan: Plan) -> None:
    """Compile (or load from Numba's cache) every kernel specialisation the plan uses, once, here,
    so that worker processes only load cached machine code."""
    from .model import Observables
    from .model.engine import simulate

    seen = set()
    for pp in plan.points:
        if pp.point.continuum:  # NumPy, nothing to compile
            continue
        lat = pp.point.build_lattice()
        k = (pp.point.q_dist.code, lat.N, plan.sweep.precision, pp.observables.histogram is not None)
        if k in seen:
            continue
        seen.add(k)
        small = make_lattice(pp.point.lattice, 3, pp.point.boundary)
        simulate(small, pp.point.q_dist, 1.0, Observables(depths=(2,)), range(1),
                 dtype=np.dtype(plan.sweep.precision))


def measure_throughput(plan: Plan, *, seconds: float = 0.3, modelled: bool = False):
    """Measured kernel throughput (site-updates/s, one core) on a small lattice of the plan; with
    ``modelled``, ``(measured, what the cost model of pipeline.rates predicts for the same run)``."""
    from . import rates
    from .model import Observables
    from .model.engine import simulate

    qmodel = [pp for pp in plan.points if not pp.point.continuum]
    if not qmodel:
        return (math.nan, math.nan) if modelled else math.nan
    warm_kernels(plan)
    pp = max(qmodel, key=lambda p: p.site_updates)
    lat = make_lattice(pp.point.lattice, min(pp.point.L, 64), pp.point.boundary)
    depth = max(8, int(seconds * 5e8 / (lat.sites_per_layer * 32)))
    t0 = time.perf_counter()
    st = simulate(lat, pp.point.q_dist, 1.0, Observables(depths=(depth,)), range(32),
                  dtype=np.dtype(plan.sweep.precision))
    rate = st.site_updates / (time.perf_counter() - t0)
    if not modelled:
        return rate
    model = rates.task_seconds(lat.name, pp.point.q_dist.name, plan.sweep.precision, lat.sites_per_layer,
                               depth, 32, recorded_depths=1)
    return rate, st.site_updates / model
