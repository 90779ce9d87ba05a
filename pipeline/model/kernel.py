"""Numba kernel of the q-model, eqs. 1-2: ``w_i(t+1) = w0 + sum_j q_ij(t) w_j(t)``: the scatter
loops and the block driver.  Its random streams are ``streams.py``, its fractions ``fractions.py``.

Pure: arrays and scalars in, preallocated arrays filled; no I/O, no configuration, no logging.
A *block* of ``BLOCK`` realisations is advanced together; realisations are the innermost,
contiguous axis of every array, so the compiler vectorises across them (AVX-512), and each
realisation (lane) owns one generator.  The lattice enters only through its ``targets`` table (see
``lattice.py``), so every lattice runs the same loop: bead ``j`` scatters ``q_k w_j`` onto
``targets[p, j, k]``; the row ``n_sites`` is the wall, whose content is the load absorbed in that
layer.

Where the time goes (``python -m pipeline bench engine``): the loops are bound by vector
arithmetic, so the fast paths save operations: carry loops that store each bead below once
(:func:`_scatter2_chained`, :func:`_scatter4_paired`); several uniforms from one generator
output, made by bit placement rather than conversion (``streams.units2``, ``streams.units3``);
shares as single FMAs; and, for N = 2, two beads' fractions from one output.  Results depend on
FMA contraction (:data:`CONTRACT`): bit for bit reproducible on one CPU type, equal to rounding
across.

Numba caches ``run_block`` by this file's stamp alone; ``numba_env.harden_cache`` stamps every
kernel file of ``model/`` together, so an edit to ``streams.py`` or ``fractions.py`` recompiles it.
"""

from __future__ import annotations

from . import numba_env  # sets the CPU target before numba loads

numba_env.harden_cache()  # a corrupt on-disk cache recompiles; a change to any kernel file recompiles

from typing import NamedTuple

import numpy as np
from numba import carray, literally, njit, typeof, types
from numba.extending import overload

from .fractions import (CHUNK_BEADS, CHUNK_COUNT_SLOT, compare_exchange, bead_shares, odd_even_network,
                        pair_shares, prepare_fractions, simplex_fractions, stack_buffer)
from .qdist import DIRICHLET, UNIFORM, WEAK
from .records import BLOCK, SPACING_N, STATUS_NONFINITE, STATUS_OK
from .streams import U64, UB, units3_of, xoshiro_step

CONTRACT = {"contract"}
"""LLVM fast-math flag of the scatter loops: fuse ``m w - w`` into one FMA (single-use products
only, so a share that is also subtracted from the remainder is never fused on one side only)."""


@njit(fastmath=CONTRACT)
def _scatter2(w, nxt, targets, p, n_src, s, dist, alpha, lg):
    for j in range(n_src):
        jb = U64(j) * UB
        t0 = U64(targets[p, j, 0]) * UB
        t1 = U64(targets[p, j, 1]) * UB
        prepare_fractions(dist, 2, s, alpha, lg, 0)
        for l0 in range(BLOCK):
            l = U64(l0)
            a, b = bead_shares(dist, 2, s, l, alpha, lg, w[jb + l])
            nxt[t0 + l] += a
            nxt[t1 + l] += b


