"""Per-point quantities several scenes share: stationary moments, the width, Janssen fits, laws in L."""

from __future__ import annotations

import math

import numpy as np

from ...model.lattice import hypercube_profile, square_box_profile
from ..fits import Fit, fit_janssen, fit_power_law, janssen_with_bootstrap
from .points import family_of, PointData, bootstrap_indices, points_with, bootstrap_moments
from .result import Row, SEED, SceneResult, resamples


_JANSSEN_CACHE: dict = {}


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
    idx = bootstrap_indices(Wr.shape[0], B=resamples(B))
    means, variances = bootstrap_moments(Ww, idx)  # per resample and window depth
    bs_W = means.mean(axis=1)
    bs_v = variances.mean(axis=1)
    out = {"W_s": W_s, "W_s_err": float(bs_W.std(ddof=1)), "dW2": dW2, "dW2_err": float(bs_v.std(ddof=1))}
    # started at the stationary mean, the mean is stationary at every depth: its exact value is W_s
    ew = p.exact_at("exact_mean_weight", t[m]) if p.initial == "empty" else None
    out["W_s_exact"] = float(ew.mean()) if ew is not None else ex_W
    out["dW2_exact"] = ex_v
    return out


def exact_width2(p: PointData) -> float | None:
    """The exact stationary width ``tr K / n``, pooled over the beads that exist (None where the
    point has no exact local variances)."""
    beads = np.isfinite(p.ds.position.values[..., 0])  # (parity, site): beads that exist
    if "exact_local_variance" in p.ds and np.isfinite(p.ds.exact_local_variance.values[beads]).all():
        return float(p.ds.exact_local_variance.values[beads].mean())
    return None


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
    exact = exact_width2(p)  # pooled over beads, as below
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
    idx = bootstrap_indices(R, B=resamples(B))
    means, variances = bootstrap_moments(m, idx)  # the same estimate, every resample at once
    bs = msq[idx].mean(axis=1) - (means**2).mean(axis=1) + variances.mean(axis=1) / R
    return {"width2": value, "width2_err": float(bs.std(ddof=1)), "width2_exact": exact}


JANSSEN_WINDOWS = (1.0, 2.0, 4.0)
"""Upper ends (``t / L_s^2``) of the other fit windows whose spread gives the Janssen systematic."""


def _janssen_fit_exact(t, W) -> Fit:
    f = fit_janssen(t, W)
    f.errors = {"W_s": 0.0, "t_s": 0.0}
    return f


def janssen_fit(p: PointData, *, scene: str = "fig3_transient", B: int | None = None) -> Fit:
    """Janssen fit (unweighted) over every recorded depth up to the window's end (the documented
    fit window), errors from a bootstrap over realisations.

    ``extra``: ``fit_window``; ``exact`` (the same fit to the exact W(t) on the same depths, the
    prediction); ``systematic`` (half the spread of ``t_s`` and ``W_s`` over the windows
    ``t < k L_s^2``, k in :data:`JANSSEN_WINDOWS`, and the standard one: of the exact curve where
    known, else of the data).
    """
    B = resamples(B)
    use_exact = p.has("exact_mean_weight") and (p.method(scene) == "exact" or p.mc()[0].size == 0)
    key = (p.lattice, p.L, p.boundary, p.q_dist, p.w0, p.ds.depth.values.tobytes(), B, use_exact,
           p.realisation_weight().tobytes() if not use_exact else b"")
    if key in _JANSSEN_CACHE:
        return _JANSSEN_CACHE[key]
    if len(_JANSSEN_CACHE) > 256:
        _JANSSEN_CACHE.clear()
    stop = float(p.ds.window_stop) if "window_stop" in p.ds and np.isfinite(p.ds.window_stop) else math.inf
    f = _janssen_in_units_of_w0(p, use_exact, stop, B)
    # W_s back in the stored unit: the least squares ran on W / w0, whose tolerances are those of
    # numbers of order L^2 (on W ~ 1e-58, at w0 = 1e-60, they stopped at the start)
    w0 = p.w0
    f.params["W_s"] *= w0
    f.errors["W_s"] = f.errors.get("W_s", math.nan) * w0
    if "exact" in f.extra:
        f.extra["exact"].params["W_s"] *= w0
    f.extra["systematic"]["W_s"] *= w0
    _JANSSEN_CACHE[key] = f
    return f


