"""Plan -> tasks on Dask -> task files -> merged dataset.  Resumable: a task whose file exists
and whose stored hash matches is not run again; an interrupted sweep, rerun, runs only what is
missing; a file that fails to read is reported and recomputed, never merged.
"""

from __future__ import annotations

import contextlib
import json
import math
import os
import signal
import sys
import threading
import time
import traceback
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .model.continuum import simulate_continuum
from .model.engine import Statistics, simulate, stream_key
from .model.lattice import make_lattice
from .model.kernel import BLOCK
from .plan import Plan, Task, plan_sweep
from .errors import (ExitStatus, PlanError, SchedulerLost, SweepBusy, SweepInterrupted, TaskFileInvalid,
                     Terminated)
from .spec import load_sweep
from .store import read_task, write_netcdf, write_task

EXIT_OK, EXIT_TASKS_FAILED, EXIT_INVALID, EXIT_BUSY, EXIT_IO, EXIT_SCHEDULER = (
    ExitStatus.OK, ExitStatus.TASKS_FAILED, ExitStatus.INVALID, ExitStatus.BUSY, ExitStatus.IO, ExitStatus.SCHEDULER)


@dataclass
class Failure:
    task: Task
    error: str
    traceback: str


@dataclass
class SweepResult:
    dataset_path: Path | None
    ran: int = 0
    reused: int = 0
    recomputed_invalid: list[str] = field(default_factory=list)
    failures: list[Failure] = field(default_factory=list)
    wall_seconds: float = 0.0
    cpu_seconds: float = 0.0
    site_updates: float = 0.0


def compute_task(task: Task) -> Statistics:
    """The Monte Carlo statistics of one task, in memory (no files)."""
    pt = task.point
    key = stream_key(*pt.key())
    if pt.continuum:  # eq. 7 on the lattice's geometry, float64 always
        return simulate_continuum(make_lattice(pt.lattice, pt.L, pt.boundary), pt.q_dist, pt.w0,
                                  task.observables, range(task.start, task.stop), seed=task.seed, key=key)
    return simulate(pt.build_lattice(), pt.q_dist, pt.w0, task.observables,
                    range(task.start, task.stop), seed=task.seed, key=key,
                    dtype=np.dtype(task.precision), keep_realisation_profiles=task.keep_realisation_profiles)


