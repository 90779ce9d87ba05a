"""The planner derives the work from the scenes and skips what no scene needs."""

import numpy as np
import pytest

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
        assert pp.observables.depth_max == pp.sampled_window[1] - 1


def test_profile_scene_needs_only_the_window():
    plan = plan_sweep(parse_sweep(with_(scenes={"fig2_profile": {"method": "monte_carlo"}})))
    for pp in plan.points:
        assert pp.observables.depths == () and pp.observables.histogram is None
        assert pp.observables.window == pp.sampled_window


def test_zip_varies_axes_together():
    s = parse_sweep(with_(axes__L=[8, 12], axes__w0=[1.0, 2.0], zip=[["L", "w0"]]))
    pts = expand_points(s)
    assert sorted({(p.L, p.w0) for p in pts}) == [(8, 1.0), (12, 2.0)]


WALLED = [("chain", 12, "absorbing"), ("chain", 8, "absorbing"), ("chain3", 10, "absorbing"),
          ("box", 6, "absorbing"), ("box", 7, ["absorbing", "periodic"]), ("box", 7, ["periodic", "absorbing"]),
          ("disk", 5, "absorbing"), ("hcp", 6, "absorbing"), ("hcp", 7, ["absorbing", "periodic"])]


@pytest.mark.parametrize("lattice,L,boundary", WALLED, ids=[f"{a}-{b}-{c}" for a, b, c in WALLED])
def test_auto_window_starts_after_the_transient(lattice, L, boundary):
    """Checked against the exact transient, not the planner's formula, for every lattice and
    boundary (channels included: walls on one axis relax half as fast as on both, and a window
    timed by the silo's walls started at ~3.5 tau of the channel, 3 % of the slowest mode left):
    at the window's start the exact mean W(t) is within the tolerance of its stationary value
    (and was not, 20 % earlier)."""
    from pipeline.model.exact import mean_at_depths, stationary

    s = parse_sweep(with_(window={"start": "auto", "transient_tolerance": 1e-3},
                          axes={"lattice": [lattice], "L": [L], "boundary": [boundary]}))
    plan = plan_sweep(s)
    for pp in plan.points:
        if not pp.point.is_absorbing:
            continue
        lat = pp.point.build_lattice()
        w_s = [m.mean_weight for m in stationary(lat, pp.point.q_dist, pp.point.w0)]  # per layer parity

        def deficit(t):
            return abs(mean_at_depths(lat, pp.point.w0, [t])[0][1].mean() / w_s[t % lat.n_parity] - 1)

        t0 = pp.window[0]
        assert deficit(t0) <= 1e-3, (pp.point.L, t0, deficit(t0))
        assert deficit(int(0.8 * t0)) > 1e-3 * 1.05, (pp.point.L, t0, deficit(int(0.8 * t0)))


def test_the_task_identity_covers_every_field_that_changes_the_numbers():
    """One field of each task changed at a time (seed, precision, per-realisation profiles, the
    realisations, depths, profile depths, window, stride, histogram, each coordinate of the
    point, the schema version): the changed task's hash is new, never one of the sweep's (a
    rerun must never reuse another setting's file)."""
    import dataclasses as dc

    import pipeline.plan as plan_module
    from pipeline.model import QDist

    plan = plan_sweep(parse_sweep(with_(task_seconds=1e-6)))
    base = {t.hash for t in plan.tasks}
    obs, pt = (lambda t, **c: dc.replace(t, observables=dc.replace(t.observables, **c))), \
              (lambda t, **c: dc.replace(t, point=dc.replace(t.point, **c)))
    changes = {
        "seed": lambda t: dc.replace(t, seed=t.seed + 1),
        "precision": lambda t: dc.replace(t, precision="float32" if t.precision == "float64" else "float64"),
        "realisation profiles": lambda t: dc.replace(t, keep_realisation_profiles=not t.keep_realisation_profiles),
        "realisations": lambda t: dc.replace(t, start=t.start + 1),
        "depths": lambda t: obs(t, depths=tuple(t.observables.depths) + (10**6,)),
        "profile depths": lambda t: obs(t, profile_depths=tuple(t.observables.profile_depths) + (10**6,)),
        "window": lambda t: obs(t, window=(1, 2) if t.observables.window != (1, 2) else (1, 3)),
        "window stride": lambda t: obs(t, window_stride=t.observables.window_stride + 1),
        "histogram": lambda t: obs(t, histogram=None if t.observables.histogram is not None else
                                   plan.tasks[-1].observables.histogram),
        "lattice": lambda t: pt(t, lattice="chain3"),
        "L": lambda t: pt(t, L=t.point.L + 1),
        "boundary": lambda t: pt(t, boundary=("periodic",) if t.point.boundary != ("periodic",) else ("absorbing",)),
        "q_dist": lambda t: pt(t, q_dist=QDist("dirichlet", 2.0)),
        "w0": lambda t: pt(t, w0=t.point.w0 * 2),
    }
    assert any(t.observables.histogram is not None for t in plan.tasks)
    for field, change in changes.items():
        for t in plan.tasks:
            h = change(t).hash
            assert h != t.hash and h not in base, f"{field} is not part of the task identity"
    old = plan_module.SCHEMA_VERSION
    exact_base = {t.hash for t in plan.exact_tasks}
    assert exact_base
    try:
        plan_module.SCHEMA_VERSION = old + 1
        assert not ({t.hash for t in plan.tasks} & base), "the schema version is not part of the identity"
        assert not ({t.hash for t in plan_sweep(plan.sweep).exact_tasks} & exact_base)
    finally:
        plan_module.SCHEMA_VERSION = old


