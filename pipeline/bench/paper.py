"""``python -m pipeline bench paper``: the fast route to the paper's figures (``sweeps/fig.yaml``:
exact moments wherever they apply, Monte Carlo for P(v)) against the paper's Monte Carlo protocol
(``sweeps/fig_paper.yaml``), each run from scratch as a user types it (a fresh interpreter, its
own empty output folder, the report included), one after the other in this call: wall seconds,
their ratio, and the achieved errors of every quantity the report gives, side by side.
``--quick``: both sweeps at L = 12, 16 with ~0.4 of their fewest realisations, at least 32 (seconds).
"""

from __future__ import annotations

import csv
import tempfile
from pathlib import Path

import yaml

from .stages import timed_command

SWEEPS = ("fig", "fig_paper")


def _quick_file(name: str, folder: Path) -> Path:
    from ..spec import sweep_path

    spec = yaml.safe_load(sweep_path(name).read_text())
    spec["axes"]["L"] = [12, 16]
    if spec.pop("zip", None):  # sizes paired with boundaries: at the quick sizes, every boundary at each
        spec["axes"]["boundary"] = [b for i, b in enumerate(spec["axes"]["boundary"])
                                    if b not in spec["axes"]["boundary"][:i]]
    R = spec["realisations"]
    spec["realisations"] = max(32, min(R.values() if isinstance(R, dict) else [R]) // 10 * 4)
    path = folder / f"{name}.yaml"
    path.write_text(yaml.safe_dump(spec))
    return path


def _rows(report: Path) -> dict[str, tuple[float, float]]:
    """``quantity -> (value, error)`` from a report's tables.csv and its per-L table."""
    out = {}
    with open(report / "tables.csv", newline="") as f:
        for r in csv.DictReader(f):
            # the label names the record in words (tables.csv: quantity is its key; records of other families
            # of the same scene, quantity and size carry their family in the label where it matters)
            out[f"{r['scene']}: {r['label']}"] = (float(r["value"] or "nan"), float(r["error"] or "nan"))
    per_L = report / "table_scaling_per_L.csv"
    if per_L.exists():
        with open(per_L, newline="") as f:
            for r in csv.DictReader(f):
                for q, label in (("W_s", "W_s"), ("dW2", "Delta W^2")):  # as the Monte Carlo rows name them
                    out[f"table_scaling: {label} (L = {r['L']}) [{r['family']}]"] = (float(r[q]), float(r[f"{q}_err"]))
    return out


def bench_paper(*, quick: bool = False, log=print) -> dict:
    runs = {}
    with tempfile.TemporaryDirectory() as tmp:
        tmp = Path(tmp)
        for name in SWEEPS:
            spec = str(_quick_file(name, tmp)) if quick else name
            report = tmp / f"report-{name}"
            seconds, _ = timed_command(["-m", "pipeline", "sweep", spec, "--out", str(tmp / f"data-{name}"),
                                "--report-dir", str(report), "--no-progress"], tmp)
            runs[name] = {"seconds": seconds, "rows": _rows(report)}
            log(f"sweep {name}: {seconds:.1f} s wall (fresh interpreter, report included)")
    fast, paper = (runs[n] for n in SWEEPS)
    rows = []
    for q in sorted(set(fast["rows"]) | set(paper["rows"])):
        f, p = fast["rows"].get(q), paper["rows"].get(q)
        rows.append({"quantity": q, "fig_value": f and f[0], "fig_error": f and f[1],
                     "fig_paper_value": p and p[0], "fig_paper_error": p and p[1]})
    ratio = paper["seconds"] / fast["seconds"]
    log(f"fig_paper / fig wall time: {ratio:.2f}")
    return {"quick": quick, "fig_seconds": fast["seconds"], "fig_paper_seconds": paper["seconds"],
            "ratio": ratio, "rows": rows}
