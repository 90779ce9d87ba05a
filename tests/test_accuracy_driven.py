"""Accuracy-driven sweeps (issue: run time against error): rounds of realisations until the
scenes' target standard errors are met, or the budget is spent."""

import json
from pathlib import Path

import xarray as xr
import yaml

from pipeline.cli.sweep import sweep_command
from pipeline.errors import ExitStatus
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
                         report_dir=str(tmp_path / "rep"), progress=False) == ExitStatus.OK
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
                         progress=False) == ExitStatus.OK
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


def test_each_size_grows_by_its_own_rows():
    from pipeline.accuracy import growth_factor, size_factors

    targets = {"fig5_distribution": {"tail_rate": 0.01}}
    by_size = {"fig5_distribution": {"tail_rate": {8: 0.005, 16: 0.02}}}
    assert size_factors(by_size, targets, [8, 16]) == {8: 1.0, 16: 4.0}  # 1.2 x 2^2 = 4.8, capped at 4
    by_size["fig5_distribution"]["tail_rate"][None] = 0.0125  # a fit over both sizes misses too
    f = size_factors(by_size, targets, [8, 16])
    assert f[16] == 4.0 and abs(f[8] - 1.2 * 1.25**2) < 1e-12
    assert growth_factor(1.0) == 1.0 and growth_factor(1.01) == 1.25 and growth_factor(float("inf")) == 2.0


def test_the_budget_cuts_every_size_by_one_power():
    from pipeline.accuracy import grown_realisations, within_budget

    R, cost = {8: 128, 16: 128}, {8: 1.0, 16: 8.0}
    # both sizes at 4x would cost 4x what was spent (900); the limit allows 2x: f^(1/2)
    f, cut = within_budget({8: 4.0, 16: 4.0}, R, cost, spent=900.0, limit=1800.0)
    assert cut and abs(f[8] - 2.0) < 1e-9 and abs(f[16] - 2.0) < 1e-9
    # only the cheap size grows: within the limit, uncut
    f, cut = within_budget({8: 4.0, 16: 1.0}, R, cost, spent=900.0, limit=1800.0)
    assert not cut and f == {8: 4.0, 16: 1.0}
    assert grown_realisations(128, {8: 4.0, 16: 1.0}, False) == {8: 512, 16: 128}
    assert grown_realisations(128, {8: 1.5, 16: 1.5}, False) == 192  # alike: stays an int
    assert grown_realisations({8: 128, 16: 64}, {8: 1.1, 16: 1.0}, True) == {8: 128, 16: 64}  # no block fits


def test_a_size_that_meets_its_target_keeps_its_realisations(tmp_path):
    """P(v)'s tail rate pools sites and layers: at 32 realisations each, L = 16 reaches an error
    that L = 8 needs more realisations for; from then on only L = 8 grows."""
    d = yaml.safe_load(TINY.read_text())
    d.update(name="sizes", axes={"lattice": ["chain"], "L": [8, 16], "boundary": ["absorbing"]},
             realisations=32, task_seconds=1e-6,
             window={"start": "auto", "length": 2, "unit": "L2", "points": 12},
             scenes={"fig5_distribution": {"method": "monte_carlo", "targets": {"tail_rate": 0.02}}})
    f = tmp_path / "sizes.yaml"
    f.write_text(yaml.safe_dump(d))
    assert sweep_command(str(f), out=str(tmp_path / "d"), scheduler="sync", report=False,
                         progress=False) == ExitStatus.OK
    acc = _accuracy(tmp_path, "sizes")
    assert acc["status"] == "targets met"
    rounds = acc["rounds"]
    counts = [{L: (r["realisations"][str(L)] if isinstance(r["realisations"], dict) else r["realisations"])
               for L in (8, 16)} for r in rounds]
    for a, b, r in zip(counts, counts[1:], rounds):
        errs = r["achieved_by_size"]["fig5_distribution"]["tail_rate"]
        for L in (8, 16):  # a size grew exactly where its own rows missed the target
            assert (b[L] > a[L]) == (errs[str(L)] > 0.02), (L, a, b, errs)
    assert counts[-1][8] > counts[-1][16]  # the sizes ended apart
    assert all(e <= 0.02 for e in rounds[-1]["achieved_by_size"]["fig5_distribution"]["tail_rate"].values())