@njit(fastmath=CONTRACT)
def _scatter2_chained(w, nxt, targets, p, n_src, s, dist, alpha, lg, carry, w0):
    """N = 2 when bead ``j``'s second target is bead ``j + 1``'s first (a chain; see
    :func:`chained_parities`).  Bead ``t0(j)``, ``j >= 1``, then receives exactly
    ``w0 + (w_{j-1} - a_{j-1}) + a_j``, so it is *stored* once (no read-modify-write and no
    initialisation pass).  Beads go in pairs, ``(0, 1), (2, 3), ...`` (the last alone when the
    layer is odd), whose first shares come from one draw (:func:`pair_shares`); within a pair
    the carry stays in registers.  Bead 0's first share and the last bead's second share are
    added at the end; the caller has initialised the other rows."""
    first = carry[UB:]
    t1 = U64(targets[p, 1, 0]) * UB
    prepare_fractions(dist, 2, s, alpha, lg, 0)
    prepare_fractions(dist, 2, s, alpha, lg, 1)
    for l0 in range(BLOCK):
        l = U64(l0)
        wa = w[l]
        wb = w[UB + l]
        a, b = pair_shares(dist, s, l, alpha, lg, wa, wb)
        first[l] = a
        nxt[t1 + l] = (w0 + (wa - a)) + b
        carry[l] = wb - b
    n_pairs = n_src // 2
    for k in range(1, n_pairs):
        jb = U64(2 * k) * UB
        ta = U64(targets[p, 2 * k, 0]) * UB
        tb = U64(targets[p, 2 * k + 1, 0]) * UB
        prepare_fractions(dist, 2, s, alpha, lg, 0)
        prepare_fractions(dist, 2, s, alpha, lg, 1)
        for l0 in range(BLOCK):
            l = U64(l0)
            wa = w[jb + l]
            wb = w[jb + UB + l]
            a, b = pair_shares(dist, s, l, alpha, lg, wa, wb)
            nxt[ta + l] = (w0 + carry[l]) + a
            nxt[tb + l] = (w0 + (wa - a)) + b
            carry[l] = wb - b
    if n_src % 2 == 1:
        jb = U64(n_src - 1) * UB
        ta = U64(targets[p, n_src - 1, 0]) * UB
        prepare_fractions(dist, 2, s, alpha, lg, 0)
        for l0 in range(BLOCK):
            l = U64(l0)
            a, b = bead_shares(dist, 2, s, l, alpha, lg, w[jb + l])
            nxt[ta + l] = (w0 + carry[l]) + a
            carry[l] = b
    t0 = U64(targets[p, 0, 0]) * UB
    t1 = U64(targets[p, n_src - 1, 1]) * UB
    for l0 in range(BLOCK):
        l = U64(l0)
        nxt[t0 + l] += first[l]
        nxt[t1 + l] += carry[l]


@njit(inline="always")
def _pair_bead(w, nxt, jb, ta, tb, s, dist, alpha, lg, ca, cb, w0, store_a, store_b):
    """Bead ``j`` of a paired run: stream A (targets 0, 1) and B (2, 3) each finish one bead
    below with ``carry + share``, stored (with ``w0``) where this is its first touch, else added.
    The caller has prepared the bead's fractions (:func:`prepare_fractions`, once for the four copies)."""
    for l0 in range(BLOCK):
        l = U64(l0)
        a0, a1, a2, a3 = bead_shares(dist, 4, s, l, alpha, lg, w[jb + l])
        if store_a:
            nxt[ta + l] = (w0 + ca[l]) + a0
        else:
            nxt[ta + l] += ca[l] + a0
        if store_b:
            nxt[tb + l] = (w0 + cb[l]) + a2
        else:
            nxt[tb + l] += cb[l] + a2
        ca[l] = a1
        cb[l] = a3


@njit(fastmath=CONTRACT)
def _scatter4_paired(w, nxt, targets, p, runs, s, dist, alpha, lg, carry, w0):
    """N = 4 (the body-centred box and disk) along runs of beads ``j`` whose targets 0, 1 and
    2, 3 are chained pairs, ``t0(j) = t1(j - 1)`` and ``t2(j) = t3(j - 1)`` (one row of the
    layer along y; see :func:`paired_runs`): each interior bead below gets ``carry + share``
    once per stream, stored where that is its first contribution (``runs[1 + k, 2:4]``), the
    carries staying in registers; a run's first and last shares are added."""
    ca = carry[:UB]
    cb = carry[UB:U64(2) * UB]
    for k in range(runs[0, 0]):
        j0 = runs[1 + k, 0]
        j1 = runs[1 + k, 1]
        sa = runs[1 + k, 2] == 1
        sb = runs[1 + k, 3] == 1
        jb = U64(j0) * UB
        t0 = U64(targets[p, j0, 0]) * UB
        t2 = U64(targets[p, j0, 2]) * UB
        prepare_fractions(dist, 4, s, alpha, lg, 0)
        for l0 in range(BLOCK):
            l = U64(l0)
            a0, a1, a2, a3 = bead_shares(dist, 4, s, l, alpha, lg, w[jb + l])
            nxt[t0 + l] += a0
            nxt[t2 + l] += a2
            ca[l] = a1
            cb[l] = a3
        # four copies of the loop, so that each is branch-free (vectorised)
        for j in range(j0 + 1, j1):
            jb = U64(j) * UB
            ta = U64(targets[p, j, 0]) * UB
            tb = U64(targets[p, j, 2]) * UB
            prepare_fractions(dist, 4, s, alpha, lg, 0)
            if sa and sb:
                _pair_bead(w, nxt, jb, ta, tb, s, dist, alpha, lg, ca, cb, w0, True, True)
            elif sa:
                _pair_bead(w, nxt, jb, ta, tb, s, dist, alpha, lg, ca, cb, w0, True, False)
            elif sb:
                _pair_bead(w, nxt, jb, ta, tb, s, dist, alpha, lg, ca, cb, w0, False, True)
            else:
                _pair_bead(w, nxt, jb, ta, tb, s, dist, alpha, lg, ca, cb, w0, False, False)
        t1 = U64(targets[p, j1 - 1, 1]) * UB
        t3 = U64(targets[p, j1 - 1, 3]) * UB
        for l0 in range(BLOCK):
            l = U64(l0)
            nxt[t1 + l] += ca[l]
            nxt[t3 + l] += cb[l]


