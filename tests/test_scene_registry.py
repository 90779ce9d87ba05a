"""Scenes as a registry: spec validation, the planner and the report read one table, so a new
scene is one declaration and one analysis function (a toy scene below, added and removed)."""

import numpy as np
import pytest

from pipeline.analysis.scenes import Row, SceneResult, analyse
from pipeline.errors import SpecError
from pipeline.plan import plan_sweep
from pipeline.run import run_in_memory
from pipeline.scene_registry import SCENES, Scene, analysis, register, unregister
from pipeline.spec import parse_sweep
from tests.test_spec import with_


@pytest.fixture
def toy_scene():
    """A scene that reads only the deepest mean weight of each walled point, compared with the
    exact stationary value: the whole of a new scene's code."""
    register(Scene("toy_deepest_weight", "W at the deepest depth", frozenset({"depths"}),
                   targets=("W_deep",), references=frozenset({"stationary"})))

    @analysis("toy_deepest_weight")
    def toy(ds):
        r = SceneResult("toy_deepest_weight", "W at the deepest depth")
        for L in ds.L.values:
            p = ds.sel(lattice="chain", L=L, boundary="absorbing", q_dist="uniform", w0=1.0)
            W = p.realisation_weight.dropna("depth_index", how="all").dropna("realisation", how="all")[:, -1]
            r.rows.append(Row(f"W deepest (L={L})", float(W.mean()), float(W.std(ddof=1) / np.sqrt(W.size)),
                              prediction=float(p.exact_saturation_weight), key="W_deep", flaggable=False))
        return r

    yield "toy_deepest_weight"
    unregister("toy_deepest_weight")


def test_a_new_scene_is_validated_planned_and_analysed(toy_scene):
    sweep = parse_sweep(with_(scenes={toy_scene: {"method": "monte_carlo", "targets": {"W_deep": 1.0}}},
                              realisations=64, depths__max=8))
    plan = plan_sweep(sweep)
    assert plan.points and all(pp.point.is_absorbing for pp in plan.points)  # its boundaries only
    assert all(pp.observables.depths and pp.observables.histogram is None for pp in plan.points)
    assert all("stationary" in pp.reference_needs for pp in plan.points)  # its exact reference
    (res,) = analyse(run_in_memory(plan))
    assert res.name == toy_scene and len(res.rows) == 2
    for row in res.rows:  # at 8 L^2 the mean has saturated: within 4 standard errors of exact
        assert abs(row.value - row.prediction) < 4 * row.error, row
    with pytest.raises(SpecError, match="unknown quantity 'W_shallow'"):
        parse_sweep(with_(scenes={toy_scene: {"targets": {"W_shallow": 1.0}}}))


def test_unknown_scenes_are_refused_and_every_registered_scene_has_an_analysis():
    with pytest.raises(SpecError, match="scenes.fig7_spectrum: unknown scene"):
        parse_sweep(with_(scenes={"fig7_spectrum": {}}))
    import pipeline.analysis.scenes  # noqa: F401 - attaches the analyses

    assert len(SCENES) >= 7 and all(s.analyse is not None for s in SCENES.values())
