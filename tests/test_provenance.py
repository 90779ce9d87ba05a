"""Provenance: the git commit is read without taking git's index lock, so that a run under a
file-size limit (or killed) cannot leave a truncated ``.git/index.lock`` that blocks git."""

import os
import resource
import shutil
import subprocess
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).parents[1]


@pytest.mark.skipif(not (ROOT / ".git").exists() or shutil.which("git") is None, reason="not a git checkout")
def test_git_commit_leaves_no_index_lock_under_a_file_size_limit():
    lock = ROOT / ".git" / "index.lock"
    assert not lock.exists()
    # stale stat information: a plain `git status` would now rewrite the 8 kB index, be killed by
    # SIGXFSZ past the 4 kB limit and leave its lock behind
    # (not pipeline/model/: Numba's cache is keyed on those files' times)
    for f in (ROOT / "pipeline" / "cli").glob("*.py"):
        os.utime(f)

    def limit():
        resource.setrlimit(resource.RLIMIT_FSIZE, (4096, 4096))

    r = subprocess.run([sys.executable, "-c", "from pipeline.provenance import git_commit; print(git_commit())"],
                       cwd=ROOT, env={**os.environ, "PYTHONPATH": str(ROOT)}, preexec_fn=limit,
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0, r.stderr
    assert not lock.exists(), "git's index.lock was left behind"
    assert r.stdout.strip() != "unknown"
