"""The planner derives the work from the scenes and skips what no scene needs."""

import numpy as np

from pipeline.plan import depth_schedule, expand_points, plan_sweep, tasks_for
from pipeline.spec import parse_sweep
from tests.test_spec import with_


def test_mean_weight_scene_alone_runs_no_histogram_and_no_periodic_point():
    plan = plan_sweep(parse_sweep(with_(scenes={"fig1_mean_weight": {"method": "monte_carlo"}})))
    assert plan.points and all(pp.point.is_absorbing for pp in plan.points)
    assert all(pp.observables.histogram is None and pp.observables.window is None for pp in plan.points)
    assert len(plan.skipped) == 2 and all(not p.is_absorbing for p, _ in plan.skipped)
    # no depth beyond what the scene reads
    for pp in plan.points:
        assert pp.observables.depth_max == depth_schedule(plan.sweep, pp.point).max()


def test_distribution_scene_runs_periodic_points_with_a_histogram_and_no_depths():
    plan = plan_sweep(parse_sweep(with_(scenes={"fig5_distribution": {}})))
    assert {pp.point.boundary for pp in plan.points} == {("periodic",), ("absorbing",)}
    for pp in plan.points:
        assert pp.observables.histogram is not None and pp.observables.depths == ()
        assert pp.observables.depth_max == pp.window[1] - 1


def test_profile_scene_needs_only_the_window():
    plan = plan_sweep(parse_sweep(with_(scenes={"fig2_profile": {"method": "monte_carlo"}})))
    for pp in plan.points:
        assert pp.observables.depths == () and pp.observables.histogram is None
        assert pp.observables.window == pp.window


def test_zip_varies_axes_together():
    s = parse_sweep(with_(axes__L=[8, 12], axes__w0=[1.0, 2.0], zip=[["L", "w0"]]))
    pts = expand_points(s)
    assert sorted({(p.L, p.w0) for p in pts}) == [(8, 1.0), (12, 2.0)]


def test_auto_window_starts_after_the_transient():
    s = parse_sweep(with_(window={"start": "auto", "transient_tolerance": 1e-3}))
    plan = plan_sweep(s)
    for pp in plan.points:
        tau = 8 * (pp.point.L + 0.5) ** 2 / np.pi**2
        assert abs(pp.window[0] - tau * np.log(1e3)) <= 1


def test_task_blocks_do_not_depend_on_the_total():
    a = plan_sweep(parse_sweep(with_(realisations=70, task_seconds=1e-6)))
    b = plan_sweep(parse_sweep(with_(realisations=200, task_seconds=1e-6)))
    ha = {t.hash for pp in a.points for t in tasks_for(pp, a.sweep)}
    hb = {t.hash for pp in b.points for t in tasks_for(pp, b.sweep)}
    full_a = {t.hash for pp in a.points for t in tasks_for(pp, a.sweep) if t.stop - t.start == 32}
    assert full_a and full_a <= hb and ha - hb  # complete blocks reused, the partial one not


def test_exact_method_replaces_monte_carlo_for_its_scenes():
    from pipeline.plan import plan_sweep as plan_

    s = parse_sweep(with_(scenes={"fig1_mean_weight": {"method": "exact"}, "fig2_profile": {"method": "exact"}}))
    plan = plan_(s)
    assert plan.tasks == []  # no Monte Carlo at all
    assert len(plan.exact_tasks) == 2
    assert all(t.needs == {"means", "stationary"} for t in plan.exact_tasks)


def test_exact_method_for_the_distribution_is_refused():
    import pytest

    from pipeline.plan import PlanError

    with pytest.raises(PlanError, match="scenes.fig5_distribution.method: exact is not available.*P\\(v\\) needs Monte Carlo"):
        plan_sweep(parse_sweep(with_(scenes={"fig5_distribution": {"method": "exact"}})))


def test_auto_takes_the_cheap_exact_stationary_state_and_keeps_monte_carlo_for_the_histogram():
    plan = plan_sweep(parse_sweep(with_(scenes={"fig2_profile": {}, "fig5_distribution": {}})))
    absorbing = [pp for pp in plan.points if pp.point.is_absorbing]
    assert all(pp.exact_scenes == ("fig2_profile",) for pp in absorbing)
    assert all(pp.mc_scenes == ("fig5_distribution",) for pp in absorbing)
    forced = plan_sweep(parse_sweep(with_(scenes={"fig2_profile": {"method": "monte_carlo"}})))
    assert forced.tasks and all(pp.exact_scenes == () for pp in forced.points)
    # the exact stationary state is still computed, as the prediction the Monte Carlo is judged by
    refs = [pp for pp in forced.points if pp.reference_needs]
    assert refs and all(pp.reference_needs == {"stationary"} and pp.point.is_absorbing for pp in refs)
