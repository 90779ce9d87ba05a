"""Numba kernel of the q-model, eqs. 1-2: ``w_i(t+1) = w0 + sum_j q_ij(t) w_j(t)``.

Pure: arrays and scalars in, preallocated arrays filled; no I/O, no configuration, no logging.
A *block* of ``BLOCK`` realisations is advanced together; realisations are the innermost,
contiguous axis of every array, so the compiler vectorises across them (AVX-512), and each
realisation (lane) owns one xoshiro256+ generator (Blackman & Vigna 2018; doubles from the upper
53 bits).  The lattice enters only through its ``targets`` table (see ``lattice.py``), so every
lattice runs the same loop: bead ``j`` scatters ``q_k w_j`` onto ``targets[p, j, k]``; the row
``n_sites`` is the wall, whose content is the load absorbed in that layer.

A bead's ``N`` shares sum to its load up to one rounding per share (the last is ``w_j`` minus the
others, or, for uniform fractions, the spacings of cumulative shares), so the total weight is
conserved to rounding.

Where the time goes (``python -m pipeline bench engine``): the loops are bound by vector
arithmetic, so the fast paths save operations: carry loops that store each bead below once
(:func:`_scatter2_chained`, :func:`_scatter4_paired`); several uniforms from one generator
output, made by bit placement rather than conversion (:func:`_units2`, :func:`_units3`); shares
as single FMAs; and, for N = 2, two beads' fractions from one output.  Results depend on FMA
contraction (``_CONTRACT``): bit for bit reproducible on one CPU type, equal to rounding across.

Dirichlet fractions (N = 2, 3, 4) are Beta draws by inversion, composed by the Dirichlet law's
aggregation property (:func:`beta_table.dirichlet_betas`): ``log2`` of the quantile is read from a
piecewise-polynomial table and exponentiated, so the lanes vectorise (no logarithm, no rejection);
the law is within ``beta_table.KOLMOGOROV_BOUND`` (< 1e-9) of the exact one in CDF distance.  They
are drawn for :data:`CHUNK_BEADS` beads at a time, on stack copies of the lanes' states
(:func:`_draw_dirichlet`).  Other N draw normalised Gamma variates (Marsaglia & Tsang, scalar).
"""

from __future__ import annotations

from . import _numba_env  # sets the CPU target before numba loads

_numba_env.harden_cache()  # a corrupt on-disk cache recompiles

from typing import NamedTuple

import numpy as np
from llvmlite import ir as llvm_ir
from numba import carray, literally, njit, typeof, types
from numba.core import cgutils
from numba.extending import intrinsic, overload

from . import beta_table as _bt

from .qdist import DIRICHLET, FIXED, SINGULAR, TWO_VALUED, UNIFORM, WEAK
from .records import BLOCK, STATUS_NONFINITE, STATUS_OK

_TWO_M53 = 1.0 / 9007199254740992.0


_U = np.uint64
UB = np.uint64(BLOCK)


@njit(inline="always")
def xoshiro_step(s0, s1, s2, s3):
    """xoshiro256+ (Blackman & Vigna 2018) on the state words (uint64): ``(output, s0', s1',
    s2', s3')``.  The one implementation; the kernel's lanes and the continuum's realisations
    store their states differently and call it."""
    result = s0 + s3
    t = s1 << _U(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = (s3 << _U(45)) | (s3 >> _U(19))
    return result, s0, s1, s2, s3


@njit(inline="always")
def _next_bits(s, l):
    """One xoshiro256+ step of lane ``l``: the raw 64-bit output."""
    result, s0, s1, s2, s3 = xoshiro_step(s[l], s[UB + l], s[_U(2) * UB + l], s[_U(3) * UB + l])
    s[l] = s0
    s[UB + l] = s1
    s[_U(2) * UB + l] = s2
    s[_U(3) * UB + l] = s3
    return result


@njit(inline="always")
def _next_double(s, l):
    """One xoshiro256+ step of lane ``l`` (uint64) of the flat state ``s`` (4 x BLOCK): U[0, 1)
    from the upper 53 bits."""
    return np.float64(_next_bits(s, l) >> _U(11)) * _TWO_M53


@intrinsic
def _bits_as_double(typingctx, bits):
    """The float64 whose IEEE-754 bit pattern is the uint64 ``bits`` (a reinterpretation, no
    conversion instruction)."""
    if bits != types.uint64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvm_ir.DoubleType())

    return types.float64(types.uint64), codegen


