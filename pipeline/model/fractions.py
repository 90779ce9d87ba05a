"""The fractions ``q_ij`` a bead passes to the ``N`` beads below (eq. 1), and the shares ``q_k w_j``
they make, for every q-distribution of ``qdist.py``, drawn from a lane's stream (``streams.py``).

A bead's ``N`` shares sum to its load up to one rounding per share (the last is ``w_j`` minus the
others, or, for uniform fractions, the spacings of cumulative shares), so the total weight is
conserved to rounding.

Dirichlet fractions (N = 2, 3, 4) are Beta draws by inversion, composed by the Dirichlet law's
aggregation property (:func:`beta_table.dirichlet_betas`): ``log2`` of the quantile is read from a
piecewise-polynomial table and exponentiated, so the lanes vectorise (no logarithm, no rejection);
the law is within ``beta_table.KOLMOGOROV_BOUND`` (< 1e-9) of the exact one in CDF distance.  They
are drawn for :data:`CHUNK_BEADS` beads at a time, on stack copies of the lanes' states
(:func:`_draw_dirichlet`).  Uniform and weak fractions at N = 8, 16 (box3, box4) are the spacings
of sorted unit draws, sorted by a comparator network (:func:`odd_even_network`; the loop is
``kernel._spacings_scatter``); other N and laws draw normalised Gamma variates (Marsaglia & Tsang,
scalar).
"""

from __future__ import annotations

from . import numba_env  # sets the CPU target before numba loads

numba_env.harden_cache()  # a corrupt on-disk cache recompiles; a change to any kernel file recompiles

import numpy as np
from numba import carray, njit, types
from numba.core import cgutils
from numba.extending import intrinsic, overload

from . import beta_table as _bt
from .qdist import DIRICHLET, FIXED, SINGULAR, TWO_VALUED, UNIFORM, WEAK
from .records import BLOCK
from .streams import U64, UB, bits_as_double, double_as_bits, next_bits, next_double, normal_pair, units2, units3

def stack_buffer(ty, size):
    """An intrinsic returning a pointer to ``size`` numbers of type ``ty`` on the calling
    function's stack.

    The lane loops that read a Dirichlet table gather from it at data-dependent addresses; LLVM
    vectorises such a loop only if it can prove that the loop's stores (generator states,
    fractions) do not alias the table, which it can for stack memory and not for two arrays
    passed in.  So the loop that draws works on stack copies (:func:`_draw_dirichlet`)."""

    @intrinsic
    def buffer(typingctx):
        def codegen(context, builder, signature, args):
            return cgutils.alloca_once(builder, context.get_value_type(ty),
                                       size=context.get_constant(types.intp, size))

        return types.CPointer(ty)(), codegen

    return buffer




# A *unit draw* is ``m = 1 + u`` in [1, 2): bits of a generator output placed in the mantissa under
# the exponent of 1.0, with the cell's midpoint bit set, so ``u = m - 1 = (k + 1/2) 2^-b`` exactly
# (``u`` and ``1 - u`` have the same law).  Two integer operations per uniform (a shift, and one

@njit
def _gamma_variates(s, l, alpha, N, lg, in_logs):
    """``N`` independent Gamma(alpha, 1) variates of lane ``l`` into ``lg[:N]`` (their logarithms
    if ``in_logs``, for tiny alpha where a variate underflows).  Marsaglia & Tsang (2000) for
    shape ``a = alpha >= 1``, else ``a = alpha + 1`` and the boost ``G(alpha) = G(a) U^(1/alpha)``;
    the normals come in pairs from :func:`normal_pair`, a spare kept for the next attempt."""
    a = alpha if alpha >= 1.0 else alpha + 1.0
    dd = a - 1.0 / 3.0
    c = 1.0 / np.sqrt(9.0 * dd)
    spare = 0.0
    have = False
    for k in range(N):
        while True:
            if have:
                x = spare
                have = False
            else:
                x, spare = normal_pair(s, l)
                have = True
            v = 1.0 + c * x
            if v <= 0.0:
                continue
            v = v * v * v
            u = 1.0 - next_double(s, l)
            x2 = x * x
            if u < 1.0 - 0.0331 * x2 * x2:  # the squeeze: no logarithm in ~98 % of draws
                break
            if np.log(u) < 0.5 * x2 + dd - dd * v + dd * np.log(v):
                break
        if in_logs:
            lg[k] = np.log(dd * v) + np.log(1.0 - next_double(s, l)) / alpha
        elif alpha < 1.0:
            lg[k] = dd * v * (1.0 - next_double(s, l)) ** (1.0 / alpha)
        else:
            lg[k] = dd * v


