"""Scene ``continuum_vs_qmodel``: The continuum hypotheses of eq. 7 against the q-model.

The whole scene in one module: its declaration (what it reads, its boundaries, what the exact
method gives it, its target quantities) and its analysis."""

from __future__ import annotations

import json
import math
from typing import TYPE_CHECKING

import numpy as np

from ..fits import fit_power_law
from .result import BOOTSTRAP, Curve, FLAG_SIGMAS, Row, SceneResult, analysis_of
from .points import PointData, family_label, point_families, points_with
from .quantities import exact_power, stationary, width2

if TYPE_CHECKING:
    import xarray as xr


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
    from ...model.continuum import Noise

    text = str(p.ds.continuum_noise.values) if "continuum_noise" in p.ds.coords else ""
    return Noise(**json.loads(text)) if text else None


def _mode_sums(p: PointData, noise) -> dict[str, float] | None:
    """Analytic stationary ``Delta W^2`` and width of an additive continuum noise at ``p``."""
    from ...model.continuum import grid, stationary_variances
    from ...model.lattice import make_lattice

    if noise is None or not noise.additive or p.boundary != "absorbing":
        return None
    return stationary_variances(grid(make_lattice(p.lattice, p.L, p.boundary)), noise, p.w0)


def _family_summary(r: SceneResult, key: tuple, fam: list) -> dict | None:
    """One family's stationary Delta W^2 and width^2 over its sizes: its rows (against the mode sums
    or the exact values), fitted exponents, curves and window growth; ``None`` with fewer than two
    sizes."""
    if len(fam) < 2:
        r.notes.append(f"{family_label(key)}: one size only; no exponent")
        return None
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
            r.rows.append(Row(f"Delta W^2 at L = {p.L}, simulated vs mode sum [{family_label(key)}]",
                              st["dW2"], st["dW2_err"], ms["dW2"], L=p.L, family=key,
                              key="dW2_vs_modes"))
            r.rows.append(Row(f"width^2 at L = {p.L}, simulated vs mode sum [{family_label(key)}]",
                              wd["width2"], wd["width2_err"], ms["width2"], L=p.L, family=key,
                              key="width2_vs_modes"))
    if len(Ls) < 2:
        return None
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
        pv_ = exact_power(Ls_a, ex_v, np.array(dv))
        pw_ = exact_power(Ls_a, ex_w, np.array(dw))
        pred_v = None if pv_ is None else pv_ / 2
        pred_w = None if pw_ is None else pw_ / 2
    elif np.all(np.isfinite(pv)):
        pred_v = fit_power_law(Ls_a, np.array(pv), 1e-9 * np.array(pv))["p"] / 2
        pred_w = fit_power_law(Ls_a, np.array(pw), 1e-9 * np.array(pw))["p"] / 2
        paper, note_w = "", "slope of the mode sums over these sizes"
    else:
        pred_v = pred_w = None
        paper, note_w = "", "no closed form (multiplicative noise)"
    lab = family_label(key)
    r.rows.append(Row(f"zeta from Delta W^2 ~ L^(2 zeta) [{lab}]", zv["p"] / 2, zv.err("p") / 2,
                      pred_v, paper, asymptotic=asym_v, key="zeta", family=key))
    r.rows.append(Row(f"zeta from the width^2 ~ L^(2 zeta) [{lab}]", zw["p"] / 2, zw.err("p") / 2,
                      pred_w, "", note_w, asymptotic=asym_w, key="width_zeta", family=key))
    summary = {"L": Ls, "v": np.array(v), "dv": np.array(dv), "w": np.array(w), "dw": np.array(dw),
               "zv": zv, "zw": zw, "q": is_q, "label": lab, "curves_v": [], "curves_w": [],
               "growth": max(((g, p.L) for p in fam if (g := _window_growth(p)) is not None),
                             key=lambda x: x[0][0] * x[0][1], default=None)}
    short = key[2]
    summary["curves_v"].append(Curve(short, Ls_a, np.array(v), np.array(dv), group=short))
    summary["curves_w"].append(Curve(short, Ls_a, np.array(w), np.array(dw), group=short))
    if np.all(np.isfinite(pv)):
        summary["curves_v"].append(Curve(f"{short}: mode sum", Ls_a, np.array(pv), style="theory", group=short))
        summary["curves_w"].append(Curve(f"{short}: mode sum", Ls_a, np.array(pw), style="theory", group=short))
    return summary


def _verdict(r: SceneResult, key: tuple, s: dict, summary: dict) -> tuple[str, str] | None:
    """``(family, verdict)`` of one continuum hypothesis against the q-model of the same lattice,
    boundary and w0 (amplitude ratios at the largest common L, exponents), its ratio rows added;
    ``None`` for a q-model family or one with nothing to compare with."""
    if s["q"]:
        return None
    ref = next((t for k, t in summary.items() if t["q"] and (k[0], k[1], k[3]) == (key[0], key[1], key[3])), None)
    if ref is None:
        return None
    common = sorted(set(s["L"]) & set(ref["L"]))
    if not common:
        return None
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
                          note=f"1 if the hypothesis holds; {z:+.1f} sigma from it", flaggable=False, L=L, family=key,
                          key="dW2_ratio" if name == "Delta W^2" else "width2_ratio"))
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
    return s["label"], kind


def scene_continuum(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("continuum_vs_qmodel",
                    "Continuum noise hypotheses (eq. 7) against the q-model: stationary Delta W^2 and width")
    pts = points_with(ds, ("weight_variance",), r,
                       "no absorbing point with stationary Delta W^2 in this dataset")
    if pts is None:
        return r
    fams = point_families(pts)
    summary: dict[tuple, dict] = {}
    for key, fam in fams.items():
        got = _family_summary(r, key, fam)
        if got is not None:
            summary[key] = got
    curves_v = [c for s in summary.values() for c in s["curves_v"]]
    curves_w = [c for s in summary.values() for c in s["curves_w"]]
    # amplitudes against the q-model of the same lattice, boundary and w0
    verdict = [v for key, s in summary.items() if (v := _verdict(r, key, s, summary)) is not None]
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


SCENE = analysis_of("continuum_vs_qmodel", scene_continuum)