@intrinsic
def _double_as_bits(typingctx, x):
    """The IEEE-754 bit pattern (uint64) of the float64 ``x`` (a reinterpretation)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvm_ir.IntType(64))

    return types.uint64(types.float64), codegen


def _stack_buffer(ty, size):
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
# AND-OR that AVX-512 does in one instruction) instead of a conversion and a multiply; a share is
# then ``u w = fma(m, w, -w)``, exactly the rounded product ``(m - 1) w`` (the scatter loops are
# compiled with FMA contraction, ``_CONTRACT``).  Upper output bits only: xoshiro256+'s lowest
# bits are its weak ones.
_ONE = 0x3FF0000000000000
_MASK26 = _U(((1 << 26) - 1) << 26)
_ONE_MID26 = _U(_ONE | (1 << 25))
_MASK21 = _U(((1 << 21) - 1) << 31)
_ONE_MID21 = _U(_ONE | (1 << 30))

_CONTRACT = {"contract"}
"""LLVM fast-math flag of the scatter loops: fuse ``m w - w`` into one FMA (single-use products
only, so a share that is also subtracted from the remainder is never fused on one side only)."""


@njit(inline="always")
def _units2(s, l):
    """Two unit draws from one output: bits 63-38 and 37-12, a 2^26 grid, which moves the
    moments of the fractions by O(2^-52), below float64 resolution of any estimate."""
    r = _next_bits(s, l)
    return (_bits_as_double(((r >> _U(12)) & _MASK26) | _ONE_MID26),
            _bits_as_double(((r << _U(14)) & _MASK26) | _ONE_MID26))


@njit(inline="always")
def _units3(s, l):
    """Three unit draws from one output: bits 63-43, 42-22, 21-1, a 2^21 grid (moments moved
    by O(2^-42), far below any statistical error)."""
    r = _next_bits(s, l)
    return (_bits_as_double(((r >> _U(12)) & _MASK21) | _ONE_MID21),
            _bits_as_double(((r << _U(9)) & _MASK21) | _ONE_MID21),
            _bits_as_double(((r << _U(30)) & _MASK21) | _ONE_MID21))


@njit
def _normal_pair(s, l):
    """Two independent standard normal variates (Marsaglia's polar method: one logarithm and one
    square root per pair, no trigonometric function; 21 % of the point pairs are rejected)."""
    while True:
        u = 2.0 * _next_double(s, l) - 1.0
        v = 2.0 * _next_double(s, l) - 1.0
        r2 = u * u + v * v
        if 0.0 < r2 < 1.0:
            f = np.sqrt(-2.0 * np.log(r2) / r2)
            return u * f, v * f


@njit
def _gamma_variates(s, l, alpha, N, lg, in_logs):
    """``N`` independent Gamma(alpha, 1) variates of lane ``l`` into ``lg[:N]`` (their logarithms
    if ``in_logs``, for tiny alpha where a variate underflows).  Marsaglia & Tsang (2000) for
    shape ``a = alpha >= 1``, else ``a = alpha + 1`` and the boost ``G(alpha) = G(a) U^(1/alpha)``;
    the normals come in pairs from :func:`_normal_pair`, a spare kept for the next attempt."""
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
                x, spare = _normal_pair(s, l)
                have = True
            v = 1.0 + c * x
            if v <= 0.0:
                continue
            v = v * v * v
            u = 1.0 - _next_double(s, l)
            x2 = x * x
            if u < 1.0 - 0.0331 * x2 * x2:  # the squeeze: no logarithm in ~98 % of draws
                break
            if np.log(u) < 0.5 * x2 + dd - dd * v + dd * np.log(v):
                break
        if in_logs:
            lg[k] = np.log(dd * v) + np.log(1.0 - _next_double(s, l)) / alpha
        elif alpha < 1.0:
            lg[k] = dd * v * (1.0 - _next_double(s, l)) ** (1.0 / alpha)
        else:
            lg[k] = dd * v


LOG_GAMMA_BELOW = 0.05
"""Shapes below this are drawn in logs (``U^(1/alpha)`` would underflow to 0)."""


@njit
def _draw_fractions(q, s, dist, alpha, N, lg):
    """Fill ``q[k B + l]`` (``k < N - 1``) with one bead's fractions, for every lane ``l``
    (uniform on the simplex as Dirichlet(1), from normalised exponential variates)."""
    # Only lattices with N > 4 come here (N = 2, 3, 4 have fused loops below).
    if dist == FIXED:
        for l0 in range((N - 1) * BLOCK):
            q[l0] = 1.0 / N
    elif dist == SINGULAR or dist == TWO_VALUED:
        p = 1.0 if dist == SINGULAR else alpha
        r = (1.0 - p) / (N - 1)
        for l0 in range(BLOCK):
            l = _U(l0)
            pick = min(int(_next_double(s, l) * N), N - 1)
            for k in range(N - 1):
                q[_U(k) * UB + l] = p if k == pick else r
    elif dist == WEAK:
        c = (1.0 - alpha) / N
        for l0 in range(BLOCK):
            l = _U(l0)
            _dirichlet_lane(s, l, 1.0, N, lg)
            for k in range(N - 1):
                q[_U(k) * UB + l] = c + alpha * lg[k]
    else:
        # Dirichlet(alpha) (and uniform for N > 4): normalised Gamma variates.
        a = alpha if dist == DIRICHLET else 1.0
        for l0 in range(BLOCK):
            l = _U(l0)
            _dirichlet_lane(s, l, a, N, lg)
            for k in range(N - 1):
                q[_U(k) * UB + l] = lg[k]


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
# (``numba.literally``), and :func:`_shares` resolves to one of these at compile time, so every
# combination compiles to its own branch-free, vectorisable loop (a run-time branch on ``dist``
# inside the lane loop would stop vectorisation).


@njit(inline="always")
def _uniform2(s, l, alpha, lg):
    return _next_double(s, l)


@njit(inline="always")
def _fixed2(s, l, alpha, lg):
    return 0.5


@njit(inline="always")
def _singular2(s, l, alpha, lg):
    return np.float64(_next_double(s, l) < 0.5)


@njit(inline="always")
def _dirichlet2(s, l, alpha, lg):
    return lg[l]


@njit(inline="always")
def _weak2(s, l, eps, lg):
    # q uniform on [(1 - e)/2, (1 + e)/2]
    return 0.5 * (1.0 - eps) + eps * _next_double(s, l)


@njit(inline="always")
def _two_valued2(s, l, p, lg):
    # p or 1 - p, each with probability 1/2 (b p + (1 - b)(1 - p): exactly one of them)
    b = np.float64(_next_double(s, l) < 0.5)
    return b * p + (1.0 - b) * (1.0 - p)


@njit(inline="always")
def _two_valued3(s, l, p, lg):
    pick = min(int(_next_double(s, l) * 3.0), 2)
    r = 0.5 * (1.0 - p)
    b0, b1 = np.float64(pick == 0), np.float64(pick == 1)
    return b0 * p + (1.0 - b0) * r, b1 * p + (1.0 - b1) * r


@njit(inline="always")
def _two_valued4(s, l, p, lg):
    pick = min(int(_next_double(s, l) * 4.0), 3)
    r = (1.0 - p) / 3.0
    b0, b1, b2 = np.float64(pick == 0), np.float64(pick == 1), np.float64(pick == 2)
    return b0 * p + (1.0 - b0) * r, b1 * p + (1.0 - b1) * r, b2 * p + (1.0 - b2) * r


@njit(inline="always")
def _fixed3(s, l, alpha, lg):
    return 1.0 / 3.0, 1.0 / 3.0


@njit(inline="always")
def _singular3(s, l, alpha, lg):
    pick = min(int(_next_double(s, l) * 3.0), 2)
    return np.float64(pick == 0), np.float64(pick == 1)


@njit(inline="always")
def _dirichlet3(s, l, alpha, lg):
    return lg[l], lg[UB + l]


@njit(inline="always")
def _fixed4(s, l, alpha, lg):
    return 0.25, 0.25, 0.25


@njit(inline="always")
def _singular4(s, l, alpha, lg):
    pick = min(int(_next_double(s, l) * 4.0), 3)
    return np.float64(pick == 0), np.float64(pick == 1), np.float64(pick == 2)


@njit(inline="always")
def _dirichlet4(s, l, alpha, lg):
    return lg[l], lg[UB + l], lg[_U(2) * UB + l]


# Dirichlet fractions by inversion (see beta_table.py): Beta draws ``X = 2^y``, ``y`` a degree-4
# polynomial read from the table, composed into the N fractions of a bead.  No logarithm and no
# rejection, so the lanes vectorise (the polynomial's coefficients are gathered).
_TWO_M32 = 2.0 ** -32
_T_LOW = _U((1 << (52 - _bt.SUB_BITS)) - 1)
_T_SCALE = 2.0 ** -(52 - _bt.SUB_BITS)
_SUB_MASK = _U(_bt.SUB - 1)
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
    scale = _bits_as_double(_U(k + 1023) << _U(52))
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
    bits = _double_as_bits(z)
    e = _U(1021) - (bits >> _U(52))  # z in [2^(-e-2), 2^(-e-1))
    j = (bits >> _U(52 - _bt.SUB_BITS)) & _SUB_MASK
    x = 2.0 * (np.float64(bits & _T_LOW) * _T_SCALE) - 1.0
    half = _U(1) - _U(first)
    b = (_U(off + _bt.HEADER) + (_U(0) if left else right)
         + ((half * _U(_bt.OCTAVES) + e) * _U(_bt.SUB) + j) * _U(_bt.NC))
    x2 = x * x
    y = (tab[b] + x * tab[b + _U(1)]) + x2 * ((tab[b + _U(2)] + x * tab[b + _U(3)]) + x2 * tab[b + _U(4)])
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
    return _U(r - _bt.HEADER) if r > 0 else _U(0)


# A change to the Dirichlet draws' law or to their use of a lane's stream must rename them:
# records.DIRICHLET_SAMPLER is part of a Dirichlet task's identity.
CHUNK_BEADS = 16
"""Beads whose Dirichlet fractions are drawn at once (the lanes' states are copied once per chunk)."""
_stack_states = _stack_buffer(types.uint64, 4 * BLOCK)
_stack_fractions = _stack_buffer(types.float64, CHUNK_BEADS * 3 * BLOCK)
_COUNT = 2 * 4 * BLOCK
_CHUNK = _COUNT + 8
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
    :func:`_stack_buffer`), copied back at the end."""
    st = carray(_stack_states(), (4 * BLOCK,))
    fb = carray(_stack_fractions(), (CHUNK_BEADS * 3 * BLOCK,))
    for i in range(4 * BLOCK):
        st[i] = s[i]
    t0 = FRACTIONS_HEAD
    us0 = lg[t0]
    r0 = _side_offset(lg, t0)
    t1 = t0 + np.int64(lg[t0 + 2])
    us1 = lg[t1] if N > 2 else 0.5
    r1 = _side_offset(lg, t1) if N > 2 else _U(0)
    for bead in range(CHUNK_BEADS):
        base = _U(bead * (N - 1)) * UB
        if N == 2:
            for l0 in range(BLOCK):
                l = _U(l0)
                q, c = _beta_draw(lg, t0, r0, us0, _next_bits(st, l) >> _U(32))
                fb[base + l] = q
        elif N == 3:
            for l0 in range(BLOCK):
                l = _U(l0)
                q, c = _beta_draw(lg, t0, r0, us0, _next_bits(st, l) >> _U(32))
                x, xc = _beta_draw(lg, t1, r1, us1, _next_bits(st, l) >> _U(32))
                fb[base + l] = q
                fb[base + UB + l] = c * x
        else:
            for l0 in range(BLOCK):
                l = _U(l0)
                a, ac = _beta_draw(lg, t0, r0, us0, _next_bits(st, l) >> _U(32))
                x, xc = _beta_draw(lg, t1, r1, us1, _next_bits(st, l) >> _U(32))
                y, yc = _beta_draw(lg, t1, r1, us1, _next_bits(st, l) >> _U(32))
                fb[base + l] = a * x
                fb[base + UB + l] = a * xc
                fb[base + _U(2) * UB + l] = ac * y
    for i in range(CHUNK_BEADS * (N - 1) * BLOCK):
        lg[_CHUNK + i] = fb[i]
    for i in range(4 * BLOCK):
        s[i] = st[i]


@njit(nogil=True)
def _chunk_bead(s, lg, N):
    """Index in the chunk of the next bead's fractions, drawing a new chunk when it is used up."""
    k = np.int64(lg[_COUNT])
    if k >= CHUNK_BEADS:
        _draw_dirichlet(s, lg, N)
        k = 0
    lg[_COUNT] = k + 1
    return k


