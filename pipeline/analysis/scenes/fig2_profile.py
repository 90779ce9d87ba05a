"""Scene ``fig2_profile``: Stationary weight profile w/L_s^2 against x/L_s (eq. b6 / b7).

The whole scene in one module: its declaration (what it reads, its boundaries, what the exact
method gives it, its target quantities) and its analysis."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ...model.lattice import hypercube_profile
from ..fits import Fit, fit_profile, fit_profile_bootstrap
from .result import BOOTSTRAP, Curve, Row, SceneResult, resamples, analysis_of
from .points import PointData, bootstrap_indices, family_label, point_families, points_with
from .quantities import profile_asymptote, scale_words

if TYPE_CHECKING:
    import xarray as xr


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


def _profile_rows(r: SceneResult, f: Fit, exact, where: str, asym, paper, L: int | None = None,
                  family: tuple | None = None) -> None:
    lower_bound = f.extra.get("error_method") == "independent sites"
    # an exact fit's a (or b for the disk) is zero to rounding: 1e-16, shown as 0
    scale = max(abs(f["a"]), abs(f["b"]), abs(f["c"]))

    def clean(x):
        return 0.0 if x is not None and math.isfinite(x) and abs(x) < 1e-12 * scale else x

    for q in ("b", "c", "a"):
        if exact is True:
            value, err, pred = clean(f[q]), 0.0, None
        elif exact == "mixed":  # some sizes exact, some Monte Carlo: no single error
            value, err, pred = f[q], math.nan, None
        else:
            value, err = f[q], f.err(q)
            pred = clean(f.extra["exact"][q]) if "exact" in f.extra else None
        note = "" if pred is not None or exact else "no exact profile at this size (not flagged)"
        r.rows.append(Row(f"{q} ({where})", value, err, pred, paper.get(q, ""), note,
                          asymptotic=None if asym is None else asym[q], flaggable=not lower_bound, key=q, L=L, family=family))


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
        idx = bootstrap_indices(R, B=resamples(B))
    xs, ys, ss, bs, es = [], [], [], [], []
    for par in range(prof.shape[0]):
        ok = np.isfinite(prof[par]) & np.isfinite(pos[par, :, 0])
        if not ok.any():
            continue
        if p.lattice == "disk":
            x = np.hypot(pos[par, ok, 0], pos[par, ok, 1]) / Ls
        elif int(p.ds.dimension) >= 2:
            # box, box3, box4: the row along x nearest the centre line (every other axis at L_w / 2)
            for a in range(1, int(p.ds.dimension)):
                y = pos[par, :, a]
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


def _profile_map(p: PointData, title: str) -> dict:
    """A map panel of the stationary profile of a d = 2 point (its largest size): ``<w> / (w0 L_s^2)``
    at every bead's ``(x, y) / L_s``, both layer parities (Monte Carlo, or exact where served so)."""
    exact = p.method("fig2_profile") == "exact" or not p.has("profile")
    prof = (p.ds.exact_profile if exact else p.ds.profile).values
    pos = p.ds.position.values
    ok = np.isfinite(prof) & np.isfinite(pos[..., 0]) & np.isfinite(pos[..., 1])
    Ls = p.scale_length
    return {"title": f"{title}: L = {p.L}" + (" (exact)" if exact else ""), "xlabel": "x / L_s", "ylabel": "y / L_s",
            "xscale": "linear", "yscale": "linear", "curves": [],
            "map": {"x": pos[..., 0][ok] / Ls, "y": pos[..., 1][ok] / Ls, "c": prof[ok] / (Ls * Ls * p.w0),
                    "label": "<w> / (w0 L_s^2)"}}


def _law_words(p: PointData, asym) -> str:
    """The stationary profile's law for the lattice and walls of ``p``, in words (what its
    rows' L -> infinity column quotes)."""
    g = float(p.ds.continuum_gamma)
    if p.lattice == "chain":
        return ("Law (eq. b6): exactly 4 x (L_w - x) w0 for the chain (Gamma = 1/8), so b = c = 4 and a = 0 in "
                "these variables.")
    if p.lattice == "chain3":
        return (f"Law (eq. b6 with Gamma = {g:.4g}): w0 x (L_w - x) / (2 Gamma), so b = c = {1 / (2 * g):.4g}, "
                f"a = 0 in these variables.")
    if p.lattice == "disk":
        return (f"Law (eq. b7, radius R_eff): w0 (R_eff^2 - r^2) / (4 Gamma), so a = c = {1 / (4 * g):.4g}, b = 0 "
                f"in r / R_eff.")
    if p.lattice in ("box3", "box4") and asym is not None and "curve" in asym:
        d = int(p.ds.dimension)
        centre = float(hypercube_profile(np.full((1, d), 0.5), g)[0])
        return (f"Law: the continuum solution of eq. 7 in the {d}-cube, a product sine series (centre w / L_w^2 = "
                f"{centre * g:.4f} / Gamma = {centre:.3f}); its centre row (every other axis at L_w / 2) is no "
                f"parabola, and the L -> infinity a, b, c are the parabola fitted to that row.")
    if p.lattice in ("box3", "box4"):
        return ("Walls on some axes only: no L -> infinity law is quoted for its centre row; the prediction at each "
                "size is the same fit to the exact profile.")
    if p.lattice == "box" and asym is not None and "curve" in asym:
        return ("Law: the continuum solution of eq. 7 in the square, a double sine series (centre w / L_w^2 = "
                f"0.0737 / Gamma = {0.0737 / g:.3f}); its centre row is no parabola, and the L -> infinity a, b, c "
                "are the parabola fitted to that row.")
    if p.lattice == "box":
        return ("The channel (walls on one axis): no L -> infinity law is quoted for its centre row; the prediction "
                "at each size is the same fit to the exact profile.")
    if p.lattice == "hcp":
        return ("No closed form: the rhombic silo's profile is known only exactly at each size (the prediction); "
                "no L -> infinity law is quoted.")
    return ""


