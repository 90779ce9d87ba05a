"""Command line: ``python -m pipeline {sweep,report,exact,bench,demo} ...``.

Exit statuses are the same for every command (:mod:`pipeline.errors`): 0 success, 1 some
tasks failed, 2 invalid input, 3 output folder busy, 4 cannot write, 5 scheduler lost,
130 SIGINT, 143 SIGTERM.
"""

from __future__ import annotations

import argparse
import sys


def _parser() -> argparse.ArgumentParser:
    from ..version import __version__

    ap = argparse.ArgumentParser(prog="python -m pipeline", description=__doc__)
    version = f"qmodel-pipeline {__version__}"
    ap.add_argument("--version", action="version", version=version)
    sub = ap.add_subparsers(dest="command", required=True)

    s = sub.add_parser("sweep", help="run a sweep file: tasks on Dask -> data/<name>/dataset.nc -> report")
    s.add_argument("spec", help="sweep YAML file, e.g. sweeps/fig.yaml")
    s.add_argument("--out", default="data", help="output folder (default: data/)")
    s.add_argument("--workers", type=int, default=None, help="local worker processes (default: one per core)")
    s.add_argument("--scheduler", default=None, metavar="ADDRESS",
                   help="an existing Dask scheduler's address; 'sync': this process, no Dask; "
                        "'local' (default): a LocalCluster of --workers processes")
    s.add_argument("--dry-run", action="store_true", help="print the plan and its estimated cost; run nothing")
    s.add_argument("--no-report", action="store_true", help="do not build the report afterwards")
    s.add_argument("--report-dir", default=None, help="report folder (default: reports/<name>/)")
    s.add_argument("--no-progress", action="store_true", help="no progress bar")
    s.add_argument("--replace", action="store_true",
                   help="overwrite a dataset of the same name made from another version of the sweep file, "
                        "and a report folder that holds the report of another dataset")
    s.add_argument("--worker-memory", default=None, metavar="SIZE",
                   help="memory limit of each local worker, e.g. 4GiB (default: the machine's memory / workers)")
    s.add_argument("--lost-timeout", type=float, default=60.0, metavar="SECONDS",
                   help="give up after this long with no worker (default 60)")

    r = sub.add_parser("report", help="build the HTML/PNG report of a dataset (or of a sweep file's dataset)")
    r.add_argument("source", help="dataset.nc, or the sweep YAML whose dataset is under --data")
    r.add_argument("--out", "--report-dir", dest="out", default=None,
                   help="report folder (default: reports/<sweep name>/); --report-dir as in sweep")
    r.add_argument("--data", default="data", help="where sweep datasets live (with a YAML source)")
    r.add_argument("--replace", action="store_true",
                   help="overwrite a report folder that holds the report of another dataset")

    e = sub.add_parser("exact", help="exact first and second moments of one point (no Monte Carlo)")
    e.add_argument("--L", type=int, required=True, help="linear size: beads per row (disk: radius R)")
    e.add_argument("--lattice", default=None, choices=["chain", "chain3", "box", "disk", "hcp", "box3", "box4"],
                   help="the lattice by the sweep files' name (overrides --d, --N, --geometry)")
    e.add_argument("--boundary", default="absorbing",
                   help="absorbing or periodic, or one per axis joined by ',' (e.g. absorbing,periodic: a channel)")
    e.add_argument("--q-dist", default="uniform",
                   help="as in a sweep file: uniform, fixed, singular, dirichlet(ALPHA), weak(EPSILON), "
                        "two_valued(P), or the mapping form, e.g. '{name: dirichlet, alpha: 3}'")
    e.add_argument("--d", type=int, default=1, choices=[1, 2, 3, 4], help="layer dimension (with --N, --geometry)")
    e.add_argument("--N", type=int, default=None,
                   help="beads below each bead (d = 1: 2 or 3; d = 2: 4, box or disk, or 3, hcp; d = 3: 8; d = 4: 16)")
    e.add_argument("--geometry", default="box", choices=["box", "disk"], help="d = 2, N = 4: the square box or the disk")
    e.add_argument("--w0", type=float, default=1.0, help="grain weight w0 (default 1)")
    g = e.add_mutually_exclusive_group()
    g.add_argument("--stationary", action="store_true", help="the stationary state (direct solve; default)")
    g.add_argument("--depths", help="comma-separated depths, e.g. 100,1000 (march the recursion)")
    e.add_argument("--json", metavar="FILE", help="also write the results, with provenance, as JSON")

    sc = sub.add_parser("schema", help="print the JSON Schema of sweep files (for YAML editors and validators)")
    sc.add_argument("--out", default=None, metavar="FILE", help="write it to FILE instead of printing it")
    sc.add_argument("--format", default="json", choices=["json", "markdown"],
                    help="json: the JSON Schema; markdown: the reference page of every key (docs/sweep-keys.md)")

    b = sub.add_parser("bench", help="benchmarks: kernel throughput, error against cost, the stages around the kernel")
    b.add_argument("target", nargs="?", default="engine",
                   choices=["engine", "accuracy", "stages", "rates", "estimate", "exact", "paper", "all"],
                   help="rates: calibrate the planner's cost model on this machine, kept in the user's "
                        "cache (~/.cache/qmodel) and used on this machine from then on (with --json FILE, "
                        "written there instead: set QMODEL_RATES=FILE to use it); estimate: the planner's "
                        "CPU-seconds against measured ones; exact: the exact method's covariance march "
                        "and stationary solve; paper: sweeps fig and fig_paper from scratch, wall time "
                        "and errors side by side")
    b.add_argument("--quick", action="store_true", help="tiny sizes, seconds")
    b.add_argument("--json", metavar="FILE", help="write the results as JSON")
    b.add_argument("--out", default="reports/bench", help="folder of the HTML page (default reports/bench)")

    d = sub.add_parser("demo", help="run the engine once and print W(t) (no sweep file needed)")
    d.add_argument("--L", type=int, default=50, help="beads per layer of the chain (default 50)")
    d.add_argument("--realisations", type=int, default=64, help="realisations to run (default 64)")
    for parser in sub.choices.values():
        parser.add_argument("--version", action="version", version=version)
    return ap


