"""``python -m pipeline bench engine [--quick] [--json FILE]``: kernel throughput.

Throughput is site-updates per second, ``L^d x realisations x layers`` over wall time, for every
lattice, float64 and float32, one and two worker processes, beside the plain vectorised NumPy
implementation (:mod:`pipeline.model.numpy_reference`) timed in the same run on the same problem.
The machine is shared and noisy, so the headline is the *ratio* to that baseline, and each
figure is the median of several repeats.
"""

from __future__ import annotations

import json
import os
import sys
import statistics
import time
from concurrent.futures import ProcessPoolExecutor
from dataclasses import asdict, dataclass
from pathlib import Path

import numpy as np

CASES = [  # (lattice, boundary, L for the full run, L for --quick)
    ("chain", "periodic", 400, 64),
    ("chain3", "periodic", 400, 64),
    ("box", "periodic", 32, 8),
    ("disk", "absorbing", 18, 5),
    ("hcp", "periodic", 28, 6),
    ("box3", "periodic", 12, 4),
    ("box4", "periodic", 6, 3),
]


@dataclass
class EngineRow:
    lattice: str
    d: int
    N: int
    boundary: str
    L: int
    dtype: str
    workers: int
    site_updates_per_s: float
    site_updates_per_s_per_core: float
    ns_per_update: float
    numpy_site_updates_per_s: float
    ratio_to_numpy_per_core: float
    shares_per_s_per_core: float = 0.0  # N shares per site-update: lattices of different N compared


def _time_kernel(args) -> tuple[float, int]:
    """Run one simulate() in this process; return (wall seconds, site-updates)."""
    from ..model import Observables, QDist, make_lattice, simulate

    name, boundary, L, depth, R, dtype, seed = args
    lat = make_lattice(name, L, boundary)
    obs = Observables(depths=(depth,))
    simulate(lat, QDist("uniform"), 1.0, Observables(depths=(2,)), range(32), dtype=dtype)  # compile
    t0 = time.perf_counter()
    st = simulate(lat, QDist("uniform"), 1.0, obs, range(R), seed=seed, dtype=dtype)
    return time.perf_counter() - t0, st.site_updates


def _time_numpy(name, boundary, L, depth, R, dtype) -> float:
    from ..model import QDist, make_lattice
    from ..model.numpy_reference import mean_weight

    lat = make_lattice(name, L, boundary)
    rng = np.random.default_rng(0)
    t0 = time.perf_counter()
    mean_weight(lat, QDist("uniform"), 1.0, depth, R, rng, dtype=dtype)
    dt = time.perf_counter() - t0
    return lat.sites_per_layer * depth * R / dt


def bench_engine(*, quick: bool = False, repeats: int | None = None, log=print) -> list[EngineRow]:
    """Measure every lattice x dtype x {1, 2} workers; returns one row each."""
    from ..model import LATTICE_SHAPE, make_lattice

    repeats = repeats or (1 if quick else 3)
    target_updates = 2e6 if quick else 1.5e8
    rows: list[EngineRow] = []
    with ProcessPoolExecutor(max_workers=2) as pool:
        for name, boundary, L_full, L_quick in CASES:
            L = L_quick if quick else L_full
            lat = make_lattice(name, L, boundary)
            R = 32 if quick else 64
            depth = max(4, int(target_updates / (lat.sites_per_layer * R)))
            d, N = LATTICE_SHAPE[name]
            # --quick (the suite's run) times the hypercubes in float64 only: each float32 kernel of
            # theirs is a first compile of ~6 s for a timing of milliseconds
            for dtype in ("float64",) if quick and N > 4 else ("float64", "float32"):
                # NumPy gets many realisations per call: whole-array operations want long rows
                R_np = 256 if quick else 1024
                depth_np = max(2, int(target_updates / 8 / (lat.sites_per_layer * R_np)))
                np_rate = statistics.median(
                    _time_numpy(name, boundary, L, depth_np, R_np, dtype) for _ in range(repeats))
                for workers in (1, 2):
                    rates = []
                    for rep in range(repeats):
                        jobs = [(name, boundary, L, depth, R, dtype, rep * 2 + k) for k in range(workers)]
                        results = list(pool.map(_time_kernel, jobs))
                        updates = sum(u for _, u in results)
                        # wall of the slowest worker: the two run concurrently
                        rates.append(updates / max(t for t, _ in results))
                    rate = statistics.median(rates)
                    row = EngineRow(name, d, N, boundary, L, dtype, workers, rate, rate / workers,
                                    1e9 / (rate / workers), np_rate, rate / workers / np_rate, rate / workers * N)
                    rows.append(row)
                    log(f"{name:7s} d={d} N={N} {boundary:9s} L={L:<4d} {dtype:7s} workers={workers}  "
                        f"{rate:9.3g} upd/s ({row.ns_per_update:5.2f} ns/update/core)  "
                        f"numpy {np_rate:9.3g}  ratio {row.ratio_to_numpy_per_core:5.1f}x  "
                        f"{row.shares_per_s_per_core:9.3g} shares/s/core")
    return rows


