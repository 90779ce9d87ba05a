"""The scenes' view of one point (pipeline.analysis.scenes.points.PointData), on datasets built in
memory: padding trimmed, absent or non-finite values read as absent, the Monte Carlo window
half-open, exact values only at the depths they were computed at."""

import numpy as np
import xarray as xr

from pipeline.analysis.scenes.points import PointData

NAN = np.nan


def _point(**variables) -> PointData:
    depth = np.array([0.0, 10.0, 20.0, 30.0, 40.0, NAN])  # the last slot: padding
    W = np.array([[1.0, 2.0, 3.0, 4.0, 5.0, NAN], [1.5, 2.5, 3.5, 4.5, 5.5, NAN], [NAN] * 6])
    ds = xr.Dataset({"depth": ("depth_index", depth), "n_realisations": ((), 2),
                     "realisation_weight": (("realisation", "depth_index"), W), **variables})
    return PointData("chain", 8, "absorbing", "uniform", 1.0, ds)


def test_the_point_view_trims_padding_and_reads_absent_values_as_absent():
    p = _point(wall_span=((), 9.0), exact_saturation_weight=((), NAN), x=((), 2.5))
    t, ok = p.depths()
    np.testing.assert_array_equal(t, [0, 10, 20, 30, 40])
    assert ok.tolist() == [True] * 5 + [False]
    np.testing.assert_array_equal(p.realisation_weight(), [[1, 2, 3, 4, 5], [1.5, 2.5, 3.5, 4.5, 5.5]])
    tm, Wm = p.mc()
    np.testing.assert_array_equal(tm, t)
    np.testing.assert_array_equal(Wm, p.realisation_weight())
    assert p.scalar("x") == 2.5 and p.scalar("exact_saturation_weight") is None and p.scalar("nothing") is None
    assert p.span == 9.0 and p.scale_length == 9.0
    assert p.has("x") and not p.has("exact_saturation_weight") and not p.has("nothing")
    no_mc = PointData("chain", 8, "absorbing", "uniform", 1.0, p.ds.drop_vars("realisation_weight"))
    assert no_mc.realisation_weight().shape == (0, 5) and no_mc.mc()[0].size == 0


def test_a_depth_without_every_realisation_is_not_a_monte_carlo_depth():
    p = _point()
    p.ds["realisation_weight"][1, 2] = NAN
    t, Wr = p.mc()
    np.testing.assert_array_equal(t, [0, 10, 30, 40])
    assert Wr.shape == (2, 4)


def test_the_disk_scales_by_its_effective_radius_unless_the_dataset_names_the_scale():
    p = _point(wall_span=((), 12.0))
    disk = PointData("disk", 6, "absorbing", "uniform", 1.0, p.ds)
    assert disk.scale_length == 6.0
    named = PointData("disk", 6, "absorbing", "uniform", 1.0, p.ds.assign(scale_length=((), 5.5)))
    assert named.scale_length == 5.5


def test_the_monte_carlo_window_is_half_open_and_prefers_its_own_bounds():
    t = np.array([0.0, 10.0, 20.0, 30.0, 40.0])
    p = _point(window_start=((), 10.0), window_stop=((), 30.0))
    assert p.window_mask(t).tolist() == [False, True, True, False, False]
    q = _point(window_start=((), 10.0), window_stop=((), 30.0), mc_window_start=((), 20.0), mc_window_stop=((), 40.0))
    assert q.window_mask(t).tolist() == [False, False, True, True, False]
    r = _point(window_start=((), 10.0), window_stop=((), 30.0), mc_window_start=((), NAN), mc_window_stop=((), NAN))
    assert r.window_mask(t).tolist() == [False, True, True, False, False]
    none = _point().window_mask(t)
    assert none.dtype == bool and not none.any()  # a mask that indexes, even where no window is known


def test_exact_values_are_read_only_at_the_depths_they_were_computed_at():
    p = _point(exact_mean_weight=("depth_index", np.array([1.0, NAN, 3.0, 4.0, 5.0, NAN])))
    te, ve = p.exact("exact_mean_weight")
    np.testing.assert_array_equal(te, [0, 20, 30, 40])
    np.testing.assert_array_equal(ve, [1, 3, 4, 5])
    np.testing.assert_array_equal(p.exact_at("exact_mean_weight", np.array([20.0, 40.0])), [3.0, 5.0])
    assert p.exact_at("exact_mean_weight", np.array([10.0])) is None  # not computed there
    assert p.exact_at("exact_mean_weight", np.array([45.0])) is None  # beyond the last
    assert p.exact_at("nothing", np.array([20.0])) is None
    assert p.exact("nothing")[0].size == 0


