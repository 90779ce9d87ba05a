"""Nothing mixed, overwritten or lost (third round of hostile cases): datasets that combine,
task folders read at their current version, reports that stay in the folder named, and accepted
input that neither hangs nor gives wrong numbers.  Each case names the behaviour it checks."""

import json
import os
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
    spec = _tiny(name=name, axes={"lattice": ["chain"], "L": [6, 8], "boundary": ["absorbing"]}, realisations=32,
                 scenes={"fig3_transient": {"method": "monte_carlo"}}, **changes)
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