def scene_fig2(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig2_profile", "Stationary weight profile w/L_s^2 against x/L_s (eq. b6 / b7)")
    pts = points_with(ds, ("profile", "exact_profile"), r,
                       "no absorbing point with a stationary profile (Monte Carlo or exact) in this dataset")
    if pts is None:
        return r
    for key, fam in point_families(pts).items():
        curves, parts = [], []
        lat = key[0]
        paper = {"b": "3.91 ± 0.1", "c": "3.92 ± 0.1", "a": "0.02 ± 0.01"} if lat == "chain" else {}
        asym = profile_asymptote(fam[0])
        for p in fam:
            exact = p.method("fig2_profile") == "exact" or not p.has("profile")
            x, y, s, boot, yex = _scaled_profile(p, exact=exact)
            curves.append(Curve(f"L = {p.L}" + (" (exact)" if exact else ""), x, y, None if exact else s, L=p.L))
            parts.append((x, y, s, boot, yex, exact))
            f = _profile_fit(x, y, s, boot, None if exact else yex)
            _profile_rows(r, f, exact, f"L = {p.L}", asym, paper, L=p.L, family=key)
        X, Y, S = (np.concatenate([q[i] for q in parts]) for i in range(3))
        all_exact = all(q[5] for q in parts)
        boots = [q[3] for q in parts]
        boot = np.concatenate(boots, axis=1) if all(b is not None for b in boots) else None
        yexs = [q[4] for q in parts]
        yex = np.concatenate(yexs) if all(v is not None for v in yexs) else None
        f = _profile_fit(X, Y, S, boot, None if all_exact else yex)
        _profile_rows(r, f, all_exact or (any(q[5] for q in parts) and "mixed"), "all L, collapse", asym, paper,
                      family=key)
        xx = np.linspace(0, 1, 200)
        curves.append(Curve(f"fit a + b x - c x^2: a = {f['a']:.3f}, b = {f['b']:.3f}, c = {f['c']:.3f}",
                            xx, f["a"] + f["b"] * xx - f["c"] * xx**2, style="fit"))
        if asym is not None and "curve" in asym:
            curves.append(Curve("continuum (eq. 7 in the square): double sine series, centre line",
                                xx, asym["curve"](xx), style="theory"))
        elif asym is not None:
            lab = ("continuum (eq. b6): " if lat != "disk" else "continuum (eq. b7): ") + \
                f"{asym['a']:g} + {asym['b']:g} x - {asym['c']:g} x^2"
            curves.append(Curve(lab, xx, asym["a"] + asym["b"] * xx - asym["c"] * xx**2, style="theory"))
        how = (f"bootstrap over realisations ({BOOTSTRAP} resamples, each size resampled on its own)"
               if f.extra["error_method"] == "bootstrap" else
               "per-site errors treated as independent: a lower bound (neighbouring sites are correlated), "
               "so these rows are not flagged")
        if all_exact:  # exact profiles: no statistical error, no chi^2 that means anything
            note = (f"{family_label(key)}: least squares with equal weights in w / L_s^2 against x / L_s "
                    f"({scale_words(lat)}), fitted to the exact stationary mean profile. {_law_words(fam[0], asym)}")
        else:
            note = (f"{family_label(key)}: weighted least squares (1/se^2 per site) in w / L_s^2 against "
                    f"x / L_s ({scale_words(lat)}); parameter errors: {how}. Prediction: the same fit, same "
                    f"sites and weights, to the exact stationary mean profile. chi^2/dof of the collapse "
                    f"fit with independent errors: {f.extra['chi2_per_dof']:.2f}. {_law_words(fam[0], asym)}")
        started = [str(p.L) for p, part in zip(fam, parts) if not part[5] and p.initial == "stationary_mean"]
        if started:
            note += (f" Monte Carlo from the exact stationary mean profile at L = {', '.join(started)} "
                     f"(the window reached in about half the depth).")
        r.notes.append(note)
        xl = "r / R_eff" if lat == "disk" else "x / L_w  (L_w = wall separation)"
        r.panels.append({"title": family_label(key), "xlabel": xl, "ylabel": "<w> / L_s^2 [w0]",
                         "xscale": "linear", "yscale": "linear", "curves": curves})
        if int(fam[-1].ds.dimension) == 2:
            r.panels.append(_profile_map(fam[-1], family_label(key)))
    r.reading = ("The stationary profiles of all sizes collapse in w/L_s^2 against x/L_s. Since E[q] = 1/N the "
                 "mean profile is the fixed model's whatever the q-distribution; each family's law is in its note "
                 "below, and at each size the prediction is the same fit to the exact (discrete) profile.")
    return r


SCENE = analysis_of("fig2_profile", scene_fig2)
