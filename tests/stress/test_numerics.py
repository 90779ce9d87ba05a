"""Numerical stability under stress (issue: reliability).

Long depths, large systems, extreme distributions and grain weights.  The ``stress``-marked
cases are the issue's full sizes (``pytest -m stress tests/stress``); each has a quick
counterpart in the default run.  Bounds are stated from rounding theory: float64 unit roundoff
``u = 2^-53``, float32 ``u = 2^-24``; a state rounded once per operation drifts like a random
walk, ``~ u sqrt(ops)``.
"""

import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from pipeline.model import Observables, QDist, make_lattice, simulate

ROOT = Path(__file__).parents[2]
U32 = 2.0**-24


def _periodic_run(depth, dtype, L=16):
    """chain, periodic, uniform, w0 = 1, one block; W(t) at log-spaced depths and the window
    ``[depth - depth/10, depth)`` every 7th layer."""
    lat = make_lattice("chain", L, "periodic")
    depths = tuple(np.unique(np.geomspace(1, depth, 12).astype(int)))
    win = (depth - depth // 10, depth)
    st = simulate(lat, QDist("uniform"), 1.0, Observables(depths=depths, window=win, window_stride=7),
                  range(32), seed=3, dtype=dtype)
    return lat, np.array(depths), win, st


def _window_layers(win, stride=7):
    return np.arange(win[0], win[1], stride)


@pytest.mark.parametrize("depth", [10**5, pytest.param(10**7, marks=pytest.mark.stress)])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_periodic_weight_and_window_sums_at_great_depth(depth, dtype):
    """Periodic walls: ``W(t) = t + 1`` exactly by conservation, and the window sum of all
    weights equals ``L sum_t (t + 1)``.  float64: relative error below ``1e-12``; float32 state:
    the spatial mean drifts like ``u32 sqrt(t)`` (bounded here by ``8 u32 sqrt(t)``), while the
    float64 (Kahan) window accumulators add nothing measurable on top of that drift.  For
    contrast the output also shows the same window summed in a plain float32 accumulator (at
    depth 1e7: ~7e-5, comparable to the float32 state's own drift, so not asserted)."""
    lat, depths, win, st = _periodic_run(depth, dtype)
    exact_W = depths + 1.0
    err_W = np.abs(st.mean_weight / exact_W - 1).max()
    resid = np.abs(st.residual).max()
    layers = _window_layers(win)
    total = st.window_w.total().sum()  # over parities, sites and realisations
    exact_total = 32 * lat.L * np.sum(layers + 1.0)
    err_win = abs(total / exact_total - 1)
    # the same window in a float32 accumulator (one realisation's spatial sums, in order)
    naive = np.cumsum(np.float32(lat.L) * (layers + 1).astype(np.float32), dtype=np.float32)[-1]
    err_naive = abs(float(naive) / (lat.L * np.sum(layers + 1.0)) - 1)
    print(json.dumps({"depth": depth, "dtype": np.dtype(dtype).name, "W_rel_err": err_W,
                      "residual": resid, "window_rel_err": err_win,
                      "window_rel_err_float32_accumulator": err_naive}))
    if dtype is np.float64:
        assert err_W < 1e-12 and resid < 1e-12 and err_win < 1e-12
    else:
        bound = 8 * U32 * np.sqrt(depth)
        assert err_W < bound and resid < bound
        assert err_win < bound


@pytest.mark.parametrize("depth", [2 * 10**5, pytest.param(10**7, marks=pytest.mark.stress)])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_stationary_variance_estimate_at_great_depth(depth, dtype):
    """Exact stationary state: periodic, uniform q (N = 2), ``w0 = 0``, top layer i.i.d.
    Gamma(2) with mean 1 stays i.i.d. Gamma(2) at every depth (beta-gamma algebra), variance
    exactly 1/2.  The window estimate at the greatest depth must agree within 4 standard errors;
    the SE is the conservative one of a single layer (layers in the window are correlated, so
    counting them as independent would understate it)."""
    L, R = 32, 32
    lat = make_lattice("chain", L, "periodic")
    win = (depth - 20_000, depth)
    rng = np.random.default_rng(11)
    init = rng.gamma(2.0, 0.5, size=(R, L))
    st = simulate(lat, QDist("uniform"), 0.0, Observables(depths=(depth,), window=win, window_stride=101),
                  range(R), seed=5, dtype=dtype, initial_weights=init)
    n = R * int(st.window_layers.sum())
    m1 = st.window_w.total().sum() / (n * L)
    m2 = st.window_w2.total().sum() / (n * L)
    var = m2 - m1**2
    se = np.sqrt(1.25 / (R * L))  # (mu4 - sigma^4) / n for Gamma(2, 1/2), one layer of R L beads
    print(json.dumps({"depth": depth, "dtype": np.dtype(dtype).name, "variance": var, "se": se,
                      "residual": float(np.abs(st.residual).max())}))
    assert abs(var - 0.5) < 4 * se
    # w0 = 0: nothing is injected, the total stays the initial one
    tol = 1e-11 if dtype is np.float64 else 8 * U32 * np.sqrt(depth)
    assert np.abs(st.residual).max() < tol


@pytest.mark.parametrize("w0", [1e15, 1e-15])
@pytest.mark.parametrize("dtype", [np.float64, np.float32])
def test_the_model_is_linear_in_the_grain_weight(w0, dtype):
    """With the same random streams the weights scale exactly with ``w0`` (eq. 1 is linear):
    a huge or tiny grain weight changes nothing but the scale, to rounding."""
    lat = make_lattice("chain", 20, "absorbing")
    obs = Observables(depths=(10, 500, 2000))
    a = simulate(lat, QDist("uniform"), 1.0, obs, range(32), seed=9, dtype=dtype, keep_final=True)
    b = simulate(lat, QDist("uniform"), w0, obs, range(32), seed=9, dtype=dtype, keep_final=True)
    rtol = 1e-12 if dtype is np.float64 else 1e-4
    np.testing.assert_allclose(b.mean_weight / w0, a.mean_weight, rtol=rtol)
    np.testing.assert_allclose(b.final_weights / w0, a.final_weights, rtol=rtol * 10)
    assert np.abs(b.residual).max() < (1e-12 if dtype is np.float64 else 1e-4)


_RSS_SCRIPT = """
import json, sys
import numpy as np
from pipeline.model import Observables, QDist, make_lattice, simulate
name, L, depth = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
simulate(make_lattice(name, 5, "absorbing"), QDist("uniform"), 1.0, Observables(depths=(2,)), range(32))
def status(key):
    for line in open("/proc/self/status"):
        if line.startswith(key):
            return int(line.split()[1])
with open("/proc/self/clear_refs", "w") as f:  # reset the peak (VmHWM) after compiling
    f.write("5")
base = status("VmHWM:")
lat = make_lattice(name, L, "absorbing")
st = simulate(lat, QDist("uniform"), 1.0, Observables(depths=(depth,)), range(32), seed=1)
print(json.dumps({"sites": lat.n_sites, "rss_kib": status("VmHWM:"), "base_kib": base,
                  "residual": float(np.abs(st.residual).max()),
                  "finite": bool(np.isfinite(st.mean_weight).all())}))
"""


def _peak_rss(name, L, depth):
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    r = subprocess.run([sys.executable, "-c", _RSS_SCRIPT, name, str(L), str(depth)], env=env,
                       capture_output=True, text=True, timeout=900)
    assert r.returncode == 0, r.stderr
    return json.loads(r.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("name,L_small,L_big,depth", [
    ("chain", 1000, 30_000, 50), ("box", 30, 170, 10),
    pytest.param("chain", 1000, 100_000, 20, marks=pytest.mark.stress),
    pytest.param("box", 100, 1000, 4, marks=pytest.mark.stress)])
def test_memory_is_linear_in_the_layer_size(name, L_small, L_big, depth):
    """Peak RSS of one block of 32 realisations grows like ``L^d``: the state is two layers of
    ``L^d x 32`` doubles (plus a few per-layer rows), nothing scales with depth.  The growth
    between two sizes must stay within 1.5x of ``2 x 8 x 32`` bytes per extra bead (the rest:
    the lattice tables and the kernel's per-bead loop plans).  Peak resident memory is read as
    ``VmHWM``, reset after the kernels are compiled."""
    small = _peak_rss(name, L_small, depth)
    big = _peak_rss(name, L_big, depth)
    grow = (big["rss_kib"] - big["base_kib"]) - (small["rss_kib"] - small["base_kib"])
    per_bead = grow * 1024 / (big["sites"] - small["sites"])
    print(json.dumps({"lattice": name, "L": L_big, "peak_rss_MiB": big["rss_kib"] / 1024,
                      "baseline_MiB": small["rss_kib"] / 1024, "bytes_per_bead": per_bead}))
    assert big["finite"] and big["residual"] < 1e-12
    assert per_bead < 1.5 * 2 * 8 * 32
