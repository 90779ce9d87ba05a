"""Scene ``table_scaling``: Scaling of W_s, t_s, Delta W^2 and the width with L_s.

The whole scene in one module: its declaration (what it reads, its boundaries, what the exact
method gives it, its target quantities) and its analysis."""

from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

from .result import Row, SceneResult, analysis_of
from .quantities import exact_power, family_law, width_rows, janssen_fit, stationary
from .points import family_label, point_families, points_with

if TYPE_CHECKING:
    import xarray as xr


def scene_table(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("table_scaling", "Scaling of W_s, t_s, Delta W^2 and the width with L_s")
    pts = points_with(ds, ("weight_variance", "exact_stationary_weight_variance"), r,
                       "no absorbing point with stationary W_s and Delta W^2 (Monte Carlo or exact) in this dataset")
    if pts is None:
        return r
    laws = set()
    for key, fam in point_families(pts).items():
        d = int(fam[0].ds.dimension)
        laws.add((key[0], key[1], d))
        fam_lab = family_label(key)
        rows = []
        for p in fam:
            s = stationary(p)
            f = janssen_fit(p, scene="table_scaling")
            rows.append((p, s, f))
            r.per_L.append({"family": fam_lab, "L": p.L, "L_s": p.scale_length, "W_s": s["W_s"],
                            "W_s_err": s["W_s_err"], "t_s": f["t_s"], "t_s_err": f.err("t_s"), "dW2": s["dW2"],
                            "dW2_err": s["dW2_err"], "R": int(p.ds.n_realisations)})
            if not s.get("exact"):
                r.rows.append(Row(f"W_s (L = {p.L}) [{fam_lab}]", s["W_s"], s["W_s_err"], s.get("W_s_exact"),
                                  note="window average", key="W_s_L", L=p.L, family=key))
                r.rows.append(Row(f"Delta W^2 (L = {p.L}) [{fam_lab}]", s["dW2"], s["dW2_err"], s.get("dW2_exact"),
                                  note="window average; exact: the stationary value", key="dW2_L", L=p.L,
                                  variance=True, family=key))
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
            fit, w = family_law(Ls, y, dy)
            pex = None if fit.err("p") == 0 else exact_power(Ls, [getex(s, f) for _, s, f in rows], w)
            half = 0.5 if q == "zeta" else 1.0
            r.rows.append(Row(f"{lab} [{fam_lab}]", fit["p"] * half, fit.err("p") * half,
                              None if pex is None else pex * half, paper, asymptotic=asym * half, key=q, family=key))
        width_rows(r, [p for p, _, _ in rows], Ls)
    words = "; ".join(f"{lat}, {b} (d = {d}): 2, 2, {(4 - d) / 2:g}, 2" for lat, b, d in sorted(laws))
    chain = any(lat == "chain" for lat, _, _ in laws)
    r.reading = ("Power-law fits over the sizes of the sweep, against L_s; the L -> infinity laws of the exponents "
                 f"of W_s, t_s, and of zeta and zeta_width are {words}. The prediction column is the same fit to "
                 "the exact values at these sizes: finite-size corrections"
                 + (" (W_s = (2 L_w^2 + L_w) / 3 for the chain)" if chain else "")
                 + " keep the exponents off their laws at small L, and a departure from the L -> infinity law is a "
                 "reading, not a flag.")
    r.notes.append("W_s and Delta W^2: averages over the recorded depths in the stationary window (exact points: the "
                   "exact stationary values); t_s: Janssen fit. Monte Carlo errors: bootstrap over realisations; "
                   "exponents: weighted log-log fits (the exact prediction uses the same weights); exact rows carry "
                   "no statistical error.")
    return r


SCENE = analysis_of("table_scaling", scene_table)
