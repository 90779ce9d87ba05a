"""Scene ``fig1_mean_weight``: Mean weight W(t) against depth (periodic: linear; walls: saturation).

The whole scene in one module: its declaration (what it reads, its boundaries, what the exact
method gives it, its target quantities) and its analysis."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .result import Curve, SceneResult, analysis_of
from .quantities import janssen_law, mean_curve, mean_curve_points, janssen_fit

if TYPE_CHECKING:
    import xarray as xr


def scene_fig1(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig1_mean_weight", "Global mean weight W(t) (eq. c1)")
    pts = mean_curve_points(ds, r)
    if pts is None:
        return r
    curves = []
    tmax = 0.0
    for p in sorted(pts, key=lambda p: p.L):
        t, W, se, tag = mean_curve(p)
        curves.append(Curve(f"L = {p.L}, absorbing{tag}", t + 1, W / p.w0, None if se is None else se / p.w0, L=p.L))
        f = janssen_fit(p, scene="fig1_mean_weight")
        tt = np.geomspace(1, t.max() + 1, 200)
        curves.append(Curve(f"Janssen fit, L = {p.L}", tt, janssen_law(tt, f) / p.w0, L=p.L, style="fit"))
        tmax = max(tmax, t.max())
    tt = np.geomspace(1, tmax + 1, 100)
    curves.append(Curve("periodic: w0 (t + 1) (exact)", tt, tt, style="theory"))
    r.panels.append({"title": "W(t): periodic grows linearly, walls saturate", "xlabel": "t + 1 [layers]",
                     "ylabel": "W(t) [w0]", "xscale": "log", "yscale": "log", "curves": curves})
    r.reading = ("With periodic walls the mean weight is exactly w0 (t + 1) (conservation); with absorbing "
                 "walls it follows it until the load reaches the walls, then saturates at W_s ~ L^2.")
    return r


SCENE = analysis_of("fig1_mean_weight", scene_fig1)