def _janssen_in_units_of_w0(p: PointData, use_exact: bool, stop: float, B: int) -> Fit:
    if use_exact:
        t, W = p.exact("exact_mean_weight")
        W = W / p.w0
        keep = t < stop
        f = _janssen_fit_exact(t[keep], W[keep])
        ref = W
        Wr = None
    else:
        t, Wr = p.mc()
        Wr = Wr / p.w0
        keep = t < stop
        f = janssen_with_bootstrap(t[keep], Wr[:, keep], B, SEED)
        ref = p.exact_at("exact_mean_weight", t)
        if ref is not None:
            ref = ref / p.w0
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
    return f


def mean_curve_points(ds, r):
    return points_with(ds, ("mean_weight", "exact_mean_weight"), r,
                        "no absorbing point with W(t) (Monte Carlo or exact) in this dataset")


def mean_curve(p: PointData, scene: str = "fig1_mean_weight"):
    """``(t, W, se or None, label tag)``: by the scene's method (exact, or Monte Carlo)."""
    if p.has("mean_weight") and not (p.method(scene) == "exact" and p.has("exact_mean_weight")):
        t, ok = p.depths()
        W, se = p.ds.mean_weight.values[ok], p.ds.mean_weight_se.values[ok]
        good = np.isfinite(W)
        return t[good], W[good], se[good], ""
    t, W = p.exact("exact_mean_weight")
    return t, W, None, " (exact)"


def janssen_law(t, f: Fit):
    return f["W_s"] * (1 - np.exp(-t / f["t_s"]))


def profile_asymptote(p: PointData) -> dict | None:
    """``a, b, c`` of the continuum profile (eq. b6 / b7) in ``w / L_s^2`` against ``x / L_s``.
    The box's (absorbing on both axes) is no parabola: ``a, b, c`` are then those of the parabola
    fitted to its centre line (:func:`pipeline.model.lattice.square_box_profile` at ``Y = 1/2``), and ``curve`` is the
    series itself."""
    g = float(p.ds.continuum_gamma)
    if p.lattice in ("chain", "chain3"):
        return {"a": 0.0, "b": 1 / (2 * g), "c": 1 / (2 * g)}
    if p.lattice == "disk":  # eq. b7, d = 2: (1 / (4 Gamma)) (1 - (r / R)^2)
        return {"a": 1 / (4 * g), "b": 0.0, "c": 1 / (4 * g)}
    if p.lattice in ("box3", "box4") and set(p.boundary.split("+")) == {"absorbing"}:
        X = np.linspace(0.0, 1.0, 201)

        def row(x):  # the centre row of the d-cube: every other axis at 1/2
            x = np.atleast_1d(np.asarray(x, dtype=float))
            pts = np.full(x.shape + (int(p.ds.dimension),), 0.5)
            pts[..., 0] = x
            return hypercube_profile(pts, g)

        c2, c1, c0 = np.polyfit(X, row(X), 2)
        return {"a": float(c0), "b": float(c1), "c": float(-c2), "curve": row}
    if p.lattice == "box" and set(p.boundary.split("+")) == {"absorbing"}:
        X = np.linspace(0.0, 1.0, 401)
        w = square_box_profile(X, 0.5, g)
        c2, c1, c0 = np.polyfit(X, w, 2)
        return {"a": float(c0), "b": float(c1), "c": float(-c2),
                "curve": lambda x: square_box_profile(x, 0.5, g)}
    return None


def scale_words(lattice: str) -> str:
    return ("L_s = R_eff = sqrt(n / pi) + 1/2, the effective radius of the staircase wall" if lattice == "disk"
            else "L_s = L_w, the wall separation")


def exact_power(Ls, y_exact, se) -> float | None:
    """The exponent of the same weighted power-law fit applied to exact values (the prediction)."""
    if y_exact is None or any(v is None or not math.isfinite(v) for v in y_exact):
        return None
    return fit_power_law(np.asarray(Ls), np.asarray(y_exact, dtype=float), np.asarray(se, dtype=float))["p"]


