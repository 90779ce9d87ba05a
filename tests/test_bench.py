"""``python -m pipeline bench`` (issue: run time against error): quick modes, JSON fields, and the
cost^(-1/2) law of the accuracy curves."""

import json
import math

import pytest

from pipeline.bench import EngineRow, main as bench_main

ENGINE_FIELDS = {"lattice", "d", "N", "boundary", "dtype", "workers", "site_updates_per_s",
                 "numpy_site_updates_per_s"}


@pytest.fixture(scope="module")
def accuracy(tmp_path_factory):
    d = tmp_path_factory.mktemp("bench")
    assert bench_main("accuracy", True, str(d / "acc.json"), str(d / "page")) == 0
    return json.loads((d / "acc.json").read_text()), d


def test_engine_quick_writes_every_field_for_every_lattice(tmp_path):
    assert bench_main("engine", True, str(tmp_path / "e.json"), str(tmp_path / "page")) == 0
    result = json.loads((tmp_path / "e.json").read_text())
    rows = result["engine"]
    assert result["scaling"]["rows"] and result["q_dists"]  # the whole run, as on the page
    assert result["provenance"]["git_commit"] and result["provenance"]["history"].endswith("bench engine --quick")
    assert {r["lattice"] for r in rows} == {"chain", "chain3", "box", "disk", "hcp", "box3", "box4"}
    assert {(r["dtype"], r["workers"]) for r in rows} == {(t, w) for t in ("float64", "float32") for w in (1, 2)}
    for r in rows:
        assert ENGINE_FIELDS <= set(r) and set(r) == set(EngineRow.__dataclass_fields__)
        # rates are measurements of a shared machine (under a parallel test run, of a loaded one):
        # the suite checks that they are there and sane, the benchmark's page reports them
        assert 0 < r["site_updates_per_s"] < 1e12 and 0 < r["numpy_site_updates_per_s"] < 1e12
        assert r["ratio_to_numpy_per_core"] == pytest.approx(
            r["site_updates_per_s_per_core"] / r["numpy_site_updates_per_s"], rel=1e-9)
        assert r["shares_per_s_per_core"] == pytest.approx(r["site_updates_per_s_per_core"] * r["N"], rel=1e-9)
    page = (tmp_path / "page" / "index.html").read_text()
    for lattice in ("chain", "chain3", "box", "disk", "hcp", "box3", "box4"):
        assert lattice in page
    assert "q-distributions" in page and "two_valued(0.8)" in page and "dirichlet(0.01)" in page
    assert "Provenance" in page and result["provenance"]["git_commit"] in page


def test_accuracy_quick_writes_points_and_slopes_per_quantity(accuracy):
    res, d = accuracy
    q = res["accuracy"]["quantities"]
    assert set(q) == {"W_s", "dW2", "b", "c", "t_s", "zeta", "tail_rate"}
    for name, entry in q.items():
        strategies = {s["strategy"]: s for s in entry["strategies"]}
        assert "realisations (float64)" in strategies and "deeper window" in strategies
        for s in entry["strategies"]:
            assert s["points"] and all(len(p) == 2 and p[0] > 0 for p in s["points"])
            assert "slope" in s
    pp = res["paper_protocol"]
    assert pp["paper_cpu_seconds"] > 0 and pp["cheapest"]["cpu_seconds"] > 0
    assert (d / "page" / "index.html").exists() and (d / "page" / "accuracy.png").exists()


def test_errors_fall_as_the_inverse_square_root_of_cost(accuracy):
    """More realisations: the log-log slope of RMS error against the work (site-updates, which
    CPU-seconds follow linearly) is -1/2 within 3 standard errors (each point: 40 replicas, the
    slope's standard error from their spread, about 0.07; fixed seeds, so the test is
    deterministic).  An error floor (a bias, a stale reference) flattens the slope: -0.2 is
    more than 4 standard errors away, so the test can tell."""
    res, _ = accuracy
    for name, entry in res["accuracy"]["quantities"].items():
        s = next(x for x in entry["strategies"] if x["strategy"] == "realisations (float64)")
        assert math.isfinite(s["slope"]) and 0 < s["slope_se"] < 0.075, (name, s["slope_se"])
        assert abs(s["slope"] + 0.5) < 3 * s["slope_se"], (name, s["slope"], s["slope_se"])