def test_every_spec_model_forbids_unknown_keys():
    """A misspelt key anywhere (window: {lenght: 3}) must be an error, not a silent default."""
    import inspect

    import pydantic

    import pipeline.spec as spec

    models = [m for _, m in inspect.getmembers(spec, inspect.isclass)
              if issubclass(m, pydantic.BaseModel) and m.__module__ == spec.__name__]
    assert len(models) >= 8
    for m in models:
        assert m.model_config.get("extra") == "forbid", m.__name__


def test_a_misspelt_key_is_refused_in_every_section():
    import pytest

    from pipeline.spec import SpecError

    cases = {"axes": with_(axes__lattise=["chain"]), "depths": with_(depths__pionts=3),
             "window": with_(window__lenght=3), "histogram": with_(histogram__binz=3),
             "q_dist mapping": with_(axes__q_dist=[{"name": "dirichlet", "alpah": 2}]),
             "budget": with_(budget={"cpu_secnds": 10}),
             "scene options": with_(scenes={"fig2_profile": {"methd": "exact"}})}
    for section, d in cases.items():
        with pytest.raises(SpecError) as e:
            parse_sweep(d, "typo.yaml")
        bad = next(k for k in ("lattise", "pionts", "lenght", "binz", "alpah", "cpu_secnds", "methd") if k in str(e.value))
        assert bad, (section, str(e.value))


def test_task_blocks_do_not_depend_on_the_total():
    a = plan_sweep(parse_sweep(with_(realisations=70, task_seconds=1e-6)))
    b = plan_sweep(parse_sweep(with_(realisations=200, task_seconds=1e-6)))
    ha = {t.hash for pp in a.points for t in tasks_for(pp, a.sweep)}
    hb = {t.hash for pp in b.points for t in tasks_for(pp, b.sweep)}
    full_a = {t.hash for pp in a.points for t in tasks_for(pp, a.sweep) if t.stop - t.start == 32}
    assert full_a and full_a <= hb and ha - hb  # complete blocks reused, the partial one not


def test_a_dirichlet_task_names_its_sampler_and_no_other_task_does():
    """Results drawn by another Dirichlet sampler are never taken for this one's (the identity,
    hence the file name, names it); other tasks' identities, and so their files, are unchanged."""
    from pipeline.model.records import DIRICHLET_SAMPLER

    plan = plan_sweep(parse_sweep(with_(axes__q_dist=["uniform", {"name": "dirichlet", "alpha": 2.0}])))
    seen = set()
    for t in plan.tasks:
        ident = t.identity()
        seen.add(t.point.q_dist.name)
        if t.point.q_dist.name == "dirichlet":
            assert ident["dirichlet_sampler"] == DIRICHLET_SAMPLER
        else:
            assert "dirichlet_sampler" not in ident
    assert seen == {"uniform", "dirichlet"}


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


