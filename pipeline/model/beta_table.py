"""Tables for drawing Beta and Dirichlet fractions by inversion, with a stated error bound.

A Beta(a, b) variate is ``X = Q(U)``, ``Q`` the quantile function and ``U`` uniform.  The kernel
reads ``log2 Q`` from a piecewise-polynomial table and exponentiates (no logarithm, no rejection,
so the draw vectorises across realisations); this module builds the tables (with SciPy's
``betaincinv``) and measures how far the law they give is from Beta(a, b).

Layout of one table (float64, flat)::

    [u_split, right_offset, 0 ...]  (HEADER numbers)
    left side : 2 halves x OCTAVES x SUB cells x NC coefficients
    right side: the same for Beta(b, a)  (absent when a == b: right_offset == 0 reads the left)

A uniform ``u`` below ``u_split`` (the CDF at 1/2, kept in [1/4, 3/4]) is the *left* side:
``v = u``, ``X = 2^y``; above it the *right* side: ``v = 1 - u``, ``1 - X = 2^y`` from the table of
Beta(b, a) (since ``1 - X ~ Beta(b, a)``), so the small one of ``X`` and ``1 - X`` is always the
one computed, to full relative precision, however close to 0 it is.  Within a side of split
``s``: ``z = v`` for ``v <= s/2`` (first half) and ``z = s - v`` above (second half: near the
split, where the quantile turns from a power law into a straight line); ``z`` is clamped to
``>= 2^-(OCTAVES + 1)``.  ``z`` in ``[2^(-e-2), 2^(-e-1))`` is octave ``e``; its mantissa's top
``SUB_BITS`` bits pick the cell and the rest is ``t`` in ``[0, 1)``; the cell's polynomial in
``x = 2t - 1`` (degree ``NC - 1``, interpolating ``log2 Q`` at Chebyshev nodes) gives ``y``.
In the power-law tail ``log2 Q(v) = (ln v + ln a + ln B(a, b)) / (a ln 2)`` to relative
``O(Q)``; it is used where it says ``Q < 2^-100`` (SciPy's inverse stops at the smallest normal).

Error bound.  The kernel's ``u`` has 32 random bits, ``u = (k + 1/2) 2^-32``, so its CDF is within
``2^-33`` of uniform; the clamp moves at most ``2^-(OCTAVES + 1)`` of probability per side and half;
the table's own error ``max |F(X) - u|`` is measured by :func:`cdf_error` (tests: below
``TABLE_ERROR_BOUND`` for Dirichlet alpha from 1e-3 to 1e3).  The law of the fractions is thus
within ``2^-33 + 4 2^-(OCTAVES+1) + TABLE_ERROR_BOUND < 1e-9`` of the exact one in CDF (Kolmogorov)
distance, before the final rounding to float64 (values below ``2^-1022`` are returned as 0).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy import special

OCTAVES = 33
SUB_BITS = 4
SUB = 1 << SUB_BITS
NC = 5  # coefficients: degree-4 polynomials
HEADER = 8
HALF = OCTAVES * SUB * NC
SIDE = 2 * HALF
Z_MIN = 2.0 ** -(OCTAVES + 1)
TABLE_ERROR_BOUND = 2e-10
"""What the tests require of :func:`cdf_error` for every table the kernel uses."""
U_BITS = 32
KOLMOGOROV_BOUND = 2.0 ** -(U_BITS + 1) + 4 * Z_MIN + TABLE_ERROR_BOUND
"""Bound on the CDF distance between a drawn fraction's law and Beta(a, b) (see the module text)."""

_LN2 = float(np.log(2.0))
_NODES = 0.5 * (1.0 - np.cos(np.pi * (np.arange(NC) + 0.5) / NC))  # Chebyshev nodes on [0, 1]


def u_split(a: float, b: float) -> float:
    """The uniform at which the left side ends: ``F(1/2)``, kept in [1/4, 3/4] (exactly 1/2 when
    ``a == b``, so that both sides are the same table)."""
    if a == b:
        return 0.5
    return float(np.clip(special.betainc(a, b, 0.5), 0.25, 0.75))


def log2_quantile(a: float, b: float, v: np.ndarray) -> np.ndarray:
    """``log2 Q(v)`` of Beta(a, b), also where ``Q(v)`` underflows float64."""
    v = np.asarray(v, dtype=float)
    with np.errstate(divide="ignore", invalid="ignore"):
        tail = (np.log(v) + np.log(a) + special.betaln(a, b)) / (a * _LN2)
        direct = np.log2(special.betaincinv(a, b, v))
    return np.where(tail < -100.0, tail, direct)


def cdf_of_log2(a: float, b: float, y: np.ndarray) -> np.ndarray:
    """``F(2^y)`` of Beta(a, b), also where ``2^y`` underflows float64."""
    y = np.asarray(y, dtype=float)
    with np.errstate(over="ignore", under="ignore"):
        tail = np.exp(a * y * _LN2 - np.log(a) - special.betaln(a, b))
    direct = special.betainc(a, b, np.exp2(np.maximum(y, -1000.0)))
    return np.where(y < -100.0, tail, direct)


