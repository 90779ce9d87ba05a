"""Monte Carlo engine: validate, seed, allocate, run the kernel block by block, reduce.

The public entry point is :func:`simulate`.  It knows lattices, q-distributions and depth
schedules, and nothing of YAML, Dask or files.  Output is a :class:`Statistics` of sufficient
statistics that merge exactly (:meth:`Statistics.merge`), bit for bit whatever the grouping of
realisations into calls.
"""

from __future__ import annotations

import math
from typing import Callable, Sequence

import numpy as np

from . import beta_table, fractions, kernel
from .lattice import Lattice
from .qdist import QDist
from .records import (BLOCK, STATUS_OK, Histogram, NonFiniteWeight, Observables, Statistics, check_weights,
                      seed_states, stream_key)
from .stats import DyadicSum

__all__ = ["Histogram", "NonFiniteWeight", "Observables", "Statistics", "check_weights", "seed_states",
           "simulate", "stream_key"]

_NO_TABLES = np.zeros(1)


def kernel_tables(q_dist: QDist, N: int) -> np.ndarray:
    """What the kernel draws a bead's fractions from: for Dirichlet q and ``N <= 4`` a fresh array,
    room for two beads' fractions (``fractions.FRACTIONS_HEAD``) then the Beta tables of
    :func:`beta_table.dirichlet_tables`; else nothing."""
    if q_dist.name == "dirichlet" and N <= 4:
        return np.concatenate([np.zeros(fractions.FRACTIONS_HEAD),
                               beta_table.dirichlet_tables(N, q_dist.kernel_alpha)])
    return _NO_TABLES


