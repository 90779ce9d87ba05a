"""Plan -> tasks (:mod:`pipeline.execute`, on Dask: :func:`pipeline.cluster.run_on_dask`) -> task
files -> merged dataset (the accuracy-driven rounds around it: :mod:`pipeline.accuracy`).  Resumable: a task whose file exists
and whose stored hash matches is not run again; an interrupted sweep, rerun, runs only what is
missing; a file that fails to read is reported and recomputed, never merged.
"""

from __future__ import annotations

import json
import signal
import threading
import time
import traceback
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from .cluster import CONNECT_TIMEOUT, LOST_TIMEOUT, connect, run_on_dask
from .errors import InputError, OutputWriteError, SweepBusy, SweepInterrupted, TaskFileInvalid, Terminated
from .execute import compute_exact, compute_task, execute_exact, execute_task, warm_kernels
from .model.records import Statistics
from .plan import Plan, Task
from .spec import SweepSource
from .store import MANIFEST, exact_arrays, read_attrs, read_exact, read_task, write_manifest, write_netcdf

__all__ = ["CONNECT_TIMEOUT", "LOST_TIMEOUT", "connect", "run_in_memory", "run_plan", "RunOptions",
           "SweepResult", "Failure"]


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


def run_in_memory(plan: Plan, *, attrs: dict | None = None, client=None, progress: bool = False):
    """Run ``plan`` with no files: the merged dataset (for notebooks, tests and small sweeps).
    ``client``: a ``distributed.Client`` to compute the tasks on, else this process, one after
    the other.  Same tasks, streams and merge as :func:`run_plan`, so the same numbers.
    ``progress``: a ``tqdm.auto`` bar of the tasks (a widget in notebooks), wherever they run."""
    from tqdm.auto import tqdm

    from .dataset import build_dataset

    jobs = [(compute_task, t) for t in plan.tasks] + [(compute_exact, e) for e in plan.exact_tasks]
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
    merged, exact_results, _ = merge_points(plan, lambda t: results[t.hash],
                                            lambda et: exact_arrays(results[et.hash]))
    base = sweep_attrs(plan, merged, float(sum(c for _, c in done)))
    return build_dataset(plan, merged, base | (attrs or {}), exact=exact_results)


def merge_points(plan: Plan, task_stats, exact_moments, *, failed=frozenset()):
    """``(merged, exact, incomplete)``: each point's statistics merged over its tasks
    (``task_stats(task)``), its exact moments over its exact tasks (``exact_moments(task)``), by the
    point's index in ``plan.points``; a point with a task in ``failed`` (hashes) is left out and named
    in ``incomplete``, never merged from its other blocks."""
    merged: dict[int, Statistics] = {}
    exact: dict[int, dict] = {}
    incomplete = []
    tasks_of: dict = {}  # point -> its tasks, in the plan's order
    for t in plan.tasks:
        tasks_of.setdefault(t.point, []).append(t)
    exact_of: dict = {}
    for et in plan.exact_tasks:
        exact_of.setdefault(et.point, []).append(et)
    for i, pp in enumerate(plan.points):
        if pp.exact_needs or pp.reference_needs:
            ets = exact_of.get(pp.point, [])
            if any(et.hash in failed for et in ets):
                incomplete.append(f"exact moments of {pp.point.lattice} L={pp.point.L}")
            else:
                exact[i] = {}
                for et in ets:  # a point's tasks share their depths; their variables are merged
                    exact[i] |= exact_moments(et)
        if not pp.mc_scenes:
            continue
        st = None
        ok = True
        for t in tasks_of.get(pp.point, []):
            if t.hash in failed:
                ok = False
                continue
            s = task_stats(t)
            st = s if st is None else st.merge(s)
        if st is not None and ok:
            merged[i] = st
        else:
            incomplete.append(f"{pp.point.lattice} L={pp.point.L} {pp.point.boundary_label} "
                              f"{pp.point.q_dist.label} w0={pp.point.w0}")
    return merged, exact, incomplete


def sweep_attrs(plan: Plan, merged: dict[int, Statistics], cpu_seconds: float, *, incomplete=()) -> dict:
    """The attributes of every sweep dataset that the plan and its merged points give."""
    sweep = plan.sweep
    return {"sweep_name": sweep.name, "seed": int(sweep.seed), "precision": sweep.precision,
            "sweep_scenes": ",".join(sweep.scenes), "complete": "true" if not incomplete else "false",
            "site_updates_total": float(sum(s.site_updates for s in merged.values())),
            "cpu_seconds_total": float(cpu_seconds)}


