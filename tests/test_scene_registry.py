"""Scenes as a registry: spec validation, the planner and the report read one table, so a new
scene is one declaration and one analysis function (a toy scene below, added and removed)."""

import importlib
import sys

import pytest

from pipeline.analysis.scenes import analyse
from pipeline.errors import SpecError
from pipeline.plan import plan_sweep
from pipeline.run import run_in_memory
from pipeline.scene_registry import SCENES, scenes, unregister
from pipeline.spec import parse_sweep
from tests.test_spec import with_


@pytest.fixture
def toy_scene():
    """A new scene is one module (``tests/toy_scene.py``): importing it registers it."""
    module = importlib.import_module("tests.toy_scene")
    yield module.SCENE.name
    unregister(module.SCENE.name)
    sys.modules.pop("tests.toy_scene")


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
    import pipeline.analysis.scenes as package

    assert len(scenes()) >= 7 and all(s.analyse is not None for s in SCENES.values())
    # one module per scene, each declaring its own Scene
    import pkgutil

    modules = {m.name for m in pkgutil.iter_modules(package.__path__)} - {"result", "points", "quantities"}
    assert modules == set(scenes()), "a scene without its module, or a module without its scene"
    for name in modules:
        assert getattr(importlib.import_module(f"pipeline.analysis.scenes.{name}"), "SCENE").name == name
