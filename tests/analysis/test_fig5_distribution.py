"""Scene fig5_distribution: what its rows compare the tail of P(v) with (pipeline/analysis/scenes/fig5_distribution.py)."""

import re

from pipeline.analysis.scenes import analyse
from pipeline.plan import plan_sweep
from pipeline.run import run_in_memory
from pipeline.spec import parse_sweep


def _periodic_tail_row(realisations: int, start: float):
    spec = {"name": "fig5periodic", "seed": 5,
            "axes": {"lattice": ["chain"], "L": [4], "boundary": ["periodic"], "q_dist": ["uniform"], "w0": [1.0]},
            "realisations": realisations, "depths": {"max": start + 1, "unit": "L2", "spacing": "log", "points": 4},
            "window": {"start": start, "length": 1, "unit": "L2", "points": 4},
            "histogram": {"bins": 80, "v_max": 4.0},
            "scenes": {"fig5_distribution": {"method": "monte_carlo"}}}
    (res,) = analyse(run_in_memory(plan_sweep(parse_sweep(spec, "fig5periodic.yaml"))))
    (row,) = res.rows
    return row


def test_the_matched_beta_law_is_quoted_beside_periodic_tails_but_is_no_prediction():
    """With grain weight, v = w/(t+1) of a periodic layer is not Beta-distributed at finite depth:
    the Beta law with the exact Var v matches two moments only.  At L = 4, t in [1, 2) L^2 and
    2^14 realisations the measured tail rate lies > 4 standard errors above that law's (5.7 with
    this seed; the Monte Carlo histogram was checked against an independent NumPy simulation), so
    the row quotes it in its note and has no prediction: no flag can come from it."""
    row = _periodic_tail_row(16384, 1.0)
    matched = float(re.search(r"fitted the same way, gives ([0-9.]+): an approximation", row.note).group(1))
    assert (row.value - matched) / row.error > 4.0, (row.value, row.error, matched)
    assert row.prediction is None and row.deviation is None and not row.flagged
    assert row.asymptotic is not None  # Gamma(N alpha), the n -> infinity law, is a reading
