"""The compiled loops of :mod:`pipeline.model.exact`: the covariance march's layer steps
(general, by shifts, two layers per pass), the separable and symmetric solves' helpers and the
periodic chain's circulant march.  Their own module, so that planning a sweep (which asks
:mod:`~pipeline.model.exact` what it can do and at what cost) loads no compiler."""

from __future__ import annotations

import numpy as np

from . import numba_env  # sets the CPU target before numba loads

numba_env.harden_cache()  # a corrupt on-disk cache recompiles

from numba import njit


@njit(cache=True)
def _gather_rows(K, src, inv_n, out):
    """``out[i, :] = inv_n * sum_k K[src[i, k], :]`` (``src = -1``: none): one side of ``A K A^T``."""
    n = K.shape[1]
    for i in range(out.shape[0]):
        row = out[i]
        for c in range(n):
            row[c] = 0.0
        for k in range(src.shape[1]):
            a = src[i, k]
            if a >= 0:
                ka = K[a]
                for c in range(n):
                    row[c] += ka[c]
        for c in range(n):
            row[c] *= inv_n


@njit(cache=True)
def _transpose(X, out):
    """Blocked transpose (cache-friendly) of ``X`` into ``out``."""
    r, c = X.shape
    bs = 32
    for i0 in range(0, r, bs):
        for j0 in range(0, c, bs):
            for i in range(i0, min(i0 + bs, r)):
                for j in range(j0, min(j0 + bs, c)):
                    out[j, i] = X[i, j]


@njit(cache=True)
def covariance_step(K, m, src, inv_n, pj, pa, pb, pw, out, scratch, scratch_t):
    """One layer of the centred recursion: ``out = A K A^T + sum_j (K_jj + m_j^2) D_j``
    (``A`` by its source table ``src``; ``D_j`` by the entries ``(pa, pb, pw)`` of bead ``pj``)."""
    _gather_rows(K, src, inv_n, scratch)  # A K   (n' x n)
    _transpose(scratch, scratch_t)        # (A K)^T
    _gather_rows(scratch_t, src, inv_n, out)  # A (A K)^T = A K A^T
    n = out.shape[0]
    for i in range(n):
        for k in range(i + 1, n):
            x = 0.5 * (out[i, k] + out[k, i])
            out[i, k] = x
            out[k, i] = x
    for e in range(pj.shape[0]):
        j = pj[e]
        out[pa[e], pb[e]] += pw[e] * (K[j, j] + m[j] * m[j])


@njit(cache=True)
def shift_march(K, K_next, m, m_next, offsets, pj, pa, pb, pw, n_pairs, pad, n, w0, inv_n, p0, layers):
    """``layers`` layers of the centred recursion (eq. in the module doc) on a lattice whose bead
    ``k`` rests on the beads ``k + offsets[p, s]`` that exist (:func:`.exact.shift_offsets`: chain3 with
    walls; the chain, two sources on one side, goes by :func:`shift_march_pairs`).

    ``K``, ``m``: the covariance and mean inside a zero border of width ``pad`` (shape
    ``(n + 2 pad,) * 2``, ``(n + 2 pad,)``), so a source beyond the wall reads 0 and every read is
    contiguous.  ``A K A^T`` is summed as ``sum_s T_ss + sum_{s<s'} (T_ss' + T_s's)`` with
    ``T_ss'[i, k] = K[i + o_s, k + o_s']``: each pair is transposed into itself, so a symmetric
    ``K`` gives an exactly symmetric result with no symmetrising pass.  The noise entries of parity
    ``p`` are the first ``n_pairs[p]`` of ``pj[p], pa[p], pb[p], pw[p]``.  Returns the buffers
    holding the result (the others are scratch)."""
    S = offsets.shape[1]
    inv_n2 = inv_n * inv_n
    for t in range(layers):
        p = (p0 + t) % offsets.shape[0]
        for i in range(n):
            # views: indices known non-negative, so the loops vectorise (no wraparound test)
            o = K_next[pad + i, pad:pad + n]
            for k in range(n):
                o[k] = 0.0
            for s in range(S):
                row = K[pad + i + offsets[p, s]]
                a = row[pad + offsets[p, s]:pad + offsets[p, s] + n]
                for k in range(n):
                    o[k] += a[k]
                for s2 in range(s + 1, S):
                    b = row[pad + offsets[p, s2]:pad + offsets[p, s2] + n]
                    c = K[pad + i + offsets[p, s2], pad + offsets[p, s]:pad + offsets[p, s] + n]
                    for k in range(n):
                        o[k] += b[k] + c[k]
            for k in range(n):
                o[k] *= inv_n2
        for e in range(n_pairs[p]):
            j = pad + pj[p, e]
            K_next[pad + pa[p, e], pad + pb[p, e]] += pw[p, e] * (K[j, j] + m[j] * m[j])
        for k in range(n):
            acc = 0.0
            for s in range(S):
                acc += m[pad + k + offsets[p, s]]
            m_next[pad + k] = w0 + inv_n * acc
        K, K_next = K_next, K
        m, m_next = m_next, m
    return K, K_next, m, m_next


