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
