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
