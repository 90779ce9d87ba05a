"""Dataset access of the scenes (pipeline/analysis/scenes/points.py)."""

import numpy as np
import xarray as xr

from pipeline.analysis.scenes.points import points, shared_points


def _dataset(sizes, simulated):
    dims = ("lattice", "L", "boundary", "q_dist", "w0")
    n = np.zeros((1, len(sizes), 2, 1, 1), dtype=int)
    for i, L in enumerate(sizes):
        if L in simulated:
            n[0, i, 1, 0, 0] = 64
    return xr.Dataset({"n_realisations": (dims, n)},
                      coords={"lattice": ["chain"], "L": list(sizes), "boundary": ["periodic", "absorbing"],
                              "q_dist": ["uniform"], "w0": [1.0]})


def test_points_are_selected_once_per_dataset_within_one_analysis():
    a, b = _dataset((8, 16, 32), {8, 32}), _dataset((8, 16), {16})
    plain = [(p.L, p.boundary) for p in points(a)]
    assert plain == [(8, "absorbing"), (32, "absorbing")]
    with shared_points():
        first = points(a)
        again = points(a)
        assert [p.L for p in points(b)] == [16]  # another dataset is not taken for the first
        assert [p.L for p in points(a, "periodic")] == []  # nor another boundary
        assert all(x is y for x, y in zip(first, again)) and first is not again
        again.pop()  # a caller's list is its own
        assert [(p.L, p.boundary) for p in points(a)] == plain
    assert points(a)[0] is not first[0]  # outside the context: selected afresh


def test_the_exact_scenes_read_the_same_whatever_the_monte_carlo_start():
    """The Monte Carlo of P(v) alone starts at the stationary mean (``initial: auto``) and samples an
    earlier window; the protocol's window, which fixes the exact scenes' depths and fit ranges (the
    Janssen fit runs to the window's end), is the empty start's: every exact row is the same number
    as with ``initial: empty``, and the Monte Carlo W in its window is masked as its own."""
    from pipeline.analysis.scenes import analyse
    from pipeline.plan import plan_sweep
    from pipeline.run import run_in_memory
    from pipeline.spec import parse_sweep

    def rows(initial):
        spec = {"name": "starts", "seed": 4, "initial": initial,
                "axes": {"lattice": ["chain"], "L": [12, 16], "boundary": ["absorbing"]},
                "realisations": 64, "depths": {"max": 7.6, "unit": "L2", "points": 30},
                "window": {"start": "auto", "length": 2, "unit": "L2", "points": 8},
                "scenes": {"fig3_transient": {"method": "exact"}, "table_scaling": {"method": "exact"},
                           "fig5_distribution": {"method": "monte_carlo"}}}
        plan = plan_sweep(parse_sweep(spec))
        assert {pp.initial for pp in plan.points} == {initial if initial != "auto" else "stationary_mean"}
        ds = run_in_memory(plan)
        return ds, {(r.name, row.quantity): row.value for r in analyse(ds) if r.name != "fig5_distribution"
                    for row in r.rows}

    (ds_auto, auto), (ds_empty, empty) = rows("auto"), rows("empty")
    assert auto and auto == empty
    np.testing.assert_array_equal(ds_auto.window_stop.values, ds_empty.window_stop.values)
    assert np.all(ds_auto.mc_window_stop.values < 0.75 * ds_auto.window_stop.values)
    np.testing.assert_array_equal(ds_empty.mc_window_start.values, ds_empty.window_start.values)
