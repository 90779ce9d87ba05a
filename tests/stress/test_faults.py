"""Faults survived, nothing lost (issue: reliability).

Each test breaks a real sweep (process killed, worker killed, task files damaged, two sweeps
at once, a file-size limit standing in for a full disk) and then checks the invariant the
user relies on: a rerun completes, its dataset equals an undisturbed run's bit for bit, and no
half-written file is ever taken for a finished one.  The ``stress``-marked variant repeats the
kill many times; the default run keeps short versions of each.
"""

import os
import resource
import shutil
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

from pipeline.plan import plan_sweep
from pipeline.run import run_in_memory
from pipeline.store import write_netcdf
from pipeline.cli.sweep import sweep_command
from pipeline.errors import ExitStatus
from pipeline.spec import load_sweep
from pipeline.store import TaskFileInvalid, read_task
from tests.conftest import dask_processes

ROOT = Path(__file__).parents[2]
TINY = ROOT / "tests" / "data" / "tiny.yaml"
ENV = {**os.environ, "PYTHONPATH": str(ROOT)}


def _spec(tmp_path, name, L=160, blocks=16, **changes):
    d = yaml.safe_load(TINY.read_text())
    d.update(name=name, axes={"lattice": ["chain"], "L": [L], "boundary": ["absorbing"]},
             realisations=32 * blocks, task_seconds=1e-6,
             scenes={"fig3_transient": {"method": "monte_carlo"}, "fig2_profile": {"method": "monte_carlo"}})
    d.update(changes)
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(d))
    return f


def _cmd(spec, out, *extra):
    return [sys.executable, "-m", "pipeline", "sweep", str(spec), "--out", str(out), "--no-report",
            "--no-progress", *extra]


def _data(path):
    with xr.open_dataset(path) as ds:
        return ds.load().drop_attrs()


def _reference(tmp_path, spec):
    """The undisturbed run's dataset, computed in this process (the same numbers as a Dask run,
    tests/test_run.py::test_in_memory_run_equals_the_dask_run), through a file like the others."""
    path = tmp_path / "reference.nc"
    write_netcdf(run_in_memory(plan_sweep(load_sweep(spec)[0])), path)
    return _data(path)


def _finished_files_are_whole(spec, out):
    """Every task file present under its final name opens, passes its checksums and carries
    its own task's hash; returns how many there are."""
    plan = plan_sweep(load_sweep(spec)[0])
    task_dir = Path(out) / plan.sweep.name / "tasks"
    n = 0
    for t in plan.tasks:
        path = task_dir / t.filename
        if path.exists():
            read_task(path, t.hash)  # raises TaskFileInvalid otherwise
            n += 1
    return n, len(plan.tasks)


def _wait_for_files(task_dir, at_least, timeout=120):
    deadline = time.time() + timeout
    while time.time() < deadline:
        if len(list(task_dir.glob("task-*.nc"))) >= at_least:
            return True
        time.sleep(0.02)
    return False


