"""The stages around the kernel, timed as a user meets them (``python -m pipeline bench stages``):
a sweep's first run, its no-op rerun, its report from scratch and unchanged, and the start-up
costs (imports, the Numba cache, a Dask LocalCluster).

Each command runs in a fresh interpreter (``subprocess``), as typed at a shell; the figures are
wall seconds and, as the machine is shared, ratios to the first run measured in the same call.
"""

from __future__ import annotations

import subprocess
import sys
import tempfile
import time
from pathlib import Path


def timed_command(args: list[str], cwd: Path) -> tuple[float, str]:
    t = time.perf_counter()
    r = subprocess.run([sys.executable, *args], cwd=cwd, capture_output=True, text=True, timeout=3600)
    seconds = time.perf_counter() - t
    if r.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} exited {r.returncode}: {r.stderr[-2000:]}")
    return seconds, r.stdout


_STARTUP = {
    "import pipeline.cli.sweep": "import pipeline.cli.sweep",
    "import the analysis and report": "import pipeline.reporting, pipeline.analysis.scenes",
    "load the compiled kernels (Numba cache)": (
        "import time; from pipeline.model import Observables, simulate; from pipeline.model.lattice import "
        "make_lattice; from pipeline.model.qdist import QDist; t = time.perf_counter(); "
        "simulate(make_lattice('chain', 8, 'absorbing'), QDist('uniform'), 1.0, Observables(depths=(1, 2)), range(1)); "
        "print(time.perf_counter() - t)"),
    "start and close a 2-worker Dask LocalCluster": (
        "import time, logging; from distributed import Client, LocalCluster; t = time.perf_counter(); "
        "c = LocalCluster(n_workers=2, threads_per_worker=1, dashboard_address='127.0.0.1:0', "
        "silence_logs=logging.CRITICAL); Client(c).close(); c.close(); print(time.perf_counter() - t)"),
}


def bench_stages(sweep: str = "smoke") -> dict:
    """Wall seconds of ``sweep``'s stages in fresh interpreters (see the module docstring)."""
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        run = ["-m", "pipeline", "sweep", sweep, "--out", str(tmp / "data"), "--report-dir",
               str(tmp / "report"), "--no-progress"]
        first, _ = timed_command(run, tmp)
        rows.append({"stage": f"sweep {sweep}: first run (tasks, dataset, report)", "seconds": first})
        again, out = timed_command(run, tmp)
        if "is current" not in out or "nothing redrawn" not in out:
            raise RuntimeError(f"the rerun of {sweep} was not a no-op:\n{out}")
        rows.append({"stage": f"sweep {sweep}: rerun, everything current", "seconds": again})
        from ..spec import load_sweep, sweep_path

        name = load_sweep(sweep_path(sweep))[0].name
        dataset = tmp / "data" / name / "dataset.nc"
        fresh, _ = timed_command(["-m", "pipeline", "report", str(dataset), "--out", str(tmp / "report2")], tmp)
        rows.append({"stage": "report from scratch (fresh process: imports, analysis, every figure)",
                     "seconds": fresh})
        same, _ = timed_command(["-m", "pipeline", "report", str(dataset), "--out", str(tmp / "report2")], tmp)
        rows.append({"stage": "report again, unchanged (fresh process)", "seconds": same})
        _, out = timed_command(["-c", (
            "import time, sys; from pipeline.dataset import load_dataset; from pipeline.reporting import make_report; "
            "from pipeline.analysis.scenes import analyse; ds = load_dataset(sys.argv[1]); "
            "t = time.perf_counter(); analyse(ds); a = time.perf_counter() - t; "
            "t = time.perf_counter(); make_report(ds, sys.argv[2]); print(a, time.perf_counter() - t)"),
            str(dataset), str(tmp / "report3")], tmp)
        analysis, report = map(float, out.split()[-2:])
        rows.append({"stage": "in one process: the scenes' analysis alone", "seconds": analysis})
        rows.append({"stage": "in one process: the whole report (analysis and figures)", "seconds": report})
    for stage, code in _STARTUP.items():
        seconds, out = timed_command(["-c", code], Path.cwd())
        inner = out.strip().splitlines()[-1] if out.strip() else ""
        rows.append({"stage": f"start-up: {stage}", "seconds": float(inner) if inner else seconds})
    for r in rows:
        r["ratio_to_first_run"] = r["seconds"] / first
    return {"sweep": sweep, "rows": rows}
