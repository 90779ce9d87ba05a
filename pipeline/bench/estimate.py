"""``python -m pipeline bench estimate``: the planner's CPU-second estimates against what the tasks
measured, per method (Monte Carlo, exact) x lattice x q-distribution x precision, on sweeps that run in a minute
(``q_distributions``, ``d2_disk``; ``--quick``: ``smoke``).  Each sweep runs in this process
(``scheduler="sync"``) into a temporary folder; the sweep compiles its kernels before its first task
(``execute.warm_kernels``), so the measured seconds are what a worker spends with a warm Numba cache,
as the model assumes."""

from __future__ import annotations

import collections
import tempfile
from pathlib import Path

SWEEPS = ("q_distributions", "d2_disk")


def bench_estimate(*, quick: bool = False, log=print) -> list[dict]:
    from ..api import run_sweep
    from ..plan import plan_sweep
    from ..spec import load_sweep, shipped_sweeps
    from ..store import read_attrs

    rows = []
    for name in (("smoke",) if quick else SWEEPS):
        sweep, _ = load_sweep(shipped_sweeps()[name])
        plan = plan_sweep(sweep)
        with tempfile.TemporaryDirectory() as tmp:
            run_sweep(name, out=tmp, scheduler="sync")
            est, meas = collections.defaultdict(float), collections.defaultdict(float)
            # Monte Carlo tasks, and the exact method's (its march, means, stationary solves)
            for method, tasks in (("monte_carlo", plan.tasks), ("exact", plan.exact_tasks)):
                for t in tasks:
                    key = (method, t.point.lattice, t.point.q_dist.label,
                           t.precision if method == "monte_carlo" else "float64")
                    est[key] += t.seconds
                    (path,) = Path(tmp).rglob(t.filename)
                    meas[key] += float(read_attrs(path)["cpu_seconds"])
        for (method, lattice, q, precision), e in sorted(est.items()):
            m = meas[(method, lattice, q, precision)]
            rows.append({"sweep": name, "method": method, "lattice": lattice, "q_dist": q, "precision": precision,
                         "estimated_cpu_seconds": e, "measured_cpu_seconds": m, "ratio": e / m})
            log(f"{name:16s} {method:11s} {lattice:6s} {q:16s} {precision}: estimated {e:7.2f} s, "
                f"measured {m:7.2f} s, ratio {e / m:5.2f}")
    worst = max(abs(r["ratio"] - 1) for r in rows)
    log(f"largest deviation of an estimate: {worst:.0%}")
    return rows


def bench_rates(*, quick: bool = False, path: str | None = None, log=print) -> dict:
    """Calibrate the cost model on this machine (:func:`pipeline.rates.calibrate`) and write it."""
    from .. import rates

    cal = rates.calibrate(quick=quick, log=log)
    if path:
        rates.write(cal, path)
        log(f"calibration written to {path}; the planner reads it when QMODEL_RATES={path}")
    elif quick:
        log("a quick calibration is not kept (name a file with --json to keep it)")
    else:
        mine = rates.write(cal, rates.machine_file())
        log(f"calibration written to {mine}: the planner uses it on this machine from now on "
            f"(QMODEL_RATES=FILE still wins; delete the file to go back to the shipped one)")
    return cal
