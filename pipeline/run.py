"""Plan -> tasks (:mod:`pipeline.execute`, on Dask: :mod:`pipeline.cluster`) -> task files ->
merged dataset; the accuracy-driven rounds.  Resumable: a task whose file exists
and whose stored hash matches is not run again; an interrupted sweep, rerun, runs only what is
missing; a file that fails to read is reported and recomputed, never merged.
"""

from __future__ import annotations

import contextlib
import json
import math
import signal
import sys
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .cluster import (CONNECT_TIMEOUT, LOST_TIMEOUT, _client, _completed, _memory_limits, _shutdown,
                      _signals_ignored, connect)
from .errors import InputError, OutputWriteError, SweepBusy, SweepInterrupted, TaskFileInvalid, Terminated
from .execute import compute_exact, compute_task, execute_exact, execute_task, read_exact, warm_kernels
from .model.records import BLOCK, Statistics
from .plan import Plan, Task, plan_sweep
from .spec import SweepSource
from .store import MANIFEST, read_task, write_manifest, write_netcdf

__all__ = ["CONNECT_TIMEOUT", "LOST_TIMEOUT", "connect", "run_in_memory", "run_plan", "run_to_targets",
           "RunOptions", "SweepResult", "Failure"]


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
    up_to_date: bool = False  # the dataset was already this plan's, built by this code: untouched

    def record(self, info: dict) -> None:
        """Count one task computed (``info``: what :func:`execute_task` returned)."""
        self.ran += 1
        self.cpu_seconds += info["cpu_seconds"]
        self.site_updates += info.get("site_updates", 0)


@dataclass(frozen=True)
class RunOptions:
    """How a sweep runs into its folder (the numbers do not depend on any of it): ``scheduler``
    "local" (a private LocalCluster of ``workers`` processes, ``memory_limit`` each, in Dask's
    syntax), "sync" (this process), an address or a ``distributed.Client``; ``lost_timeout``
    seconds without a scheduler or workers before :class:`~pipeline.errors.SchedulerLost`;
    ``replace`` an existing dataset of another version of the sweep; ``command`` what the
    dataset's ``history`` records; ``log`` one line per stage; ``on_submitted`` called once a
    round's tasks are out on a Dask cluster (this process then only waits for them)."""

    scheduler: object = "local"
    workers: int | None = None
    memory_limit: str | None = None
    progress: bool = True
    lost_timeout: float = LOST_TIMEOUT
    replace: bool = False
    command: str = "python -m pipeline sweep"
    log: Callable[[str], object] = print
    on_submitted: Callable[[], object] | None = None


def _timed(job):
    """``(result, CPU-seconds)`` of ``fn(task)`` where it runs."""
    fn, task = job
    c0 = time.process_time()
    return fn(task), time.process_time() - c0


