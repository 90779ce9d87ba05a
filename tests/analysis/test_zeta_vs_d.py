"""Scene ``zeta_vs_d``: the finite-size analysis gives the paper's d = 1 exponents from exact
values, and its Monte Carlo local exponents agree with the exact ones at the same sizes."""

import numpy as np
import pytest

import pipeline
from pipeline.analysis.scenes import analyse

EXTRAPOLATED = {"zeta", "width_zeta", "W_s", "t_s"}  # the extrapolations' keys, what accuracy targets name


def _sweep(method, sizes, realisations=64, name="zvd"):
    return {"name": name, "seed": 3, "axes": {"lattice": ["chain"], "L": sizes, "boundary": ["absorbing"]},
            "realisations": realisations, "depths": {"max": 4, "unit": "L2", "points": 20},
            "window": {"start": "auto", "length": 1, "unit": "L2", "points": 8},
            "scenes": {"zeta_vs_d": {"method": method}}}


def _rows(ds):
    (res,) = analyse(ds, ["zeta_vs_d"])
    assert res.missing is None, res.missing
    return res


def test_exact_chain_extrapolates_to_the_papers_exponents():
    """Exact values at L = 8 ... 64 (no statistical error): the extrapolation in 1/L of the local
    exponents gives zeta = 3/2, the width exponent 2, and W_s, t_s exponents 2, each within 0.002
    and within twice its systematic plus 0.0005, where the largest local exponents are still
    0.006-0.05 off (W_s = (2 L_w^2 + L_w) / 3 exactly)."""
    res = _rows(pipeline.run_sweep(_sweep("exact", [8, 12, 16, 24, 32, 48, 64])))
    ext = {r.key: r for r in res.rows if r.key in EXTRAPOLATED}
    assert set(ext) == EXTRAPOLATED
    for key, law in (("zeta", 1.5), ("width_zeta", 2.0), ("W_s", 2.0), ("t_s", 2.0)):
        r = ext[key]
        assert r.error == 0 and r.asymptotic == law and r.prediction is None and not r.flagged
        assert abs(r.value - law) < min(0.002, 2 * r.systematic + 5e-4), (key, r.value, r.systematic)
    assert not [r for r in res.rows if r.key.endswith("_local")]  # exact: no Monte Carlo rows to judge
    assert res.panels and all(p["curves"] for p in res.panels)


def test_monte_carlo_local_exponents_agree_with_the_exact_ones_within_4_se():
    """Monte Carlo at L = 8, 12, 16, 24 (512 realisations, fixed seed): every local exponent is
    compared with the exact local exponent at the same two sizes and lies within 4 SE of it."""
    res = _rows(pipeline.run_sweep(_sweep("monte_carlo", [8, 12, 16, 24], 512)))
    local = [r for r in res.rows if r.key.endswith("_local")]
    assert len(local) == 4 * 3
    for r in local:
        assert r.prediction is not None and r.error > 0, r.quantity
        assert abs(r.deviation) < 4, (r.quantity, r.value, r.prediction, r.error)
    ext = [r for r in res.rows if r.key in EXTRAPOLATED]
    assert len(ext) == 4 and all(r.error > 0 and np.isfinite(r.value) for r in ext)


def test_a_channel_is_a_family_of_its_own_beside_the_box():
    """Walls on one axis only (the channel) have a stationary state too: the scene reads both
    boundaries of the box as two families, each with its local exponents and extrapolations."""
    spec = _sweep("exact", [6, 8, 10, 12])
    spec["axes"] = {"lattice": ["box"], "L": [6, 8, 10, 12], "boundary": ["absorbing", ["periodic", "absorbing"]]}
    res = _rows(pipeline.run_sweep(spec))
    ext = [r.quantity for r in res.rows if r.key == "zeta"]
    assert len(ext) == 2 and any("periodic+absorbing" in q for q in ext), ext


def test_a_size_without_a_quantity_leaves_only_that_size_out_of_its_exponents():
    """A family whose largest point has no width (a Monte Carlo point without per-realisation
    profiles, as d2.yaml's box at L = 128) keeps its width exponents from the other sizes, and the
    note names the size left out; the other quantities still use every size."""
    ds = pipeline.run_sweep(_sweep("exact", [8, 12, 16, 24, 32]))
    full = {r.key: r for r in _rows(ds).rows}
    lv = ds["exact_local_variance"].copy()
    lv.loc[{"L": 32}] = np.nan
    ds["exact_local_variance"] = lv
    ext = {r.key: r for r in _rows(ds).rows if r.key in EXTRAPOLATED}
    assert set(ext) == EXTRAPOLATED
    assert "L = 32 left out" in ext["width_zeta"].note
    assert "(L 16 -> 24)" in ext["width_zeta"].note
    assert "left out" not in ext["zeta"].note
    assert ext["zeta"].value == full["zeta"].value
    assert abs(ext["width_zeta"].value - 2.0) < 0.02


