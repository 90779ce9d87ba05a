"""Random streams of the kernel's lanes: xoshiro256+ (Blackman & Vigna 2018), one generator per
realisation (lane) of a block, its state stored as ``4 x BLOCK`` words with the lanes innermost, so
the compiler vectorises across lanes; doubles from the upper 53 bits, and several *unit draws* from
one output by bit placement (:func:`units2`, :func:`units3`).  Pure Numba, no state of its own.
"""

from __future__ import annotations

from . import numba_env  # sets the CPU target before numba loads

numba_env.harden_cache()  # a corrupt on-disk cache recompiles; a change to any kernel file recompiles

import numpy as np
from llvmlite import ir as llvm_ir
from numba import njit, types
from numba.extending import intrinsic

from .records import BLOCK

_TWO_M53 = 1.0 / 9007199254740992.0


U64 = np.uint64
UB = np.uint64(BLOCK)
"""Lanes per block, as the state's index type."""


@njit(inline="always")
def xoshiro_step(s0, s1, s2, s3):
    """xoshiro256+ (Blackman & Vigna 2018) on the state words (uint64): ``(output, s0', s1',
    s2', s3')``.  The one implementation; the kernel's lanes and the continuum's realisations
    store their states differently and call it."""
    result = s0 + s3
    t = s1 << U64(17)
    s2 ^= s0
    s3 ^= s1
    s1 ^= s2
    s0 ^= s3
    s2 ^= t
    s3 = (s3 << U64(45)) | (s3 >> U64(19))
    return result, s0, s1, s2, s3


@njit(inline="always")
def next_bits(s, l):
    """One xoshiro256+ step of lane ``l``: the raw 64-bit output."""
    result, s0, s1, s2, s3 = xoshiro_step(s[l], s[UB + l], s[U64(2) * UB + l], s[U64(3) * UB + l])
    s[l] = s0
    s[UB + l] = s1
    s[U64(2) * UB + l] = s2
    s[U64(3) * UB + l] = s3
    return result


@njit(inline="always")
def next_double(s, l):
    """One xoshiro256+ step of lane ``l`` (uint64) of the flat state ``s`` (4 x BLOCK): U[0, 1)
    from the upper 53 bits."""
    return np.float64(next_bits(s, l) >> U64(11)) * _TWO_M53


@intrinsic
def bits_as_double(typingctx, bits):
    """The float64 whose IEEE-754 bit pattern is the uint64 ``bits`` (a reinterpretation, no
    conversion instruction)."""
    if bits != types.uint64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvm_ir.DoubleType())

    return types.float64(types.uint64), codegen


@intrinsic
def double_as_bits(typingctx, x):
    """The IEEE-754 bit pattern (uint64) of the float64 ``x`` (a reinterpretation)."""
    if x != types.float64:
        return None

    def codegen(context, builder, signature, args):
        return builder.bitcast(args[0], llvm_ir.IntType(64))

    return types.uint64(types.float64), codegen


# AND-OR that AVX-512 does in one instruction) instead of a conversion and a multiply; a share is
# then ``u w = fma(m, w, -w)``, exactly the rounded product ``(m - 1) w`` (the scatter loops are
# compiled with FMA contraction, ``_CONTRACT``).  Upper output bits only: xoshiro256+'s lowest
# bits are its weak ones.
_ONE = 0x3FF0000000000000
_MASK26 = U64(((1 << 26) - 1) << 26)
_ONE_MID26 = U64(_ONE | (1 << 25))
_MASK21 = U64(((1 << 21) - 1) << 31)
_ONE_MID21 = U64(_ONE | (1 << 30))




@njit(inline="always")
def units2(s, l):
    """Two unit draws from one output: bits 63-38 and 37-12, a 2^26 grid, which moves the
    moments of the fractions by O(2^-52), below float64 resolution of any estimate."""
    r = next_bits(s, l)
    return (bits_as_double(((r >> U64(12)) & _MASK26) | _ONE_MID26),
            bits_as_double(((r << U64(14)) & _MASK26) | _ONE_MID26))


@njit(inline="always")
def units3(s, l):
    """Three unit draws from one output: bits 63-43, 42-22, 21-1, a 2^21 grid (moments moved
    by O(2^-42), far below any statistical error)."""
    return units3_of(next_bits(s, l))


@njit(inline="always")
def units3_of(r):
    """The three unit draws of :func:`units3` from the raw output ``r`` (for loops that step a
    lane's state in registers: several loads and stores of one state per iteration stop LLVM
    vectorising across lanes)."""
    return (bits_as_double(((r >> U64(12)) & _MASK21) | _ONE_MID21),
            bits_as_double(((r << U64(9)) & _MASK21) | _ONE_MID21),
            bits_as_double(((r << U64(30)) & _MASK21) | _ONE_MID21))


@njit
def normal_pair(s, l):
    """Two independent standard normal variates (Marsaglia's polar method: one logarithm and one
    square root per pair, no trigonometric function; 21 % of the point pairs are rejected)."""
    while True:
        u = 2.0 * next_double(s, l) - 1.0
        v = 2.0 * next_double(s, l) - 1.0
        r2 = u * u + v * v
        if 0.0 < r2 < 1.0:
            f = np.sqrt(-2.0 * np.log(r2) / r2)
            return u * f, v * f