def run_in_memory(plan: Plan, attrs: dict | None = None, client=None, progress: bool = False):
    """Run ``plan`` with no files: the merged dataset (for notebooks, tests and small sweeps).
    ``client``: a ``distributed.Client`` to compute the tasks on, else this process, one after
    the other.  Same tasks, streams and merge as :func:`run_plan`, so the same numbers.
    ``progress``: a ``tqdm.auto`` bar of the tasks (a widget in notebooks), wherever they run."""
    from tqdm.auto import tqdm

    from .dataset import build_dataset

    tasks = plan.tasks
    every_exact = plan.exact_tasks
    exact_tasks = [[e for e in every_exact if e.point == pp.point] for pp in plan.points]
    jobs = [(compute_task, t) for t in tasks] + [(compute_exact, e) for ets in exact_tasks for e in ets]
    with tqdm(total=len(jobs), unit="task", disable=not progress, mininterval=0.5) as bar:
        if client is not None:
            from distributed import as_completed

            futures = client.map(_timed, jobs, pure=False)
            for _ in as_completed(futures):
                bar.update(1)
            done = client.gather(futures)
        else:
            done = []
            for job in jobs:
                done.append(_timed(job))
                bar.update(1)
    results = {task.hash: r for (_, task), (r, _) in zip(jobs, done)}
    merged: dict[int, Statistics] = {}
    for i, pp in enumerate(plan.points):
        for t in (t for t in tasks if t.point == pp.point):
            merged[i] = results[t.hash] if i not in merged else merged[i].merge(results[t.hash])
    exact_results = {}
    for i, ets in enumerate(exact_tasks):
        for et in ets:  # a point's tasks share their depths; their variables are merged
            ds = results[et.hash]
            exact_results[i] = exact_results.get(i, {}) | {k: ds[k].values for k in ds.data_vars} | {
                "depth": ds["depth"].values}
    base = {"sweep_name": plan.sweep.name, "seed": int(plan.sweep.seed), "precision": plan.sweep.precision,
            "sweep_scenes": ",".join(plan.sweep.scenes), "complete": "true",
            "site_updates_total": float(sum(s.site_updates for s in merged.values())),
            "cpu_seconds_total": float(sum(c for _, c in done))}
    return build_dataset(plan, merged, base | (attrs or {}), exact_results)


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