@njit(inline="always")
def _next_dirichlet(s, lg, N, slot):
    """The next bead's fractions into slot ``slot`` of ``lg``'s head."""
    src = _CHUNK + _chunk_bead(s, lg, N) * (N - 1) * BLOCK
    dst = slot * N * BLOCK
    for i in range((N - 1) * BLOCK):
        lg[dst + i] = lg[src + i]


def _prepare(dist, N, s, alpha, lg, slot):  # pragma: no cover - resolved at compile time
    raise NotImplementedError


@overload(_prepare, inline="always")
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


def _shares(dist, N, s, l, alpha, lg, wj):  # pragma: no cover - resolved at compile time
    raise NotImplementedError


@njit
def _exchange(a, b):
    """``(min, max)`` of two unit draws from one comparison (draws are never NaN).  Left to
    LLVM to inline (a conditional expression inlined by Numba upsets its IR checks)."""
    k = a < b
    return (a if k else b), (b if k else a)


@njit(inline="always")
def _uniform_shares3(s, l, wj):
    # spacings of two sorted uniforms, from cumulative shares (one FMA each, see _units2)
    a, b = _units2(s, l)
    lo, hi = _exchange(a, b)
    c1 = lo * wj - wj
    c2 = hi * wj - wj
    return c1, c2 - c1, wj - c2


