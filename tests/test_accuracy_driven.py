"""Accuracy-driven sweeps (issue: run time against error): rounds of realisations until the
scenes' target standard errors are met, or the budget is spent."""

import json
from pathlib import Path

import xarray as xr
import yaml

from pipeline.cli.sweep import EXIT_OK, sweep_command
from pipeline.spec import SpecError, parse_sweep

TINY = Path(__file__).parent / "data" / "tiny.yaml"


def _spec(tmp_path, name, targets, budget=None):
    d = yaml.safe_load(TINY.read_text())
    d.update(name=name, axes={"lattice": ["chain"], "L": [8, 12], "boundary": ["absorbing"]},
             realisations=32, task_seconds=1e-6,
             window={"start": "auto", "length": 2, "unit": "L2", "points": 12},
             scenes={"fig2_profile": {"method": "monte_carlo", "targets": targets}})
    if budget:
        d["budget"] = budget
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(d))
    return f


def _accuracy(tmp_path, name):
    with xr.open_dataset(tmp_path / "d" / name / "dataset.nc") as ds:
        return json.loads(ds.attrs["accuracy"])


def test_rounds_stop_once_the_target_is_met(tmp_path, capsys):
    f = _spec(tmp_path, "goal", {"b": 0.02})
    # the sync scheduler: the same files and rounds, without starting a cluster per round
    assert sweep_command(str(f), out=str(tmp_path / "d"), scheduler="sync", report=True,
                         report_dir=str(tmp_path / "rep"), progress=False) == EXIT_OK
    acc = _accuracy(tmp_path, "goal")
    assert acc["status"] == "targets met"
    errs = [r["achieved"]["fig2_profile"]["b"] for r in acc["rounds"]]
    assert errs[-1] <= 0.02 and all(e > 0.02 for e in errs[:-1])  # stopped at the first round that met it
    assert len(acc["rounds"]) >= 2  # 32 realisations were not enough
    # not long after: the last round was sized by the R^(-1/2) law, so it overshoots modestly
    assert errs[-1] > 0.02 / 2.5
    # later rounds reused the earlier blocks
    assert "already done" in capsys.readouterr().out
    assert "Accuracy-driven run" in (tmp_path / "rep" / "index.html").read_text()


def test_an_unreachable_target_reports_the_budget_exhausted(tmp_path):
    f = _spec(tmp_path, "broke", {"b": 1e-5}, budget={"site_updates": 4e6})
    assert sweep_command(str(f), out=str(tmp_path / "d"), scheduler="sync", report=False,
                         progress=False) == EXIT_OK
    acc = _accuracy(tmp_path, "broke")
    assert acc["status"] == "budget exhausted"
    spent = [r["site_updates"] for r in acc["rounds"]]
    assert spent[-1] <= 4e6 and spent == sorted(spent) and len(spent) >= 2
    assert acc["rounds"][-1]["achieved"]["fig2_profile"]["b"] > 1e-5


def test_targets_are_validated():
    d = yaml.safe_load(TINY.read_text())
    for scenes, budget, frag in (
            ({"fig2_profile": {"targets": {"zeta": 0.1}}}, None, "unknown quantity 'zeta'"),
            ({"fig2_profile": {"targets": {"b": -1.0}}}, None, "must be > 0"),
            ({"fig2_profile": {"method": "exact", "targets": {"b": 0.1}}}, None, "targets need Monte Carlo"),
            ({"fig2_profile": {}}, {"cpu_seconds": 10}, "no scene has targets"),
            ({"fig2_profile": {"targets": {"b": 0.1}}}, {"cpu_seconds": 1, "site_updates": 5}, "exactly one")):
        d2 = dict(d, scenes=scenes)
        if budget:
            d2["budget"] = budget
        try:
            parse_sweep(d2, "t.yaml")
        except SpecError as e:
            assert frag in str(e), str(e)
        else:
            raise AssertionError(f"accepted {scenes} {budget}")