def test_a_scene_without_a_recorded_method_is_monte_carlo():
    p = _point()
    assert p.method("fig4_fluctuations") == "monte_carlo"
    ds = p.ds.assign_coords(scene=["fig1_mean_weight", "fig4_fluctuations"]).assign(
        scene_method=("scene", np.array(["exact", ""], dtype=object)))
    q = PointData("chain", 8, "absorbing", "uniform", 1.0, ds)
    assert q.method("fig1_mean_weight") == "exact" and q.method("fig4_fluctuations") == "monte_carlo"
    assert q.method("fig5_distribution") == "monte_carlo"


def test_the_scenes_bootstrap_draws_every_realisation_alike_and_repeats_with_its_seed():
    """Resamples of R realisations: indices in [0, R), each realisation drawn 1/R of the time
    (4 standard errors over 200 x 5 draws), the same resamples on every call (the scenes'
    fixed seed: a report's errors do not change from run to run)."""
    from pipeline.analysis.scenes.points import bootstrap_indices
    from pipeline.analysis.scenes.result import BOOTSTRAP

    R = 5
    idx = bootstrap_indices(R)
    assert idx.shape == (BOOTSTRAP, R) and idx.min() >= 0 and idx.max() < R
    freq = np.bincount(idx.ravel(), minlength=R) / idx.size
    assert np.all(np.abs(freq - 1 / R) < 4 * np.sqrt((1 / R) * (1 - 1 / R) / idx.size)), freq
    np.testing.assert_array_equal(idx, bootstrap_indices(R))


def _grid():
    """A dataset over the point dimensions: chain L = 8, 12, absorbing and periodic. Simulated: L = 8
    absorbing (4 realisations); exact only: L = 12 absorbing; neither: both periodic points."""
    dims = ("lattice", "L", "boundary", "q_dist", "w0")
    coords = {"lattice": ["chain"], "L": [8, 12], "boundary": ["absorbing", "periodic"], "q_dist": ["uniform"],
              "w0": [1.0]}
    R = np.zeros((1, 2, 2, 1, 1), dtype=np.int64)
    R[0, 0, 0] = 4
    ex = np.full((1, 2, 2, 1, 1), NAN)
    ex[0, 1, 0] = 3.0
    mean = np.full((1, 2, 2, 1, 1), NAN)
    mean[0, 0, 0] = 1.0
    return xr.Dataset({"n_realisations": (dims, R), "exact_saturation_weight": (dims, ex),
                       "mean_weight": (dims, mean)}, coords=coords)


def test_the_points_are_those_simulated_or_computed_exactly():
    from pipeline.analysis.scenes.points import points

    ds = _grid()
    got = points(ds)
    assert [(p.lattice, p.L, p.boundary, p.q_dist, p.w0) for p in got] == [
        ("chain", 8, "absorbing", "uniform", 1.0), ("chain", 12, "absorbing", "uniform", 1.0)]
    assert all(type(p.L) is int and type(p.w0) is float and type(p.lattice) is str for p in got)
    assert points(ds, "periodic") == []
    assert [p.L for p in points(ds, "absorbing")] == [8, 12]
    one = ds.copy(deep=True)
    one["n_realisations"][0, 1, 1] = 1  # a periodic point simulated, one realisation
    assert [(p.L, p.boundary) for p in points(one)] == [(8, "absorbing"), (12, "absorbing"), (12, "periodic")]
    assert [(p.L, p.boundary) for p in points(one, "periodic")] == [(12, "periodic")]


def test_within_one_analysis_the_points_are_selected_once():
    from pipeline.analysis.scenes.points import points, shared_points

    ds = _grid()
    with shared_points():
        a, b = points(ds), points(ds)
        assert a == b and a is not b and all(x is y for x, y in zip(a, b))  # the same points, a new list
        assert points(ds, "periodic") == []  # another boundary: its own selection
        other = ds.copy()
        assert all(x is not y for x, y in zip(points(other), a))
    assert all(x is not y for x, y in zip(points(ds), a))  # outside: selected afresh


def test_points_with_a_variable_or_the_reason_there_are_none():
    from pipeline.analysis.scenes.points import points_with
    from pipeline.analysis.scenes.result import SceneResult

    ds = _grid()
    r = SceneResult("t", "t")
    got = points_with(ds, ("mean_weight",), r, "no W(t)")
    assert [p.L for p in got] == [8] and r.missing is None
    assert [p.L for p in points_with(ds, ("nothing", "exact_saturation_weight"), r, "x")] == [12]
    assert points_with(ds, ("mean_weight",), r, "no W(t) here", boundary="periodic") is None
    assert r.missing == "no W(t) here"