def test_the_hypercubic_silos_run_through_the_scene_with_their_own_law():
    """``box3`` and ``box4`` (issue 36, part 1): the exact moments of L = 4, 5, 6 (d = 3) and 3, 4, 5
    (d = 4) give each family its rows, labelled by d, with the law (4 - d)/2 as the asymptote of
    zeta (1/2 and 0) and 2 for the others; exact rows carry no error and are not flagged.  (At these
    sizes the extrapolations are far from settled: the verdict needs the product solver's sizes.)"""
    sweep = _sweep("exact", [4, 5, 6])
    sweep["axes"]["lattice"] = ["box3"]
    res3 = _rows(pipeline.run_sweep(sweep))
    sweep = _sweep("exact", [3, 4, 5], name="zvd4")
    sweep["axes"]["lattice"] = ["box4"]
    res4 = _rows(pipeline.run_sweep(sweep))
    for res, d in ((res3, 3), (res4, 4)):
        ext = {r.key: r for r in res.rows if r.key in EXTRAPOLATED}
        assert set(ext) == EXTRAPOLATED
        assert ext["zeta"].asymptotic == (4 - d) / 2
        assert all(ext[k].asymptotic == 2.0 for k in ("width_zeta", "W_s", "t_s"))
        assert all(r.error == 0 and not r.flagged and f"d = {d}" in r.quantity for r in ext.values())


def test_delta_w2_is_set_against_a_power_law_a_logarithm_and_a_constant_by_residuals():
    """At d = 4 (box4, exact, L = 3 ... 6) the scene records, per law, the RMS relative residual of
    Delta W^2(L_s); each equals an independent weighted least-squares fit (numpy.polyfit of the
    log law and the 1/L law with weights 1/y, a line in log-log for the power law), and the note
    names the smallest first (the better description by its residuals, not assumed)."""
    sweep = _sweep("exact", [3, 4, 5, 6], name="zvd4laws")
    sweep["axes"]["lattice"] = ["box4"]
    ds = pipeline.run_sweep(sweep)
    res = _rows(ds)
    laws = {r.key: r for r in res.rows if r.key in ("dW2_law_power", "dW2_law_log", "dW2_law_constant")}
    assert len(laws) == 3
    shapes = {r.key: r for r in res.rows if r.key in ("dW2_law_power_p", "dW2_law_log_b", "dW2_law_constant_a")}
    assert len(shapes) == 3
    assert all(r.error == 0 and not r.flagged and "d = 4" in r.quantity for r in laws.values())
    from pipeline.analysis.scenes.points import points

    pts = sorted(points(ds), key=lambda p: p.L)
    Ls = np.array([p.scale_length for p in pts])
    y = np.array([p.scalar("exact_stationary_weight_variance") for p in pts])
    for key, x in (("dW2_law_log", np.log(Ls)), ("dW2_law_constant", 1.0 / Ls)):
        c = np.polyfit(x, y, 1, w=1.0 / y)
        rms = np.sqrt(np.mean(((y - np.polyval(c, x)) / y) ** 2))
        assert laws[key].value == pytest.approx(rms, rel=1e-6), key
        assert shapes[key + ("_b" if key.endswith("log") else "_a")].value == pytest.approx(
            c[0] if key.endswith("log") else c[1], rel=1e-6)
    c = np.polyfit(np.log(Ls), np.log(y), 1)
    rms_log = np.sqrt(np.mean(((y - np.exp(np.polyval(c, np.log(Ls)))) / y) ** 2))
    assert laws["dW2_law_power"].value <= rms_log * (1 + 1e-6)  # least squares in y does at least as well
    best = min(laws.values(), key=lambda r: r.value)
    sentence = next(n for n in res.notes if "is best described by" in n)
    form = best.quantity.split("Delta W^2 = ")[1].split(":")[0]
    assert sentence.split("is best described by ")[1].startswith(form), (sentence, form)
