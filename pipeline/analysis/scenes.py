"""Scene analyses: dataset -> numbers, curves and fits for each figure and table of the paper.

Reads the dataset only (variables and attributes); knows nothing of how it was produced.
Every scene returns a :class:`SceneResult`; a scene whose data are missing says so in
``missing`` instead of failing.  Uncertainties of fitted quantities come from a bootstrap over
realisations (``B`` resamples, fixed seed) where per-realisation data exist.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field

import numpy as np
import xarray as xr
from scipy import stats as sps

from .fits import (Fit, fit_collapse, fit_exponential_tail, fit_janssen, fit_power_law, fit_profile,
                   fit_profile_bootstrap, janssen_with_bootstrap, variance_curves, zeta_with_bootstrap)

BOOTSTRAP = 200
SEED = 12345
FLAG_SIGMAS = 3.0


@dataclass
class Curve:
    label: str
    x: np.ndarray
    y: np.ndarray
    err: np.ndarray | None = None
    L: int | None = None
    style: str = "data"  # data | fit | theory
    group: str | None = None  # colour key where not L (e.g. the model of a comparison)


@dataclass
class Row:
    """A table row: ``quantity``, measured value +- error, prediction, deviation in sigmas."""

    quantity: str
    value: float
    error: float
    prediction: float | None = None
    paper: str = ""
    note: str = ""

    @property
    def deviation(self) -> float | None:
        if self.prediction is None or not (self.error > 0) or not math.isfinite(self.value):
            return None
        return (self.value - self.prediction) / self.error

    @property
    def flagged(self) -> bool:
        d = self.deviation
        return d is not None and abs(d) > FLAG_SIGMAS


@dataclass
class SceneResult:
    name: str
    title: str
    missing: str | None = None
    panels: list[dict] = field(default_factory=list)  # {"title", "xlabel", "ylabel", "xscale", "yscale", "curves"}
    rows: list[Row] = field(default_factory=list)
    reading: str = ""
    notes: list[str] = field(default_factory=list)


# ------------------------------------------------------------------ dataset access
@dataclass
class PointData:
    lattice: str
    L: int
    boundary: str
    q_dist: str
    w0: float
    ds: xr.Dataset  # the point's slice

    @property
    def span(self) -> float:
        return float(self.ds.wall_span)

    @property
    def scale_length(self) -> float:
        """The length that makes profiles collapse: wall span (chain, box) or radius (disk)."""
        return self.span / 2 if self.lattice == "disk" else self.span

    def depths(self) -> tuple[np.ndarray, np.ndarray]:
        t = self.ds.depth.values
        ok = np.isfinite(t)
        return t[ok], ok

    def realisation_weight(self) -> np.ndarray:
        t, ok = self.depths()
        R = int(self.ds.n_realisations)
        if "realisation_weight" not in self.ds:
            return np.zeros((0, t.size))
        return self.ds.realisation_weight.values[:R][:, ok]

    def mc(self) -> tuple[np.ndarray, np.ndarray]:
        """Depths and per-realisation ``W_r(t)`` where Monte Carlo recorded them."""
        t, _ = self.depths()
        Wr = self.realisation_weight()
        good = np.all(np.isfinite(Wr), axis=0) if Wr.shape[0] else np.zeros(t.size, bool)
        return t[good], Wr[:, good]

    def exact(self, var: str) -> tuple[np.ndarray, np.ndarray]:
        """Depths and values of a depth-resolved exact variable where present."""
        t = self.ds.depth.values
        v = self.ds[var].values if var in self.ds else np.full(t.shape, np.nan)
        ok = np.isfinite(t) & np.isfinite(v)
        return t[ok], v[ok]

    def has(self, var: str) -> bool:
        """Whether the point carries any finite value of ``var``."""
        return var in self.ds and bool(np.any(np.isfinite(self.ds[var].values)))

    def method(self, scene: str) -> str:
        """The method the planner chose for ``scene`` at this point (``scene_methods``)."""
        text = str(self.ds.scene_methods.values) if "scene_methods" in self.ds else ""
        for item in text.split(","):
            name, _, m = item.partition(":")
            if name == scene:
                return m
        return "monte_carlo"

    def window_mask(self, t: np.ndarray) -> np.ndarray:
        if "window_start" not in self.ds:
            return np.zeros(t.shape, bool)
        a, b = float(self.ds.window_start), float(self.ds.window_stop)
        return (t >= a) & (t < b)


def points(ds: xr.Dataset, boundary: str | None = None) -> list[PointData]:
    out = []
    for lat in ds.lattice.values:
        for L in ds.L.values:
            for b in ds.boundary.values:
                if boundary is not None and b != boundary:
                    continue
                for q in ds.q_dist.values:
                    for w0 in ds.w0.values:
                        p = ds.sel(lattice=lat, L=L, boundary=b, q_dist=q, w0=w0)
                        exact = any(v.startswith("exact_") and np.any(np.isfinite(p[v].values))
                                    for v in p.data_vars)
                        if int(p.n_realisations) > 0 or exact:
                            out.append(PointData(str(lat), int(L), str(b), str(q), float(w0), p))
    return out


def _families(pts: list[PointData]) -> dict[tuple, list[PointData]]:
    fam: dict[tuple, list[PointData]] = {}
    for p in pts:
        fam.setdefault((p.lattice, p.boundary, p.q_dist, p.w0), []).append(p)
    return {k: sorted(v, key=lambda p: p.L) for k, v in fam.items()}


def _fam_label(key) -> str:
    lat, b, q, w0 = key
    return f"{lat}, {b}, q: {q}, w0 = {w0:g}"


def _points_with(ds: xr.Dataset, variables: tuple[str, ...], r: SceneResult, missing: str,
                 boundary: str | None = "absorbing"):
    """The points that carry any of ``variables``; none: ``r.missing`` says so, ``None`` is returned."""
    pts = [p for p in points(ds, boundary) if any(p.has(v) for v in variables)]
    if not pts:
        r.missing = missing
        return None
    return pts


def _bootstrap_indices(R: int, B: int = BOOTSTRAP, seed: int = SEED) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, R, size=(B, R))


# ------------------------------------------------------------------ per-point quantities
def stationary(p: PointData, B: int = BOOTSTRAP) -> dict[str, float]:
    """Window averages of ``W`` and ``Delta W^2`` with bootstrap errors over realisations, or the
    exact stationary values (error 0) where the point has them."""
    prefer_exact = "exact" in (p.method("table_scaling"), p.method("fig4_fluctuations"))
    if (p.has("exact_saturation_weight") and p.has("exact_stationary_weight_variance")
            and (prefer_exact or not p.mc()[0].size)):
        return {"W_s": float(p.ds.exact_saturation_weight), "W_s_err": 0.0,
                "dW2": float(p.ds.exact_stationary_weight_variance), "dW2_err": 0.0, "exact": True}
    t, Wr = p.mc()
    m = p.window_mask(t)
    if not m.any() or Wr.shape[0] < 2:
        return {}
    Ww = Wr[:, m]
    W_s = float(Ww.mean())
    dW2 = float(Ww.var(axis=0, ddof=1).mean())
    idx = _bootstrap_indices(Wr.shape[0], B)
    bs_W = np.array([Ww[i].mean() for i in idx])
    bs_v = np.array([Ww[i].var(axis=0, ddof=1).mean() for i in idx])
    return {"W_s": W_s, "W_s_err": float(bs_W.std(ddof=1)), "dW2": dW2, "dW2_err": float(bs_v.std(ddof=1))}


_JANSSEN_CACHE: dict = {}


def janssen_fit(p: PointData, scene: str = "fig3_transient", B: int = BOOTSTRAP) -> Fit:
    """Janssen fit over every recorded depth up to the window's end (the documented fit window),
    errors from a bootstrap over realisations."""
    use_exact = p.has("exact_mean_weight") and (p.method(scene) == "exact" or p.mc()[0].size == 0)
    key = (p.lattice, p.L, p.boundary, p.q_dist, p.w0, id(p.ds.depth.values), B, use_exact)
    if key not in _JANSSEN_CACHE:
        stop = float(p.ds.window_stop) if "window_stop" in p.ds else math.inf
        t, Wr = p.mc()
        if use_exact:
            t, W = p.exact("exact_mean_weight")
            keep = t < stop if np.isfinite(stop) else np.ones_like(t, bool)
            f = fit_janssen(t[keep], W[keep])
            f.errors = {"W_s": 0.0, "t_s": 0.0}
            f.extra["fit_window"] = (float(t[keep].min()), float(t[keep].max()))
            f.extra["exact"] = True
            _JANSSEN_CACHE[key] = f
        else:
            keep = t < stop if np.isfinite(stop) else np.ones_like(t, bool)
            _JANSSEN_CACHE[key] = janssen_with_bootstrap(t[keep], Wr[:, keep], B, SEED)
    return _JANSSEN_CACHE[key]


# ------------------------------------------------------------------ scenes
def scene_fig1(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig1_mean_weight", "Global mean weight W(t) (eq. c1)")
    pts = _mean_curve_points(ds, r)
    if pts is None:
        return r
    curves = []
    tmax = 0.0
    for p in sorted(pts, key=lambda p: p.L):
        t, W, se, tag = _mean_curve(p)
        curves.append(Curve(f"L = {p.L}, absorbing{tag}", t + 1, W / p.w0, None if se is None else se / p.w0, L=p.L))
        f = janssen_fit(p, "fig1_mean_weight")
        tt = np.geomspace(1, t.max() + 1, 200)
        curves.append(Curve(f"Janssen fit, L = {p.L}", tt, _janssen(tt, f) / p.w0, L=p.L, style="fit"))
        tmax = max(tmax, t.max())
    tt = np.geomspace(1, tmax + 1, 100)
    curves.append(Curve("periodic: w0 (t + 1) (exact)", tt, tt, style="theory"))
    r.panels.append({"title": "W(t): periodic grows linearly, walls saturate", "xlabel": "t + 1 [layers]",
                     "ylabel": "W(t) [w0]", "xscale": "log", "yscale": "log", "curves": curves})
    r.reading = ("With periodic walls the mean weight is exactly w0 (t + 1) (conservation); with absorbing "
                 "walls it follows it until the load reaches the walls, then saturates at W_s ~ L^2.")
    return r


def _mean_curve_points(ds, r):
    return _points_with(ds, ("mean_weight", "exact_mean_weight"), r,
                        "no absorbing point with W(t) (Monte Carlo or exact) in this dataset")


def _mean_curve(p: PointData, scene: str = "fig1_mean_weight"):
    """``(t, W, se or None, label tag)``: by the scene's method (exact, or Monte Carlo)."""
    if p.has("mean_weight") and not (p.method(scene) == "exact" and p.has("exact_mean_weight")):
        t, ok = p.depths()
        W, se = p.ds.mean_weight.values[ok], p.ds.mean_weight_se.values[ok]
        good = np.isfinite(W)
        return t[good], W[good], se[good], ""
    t, W = p.exact("exact_mean_weight")
    return t, W, None, " (exact)"