def run_plan(plan: Plan, out_dir: Path, source: SweepSource, options: RunOptions = RunOptions(), *,
             locked: bool = False) -> SweepResult:
    """Run every missing task of ``plan`` (a plan of ``source``'s sweep, or of one of its accuracy
    rounds) and write ``out_dir/<name>/dataset.nc`` (``locked``: the caller holds the folder's lock).

    Raises :class:`SweepInterrupted` on SIGINT/SIGTERM and :class:`SchedulerLost` when the
    scheduler cannot be reached or goes away; in both cases the workers are stopped first and
    every finished task file stays (a rerun resumes from them).  An existing ``dataset.nc`` of
    another version of the sweep (another sweep hash) is :class:`~pipeline.errors.InputError`
    unless ``options.replace``; of the same version, its ``history`` is continued."""
    from . import provenance
    from .dataset import build_dataset

    sweep = plan.sweep
    log, sweep_text = options.log, source.text
    out = Path(out_dir) / sweep.name
    task_dir = out / "tasks"
    lock = None if locked else _lock(out)
    t_start = time.perf_counter()
    try:
        this_hash = source.hash  # the file's, whatever the accuracy rounds add
        previous = _previous_attrs(out / "dataset.nc")
        if previous is not None and previous["sweep_hash"] != this_hash and not options.replace:
            raise InputError(f"{out / 'dataset.nc'} holds the dataset of another version of sweep "
                             f"{sweep.name!r} (sweep hash {previous['sweep_hash']}; "
                             f"{previous['history'].splitlines()[-1] if previous['history'] else 'no history'}); "
                             f"this sweep file's hash is {this_hash}: rerun with --replace (replace=True) to "
                             f"overwrite it, or use another name or --out")
        inputs = _inputs_hash(plan, sweep_text, this_hash)
        exact_dir = out / "exact"  # apart from the task files, which open together as one dataset
        files = [task_dir / t.filename for t in plan.tasks] + [exact_dir / t.filename for t in plan.exact_tasks]
        if (previous is not None and previous["inputs_hash"] == inputs and previous["complete"] == "true"
                and all(f.is_file() for f in files)):  # a deleted task file asks for its recomputation
            log(f"sweep {sweep.name}: {out / 'dataset.nc'} is current (every task done, the same sweep "
                f"file and code): nothing to run or rewrite")
            return SweepResult(out / "dataset.nc", reused=len(plan.tasks), up_to_date=True,
                               wall_seconds=time.perf_counter() - t_start)
        task_dir.mkdir(parents=True, exist_ok=True)
        exact_dir.mkdir(parents=True, exist_ok=True)
        for folder in (task_dir, exact_dir):  # before any task runs: a read-only folder wastes none
            _check_writable(folder)
        write_manifest(task_dir, this_hash, [t.filename for t in plan.tasks])
        # temporary files of a sweep that was killed mid-write: we hold the lock, nobody owns them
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
            path = exact_dir / et.filename
            if not path.is_file():  # to compute (reading would import xarray, ~0.2 s, for nothing)
                exact_todo.append(et)
                continue
            try:
                read_exact(path, et.hash)
            except (TaskFileInvalid, OSError):
                exact_todo.append(et)
        if exact_tasks:
            served = sorted({s for pp in plan.points for s in pp.exact_scenes})
            log(f"exact moments for {len({t.point for t in exact_tasks})} point(s) ({len(exact_tasks)} task(s), "
                f"{len(exact_todo)} to compute): "
                + (f"scenes {', '.join(served)}; " if served else "")
                + "references for the Monte Carlo scenes' predictions")
        log(f"sweep {sweep.name}: {len(plan.points)} points, {len(tasks)} tasks "
            f"({result.reused} already done, {len(todo)} to run), "
            f"{sum(t.site_updates for t in todo):.3g} site-updates to go")
        for point, why in plan.skipped:
            log(f"  skipped {point.lattice} L={point.L} {point.boundary_label} {point.q_dist.label}: {why}")
        if todo or exact_todo:
            # the kernels load (or compile) here while the cluster starts; tasks go out once they have
            _compute(todo, exact_todo, task_dir, exact_dir, result, files, options,
                     warm=(lambda: _KernelWarmer(plan).wait) if todo else None)
        # merge, point by point, reading every task file of the plan
        merged: dict[int, Statistics] = {}
        failed_hashes = {f.task.hash for f in result.failures}
        incomplete = []
        cpu_total = 0.0
        exact_results: dict[int, dict] = {}
        for i, pp in enumerate(plan.points):
            if pp.exact_needs or pp.reference_needs:
                ets = [e for e in exact_tasks if e.point == pp.point]
                if any(et.hash in failed_hashes for et in ets):
                    incomplete.append(f"exact moments of {pp.point.lattice} L={pp.point.L}")
                else:
                    exact_results[i] = {}
                    for et in ets:  # a point's tasks share their depths; their variables are merged
                        exact_results[i] |= read_exact(exact_dir / et.filename, et.hash)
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
        attrs = provenance.attrs(f"q-model sweep {sweep.name}", options.command)
        attrs.update({
            "sweep_name": sweep.name, "sweep_yaml": sweep_text, "seed": int(sweep.seed),
            "sweep_hash": this_hash, "inputs_hash": inputs,
            "precision": sweep.precision, "sweep_scenes": ",".join(sweep.scenes),
            "complete": "true" if not incomplete else "false",
            "incomplete_points": "; ".join(incomplete),
            "site_updates_total": float(sum(s.site_updates for s in merged.values())),
            "cpu_seconds_total": cpu_total,
        })
        if previous is not None and previous["sweep_hash"] == this_hash and previous["history"]:
            attrs["history"] = previous["history"] + "\n" + attrs["history"]  # CF: appended
        elif previous is not None:  # --replace: the record says what was replaced
            attrs["history"] = (previous["history"] + "\n" if previous["history"] else "") + (
                f"{provenance.now_iso()}: replaced: the dataset of sweep hash {previous['sweep_hash']} (another "
                f"version of the sweep file; its task files stay in tasks/, outside this version's "
                f"{MANIFEST})\n" + attrs["history"])
        ds = build_dataset(plan, merged, attrs, exact_results)
        path = out / "dataset.nc"
        write_netcdf(ds, path)
        result.dataset_path = path
        result.wall_seconds = time.perf_counter() - t_start
        return result
    finally:
        if lock is not None:
            lock.release()