@njit(fastmath=CONTRACT)
def _scatter3(w, nxt, targets, p, n_src, s, dist, alpha, lg):
    for j in range(n_src):
        jb = U64(j) * UB
        t0 = U64(targets[p, j, 0]) * UB
        t1 = U64(targets[p, j, 1]) * UB
        t2 = U64(targets[p, j, 2]) * UB
        prepare_fractions(dist, 3, s, alpha, lg, 0)
        for l0 in range(BLOCK):
            l = U64(l0)
            a0, a1, a2 = bead_shares(dist, 3, s, l, alpha, lg, w[jb + l])
            nxt[t0 + l] += a0
            nxt[t1 + l] += a1
            nxt[t2 + l] += a2


@njit(fastmath=CONTRACT)
def _scatter4(w, nxt, targets, p, n_src, s, dist, alpha, lg):
    for j in range(n_src):
        jb = U64(j) * UB
        t0 = U64(targets[p, j, 0]) * UB
        t1 = U64(targets[p, j, 1]) * UB
        t2 = U64(targets[p, j, 2]) * UB
        t3 = U64(targets[p, j, 3]) * UB
        prepare_fractions(dist, 4, s, alpha, lg, 0)
        for l0 in range(BLOCK):
            l = U64(l0)
            a0, a1, a2, a3 = bead_shares(dist, 4, s, l, alpha, lg, w[jb + l])
            nxt[t0 + l] += a0
            nxt[t1 + l] += a1
            nxt[t2 + l] += a2
            nxt[t3 + l] += a3


