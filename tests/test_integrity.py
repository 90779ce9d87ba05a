"""Nothing mixed, overwritten or lost (third round of hostile cases): datasets that combine,
task folders read at their current version, reports that stay in the folder named, and accepted
input that neither hangs nor gives wrong numbers.  Each case names the behaviour it checks."""

import json
import os
import re
import stat
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

import pipeline
from pipeline.errors import InputError
from pipeline.spec import load_sweep

ROOT = Path(__file__).resolve().parents[1]


def _shipped(shipped: str, **changes) -> dict:
    """A shipped sweep's content with some sections changed (smaller sizes for the suite)."""
    _, text = load_sweep(shipped)
    spec = yaml.safe_load(text)
    for key, value in changes.items():
        if isinstance(value, dict) and isinstance(spec.get(key), dict):
            spec[key] = {**spec[key], **value}
        else:
            spec[key] = value
    return spec


@pytest.fixture(scope="module")
def shipped_datasets():
    """Shipped sweeps of different lattices, sizes and depth schedules (shrunk), and a chain sweep
    that shares one point of smoke's with other realisations."""
    smoke = pipeline.run_sweep(_shipped("smoke", axes={"L": [8, 12]}, realisations=64))
    box = pipeline.run_sweep(_shipped("d2_box", axes={"L": [4, 6]}, scenes={
        "fig2_profile": {"method": "exact"}, "fig3_transient": {"method": "exact"}}))
    hcp = pipeline.run_sweep(_shipped("hcp", axes={"L": [4, 5]}, realisations=32, scenes={
        "fig3_transient": {"method": "monte_carlo"}, "fig5_distribution": {"method": "monte_carlo"}},
        histogram={"bins": 24, "v_max": 4.0}))
    shared = pipeline.run_sweep(_shipped("smoke", name="shared", seed=99, axes={"L": [12, 20]}, realisations=32,
                                         depths={"max": 3, "points": 12}))
    return {"smoke": smoke, "d2_box": box, "hcp": hcp, "shared": shared}


def _same_point(original: xr.Dataset, combined: xr.Dataset, sweep: str, where: dict) -> None:
    a = pipeline.point(original, **where)
    b = pipeline.point(combined, sweep=sweep, **where)
    for name in list(a.data_vars) + [c for c in a.coords if c not in a.dims]:
        x, y = np.asarray(a[name].values), np.asarray(b[name].values)
        assert x.shape == y.shape, (sweep, where, name, x.shape, y.shape)
        if x.dtype.kind in "fc":
            np.testing.assert_array_equal(x, y, err_msg=f"{sweep} {where} {name}")
        else:
            assert (x.astype(str) == y.astype(str)).all(), (sweep, where, name)


@pytest.mark.parametrize("pair", [("smoke", "d2_box"), ("smoke", "hcp"), ("d2_box", "hcp"), ("smoke", "shared")])
def test_combine_joins_any_two_sweeps_and_point_gives_each_back(shipped_datasets, pair):
    """Different lattices (d = 1 and 2: the bead positions have one or two axes), sizes, depth
    schedules, histograms (or none) and one point (chain L = 12) in both with other realisations:
    ``combine`` joins them, and ``point(..., sweep=)`` of the result is each sweep's own point,
    variable for variable."""
    a, b = (shipped_datasets[k] for k in pair)
    c = pipeline.combine([a, b])
    assert list(c.sweep.values) == list(pair)
    for name, ds in zip(pair, (a, b)):
        for lat in ds.lattice.values:
            for L in ds.L.values:
                for bd in ds.boundary.values:
                    where = dict(lattice=str(lat), L=int(L), boundary=str(bd))
                    if int(ds.n_realisations.sel(lattice=lat, L=L, boundary=bd).max()) == 0 and not any(
                            v.startswith("exact_") and np.isfinite(ds[v].sel(lattice=lat, L=L, boundary=bd)).any()
                            for v in ds.data_vars):
                        continue  # not computed in that sweep
                    _same_point(ds, c, name, where)
    with pytest.raises(InputError, match=r"sweep: this dataset combines 2 sweeps; give one of"):
        pipeline.point(c, L=int(a.L.values[0]), lattice=str(a.lattice.values[0]), boundary="absorbing")


def test_combine_and_point_refuse_what_is_not_a_sweep_dataset():
    with pytest.raises(InputError, match="not a q-model sweep dataset"):
        pipeline.combine([xr.Dataset()])
    with pytest.raises(InputError, match="point: not a q-model sweep dataset"):
        pipeline.point(xr.Dataset())
    with pytest.raises(InputError, match="an xarray.Dataset"):
        pipeline.point({"L": 3})