def _janssen(t, f: Fit):
    return f["W_s"] * (1 - np.exp(-t / f["t_s"]))


def scene_fig2(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig2_profile", "Stationary weight profile w/L^2 against x/L (eq. b6 / b7)")
    pts = _points_with(ds, ("profile", "exact_profile"), r,
                       "no absorbing point with a stationary profile (Monte Carlo or exact) in this dataset")
    if pts is None:
        return r
    for key, fam in _families(pts).items():
        curves, allx, ally, alls = [], [], [], []
        lat = key[0]
        boot_all, have_boot, any_exact = [], True, False
        for p in fam:
            exact = p.method("fig2_profile") == "exact" or not p.has("profile")
            any_exact |= exact
            x, y, s, boot = _scaled_profile(p, with_bootstrap=True, exact=exact)
            curves.append(Curve(f"L = {p.L}" + (" (exact)" if exact else ""), x, y, None if exact else s, L=p.L))
            f = fit_profile(x, y, s)
            if exact:  # a fit to exact values: no statistical error
                f.errors = {"a": 0.0, "b": 0.0, "c": 0.0}
                have_boot = False
            elif boot is not None:
                bc = fit_profile_bootstrap(x, boot, s)
                f.errors = dict(zip(("a", "b", "c"), map(float, bc.std(axis=0, ddof=1))))
                boot_all.append(boot)
            else:
                have_boot = False
            paper = lat == "chain"
            r.rows.append(Row(f"b (L = {p.L})", f["b"], f.err("b"), _pred_bc(p), "3.91 ± 0.1" if paper else ""))
            r.rows.append(Row(f"c (L = {p.L})", f["c"], f.err("c"), _pred_bc(p), "3.92 ± 0.1" if paper else ""))
            r.rows.append(Row(f"a (L = {p.L})", f["a"], f.err("a"), 0.0 if lat != "box" else None,
                              "0.02 ± 0.01" if paper else ""))
            allx.append(x), ally.append(y), alls.append(s)
        if lat in ("chain", "chain3", "disk"):
            X, S = np.concatenate(allx), np.concatenate(alls)
            f = fit_profile(X, np.concatenate(ally), S)
            if have_boot and boot_all:
                bc = fit_profile_bootstrap(X, np.concatenate(boot_all, axis=1), S)
                f.errors = dict(zip(("a", "b", "c"), map(float, bc.std(axis=0, ddof=1))))
            elif any_exact:
                all_exact = all(p.method("fig2_profile") == "exact" or not p.has("profile") for p in fam)
                f.errors = {k: (0.0 if all_exact else math.nan) for k in "abc"}
            xx = np.linspace(0, 1, 200)
            curves.append(Curve(f"fit a + b x - c x^2: a = {f['a']:.3f}, b = {f['b']:.3f}, c = {f['c']:.3f}",
                                xx, f["a"] + f["b"] * xx - f["c"] * xx**2, style="fit"))
            g = float(fam[0].ds.continuum_gamma)
            pred = (1 / (2 * g)) * xx * (1 - xx) if lat != "disk" else (1 / (4 * g)) * (1 - xx**2)
            lab = f"continuum (eq. b6): {1 / (2 * g):g} x (1 - x)" if lat != "disk" else f"continuum (eq. b7): {1 / (4 * g):g} (1 - (r/R)^2)"
            curves.append(Curve(lab, xx, pred, style="theory"))
            r.rows.append(Row("b (all L, collapse)", f["b"], f.err("b"), _pred_bc(fam[0]), "3.91 ± 0.1" if lat == "chain" else ""))
            r.rows.append(Row("c (all L, collapse)", f["c"], f.err("c"), _pred_bc(fam[0]), "3.92 ± 0.1" if lat == "chain" else ""))
            r.rows.append(Row("a (all L, collapse)", f["a"], f.err("a"), 0.0, "0.02 ± 0.01" if lat == "chain" else ""))
            how = (f"bootstrap over realisations ({BOOTSTRAP} resamples, each size resampled on its own)"
                   if have_boot else "per-site errors treated as independent (a lower bound: neighbouring "
                   "sites are correlated)")
            r.notes.append(f"{_fam_label(key)}: weighted least squares (1/se^2 per site); parameter errors: {how}. "
                           f"chi^2/dof of the collapse fit with independent errors: {f.extra['chi2_per_dof']:.2f}.")
        xl = "r / R" if lat == "disk" else "x / L  (L = wall separation)"
        r.panels.append({"title": _fam_label(key), "xlabel": xl, "ylabel": "<w> / L^2 [w0]",
                         "xscale": "linear", "yscale": "linear", "curves": curves})
    r.reading = ("The stationary profiles of all sizes collapse in w/L^2 against x/L onto the parabola of "
                 "eq. b6; since E[q] = 1/N the mean profile is exactly the fixed model's, "
                 "4 x (L_w - x) w0 for the chain, so b = c = 4 and a = 0 exactly in these variables.")
    return r


def _pred_bc(p: PointData) -> float | None:
    if p.lattice in ("chain", "chain3"):
        return 1.0 / (2.0 * float(p.ds.continuum_gamma))
    if p.lattice == "disk":
        return 1.0 / (4.0 * float(p.ds.continuum_gamma))
    return None


def _scaled_profile(p: PointData, with_bootstrap: bool = False, B: int = BOOTSTRAP, exact: bool = False):
    """Points ``(x/L, <w>/L^2, se/L^2)`` of both parities (L: wall span, or R for the disk), and,
    where per-realisation profiles are stored, ``B`` bootstrap resamples of ``<w>/L^2``.
    ``exact``: the exact profile, with unit weights in place of errors (equal-weight fits)."""
    prof = p.ds.exact_profile.values if exact else p.ds.profile.values
    se = np.where(np.isfinite(prof), 1e-3 * np.nanmax(prof), np.nan) if exact else p.ds.profile_se.values
    pos = p.ds.position.values  # parity, site, axis
    Ls = p.scale_length
    R = int(p.ds.n_realisations)
    rp = None
    if (with_bootstrap and not exact and "realisation_profile" in p.ds
            and np.isfinite(p.ds.realisation_profile.values[0]).any()):
        rp = p.ds.realisation_profile.values[:R]
        idx = _bootstrap_indices(R, B)
    xs, ys, ss, bs = [], [], [], []
    for par in range(prof.shape[0]):
        ok = np.isfinite(prof[par]) & np.isfinite(pos[par, :, 0])
        if not ok.any():
            continue
        if p.lattice == "disk":
            x = np.hypot(pos[par, ok, 0], pos[par, ok, 1]) / Ls
        elif int(p.ds.dimension) == 2:
            # box: the row nearest the centre line y = L_w / 2
            y = pos[par, :, 1]
            ymid = y[ok][np.argmin(np.abs(y[ok] - p.span / 2))]
            ok &= np.isclose(y, ymid)
            x = pos[par, ok, 0] / Ls
        else:
            x = pos[par, ok, 0] / Ls
        norm = Ls * Ls * p.w0
        xs.append(x), ys.append(prof[par, ok] / norm), ss.append(se[par, ok] / norm)
        if rp is not None:
            sub = rp[:, par, ok] / norm
            bs.append(np.stack([sub[i].mean(axis=0) for i in idx]))
    x, y, s = (np.concatenate(v) for v in (xs, ys, ss))
    o = np.argsort(x)
    boot = np.concatenate(bs, axis=1)[:, o] if bs else None
    if with_bootstrap:
        return x[o], y[o], s[o], boot
    return x[o], y[o], s[o]


def scene_fig3(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig3_transient", "Transient W(t)/L^2 against t/L^2, with Janssen fits")
    pts = _mean_curve_points(ds, r)
    if pts is None:
        return r
    for key, fam in _families(pts).items():
        curves = []
        for p in fam:
            t, W, se, tag = _mean_curve(p, "fig3_transient")
            Ls2 = p.scale_length**2
            curves.append(Curve(f"L = {p.L}{tag}", t / Ls2, W / (Ls2 * p.w0),
                                None if se is None else se / (Ls2 * p.w0), L=p.L))
            f = janssen_fit(p, "fig3_transient")
            tt = np.linspace(0, t.max(), 200)
            curves.append(Curve(f"Janssen, L = {p.L}", tt / Ls2, _janssen(tt, f) / (Ls2 * p.w0), L=p.L, style="fit"))
            r.rows.append(Row(f"W_s / L^2 (L = {p.L})", f["W_s"] / (Ls2 * p.w0), f.err("W_s") / (Ls2 * p.w0)))
            r.rows.append(Row(f"t_s / L^2 (L = {p.L})", f["t_s"] / Ls2, f.err("t_s") / Ls2))
            lo, hi = f.extra["fit_window"]
        r.panels.append({"title": _fam_label(key), "xlabel": "t / L^2", "ylabel": "W(t) / L^2 [w0]",
                         "xscale": "linear", "yscale": "linear", "curves": curves})
        r.notes.append(f"Janssen fit W_s (1 - exp(-t/t_s)) over every recorded depth from 0 to the end of "
                       f"the stationary window (last fit: t in [{lo:.0f}, {hi:.0f}]); errors: bootstrap over "
                       f"realisations ({BOOTSTRAP} resamples).  L here is the wall separation.")
    r.reading = ("In scaled variables the transients of all sizes collapse: t_s ~ L^2 and W_s ~ L^2. Janssen's "
                 "single exponential is an approximation (the exact transient is a sum of modes).")
    return r


def _items(fam: list[PointData]):
    return [(*p.mc(), float(p.L)) for p in fam]


def scene_fig4(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig4_fluctuations", "Fluctuations Delta W^2 / L^(2 zeta) against t/L^2")
    pts = _points_with(ds, ("weight_variance", "exact_weight_variance"), r,
                       "no absorbing point with Delta W^2(t) (Monte Carlo or exact) in this dataset")
    if pts is None:
        return r
    for key, fam in _families(pts).items():
        d = int(fam[0].ds.dimension)
        pred = (4 - d) / 2
        if len(fam) < 2:
            r.notes.append(f"{_fam_label(key)}: one size only; no collapse possible")
            continue
        all_mc = all(p.mc()[0].size and p.method("fig4_fluctuations") != "exact" for p in fam)
        if all_mc:
            zc = zeta_with_bootstrap(_items(fam), BOOTSTRAP, SEED)
            curves_v = variance_curves(_items(fam))
        else:  # exact curves where the point has them, the Monte Carlo variance elsewhere
            curves_v = []
            for p in fam:
                if p.has("exact_weight_variance") and (p.method("fig4_fluctuations") == "exact"
                                                             or not p.mc()[0].size):
                    t, v = p.exact("exact_weight_variance")
                    ok = (t > 0) & (v > 0)
                    curves_v.append((t[ok] / p.L**2, v[ok], float(p.L)))
                else:
                    curves_v += variance_curves([(*p.mc(), float(p.L))])
            z, grid = fit_collapse(curves_v)
            exact_only = all(p.method("fig4_fluctuations") == "exact" or not p.mc()[0].size for p in fam)
            zc = Fit({"zeta": z}, {"zeta": 0.0 if exact_only else math.nan},
                     {"tau_range": (math.exp(grid[0]), math.exp(grid[-1]))})
        zeta, dz = zc["zeta"], zc.err("zeta")
        lo, hi = zc.extra["tau_range"]
        r.rows.append(Row("zeta (collapse)", zeta, dz, pred, "1.50 ± 0.05" if key[0] == "chain" else "",
                          f"t/L^2 in [{lo:.3g}, {hi:.3g}]" + ("" if all_mc else "; exact curves: no statistical error")))
        st = [stationary(p) for p in fam]
        Ls = np.array([p.L for p in fam], dtype=float)
        if all(s.get("exact") for s in st):
            v = np.array([s["dW2"] for s in st])
            pl = fit_power_law(Ls, v, 1e-9 * v)
            pl.errors["p"] = 0.0
        else:
            pl = fit_power_law(Ls, np.array([s["dW2"] for s in st]), np.array([s["dW2_err"] for s in st]))
        r.rows.append(Row("zeta (slope of stationary Delta W^2 vs L, / 2)", pl["p"] / 2, pl.err("p") / 2, pred))
        for z, title in ((zeta, f"collapse at the fitted zeta = {zeta:.3f}"), (0.5, "at zeta = 1/2 (eq. b10, white noise)")):
            curves = [Curve(f"L = {int(L)}", tau, v / L ** (2 * z), L=int(L)) for tau, v, L in curves_v]
            r.panels.append({"title": f"{_fam_label(key)}: {title}", "xlabel": "t / L^2",
                             "ylabel": f"Delta W^2 / L^(2 x {z:.3g}) [w0^2]", "xscale": "linear",
                             "yscale": "log", "curves": curves})
        r.notes.append(f"{_fam_label(key)}: collapse cost = mean over a 40-point grid in log(t/L^2) of the variance "
                       f"across sizes of log(Delta W^2) - 2 zeta log L, minimised over zeta; error: bootstrap over "
                       f"realisations ({BOOTSTRAP} resamples).")
    r.reading = ("The fluctuations collapse with zeta near 3/2 (eq. b11, noise correlated in depth); the "
                 "white-noise exponent 1/2 (eq. b10) leaves the curves of different sizes far apart.")
    return r


def _gamma_shape(q_label: str, N: int) -> float | None:
    if q_label == "uniform":
        return float(N)
    m = re.fullmatch(r"dirichlet\(([^)]+)\)", q_label)
    return N * float(m.group(1)) if m else None


def scene_fig5(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig5_distribution", "Distribution P(v) of the normalised weight")
    pts = _points_with(ds, ("pdf",), r, "no histogram in this dataset", None)
    if pts is None:
        return r
    v = ds.v.values
    for key, fam in _families(pts).items():
        curves = []
        lat, b, q, w0 = key
        for p in fam:
            pdf, se = p.ds.pdf.values, p.ds.pdf_se.values
            ok = pdf > 0
            curves.append(Curve(f"L = {p.L}", v[ok], pdf[ok], se[ok], L=p.L))
            mean_v = float(np.sum(v * pdf) / np.sum(pdf))
            counts = p.ds.histogram_counts.values
            populated = np.nonzero(counts >= 25)[0]
            v_hi = float(v[populated[-1]]) if populated.size else float(v[-1])
            k = _gamma_shape(q, int(p.ds.neighbours)) if b == "periodic" else None
            try:
                f = fit_exponential_tail(v, pdf, se, 2.0 * mean_v, v_hi)
                pred = None
                if k is not None:
                    # the exact Gamma law is not a pure exponential: its own best exponential
                    # over the same bins is the prediction to compare with
                    edges = p.ds.v_edge.values
                    exact = np.diff(sps.gamma(k, scale=1 / k).cdf(edges)) / np.diff(edges)
                    pred = fit_exponential_tail(v, exact, se, 2.0 * mean_v, v_hi)["lambda"]
                r.rows.append(Row(f"tail rate lambda ({b}, L = {p.L})", f["lambda"], f.err("lambda"), pred,
                                  note=f"v in [{f.extra['v_min']:.2f}, {f.extra['v_max']:.2f}]"
                                  + (f"; prediction: exact Gamma({k:g}) law fitted the same way" if k else "")))
                vv = np.linspace(f.extra["v_min"], f.extra["v_max"], 50)
                curves.append(Curve(f"exp fit, L = {p.L}: lambda = {f['lambda']:.2f}", vv,
                                    np.exp(f["c"] - f["lambda"] * vv), L=p.L, style="fit"))
            except ValueError as e:
                r.notes.append(f"{_fam_label(key)}, L = {p.L}: no tail fit ({e})")
        if b == "periodic":
            k = _gamma_shape(q, int(fam[0].ds.neighbours))
            if k is not None:
                vv = np.linspace(1e-3, v[-1], 300)
                curves.append(Curve(f"exact Gamma({k:g}) law" + (" = 4 v exp(-2v)" if k == 2 else ""),
                                    vv, sps.gamma(k, scale=1 / k).pdf(vv), style="theory"))
        xl = "v = w / (w0 (t + 1))" if b == "periodic" else "v = w / (w0 L^2)"
        r.panels.append({"title": _fam_label(key), "xlabel": xl, "ylabel": "P(v)", "xscale": "linear",
                         "yscale": "log", "curves": curves})
    r.notes.append("Tail fit: exponential, weighted in log P, over v from twice the mean of v to the last bin with "
                   ">= 25 counts; errors treat bin counts as Poisson (layers in the window are correlated, so "
                   "they are lower bounds).")
    r.reading = ("P(v) of different sizes collapse in v = w/L^2 and decay exponentially at large v. With periodic "
                 "walls P(v) of v = w/(t+1) follows the exact Gamma law of uniform fractions.")
    return r


def scene_table(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("table_scaling", "Scaling of W_s, t_s and Delta W^2 with L")
    pts = _points_with(ds, ("weight_variance", "exact_stationary_weight_variance"), r,
                       "no absorbing point with stationary W_s and Delta W^2 (Monte Carlo or exact) in this dataset")
    if pts is None:
        return r
    per_L = []
    for key, fam in _families(pts).items():
        d = int(fam[0].ds.dimension)
        Ws, dWs, ts, dts, v, dv, Ls = [], [], [], [], [], [], []
        for p in fam:
            s = stationary(p)
            f = janssen_fit(p, "table_scaling")
            per_L.append({"family": _fam_label(key), "L": p.L, "W_s": s["W_s"], "W_s_err": s["W_s_err"],
                          "t_s": f["t_s"], "t_s_err": f.err("t_s"), "dW2": s["dW2"], "dW2_err": s["dW2_err"],
                          "R": int(p.ds.n_realisations)})
            Ws.append(s["W_s"]), dWs.append(s["W_s_err"]), ts.append(f["t_s"]), dts.append(f.err("t_s"))
            v.append(s["dW2"]), dv.append(s["dW2_err"]), Ls.append(p.L)
        if len(Ls) >= 2:
            def law(y, dy):
                y, dy = np.array(y), np.array(dy)
                if np.all(dy == 0):  # exact values: an equal-weight fit, no statistical error
                    f = fit_power_law(np.array(Ls), y, 1e-9 * y)
                    f.errors["p"] = 0.0
                    return f
                return fit_power_law(np.array(Ls), y, np.where(dy > 0, dy, np.nan))

            a, b, z = law(Ws, dWs), law(ts, dts), law(v, dv)
            fam_lab = _fam_label(key)
            r.rows.append(Row(f"exponent of W_s ~ L^a [{fam_lab}]", a["p"], a.err("p"), 2.0, "2 (W_s ~ L^2)"))
            r.rows.append(Row(f"exponent of t_s ~ L^b [{fam_lab}]", b["p"], b.err("p"), 2.0, "2 (t_s ~ L^2)"))
            r.rows.append(Row(f"zeta from Delta W^2 ~ L^(2 zeta) [{fam_lab}]", z["p"] / 2, z.err("p") / 2,
                              (4 - d) / 2, "1.50 ± 0.05" if key[0] == "chain" else ""))
    r.extra_table = per_L  # type: ignore[attr-defined]
    r.reading = ("Power-law fits over the sizes of the sweep.  Finite-size corrections (the walls stand at "
                 "L + 1/2) bias the exponents at small L; a deviation flagged here is real at this precision.")
    r.notes.append("W_s and Delta W^2: averages over the recorded depths in the stationary window; t_s: Janssen fit. "
                   "Errors: bootstrap over realisations; exponents: weighted log-log fits.")
    return r


# ------------------------------------------------------------------ continuum against the q-model
def width2(p: PointData, B: int = BOOTSTRAP) -> dict[str, float]:
    """Stationary width ``<(1/n) sum_i (w_i - <w_i>)^2>`` over the window (the mean-square
    deviation from the mean profile; the paper's ``Delta w^2``, eq. b0), with a bootstrap error
    over realisations.  Needs each realisation's window profile and window mean of ``w^2``."""
    R = int(p.ds.n_realisations)
    if R < 2 or "realisation_mean_sq" not in p.ds or "realisation_profile" not in p.ds:
        return {}
    msq = p.ds.realisation_mean_sq.values[:R]
    rp = p.ds.realisation_profile.values[:R]
    layers = p.ds.window_layers.values if "window_layers" in p.ds else np.ones(rp.shape[1])
    sites = np.isfinite(rp).all(axis=0) & (np.asarray(layers) > 0)[:, None]
    if not np.isfinite(msq).all() or not sites.any():
        return {}
    m = rp[:, sites]  # (R, beads)

    def est(idx):
        return float(msq[idx].mean() - (m[idx].mean(axis=0) ** 2).mean())

    value = est(np.arange(R))
    bs = np.array([est(i) for i in _bootstrap_indices(R, B)])
    return {"width2": value, "width2_err": float(bs.std(ddof=1))}


def _noise_of(p: PointData):
    from ..model.continuum import Noise

    text = str(p.ds.continuum_noise.values) if "continuum_noise" in p.ds.coords else ""
    return Noise(**json.loads(text)) if text else None


def _mode_sums(p: PointData, noise) -> dict[str, float] | None:
    """Analytic stationary ``Delta W^2`` and width of an additive continuum noise at ``p``."""
    from ..model.continuum import grid, stationary_variances
    from ..model.lattice import make_lattice

    if noise is None or not noise.additive or p.boundary != "absorbing":
        return None
    return stationary_variances(grid(make_lattice(p.lattice, p.L, p.boundary)), noise, p.w0)


def scene_continuum(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("continuum_vs_qmodel",
                    "Continuum noise hypotheses (eq. 7) against the q-model: stationary Delta W^2 and width")
    pts = _points_with(ds, ("weight_variance",), r,
                       "no absorbing point with stationary Delta W^2 in this dataset")
    if pts is None:
        return r
    fams = _families(pts)
    summary: dict[tuple, dict] = {}
    curves_v, curves_w = [], []
    for key, fam in fams.items():
        if len(fam) < 2:
            r.notes.append(f"{_fam_label(key)}: one size only; no exponent")
            continue
        noise = _noise_of(fam[0])
        Ls, v, dv, w, dw, pv, pw = [], [], [], [], [], [], []
        for p in fam:
            st, wd = stationary(p), width2(p)
            if not st or not wd:
                continue
            Ls.append(p.L), v.append(st["dW2"]), dv.append(st["dW2_err"])
            w.append(wd["width2"]), dw.append(wd["width2_err"])
            ms = _mode_sums(p, noise)
            pv.append(ms["dW2"] if ms else math.nan), pw.append(ms["width2"] if ms else math.nan)
            if ms:
                r.rows.append(Row(f"Delta W^2 at L = {p.L}, simulated vs mode sum [{_fam_label(key)}]",
                                  st["dW2"], st["dW2_err"], ms["dW2"]))
                r.rows.append(Row(f"width^2 at L = {p.L}, simulated vs mode sum [{_fam_label(key)}]",
                                  wd["width2"], wd["width2_err"], ms["width2"]))
        if len(Ls) < 2:
            continue
        Ls_a = np.array(Ls, dtype=float)
        zv = fit_power_law(Ls_a, np.array(v), np.array(dv))
        zw = fit_power_law(Ls_a, np.array(w), np.array(dw))
        d = int(fam[0].ds.dimension)
        is_q = noise is None
        if is_q:
            pred_v, pred_w, paper = 1.5 if d == 1 else None, 2.0, "1.50 ± 0.05" if key[0] == "chain" else ""
            note_w = "2 if P(v), v = w/L^2, has an L-independent shape (fig. 5)"
        elif np.all(np.isfinite(pv)):
            pred_v = fit_power_law(Ls_a, np.array(pv), 1e-9 * np.array(pv))["p"] / 2
            pred_w = fit_power_law(Ls_a, np.array(pw), 1e-9 * np.array(pw))["p"] / 2
            paper, note_w = "", "slope of the mode sums over these sizes"
        else:
            pred_v = pred_w = None
            paper, note_w = "", "no closed form (multiplicative noise)"
        lab = _fam_label(key)
        r.rows.append(Row(f"zeta from Delta W^2 ~ L^(2 zeta) [{lab}]", zv["p"] / 2, zv.err("p") / 2,
                          pred_v, paper))
        r.rows.append(Row(f"zeta from the width^2 ~ L^(2 zeta) [{lab}]", zw["p"] / 2, zw.err("p") / 2,
                          pred_w, "", note_w))
        summary[key] = {"L": Ls, "v": np.array(v), "dv": np.array(dv), "w": np.array(w), "dw": np.array(dw),
                        "zv": zv, "zw": zw, "q": is_q, "label": lab}
        short = key[2]
        curves_v.append(Curve(short, Ls_a, np.array(v), np.array(dv), group=short))
        curves_w.append(Curve(short, Ls_a, np.array(w), np.array(dw), group=short))
        if np.all(np.isfinite(pv)):
            curves_v.append(Curve(f"{short}: mode sum", Ls_a, np.array(pv), style="theory", group=short))
            curves_w.append(Curve(f"{short}: mode sum", Ls_a, np.array(pw), style="theory", group=short))
    # amplitudes against the q-model of the same lattice, boundary and w0
    verdict = []
    for key, s in summary.items():
        if s["q"]:
            continue
        ref = next((t for k, t in summary.items() if t["q"] and (k[0], k[1], k[3]) == (key[0], key[1], key[3])), None)
        if ref is None:
            continue
        common = sorted(set(s["L"]) & set(ref["L"]))
        if not common:
            continue
        L = common[-1]
        i, j = s["L"].index(L), ref["L"].index(L)
        amp_ok, precise, ratios = True, True, []
        for name, a, da, b, db in (("Delta W^2", s["v"][i], s["dv"][i], ref["v"][j], ref["dv"][j]),
                                   ("width^2", s["w"][i], s["dw"][i], ref["w"][j], ref["dw"][j])):
            ratio = a / b
            err = abs(ratio) * math.hypot(da / a, db / b)
            row = Row(f"{name} ratio to the q-model at L = {L} [{s['label']}]", ratio, err, 1.0)
            r.rows.append(row)
            amp_ok &= not row.flagged
            precise &= err <= 0.25 * abs(ratio)
            ratios.append(f"{name} x{ratio:.3g}")
        exp_ok = True
        for z in ("zv", "zw"):
            diff = s[z]["p"] / 2 - ref[z]["p"] / 2
            err = math.hypot(s[z].err("p"), ref[z].err("p")) / 2
            exp_ok &= math.isfinite(diff) and abs(diff) <= FLAG_SIGMAS * err
            precise &= math.isfinite(err) and s[z].err("p") / 2 <= 0.1
        if not precise:
            kind = "undetermined (errors too large to tell)"
        elif exp_ok and amp_ok:
            kind = "reproduces exponents and amplitudes"
        elif exp_ok:
            kind = "reproduces the exponents, not the amplitudes (" + ", ".join(ratios) + ")"
        else:
            kind = "does not reproduce the exponents"
        verdict.append((s["label"], kind))
    if curves_v:
        r.panels.append({"title": "stationary Delta W^2 (variance of the spatial mean)", "xlabel": "L",
                         "ylabel": "Delta W^2 [w0^2]", "xscale": "log", "yscale": "log", "curves": curves_v})
        r.panels.append({"title": "stationary width^2 (mean-square deviation from the mean profile)", "xlabel": "L",
                         "ylabel": "width^2 [w0^2]", "xscale": "log", "yscale": "log", "curves": curves_w})
    r.reading = " ".join(f"{lab}: {kind}." for lab, kind in verdict) or "No continuum family to compare."
    r.notes.append("Verdict per hypothesis against the q-model of the same lattice: exponents of Delta W^2 and of "
                   "the width within 3 sigma, amplitude ratios at the largest common L within 3 sigma of 1; "
                   "undetermined when a ratio is known to worse than 25 % or an exponent to worse than 0.1.")
    r.notes.append("Delta W^2: variance over realisations of the spatial mean in the stationary window; width^2: "
                   "window mean over beads of the variance of w_i about the mean profile. Errors: bootstrap over "
                   f"realisations ({BOOTSTRAP} resamples); exponents: weighted log-log fits. Mode sums: the exact "
                   "stationary variances of the additive noises on the same grid (pipeline.model.continuum).")
    return r


TARGET_ROWS: dict[str, dict[str, tuple[str, ...]]] = {
    "fig2_profile": {"a": ("a (all L", "a (L ="), "b": ("b (all L", "b (L ="), "c": ("c (all L", "c (L =")},
    "fig3_transient": {"W_s": ("W_s / L^2",), "t_s": ("t_s / L^2",)},
    "fig4_fluctuations": {"zeta": ("zeta (collapse)",)},
    "fig5_distribution": {"tail_rate": ("tail rate lambda",)},
    "table_scaling": {"zeta": ("zeta from Delta W^2",), "W_s": ("exponent of W_s",), "t_s": ("exponent of t_s",)},
    "continuum_vs_qmodel": {"zeta": ("zeta from Delta W^2",), "width_zeta": ("zeta from the width",)},
}
"""Rows of each scene whose errors a target constrains (first prefix that matches any row; the
achieved error is the largest over the matching rows, i.e. over families and sizes)."""


def achieved_errors(ds: xr.Dataset, targets: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    """The standard error each target quantity has reached in ``ds`` (inf where not measurable)."""
    out: dict[str, dict[str, float]] = {}
    for res in analyse(ds, list(targets)):
        errs = {}
        for key in targets[res.name]:
            value = math.inf
            for prefix in TARGET_ROWS[res.name][key]:
                rows = [row for row in res.rows if row.quantity.startswith(prefix)]
                if rows:
                    e = [row.error for row in rows]
                    value = max(e) if all(math.isfinite(x) for x in e) else math.inf
                    break
            errs[key] = value
        out[res.name] = errs
    return out


SCENE_FUNCS = {
    "fig1_mean_weight": scene_fig1, "fig2_profile": scene_fig2, "fig3_transient": scene_fig3,
    "fig4_fluctuations": scene_fig4, "fig5_distribution": scene_fig5, "table_scaling": scene_table,
    "continuum_vs_qmodel": scene_continuum,
}


def analyse(ds: xr.Dataset, scenes: list[str] | None = None) -> list[SceneResult]:
    names = scenes or [s for s in ds.attrs.get("sweep_scenes", "").split(",") if s] or list(SCENE_FUNCS)
    out = []
    for name in names:
        if name not in SCENE_FUNCS:
            out.append(SceneResult(name, name, missing=f"unknown scene {name!r}"))
            continue
        try:
            out.append(SCENE_FUNCS[name](ds))
        except Exception as e:  # a failing scene is reported, the others still render
            out.append(SceneResult(name, name, missing=f"analysis failed: {type(e).__name__}: {e}"))
    return out
