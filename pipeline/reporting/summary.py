"""The summary at the top of a report: the families, sizes and methods per scene, records and
flags, and the headline exponents per family against their laws, all read from the results table
(:func:`pipeline.analysis.table.results_table`)."""

from __future__ import annotations

import html
import math
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    import xarray as xr

HEADLINE = (("zeta", "ζ (ΔW² ~ L_s^(2ζ))"), ("width_zeta", "ζ_width (width² ~ L_s^(2ζ_width))"),
            ("W_s", "exponent of W_s ~ L_s^a"), ("t_s", "exponent of t_s ~ L_s^b"))
"""The quantities of the headline verdicts, by their record key."""
SHORT = {"zeta": "ζ", "width_zeta": "ζ_width", "W_s": "W_s exponent", "t_s": "t_s exponent"}
SOURCES = ("zeta_vs_d", "table_scaling", "continuum_vs_qmodel", "fig4_fluctuations")
"""Where a headline exponent is read, first found first: the extrapolation L -> infinity, else
the power-law fit over the sweep's sizes, else the collapse."""


def _fmt(x: float, err: float | None = None) -> str:
    if not math.isfinite(x):
        return "-"
    x = 0.0 if abs(x) < 1e-12 else x
    if err is not None and math.isfinite(err) and err > 0:
        digits = max(0, 1 - int(math.floor(math.log10(err))))
        return f"{x:.{digits}f} ± {err:.{digits}f}"
    return f"{x:.5g}" + (" (exact)" if err == 0 else "")


def families(table: xr.Dataset) -> list[tuple]:
    """The distinct families ``(lattice, d, boundary, q_dist, w0)`` of the records, in order."""
    seen = []
    for lat, d, b, q, w in zip(table.lattice.values, table.d.values, table.boundary.values, table.q_dist.values,
                               table.w0.values):
        k = (str(lat), int(d), str(b), str(q), float(w))
        if k[0] and k not in seen:
            seen.append(k)
    return seen


def _of_family(table: xr.Dataset, family: tuple) -> np.ndarray:
    """Which records belong to ``family`` ``(lattice, d, boundary, q_dist, w0)``."""
    lat, _, b, q, w = family
    return ((table.lattice.values == lat) & (table.boundary.values == b) & (table.q_dist.values == q)
            & (table.w0.values == w))


def headline(table: xr.Dataset, family: tuple, key: str) -> dict | None:
    """The record that states ``key`` for ``family`` over all sizes (first of :data:`SOURCES`)."""
    mine = _of_family(table, family)
    for scene in SOURCES:
        sel = (table.scene.values == scene) & (table.quantity.values == key) & mine & (table.L.values == 0)
        idx = np.flatnonzero(sel)
        if idx.size:
            i = int(idx[0])
            return {v: table[v].values[i].item() if hasattr(table[v].values[i], "item") else table[v].values[i]
                    for v in ("value", "error", "exact", "asymptotic", "systematic", "method", "label")} | {"scene": scene}
    return None


SETTLED = 0.02
"""An extrapolated exponent within two uncertainties of its law is said to *agree* with it when that
uncertainty is at most this (exponent units); with a larger one it is *consistent, not settled*."""


def law_verdict(value: float, error: float, systematic: float, law: float) -> str:
    """What an exponent extrapolated to L -> infinity says about its law: the uncertainty ``u`` is
    the statistical error and the systematic in quadrature; within ``2 u`` of the law it agrees
    (``u <= SETTLED``) or is consistent but not settled; beyond, it differs, by so many ``u``."""
    stat = error if math.isfinite(error) else 0.0
    syst = systematic if math.isfinite(systematic) else 0.0
    u = math.hypot(stat, syst)
    gap = value - law
    if u == 0:
        return f"{value:.4g} against {law:g}: no uncertainty estimated (too few sizes to extrapolate twice)"
    if abs(gap) <= 2 * u:
        how = "agrees with" if u <= SETTLED else "is consistent with, but does not settle,"
        return f"{_fmt(value)} (uncertainty {u:.2g}) {how} {law:g}"
    return (f"{_fmt(value)} (uncertainty {u:.2g}) differs from {law:g} by {gap:+.3g} ({abs(gap) / u:.1f} u): "
            "these sizes do not reach the law (corrections beyond the extrapolation's, or the law fails)")


def growth_law_verdict(table: xr.Dataset, family: tuple) -> str | None:
    """Which of the growth laws of ``zeta_vs_d`` (records ``dW2_law_*``) describes Delta W^2(L_s)
    of ``family`` best, by the residuals recorded."""
    from ..analysis.fits import GROWTH_LAWS
    from ..analysis.scenes.zeta_vs_d import LAW_KEYS, LAW_SHAPES

    mine = _of_family(table, family)

    def value(quantity):
        idx = np.flatnonzero((table.quantity.values == quantity) & mine)
        return float(table.value.values[idx[0]]) if idx.size else None

    got = [(res, form) for law, form in GROWTH_LAWS.items() if (res := value(LAW_KEYS[law])) is not None]
    if len(got) < 2:
        return None
    got.sort()
    said = (f"ΔW²(L_s) best described by {got[0][1]} (RMS residual {got[0][0]:.2g}), then "
            + ", then ".join(f"{form} ({res:.2g})" for res, form in got[1:]))
    slope = value(f"{LAW_KEYS['log']}_{LAW_SHAPES['log']}")
    if slope is not None and slope < 0:
        said += "; ΔW² decreases with L_s over these sizes (the logarithm's slope b < 0: no logarithmic growth)"
    return said