@njit(cache=True)
def shift_march_in_place(K, m, m_next, diag, row, offsets, pj, pa, pb, pw, n_pairs, pad, n, w0, inv_n, p0,
                          layers):
    """:func:`shift_march` for two sources on one side (``offsets[p]`` both <= 0 or both >= 0:
    the chain), overwriting ``K``: row ``i`` reads rows ``i + o`` only, so rows taken in the order
    that leaves those unread until then (descending for ``o <= 0``) need one buffer, half the
    memory traffic (L = 400 then fits a core's L2 cache).  ``diag``, ``row``: scratch of ``n``.
    Same sums in the same order as :func:`shift_march`: bit-identical results."""
    inv_n2 = inv_n * inv_n
    width = n + 2 * pad
    Kf = K.reshape(-1)
    U = np.uint64
    for t in range(layers):
        p = (p0 + t) % offsets.shape[0]
        o0, o1 = offsets[p, 0], offsets[p, 1]
        lo0, lo1 = pad + o0, pad + o1
        down = o1 <= 0
        for j in range(n):
            diag[j] = K[pad + j, pad + j]
        for r in range(n):
            i = n - 1 - r if down else r
            s0, s1 = (pad + i + o0) * width + pad, (pad + i + o1) * width + pad
            _combine(row, U(0), Kf, U(s0 + o0), U(s0 + o1), U(s1 + o0), U(s1 + o1), U(0), U(n), inv_n2)
            o = K[pad + i, pad:pad + n]
            for k in range(n):
                o[k] = row[k]
        for e in range(n_pairs[p]):
            j = pj[p, e]
            K[pad + pa[p, e], pad + pb[p, e]] += pw[p, e] * (diag[j] + m[pad + j] * m[pad + j])
        for k in range(n):
            m_next[pad + k] = w0 + inv_n * (m[lo0 + k] + m[lo1 + k])
        m, m_next = m_next, m
    return m


@njit(cache=True, inline="always")
def _combine(dst, at, src, b00, b01, b10, b11, lo, hi, scale):
    """``dst[at + k] = ((src[b00 + k] + (src[b01 + k] + src[b10 + k])) + src[b11 + k]) * scale`` for
    ``k`` in ``[lo, hi)``: one row of ``A K A^T`` on flat arrays.  Every index is unsigned (no
    negative index to wrap: the loop vectorises) and no view is made per row (a view per operand
    and row cost ~50 ns a row: 12 % of the march at L = 400, 30 % at L = 50)."""
    for k in range(lo, hi):
        dst[at + k] = ((src[b00 + k] + (src[b01 + k] + src[b10 + k])) + src[b11 + k]) * scale


@njit(cache=True)
def shift_march_pairs(K, m, m1, m2, diag0, diag1, ring, offsets, row_start, pj, pb, pw, pad, n, w0, inv_n, p0,
                       pairs):
    """Two layers per pass of :func:`shift_march_in_place` (the chain: parity ``p0``'s sources
    on one side, the next parity's on the other): each row of the first layer is made, with its
    noise, in a ring of two rows as the second layer's row that needs it is; ``K`` is read and
    written once per two layers.  ``K`` is symmetric, so only one triangle is made: with the rows
    taken in direction ``d`` (+1: ascending), row ``i``'s columns from ``i`` on in direction ``d``
    (the upper triangle for +1, the lower for -1; half the work).  Every entry read lies in that
    triangle but ``(x, x + 1)``-type ones beside the diagonal, whose twin across it is read instead
    (bit-identical: ``K`` is exactly symmetric).  On return only that triangle of ``K`` holds the
    result (:func:`mirror_triangle` completes it).  Noise entries by row, of that triangle only: those of
    row ``r`` at parity ``p`` are ``row_start[p, r] .. row_start[p, r + 1]`` of ``pj[p], pb[p],
    pw[p]`` (sorted stably by row).  The same sums in the same order as two single layers:
    bit-identical results.  ``K`` and ``ring`` are read through flat views, row ``x``'s column
    ``y`` (padded indices) at ``x * width + y``."""
    inv_n2 = inv_n * inv_n
    P = offsets.shape[0]
    width = n + 2 * pad
    Kf, Rf = K.reshape(-1), ring.reshape(-1)
    U = np.uint64
    for t in range(pairs):
        p1, p2 = (p0 + 2 * t) % P, (p0 + 2 * t + 1) % P
        a0, a1 = offsets[p1, 0], offsets[p1, 1]
        b0, b1 = offsets[p2, 0], offsets[p2, 1]
        d = 1 if a1 <= 0 else -1  # the direction in which rows of K are no longer read
        for k in range(n):
            diag0[k] = K[pad + k, pad + k]
            m1[pad + k] = w0 + inv_n * (m[pad + k + a0] + m[pad + k + a1])
        for k in range(n):
            m2[pad + k] = w0 + inv_n * (m1[pad + k + b0] + m1[pad + k + b1])
        for idx in range(-1, n):
            i = idx if d == 1 else n - 1 - idx
            r = i + d  # the first layer's row made now
            slot = ((idx + 1) % 2) * width + pad  # its ring slot (column 0)
            if 0 <= r < n:
                s0 = (pad + r + a0) * width + pad  # rows r + a0, r + a1 of K (column 0)
                s1 = (pad + r + a1) * width + pad
                lo, hi = (r + 1, n) if d == 1 else (0, r)
                _combine(Rf, U(slot), Kf, U(s0 + a0), U(s0 + a1), U(s1 + a0), U(s1 + a1), U(lo), U(hi), inv_n2)
                # (r + a0, r + a1) and its twin: one of them in the triangle kept
                x, y = (min(r + a0, r + a1), max(r + a0, r + a1)) if d == 1 else \
                    (max(r + a0, r + a1), min(r + a0, r + a1))
                v = K[pad + x, pad + y]
                Rf[slot + r] = ((Kf[s0 + a0 + r] + (v + v)) + Kf[s1 + a1 + r]) * inv_n2
                for e in range(row_start[p1, r], row_start[p1, r + 1]):
                    j = pj[p1, e]
                    Rf[slot + pb[p1, e]] += pw[p1, e] * (diag0[j] + m[pad + j] * m[pad + j])
                diag1[r] = Rf[slot + r]
            else:
                for k in range(slot - pad, slot - pad + width):
                    Rf[k] = 0.0
            if idx < 0:
                continue
            # rows i + b0, i + b1 of the first layer are rows i and i + d: the two ring slots
            here = (idx % 2) * width + pad
            q0 = here if b0 == 0 else slot
            q1 = here if b1 == 0 else slot
            at = (pad + i) * width + pad
            lo, hi = (i + 1, n) if d == 1 else (0, i)
            _combine(Kf, U(at), Rf, U(q0 + b0), U(q0 + b1), U(q1 + b0), U(q1 + b1), U(lo), U(hi), inv_n2)
            v = Rf[here + i + d]  # (i, i + d) of the first layer, the twin of (i + d, i)
            Kf[at + i] = ((Rf[q0 + b0 + i] + (v + v)) + Rf[q1 + b1 + i]) * inv_n2
            for e in range(row_start[p2, i], row_start[p2, i + 1]):
                j = pj[p2, e]
                Kf[at + pb[p2, e]] += pw[p2, e] * (diag1[j] + m1[pad + j] * m1[pad + j])
        m, m2 = m2, m
    return m


