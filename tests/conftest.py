"""Shared fixtures.  Statistical tests use fixed seeds and state their tolerance in standard errors."""

import numpy as np
import pytest

from pipeline.model import make_lattice

ALL_LATTICES = [("chain", 12), ("chain3", 12), ("box", 5), ("disk", 4)]
PERIODIC_LATTICES = [("chain", 40), ("chain3", 40), ("box", 8)]


def boundaries(name):
    return ["absorbing"] if name == "disk" else ["periodic", "absorbing"]


@pytest.fixture
def rng():
    return np.random.default_rng(20261214)


def lattice_cases(sizes=ALL_LATTICES):
    return [(name, L, b) for name, L in sizes for b in boundaries(name)]


def build(name, L, boundary):
    return make_lattice(name, L, boundary)


def pytest_collection_modifyitems(config, items):
    """``stress``-marked tests (long: depth 10^7, L = 10^5, repeated kills) run only when asked
    for with ``-m stress``; the default run keeps their quick counterparts."""
    if "stress" in (config.getoption("-m") or ""):
        return
    skip = pytest.mark.skip(reason="long stress test: run with -m stress")
    for item in items:
        if item.get_closest_marker("stress") is not None:
            item.add_marker(skip)