LOG_GAMMA_BELOW = 0.05
"""Shapes below this are drawn in logs (``U^(1/alpha)`` would underflow to 0)."""


@njit
def simplex_fractions(q, s, dist, alpha, N, lg):
    """Fill ``q[k B + l]`` (``k < N - 1``) with one bead's fractions, for every lane ``l``
    (uniform on the simplex as Dirichlet(1), from normalised exponential variates)."""
    # Only lattices with N > 4 come here (N = 2, 3, 4 have fused loops below, and uniform and weak
    # q at N = 8, 16 kernel._spacings_scatter).
    if dist == FIXED:
        for l0 in range((N - 1) * BLOCK):
            q[l0] = 1.0 / N
    elif dist == SINGULAR or dist == TWO_VALUED:
        p = 1.0 if dist == SINGULAR else alpha
        r = (1.0 - p) / (N - 1)
        for l0 in range(BLOCK):
            l = U64(l0)
            pick = min(int(next_double(s, l) * N), N - 1)
            for k in range(N - 1):
                q[U64(k) * UB + l] = p if k == pick else r
    elif dist == WEAK:
        c = (1.0 - alpha) / N
        for l0 in range(BLOCK):
            l = U64(l0)
            _dirichlet_lane(s, l, 1.0, N, lg)
            for k in range(N - 1):
                q[U64(k) * UB + l] = c + alpha * lg[k]
    else:
        # Dirichlet(alpha) (and uniform for N > 4): normalised Gamma variates.
        a = alpha if dist == DIRICHLET else 1.0
        for l0 in range(BLOCK):
            l = U64(l0)
            _dirichlet_lane(s, l, a, N, lg)
            for k in range(N - 1):
                q[U64(k) * UB + l] = lg[k]


@njit(inline="always")
def _dirichlet_lane(s, l, alpha, N, lg):
    """Dirichlet(alpha) fractions of one lane into ``lg[:N]`` (normalised Gamma variates; in logs
    for tiny alpha, so that the fractions never become 0/0)."""
    in_logs = alpha < LOG_GAMMA_BELOW
    _gamma_variates(s, l, alpha, N, lg, in_logs)
    if in_logs:
        m = -np.inf
        for k in range(N):
            m = max(m, lg[k])
        for k in range(N):
            lg[k] = np.exp(lg[k] - m)
    tot = 0.0
    for k in range(N):
        tot += lg[k]
    for k in range(N):
        lg[k] /= tot


# Fractions of one bead for lane ``l``: one small function per (distribution, N), each returning
# the first N - 1 fractions (the last share is the remainder; uniform N = 3, 4 have their own
# share functions below).  ``dist`` and ``N`` reach the kernel as compile-time literals
# (``numba.literally``), and :func:`bead_shares` resolves to one of these at compile time, so every
# combination compiles to its own branch-free, vectorisable loop (a run-time branch on ``dist``
# inside the lane loop would stop vectorisation).


@njit(inline="always")
def _uniform2(s, l, alpha, lg):
    return next_double(s, l)


@njit(inline="always")
def _fixed2(s, l, alpha, lg):
    return 0.5


@njit(inline="always")
def _singular2(s, l, alpha, lg):
    return np.float64(next_double(s, l) < 0.5)


@njit(inline="always")
def _dirichlet2(s, l, alpha, lg):
    return lg[l]


@njit(inline="always")
def _weak2(s, l, eps, lg):
    # q uniform on [(1 - e)/2, (1 + e)/2]
    return 0.5 * (1.0 - eps) + eps * next_double(s, l)


@njit(inline="always")
def _two_valued2(s, l, p, lg):
    # p or 1 - p, each with probability 1/2 (b p + (1 - b)(1 - p): exactly one of them)
    b = np.float64(next_double(s, l) < 0.5)
    return b * p + (1.0 - b) * (1.0 - p)


@njit(inline="always")
def _two_valued3(s, l, p, lg):
    pick = min(int(next_double(s, l) * 3.0), 2)
    r = 0.5 * (1.0 - p)
    b0, b1 = np.float64(pick == 0), np.float64(pick == 1)
    return b0 * p + (1.0 - b0) * r, b1 * p + (1.0 - b1) * r


