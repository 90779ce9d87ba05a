"""A sweep with q-model and continuum entries end to end: dataset labels, the comparison scene
(issue: continuum model)."""

import json
from pathlib import Path

import numpy as np
import pytest
import xarray as xr
import yaml

from pipeline.analysis.scenes import analyse
from pipeline.plan import PlanError, plan_sweep
from pipeline.cli.sweep import sweep_command
from pipeline.errors import ExitStatus
from pipeline.spec import parse_sweep

TINY = Path(__file__).parents[1] / "data" / "tiny.yaml"


def _spec(**changes):
    d = yaml.safe_load(TINY.read_text())
    d.update(name="cont", axes={"lattice": ["chain"], "L": [8, 12, 16], "boundary": ["absorbing"],
                                "q_dist": ["uniform", {"model": "continuum", "noise": "white", "sigma": 1.0},
                                           {"model": "continuum", "noise": "conserved", "sigma": 0.2887}]},
             realisations=96, depths={"max": 9, "unit": "L2", "points": 12},
             window={"start": "auto", "length": 2, "unit": "L2", "points": 12},
             scenes={"fig2_profile": {"method": "monte_carlo"}, "continuum_vs_qmodel": {"method": "monte_carlo"}})
    d.update(changes)
    return d


def test_continuum_and_qmodel_share_one_dataset_and_the_comparison_scene(tmp_path):
    f = tmp_path / "cont.yaml"
    f.write_text(yaml.safe_dump(_spec()))
    assert sweep_command(str(f), out=str(tmp_path / "d"), scheduler="sync", report=True,
                         report_dir=str(tmp_path / "rep"), progress=False) == ExitStatus.OK
    ds = xr.open_dataset(tmp_path / "d" / "cont" / "dataset.nc")
    labels = list(ds.q_dist.values)
    assert labels == ["uniform", "EW-white(sigma=1)", "EW-conserved(sigma=0.2887)"]
    assert list(ds.model.values) == ["qmodel", "continuum", "continuum"]
    assert json.loads(str(ds.continuum_noise.values[1]))["kind"] == "white"
    c = ds.sel(q_dist="EW-white(sigma=1)", L=12, lattice="chain", boundary="absorbing", w0=1.0)
    assert int(c.n_realisations) == 96 and np.isfinite(c.realisation_mean_sq).all()
    (r,) = analyse(ds, ["continuum_vs_qmodel"])
    assert r.missing is None
    names = [row.quantity for row in r.rows]
    for lab in labels:
        assert any("zeta from the width^2" in n and lab in n for n in names)
    # the additive noise's simulated variances agree with its mode sums
    checks = [row for row in r.rows if "mode sum" in row.quantity]
    assert checks and all(abs(row.deviation) < 4 for row in checks)
    assert any("ratio to the q-model" in n for n in names)
    assert "EW-white(sigma=1)" in r.reading and "EW-conserved" in r.reading
    assert (tmp_path / "rep" / "continuum_vs_qmodel.png").exists()


def test_the_exact_method_is_refused_for_continuum_points():
    d = _spec(scenes={"fig2_profile": {"method": "exact"}})
    with pytest.raises(PlanError, match="continuum points are simulated"):
        plan_sweep(parse_sweep(d, "x.yaml"))
