"""``python -m pipeline sweep``: validate, plan, run, report; exit statuses from
:mod:`pipeline.errors`."""

from __future__ import annotations

import math
import os
import sys
from pathlib import Path

from .. import rates
from ..errors import ExitStatus, InputError, OutputWriteError, SchedulerLost, SweepBusy, exit_status, printable
from ..execute import measure_throughput
from ..plan import Plan, plan_sweep
from ..run import CONNECT_TIMEOUT, LOST_TIMEOUT, RunOptions, connect
from ..spec import resolve_source

def _machine() -> str:
    m = rates.rates()["machine"]
    return f"{m.get('cpu') or m.get('processor') or 'a machine'}, {m.get('cpu_count')} cores"


def describe_plan(plan: Plan, rate: tuple[float, float] | None = None) -> str:
    """The plan as a table (``--dry-run``); ``rate``: ``execute.measure_throughput(plan, modelled=True)``."""
    tasks = plan.tasks
    lines = [f"sweep {plan.sweep.name}: {len(plan.points)} points to simulate, "
             f"{len(tasks)} tasks, {plan.site_updates:.3g} site-updates"]
    hdr = f"  {'lattice':7s} {'L':>5s} {'boundary':9s} {'q_dist':14s} {'w0':>5s} {'R':>5s} " \
          f"{'depth':>9s} {'window':>19s} {'tasks':>5s} {'site-updates':>12s} {'CPU-s':>7s} {'exact s':>7s}  scenes"
    lines.append(hdr)
    exact_seconds = {}
    for t in plan.exact_tasks:
        exact_seconds[t.point] = exact_seconds.get(t.point, 0.0) + t.seconds
    for pp in plan.points:
        p = pp.point
        w = f"[{pp.sampled_window[0]}, {pp.sampled_window[1]})" if pp.sampled_window else "-"
        if pp.mc_scenes and pp.initial == "stationary_mean":
            w = "*" + w
        mine = [t for t in tasks if t.point == p]
        lines.append(f"  {p.lattice:7s} {p.L:5d} {p.boundary_label:9s} {p.q_dist.label:14s} "
                     f"{p.w0:5g} {pp.realisations:5d} {pp.observables.depth_max:9d} {w:>19s} "
                     f"{len(mine):5d} {pp.site_updates:12.3g} {sum(t.seconds for t in mine):7.2f} "
                     f"{exact_seconds.get(p, 0.0):7.2f}  "
                     + ",".join(f"{s}{'(exact)' if s in pp.exact_scenes else ''}" for s in pp.scenes))
    if any(pp.mc_scenes and pp.initial == "stationary_mean" for pp in plan.points):
        lines.append("  * Monte Carlo from the exact stationary mean profile (initial: stationary_mean): no transient "
                     "of the mean; its window starts where the second moments are stationary (the protocol's "
                     "window, which the fits read, is unchanged)")
    for p, why in plan.skipped:
        lines.append(f"  skip {p.lattice} L={p.L} {p.boundary_label} {p.q_dist.label}: {why}")
    decided = [pp for pp in plan.points if pp.method_costs]
    if decided:
        lines.append("method: auto, decided by marginal CPU-seconds (exact: beyond what the point's other exact "
                     "scenes compute; Monte Carlo: the scene's run at the sweep's realisations, with the exact "
                     "references it is compared with):")
        for pp in decided:
            p = pp.point
            lines.append(f"  {p.lattice} L={p.L} {p.boundary_label} {p.q_dist.label}: " + "; ".join(
                f"{s} {'exact' if s in pp.exact_scenes else 'Monte Carlo'} (exact {ex:.3g} s, Monte Carlo {mc:.3g} s)"
                for s, ex, mc in pp.method_costs))
    q_seconds = sum(t.seconds for t in tasks if not t.point.continuum)
    c_seconds = sum(t.seconds for t in tasks if t.point.continuum)
    e_seconds = sum(exact_seconds.values())
    lines.append(f"estimated run time: {q_seconds + c_seconds + e_seconds:.1f} CPU-seconds: Monte Carlo "
                 f"{q_seconds:.1f} s (the cost model of pipeline.rates, calibrated on {_machine()} "
                 f"{rates.rates()['measured']}: {rates.origin()}), continuum points {c_seconds:.1f} s (plan.CONTINUUM_SECONDS), "
                 f"exact moments {e_seconds:.1f} s (the exact method's cost model)")
    if rate is not None and all(math.isfinite(r) for r in rate):
        live, model = rate
        lines.append(f"check: a short run of the largest point's kernel now goes at {live:.3g} site-updates/s, "
                     f"{live / model:.2f} x the cost model's {model:.3g}"
                     + ("" if 0.7 < live / model < 1.4 else
                        " (far from it: `python -m pipeline bench rates` recalibrates)"))
    return "\n".join(lines)