def test_estimate_quick_compares_the_planners_seconds_with_the_measured_ones(tmp_path):
    """``bench estimate``: per lattice x q-distribution the planner's CPU-seconds beside the tasks'
    measured ones.  No bound on their ratio here: these are timings of sub-second tasks on a shared
    (under a parallel test run, loaded) machine whose speed need not be the calibration's; the
    issue's 30 % is for the full benchmark, whose figures are in the issue's note."""
    assert bench_main("estimate", True, str(tmp_path / "e.json"), str(tmp_path / "page")) == 0
    rows = json.loads((tmp_path / "e.json").read_text())["estimate"]
    assert rows and {"method", "lattice", "q_dist", "estimated_cpu_seconds", "measured_cpu_seconds"} <= set(rows[0])
    # smoke's Monte Carlo tasks, and its exact ones (the references its rows are judged against)
    assert {r["method"] for r in rows} == {"monte_carlo", "exact"}
    for r in rows:
        assert r["ratio"] == pytest.approx(r["estimated_cpu_seconds"] / r["measured_cpu_seconds"], rel=1e-6)
        assert r["estimated_cpu_seconds"] > 0 and r["measured_cpu_seconds"] > 0
    assert "Cost estimates" in (tmp_path / "page" / "index.html").read_text()


def test_exact_quick_times_the_march_both_ways_and_the_stationary_solves(tmp_path):
    """``bench exact``: the shift march (chain, chain3) and the general step give the same
    covariance (to rounding), both timed, the planner's estimate beside them; stationary solves of the box, box3, box4 and the disk beside their
    estimates, each against the general solve of the same lattice."""
    assert bench_main("exact", True, str(tmp_path / "x.json"), str(tmp_path / "page")) == 0
    res = json.loads((tmp_path / "x.json").read_text())["exact"]
    assert [(r["lattice"], r["L"]) for r in res["march"]] == [("chain", 50), ("chain", 100), ("chain3", 50), ("chain3", 100)]
    for r in res["march"]:
        assert r["max_relative_difference"] < 1e-13 and r["general_ms_per_layer"] > 0 and r["shift_ms_per_layer"] > 0
        assert r["planner_ms_per_layer"] > 0
    assert {r["lattice"] for r in res["stationary"]} == {"box", "disk", "box3", "box4"}
    assert all(r["seconds"] > 0 and r["estimated_seconds"] > 0 for r in res["stationary"])
    # the structured solves (box: product eigenbasis; disk: D4-adapted basis) against the general one
    assert all(r["max_relative_difference"] < 1e-12 and r["general_seconds"] > 0 for r in res["stationary"])
    assert "Exact method" in (tmp_path / "page" / "index.html").read_text()


def test_paper_quick_runs_both_routes_and_sets_their_errors_side_by_side(tmp_path):
    """``bench paper``: fig.yaml and fig_paper.yaml (quick: L = 12, 16) from scratch; the fast
    route's profile, zeta and W_s are exact (error 0, b = c = 4 to rounding), the paper's
    protocol has Monte Carlo errors for the same quantities, P(v) has errors in both."""
    assert bench_main("paper", True, str(tmp_path / "p.json"), str(tmp_path / "page")) == 0
    res = json.loads((tmp_path / "p.json").read_text())["paper"]
    assert res["fig_seconds"] > 0 and res["ratio"] == pytest.approx(res["fig_paper_seconds"] / res["fig_seconds"])
    rows = {r["quantity"]: r for r in res["rows"]}
    for q in ("fig2_profile: b (all L, collapse)", "fig4_fluctuations: zeta (collapse)",
              "table_scaling: W_s (L = 16) [chain, absorbing, q: uniform, w0 = 1]"):
        assert rows[q]["fig_error"] == 0 and rows[q]["fig_paper_error"] > 0, q
    assert rows["fig2_profile: b (all L, collapse)"]["fig_value"] == pytest.approx(4.0, abs=1e-9)
    tail = rows["fig5_distribution: tail rate lambda (absorbing, L = 16)"]
    assert tail["fig_error"] > 0 and tail["fig_paper_error"] > 0
    assert "fast route" in (tmp_path / "page" / "index.html").read_text()