def sweep_lock(out: Path):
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
    lock = None if locked else sweep_lock(out)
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
        todo, exact_todo = _tasks_to_run(plan, task_dir, exact_dir, result, log)
        _log_plan(plan, result, todo, exact_todo, log)
        if todo or exact_todo:
            # the kernels load (or compile) here while the cluster starts; tasks go out once they have
            _compute(todo, exact_todo, task_dir, exact_dir, result, files, options,
                     warm=(lambda: _KernelWarmer(plan).wait) if todo else None)
        # merge, point by point, reading every task file of the plan
        failed_hashes = {f.task.hash for f in result.failures}
        merged, exact_results, incomplete = merge_points(
            plan, lambda t: read_task(task_dir / t.filename, t.hash),
            lambda et: read_exact(exact_dir / et.filename, et.hash), failed=failed_hashes)
        cpu_total = sum(_task_cpu(task_dir / t.filename) for t in tasks if t.hash not in failed_hashes)
        attrs = provenance.attrs(f"q-model sweep {sweep.name}", options.command)
        attrs.update(sweep_attrs(plan, merged, cpu_total, incomplete=incomplete))
        attrs.update({"sweep_yaml": sweep_text, "sweep_hash": this_hash, "inputs_hash": inputs,
                      "incomplete_points": "; ".join(incomplete)})
        attrs["history"] = _history(previous, this_hash, attrs["history"])
        ds = build_dataset(plan, merged, attrs, exact=exact_results)
        path = out / "dataset.nc"
        write_netcdf(ds, path)
        result.dataset_path = path
        result.wall_seconds = time.perf_counter() - t_start
        return result
    finally:
        if lock is not None:
            lock.release()


def _tasks_to_run(plan: Plan, task_dir: Path, exact_dir: Path, result: SweepResult, log) -> tuple[list, list]:
    """``(tasks, exact tasks)`` of the plan whose files are missing or unreadable (counting the
    reused ones in ``result``); an invalid task file is named, removed and recomputed."""
    todo = []
    for t in plan.tasks:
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
    exact_todo = []
    for et in plan.exact_tasks:
        path = exact_dir / et.filename
        if not path.is_file():  # to compute (reading would import xarray, ~0.2 s, for nothing)
            exact_todo.append(et)
            continue
        try:
            read_exact(path, et.hash)
        except (TaskFileInvalid, OSError):
            exact_todo.append(et)
    return todo, exact_todo


def _log_plan(plan: Plan, result: SweepResult, todo: list, exact_todo: list, log) -> None:
    """What the sweep will run, reuse and skip, in words."""
    exact_tasks = plan.exact_tasks
    if exact_tasks:
        served = sorted({s for pp in plan.points for s in pp.exact_scenes})
        log(f"exact moments for {len({t.point for t in exact_tasks})} point(s) ({len(exact_tasks)} task(s), "
            f"{len(exact_todo)} to compute): "
            + (f"scenes {', '.join(served)}; " if served else "")
            + "references for the Monte Carlo scenes' predictions")
    log(f"sweep {plan.sweep.name}: {len(plan.points)} points, {len(plan.tasks)} tasks "
        f"({result.reused} already done, {len(todo)} to run), "
        f"{sum(t.site_updates for t in todo):.3g} site-updates to go")
    for point, why in plan.skipped:
        log(f"  skipped {point.lattice} L={point.L} {point.boundary_label} {point.q_dist.label}: {why}")


def _history(previous: dict | None, this_hash: str, entry: str) -> str:
    """The dataset's ``history`` (CF): this run's ``entry`` appended to the previous dataset's, and,
    where it replaces another version of the sweep (``--replace``), a line that says so."""
    from . import provenance

    if previous is not None and previous["sweep_hash"] == this_hash and previous["history"]:
        return previous["history"] + "\n" + entry
    if previous is not None:
        return (previous["history"] + "\n" if previous["history"] else "") + (
            f"{provenance.now_iso()}: replaced: the dataset of sweep hash {previous['sweep_hash']} (another "
            f"version of the sweep file; its task files stay in tasks/, outside this version's "
            f"{MANIFEST})\n" + entry)
    return entry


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
    attrs = read_attrs(path)
    if attrs is None:
        return None  # none, or unreadable: it is rebuilt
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
    # longest first, so that the last tasks to finish are short ones
    return [(key, job) for _, key, job in sorted(jobs, key=lambda j: -j[0])]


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
    t0 = time.perf_counter()
    stopped_by = run_on_dask(
        submission_order(todo, exact_todo, task_dir, exact_dir), workers=options.workers,
        scheduler=options.scheduler, memory_limit=options.memory_limit, lost_timeout=options.lost_timeout,
        progress=options.progress, log=options.log, on_submitted=options.on_submitted, warm=warm,
        on_result=lambda info: result.record(info), on_failure=lambda task, msg, tb: result.failures.append(Failure(task, msg, tb)),
        postfix=lambda: f"{result.site_updates / max(time.perf_counter() - t0, 1e-9):.3g} site-updates/s",
        scratch=(task_dir, exact_dir))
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


def _task_cpu(path: Path) -> float:
    return float((read_attrs(path) or {}).get("cpu_seconds", 0.0))