@njit(inline="always")
def _uniform_shares4(s, l, wj):
    # spacings of three sorted uniforms (three compare-exchanges), from cumulative shares
    a, b, c = _units3(s, l)
    lo, hi = _exchange(a, b)
    x1, t = _exchange(lo, c)
    mid, top = _exchange(t, hi)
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


@overload(_shares, inline="always")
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


def _shares_pair(dist, s, l, alpha, lg, wa, wb):  # pragma: no cover - resolved at compile time
    raise NotImplementedError


@njit(inline="always")
def _uniform_shares_pair(s, l, wa, wb):
    a, b = _units2(s, l)
    return a * wa - wa, b * wb - wb


@njit(inline="always")
def _weak_shares_pair(s, l, eps, wa, wb):
    a, b = _units2(s, l)
    h = 0.5 * (1.0 - eps)
    return (h + eps * (a - 1.0)) * wa, (h + eps * (b - 1.0)) * wb


@overload(_shares_pair, inline="always")
def _shares_pair_impl(dist, s, l, alpha, lg, wa, wb):
    """First shares of two N = 2 beads (loads ``wa``, ``wb``): uniform ``q`` takes both fractions
    from one generator output (:func:`_units2`, half the generator's cost per bead); any other
    distribution draws for each bead in turn."""
    if not isinstance(dist, types.IntegerLiteral):
        return None
    if dist.literal_value == UNIFORM:
        return lambda dist, s, l, alpha, lg, wa, wb: _uniform_shares_pair(s, l, wa, wb)
    if dist.literal_value == WEAK:  # both from one generator output, as uniform
        return lambda dist, s, l, alpha, lg, wa, wb: _weak_shares_pair(s, l, alpha, wa, wb)
    if dist.literal_value == DIRICHLET:  # drawn by _prepare, slots 0 and 1
        return lambda dist, s, l, alpha, lg, wa, wb: (lg[l] * wa, lg[_U(2) * UB + l] * wb)
    f = _FRACTIONS[(dist.literal_value, 2)]

    def pair(dist, s, l, alpha, lg, wa, wb):
        a = f(s, l, alpha, lg) * wa
        return a, f(s, l, alpha, lg) * wb
    return pair


