"""Scene ``fig4_fluctuations``: Fluctuations Delta W^2 / L_s^(2 zeta) against t/L_s^2, and the width.

The whole scene in one module: its declaration (what it reads, its boundaries, what the exact
method gives it, its target quantities) and its analysis."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..fits import Fit, fit_collapse, variance_curves, zeta_with_bootstrap
from .result import BOOTSTRAP, Curve, Row, SEED, SceneResult, analysis_of
from .points import PointData, family_label, point_families, points_with
from .quantities import exact_power, family_law, scale_words, width_rows, stationary

if TYPE_CHECKING:
    import xarray as xr


def _items(fam: list[PointData]):
    return [(*p.mc(), p.scale_length) for p in fam]


def scene_fig4(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig4_fluctuations", "Fluctuations Delta W^2 / L_s^(2 zeta) against t/L_s^2, and the width")
    pts = points_with(ds, ("weight_variance", "exact_weight_variance"), r,
                       "no absorbing point with Delta W^2(t) (Monte Carlo or exact) in this dataset")
    if pts is None:
        return r
    dims: set[int] = set()
    for key, fam in point_families(pts).items():
        d = int(fam[0].ds.dimension)
        pred = (4 - d) / 2
        paper = "1.50 ± 0.05" if key[0] == "chain" else ""
        if len(fam) < 2:
            r.notes.append(f"{family_label(key)}: one size only; no collapse possible")
            continue
        exact_curves = []
        for p in fam:
            t, v = p.exact("exact_weight_variance")
            ok = (t > 0) & (v > 0)
            exact_curves.append((t[ok] / p.scale_length**2, v[ok], p.scale_length) if ok.sum() >= 2 else None)
        all_mc = all(p.mc()[0].size and p.method("fig4_fluctuations") != "exact" for p in fam)
        note = ""
        if all_mc:
            zc = zeta_with_bootstrap(_items(fam), BOOTSTRAP, SEED)
            curves_v = variance_curves(_items(fam))
            zex = None
            if all(c is not None for c in exact_curves):
                try:
                    zex = fit_collapse(exact_curves, zc.extra["tau_range"])[0]
                except ValueError:
                    zex = None
            if zex is None:
                note = "; no exact Delta W^2(t) at every size (the covariance march costs too much there): not flagged"
        else:  # exact curves where the point has them, the Monte Carlo variance elsewhere
            curves_v = []
            for p, ec in zip(fam, exact_curves):
                if ec is not None and (p.method("fig4_fluctuations") == "exact" or not p.mc()[0].size):
                    curves_v.append(ec)
                else:
                    curves_v += variance_curves([(*p.mc(), p.scale_length)])
            z, grid = fit_collapse(curves_v)
            exact_only = all(p.method("fig4_fluctuations") == "exact" or not p.mc()[0].size for p in fam)
            zc = Fit({"zeta": z}, {"zeta": 0.0 if exact_only else math.nan},
                     {"tau_range": (math.exp(grid[0]), math.exp(grid[-1]))})
            zex = None
        zeta, dz = zc["zeta"], zc.err("zeta")
        lo, hi = zc.extra["tau_range"]
        r.rows.append(Row("zeta (collapse)", zeta, dz, zex, paper,
                          f"t/L_s^2 in [{lo:.3g}, {hi:.3g}]" + ("" if all_mc else "; exact curves: no statistical error")
                          + note, asymptotic=pred, key="zeta", family=key))
        st = [stationary(p) for p in fam]
        Ls = np.array([p.scale_length for p in fam])
        pl, w = family_law(Ls, [s["dW2"] for s in st], [s["dW2_err"] for s in st])
        pex = None if pl.err("p") == 0 else exact_power(Ls, [s.get("dW2_exact") for s in st], w)
        r.rows.append(Row("zeta (slope of stationary Delta W^2 vs L_s, / 2)", pl["p"] / 2, pl.err("p") / 2,
                          None if pex is None else pex / 2, asymptotic=pred, key="zeta_slope", family=key))
        width_rows(r, fam, Ls)
        for z, title in ((zeta, f"collapse at the fitted zeta = {zeta:.3f}"), (0.5, "at zeta = 1/2 (eq. b10, white noise)")):
            curves = [Curve(f"L_s = {L:.4g}", tau, v / L ** (2 * z), L=int(round(L))) for tau, v, L in curves_v]
            r.panels.append({"title": f"{family_label(key)}: {title}", "xlabel": "t / L_s^2",
                             "ylabel": f"Delta W^2 / L_s^(2 x {z:.3g}) [w0^2]", "xscale": "log",
                             "yscale": "log", "curves": curves, "xlim": (lo, hi)})
        how = ("exact curves, no statistical error" if not all_mc and zc.err("zeta") == 0 else
               f"error: bootstrap over realisations ({BOOTSTRAP} resamples). Prediction: the same collapse of "
               f"the exact Delta W^2(t) on the same depths and range; slopes: the same weighted fit to the exact "
               f"stationary values")
        r.notes.append(f"{family_label(key)} (d = {d}, law zeta = (4 - d)/2 = {pred:g}): collapse cost = mean over a "
                       f"40-point grid in log(t/L_s^2) of the variance across sizes of log(Delta W^2) - 2 zeta log L_s, "
                       f"minimised over zeta; {how}. {scale_words(key[0])}.")
        dims.add(d)
    laws = ", ".join(f"{(4 - d) / 2:g} in d = {d}" for d in sorted(dims))
    r.reading = (f"The fluctuations collapse with zeta near (4 - d)/2 ({laws}: eq. b11, noise correlated in depth); "
                 "the white-noise exponent (2 - d)/2 (eq. b10) leaves the curves of different sizes far apart. The width "
                 "(local roughness, eq. b0) grows with its own exponent, near 2: it is the observable that tells "
                 "the q-model from an additive frozen noise, which gives (4 - d)/2 for it too.")
    return r


SCENE = analysis_of("fig4_fluctuations", scene_fig4)
