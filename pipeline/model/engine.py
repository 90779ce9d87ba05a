"""Monte Carlo engine: validate, seed, allocate, run the kernel block by block, reduce.

The public entry point is :func:`simulate`.  It knows lattices, q-distributions and depth
schedules, and nothing of YAML, Dask or files.  Output is a :class:`Statistics` of sufficient
statistics that merge exactly (:meth:`Statistics.merge`), bit for bit whatever the grouping of
realisations into calls.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple, Sequence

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
    realisations = _checked(lattice, w0, observables, realisations, dtype)
    init = _initial_layer(initial_weights, realisations, lattice.n_sites)
    totals = _Totals(lattice, observables, realisations, final_dtype=dtype if keep_final else None,
                     keep_realisation_profiles=keep_realisation_profiles)
    states = seed_states(seed, key, realisations)
    tables = kernel_tables(q_dist, lattice.N)
    for b0 in range(0, realisations.size, BLOCK):
        lanes = min(BLOCK, realisations.size - b0)
        block = _run_one_block(lattice, q_dist, dtype.type(w0), observables, init, states, b0, lanes, tables)
        _check_finite(block, realisations, b0, lanes, observables, lattice, q_dist, w0)
        totals.add(block, b0, lanes)
        if on_block is not None:
            on_block(lanes)
    return totals.statistics()


def _checked(lattice: Lattice, w0: float, observables: Observables, realisations, dtype) -> np.ndarray:
    """The realisation numbers as an array, once the arguments are checked."""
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
    return realisations


def _initial_layer(initial_weights, realisations: np.ndarray, n: int) -> np.ndarray | None:
    """The top layer ``w_i(0)`` of every realisation, ``(R, n)``, or ``None`` (``w0`` everywhere)."""
    if initial_weights is None:
        return None
    init = initial_weights(realisations) if callable(initial_weights) else initial_weights
    init = np.asarray(init, dtype=np.float64)
    if init.shape != (realisations.size, n):
        raise ValueError(f"initial_weights must have shape {(realisations.size, n)}, got {init.shape}")
    if not np.all(np.isfinite(init)) or np.any(init < 0):
        raise ValueError("initial_weights must be finite and >= 0")
    return init


class _Block(NamedTuple):
    """What one call of the kernel fills for a block of ``BLOCK`` lanes (realisations innermost)."""

    status: int
    depth: int
    w: np.ndarray  # (n + 1, BLOCK): the last layer, the wall's row last
    mean: np.ndarray  # (depths, BLOCK)
    absorbed: np.ndarray
    residual: np.ndarray
    profile_w: np.ndarray  # (profile depths, n, BLOCK)
    profile_w2: np.ndarray
    window_sum: np.ndarray  # (P, n, BLOCK): compensated sums over the window's layers
    window_sum2: np.ndarray
    window_layers: np.ndarray  # (P,)
    histogram: np.ndarray  # (bins + 2, BLOCK)


def _run_one_block(lattice: Lattice, q_dist: QDist, w0c, obs: Observables, init, states: np.ndarray, b0: int,
                   lanes: int, tables: np.ndarray) -> _Block:
    """Realisations ``b0 .. b0 + lanes`` (of the run's order) through the kernel, from their top layer
    and stream states; idle lanes of a short last block run a copy and are discarded."""
    n, P = lattice.n_sites, lattice.n_parity
    rec = np.array(obs.depths, dtype=np.int64)
    prof = np.array(obs.profile_depths, dtype=np.int64)
    win = obs.window or (0, 0)
    hist = obs.histogram
    n_bins = hist.n_bins if hist else 0
    w = np.zeros((n + 1, BLOCK), dtype=w0c.dtype)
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
        lattice.N, s, obs.depth_max,
        kernel.Records(rec, rm, ra, rr), kernel.ProfileSums(prof, pw, pw2),
        kernel.WindowSums(win[0], win[1], int(obs.window_stride), ww, wwc, ww2, ww2c, wc),
        kernel.HistogramBins(hist is not None, hist.lo if hist else 0.0,
                             hist.n_bins / (hist.hi - hist.lo) if hist else 1.0,
                             hist.scale if hist else 1.0, bool(hist.per_depth) if hist else False, hc),
        tables,
    )
    return _Block(status, depth, w.reshape(n + 1, BLOCK), rm, ra, rr, pw.reshape(prof.size, n, BLOCK),
                  pw2.reshape(prof.size, n, BLOCK), (ww - wwc).reshape(P, -1, BLOCK),
                  (ww2 - ww2c).reshape(P, -1, BLOCK), wc, hc)


def _check_finite(block: _Block, realisations, b0: int, lanes: int, obs: Observables, lattice: Lattice,
                  q_dist: QDist, w0: float) -> None:
    """:class:`NonFiniteWeight` naming the depth and the realisations, if a weight overflowed."""
    if block.status != STATUS_OK:
        i = int(np.searchsorted(np.array(obs.depths, dtype=np.int64), block.depth))
        bad = [int(realisations[b0 + l]) for l in range(lanes) if not np.isfinite(block.mean[i, l])]
        raise NonFiniteWeight(
            f"non-finite weight at depth {block.depth} in realisation(s) {bad} (lattice "
            f"{lattice.name}, L = {lattice.L}, q_dist {q_dist.label}, w0 = {w0})")
    if not np.all(np.isfinite(block.w[:, :lanes])):
        raise NonFiniteWeight(f"non-finite weight at depth {obs.depth_max} (lattice "
                              f"{lattice.name}, L = {lattice.L}, q_dist {q_dist.label}, w0 = {w0})")


class _Totals:
    """The run's statistics, block after block: per-realisation records by the realisation's slot,
    sums as dyadic leaves by its number (so any split into tasks merges to the same bits)."""

    def __init__(self, lattice: Lattice, obs: Observables, realisations: np.ndarray, *, final_dtype,
                 keep_realisation_profiles: bool):
        n, P, R = lattice.n_sites, lattice.n_parity, realisations.size
        n_depths, n_prof = len(obs.depths), len(obs.profile_depths)
        n_bins = obs.histogram.n_bins if obs.histogram else 0
        self.lattice, self.obs, self.realisations = lattice, obs, realisations
        self.mean_w = np.empty((R, n_depths))
        self.absorbed = np.empty((R, n_depths))
        self.residual = np.empty((R, n_depths))
        self.prof_w = DyadicSum((n_prof, n))
        self.prof_w2 = DyadicSum((n_prof, n))
        self.win_w = DyadicSum((P, n))
        self.win_w2 = DyadicSum((P, n))
        self.win_rm2 = DyadicSum((P, n))
        self.hist_total = np.zeros(n_bins + 2, dtype=np.int64)
        self.rhist = np.zeros((R, n_bins + 2), dtype=np.int64)  # per realisation: errors resample them
        self.final = np.empty((R, n), dtype=final_dtype) if final_dtype is not None else None
        self.rprof = np.empty((R, P, n)) if keep_realisation_profiles and obs.window else None
        self.rmsq = np.empty(R) if self.rprof is not None else None
        self.win_layers = np.zeros(P, dtype=np.int64)

    def add(self, block: _Block, b0: int, lanes: int) -> None:
        obs, lattice = self.obs, self.lattice
        self.mean_w[b0:b0 + lanes] = block.mean[:, :lanes].T
        self.absorbed[b0:b0 + lanes] = block.absorbed[:, :lanes].T
        self.residual[b0:b0 + lanes] = block.residual[:, :lanes].T
        wc = block.window_layers
        layers = np.maximum(wc, 1).astype(float)[:, None]
        for l in range(lanes):
            r = int(self.realisations[b0 + l])
            if len(obs.profile_depths):
                self.prof_w.add_leaf(r, block.profile_w[:, :, l])
                self.prof_w2.add_leaf(r, block.profile_w2[:, :, l])
            if obs.window:
                self.win_w.add_leaf(r, block.window_sum[:, :, l])
                self.win_w2.add_leaf(r, block.window_sum2[:, :, l])
                self.win_rm2.add_leaf(r, (block.window_sum[:, :, l] / layers) ** 2)
                if self.rprof is not None:
                    self.rprof[b0 + l] = block.window_sum[:, :, l] / layers
                    self.rmsq[b0 + l] = site_mean(block.window_sum2[:, :, l] / layers, lattice.n_active, wc)
        self.hist_total += block.histogram[:, :lanes].sum(axis=1)
        self.rhist[b0:b0 + lanes] = block.histogram[:, :lanes].T
        self.win_layers = wc
        if self.final is not None:
            self.final[b0:b0 + lanes] = block.w[:lattice.n_sites, :lanes].T

    def statistics(self) -> Statistics:
        R = self.realisations.size
        site_updates = int(round(self.lattice.sites_per_layer * self.obs.depth_max * R))
        return Statistics(realisations=self.realisations, depths=np.array(self.obs.depths, dtype=np.int64),
                          mean_weight=self.mean_w, absorbed=self.absorbed, residual=self.residual,
                          profile_depths=np.array(self.obs.profile_depths, dtype=np.int64),
                          profile_w=self.prof_w, profile_w2=self.prof_w2, window_layers=self.win_layers,
                          window_w=self.win_w, window_w2=self.win_w2, window_rmean2=self.win_rm2,
                          histogram=self.hist_total, final_weights=self.final, site_updates=site_updates,
                          realisation_profile=self.rprof, realisation_mean_sq=self.rmsq,
                          realisation_histogram=self.rhist)


def site_mean(values: np.ndarray, n_active: np.ndarray, layers: np.ndarray) -> float:
    """Mean over the beads of the sampled parities (``layers[p] > 0``) of ``values`` (P x n)."""
    tot, cnt = 0.0, 0
    for p in range(values.shape[0]):
        if layers[p] > 0:
            tot += float(values[p, : int(n_active[p])].sum())
            cnt += int(n_active[p])
    return tot / cnt if cnt else math.nan