@njit(inline="always")
def _two_valued4(s, l, p, lg):
    pick = min(int(next_double(s, l) * 4.0), 3)
    r = (1.0 - p) / 3.0
    b0, b1, b2 = np.float64(pick == 0), np.float64(pick == 1), np.float64(pick == 2)
    return b0 * p + (1.0 - b0) * r, b1 * p + (1.0 - b1) * r, b2 * p + (1.0 - b2) * r


@njit(inline="always")
def _fixed3(s, l, alpha, lg):
    return 1.0 / 3.0, 1.0 / 3.0


@njit(inline="always")
def _singular3(s, l, alpha, lg):
    pick = min(int(next_double(s, l) * 3.0), 2)
    return np.float64(pick == 0), np.float64(pick == 1)


@njit(inline="always")
def _dirichlet3(s, l, alpha, lg):
    return lg[l], lg[UB + l]


@njit(inline="always")
def _fixed4(s, l, alpha, lg):
    return 0.25, 0.25, 0.25


@njit(inline="always")
def _singular4(s, l, alpha, lg):
    pick = min(int(next_double(s, l) * 4.0), 3)
    return np.float64(pick == 0), np.float64(pick == 1), np.float64(pick == 2)


@njit(inline="always")
def _dirichlet4(s, l, alpha, lg):
    return lg[l], lg[UB + l], lg[U64(2) * UB + l]


# Dirichlet fractions by inversion (see beta_table.py): Beta draws ``X = 2^y``, ``y`` a degree-4
# polynomial read from the table, composed into the N fractions of a bead.  No logarithm and no
# rejection, so the lanes vectorise (the polynomial's coefficients are gathered).
_TWO_M32 = 2.0 ** -32
_T_LOW = U64((1 << (52 - _bt.SUB_BITS)) - 1)
_T_SCALE = 2.0 ** -(52 - _bt.SUB_BITS)
_SUB_MASK = U64(_bt.SUB - 1)
_EXP2 = [float(np.log(2.0) ** k / np.prod(np.arange(1, k + 1))) for k in range(14)]
(_E0, _E1, _E2, _E3, _E4, _E5, _E6, _E7, _E8, _E9, _E10, _E11, _E12, _E13) = _EXP2


@njit(inline="always", error_model="numpy")
def _exp2_nonpositive(y):
    """``2^y`` for ``y <= 0`` within 2 ulp (``y = n + f``, ``|f| <= 1/2``, Taylor series of degree
    13 in Estrin's form, truncation < 1e-17 relative); for ``y < -1022.5`` it returns 0."""
    y = y if y > -1100.0 else -1100.0
    n = np.floor(y + 0.5)
    f = y - n
    f2 = f * f
    f4 = f2 * f2
    p = ((_E0 + _E1 * f) + f2 * (_E2 + _E3 * f)) + f4 * ((_E4 + _E5 * f) + f2 * (_E6 + _E7 * f))
    p += (f4 * f4) * (((_E8 + _E9 * f) + f2 * (_E10 + _E11 * f)) + f4 * (_E12 + _E13 * f))
    k = np.int64(n)
    scale = bits_as_double(U64(k + 1023) << U64(52))
    return p * scale if k > -1023 else 0.0


@njit(inline="always", error_model="numpy")
def _beta_log2(tab, off, right, us, bits32):
    """``(left, y)`` of one Beta draw from the table at ``tab[off:]`` (split ``us``, right side at
    ``off + right``), the uniform being ``u = (bits32 + 1/2) 2^-32``: ``X = 2^y`` if ``left``
    (``u < us``) else ``1 - X = 2^y``; layout in beta_table.py."""
    u = (np.float64(bits32) + 0.5) * _TWO_M32
    left = u < us
    v = u if left else 1.0 - u
    sp = us if left else 1.0 - us
    first = v <= 0.5 * sp
    z = v if first else sp - v
    z = z if z > _bt.Z_MIN else _bt.Z_MIN
    bits = double_as_bits(z)
    e = U64(1021) - (bits >> U64(52))  # z in [2^(-e-2), 2^(-e-1))
    j = (bits >> U64(52 - _bt.SUB_BITS)) & _SUB_MASK
    x = 2.0 * (np.float64(bits & _T_LOW) * _T_SCALE) - 1.0
    half = U64(1) - U64(first)
    b = (U64(off + _bt.HEADER) + (U64(0) if left else right)
         + ((half * U64(_bt.OCTAVES) + e) * U64(_bt.SUB) + j) * U64(_bt.NC))
    x2 = x * x
    y = (tab[b] + x * tab[b + U64(1)]) + x2 * ((tab[b + U64(2)] + x * tab[b + U64(3)]) + x2 * tab[b + U64(4)])
    return left, y