def simulate(
    lattice: Lattice,
    q_dist: QDist,
    w0: float,
    observables: Observables,
    realisations: Sequence[int] | range,
    *, seed: int = 0,
    key: Sequence[int] = (0, 0),
    dtype: type = np.float64,
    initial_weights: np.ndarray | Callable[[np.ndarray], np.ndarray] | None = None,
    keep_final: bool = False,
    keep_realisation_profiles: bool = False,
    on_block: Callable[[int], None] | None = None,
) -> Statistics:
    """Run realisations ``realisations`` of the q-model (eqs. 1-2) and return their statistics.

    ``w0``: grain weight (any unit; every weight is in that unit).  ``initial_weights``: the top
    layer ``w_i(0)``, ``(R, n_sites)`` array or ``f(realisations) -> array``; default ``w0``
    everywhere (the paper).  ``key``: the parameter point's stream family (:func:`stream_key`).
    ``keep_realisation_profiles``: also return every realisation's window-averaged profile
    (``R x parity x n_sites``), for bootstrap errors of profile fits.
    ``on_block(n)`` is called after each block of ``n`` realisations (progress reporting).
    """
    dtype = np.dtype(dtype)
    if dtype not in (np.float64, np.float32):
        raise ValueError(f"dtype must be float64 or float32, got {dtype}")
    if not math.isfinite(w0) or w0 < 0:
        raise ValueError(f"w0 must be finite and >= 0, got {w0!r}")
    realisations = np.asarray(list(realisations), dtype=np.int64)
    if realisations.size == 0:
        raise ValueError("no realisations to run")
    if np.any(np.diff(realisations) <= 0) or realisations[0] < 0:
        raise ValueError("realisations must be distinct, ascending and >= 0")
    check_weights(lattice, w0, observables.depth_max, dtype.name)
    obs = observables
    n = lattice.n_sites
    P = lattice.n_parity
    depth_max = obs.depth_max
    rec = np.array(obs.depths, dtype=np.int64)
    prof = np.array(obs.profile_depths, dtype=np.int64)
    win = obs.window or (0, 0)
    hist = obs.histogram
    n_bins = hist.n_bins if hist else 0
    R = realisations.size

    init = None
    if initial_weights is not None:
        init = initial_weights(realisations) if callable(initial_weights) else initial_weights
        init = np.asarray(init, dtype=np.float64)
        if init.shape != (R, n):
            raise ValueError(f"initial_weights must have shape {(R, n)}, got {init.shape}")
        if not np.all(np.isfinite(init)) or np.any(init < 0):
            raise ValueError("initial_weights must be finite and >= 0")

    states = seed_states(seed, key, realisations)
    mean_w = np.empty((R, rec.size))
    absorbed = np.empty((R, rec.size))
    residual = np.empty((R, rec.size))
    prof_w = DyadicSum((prof.size, n))
    prof_w2 = DyadicSum((prof.size, n))
    win_w = DyadicSum((P, n))
    win_w2 = DyadicSum((P, n))
    win_rm2 = DyadicSum((P, n))
    hist_total = np.zeros(n_bins + 2, dtype=np.int64)
    rhist = np.zeros((R, n_bins + 2), dtype=np.int64)  # per realisation: errors resample realisations
    final = np.empty((R, n), dtype=dtype) if keep_final else None
    rprof = np.empty((R, P, n)) if keep_realisation_profiles and obs.window else None
    rmsq = np.empty(R) if rprof is not None else None
    win_layers = np.zeros(P, dtype=np.int64)
    w0c = dtype.type(w0)

    tables = kernel_tables(q_dist, lattice.N)
    for b0 in range(0, R, BLOCK):
        lanes = min(BLOCK, R - b0)
        w = np.zeros((n + 1, BLOCK), dtype=dtype)
        n_top = int(lattice.n_active[0])
        if init is None:
            w[:n_top] = w0c
        else:
            w[:n, :lanes] = init[b0:b0 + lanes].T
            w[:n_top, lanes:] = w0c
        w = w.ravel()
        nxt = np.zeros_like(w)
        s = np.empty((4, BLOCK), dtype=np.uint64)
        s[:, :lanes] = states[:, b0:b0 + lanes]
        s[:, lanes:] = states[:, b0:b0 + 1]  # idle lanes: any valid state, results discarded
        s = s.ravel()
        rm = np.zeros((rec.size, BLOCK))
        ra = np.zeros((rec.size, BLOCK))
        rr = np.zeros((rec.size, BLOCK))
        pw = np.zeros((prof.size, n * BLOCK))
        pw2 = np.zeros((prof.size, n * BLOCK))
        nw = n * BLOCK if obs.window else 0
        ww, wwc, ww2, ww2c = (np.zeros((P, nw)) for _ in range(4))
        wc = np.zeros(P, dtype=np.int64)
        hc = np.zeros((n_bins + 2, BLOCK), dtype=np.int64)
        status, depth = kernel.call_run_block(
            w, nxt, lattice.targets, lattice.n_active, w0c, q_dist.code, q_dist.kernel_alpha,
            lattice.N, s, depth_max,
            kernel.Records(rec, rm, ra, rr), kernel.ProfileSums(prof, pw, pw2),
            kernel.WindowSums(win[0], win[1], int(obs.window_stride), ww, wwc, ww2, ww2c, wc),
            kernel.HistogramBins(hist is not None, hist.lo if hist else 0.0,
                                 hist.n_bins / (hist.hi - hist.lo) if hist else 1.0,
                                 hist.scale if hist else 1.0, bool(hist.per_depth) if hist else False, hc),
            tables,
        )
        w = w.reshape(n + 1, BLOCK)
        if status != STATUS_OK:
            i = int(np.searchsorted(rec, depth))
            bad = [int(realisations[b0 + l]) for l in range(lanes) if not np.isfinite(rm[i, l])]
            raise NonFiniteWeight(
                f"non-finite weight at depth {depth} in realisation(s) {bad} (lattice "
                f"{lattice.name}, L = {lattice.L}, q_dist {q_dist.label}, w0 = {w0})")
        if not np.all(np.isfinite(w[:, :lanes])):
            raise NonFiniteWeight(f"non-finite weight at depth {depth_max} (lattice "
                                  f"{lattice.name}, L = {lattice.L}, q_dist {q_dist.label}, w0 = {w0})")
        mean_w[b0:b0 + lanes] = rm[:, :lanes].T
        absorbed[b0:b0 + lanes] = ra[:, :lanes].T
        residual[b0:b0 + lanes] = rr[:, :lanes].T
        pw, pw2 = pw.reshape(prof.size, n, BLOCK), pw2.reshape(prof.size, n, BLOCK)
        win_sum = (ww - wwc).reshape(P, -1, BLOCK)
        win_sum2 = (ww2 - ww2c).reshape(P, -1, BLOCK)
        layers = np.maximum(wc, 1).astype(float)[:, None]
        for l in range(lanes):
            r = int(realisations[b0 + l])
            if prof.size:
                prof_w.add_leaf(r, pw[:, :, l])
                prof_w2.add_leaf(r, pw2[:, :, l])
            if obs.window:
                win_w.add_leaf(r, win_sum[:, :, l])
                win_w2.add_leaf(r, win_sum2[:, :, l])
                win_rm2.add_leaf(r, (win_sum[:, :, l] / layers) ** 2)
                if rprof is not None:
                    rprof[b0 + l] = win_sum[:, :, l] / layers
                    rmsq[b0 + l] = site_mean(win_sum2[:, :, l] / layers, lattice.n_active, wc)
        hist_total += hc[:, :lanes].sum(axis=1)
        rhist[b0:b0 + lanes] = hc[:, :lanes].T
        win_layers = wc
        if final is not None:
            final[b0:b0 + lanes] = w[:n, :lanes].T
        if on_block is not None:
            on_block(lanes)

    site_updates = int(round(lattice.sites_per_layer * depth_max * R))
    return Statistics(realisations=realisations, depths=rec, mean_weight=mean_w, absorbed=absorbed,
                      residual=residual, profile_depths=prof, profile_w=prof_w, profile_w2=prof_w2,
                      window_layers=win_layers, window_w=win_w, window_w2=win_w2, window_rmean2=win_rm2,
                      histogram=hist_total, final_weights=final, site_updates=site_updates,
                      realisation_profile=rprof, realisation_mean_sq=rmsq, realisation_histogram=rhist)


def site_mean(values: np.ndarray, n_active: np.ndarray, layers: np.ndarray) -> float:
    """Mean over the beads of the sampled parities (``layers[p] > 0``) of ``values`` (P x n)."""
    tot, cnt = 0.0, 0
    for p in range(values.shape[0]):
        if layers[p] > 0:
            tot += float(values[p, : int(n_active[p])].sum())
            cnt += int(n_active[p])
    return tot / cnt if cnt else math.nan