def _check_writable(folder: Path) -> None:
    """:class:`~pipeline.errors.OutputWriteError` (exit status 4) unless a file can be created in
    ``folder`` (a read-only folder or file system, a full disk): tried, not guessed from the mode
    bits, which root ignores."""
    import os
    import tempfile

    try:
        fd, probe = tempfile.mkstemp(prefix=".probe.", suffix=".tmp", dir=folder)
        os.close(fd)
        os.unlink(probe)
    except OSError as e:
        raise OutputWriteError(f"cannot write task files in {folder}: {e.strerror or e}; nothing was run "
                               f"(finished task files there stay, and a rerun resumes from them)") from None


def _previous_attrs(path: Path) -> dict | None:
    """``sweep_hash``, ``history``, ``inputs_hash`` and ``complete`` of an existing dataset
    (``None``: no readable one)."""
    import netCDF4

    if not path.exists():
        return None
    try:
        with netCDF4.Dataset(path) as nc:
            attrs = {k: nc.getncattr(k) for k in nc.ncattrs()}
    except OSError:
        return None  # unreadable: it is rebuilt
    h = attrs.get("sweep_hash") or (_text_hash(str(attrs["sweep_yaml"])) if "sweep_yaml" in attrs else None)
    return {"sweep_hash": h, "history": str(attrs.get("history", "")),
            "inputs_hash": str(attrs.get("inputs_hash", "")), "complete": str(attrs.get("complete", ""))}


def _inputs_hash(plan: Plan, sweep_text: str, this_hash: str) -> str:
    """What a sweep's ``dataset.nc`` is a function of: its task and exact-task identities, the
    sweep file's text (it is stored), the dataset schema and the code (:func:`code_hash`).  A
    complete dataset with the same inputs hash is current: a rerun rewrites nothing."""
    import hashlib

    from .dataset import DATASET_SCHEMA
    from .provenance import code_hash

    blob = json.dumps({"tasks": sorted(t.hash for t in plan.tasks),
                       "exact": sorted(t.hash for t in plan.exact_tasks), "sweep_hash": this_hash,
                       "text": hashlib.sha256(sweep_text.encode()).hexdigest(),
                       "schema": DATASET_SCHEMA, "code": code_hash()})
    return hashlib.sha256(blob.encode()).hexdigest()[:32]


def _text_hash(sweep_text: str) -> str:
    """The sweep hash of a stored sweep text (a dataset without a ``sweep_hash`` attribute).  A
    text that no longer parses (an older version's field, say) is a version of its own:
    ``unparsed-`` and the hash of the text, which matches no current sweep."""
    import hashlib

    import yaml

    from .spec import SpecError, parse_sweep, sweep_hash

    try:
        return sweep_hash(parse_sweep(yaml.safe_load(sweep_text)))
    except (SpecError, yaml.YAMLError, TypeError, AttributeError):
        return "unparsed-" + hashlib.sha256(sweep_text.encode()).hexdigest()[:16]


def submission_order(todo, exact_todo, task_dir: Path, exact_dir: Path) -> list[tuple[str, tuple]]:
    """``(key, (function, task, path))`` of every task, Monte Carlo and exact together, longest
    first by the planner's estimate (``Task.seconds``, ``ExactTask.seconds``); ties keep the
    plan's order."""
    jobs = [(t.seconds, f"qmodel-{t.hash[:24]}", (execute_task, t, str(task_dir / t.filename))) for t in todo]
    jobs += [(t.seconds, f"exact-{t.hash[:24]}", (execute_exact, t, str(exact_dir / t.filename))) for t in exact_todo]
    return [(key, job) for _, key, job in sorted(jobs, key=lambda j: -j[0])]


def _run_job(job) -> dict:
    """``execute_task`` or ``execute_exact`` of ``(function, task, path)``: one function for
    every task of a sweep, so that they are submitted together (:func:`_compute`)."""
    fn, task, path = job
    return fn(task, path)


