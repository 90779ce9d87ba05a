"""The Dask layer (``pipeline.cluster``): when a scheduler counts as left without workers."""

from pathlib import Path

from pipeline.cluster import WorkerWatch


def test_no_worker_for_the_timeout_is_lost():
    w = WorkerWatch(4.0)
    assert not w.lost(0, 2, 0.0) and not w.lost(0, 2, 3.0)
    assert w.lost(0, 2, 4.5)


def test_a_worker_present_or_a_finished_task_restarts_the_clock():
    w = WorkerWatch(4.0)
    assert not w.lost(0, 1, 0.0)
    assert not w.lost(1, None, 3.0)  # present at this poll
    assert not w.lost(0, 1, 5.0) and not w.lost(0, 1, 8.0)
    w.busy()
    assert not w.lost(0, 1, 9.5) and not w.lost(0, 1, 13.0) and w.lost(0, 1, 13.6)


def test_workers_that_joined_and_died_between_polls_are_not_a_lost_cluster():
    """A nanny restarting workers that a task kills: every poll may find none alive, but the
    scheduler's count of workers ever added grows; without a growing count the clock runs."""
    w = WorkerWatch(4.0)
    for k in range(20):  # a new worker every 3 s, never seen alive: 60 s, never lost
        assert not w.lost(0, 1 + k, 3.0 * k), k
    assert not w.lost(0, 20, 61.0) and w.lost(0, 20, 62.5)  # then none joins: lost 4 s later


def test_without_the_event_log_the_count_alone_decides():
    w = WorkerWatch(4.0)
    assert not w.lost(0, None, 0.0) and not w.lost(0, None, 2.0) and w.lost(0, None, 4.1)


def test_the_sweeps_dask_clients_leave_dasks_configuration_alone():
    """Neither a client that could not connect (an address that is none, or no scheduler there)
    nor a private LocalCluster's, once closed, leaves dask's ``scheduler`` set.  One that failed
    used to keep it set until collected, and a later dask computation in the same process
    (``xr.open_mfdataset(...).compute()``) failed with "no Client active"."""
    import dask
    import pytest

    from pipeline.cluster import connect_client, shut_down, connect
    from pipeline.errors import SchedulerLost
    from pipeline.inputs import InputError

    before = dask.config.get("scheduler", None)
    with pytest.raises(InputError):
        connect("garbage")
    with pytest.raises(SchedulerLost):
        connect("tcp://127.0.0.1:9", timeout=0.5)
    assert dask.config.get("scheduler", None) == before
    client, cluster, owned = connect_client(1, "local", log=lambda *_: None)
    try:
        assert client.submit(sum, [1, 2]).result() == 3
    finally:
        shut_down(client, cluster, {}, owned)
    assert dask.config.get("scheduler", None) == before


def test_the_readmes_jobqueue_recipe_runs(tmp_path, monkeypatch):
    """The README's dask-jobqueue recipe, as written but on dask-jobqueue's local job class (each
    "job" a local process) with a tiny sweep and one job: the sweep runs on the jobs' workers and
    gives every point its realisations; the Slurm job script it would submit asks for the memory,
    cores and walltime of the recipe."""
    import re

    import dask_jobqueue
    from dask_jobqueue.local import LocalCluster as LocalJobCluster

    readme = (Path(__file__).parents[1] / "README.md").read_text()
    code = re.search(r"<!-- the test suite runs this recipe[^>]*-->\n```python\n(.*?)```", readme, re.S).group(1)
    assert "SLURMCluster(" in code and "scheduler=client" in code
    args = re.search(r"SLURMCluster\((.*?)\)\n", code, re.S).group(1)
    slurm = eval(f"dask_jobqueue.SLURMCluster({args})")  # the recipe's own arguments
    try:
        script = slurm.job_script()
    finally:
        slurm.close()
    assert "#SBATCH --mem=4G" in script and "#SBATCH -t 02:00:00" in script and "--cpus-per-task=1" in script
    monkeypatch.chdir(tmp_path)
    local = (code.replace("from dask_jobqueue import SLURMCluster",
                          "from dask_jobqueue.local import LocalCluster as SLURMCluster")
             .replace('"sweeps/fig.yaml"', repr(str(Path(__file__).parent / "data" / "tiny.yaml")))
             .replace("jobs=16", "jobs=1").replace(', walltime="02:00:00"', ""))
    scope: dict = {}
    exec(compile(local, "README.md", "exec"), scope)
    assert int(scope["ds"].n_realisations.min()) == 70
    assert (tmp_path / "data" / "tiny" / "dataset.nc").is_file()
    assert LocalJobCluster is not None
