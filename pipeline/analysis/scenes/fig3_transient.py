"""Scene ``fig3_transient``: Transient W(t)/L_s^2 against t/L_s^2, with Janssen fits.

The whole scene in one module: its declaration (what it reads, its boundaries, what the exact
method gives it, its target quantities) and its analysis."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ...model.lattice import HYPERCUBES, RHOMBUS_EIGENVALUE
from ..fits import Fit, fit_slowest_mode, slowest_mode_with_bootstrap
from .result import BOOTSTRAP, Curve, Row, SEED, SceneResult, resamples, analysis_of
from .quantities import JANSSEN_WINDOWS, janssen_law, mean_curve, mean_curve_points, profile_asymptote, scale_words, janssen_fit
from .points import PointData, family_label, point_families

if TYPE_CHECKING:
    import xarray as xr


SLOWEST_MODE_START = 0.3
"""The slowest mode's fit starts at ``t = 0.3 L_s^2``: there the next mode of the mean (9x
faster for the chain) has decayed to ~1 % of the slowest."""


def slowest_mode(p: PointData, B: int | None = None) -> Fit | None:
    """``tau_1`` from ``W(t) = W_s - A exp(-t / tau_1)`` on ``t >= 0.3 L_s^2`` up to the window's
    end; bootstrap error; ``extra["exact"]``: the same fit to the exact W(t), ``extra["mode"]``:
    the exact slowest-mode depth (protocol free)."""
    stop = float(p.ds.window_stop) if "window_stop" in p.ds and np.isfinite(p.ds.window_stop) else math.inf
    Ls2 = p.scale_length**2
    tau0 = p.scalar("exact_slowest_mode_depth") or 8 * Ls2 / math.pi**2
    t, Wr = p.mc()
    Wr = Wr / p.w0  # fitted in units of w0 (the least squares' tolerances are those of numbers ~ L^2)
    if t.size:
        sel = (t >= SLOWEST_MODE_START * Ls2) & (t < stop)
        if sel.sum() < 5 or Wr.shape[0] < 2:
            return None
        f = slowest_mode_with_bootstrap(t[sel], Wr[:, sel], tau0, resamples(B), SEED)
        ref = p.exact_at("exact_mean_weight", t[sel])
        if ref is not None:
            f.extra["exact"] = fit_slowest_mode(t[sel], ref / p.w0, tau0)["tau_1"]
    else:
        t, W = p.exact("exact_mean_weight")
        W = W / p.w0
        sel = (t >= SLOWEST_MODE_START * Ls2) & (t < stop)
        if sel.sum() < 5:
            return None
        f = fit_slowest_mode(t[sel], W[sel], tau0)
        f.errors = {"tau_1": 0.0}
    f.extra["mode"] = p.scalar("exact_slowest_mode_depth")
    return f


def _mean_asymptote(p: PointData) -> float | None:
    """``W_s / L_s^2`` of the continuum profile: chain 2/3 (mean of 4 x (1 - x)), chain3 1/4, disk 1."""
    a = profile_asymptote(p)
    if a is None:
        return None
    if p.lattice == "disk":  # mean of a - c (r/R)^2 over the disk
        return a["a"] - a["c"] / 2
    return a["b"] / 2 - a["c"] / 3


def _tau1_asymptote(p: PointData) -> float | None:
    """``tau_1 / L_s^2`` of eq. 7: ``1 / (Gamma k_1^2)``, ``k_1 = pi / L_w`` per absorbing axis,
    ``j_01 / R`` for the disk, ``k_1^2 = kappa / L_w^2`` in hcp's rhombus."""
    g = float(p.ds.continuum_gamma)
    if p.lattice == "disk":
        return 1 / (g * 2.404825557695773**2)
    if p.lattice in ("chain", "chain3"):
        return 1 / (g * math.pi**2)
    if p.lattice in HYPERCUBES and p.boundary == "absorbing":  # the d-cube: d walled axes
        return 1 / (HYPERCUBES[p.lattice] * g * math.pi**2)
    if p.lattice == "hcp" and p.boundary == "absorbing":  # the 60-degree rhombus
        return 1 / (g * RHOMBUS_EIGENVALUE)
    return None


