"""The planner's cost model (``pipeline.rates``): the shipped calibration covers what the sweeps
use, the model adds its terms as documented, a calibration named by ``QMODEL_RATES`` is the one the
planner prices tasks with, and a calibration of the constants on this machine fits its own runs."""

import json
import math

import numpy as np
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


def test_a_calibration_measured_on_this_machine_is_kept_and_used_there(tmp_path, monkeypatch):
    """``bench rates`` keeps its calibration in this machine's file (``QMODEL_CACHE``), which the
    planner then uses without being told; ``QMODEL_RATES`` still wins; a quick calibration is not
    kept; another machine's file (another CPU) is never read."""
    from pipeline.bench.estimate import bench_rates

    monkeypatch.delenv("QMODEL_RATES", raising=False)
    monkeypatch.setenv("QMODEL_CACHE", str(tmp_path / "cache"))
    mine = rates.machine_file()
    assert mine.parent == tmp_path / "cache" and str(rates.os.cpu_count()) in mine.name
    assert rates.rates_file() == rates.RATES_FILE  # nothing measured here yet
    sweep, _ = load_sweep(shipped_sweeps()["smoke"])
    before = sum(t.seconds for t in plan_sweep(sweep).tasks)
    cal = json.loads(rates.RATES_FILE.read_text())  # stands in for a measurement (minutes)
    for by_q in cal["kernel"].values():
        for by_p in by_q.values():
            for p in by_p:
                by_p[p] /= 10.0
    monkeypatch.setattr(rates, "calibrate", lambda quick=False, log=print: cal)
    log = []
    bench_rates(quick=True, log=log.append)
    assert not mine.exists() and "not kept" in log[-1]
    bench_rates(log=log.append)
    assert mine.is_file() and str(mine) in log[-1]
    assert rates.rates_file() == mine
    assert sum(t.seconds for t in plan_sweep(sweep).tasks) > 3 * before
    other = mine.with_name("rates-another-cpu-64.json")
    mine.rename(other)
    rates._load.cache_clear()
    rates._resolved.cache_clear()
    assert rates.rates_file() == rates.RATES_FILE
    other.rename(mine)
    monkeypatch.setenv("QMODEL_RATES", str(rates.RATES_FILE))
    assert rates.rates_file() == rates.RATES_FILE
    assert sum(t.seconds for t in plan_sweep(sweep).tasks) == pytest.approx(before)


def _model_seconds(rate, configs, constants, noise, seed):
    """CPU-seconds the cost model gives the calibration runs, times log-normal noise."""
    rng = np.random.default_rng(seed)
    out = []
    for lat, R, obs in configs:
        row = rates.design_row(lat, R, obs)
        exact = rates._kernel_seconds(rate, lat.sites_per_layer, obs.depth_max, R) + sum(
            constants[k] * t for k, t in zip(rates.CONSTANTS, row))
        out.append(exact * float(np.exp(noise * rng.standard_normal())))
    return out


def test_the_fit_recovers_the_constants_and_a_missing_term_shows_in_its_residual():
    """The calibration's least squares, on timings the model itself makes (the shipped constants,
    5 % log-normal noise, fixed seeds): each of the 22 runs fits within 5 noise SD, and the big
    terms come back within 4 SE (each well measured: SE < 20 %); fitted without the per-layer cost,
    the small-layer runs miss by > 35 %, which is what the calibration's reported residual shows.
    A real machine's own residual depends on its load: ``bench rates`` reports it, no test times it."""
    truth = rates.rates()["constants"]
    rate = rates.kernel_rate("chain", "uniform")
    configs = rates.constant_runs()
    # the least-squares SE of each constant under this noise (sandwich form: the noise is relative)
    A = np.array([rates.design_row(*c) for c in configs])
    y = np.array(_model_seconds(rate, configs, truth, 0.0, 0))
    P = np.linalg.pinv(A)
    se = dict(zip(rates.CONSTANTS, 0.05 * np.sqrt(np.einsum("ki,i,ki->k", P, y**2, P))))
    assert all(se[k] < 0.2 * truth[k] for k in ("c_window", "c_histogram", "c_layer", "c_realisation"))
    for seed in range(5):
        seconds = _model_seconds(rate, configs, truth, 0.05, seed)
        fitted, rel = rates.fit_constants(rate, configs, seconds)
        assert max(rel) < 5 * 0.05, (seed, rel)
        for k in ("c_window", "c_histogram", "c_layer", "c_realisation"):
            assert abs(fitted[k] - truth[k]) < 4 * se[k], (seed, k, fitted[k], truth[k], se[k])
        _, rel_no_layer = rates.fit_constants(rate, configs, seconds,
                                              tuple(k for k in rates.CONSTANTS if k != "c_layer"))
        assert max(rel_no_layer) > 0.35, (seed, max(rel_no_layer))
    exact, rel = rates.fit_constants(rate, configs, _model_seconds(rate, configs, truth, 0.0, 0))
    assert max(rel) < 1e-9 and exact == pytest.approx(truth, rel=1e-6, abs=1e-15)


def test_the_constants_calibrate_on_this_machine():
    constants, residual = rates.calibrate_constants(rates.kernel_rate("chain", "uniform"), quick=True,
                                                    log=lambda *a: None)
    assert set(constants) == set(rates.CONSTANTS)
    assert all(v >= 0 and math.isfinite(v) for v in constants.values())
    assert constants["c_window"] > 0 and math.isfinite(residual)


