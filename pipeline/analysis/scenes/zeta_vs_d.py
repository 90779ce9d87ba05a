"""Scene ``zeta_vs_d``: finite-size analysis of the exponents, in each dimension d of the sweep.

The paper's ``zeta = (4 - d)/2`` (``Delta W^2 ~ L^(2 zeta)``), ``W_s ~ L^2`` and ``t_s ~ L^2``
hold as ``L -> infinity``; at the sizes one can run, the exponents of fits over all sizes are
biased by finite-size corrections (the box's exact local ``zeta`` is 0.925 from L = 16 to 32).
This scene reads them the way a finite-size analysis does: local exponents between successive
sizes (with their covariance: neighbours share a size), extrapolated in ``1/Lbar`` to
``L -> infinity`` (:func:`pipeline.analysis.fits.extrapolate_in_inverse_size`), per family
(lattice, boundary, q), beside ``(4 - d)/2`` and 2.  The width exponent (``width^2 =
<(1/n) sum_i (w_i - <w_i>)^2>``, eq. b0, ``~ L^(2 zeta_width)``) tells mechanisms apart where
``Delta W^2`` cannot: it is 2 when ``P(w / L^2)`` has an L-independent shape.

The whole scene in one module: its declaration and its analysis."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ..fits import GROWTH_LAWS, compare_growth_laws, extrapolate_in_inverse_size, local_exponents
from .points import PointData, family_label, point_families, points
from .quantities import exact_width2, janssen_fit, stationary, width2
from .result import Curve, Row, SceneResult, analysis_of

if TYPE_CHECKING:
    import xarray as xr

NAME = "zeta_vs_d"


def _measure(p: PointData) -> dict[str, tuple[float, float, float | None]]:
    """Per quantity ``(value, error, exact value at this size or None)``; error 0: exact."""
    use_exact = p.method(NAME) == "exact" or p.mc()[0].size == 0
    out = {}
    W, v = p.scalar("exact_saturation_weight"), p.scalar("exact_stationary_weight_variance")
    w2 = exact_width2(p)
    if use_exact:
        if W is not None:
            out["W_s"] = (W, 0.0, W)
        if v is not None:
            out["dW2"] = (v, 0.0, v)
        if w2 is not None:
            out["width2"] = (w2, 0.0, w2)
    else:
        s = stationary(p)
        if s:
            out["W_s"] = (s["W_s"], s["W_s_err"], s.get("W_s_exact"))
            out["dW2"] = (s["dW2"], s["dW2_err"], s.get("dW2_exact"))
        w = width2(p)
        if w:
            out["width2"] = (w["width2"], w["width2_err"], w.get("width2_exact", w2))
    f = janssen_fit(p, scene=NAME)
    if math.isfinite(f["t_s"]):
        ex = f.extra["exact"]["t_s"] if "exact" in f.extra else None
        out["t_s"] = (f["t_s"], 0.0 if use_exact else f.err("t_s"), f["t_s"] if use_exact else ex)
    return out


# quantity -> (label, exponent factor, asymptotic exponent as a function of d)
QUANTITIES = {
    "dW2": ("zeta (Delta W^2 ~ L_s^(2 zeta))", 0.5, lambda d: (4 - d) / 2),
    "width2": ("zeta_width (width^2 ~ L_s^(2 zeta_width))", 0.5, lambda d: 2.0),
    "W_s": ("exponent of W_s ~ L_s^a", 1.0, lambda d: 2.0),
    "t_s": ("exponent of t_s ~ L_s^b", 1.0, lambda d: 2.0),
}
KEYS = {"dW2": "zeta", "width2": "width_zeta", "W_s": "W_s", "t_s": "t_s"}
"""Each quantity's row key: the extrapolation's (what accuracy targets name, as table_scaling's and
continuum_vs_qmodel's exponents), and ``<key>_local`` for the local exponents."""


def _quantity_rows(r: SceneResult, panel: dict, key: tuple, fam: list, measured: list, q: str, lab: str, d: int):
    """One family's local exponents of quantity ``q`` (rows and curve) and their extrapolation to
    L -> infinity: ``(fit, exact only)``, or ``None`` with fewer than three sizes that have it."""
    qlab, factor, asym = QUANTITIES[q]
    # the sizes that have the quantity (a Monte Carlo point without per-realisation
    # profiles has no width), at least three of them; the note names those left out
    have = [i for i, m in enumerate(measured) if q in m]
    if len(have) < 3:
        return None
    fam_q, meas = [fam[i] for i in have], [measured[i] for i in have]
    left_out = [p.L for i, p in enumerate(fam) if i not in have]
    Ls = np.array([p.scale_length for p in fam_q])
    y = np.array([m[q][0] for m in meas])
    se = np.array([m[q][1] for m in meas])
    if not np.all(y > 0) or not np.all(np.isfinite(se)):
        return None
    Lbar, a, cov = local_exponents(Ls, y, se)
    a, cov = a * factor, cov * factor**2
    err = np.sqrt(np.diag(cov))
    ex = [m[q][2] for m in meas]
    a_ex = (None if any(e is None or not e > 0 for e in ex)
            else local_exponents(Ls, np.array(ex, dtype=float), np.zeros(len(ex)))[1] * factor)
    exact_only = bool(np.all(se == 0))
    for i in range(a.size):
        if not exact_only:
            r.rows.append(Row(f"local {qlab} (L {fam_q[i].L} -> {fam_q[i + 1].L}) [{lab}]", float(a[i]),
                              float(err[i]), None if a_ex is None else float(a_ex[i]),
                              asymptotic=asym(d), key=f"{KEYS[q]}_local", variance=False, family=key,
                              size=fam_q[i + 1].L))
    fit = extrapolate_in_inverse_size(Lbar, a, cov)
    largest = (f"{a[-1]:.4f}" + ("" if exact_only else f" ± {err[-1]:.4f}")
               + f" (L {fam_q[-2].L} -> {fam_q[-1].L})")
    r.rows.append(Row(f"{qlab}, L -> infinity [{lab}]", fit["a_inf"], fit.err("a_inf"),
                      asymptotic=asym(d), systematic=fit.extra.get("systematic"), key=KEYS[q],
                      note=(f"{'a + c/Lbar + e/Lbar^2' if fit.extra['degree'] == 2 else 'a + c/Lbar'} "
                            f"over the {fit.extra['n']} largest local exponents (from Lbar = "
                            f"{fit.extra.get('L_min', math.nan):.3g}); largest sizes: {largest}"
                            + ("; exact values" if exact_only else "")
                            + (f"; L = {', '.join(map(str, left_out))} left out (no value there)"
                               if left_out else "")), family=key))
    x = 1.0 / Lbar
    panel["curves"].append(Curve(lab, x, a, None if exact_only else err, group=lab))
    where = key[0] if key[1] == "absorbing" else f"{key[0]}, {key[1]}"  # the channel is a box too
    panel["curves"].append(Curve(f"L -> infinity [{where}]", np.array([0.0]), np.array([fit["a_inf"]]),
                                     None if exact_only else np.array([fit.err("a_inf")]), group=lab))
    return fit, exact_only


LAW_KEYS = {law: f"dW2_law_{law}" for law in GROWTH_LAWS}
"""Row keys of the residuals of Delta W^2(L_s) against each law of ``fits.GROWTH_LAWS``."""
LAW_SHAPES = {"power": "p", "log": "b", "constant": "a"}
"""The parameter of each law recorded beside its residual (key ``<law key>_<name>``): the power,
the slope of the logarithm (its sign: growth or decrease), the constant approached."""


def _growth_law_rows(r: SceneResult, key: tuple, fam: list, measured: list, lab: str) -> str | None:
    """Delta W^2(L_s) of one family against a power law, ``a + b ln L_s`` and ``a + c/L_s``
    (:func:`fits.compare_growth_laws`): one row per law, its RMS residual (in standard errors where
    every size is Monte Carlo, else relative), its shape parameter (:data:`LAW_SHAPES`), and the
    sentence saying which describes the data best; ``None`` with fewer than four sizes."""
    have = [(p, m["dW2"]) for p, m in zip(fam, measured) if "dW2" in m]
    if len(have) < 4 or not all(v[0] > 0 for _, v in have):
        return None
    Ls = np.array([p.scale_length for p, _ in have])
    fits = compare_growth_laws(Ls, np.array([v[0] for _, v in have]), np.array([v[1] for _, v in have]))
    exact = all(v[1] == 0 for _, v in have)
    weighted = next(iter(fits.values())).extra["weighted"]
    unit = "in standard errors" if weighted else "relative"
    sizes = f"L = {have[0][0].L} to {have[-1][0].L}"
    for law, f in fits.items():
        r.rows.append(Row(f"Delta W^2 = {f.extra['law']}: RMS residual ({unit}) [{lab}]", f.extra["residual"],
                          0.0 if exact else math.nan, key=LAW_KEYS[law], family=key, flaggable=False,
                          note=f"least squares over {sizes}"))
        shape = LAW_SHAPES[law]
        r.rows.append(Row(f"Delta W^2 = {f.extra['law']}: {shape} [{lab}]", f[shape],
                          0.0 if exact else f.err(shape) if weighted else math.nan,
                          key=f"{LAW_KEYS[law]}_{shape}", family=key,
                          flaggable=False, note=f"least squares over {sizes}"))
    order = sorted(fits, key=lambda k: fits[k].extra["residual"])
    best, second = fits[order[0]].extra, fits[order[1]].extra
    if weighted and second["residual"] <= 1.5:
        return (f"{lab}: Delta W^2 over {sizes} does not tell {best['law']} from {second['law']} (both within "
                f"their errors: RMS residuals {best['residual']:.2g} and {second['residual']:.2g} standard errors)")
    b = fits["log"]["b"]
    return (f"{lab}: Delta W^2 over {sizes} is best described by {best['law']} (RMS residual {best['residual']:.2g}, "
            f"{unit}), then " + ", then ".join(f"{fits[k].extra['law']} ({fits[k].extra['residual']:.2g})"
                                               for k in order[1:])
            + f"; it {'grows' if b > 0 else 'decreases'} with L_s over these sizes")


def scene_zeta_vs_d(ds: xr.Dataset) -> SceneResult:
    r = SceneResult(NAME, "Finite-size analysis of zeta, the width exponent, W_s and t_s, in each dimension d of the sweep")
    # every point with walls on some axis has a stationary state: the box, and the channel too
    pts = [p for p in points(ds) if "absorbing" in p.boundary
           and (p.has("weight_variance") or p.has("exact_stationary_weight_variance"))]
    if not pts:
        r.missing = "no point with walls and a stationary W_s and Delta W^2 (Monte Carlo or exact) in this dataset"
        return r
    panels = {q: {"title": lab, "xlabel": "1 / Lbar  (Lbar = sqrt(L_s L_s'))", "ylabel": "local exponent",
                  "curves": []} for q, (lab, _, _) in QUANTITIES.items()}
    summary = []
    laws: list[str] = []
    for key, fam in point_families(pts).items():
        if len(fam) < 3:
            continue
        d = int(fam[0].ds.dimension)
        lab = f"d = {d}: {family_label(key)}"
        measured = [_measure(p) for p in fam]
        for q in QUANTITIES:
            got = _quantity_rows(r, panels[q], key, fam, measured, q, lab, d)
            if got is not None:
                summary.append((d, q, *got))
        if (sentence := _growth_law_rows(r, key, fam, measured, lab)) is not None:
            laws.append(sentence)
    if not summary:
        r.missing = "no family (lattice, boundary, q) with three or more sizes: no local exponents"
        return r
    for q, (qlab, _, asym) in QUANTITIES.items():
        ds_ = sorted({d for d, qq, _, _ in summary if qq == q})
        x_max = max([float(np.max(c.x)) for c in panels[q]["curves"]] + [0.05])  # the data's range
        for d in ds_:
            panels[q]["curves"].append(Curve(f"(L -> infinity law, d = {d}) {asym(d):g}", np.array([0.0, x_max]),
                                             np.array([asym(d)] * 2), style="theory", group=f"law d = {d}"))
    r.panels = [p for p in panels.values() if p["curves"]]
    r.reading = ("Local exponents between successive sizes (rows 'local ...': Monte Carlo, compared with the "
                 "exact local exponent at the same two sizes, which may flag) and their extrapolation to "
                 "L -> infinity (rows 'L -> infinity': a reading beside the law, never a flag; the error is "
                 "statistical, the systematic column the distance between two extrapolations: quadratic and "
                 "linear in 1/Lbar with five or more exponents, linear with and without the smallest size with "
                 "three or four). The variable is 1/Lbar because the finite-size corrections of the moments are "
                 "powers of 1/L (the wall's boundary layer). What the data decide: whether the extrapolated exponent "
                 "agrees with (4 - d)/2 (zeta) and 2 (width, W_s, t_s) within its statistical and systematic "
                 "errors; what they cannot: corrections beyond 1/L that set in only above the largest size.")
    r.notes.extend(f"{s}." for s in laws)
    if laws:
        r.notes.append("Delta W^2 against three two-parameter laws (rows 'Delta W^2 = ...'): a power law, the "
                       "logarithm the linear theory gives at its upper critical dimension (d = 4, zeta = 0), and a "
                       "constant approached as 1/L_s; the better description is the smaller residual, stated "
                       "from the fits, not assumed.")
    r.notes.append("Exact rows carry no statistical error; their extrapolation's uncertainty is the systematic "
                   "column alone. Monte Carlo errors: bootstrap over realisations per size, propagated into the "
                   "local exponents with their covariance (neighbours share a size) and into the generalised "
                   "least-squares extrapolation.")
    return r


SCENE = analysis_of("zeta_vs_d", scene_zeta_vs_d)
