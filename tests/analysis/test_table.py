"""Results as data (pipeline.analysis.table): one record per (scene, quantity, family, size), the
same in ``pipeline.analyse``, ``tables.csv`` and the report, and a report written for the
families it shows."""

import csv
import re
from pathlib import Path

import numpy as np
import pytest

import pipeline
from pipeline.analysis.table import COLUMNS, INDEX

ROOT = Path(__file__).resolve().parents[2]

FAMILIES = {
    "name": "families", "seed": 11,
    "axes": {"lattice": ["chain", "box"], "L": [6, 8], "boundary": ["absorbing"],
             "q_dist": ["uniform", {"name": "dirichlet", "alpha": 3}]},
    "realisations": 64, "depths": {"max": 3, "unit": "L2", "points": 12},
    "window": {"start": "auto", "length": 1, "unit": "L2", "points": 6},
    "histogram": {"bins": 24, "v_max": 3.0},
    "scenes": {s: {"method": "monte_carlo"} for s in
               ("fig2_profile", "fig3_transient", "fig4_fluctuations", "fig5_distribution", "table_scaling")},
}
CHAIN_ONLY = ("4 x (L_w - x)", "b = c = 4", "Gamma(N) = 4 v exp(-2v) (N = 2)", "Gamma = 1/8")


@pytest.fixture(scope="module")
def families(tmp_path_factory):
    ds = pipeline.run_sweep(FAMILIES)
    out = tmp_path_factory.mktemp("report")
    pipeline.report(ds, out)
    return ds, out


def test_every_record_names_its_family_and_none_repeats(families):
    ds, out = families
    t = pipeline.analyse(ds)
    n = t.sizes["record"]
    assert n > 40
    keys = {tuple(t[c].values[i].item() if hasattr(t[c].values[i], "item") else t[c].values[i] for c in INDEX)
            for i in range(n)}
    assert len(keys) == n and t.attrs["shared_index"] == 0
    assert set(t.lattice.values) == {"chain", "box"} and set(t.q_dist.values) == {"uniform", "dirichlet(3)"}
    assert set(np.unique(t.d.values)) == {1, 2}
    # every record says how it was obtained, the point estimates too (here every scene ran Monte Carlo)
    assert set(t.method.values) == {"monte_carlo"}, sorted(set(t.method.values))
    # one .sel picks the Dirichlet box's exponents
    z = t.sel(scene="table_scaling", quantity="zeta", lattice="box", q_dist="dirichlet(3)", L=0)
    assert z.sizes["record"] == 1 and float(z.asymptotic.squeeze()) == 1.0 and np.isfinite(z.value).all()
    # tables.csv: the same records, with the family columns
    with open(out / "tables.csv") as f:
        rows = list(csv.DictReader(f))
    assert {"lattice", "boundary", "q_dist", "w0", "L", "d", "method"} <= set(rows[0])
    assert list(rows[0])[1:] == list(COLUMNS)
    assert len(rows) == n
    flat = t.reset_index("record")
    for i, row in enumerate(rows):
        assert row["scene"] == flat.scene.values[i] and row["quantity"] == flat.quantity.values[i]
        assert row["lattice"] == flat.lattice.values[i] and int(row["L"]) == flat.L.values[i]
        for c in ("value", "error", "exact"):
            x = float(flat[c].values[i])
            assert (row[c] == "" and not np.isfinite(x)) or float(row[c]) == x, (i, c, row[c], x)


def test_the_records_are_the_scenes_rows(families):
    """The table holds the scenes' own numbers: value, error, exact value and flag, row for row."""
    from pipeline.analysis.table import scene_results

    ds, _ = families
    t = pipeline.analyse(ds).reset_index("record")
    rows = [(res.name, r) for res in scene_results(ds) for r in res.rows]
    assert len(rows) == t.sizes["record"]
    for i, (scene, r) in enumerate(rows):
        assert t.scene.values[i] == scene and t.label.values[i] == r.quantity
        assert t.value.values[i] == r.value or (np.isnan(r.value) and np.isnan(t.value.values[i]))
        assert bool(t.flagged.values[i]) == r.flagged
        assert t.lattice.values[i] == r.family[0] and t.q_dist.values[i] == r.family[2]


def test_the_report_states_each_familys_law(families):
    """No box section quotes the chain's law; the Dirichlet families name Gamma(N alpha); exact
    rows quote no chi^2 or error method; the summary counts the records and flags."""
    ds, out = families
    page = (out / "index.html").read_text()
    text = re.sub(r"<[^>]+>", " ", page)
    notes = re.findall(r"<p class=note>(.*?)</p>", page, re.S)
    box_notes = [n for n in notes if n.startswith("box")]
    assert box_notes
    for n in box_notes:
        assert not any(law in n for law in CHAIN_ONLY), n
    assert any("Law (eq. b6): exactly 4 x (L_w - x) w0 for the chain" in n for n in notes if n.startswith("chain"))
    assert "Gamma(6)" in text and "Gamma(12)" in text  # N alpha: chain 2 x 3, box 4 x 3
    t = pipeline.analyse(ds)
    assert f"{t.sizes['record']} results" in text and f"{int(t.flagged.sum())} flagged" in text
    assert "Summary" in text and "Headline exponents per family" in text


def test_every_long_name_is_a_plot_label():
    from pipeline.variables import VARIABLES

    assert all(len(v.long_name) <= 40 for v in VARIABLES.values())
    assert "lower bound" in VARIABLES["pdf_se"].long_name


def test_scaled_depth_is_depth_over_the_scale_length_squared(families):
    ds, _ = families
    for lat in ("chain", "box"):
        p = pipeline.point(ds, lattice=lat, L=8, q_dist="uniform")
        np.testing.assert_allclose(p.scaled_depth.values, p.depth.values / float(p.scale_length) ** 2)


def test_the_readme_example_runs():
    text = (ROOT / "README.md").read_text()
    code = re.search(r"<!-- the test suite runs this block \(tests/analysis/test_table.py\) -->\n```python\n(.*?)```",
                     text, re.S).group(1)
    scope: dict = {}
    exec(compile(code, "README.md", "exec"), scope)
    assert scope["zeta"].sizes["record"] == 1