def scene_fig3(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig3_transient", "Transient W(t)/L_s^2 against t/L_s^2, with Janssen fits")
    pts = mean_curve_points(ds, r)
    if pts is None:
        return r
    for key, fam in point_families(pts).items():
        curves = []
        for p in fam:
            t, W, se, tag = mean_curve(p, "fig3_transient")
            Ls2 = p.scale_length**2
            norm = Ls2 * p.w0
            curves.append(Curve(f"L = {p.L}{tag}", t / Ls2, W / norm, None if se is None else se / norm, L=p.L))
            f = janssen_fit(p, scene="fig3_transient")
            tt = np.linspace(0, t.max(), 200)
            curves.append(Curve(f"Janssen, L = {p.L}", tt / Ls2, janssen_law(tt, f) / norm, L=p.L, style="fit"))
            ex = f.extra.get("exact")
            lo, hi = f.extra["fit_window"]
            sysd = f.extra["systematic"]
            proto = f"fit t in [{lo:.0f}, {hi:.0f}] (to the window's end), unweighted"
            asym_W = _mean_asymptote(p)
            r.rows.append(Row(f"W_s / L_s^2 (L = {p.L})", f["W_s"] / norm, f.err("W_s") / norm,
                              None if ex is None else ex["W_s"] / norm, note=proto,
                              asymptotic=asym_W, systematic=sysd["W_s"] / norm, key="W_s", L=p.L, family=key))
            r.rows.append(Row(f"t_s / L_s^2 (L = {p.L})", f["t_s"] / Ls2, f.err("t_s") / Ls2,
                              None if ex is None else ex["t_s"] / Ls2, note=proto,
                              systematic=sysd["t_s"] / Ls2, key="t_s", L=p.L, family=key))
            sm = slowest_mode(p)
            if sm is not None:
                mode = sm.extra.get("mode")
                r.rows.append(Row(f"tau_1 / L_s^2, slowest mode (L = {p.L})", sm["tau_1"] / Ls2, sm.err("tau_1") / Ls2,
                                  None if sm.extra.get("exact") is None else sm.extra["exact"] / Ls2,
                                  note=(f"W_s - A exp(-t/tau_1) on t in [{sm.extra['fit_window'][0]:.0f}, "
                                        f"{sm.extra['fit_window'][1]:.0f}]"
                                        + (f"; exact slowest mode (protocol free): {mode / Ls2:.5f}" if mode else "")),
                                  asymptotic=_tau1_asymptote(p), key="tau_1", L=p.L, family=key))
        r.panels.append({"title": family_label(key), "xlabel": "t / L_s^2", "ylabel": "W(t) / L_s^2 [w0]",
                         "xscale": "linear", "yscale": "linear", "curves": curves})
        exact_only = all(p.method("fig3_transient") == "exact" or not p.mc()[0].size for p in fam)
        errors = "the exact W(t): no statistical error" if exact_only else \
            f"errors: bootstrap over realisations ({BOOTSTRAP} resamples)"
        r.notes.append(f"{family_label(key)}: Janssen fit W_s (1 - exp(-t/t_s)), unweighted, over every recorded "
                       f"depth from 0 to the end of the stationary window; {errors}. Systematic: half the spread of the same fit over the windows "
                       f"t < {', '.join(f'{k:g}' for k in JANSSEN_WINDOWS)} L_s^2 and the standard one (of "
                       f"{janssen_fit(fam[0], scene='fig3_transient').extra['systematic_source']}): the "
                       f"single exponential is not the transient's law, so t_s depends on the window. Prediction: "
                       f"the same fit to the exact W(t) on the same depths. {scale_words(key[0])}.")
    r.reading = ("In scaled variables the transients of all sizes collapse: t_s ~ L^2 and W_s ~ L^2. Janssen's "
                 "single exponential is an approximation (the exact transient is a sum of modes), so t_s carries "
                 "a window systematic; the slowest mode's depth tau_1 does not.")
    return r


SCENE = analysis_of("fig3_transient", scene_fig3)