class _KernelWarmer(threading.Thread):
    """:func:`~pipeline.execute.warm_kernels` in a thread of its own, so that loading the compiled
    kernels (a second or more; a first compile, minutes) overlaps the start of the Dask workers;
    :meth:`wait` joins it and raises what it raised.  A daemon: an interrupted sweep exits without
    waiting for a compile."""

    def __init__(self, plan: Plan):
        super().__init__(name="warm-kernels", daemon=True)
        self.plan = plan
        self.error: BaseException | None = None
        self.start()

    def run(self) -> None:
        try:
            warm_kernels(self.plan)
        except BaseException as e:  # noqa: BLE001 - raised again in the caller's thread by wait()
            self.error = e

    def wait(self) -> None:
        self.join()
        if self.error is not None:
            raise self.error


def _compute(todo, exact_todo, task_dir: Path, exact_dir: Path, result: SweepResult, files: list[Path],
             options: RunOptions, *, warm=None) -> None:
    """Run the tasks on Dask (``scheduler="sync"``: here, one after the other), recording each
    outcome in ``result`` (``files``: every file of the plan, to count what an interrupt keeps).
    ``warm``: starts the kernels' warming and returns what waits for it, which is called once the
    cluster is up, before any task is sent."""
    if options.scheduler == "sync":
        if warm is not None:
            warm()()
        return _compute_here(todo, exact_todo, task_dir, exact_dir, result, options.progress, files)
    import dask
    import distributed  # noqa: F401  (its defaults enter dask.config now: imported inside the
    # config.set below, they would be dropped with the key that set restores on the way out)

    # Dask's LocalCluster closes a nanny whose worker is not registered when it looks, 15 s
    # (distributed.deploy.lost-worker-timeout) after that worker's removal: with a task that kills
    # every worker running it (memory limit), that look can fall between two restarts, and the
    # cluster was left with no nanny at all.  Whether workers are lost is the sweep's to say
    # (lost_timeout, cluster.WorkerWatch).
    with dask.config.set({"distributed.deploy.lost-worker-timeout": f"{max(options.lost_timeout, 1.0) * 10:g}s"}):
        _compute_on_dask(todo, exact_todo, task_dir, exact_dir, result, files, options, warm=warm)


def _quiet_exit(client) -> None:
    """Leave the objects of this sweep's own workers out of their last garbage collection, which
    is most of a worker's exit with numba, xarray and distributed loaded: closing a 2-worker
    cluster then takes ~0.05 s instead of ~0.4 (measured).  Only on the normal way out, with
    every task done."""
    import gc

    with contextlib.suppress(Exception):
        client.run(gc.freeze)


