"""The example notebooks (``examples/*.py``, jupytext percent format) run as written, from
another folder, and what they print holds (fixed seeds; tolerances in standard errors)."""

import re
import subprocess
import sys
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parents[1] / "examples").glob("*.py"))


@pytest.mark.parametrize("example", EXAMPLES, ids=[e.stem for e in EXAMPLES])
def test_example_runs_from_another_folder(example, tmp_path):
    r = subprocess.run([sys.executable, str(example)], cwd=tmp_path, capture_output=True, text=True, timeout=600)
    assert r.returncode == 0, r.stderr[-3000:]
    assert not list(tmp_path.iterdir()), "an in-memory example wrote files"
    if example.stem == "quickstart":
        devs = [float(x) for x in re.findall(r"largest \|MC - exact\| / SE over \d+ depths = ([\d.]+)", r.stdout)]
        assert len(devs) == 2 and max(devs) < 5, r.stdout  # the max over ~30 correlated depths
        mc, se = map(float, re.search(r"([\d.]+) \+- ([\d.]+) \(Monte Carlo", r.stdout).groups())
        exact = float(re.search(r"W_s = ([\d.]+) \(exact\)", r.stdout).group(1))
        assert abs(mc - exact) < 4 * se, r.stdout