def run_in_memory(plan: Plan, attrs: dict | None = None):
    """Run ``plan`` in this process, with no files and no Dask: the merged dataset (for tests,
    notebooks and small sweeps).  Same tasks, streams and merge as :func:`run_plan`, so the same
    numbers."""
    from .dataset import build_dataset

    merged: dict[int, Statistics] = {}
    tasks = plan.tasks
    for i, pp in enumerate(plan.points):
        for t in (t for t in tasks if t.point == pp.point):
            s = compute_task(t)
            merged[i] = s if i not in merged else merged[i].merge(s)
    exact_results = {}
    for i, pp in enumerate(plan.points):
        et = next((e for e in plan.exact_tasks if e.point == pp.point), None)
        if et is not None:
            ds = compute_exact(et)
            exact_results[i] = {k: ds[k].values for k in ds.data_vars} | {"depth": ds["depth"].values}
    base = {"sweep_name": plan.sweep.name, "seed": str(plan.sweep.seed), "precision": plan.sweep.precision,
            "sweep_scenes": ",".join(plan.sweep.scenes), "complete": "true"}
    return build_dataset(plan, merged, base | (attrs or {}), exact_results)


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
    write_task(p, task.hash, task.identity(), st,
               {"wall_seconds": time.perf_counter() - t0, "cpu_seconds": cpu,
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
    import xarray as xr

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
    ds = xr.Dataset(data, coords={"depth": depths})
    ds.attrs.update(task_hash=task.hash, method="exact")
    return ds


def execute_exact(task, path: str) -> dict:
    """Compute one point's exact moments (:func:`compute_exact`) and write them to ``path``."""
    import xarray as xr

    p = Path(path)
    if p.exists():
        try:
            with xr.open_dataset(p) as ds:
                if ds.attrs.get("task_hash") == task.hash:
                    return {"hash": task.hash, "skipped": True, "cpu_seconds": 0.0}
        except Exception:
            pass
        p.unlink(missing_ok=True)
    c0 = time.process_time()
    ds = compute_exact(task)
    ds.attrs["cpu_seconds"] = time.process_time() - c0
    write_netcdf(ds, p)
    return {"hash": task.hash, "skipped": False, "cpu_seconds": time.process_time() - c0}


def read_exact(path: Path, expected_hash: str) -> dict:
    import xarray as xr

    try:
        with xr.open_dataset(path) as ds:
            if ds.attrs.get("task_hash") != expected_hash:
                raise TaskFileInvalid(f"{path}: stored hash does not match")
            return {k: ds[k].values for k in ds.data_vars} | {"depth": ds["depth"].values}
    except TaskFileInvalid:
        raise
    except Exception as e:
        raise TaskFileInvalid(f"{path}: unreadable exact-moment file ({type(e).__name__}: {e})") from e


def warm_kernels(plan: Plan) -> None:
    """Compile (or load from Numba's cache) every kernel specialisation the plan uses, once, here,
    so that worker processes only load cached machine code."""
    from .model import Observables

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


def _lock(out: Path):
    from filelock import FileLock, Timeout

    out.mkdir(parents=True, exist_ok=True)
    lock = FileLock(str(out / ".sweep.lock"))
    try:
        lock.acquire(timeout=0)
    except Timeout:
        raise SweepBusy(f"{out}: another sweep is writing to this folder (lock {out / '.sweep.lock'} "
                        f"is held); wait for it to finish or use another --out") from None
    return lock


CONNECT_TIMEOUT = 20.0  # seconds to reach a --scheduler
LOST_TIMEOUT = 60.0  # seconds a sweep waits with no worker before it gives up
POLL_SECONDS = 1.0


@contextlib.contextmanager
def _signals_ignored():
    """SIGINT and SIGTERM ignored (inherited by the worker processes started inside, so that a
    Ctrl-C, which the terminal sends to every process of the group, reaches only this one, which
    then shuts the workers down in order; and so that a second Ctrl-C cannot break a cleanup)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    old = {s: signal.signal(s, signal.SIG_IGN) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for s, h in old.items():
            signal.signal(s, h)


def connect(address: str, timeout: float = CONNECT_TIMEOUT):
    """A Dask client of the scheduler at ``address``: :class:`~pipeline.inputs.InputError` if
    that is not an address, :class:`SchedulerLost` if nothing answers within ``timeout`` s."""
    from dask.distributed import Client

    from .inputs import InputError

    try:
        return Client(address, timeout=f"{timeout}s")
    except (ValueError, TypeError) as e:
        raise InputError(f"--scheduler {address!r}: not a scheduler address ({e}); "
                         f"e.g. tcp://127.0.0.1:8786") from None
    except OSError as e:  # TimeoutError is an OSError
        raise SchedulerLost(f"cannot reach the Dask scheduler at {address} within {timeout:g} s "
                            f"({type(e).__name__}: {e})") from None


def _client(workers: int | None, scheduler: str | None, log, memory_limit: str | None = None):
    from dask.distributed import Client, LocalCluster

    if scheduler:
        client = connect(scheduler)
        log(f"connected to Dask scheduler {scheduler} ({len(client.scheduler_info()['workers'])} workers)")
        return client, None
    n = workers or os.cpu_count() or 1
    with _signals_ignored():
        cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                               dashboard_address="127.0.0.1:0", silence_logs=40,
                               memory_limit=memory_limit if memory_limit is not None else "auto")
    client = Client(cluster)
    log(f"Dask LocalCluster: {n} single-threaded worker process(es); dashboard {client.dashboard_link}")
    return client, cluster


def _memory_limits(client) -> str:
    try:
        limits = {w.get("memory_limit") for w in client.scheduler_info()["workers"].values()}
    except Exception:  # noqa: BLE001 - only for a message
        return "unknown"
    return ", ".join(f"{x / 2**30:.3g} GiB" if x else "none" for x in sorted(limits, key=lambda v: v or 0)) or "unknown"


def _completed(client, futures, address: str, lost_timeout: float):
    """Yield the futures as they finish; :class:`SchedulerLost` when the scheduler goes away
    (its futures are cancelled at once) or no worker is left for ``lost_timeout`` seconds."""
    from concurrent.futures import CancelledError

    from distributed import wait
    from distributed.client import FuturesCancelledError

    pending = set(futures)
    idle_since = None
    while pending:
        try:
            done, pending = wait(pending, timeout=POLL_SECONDS, return_when="FIRST_COMPLETED")
        except TimeoutError:
            done = set()
        except (FuturesCancelledError, OSError) as e:  # the client cancels every future when the
            # scheduler goes (CommClosedError is an OSError)
            raise SchedulerLost(f"lost the connection to the Dask scheduler at {address} "
                                f"({type(e).__name__}): its running tasks are gone") from None
        for fut in done:
            info = None
            try:
                if fut.status == "finished":
                    # a bounded wait: the result may live on a worker that has just died
                    info = fut.result(timeout=lost_timeout)
                elif fut.status == "cancelled":
                    raise CancelledError
            except TimeoutError:
                raise SchedulerLost(f"no worker of the Dask scheduler at {address} delivered a finished "
                                    f"task's result within {lost_timeout:g} s (its worker died?)") from None
            except (CancelledError, OSError) as e:
                raise SchedulerLost(f"lost the connection to the Dask scheduler at {address} "
                                    f"({type(e).__name__}): its running tasks are gone") from None
            yield fut, info
        if done:
            idle_since = None
            continue
        try:
            n_workers = len(client.nthreads())
        except (OSError, TimeoutError, RuntimeError) as e:
            raise SchedulerLost(f"lost the connection to the Dask scheduler at {address} "
                                f"({type(e).__name__}: {e})") from None
        if n_workers:
            idle_since = None
        elif idle_since is None:
            idle_since = time.monotonic()
        elif time.monotonic() - idle_since > lost_timeout:
            raise SchedulerLost(f"the Dask scheduler at {address} has had no worker for {lost_timeout:g} s")


def _shutdown(client, cluster, futures) -> None:
    """Cancel what is left and stop the workers, quietly: after an interrupt or a lost scheduler
    the connection may already be half closed (and distributed would log the failed
    reconnection as an error with a traceback; the sweep reports what happened itself)."""
    import logging

    quiet = logging.getLogger("distributed")
    level = quiet.level
    quiet.setLevel(logging.CRITICAL)
    try:
        _close(client, cluster, futures)
    finally:
        quiet.setLevel(level)


def _close(client, cluster, futures) -> None:
    with contextlib.suppress(Exception):
        client.cancel(list(futures), force=True)
    with contextlib.suppress(Exception):
        client.close(timeout=10)
    if cluster is not None:
        with contextlib.suppress(Exception):
            cluster.close(timeout=20)


def run_plan(plan: Plan, out_dir: Path, sweep_text: str, workers: int | None = None,
             scheduler: str | None = None, progress: bool = True, log=print,
             command: str = "python -m pipeline sweep", locked: bool = False,
             memory_limit: str | None = None, lost_timeout: float = LOST_TIMEOUT) -> SweepResult:
    """Run every missing task of ``plan`` and write ``out_dir/<name>/dataset.nc`` (``locked``:
    the caller holds the folder's lock; ``memory_limit``: per local worker, in Dask's syntax).

    Raises :class:`SweepInterrupted` on SIGINT/SIGTERM and :class:`SchedulerLost` when the
    scheduler cannot be reached or goes away; in both cases the workers are stopped first and
    every finished task file stays (a rerun resumes from them)."""
    from . import provenance
    from .dataset import build_dataset

    sweep = plan.sweep
    out = Path(out_dir) / sweep.name
    task_dir = out / "tasks"
    lock = None if locked else _lock(out)
    t_start = time.perf_counter()
    try:
        task_dir.mkdir(parents=True, exist_ok=True)
        # temporary files of a sweep that was killed mid-write: we hold the lock, nobody owns them
        exact_dir = out / "exact"  # apart from the task files, which open together as one dataset
        exact_dir.mkdir(parents=True, exist_ok=True)
        for stale in list(task_dir.glob(".*.tmp")) + list(exact_dir.glob(".*.tmp")) + list(out.glob(".*.tmp")):
            stale.unlink(missing_ok=True)
        tasks = plan.tasks
        result = SweepResult(None)
        todo = []
        for t in tasks:
            path = task_dir / t.filename
            if path.exists():
                try:
                    read_task(path, t.hash)
                    result.reused += 1
                    continue
                except TaskFileInvalid as e:
                    result.recomputed_invalid.append(str(e))
                    log(f"warning: {e}; recomputing")
                    path.unlink(missing_ok=True)
            todo.append(t)
        exact_tasks = plan.exact_tasks
        exact_todo = []
        for et in exact_tasks:
            try:
                read_exact(exact_dir / et.filename, et.hash)
            except (TaskFileInvalid, FileNotFoundError, OSError):
                exact_todo.append(et)
        if exact_tasks:
            served = sorted({s for pp in plan.points for s in pp.exact_scenes})
            log(f"exact moments for {len(exact_tasks)} point(s) ({len(exact_todo)} to compute): "
                + (f"scenes {', '.join(served)}; " if served else "")
                + "references for the Monte Carlo scenes' predictions")
        log(f"sweep {sweep.name}: {len(plan.points)} points, {len(tasks)} tasks "
            f"({result.reused} already done, {len(todo)} to run), "
            f"{sum(t.site_updates for t in todo):.3g} site-updates to go")
        for point, why in plan.skipped:
            log(f"  skipped {point.lattice} L={point.L} {point.boundary_label} {point.q_dist.label}: {why}")
        if todo or exact_todo:
            if todo:
                warm_kernels(plan)
            _compute(todo, exact_todo, task_dir, exact_dir, result, workers, scheduler, memory_limit,
                     lost_timeout, progress, log,
                     [task_dir / t.filename for t in tasks] + [exact_dir / t.filename for t in exact_tasks])
        # merge, point by point, reading every task file of the plan
        merged: dict[int, Statistics] = {}
        failed_hashes = {f.task.hash for f in result.failures}
        incomplete = []
        cpu_total = 0.0
        exact_results: dict[int, dict] = {}
        for i, pp in enumerate(plan.points):
            if pp.exact_needs or pp.reference_needs:
                et = next(e for e in exact_tasks if e.point == pp.point)
                if et.hash in failed_hashes:
                    incomplete.append(f"exact moments of {pp.point.lattice} L={pp.point.L}")
                else:
                    exact_results[i] = read_exact(exact_dir / et.filename, et.hash)
            if not pp.mc_scenes:
                continue
            st = None
            ok = True
            for t in (t for t in tasks if t.point == pp.point):
                if t.hash in failed_hashes:
                    ok = False
                    continue
                s = read_task(task_dir / t.filename, t.hash)
                st = s if st is None else st.merge(s)
            if st is not None and ok:
                merged[i] = st
            else:
                incomplete.append(f"{pp.point.lattice} L={pp.point.L} {pp.point.boundary_label} "
                                  f"{pp.point.q_dist.label} w0={pp.point.w0}")
        for t in tasks:
            if t.hash not in failed_hashes:
                cpu_total += _task_cpu(task_dir / t.filename)
        attrs = provenance.attrs(f"q-model sweep {sweep.name}", command)
        attrs.update({
            "sweep_name": sweep.name, "sweep_yaml": sweep_text, "seed": str(sweep.seed),
            "sweep_hash": _text_hash(sweep_text, sweep),
            "precision": sweep.precision, "sweep_scenes": ",".join(sweep.scenes),
            "complete": "true" if not incomplete else "false",
            "incomplete_points": "; ".join(incomplete),
            "site_updates_total": float(sum(s.site_updates for s in merged.values())),
            "cpu_seconds_total": cpu_total,
        })
        ds = build_dataset(plan, merged, attrs, exact_results)
        path = out / "dataset.nc"
        write_netcdf(ds, path)
        result.dataset_path = path
        result.wall_seconds = time.perf_counter() - t_start
        return result
    finally:
        if lock is not None:
            lock.release()


def _text_hash(sweep_text: str, sweep) -> str:
    """The sweep hash of the file the user ran (an accuracy-driven run changes the
    realisations between rounds; the dataset still belongs to that file)."""
    import yaml

    from .spec import SpecError, parse_sweep, sweep_hash

    try:
        return sweep_hash(parse_sweep(yaml.safe_load(sweep_text)))
    except (SpecError, yaml.YAMLError, TypeError):
        return sweep_hash(sweep)


def _compute(todo, exact_todo, task_dir: Path, exact_dir: Path, result: SweepResult, workers, scheduler,
             memory_limit, lost_timeout: float, progress: bool, log, files: list[Path]) -> None:
    """Run the tasks on Dask, recording each outcome in ``result`` (``files``: every file of
    the plan, to count what an interrupt keeps)."""
    from tqdm import tqdm

    import logging

    client, cluster = _client(workers, scheduler, log, memory_limit)
    limits = _memory_limits(client)  # now, while every worker is up
    futures: dict = {}
    stopped_by = None
    # the client logs a lost connection as an error with a traceback; the sweep says itself
    # what was lost and what is kept
    client_log = logging.getLogger("distributed.client")
    client_level = client_log.level
    client_log.setLevel(logging.CRITICAL)
    try:
        # longest first, so that the last tasks to finish are short ones
        futures = {client.submit(execute_task, t, str(task_dir / t.filename), pure=False,
                                 retries=2, key=f"qmodel-{t.hash[:24]}",
                                 priority=int(t.seconds * 1000)): t for t in todo}
        futures.update({client.submit(execute_exact, t, str(exact_dir / t.filename), pure=False,
                                      retries=2, key=f"exact-{t.hash[:24]}", priority=10**9): t
                        for t in exact_todo})
        with tqdm(total=len(futures), unit="task", disable=not progress, file=sys.stderr,
                  dynamic_ncols=True, mininterval=0.5) as bar:
            done_updates = 0.0
            t0 = time.perf_counter()
            for fut, info in _completed(client, futures, scheduler or "the local cluster", lost_timeout):
                task = futures[fut]
                if fut.status == "error":
                    exc = fut.exception()
                    tb = "".join(traceback.format_tb(fut.traceback())) if fut.traceback() else ""
                    msg = f"{type(exc).__name__}: {exc}"
                    if type(exc).__name__ == "KilledWorker":
                        msg = (f"every worker that ran it died (memory limit per worker: {limits}): the "
                               f"task needs more memory than that, or crashed; try --worker-memory, "
                               f"fewer --workers or a smaller task_seconds")
                        tb = ""
                    result.failures.append(Failure(task, msg, tb))
                else:
                    result.ran += 1
                    result.cpu_seconds += info["cpu_seconds"]
                    done_updates += info.get("site_updates", 0)
                    result.site_updates += info.get("site_updates", 0)
                rate = done_updates / max(time.perf_counter() - t0, 1e-9)
                bar.set_postfix_str(f"{rate:.3g} site-updates/s", refresh=False)
                bar.update(1)
    except KeyboardInterrupt:
        stopped_by = signal.SIGINT
    except Terminated as e:
        stopped_by = e.signum
    finally:
        with _signals_ignored():
            _shutdown(client, cluster, futures)
            if cluster is not None:  # its workers are gone: any temporary file is an orphan
                for stale in list(task_dir.glob(".*.tmp")) + list(exact_dir.glob(".*.tmp")):
                    stale.unlink(missing_ok=True)
        client_log.setLevel(client_level)
    if stopped_by is not None:
        raise SweepInterrupted(int(stopped_by), sum(f.exists() for f in files), len(files))


def _scaled_realisations(sweep, factor: float, capped: bool):
    """The sweep's realisations times ``factor`` in whole blocks of the kernel: rounded up, or
    down when a budget caps the factor (then possibly unchanged: nothing more fits)."""
    def scale(R):
        x = R * factor / BLOCK
        return max(R, int(math.floor(x)) * BLOCK) if capped else max(R + BLOCK, int(math.ceil(x)) * BLOCK)
    R = sweep.realisations
    return {L: scale(v) for L, v in R.items()} if isinstance(R, dict) else scale(R)


def run_to_targets(plan: Plan, out_dir: Path, sweep_text: str, log=print, **kw) -> SweepResult:
    """An accuracy-driven sweep: run, merge, refit; while a scene's target standard error is not
    met and the budget allows, add realisations and run again (the finished blocks are reused).

    The next round's size follows the ``R^(-1/2)`` law of the worst unmet target (times 1.2,
    between 1.25x and 4x), cut to what the budget leaves (cost grows with the realisations).
    The rounds, achieved errors and the outcome (``targets met`` or ``budget exhausted``) are
    stored in the dataset's ``accuracy`` attribute and shown by the report.
    """
    sweep = plan.sweep
    lock = _lock(Path(out_dir) / sweep.name)
    try:
        return _rounds(plan, out_dir, sweep_text, log, kw)
    finally:
        lock.release()


def _rounds(plan: Plan, out_dir: Path, sweep_text: str, log, kw) -> SweepResult:
    import xarray as xr

    from .analysis.scenes import achieved_errors

    sweep = plan.sweep
    targets = sweep.targets()
    budget = sweep.budget
    rounds = []
    status = "budget exhausted"
    for k in range(1, (budget.max_rounds if budget else 8) + 1):
        res = run_plan(plan, out_dir, sweep_text, log=log, locked=True, **kw)
        with xr.open_dataset(res.dataset_path) as ds:
            ds.load()
            achieved = achieved_errors(ds, targets)
            spent = {"cpu_seconds": float(ds.attrs.get("cpu_seconds_total", 0.0)),
                     "site_updates": float(ds.attrs.get("site_updates_total", 0.0))}
        R = sweep.realisations
        rounds.append({"round": k, "realisations": R, **spent, "achieved": achieved})
        ratios = [achieved[s][q] / t for s, tq in targets.items() for q, t in tq.items()]
        worst = max(ratios)
        log(f"accuracy round {k}: realisations {R}, " + ", ".join(
            f"{s}.{q} {achieved[s][q]:.3g} (target {t:g})" for s, tq in targets.items() for q, t in tq.items()))
        if worst <= 1.0:
            status = "targets met"
            break
        factor = min(4.0, max(1.25, 1.2 * worst**2)) if math.isfinite(worst) else 2.0
        capped = False
        if budget is not None:
            key = "cpu_seconds" if budget.cpu_seconds is not None else "site_updates"
            limit = budget.cpu_seconds if budget.cpu_seconds is not None else budget.site_updates
            if spent[key] <= 0:
                break
            if limit / spent[key] < factor:
                factor, capped = limit / spent[key], True
        if k == (budget.max_rounds if budget else 8):
            status = "round limit reached"
            break
        new_R = _scaled_realisations(sweep, factor, capped)
        if _counts(new_R) == _counts(R):
            break  # not one more block fits in the budget
        sweep = sweep.model_copy(update={"realisations": new_R})
        plan = plan_sweep(sweep)
    summary = {"status": status, "targets": targets, "budget": budget.model_dump() if budget else None,
               "rounds": rounds}
    log(f"accuracy: {status} after {len(rounds)} round(s)")
    with xr.open_dataset(res.dataset_path) as ds:
        ds = ds.load()
    ds.attrs["accuracy"] = json.dumps(summary)
    write_netcdf(ds, res.dataset_path)
    return res


def _counts(R) -> list[int]:
    return list(R.values()) if isinstance(R, dict) else [R]


def _task_cpu(path: Path) -> float:
    import netCDF4

    try:
        with netCDF4.Dataset(path) as nc:
            return float(getattr(nc, "cpu_seconds", 0.0))
    except OSError:
        return 0.0


def describe_plan(plan: Plan, rate: float | None = None) -> str:
    """The plan as a table (``--dry-run``)."""
    tasks = plan.tasks
    lines = [f"sweep {plan.sweep.name}: {len(plan.points)} points to simulate, "
             f"{len(tasks)} tasks, {plan.site_updates:.3g} site-updates"]
    hdr = f"  {'lattice':7s} {'L':>5s} {'boundary':9s} {'q_dist':14s} {'w0':>5s} {'R':>5s} " \
          f"{'depth':>9s} {'window':>19s} {'tasks':>5s} {'site-updates':>12s}  scenes"
    lines.append(hdr)
    for pp in plan.points:
        p = pp.point
        w = f"[{pp.window[0]}, {pp.window[1]})" if pp.window else "-"
        nt = sum(t.point == p for t in tasks)
        lines.append(f"  {p.lattice:7s} {p.L:5d} {p.boundary_label:9s} {p.q_dist.label:14s} "
                     f"{p.w0:5g} {pp.realisations:5d} {pp.observables.depth_max:9d} {w:>19s} "
                     f"{nt:5d} {pp.site_updates:12.3g}  "
                     + ",".join(f"{s}{'(exact)' if s in pp.exact_scenes else ''}" for s in pp.scenes))
    for p, why in plan.skipped:
        lines.append(f"  skip {p.lattice} L={p.L} {p.boundary_label} {p.q_dist.label}: {why}")
    q_updates = sum(t.site_updates for t in tasks if not t.point.continuum)
    c_seconds = sum(t.seconds for t in tasks if t.point.continuum)
    if rate and math.isfinite(rate):
        lines.append(f"estimated run time: {q_updates / rate:.1f} CPU-seconds at the "
                     f"calibrated {rate:.3g} site-updates/s per worker")
    if c_seconds:
        lines.append(f"estimated run time of the continuum points: {c_seconds:.1f} CPU-seconds "
                     f"(plan.CONTINUUM_SECONDS)")
    return "\n".join(lines)


def calibrate(plan: Plan, seconds: float = 0.3) -> float:
    """Measured kernel throughput (site-updates/s, one core) on a small lattice of the plan."""
    from .model import Observables

    qmodel = [pp for pp in plan.points if not pp.point.continuum]
    if not qmodel:
        return math.nan
    warm_kernels(plan)
    pp = max(qmodel, key=lambda p: p.site_updates)
    lat = make_lattice(pp.point.lattice, min(pp.point.L, 64), pp.point.boundary)
    depth = max(8, int(seconds * 5e8 / (lat.sites_per_layer * 32)))
    t0 = time.perf_counter()
    st = simulate(lat, pp.point.q_dist, 1.0, Observables(depths=(depth,)), range(32),
                  dtype=np.dtype(plan.sweep.precision))
    return st.site_updates / (time.perf_counter() - t0)


def sweep_command(path: str, out: str = "data", workers: int | None = None,
                  scheduler: str | None = None, dry_run: bool = False, report: bool = True,
                  report_dir: str | None = None, progress: bool = True, memory_limit: str | None = None,
                  lost_timeout: float = LOST_TIMEOUT) -> int:
    """``python -m pipeline sweep``; returns the exit status (:mod:`pipeline.errors`).
    Raises :class:`SweepInterrupted` on SIGINT/SIGTERM (the command line turns it into 130/143)."""
    from .inputs import InputError, positive_float, positive_int, writable_dir

    try:
        sweep, text = load_sweep(path)
        plan = plan_sweep(sweep)
        if workers is not None:
            positive_int(workers, "--workers", maximum=1024)
        if memory_limit is not None:
            _check_memory_limit(memory_limit)
        positive_float(lost_timeout, "--lost-timeout")
        writable_dir(out, "--out")
        if report and not dry_run:
            writable_dir(report_dir or Path("reports") / sweep.name, "--report-dir")
        if scheduler and not dry_run:  # before anything is written
            connect(scheduler, min(CONNECT_TIMEOUT, lost_timeout)).close()
    except (InputError, PlanError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_INVALID
    except SchedulerLost as e:
        print(f"error: {e}; nothing was run or written", file=sys.stderr)
        return EXIT_SCHEDULER
    if dry_run:
        print(describe_plan(plan, calibrate(plan)))
        return EXIT_OK
    kw = dict(workers=workers, scheduler=scheduler, progress=progress, memory_limit=memory_limit,
              lost_timeout=lost_timeout, command=f"python -m pipeline sweep {path}")
    try:
        res = (run_to_targets if sweep.targets() else run_plan)(plan, Path(out), text, **kw)
    except SweepBusy as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_BUSY
    except SchedulerLost as e:
        print(f"error: {e}; the finished task files under {Path(out) / sweep.name} are kept, and a rerun "
              f"(with a reachable scheduler) resumes from them", file=sys.stderr)
        return EXIT_SCHEDULER
    except OSError as e:
        print(f"error: cannot write the sweep's output under {out}: {e}", file=sys.stderr)
        return EXIT_IO
    print(f"wrote {res.dataset_path}  ({res.ran} tasks run, {res.reused} reused, "
          f"{res.site_updates:.3g} site-updates, {res.cpu_seconds:.1f} CPU-s, {res.wall_seconds:.1f} s wall)")
    status = EXIT_OK
    if res.failures:
        print(f"error: {len(res.failures)} task(s) failed after retries (nothing of them is in the dataset):",
              file=sys.stderr)
        for f in res.failures:
            p = f.task.point
            what = (f"realisations [{f.task.start}, {f.task.stop})" if hasattr(f.task, "start")
                    else "exact moments")
            print(f"  {p.lattice} L={p.L} {p.boundary_label} {p.q_dist.label} w0={p.w0} "
                  f"{what}: {f.error}" + (f"\n{f.traceback}" if f.traceback else ""), file=sys.stderr)
        status = EXIT_TASKS_FAILED
    if report:
        from .report import make_report

        rdir = Path(report_dir) if report_dir else Path("reports") / sweep.name
        try:
            index = make_report(res.dataset_path, rdir)
        except OSError as e:
            print(f"error: cannot write the report under {rdir}: {e}", file=sys.stderr)
            return EXIT_IO
        print(f"report: {index}")
    return status


def _check_memory_limit(value: str) -> None:
    from dask.utils import parse_bytes

    from .inputs import InputError

    try:
        n = parse_bytes(value)
    except (ValueError, TypeError):
        raise InputError(f"--worker-memory {value!r}: not a size (e.g. 4GiB, 500MB)") from None
    if n < 2**27:
        raise InputError(f"--worker-memory {value!r}: below 128 MiB, too small for a worker process")