def _tiny(**changes) -> dict:
    spec = yaml.safe_load((ROOT / "tests" / "data" / "tiny.yaml").read_text())
    spec.update(changes)
    return spec


def test_open_tasks_reads_the_current_version_after_replace(tmp_path):
    """``--replace`` (L up to 48, then up to 40): the folder's current version is the second, so
    ``open_tasks`` reads L = 16 ... 40 only (the first version's L = 48 files stay on disk), and the
    dataset's history says that a dataset was replaced."""
    first = _tiny(name="resume", axes={"lattice": ["chain"], "L": [16, 48], "boundary": ["absorbing"]},
                  realisations=32, depths={"max": 1, "unit": "L2", "points": 4},
                  window={"start": 0.5, "length": 0.25, "unit": "L2", "points": 2},
                  scenes={"fig3_transient": {"method": "monte_carlo"}})
    pipeline.run_sweep(first, out=tmp_path, scheduler="sync")
    second = {**first, "axes": {**first["axes"], "L": [16, 40]}}
    with pytest.raises(InputError, match="another version"):
        pipeline.run_sweep(second, out=tmp_path, scheduler="sync")
    ds = pipeline.run_sweep(second, out=tmp_path, scheduler="sync", replace=True)
    assert sorted(pipeline.open_tasks(tmp_path / "resume").L.values) == [16, 40]
    assert sorted(pipeline.open_tasks(tmp_path / "resume", every_version=True).L.values) == [16, 40, 48]
    history = ds.attrs["history"].splitlines()
    assert len(history) == 3 and "replaced: the dataset of sweep hash" in history[1], history


def _write_tiny(tmp_path, name="my", **changes) -> Path:
    spec = _tiny(**{"name": name, "axes": {"lattice": ["chain"], "L": [6, 8], "boundary": ["absorbing"]},
                    "realisations": 32, "scenes": {"fig3_transient": {"method": "monte_carlo"}}, **changes})
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(spec))
    return f


