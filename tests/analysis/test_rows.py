"""The flag rule of a report row (``pipeline.analysis.scenes.result.Row``): the deviation from the
exact value in standard errors, and for a variance the score form that keeps a low estimate, whose
error is low with it, from being over-flagged."""

import math

import numpy as np
import pytest

from pipeline.analysis.scenes import FLAG_SIGMAS, Row


def test_the_deviation_of_a_variance_scales_its_error_to_the_prediction():
    mean = Row("W_s", 10.4, 0.2, prediction=10.0)
    assert abs(mean.deviation - 2.0) < 1e-12
    var = Row("Delta W^2", 22.0, 1.5, prediction=26.0, variance=True)
    assert abs(var.deviation - (22.0 - 26.0) / (1.5 * 26.0 / 22.0)) < 1e-12
    assert Row("x", 1.0, 0.0, prediction=1.0).deviation is None  # no error: no verdict
    assert Row("x", 5.0, 1.0, prediction=1.0, flaggable=False).flagged is False


def test_the_score_form_cuts_the_false_flags_of_small_sample_variances():
    """Variances of R = 128 Gaussian or heavy-tailed (Student t_5) samples, with the error from the
    fourth moment as the scenes compute it: the plain ratio flags 1.2 % (Gaussian) and 4.4 % (t_5)
    of true values beyond 3 sigma, nearly all on the low side; the score form 0.57 % and 1.05 %,
    about 1/2 and 1/4 of that (nominal 0.27 %; the rest is the error's own noise at this R).
    Fixed seed; 40 000 replicas, so each fraction is known to ~0.05 %."""
    rng = np.random.default_rng(7)
    R, M = 128, 40_000
    for sample, true, plain_min, score_max, ratio in ((rng.standard_normal, 1.0, 0.009, 0.008, 0.7),
                                                      (lambda s: rng.standard_t(5, s), 5 / 3, 0.03, 0.015, 0.4)):
        x = sample((M, R))
        v = x.var(axis=1, ddof=1)
        d = x - x.mean(axis=1, keepdims=True)
        se = np.sqrt(((d**4).mean(axis=1) - v**2) / R)
        plain = np.array([Row("v", a, e, prediction=true).deviation for a, e in zip(v, se)])
        score = np.array([Row("v", a, e, prediction=true, variance=True).deviation for a, e in zip(v, se)])
        assert np.mean(np.abs(plain) > FLAG_SIGMAS) > plain_min
        assert np.mean(np.abs(score) > FLAG_SIGMAS) < score_max
        assert np.mean(np.abs(score) > FLAG_SIGMAS) < ratio * np.mean(np.abs(plain) > FLAG_SIGMAS)


def test_every_target_a_scene_declares_is_a_key_of_its_rows():
    """An accuracy target names a row key (``Row.key``); one a scene declares (and the sweep file
    accepts) but no row carries would read as an infinite error, and the rounds would run to
    their limit.  Monte Carlo at three sizes, both boundaries: every declared target is there."""
    import pipeline
    from pipeline.analysis.scenes import analyse
    from pipeline.scene_registry import SCENES

    names = ["fig2_profile", "fig3_transient", "fig4_fluctuations", "fig5_distribution", "table_scaling",
             "zeta_vs_d"]
    ds = pipeline.run_sweep({
        "name": "keys", "seed": 5, "axes": {"lattice": ["chain"], "L": [8, 12, 16], "boundary": ["periodic", "absorbing"]},
        "realisations": 64, "depths": {"max": 4, "unit": "L2", "points": 16},
        "window": {"start": "auto", "length": 1, "unit": "L2", "points": 8}, "histogram": {"bins": 24, "v_max": 3},
        "scenes": {n: {"method": "monte_carlo"} for n in names}})
    for res in analyse(ds, names):
        assert res.missing is None, (res.name, res.missing)
        keys = {r.key for r in res.rows}
        missing = set(SCENES[res.name].targets) - keys
        assert not missing, (res.name, missing, sorted(keys))


