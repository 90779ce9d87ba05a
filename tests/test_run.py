"""The sweep command end to end on real Dask clusters: resume, determinism, failures, locks."""

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

from pipeline import plan as plan_module
from pipeline.cli.sweep import sweep_command
from pipeline.errors import ExitStatus
from tests.conftest import dask_processes

TINY = Path(__file__).parent / "data" / "tiny.yaml"
ROOT = Path(__file__).parents[1]


def _data_vars(path):
    with xr.open_dataset(path) as ds:
        return ds.load().drop_attrs()


def _spec(tmp_path, name, **changes):
    d = yaml.safe_load(TINY.read_text())
    d["name"] = name
    d.update(changes)
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(d))
    return f


def test_sweep_end_to_end_on_two_workers_and_task_files_open_together(tmp_path):
    out = tmp_path / "data"
    assert sweep_command(str(TINY), out=str(out), workers=2, report=False, progress=False) == ExitStatus.OK
    path = out / "tiny" / "dataset.nc"
    ds = xr.open_dataset(path)
    a = ds.sel(lattice="chain", L=12, boundary="absorbing", q_dist="uniform", w0=1.0)
    assert int(a.n_realisations) == 70
    assert float(a.conservation_residual) < 1e-12
    assert ds.mean_weight.attrs["units"] == "weight_unit" and "long_name" in ds.mean_weight.attrs
    for k in ("title", "source", "history", "sweep_yaml", "seed", "git_commit", "library_versions"):
        assert k in ds.attrs
    # periodic points were simulated only for the distribution scene
    p = ds.sel(lattice="chain", L=12, boundary="periodic", q_dist="uniform", w0=1.0)
    assert np.all(np.isnan(p.mean_weight)) and np.isfinite(p.pdf).all()
    files = sorted((out / "tiny" / "tasks").glob("*.nc"))
    # every variable and coordinate along "task": task files of different points hold different
    # parts (a histogram-only task has no depths), which xarray's default coords="different"
    # accepts only when the first file happens to lack them
    mf = xr.open_mfdataset(files, combine="nested", concat_dim="task", join="outer", data_vars="all", coords="all")
    assert int(mf.realisation_weight.notnull().any("depth").sum()) == 2 * 70
    assert not list((out / "tiny").rglob("*.tmp"))


def test_one_and_two_workers_give_identical_datasets(tmp_path):
    for w in (1, 2):
        assert sweep_command(str(TINY), out=str(tmp_path / f"w{w}"), workers=w, report=False, progress=False) == 0
    xr.testing.assert_equal(_data_vars(tmp_path / "w1/tiny/dataset.nc"), _data_vars(tmp_path / "w2/tiny/dataset.nc"))


def test_rerun_reuses_every_task_and_more_realisations_reuse_complete_blocks(tmp_path, capsys):
    spec = _spec(tmp_path, "grow", task_seconds=1e-6)
    out = str(tmp_path / "data")
    assert sweep_command(str(spec), out=out, workers=1, report=False, progress=False) == 0
    first = _data_vars(tmp_path / "data/grow/dataset.nc")
    path = tmp_path / "data/grow/dataset.nc"
    before = path.read_bytes(), path.stat().st_mtime_ns
    # every task done, same file and code: the dataset is current and not rewritten
    assert sweep_command(str(spec), out=out, workers=1, report=False, progress=False) == 0
    assert "is current" in capsys.readouterr().out
    assert (path.read_bytes(), path.stat().st_mtime_ns) == before
    # a dataset made by other code (its inputs hash differs) is rebuilt from the task files,
    # none rerun, and its history appended, CF style
    import netCDF4

    with netCDF4.Dataset(path, "a") as nc:
        nc.setncattr("inputs_hash", "made-by-older-code")
    assert sweep_command(str(spec), out=out, workers=1, report=False, progress=False) == 0
    assert "0 to run" in capsys.readouterr().out
    xr.testing.assert_equal(first, _data_vars(path))
    with xr.open_dataset(path) as ds:
        assert len(ds.attrs["history"].splitlines()) == 2
    spec2 = _spec(tmp_path, "grow", task_seconds=1e-6, realisations=100)
    # another version of the sweep under the same name: refused, the dataset untouched ...
    before = (tmp_path / "data/grow/dataset.nc").read_bytes()
    assert sweep_command(str(spec2), out=out, workers=1, report=False, progress=False) == ExitStatus.INVALID
    err = capsys.readouterr().err
    assert "another version of sweep 'grow'" in err and "--replace" in err
    assert (tmp_path / "data/grow/dataset.nc").read_bytes() == before
    # ... unless told to replace it; the finished blocks are reused
    assert sweep_command(str(spec2), out=out, workers=1, report=False, progress=False, replace=True) == 0
    text = capsys.readouterr().out
    assert "(8 already done" in text  # 2 full blocks of 32 for each of 4 points