@njit(inline="always", error_model="numpy")
def _beta_draw(tab, off, right, us, bits32):
    """One Beta draw ``(X, 1 - X)`` (:func:`_beta_log2`), the smaller of the two to full relative
    precision."""
    left, y = _beta_log2(tab, off, right, us, bits32)
    p = _exp2_nonpositive(y)
    q = p if left else 1.0 - p
    c = 1.0 - p if left else p
    return q, c


@njit(inline="always")
def _side_offset(tab, off):
    r = np.int64(tab[off + 1])
    return U64(r - _bt.HEADER) if r > 0 else U64(0)


# A change to the Dirichlet draws' law or to their use of a lane's stream must rename them:
# records.DIRICHLET_SAMPLER is part of a Dirichlet task's identity.
CHUNK_BEADS = 16
"""Beads whose Dirichlet fractions are drawn at once (the lanes' states are copied once per chunk)."""
_stack_states = stack_buffer(types.uint64, 4 * BLOCK)
_stack_fractions = stack_buffer(types.float64, CHUNK_BEADS * 3 * BLOCK)
CHUNK_COUNT_SLOT = 2 * 4 * BLOCK
_CHUNK = CHUNK_COUNT_SLOT + 8
FRACTIONS_HEAD = _CHUNK + CHUNK_BEADS * 3 * BLOCK
"""Numbers at the head of the kernel's Dirichlet array: two beads' fractions as the loops read
them (``[(slot N + k) B + l]``), the count of chunk beads used, and the chunk; the tables
(:func:`beta_table.dirichlet_tables`) follow."""


@njit(error_model="numpy", nogil=True)
def _draw_dirichlet(s, lg, N):
    """Dirichlet fractions of the next ``CHUNK_BEADS`` beads for every lane into the chunk of
    ``lg``, ``[_CHUNK + (b (N - 1) + k) B + l]``, from the tables at ``lg[FRACTIONS_HEAD:]`` (the
    compositions of :func:`beta_table.dirichlet_betas`; one generator output per Beta draw, its
    upper 32 bits).  The lanes work on stack copies of their states and fractions (see
    :func:`stack_buffer`), copied back at the end."""
    st = carray(_stack_states(), (4 * BLOCK,))
    fb = carray(_stack_fractions(), (CHUNK_BEADS * 3 * BLOCK,))
    for i in range(4 * BLOCK):
        st[i] = s[i]
    t0 = FRACTIONS_HEAD
    us0 = lg[t0]
    r0 = _side_offset(lg, t0)
    t1 = t0 + np.int64(lg[t0 + 2])
    us1 = lg[t1] if N > 2 else 0.5
    r1 = _side_offset(lg, t1) if N > 2 else U64(0)
    for bead in range(CHUNK_BEADS):
        base = U64(bead * (N - 1)) * UB
        if N == 2:
            for l0 in range(BLOCK):
                l = U64(l0)
                q, c = _beta_draw(lg, t0, r0, us0, next_bits(st, l) >> U64(32))
                fb[base + l] = q
        elif N == 3:
            for l0 in range(BLOCK):
                l = U64(l0)
                q, c = _beta_draw(lg, t0, r0, us0, next_bits(st, l) >> U64(32))
                x, xc = _beta_draw(lg, t1, r1, us1, next_bits(st, l) >> U64(32))
                fb[base + l] = q
                fb[base + UB + l] = c * x
        else:
            for l0 in range(BLOCK):
                l = U64(l0)
                a, ac = _beta_draw(lg, t0, r0, us0, next_bits(st, l) >> U64(32))
                x, xc = _beta_draw(lg, t1, r1, us1, next_bits(st, l) >> U64(32))
                y, yc = _beta_draw(lg, t1, r1, us1, next_bits(st, l) >> U64(32))
                fb[base + l] = a * x
                fb[base + UB + l] = a * xc
                fb[base + U64(2) * UB + l] = ac * y
    for i in range(CHUNK_BEADS * (N - 1) * BLOCK):
        lg[_CHUNK + i] = fb[i]
    for i in range(4 * BLOCK):
        s[i] = st[i]