def verdicts_html(table: xr.Dataset, fams: list[tuple]) -> str:
    """Per dimension d and family: what the extrapolated exponents say about their laws ((4 - d)/2,
    2, 2, 2: :func:`law_verdict`) and, where recorded, which growth law describes Delta W^2."""
    items = []
    for fam in sorted(fams, key=lambda f: f[1]):
        said = []
        for key, lab in HEADLINE:
            h = headline(table, fam, key)
            if h is None or h["scene"] != "zeta_vs_d" or not math.isfinite(h["asymptotic"]):
                continue
            said.append(f"{SHORT[key]}: " + law_verdict(h["value"], h["error"], h["systematic"], h["asymptotic"]))
        if (g := growth_law_verdict(table, fam)) is not None:
            said.append(g)
        if said:
            items.append(f"<li><b>d = {fam[1]}</b> ({html.escape(f'{fam[0]}, {fam[2]}, q: {fam[3]}')}): "
                         + html.escape("; ".join(said)) + ".</li>")
    if not items:
        return ""
    return ("<p>What the data decide, per d (the extrapolations L → ∞ of zeta_vs_d against their laws; "
            f"uncertainty u: statistical and systematic in quadrature; agreement within 2u, settled where "
            f"u ≤ {SETTLED:g}):</p><ul>" + "".join(items) + "</ul>")


def summary_html(table: xr.Dataset, ds: xr.Dataset) -> str:
    """``<section id=summary>``: what the sweep holds and what it says, from the records alone."""
    n, flagged = int(table.sizes.get("record", 0)), int(np.sum(table.flagged.values)) if "flagged" in table else 0
    fams = families(table)
    parts = ["<section id=summary><h2>Summary</h2>",
             f"<p>{n} results in {len(set(map(str, table.scene.values)))} scene(s) for {len(fams)} "
             f"famil{'y' if len(fams) == 1 else 'ies'}; <b>{flagged} flagged</b> (a flag: more than 3σ from "
             f"the exact value at the record's own size and protocol).</p>"]
    if fams:
        parts.append("<table><tr><th>family</th><th>d</th><th>sizes L</th><th>method per scene</th></tr>")
        for fam in fams:
            lat, d, b, q, w = fam
            mine = _of_family(table, fam)
            sizes = sorted({int(x) for x in table.L.values[mine] if int(x) != 0})
            methods = {}
            for s, m in zip(table.scene.values[mine], table.method.values[mine]):
                methods.setdefault(str(s), set()).add(str(m) or "?")
            how = "; ".join(f"{s}: {'/'.join(sorted(m))}" for s, m in methods.items())
            parts.append(f"<tr><td class=q>{html.escape(f'{lat}, {b}, q: {q}, w0 = {w:g}')}</td><td>{d}</td>"
                         f"<td>{html.escape(', '.join(map(str, sizes)) or '-')}</td><td class=q>{html.escape(how)}</td></tr>")
        parts.append("</table>")
        rows = []
        for fam in fams:
            cells = []
            for key, _ in HEADLINE:
                h = headline(table, fam, key)
                if h is None:
                    cells.append("<td>-</td>")
                    continue
                law, err, exact = h["asymptotic"], h["error"], h["exact"]
                words = []
                if math.isfinite(exact):
                    words.append(f"exact at these sizes {exact:.5g}")
                if math.isfinite(law):
                    words.append(f"law {law:g}")
                words.append(h["scene"])
                cells.append(f"<td title='{html.escape(str(h['label']))}'>{html.escape(_fmt(h['value'], err))}"
                             f"<br><small>{html.escape('; '.join(words))}</small></td>")
            rows.append(f"<tr><td class=q>{html.escape(f'{fam[0]}, {fam[2]}, q: {fam[3]}, w0 = {fam[4]:g}')}</td>"
                        + "".join(cells) + "</tr>")
        parts.append("<p>Headline exponents per family: the measurement, the exact value of the same estimator "
                     "at the sweep's sizes (what a flag compares with), and the L → ∞ law ((4 − d)/2, 2, 2, 2; a gap "
                     "to it at finite L is a reading, never a flag):</p><table><tr><th>family</th>"
                     + "".join(f"<th>{html.escape(lab)}</th>" for _, lab in HEADLINE) + "</tr>" + "".join(rows)
                     + "</table>")
        parts.append(verdicts_html(table, fams))
    parts.append("</section>")
    return "\n".join(parts)