def family_law(Ls, y, dy):
    y, dy = np.asarray(y, dtype=float), np.asarray(dy, dtype=float)
    if np.all(dy == 0):  # exact values: an equal-weight fit, no statistical error
        f = fit_power_law(np.asarray(Ls), y, 1e-9 * y)
        f.errors["p"] = 0.0
        return f, 1e-9 * y
    w = np.where(dy > 0, dy, np.nan)
    return fit_power_law(np.asarray(Ls), y, w), w


def width_rows(r: SceneResult, fam: list[PointData], Ls: np.ndarray) -> None:
    """Width^2 per size and its exponent, against the exact stationary ``tr K / n``."""
    ws = [width2(p) for p in fam]
    if not all(ws):
        return
    for p, w in zip(fam, ws):
        if not w.get("exact"):
            r.rows.append(Row(f"width^2 / L_s^4 (L = {p.L})", w["width2"] / p.scale_length**4,
                              w["width2_err"] / p.scale_length**4,
                              None if w.get("width2_exact") is None else w["width2_exact"] / p.scale_length**4,
                              key="width2", L=p.L, family=family_of(fam[0])))
    zw, wgt = family_law(Ls, [w["width2"] for w in ws], [w["width2_err"] for w in ws])
    pex = None if zw.err("p") == 0 else exact_power(Ls, [w.get("width2_exact") for w in ws], wgt)
    r.rows.append(Row("zeta_width (slope of the width^2 vs L_s, / 2)", zw["p"] / 2, zw.err("p") / 2,
                      None if pex is None else pex / 2, asymptotic=2.0,
                      note="2 if P(w / L^2) has an L-independent shape", key="width_zeta", family=family_of(fam[0])))


STATIONARY = "stationary"
"""The records of each point's stationary estimates (:func:`point_estimates`), beside the scenes'."""


def point_estimates(ds: xr.Dataset) -> SceneResult:
    """Each absorbing point's stationary ``W_s``, ``Delta W^2`` and width^2 (the mean local
    variance ``tr K / n``, eq. b0), whatever scenes ran: window averages with bootstrap errors over
    whole realisations (:func:`stationary`, :func:`width2`), beside the exact values at the same
    protocol; exact values (error 0) where the point was served exactly.  Weights in units of
    ``w0``; one row per point and quantity, ``L`` its size."""
    from .points import points

    r = SceneResult(STATIONARY, "Stationary estimates of each point (window averages, bootstrap errors)")
    for p in points(ds, None):
        if "absorbing" not in p.boundary:
            continue
        if "depth" in p.ds.variables:
            st = stationary(p)
        else:  # no depth was recorded (a profile-only sweep): the exact values, where the point has them
            ex_W, ex_v = p.scalar("exact_saturation_weight"), p.scalar("exact_stationary_weight_variance")
            st = ({"W_s": ex_W, "W_s_err": 0.0, "dW2": ex_v, "dW2_err": 0.0, "exact": True}
                  if ex_W is not None and ex_v is not None else {})
        wd = width2(p)
        fam = family_of(p)
        how = "exact stationary value" if st.get("exact") else "window average; error: bootstrap over realisations"
        method = "exact" if st.get("exact") else "monte_carlo"
        if st:
            r.rows.append(Row(f"W_s (L = {p.L})", st["W_s"], st["W_s_err"], st.get("W_s_exact"), note=how,
                              key="W_s", L=p.L, family=fam, method=method))
            r.rows.append(Row(f"Delta W^2 (L = {p.L})", st["dW2"], st["dW2_err"], st.get("dW2_exact"), note=how,
                              key="dW2", L=p.L, family=fam, variance=True, method=method))
        if wd:
            r.rows.append(Row(f"width^2 = mean local variance (L = {p.L})", wd["width2"], wd["width2_err"],
                              wd.get("width2_exact"), note="exact tr K / n" if wd.get("exact") else
                              "window average, unbiased; error: bootstrap over realisations",
                              key="width2", L=p.L, family=fam, variance=True,
                              method="exact" if wd.get("exact") else "monte_carlo"))
    if not r.rows:
        r.missing = "no absorbing point with a stationary window in this dataset"
    return r