Q_CASES = ("uniform", "weak(0.3)", "two_valued(0.8)", "fixed", "singular", "dirichlet(0.01)",
           "dirichlet(0.5)", "dirichlet(3)", "dirichlet(100)")


def bench_q_dists(*, quick: bool = False, repeats: int | None = None, log=print) -> list[dict]:
    """Kernel rate of each q-distribution of :data:`Q_CASES` on the chain, chain3 and box (one worker,
    float64, absorbing walls), as a ratio to uniform q measured in the same run, alternating."""
    from ..model import Observables, make_lattice, parse_q_dist, simulate
    from .. import rates

    repeats = repeats or (1 if quick else 3)
    rows = []
    for name, L in (("chain", 64 if quick else 1024), ("chain3", 64 if quick else 512), ("box", 8 if quick else 32)):
        lat = make_lattice(name, L, "absorbing")
        best: dict[str, float] = {}
        for rep in range(repeats):
            for label in Q_CASES:
                q = parse_q_dist(label)
                # fewer updates for the slow samplers, so that every case runs for similar seconds
                target = (2e6 if quick else 1e8) * rates.kernel_rate(name, q.name) / rates.kernel_rate(name, "uniform")
                depth = max(4, int(target / (lat.sites_per_layer * 64)))
                simulate(lat, q, 1.0, Observables(depths=(2,)), range(32))  # compile
                t0 = time.perf_counter()
                st = simulate(lat, q, 1.0, Observables(depths=(depth,)), range(64), seed=rep)
                best[label] = max(best.get(label, 0.0), st.site_updates / (time.perf_counter() - t0))
        for label in Q_CASES:
            rows.append({"lattice": name, "L": L, "q_dist": label, "site_updates_per_s": best[label],
                         "ratio_to_uniform": best[label] / best["uniform"]})
            log(f"{name:6s} L={L:<5d} {label:16s} {best[label]:9.3g} upd/s  {best[label] / best['uniform']:6.3f} x uniform")
    return rows


def bench_scaling(*, quick: bool = False, log=print) -> dict:
    """Run time against work: chain (float64, one process) at several ``L`` (fixed layers x
    realisations) and several depths (fixed ``L``); the log-log slope of seconds against
    site-updates should be 1 (run time linear in ``L^d x depth x realisations``)."""
    from ..model import Observables, QDist, make_lattice, simulate

    # long enough runs (0.1-1 s) that the fixed cost of a call (~1 ms: the block set-up and
    # the first dispatch) does not bend the line
    Ls = (50, 100, 200) if quick else (100, 200, 400, 800)
    depths = (500, 1000, 2000) if quick else (20_000, 40_000, 80_000, 160_000)
    q = QDist("uniform")
    simulate(make_lattice("chain", 8, "absorbing"), q, 1.0, Observables(depths=(2,)), range(32))
    rows = []
    for kind, values in (("L", Ls), ("depth", depths)):
        for v in values:
            L = v if kind == "L" else Ls[1]
            depth = v if kind == "depth" else (2000 if quick else 60_000)
            lat = make_lattice("chain", L, "absorbing")
            times = []
            for _ in range(3):  # the fastest of three: the machine is shared and noisy
                t0 = time.perf_counter()
                st = simulate(lat, q, 1.0, Observables(depths=(depth,)), range(32))
                times.append(time.perf_counter() - t0)
            dt = min(times)
            rows.append({"vary": kind, "L": L, "depth": depth, "realisations": 32, "seconds": dt,
                         "site_updates": st.site_updates})
    out = {"rows": rows}
    for kind in ("L", "depth"):
        r = [x for x in rows if x["vary"] == kind]
        slope = float(np.polyfit(np.log([x["site_updates"] for x in r]), np.log([x["seconds"] for x in r]), 1)[0])
        out[f"slope_vs_{kind}"] = slope
        log(f"run time ~ (site-updates)^{slope:.3f} varying {kind} (1 = linear)")
    return out


