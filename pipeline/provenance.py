"""Provenance recorded in every output file: versions, git commit, host, time."""

from __future__ import annotations

import datetime as _dt
import platform
import subprocess
from functools import lru_cache
from importlib import metadata
from pathlib import Path

from .version import __version__

LIBRARIES = ("numpy", "numba", "scipy", "xarray", "dask", "distributed", "netCDF4", "matplotlib", "pydantic")


@lru_cache(maxsize=1)
def git_commit() -> str:
    """Commit of the source tree this package runs from ("unknown" outside a checkout)."""
    here = Path(__file__).resolve().parent
    # --no-optional-locks: `git status` otherwise refreshes .git/index under index.lock, and a
    # run under a file-size limit (or killed) would leave a truncated lock that blocks git
    git = ["git", "--no-optional-locks", "-C", str(here)]
    try:
        out = subprocess.run([*git, "rev-parse", "HEAD"], capture_output=True, text=True, timeout=5)
        commit = out.stdout.strip() if out.returncode == 0 else "unknown"
        dirty = subprocess.run([*git, "status", "--porcelain", "--", "."],
                               capture_output=True, text=True, timeout=5)
        if commit != "unknown" and dirty.stdout.strip():
            commit += "-dirty"
        return commit
    except (OSError, subprocess.SubprocessError):
        return "unknown"


@lru_cache(maxsize=1)
def code_hash() -> str:
    """SHA-256 (first 16 hex digits) of the package's own source (every ``.py`` file and
    ``units.txt``): what decides whether a stored dataset or report is still the one this code
    would write (a change anywhere rebuilds them; a ``-dirty`` commit cannot tell)."""
    import hashlib

    root = Path(__file__).resolve().parent
    h = hashlib.sha256(__version__.encode())
    for f in sorted([*root.rglob("*.py"), root / "units.txt"]):
        h.update(str(f.relative_to(root)).encode())
        h.update(f.read_bytes())
    return h.hexdigest()[:16]


@lru_cache(maxsize=1)  # once per process: every task file records them
def library_versions() -> dict[str, str]:
    out = {"python": platform.python_version()}
    for lib in LIBRARIES:
        try:
            out[lib] = metadata.version(lib)
        except metadata.PackageNotFoundError:
            out[lib] = "absent"
    return out


def now_iso() -> str:
    return _dt.datetime.now(_dt.timezone.utc).replace(microsecond=0).isoformat()


def attrs(title: str, command: str) -> dict[str, str]:
    """Global attributes (CF's and ACDD's names for them) plus versions.  No ``Conventions``
    claim: the model's units are not UDUNITS units (see :mod:`pipeline.units`)."""
    versions = dict(library_versions())
    return {
        "title": title,
        "source": f"qmodel-pipeline {__version__}",
        "history": f"{now_iso()}: {command}",
        "git_commit": git_commit(),
        # identifies the code where git cannot (a non-editable install: git_commit "unknown")
        "code_hash": code_hash(),
        "library_versions": ", ".join(f"{k} {v}" for k, v in versions.items()),
        "host": platform.node(),
    }
