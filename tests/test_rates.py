"""The planner's cost model (``pipeline.rates``): the shipped calibration covers what the sweeps
use, the model adds its terms as documented, a calibration named by ``QMODEL_RATES`` is the one the
planner prices tasks with, and a calibration of the constants on this machine fits its own runs."""

import json

import pytest

from pipeline import rates
from pipeline.model import LATTICES, Q_DISTS
from pipeline.plan import plan_sweep
from pipeline.spec import load_sweep, shipped_sweeps


def test_the_shipped_calibration_covers_every_lattice_q_dist_and_precision():
    cal = rates.rates()
    assert set(rates.CONSTANTS) <= set(cal["constants"])
    for lattice in LATTICES:
        for q in Q_DISTS:
            for precision in ("float64", "float32"):
                assert cal["kernel"][lattice][q][precision] > 1e6, (lattice, q, precision)


def test_the_model_adds_kernel_and_observation_terms():
    c = rates.rates()["constants"]
    r = rates.kernel_rate("chain", "uniform")
    bare = rates.task_seconds("chain", "uniform", "float64", 100, 1000, 64)
    assert bare == pytest.approx(2 * 1000 * (32 * 100 / r + c["c_layer"]) + 64 * c["c_realisation"] + c["c_task"])
    # 33 realisations cost two blocks of the kernel, as 64 do
    k33 = rates.task_seconds("chain", "uniform", "float64", 100, 1000, 33) - 33 * c["c_realisation"]
    k64 = bare - 64 * c["c_realisation"]
    assert k33 == pytest.approx(k64)
    windowed = rates.task_seconds("chain", "uniform", "float64", 100, 1000, 64, window_layers=500, histogram=True)
    assert windowed - bare == pytest.approx(64 * 100 * 500 * (c["c_window"] + c["c_histogram"]))
    slower = rates.task_seconds("chain", "dirichlet", "float64", 100, 1000, 64)
    assert slower > 3 * bare  # Dirichlet's Beta draws cost several uniform draws


def test_the_planner_prices_tasks_with_the_calibration_QMODEL_RATES_names(tmp_path, monkeypatch):
    sweep, _ = load_sweep(shipped_sweeps()["smoke"])
    before = sum(t.seconds for t in plan_sweep(sweep).tasks)
    cal = json.loads(rates.RATES_FILE.read_text())
    for by_q in cal["kernel"].values():
        for by_p in by_q.values():
            for p in by_p:
                by_p[p] /= 10.0
    path = rates.write(cal, tmp_path / "slow.json")
    monkeypatch.setenv("QMODEL_RATES", str(path))
    after = sum(t.seconds for t in plan_sweep(sweep).tasks)
    assert after > 3 * before


def test_the_constants_calibrate_on_this_machine_and_fit_their_runs():
    constants, residual = rates.calibrate_constants(rates.kernel_rate("chain", "uniform"), log=lambda *a: None)
    assert set(constants) == set(rates.CONSTANTS) and all(v >= 0 for v in constants.values())
    assert constants["c_window"] > 0 and constants["c_realisation"] > 0
    # largest misfit of a run, relative to its seconds: ~0.1 here; a shared machine, so loose, but
    # a term left out of the model (e.g. the per-layer cost) leaves 0.5 and more
    assert residual < 0.35
