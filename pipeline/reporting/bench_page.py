"""``reports/bench/index.html``: the benchmark's tables and the error-against-cost figure."""

from __future__ import annotations

import html
import json
import math
from pathlib import Path

import numpy as np

from ..analysis.scenes import Curve
from ..store import atomic_path
from .build import CSS
from .figures import draw_panels


def _table(head: list[str], rows: list[list]) -> str:
    h = "".join(f"<th>{html.escape(str(x))}</th>" for x in head)
    body = "".join("<tr>" + "".join(f"<td>{html.escape(str(x))}</td>" for x in r) + "</tr>" for r in rows)
    return f"<table><tr>{h}</tr>{body}</table>"


def _g(x) -> str:
    return "-" if x is None or (isinstance(x, float) and not math.isfinite(x)) else f"{x:.3g}"


def accuracy_panels(acc: dict) -> list[dict]:
    panels = []
    for q, d in acc["quantities"].items():
        curves = []
        first = None
        for s in d["strategies"]:
            pts = np.array([p for p in s["points"] if p[1] > 0], dtype=float)
            if pts.size == 0:
                continue
            curves.append(Curve(s["strategy"], pts[:, 0], pts[:, 1], group=s["strategy"]))
            if first is None:
                first = pts
        if first is not None:
            c = np.geomspace(first[:, 0].min(), first[:, 0].max(), 20)
            curves.append(Curve("cost^(-1/2)", c, first[0, 1] * (c / first[0, 0]) ** -0.5, style="theory"))
        panels.append({"title": f"{q} ({'reference' if q == 'tail_rate' else 'exact'} {d['exact']:.5g})", "xlabel": "CPU-seconds", "ylabel": "RMS error",
                       "xscale": "log", "yscale": "log", "curves": curves})
    return panels


def _engine_html(result: dict, out: Path) -> list[str]:
    parts: list[str] = []
    rows = [[r["lattice"], r["d"], r["N"], r["boundary"], r["L"], r["dtype"], r["workers"],
             _g(r["site_updates_per_s"]), _g(r["site_updates_per_s_per_core"]), f"{r['ns_per_update']:.2f}",
             _g(r["numpy_site_updates_per_s"]), f"{r['ratio_to_numpy_per_core']:.1f}",
             _g(r.get("shares_per_s_per_core", float("nan")))] for r in result["engine"]]
    parts.append("<h2>Engine throughput</h2><p class='note'>site-updates per second (L^d x realisations x "
                 "layers over wall time), medians; the ratio to the NumPy implementation measured in the same run "
                 "is the headline; shares per second (N per site-update) compare lattices of different N.</p>")
    parts.append(_table(["lattice", "d", "N", "boundary", "L", "dtype", "workers", "site-updates/s",
                         "per core", "ns/update/core", "NumPy per core", "ratio", "shares/s per core"], rows))
    return parts


def _scaling_html(result: dict, out: Path) -> list[str]:
    parts: list[str] = []
    sc = result["scaling"]
    parts.append("<h2>Run time against work</h2>")
    parts.append(_table(["vary", "L", "depth", "realisations", "seconds", "site-updates"],
                        [[r["vary"], r["L"], r["depth"], r["realisations"], f"{r['seconds']:.3f}",
                          _g(float(r["site_updates"]))] for r in sc["rows"]]))
    parts.append(f"<p>log-log slope of run time against site-updates: {sc['slope_vs_L']:.3f} varying L, "
                 f"{sc['slope_vs_depth']:.3f} varying depth (1 = linear).</p>")
    return parts


def _section(title: str, note: str, head: list[str], rows: list[list]) -> list[str]:
    """A section of one table: its heading, a note on how it was measured, the table."""
    return [f"<h2>{title}</h2><p class='note'>{note}</p>", _table(head, rows)]


def _q_dists_html(result: dict, out: Path) -> list[str]:
    return _section("q-distributions", "kernel site-updates per second, one worker, float64, absorbing walls; best "
                    "of the repeats, alternating; the ratio to uniform q of the same run is the headline.",
                    ["lattice", "L", "q_dist", "site-updates/s", "ratio to uniform"],
                    [[r["lattice"], r["L"], r["q_dist"], _g(r["site_updates_per_s"]), f"{r['ratio_to_uniform']:.3f}"]
                     for r in result["q_dists"]])


