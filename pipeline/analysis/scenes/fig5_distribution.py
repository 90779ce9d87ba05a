"""Scene ``fig5_distribution``: Distribution P(v) of the normalised weight.

The whole scene in one module: its declaration (what it reads, its boundaries, what the exact
method gives it, its target quantities) and its analysis."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np

from ...model.qdist import QDist
from ..fits import fit_tail, tail_with_bootstrap
from .result import BOOTSTRAP, Curve, Row, SEED, SceneResult, analysis_of
from .points import PointData, family_label, point_families, points_with

if TYPE_CHECKING:
    import xarray as xr


def _beta_law_pdf(edges: np.ndarray, n: int, var_v: float) -> np.ndarray:
    """Bin probabilities of one bead's ``v`` under ``v / n ~ Beta(a, b)`` with ``E v = 1`` and
    ``Var v = var_v`` (``a + b = (n - 1) / var_v - 1``).  With the stationary variance
    ``(n - 1) / (N alpha n + 1)`` this is the marginal of the finite layer's Dirichlet(N alpha, ...)
    law (``sum v = n`` is conserved); with the exact variance at the window's depths it carries
    the finite-depth correction to second order."""
    from scipy import special  # here: registering the scene (a sweep file's validation) loads no SciPy

    s = (n - 1) / var_v - 1.0
    return np.diff(special.betainc(s / n, s - s / n, np.clip(edges / n, 0.0, 1.0)))


def _gamma_cdf(k: float, v: np.ndarray) -> np.ndarray:
    """CDF of Gamma(k) with mean 1 (shape ``k``, scale ``1 / k``) at ``v``."""
    from scipy import special

    return special.gammainc(k, k * np.maximum(v, 0.0))


def _gamma_pdf(k: float, v: np.ndarray) -> np.ndarray:
    """Density of Gamma(k) with mean 1: ``k^k v^(k-1) e^(-k v) / (k-1)!`` (the mean-field law)."""
    from scipy import special

    return k * np.exp(special.xlogy(k - 1.0, k * v) - k * v - special.gammaln(k))


def _singular_exponent(d: int) -> float | None:
    return 4.0 / 3.0 if d == 1 else None


def _beads(p: PointData) -> int:
    """Beads per layer of a periodic point (every layer alike)."""
    pos = p.ds.position.values[0, :, 0]
    return int(np.isfinite(pos).sum())


def _gamma_shape_of(p: PointData) -> float | None:
    """``N alpha``: the Gamma shape of the n -> infinity law of ``v`` (uniform: alpha = 1)."""
    if "q_dist_name" not in p.ds.coords or not str(p.ds.q_dist_name.values):
        return None  # a continuum entry (or a dataset of an earlier version)
    param = float(p.ds.q_dist_parameter)
    q = QDist(str(p.ds.q_dist_name.values), None if math.isnan(param) else param)
    return q.stationary_gamma_shape(int(p.ds.neighbours))


def _mean_field_words(k: float) -> str:
    """The Gamma(k) law written out for integer shapes: the mean-field law of Coppersmith et al.,
    ``N^N v^(N-1) e^(-N v) / (N-1)!`` (uniform q: k = N), for integer shapes up to 20."""
    if not (1 <= k <= 20) or k != int(k):  # written out for the small shapes only: Dirichlet(alpha) may
        return ""                          # give k = N alpha = 1e3 or 1e300, where k^k/(k-1)! overflows
    k = int(k)
    if k == 1:
        return " = exp(-v)"
    power = "v" if k == 2 else f"v^{k - 1}"
    return f" = {k ** k / math.factorial(k - 1):.4g} {power} exp(-{k}v)" + ("" if k == 2 else f" (= {k}^{k} {power} e^(-{k}v)/{k - 1}!)")


def _tail_of_point(r: SceneResult, key: tuple, p: PointData, v: np.ndarray, edges: np.ndarray
                   ) -> tuple[list[Curve], set[str]]:
    """One point's P(v) curve and tail fit (its row added to ``r``), and which laws its note quotes
    (``beta``: the finite layer's Beta law, ``power``: a singular q's power law)."""
    lat, b, q, w0 = key
    pdf, se = p.ds.pdf.values, p.ds.pdf_se.values
    ok = pdf > 0
    curves = [Curve(f"L = {p.L}", v[ok], pdf[ok], se[ok], L=p.L)]
    used: set[str] = set()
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
            f = fit_tail(v, counts, v_lo, v_max=v_hi, law=law)
            flaggable = False
    except ValueError as e:
        r.notes.append(f"{family_label(key)}, L = {p.L}: no tail fit ({e})")
        return curves, used
    total = counts.sum() + float(p.ds.histogram_outside.values.sum())
    pred = asym = None
    note = f"v in [{f.extra['v_min']:.2f}, {f.extra['v_max']:.2f}]; {f.extra['error_method']}"
    if singular:
        asym = _singular_exponent(int(p.ds.dimension))
        used.add("power")
        note += ("; singular q: a river network, P(w) ~ w^-tau (Coppersmith et al. 1996; tau = 4/3 in "
                 "1+1 dimensions); no exact finite-size value (not flagged)")
    elif b == "periodic":
        k = _gamma_shape_of(p)
        var_v = p.scalar("exact_periodic_v_variance")
        n = _beads(p)
        if var_v is not None and k is not None:
            # not the row's prediction: the law of w/(t+1) at finite depth with grain weight is not
            # known exactly, and this two-moment match misses it by more than a large run's error
            exp_counts = total * _beta_law_pdf(edges, n, var_v)
            matched = fit_tail(v, exp_counts, v_lo, v_max=v_hi, law=law)["lambda"]
            used.add("beta")
            note += (f"; the finite layer's Beta law (n = {n}) with the exact Var v = {var_v:.5f} at the "
                     f"window's depths, fitted the same way, gives {matched:.4f}: an approximation, not an "
                     f"exact value (not flagged)")
        if k is not None:
            gamma_counts = total * np.diff(_gamma_cdf(k, edges))
            asym = fit_tail(v, gamma_counts, v_lo, v_max=v_hi, law=law)["lambda"]
            note += f"; L -> infinity: Gamma({k:g}) fitted the same way"
    else:
        note += "; absorbing walls: no known law for P(v) (not flagged)"
    if p.initial == "stationary_mean":
        note += "; Monte Carlo from the exact stationary mean profile (window from its second moments' relaxation)"
    r.rows.append(Row(f"tail {'exponent tau' if singular else 'rate lambda'} ({b}, L = {p.L})",
                      f[name], f.err(name), pred, note=note, asymptotic=asym, flaggable=flaggable,
                      key="tail_rate", L=p.L, family=key))
    vv = np.linspace(f.extra["v_min"], f.extra["v_max"], 50)
    yy = np.exp(f["c"] - f[name] * (np.log(vv) if singular else vv)) / (total * (edges[1] - edges[0]))
    curves.append(Curve(f"{law} fit, L = {p.L}: {name} = {f[name]:.2f}", vv, yy, L=p.L, style="fit"))
    return curves, used


def scene_fig5(ds: xr.Dataset) -> SceneResult:
    r = SceneResult("fig5_distribution", "Distribution P(v) of the normalised weight")
    pts = points_with(ds, ("pdf",), r, "no histogram in this dataset", None)
    if pts is None:
        return r
    v = ds.v.values
    edges = ds.v_edge.values
    used_beta = used_power = False
    for key, fam in point_families(pts).items():
        curves = []
        lat, b, q, w0 = key
        for p in fam:
            got, used = _tail_of_point(r, key, p, v, edges)
            curves += got
            used_beta |= "beta" in used
            used_power |= "power" in used
        if b == "periodic" and q != "singular" and fam:
            k = _gamma_shape_of(fam[0])
            if k is not None:
                vv = np.linspace(1e-3, v[-1], 300)
                curves.append(Curve(f"L -> infinity: Gamma({k:g}) law" + _mean_field_words(k),
                                    vv, _gamma_pdf(k, vv), style="theory"))
        xl = "v = w / (w0 (t + 1))" if b == "periodic" else "v = w / (w0 L^2)"
        r.panels.append({"title": family_label(key), "xlabel": xl, "ylabel": "P(v)", "xscale": "linear",
                         "yscale": "log", "curves": curves})
    r.notes.append("Tail fit: Poisson maximum likelihood over the bins (not least squares on log counts), exponential "
                   "over v from twice the mean of v to the last bin with >= 25 counts (singular q: a power law from "
                   "the second bin); errors: bootstrap over realisations, whose beads and window layers are "
                   "correlated (the Poisson error, which treats them as independent, is far too small).")
    if used_beta:
        r.notes.append("Periodic walls conserve sum_i v_i = n, so one bead's v is not Gamma-distributed at finite n: "
                       "the stationary law of the weightless layer is Dirichlet(N alpha, ...), whose marginal is "
                       "v / n ~ Beta(N alpha, N alpha (n - 1)) (uniform q: alpha = 1); Gamma(N alpha) is the n -> "
                       "infinity limit. With grain weight, v = w/(t+1) reaches that law only as t/L^2 grows (its "
                       "variance as 1/t). The rows quote the Beta shape with the exact Var v at the window's depths "
                       "(pipeline.model.exact.periodic_local_variance) for comparison, but it matches two moments "
                       "only: at L = 4 and t ~ 7 L^2 the tail near v = 3 lies ~2 % below it, which 2^16 realisations "
                       "resolve (3.3 standard errors in the tail rate). No exact finite-depth law is known, so these "
                       "rows are not flagged.")
    laws = sorted({f"{k[0]} (N = {int(fam[0].ds.neighbours)}), q: {k[2]}: Gamma({g:g})" + _mean_field_words(g)
                   for k, fam in point_families(pts).items() if k[2] != "singular"
                   and (g := _gamma_shape_of(fam[0])) is not None})
    periodic = any(k[1] == "periodic" for k in point_families(pts))
    r.reading = ("P(v) of different sizes collapse in v = w/L^2 and decay exponentially at large v."
                 + (" The mean-field law of the q-model (Coppersmith et al. 1996) is Gamma(N alpha), N the beads "
                    "below each bead and alpha the Dirichlet parameter of q (uniform: alpha = 1): " + "; ".join(laws)
                    + "." if laws else "")
                 + (" With periodic walls P(v) of v = w/(t+1) approaches the finite layer's Beta law "
                    "v/n ~ Beta(N alpha, N alpha (n - 1)) (the Dirichlet marginal) as t/L^2 grows, and that law "
                    "tends to Gamma(N alpha) as L grows." if periodic else "")
                 + (" With absorbing walls no law of P(v) is known: the mean-field law is a reading, not a "
                    "prediction." if any(k[1] != "periodic" for k in point_families(pts)) else "")
                 + (" Singular fractions build a river network: P(v) is a power law, not an exponential."
                    if used_power else ""))
    return r


SCENE = analysis_of("fig5_distribution", scene_fig5)