def _compute_on_dask(todo, exact_todo, task_dir: Path, exact_dir: Path, result: SweepResult, files: list[Path],
                     options: RunOptions, *, warm=None) -> None:
    """:func:`_compute` on a Dask cluster."""
    workers, scheduler, memory_limit = options.workers, options.scheduler, options.memory_limit
    lost_timeout, progress, log, on_submitted = options.lost_timeout, options.progress, options.log, options.on_submitted
    import logging

    from tqdm.auto import tqdm

    # the warming starts now, with distributed imported: it then shares the interpreter with the
    # cluster's start, which mostly waits for its worker processes (~0.2 s earlier tasks than
    # when it competed with those imports)
    ready = warm() if warm is not None else None
    client, cluster, owned = _client(workers, scheduler, log, memory_limit)
    limits = _memory_limits(client)  # now, while every worker is up
    futures: dict = {}
    stopped_by = None
    # the client logs a lost connection as an error with a traceback; the sweep says itself
    # what was lost and what is kept
    client_log = logging.getLogger("distributed.client")
    client_level = client_log.level
    client_log.setLevel(logging.CRITICAL)
    try:
        # Longest first, so that the last tasks to finish are short ones.  One graph for all of
        # them (one client.map): the scheduler then sees every task group whole, queues the tasks
        # and hands them to free workers in this order.  Submitted one by one, the first of each
        # group were sent to workers at once, two or more to one worker, and a long task could
        # wait there while the other worker ran dry (fig.yaml: one worker idle ~6 s of ~37).
        if ready is not None:
            ready()
        jobs = submission_order(todo, exact_todo, task_dir, exact_dir)
        submitted = client.map(_run_job, [job for _, job in jobs], key=[key for key, _ in jobs],
                               pure=False, retries=2)
        futures = {fut: job[1] for fut, (_, job) in zip(submitted, jobs)}
        if on_submitted is not None:
            on_submitted()
        with tqdm(total=len(futures), unit="task", disable=not progress, file=sys.stderr,
                  dynamic_ncols=True, mininterval=0.5) as bar:
            t0 = time.perf_counter()
            where = scheduler if isinstance(scheduler, str) and scheduler != "local" else "the cluster"
            for fut, info in _completed(client, futures, where, lost_timeout):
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
                    result.record(info)
                rate = result.site_updates / max(time.perf_counter() - t0, 1e-9)
                bar.set_postfix_str(f"{rate:.3g} site-updates/s", refresh=False)
                bar.update(1)
        if cluster is not None:
            _quiet_exit(client)
    except KeyboardInterrupt:
        stopped_by = signal.SIGINT
    except Terminated as e:
        stopped_by = e.signum
    finally:
        with _signals_ignored():
            _shutdown(client, cluster, futures, owned)
            if cluster is not None:  # its workers are gone: any temporary file is an orphan
                for stale in list(task_dir.glob(".*.tmp")) + list(exact_dir.glob(".*.tmp")):
                    stale.unlink(missing_ok=True)
        client_log.setLevel(client_level)
    if stopped_by is not None:
        raise SweepInterrupted(int(stopped_by), sum(f.exists() for f in files), len(files))


def _compute_here(todo, exact_todo, task_dir: Path, exact_dir: Path, result: SweepResult, progress: bool,
                  files: list[Path]) -> None:
    """The tasks in this process, one after the other (no Dask): for notebooks, tests and
    debugging; the same files, so the same resumable folder."""
    from tqdm.auto import tqdm

    jobs = [(execute_task, t, task_dir) for t in todo] + [(execute_exact, t, exact_dir) for t in exact_todo]
    try:
        for run, task, folder in tqdm(jobs, unit="task", disable=not progress, mininterval=0.5):
            try:
                info = run(task, str(folder / task.filename))
            except Exception as e:  # noqa: BLE001 - reported with the task's parameters
                result.failures.append(Failure(task, f"{type(e).__name__}: {e}", traceback.format_exc()))
                continue
            result.record(info)
    except KeyboardInterrupt:
        raise SweepInterrupted(int(signal.SIGINT), sum(f.exists() for f in files), len(files)) from None
    except Terminated as e:
        raise SweepInterrupted(e.signum, sum(f.exists() for f in files), len(files)) from None


def growth_factor(ratio: float) -> float:
    """How many times the realisations of a size should grow when its worst target quantity has
    ``ratio`` = achieved / target standard error: 1 where met; else the ``R^(-1/2)`` law with a
    20 % margin, ``1.2 ratio^2``, kept between 1.25x and 4x (2x where the error is not finite)."""
    if ratio <= 1.0:
        return 1.0
    if not math.isfinite(ratio):
        return 2.0
    return min(4.0, max(1.25, 1.2 * min(ratio, 2.0) ** 2))  # capped before squaring: a target of 1e-300 overflowed