def main(argv_target: str, quick: bool, json_path: str | None, out_dir: str = "reports/bench") -> int:
    from ..errors import ExitStatus
    from ..inputs import InputError, writable_dir, writable_file

    try:
        known = ("engine", "accuracy", "stages", "rates", "estimate", "exact", "paper", "all")
        if argv_target not in known:
            raise InputError(f"bench: unknown target {argv_target!r} (known: {', '.join(known)})")
        if json_path:
            writable_file(json_path, "--json")
        writable_dir(out_dir, "--out")
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return ExitStatus.INVALID
    os.environ.setdefault("OMP_NUM_THREADS", "1")
    result: dict = {}
    if argv_target in ("engine", "all"):
        result["engine"] = [asdict(r) for r in bench_engine(quick=quick)]
        result["scaling"] = bench_scaling(quick=quick)
        result["q_dists"] = bench_q_dists(quick=quick)
    if argv_target in ("accuracy", "all"):
        from .accuracy import bench_accuracy, paper_protocol

        result["accuracy"] = bench_accuracy(quick=quick)
        rate = next((r["site_updates_per_s_per_core"] for r in result.get("engine", [])
                     if r["lattice"] == "chain" and r["dtype"] == "float64" and r["workers"] == 1), None)
        if rate is None:
            from ..execute import measure_throughput
            from ..plan import plan_sweep
            from ..spec import load_sweep, shipped_sweeps

            rate = measure_throughput(plan_sweep(load_sweep(shipped_sweeps()["smoke"])[0]))
        result["paper_protocol"] = paper_protocol(rate)
    if argv_target == "rates":
        from .estimate import bench_rates

        result["rates"] = bench_rates(quick=quick, path=json_path)
        return ExitStatus.OK
    if argv_target in ("estimate", "all"):
        from .estimate import bench_estimate

        result["estimate"] = bench_estimate(quick=quick)
    if argv_target in ("exact", "all"):
        from .exact import bench_exact

        result["exact"] = bench_exact(quick=quick)
    if argv_target in ("paper", "all"):
        from .paper import bench_paper

        result["paper"] = bench_paper(quick=quick)
    if argv_target in ("stages", "all"):
        from .stages import bench_stages

        result["stages"] = [bench_stages("smoke")] + ([] if quick else [bench_stages("fig")])
    from ..reporting.bench_page import write_bench_page
    from ..store import atomic_path

    import platform

    from .. import provenance

    result["provenance"] = {**provenance.attrs(f"q-model benchmark {argv_target}",
                                               f"python -m pipeline bench {argv_target}" + (" --quick" if quick else "")),
                            "cpu": platform.processor() or platform.machine(), "cores": os.cpu_count()}
    try:
        if json_path:
            with atomic_path(Path(json_path)) as tmp:
                tmp.write_text(json.dumps(result, indent=1))
        index = write_bench_page(result, Path(out_dir))
    except OSError as e:
        print(f"error: cannot write the benchmark's output: {e}", file=sys.stderr)
        return ExitStatus.IO
    print(f"report: {index}")
    return ExitStatus.OK
