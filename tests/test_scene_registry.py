"""Scenes as a registry: spec validation, the planner and the report read one table, so a new
scene is one declaration and one analysis function (a toy scene below, added and removed)."""

import importlib
import subprocess
import sys
from pathlib import Path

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
    from pipeline.scene_registry import SHIPPED

    assert len(SHIPPED) >= 7 and {s.name for s in SHIPPED} <= set(scenes())
    # the spec and the planner read the declarations alone: the analysis is not imported for them
    check = subprocess.run([sys.executable, "-c", "import sys; from pipeline.plan import plan_sweep; "
                            "from pipeline.scene_registry import scenes; scenes(); "
                            "print('pipeline.analysis' in sys.modules)"], capture_output=True, text=True)
    assert check.stdout.strip() == "False", check.stderr
    import pipeline.analysis.scenes as package

    # one analysis module per shipped scene, recorded under the declaration's name
    import pkgutil

    modules = {m.name for m in pkgutil.iter_modules(package.__path__)} - {"result", "points", "quantities"}
    assert modules == {s.name for s in SHIPPED}, "a scene without its module, or a module without its scene"
    for name in modules:
        module = importlib.import_module(f"pipeline.analysis.scenes.{name}")
        assert module.SCENE is SCENES[name] and package.ANALYSES[name].__module__ == module.__name__
    assert all(package.ANALYSES.get(s.name) or s.analyse for s in SCENES.values())


def test_a_plug_in_scene_installed_by_entry_point_runs_from_the_command_line(tmp_path):
    """A toy plug-in package, installed into the environment as an importable package with its
    distribution metadata (``*.dist-info/entry_points.txt``, group ``pipeline.scenes``): the
    command line validates a sweep that names its scene, the planner runs what it reads, and the
    report shows its rows."""
    import csv
    import os
    import subprocess
    import sys

    import yaml

    root = Path(__file__).resolve().parents[1]
    site = tmp_path / "site"
    pkg = site / "toy_plugin"
    pkg.mkdir(parents=True)
    (pkg / "__init__.py").write_text((root / "tests" / "toy_scene.py").read_text()
                                     .replace("toy_deepest_weight", "toy_plugin_weight"))
    info = site / "toy_plugin-0.1.dist-info"
    info.mkdir()
    (info / "METADATA").write_text("Metadata-Version: 2.1\nName: toy-plugin\nVersion: 0.1\n")
    (info / "entry_points.txt").write_text("[pipeline.scenes]\ntoy_plugin_weight = toy_plugin\n")
    spec = yaml.safe_load((root / "tests" / "data" / "tiny.yaml").read_text())
    spec.update(name="toy", axes={"lattice": ["chain"], "L": [6, 8], "boundary": ["absorbing"]},
                scenes={"toy_plugin_weight": {"method": "monte_carlo"}})
    f = tmp_path / "toy.yaml"
    f.write_text(yaml.safe_dump(spec))
    env = dict(os.environ, PYTHONPATH=os.pathsep.join([str(site), str(root)]))
    out = subprocess.run([sys.executable, "-m", "pipeline", "sweep", str(f), "--out", str(tmp_path / "data"),
                          "--report-dir", str(tmp_path / "rep"), "--scheduler", "sync", "--no-progress"],
                         capture_output=True, text=True, env=env, cwd=tmp_path, timeout=300)
    assert out.returncode == 0, out.stderr[-3000:]
    with open(tmp_path / "rep" / "tables.csv") as t:
        rows = [r for r in csv.DictReader(t) if r["scene"] == "toy_plugin_weight"]
    assert len(rows) == 2 and all(r["quantity"] == "W_deep" for r in rows)
    # without the plug-in the same file is refused, naming the scene
    bare = subprocess.run([sys.executable, "-m", "pipeline", "sweep", str(f), "--dry-run"], capture_output=True,
                          text=True, env=dict(os.environ, PYTHONPATH=str(root)), cwd=tmp_path, timeout=120)
    assert bare.returncode == 2 and "toy_plugin_weight" in bare.stderr
