"""A toy scene, written as a scene module of ``pipeline/analysis/scenes/`` is: the whole of a new
scene's code.  It reads only the deepest mean weight of each walled point and compares it with
the exact stationary value (``tests/test_scene_registry.py`` imports it, then unregisters it)."""

import numpy as np

from pipeline.analysis.scenes import Row, SceneResult
from pipeline.scene_registry import Scene, register


def toy_deepest_weight(ds) -> SceneResult:
    r = SceneResult("toy_deepest_weight", "W at the deepest depth")
    for L in ds.L.values:
        p = ds.sel(lattice="chain", L=L, boundary="absorbing", q_dist="uniform", w0=1.0)
        W = p.realisation_weight.dropna("depth_index", how="all").dropna("realisation", how="all")[:, -1]
        r.rows.append(Row(f"W deepest (L={L})", float(W.mean()), float(W.std(ddof=1) / np.sqrt(W.size)),
                          prediction=float(p.exact_saturation_weight), key="W_deep", flaggable=False))
    return r


SCENE = register(Scene(
    "toy_deepest_weight", "W at the deepest depth", frozenset({"depths"}),
    targets=("W_deep",), references=frozenset({"stationary"}), analyse=toy_deepest_weight))