def test_auto_counts_the_references_that_monte_carlo_would_bring():
    """An ``auto`` scene left to Monte Carlo still gets its exact references (its flags compare
    with them), so they come with that choice: chain L = 16 with 32 realisations, where Monte
    Carlo of fig4 alone is cheaper than its covariance march but the march is affordable as a
    reference, takes fig4 exactly (before: Monte Carlo *and* the same march as a reference).  At
    L = 800 the march is beyond a reference's budget (plan.REFERENCE_SECONDS), and Monte Carlo
    stays the cheaper choice."""
    from pipeline.plan import REFERENCE_SECONDS, _exact_cost, kernel_rate, reference_needs

    base = dict(axes__lattice=["chain"], axes__boundary=["absorbing"], realisations=32)
    scenes = {"fig4_fluctuations": {}, "fig5_distribution": {"method": "monte_carlo"}}
    (pp,) = plan_sweep(parse_sweep(with_(scenes=scenes, axes__L=[16], **base))).points
    assert pp.exact_scenes == ("fig4_fluctuations",) and pp.mc_scenes == ("fig5_distribution",)
    assert "covariance" in pp.exact_needs and "covariance" not in pp.reference_needs
    # the premise: alone, Monte Carlo of fig4 is the cheaper method here
    lat = pp.point.build_lattice()
    layers = max(pp.schedule)
    mc = pp.sites * layers * 32 / kernel_rate("chain", pp.point.q_dist)
    assert mc < _exact_cost({"means", "covariance"}, lat, layers)
    assert "covariance" in reference_needs(pp.point, lat, ("fig4_fluctuations",), pp.schedule)[0]

    (big,) = plan_sweep(parse_sweep(with_(scenes=scenes, axes__L=[800], **base))).points
    assert big.exact_scenes == () and "covariance" not in big.reference_needs
    lat = big.point.build_lattice()
    assert _exact_cost({"covariance"}, lat, max(big.schedule), big.covariance_depth or None) > REFERENCE_SECONDS


def test_the_box_beyond_the_dense_limit_is_exact_where_no_covariance_march_is_needed():
    """Box L = 80 (6400 beads): its stationary state and means are exact (separable solve), the
    covariance march of fig4 is not (the dense limit, 5000 beads), and saying so is an error."""
    import pytest

    from pipeline.errors import PlanError

    base = dict(axes__lattice=["box"], axes__L=[80], axes__boundary=["absorbing"], realisations=32,
                depths__max=2)
    plan = plan_sweep(parse_sweep(with_(scenes={"fig2_profile": {"method": "exact"},
                                                "table_scaling": {"method": "exact"}}, **base)))
    (pp,) = plan.points
    assert set(pp.exact_scenes) == {"fig2_profile", "table_scaling"} and "stationary" in pp.exact_needs
    assert not plan.tasks  # no Monte Carlo
    with pytest.raises(PlanError, match="fig4_fluctuations.*exceed the exact method's 5000"):
        plan_sweep(parse_sweep(with_(scenes={"fig4_fluctuations": {"method": "exact"}}, **base)))


def test_the_covariance_march_covers_the_collapse_range_and_stops_soon_after():
    """fig4's exact Delta W^2(t) must reach t = 2 L_s^2 (the collapse reads [0.05, 2]): the march
    stops at the first recorded depth at or beyond it, or at the schedule's end if that is sooner;
    the plan records that depth itself wherever a scene reads Delta W^2(t) (not the next depth of
    the log schedule, up to 25 % deeper), for every method, so that every fit sees the same depths."""
    from pipeline.model import make_lattice
    from pipeline.plan import COLLAPSE_DEPTH, covariance_depth

    lat = make_lattice("chain", 50, "absorbing")
    need = COLLAPSE_DEPTH * lat.scale_length**2
    schedule = [0, 10, 1000, 4000, 5200, 6000, 19000]
    assert covariance_depth(lat, schedule) == 5200 and 5200 >= need > 4000
    assert covariance_depth(lat, [0, 10, 1000]) == 1000
    # the plan records the collapse's end itself, for the exact march and the Monte Carlo alike
    for scenes in ({"fig4_fluctuations": {"method": "exact"}},
                   {"fig4_fluctuations": {"method": "exact"}, "fig1_mean_weight": {"method": "monte_carlo"}},
                   {"fig4_fluctuations": {"method": "monte_carlo"}}):
        plan = plan_sweep(parse_sweep(with_(axes__L=[50], axes__boundary=["absorbing"], scenes=scenes)))
        (pp,) = plan.points
        assert 5101 - 1 < need <= 5101 and pp.covariance_depth == 5101 and 5101 in pp.schedule, scenes
        assert all(5101 in t.depths and t.covariance_depth == 5101 for t in plan.exact_tasks)
        if pp.observables.depths:
            assert set(pp.schedule) == set(pp.observables.depths)
    # no scene reads Delta W^2(t): no such depth
    plan = plan_sweep(parse_sweep(with_(axes__L=[50], axes__boundary=["absorbing"],
                                        scenes={"fig1_mean_weight": {"method": "exact"}})))
    assert 5101 not in plan.points[0].schedule


