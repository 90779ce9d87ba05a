"""``python -m pipeline report``: a checked dataset (or a sweep file's) -> HTML/PNG/CSV report."""

from __future__ import annotations

import os
import sys
from pathlib import Path

from ..errors import ExitStatus
from ..reporting import make_report


def report_command(source: str, out: str | None, data_dir: str = "data") -> int:
    """``python -m pipeline report``; returns the exit status (:mod:`pipeline.errors`)."""
    from ..dataset import load_dataset
    from ..inputs import InputError, writable_dir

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
        ds = load_dataset(dataset, expected_hash)
        rdir = Path(out) if out else Path("reports") / ds.attrs["sweep_name"]
        writable_dir(rdir, "--out")
    except InputError as e:
        print(f"error: {e}", file=sys.stderr)
        return ExitStatus.INVALID
    try:
        index = make_report(ds, rdir, jobs=min(4, os.cpu_count() or 1))
    except OSError as e:
        print(f"error: cannot write the report under {rdir}: {e}", file=sys.stderr)
        return ExitStatus.IO
    print(f"report: {index}")
    return ExitStatus.OK