@njit(nogil=True)
def _chunk_bead(s, lg, N):
    """Index in the chunk of the next bead's fractions, drawing a new chunk when it is used up."""
    k = np.int64(lg[CHUNK_COUNT_SLOT])
    if k >= CHUNK_BEADS:
        _draw_dirichlet(s, lg, N)
        k = 0
    lg[CHUNK_COUNT_SLOT] = k + 1
    return k


@njit(inline="always")
def _next_dirichlet(s, lg, N, slot):
    """The next bead's fractions into slot ``slot`` of ``lg``'s head."""
    src = _CHUNK + _chunk_bead(s, lg, N) * (N - 1) * BLOCK
    dst = slot * N * BLOCK
    for i in range((N - 1) * BLOCK):
        lg[dst + i] = lg[src + i]


def prepare_fractions(dist, N, s, alpha, lg, slot):  # pragma: no cover - resolved at compile time
    raise NotImplementedError


@overload(prepare_fractions, inline="always")
def _prepare_impl(dist, N, s, alpha, lg, slot):
    """Per-bead work before a lane loop: Dirichlet draws its fractions here, from the tables in
    ``lg`` into its head (:func:`_draw_dirichlet`); every other distribution draws in the loop."""
    if not isinstance(dist, types.IntegerLiteral) or not isinstance(N, types.IntegerLiteral):
        return None
    if dist.literal_value == DIRICHLET:
        n = N.literal_value
        return lambda dist, N, s, alpha, lg, slot: _next_dirichlet(s, lg, n, slot)
    return lambda dist, N, s, alpha, lg, slot: None


_FRACTIONS = {
    (UNIFORM, 2): _uniform2, (FIXED, 2): _fixed2, (SINGULAR, 2): _singular2, (DIRICHLET, 2): _dirichlet2,
    (WEAK, 2): _weak2, (TWO_VALUED, 2): _two_valued2,
    (FIXED, 3): _fixed3, (SINGULAR, 3): _singular3, (DIRICHLET, 3): _dirichlet3, (TWO_VALUED, 3): _two_valued3,
    (FIXED, 4): _fixed4, (SINGULAR, 4): _singular4, (DIRICHLET, 4): _dirichlet4, (TWO_VALUED, 4): _two_valued4,
}


def bead_shares(dist, N, s, l, alpha, lg, wj):  # pragma: no cover - resolved at compile time
    raise NotImplementedError


@njit
def compare_exchange(a, b):
    """``(min, max)`` of two unit draws from one comparison (draws are never NaN).  Left to
    LLVM to inline (a conditional expression inlined by Numba upsets its IR checks)."""
    k = a < b
    return (a if k else b), (b if k else a)


@njit(inline="always")
def _uniform_shares3(s, l, wj):
    # spacings of two sorted uniforms, from cumulative shares (one FMA each, see units2)
    a, b = units2(s, l)
    lo, hi = compare_exchange(a, b)
    c1 = lo * wj - wj
    c2 = hi * wj - wj
    return c1, c2 - c1, wj - c2


@njit(inline="always")
def _uniform_shares4(s, l, wj):
    # spacings of three sorted uniforms (three compare-exchanges), from cumulative shares
    a, b, c = units3(s, l)
    lo, hi = compare_exchange(a, b)
    x1, t = compare_exchange(lo, c)
    mid, top = compare_exchange(t, hi)
    c1 = x1 * wj - wj
    c2 = mid * wj - wj
    c3 = top * wj - wj
    return c1, c2 - c1, c3 - c2, wj - c3


@njit(inline="always")
def _weak_shares3(s, l, eps, wj):
    # (1 - e)/3 of the load to each, e of it split uniformly (the uniform spacings)
    u0, u1, u2 = _uniform_shares3(s, l, wj)
    c = (1.0 - eps) / 3.0 * wj
    a0 = c + eps * u0
    a1 = c + eps * u1
    return a0, a1, (wj - a0) - a1


@njit(inline="always")
def _weak_shares4(s, l, eps, wj):
    u0, u1, u2, u3 = _uniform_shares4(s, l, wj)
    c = 0.25 * (1.0 - eps) * wj
    a0 = c + eps * u0
    a1 = c + eps * u1
    a2 = c + eps * u2
    return a0, a1, a2, ((wj - a0) - a1) - a2