def test_a_dataset_too_large_for_the_machine_is_refused_before_any_work(monkeypatch):
    """The dataset is dense over the axes' product: a plan whose arrays would take more than half
    the machine's memory is refused at planning time, with the size and what to do, not after
    its tasks ran (here with the machine's memory made small)."""
    import pytest

    from pipeline import machine
    from pipeline.plan import dense_bytes
    from pipeline.errors import PlanError

    s = parse_sweep(with_(scenes={"fig2_profile": {"method": "monte_carlo"}}))
    need = dense_bytes(plan_sweep(s))
    monkeypatch.setattr(machine, "machine_memory_bytes", lambda: int(1.5 * need))
    with pytest.raises(PlanError, match=r"the dataset would need ~.* GiB .* dense over the axes' product"):
        plan_sweep(s)
    monkeypatch.setattr(machine, "machine_memory_bytes", lambda: int(2.5 * need))
    plan_sweep(s)


def test_per_realisation_profiles_are_dropped_when_their_dense_array_would_be_too_large(monkeypatch):
    """Each point keeps its realisations' window profiles only while the dataset's array of them
    (every slot of the axes' product, with the largest realisation count and layer) stays within
    REALISATION_PROFILE_DATASET_BYTES; past it, no point keeps them, and the task identities say so."""
    from pipeline import plan as plan_module

    s = parse_sweep(with_(scenes={"fig2_profile": {"method": "monte_carlo"}}))
    kept = plan_sweep(s)
    assert all(pp.keep_realisation_profiles for pp in kept.points)
    monkeypatch.setattr(plan_module, "REALISATION_PROFILE_DATASET_BYTES", 1000)
    dropped = plan_sweep(s)
    assert not any(pp.keep_realisation_profiles for pp in dropped.points)
    assert {t.hash for t in kept.tasks}.isdisjoint({t.hash for t in dropped.tasks})


def test_an_exact_stationary_solve_too_large_for_the_machine_is_refused_with_its_estimate(monkeypatch):
    """The disk's stationary solve (its D4-adapted basis, up to MAX_SYMMETRIC_SITES beads) is priced
    in memory before any work: a point whose estimate exceeds 80 % of the machine is refused with
    the estimate and what to do (here with the machine's memory made small)."""
    import pytest

    from pipeline import machine
    from pipeline.errors import PlanError
    from pipeline.rates import stationary_estimate
    from pipeline.model.lattice import make_lattice

    s = parse_sweep(with_(axes__lattice=["disk"], axes__L=[24], axes__boundary=["absorbing"],
                          scenes={"table_scaling": {"method": "exact"}}))
    need = stationary_estimate(make_lattice("disk", 24, "absorbing"))[1]
    monkeypatch.setattr(machine, "machine_memory_bytes", lambda: int(need))
    with pytest.raises(PlanError, match=r"^L: the exact stationary solve of disk L = 24 .* would need ~.* GiB"):
        plan_sweep(s)
    # a Monte Carlo point's reference solve that would not fit is left out, not refused
    mc = parse_sweep(with_(axes__lattice=["disk"], axes__L=[24], axes__boundary=["absorbing"],
                           scenes={"table_scaling": {"method": "monte_carlo"}}))
    assert "stationary" not in plan_sweep(mc).points[0].reference_needs
    monkeypatch.setattr(machine, "machine_memory_bytes", lambda: int(1.3 * need))
    assert "stationary" in plan_sweep(s).points[0].exact_needs
    assert "stationary" in plan_sweep(mc).points[0].reference_needs