def test_resume_after_sigkill_is_bit_identical(tmp_path):
    spec = _spec(tmp_path, "killme", axes={"lattice": ["chain"], "L": [96], "boundary": ["absorbing"]},
                 realisations=32 * 12, task_seconds=1e-6,
                 scenes={"fig3_transient": {"method": "monte_carlo"}, "fig2_profile": {"method": "monte_carlo"}})
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    cmd = [sys.executable, "-m", "pipeline", "sweep", str(spec), "--out", str(tmp_path / "a"),
           "--workers", "2", "--no-report", "--no-progress"]
    proc = subprocess.Popen(cmd, env=env, start_new_session=True, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    tasks = tmp_path / "a" / "killme" / "tasks"
    deadline = time.time() + 120
    while time.time() < deadline and len(list(tasks.glob("task-*.nc"))) < 2:
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done = len(list(tasks.glob("task-*.nc")))
    assert 2 <= done < 12, f"kill came too late to test resume ({done} of 12 tasks done)"
    assert not (tmp_path / "a" / "killme" / "dataset.nc").exists()
    assert subprocess.run(cmd, env=env, capture_output=True).returncode == 0
    assert not list((tmp_path / "a").rglob("*.tmp"))
    ref = cmd[:]
    ref[ref.index(str(tmp_path / "a"))] = str(tmp_path / "b")
    assert subprocess.run(ref, env=env, capture_output=True).returncode == 0
    xr.testing.assert_equal(_data_vars(tmp_path / "a/killme/dataset.nc"), _data_vars(tmp_path / "b/killme/dataset.nc"))


def test_corrupted_task_file_is_detected_and_recomputed(tmp_path, capsys):
    out = str(tmp_path / "data")
    assert sweep_command(str(TINY), out=out, workers=1, report=False, progress=False) == 0
    ref = _data_vars(tmp_path / "data/tiny/dataset.nc")
    victim = sorted((tmp_path / "data/tiny/tasks").glob("task-*.nc"))[0]
    raw = victim.read_bytes()
    victim.write_bytes(raw[: len(raw) // 2])
    # found when the dataset is rebuilt (a current dataset is left alone; here: removed)
    (tmp_path / "data/tiny/dataset.nc").unlink()
    assert sweep_command(str(TINY), out=out, workers=1, report=False, progress=False) == 0
    captured = capsys.readouterr()
    assert "unreadable task file" in captured.out and "1 to run" in captured.out
    xr.testing.assert_equal(ref, _data_vars(tmp_path / "data/tiny/dataset.nc"))


def test_failing_tasks_are_reported_and_the_rest_completes(tmp_path, capsys, monkeypatch):
    # w0 = 1e307 is refused at planning (test_plan); here the planner's check is bypassed, so the
    # task fails in its worker, where the engine refuses it again
    monkeypatch.setattr(plan_module, "_check_weight_range", lambda *a, **k: None)
    spec = _spec(tmp_path, "fails", axes={"lattice": ["chain"], "L": [8], "boundary": ["absorbing"],
                                          "w0": [1.0, 1e307]}, scenes={"fig3_transient": {"method": "monte_carlo"}})
    status = sweep_command(str(spec), out=str(tmp_path / "d"), workers=1, report=False, progress=False)
    assert status == ExitStatus.TASKS_FAILED
    err = capsys.readouterr().err
    assert "ValueError" in err and "w0=1e+307" in err and "puts the weights at" in err
    ds = xr.open_dataset(tmp_path / "d/fails/dataset.nc")
    assert ds.attrs["complete"] == "false"
    assert int(ds.sel(w0=1.0).n_realisations.squeeze()) == 70
    assert int(ds.sel(w0=1e307).n_realisations.squeeze()) == 0


def test_second_sweep_on_the_same_folder_refuses(tmp_path, capsys):
    from filelock import FileLock

    (tmp_path / "d" / "tiny").mkdir(parents=True)
    with FileLock(str(tmp_path / "d" / "tiny" / ".sweep.lock")):
        assert sweep_command(str(TINY), out=str(tmp_path / "d"), report=False, progress=False) == ExitStatus.BUSY
    assert "another sweep is writing" in capsys.readouterr().err


def test_invalid_spec_exits_2_and_writes_nothing(tmp_path):
    bad = _spec(tmp_path, "bad", realisations=-1)
    out = tmp_path / "out"
    r = subprocess.run([sys.executable, "-m", "pipeline", "sweep", str(bad), "--out", str(out)],
                       env={**os.environ, "PYTHONPATH": str(ROOT)}, capture_output=True, text=True)
    assert r.returncode == ExitStatus.INVALID
    assert "realisations" in r.stderr and "-1" in r.stderr and str(bad) in r.stderr
    assert not out.exists()


def test_unwritable_output_is_a_clear_error(tmp_path, capsys):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    # refused before any work starts, naming the option
    assert sweep_command(str(TINY), out=str(blocker / "sub"), report=False, progress=False) == ExitStatus.INVALID
    err = capsys.readouterr().err
    assert "--out" in err and "is a file, not a folder" in err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["file"]


def test_dry_run_prints_the_plan_and_runs_nothing(tmp_path, capsys):
    assert sweep_command(str(TINY), out=str(tmp_path), dry_run=True) == 0
    text = capsys.readouterr().out
    assert "site-updates" in text and "estimated run time" in text
    assert not any(tmp_path.iterdir())


def test_external_scheduler_and_worker(tmp_path):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    with dask_processes(tmp_path, env) as (address, _):
        assert sweep_command(str(TINY), out=str(tmp_path / "d"), scheduler=address, report=False, progress=False) == 0
        assert sweep_command(str(TINY), out=str(tmp_path / "e"), workers=1, report=False, progress=False) == 0
        xr.testing.assert_equal(_data_vars(tmp_path / "d/tiny/dataset.nc"), _data_vars(tmp_path / "e/tiny/dataset.nc"))


def test_exact_scenes_end_to_end(tmp_path):
    from pipeline.model import QDist, make_lattice
    from pipeline.model.exact import stationary
    from pipeline.plan import covariance_depth

    spec = _spec(tmp_path, "exactly", axes={"lattice": ["chain"], "L": [8, 12], "boundary": ["absorbing"]},
                 scenes={"fig1_mean_weight": {"method": "exact"}, "fig2_profile": {"method": "exact"},
                         "fig4_fluctuations": {"method": "exact"}, "table_scaling": {"method": "exact"}})
    rep = tmp_path / "rep"
    assert sweep_command(str(spec), out=str(tmp_path / "d"), workers=1, report=True, report_dir=str(rep),
                         progress=False) == 0
    ds = xr.open_dataset(tmp_path / "d/exactly/dataset.nc")
    assert int(ds.n_realisations.sum()) == 0  # nothing simulated
    for L in (8, 12):
        p = ds.sel(lattice="chain", L=L, boundary="absorbing", q_dist="uniform", w0=1.0)
        assert abs(float(p.exact_saturation_weight) - (L + 1) * (2 * L + 1) / 3) < 1e-9 * L * L
        t = p.depth.values[np.isfinite(p.depth.values)]
        # the covariance march runs to the collapse's range, 2 L_s^2 (plan.covariance_depth), no deeper
        marched = t <= covariance_depth(make_lattice("chain", L, "absorbing"), t)
        assert marched.sum() > 10 and not marched.all()
        v = p.exact_weight_variance.values[: t.size]
        assert np.all(np.diff(t) > 0) and np.isfinite(v[marched]).all() and np.isnan(v[~marched]).all()
        assert str(p.scene_method.sel(scene="fig2_profile").values) == "exact"

        ref = stationary(make_lattice("chain", L, "absorbing"), QDist("uniform"), 1.0)
        nn = np.mean([m.nn_correlation for m in ref])
        assert 0.01 < abs(nn) < 1 and abs(float(p.exact_nn_correlation) - nn) < 1e-9 * abs(nn)
        lv = np.mean([m.mean_local_variance for m in ref])
        assert abs(float(p.exact_mean_local_variance) - lv) < 1e-9 * lv
    html = (rep / "index.html").read_text()
    assert "(exact)" in html and "No result" not in html


def test_in_memory_run_equals_the_dask_run(tmp_path):
    """``run_in_memory`` (no files, no Dask) gives the Dask runner's dataset: same tasks, streams
    and merge, so the same numbers bit for bit."""
    from pipeline.plan import plan_sweep
    from pipeline.run import run_in_memory
    from pipeline.spec import load_sweep

    assert sweep_command(str(TINY), out=str(tmp_path), workers=1, report=False, progress=False) == 0
    mem = run_in_memory(plan_sweep(load_sweep(TINY)[0]))
    disk = xr.open_dataset(tmp_path / "tiny" / "dataset.nc").load()
    for name in disk.data_vars:
        np.testing.assert_array_equal(mem[name].values, disk[name].values, err_msg=name)


def test_a_point_whose_exact_moments_are_split_in_two_tasks_gives_the_same_dataset(tmp_path, monkeypatch):
    """A long covariance march runs as a task of its own, beside the point's other exact moments
    (plan.SPLIT_MARCH_SECONDS): thresholds at zero split every point with walls in tiny.yaml, and
    the sweep's dataset, on files and in memory, equals the unsplit one bit for bit."""
    from pipeline.plan import plan_sweep
    from pipeline.run import run_in_memory
    from pipeline.spec import load_sweep

    sweep = load_sweep(TINY)[0]
    whole = plan_sweep(sweep)
    n_whole = len(whole.exact_tasks)  # (a property: read before the thresholds change)
    ref = run_in_memory(whole)
    monkeypatch.setattr(plan_module, "SPLIT_MARCH_SECONDS", 0.0)
    monkeypatch.setattr(plan_module, "SPLIT_REST_SECONDS", 0.0)
    split = plan_sweep(sweep)
    walls = [pp.point for pp in split.points if pp.point.boundary == ("absorbing",)]
    assert walls and all(sorted(sorted(t.needs) for t in split.exact_tasks if t.point == p) ==
                         [["covariance"], ["means", "stationary"]] for p in walls), split.exact_tasks
    assert len(split.exact_tasks) == n_whole + len(walls)
    for ds in (run_in_memory(split), None):
        if ds is None:
            assert sweep_command(str(TINY), out=str(tmp_path), workers=1, report=False, progress=False) == 0
            ds = xr.open_dataset(tmp_path / "tiny" / "dataset.nc").load()
            assert len(list((tmp_path / "tiny" / "exact").glob("exact-*.nc"))) == len(split.exact_tasks)
        for name in ref.data_vars:
            np.testing.assert_array_equal(ds[name].values, ref[name].values, err_msg=name)


def test_an_exact_file_of_another_point_is_refused_and_recomputed(tmp_path):
    """Exact-moment files get the task files' misplaced-file check: another point's file under
    this point's name is refused on read, and the sweep recomputes it (same dataset)."""
    import shutil

    from pipeline.plan import plan_sweep
    from pipeline.execute import execute_exact
    from pipeline.store import read_exact
    from pipeline.spec import load_sweep
    from pipeline.store import TaskFileInvalid

    plan = plan_sweep(load_sweep(TINY)[0])
    a, b = plan.exact_tasks[:2]
    pa, pb = tmp_path / a.filename, tmp_path / b.filename
    execute_exact(a, str(pa))
    shutil.copyfile(pa, pb)
    with pytest.raises(TaskFileInvalid, match="does not match"):
        read_exact(pb, b.hash)
    assert read_exact(pa, a.hash)
    # the same through a sweep: run, misplace, rerun -> recomputed, equal to the first dataset
    out = tmp_path / "data"
    assert sweep_command(str(TINY), out=str(out), workers=1, report=False, progress=False) == ExitStatus.OK
    first = _data_vars(out / "tiny" / "dataset.nc")
    exact_dir = out / "tiny" / "exact"
    shutil.copyfile(exact_dir / a.filename, exact_dir / b.filename)
    (out / "tiny" / "dataset.nc").unlink()  # rebuilt, so the exact files are read again
    assert sweep_command(str(TINY), out=str(out), workers=1, report=False, progress=False) == ExitStatus.OK
    read_exact(exact_dir / b.filename, b.hash)  # rewritten with its own hash
    xr.testing.assert_equal(first, _data_vars(out / "tiny" / "dataset.nc"))


def test_a_stored_sweep_text_that_no_longer_parses_is_another_version(tmp_path):
    """A dataset without a sweep hash whose stored YAML does not parse (an older version's
    field) belongs to no current sweep: refused, not silently taken for this one."""
    from pipeline.run import _previous_attrs
    from pipeline.spec import resolve_source

    source = resolve_source(TINY)
    text = source.text
    path = tmp_path / "dataset.nc"
    xr.Dataset(attrs={"sweep_yaml": text.replace("scenes:", "scenes_of_2025:"), "history": "old"}).to_netcdf(path)
    stored = _previous_attrs(path)["sweep_hash"]
    assert stored.startswith("unparsed-") and stored != source.hash
    xr.Dataset(attrs={"sweep_yaml": text, "history": "same"}).to_netcdf(path)
    assert _previous_attrs(path)["sweep_hash"] == source.hash


def test_tasks_are_submitted_together_longest_first(tmp_path):
    """fig.yaml: the exact L = 400 task (the longest) first, then the Monte Carlo L = 400 one,
    Monte Carlo and exact interleaved by the planner's estimate, every task once."""
    from pipeline.plan import plan_sweep
    from pipeline.run import submission_order
    from pipeline.spec import load_sweep, sweep_path

    plan = plan_sweep(load_sweep(sweep_path("fig"))[0])
    todo, exact = plan.tasks, plan.exact_tasks
    order = submission_order(todo, exact, tmp_path / "tasks", tmp_path / "exact")
    tasks = [job[1] for _, job in order]
    assert sorted(map(id, tasks)) == sorted(map(id, todo + exact))
    seconds = [t.seconds for t in tasks]
    assert seconds == sorted(seconds, reverse=True)
    assert order[0][0].startswith("exact-") and tasks[0].point.L == 400
    assert tasks[1].point.L == 400 and order[1][0].startswith("qmodel-")
    assert {t.point.boundary_label for t in tasks if t.point.L == 400} == {"absorbing"}
    assert all(path == str((tmp_path / ("exact" if key.startswith("exact") else "tasks")) / t.filename)
               for key, (_, t, path) in order)


_CONFIG_SCRIPT = """
import sys
import dask
assert "distributed" not in sys.modules
import pipeline.cluster as cluster
import pipeline.run as run
def run_on_dask(*args, **kwargs):
    import distributed  # what the real one imports first, in a process that had not
cluster._run_on_dask = run_on_dask
run._compute([], [], ".", ".", None, [], run.RunOptions(workers=1, lost_timeout=60.0, progress=False))
print(dask.config.get("distributed.comm.timeouts.connect"))
"""


def test_a_sweep_leaves_dask_s_distributed_configuration_whole(tmp_path):
    """The lost-worker timeout is set around the Dask run by ``dask.config.set``, which on the way
    out drops the keys it created: with ``distributed`` imported inside, all of its configuration
    went (a later ``dask.config.get("distributed....")`` raised KeyError: a second sweep or any
    distributed work in a notebook after ``api.sweep`` failed).  Run in a fresh interpreter, where
    ``distributed`` is not yet imported."""
    r = subprocess.run([sys.executable, "-c", _CONFIG_SCRIPT], capture_output=True, text=True, cwd=tmp_path,
                       env={**os.environ, "PYTHONPATH": str(Path(__file__).parents[1])}, timeout=120)
    assert r.returncode == 0, r.stderr[-2000:]
    assert r.stdout.strip().endswith("s")


def test_the_sweep_keeps_the_nannies_of_workers_that_a_task_kills(monkeypatch, tmp_path):
    """Dask's LocalCluster closes a nanny whose worker is not registered 15 s after its removal
    (``distributed.deploy.lost-worker-timeout``), which can fall between two restarts of workers
    that a task over the memory limit kills (seen: the cluster left with no worker, the sweep giving
    up after 60 s). While the sweep computes on Dask that timeout is well above ``lost_timeout``,
    and restored after."""
    import dask
    import distributed  # noqa: F401  (its defaults in dask.config, as the sweep sees them)

    import pipeline.cluster as cluster
    import pipeline.run as run

    seen = {}

    def record(*args, **kwargs):
        seen["timeout"] = dask.utils.parse_timedelta(dask.config.get("distributed.deploy.lost-worker-timeout"))

    before = dask.config.get("distributed.deploy.lost-worker-timeout", None)
    monkeypatch.setattr(cluster, "_run_on_dask", record)
    run._compute([], [], tmp_path, tmp_path, None, [], run.RunOptions(workers=1, lost_timeout=60.0, progress=False))
    assert seen["timeout"] >= 5 * 60.0
    assert dask.config.get("distributed.deploy.lost-worker-timeout", None) == before


def test_a_point_with_one_failed_block_is_left_out_and_the_dataset_incomplete(tmp_path, capsys, monkeypatch):
    """Of a point's three blocks of realisations the second fails: none of the point is merged
    (a merge of the other two would pass for the point), the dataset says it is incomplete and
    names the point, and the other point is whole; a rerun without the fault completes it."""
    import pipeline.execute as execute

    real = execute.compute_task

    def flaky(task):
        if task.point.L == 12 and task.start == 32:
            raise RuntimeError("injected fault")
        return real(task)

    monkeypatch.setattr(execute, "compute_task", flaky)
    spec = _spec(tmp_path, "flaky", axes={"lattice": ["chain"], "L": [8, 12], "boundary": ["absorbing"]},
                 scenes={"fig3_transient": {"method": "monte_carlo"}})
    status = sweep_command(str(spec), out=str(tmp_path / "d"), scheduler="sync", report=False, progress=False)
    assert status == ExitStatus.TASKS_FAILED and "injected fault" in capsys.readouterr().err
    ds = xr.open_dataset(tmp_path / "d/flaky/dataset.nc")
    assert ds.attrs["complete"] == "false" and "L=12" in ds.attrs["incomplete_points"]
    assert int(ds.sel(L=12).n_realisations.squeeze()) == 0
    assert int(ds.sel(L=8).n_realisations.squeeze()) == 70
    ds.close()
    monkeypatch.setattr(execute, "compute_task", real)
    assert sweep_command(str(spec), out=str(tmp_path / "d"), scheduler="sync", report=False, progress=False) == ExitStatus.OK
    with xr.open_dataset(tmp_path / "d/flaky/dataset.nc") as ds:
        assert ds.attrs["complete"] == "true" and int(ds.sel(L=12).n_realisations.squeeze()) == 70


def test_a_sweep_command_reads_and_plans_its_file_once(tmp_path, monkeypatch):
    """``python -m pipeline sweep X``: the file is read and validated once and planned once (with
    accuracy targets: once, and once more per added round), the run is handed both; counted by
    wrapping the functions every reader and planner goes through."""
    import importlib

    from pipeline import spec as spec_module

    calls = {"parse": 0, "plan": 0}
    parse, plan = spec_module.parse_sweep, plan_module.plan_sweep

    def counting_parse(*a, **k):
        calls["parse"] += 1
        return parse(*a, **k)

    def counting_plan(*a, **k):
        calls["plan"] += 1
        return plan(*a, **k)

    monkeypatch.setattr(spec_module, "parse_sweep", counting_parse)
    for module in ("pipeline.plan", "pipeline.api", "pipeline.cli.sweep", "pipeline.run", "pipeline.dataset"):
        if hasattr(importlib.import_module(module), "plan_sweep"):
            monkeypatch.setattr(sys.modules[module], "plan_sweep", counting_plan)
    assert sweep_command(str(TINY), out=str(tmp_path / "d"), scheduler="sync", report=False,
                         progress=False) == ExitStatus.OK
    assert calls == {"parse": 1, "plan": 1}
    # the rerun is current: read and planned once again, nothing run
    calls.update(parse=0, plan=0)
    assert sweep_command(str(TINY), out=str(tmp_path / "d"), scheduler="sync", report=False,
                         progress=False) == ExitStatus.OK
    assert calls == {"parse": 1, "plan": 1}
