"""Coverage of the report's error bars: over 30 seeds, the deviations of the measured quantities
from their exact values at the same size and protocol must have unit variance.

For every row with an exact prediction (W_s, Delta W^2, t_s, tau_1, b, c, a, zeta from the
collapse and from the slope, the width and its exponent, the local exponents between successive sizes
(zeta_vs_d), and each point's stationary W_s, Delta W^2 and width^2 of ``pipeline.analyse``), ``sum z^2`` over the seeds is a chi^2 with 30 degrees of freedom if the errors
are honest.  Rows with no exact value (the tail rate of P(v), with walls or periodic) are judged by
their own spread: ``sum ((x - mean x) / error)^2`` over the seeds is a chi^2 with 29.  The band [chi^2_30(0.0005), chi^2_30(0.9995)] = [11.6, 63.4] holds it with
probability 0.999 per quantity; errors 2x too small put the sum near 120, errors 2x too large near
7.5, both outside (asserted below too, so the test keeps its power).  The sweep runs in memory
(``run_in_memory``: same tasks and streams as the Dask runner) at small sizes.
"""

import copy

import numpy as np
import pytest
from scipy import stats

from pipeline.analysis.scenes import analyse
from pipeline.analysis.scenes.quantities import point_estimates
from pipeline.plan import plan_sweep
from pipeline.run import run_in_memory
from pipeline.spec import parse_sweep

SEEDS = 30
SPEC = {
    "name": "coverage", "seed": 0,
    "axes": {"lattice": ["chain"], "L": [8, 12, 16], "boundary": ["periodic", "absorbing"],
             "q_dist": ["uniform"], "w0": [1.0]},
    "realisations": 64,
    "depths": {"max": 8, "unit": "L2", "spacing": "log", "points": 30},
    "window": {"start": "auto", "length": 2, "unit": "L2", "points": 12},
    "histogram": {"bins": 40, "v_max": 3.0},
    "scenes": {s: {"method": "monte_carlo"} for s in
               ("fig2_profile", "fig3_transient", "fig4_fluctuations", "fig5_distribution", "table_scaling",
                "zeta_vs_d")},
}
LO, HI = stats.chi2.ppf([0.0005, 0.9995], SEEDS)
LO1, HI1 = stats.chi2.ppf([0.0005, 0.9995], SEEDS - 1)


def _over_seeds(base: dict, first_seed: int, check_plan=None):
    """``(z, spread)`` over :data:`SEEDS` runs of ``base``: per quantity with an exact value, the
    deviations; per one without (prediction ``None``), its ``(value, error)``.  ``check_plan(plan)``
    is asserted for each run's plan."""
    z: dict[str, list[float]] = {}
    spread: dict[str, list[tuple[float, float]]] = {}
    for seed in range(SEEDS):
        spec = copy.deepcopy(base)
        spec["seed"] = first_seed + seed
        plan = plan_sweep(parse_sweep(spec, "coverage.yaml"))
        if check_plan is not None:
            assert check_plan(plan)
        ds = run_in_memory(plan)
        for res in analyse(ds) + [point_estimates(ds)]:  # the scenes' rows and each point's stationary estimates
            assert res.missing is None, (res.name, res.missing)
            for row in res.rows:
                if row.deviation is not None and row.flaggable:
                    z.setdefault(f"{res.name}: {row.quantity}", []).append(row.deviation)
                elif row.prediction is None and row.key == "tail_rate" and row.error > 0:
                    spread.setdefault(f"{res.name}: {row.quantity}", []).append((row.value, row.error))
    return z, spread


@pytest.fixture(scope="module")
def seeds():
    """:data:`SPEC` over the seeds (:func:`_over_seeds`)."""
    return _over_seeds(SPEC, 1000)


@pytest.fixture(scope="module")
def deviations(seeds):
    return seeds[0]


def _spread_sum(pairs, factor=1.0) -> float:
    x, err = np.array(pairs).T
    return float(np.sum(np.square((x - x.mean()) / (factor * err))))


