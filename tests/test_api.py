"""The Python API (``pipeline.run_sweep``, ``report``, ``exact``, ``simulate``): one call each,
the same numbers as the command line, nothing written unless asked, a passed Client used as is."""

import json
import re
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

import pipeline
from pipeline.errors import InputError, SpecError
from pipeline.plan import plan_sweep
from pipeline.run import run_in_memory
from pipeline.spec import load_sweep

ROOT = Path(__file__).parents[1]
TINY = ROOT / "tests" / "data" / "tiny.yaml"


def _data(ds):
    return ds.drop_attrs()


@pytest.fixture(scope="module")
def tiny_in_memory():
    return run_in_memory(plan_sweep(load_sweep(TINY)[0]))


def test_run_sweep_in_memory_writes_nothing_and_equals_the_runner(tmp_path, monkeypatch, tiny_in_memory):
    monkeypatch.chdir(tmp_path)
    ds = pipeline.run_sweep(str(TINY))
    assert list(tmp_path.iterdir()) == []
    xr.testing.assert_equal(_data(ds), _data(tiny_in_memory))
    assert ds.attrs["history"].endswith("pipeline.run_sweep(spec='%s', out=None, scheduler=None)" % TINY)
    assert "sweep_yaml" in ds.attrs and ds.attrs["git_commit"]


def test_a_mapping_or_a_sweep_gives_the_same_dataset(tiny_in_memory):
    mapping = yaml.safe_load(TINY.read_text())
    xr.testing.assert_equal(_data(pipeline.run_sweep(mapping)), _data(tiny_in_memory))
    xr.testing.assert_equal(_data(pipeline.run_sweep(load_sweep(TINY)[0])), _data(tiny_in_memory))
    with pytest.raises(SpecError, match="realisations"):
        pipeline.run_sweep({**mapping, "realisations": -1})


def test_files_with_the_sync_scheduler_are_the_sweep_commands(tmp_path, tiny_in_memory):
    ds = pipeline.run_sweep(TINY, out=tmp_path / "d", scheduler="sync")
    xr.testing.assert_equal(_data(ds), _data(tiny_in_memory))
    assert (tmp_path / "d" / "tiny" / "dataset.nc").exists()
    n = len(list((tmp_path / "d" / "tiny" / "tasks").glob("task-*.nc")))
    assert n == len(plan_sweep(load_sweep(TINY)[0]).tasks)
    again = pipeline.run_sweep(TINY, out=tmp_path / "d", scheduler="sync")  # every task reused
    xr.testing.assert_equal(_data(again), _data(ds))


def test_a_passed_client_is_used_as_is_and_left_open(tiny_in_memory):
    from distributed import Client, LocalCluster

    with LocalCluster(n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None) as cluster, \
            Client(cluster) as client:
        ds = pipeline.run_sweep(TINY, scheduler=client)
        assert client.status == "running"
        xr.testing.assert_equal(_data(ds), _data(tiny_in_memory))
    with pytest.raises(InputError, match="scheduler"):
        pipeline.run_sweep(TINY, scheduler=3.5)


def test_an_accuracy_driven_sweep_runs_its_rounds_in_memory():
    d = yaml.safe_load(TINY.read_text())
    d.update(axes={"lattice": ["chain"], "L": [8, 12], "boundary": ["absorbing"]}, realisations=32,
             task_seconds=1e-6, window={"start": "auto", "length": 2, "unit": "L2", "points": 12},
             scenes={"fig2_profile": {"method": "monte_carlo", "targets": {"b": 0.05}}})
    ds = pipeline.run_sweep(d)
    acc = json.loads(ds.attrs["accuracy"])
    assert acc["status"] == "targets met"
    assert acc["rounds"][-1]["achieved"]["fig2_profile"]["b"] <= 0.05


def test_report_of_a_dataset(tmp_path, tiny_in_memory):
    index = pipeline.report(tiny_in_memory, tmp_path / "rep")
    assert index == tmp_path / "rep" / "index.html" and "fig2_profile" in index.read_text()


def test_exact_and_simulate_of_one_point():
    L = 12
    ex = pipeline.exact("chain", L)
    assert np.allclose(ex.mean_weight, (L + 1) * (2 * L + 1) / 3, rtol=1e-12)  # eq. b6, exactly
    t = pipeline.exact("chain", L, depths=[10, 100])
    assert list(t.depth.values) == [10, 100] and float(t.mean_weight[0]) < float(t.mean_weight[1])
    mc = pipeline.simulate("chain", L, boundary="periodic", realisations=8, depths=[5, 50])
    np.testing.assert_allclose(mc.mean_weight, [6.0, 51.0], rtol=1e-12)  # W = w0 (t + 1)
    t = L * L
    a = pipeline.simulate("chain", L, realisations=400, depths=[t], seed=3)
    want = float(pipeline.exact("chain", L, depths=[t]).mean_weight[0])
    assert abs(float(a.mean_weight[0]) - want) < 4 * float(a.mean_weight_se[0])  # 4 standard errors
    with pytest.raises(InputError, match="q_dist"):
        pipeline.simulate("chain", L, q_dist="gaussian")
    with pytest.raises(InputError, match="periodic"):
        pipeline.exact("chain", L, boundary="periodic")
    # provenance, as in every output: the call itself is the history
    for ds, call in ((ex, "pipeline.exact(lattice='chain', L=12"), (a, "pipeline.simulate(lattice='chain', L=12")):
        assert call in ds.attrs["history"] and ds.attrs["source"].startswith("qmodel-pipeline")
        assert ds.attrs["git_commit"] and "numpy" in ds.attrs["library_versions"]
    assert "seed=3" in a.attrs["history"] and "depths=[144]" in a.attrs["history"]


def test_the_readme_python_example_runs_as_written(tmp_path, monkeypatch):
    text = (ROOT / "README.md").read_text()
    section = text.split("\n## Python", 1)[1].split("\n## ", 1)[0]
    # the blocks a comment gives to another test (the results table, the jobqueue recipe, which
    # would submit batch jobs here) run there
    code = re.findall(r"(<!-- the test suite runs this[^\n]*-->\n)?```python\n(.*?)```", section, re.S)
    code = [block for marker, block in code if not marker]
    assert len(code) == 1 and "pipeline.run_sweep(\"smoke\")" in code[0]
    monkeypatch.chdir(tmp_path)
    for block in code:
        exec(compile(block, "README.md", "exec"), {})
    assert (tmp_path / "reports" / "smoke" / "index.html").exists()


def test_progress_is_shown_in_memory_in_this_process_and_on_a_passed_client(capsys):
    """``run_sweep(spec, progress=True)`` with no ``out`` draws a tqdm bar of the tasks, whether
    they run here or on a Client passed in (it printed nothing)."""
    import yaml
    from distributed import Client, LocalCluster

    spec = yaml.safe_load((Path(__file__).parent / "data" / "tiny.yaml").read_text())
    spec["axes"] = {"lattice": ["chain"], "L": [6], "boundary": ["absorbing"]}
    spec["scenes"] = {"fig1_mean_weight": {"method": "monte_carlo"}}
    pipeline.run_sweep(spec, progress=True)
    err = capsys.readouterr().err
    assert "task" in err and "100%" in err
    with LocalCluster(n_workers=1, threads_per_worker=1, dashboard_address=None) as cluster, Client(cluster) as c:
        pipeline.run_sweep(spec, scheduler=c, progress=True)
    assert "100%" in capsys.readouterr().err