@njit(fastmath=_CONTRACT)
def _scatter2(w, nxt, targets, p, n_src, s, dist, alpha, lg):
    for j in range(n_src):
        jb = _U(j) * UB
        t0 = _U(targets[p, j, 0]) * UB
        t1 = _U(targets[p, j, 1]) * UB
        _prepare(dist, 2, s, alpha, lg, 0)
        for l0 in range(BLOCK):
            l = _U(l0)
            a, b = _shares(dist, 2, s, l, alpha, lg, w[jb + l])
            nxt[t0 + l] += a
            nxt[t1 + l] += b


@njit(fastmath=_CONTRACT)
def _scatter2_chained(w, nxt, targets, p, n_src, s, dist, alpha, lg, carry, w0):
    """N = 2 when bead ``j``'s second target is bead ``j + 1``'s first (a chain; see
    :func:`chained_parities`).  Bead ``t0(j)``, ``j >= 1``, then receives exactly
    ``w0 + (w_{j-1} - a_{j-1}) + a_j``, so it is *stored* once (no read-modify-write and no
    initialisation pass).  Beads go in pairs, ``(0, 1), (2, 3), ...`` (the last alone when the
    layer is odd), whose first shares come from one draw (:func:`_shares_pair`); within a pair
    the carry stays in registers.  Bead 0's first share and the last bead's second share are
    added at the end; the caller has initialised the other rows."""
    first = carry[UB:]
    t1 = _U(targets[p, 1, 0]) * UB
    _prepare(dist, 2, s, alpha, lg, 0)
    _prepare(dist, 2, s, alpha, lg, 1)
    for l0 in range(BLOCK):
        l = _U(l0)
        wa = w[l]
        wb = w[UB + l]
        a, b = _shares_pair(dist, s, l, alpha, lg, wa, wb)
        first[l] = a
        nxt[t1 + l] = (w0 + (wa - a)) + b
        carry[l] = wb - b
    n_pairs = n_src // 2
    for k in range(1, n_pairs):
        jb = _U(2 * k) * UB
        ta = _U(targets[p, 2 * k, 0]) * UB
        tb = _U(targets[p, 2 * k + 1, 0]) * UB
        _prepare(dist, 2, s, alpha, lg, 0)
        _prepare(dist, 2, s, alpha, lg, 1)
        for l0 in range(BLOCK):
            l = _U(l0)
            wa = w[jb + l]
            wb = w[jb + UB + l]
            a, b = _shares_pair(dist, s, l, alpha, lg, wa, wb)
            nxt[ta + l] = (w0 + carry[l]) + a
            nxt[tb + l] = (w0 + (wa - a)) + b
            carry[l] = wb - b
    if n_src % 2 == 1:
        jb = _U(n_src - 1) * UB
        ta = _U(targets[p, n_src - 1, 0]) * UB
        _prepare(dist, 2, s, alpha, lg, 0)
        for l0 in range(BLOCK):
            l = _U(l0)
            a, b = _shares(dist, 2, s, l, alpha, lg, w[jb + l])
            nxt[ta + l] = (w0 + carry[l]) + a
            carry[l] = b
    t0 = _U(targets[p, 0, 0]) * UB
    t1 = _U(targets[p, n_src - 1, 1]) * UB
    for l0 in range(BLOCK):
        l = _U(l0)
        nxt[t0 + l] += first[l]
        nxt[t1 + l] += carry[l]