@njit(cache=True)
def mirror_triangle(K, pad, n, upper):
    """Complete a symmetric ``K`` (padded by ``pad``) from its upper (``upper``) or lower triangle."""
    for i in range(n):
        for k in range(i + 1, n):
            if upper:
                K[pad + k, pad + i] = K[pad + i, pad + k]
            else:
                K[pad + i, pad + k] = K[pad + k, pad + i]

@njit(cache=True, nogil=True)
def divide_by_one_minus_outer(Y, lam):
    """``Y /= 1 - lam lam^T`` in place (the solve of ``(I - T) K = R`` in the eigenbasis of ``B``)."""
    n = lam.size
    for a in range(n):
        la = lam[a]
        for b in range(n):
            Y[a, b] /= 1.0 - la * lam[b]


@njit(cache=True, nogil=True)
def symmetrise(K):
    """``K <- (K + K^T) / 2`` in place, in tiles (no second ``n x n`` array)."""
    n = K.shape[0]
    tile = 64
    for i0 in range(0, n, tile):
        for j0 in range(i0, n, tile):
            for i in range(i0, min(i0 + tile, n)):
                for j in range(max(j0, i + 1), min(j0 + tile, n)):
                    x = 0.5 * (K[i, j] + K[j, i])
                    K[i, j] = x
                    K[j, i] = x

@njit(cache=True)
def circulant_march(gain, noise, w0, n, t_stop, record, out):
    """March the symbol ``k`` of the circulant covariance: ``k' = |a_p|^2 k + (K_jj + m^2) s_p``
    (``gain[p]``, ``noise[p]``), ``K_jj = mean(k)``, ``m = w0 (t + 1)``; ``out[i] = K_jj`` at
    depth ``record[i]`` (ascending)."""
    P = gain.shape[0]
    M = gain.shape[1]
    k = np.zeros(M)
    i = 0
    for t in range(t_stop + 1):
        c0 = 0.0
        for l in range(M):
            c0 += k[l]
        c0 /= M
        while i < record.shape[0] and record[i] == t:
            out[i] = c0
            i += 1
        if t == t_stop:
            break
        m = w0 * (t + 1.0)
        src = c0 + m * m
        g = gain[t % P]
        s = noise[t % P]
        for l in range(M):
            k[l] = g[l] * k[l] + src * s[l]


@njit(cache=True, nogil=True)
def add_block(out, Kb, idx, val):
    """``out += C K_b C^T`` for the columns ``C`` given by row (:func:`.symmetry.rows`): ``O(n^2)``."""
    n, r = idx.shape
    for i in range(n):
        for s in range(r):
            vi = val[i, s]
            if vi == 0.0:
                continue
            row = Kb[idx[i, s]]
            for j in range(n):
                acc = 0.0
                for t in range(r):
                    acc += val[j, t] * row[idx[j, t]]
                out[i, j] += vi * acc
