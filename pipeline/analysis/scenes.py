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

from ..scene_registry import SCENES, analysis
from .fits import (Fit, fit_collapse, fit_janssen, fit_power_law, fit_profile, fit_profile_bootstrap,
                   fit_slowest_mode, fit_tail, janssen_with_bootstrap, slowest_mode_with_bootstrap,
                   tail_with_bootstrap, variance_curves, zeta_with_bootstrap)

BOOTSTRAP = 200
SEED = 12345
FLAG_SIGMAS = 3.0


def _B(B: int | None) -> int:
    return BOOTSTRAP if B is None else B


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
    """A table row: ``quantity``, measured value +- error and what it is compared with.

    ``prediction``: the exact value at the point's own size, depths, window and fit protocol (the
    exact-moment method or a closed form at finite size); the deviation and the flag compare with
    it alone.  ``asymptotic``: the law as L -> infinity (a finite-size gap to it is a reading,
    never a flag).  ``paper``: the paper's number.  ``systematic``: a protocol systematic (e.g.
    the spread of a fit over windows), shown beside the statistical error.  ``flaggable``: False
    where the error is known to be a lower bound.  ``key``: the quantity's name for accuracy
    targets (``b``, ``zeta``, ``tail_rate``, ...).
    """

    quantity: str
    value: float
    error: float
    prediction: float | None = None
    paper: str = ""
    note: str = ""
    asymptotic: float | None = None
    systematic: float | None = None
    flaggable: bool = True
    key: str = ""

    @property
    def deviation(self) -> float | None:
        if (self.prediction is None or not math.isfinite(self.prediction) or not (self.error > 0)
                or not math.isfinite(self.value)):
            return None
        return (self.value - self.prediction) / self.error

    @property
    def flagged(self) -> bool:
        d = self.deviation
        return self.flaggable and d is not None and abs(d) > FLAG_SIGMAS


@dataclass
class SceneResult:
    name: str
    title: str
    missing: str | None = None
    panels: list[dict] = field(default_factory=list)  # {"title", "xlabel", "ylabel", "xscale", "yscale", "curves"}
    rows: list[Row] = field(default_factory=list)
    reading: str = ""
    notes: list[str] = field(default_factory=list)
    per_L: list[dict] = field(default_factory=list)  # a table of per-size values (table_scaling)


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
        """``L_s``: wall span (chain, box) or effective radius ``R_eff`` (disk), the one length every
        scene scales by (``Lattice.scale_length``)."""
        if "scale_length" in self.ds and np.isfinite(self.ds.scale_length):
            return float(self.ds.scale_length)
        return self.span / 2 if self.lattice == "disk" else self.span

    def scalar(self, var: str) -> float | None:
        """A scalar variable of the point, or None where absent or not finite."""
        if var not in self.ds:
            return None
        v = float(self.ds[var])
        return v if math.isfinite(v) else None

    def exact_at(self, var: str, t: np.ndarray) -> np.ndarray | None:
        """A depth-resolved exact variable at depths ``t`` (None unless every depth has it)."""
        te, ve = self.exact(var)
        if not te.size:
            return None
        idx = np.searchsorted(te, t)
        idx = np.minimum(idx, te.size - 1)
        if not np.all(te[idx] == t):
            return None
        return ve[idx]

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
        """The method the planner chose for ``scene`` at this point (``scene_method``)."""
        if "scene_method" in self.ds and scene in self.ds.scene.values:
            m = str(self.ds.scene_method.sel(scene=scene).values)
            if m:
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


def _bootstrap_indices(R: int, B: int | None = None, seed: int = SEED) -> np.ndarray:
    return np.random.default_rng(seed).integers(0, R, size=(_B(B), R))


# ------------------------------------------------------------------ per-point quantities
def stationary(p: PointData, B: int | None = None) -> dict[str, float]:
    """Window averages of ``W`` and ``Delta W^2`` with bootstrap errors over realisations, or the
    exact stationary values (error 0) where the point has them and the scene used the exact method.
    ``W_s_exact`` / ``dW2_exact``: the exact values at the same protocol (the window average of
    the exact W(t) on the same depths; the exact stationary Delta W^2), where known."""
    prefer_exact = "exact" in (p.method("table_scaling"), p.method("fig4_fluctuations"))
    ex_W, ex_v = p.scalar("exact_saturation_weight"), p.scalar("exact_stationary_weight_variance")
    if ex_W is not None and ex_v is not None and (prefer_exact or not p.mc()[0].size):
        return {"W_s": ex_W, "W_s_err": 0.0, "dW2": ex_v, "dW2_err": 0.0, "exact": True,
                "W_s_exact": ex_W, "dW2_exact": ex_v}
    t, Wr = p.mc()
    m = p.window_mask(t)
    if not m.any() or Wr.shape[0] < 2:
        return {}
    Ww = Wr[:, m]
    W_s = float(Ww.mean())
    dW2 = float(Ww.var(axis=0, ddof=1).mean())
    idx = _bootstrap_indices(Wr.shape[0], _B(B))
    bs_W = np.array([Ww[i].mean() for i in idx])
    bs_v = np.array([Ww[i].var(axis=0, ddof=1).mean() for i in idx])
    out = {"W_s": W_s, "W_s_err": float(bs_W.std(ddof=1)), "dW2": dW2, "dW2_err": float(bs_v.std(ddof=1))}
    ew = p.exact_at("exact_mean_weight", t[m])
    out["W_s_exact"] = float(ew.mean()) if ew is not None else ex_W
    out["dW2_exact"] = ex_v
    return out