def test_weights_outside_the_arithmetic_s_range_are_refused_at_planning():
    """A grain weight whose weights' squares would overflow (or be subnormal), and a float32 run
    whose weights outgrow its mantissa, are refused before any work, naming the field: they used
    to run, giving inf variances, variances of 0, or a task that failed in its worker."""
    import re

    import pytest

    from pipeline.errors import PlanError

    for w0 in (1e300, 1e-310):
        value = re.escape(f"{w0:g}")
        with pytest.raises(PlanError, match=rf"^w0: {value} puts the weights at .* \(chain L = 8 absorbing"):
            plan_sweep(parse_sweep(with_(axes__L=[8], axes__w0=[w0], axes__boundary=["absorbing"])))
    deep = with_(axes__L=[8], axes__boundary=["periodic"], precision="float32",
                 window={"start": 2**25, "length": 100, "unit": "layers"},
                 scenes={"fig5_distribution": {"method": "monte_carlo"}})
    with pytest.raises(PlanError, match=r"^precision: float32 is unsafe here: .* > 2\^24 w0 .*L = 8 periodic"):
        plan_sweep(parse_sweep(deep))
    plan_sweep(parse_sweep({**deep, "precision": "float64"}))
    plan_sweep(parse_sweep({**deep, "axes": {**deep["axes"], "boundary": ["absorbing"]}}))  # saturates


def test_auto_scenes_carry_the_marginal_costs_they_were_decided_by_and_the_dry_run_shows_them():
    """``method: auto``: each scene exact moments could serve carries (exact, Monte Carlo) CPU-s.
    At L = 600 with 32 realisations fig4's march (~90 s) is beyond a reference's budget, so Monte
    Carlo (~9 s) is cheaper and chosen; at L = 200 the march (~1.2 s) is cheaper and the scene is exact.
    A scene left to Monte Carlo is one whose exact marginal cost is not the lower."""
    from pipeline.cli.sweep import describe_plan

    plan = plan_sweep(parse_sweep(with_(axes__L=[200, 600], axes__boundary=["absorbing"], realisations=32,
                                        scenes={"fig4_fluctuations": {}, "fig1_mean_weight": {"method": "exact"}})))
    chosen = {}
    for pp in plan.points:
        (scene, exact, mc), = pp.method_costs  # fig1 was asked for exact: no decision, no costs
        assert scene == "fig4_fluctuations" and exact > 0 and mc > 0
        chosen[pp.point.L] = scene in pp.exact_scenes
        if not chosen[pp.point.L]:
            assert exact >= mc
    assert chosen == {200: True, 600: False}
    text = describe_plan(plan)
    assert "method: auto, decided by marginal CPU-seconds" in text
    assert "L=600 absorbing uniform: fig4_fluctuations Monte Carlo (exact " in text
    assert "L=200 absorbing uniform: fig4_fluctuations exact (exact " in text


def _window_only(**more):
    """tiny.yaml with P(v) alone by Monte Carlo and the window's start left to the planner."""
    more = {"window": {"start": "auto", "length": 1, "unit": "L2", "points": 6}} | more
    return parse_sweep(with_(scenes={"fig5_distribution": {"method": "monte_carlo"}}, **more))


def test_a_window_only_monte_carlo_starts_at_the_stationary_mean_where_walls_give_one():
    """``initial: auto``: absorbing points whose Monte Carlo reads the window only start at the
    stationary mean, with a window about half as deep; periodic points and points with a W(t)
    scene by Monte Carlo keep the paper's empty top layer, and so do their tasks' hashes."""
    from pipeline.plan import window_for

    plan = plan_sweep(_window_only())
    for pp in plan.points:
        if pp.point.is_absorbing:
            assert pp.initial == "stationary_mean"
            empty = window_for(plan.sweep, pp.point)
            # the protocol's window (fit ranges, exact depths) stays; the Monte Carlo samples an earlier one
            assert pp.window == empty and pp.observables.window == pp.sampled_window == pp.mc_window
            assert 0.45 * empty[0] < pp.mc_window[0] < 0.6 * empty[0], (pp.mc_window, empty)
            assert all(t.initial == "stationary_mean" and t.identity()["initial"] == "stationary_mean"
                       for t in tasks_for(pp, plan.sweep))
        else:
            assert pp.initial == "empty"
    paper = plan_sweep(_window_only(initial="empty"))
    assert all(pp.initial == "empty" and "initial" not in t.identity()
               for pp in paper.points for t in tasks_for(pp, paper.sweep))
    assert {t.hash for t in paper.tasks}.isdisjoint(t.hash for t in plan.tasks if t.point.is_absorbing)
    transient = plan_sweep(parse_sweep(with_(scenes={"fig5_distribution": {"method": "monte_carlo"},
                                                     "fig1_mean_weight": {"method": "monte_carlo"}},
                                             window={"start": "auto", "length": 1, "unit": "L2"})))
    assert all(pp.initial == "empty" for pp in transient.points)


