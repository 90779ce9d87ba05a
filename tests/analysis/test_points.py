"""Dataset access of the scenes (pipeline/analysis/scenes/points.py)."""

import numpy as np
import xarray as xr

from pipeline.analysis.scenes.points import points, shared_points


def _dataset(sizes, simulated):
    dims = ("lattice", "L", "boundary", "q_dist", "w0")
    n = np.zeros((1, len(sizes), 2, 1, 1), dtype=int)
    for i, L in enumerate(sizes):
        if L in simulated:
            n[0, i, 1, 0, 0] = 64
    return xr.Dataset({"n_realisations": (dims, n)},
                      coords={"lattice": ["chain"], "L": list(sizes), "boundary": ["periodic", "absorbing"],
                              "q_dist": ["uniform"], "w0": [1.0]})


def test_points_are_selected_once_per_dataset_within_one_analysis():
    a, b = _dataset((8, 16, 32), {8, 32}), _dataset((8, 16), {16})
    plain = [(p.L, p.boundary) for p in points(a)]
    assert plain == [(8, "absorbing"), (32, "absorbing")]
    with shared_points():
        first = points(a)
        again = points(a)
        assert [p.L for p in points(b)] == [16]  # another dataset is not taken for the first
        assert [p.L for p in points(a, "periodic")] == []  # nor another boundary
        assert all(x is y for x, y in zip(first, again)) and first is not again
        again.pop()  # a caller's list is its own
        assert [(p.L, p.boundary) for p in points(a)] == plain
    assert points(a)[0] is not first[0]  # outside the context: selected afresh