def test_every_exact_quantity_is_covered(deviations):
    kinds = {k.split(": ", 1)[1].split(" (")[0].split(" [")[0] for k in deviations}
    for q in ("b", "c", "a", "W_s / L_s^2", "t_s / L_s^2", "tau_1 / L_s^2, slowest mode", "zeta",
              "W_s", "Delta W^2", "width^2 / L_s^4", "zeta_width", "exponent of W_s ~ L_s^a",
              "exponent of t_s ~ L_s^b", "zeta from Delta W^2 ~ L_s^(2 zeta)", "local zeta", "local zeta_width",
              "local exponent of W_s ~ L_s^a", "local exponent of t_s ~ L_s^b"):
        assert q in kinds, (q, sorted(kinds))
    assert all(len(v) == SEEDS for v in deviations.values())
    # each point's stationary estimates (pipeline.analyse, scene "stationary"), every size
    stationary = {k for k in deviations if k.startswith("stationary: ")}
    assert len(stationary) == 9, sorted(stationary)  # W_s, Delta W^2, width^2 at L = 8, 12, 16


def test_errors_have_unit_variance_over_seeds(deviations):
    bad = {}
    for name, zs in deviations.items():
        s = float(np.sum(np.square(zs)))
        if not LO < s < HI:
            bad[name] = round(s, 1)
    assert not bad, f"sum z^2 outside [{LO:.1f}, {HI:.1f}] over {SEEDS} seeds: {bad}"


def test_the_band_rejects_errors_scaled_by_two_or_by_half(deviations):
    for factor in (2.0, 0.5):
        rejected = [not LO < float(np.sum(np.square(np.array(zs) / factor))) < HI for zs in deviations.values()]
        assert np.mean(rejected) > 0.9, factor


def test_tail_rates_scatter_over_seeds_as_their_errors_say(seeds):
    """The tail rate of P(v) has no exact value at finite size (walls; periodic walls with grain
    weight, whose finite layer's Beta law matches two moments only): its bootstrap errors are
    judged by the rates' own scatter over the seeds, for both boundaries and every size."""
    spread = seeds[1]
    assert {k.split("(")[1].split(",")[0] for k in spread} == {"periodic", "absorbing"}, sorted(spread)
    assert len(spread) == 6 and all(len(v) == SEEDS for v in spread.values()), sorted(spread)
    bad = {k: round(_spread_sum(v), 1) for k, v in spread.items() if not LO1 < _spread_sum(v) < HI1}
    assert not bad, f"scatter over {SEEDS} seeds outside [{LO1:.1f}, {HI1:.1f}] error units: {bad}"
    for factor in (2.0, 0.5):
        rejected = [not LO1 < _spread_sum(v, factor) < HI1 for v in spread.values()]
        assert np.mean(rejected) > 0.9, factor


STATIONARY_SPEC = {**copy.deepcopy(SPEC), "name": "coverage_stationary",
                   "axes": {**SPEC["axes"], "boundary": ["absorbing"]},
                   "scenes": {"fig2_profile": {"method": "monte_carlo"}, "fig5_distribution": {"method": "monte_carlo"}}}


@pytest.fixture(scope="module")
def stationary_seeds():
    """As :func:`seeds` for a sweep whose Monte Carlo reads the window only, so that it starts at
    the exact stationary mean (``initial: auto``): profile rows against the exact profile, and tail
    rates, over the seeds."""
    return _over_seeds(STATIONARY_SPEC, 2000,
                       lambda plan: all(pp.initial == "stationary_mean" for pp in plan.points))


def test_errors_from_the_stationary_start_have_unit_variance_over_seeds(stationary_seeds):
    """From the stationary mean the window is reached sooner; its errors stay honest: the profile's
    b, c, a against the exact profile (chi^2_30 band) and the tail rates by their scatter (chi^2_29)."""
    z, spread = stationary_seeds
    kinds = {k.split(": ", 1)[1].split(" (")[0] for k in z}
    assert {"b", "c", "a"} <= kinds and len(spread) == 3, (sorted(kinds), sorted(spread))
    bad = {k: round(float(np.sum(np.square(v))), 1) for k, v in z.items()
           if not LO < float(np.sum(np.square(v))) < HI}
    bad |= {k: round(_spread_sum(v), 1) for k, v in spread.items() if not LO1 < _spread_sum(v) < HI1}
    assert not bad, f"outside the chi^2 bands over {SEEDS} seeds: {bad}"