def test_the_stationary_start_is_refused_where_it_would_misstate_a_transient_or_buys_nothing():
    from pipeline.errors import PlanError

    with pytest.raises(PlanError, match=r"initial: stationary_mean: the Monte Carlo scenes \['fig1_mean_weight'\]"):
        plan_sweep(parse_sweep(with_(initial="stationary_mean", axes__boundary=["absorbing"], scenes={
            "fig1_mean_weight": {"method": "monte_carlo"}, "fig5_distribution": {"method": "monte_carlo"}})))
    with pytest.raises(PlanError, match="initial: stationary_mean: chain L = 8 periodic uniform runs Monte Carlo, "
                                        r"and periodic walls have no stationary mean"):
        plan_sweep(_window_only(initial="stationary_mean"))
    # all of a bead's load to one neighbour: the variance relaxes as slowly as the mean
    singular = {"axes__q_dist": [{"name": "singular"}]}
    assert all(pp.initial == "empty" for pp in plan_sweep(_window_only(**singular)).points)
    with pytest.raises(PlanError, match="initial: stationary_mean: for chain q_dist singular"):
        plan_sweep(_window_only(initial="stationary_mean", axes__boundary=["absorbing"], **singular))
    # an explicit window start is honoured as given, from the paper's top layer unless asked
    fixed = _window_only(window={"start": 1.5, "length": 1, "unit": "L2"})
    assert all(pp.initial == "empty" and pp.window[0] == int(np.ceil(1.5 * pp.point.L**2))
               for pp in plan_sweep(fixed).points)


@pytest.mark.parametrize("lattice,L,boundary,q", [
    ("chain", 40, "absorbing", "uniform"), ("chain", 30, "absorbing", {"name": "dirichlet", "alpha": 0.3}),
    ("chain", 30, "absorbing", {"name": "two_valued", "p": 0.8}), ("chain3", 30, "absorbing", "uniform"),
    ("box", 14, "absorbing", "uniform"), ("box", 12, ["absorbing", "periodic"], "uniform"),
    ("disk", 9, "absorbing", "uniform"), ("hcp", 12, "absorbing", "uniform"),
    # below the probe's size the probe is the point itself
    ("chain", 5, "absorbing", "uniform"), ("disk", 4, "absorbing", {"name": "weak", "epsilon": 0.5})])
def test_the_stationary_start_window_is_stationary_by_the_exact_moments(lattice, L, boundary, q):
    """Checked against the exact march at the point's own size (beyond the planner's small probe):
    from the stationary mean, at the window's start Delta W^2 and the mean local variance are
    within the tolerance of the stationary state, and were not at 0.85 of that depth; the mean
    never moves."""
    from pipeline.model.exact import stationary, stationary_mean, transient

    tol = 1e-3
    s = parse_sweep(with_(axes={"lattice": [lattice], "L": [L], "boundary": [boundary], "q_dist": [q]},
                          scenes={"fig5_distribution": {"method": "monte_carlo"}},
                          window={"start": "auto", "length": 1, "unit": "L2", "transient_tolerance": tol}))
    (pp,) = plan_sweep(s).points
    assert pp.initial == "stationary_mean"
    lat = pp.point.build_lattice()
    st = stationary(lat, pp.point.q_dist, 1.0)
    m0 = stationary_mean(lat, 1.0)[0]
    t0 = pp.sampled_window[0]
    early, start = transient(lat, pp.point.q_dist, 1.0, [int(0.85 * t0), t0], initial_mean=m0)

    def deviation(m):
        ref = st[m.depth % lat.n_parity]
        return max(abs(m.weight_variance / ref.weight_variance - 1),
                   abs(m.mean_local_variance / ref.mean_local_variance - 1))

    assert deviation(start) <= tol, (t0, deviation(start))
    assert deviation(early) > tol, (t0, deviation(early))
    np.testing.assert_allclose(start.mean, st[t0 % lat.n_parity].mean, rtol=1e-10)