def width2(p: PointData, B: int | None = None) -> dict[str, float]:
    """Stationary width ``<(1/n) sum_i (w_i - <w_i>)^2>`` over the window (the mean-square
    deviation from the mean profile; the paper's ``Delta w^2``, eq. b0), with a bootstrap error
    over realisations, and the exact value (``tr K / n`` of the stationary covariance) where known.

    Needs each realisation's window profile and window mean of ``w^2``.  The estimate is unbiased:
    the mean profile is estimated from the same realisations, which takes ``Var(m_i) / R`` off
    each bead; it is added back.
    """
    R = int(p.ds.n_realisations)
    beads = np.isfinite(p.ds.position.values[..., 0])  # (parity, site): beads that exist
    exact = None
    if "exact_local_variance" in p.ds and np.isfinite(p.ds.exact_local_variance.values[beads]).all():
        exact = float(p.ds.exact_local_variance.values[beads].mean())  # pooled over beads, as below
    if p.method("fig4_fluctuations") == "exact" and exact is not None:
        return {"width2": exact, "width2_err": 0.0, "exact": True}
    if R < 2 or "realisation_mean_sq" not in p.ds or "realisation_profile" not in p.ds:
        return {}
    msq = p.ds.realisation_mean_sq.values[:R]
    rp = p.ds.realisation_profile.values[:R]
    layers = p.ds.window_layers.values if "window_layers" in p.ds else np.ones(rp.shape[1])
    sites = np.isfinite(rp).all(axis=0) & (np.asarray(layers) > 0)[:, None] & beads[:, : rp.shape[2]]
    if not np.isfinite(msq).all() or not sites.any():
        return {}
    m = rp[:, sites]  # (R, beads)

    def est(idx):
        sub = m[idx]
        return float(msq[idx].mean() - (sub.mean(axis=0) ** 2).mean() + sub.var(axis=0, ddof=1).mean() / len(idx))

    value = est(np.arange(R))
    bs = np.array([est(i) for i in _bootstrap_indices(R, _B(B))])
    return {"width2": value, "width2_err": float(bs.std(ddof=1)), "width2_exact": exact}


_JANSSEN_CACHE: dict = {}
JANSSEN_WINDOWS = (1.0, 2.0, 4.0)
"""Upper ends (``t / L_s^2``) of the other fit windows whose spread gives the Janssen systematic."""
SLOWEST_MODE_START = 0.3
"""The slowest mode's fit starts at ``t = 0.3 L_s^2``: there the next mode of the mean (9x
faster for the chain) has decayed to ~1 % of the slowest."""


def _janssen_fit_exact(t, W) -> Fit:
    f = fit_janssen(t, W)
    f.errors = {"W_s": 0.0, "t_s": 0.0}
    return f


def janssen_fit(p: PointData, scene: str = "fig3_transient", B: int | None = None) -> Fit:
    """Janssen fit (unweighted) over every recorded depth up to the window's end (the documented
    fit window), errors from a bootstrap over realisations.

    ``extra``: ``fit_window``; ``exact`` (the same fit to the exact W(t) on the same depths, the
    prediction); ``systematic`` (half the spread of ``t_s`` and ``W_s`` over the windows
    ``t < k L_s^2``, k in :data:`JANSSEN_WINDOWS`, and the standard one: of the exact curve where
    known, else of the data).
    """
    B = _B(B)
    use_exact = p.has("exact_mean_weight") and (p.method(scene) == "exact" or p.mc()[0].size == 0)
    key = (p.lattice, p.L, p.boundary, p.q_dist, p.w0, p.ds.depth.values.tobytes(), B, use_exact,
           p.realisation_weight().tobytes() if not use_exact else b"")
    if key in _JANSSEN_CACHE:
        return _JANSSEN_CACHE[key]
    if len(_JANSSEN_CACHE) > 256:
        _JANSSEN_CACHE.clear()
    stop = float(p.ds.window_stop) if "window_stop" in p.ds and np.isfinite(p.ds.window_stop) else math.inf
    if use_exact:
        t, W = p.exact("exact_mean_weight")
        keep = t < stop
        f = _janssen_fit_exact(t[keep], W[keep])
        f.extra["exact_served"] = True
        ref = W
        Wr = None
    else:
        t, Wr = p.mc()
        keep = t < stop
        f = janssen_with_bootstrap(t[keep], Wr[:, keep], B, SEED)
        ref = p.exact_at("exact_mean_weight", t)
        if ref is not None:
            f.extra["exact"] = _janssen_fit_exact(t[keep], ref[keep])
    f.extra["fit_window"] = (float(t[keep].min()), float(t[keep].max()))
    curve = ref if ref is not None else Wr.mean(axis=0)
    Ls2 = p.scale_length**2
    alt = [f.extra.get("exact", f)]  # the standard window's fit to the same curve as the others
    for k in JANSSEN_WINDOWS:
        sel = t < min(k * Ls2, stop)
        if sel.sum() >= 4 and sel.sum() < keep.sum():
            alt.append(_janssen_fit_exact(t[sel], curve[sel]))
    f.extra["systematic"] = {q: 0.5 * (max(a[q] for a in alt) - min(a[q] for a in alt)) for q in ("W_s", "t_s")}
    f.extra["systematic_source"] = "exact W(t)" if ref is not None else "the data's mean W(t)"
    _JANSSEN_CACHE[key] = f
    return f


def slowest_mode(p: PointData, B: int | None = None) -> Fit | None:
    """``tau_1`` from ``W(t) = W_s - A exp(-t / tau_1)`` on ``t >= 0.3 L_s^2`` up to the window's
    end; bootstrap error; ``extra["exact"]``: the same fit to the exact W(t), ``extra["mode"]``:
    the exact slowest-mode depth (protocol free)."""
    stop = float(p.ds.window_stop) if "window_stop" in p.ds and np.isfinite(p.ds.window_stop) else math.inf
    Ls2 = p.scale_length**2
    tau0 = p.scalar("exact_slowest_mode_depth") or 8 * Ls2 / math.pi**2
    t, Wr = p.mc()
    if t.size:
        sel = (t >= SLOWEST_MODE_START * Ls2) & (t < stop)
        if sel.sum() < 5 or Wr.shape[0] < 2:
            return None
        f = slowest_mode_with_bootstrap(t[sel], Wr[:, sel], tau0, _B(B), SEED)
        ref = p.exact_at("exact_mean_weight", t[sel])
        if ref is not None:
            f.extra["exact"] = fit_slowest_mode(t[sel], ref, tau0)["tau_1"]
    else:
        t, W = p.exact("exact_mean_weight")
        sel = (t >= SLOWEST_MODE_START * Ls2) & (t < stop)
        if sel.sum() < 5:
            return None
        f = fit_slowest_mode(t[sel], W[sel], tau0)
        f.errors = {"tau_1": 0.0}
    f.extra["mode"] = p.scalar("exact_slowest_mode_depth")
    return f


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