def size_factors(by_size: dict, targets: dict[str, dict[str, float]], sizes) -> dict[int, float]:
    """``{L: growth factor}`` from :func:`~pipeline.analysis.scenes.achieved_errors_by_size`: each
    size grows by its own rows' worst ratio to their targets (a P(v) tail met at L = 50 adds
    nothing there while L = 400 grows); rows over several sizes (``L`` None: a fit of zeta, a
    collapse) make every size grow by theirs."""
    worst: dict[int | None, float] = {}
    for scene, keys in targets.items():
        for key, target in keys.items():
            for L, err in by_size[scene][key].items():
                worst[L] = max(worst.get(L, 0.0), err / target)
    shared = growth_factor(worst.get(None, 0.0))
    return {L: max(shared, growth_factor(worst.get(L, 0.0))) for L in sizes}


def within_budget(factors: dict[int, float], realisations: dict[int, int], cost: dict[int, float], spent: float,
                  limit: float) -> tuple[dict[int, float], bool]:
    """``factors`` cut so that the next round's total is expected within ``limit``: the total
    scales as ``sum_L cost_L R_L f_L / sum_L cost_L R_L`` from ``spent`` (``cost``: per realisation
    of size L, in the budget's unit); every ``f_L`` becomes ``f_L^c`` with the largest ``c`` in
    [0, 1] that fits (one common ``c``: the sizes keep their order of need).  Returns the factors and
    whether they were cut."""
    now = sum(cost.get(L, 0.0) * R for L, R in realisations.items())
    if now <= 0.0:
        return factors, False

    def total(c):
        return spent * sum(cost.get(L, 0.0) * R * factors[L] ** c for L, R in realisations.items()) / now

    if total(1.0) <= limit:
        return factors, False
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        lo, hi = (mid, hi) if total(mid) <= limit else (lo, mid)
    return {L: f**lo for L, f in factors.items()}, True


def _grown_realisations(R, factors: dict[int, float], capped: bool):
    """The realisations of each size times its factor in whole blocks of the kernel: rounded up, or
    down when a budget cut the factors (then possibly unchanged: nothing more fits); a size whose
    factor is 1 keeps its count.  An int stays an int while every size grows alike."""
    def scale(r, f):
        if f <= 1.0:
            return r
        x = r * f / BLOCK
        return max(r, int(math.floor(x)) * BLOCK) if capped else max(r + BLOCK, int(math.ceil(x)) * BLOCK)
    by_L = {L: scale(R[L] if isinstance(R, dict) else R, f) for L, f in factors.items()}
    if not isinstance(R, dict) and len(set(by_L.values())) == 1:
        return next(iter(by_L.values()))
    return by_L


def _cost_per_realisation(plan: Plan, unit: str) -> dict[int, float]:
    """What one more realisation of each size costs, summed over its Monte Carlo points, in the
    budget's ``unit`` (``cpu_seconds``: the planner's cost model; ``site_updates``: exact)."""
    from .plan import seconds_per_realisation

    cost: dict[int, float] = {}
    for pp in plan.points:
        if pp.mc_scenes and pp.realisations:
            c = (pp.site_updates / pp.realisations if unit == "site_updates"
                 else seconds_per_realisation(pp, plan.sweep.precision))
            cost[pp.point.L] = cost.get(pp.point.L, 0.0) + c
    return cost


def run_to_targets(plan: Plan, out_dir: Path, source: SweepSource, options: RunOptions = RunOptions()
                   ) -> SweepResult:
    """An accuracy-driven sweep: run, merge, refit; while a scene's target standard error is not
    met and the budget allows, add realisations and run again (the finished blocks are reused).

    Each size L grows by its own rows: the ``R^(-1/2)`` law of its worst unmet target (times 1.2,
    between 1.25x and 4x; :func:`size_factors`), rows over several sizes (a fit of zeta) growing
    every size; a size whose rows meet their targets keeps its realisations.  The growth is cut
    to what the budget leaves (:func:`within_budget`: each size's cost per realisation from the
    planner's cost model, or exact for a budget in site-updates).
    The rounds, achieved errors and the outcome (``targets met`` or ``budget exhausted``) are
    stored in the dataset's ``accuracy`` attribute and shown by the report.
    """
    sweep = plan.sweep
    lock = _lock(Path(out_dir) / sweep.name)
    try:
        return _rounds(plan, out_dir, source, options)
    finally:
        lock.release()


