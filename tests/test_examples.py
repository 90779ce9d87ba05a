"""The example notebooks (``examples/*.py``, jupytext percent format) run as written, from
another folder, and what they print holds (fixed seeds; tolerances in standard errors)."""

import re
from pathlib import Path

import pytest

EXAMPLES = sorted((Path(__file__).parents[1] / "examples").glob("*.py"))


def _as_notebook(example: Path, folder: Path) -> str:
    """Run ``example`` as a user opens it: read by jupytext, executed cell by cell by nbclient in
    the kernel its header names (``kernelspec``: python3); returns what the cells printed."""
    import jupytext
    import nbclient

    nb = jupytext.read(example)
    assert nb.metadata["kernelspec"]["name"] == "python3"
    nbclient.NotebookClient(nb, timeout=600, resources={"metadata": {"path": str(folder)}}).execute()
    return "".join(o.get("text", "") for c in nb.cells if c.cell_type == "code" for o in c.get("outputs", [])
                   if o.get("output_type") == "stream" and o.get("name") == "stdout")


@pytest.mark.parametrize("example", EXAMPLES, ids=[e.stem for e in EXAMPLES])
def test_example_runs_from_another_folder(example, tmp_path):
    """Each example runs as a notebook (jupytext + nbclient, its kernelspec in the header: without
    one jupytext found no kernel) from another folder, writes nothing there, and what it prints holds."""
    stdout = _as_notebook(example, tmp_path)
    assert not list(tmp_path.iterdir()), "an in-memory example wrote files"
    if example.stem == "quickstart":
        r = type("Run", (), {"stdout": stdout})
        devs = [float(x) for x in re.findall(r"largest \|MC - exact\| / SE over \d+ depths = ([\d.]+)", r.stdout)]
        assert len(devs) == 2 and max(devs) < 5, r.stdout  # the max over ~30 correlated depths
        mc, se = map(float, re.search(r"([\d.]+) \+- ([\d.]+) \(Monte Carlo", r.stdout).groups())
        exact = float(re.search(r"W_s = ([\d.]+) \(exact\)", r.stdout).group(1))
        assert abs(mc - exact) < 4 * se, r.stdout
