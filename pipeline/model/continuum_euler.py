"""The compiled real-space Euler scheme of :mod:`pipeline.model.continuum` (multiplicative and
conserved noise): its own module so that the continuum's planning and exact methods load no
compiler."""

from __future__ import annotations

import math

import numpy as np

from . import numba_env  # sets the CPU target before numba loads

numba_env.harden_cache()  # a corrupt on-disk cache recompiles

from numba import njit

from .streams import xoshiro_step


@njit(inline="always")
def _xo_bits(S, r):
    """One xoshiro256+ step of realisation ``r``'s state ``S[r]``: the raw 64-bit output."""
    result, s0, s1, s2, s3 = xoshiro_step(S[r, 0], S[r, 1], S[r, 2], S[r, 3])
    S[r, 0], S[r, 1], S[r, 2], S[r, 3] = s0, s1, s2, s3
    return result


@njit(cache=True, nogil=True)
def euler_segment(W, S, indptr, indices, data, src, sig, conserved, bi, bj, steps, dt):
    """``steps`` Ito Euler steps of ``dt`` for every realisation (rows of ``W``, in place):
    ``w += dt (src - A w) + kick``, ``kick_i = sig w_i sqrt(dt) z_i`` (multiplicative) or the
    bond transfers ``J_b = sig w_b sqrt(dt) z_b`` moved from ``bi`` to ``bj`` (conserved).

    ``z = +-1`` with probability 1/2 each (the simplified weak Euler scheme, Kloeden & Platen
    1992 sec. 14.1: the two-point increments match the Gaussian's first moments, so the weak
    order stays 1), 32 signs from the upper half of each generator output.  A multiplicative
    step ``w (1 +- sig sqrt(dt))`` then never turns a weight negative while ``sig sqrt(dt) < 1``.
    """
    R, n = W.shape
    sq = math.sqrt(dt)
    nz = bi.size if conserved else n
    z = np.empty(nz)
    new = np.empty(n)
    for r in range(R):
        w = W[r]
        for _ in range(steps):
            for k0 in range(0, nz, 32):
                bits = _xo_bits(S, r) >> np.uint64(32)
                for k in range(k0, min(k0 + 32, nz)):
                    z[k] = 1.0 if (bits & np.uint64(1)) else -1.0
                    bits >>= np.uint64(1)
            for i in range(n):
                acc = 0.0
                for k in range(indptr[i], indptr[i + 1]):
                    acc += data[k] * w[indices[k]]
                new[i] = w[i] + dt * (src - acc)
            if conserved:
                for b in range(nz):
                    i, j = bi[b], bj[b]
                    wj = w[j] if j < n else 0.0
                    J = sig * 0.5 * (w[i] + wj) * sq * z[b]
                    new[i] -= J
                    if j < n:
                        new[j] += J
            else:
                for i in range(n):
                    new[i] += sig * w[i] * sq * z[i]
            for i in range(n):
                w[i] = new[i]