def _rounds(plan: Plan, out_dir: Path, source: SweepSource, options: RunOptions) -> SweepResult:
    import xarray as xr

    def run_once(plan):
        res = run_plan(plan, out_dir, source, options, locked=True)
        with xr.open_dataset(res.dataset_path) as ds:
            return ds.load(), res

    ds, res = accuracy_rounds(plan, run_once, options.log)
    write_netcdf(ds, res.dataset_path)
    return res


def accuracy_rounds(plan: Plan, run_once, log=print):
    """The rounds of an accuracy-driven sweep (:func:`run_to_targets`) with any runner:
    ``run_once(plan) -> (dataset, handle)``; returns the last round's dataset, its ``accuracy``
    attribute set, and its handle."""
    from .analysis.scenes import achieved_errors_by_size, largest_errors

    sweep = plan.sweep
    targets = sweep.targets()
    budget = sweep.budget
    rounds = []
    status = "budget exhausted"
    for k in range(1, (budget.max_rounds if budget else 8) + 1):
        ds, handle = run_once(plan)
        by_size = achieved_errors_by_size(ds, targets)
        achieved = largest_errors(by_size)
        spent = {"cpu_seconds": float(ds.attrs.get("cpu_seconds_total", 0.0)),
                 "site_updates": float(ds.attrs.get("site_updates_total", 0.0))}
        R = sweep.realisations
        rounds.append({"round": k, "realisations": R, **spent, "achieved": achieved,
                       "achieved_by_size": {s: {q: {"fit" if L is None else str(L): e for L, e in v.items()}
                                                for q, v in keys.items()} for s, keys in by_size.items()}})
        ratios = [achieved[s][q] / t for s, tq in targets.items() for q, t in tq.items()]
        worst = max(ratios)
        log(f"accuracy round {k}: realisations {R}, " + ", ".join(
            f"{s}.{q} {achieved[s][q]:.3g} (target {t:g})" for s, tq in targets.items() for q, t in tq.items()))
        if worst <= 1.0:
            status = "targets met"
            break
        sizes = sorted(set(sweep.axes.L))
        factors = size_factors(by_size, targets, sizes)
        capped = False
        if budget is not None:
            key = "cpu_seconds" if budget.cpu_seconds is not None else "site_updates"
            limit = budget.cpu_seconds if budget.cpu_seconds is not None else budget.site_updates
            if spent[key] <= 0:
                break
            now = {L: sweep.realisations_for(L) for L in sizes}
            factors, capped = within_budget(factors, now, _cost_per_realisation(plan, key), spent[key], limit)
        if k == (budget.max_rounds if budget else 8):
            status = "round limit reached"
            break
        new_R = _grown_realisations(R, factors, capped)
        before, after = _per_size(R, sizes), _per_size(new_R, sizes)
        if after == before:
            break  # not one more block fits in the budget
        grown = [L for L in sizes if after[L] > before[L]]
        log(f"accuracy: next round adds realisations at L = {', '.join(map(str, grown))}")
        sweep = sweep.model_copy(update={"realisations": new_R})
        plan = plan_sweep(sweep)
    summary = {"status": status, "targets": targets, "budget": budget.model_dump() if budget else None,
               "rounds": rounds}
    log(f"accuracy: {status} after {len(rounds)} round(s)")
    ds.attrs["accuracy"] = json.dumps(summary)
    return ds, handle


def _per_size(R, sizes) -> dict[int, int]:
    return {L: R[L] if isinstance(R, dict) else R for L in sizes}


def _task_cpu(path: Path) -> float:
    import netCDF4

    try:
        with netCDF4.Dataset(path) as nc:
            return float(getattr(nc, "cpu_seconds", 0.0))
    except OSError:
        return 0.0
