"""The q-model itself: lattices, q-distributions, the Numba kernel and the engine around it.

Nothing here knows of YAML, Dask or files.
"""

from . import numba_env  # noqa: F401  (before numba is imported anywhere)
from .records import Histogram, NonFiniteWeight, Observables, Statistics, seed_states, stream_key
from .lattice import LATTICE_SHAPE, LATTICES, Lattice, make_lattice
from .qdist import Q_DISTS, QDist, parse_q_dist
from .stats import DyadicSum

__all__ = [
    "DyadicSum", "Histogram", "LATTICES", "LATTICE_SHAPE", "Lattice", "NonFiniteWeight",
    "Observables", "Q_DISTS", "QDist", "Statistics", "make_lattice", "parse_q_dist",
    "seed_states", "simulate", "stream_key",
]


def __getattr__(name):
    # lazy: the kernel (and Numba with it) loads only where a simulation runs, not to plan a sweep,
    # check that its tasks are done or build a report
    if name == "simulate":
        from .engine import simulate

        return simulate
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