def test_a_report_of_another_dataset_is_never_replaced_without_replace(tmp_path, monkeypatch, capsys):
    """``sweep my.yaml --out data`` then ``--out data_ext``: the second would write the same
    default report folder, which holds the first dataset's report: refused before anything runs
    (exit 2, nothing written), unless ``--replace``; likewise ``report`` and ``pipeline.report``."""
    from pipeline.cli import main

    monkeypatch.chdir(tmp_path)
    f = _write_tiny(tmp_path)
    assert main(["sweep", str(f), "--out", "data", "--scheduler", "sync", "--no-progress"]) == 0
    index = tmp_path / "reports" / "my" / "index.html"
    before = index.read_bytes()
    capsys.readouterr()
    assert main(["sweep", str(f), "--out", "data_ext", "--scheduler", "sync", "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert "reports/my holds the report of another dataset" in err and "data/my/dataset.nc" in err, err
    assert not (tmp_path / "data_ext").exists() and index.read_bytes() == before
    # the same dataset again: its own report, rebuilt or current
    assert main(["sweep", str(f), "--out", "data", "--scheduler", "sync", "--no-progress"]) == 0
    assert main(["sweep", str(f), "--out", "data_ext", "--scheduler", "sync", "--no-progress", "--no-report"]) == 0
    assert main(["report", "data_ext/my/dataset.nc"]) == 2
    assert main(["report", "data_ext/my/dataset.nc", "--out", "reports/ext"]) == 0
    ds = pipeline.load_dataset("data_ext/my/dataset.nc")
    with pytest.raises(InputError, match="holds the report of another dataset"):
        pipeline.report(ds, "reports/my")
    assert main(["report", "data_ext/my/dataset.nc", "--replace"]) == 0
    assert index.read_bytes() != before


@pytest.mark.parametrize("name", ["/srv/elsewhere", "../../x", "a/b", ".hidden"])
def test_a_dataset_names_no_folder_outside_reports(tmp_path, monkeypatch, capsys, name):
    """A dataset whose ``sweep_name`` attribute is a path: ``report e.nc`` refuses it (exit 2,
    naming the attribute), and writes nothing anywhere."""
    from pipeline.cli import main

    monkeypatch.chdir(tmp_path)
    f = _write_tiny(tmp_path)
    assert main(["sweep", str(f), "--out", "data", "--scheduler", "sync", "--no-progress", "--no-report"]) == 0
    ds = xr.load_dataset("data/my/dataset.nc")
    ds.attrs["sweep_name"] = name
    ds.to_netcdf(tmp_path / "e.nc")
    capsys.readouterr()
    assert main(["report", str(tmp_path / "e.nc")]) == 2
    err = capsys.readouterr().err
    assert "sweep_name" in err and "not a plain name" in err, err
    assert not (tmp_path / "reports").exists() and not Path("/srv/elsewhere/index.html").exists()
    assert not (tmp_path.parent / "x").exists()


@pytest.mark.parametrize("kind", ["fifo", "chardev"])
def test_exact_json_never_replaces_a_fifo_or_device(tmp_path, capsys, kind):
    from pipeline.cli import main

    if kind == "fifo":
        target = tmp_path / "pipe"
        os.mkfifo(target)
    else:
        target = Path("/dev/null")
    assert main(["exact", "--L", "8", "--json", str(target)]) == 2
    assert "not a regular file" in capsys.readouterr().err
    mode = os.stat(target).st_mode
    assert stat.S_ISFIFO(mode) if kind == "fifo" else stat.S_ISCHR(mode)


_TERMINATED_WHILE_DRAWING = r"""
import os, signal, sys, threading, time
from pathlib import Path
from pipeline.errors import Terminated, install_terminate_handler
from pipeline.reporting import build

build._draw_one = lambda figure: time.sleep(60)  # a figure that is still being drawn when the signal comes
install_terminate_handler()
drawers = build._Drawers(2)
procs = list(drawers.procs)

def group_terminated():  # SIGTERM to the process group: the drawing processes and the command
    time.sleep(1.0)
    for p in procs:
        os.kill(p.pid, signal.SIGTERM)
    os.kill(os.getpid(), signal.SIGTERM)

threading.Thread(target=group_terminated, daemon=True).start()
try:
    with drawers:
        drawers.draw([([{"curves": []}], Path("unused"), {})] * 4)
except Terminated:
    print("terminated", all(not p.is_alive() for p in procs))
"""


def test_sigterm_while_the_report_draws_ends_the_command_at_once(tmp_path):
    """SIGTERM to the process group while figures are drawn (``timeout``, ``kill -- -PGID``,
    Slurm, systemd): the command stops within seconds and leaves no drawing process (a
    ``multiprocessing.Pool`` waited for ever on the lock of its task queue, held by a killed worker)."""
    out = subprocess.run([sys.executable, "-c", _TERMINATED_WHILE_DRAWING], capture_output=True, text=True,
                         timeout=60, cwd=ROOT)
    assert out.stdout.strip() == "terminated True", out.stdout + out.stderr


def _in_unit(ds: xr.Dataset, c: float) -> xr.Dataset:
    """``ds`` as it reads in a unit of weight ``c`` times smaller: every variable scaled by ``c``
    to the power of its weight dimension (its ``units``), the grain weight ``w0`` too."""
    from pipeline.units import registry

    ureg = registry()
    out = ds.copy(deep=True)
    for name in list(out.variables):
        unit = out[name].attrs.get("units")
        if not unit or out[name].dtype.kind != "f":
            continue
        k = ureg(unit).dimensionality.get("[qmodel_weight]", 0)
        if k:
            out[name] = out[name] * c**k if name not in out.indexes else out[name]
            out[name].attrs["units"] = unit
    return out.assign_coords(w0=out.w0 * c)


@pytest.fixture(scope="module")
def unit_weight_dataset():
    return pipeline.run_sweep(_tiny(realisations=64, axes={"lattice": ["chain"], "L": [8, 12],
                                                           "boundary": ["periodic", "absorbing"]}))


@pytest.mark.parametrize("c", [1e-60, 1e50])
def test_the_statistics_scale_exactly_with_w0_over_the_accepted_range(unit_weight_dataset, c):
    """The q-model is linear in w0, so every row of every scene is w0^k times its value at w0 = 1
    (k = 0, 1, 2), and so is its error (to the fits' tolerance), at both ends of the accepted range (at w0 = 1e-90, then
    accepted, the variances' errors underflowed to 0 and the rows read "exact"; at 1e90 they
    overflowed to inf).  ``w0`` beyond the range is refused, naming it."""
    from pipeline.analysis.scenes import analyse
    from pipeline.model import make_lattice
    from pipeline.model.records import check_weights

    check_weights(make_lattice("chain", 12, "absorbing"), c, 3 * 12**2)  # inside the accepted range
    base = {(r.name, row.quantity): row for r in analyse(unit_weight_dataset) for row in r.rows}
    scaled = {(r.name, row.quantity.replace(f"w0 = {c:g}", "w0 = 1")): row
              for r in analyse(_in_unit(unit_weight_dataset, c)) for row in r.rows}
    assert base.keys() == scaled.keys() and len(base) > 20
    for key, a in base.items():
        b = scaled[key]
        k = 0 if a.value == 0 else round(np.log(abs(b.value / a.value)) / np.log(c))
        # to the fits' tolerance: a ten-millionth of the value or a millionth of its standard error
        tol = max(1e-7 * abs(a.value), 1e-6 * a.error if np.isfinite(a.error) else 0.0) * c**k
        assert k in (0, 1, 2) and abs(b.value - a.value * c**k) <= tol, (key, a.value, b.value)
        if np.isfinite(a.error):
            assert b.error == pytest.approx(a.error * c**k, rel=1e-5, abs=0), (key, a.error, b.error)
            assert (b.error == 0) == (a.error == 0), key
        assert b.flagged == a.flagged, key
    for bad in (1e-61, 1e61):
        with pytest.raises(ValueError, match=r"w0: .* outside"):
            check_weights(make_lattice("chain", 12, "absorbing"), bad, 3 * 12**2)


_CACHED_KERNEL = '''
import sys
import pipeline.model.kernel  # hardens Numba's cache loading, as every module with kernels does
from numba import njit
from numba.core.caching import IndexDataCacheFile
assert IndexDataCacheFile._qmodel_hardened

@njit(cache=True)
def twice(x):
    return 2 * x

print(twice(21))
'''


def test_a_corrupt_numba_cache_recompiles(tmp_path):
    """Garbage or empty ``.nbi``/``.nbc`` files under ``NUMBA_CACHE_DIR`` (a full disk, a killed
    writer): the kernels recompile instead of failing with ``UnpicklingError``/``EOFError``."""
    script = tmp_path / "cached.py"
    script.write_text(_CACHED_KERNEL)
    env = dict(os.environ, NUMBA_CACHE_DIR=str(tmp_path / "cache"), PYTHONPATH=str(ROOT))

    def run():
        return subprocess.run([sys.executable, str(script)], capture_output=True, text=True, env=env, timeout=300)

    assert run().stdout.strip() == "42"
    index = list((tmp_path / "cache").rglob("*.nbi"))
    data = list((tmp_path / "cache").rglob("*.nbc"))
    assert index and data
    for corrupt in ((b"garbage\n", b""), (b"", b"\x80\x04garbage"), (b"\x80\x04K\x00.", b"")):
        for f in index:
            f.write_bytes(corrupt[0])
        for f in data:
            f.write_bytes(corrupt[1])
        out = run()
        assert out.returncode == 0 and out.stdout.strip() == "42", out.stderr[-2000:]


@pytest.mark.parametrize("argv,fragment", [
    (["--L", "1000000000"], "stops at 5000 beads"),
    (["--L", "10000000", "--depths", "10"], "stops at 5000 beads"),
    (["--lattice", "box", "--L", "100000"], "stops at 16384 beads"),
])
def test_exact_refuses_a_size_before_allocating_it(capsys, argv, fragment):
    """``exact --L 1e9`` allocated 7.45 GiB and died with MemoryError; ``--L 1e7`` reached 2.1 GB
    before refusing.  Refused from the size alone, at once (exit 2, one line)."""
    import resource

    from pipeline.cli import main

    before = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    assert main(["exact", *argv]) == 2
    err = capsys.readouterr().err
    assert fragment in err and err.count("\n") == 1, err
    assert resource.getrusage(resource.RUSAGE_SELF).ru_maxrss - before < 200_000  # kB: nothing allocated


@pytest.mark.parametrize("depths,fragment", [
    ({"max": 1.0e17, "unit": "L2"}, "depths.max: 1e+17 L2 is 6.4e+18 layers at L = 8"),
    ({"max": 1.0e15, "unit": "L2"}, "depths.max"),
    ({"max": 2.0e13, "unit": "layers"}, "deepest layer a sweep may ask for"),
])
def test_absurd_depths_are_refused_at_planning(tmp_path, capsys, depths, fragment):
    """``depths.max: 1e17`` (units of L^2) overflowed int64 into a traceback; ``1e15`` planned a task
    of 2.9e10 CPU-s without a word.  Both exit 2 naming the field, nothing written."""
    from pipeline.cli import main

    f = tmp_path / "deep.yaml"
    f.write_text(yaml.safe_dump(_tiny(depths={**depths, "points": 12})))
    assert main(["sweep", str(f), "--out", str(tmp_path / "out"), "--dry-run"]) == 2
    assert fragment in capsys.readouterr().err
    assert not (tmp_path / "out").exists()


def test_a_task_beyond_the_planners_limit_is_refused_naming_it():
    from pipeline.errors import PlanError
    from pipeline.plan import MAX_TASK_SECONDS, plan_sweep
    from pipeline.spec import parse_sweep

    # one block of a chain of L = 2000 to 1e5 L^2 layers: ~4e7 CPU-s, that no splitting shortens
    spec = _tiny(axes={"lattice": ["chain"], "L": [2000], "boundary": ["absorbing"]}, realisations=32,
                 depths={"max": 1e5, "unit": "L2", "points": 12}, scenes={"fig1_mean_weight": {"method": "monte_carlo"}})
    with pytest.raises(PlanError, match=re.escape(f"beyond the {MAX_TASK_SECONDS:.0e} a task may take")):
        plan_sweep(parse_sweep(spec))


@pytest.mark.parametrize("call,fragment", [
    (lambda: pipeline.report(xr.Dataset(), "x"), "not a q-model sweep dataset"),
    (lambda: pipeline.run_sweep("smoke", out="o", workers=-1), "workers must be an integer >= 1, got -1"),
    (lambda: pipeline.run_sweep("smoke", workers=0, scheduler="local"), "workers must be"),
    (lambda: pipeline.run_sweep("smoke", memory_limit="lots"), "memory_limit 'lots': not a size"),
    (lambda: pipeline.point(xr.Dataset()), "not a q-model sweep dataset"),
    (lambda: pipeline.simulate(depths=[1e30]), "depths: whole layers"),
    (lambda: pipeline.simulate(depths=[2.5]), "depths: whole layers"),
    (lambda: pipeline.exact(depths=[1e30]), "depths: whole layers"),
    (lambda: pipeline.exact("chain", 10**9), "the exact method stops at 5000"),
])
def test_the_api_checks_what_the_command_line_checks(tmp_path, monkeypatch, call, fragment):
    """Typed errors naming the argument, at once, and nothing written (``workers=-1`` used to wait
    60 s for a worker and raise SchedulerLost; ``report(xr.Dataset())`` wrote a report of "analysis
    failed" pages)."""
    monkeypatch.chdir(tmp_path)
    with pytest.raises(InputError, match=fragment):
        call()
    assert not any(tmp_path.iterdir())


def _tiny_calibration(**kernel):
    c = json.loads((ROOT / "pipeline" / "rates.json").read_text())
    c["kernel"].update(kernel)
    return json.dumps(c)


@pytest.mark.parametrize("content,fragment", [
    (_tiny_calibration(chain=[1]), "kernel.chain = [1] is not an object"),
    (_tiny_calibration(chain={"uniform": {"float64": 5e-324}}), "kernel.chain.uniform.float64 = 5e-324 is not a rate"),
    (_tiny_calibration(chain={"uniform": {"float64": 1e300}}), "is not a rate"),
    ("/dev/zero", "not a regular file"),
    ("fifo", "not a regular file"),
])
def test_an_unusable_calibration_is_refused_in_one_line(tmp_path, content, fragment):
    """``QMODEL_RATES`` naming a calibration with a list for a lattice, a rate of 5e-324, /dev/zero
    (read without bound) or a FIFO (blocked for ever): exit 2, one line, at once."""
    if content == "/dev/zero":
        path = "/dev/zero"
    elif content == "fifo":
        path = str(tmp_path / "fifo")
        os.mkfifo(path)
    else:
        path = str(tmp_path / "rates.json")
        Path(path).write_text(content)
    env = dict(os.environ, QMODEL_RATES=path)
    out = subprocess.run([sys.executable, "-m", "pipeline", "sweep", "smoke", "--dry-run"], capture_output=True,
                         text=True, env=env, timeout=60, cwd=tmp_path)
    assert out.returncode == 2 and fragment in out.stderr and out.stderr.count("\n") == 1, out.stderr
    assert "Traceback" not in out.stderr


@pytest.mark.parametrize("attr,value,fragment", [
    ("schema_version", "abc", "written with dataset schema 'abc'"),
    ("accuracy", "{x", "accuracy attribute '{x' is not the record"),
    ("accuracy", "[1, 2]", "is not the record"),
    ("sweep_name", "\x1b[31mred", "sweep_name '\\x1b[31mred' is not a plain name"),
])
def test_a_crafted_dataset_attribute_is_refused_by_report(tmp_path, monkeypatch, capsys, attr, value, fragment):
    """``schema_version: "abc"`` or ``accuracy: "{x"`` gave a traceback in ``report``; a name with an
    escape sequence reached the terminal.  Exit 2, one line, the value escaped."""
    from pipeline.cli import main

    monkeypatch.chdir(tmp_path)
    f = _write_tiny(tmp_path)
    assert main(["sweep", str(f), "--out", "data", "--scheduler", "sync", "--no-progress", "--no-report"]) == 0
    ds = xr.load_dataset("data/my/dataset.nc")
    ds.attrs[attr] = value
    ds.to_netcdf("e.nc")
    capsys.readouterr()
    assert main(["report", "e.nc", "--out", "rep"]) == 2
    err = capsys.readouterr().err
    assert fragment in err and "\x1b" not in err and err.count("\n") == 1, err
    assert not Path("rep").exists()


@pytest.mark.parametrize("q,fragment", [
    ({"model": "continuum", "noise": "white", "sigma": 1.0e300}, "continuum sigma must lie in"),
    ({"model": "continuum", "noise": "multiplicative", "sigma": 0.4, "step": 1.0e-300}, "step must be finite and >= "),
    ({"model": "continuum", "noise": "ou", "sigma": 1.0, "t_c": 1.0e300}, "t_c must be"),
])
def test_continuum_extremes_are_refused_naming_the_field(q, fragment):
    from pipeline.spec import SpecError, parse_sweep

    with pytest.raises(SpecError, match=fragment):
        parse_sweep(_tiny(axes={"lattice": ["chain"], "L": [8], "boundary": ["absorbing"], "q_dist": [q]}))


def test_an_unreachable_target_with_a_budget_ends_by_the_budget():
    """``targets: {zeta: 1e-300}`` with a budget: the growth factor of an error 1e299 times its
    target overflowed; now the rounds grow by at most 4x and stop at the budget, saying so."""
    from pipeline.accuracy import growth_factor

    assert growth_factor(1e299) == 4.0 and growth_factor(1.5) == pytest.approx(2.7)
    spec = _tiny(axes={"lattice": ["chain"], "L": [6, 8], "boundary": ["absorbing"]}, realisations=32,
                 scenes={"fig4_fluctuations": {"method": "monte_carlo", "targets": {"zeta": 1.0e-300}}},
                 budget={"cpu_seconds": 1.0, "max_rounds": 3})
    acc = json.loads(pipeline.run_sweep(spec).attrs["accuracy"])
    assert acc["status"] in ("budget exhausted", "round limit reached") and len(acc["rounds"]) <= 3


@pytest.mark.parametrize("alpha", [500.0, 1.0e300])
def test_a_huge_dirichlet_alpha_is_reported_promptly(alpha):
    """``alpha: 1e300`` (the fractions are then 1/N: fixed q) left the report computing k^k/(k-1)!
    for ever; ``alpha: 500`` gave fig5 "analysis failed: OverflowError".  P(v) is analysed and its
    Gamma(N alpha) law is drawn without the written-out form."""
    from pipeline.analysis.scenes import analyse

    spec = _tiny(axes={"lattice": ["chain"], "L": [6, 8], "boundary": ["periodic", "absorbing"],
                       "q_dist": [{"name": "dirichlet", "alpha": alpha}]}, realisations=32,
                 scenes={"fig5_distribution": {"method": "monte_carlo"}})
    (fig5,) = analyse(pipeline.run_sweep(spec), ["fig5_distribution"])
    assert fig5.missing is None and fig5.panels
    assert any("Gamma" in c.label for panel in fig5.panels for c in panel["curves"])


def test_a_read_only_tasks_folder_exits_4_before_anything_runs(tmp_path, monkeypatch, capsys):
    """A ``tasks/`` folder that refuses writes (read-only: a bind mount, since root ignores mode
    bits; as another user, its mode): exit 4 with one line naming the folder, no traceback, and
    no task run (it gave exit 1 with a traceback per task, after computing them)."""
    from pipeline.cli import main

    monkeypatch.chdir(tmp_path)
    f = _write_tiny(tmp_path)
    tasks = tmp_path / "data" / "my" / "tasks"
    tasks.mkdir(parents=True)
    if os.geteuid() == 0:
        if subprocess.run(["mount", "--bind", str(tasks), str(tasks)], capture_output=True).returncode != 0:
            pytest.skip("cannot bind-mount a read-only folder here")
        undo = ["umount", str(tasks)]
        subprocess.run(["mount", "-o", "remount,bind,ro", str(tasks)], check=True)
    else:
        tasks.chmod(0o555)
        undo = ["chmod", "755", str(tasks)]
    try:
        capsys.readouterr()
        assert main(["sweep", str(f), "--out", "data", "--scheduler", "sync", "--no-progress"]) == 4
        err = capsys.readouterr().err
        assert "cannot write task files in data/my/tasks: Read-only" in err or "Permission denied" in err, err
        assert "Traceback" not in err
        assert err.count("\n") == 1 and not list(tasks.iterdir())
    finally:
        subprocess.run(undo, check=True)


def test_the_dashboard_link_is_printed_only_where_it_opens(tmp_path):
    """Without bokeh (an optional extra) Dask's dashboard is a page saying it needs bokeh: no link
    is printed then, and the sweep says how to get one; with a scheduler address the link of that
    scheduler is printed where it serves one."""
    import urllib.request

    from pipeline.cluster import connect_client, _has_bokeh
    from tests.conftest import dask_processes

    lines = []
    client, cluster, _ = connect_client(1, None, lines.append)
    try:
        if _has_bokeh():
            assert "dashboard http" in lines[0]
            link = lines[0].rsplit(" ", 1)[1]
            with urllib.request.urlopen(link, timeout=20) as page:
                assert page.status == 200 and b"needs bokeh" not in page.read()
        else:
            assert "no dashboard (it needs bokeh: pip install 'qmodel-pipeline[dashboard]')" in lines[0]
    finally:
        client.close()
        cluster.close()
    with dask_processes(tmp_path, dict(os.environ)) as (address, _):
        lines.clear()
        client, _, _ = connect_client(None, address, lines.append)
        client.close()
    assert lines[0].startswith(f"connected to Dask scheduler {address}")
    assert ("dashboard http" in lines[0]) == _has_bokeh(), lines


def test_crafted_labels_reach_no_csv_cell_as_a_formula_and_no_escape_reaches_the_terminal(tmp_path, monkeypatch,
                                                                                          capsys):
    """A dataset's lattice coordinate ``=cmd|' /C calc'!A0``: no cell of the report's CSV files
    starts with ``=`` (or ``+ - @``); a dataset history holding an escape sequence, quoted in the
    error for another version of the sweep, reaches the terminal escaped."""
    import csv

    from pipeline.cli import main

    monkeypatch.chdir(tmp_path)
    f = _write_tiny(tmp_path, scenes={"fig3_transient": {"method": "monte_carlo"},
                                      "table_scaling": {"method": "monte_carlo"}})
    assert main(["sweep", str(f), "--out", "data", "--scheduler", "sync", "--no-progress", "--no-report"]) == 0
    ds = xr.load_dataset("data/my/dataset.nc")
    evil = "=cmd|' /C calc'!A0"
    ds.assign_coords(lattice=[evil]).to_netcdf("evil.nc")
    assert main(["report", "evil.nc", "--out", "rep"]) == 0
    cells = [c for name in ("tables.csv", "table_scaling_per_L.csv") if (Path("rep") / name).exists()
             for row in csv.reader(open(Path("rep") / name)) for c in row]
    assert any(evil in c for c in cells)
    assert not any(c[:1] in "=+@" and c for c in cells)
    assert not any(c.startswith("-") and not _is_number(c) for c in cells)
    # the history of the folder's dataset, quoted in a refusal
    path = Path("data/my/dataset.nc")
    ds = xr.load_dataset(path)
    ds.attrs["history"] += "\n\x1b]0;pwned\x07\x1b[2J"
    ds.to_netcdf(path)
    g = _write_tiny(tmp_path, realisations=64)
    capsys.readouterr()
    assert main(["sweep", str(g), "--out", "data", "--scheduler", "sync", "--no-progress", "--no-report"]) == 2
    err = capsys.readouterr().err
    assert "another version" in err and "\x1b" not in err and "\x07" not in err and "\\x1b" in err, err


def _is_number(text: str) -> bool:
    try:
        float(text)
        return True
    except ValueError:
        return False


_HUGE_CHAIN = '''
import pipeline
spec = {"name": "wide", "seed": 1, "axes": {"lattice": ["chain"], "L": [100000], "boundary": ["absorbing"]},
        "realisations": 1, "depths": {"max": 64, "unit": "layers", "points": 3},
        "scenes": {"fig1_mean_weight": {"method": "monte_carlo"}, "fig3_transient": {"method": "monte_carlo"}}}
ds = pipeline.run_sweep(spec)
print(int(ds.n_realisations.sum()), float(ds.exact_slowest_mode_depth.max()))
'''


def test_a_wide_absorbing_chain_runs_in_bounded_time():
    """An absorbing chain of L = 10^5 with one realisation: planned in a fraction of a second and
    then stuck for minutes in an eigensolve of the slowest mode, whose closed form is now used;
    the sweep ends well within the bound (seconds)."""
    import math

    out = subprocess.run([sys.executable, "-c", _HUGE_CHAIN], capture_output=True, text=True, timeout=180, cwd=ROOT)
    assert out.returncode == 0, out.stderr[-2000:]
    n, tau = out.stdout.split()
    assert int(n) == 1 and float(tau) == pytest.approx(-1 / math.log(math.cos(math.pi / 200001)), rel=1e-12)


def test_provenance_names_the_code_without_git(tmp_path):
    """Outside a git checkout (a non-editable install) ``git_commit`` is "unknown"; every output
    still names its code: the package version (``source``) and ``code_hash``, the SHA-256 of the
    package's source that the no-op check computes."""
    from pipeline import __version__
    from pipeline.provenance import attrs, code_hash

    a = attrs("t", "c")
    assert a["code_hash"] == code_hash() and len(a["code_hash"]) == 16
    assert a["source"] == f"qmodel-pipeline {__version__}"
    ds = pipeline.run_sweep(_tiny(axes={"lattice": ["chain"], "L": [6], "boundary": ["absorbing"]},
                                  realisations=32, scenes={"fig1_mean_weight": {"method": "monte_carlo"}}))
    assert ds.attrs["code_hash"] == code_hash()
    # a copy of the package outside any checkout: git_commit unknown, code_hash the same
    import shutil

    shutil.copytree(ROOT / "pipeline", tmp_path / "pipeline", ignore=shutil.ignore_patterns("__pycache__"))
    out = subprocess.run([sys.executable, "-c", "from pipeline.provenance import attrs; a = attrs('t', 'c'); "
                          "print(a['git_commit'], a['code_hash'])"], capture_output=True, text=True, cwd=tmp_path,
                         env=dict(os.environ, PYTHONPATH=str(tmp_path)), timeout=120)
    assert out.stdout.split() == ["unknown", code_hash()], out.stdout + out.stderr


def test_two_q_distributions_that_agree_to_six_digits_stay_two_families():
    """Labels were ``%g``: Dirichlet 3.1415926 and 3.1415927 were both ``dirichlet(3.14159)``, one
    ``q_dist`` coordinate for two points (whose task hashes differed), so one point's data stood
    for both.  A label now reads back as its parameter exactly, and the dataset carries the
    parameter itself (``q_dist_parameter``), which the analyses read (fig5's Gamma shape N alpha)."""
    from pipeline.analysis.scenes.fig5_distribution import _gamma_shape_of
    from pipeline.analysis.scenes.points import PointData
    from pipeline.model.qdist import parse_q_dist

    alphas = (3.1415926, 3.1415927)
    ds = pipeline.run_sweep({
        "name": "close", "seed": 3, "realisations": 32,
        "axes": {"lattice": ["chain"], "L": [8], "boundary": ["periodic"],
                 "q_dist": [{"name": "dirichlet", "alpha": a} for a in alphas]},
        "depths": {"max": 16, "unit": "layers", "points": 4},
        "window": {"start": 8, "length": 8, "unit": "layers", "points": 4},
        "scenes": {"fig5_distribution": {"method": "monte_carlo"}}})
    labels = [str(q) for q in ds.q_dist.values]
    assert len(set(labels)) == 2
    assert sorted(parse_q_dist(q).param for q in labels) == list(alphas)
    assert sorted(ds.q_dist_parameter.values.tolist()) == list(alphas)
    h = ds.histogram_counts.squeeze()
    assert not np.array_equal(h.isel(q_dist=0).values, h.isel(q_dist=1).values)  # two points' own draws
    for q in labels:
        p = PointData("chain", 8, "periodic", q, 1.0,
                      ds.sel(q_dist=q, lattice="chain", L=8, boundary="periodic", w0=1.0))
        assert _gamma_shape_of(p) == 2 * parse_q_dist(q).param  # N alpha, N = 2
