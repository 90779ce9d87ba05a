"""``python -m pipeline report``: a checked dataset (or a sweep file's) -> HTML/PNG/CSV report."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..errors import ExitStatus, printable
from ..reporting import is_current_file, make_report


def report_command(source: str, out: str | None, *, data_dir: str = "data", replace: bool = False) -> int:
    """``python -m pipeline report``; returns the exit status (:mod:`pipeline.errors`).  The
    default folder is ``reports/<sweep name>``; one that holds another dataset's report is
    refused unless ``replace``."""
    from ..inputs import InputError, writable_dir
    from ..reporting import check_report_dir, report_source

    try:
        src = Path(source)
        expected_hash = None
        if src.suffix in (".yaml", ".yml"):
            from ..spec import load_sweep, sweep_hash

            sweep, _ = load_sweep(src)
            dataset = Path(data_dir) / sweep.name / "dataset.nc"
            if not dataset.exists():
                raise InputError(f"{src}: no dataset at {dataset} (run `python -m pipeline sweep {src}` first)")
            expected_hash = sweep_hash(sweep)
        else:
            dataset = src
        rdir = Path(out) if out else (Path("reports") / sweep.name if expected_hash else None)
        if rdir is not None:
            check_report_dir(rdir, report_source(dataset_file=dataset), replace)
        if rdir is not None and is_current_file(dataset, rdir, expected_hash):
            # these very bytes were checked and reported by this code: nothing to open or redo
            print(f"report: {rdir / 'index.html'} (current: nothing redrawn)")
            return ExitStatus.OK
        from ..dataset import load_dataset  # here: a current report is told without xarray

        ds = load_dataset(dataset, expected_hash)  # its sweep_name is a plain name: a folder under reports/
        if rdir is None:
            rdir = Path("reports") / ds.attrs["sweep_name"]
            check_report_dir(rdir, report_source(dataset_file=dataset), replace)
        writable_dir(rdir, "--out")
    except InputError as e:
        print(f"error: {printable(e)}", file=sys.stderr)
        return ExitStatus.INVALID
    try:
        index = make_report(ds, rdir, jobs=min(4, os.cpu_count() or 1), dataset_file=dataset, replace=replace)
    except OSError as e:
        print(f"error: cannot write the report under {rdir}: {e}", file=sys.stderr)
        return ExitStatus.IO
    print(f"report: {index}")
    return ExitStatus.OK