def _estimate_html(result: dict, out: Path) -> list[str]:
    return _section("Cost estimates", "the planner's CPU-seconds (pipeline.rates, calibrated by <code>bench "
                    "rates</code>) against the tasks' measured CPU-seconds, warm Numba cache, one process.",
                    ["sweep", "method", "lattice", "q_dist", "precision", "estimated s", "measured s", "ratio"],
                    [[r["sweep"], r.get("method", "monte_carlo"), r["lattice"], r["q_dist"], r["precision"],
                      f"{r['estimated_cpu_seconds']:.2f}", f"{r['measured_cpu_seconds']:.2f}", f"{r['ratio']:.2f}"]
                     for r in result["estimate"]])


def _exact_html(result: dict, out: Path) -> list[str]:
    parts: list[str] = []
    ex = result["exact"]
    parts.append("<h2>Exact method</h2><p class='note'>covariance march of the chain with walls, ms per "
                 "layer (the chain and chain3 with walls): the contiguous-shift march against the general sparse step (least CPU time of three "
                 "alternating repeats, one process); the planner's estimate beside.</p>")
    parts.append(_table(["lattice", "L", "layers", "general ms/layer", "shifts ms/layer", "speed-up",
                         "max rel. diff.", "planner ms/layer"],
                        [[r.get("lattice", "chain"), r["L"], r["layers"], f"{r['general_ms_per_layer']:.4f}", f"{r['shift_ms_per_layer']:.4f}",
                          f"{r['speedup']:.2f}", _g(r["max_relative_difference"]),
                          f"{r['planner_ms_per_layer']:.4f}"] for r in ex["march"]]))
    parts.append("<p class='note'>stationary solves (uniform q), wall seconds beside the estimate used to "
                 "refuse a solve beyond the machine; the box in its product eigenbasis, the disk in its "
                 "D4-adapted basis, and where it is cheap the general solve of the same lattice in the same "
                 "run.</p>")

    def general(r, key, fmt):
        return fmt(r[key]) if key in r else ""

    parts.append(_table(["lattice", "L", "beads", "seconds", "estimated s", "estimated GiB", "general s",
                         "speed-up", "max rel. diff."],
                        [[r["lattice"], r["L"], r["beads"], f"{r['seconds']:.2f}", f"{r['estimated_seconds']:.2f}",
                          f"{r['estimated_bytes'] / 2**30:.2f}", general(r, "general_seconds", "{:.2f}".format),
                          general(r, "speedup", "{:.1f}".format), general(r, "max_relative_difference", _g)]
                         for r in ex["stationary"]]))
    return parts


def _paper_html(result: dict, out: Path) -> list[str]:
    parts: list[str] = []
    pa = result["paper"]

    def ve(v, e):
        return "" if v is None else (_g(v) if not e or e != e else f"{_g(v)} ± {_g(e)}")

    parts.append(f"<h2>The fast route against the paper's protocol</h2><p class='note'>sweeps/fig.yaml "
                 f"(exact moments wherever they apply, Monte Carlo for P(v)): {pa['fig_seconds']:.1f} s wall; "
                 f"sweeps/fig_paper.yaml (Monte Carlo throughout): {pa['fig_paper_seconds']:.1f} s; ratio "
                 f"{pa['ratio']:.2f}. Each from scratch in a fresh interpreter, report included, one after "
                 f"the other in this call{' (quick: L = 12, 16)' if pa['quick'] else ''}. Error 0: exact.</p>")
    parts.append(_table(["quantity", "fig.yaml", "fig_paper.yaml"],
                        [[r["quantity"], ve(r["fig_value"], r["fig_error"]),
                          ve(r["fig_paper_value"], r["fig_paper_error"])] for r in pa["rows"]]))
    return parts


def _stages_html(result: dict, out: Path) -> list[str]:
    parts: list[str] = []
    for st in result.get("stages", []):
        parts.append(f"<h2>Stages around the kernel: sweep {st['sweep']}</h2><p class='note'>wall seconds, each "
                     f"command in a fresh interpreter as typed at a shell; ratios to the first run of the same "
                     f"call (the machine is shared).</p>")
        parts.append(_table(["stage", "seconds", "ratio to the first run"],
                            [[r["stage"], f"{r['seconds']:.2f}", f"{r['ratio_to_first_run']:.3f}"] for r in st["rows"]]))
    return parts


