"""Bootstrap over whole realisations, every resample at once (``scenes.points.bootstrap_moments``):
the same means and variances as resampling row by row, to rounding, for offsets large against the
spread (weights ~ L^2 with small fluctuations keep their digits)."""

import numpy as np

from pipeline.analysis.scenes.points import bootstrap_indices, bootstrap_moments


def test_resampled_moments_equal_the_row_by_row_bootstrap():
    rng = np.random.default_rng(3)
    R = 257
    x = 1.6e5 + 40.0 * rng.standard_normal((R, 7, 5))  # a large mean, a small spread
    idx = bootstrap_indices(R, B=50)
    means, variances = bootstrap_moments(x, idx)
    for b, i in enumerate(idx):
        np.testing.assert_allclose(means[b], x[i].mean(axis=0), rtol=1e-13)
        np.testing.assert_allclose(variances[b], x[i].var(axis=0, ddof=1), rtol=1e-9)
    assert means.shape == variances.shape == (50, 7, 5)


def test_the_resampled_variance_keeps_its_digits_far_from_zero():
    """Columns of unit spread around 1e9 and around 0 side by side (a profile's wall and centre):
    each resample's variance equals the direct one to 1e-9, because each column is centred on its
    own mean (centred on the overall mean, the 1e9 column's squares would leave ~25 of rounding in a
    variance of ~1)."""
    rng = np.random.default_rng(8)
    x = np.stack([1e9 + rng.standard_normal(50), rng.standard_normal(50)], axis=1)
    idx = bootstrap_indices(50, B=20)
    _, variances = bootstrap_moments(x, idx)
    direct = np.array([x[i].var(axis=0, ddof=1) for i in idx])
    np.testing.assert_allclose(variances, direct, rtol=1e-9)