@pytest.mark.parametrize("content,reason", [
    (None, "No such file or directory"), ("{bad", "JSONDecodeError"), ("[1, 2]", "not a JSON object"),
    ('{"kernel": {}, "constants": {}, "machine": {}}', "no 'measured'"),
    ("NEGATIVE", "kernel.chain.uniform.float64 = -1.0 is not a rate"),
    ("NO_CONSTANT", "constants.c_window = None"), ("BOOL_RATE", "kernel.box.uniform.float64 = True"),
    ("BAD_MARCH", "march.pairs.bead2 = -1.0")])
def test_an_unusable_calibration_is_refused_naming_the_file_and_what_is_wrong(tmp_path, monkeypatch, capsys,
                                                                             content, reason):
    from pipeline.cli.sweep import sweep_command
    from pipeline.errors import ExitStatus

    path = tmp_path / "rates.json"
    if content is not None:
        cal = json.loads(rates.RATES_FILE.read_text())
        if content == "NEGATIVE":
            cal["kernel"]["chain"]["uniform"]["float64"] = -1.0
        elif content == "NO_CONSTANT":
            del cal["constants"]["c_window"]
        elif content == "BOOL_RATE":
            cal["kernel"]["box"]["uniform"]["float64"] = True
        elif content == "BAD_MARCH":
            cal["march"] = {"pairs": {"bead2": -1.0, "bead": 0.0}}
        path.write_text(json.dumps(cal) if content.isupper() else content)
    monkeypatch.setenv("QMODEL_RATES", str(path))
    rates._load.cache_clear()
    rates._resolved.cache_clear()
    out = tmp_path / "out"
    assert sweep_command("smoke", out=str(out), report=False, progress=False) == ExitStatus.INVALID
    err = capsys.readouterr().err
    assert err.startswith(f"error: QMODEL_RATES={path}: not a usable calibration") and reason in err, err
    assert len(err.strip().splitlines()) == 1 and not out.exists()
    monkeypatch.delenv("QMODEL_RATES")
    monkeypatch.setenv("QMODEL_CACHE", str(tmp_path / "cache"))
    rates.machine_file().parent.mkdir()
    rates.machine_file().write_text("{bad")
    rates._load.cache_clear()
    rates._resolved.cache_clear()
    assert sweep_command("smoke", dry_run=True) == ExitStatus.INVALID
    assert "this machine's calibration" in capsys.readouterr().err
    rates._load.cache_clear()
    rates._resolved.cache_clear()


def test_the_exact_march_is_priced_by_its_path_with_the_calibrations_coefficients(tmp_path, monkeypatch):
    """Each compiled path of the covariance march has its own cost (chain3's full-matrix march was
    priced as the chain's triangle one, ~10x too cheap, and small sizes without the per-row term,
    ~4x too cheap at L = 50); a calibration's ``march`` section replaces the coded coefficients,
    and ``bench rates`` measures them (quick here: positive, per path)."""
    from pipeline.model import make_lattice
    from pipeline.model.exact import march_path
    from pipeline.rates import MARCH_COST, covariance_layer_seconds
    from pipeline.plan import _exact_cost

    chain, chain3, box = (make_lattice(n, L, "absorbing") for n, L in (("chain", 100), ("chain3", 100), ("box", 8)))
    assert [march_path(x) for x in (chain, chain3, box)] == ["pairs", "shift", "general"]
    assert march_path(make_lattice("chain", 100, "periodic")) == "general"
    n = chain.n_sites
    c = MARCH_COST["pairs"]
    assert covariance_layer_seconds(chain) == pytest.approx(c["bead2"] * n * n + c["bead"] * n)
    before = _exact_cost({"covariance"}, chain, 1e4, 10_000)
    cal = json.loads(rates.RATES_FILE.read_text())
    cal["march"] = {"pairs": {"bead2": 2 * c["bead2"], "bead": 2 * c["bead"]}}
    monkeypatch.setenv("QMODEL_RATES", str(rates.write(cal, tmp_path / "march.json")))
    assert rates.march_cost()["pairs"]["bead2"] == 2 * c["bead2"]
    assert rates.march_cost()["shift"] == MARCH_COST["shift"]  # not calibrated: the coded one
    march = 10_000 * covariance_layer_seconds(chain)
    assert _exact_cost({"covariance"}, chain, 1e4, 10_000) - before == pytest.approx(march, rel=1e-9)
    measured = rates.calibrate_march(quick=True, log=lambda *a: None)
    assert set(measured) == set(rates.MARCH_SIZES)
    assert all(m["bead2"] > 0 and m["bead"] >= 0 for m in measured.values())


def test_the_general_march_and_small_stationary_solves_are_priced_by_what_they_do():
    """The general layer step gathers N rows per bead: at the same beads per layer the box (N = 4)
    costs twice the periodic chain (N = 2) per bead^2 (measured 8.9-9.9 against 5.0 ns); a small
    stationary solve costs its set-up (box L = 16: 0.12-0.14 s measured where the large-size law
    alone gave 0.02 s)."""
    from pipeline.model import make_lattice
    from pipeline.rates import MARCH_COST, STATIONARY_COST, covariance_layer_seconds, stationary_estimate

    box, chain = make_lattice("box", 16, "absorbing"), make_lattice("chain", 256, "periodic")
    assert box.n_sites == chain.n_sites == 256
    layer = MARCH_COST["general"]["layer"]
    assert covariance_layer_seconds(box) - layer == pytest.approx(2 * (covariance_layer_seconds(chain) - layer))
    a, k, _ = STATIONARY_COST["separable"]
    assert stationary_estimate(box)[0] > 4 * a * box.n_sites**k