@overload(bead_shares, inline="always")
def _shares_impl(dist, N, s, l, alpha, lg, wj):
    """The ``N`` shares ``q_k w_j`` a bead passes on (lane ``l``), summing to ``w_j`` up to one
    rounding per share (eq. 2): the last is ``w_j`` minus the others, or for uniform fractions
    the spacings of the cumulative shares ``c_k = u_(k) w_j`` of sorted unit draws, each one FMA
    (so ``c_k`` is the exactly rounded ``u_(k) w_j`` and every share is >= 0)."""
    if not isinstance(dist, types.IntegerLiteral) or not isinstance(N, types.IntegerLiteral):
        return None
    d, n = dist.literal_value, N.literal_value
    if d == UNIFORM and n == 3:
        return lambda dist, N, s, l, alpha, lg, wj: _uniform_shares3(s, l, wj)
    if d == UNIFORM and n == 4:
        return lambda dist, N, s, l, alpha, lg, wj: _uniform_shares4(s, l, wj)
    if d == WEAK and n == 3:
        return lambda dist, N, s, l, alpha, lg, wj: _weak_shares3(s, l, alpha, wj)
    if d == WEAK and n == 4:
        return lambda dist, N, s, l, alpha, lg, wj: _weak_shares4(s, l, alpha, wj)
    f = _FRACTIONS[(d, n)]
    if n == 2:
        def shares2(dist, N, s, l, alpha, lg, wj):
            a = f(s, l, alpha, lg) * wj
            return a, wj - a
        return shares2
    if n == 3:
        def shares3(dist, N, s, l, alpha, lg, wj):
            q0, q1 = f(s, l, alpha, lg)
            a0 = q0 * wj
            a1 = q1 * wj
            return a0, a1, (wj - a0) - a1
        return shares3

    def shares4(dist, N, s, l, alpha, lg, wj):
        q0, q1, q2 = f(s, l, alpha, lg)
        a0 = q0 * wj
        a1 = q1 * wj
        a2 = q2 * wj
        return a0, a1, a2, ((wj - a0) - a1) - a2
    return shares4


def odd_even_network(m: int) -> np.ndarray:
    """Comparators ``(i, j)``, ``i < j``, ``(n_comparators, 2)`` int64, that sort ``m`` values in
    place (Batcher's odd-even merge sort on the next power of two, the comparators that touch the
    padding dropped: padding with +inf at the top never moves).  m = 7: 16 comparators (the known
    minimum), m = 15: 59 (minimum 56)."""
    n = 1
    while n < m:
        n *= 2
    pairs = []
    p = 1
    while p < n:
        k = p
        while k >= 1:
            for j in range(k % p, n - k, 2 * k):
                for i in range(min(k, n - j - k)):
                    if (i + j) // (2 * p) == (i + j + k) // (2 * p) and i + j + k < m:
                        pairs.append((i + j, i + j + k))
            k //= 2
        p *= 2
    return np.array(pairs, dtype=np.int64).reshape(-1, 2)


def pair_shares(dist, s, l, alpha, lg, wa, wb):  # pragma: no cover - resolved at compile time
    raise NotImplementedError


@njit(inline="always")
def _uniform_shares_pair(s, l, wa, wb):
    a, b = units2(s, l)
    return a * wa - wa, b * wb - wb


@njit(inline="always")
def _weak_shares_pair(s, l, eps, wa, wb):
    a, b = units2(s, l)
    h = 0.5 * (1.0 - eps)
    return (h + eps * (a - 1.0)) * wa, (h + eps * (b - 1.0)) * wb


@overload(pair_shares, inline="always")
def _shares_pair_impl(dist, s, l, alpha, lg, wa, wb):
    """First shares of two N = 2 beads (loads ``wa``, ``wb``): uniform ``q`` takes both fractions
    from one generator output (:func:`units2`, half the generator's cost per bead); any other
    distribution draws for each bead in turn."""
    if not isinstance(dist, types.IntegerLiteral):
        return None
    if dist.literal_value == UNIFORM:
        return lambda dist, s, l, alpha, lg, wa, wb: _uniform_shares_pair(s, l, wa, wb)
    if dist.literal_value == WEAK:  # both from one generator output, as uniform
        return lambda dist, s, l, alpha, lg, wa, wb: _weak_shares_pair(s, l, alpha, wa, wb)
    if dist.literal_value == DIRICHLET:  # drawn by prepare_fractions, slots 0 and 1
        return lambda dist, s, l, alpha, lg, wa, wb: (lg[l] * wa, lg[U64(2) * UB + l] * wb)
    f = _FRACTIONS[(dist.literal_value, 2)]

    def pair(dist, s, l, alpha, lg, wa, wb):
        a = f(s, l, alpha, lg) * wa
        return a, f(s, l, alpha, lg) * wb
    return pair