def _accuracy_html(result: dict, out: Path) -> list[str]:
    parts: list[str] = []
    acc = result["accuracy"]
    paths = draw_panels(accuracy_panels(acc), out / "accuracy")
    parts.append(f"<h2>Error against cost</h2><p class='note'>chain, absorbing, uniform q, L = {acc['sizes']}; "
                 f"each point: RMS error of {acc['replicas']} independent replicas against the exact value "
                 f"(exact-moment method; tail rate: against a run with "
                 f"{acc['tail_reference']['realisations']} realisations), at their mean CPU-seconds. "
                 f"The exact method computes every quantity but the tail rate in "
                 f"{acc['exact_cpu_seconds']:.3g} CPU-s with no statistical error.</p>")
    parts.append(f"<img src='{paths[0].name}' alt='error against cost'>")
    rows = []
    for q, d in acc["quantities"].items():
        for s in d["strategies"]:
            if s["slope"] is None:
                continue
            rows.append([q, s["strategy"], _g(s["slope"]), _g(s["slope_se"]), _g(s["slope_cpu"]),
                         _g(s["points"][-1][0]), _g(s["points"][-1][1])])
    parts.append(_table(["quantity", "strategy", "slope vs site-updates", "± (fit)", "slope vs CPU-s",
                         "CPU-s (last)", "error (last)"], rows))
    return parts


def _paper_protocol_html(result: dict, out: Path) -> list[str]:
    parts: list[str] = []
    pp = result["paper_protocol"]
    parts.append("<h2>The paper's protocol against ours</h2>")
    parts.append(_table(["", "CPU-seconds", "ratio to the paper's"], [
        ["paper: L = 50, 100, 200, 400 with 1000, 1000, 1000, 100 realisations", _g(pp["paper_cpu_seconds"]), "1"],
        [f"cheapest Monte Carlo reaching b, c ± 0.1 and zeta ± 0.05: L = {pp['cheapest']['sizes']}, "
         f"{pp['cheapest']['realisations']} realisations", _g(pp["cheapest"]["cpu_seconds"]),
         _g(pp["ratio_cheapest_to_paper"])],
        ["exact method at the same sizes (no statistical error; finite-size zeta "
         f"{pp['exact_method']['zeta_at_these_sizes']:.3f})", _g(pp["exact_method"]["cpu_seconds"]),
         _g(pp["exact_method"]["ratio_to_paper"])]]))
    return parts


_SECTIONS = (
    (lambda r: "engine" in r, _engine_html),
    (lambda r: "scaling" in r, _scaling_html),
    (lambda r: r.get("q_dists"), _q_dists_html),
    (lambda r: r.get("estimate"), _estimate_html),
    (lambda r: r.get("exact"), _exact_html),
    (lambda r: r.get("paper"), _paper_html),
    (lambda r: r.get("stages"), _stages_html),
    (lambda r: "accuracy" in r, _accuracy_html),
    (lambda r: "paper_protocol" in r, _paper_protocol_html),
)
"""The page's sections in order: (whether the results have it, what writes it)."""


def write_bench_page(result: dict, out: Path) -> Path:
    """``out/index.html`` of the benchmarks in ``result`` (``python -m pipeline bench``), one section
    per benchmark run (:data:`_SECTIONS`), the raw results last; returns its path."""
    out.mkdir(parents=True, exist_ok=True)
    parts = [f"<!doctype html><html><head><meta charset='utf-8'><title>qmodel benchmarks</title>"
             f"<style>{CSS}</style></head><body><h1>Benchmarks</h1>"]
    for present, section in _SECTIONS:
        if present(result):
            parts += section(result, out)
    if result.get("provenance"):
        parts.append("<h2>Provenance</h2>" + _table(["", ""], [[k, str(v)] for k, v in result["provenance"].items()]))
    parts.append(f"<h2>Raw results</h2><pre>{html.escape(json.dumps(result, indent=1)[:20000])}</pre></body></html>")
    index = out / "index.html"
    with atomic_path(index) as tmp:
        tmp.write_text("".join(parts))
    return index
