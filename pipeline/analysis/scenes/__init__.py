"""Scene analyses: dataset -> numbers, curves and fits for each figure and table of the paper.

One module per scene (``fig1_mean_weight.py``, ...), each the analysis of a scene declared in
:data:`pipeline.scene_registry.SHIPPED` (what it reads, its boundaries, what the exact method
gives it, its target quantities), recorded by name with ``analysis_of``; every module of this
package is imported here.  Shared pieces: :mod:`.result` (rows, curves, the flag rule), :mod:`.points` (dataset
access), :mod:`.quantities` (stationary moments, widths, Janssen fits, laws in L).

Reads the dataset only (variables and attributes); knows nothing of how it was produced.
Every scene returns a :class:`SceneResult`; a scene whose data are missing says so in
``missing`` instead of failing.  Uncertainties of fitted quantities come from a bootstrap over
realisations (``B`` resamples, fixed seed) where per-realisation data exist.
"""

from __future__ import annotations

import importlib
import math
import pkgutil
from typing import TYPE_CHECKING


from ...scene_registry import scenes as registered_scenes
from .points import PointData, points, shared_points
from .result import ANALYSES, BOOTSTRAP, FLAG_SIGMAS, SEED, Curve, Row, SceneResult

if TYPE_CHECKING:
    import xarray as xr

_SHARED = {"result", "points", "quantities"}
for _module in pkgutil.iter_modules(__path__):
    if _module.name not in _SHARED:
        importlib.import_module(f"{__name__}.{_module.name}")

__all__ = ["BOOTSTRAP", "FLAG_SIGMAS", "SEED", "Curve", "PointData", "Row", "SceneResult",
           "achieved_errors", "achieved_errors_by_size", "analyse", "largest_errors", "points"]


def achieved_errors(ds: xr.Dataset, targets: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    """The standard error each target quantity has reached in ``ds``: the largest over the rows
    of the scene that carry that quantity's key (families and sizes); inf where not measurable."""
    return largest_errors(achieved_errors_by_size(ds, targets))


def achieved_errors_by_size(ds: xr.Dataset, targets: dict[str, dict[str, float]]
                            ) -> dict[str, dict[str, dict[int | None, float]]]:
    """``{scene: {key: {L: error}}}``: the largest standard error of the rows that carry each
    target quantity's key, by the one size ``L`` a row is measured at (``Row.L``; ``None``: rows
    that fit or collapse several sizes, and a quantity with no row at all); inf where not
    measurable."""
    out: dict[str, dict[str, dict[int | None, float]]] = {}
    for res in analyse(ds, list(targets)):
        by_key = {}
        for key in targets[res.name]:
            errs: dict[int | None, float] = {}
            for row in res.rows:
                if row.key == key:
                    e = row.error if math.isfinite(row.error) else math.inf
                    errs[row.L] = max(errs.get(row.L, 0.0), e)
            by_key[key] = errs or {None: math.inf}
        out[res.name] = by_key
    return out


def largest_errors(by_size: dict[str, dict[str, dict[int | None, float]]]) -> dict[str, dict[str, float]]:
    """:func:`achieved_errors_by_size` reduced to the largest error of each quantity."""
    return {s: {k: max(v.values()) for k, v in keys.items()} for s, keys in by_size.items()}


def analyse(ds: xr.Dataset, scenes: list[str] | None = None) -> list[SceneResult]:
    """Every scene's result on ``ds`` (default: the sweep's scenes, from its attributes); a scene
    with no analysis, or whose analysis fails, is reported as missing and the others still run."""
    known = registered_scenes()  # the shipped scenes and the plug-ins' (entry points)
    names = scenes or [s for s in ds.attrs.get("sweep_scenes", "").split(",") if s] or list(known)
    out = []
    with shared_points():
        for name in names:
            fn = (ANALYSES.get(name) or known[name].analyse) if name in known else None
            if fn is None:
                out.append(SceneResult(name, name, missing=f"unknown scene {name!r}"))
                continue
            try:
                out.append(fn(ds))
            except Exception as e:  # a failing scene is reported, the others still render
                out.append(SceneResult(name, name, missing=f"analysis failed: {type(e).__name__}: {e}"))
    return out