def _profile_asymptote(p: PointData) -> dict[str, float] | None:
    """``a, b, c`` of the continuum profile (eq. b6 / b7) in ``w / L_s^2`` against ``x / L_s``."""
    g = float(p.ds.continuum_gamma)
    if p.lattice in ("chain", "chain3"):
        return {"a": 0.0, "b": 1 / (2 * g), "c": 1 / (2 * g)}
    if p.lattice == "disk":  # eq. b7, d = 2: (1 / (4 Gamma)) (1 - (r / R)^2)
        return {"a": 1 / (4 * g), "b": 0.0, "c": 1 / (4 * g)}
    return None


def _profile_fit(x, y, s, boot, yex) -> Fit:
    f = fit_profile(x, y, s)
    if boot is not None:
        bc = fit_profile_bootstrap(x, boot, s)
        f.errors = dict(zip(("a", "b", "c"), map(float, bc.std(axis=0, ddof=1))))
        f.extra["error_method"] = "bootstrap"
    else:
        f.extra["error_method"] = "independent sites"
    if yex is not None and np.all(np.isfinite(yex)):
        f.extra["exact"] = fit_profile(x, yex, s)
    return f


def scene_fig2(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig2_profile", "Stationary weight profile w/L_s^2 against x/L_s (eq. b6 / b7)")
    pts = _points_with(ds, ("profile", "exact_profile"), r,
                       "no absorbing point with a stationary profile (Monte Carlo or exact) in this dataset")
    if pts is None:
        return r
    for key, fam in _families(pts).items():
        curves, parts = [], []
        lat = key[0]
        paper = {"b": "3.91 ± 0.1", "c": "3.92 ± 0.1", "a": "0.02 ± 0.01"} if lat == "chain" else {}
        asym = _profile_asymptote(fam[0])
        for p in fam:
            exact = p.method("fig2_profile") == "exact" or not p.has("profile")
            x, y, s, boot, yex = _scaled_profile(p, exact=exact)
            curves.append(Curve(f"L = {p.L}" + (" (exact)" if exact else ""), x, y, None if exact else s, L=p.L))
            parts.append((x, y, s, boot, yex, exact))
            f = _profile_fit(x, y, s, boot, None if exact else yex)
            _profile_rows(r, f, exact, f"L = {p.L}", asym, paper)
        X, Y, S = (np.concatenate([q[i] for q in parts]) for i in range(3))
        all_exact = all(q[5] for q in parts)
        boots = [q[3] for q in parts]
        boot = np.concatenate(boots, axis=1) if all(b is not None for b in boots) else None
        yexs = [q[4] for q in parts]
        yex = np.concatenate(yexs) if all(v is not None for v in yexs) else None
        f = _profile_fit(X, Y, S, boot, None if all_exact else yex)
        _profile_rows(r, f, all_exact or (any(q[5] for q in parts) and "mixed"), "all L, collapse", asym, paper)
        xx = np.linspace(0, 1, 200)
        curves.append(Curve(f"fit a + b x - c x^2: a = {f['a']:.3f}, b = {f['b']:.3f}, c = {f['c']:.3f}",
                            xx, f["a"] + f["b"] * xx - f["c"] * xx**2, style="fit"))
        if asym is not None:
            lab = ("continuum (eq. b6): " if lat != "disk" else "continuum (eq. b7): ") + \
                f"{asym['a']:g} + {asym['b']:g} x - {asym['c']:g} x^2"
            curves.append(Curve(lab, xx, asym["a"] + asym["b"] * xx - asym["c"] * xx**2, style="theory"))
        how = (f"bootstrap over realisations ({BOOTSTRAP} resamples, each size resampled on its own)"
               if f.extra["error_method"] == "bootstrap" else
               "per-site errors treated as independent: a lower bound (neighbouring sites are correlated), "
               "so these rows are not flagged")
        r.notes.append(f"{_fam_label(key)}: weighted least squares (1/se^2 per site) in w / L_s^2 against "
                       f"x / L_s ({_scale_words(lat)}); parameter errors: {how}. Prediction: the same fit, same "
                       f"sites and weights, to the exact stationary mean profile. chi^2/dof of the collapse "
                       f"fit with independent errors: {f.extra['chi2_per_dof']:.2f}.")
        xl = "r / R_eff" if lat == "disk" else "x / L_w  (L_w = wall separation)"
        r.panels.append({"title": _fam_label(key), "xlabel": xl, "ylabel": "<w> / L_s^2 [w0]",
                         "xscale": "linear", "yscale": "linear", "curves": curves})
    r.reading = ("The stationary profiles of all sizes collapse in w/L_s^2 against x/L_s onto the parabola of "
                 "eq. b6 (chain) or b7 (disk); since E[q] = 1/N the mean profile is exactly the fixed model's, "
                 "4 x (L_w - x) w0 for the chain, so b = c = 4 and a = 0 exactly in these variables. The box's "
                 "centre row is not a parabola (no closed form); its prediction is the exact profile's fit.")
    return r


def _scale_words(lattice: str) -> str:
    return ("L_s = R_eff = sqrt(n / pi) + 1/2, the effective radius of the staircase wall" if lattice == "disk"
            else "L_s = L_w, the wall separation")


def _profile_rows(r: SceneResult, f: Fit, exact, where: str, asym, paper) -> None:
    lower_bound = f.extra.get("error_method") == "independent sites"
    for q in ("b", "c", "a"):
        if exact is True:
            value, err, pred = f[q], 0.0, None
        elif exact == "mixed":  # some sizes exact, some Monte Carlo: no single error
            value, err, pred = f[q], math.nan, None
        else:
            value, err = f[q], f.err(q)
            pred = f.extra["exact"][q] if "exact" in f.extra else None
        note = "" if pred is not None or exact else "no exact profile at this size (not flagged)"
        r.rows.append(Row(f"{q} ({where})", value, err, pred, paper.get(q, ""), note,
                          asymptotic=None if asym is None else asym[q], flaggable=not lower_bound, key=q))


def _scaled_profile(p: PointData, B: int | None = None, exact: bool = False):
    """Points ``(x/L_s, <w>/L_s^2, se/L_s^2)`` of both parities, ``B`` bootstrap resamples of
    ``<w>/L_s^2`` where per-realisation profiles are stored (else None), and the exact profile at
    the same sites (None where the point has none).  ``exact``: the exact profile itself, with unit
    weights in place of errors (equal-weight fits)."""
    eprof = p.ds.exact_profile.values if "exact_profile" in p.ds else None
    prof = eprof if exact else p.ds.profile.values
    se = np.where(np.isfinite(prof), 1e-3 * np.nanmax(prof), np.nan) if exact else p.ds.profile_se.values
    pos = p.ds.position.values  # parity, site, axis
    Ls = p.scale_length
    R = int(p.ds.n_realisations)
    rp = None
    if (not exact and "realisation_profile" in p.ds
            and np.isfinite(p.ds.realisation_profile.values[0]).any()):
        rp = p.ds.realisation_profile.values[:R]
        idx = _bootstrap_indices(R, _B(B))
    xs, ys, ss, bs, es = [], [], [], [], []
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
        es.append(eprof[par, ok] / norm if eprof is not None else np.full(x.size, np.nan))
        if rp is not None:
            sub = rp[:, par, ok] / norm
            bs.append(np.stack([sub[i].mean(axis=0) for i in idx]))
    x, y, s, ye = (np.concatenate(v) for v in (xs, ys, ss, es))
    o = np.argsort(x)
    boot = np.concatenate(bs, axis=1)[:, o] if bs else None
    ye = ye[o] if np.all(np.isfinite(ye)) else None
    return x[o], y[o], s[o], boot, ye


def scene_fig3(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig3_transient", "Transient W(t)/L_s^2 against t/L_s^2, with Janssen fits")
    pts = _mean_curve_points(ds, r)
    if pts is None:
        return r
    for key, fam in _families(pts).items():
        curves = []
        for p in fam:
            t, W, se, tag = _mean_curve(p, "fig3_transient")
            Ls2 = p.scale_length**2
            norm = Ls2 * p.w0
            curves.append(Curve(f"L = {p.L}{tag}", t / Ls2, W / norm, None if se is None else se / norm, L=p.L))
            f = janssen_fit(p, "fig3_transient")
            tt = np.linspace(0, t.max(), 200)
            curves.append(Curve(f"Janssen, L = {p.L}", tt / Ls2, _janssen(tt, f) / norm, L=p.L, style="fit"))
            ex = f.extra.get("exact")
            lo, hi = f.extra["fit_window"]
            sysd = f.extra["systematic"]
            proto = f"fit t in [{lo:.0f}, {hi:.0f}] (to the window's end), unweighted"
            asym_W = _mean_asymptote(p)
            r.rows.append(Row(f"W_s / L_s^2 (L = {p.L})", f["W_s"] / norm, f.err("W_s") / norm,
                              None if ex is None else ex["W_s"] / norm, note=proto,
                              asymptotic=asym_W, systematic=sysd["W_s"] / norm, key="W_s"))
            r.rows.append(Row(f"t_s / L_s^2 (L = {p.L})", f["t_s"] / Ls2, f.err("t_s") / Ls2,
                              None if ex is None else ex["t_s"] / Ls2, note=proto,
                              systematic=sysd["t_s"] / Ls2, key="t_s"))
            sm = slowest_mode(p)
            if sm is not None:
                mode = sm.extra.get("mode")
                r.rows.append(Row(f"tau_1 / L_s^2, slowest mode (L = {p.L})", sm["tau_1"] / Ls2, sm.err("tau_1") / Ls2,
                                  None if sm.extra.get("exact") is None else sm.extra["exact"] / Ls2,
                                  note=(f"W_s - A exp(-t/tau_1) on t in [{sm.extra['fit_window'][0]:.0f}, "
                                        f"{sm.extra['fit_window'][1]:.0f}]"
                                        + (f"; exact slowest mode (protocol free): {mode / Ls2:.5f}" if mode else "")),
                                  asymptotic=_tau1_asymptote(p), key="tau_1"))
        r.panels.append({"title": _fam_label(key), "xlabel": "t / L_s^2", "ylabel": "W(t) / L_s^2 [w0]",
                         "xscale": "linear", "yscale": "linear", "curves": curves})
        r.notes.append(f"{_fam_label(key)}: Janssen fit W_s (1 - exp(-t/t_s)), unweighted, over every recorded "
                       f"depth from 0 to the end of the stationary window; errors: bootstrap over realisations "
                       f"({BOOTSTRAP} resamples). Systematic: half the spread of the same fit over the windows "
                       f"t < {', '.join(f'{k:g}' for k in JANSSEN_WINDOWS)} L_s^2 and the standard one (of "
                       f"{janssen_fit(fam[0], 'fig3_transient').extra['systematic_source']}): the "
                       f"single exponential is not the transient's law, so t_s depends on the window. Prediction: "
                       f"the same fit to the exact W(t) on the same depths. {_scale_words(key[0])}.")
    r.reading = ("In scaled variables the transients of all sizes collapse: t_s ~ L^2 and W_s ~ L^2. Janssen's "
                 "single exponential is an approximation (the exact transient is a sum of modes), so t_s carries "
                 "a window systematic; the slowest mode's depth tau_1 does not.")
    return r


def _mean_asymptote(p: PointData) -> float | None:
    """``W_s / L_s^2`` of the continuum profile: chain 2/3 (mean of 4 x (1 - x)), chain3 1/4, disk 1."""
    a = _profile_asymptote(p)
    if a is None:
        return None
    if p.lattice == "disk":  # mean of a - c (r/R)^2 over the disk
        return a["a"] - a["c"] / 2
    return a["b"] / 2 - a["c"] / 3


def _tau1_asymptote(p: PointData) -> float | None:
    """``tau_1 / L_s^2`` of eq. 7: ``1 / (Gamma k_1^2)``, ``k_1 = pi / L_w`` per absorbing axis,
    ``j_01 / R`` for the disk."""
    g = float(p.ds.continuum_gamma)
    if p.lattice == "disk":
        return 1 / (g * 2.404825557695773**2)
    if p.lattice in ("chain", "chain3"):
        return 1 / (g * math.pi**2)
    if p.lattice == "box" and p.boundary == "absorbing":
        return 1 / (2 * g * math.pi**2)
    return None


def _items(fam: list[PointData]):
    return [(*p.mc(), p.scale_length) for p in fam]


def _exact_power(Ls, y_exact, se) -> float | None:
    """The exponent of the same weighted power-law fit applied to exact values (the prediction)."""
    if y_exact is None or any(v is None or not math.isfinite(v) for v in y_exact):
        return None
    return fit_power_law(np.asarray(Ls), np.asarray(y_exact, dtype=float), np.asarray(se, dtype=float))["p"]


def _law(Ls, y, dy):
    y, dy = np.asarray(y, dtype=float), np.asarray(dy, dtype=float)
    if np.all(dy == 0):  # exact values: an equal-weight fit, no statistical error
        f = fit_power_law(np.asarray(Ls), y, 1e-9 * y)
        f.errors["p"] = 0.0
        return f, 1e-9 * y
    w = np.where(dy > 0, dy, np.nan)
    return fit_power_law(np.asarray(Ls), y, w), w


def scene_fig4(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig4_fluctuations", "Fluctuations Delta W^2 / L_s^(2 zeta) against t/L_s^2, and the width")
    pts = _points_with(ds, ("weight_variance", "exact_weight_variance"), r,
                       "no absorbing point with Delta W^2(t) (Monte Carlo or exact) in this dataset")
    if pts is None:
        return r
    for key, fam in _families(pts).items():
        d = int(fam[0].ds.dimension)
        pred = (4 - d) / 2
        paper = "1.50 ± 0.05" if key[0] == "chain" else ""
        if len(fam) < 2:
            r.notes.append(f"{_fam_label(key)}: one size only; no collapse possible")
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
                          + note, asymptotic=pred, key="zeta"))
        st = [stationary(p) for p in fam]
        Ls = np.array([p.scale_length for p in fam])
        pl, w = _law(Ls, [s["dW2"] for s in st], [s["dW2_err"] for s in st])
        pex = None if pl.err("p") == 0 else _exact_power(Ls, [s.get("dW2_exact") for s in st], w)
        r.rows.append(Row("zeta (slope of stationary Delta W^2 vs L_s, / 2)", pl["p"] / 2, pl.err("p") / 2,
                          None if pex is None else pex / 2, asymptotic=pred, key="zeta_slope"))
        _width_rows(r, fam, Ls)
        for z, title in ((zeta, f"collapse at the fitted zeta = {zeta:.3f}"), (0.5, "at zeta = 1/2 (eq. b10, white noise)")):
            curves = [Curve(f"L_s = {L:.4g}", tau, v / L ** (2 * z), L=int(round(L))) for tau, v, L in curves_v]
            r.panels.append({"title": f"{_fam_label(key)}: {title}", "xlabel": "t / L_s^2",
                             "ylabel": f"Delta W^2 / L_s^(2 x {z:.3g}) [w0^2]", "xscale": "linear",
                             "yscale": "log", "curves": curves})
        r.notes.append(f"{_fam_label(key)}: collapse cost = mean over a 40-point grid in log(t/L_s^2) of the variance "
                       f"across sizes of log(Delta W^2) - 2 zeta log L_s, minimised over zeta; error: bootstrap over "
                       f"realisations ({BOOTSTRAP} resamples). Prediction: the same collapse of the exact Delta W^2(t) "
                       f"on the same depths and range; slopes: the same weighted fit to the exact stationary values. "
                       f"{_scale_words(key[0])}.")
    r.reading = ("The fluctuations collapse with zeta near 3/2 (eq. b11, noise correlated in depth); the "
                 "white-noise exponent 1/2 (eq. b10) leaves the curves of different sizes far apart. The width "
                 "(local roughness, eq. b0) grows with its own exponent, near 2: it is the observable that tells "
                 "the q-model from an additive frozen noise, which gives (4 - d)/2 for it too.")
    return r


def _width_rows(r: SceneResult, fam: list[PointData], Ls: np.ndarray) -> None:
    """Width^2 per size and its exponent, against the exact stationary ``tr K / n``."""
    ws = [width2(p) for p in fam]
    if not all(ws):
        return
    for p, w in zip(fam, ws):
        if not w.get("exact"):
            r.rows.append(Row(f"width^2 / L_s^4 (L = {p.L})", w["width2"] / p.scale_length**4,
                              w["width2_err"] / p.scale_length**4,
                              None if w.get("width2_exact") is None else w["width2_exact"] / p.scale_length**4,
                              key="width2"))
    zw, wgt = _law(Ls, [w["width2"] for w in ws], [w["width2_err"] for w in ws])
    pex = None if zw.err("p") == 0 else _exact_power(Ls, [w.get("width2_exact") for w in ws], wgt)
    r.rows.append(Row("zeta_width (slope of the width^2 vs L_s, / 2)", zw["p"] / 2, zw.err("p") / 2,
                      None if pex is None else pex / 2, asymptotic=2.0,
                      note="2 if P(w / L^2) has an L-independent shape", key="width_zeta"))


def _beta_law_pdf(edges: np.ndarray, n: int, var_v: float) -> np.ndarray:
    """Bin probabilities of one bead's ``v`` under ``v / n ~ Beta(a, b)`` with ``E v = 1`` and
    ``Var v = var_v`` (``a + b = (n - 1) / var_v - 1``).  With the stationary variance
    ``(n - 1) / (N alpha n + 1)`` this is the marginal of the finite layer's Dirichlet(N alpha, ...)
    law (``sum v = n`` is conserved); with the exact variance at the window's depths it carries
    the finite-depth correction to second order."""
    s = (n - 1) / var_v - 1.0
    return np.diff(sps.beta(s / n, s - s / n).cdf(edges / n))


def _singular_exponent(d: int) -> float | None:
    return 4.0 / 3.0 if d == 1 else None


def scene_fig5(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig5_distribution", "Distribution P(v) of the normalised weight")
    pts = _points_with(ds, ("pdf",), r, "no histogram in this dataset", None)
    if pts is None:
        return r
    v = ds.v.values
    edges = ds.v_edge.values
    used_beta = used_power = False
    for key, fam in _families(pts).items():
        curves = []
        lat, b, q, w0 = key
        for p in fam:
            pdf, se = p.ds.pdf.values, p.ds.pdf_se.values
            ok = pdf > 0
            curves.append(Curve(f"L = {p.L}", v[ok], pdf[ok], se[ok], L=p.L))
            counts = p.ds.histogram_counts.values.astype(float)
            R = int(p.ds.n_realisations)
            rc = p.ds.realisation_histogram.values[:R] if "realisation_histogram" in p.ds else None
            mean_v = float(np.sum(v * pdf) / np.sum(pdf))
            populated = np.nonzero(counts >= 25)[0]
            v_hi = float(v[populated[-1]]) if populated.size else float(v[-1])
            singular = q == "singular"
            law = "power" if singular else "exponential"
            v_lo = 2.0 * (edges[1] - edges[0]) if singular else 2.0 * mean_v
            name = "tau" if singular else "lambda"
            try:
                if rc is not None and np.any(rc):
                    f = tail_with_bootstrap(v, rc, v_lo, v_hi, BOOTSTRAP, SEED, law)
                    flaggable = True
                else:  # datasets written before per-realisation counts: Poisson errors, a lower bound
                    f = fit_tail(v, counts, v_lo, v_hi, law)
                    flaggable = False
            except ValueError as e:
                r.notes.append(f"{_fam_label(key)}, L = {p.L}: no tail fit ({e})")
                continue
            total = counts.sum() + float(p.ds.histogram_outside.values.sum())
            pred = asym = None
            note = f"v in [{f.extra['v_min']:.2f}, {f.extra['v_max']:.2f}]; {f.extra['error_method']}"
            if singular:
                asym = _singular_exponent(int(p.ds.dimension))
                used_power = True
                note += ("; singular q: a river network, P(w) ~ w^-tau (Coppersmith et al. 1996; tau = 4/3 in "
                         "1+1 dimensions); no exact finite-size value (not flagged)")
            elif b == "periodic":
                k = _gamma_shape_of(p)
                var_v = p.scalar("exact_periodic_v_variance")
                n = _beads(p)
                if var_v is not None and k is not None:
                    exp_counts = total * _beta_law_pdf(edges, n, var_v)
                    pred = fit_tail(v, exp_counts, v_lo, v_hi, law)["lambda"]
                    used_beta = True
                    note += (f"; prediction: the finite layer's Beta law (n = {n}, exact Var v = {var_v:.5f} "
                             f"at the window's depths) fitted the same way")
                if k is not None:
                    gamma_counts = total * np.diff(sps.gamma(k, scale=1 / k).cdf(edges))
                    asym = fit_tail(v, gamma_counts, v_lo, v_hi, law)["lambda"]
                    note += f"; L -> infinity: Gamma({k:g}) fitted the same way"
            else:
                note += "; absorbing walls: no known law for P(v) (not flagged)"
            r.rows.append(Row(f"tail {'exponent tau' if singular else 'rate lambda'} ({b}, L = {p.L})",
                              f[name], f.err(name), pred, note=note, asymptotic=asym, flaggable=flaggable,
                              key="tail_rate"))
            vv = np.linspace(f.extra["v_min"], f.extra["v_max"], 50)
            yy = np.exp(f["c"] - f[name] * (np.log(vv) if singular else vv)) / (total * (edges[1] - edges[0]))
            curves.append(Curve(f"{law} fit, L = {p.L}: {name} = {f[name]:.2f}", vv, yy, L=p.L, style="fit"))
        if b == "periodic" and q != "singular" and fam:
            k = _gamma_shape_of(fam[0])
            if k is not None:
                vv = np.linspace(1e-3, v[-1], 300)
                curves.append(Curve(f"L -> infinity: Gamma({k:g}) law" + (" = 4 v exp(-2v)" if k == 2 else ""),
                                    vv, sps.gamma(k, scale=1 / k).pdf(vv), style="theory"))
        xl = "v = w / (w0 (t + 1))" if b == "periodic" else "v = w / (w0 L^2)"
        r.panels.append({"title": _fam_label(key), "xlabel": xl, "ylabel": "P(v)", "xscale": "linear",
                         "yscale": "log", "curves": curves})
    r.notes.append("Tail fit: Poisson maximum likelihood over the bins (not least squares on log counts), exponential "
                   "over v from twice the mean of v to the last bin with >= 25 counts (singular q: a power law from "
                   "the second bin); errors: bootstrap over realisations, whose beads and window layers are "
                   "correlated (the Poisson error, which treats them as independent, is far too small).")
    if used_beta:
        r.notes.append("Periodic walls conserve sum_i v_i = n, so one bead's v is not Gamma-distributed at finite n: "
                       "the stationary law of the weightless layer is Dirichlet(N alpha, ...), whose marginal is "
                       "v / n ~ Beta(N alpha, N alpha (n - 1)) (uniform q: alpha = 1). The prediction uses that Beta "
                       "shape with the exact Var v at the window's depths (pipeline.model.exact."
                       "periodic_local_variance); Gamma(N alpha) is the n -> infinity limit.")
    r.reading = ("P(v) of different sizes collapse in v = w/L^2 and decay exponentially at large v. With periodic "
                 "walls P(v) of v = w/(t+1) follows the finite layer's Beta (Dirichlet-marginal) law, which tends "
                 "to Gamma(N) = 4 v exp(-2v) (N = 2) as L grows."
                 + (" Singular fractions build a river network: P(v) is a power law, not an exponential."
                    if used_power else ""))
    return r


def _beads(p: PointData) -> int:
    """Beads per layer of a periodic point (every layer alike)."""
    pos = p.ds.position.values[0, :, 0]
    return int(np.isfinite(pos).sum())


def _gamma_shape_of(p: PointData) -> float | None:
    """``N alpha``: the Gamma shape of the n -> infinity law of ``v`` (uniform: alpha = 1)."""
    N = int(p.ds.neighbours)
    if p.q_dist == "uniform":
        return float(N)
    m = re.fullmatch(r"dirichlet\(([^)]+)\)", p.q_dist)
    return N * float(m.group(1)) if m else None


def scene_table(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("table_scaling", "Scaling of W_s, t_s, Delta W^2 and the width with L_s")
    pts = _points_with(ds, ("weight_variance", "exact_stationary_weight_variance"), r,
                       "no absorbing point with stationary W_s and Delta W^2 (Monte Carlo or exact) in this dataset")
    if pts is None:
        return r
    for key, fam in _families(pts).items():
        d = int(fam[0].ds.dimension)
        fam_lab = _fam_label(key)
        rows = []
        for p in fam:
            s = stationary(p)
            f = janssen_fit(p, "table_scaling")
            rows.append((p, s, f))
            r.per_L.append({"family": fam_lab, "L": p.L, "L_s": p.scale_length, "W_s": s["W_s"],
                            "W_s_err": s["W_s_err"], "t_s": f["t_s"], "t_s_err": f.err("t_s"), "dW2": s["dW2"],
                            "dW2_err": s["dW2_err"], "R": int(p.ds.n_realisations)})
            if not s.get("exact"):
                r.rows.append(Row(f"W_s (L = {p.L}) [{fam_lab}]", s["W_s"], s["W_s_err"], s.get("W_s_exact"),
                                  note="window average", key="W_s_L"))
                r.rows.append(Row(f"Delta W^2 (L = {p.L}) [{fam_lab}]", s["dW2"], s["dW2_err"], s.get("dW2_exact"),
                                  note="window average; exact: the stationary value", key="dW2_L"))
        if len(rows) < 2:
            continue
        Ls = np.array([p.scale_length for p, _, _ in rows])
        for q, get, geterr, getex, asym, lab, paper in (
                ("W_s", lambda s, f: s["W_s"], lambda s, f: s["W_s_err"], lambda s, f: s.get("W_s_exact"), 2.0,
                 "exponent of W_s ~ L_s^a", "2 (W_s ~ L^2)"),
                ("t_s", lambda s, f: f["t_s"], lambda s, f: f.err("t_s"),
                 lambda s, f: f.extra["exact"]["t_s"] if "exact" in f.extra else None, 2.0,
                 "exponent of t_s ~ L_s^b", "2 (t_s ~ L^2)"),
                ("zeta", lambda s, f: s["dW2"], lambda s, f: s["dW2_err"], lambda s, f: s.get("dW2_exact"),
                 2.0 * (4 - d) / 2, "zeta from Delta W^2 ~ L_s^(2 zeta)", "1.50 ± 0.05" if key[0] == "chain" else "")):
            y = [get(s, f) for _, s, f in rows]
            dy = [geterr(s, f) for _, s, f in rows]
            fit, w = _law(Ls, y, dy)
            pex = None if fit.err("p") == 0 else _exact_power(Ls, [getex(s, f) for _, s, f in rows], w)
            half = 0.5 if q == "zeta" else 1.0
            r.rows.append(Row(f"{lab} [{fam_lab}]", fit["p"] * half, fit.err("p") * half,
                              None if pex is None else pex * half, paper, asymptotic=asym * half, key=q))
        _width_rows(r, [p for p, _, _ in rows], Ls)
    r.reading = ("Power-law fits over the sizes of the sweep, against L_s. The prediction column is the same fit "
                 "to the exact values at these sizes: finite-size corrections (W_s = (2 L_w^2 + L_w) / 3 for the "
                 "chain) keep the exponents below 2 and 3/2 at small L, and a departure from the L -> infinity law "
                 "is a reading, not a flag.")
    r.notes.append("W_s and Delta W^2: averages over the recorded depths in the stationary window; t_s: Janssen fit. "
                   "Errors: bootstrap over realisations; exponents: weighted log-log fits (the exact prediction "
                   "uses the same weights).")
    return r


# ------------------------------------------------------------------ continuum against the q-model
def _window_growth(p: PointData) -> tuple[float, float] | None:
    """``(rate, layers)``: the least-squares growth rate per layer of ``log Delta W^2(t)`` over the
    window's recorded depths, and the window's span in layers (None without data)."""
    t, Wr = p.mc()
    m = p.window_mask(t)
    if m.sum() < 3 or Wr.shape[0] < 2:
        return None
    v = Wr[:, m].var(axis=0, ddof=1)
    if not np.all(v > 0):
        return None
    rate = float(np.polyfit(t[m], np.log(v), 1)[0])
    return rate, float(t[m].max() - t[m].min())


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
        asym_v = asym_w = None
        if is_q:
            asym_v, asym_w, paper = (4 - d) / 2, 2.0, "1.50 ± 0.05" if key[0] == "chain" else ""
            note_w = "L -> infinity: 2 if P(v), v = w/L^2, has an L-independent shape (fig. 5)"
            ex_v = [p.scalar("exact_stationary_weight_variance") for p in fam if p.L in Ls]
            ex_w = [p.scalar("exact_mean_local_variance") for p in fam if p.L in Ls]
            pv_ = _exact_power(Ls_a, ex_v, np.array(dv))
            pw_ = _exact_power(Ls_a, ex_w, np.array(dw))
            pred_v = None if pv_ is None else pv_ / 2
            pred_w = None if pw_ is None else pw_ / 2
        elif np.all(np.isfinite(pv)):
            pred_v = fit_power_law(Ls_a, np.array(pv), 1e-9 * np.array(pv))["p"] / 2
            pred_w = fit_power_law(Ls_a, np.array(pw), 1e-9 * np.array(pw))["p"] / 2
            paper, note_w = "", "slope of the mode sums over these sizes"
        else:
            pred_v = pred_w = None
            paper, note_w = "", "no closed form (multiplicative noise)"
        lab = _fam_label(key)
        r.rows.append(Row(f"zeta from Delta W^2 ~ L^(2 zeta) [{lab}]", zv["p"] / 2, zv.err("p") / 2,
                          pred_v, paper, asymptotic=asym_v, key="zeta"))
        r.rows.append(Row(f"zeta from the width^2 ~ L^(2 zeta) [{lab}]", zw["p"] / 2, zw.err("p") / 2,
                          pred_w, "", note_w, asymptotic=asym_w, key="width_zeta"))
        summary[key] = {"L": Ls, "v": np.array(v), "dv": np.array(dv), "w": np.array(w), "dw": np.array(dw),
                        "zv": zv, "zw": zw, "q": is_q, "label": lab,
                        "growth": max(((g, p.L) for p in fam if (g := _window_growth(p)) is not None),
                                      key=lambda x: x[0][0] * x[0][1], default=None)}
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
            # a test of the hypothesis, not of the measurement: no exact value to flag against
            z = (ratio - 1.0) / err if err > 0 else math.nan
            r.rows.append(Row(f"{name} ratio to the q-model at L = {L} [{s['label']}]", ratio, err,
                              note=f"1 if the hypothesis holds; {z:+.1f} sigma from it", flaggable=False))
            amp_ok &= math.isfinite(z) and abs(z) <= FLAG_SIGMAS
            precise &= err <= 0.25 * abs(ratio)
            ratios.append(f"{name} x{ratio:.3g}")
        exp_ok = True
        for z in ("zv", "zw"):
            diff = s[z]["p"] / 2 - ref[z]["p"] / 2
            err = math.hypot(s[z].err("p"), ref[z].err("p")) / 2
            exp_ok &= math.isfinite(diff) and abs(diff) <= FLAG_SIGMAS * err
            precise &= math.isfinite(err) and s[z].err("p") / 2 <= 0.1
        g = s["growth"]
        if g is not None and g[0][0] * g[0][1] > math.log(2.0):
            (rate, span), Lg = g
            kind = (f"no stationary second moment: Delta W^2 grows by {100 * math.expm1(rate):.2g} % per layer "
                    f"across the window at L = {Lg} (x{math.exp(rate * span):.3g} over it), so there is no "
                    f"stationary amplitude or exponent to compare")
        elif not precise:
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


def achieved_errors(ds: xr.Dataset, targets: dict[str, dict[str, float]]) -> dict[str, dict[str, float]]:
    """The standard error each target quantity has reached in ``ds``: the largest over the rows
    of the scene that carry that quantity's key (families and sizes); inf where not measurable."""
    out: dict[str, dict[str, float]] = {}
    for res in analyse(ds, list(targets)):
        errs = {}
        for key in targets[res.name]:
            e = [row.error for row in res.rows if row.key == key]
            errs[key] = max(e) if e and all(math.isfinite(x) for x in e) else math.inf
        out[res.name] = errs
    return out


for _name, _fn in {"fig1_mean_weight": scene_fig1, "fig2_profile": scene_fig2, "fig3_transient": scene_fig3,
                   "fig4_fluctuations": scene_fig4, "fig5_distribution": scene_fig5, "table_scaling": scene_table,
                   "continuum_vs_qmodel": scene_continuum}.items():
    analysis(_name)(_fn)


def analyse(ds: xr.Dataset, scenes: list[str] | None = None) -> list[SceneResult]:
    """Every scene's result on ``ds`` (default: the sweep's scenes, from its attributes); a scene
    with no analysis, or whose analysis fails, is reported as missing and the others still run."""
    names = scenes or [s for s in ds.attrs.get("sweep_scenes", "").split(",") if s] or list(SCENES)
    out = []
    for name in names:
        fn = SCENES[name].analyse if name in SCENES else None
        if fn is None:
            out.append(SceneResult(name, name, missing=f"unknown scene {name!r}"))
            continue
        try:
            out.append(fn(ds))
        except Exception as e:  # a failing scene is reported, the others still render
            out.append(SceneResult(name, name, missing=f"analysis failed: {type(e).__name__}: {e}"))
    return out