def _cell_z(t: np.ndarray) -> np.ndarray:
    """``z`` of every (octave, cell) at local coordinates ``t``: shape ``(OCTAVES * SUB, len(t))``."""
    e = np.arange(OCTAVES)[:, None, None]
    j = np.arange(SUB)[None, :, None]
    return ((1.0 + (j + t) / SUB) * 2.0 ** (-e - 2)).reshape(OCTAVES * SUB, -1)


def _half_v(z: np.ndarray, s: float, half: int) -> np.ndarray:
    # cells beyond the half's end are never read: clip them inside (0, s) so every node is finite
    z = np.minimum(z, 0.999 * s)
    return z if half == 0 else s - z


def _side(a: float, b: float, s: float) -> np.ndarray:
    V = np.vander(2.0 * _NODES - 1.0, NC, increasing=True)
    z = _cell_z(_NODES)
    halves = [np.linalg.solve(V, log2_quantile(a, b, _half_v(z, s, h)).T).T for h in (0, 1)]
    return np.concatenate(halves).ravel()


@lru_cache(maxsize=64)
def beta_table(a: float, b: float) -> np.ndarray:
    """The kernel's table for Beta(a, b) (layout in the module docstring); read-only."""
    us = u_split(a, b)
    left = _side(a, b, us)
    right = None if a == b else _side(b, a, 1.0 - us)
    head = np.zeros(HEADER)
    head[0] = us
    head[1] = 0.0 if right is None else HEADER + SIDE
    parts = [head, left] + ([] if right is None else [right])
    table = np.concatenate(parts)
    table.flags.writeable = False
    return table


def dirichlet_betas(N: int, alpha: float) -> tuple[tuple[float, float], ...]:
    """The Beta laws the kernel composes a symmetric Dirichlet(alpha) split from (N = 2, 3, 4):
    ``N = 2``: ``q1 ~ B(a, a)``; ``N = 3``: ``q1 ~ B(a, 2a)``, ``(q2, q3) = (1 - q1) (x, 1 - x)``
    with ``x ~ B(a, a)``; ``N = 4``: ``s ~ B(2a, 2a)``, ``(q1, q2) = s (x, 1 - x)``,
    ``(q3, q4) = (1 - s)(y, 1 - y)``, ``x, y ~ B(a, a)`` (the aggregation property of the Dirichlet
    law: sums of its components are Dirichlet with summed parameters, independent of the splits
    within)."""
    if N == 2:
        return ((alpha, alpha),)
    if N == 3:
        return ((alpha, 2.0 * alpha), (alpha, alpha))
    if N == 4:
        return ((2.0 * alpha, 2.0 * alpha), (alpha, alpha))
    raise ValueError(f"the Dirichlet tables serve N = 2, 3, 4, not N = {N}")


def dirichlet_tables(N: int, alpha: float) -> np.ndarray:
    """The tables of :func:`dirichlet_betas` back to back (the second starts at ``table[2]`` of the
    first, an offset in numbers), as the kernel reads them."""
    tables = [beta_table(a, b) for a, b in dirichlet_betas(N, float(alpha))]
    out = np.concatenate(tables)
    out[2] = tables[0].size if len(tables) > 1 else 0.0
    return out


def _evaluate(coef: np.ndarray, x: np.ndarray) -> np.ndarray:
    c = coef.reshape(-1, NC)
    return sum(c[:, i:i + 1] * x[None, :] ** i for i in range(NC))


def cdf_error(a: float, b: float, *, table: np.ndarray | None = None, points: int = 21) -> float:
    """``max |F(X(u)) - u|`` over ``points`` values of ``t`` in every cell a draw can reach, both
    sides and halves, with ``F`` evaluated in log space (:func:`cdf_of_log2`): the Kolmogorov
    distance between the table's law (before rounding ``X`` to float64) and Beta(a, b), up to the
    variation of the error within a cell between the points."""
    table = beta_table(a, b) if table is None else table
    us = float(table[0])
    t = (np.arange(points) + 0.5) / points
    z = _cell_z(t)
    x = 2.0 * t - 1.0
    worst = 0.0
    right = int(table[1]) or HEADER
    for start, (aa, bb, s) in ((HEADER, (a, b, us)), (right, (b, a, 1.0 - us))):
        for h in (0, 1):
            coef = table[start + h * HALF:start + (h + 1) * HALF]
            used = ((z <= s / 2) if h == 0 else (z < s / 2)) & (z >= Z_MIN)
            err = np.abs(cdf_of_log2(aa, bb, _evaluate(coef, x)) - _half_v(z, s, h))
            if used.any():
                worst = max(worst, float(err[used].max()))
    return worst