@pytest.mark.stress  # the default run keeps one kill: tests/test_run.py::test_resume_after_sigkill_is_bit_identical
@pytest.mark.parametrize("kills", [8])
def test_sigkill_at_random_moments_loses_nothing(tmp_path, kills):
    spec = _spec(tmp_path, "killed")
    out = tmp_path / "a"
    task_dir = out / "killed" / "tasks"
    rng = np.random.default_rng(2026)
    history = []
    for k in range(kills):
        before = len(list(task_dir.glob("task-*.nc"))) if task_dir.exists() else 0
        proc = subprocess.Popen(_cmd(spec, out, "--workers", "2"), env=ENV, start_new_session=True,
                                stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
        _wait_for_files(task_dir, before + 1)
        time.sleep(float(rng.uniform(0.0, 1.5)))
        os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
        done, total = _finished_files_are_whole(spec, out)
        history.append(done)
        if done == total:
            break
        assert not (out / "killed" / "dataset.nc").exists()
    assert subprocess.run(_cmd(spec, out, "--workers", "2"), env=ENV, capture_output=True).returncode == 0
    assert not list(out.rglob("*.tmp")), "a temporary file survived the rerun"
    assert history[0] < _finished_files_are_whole(spec, out)[1], "no kill landed mid-sweep"
    xr.testing.assert_equal(_reference(tmp_path, spec), _data(out / "killed" / "dataset.nc"))


def test_a_worker_killed_mid_task_is_rescheduled(tmp_path):
    spec = _spec(tmp_path, "workerdeath", L=120, blocks=8)
    # no nanny: a killed worker stays dead, so its task must move to the other one
    with dask_processes(tmp_path, ENV, workers=2, nanny=False) as (address, workers):
        status = {}
        out = tmp_path / "d"
        th = threading.Thread(target=lambda: status.setdefault(
            "rc", sweep_command(str(spec), out=str(out), scheduler=address, report=False, progress=False)))
        th.start()
        assert _wait_for_files(out / "workerdeath" / "tasks", 2)
        workers[0].send_signal(signal.SIGKILL)
        workers[0].wait()
        th.join(timeout=300)
        assert status.get("rc") == ExitStatus.OK
        done, total = _finished_files_are_whole(spec, out)
        assert done == total
        xr.testing.assert_equal(_reference(tmp_path, spec), _data(out / "workerdeath" / "dataset.nc"))


def _first_task(spec, out):
    plan = plan_sweep(load_sweep(spec)[0])
    return plan, Path(out) / plan.sweep.name / "tasks"


def test_damaged_or_misplaced_task_files_are_recomputed_never_merged(tmp_path, capsys):
    spec = _spec(tmp_path, "damaged", L=24, blocks=4)
    out = tmp_path / "d"
    assert sweep_command(str(spec), out=str(out), workers=1, report=False, progress=False) == ExitStatus.OK
    ref = _data(out / "damaged" / "dataset.nc")
    plan, task_dir = _first_task(spec, out)
    a, b, c = (task_dir / t.filename for t in plan.tasks[:3])
    raw = bytearray(a.read_bytes())
    noise = np.random.default_rng(1).integers(0, 256, len(raw) // 2, dtype=np.uint8).tobytes()
    raw[len(raw) // 4: len(raw) // 4 + len(noise)] = noise  # scribble over the middle half
    a.write_bytes(bytes(raw))
    shutil.copyfile(c, b)  # a whole, valid file under another task's name
    for path, t in ((a, plan.tasks[0]), (b, plan.tasks[1])):
        with pytest.raises(TaskFileInvalid):
            read_task(path, t.hash)
    capsys.readouterr()
    # the dataset, built before the damage, is still current: a rerun leaves it alone ...
    assert sweep_command(str(spec), out=str(out), workers=1, report=False, progress=False) == ExitStatus.OK
    assert "is current" in capsys.readouterr().out
    # ... and when it has to be rebuilt (here: removed), the damaged files are found and recomputed
    (out / "damaged" / "dataset.nc").unlink()
    assert sweep_command(str(spec), out=str(out), workers=1, report=False, progress=False) == ExitStatus.OK
    text = capsys.readouterr().out
    assert "2 to run" in text and "does not match" in text
    xr.testing.assert_equal(ref, _data(out / "damaged" / "dataset.nc"))
    # a task file deleted (to have it recomputed) makes the dataset not current
    (task_dir / plan.tasks[2].filename).unlink()
    assert sweep_command(str(spec), out=str(out), workers=1, report=False, progress=False) == ExitStatus.OK
    assert "1 to run" in capsys.readouterr().out


def test_two_sweeps_at_once_never_interleave(tmp_path):
    spec = _spec(tmp_path, "twice", L=64, blocks=4)
    out = tmp_path / "d"
    procs = [subprocess.Popen(_cmd(spec, out, "--workers", "1"), env=ENV, stdout=subprocess.PIPE,
                              stderr=subprocess.PIPE, text=True) for _ in range(2)]
    results = [(p.wait(timeout=300), p.stderr.read()) for p in procs]
    codes = sorted(rc for rc, _ in results)
    assert codes == [ExitStatus.OK, ExitStatus.BUSY], results
    assert any("another sweep is writing" in err for rc, err in results if rc == ExitStatus.BUSY)
    xr.testing.assert_equal(_reference(tmp_path, spec), _data(out / "twice" / "dataset.nc"))


def _limit_file_size(limit):
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)  # a write past the limit then fails (EFBIG)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, limit))
    return apply


def test_a_full_disk_is_a_clear_error_and_leaves_nothing_that_looks_complete(tmp_path):
    """A file-size limit (RLIMIT_FSIZE) makes every write past it fail as a full disk does."""
    spec = _spec(tmp_path, "full", L=24, blocks=4)
    out = tmp_path / "d"
    r = subprocess.run(_cmd(spec, out, "--workers", "1"), env=ENV, capture_output=True, text=True,
                       preexec_fn=_limit_file_size(4096), timeout=300)
    assert r.returncode != 0
    assert "cannot write" in r.stderr and "dataset.nc" in r.stderr, r.stderr[-2000:]
    assert "Traceback" not in r.stderr.split("error: cannot write")[-1]
    assert not list(out.rglob("*.tmp"))
    # provenance runs `git status` under the same limit: it must not leave a truncated lock
    assert not (ROOT / ".git" / "index.lock").exists(), "git's index.lock left in the repository"
    ds_path = out / "full" / "dataset.nc"
    if ds_path.exists():
        with xr.open_dataset(ds_path) as ds:
            assert ds.attrs["complete"] == "false"
    assert _finished_files_are_whole(spec, out)[0] == 0
    assert subprocess.run(_cmd(spec, out, "--workers", "1"), env=ENV, capture_output=True).returncode == 0
    xr.testing.assert_equal(_reference(tmp_path, spec), _data(ds_path))


# --- second round: signals, a lost scheduler, a worker over its memory limit ------------------

def _interrupt(spec, out, sig, group):
    """Start the sweep, wait for two more finished task files, send ``sig`` (to the whole process
    group, as a terminal's Ctrl-C does, or to the main process only); (status, stderr)."""
    task_dir = out / load_sweep(spec)[0].name / "tasks"
    before = len(list(task_dir.glob("task-*.nc"))) if task_dir.exists() else 0
    # SIGINT at its default in the sweep, as a shell gives a foreground command: a test run started
    # in the background of a non-interactive shell inherits SIGINT ignored, and Python then keeps it so
    proc = subprocess.Popen(_cmd(spec, out, "--workers", "2"), env=ENV, start_new_session=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL),
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    assert _wait_for_files(task_dir, before + 2)
    children = _descendants(proc.pid)
    (os.killpg if group else os.kill)(proc.pid, sig)
    err = proc.communicate(timeout=120)[1]
    return proc.returncode, err, children


def _descendants(pid):
    out = subprocess.run(["ps", "-o", "pid=", "--ppid", str(pid)], capture_output=True, text=True).stdout.split()
    return [int(c) for c in out] + [g for c in out for g in _descendants(int(c))]


def _alive(pid):
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    with open(f"/proc/{pid}/stat") as f:  # a zombie is dead
        return f.read().split()[2] != "Z"


def test_interrupts_stop_cleanly_and_a_rerun_resumes_bit_for_bit(tmp_path):
    """Ctrl-C (SIGINT to the whole process group, as a terminal sends it), then SIGTERM to the
    sweep alone during the resumed run: each exits 130 / 143 with one line, no traceback, no
    temporary file, no worker left; the third run completes equal to an undisturbed one."""
    spec = _spec(tmp_path, "stopped", L=160, blocks=24)
    out = tmp_path / "a"
    kept_before = 0
    for sig, group, status in [(signal.SIGINT, True, 130), (signal.SIGTERM, False, 143)]:
        rc, err, children = _interrupt(spec, out, sig, group)
        assert rc == status, (sig, rc, err)
        assert "Traceback" not in err, err
        assert err.strip().splitlines()[-1].startswith("interrupted: "), err
        assert err.strip().endswith("tasks kept; rerun to resume"), err
        kept, total = _finished_files_are_whole(spec, out)
        assert kept_before < kept < total, (sig, kept_before, kept, total, err)
        kept_before = kept
        assert not list(out.rglob("*.tmp")), "a temporary file survived the interrupt"
        assert not (out / "stopped" / "dataset.nc").exists()
        assert children, "the sweep started no worker process"
        deadline = time.time() + 10
        while any(_alive(c) for c in children) and time.time() < deadline:
            time.sleep(0.1)
        assert not [c for c in children if _alive(c)], "worker processes outlived the interrupted sweep"
    r = subprocess.run(_cmd(spec, out, "--workers", "2"), env=ENV, capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert f"({kept} already done" in r.stdout, r.stdout
    xr.testing.assert_equal(_reference(tmp_path, spec), _data(out / "stopped" / "dataset.nc"))


@pytest.mark.parametrize("lose", ["scheduler", "every-worker"])
def test_a_lost_scheduler_or_cluster_ends_the_sweep_and_a_new_one_resumes(tmp_path, capsys, lose):
    spec = _spec(tmp_path, "lost", L=160, blocks=16)
    out = tmp_path / "d"
    with dask_processes(tmp_path, ENV, workers=2, nanny=False) as (address, procs):
        status = {}
        th = threading.Thread(target=lambda: status.setdefault("rc", sweep_command(
            str(spec), out=str(out), scheduler=address, report=False, progress=False, lost_timeout=4)))
        th.start()
        assert _wait_for_files(out / "lost" / "tasks", 2)
        t0 = time.monotonic()
        for p in ([procs.scheduler] if lose == "scheduler" else procs):
            p.send_signal(signal.SIGKILL)
            p.wait()
        th.join(timeout=60)
        assert not th.is_alive(), "the sweep did not give up within a bounded time"
        waited = time.monotonic() - t0
    assert status["rc"] == ExitStatus.SCHEDULER
    err = capsys.readouterr().err
    # every worker gone: caught as the cluster being empty, or as a finished task whose result
    # died with its worker; either way within the 4 s asked for, and said so
    assert ("lost the connection" in err) if lose == "scheduler" else ("no worker" in err and " 4 s" in err), err
    assert "are kept" in err and "Traceback" not in err
    assert waited < (10 if lose == "scheduler" else 4 + 15), waited
    kept, total = _finished_files_are_whole(spec, out)
    assert kept < total
    assert not (out / "lost" / "dataset.nc").exists()
    (tmp_path / "new").mkdir()
    with dask_processes(tmp_path / "new", ENV, workers=2) as (address, _):
        assert sweep_command(str(spec), out=str(out), scheduler=address, report=False, progress=False) == ExitStatus.OK
    assert not list(out.rglob("*.tmp"))
    xr.testing.assert_equal(_reference(tmp_path, spec), _data(out / "lost" / "dataset.nc"))


def test_a_task_over_the_worker_memory_limit_is_reported_and_the_rest_completes(tmp_path):
    """L = 10^6 needs ~0.7 GB per block of 32 realisations; the workers get 400 MiB."""
    d = yaml.safe_load(TINY.read_text())
    d.update(name="oom", axes={"lattice": ["chain"], "L": [8, 1_000_000], "boundary": ["absorbing"]},
             realisations=32, depths={"max": 40, "unit": "layers", "points": 4}, task_seconds=1e-6,
             scenes={"fig3_transient": {"method": "monte_carlo"}})
    d.pop("window", None)
    spec = tmp_path / "oom.yaml"
    spec.write_text(yaml.safe_dump(d))
    out = tmp_path / "o"
    r = subprocess.run(_cmd(spec, out, "--workers", "1", "--worker-memory", "400MiB"), env=ENV,
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == ExitStatus.TASKS_FAILED, r.stderr[-3000:]
    lines = [ln for ln in r.stderr.splitlines() if "L=1000000" in ln]
    assert lines and all("every worker that ran it died (memory limit per worker: 0.391 GiB)" in ln
                         for ln in lines), r.stderr[-3000:]
    assert "realisations [0, 32)" in r.stderr
    with xr.open_dataset(out / "oom" / "dataset.nc") as ds:
        assert ds.attrs["complete"] == "false" and "L=1000000" in ds.attrs["incomplete_points"]
        small = ds.sel(L=8).squeeze()
        assert int(small.n_realisations) == 32 and np.isfinite(small.mean_weight).any()
        assert int(ds.sel(L=1_000_000).squeeze().n_realisations) == 0