def _spacings_scatter_source(N: int, weak: bool) -> str:
    """Source of the scatter loop of uniform (or weak) fractions at N = 8, 16 (eq. 2), written out
    per N so that a lane's ``N - 1`` unit draws, their sorting network and its ``N`` shares stay in
    registers.  Share ``k`` is the difference of the cumulative shares ``c_k - c_{k-1}``:
    uniform ``c_k = u_(k) w_j`` (one FMA, ``m w - w``), weak ``c_k = (k + 1)(1 - eps) w_j / N +
    eps u_(k) w_j``; the last is ``w_j - c_{N-2}``.  So a bead's shares sum to ``w_j`` up to one
    rounding each, and none is negative.  The shares pass through a stack buffer (one row per
    neighbour) and then one loop per neighbour: written straight to ``nxt`` in the lane loop, the
    ``N`` stores (rows that may coincide: the wall) each need run-time alias checks, and the loop ran
    1.7x slower at N = 16 (measured)."""
    m = N - 1
    body = ["def scatter(w, nxt, targets, p, n_src, s, eps):",
            f"    a = (1.0 - eps) / {N}",
            f"    sh = carray(shares_buffer(), ({N} * BLOCK,))",
            "    for j in range(n_src):",
            "        jb = U64(j) * UB",
            "        for l0 in range(BLOCK):", "            l = U64(l0)", "            wj = w[jb + l]"]
    body += ["            s0, s1, s2, s3 = s[l], s[UB + l], s[U64(2) * UB + l], s[U64(3) * UB + l]"]
    for g in range((m + 2) // 3):
        body += ["            r, s0, s1, s2, s3 = xoshiro_step(s0, s1, s2, s3)",
                 f"            m{3 * g}, m{3 * g + 1}, m{3 * g + 2} = units3_of(r)"]
    body += ["            s[l], s[UB + l], s[U64(2) * UB + l], s[U64(3) * UB + l] = s0, s1, s2, s3"]
    body += [f"            m{i}, m{k} = compare_exchange(m{i}, m{k})" for i, k in odd_even_network(m)]
    if weak:
        body += ["            aw = a * wj"]
        body += [f"            c{k} = {k + 1}.0 * aw + eps * (m{k} * wj - wj)" for k in range(m)]
    else:
        body += [f"            c{k} = m{k} * wj - wj" for k in range(m)]
    body += ["            sh[l] = c0"]
    body += [f"            sh[U64({k}) * UB + l] = c{k} - c{k - 1}" for k in range(1, m)]
    body += [f"            sh[U64({m}) * UB + l] = wj - c{m - 1}"]
    body += [f"        for k in range({N}):",
             "            tk = U64(targets[p, j, k]) * UB",
             "            kb = U64(k) * UB",
             "            for l0 in range(BLOCK):",
             "                l = U64(l0)",
             "                nxt[tk + l] += sh[kb + l]"]
    return "\n".join(body) + "\n"


def _spacings_scatter(N: int, weak: bool):
    """The compiled loop of :func:`_spacings_scatter_source`:
    ``scatter(w, nxt, targets, p, n_src, s, eps)``."""
    names = {"U64": U64, "UB": UB, "BLOCK": BLOCK, "units3_of": units3_of, "xoshiro_step": xoshiro_step,
             "compare_exchange": compare_exchange, "carray": carray,
             "shares_buffer": stack_buffer(types.float64, N * BLOCK)}
    exec(_spacings_scatter_source(N, weak), names)  # noqa: S102 - our own generated loop, no input
    return njit(fastmath=CONTRACT)(names["scatter"])


_SPACINGS_SCATTER = {(N, dist): _spacings_scatter(N, dist == WEAK) for N in SPACING_N for dist in (UNIFORM, WEAK)}


def _scatter(N, w, nxt, targets, p, n_src, s, dist, alpha, lg):  # pragma: no cover
    raise NotImplementedError


@overload(_scatter)
def _scatter_impl(N, w, nxt, targets, p, n_src, s, dist, alpha, lg):
    if not isinstance(N, types.IntegerLiteral):
        return None
    n = N.literal_value
    if n in (2, 3, 4) and isinstance(dist, types.IntegerLiteral):
        f = {2: _scatter2, 3: _scatter3, 4: _scatter4}[n]

        def impl(N, w, nxt, targets, p, n_src, s, dist, alpha, lg):
            f(w, nxt, targets, p, n_src, s, dist, alpha, lg)
            return True

        return impl
    if n in SPACING_N and isinstance(dist, types.IntegerLiteral) and dist.literal_value in (UNIFORM, WEAK):
        g = _SPACINGS_SCATTER[(n, dist.literal_value)]

        def spacings(N, w, nxt, targets, p, n_src, s, dist, alpha, lg):
            g(w, nxt, targets, p, n_src, s, alpha)
            return True

        return spacings

    def generic(N, w, nxt, targets, p, n_src, s, dist, alpha, lg):
        return False

    return generic


@njit
def _step_layer(w, nxt, q, targets, p, n_src, n_dst, w0, s, dist, alpha, N, scratch):
    """Advance one layer of parity ``p``: ``w`` (layer t) -> ``nxt`` (layer t+1, eq. 1).

    Flat arrays indexed ``site * BLOCK + lane`` with unsigned indices: LLVM then knows the
    row offsets and needs few run-time alias checks, and Numba emits no wraparound code.
    """
    sink = nxt.shape[0] // BLOCK - 1
    for i in range(n_dst * BLOCK):
        nxt[i] = w0
    for i in range(n_dst * BLOCK, (sink + 1) * BLOCK):
        nxt[i] = 0.0
    if _scatter(N, w, nxt, targets, p, n_src, s, dist, alpha, scratch):
        return
    # Any other N: fractions for all lanes first, then one scatter per neighbour.
    last = U64(N - 1) * UB
    for j in range(n_src):
        jb = U64(j) * UB
        simplex_fractions(q, s, dist, alpha, N, scratch)
        for l0 in range(BLOCK):
            q[last + U64(l0)] = w[jb + U64(l0)]  # the remainder, sent to the last neighbour
        for k in range(N - 1):
            tk = U64(targets[p, j, k]) * UB
            kb = U64(k) * UB
            for l0 in range(BLOCK):
                l = U64(l0)
                a = q[kb + l] * w[jb + l]
                nxt[tk + l] += a
                q[last + l] -= a
        tl = U64(targets[p, j, N - 1]) * UB
        for l0 in range(BLOCK):
            nxt[tl + U64(l0)] += q[last + U64(l0)]


class Records(NamedTuple):
    """Per-realisation records at ``depths`` (sorted int64): ``mean`` (each realisation's spatial
    mean weight ``W_r(t)``, eq. c1), ``absorbed`` (cumulative absorbed weight), ``residual``
    (relative conservation residual ``(sum_i w_i + absorbed - injected) / injected``), all
    ``(len(depths), BLOCK)`` float64, written."""
    depths: np.ndarray
    mean: np.ndarray
    absorbed: np.ndarray
    residual: np.ndarray


class ProfileSums(NamedTuple):
    """At ``depths`` (sorted), ``w_i`` and ``w_i^2`` are *added* to ``w, w2`` ``(len, n BLOCK)``."""
    depths: np.ndarray
    w: np.ndarray
    w2: np.ndarray


class WindowSums(NamedTuple):
    """The stationary window ``[start, stop)``: every ``stride``-th layer, by parity ``p``,
    ``w_i`` and ``w_i^2`` are added to ``w[p], w2[p]`` ``(P, n BLOCK)`` (Kahan-compensated, carries
    ``wc, w2c``) and ``count[p]`` (int64) counts the layers."""
    start: int
    stop: int
    stride: int
    w: np.ndarray
    wc: np.ndarray
    w2: np.ndarray
    w2c: np.ndarray
    count: np.ndarray


class HistogramBins(NamedTuple):
    """If ``on``, each window layer's ``v = w scale / (t + 1 if per_depth else 1)`` is binned
    uniformly from ``lo`` (``inv_width`` bins per unit of ``v``) into ``counts``
    ``(n_bins + 2, BLOCK)`` int64 (row 0 underflow, last row overflow)."""
    on: bool
    lo: float
    inv_width: float
    scale: float
    per_depth: bool
    counts: np.ndarray


@njit(cache=True, nogil=True)
def run_block(w, nxt, targets, n_active, w0, dist, alpha, N, s, depth_max, records, profile, window, histogram,
              tables):
    """Advance one block of ``BLOCK`` realisations from depth 0 to ``depth_max`` (see
    :func:`_run_block`); compiled once per (q-distribution, N, dtype), each cached on disk."""
    return _run_block(w, nxt, targets, n_active, w0, literally(dist), alpha, literally(N), s, depth_max,
                      records, profile, window, histogram, tables)


_SPECIALISED: dict = {}


def call_run_block(*args):
    """Call :func:`run_block` (same arguments, same result) through its compiled specialisation.

    ``run_block`` specialises on ``dist`` and ``N`` (``numba.literally``), and Numba's dispatcher
    finds that specialisation only after re-running its front end on every call (~5 ms, longer than
    a small block's whole run).  So the first call per argument types goes through the dispatcher,
    and later ones straight to the specialisation it compiled (or loaded from the cache)."""
    key = tuple(typeof(a) for a in args) + (args[5], args[7])
    entry = _SPECIALISED.get(key)
    if entry is not None:
        return entry(*args)
    result = run_block(*args)
    found = [cres.entry_point for sig, cres in run_block.overloads.items()
             if len(sig) == len(args) and sig[5] == types.literal(args[5])
             and sig[7] == types.literal(args[7])
             and all(types.unliteral(t) == k for t, k in zip(sig, key))]
    if len(found) == 1:
        _SPECIALISED[key] = found[0]
    return result


# Over 80 lines, and left so: the block driver's layer loop with its recording steps, compiled as one
# specialisation per lattice size and q-distribution; the work inside it is already in helpers (the
# scatter loops here, the fractions in fractions.py), and what remains is the loop's bookkeeping,
# whose speed `python -m pipeline bench engine` measures; a split would be a change to measure first.
@njit(nogil=True)
def _run_block(w, nxt, targets, n_active, w0, dist, alpha, N, s, depth_max, records, profile, window, histogram,
               tables):
    """Advance one block of ``BLOCK`` realisations from depth 0 to ``depth_max`` (eqs. 1-2).

    Arrays are flat, ``site * BLOCK + lane`` (``n`` = lattice sites, site ``n`` the wall):

    - ``w0``: grain weight, a scalar of the state's dtype.
    - ``w, nxt``: ``(n + 1) B`` state (float64 or float32); ``w`` holds the top layer on entry
      and the layer at ``depth_max`` on exit (``nxt`` is scratch).
    - ``s``: ``4 B`` uint64 generator states, advanced in place.
    - ``records`` (:class:`Records`), ``profile`` (:class:`ProfileSums`), ``window``
      (:class:`WindowSums`), ``histogram`` (:class:`HistogramBins`): what is recorded, and where.
    - ``tables``: for Dirichlet q and ``N <= 4``, ``FRACTIONS_HEAD`` numbers of workspace then the
      Beta tables of :func:`beta_table.dirichlet_tables` (float64, written to: ``engine.kernel_tables``
      makes one), else unused (any float64 array).

    Returns ``(status, depth)``: ``STATUS_NONFINITE`` and the first recorded depth at which a
    lane's total weight was not finite.
    """
    rec_depths, rec_mean, rec_absorbed, rec_residual = records
    prof_depths, prof_w, prof_w2 = profile
    win_start, win_stop, win_stride, win_w, win_wc, win_w2, win_w2c, win_count = window
    hist_on, hist_lo, hist_inv_width, hist_scale, hist_per_depth, hist_counts = histogram
    n_par = targets.shape[0]
    n_bins = hist_counts.shape[0] - 2
    q = np.empty(N * BLOCK, dtype=w.dtype)
    scratch = np.empty(2 * N * BLOCK + N)  # the generic path's per-lane workspace (N > 4)
    if dist == DIRICHLET and N <= 4:
        lg = tables
        lg[CHUNK_COUNT_SLOT] = CHUNK_BEADS  # this block's lanes draw afresh (no fractions of another block)
    else:
        lg = scratch
    chain = chained_parities(targets, n_active, w.shape[0] // BLOCK - 1)
    runs, runs_init = paired_runs(targets, n_active, w.shape[0] // BLOCK - 1)
    swapped = False
    injected = np.zeros((2, BLOCK))  # Kahan (sum, carry)
    absorbed = np.zeros((2, BLOCK))
    n0 = n_active[0]
    for l in range(BLOCK):
        acc = 0.0
        for i in range(n0):
            acc += w[i * BLOCK + l]
        injected[0, l] = acc
    ir = 0
    ip = 0
    for t in range(depth_max + 1):
        p = t % n_par
        n_here = n_active[p]
        if t > 0:
            pp = (t - 1) % n_par
            # (called here, not from _step_layer: nested there, the loop ran 30 % slower)
            if not _chain_scatter(N, chain[pp], (runs[pp], runs_init[pp]), w, nxt, q, targets, pp,
                                  n_active[pp], n_here, w0, s, dist, alpha, lg):
                _step_layer(w, nxt, q, targets, pp, n_active[pp], n_here, w0, s, dist, alpha, N, lg)
            w, nxt = nxt, w
            swapped = not swapped
            sink = w.shape[0] // BLOCK - 1
            for l in range(BLOCK):
                _kahan_add(absorbed, l, np.float64(w[sink * BLOCK + l]))
                _kahan_add(injected, l, np.float64(w0) * n_here)
        if t >= win_start and t < win_stop and (t - win_start) % win_stride == 0:
            win_count[p] += 1
            _accumulate_window(w, n_here, win_w[p], win_wc[p], win_w2[p], win_w2c[p])
            if hist_on:
                sc = hist_scale / (t + 1.0) if hist_per_depth else hist_scale
                for i in range(n_here):
                    for l in range(BLOCK):
                        v = (np.float64(w[i * BLOCK + l]) * sc - hist_lo) * hist_inv_width
                        if v < 0.0:
                            b = 0
                        elif v >= n_bins:
                            b = n_bins + 1
                        else:
                            b = int(v) + 1
                        hist_counts[b, l] += 1
        while ip < prof_depths.shape[0] and prof_depths[ip] == t:
            pw = prof_w[ip]
            pw2 = prof_w2[ip]
            for i in range(n_here * BLOCK):
                x = np.float64(w[i])
                pw[i] += x
                pw2[i] += x * x
            ip += 1
        while ir < rec_depths.shape[0] and rec_depths[ir] == t:
            bad = False
            for l in range(BLOCK):
                acc = 0.0
                for i in range(n_here):
                    acc += np.float64(w[i * BLOCK + l])
                if not np.isfinite(acc):
                    bad = True
                rec_mean[ir, l] = acc / n_here
                tot_abs = absorbed[0, l] - absorbed[1, l]
                rec_absorbed[ir, l] = tot_abs
                inj = injected[0, l] - injected[1, l]
                rec_residual[ir, l] = (acc + tot_abs - inj) / inj if inj != 0.0 else acc + tot_abs
            if bad:
                return STATUS_NONFINITE, t
            ir += 1
    if swapped:
        nxt[:] = w  # hand the deepest layer back in the caller's ``w``
    return STATUS_OK, depth_max


@njit
def paired_runs(targets, n_active, sink):
    """Runs of N = 4 beads along which targets (0, 1) and (2, 3) chain (see
    :func:`_scatter4_paired`), per parity: ``runs`` ``(P, n + 1, 4)`` int64 with ``[p, 0, 0]``
    the number of runs (0 when the layer is not worth it: runs shorter than 4 beads on average)
    and ``[p, 1 + k]`` = ``(start, stop, store_a, store_b)``; ``init`` ``(P, n + 2)`` with
    ``[p, 0]`` the number of rows below to initialise (to ``w0``, the wall to 0) and the rows.

    A stream *stores* its interior beads when, in the loop's order, none of them has been
    touched before (then it writes ``w0`` too); every other row is initialised and added to."""
    n_par = targets.shape[0]
    runs = np.zeros((n_par, targets.shape[1] + 1, 4), dtype=np.int64)
    init = np.zeros((n_par, sink + 2), dtype=np.int64)
    if targets.shape[2] != 4:
        return runs, init
    for p in range(n_par):
        n = n_active[p]
        n_dst = n_active[(p + 1) % n_par]
        k = 0
        start = 0
        for j in range(1, n + 1):
            if (j == n or targets[p, j, 0] != targets[p, j - 1, 1]
                    or targets[p, j, 2] != targets[p, j - 1, 3]):
                runs[p, 1 + k, 0] = start
                runs[p, 1 + k, 1] = j
                k += 1
                start = j
        if n < 1 or 4 * k > n:
            continue
        runs[p, 0, 0] = k
        touched = np.zeros(sink + 1, dtype=np.bool_)
        needs = np.zeros(sink + 1, dtype=np.bool_)
        stamp = np.zeros(sink + 1, dtype=np.int64)
        for r in range(k):
            j0 = runs[p, 1 + r, 0]
            j1 = runs[p, 1 + r, 1]
            edges = (targets[p, j0, 0], targets[p, j0, 2], targets[p, j1 - 1, 1], targets[p, j1 - 1, 3])
            for x in range(2):  # stream A: target 0, stream B: target 2
                for j in range(j0 + 1, j1):  # stamp the other stream's interior beads
                    stamp[targets[p, j, 2 - 2 * x]] = 2 * r + x + 1
                ok = True
                for j in range(j0 + 1, j1):
                    d = targets[p, j, 2 * x]
                    if (d >= n_dst or touched[d] or stamp[d] == 2 * r + x + 1 or d == edges[0]
                            or d == edges[1] or d == edges[2] or d == edges[3]):
                        ok = False
                        break
                runs[p, 1 + r, 2 + x] = 1 if ok else 0
            # mark in the loop's order: first shares, interiors, last shares
            for e in (edges[0], edges[1]):
                if not touched[e]:
                    needs[e] = True
                    touched[e] = True
            for j in range(j0 + 1, j1):
                for x in range(2):
                    d = targets[p, j, 2 * x]
                    if runs[p, 1 + r, 2 + x] == 0 and not touched[d]:
                        needs[d] = True
                    touched[d] = True
            for e in (edges[2], edges[3]):
                if not touched[e]:
                    needs[e] = True
                    touched[e] = True
        m = 0
        for i in range(n_dst):
            if needs[i] or not touched[i]:
                init[p, 1 + m] = i
                m += 1
        init[p, 1 + m] = sink
        init[p, 0] = m + 1
    return runs, init


@njit
def chained_parities(targets, n_active, sink):
    """Which parities take the carry loop of :func:`_scatter2_chained`, as ``(P, n + 2)`` int64
    rows: ``row[0]`` is 1 if, for that parity, ``N = 2`` and every bead ``j >= 1``'s first target
    equals bead ``j - 1``'s second, these targets being distinct lattice beads (the chain,
    periodic or walled); ``row[1]`` counts the rows that loop does not store, listed from
    ``row[2]`` on (the remaining beads below and the wall, which the caller initialises)."""
    n_par = targets.shape[0]
    out = np.zeros((n_par, sink + 3), dtype=np.int64)
    if targets.shape[2] != 2:
        return out
    for p in range(n_par):
        n = n_active[p]
        n_dst = n_active[(p + 1) % n_par]
        stored = np.zeros(sink + 1, dtype=np.bool_)
        ok = n >= 2
        for j in range(1, n):
            t = targets[p, j, 0]
            if t != targets[p, j - 1, 1] or t >= n_dst or stored[t]:
                ok = False
                break
            stored[t] = True
        if not ok:
            continue
        out[p, 0] = 1
        k = 0
        for i in range(n_dst):
            if not stored[i]:
                out[p, 2 + k] = i
                k += 1
        out[p, 2 + k] = sink
        out[p, 1] = k + 1
    return out


@njit(inline="always")
def _init_rows(nxt, rows, w0):
    """Set the rows a carry loop does not store: ``rows[0]`` of them, listed from ``rows[1]`` on;
    beads below get ``w0``, the wall row 0."""
    sink = nxt.shape[0] // BLOCK - 1
    for k in range(rows[0]):
        r = rows[1 + k]
        v = 0.0 if r == sink else w0
        rb = U64(r) * UB
        for l0 in range(BLOCK):
            nxt[rb + U64(l0)] = v


def _chain_scatter(N, chain, runs, w, nxt, q, targets, p, n_src, n_dst, w0, s, dist, alpha, lg):  # pragma: no cover
    raise NotImplementedError


@overload(_chain_scatter)
def _chain_scatter_impl(N, chain, runs, w, nxt, q, targets, p, n_src, n_dst, w0, s, dist, alpha, lg):
    if not (isinstance(N, types.IntegerLiteral) and isinstance(dist, types.IntegerLiteral)):
        return None  # Numba retries with the literal types
    if N.literal_value == 4:
        def paired(N, chain, runs, w, nxt, q, targets, p, n_src, n_dst, w0, s, dist, alpha, lg):
            r, init = runs
            if r[0, 0] == 0:
                return False
            _init_rows(nxt, init, w0)
            _scatter4_paired(w, nxt, targets, p, r, s, dist, alpha, lg, q, w0)
            return True
        return paired
    if N.literal_value != 2:
        def no(N, chain, runs, w, nxt, q, targets, p, n_src, n_dst, w0, s, dist, alpha, lg):
            return False
        return no

    def impl(N, chain, runs, w, nxt, q, targets, p, n_src, n_dst, w0, s, dist, alpha, lg):
        if chain[0] == 0:
            return False
        _init_rows(nxt, chain[1:], w0)
        _scatter2_chained(w, nxt, targets, p, n_src, s, dist, alpha, lg, q, w0)
        return True

    return impl


@njit
def _accumulate_window(w, n_here, sw, cw, sw2, cw2):
    """Kahan-add ``w`` and ``w^2`` of one layer into the window sums (flat, ``n_here B``)."""
    for i0 in range(n_here * BLOCK):
        i = U64(i0)
        x = np.float64(w[i])
        y = x - cw[i]
        z = sw[i] + y
        cw[i] = (z - sw[i]) - y
        sw[i] = z
        y = x * x - cw2[i]
        z = sw2[i] + y
        cw2[i] = (z - sw2[i]) - y
        sw2[i] = z


@njit(inline="always")
def _kahan_add(acc, l, x):
    y = x - acc[1, l]
    z = acc[0, l] + y
    acc[1, l] = (z - acc[0, l]) - y
    acc[0, l] = z