def test_the_flag_is_symmetric_in_the_sign_of_the_deviation():
    """A measurement far below the exact value is flagged as surely as one far above (a flag rule
    that dropped the absolute value flagged only the high side), for means and variances."""
    from hypothesis import given, strategies as st

    @given(exact=st.floats(0.5, 100.0), err=st.floats(1e-3, 1.0), sigmas=st.floats(0.0, 10.0),
           variance=st.booleans())
    def check(exact, err, sigmas, variance):
        up = Row("x", exact + sigmas * err, err, prediction=exact)
        down = Row("x", exact - sigmas * err, err, prediction=exact)
        assert abs(up.deviation + down.deviation) < 1e-9 * max(1.0, sigmas)
        if abs(sigmas - FLAG_SIGMAS) > 1e-6:  # off the boundary, where rounding decides
            assert up.flagged == down.flagged == (sigmas > FLAG_SIGMAS)
        if variance and exact - sigmas * err > 0:
            low = Row("v", exact - sigmas * err, err, prediction=exact, variance=True)
            assert low.deviation <= 0 and low.flagged == (abs(low.deviation) > FLAG_SIGMAS)

    check()
    assert Row("x", 0.0, 0.1, prediction=1.0).flagged and Row("x", 2.0, 0.1, prediction=1.0).flagged


@pytest.mark.parametrize("value, error, prediction, variance, expected", [
    (10.0, 1.0, 7.0, False, 3.0),
    (10.0, 2.0, 13.0, False, -1.5),
    (4.0, 0.5, 2.0, True, 8.0),  # score form: (4 - 2) / (0.5 * 2 / 4)
    (4.0, 0.5, 2.0, False, 4.0),
    (-1.0, 0.5, 2.0, True, -6.0),  # a variance estimate <= 0 (impossible, but read): the plain form
    (4.0, 0.5, -2.0, True, 12.0),
    (1.0, 0.0, 2.0, False, None), (1.0, -1.0, 2.0, False, None), (1.0, math.nan, 2.0, False, None),
    (1.0, 1.0, None, False, None), (1.0, 1.0, math.nan, False, None), (1.0, 1.0, math.inf, False, None),
    (math.nan, 1.0, 2.0, False, None), (math.inf, 1.0, 2.0, False, None),
])
def test_the_deviation_in_standard_errors(value, error, prediction, variance, expected):
    from pipeline.analysis.scenes.result import deviation_sigma

    d = deviation_sigma(value, error, prediction, variance=variance)
    assert d == expected if expected is None else d == pytest.approx(expected, rel=1e-15)


@pytest.mark.parametrize("deviation, flaggable, flagged", [
    (3.0, True, False), (-3.0, True, False),  # "more than" 3 sigma: exactly 3 is not a flag
    (3.0000001, True, True), (-3.0000001, True, True), (1e9, False, False), (None, True, False), (0.0, True, False),
])
def test_the_flag_rule_at_its_edges(deviation, flaggable, flagged):
    from pipeline.analysis.scenes.result import FLAG_SIGMAS, is_flagged

    assert FLAG_SIGMAS == 3.0
    assert is_flagged(deviation, flaggable=flaggable) is flagged


def test_the_flag_rules_defaults_are_a_plain_flaggable_quantity():
    """Called without keywords: a plain (not variance) deviation, and an error that may be flagged;
    a variance's score form needs both the estimate and the prediction positive (0: the plain form)."""
    from pipeline.analysis.scenes.result import deviation_sigma, is_flagged

    assert deviation_sigma(4.0, 0.5, 2.0) == 4.0
    assert is_flagged(5.0) is True
    assert deviation_sigma(0.0, 0.5, 2.0, variance=True) == -4.0
    assert deviation_sigma(3.0, 0.5, 0.0, variance=True) == 6.0


def test_an_analysis_is_recorded_only_for_a_declared_scene():
    """``analysis_of`` records a shipped scene's analysis and returns its declaration; a name that
    nothing declares is refused, naming it."""
    from pipeline.analysis.scenes.result import ANALYSES, analysis_of
    from pipeline.scene_registry import SCENES

    name = "fig2_profile"
    before = ANALYSES[name]
    try:
        def mine(ds):
            return None

        assert analysis_of(name, mine) is SCENES[name] and ANALYSES[name] is mine
    finally:
        ANALYSES[name] = before
    with pytest.raises(ValueError, match="'fig9_nothing' has no declaration"):
        analysis_of("fig9_nothing", mine)
    assert "fig9_nothing" not in ANALYSES