def main(argv: list[str] | None = None) -> int:
    from ..errors import InputError, SweepInterrupted, Terminated, exit_status, install_terminate_handler, printable

    args = _parser().parse_args(argv)
    install_terminate_handler()
    try:
        return int(_dispatch(args))
    except BrokenPipeError:  # the reader went away (| head): no traceback, as other tools
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 141
    except InputError as e:  # what a command did not refuse itself (e.g. an unusable QMODEL_RATES)
        print(f"error: {printable(e)}", file=sys.stderr)
        return int(exit_status(e))
    except (KeyboardInterrupt, Terminated, SweepInterrupted) as e:
        print(f"interrupted: {e.kept} of {e.total} tasks kept; rerun to resume" if isinstance(e, SweepInterrupted)
              else "interrupted" if isinstance(e, KeyboardInterrupt) else "terminated", file=sys.stderr)
        return int(exit_status(e))


def _dispatch(args) -> int:
    if args.command == "sweep":
        from .sweep import sweep_command

        return sweep_command(args.spec, out=args.out, workers=args.workers, scheduler=args.scheduler,
                             dry_run=args.dry_run, report=not args.no_report,
                             report_dir=args.report_dir, progress=not args.no_progress,
                             memory_limit=args.worker_memory, lost_timeout=args.lost_timeout,
                             replace=args.replace)
    if args.command == "report":
        from .report import report_command

        return report_command(args.source, args.out, data_dir=args.data, replace=args.replace)
    if args.command == "exact":
        from .exact import exact_command

        return exact_command(args.L, args.boundary, args.q_dist, d=args.d, N=args.N, geometry=args.geometry,
                             w0=args.w0, stationary_only=args.stationary, depths=args.depths, json_path=args.json,
                             lattice=args.lattice)
    if args.command == "schema":
        return _schema(args.out, args.format)
    if args.command == "bench":
        from ..bench import main as bench_main

        return bench_main(args.target, args.quick, args.json, args.out)
    if args.command == "demo":
        from .demo import main as demo_main

        return demo_main(L=args.L, realisations=args.realisations)
    return 2



def _schema(out: str | None, form: str = "json") -> int:
    """``python -m pipeline schema``: the sweep files' JSON Schema, generated from the spec models."""
    import json
    from pathlib import Path

    from ..errors import ExitStatus
    from ..inputs import InputError, writable_file
    from ..spec import sweep_reference, sweep_schema
    from ..store import atomic_path

    text = json.dumps(sweep_schema(), indent=1) + "\n" if form == "json" else sweep_reference()
    if out is None:
        sys.stdout.write(text)
        return ExitStatus.OK
    try:
        writable_file(out, "--out")
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return ExitStatus.INVALID
    with atomic_path(Path(out)) as tmp:
        tmp.write_text(text)
    return ExitStatus.OK
