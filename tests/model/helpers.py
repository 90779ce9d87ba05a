"""Assertions shared by the model tests."""

import numpy as np


def assert_same_stationary(fast, general):
    """Two stationary solves (a structured one and the general one) give the same moments to
    rounding, and the structured covariances are exactly symmetric."""
    for a, b in zip(fast, general, strict=True):
        np.testing.assert_allclose(a.mean, b.mean, rtol=1e-12)
        np.testing.assert_allclose(a.cov, b.cov, rtol=0, atol=1e-12 * np.abs(b.cov).max())
        assert np.array_equal(a.cov, a.cov.T)
        assert abs(a.absorbed - b.absorbed) < 1e-10 * b.absorbed