@njit(inline="always")
def _pair_bead(w, nxt, jb, ta, tb, s, dist, alpha, lg, ca, cb, w0, store_a, store_b):
    """Bead ``j`` of a paired run: stream A (targets 0, 1) and B (2, 3) each finish one bead
    below with ``carry + share``, stored (with ``w0``) where this is its first touch, else added.
    The caller has prepared the bead's fractions (:func:`_prepare`, once for the four copies)."""
    for l0 in range(BLOCK):
        l = _U(l0)
        a0, a1, a2, a3 = _shares(dist, 4, s, l, alpha, lg, w[jb + l])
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


@njit(fastmath=_CONTRACT)
def _scatter4_paired(w, nxt, targets, p, runs, s, dist, alpha, lg, carry, w0):
    """N = 4 (the body-centred box and disk) along runs of beads ``j`` whose targets 0, 1 and
    2, 3 are chained pairs, ``t0(j) = t1(j - 1)`` and ``t2(j) = t3(j - 1)`` (one row of the
    layer along y; see :func:`paired_runs`): each interior bead below gets ``carry + share``
    once per stream, stored where that is its first contribution (``runs[1 + k, 2:4]``), the
    carries staying in registers; a run's first and last shares are added."""
    ca = carry[:UB]
    cb = carry[UB:_U(2) * UB]
    for k in range(runs[0, 0]):
        j0 = runs[1 + k, 0]
        j1 = runs[1 + k, 1]
        sa = runs[1 + k, 2] == 1
        sb = runs[1 + k, 3] == 1
        jb = _U(j0) * UB
        t0 = _U(targets[p, j0, 0]) * UB
        t2 = _U(targets[p, j0, 2]) * UB
        _prepare(dist, 4, s, alpha, lg, 0)
        for l0 in range(BLOCK):
            l = _U(l0)
            a0, a1, a2, a3 = _shares(dist, 4, s, l, alpha, lg, w[jb + l])
            nxt[t0 + l] += a0
            nxt[t2 + l] += a2
            ca[l] = a1
            cb[l] = a3
        # four copies of the loop, so that each is branch-free (vectorised)
        for j in range(j0 + 1, j1):
            jb = _U(j) * UB
            ta = _U(targets[p, j, 0]) * UB
            tb = _U(targets[p, j, 2]) * UB
            _prepare(dist, 4, s, alpha, lg, 0)
            if sa and sb:
                _pair_bead(w, nxt, jb, ta, tb, s, dist, alpha, lg, ca, cb, w0, True, True)
            elif sa:
                _pair_bead(w, nxt, jb, ta, tb, s, dist, alpha, lg, ca, cb, w0, True, False)
            elif sb:
                _pair_bead(w, nxt, jb, ta, tb, s, dist, alpha, lg, ca, cb, w0, False, True)
            else:
                _pair_bead(w, nxt, jb, ta, tb, s, dist, alpha, lg, ca, cb, w0, False, False)
        t1 = _U(targets[p, j1 - 1, 1]) * UB
        t3 = _U(targets[p, j1 - 1, 3]) * UB
        for l0 in range(BLOCK):
            l = _U(l0)
            nxt[t1 + l] += ca[l]
            nxt[t3 + l] += cb[l]


