"""The report's summary (issue 36, part 4): per d, what the extrapolated exponents say about their
laws, and which growth law describes Delta W^2, read from the records alone."""

import math

import pytest

import pipeline
from pipeline.analysis.scenes import analyse
from pipeline.analysis.table import results_table
from pipeline.reporting.summary import SETTLED, law_verdict, summary_html


@pytest.mark.parametrize("gap", [0.0, 0.01, 0.03, 0.2])
def test_the_verdict_is_the_same_either_side_of_the_law(gap):
    """A value as far above the law as another is below gets the same verdict (agrees, consistent,
    differs), and the same count of uncertainties."""
    above, below = law_verdict(0.5 + gap, 0.0, 0.01, 0.5), law_verdict(0.5 - gap, 0.0, 0.01, 0.5)
    for word in ("agrees", "consistent", "differs"):
        assert (word in above) == (word in below), (above, below)
    if "differs" in above:
        assert above.split("(")[-1] == below.split("(")[-1]  # "... (n.n u): ..."


def test_the_verdict_combines_both_errors_and_says_when_it_is_not_settled():
    """Within 2u of the law, u = hypot(statistical, systematic): agrees where u <= SETTLED, else
    consistent but not settled; beyond 2u it differs, by so many u; no uncertainty: said so."""
    assert "agrees with 2" in law_verdict(2.01, 0.006, 0.008, 2.0)  # u = 0.01, gap 1u
    assert "differs" in law_verdict(2.025, 0.006, 0.008, 2.0)  # gap 2.5u: the errors in quadrature
    assert "does not settle" in law_verdict(0.04, 0.0, 0.041, 0.0) and 0.041 > SETTLED
    assert "differs from 0.5 by +0.0106 (4.1 u)" in law_verdict(0.5106, 0.0, 0.0026, 0.5)
    assert "no uncertainty" in law_verdict(1.0, 0.0, math.nan, 1.0)


def test_the_summary_says_per_d_what_the_exact_chain_decides():
    """Exact chain, L = 8 ... 48: the summary's d = 1 item states zeta, zeta_width and the W_s and t_s
    exponents against 3/2, 2, 2, 2 (all agree) and the growth law of Delta W^2 (the power law)."""
    spec = {"name": "summary_d1", "seed": 3, "axes": {"lattice": ["chain"], "L": [8, 12, 16, 24, 32, 48],
                                                      "boundary": ["absorbing"]},
            "realisations": 64, "depths": {"max": 4, "unit": "L2", "points": 20},
            "window": {"start": "auto", "length": 1, "unit": "L2", "points": 8},
            "scenes": {"zeta_vs_d": {"method": "exact"}}}
    ds = pipeline.run_sweep(spec)
    table = results_table(ds, analyse(ds, ["zeta_vs_d"]))
    page = summary_html(table, ds)
    item = page.split("<b>d = 1</b>")[1].split("</li>")[0]
    for name, law in (("ζ:", "1.5"), ("ζ_width:", "2"), ("W_s", "2"), ("t_s", "2")):
        assert name in item and f"agrees with {law}" in item.split(name)[1], (name, item)
    assert "best described by A L_s^p" in item