def test_p_of_v_in_the_window_is_the_same_law_from_either_top_layer():
    """The tasks the sweep runs for P(v) alone, from the empty top layer (window at ~5.6 L^2) and
    from the stationary mean (~3.1 L^2), give the same P(v) over the window: every bin's mean count
    per realisation agrees within 4 standard errors (over realisations, 8192 of each; chain L = 12,
    walls), the tail included."""
    from pipeline.execute import compute_task

    def counts(initial):
        s = parse_sweep(with_(axes={"lattice": ["chain"], "L": [12], "boundary": ["absorbing"]},
                              realisations=8192, initial=initial, histogram={"bins": 16, "v_max": 2.4},
                              scenes={"fig5_distribution": {"method": "monte_carlo"}},
                              window={"start": "auto", "length": 2, "unit": "L2"}, task_seconds=100.0))
        (pp,) = plan_sweep(s).points
        assert pp.initial == initial
        rows = [compute_task(t).realisation_histogram[:, 1:-1] for t in tasks_for(pp, s)]
        return pp.sampled_window, np.concatenate(rows).astype(float)

    (w_empty, a), (w_mean, b) = counts("empty"), counts("stationary_mean")
    assert w_mean[0] < 0.6 * w_empty[0]
    se = np.sqrt(a.var(axis=0, ddof=1) / len(a) + b.var(axis=0, ddof=1) / len(b))
    z = (a.mean(axis=0) - b.mean(axis=0)) / se
    assert np.all(np.isfinite(z)) and np.max(np.abs(z)) < 4, z
    # power: the tail's bins are in the test (v up to 2.4, ~4x the mean of v), with counts to compare
    assert b[:, -1].mean() > 0.01 * b[:, 0].mean()


def test_a_block_beyond_this_machine_is_refused_by_the_planner_not_the_sweep_file(monkeypatch):
    """The sweep file's validity is the same on every machine (``spec.MAX_SITES``); whether a block
    of realisations fits this machine's memory is the planner's check: a sweep valid here loads
    on a machine of 1 GiB, and its plan is refused there naming the lattice, L and the memory."""
    from pipeline import machine
    from pipeline.errors import PlanError

    spec = {"name": "big", "seed": 1, "axes": {"lattice": ["box"], "L": [600], "boundary": ["absorbing"]},
            "depths": {"max": 4, "unit": "layers", "points": 2}, "realisations": 32,
            "scenes": {"fig1_mean_weight": {"method": "monte_carlo"}}}
    monkeypatch.setattr(machine, "machine_memory_bytes", lambda: 2**30)
    sweep = parse_sweep(spec)  # valid: 360 000 beads per layer, within MAX_SITES
    with pytest.raises(PlanError, match=r"^lattice box with L = 600 has ~3\.6e\+05 beads per layer; .* "
                                        r"~1\.0 GiB per worker; this machine has 1\.0 GiB"):
        plan_sweep(sweep)
    monkeypatch.setattr(machine, "machine_memory_bytes", lambda: 64 * 2**30)
    assert plan_sweep(sweep).points