@njit(fastmath=_CONTRACT)
def _scatter3(w, nxt, targets, p, n_src, s, dist, alpha, lg):
    for j in range(n_src):
        jb = _U(j) * UB
        t0 = _U(targets[p, j, 0]) * UB
        t1 = _U(targets[p, j, 1]) * UB
        t2 = _U(targets[p, j, 2]) * UB
        _prepare(dist, 3, s, alpha, lg, 0)
        for l0 in range(BLOCK):
            l = _U(l0)
            a0, a1, a2 = _shares(dist, 3, s, l, alpha, lg, w[jb + l])
            nxt[t0 + l] += a0
            nxt[t1 + l] += a1
            nxt[t2 + l] += a2


@njit(fastmath=_CONTRACT)
def _scatter4(w, nxt, targets, p, n_src, s, dist, alpha, lg):
    for j in range(n_src):
        jb = _U(j) * UB
        t0 = _U(targets[p, j, 0]) * UB
        t1 = _U(targets[p, j, 1]) * UB
        t2 = _U(targets[p, j, 2]) * UB
        t3 = _U(targets[p, j, 3]) * UB
        _prepare(dist, 4, s, alpha, lg, 0)
        for l0 in range(BLOCK):
            l = _U(l0)
            a0, a1, a2, a3 = _shares(dist, 4, s, l, alpha, lg, w[jb + l])
            nxt[t0 + l] += a0
            nxt[t1 + l] += a1
            nxt[t2 + l] += a2
            nxt[t3 + l] += a3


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
    last = _U(N - 1) * UB
    for j in range(n_src):
        jb = _U(j) * UB
        _draw_fractions(q, s, dist, alpha, N, scratch)
        for l0 in range(BLOCK):
            q[last + _U(l0)] = w[jb + _U(l0)]  # the remainder, sent to the last neighbour
        for k in range(N - 1):
            tk = _U(targets[p, j, k]) * UB
            kb = _U(k) * UB
            for l0 in range(BLOCK):
                l = _U(l0)
                a = q[kb + l] * w[jb + l]
                nxt[tk + l] += a
                q[last + l] -= a
        tl = _U(targets[p, j, N - 1]) * UB
        for l0 in range(BLOCK):
            nxt[tl + _U(l0)] += q[last + _U(l0)]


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
        lg[_COUNT] = CHUNK_BEADS  # this block's lanes draw afresh (no fractions of another block)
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
        rb = _U(r) * UB
        for l0 in range(BLOCK):
            nxt[rb + _U(l0)] = v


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
        i = _U(i0)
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