def sweep_command(path: str, *, out: str = "data", workers: int | None = None,
                  scheduler: str | None = None, dry_run: bool = False, report: bool = True,
                  report_dir: str | None = None, progress: bool = True, memory_limit: str | None = None,
                  lost_timeout: float = LOST_TIMEOUT, replace: bool = False) -> int:
    """``python -m pipeline sweep``; returns the exit status (:mod:`pipeline.errors`).
    Raises :class:`SweepInterrupted` on SIGINT/SIGTERM (the command line turns it into 130/143)."""
    from ..api import run_sweep_to_folder

    try:
        source = resolve_source(path)  # read, validated and planned once: the run is handed both
        sweep = source.sweep
        rates.rates()  # a calibration the planner cannot use is refused here, before anything runs
        plan = plan_sweep(sweep)
        _check_options(sweep, out=out, workers=workers, scheduler=scheduler, dry_run=dry_run, report=report,
                       report_dir=report_dir, memory_limit=memory_limit, lost_timeout=lost_timeout,
                       replace=replace)
    except (InputError, SchedulerLost) as e:
        return _refused(e, "; nothing was run or written" if isinstance(e, SchedulerLost) else "")
    if dry_run:
        print(describe_plan(plan, measure_throughput(plan, modelled=True)))
        return ExitStatus.OK
    warming = _ReportPreload() if report else None
    try:
        options = RunOptions(scheduler=scheduler or "local", progress=progress, workers=workers,
                             memory_limit=memory_limit, replace=replace, lost_timeout=lost_timeout, log=print,
                             command=f"python -m pipeline sweep {path}",
                             on_submitted=warming.start if warming else None)
        res = run_sweep_to_folder(source, out, options=options, plan=plan)
    except (InputError, SweepBusy, SchedulerLost, OSError) as e:
        # InputError: e.g. the folder holds another version's dataset
        if isinstance(e, SchedulerLost):
            return _refused(e, f"; the finished task files under {Path(out) / sweep.name} are kept, and a "
                               f"rerun (with a reachable scheduler) resumes from them")
        if isinstance(e, OSError) and not isinstance(e, OutputWriteError):
            return _refused(OSError(f"cannot write the sweep's output under {out}: {e}"))
        return _refused(e)
    if res.up_to_date:
        print(f"{res.dataset_path} is current: all {res.reused} tasks done, nothing rewritten "
              f"({res.wall_seconds:.1f} s)")
    else:
        print(f"wrote {res.dataset_path}  ({res.ran} tasks run, {res.reused} reused, "
              f"{res.site_updates:.3g} site-updates, {res.cpu_seconds:.1f} CPU-s, {res.wall_seconds:.1f} s wall)")
    status = ExitStatus.OK
    if res.failures:
        _print_failures(res.failures)
        status = ExitStatus.TASKS_FAILED
    if report:
        from ..reporting import is_current, is_current_file, make_report

        rdir = Path(report_dir) if report_dir else Path("reports") / sweep.name
        current = is_current_file(res.dataset_path, rdir)  # the same bytes: nothing to open
        if warming is not None:
            warming.wait()  # done long ago, where it started
        try:
            if current:
                index = rdir / "index.html"
            else:
                from ..store import read_dataset

                ds = read_dataset(res.dataset_path)
                current = is_current(ds, rdir)
                index = make_report(ds, rdir, jobs=min(4, os.cpu_count() or 1), dataset_file=res.dataset_path,
                                    replace=replace)
        except OSError as e:
            return _refused(OSError(f"cannot write the report under {rdir}: {e}"))
        print(f"report: {index}" + (" (current: nothing redrawn)" if current else ""))
    return status


def _check_options(sweep, *, out, workers, scheduler, dry_run, report, report_dir, memory_limit, lost_timeout,
                   replace) -> None:
    """Every option checked before anything runs (:class:`InputError` naming the option): the
    folders writable, a report folder not another dataset's, a ``--scheduler`` reachable."""
    from ..inputs import memory_size, positive_float, positive_int, writable_dir

    if workers is not None:
        positive_int(workers, "--workers", maximum=1024)
    if memory_limit is not None:
        memory_size(memory_limit, "--worker-memory")
    positive_float(lost_timeout, "--lost-timeout")
    writable_dir(out, "--out")
    if report and not dry_run:
        from ..reporting import check_report_dir, report_source

        writable_dir(report_dir or Path("reports") / sweep.name, "--report-dir")
        # before anything runs: the report folder may hold the report of another dataset
        # (this sweep's, run with another --out) that this run must not overwrite
        check_report_dir(report_dir or Path("reports") / sweep.name,
                         report_source(dataset_file=Path(out) / sweep.name / "dataset.nc"), replace)
    if scheduler not in (None, "sync", "local") and not dry_run:  # before anything is written
        connect(scheduler, min(CONNECT_TIMEOUT, lost_timeout)).close()


def _print_failures(failures) -> None:
    print(f"error: {len(failures)} task(s) failed after retries (nothing of them is in the dataset):",
          file=sys.stderr)
    for f in failures:
        p = f.task.point
        what = (f"realisations [{f.task.start}, {f.task.stop})" if hasattr(f.task, "start")
                else "exact moments")
        print(f"  {p.lattice} L={p.L} {p.boundary_label} {p.q_dist.label} w0={p.w0} "
              f"{what}: {f.error}" + (f"\n{f.traceback}" if f.traceback else ""), file=sys.stderr)


class _ReportPreload:
    """:func:`~pipeline.reporting.preload` in a daemon thread, started (once) when the sweep's tasks
    are out: this process then only waits for them, so the report's imports and matplotlib's start
    cost nothing and the report starts warm.  A failure there is left to the report to raise."""

    def __init__(self):
        import threading

        self.thread = threading.Thread(target=self._preload, name="preload-report", daemon=True)

    @staticmethod
    def _preload() -> None:
        from ..reporting import preload

        try:
            preload()
        except Exception:  # noqa: BLE001 - the report imports the same and says what failed
            pass

    def start(self) -> None:
        if self.thread.ident is None:
            self.thread.start()

    def wait(self) -> None:
        if self.thread.ident is not None:
            self.thread.join()


def _refused(e: Exception, hint: str = "") -> int:
    """One line on stderr, and the exit status :func:`pipeline.errors.exit_status` gives ``e``."""
    print(f"error: {printable(e)}{hint}", file=sys.stderr)
    return int(exit_status(e))