def _identity_cases():
    """A Monte Carlo task and an exact task of a small sweep, and each of their fields changed."""
    import dataclasses

    from pipeline.model.records import Histogram, Observables

    spec = {"name": "ident", "seed": 1, "axes": {"lattice": ["chain"], "L": [8], "boundary": ["absorbing"]},
            "realisations": 64, "depths": {"max": 2, "unit": "L2", "points": 5},
            "window": {"start": "auto", "length": 1, "unit": "L2", "points": 4},
            "scenes": {"fig4_fluctuations": {"method": "monte_carlo"}, "fig1_mean_weight": {"method": "exact"}}}
    plan = plan_sweep(parse_sweep(spec))
    task, exact = plan.tasks[0], plan.exact_tasks[0]
    o = task.observables
    point = dataclasses.replace(task.point, L=10)
    obs = [dataclasses.replace(o, depths=o.depths + (999,)), dataclasses.replace(o, profile_depths=(3,)),
           dataclasses.replace(o, window=(1, 50)), dataclasses.replace(o, window_stride=o.window_stride + 2),
           dataclasses.replace(o, histogram=Histogram(0.0, 2.0, 10, 1.0, False))]
    tasks = ([dataclasses.replace(task, point=point), dataclasses.replace(task, start=task.start + 32),
              dataclasses.replace(task, stop=task.stop + 32), dataclasses.replace(task, seed=task.seed + 1),
              dataclasses.replace(task, precision="float32"),
              dataclasses.replace(task, keep_realisation_profiles=not task.keep_realisation_profiles),
              dataclasses.replace(task, initial="stationary_mean")]
             + [dataclasses.replace(task, observables=x) for x in obs])
    exacts = [dataclasses.replace(exact, point=point), dataclasses.replace(exact, needs=exact.needs | {"window"}),
              dataclasses.replace(exact, depths=exact.depths + (999,)), dataclasses.replace(exact, window=(1, 50)),
              dataclasses.replace(exact, stride=exact.stride + 2),
              dataclasses.replace(exact, covariance_depth=exact.covariance_depth + 5)]
    return task, tasks, exact, exacts


def test_every_field_of_a_task_names_its_file():
    """A task's hash (its file's name) changes with each thing that changes its numbers: the point,
    the realisations, the seed, the precision, kept profiles, the top layer, and every observable;
    an exact task's with its point, what it computes, its depths, window, stride and march depth.
    Equal tasks hash alike, whatever object holds them."""
    import dataclasses

    task, tasks, exact, exacts = _identity_cases()
    for base, variants in ((task, tasks), (exact, exacts)):
        hashes = [base.hash] + [v.hash for v in variants]
        assert len(set(hashes)) == len(hashes), [i for i, h in enumerate(hashes) if hashes.count(h) > 1]
        assert dataclasses.replace(base).hash == base.hash and base.filename.endswith(".nc")
        assert base.filename == f"{base.FILE_PREFIX}-{base.hash[:32]}.nc"
    assert task.identity()["seed"] == task.seed and task.identity()["realisations"] == [task.start, task.stop]
    assert exact.identity()["kind"] == "exact" and "kind" not in task.identity()


@pytest.mark.parametrize("lattice,q,sampler", [("box3", "uniform", "spacings"), ("box4", "weak(0.3)", "spacings"),
                                               ("box3", "dirichlet(2)", "dirichlet"), ("box", "uniform", None),
                                               ("chain", "weak(0.3)", None)])
def test_a_task_names_the_sampler_that_drew_its_fractions(lattice, q, sampler):
    """Uniform and weak q on box3/box4 are drawn by sorted spacings, Dirichlet q by the Beta tables:
    each names its sampler in the task's identity (results of another sampler are never reused);
    the other lattices' tasks carry neither name, so their hashes are those of before."""
    from pipeline.model.records import DIRICHLET_SAMPLER, SPACINGS_SAMPLER

    spec = {"name": "samp", "seed": 1, "axes": {"lattice": [lattice], "L": [4], "boundary": ["absorbing"],
                                                "q_dist": [q]},
            "realisations": 32, "depths": {"max": 1, "unit": "L2", "points": 3},
            "scenes": {"fig1_mean_weight": {"method": "monte_carlo"}}}
    ident = plan_sweep(parse_sweep(spec)).tasks[0].identity()
    assert ident.get("spacings_sampler") == (SPACINGS_SAMPLER if sampler == "spacings" else None)
    assert ident.get("dirichlet_sampler") == (DIRICHLET_SAMPLER if sampler == "dirichlet" else None)


def test_the_task_names_stay_those_of_earlier_versions():
    """Same sweep, same seeds -> the same task hashes (files of earlier runs are found and reused,
    and a refactor that renames a key of the identity shows here): the hashes of this small sweep's
    first Monte Carlo and exact tasks as every version since the last landing (f04e94d) gives them.
    A deliberate change of what names a task bumps ``SCHEMA_VERSION`` and updates these."""
    task, _, exact, _ = _identity_cases()
    assert task.hash == "134311403862c9d324d96bf6ca30700be40cfee43c622e7a71b78506a8ff7dd0"
    assert exact.hash == "436ab2335ed51d656b02e3c891a1988d273b0055c4bb9a2a4617380275dd81a3"
