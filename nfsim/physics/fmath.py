"""Machine-independent floating-point primitives: every number nfsim records is built from these.

A run's numbers must be a function of the seed and the versions, not of the CPU
(docs/architecture.md, "Numbers that do not depend on the machine"). IEEE 754 fixes the result
of +, -, *, /, sqrt and fused multiply-add to the last bit on every CPU; what varies between
machines is everything else: a libm (glibc picks an FMA or an SSE2 build of sin, exp, log... at
load time, and their last bits differ), numpy's SIMD-dispatched ufuncs, BLAS kernels, and
compilers that contract a * b + c into an FMA where the target has one. This module holds the
primitives that do not vary:

- :func:`fma` (``llvm.fma``: one rounding, the same bits in hardware or in software) and
  :func:`rint` (round to nearest even, exact), numba intrinsics for compiled code;
- elementary functions written with IEEE operations only, compiled without fastmath (no
  contraction, no reassociation), so that they give the same bits on every target:
  :func:`sin`, :func:`cos`, :func:`sincos`, :func:`tan`, :func:`sincospi` (phases in half-turns,
  reduced exactly), :func:`atan`, :func:`atan2`, :func:`asin`, :func:`acos`, :func:`exp`,
  :func:`expm1`, :func:`log`, :func:`log1p`, :func:`log2`, :func:`log10`, :func:`pow` and
  :func:`hypot`: ports of fdlibm as kept in FreeBSD's msun (each docstring names its C files and
  its measured error, all below 1 ulp against mpmath; atan2 and pow carry fixes of fdlibm's
  worst cases, marked "Not fdlibm"), callable from numba kernels and from Python;
- their array versions for numpy callers, :func:`vsin` ... :func:`vhypot` (cached compiled loops,
  numpy's broadcasting): the scalar functions' bits element by element, float64 out.

Special values are C99 Annex F's; every NaN result is the one quiet NaN 0x7FF8000000000000
(a CPU's own default NaN differs: x86's is negative). Nothing raises: error_model="numpy".
"""

from __future__ import annotations

import ctypes
import math

import numba
import numpy as np
from llvmlite import binding as llvm_binding
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

__all__ = [
    "geomspace",
    "interp",
    "acos",
    "asin",
    "atan",
    "atan2",
    "bits_float",
    "cos",
    "exp",
    "expm1",
    "float_bits",
    "fma",
    "hypot",
    "log",
    "log1p",
    "log2",
    "log10",
    "pow",
    "rint",
    "sin",
    "sincos",
    "sincospi",
    "tan",
    "vacos",
    "vasin",
    "vatan",
    "vatan2",
    "vcos",
    "vexp",
    "vexpm1",
    "vhypot",
    "vlog",
    "vlog1p",
    "vlog2",
    "vlog10",
    "vpow",
    "vsin",
    "vtan",
]  # fmt: skip

_F64 = ir.DoubleType()
_I64 = ir.IntType(64)


@intrinsic
def fma(typingctx, a, b, c):  # pragma: no cover - compiled by numba
    """a * b + c with one rounding (``llvm.fma.f64``): an FMA instruction where the CPU has one, an
    exact software FMA where it has not (slow, but the same bits)."""
    sig = types.float64(types.float64, types.float64, types.float64)

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.fma", [_F64], fnty=ir.FunctionType(_F64, [_F64, _F64, _F64]))
        return builder.call(fn, [context.cast(builder, v, t, types.float64) for v, t in zip(args, signature.args)])

    return sig, codegen


@intrinsic
def rint(typingctx, a):  # pragma: no cover - compiled by numba
    """The nearest integer to a (ties to even) as a float64 (``llvm.rint.f64``, exact; one instruction
    from SSE4.1 on, a libm call on plain SSE2)."""
    sig = types.float64(types.float64)

    def codegen(context, builder, signature, args):
        fn = builder.module.declare_intrinsic("llvm.rint", [_F64], fnty=ir.FunctionType(_F64, [_F64]))
        return builder.call(fn, [context.cast(builder, args[0], signature.args[0], types.float64)])

    return sig, codegen


@intrinsic
def float_bits(typingctx, a):  # pragma: no cover - compiled by numba
    """The IEEE 754 bit pattern of a float64 as an int64 (a bit cast, no conversion)."""
    sig = types.int64(types.float64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(context.cast(builder, args[0], signature.args[0], types.float64), _I64)

    return sig, codegen


@intrinsic
def bits_float(typingctx, a):  # pragma: no cover - compiled by numba
    """The float64 whose IEEE 754 bit pattern is the int64 a (the inverse of :func:`float_bits`)."""
    sig = types.float64(types.int64)

    def codegen(context, builder, signature, args):
        return builder.bitcast(context.cast(builder, args[0], signature.args[0], types.int64), _F64)

    return sig, codegen


# ---------------------------------------------------------------------------------------------
# Elementary functions: ports of fdlibm 5.3 as maintained in FreeBSD's msun (read from openlibm,
# which tracks it; musl's copies of the trig, inverse trig, expm1, log1p and hypot files agree),
# compiled by numba with IEEE operations only.
#
# ====================================================
# Copyright (C) 1993 by Sun Microsystems, Inc. All rights reserved.
#
# Developed at SunSoft, a Sun Microsystems, Inc. business.
# Permission to use, copy, modify, and distribute this
# software is freely granted, provided that this notice
# is preserved.
# ====================================================
# (e_pow.c and k_tan.c carry the same permission dated 2004; e_rem_pio2.c is "optimized by Bruce
# D. Evans", and e_log2.c / e_log10.c / k_log.h are his FreeBSD rewrites on the Sun code.)
#
# How the C maps onto numba: fdlibm's 32-bit words come from float_bits, in int64 arithmetic.
# hx = float_bits(x) >> 32 is the signed high word (an arithmetic shift, so exactly C's int32_t
# hx), lx = float_bits(x) & 0xFFFFFFFF the unsigned low word; INSERT_WORDS(d, h, l) is
# bits_float(((h & 0xFFFFFFFF) << 32) | l) and SET_LOW_WORD(d, 0) is float_bits(d) & _HIGH_HALF.
# C's (int)z conversions become int(z) (truncation, as in C), used only where |z| < 2^31 as in
# the C. C's switch and goto become if-chains. Every NaN result is the one quiet NaN
# 0x7FF8000000000000 (fdlibm returns x + x or (x - x) / (x - x), whose sign and payload depend on
# the CPU: x86 makes a negative default NaN, aarch64 a positive one, and which operand's payload
# survives depends on the compiler's operand order). No function raises: error_model="numpy" makes
# a / 0 an infinity, and fdlibm's raising of the inexact / overflow flags (huge * huge,
# huge + x > one) becomes the plain result.
# ---------------------------------------------------------------------------------------------

_njit = numba.njit(cache=True, nogil=True, error_model="numpy")

_NAN = float("nan")  # the canonical quiet NaN, 0x7FF8000000000000
_INF = float("inf")
_HIGH_HALF = -(1 << 32)  # 0xFFFFFFFF00000000: SET_LOW_WORD(d, 0) as a mask
_LOW_HALF = 0xFFFFFFFF
_TWO24 = 16777216.0  # 0x41700000, 0x00000000
_TWON24 = 5.96046447753906250000e-08  # 0x3E700000, 0x00000000
_TWO54 = 1.80143985094819840000e16  # 0x43500000, 0x00000000
_HUGE = 1.0e300
_TINY = 1.0e-300


@_njit
def _scalbn(x, n):  # pragma: no cover - compiled by numba
    """x * 2^n with one rounding (C99 scalbn; the steps keep a subnormal result singly rounded)."""
    y = x
    if n > 1023:
        y *= 8.98846567431158e307  # 2^1023
        n -= 1023
        if n > 1023:
            y *= 8.98846567431158e307
            n -= 1023
            n = min(n, 1023)
    elif n < -1022:
        # 2^-969 = 2^-1022 * 2^53: the final step stays below -53 so it rounds once
        y *= 2.0041683600089728e-292
        n += 969
        if n < -1022:
            y *= 2.0041683600089728e-292
            n += 969
            n = max(n, -1022)
    return y * bits_float((0x3FF + n) << 52)


# --- k_sin.c, k_cos.c, k_tan.c: the kernels on [-pi/4, pi/4], x + y the reduced argument ---

_S1 = -1.66666666666666324348e-01  # 0xBFC55555, 0x55555549
_S2 = 8.33333333332248946124e-03  # 0x3F811111, 0x1110F8A6
_S3 = -1.98412698298579493134e-04  # 0xBF2A01A0, 0x19C161D5
_S4 = 2.75573137070700676789e-06  # 0x3EC71DE3, 0x57B1FE7D
_S5 = -2.50507602534068634195e-08  # 0xBE5AE5E6, 0x8A2B9CEB
_S6 = 1.58969099521155010221e-10  # 0x3DE5D93A, 0x5ACFD57C

_C1 = 4.16666666666666019037e-02  # 0x3FA55555, 0x5555554C
_C2 = -1.38888888888741095749e-03  # 0xBF56C16C, 0x16C15177
_C3 = 2.48015872894767294178e-05  # 0x3EFA01A0, 0x19CB1590
_C4 = -2.75573143513906633035e-07  # 0xBE927E4F, 0x809C52AD
_C5 = 2.08757232129817482790e-09  # 0x3E21EE9E, 0xBDB4B1C4
_C6 = -1.13596475577881948265e-11  # 0xBDA8FAE9, 0xBE8838D4

_T = np.array(
    [
        3.33333333333334091986e-01,  # 3FD55555, 55555563
        1.33333333333201242699e-01,  # 3FC11111, 1110FE7A
        5.39682539762260521377e-02,  # 3FABA1BA, 1BB341FE
        2.18694882948595424599e-02,  # 3F9664F4, 8406D637
        8.86323982359930005737e-03,  # 3F8226E3, E96E8493
        3.59207910759131235356e-03,  # 3F6D6D22, C9560328
        1.45620945432529025516e-03,  # 3F57DBC8, FEE08315
        5.88041240820264096874e-04,  # 3F4344D8, F2F26501
        2.46463134818469906812e-04,  # 3F3026F7, 1A8D1068
        7.81794442939557092300e-05,  # 3F147E88, A03792A6
        7.14072491382608190305e-05,  # 3F12B80F, 32F0A7E9
        -1.85586374855275456654e-05,  # BEF375CB, DB605373
        2.59073051863633712884e-05,  # 3EFB2A70, 74BF7AD4
    ]
)
_PIO4 = 7.85398163397448278999e-01  # 3FE921FB, 54442D18
_PIO4LO = 3.06161699786838301793e-17  # 3C81A626, 33145C07


@_njit
def _ksin(x, y, iy):  # pragma: no cover - compiled by numba
    """__kernel_sin: sin(x + y) for |x| <= ~pi/4, y the tail of x (ignored when iy == 0)."""
    z = x * x
    w = z * z
    r = _S2 + z * (_S3 + z * _S4) + z * w * (_S5 + z * _S6)
    v = z * x
    if iy == 0:
        return x + v * (_S1 + z * r)
    return x - ((z * (0.5 * y - v * r) - y) - v * _S1)


@_njit
def _kcos(x, y):  # pragma: no cover - compiled by numba
    """__kernel_cos: cos(x + y) for |x| <= ~pi/4; w + tmp carries 1 - x^2/2 to beyond double."""
    z = x * x
    w = z * z
    r = z * (_C1 + z * (_C2 + z * _C3)) + w * w * (_C4 + z * (_C5 + z * _C6))
    hz = 0.5 * z
    w = 1.0 - hz
    return w + (((1.0 - w) - hz) + (z * r - x * y))


@_njit
def _ktan(x, y, iy):  # pragma: no cover - compiled by numba
    """__kernel_tan: tan(x + y) if iy == 1, -1 / tan(x + y) if iy == -1, for |x| <= ~pi/4."""
    hx = float_bits(x) >> 32
    ix = hx & 0x7FFFFFFF
    big = ix >= 0x3FE59428  # |x| >= 0.6744: tan(pi/4 - x) is better conditioned
    if big:
        if hx < 0:
            x = -x
            y = -y
        z = _PIO4 - x
        w = _PIO4LO - y
        x = z + w
        y = 0.0
    z = x * x
    w = z * z
    # x^5 (T1 + x^2 T2 + ...) split into odd and even powers of w for two independent chains
    r = _T[1] + w * (_T[3] + w * (_T[5] + w * (_T[7] + w * (_T[9] + w * _T[11]))))
    v = z * (_T[2] + w * (_T[4] + w * (_T[6] + w * (_T[8] + w * (_T[10] + w * _T[12])))))
    s = z * x
    r = y + z * (s * (r + v) + y)
    r += _T[0] * s
    w = x + r
    if big:
        v = float(iy)
        sign = -1.0 if hx < 0 else 1.0  # C: (double)(1 - ((hx >> 30) & 2))
        return sign * (v - 2.0 * (x - (w * w / (w + v) - r)))
    if iy == 1:
        return w
    # -1 / (x + r) to full accuracy: a split quotient (t + a (s + t v)) instead of one division
    z = bits_float(float_bits(w) & _HIGH_HALF)
    v = r - (z - x)  # z + v = r + x
    a = -1.0 / w
    t = bits_float(float_bits(a) & _HIGH_HALF)
    s = 1.0 + t * z
    return t + a * (s + t * v)


# --- e_rem_pio2.c: x - n pi/2 as y0 + y1, |y0| <= ~pi/4 ---

_INVPIO2 = 6.36619772367581382433e-01  # 0x3FE45F30, 0x6DC9C883: 53 bits of 2/pi
_PIO2_1 = 1.57079632673412561417e00  # 0x3FF921FB, 0x54400000: first 33 bits of pi/2
_PIO2_1T = 6.07710050650619224932e-11  # 0x3DD0B461, 0x1A626331: pi/2 - pio2_1
_PIO2_2 = 6.07710050630396597660e-11  # 0x3DD0B461, 0x1A600000: second 33 bits
_PIO2_2T = 2.02226624879595063154e-21  # 0x3BA3198A, 0x2E037073: pi/2 - (pio2_1 + pio2_2)
_PIO2_3 = 2.02226624871116645580e-21  # 0x3BA3198A, 0x2E000000: third 33 bits
_PIO2_3T = 8.47842766036889956997e-32  # 0x397B839A, 0x252049C1
_TOINT = 6755399441055744.0  # 0x1.8p52: x + 0x1.8p52 - 0x1.8p52 rounds x to an integer (|x| < 2^51)


@_njit
def _rem_pio2(x):  # pragma: no cover - compiled by numba
    """__ieee754_rem_pio2 for |x| > ~pi/4, finite: (n, y0, y1) with x = n pi/2 + y0 + y1."""
    hx = float_bits(x) >> 32
    ix = hx & 0x7FFFFFFF
    medium = False
    # |x| <= 9pi/4 (except near multiples of pi/2, where cancellation needs the medium path):
    # subtract k pi/2 with the 33 + 53-bit split, "one round good to 85 bits"
    if ix <= 0x400F6A7A:  # |x| ~<= 5pi/4
        if (ix & 0xFFFFF) == 0x921FB:  # |x| ~= pi/2 or 2pi/2
            medium = True
        elif ix <= 0x4002D97C:  # |x| ~<= 3pi/4
            if hx > 0:
                z = x - _PIO2_1
                y0 = z - _PIO2_1T
                return 1, y0, (z - y0) - _PIO2_1T
            z = x + _PIO2_1
            y0 = z + _PIO2_1T
            return -1, y0, (z - y0) + _PIO2_1T
        else:
            if hx > 0:
                z = x - 2 * _PIO2_1
                y0 = z - 2 * _PIO2_1T
                return 2, y0, (z - y0) - 2 * _PIO2_1T
            z = x + 2 * _PIO2_1
            y0 = z + 2 * _PIO2_1T
            return -2, y0, (z - y0) + 2 * _PIO2_1T
    elif ix <= 0x401C463B:  # |x| ~<= 9pi/4
        if ix <= 0x4015FDBC:  # |x| ~<= 7pi/4
            if ix == 0x4012D97C:  # |x| ~= 3pi/2
                medium = True
            elif hx > 0:
                z = x - 3 * _PIO2_1
                y0 = z - 3 * _PIO2_1T
                return 3, y0, (z - y0) - 3 * _PIO2_1T
            else:
                z = x + 3 * _PIO2_1
                y0 = z + 3 * _PIO2_1T
                return -3, y0, (z - y0) + 3 * _PIO2_1T
        else:
            if ix == 0x401921FB:  # |x| ~= 4pi/2
                medium = True
            elif hx > 0:
                z = x - 4 * _PIO2_1
                y0 = z - 4 * _PIO2_1T
                return 4, y0, (z - y0) - 4 * _PIO2_1T
            else:
                z = x + 4 * _PIO2_1
                y0 = z + 4 * _PIO2_1T
                return -4, y0, (z - y0) + 4 * _PIO2_1T
    if medium or ix < 0x413921FB:  # |x| ~< 2^20 (pi/2): Cody-Waite in up to three steps
        fn = (x * _INVPIO2 + _TOINT) - _TOINT  # rint(x 2/pi), round to nearest
        n = int(fn)
        r = x - fn * _PIO2_1
        w = fn * _PIO2_1T  # 1st round, good to 85 bits
        j = ix >> 20
        y0 = r - w
        i = j - ((float_bits(y0) >> 52) & 0x7FF)
        if i > 16:  # 2nd iteration needed, good to 118 bits
            t = r
            w = fn * _PIO2_2
            r = t - w
            w = fn * _PIO2_2T - ((t - r) - w)
            y0 = r - w
            i = j - ((float_bits(y0) >> 52) & 0x7FF)
            if i > 49:  # 3rd iteration needed, 151 bits: covers all possible cases
                t = r
                w = fn * _PIO2_3
                r = t - w
                w = fn * _PIO2_3T - ((t - r) - w)
                y0 = r - w
        return n, y0, (r - y0) - w
    # all other (large) arguments: z = scalbn(|x|, -ilogb(x) + 23) cut into three 24-bit pieces
    lx = float_bits(x) & _LOW_HALF
    e0 = (ix >> 20) - 1046  # e0 = ilogb(z) - 23
    z = bits_float(((ix - (e0 << 20)) << 32) | lx)
    tx0 = float(int(z))
    z = (z - tx0) * _TWO24
    tx1 = float(int(z))
    z = (z - tx1) * _TWO24
    tx2 = z
    nx = 3
    if tx2 == 0.0:  # skip zero terms
        nx = 2
        if tx1 == 0.0:
            nx = 1
    n, y0, y1 = _rem_pio2_large_call(tx0, tx1, tx2, e0, nx)
    if hx < 0:
        return -n, -y0, -y1
    return n, y0, y1


# --- k_rem_pio2.c: Payne-Hanek reduction for |x| >= 2^20 pi/2 ---

# 2/pi in 24-bit chunks: chunk i holds bits 24 i + 1 ... 24 i + 24 after the binary point (enough
# for any double exponent: at most (e0 - 3) / 24 + jk + the recomputation's few more terms)
_IPIO2 = np.array(
    [
        0xA2F983, 0x6E4E44, 0x1529FC, 0x2757D1, 0xF534DD, 0xC0DB62, 0x95993C, 0x439041, 0xFE5163, 0xABDEBB, 0xC561B7,
        0x246E3A, 0x424DD2, 0xE00649, 0x2EEA09, 0xD1921C, 0xFE1DEB, 0x1CB129, 0xA73EE8, 0x8235F5, 0x2EBB44, 0x84E99C,
        0x7026B4, 0x5F7E41, 0x3991D6, 0x398353, 0x39F49C, 0x845F8B, 0xBDF928, 0x3B1FF8, 0x97FFDE, 0x05980F, 0xEF2F11,
        0x8B5A0A, 0x6D1F6D, 0x367ECF, 0x27CB09, 0xB74F46, 0x3F669E, 0x5FEA2D, 0x7527BA, 0xC7EBE5, 0xF17B3D, 0x0739F7,
        0x8A5292, 0xEA6BFB, 0x5FB11F, 0x8D5D08, 0x560330, 0x46FC7B, 0x6BABF0, 0xCFBC20, 0x9AF436, 0x1DA9E3, 0x91615E,
        0xE61B08, 0x659985, 0x5F14A0, 0x68408D, 0xFFD880, 0x4D7327, 0x310606, 0x1556CA, 0x73A8C9, 0x60E27B, 0xC08C6B,
    ],
    dtype=np.int64,
)  # fmt: skip


# The reduction of huge arguments (|x| > 2^20 pi/2 ~ 1.6e6 rad) almost never runs, so it is plain
# Python on exact integers, reached through a ctypes callback registered with LLVM under a fixed
# symbol name: the kernels (and their cache entries) hold only a call to that symbol, and nothing
# is compiled for it. x 2/pi is formed exactly from 1584 bits of 2/pi (the table above), its
# fractional part taken to 130 bits and multiplied by 200 bits of pi/2; Python's int / int rounds
# correctly, so y0 + y1 is x - n pi/2 to ~2^-106 relative on every machine.
_TWO_OVER_PI_BITS = 24 * len(_IPIO2)
_TWO_OVER_PI = sum(int(c) << (24 * (len(_IPIO2) - 1 - i)) for i, c in enumerate(_IPIO2))  # floor(2/pi 2^1584)
_PIO2_200 = (1 << (_TWO_OVER_PI_BITS + 200)) // _TWO_OVER_PI  # pi/2 2^200, within one unit
_FRACTION_BITS = 130


def _rem_pio2_large_py(x0, x1, x2, e0, nx, y):
    """(n mod 8, y0, y1) with x - n pi/2 = y0 + y1, |y0| <= pi/4, for the positive x = (x0 + x1 2^-24 + x2 2^-48)
    2^e0 (x0, x1, x2 integers below 2^24, as fdlibm's __kernel_rem_pio2 takes them); y0, y1 written to ``y``."""
    big = (int(x0) << 48) + (int(x1) << 24) + int(x2)  # x = big 2^(e0 - 48)
    prod = big * _TWO_OVER_PI  # x 2/pi = prod 2^-point
    point = _TWO_OVER_PI_BITS + 48 - e0
    n = (prod >> point) & 7
    frac = prod & ((1 << point) - 1)
    if frac >= 1 << (point - 1):  # the nearest multiple: fraction in [-1/2, 1/2)
        n = (n + 1) & 7
        frac -= 1 << point
    shift = point - _FRACTION_BITS
    f = frac >> shift if shift >= 0 else frac << -shift
    num, bits = f * _PIO2_200, _FRACTION_BITS + 200  # y = num 2^-bits
    y0 = num / (1 << bits)
    y[0] = y0
    y[1] = (num - int(y0 * 2.0**bits)) / (1 << bits)
    return n


_REM_PIO2_LARGE_SYMBOL = "nfsim_fmath_rem_pio2_large_v2"
_REM_PIO2_LARGE_TYPE = ctypes.CFUNCTYPE(ctypes.c_int64, ctypes.c_double, ctypes.c_double, ctypes.c_double,
                                        ctypes.c_int64, ctypes.c_int64, ctypes.POINTER(ctypes.c_double))
_rem_pio2_large_callback = _REM_PIO2_LARGE_TYPE(_rem_pio2_large_py)  # kept alive for the process's lifetime
llvm_binding.add_symbol(_REM_PIO2_LARGE_SYMBOL, ctypes.cast(_rem_pio2_large_callback, ctypes.c_void_p).value)


@intrinsic
def _rem_pio2_large_call(typingctx, x0, x1, x2, e0, nx):  # pragma: no cover - compiled by numba
    """:func:`_rem_pio2_large_py` through its registered symbol: (n, y0, y1)."""
    sig = types.Tuple((types.int64, types.float64, types.float64))(
        types.float64, types.float64, types.float64, types.int64, types.int64
    )

    def codegen(context, builder, signature, args):
        fnty = ir.FunctionType(_I64, [_F64, _F64, _F64, _I64, _I64, _F64.as_pointer()])
        fn = cgutils.get_or_insert_function(builder.module, fnty, _REM_PIO2_LARGE_SYMBOL)
        y = cgutils.alloca_once(builder, _F64, size=2)
        vals = [context.cast(builder, v, t, d) for v, t, d in zip(args, signature.args, sig.args)]
        n = builder.call(fn, [*vals, y])
        y0 = builder.load(builder.gep(y, [ir.Constant(_I64, 0)]))
        y1 = builder.load(builder.gep(y, [ir.Constant(_I64, 1)]))
        return context.make_tuple(builder, signature.return_type, [n, y0, y1])

    return sig, codegen


# --- s_sin.c, s_cos.c, s_tan.c: n = quadrant of the reduced argument ---


@_njit
def sin(x):  # pragma: no cover - compiled by numba
    """The sine of x (radians), the same bits on every CPU and compilation target.

    fdlibm's ``sin`` (s_sin.c, k_sin.c, e_rem_pio2.c, k_rem_pio2.c): an exact-enough reduction
    by pi/2 for every finite x (Cody-Waite up to |x| ~ 2^20 pi/2, Payne-Hanek beyond) and a
    degree-13 odd polynomial. Largest error measured: 0.79 ulp, over 1.5 million
    arguments against mpmath at 40 digits (tests/test_fmath.py; the same for every function below).

    Parameters
    ----------
    x : float
        Angle in radians; an int is converted to float.

    Returns
    -------
    float
        sin(x); sin(+-0) = +-0, sin(+-inf) = sin(nan) = nan.
    """
    x = float(x)
    ix = (float_bits(x) >> 32) & 0x7FFFFFFF
    if ix <= 0x3FE921FB:  # |x| ~<= pi/4
        if ix < 0x3E500000:  # |x| < 2^-26: sin x = x to within half an ulp (and keeps -0)
            return x
        return _ksin(x, 0.0, 0)
    if ix >= 0x7FF00000:  # inf or nan
        return _NAN
    n, y0, y1 = _rem_pio2(x)
    q = n & 3
    if q == 0:
        return _ksin(y0, y1, 1)
    if q == 1:
        return _kcos(y0, y1)
    if q == 2:
        return -_ksin(y0, y1, 1)
    return -_kcos(y0, y1)


@_njit
def cos(x):  # pragma: no cover - compiled by numba
    """The cosine of x (radians), the same bits on every CPU and compilation target.

    fdlibm's ``cos`` (s_cos.c, k_cos.c, e_rem_pio2.c, k_rem_pio2.c), reduced as :func:`sin`.
    Largest error measured: 0.77 ulp.

    Parameters
    ----------
    x : float
        Angle in radians.

    Returns
    -------
    float
        cos(x); cos(+-0) = 1, cos(+-inf) = cos(nan) = nan.
    """
    x = float(x)
    ix = (float_bits(x) >> 32) & 0x7FFFFFFF
    if ix <= 0x3FE921FB:
        if ix < 0x3E46A09E:  # |x| < 2^-27 sqrt(2): cos x = 1 to within half an ulp
            return 1.0
        return _kcos(x, 0.0)
    if ix >= 0x7FF00000:
        return _NAN
    n, y0, y1 = _rem_pio2(x)
    q = n & 3
    if q == 0:
        return _kcos(y0, y1)
    if q == 1:
        return -_ksin(y0, y1, 1)
    if q == 2:
        return -_kcos(y0, y1)
    return _ksin(y0, y1, 1)


@_njit
def sincos(x):  # pragma: no cover - compiled by numba
    """(sin x, cos x) from one argument reduction: exactly ``(sin(x), cos(x))``, bit for bit.

    The thresholds and kernels are :func:`sin`'s and :func:`cos`'s (openlibm's s_sincos.c merges
    them too but uses cos's small-argument threshold for both, which this does not copy, so that
    the pair always equals the two functions).

    Parameters
    ----------
    x : float
        Angle in radians.

    Returns
    -------
    tuple of float
        (sin x, cos x).
    """
    x = float(x)
    ix = (float_bits(x) >> 32) & 0x7FFFFFFF
    if ix <= 0x3FE921FB:
        s = x if ix < 0x3E500000 else _ksin(x, 0.0, 0)
        c = 1.0 if ix < 0x3E46A09E else _kcos(x, 0.0)
        return s, c
    if ix >= 0x7FF00000:
        return _NAN, _NAN
    n, y0, y1 = _rem_pio2(x)
    s = _ksin(y0, y1, 1)
    c = _kcos(y0, y1)
    q = n & 3
    if q == 0:
        return s, c
    if q == 1:
        return c, -s
    if q == 2:
        return -s, -c
    return -c, s


@_njit
def tan(x):  # pragma: no cover - compiled by numba
    """The tangent of x (radians), the same bits on every CPU and compilation target.

    fdlibm's ``tan`` (s_tan.c, k_tan.c, e_rem_pio2.c, k_rem_pio2.c). Largest error measured: 0.86 ulp.

    Parameters
    ----------
    x : float
        Angle in radians.

    Returns
    -------
    float
        tan(x); tan(+-0) = +-0, tan(+-inf) = tan(nan) = nan.
    """
    x = float(x)
    ix = (float_bits(x) >> 32) & 0x7FFFFFFF
    if ix <= 0x3FE921FB:
        if ix < 0x3E400000:  # |x| < 2^-27
            return x
        return _ktan(x, 0.0, 1)
    if ix >= 0x7FF00000:
        return _NAN
    n, y0, y1 = _rem_pio2(x)
    return _ktan(y0, y1, 1 - ((n & 1) << 1))  # 1: n even, -1: n odd


# --- sin(pi x), cos(pi x): the reduction by 1/2 is exact, only pi r is rounded ---

_PI_HI = 3.1415926814079285e00  # 0x400921FB, 0x58000000: pi to 26 bits
_PI_LO = -2.7818135228334233e-08  # 0xBE5DDE97, 0x3DCB3B3A: pi - _PI_HI, rounded
_PI = 3.14159265358979311600e00  # 0x400921FB, 0x54442D18
_TWO53 = 9007199254740992.0
_TWOM53 = 1.1102230246251565e-16


@_njit
def _pi_times(r):  # pragma: no cover - compiled by numba
    """pi r as a double-double (hi, lo), |lo| <= ulp(hi) / 2, for |r| <= 1/4, r a normal double.

    r = rh + rl with rh r's top 21 bits: rh _PI_HI is exact (21 + 26 bits), the rest is small.
    """
    rh = bits_float(float_bits(r) & _HIGH_HALF)
    rl = r - rh
    hi = rh * _PI_HI
    lo = rl * (_PI_LO + _PI_HI) + rh * _PI_LO
    s = hi + lo  # Fast2Sum: |hi| >= |lo|
    return s, lo - (s - hi)


@_njit
def sincospi(x):  # pragma: no cover - compiled by numba
    """(sin(pi x), cos(pi x)) for a phase x in half-turns, without rounding the reduction.

    x = n/2 + r with n = rint(2x) and |r| <= 1/4: r = x - n/2 is exact (Sterbenz), so even a huge
    phase loses nothing but the rounding of pi r (computed as a double-double, after FreeBSD's
    s_sinpi.c / s_cospi.c) and of fdlibm's sin/cos kernels. Largest error measured: 0.77 ulp.

    Parameters
    ----------
    x : float
        The angle divided by pi (e.g. ``2 * cycles``).

    Returns
    -------
    tuple of float
        (sin(pi x), cos(pi x)). IEEE 754-2019's sinPi/cosPi values at the exact points: sin of an
        integer multiple of pi is +0 for x > 0 and -0 for x < 0 (so sinpi(-0) = -0), cos of an
        odd multiple of pi/2 is +0, and every |x| >= 2^52 is an integer (sin +-0, cos +-1 by its
        parity); nan and +-inf give (nan, nan).
    """
    x = float(x)
    ax = abs(x)
    if not ax < 4503599627370496.0:  # |x| >= 2^52 (all integers), inf or nan
        if ax == _INF or math.isnan(x):
            return _NAN, _NAN
        odd = ax < 9007199254740992.0 and (float_bits(x) & 1) == 1  # below 2^53 the last bit is the unit
        return (0.0 if x > 0.0 else -0.0), (-1.0 if odd else 1.0)
    n2 = rint(x + x)
    r = x - 0.5 * n2  # exact
    q = int(n2) & 3  # the quadrant: x = q/2 mod 2
    if r == 0.0:  # x a multiple of 1/2: exact values, with IEEE 754-2019's signs of zero
        z = math.copysign(0.0, x)  # sinPi(+n) = +0, sinPi(-n) = -0, sinPi(+-0) = +-0
        if q == 0:
            return z, 1.0
        if q == 1:
            return 1.0, 0.0
        if q == 2:
            return z, -1.0
        return -1.0, 0.0
    ir = (float_bits(r) >> 32) & 0x7FFFFFFF
    if ir < 0x3E200000:  # |r| < 2^-29: sin(pi r) = pi r, cos(pi r) = 1 to within half an ulp
        # scale up by 2^53 so that a subnormal r keeps its bits in the split, then scale back
        hi, lo = _pi_times(r * _TWO53)
        s = (hi + lo) * _TWOM53
        c = 1.0
    else:
        hi, lo = _pi_times(r)
        s = _ksin(hi, lo, 1)
        c = _kcos(hi, lo)
    if q == 0:
        return s, c
    if q == 1:
        return c, -s
    if q == 2:
        return -s, -c
    return -c, s


# --- s_atan.c, e_atan2.c, e_asin.c, e_acos.c ---

_ATANHI = np.array(
    [
        4.63647609000806093515e-01,  # atan(0.5)hi 0x3FDDAC67, 0x0561BB4F
        7.85398163397448278999e-01,  # atan(1.0)hi 0x3FE921FB, 0x54442D18
        9.82793723247329054082e-01,  # atan(1.5)hi 0x3FEF730B, 0xD281F69B
        1.57079632679489655800e00,  # atan(inf)hi 0x3FF921FB, 0x54442D18
    ]
)
_ATANLO = np.array(
    [
        2.26987774529616870924e-17,  # atan(0.5)lo 0x3C7A2B7F, 0x222F65E2
        3.06161699786838301793e-17,  # atan(1.0)lo 0x3C81A626, 0x33145C07
        1.39033110312309984516e-17,  # atan(1.5)lo 0x3C700788, 0x7AF0CBBD
        6.12323399573676603587e-17,  # atan(inf)lo 0x3C91A626, 0x33145C07
    ]
)
_AT0 = 3.33333333333329318027e-01  # 0x3FD55555, 0x5555550D
_AT1 = -1.99999999998764832476e-01  # 0xBFC99999, 0x9998EBC4
_AT2 = 1.42857142725034663711e-01  # 0x3FC24924, 0x920083FF
_AT3 = -1.11111104054623557880e-01  # 0xBFBC71C6, 0xFE231671
_AT4 = 9.09088713343650656196e-02  # 0x3FB745CD, 0xC54C206E
_AT5 = -7.69187620504482999495e-02  # 0xBFB3B0F2, 0xAF749A6D
_AT6 = 6.66107313738753120669e-02  # 0x3FB10D66, 0xA0D03D51
_AT7 = -5.83357013379057348645e-02  # 0xBFADDE2D, 0x52DEFD9A
_AT8 = 4.97687799461593236017e-02  # 0x3FA97B4B, 0x24760DEB
_AT9 = -3.65315727442169155270e-02  # 0xBFA2B444, 0x2C6A6C2F
_AT10 = 1.62858201153657823623e-02  # 0x3F90AD3A, 0xE322DA11


@_njit
def _atan(x, tail):  # pragma: no cover - compiled by numba
    """s_atan.c's atan(x) + tail, for a tail << ulp(atan x) (0.0 for atan itself: x - 0.0 is x,
    so atan's bits are fdlibm's); atan2 passes the derivative term of its quotient's rounding."""
    hx = float_bits(x) >> 32
    ix = hx & 0x7FFFFFFF
    if ix >= 0x44100000:  # |x| >= 2^66
        if math.isnan(x):
            return _NAN
        if hx > 0:
            return _ATANHI[3] + _ATANLO[3]
        return -_ATANHI[3] - _ATANLO[3]
    idx = -1
    if ix < 0x3FDC0000:  # |x| < 0.4375
        if ix < 0x3E400000:  # |x| < 2^-27
            return x
    else:
        x = abs(x)
        if ix < 0x3FF30000:  # |x| < 1.1875
            if ix < 0x3FE60000:  # 7/16 <= |x| < 11/16
                idx = 0
                x = (2.0 * x - 1.0) / (2.0 + x)
            else:  # 11/16 <= |x| < 19/16
                idx = 1
                x = (x - 1.0) / (x + 1.0)
        elif ix < 0x40038000:  # |x| < 2.4375
            idx = 2
            x = (x - 1.5) / (1.0 + 1.5 * x)
        else:  # 2.4375 <= |x| < 2^66
            idx = 3
            x = -1.0 / x
    z = x * x
    w = z * z
    # the sum from i = 0 to 10 of aT[i] z^(i+1), split into odd and even polynomials
    s1 = z * (_AT0 + w * (_AT2 + w * (_AT4 + w * (_AT6 + w * (_AT8 + w * _AT10)))))
    s2 = w * (_AT1 + w * (_AT3 + w * (_AT5 + w * (_AT7 + w * _AT9))))
    if idx < 0:
        return x - (x * (s1 + s2) - tail)
    z = _ATANHI[idx] - (((x * (s1 + s2) - _ATANLO[idx]) - tail) - x)
    return -z if hx < 0 else z


@_njit
def atan(x):  # pragma: no cover - compiled by numba
    """The arctangent of x in [-pi/2, pi/2], the same bits on every CPU and compilation target.

    fdlibm's ``atan`` (s_atan.c): reduction to |t| < 7/16 around atan(0.5), atan(1), atan(1.5)
    or atan(inf), then an odd degree-23 polynomial. Largest error measured: 0.85 ulp.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        atan(x); atan(+-0) = +-0, atan(+-inf) = +-pi/2 (rounded), atan(nan) = nan.
    """
    return _atan(float(x), 0.0)


_SPLIT = 134217729.0  # 2^27 + 1: Veltkamp's splitting constant


@_njit
def _quotient_residual(a, b, q):  # pragma: no cover - compiled by numba
    """a - q b exactly, for q = a / b rounded (the remainder of a correctly rounded quotient is a
    double), with q b as Dekker's exact product of Veltkamp-split halves: IEEE + - * only, no FMA.
    Needs a, b, q b well inside the exponent range (no overflow in the split, no underflow)."""
    c = _SPLIT * q
    qh = c - (c - q)
    ql = q - qh
    c = _SPLIT * b
    bh = c - (c - b)
    bl = b - bh
    p = q * b
    err = ((qh * bh - p) + qh * bl + ql * bh) + ql * bl  # q b = p + err exactly
    return (a - p) - err  # a - p is exact (Sterbenz: p is within an ulp of a)


_PI_O_4 = 7.8539816339744827900e-01  # 0x3FE921FB, 0x54442D18
_PI_O_2 = 1.5707963267948965580e00  # 0x3FF921FB, 0x54442D18
_PI_LO_A = 1.2246467991473531772e-16  # 0x3CA1A626, 0x33145C07: pi - _PI
_TWO600 = 4.149515568880993e180  # 2^600
_TWOM600 = 2.409919865102884e-181  # 2^-600


@_njit
def atan2(y, x):  # pragma: no cover - compiled by numba
    """The angle of the point (x, y) in [-pi, pi], the same bits on every CPU and target.

    fdlibm's ``atan2`` (e_atan2.c): atan(|y/x|) moved to the right quadrant with pi's tail kept.
    Largest error measured: 0.84 ulp; fdlibm's own reaches 1.22 (see the comments: not fdlibm there).

    Parameters
    ----------
    y, x : float
        The point's ordinate and abscissa (note the order, as C's atan2).

    Returns
    -------
    float
        atan2(y, x) with C99 Annex F's special values: atan2(+-0, +0) = +-0, atan2(+-0, -0) = +-pi,
        atan2(+-0, x<0) = +-pi, atan2(+-y, +-inf), atan2(+-inf, +-inf) = +-pi/4, +-3pi/4, and nan
        if either is nan.
    """
    y = float(y)
    x = float(x)
    if math.isnan(x) or math.isnan(y):
        return _NAN
    bx = float_bits(x)
    by = float_bits(y)
    hx = bx >> 32
    lx = bx & _LOW_HALF
    hy = by >> 32
    ly = by & _LOW_HALF
    ix = hx & 0x7FFFFFFF
    iy = hy & 0x7FFFFFFF
    if hx == 0x3FF00000 and lx == 0:  # x = 1.0
        return _atan(y, 0.0)
    m = (1 if hy < 0 else 0) | (2 if hx < 0 else 0)  # 2 sign(x) + sign(y)
    if (iy | ly) == 0:  # y = +-0
        if m <= 1:
            return y  # atan(+-0, +anything) = +-0
        if m == 2:
            return _PI + _TINY  # atan(+0, -anything) = pi
        return -_PI - _TINY  # atan(-0, -anything) = -pi
    if (ix | lx) == 0:  # x = +-0
        return -_PI_O_2 - _TINY if hy < 0 else _PI_O_2 + _TINY
    if ix == 0x7FF00000:  # x = +-inf
        if iy == 0x7FF00000:
            if m == 0:
                return _PI_O_4 + _TINY  # atan(+inf, +inf)
            if m == 1:
                return -_PI_O_4 - _TINY  # atan(-inf, +inf)
            if m == 2:
                return 3.0 * _PI_O_4 + _TINY  # atan(+inf, -inf)
            return -3.0 * _PI_O_4 - _TINY  # atan(-inf, -inf)
        if m == 0:
            return 0.0  # atan(+..., +inf)
        if m == 1:
            return -0.0  # atan(-..., +inf)
        if m == 2:
            return _PI + _TINY  # atan(+..., -inf)
        return -_PI - _TINY  # atan(-..., -inf)
    if iy == 0x7FF00000:  # y = +-inf
        return -_PI_O_2 - _TINY if hy < 0 else _PI_O_2 + _TINY
    # compute y/x
    k = (iy - ix) >> 20
    if k > 60:  # |y/x| > 2^60
        z = _PI_O_2 + 0.5 * _PI_LO_A
        m &= 1
    elif hx < 0 and k < -60:  # 0 > |y|/x > -2^-60
        z = 0.0
    else:  # safe to do y/x
        # fdlibm: z = atan(|y/x|), then pi - z for x < 0; the quotient's rounding (up to 0.8 ulp
        # through atan's slope) and the last subtraction's add to atan's own error: 1.2 ulps
        # measured. Not fdlibm: the quotient's rounding is recovered exactly, d = (|y| - q |x|) / |x|,
        # and enters atan as its first-order term d / (1 + q^2); for x < 0, pi - atan(q) is summed
        # in extra precision (_pi_minus_atan).
        ay = abs(y)
        ax = abs(x)
        q = ay / ax
        tail = 0.0
        if k >= -28:  # else q < 2^-28: atan(q) = q to within half an ulp, and pi - q needs no tail
            if ix > 0x5FE00000:  # |x| > 2^511: scale both (exactly) so that Dekker's product cannot overflow
                ay *= _TWOM600
                ax *= _TWOM600
            elif ix < 0x20000000:  # |x| < 2^-511: nor underflow (|k| <= 60: |y| within 2^61 of |x|)
                ay *= _TWO600
                ax *= _TWO600
            tail = (_quotient_residual(ay, ax, q) / ax) / (1.0 + q * q)
        if m >= 2:
            z = _pi_minus_atan(q, tail)
            return z if m == 2 else -z  # atan(+, -), atan(-, -)
        z = _atan(q, tail)
    if m == 0:
        return z  # atan(+, +)
    if m == 1:
        return -z  # atan(-, +)
    if m == 2:
        return _PI - (z - _PI_LO_A)  # atan(+, -)
    return (z - _PI_LO_A) - _PI  # atan(-, -)


@_njit
def _pi_minus_atan(q, tail):  # pragma: no cover - compiled by numba
    """pi - (atan(q) + tail) for 0 < q < 2^62, rounded once at the end: s_atan.c's reduction gives
    atan(q) + tail = hi + t - a (hi = atan(0.5), atan(1), atan(1.5), atan(inf) or 0, t the reduced
    argument, a the small rest); pi - hi - t is then formed exactly by two Fast2Sums."""
    ix = float_bits(q) >> 32
    hi = 0.0
    lo = 0.0
    idx = -1
    t = q
    if ix >= 0x3FDC0000:  # q >= 0.4375
        if ix < 0x3FF30000:  # q < 1.1875
            if ix < 0x3FE60000:  # 7/16 <= q < 11/16
                idx = 0
                t = (2.0 * q - 1.0) / (2.0 + q)
            else:  # 11/16 <= q < 19/16
                idx = 1
                t = (q - 1.0) / (q + 1.0)
        elif ix < 0x40038000:  # q < 2.4375
            idx = 2
            t = (q - 1.5) / (1.0 + 1.5 * q)
        else:  # 2.4375 <= q
            idx = 3
            t = -1.0 / q
        hi = _ATANHI[idx]
        lo = _ATANLO[idx]
    z = t * t
    w = z * z
    s1 = z * (_AT0 + w * (_AT2 + w * (_AT4 + w * (_AT6 + w * (_AT8 + w * _AT10)))))
    s2 = w * (_AT1 + w * (_AT3 + w * (_AT5 + w * (_AT7 + w * _AT9))))
    a = (t * (s1 + s2) - lo) - tail
    s = _PI - hi  # Fast2Sum, pi > hi
    e1 = (_PI - s) - hi
    r = s - t  # Fast2Sum, s >= pi/2 > |t|
    e2 = (s - r) - t
    return r + (((e1 + e2) + _PI_LO_A) + a)


_PIO2_HI = 1.57079632679489655800e00  # 0x3FF921FB, 0x54442D18
_PIO2_LO = 6.12323399573676603587e-17  # 0x3C91A626, 0x33145C07
_PIO4_HI = 7.85398163397448278999e-01  # 0x3FE921FB, 0x54442D18
# R(x^2), a rational approximation of (asin(x) - x) / x^3
_PS0 = 1.66666666666666657415e-01  # 0x3FC55555, 0x55555555
_PS1 = -3.25565818622400915405e-01  # 0xBFD4D612, 0x03EB6F7D
_PS2 = 2.01212532134862925881e-01  # 0x3FC9C155, 0x0E884455
_PS3 = -4.00555345006794114027e-02  # 0xBFA48228, 0xB5688F3B
_PS4 = 7.91534994289814532176e-04  # 0x3F49EFE0, 0x7501B288
_PS5 = 3.47933107596021167570e-05  # 0x3F023DE1, 0x0DFDF709
_QS1 = -2.40339491173441421878e00  # 0xC0033A27, 0x1C8A2D4B
_QS2 = 2.02094576023350569471e00  # 0x40002AE5, 0x9C598AC8
_QS3 = -6.88283971605453293030e-01  # 0xBFE6066C, 0x1B8D0159
_QS4 = 7.70381505559019352791e-02  # 0x3FB3B8C5, 0xB12E9282


@_njit
def _asin_r(t):  # pragma: no cover - compiled by numba
    """R(t) = p(t) / q(t) of e_asin.c / e_acos.c, (asin(s) - s) / s^3 at t = s^2."""
    p = t * (_PS0 + t * (_PS1 + t * (_PS2 + t * (_PS3 + t * (_PS4 + t * _PS5)))))
    q = 1.0 + t * (_QS1 + t * (_QS2 + t * (_QS3 + t * _QS4)))
    return p / q


@_njit
def asin(x):  # pragma: no cover - compiled by numba
    """The arcsine of x in [-pi/2, pi/2], the same bits on every CPU and compilation target.

    fdlibm's ``asin`` (e_asin.c): a rational approximation on [0, 0.5], and
    asin(x) = pi/2 - 2 asin(sqrt((1 - x)/2)) above, with sqrt's rounding corrected. Largest error measured:
    0.89 ulp.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        asin(x); asin(+-0) = +-0, asin(+-1) = +-pi/2 (rounded), nan for |x| > 1 and for nan.
    """
    x = float(x)
    hx = float_bits(x) >> 32
    ix = hx & 0x7FFFFFFF
    if ix >= 0x3FF00000:  # |x| >= 1
        lx = float_bits(x) & _LOW_HALF
        if ((ix - 0x3FF00000) | lx) == 0:  # asin(+-1) = +-pi/2
            return x * _PIO2_HI + x * _PIO2_LO
        return _NAN  # |x| > 1, or nan
    if ix < 0x3FE00000:  # |x| < 0.5
        if ix < 0x3E500000:  # |x| < 2^-26
            return x
        t = x * x
        return x + x * _asin_r(t)
    # 1 > |x| >= 0.5
    w = 1.0 - abs(x)
    t = w * 0.5
    r = _asin_r(t)
    s = math.sqrt(t)
    if ix >= 0x3FEF3333:  # |x| > 0.975
        t = _PIO2_HI - (2.0 * (s + s * r) - _PIO2_LO)
    else:
        w = bits_float(float_bits(s) & _HIGH_HALF)  # s's top 21 bits: f in the C's comment
        c = (t - w * w) / (s + w)  # w + c = sqrt(t) to beyond double
        p = 2.0 * s * r - (_PIO2_LO - 2.0 * c)
        q = _PIO4_HI - 2.0 * w
        t = _PIO4_HI - (p - q)
    return t if hx > 0 else -t


@_njit
def acos(x):  # pragma: no cover - compiled by numba
    """The arccosine of x in [0, pi], the same bits on every CPU and compilation target.

    fdlibm's ``acos`` (e_acos.c): pi/2 - asin(x) for |x| <= 0.5, 2 asin(sqrt((1 - |x|)/2))
    (reflected for x < 0) above, with asin's rational R. Largest error measured: 0.89 ulp.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        acos(x); acos(1) = +0, acos(-1) = pi (rounded), nan for |x| > 1 and for nan.
    """
    x = float(x)
    hx = float_bits(x) >> 32
    ix = hx & 0x7FFFFFFF
    if ix >= 0x3FF00000:  # |x| >= 1
        lx = float_bits(x) & _LOW_HALF
        if ((ix - 0x3FF00000) | lx) == 0:  # |x| == 1
            if hx > 0:
                return 0.0  # acos(1) = 0
            return _PI + 2.0 * _PIO2_LO  # acos(-1) = pi
        return _NAN  # |x| > 1, or nan
    if ix < 0x3FE00000:  # |x| < 0.5
        if ix <= 0x3C600000:  # |x| < 2^-57
            return _PIO2_HI + _PIO2_LO
        z = x * x
        r = _asin_r(z)
        return _PIO2_HI - (x - (_PIO2_LO - x * r))
    if hx < 0:  # x < -0.5
        z = (1.0 + x) * 0.5
        s = math.sqrt(z)
        r = _asin_r(z)
        w = r * s - _PIO2_LO
        return _PI - 2.0 * (s + w)
    # x > 0.5
    z = (1.0 - x) * 0.5
    s = math.sqrt(z)
    df = bits_float(float_bits(s) & _HIGH_HALF)
    c = (z - df * df) / (s + df)  # df + c = sqrt(z) to beyond double
    r = _asin_r(z)
    w = r * s + c
    return 2.0 * (df + w)


# --- e_exp.c, s_expm1.c ---

_O_THRESHOLD = 7.09782712893383973096e02  # 0x40862E42, 0xFEFA39EF: exp overflows above
_U_THRESHOLD = -7.45133219101941108420e02  # 0xC0874910, 0xD52D3051: exp underflows below
_LN2_HI = 6.93147180369123816490e-01  # 0x3FE62E42, 0xFEE00000
_LN2_LO = 1.90821492927058770002e-10  # 0x3DEA39EF, 0x35793C76
_INVLN2 = 1.44269504088896338700e00  # 0x3FF71547, 0x652B82FE
_P1 = 1.66666666666666019037e-01  # 0x3FC55555, 0x5555553E
_P2 = -2.77777777770155933842e-03  # 0xBF66C16C, 0x16BEBD93
_P3 = 6.61375632143793436117e-05  # 0x3F11566A, 0xAF25DE2C
_P4 = -1.65339022054652515390e-06  # 0xBEBBBD41, 0xC5D26BF1
_P5 = 4.13813679705723846039e-08  # 0x3E663769, 0x72BEA4D0
_TWOM1000 = 9.33263618503218878990e-302  # 2^-1000
_TWO1023 = 8.98846567431158e307  # 2^1023


@_njit
def exp(x):  # pragma: no cover - compiled by numba
    """e to the x, the same bits on every CPU and compilation target.

    fdlibm's ``exp`` (e_exp.c): x = k ln2 + r with ln2 in two parts, a degree-5 rational-like
    correction for exp(r) on |r| <= ln2/2, scaled by 2^k. exp(1) returns the double nearest e
    (openlibm's special case; fdlibm's formula gives one ulp above). Largest error measured: 0.89 ulp.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        exp(x); exp(+-0) = 1, exp(+inf) = inf, exp(-inf) = +0, inf above ~709.78 (overflow),
        subnormal then +0 below ~-708.4 (underflow past ~-745.13), exp(nan) = nan.
    """
    x = float(x)
    hx = float_bits(x) >> 32
    xsb = 1 if hx < 0 else 0  # sign bit of x
    hx &= 0x7FFFFFFF  # high word of |x|
    if hx >= 0x40862E42:  # |x| >= 709.78..., or not finite
        if hx >= 0x7FF00000:
            if math.isnan(x):
                return _NAN
            return x if xsb == 0 else 0.0  # exp(+-inf) = {inf, 0}
        if x > _O_THRESHOLD:
            return _HUGE * _HUGE  # overflow: inf
        if x < _U_THRESHOLD:
            return _TWOM1000 * _TWOM1000  # underflow: 0
    if x == 1.0:  # openlibm: the formula gives 2.7182818284590455; the nearest double to e is closer
        return 2.718281828459045235360
    k = 0
    hi = 0.0
    lo = 0.0
    if hx > 0x3FD62E42:  # |x| > 0.5 ln2: argument reduction
        if hx < 0x3FF0A2B2:  # and |x| < 1.5 ln2
            if xsb == 0:
                hi = x - _LN2_HI
                lo = _LN2_LO
                k = 1
            else:
                hi = x + _LN2_HI
                lo = -_LN2_LO
                k = -1
        else:
            k = int(_INVLN2 * x + (0.5 if xsb == 0 else -0.5))
            t = float(k)
            hi = x - t * _LN2_HI  # t * ln2_hi is exact here
            lo = t * _LN2_LO
        x = hi - lo
    elif hx < 0x3E300000:  # |x| < 2^-28
        return 1.0 + x
    # x is now in the primary range
    t = x * x
    if k >= -1021:
        twopk = bits_float((0x3FF + k) << 52)
    else:
        twopk = bits_float((0x3FF + k + 1000) << 52)
    c = x - t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5))))
    if k == 0:
        return 1.0 - ((x * c) / (c - 2.0) - x)
    y = 1.0 - ((lo - (x * c) / (2.0 - c)) - hi)
    if k >= -1021:
        if k == 1024:
            return y * 2.0 * _TWO1023
        return y * twopk
    return y * twopk * _TWOM1000


# scaled Q's of s_expm1.c: Qn_here = 2^n Qn, for R(2 z) where z = hxs = x x / 2
_Q1 = -3.33333333333331316428e-02  # BFA11111 111110F4
_Q2 = 1.58730158725481460165e-03  # 3F5A01A0 19FE5585
_Q3 = -7.93650757867487942473e-05  # BF14CE19 9EAADBB7
_Q4 = 4.00821782732936239552e-06  # 3ED0CFCA 86E65239
_Q5 = -2.01099218183624371326e-07  # BE8AFDB7 6E09C32D


@_njit
def expm1(x):  # pragma: no cover - compiled by numba
    """e to the x, minus 1, accurate for small x; the same bits on every CPU and target.

    fdlibm's ``expm1`` (s_expm1.c): the reduction of :func:`exp` with its rounding carried as a
    correction, a rational approximation of expm1(r), scaled back so that 2^k - 1 does not cancel.
    Largest error measured: 0.79 ulp.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        exp(x) - 1; expm1(+-0) = +-0, expm1(+inf) = inf, expm1(-inf) = -1, expm1(nan) = nan.
    """
    x = float(x)
    hx = float_bits(x) >> 32
    xsb = hx < 0  # sign bit of x
    hx &= 0x7FFFFFFF  # high word of |x|
    if hx >= 0x4043687A:  # |x| >= 56 ln2, or not finite
        if hx >= 0x40862E42:  # |x| >= 709.78...
            if hx >= 0x7FF00000:
                if math.isnan(x):
                    return _NAN
                return -1.0 if xsb else x  # exp(+-inf) - 1 = {inf, -1}
            if x > _O_THRESHOLD:
                return _HUGE * _HUGE  # overflow
        if xsb:  # x < -56 ln2: -1 to within half an ulp
            return _TINY - 1.0
    k = 0
    c = 0.0
    if hx > 0x3FD62E42:  # |x| > 0.5 ln2: argument reduction
        if hx < 0x3FF0A2B2:  # and |x| < 1.5 ln2
            if not xsb:
                hi = x - _LN2_HI
                lo = _LN2_LO
                k = 1
            else:
                hi = x + _LN2_HI
                lo = -_LN2_LO
                k = -1
        else:
            k = int(_INVLN2 * x + (-0.5 if xsb else 0.5))
            t = float(k)
            hi = x - t * _LN2_HI  # t * ln2_hi is exact here
            lo = t * _LN2_LO
        x = hi - lo
        c = (hi - x) - lo  # the reduction's rounding error
    elif hx < 0x3C900000:  # |x| < 2^-54: x (keeps -0)
        return x
    # x is now in the primary range
    hfx = 0.5 * x
    hxs = x * hfx
    r1 = 1.0 + hxs * (_Q1 + hxs * (_Q2 + hxs * (_Q3 + hxs * (_Q4 + hxs * _Q5))))
    t = 3.0 - r1 * hfx
    e = hxs * ((r1 - t) / (6.0 - x * t))
    if k == 0:
        return x - (x * e - hxs)  # c is 0
    twopk = bits_float((0x3FF + k) << 52)  # 2^k
    e = x * (e - c) - c
    e -= hxs
    if k == -1:
        return 0.5 * (x - e) - 0.5
    if k == 1:
        if x < -0.25:
            return -2.0 * (e - (x + 0.5))
        return 1.0 + 2.0 * (x - e)
    if k <= -2 or k > 56:  # suffices to return exp(x) - 1
        y = 1.0 - (e - x)
        if k == 1024:
            y = y * 2.0 * _TWO1023
        else:
            y = y * twopk
        return y - 1.0
    if k < 20:
        t = bits_float((0x3FF00000 - (0x200000 >> k)) << 32)  # t = 1 - 2^-k
        y = t - (e - x)
        return y * twopk
    t = bits_float((0x3FF - k) << 52)  # 2^-k
    y = x - (e + t)
    y += 1.0
    return y * twopk


# --- e_log.c, s_log1p.c, e_log2.c, e_log10.c (k_log.h) ---

_LG1 = 6.666666666666735130e-01  # 3FE55555 55555593
_LG2 = 3.999999999940941908e-01  # 3FD99999 9997FA04
_LG3 = 2.857142874366239149e-01  # 3FD24924 94229359
_LG4 = 2.222219843214978396e-01  # 3FCC71C5 1D8E78AF
_LG5 = 1.818357216161805012e-01  # 3FC74664 96CB03DE
_LG6 = 1.531383769920937332e-01  # 3FC39A09 D078C69F
_LG7 = 1.479819860511658591e-01  # 3FC2F112 DF3E5244


@_njit
def log(x):  # pragma: no cover - compiled by numba
    """The natural logarithm of x, the same bits on every CPU and compilation target.

    fdlibm's ``log`` (e_log.c): x = 2^k (1 + f) with sqrt(2)/2 < 1 + f < sqrt(2), and
    log(1 + f) = 2s + s R(s^2), s = f / (2 + f), R a degree-14 minimax polynomial. Largest error measured:
    0.83 ulp.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        log(x); log(+-0) = -inf, log(1) = +0, log(x < 0) = nan, log(+inf) = inf, log(nan) = nan.
    """
    x = float(x)
    bx = float_bits(x)
    hx = bx >> 32
    lx = bx & _LOW_HALF
    k = 0
    if hx < 0x00100000:  # x < 2^-1022
        if ((hx & 0x7FFFFFFF) | lx) == 0:
            return -_INF  # log(+-0) = -inf
        if hx < 0:
            return _NAN  # log(-#) = nan
        k -= 54
        x *= _TWO54  # subnormal number, scale up x
        hx = float_bits(x) >> 32
    if hx >= 0x7FF00000:
        return _NAN if math.isnan(x) else x
    k += (hx >> 20) - 1023
    hx &= 0x000FFFFF
    i = (hx + 0x95F64) & 0x100000
    x = bits_float(((hx | (i ^ 0x3FF00000)) << 32) | (float_bits(x) & _LOW_HALF))  # normalize x or x/2
    k += i >> 20
    f = x - 1.0
    dk = float(k)
    if (0x000FFFFF & (2 + hx)) < 3:  # -2^-20 <= f < 2^-20
        if f == 0.0:
            if k == 0:
                return 0.0
            return dk * _LN2_HI + dk * _LN2_LO
        r = f * f * (0.5 - 0.33333333333333333 * f)
        if k == 0:
            return f - r
        return dk * _LN2_HI - ((r - dk * _LN2_LO) - f)
    s = f / (2.0 + f)
    z = s * s
    i = hx - 0x6147A
    w = z * z
    j = 0x6B851 - hx
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    i |= j
    r = t2 + t1
    if i > 0:
        hfsq = 0.5 * f * f
        if k == 0:
            return f - (hfsq - s * (hfsq + r))
        return dk * _LN2_HI - ((hfsq - (s * (hfsq + r) + dk * _LN2_LO)) - f)
    if k == 0:
        return f - s * (f - r)
    return dk * _LN2_HI - ((s * (f - r) - dk * _LN2_LO) - f)


_LOG1P_HX_MIN = 0xBFD2BEC4 - (1 << 32)  # (int32_t)0xbfd2bec4: 1 + x >= sqrt(2)/2-


@_njit
def log1p(x):  # pragma: no cover - compiled by numba
    """log(1 + x), accurate for small x; the same bits on every CPU and compilation target.

    fdlibm's ``log1p`` (s_log1p.c): :func:`log`'s method on u = 1 + x rounded, plus the
    correction c/u for that rounding. Largest error measured: 0.84 ulp.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        log(1 + x); log1p(+-0) = +-0, log1p(-1) = -inf, log1p(x < -1) = nan, log1p(+inf) = inf,
        log1p(nan) = nan.
    """
    x = float(x)
    hx = float_bits(x) >> 32
    ax = hx & 0x7FFFFFFF
    k = 1
    f = 0.0
    c = 0.0
    hu = 0
    if hx < 0x3FDA827A:  # 1 + x < sqrt(2)+
        if ax >= 0x3FF00000:  # x <= -1.0
            if x == -1.0:
                return -_INF  # log1p(-1) = -inf
            return _NAN  # log1p(x < -1) = nan
        if ax < 0x3E200000:  # |x| < 2^-29
            if ax < 0x3C900000:  # |x| < 2^-54
                return x
            return x - x * x * 0.5
        if hx > 0 or hx <= _LOG1P_HX_MIN:  # sqrt(2)/2- <= 1 + x < sqrt(2)+
            k = 0
            f = x
            hu = 1
    if hx >= 0x7FF00000:
        return _NAN if math.isnan(x) else x
    if k != 0:
        if hx < 0x43400000:
            u = 1.0 + x
            hu = float_bits(u) >> 32
            k = (hu >> 20) - 1023
            c = 1.0 - (u - x) if k > 0 else x - (u - 1.0)  # correction term
            c /= u
        else:
            u = x
            hu = float_bits(u) >> 32
            k = (hu >> 20) - 1023
            c = 0.0
        hu &= 0x000FFFFF
        # the sqrt(2) used here is stricter than the ones above, so that the k == 0 case (which
        # drops the correction c) is never reached from here
        if hu < 0x6A09E:  # u ~< sqrt(2)
            u = bits_float(((hu | 0x3FF00000) << 32) | (float_bits(u) & _LOW_HALF))  # normalize u
        else:
            k += 1
            u = bits_float(((hu | 0x3FE00000) << 32) | (float_bits(u) & _LOW_HALF))  # normalize u/2
            hu = (0x00100000 - hu) >> 2
        f = u - 1.0
    hfsq = 0.5 * f * f
    dk = float(k)
    if hu == 0:  # |f| < 2^-20
        if f == 0.0:
            if k == 0:
                return 0.0
            c += dk * _LN2_LO
            return dk * _LN2_HI + c
        r = hfsq * (1.0 - 0.66666666666666666 * f)
        if k == 0:
            return f - r
        return dk * _LN2_HI - ((r - (dk * _LN2_LO + c)) - f)
    s = f / (2.0 + f)
    z = s * s
    r = z * (_LG1 + z * (_LG2 + z * (_LG3 + z * (_LG4 + z * (_LG5 + z * (_LG6 + z * _LG7))))))
    if k == 0:
        return f - (hfsq - s * (hfsq + r))
    return dk * _LN2_HI - ((hfsq - (s * (hfsq + r) + (dk * _LN2_LO + c))) - f)


@_njit
def _k_log1p(f):  # pragma: no cover - compiled by numba
    """k_log.h's k_log1p: log(1 + f) - f + f^2/2 for sqrt(2)/2 - 1 < f < sqrt(2) - 1."""
    s = f / (2.0 + f)
    z = s * s
    w = z * z
    t1 = w * (_LG2 + w * (_LG4 + w * _LG6))
    t2 = z * (_LG1 + w * (_LG3 + w * (_LG5 + w * _LG7)))
    r = t2 + t1
    hfsq = 0.5 * f * f
    return s * (hfsq + r)


@_njit
def _log_reduce(x):  # pragma: no cover - compiled by numba
    """The common head of e_log2.c and e_log10.c for finite x > 0, x != 1: (k, f) with
    x = 2^k (1 + f), sqrt(2)/2 < 1 + f < sqrt(2)."""
    k = 0
    hx = float_bits(x) >> 32
    if hx < 0x00100000:  # subnormal number, scale up x
        k -= 54
        x *= _TWO54
        hx = float_bits(x) >> 32
    k += (hx >> 20) - 1023
    hx &= 0x000FFFFF
    i = (hx + 0x95F64) & 0x100000
    x = bits_float(((hx | (i ^ 0x3FF00000)) << 32) | (float_bits(x) & _LOW_HALF))  # normalize x or x/2
    k += i >> 20
    return k, x - 1.0


@_njit
def _log_special(x):  # pragma: no cover - compiled by numba
    """0 if x is finite, > 0 and != 1 (log2 and log10 compute), else 1 (the result is x's special value)."""
    bx = float_bits(x)
    hx = bx >> 32
    if hx < 0x00100000:
        if ((hx & 0x7FFFFFFF) | (bx & _LOW_HALF)) == 0 or hx < 0:
            return 1
        return 0
    if hx >= 0x7FF00000 or bx == 0x3FF0000000000000:
        return 1
    return 0


@_njit
def _log_special_value(x):  # pragma: no cover - compiled by numba
    """log2's and log10's value where _log_special(x): -inf at +-0, nan below 0, +0 at 1, x at +inf."""
    if x == 0.0:
        return -_INF
    if x < 0.0 or math.isnan(x):
        return _NAN
    if x == 1.0:
        return 0.0
    return x  # +inf


_IVLN2HI = 1.44269504072144627571e00  # 0x3FF71547, 0x65200000
_IVLN2LO = 1.67517131648865118353e-10  # 0x3DE705FC, 0x2EEFA200


@_njit
def log2(x):  # pragma: no cover - compiled by numba
    """The base-2 logarithm of x, the same bits on every CPU and compilation target.

    FreeBSD's ``log2`` (e_log2.c, k_log.h; Bruce D. Evans on fdlibm's log): f - f^2/2 split
    into hi + lo and multiplied by 1/ln2 in extra precision, k added exactly. log2(2^k) = k
    exactly. Largest error measured: 0.77 ulp.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        log2(x); log2(+-0) = -inf, log2(1) = +0, log2(x < 0) = nan, log2(+inf) = inf, nan for nan.
    """
    x = float(x)
    if _log_special(x):
        return _log_special_value(x)
    k, f = _log_reduce(x)
    y = float(k)
    hfsq = 0.5 * f * f
    r = _k_log1p(f)
    # f - hfsq in extra precision (hi has 21 bits, so the products by ivln2hi are exact): x near
    # 1, sqrt(2) or sqrt(2)/2 would otherwise cancel; y + val_hi likewise added in extra precision
    hi = bits_float(float_bits(f - hfsq) & _HIGH_HALF)
    lo = (f - hi) - hfsq + r
    val_hi = hi * _IVLN2HI
    val_lo = (lo + hi) * _IVLN2LO + lo * _IVLN2HI
    w = y + val_hi
    val_lo += (y - w) + val_hi
    val_hi = w
    return val_lo + val_hi


_IVLN10HI = 4.34294481878168880939e-01  # 0x3FDBCB7B, 0x15200000
_IVLN10LO = 2.50829467116452752298e-11  # 0x3DBB9438, 0xCA9AADD5
_LOG10_2HI = 3.01029995663611771306e-01  # 0x3FD34413, 0x509F6000
_LOG10_2LO = 3.69423907715893078616e-13  # 0x3D59FEF3, 0x11F12B36


@_njit
def log10(x):  # pragma: no cover - compiled by numba
    """The base-10 logarithm of x, the same bits on every CPU and compilation target.

    FreeBSD's ``log10`` (e_log10.c, k_log.h), as :func:`log2` with 1/ln10 and k log10(2) in two
    parts. Largest error measured: 0.71 ulp.

    Parameters
    ----------
    x : float

    Returns
    -------
    float
        log10(x); log10(+-0) = -inf, log10(1) = +0, log10(x < 0) = nan, log10(+inf) = inf, nan for nan.
    """
    x = float(x)
    if _log_special(x):
        return _log_special_value(x)
    k, f = _log_reduce(x)
    y = float(k)
    hfsq = 0.5 * f * f
    r = _k_log1p(f)
    hi = bits_float(float_bits(f - hfsq) & _HIGH_HALF)
    lo = (f - hi) - hfsq + r
    val_hi = hi * _IVLN10HI
    y2 = y * _LOG10_2HI
    val_lo = y * _LOG10_2LO + (lo + hi) * _IVLN10LO + lo * _IVLN10HI
    # y2 + val_hi in extra precision: not strictly needed (no large cancellation), but it costs
    # little and reduces the error for many arguments
    w = y2 + val_hi
    val_lo += (y2 - w) + val_hi
    val_hi = w
    return val_lo + val_hi


# --- e_pow.c ---

_TWO53P = 9007199254740992.0  # 0x43400000, 0x00000000
# poly coefs for (3/2) (log(x) - 2s - 2/3 s^3)
_L1 = 5.99999999999994648725e-01  # 0x3FE33333, 0x33333303
_L2 = 4.28571428578550184252e-01  # 0x3FDB6DB6, 0xDB6FABFF
_L3 = 3.33333329818377432918e-01  # 0x3FD55555, 0x518F264D
_L4 = 2.72728123808534006489e-01  # 0x3FD17460, 0xA91D4101
_L5 = 2.30660745775561754067e-01  # 0x3FCD864A, 0x93C9DB65
_L6 = 2.06975017800338417784e-01  # 0x3FCA7E28, 0x4A454EEF
_LN2 = 6.93147180559945286227e-01  # 0x3FE62E42, 0xFEFA39EF: lg2 in the C
_LN2_H = 6.93147182464599609375e-01  # 0x3FE62E43, 0x00000000
_LN2_L = -1.90465429995776804525e-09  # 0xBE205C61, 0x0CA86C39
_OVT = 8.0085662595372944372e-17  # -(1024 - log2(ovfl + .5ulp))
_CP = 9.61796693925975554329e-01  # 0x3FEEC709, 0xDC3A03FD = 2/(3 ln2)
_CP_H = 9.61796700954437255859e-01  # 0x3FEEC709, 0xE0000000 = (float)cp
_CP_L = -7.02846165095275826516e-09  # 0xBE3E2FE0, 0x145B01F5 = tail of cp_h
_IVLN2 = 1.44269504088896338700e00  # 0x3FF71547, 0x652B82FE = 1/ln2
_IVLN2_H = 1.44269502162933349609e00  # 0x3FF71547, 0x60000000 = 24b 1/ln2
_IVLN2_L = 1.92596299112661746887e-08  # 0x3E54AE0B, 0xF85DDF44 = 1/ln2 tail
_DP_H1 = 5.84962487220764160156e-01  # 0x3FE2B803, 0x40000000: dp_h[1], log2(1.5) high
_DP_L1 = 1.35003920212974897128e-08  # 0x3E4CFDEB, 0x43CFD006: dp_l[1]


@_njit
def pow(x, y):  # pragma: no cover - compiled by numba
    """x to the power y, the same bits on every CPU and compilation target.

    fdlibm's ``pow`` (e_pow.c, FreeBSD's revision): log2(x) to ~64 bits as t1 + t2, times y split
    in two, then 2^(n + y') with |y'| <= 1/2. Exact for representable integer powers of integers.
    Largest error measured: 0.83 ulp; fdlibm's own reaches hundreds of ulps for |y| > 2^31 and x within
    2^-20 of 1 (fixed here, see "Not fdlibm").

    Parameters
    ----------
    x, y : float

    Returns
    -------
    float
        x^y with C99 Annex F's special cases: pow(x, +-0) = 1 and pow(1, y) = 1 even for nan,
        pow(-1, +-inf) = 1, pow(x < 0, non-integer) = nan, pow(+-0, y < 0) = +-inf (sign for odd
        integer y), pow(+-0, y > 0) = +-0, pow(-inf, y) = pow(-0, -y), +-inf on overflow and +-0 on
        underflow, nan if x or y is nan otherwise.
    """
    x = float(x)
    y = float(y)
    bx = float_bits(x)
    by = float_bits(y)
    hx = bx >> 32
    lx = bx & _LOW_HALF
    hy = by >> 32
    ly = by & _LOW_HALF
    ix = hx & 0x7FFFFFFF
    iy = hy & 0x7FFFFFFF
    if (iy | ly) == 0:  # y == +-0: x^0 = 1
        return 1.0
    if hx == 0x3FF00000 and lx == 0:  # x == 1: 1^y = 1, even if y is nan
        return 1.0
    if math.isnan(x) or math.isnan(y):  # y != 0: nan if either is nan
        return _NAN
    # yisint = 0: y is not an integer, 1: an odd integer, 2: an even integer (decided if x < 0)
    yisint = 0
    if hx < 0:
        if iy >= 0x43400000:  # |y| >= 2^53: an even integer
            yisint = 2
        elif iy >= 0x3FF00000:
            k = (iy >> 20) - 0x3FF  # exponent
            if k > 20:
                j = ly >> (52 - k)
                if (j << (52 - k)) == ly:
                    yisint = 2 - (j & 1)
            elif ly == 0:
                j = iy >> (20 - k)
                if (j << (20 - k)) == iy:
                    yisint = 2 - (j & 1)
    # special values of y
    if ly == 0:
        if iy == 0x7FF00000:  # y is +-inf
            if ((ix - 0x3FF00000) | lx) == 0:
                return 1.0  # (-1)^+-inf is 1 (C99)
            if ix >= 0x3FF00000:  # (|x| > 1)^+-inf = inf, 0
                return y if hy >= 0 else 0.0
            return -y if hy < 0 else 0.0  # (|x| < 1)^-,+inf = inf, 0
        if iy == 0x3FF00000:  # y is +-1
            if hy < 0:
                return 1.0 / x
            return x
        if hy == 0x40000000:  # y is 2
            return x * x
        if hy == 0x3FE00000 and hx >= 0:  # y is 0.5, x >= +0
            return math.sqrt(x)
    ax = abs(x)
    # special values of x
    if lx == 0 and (ix == 0x7FF00000 or ix == 0 or ix == 0x3FF00000):
        z = ax  # x is +-0, +-inf, +-1
        if hy < 0:
            z = 1.0 / z  # z = 1/|x|
        if hx < 0:
            if ((ix - 0x3FF00000) | yisint) == 0:
                z = _NAN  # (-1)^non-int is nan
            elif yisint == 1:
                z = -z  # (x < 0)^odd = -(|x|^odd)
        return z
    # C: n = ((u_int32_t)hx >> 31) - 1, 0 for x < 0, -1 for x > 0
    n = 0 if hx < 0 else -1
    if (n | yisint) == 0:  # (x < 0)^(non-int) is nan
        return _NAN
    s = 1.0  # the sign of the result: -1 for (-ve)^(odd int)
    if (n | (yisint - 1)) == 0:
        s = -1.0
    if iy > 0x41E00000:  # |y| > 2^31
        if iy > 0x43F00000:  # |y| > 2^64: must over/underflow
            if ix <= 0x3FEFFFFF:
                return _HUGE * _HUGE if hy < 0 else _TINY * _TINY
            if ix >= 0x3FF00000:
                return _HUGE * _HUGE if hy > 0 else _TINY * _TINY
        # over/underflow if x is not close to one
        if ix < 0x3FEFFFFF:
            return s * _HUGE * _HUGE if hy < 0 else s * _TINY * _TINY
        if ix > 0x3FF00000:
            return s * _HUGE * _HUGE if hy > 0 else s * _TINY * _TINY
        # now |1 - x| is tiny <= 2^-20: log(x) by x - x^2/2 + x^3/3 - x^4/4 suffices
        t = ax - 1.0  # exact, up to 33 significant bits
        w = (t * t) * (0.5 - t * (0.3333333333333333333333 - t * 0.25))
        # Not fdlibm: the C's u = ivln2_h t (ivln2_h has 24 significant bits) is not exact for a t
        # of 33 bits, and y log2(x) amplifies its rounding up to ~650 ulps (measured 374 at
        # x = 0.9999999028889602, y = -6698268992.693412; picolibc fixed the same bug in 2023).
        # Split t so that the product is exact: t_hi's 21 bits times 24 fit in 53.
        t_hi = bits_float(float_bits(t) & _HIGH_HALF)
        u = _IVLN2_H * t_hi
        v = ((t - t_hi) * _IVLN2_H + t * _IVLN2_L) - w * _IVLN2
        t1 = bits_float(float_bits(u + v) & _HIGH_HALF)
        t2 = v - (t1 - u)
    else:
        n = 0
        if ix < 0x00100000:  # subnormal x
            ax *= _TWO53P
            n -= 53
            ix = float_bits(ax) >> 32
        n += (ix >> 20) - 0x3FF
        j = ix & 0x000FFFFF
        # determine the interval
        ix = j | 0x3FF00000  # normalize ix
        if j <= 0x3988E:  # |x| < sqrt(3/2)
            k = 0
        elif j < 0xBB67A:  # |x| < sqrt(3)
            k = 1
        else:
            k = 0
            n += 1
            ix -= 0x00100000
        ax = bits_float((ix << 32) | (float_bits(ax) & _LOW_HALF))
        bp = 1.5 if k == 1 else 1.0
        dp_h = _DP_H1 if k == 1 else 0.0
        dp_l = _DP_L1 if k == 1 else 0.0
        # ss = s_h + s_l = (x - 1)/(x + 1) or (x - 1.5)/(x + 1.5)
        u = ax - bp
        v = 1.0 / (ax + bp)
        ss = u * v
        s_h = bits_float(float_bits(ss) & _HIGH_HALF)
        # t_h = ax + bp, high part
        t_h = bits_float((((ix >> 1) | 0x20000000) + 0x00080000 + (k << 18)) << 32)
        t_l = ax - (t_h - bp)
        s_l = v * ((u - s_h * t_h) - s_h * t_l)
        # compute log(ax)
        s2 = ss * ss
        r = s2 * s2 * (_L1 + s2 * (_L2 + s2 * (_L3 + s2 * (_L4 + s2 * (_L5 + s2 * _L6)))))
        r += s_l * (s_h + ss)
        s2 = s_h * s_h
        t_h = bits_float(float_bits(3.0 + s2 + r) & _HIGH_HALF)
        t_l = r - ((t_h - 3.0) - s2)
        # u + v = ss (1 + ...)
        u = s_h * t_h
        v = s_l * t_h + t_l * ss
        # 2/(3 log2) (ss + ...)
        p_h = bits_float(float_bits(u + v) & _HIGH_HALF)
        p_l = v - (p_h - u)
        z_h = _CP_H * p_h  # cp_h + cp_l = 2/(3 log2)
        z_l = _CP_L * p_h + p_l * _CP + dp_l
        # log2(ax) = (ss + ...) 2/(3 log2) = n + dp_h + z_h + z_l
        t = float(n)
        t1 = bits_float(float_bits(((z_h + z_l) + dp_h) + t) & _HIGH_HALF)
        t2 = z_l - (((t1 - t) - dp_h) - z_h)
    # split y into y1 + y2 and compute (y1 + y2) (t1 + t2)
    y1 = bits_float(float_bits(y) & _HIGH_HALF)
    p_l = (y - y1) * t1 + y * t2
    p_h = y1 * t1
    z = p_l + p_h
    bz = float_bits(z)
    j = bz >> 32  # signed high word
    i = bz & _LOW_HALF
    if j >= 0x40900000:  # z >= 1024
        if ((j - 0x40900000) | i) != 0:  # z > 1024
            return s * _HUGE * _HUGE  # overflow
        if p_l + _OVT > z - p_h:
            return s * _HUGE * _HUGE  # overflow
    elif (j & 0x7FFFFFFF) >= 0x4090CC00:  # z <= -1075 (j is negative here)
        if (j & _LOW_HALF) != 0xC090CC00 or i != 0:  # z < -1075
            return s * _TINY * _TINY  # underflow
        if p_l <= z - p_h:
            return s * _TINY * _TINY  # underflow
    # compute 2^(p_h + p_l)
    i = j & 0x7FFFFFFF
    k = (i >> 20) - 0x3FF
    n = 0
    if i > 0x3FE00000:  # |z| > 0.5: n = [z + 0.5]
        n = j + (0x00100000 >> (k + 1))
        k = ((n & 0x7FFFFFFF) >> 20) - 0x3FF  # new k for n
        t = bits_float(((n & ~(0x000FFFFF >> k)) & _LOW_HALF) << 32)
        n = ((n & 0x000FFFFF) | 0x00100000) >> (20 - k)
        if j < 0:
            n = -n
        p_h -= t
    t = bits_float(float_bits(p_l + p_h) & _HIGH_HALF)
    u = t * _LN2_H
    v = (p_l - (t - p_h)) * _LN2 + t * _LN2_L
    z = u + v
    w = v - (z - u)
    t = z * z
    t1 = z - t * (_P1 + t * (_P2 + t * (_P3 + t * (_P4 + t * _P5))))
    r = (z * t1) / (t1 - 2.0) - (w + z * w)
    z = 1.0 - (r - z)
    j = float_bits(z) >> 32
    j += n * 0x100000  # C: j += (n << 20)
    if (j >> 20) <= 0:
        z = _scalbn(z, n)  # subnormal output
    else:
        z = bits_float((j << 32) | (float_bits(z) & _LOW_HALF))
    return s * z


# --- e_hypot.c ---


@_njit
def hypot(x, y):  # pragma: no cover - compiled by numba
    """sqrt(x^2 + y^2) without undue overflow or underflow; the same bits on every CPU and target.

    fdlibm's ``hypot`` (e_hypot.c): scaling by 2^+-600 or 2^1022 at the extremes, and x^2 + y^2
    formed from split operands so that the one rounding left is sqrt's. Largest error measured: 0.93 ulp.

    Parameters
    ----------
    x, y : float

    Returns
    -------
    float
        hypot(x, y) >= 0; +inf if either is +-inf (even if the other is nan, C99), else nan if
        either is nan; hypot(x, +-0) = |x|.
    """
    x = float(x)
    y = float(y)
    if math.isnan(x) or math.isnan(y):
        if abs(x) == _INF or abs(y) == _INF:
            return _INF
        return _NAN
    ha = (float_bits(x) >> 32) & 0x7FFFFFFF
    hb = (float_bits(y) >> 32) & 0x7FFFFFFF
    if hb > ha:
        a = y
        b = x
        ha, hb = hb, ha
    else:
        a = x
        b = y
    a = abs(a)
    b = abs(b)
    if (ha - hb) > 0x3C00000:  # a/b > 2^60
        return a + b
    k = 0
    if ha > 0x5F300000:  # a > 2^500
        if ha >= 0x7FF00000:  # inf (nan was handled above)
            return _INF
        # scale a and b by 2^-600
        ha -= 0x25800000
        hb -= 0x25800000
        k += 600
        a = bits_float((ha << 32) | (float_bits(a) & _LOW_HALF))
        b = bits_float((hb << 32) | (float_bits(b) & _LOW_HALF))
    if hb < 0x20B00000:  # b < 2^-500
        if hb <= 0x000FFFFF:  # subnormal b or 0
            if b == 0.0:
                return a
            t1 = 4.49423283715579e307  # 2^1022
            b *= t1
            a *= t1
            k -= 1022
        else:  # scale a and b by 2^600
            ha += 0x25800000
            hb += 0x25800000
            k -= 600
            a = bits_float((ha << 32) | (float_bits(a) & _LOW_HALF))
            b = bits_float((hb << 32) | (float_bits(b) & _LOW_HALF))
    # medium size a and b
    w = a - b
    if w > b:
        t1 = bits_float(ha << 32)
        t2 = a - t1
        w = math.sqrt(t1 * t1 - (b * (-b) - t2 * (a + t1)))
    else:
        a = a + a
        y1 = bits_float(hb << 32)
        y2 = b - y1
        t1 = bits_float((ha + 0x00100000) << 32)
        t2 = a - t1
        w = math.sqrt(t1 * y1 - (w * (-w) - (t1 * y2 + t2 * b)))
    if k != 0:
        return bits_float((0x3FF + k) << 52) * w
    return w


# --- array versions for numpy callers: cached compiled loops over the scalar functions ---
# (numba's DUFunc builds its ufunc loop anew in every process, ~60 ms a function, and its 0.68
# loop mishandles a strided ``out=``; a plain compiled loop on contiguous copies loads from the
# cache and leaves numpy's broadcasting to numpy)


@_njit
def _loop_sin(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = sin(x[i])


@_njit
def _loop_cos(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = cos(x[i])


@_njit
def _loop_tan(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = tan(x[i])


@_njit
def _loop_atan(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = atan(x[i])


@_njit
def _loop_asin(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = asin(x[i])


@_njit
def _loop_acos(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = acos(x[i])


@_njit
def _loop_exp(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = exp(x[i])


@_njit
def _loop_expm1(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = expm1(x[i])


@_njit
def _loop_log(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = log(x[i])


@_njit
def _loop_log1p(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = log1p(x[i])


@_njit
def _loop_log2(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = log2(x[i])


@_njit
def _loop_log10(x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = log10(x[i])


@_njit
def _loop_atan2(y, x, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = atan2(y[i], x[i])


@_njit
def _loop_pow(x, y, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = pow(x[i], y[i])


@_njit
def _loop_hypot(x, y, out):  # pragma: no cover - compiled by numba
    for i in range(x.shape[0]):
        out[i] = hypot(x[i], y[i])


def _apply(loop, *args, out=None):
    """``loop`` over the float64 broadcast of ``args`` (contiguous copies), shaped like numpy's result: a numpy
    float64 scalar for scalar inputs, an array otherwise; ``out=`` (an array of the result's shape) is filled too."""
    arrays = [np.asarray(a, dtype=np.float64) for a in args]
    if len(arrays) > 1:
        arrays = np.broadcast_arrays(*arrays)
    shape = arrays[0].shape
    flat = [np.ascontiguousarray(a).reshape(-1) for a in arrays]
    res = np.empty(flat[0].size)
    loop(*flat, res)
    res = res.reshape(shape)
    if out is not None:
        out[...] = res
        return out
    return res[()] if shape == () else res


def vsin(x, out=None):
    """Element-wise :func:`sin` of an array (broadcast like numpy, float64 out; ``out=`` optional)."""
    return _apply(_loop_sin, x, out=out)


def vcos(x, out=None):
    """Element-wise :func:`cos`."""
    return _apply(_loop_cos, x, out=out)


def vtan(x, out=None):
    """Element-wise :func:`tan`."""
    return _apply(_loop_tan, x, out=out)


def vatan(x, out=None):
    """Element-wise :func:`atan`."""
    return _apply(_loop_atan, x, out=out)


def vatan2(y, x, out=None):
    """Element-wise :func:`atan2` (y first, as ``np.arctan2``)."""
    return _apply(_loop_atan2, y, x, out=out)


def vasin(x, out=None):
    """Element-wise :func:`asin`."""
    return _apply(_loop_asin, x, out=out)


def vacos(x, out=None):
    """Element-wise :func:`acos`."""
    return _apply(_loop_acos, x, out=out)


def vexp(x, out=None):
    """Element-wise :func:`exp`."""
    return _apply(_loop_exp, x, out=out)


def vexpm1(x, out=None):
    """Element-wise :func:`expm1`."""
    return _apply(_loop_expm1, x, out=out)


def vlog(x, out=None):
    """Element-wise :func:`log`."""
    return _apply(_loop_log, x, out=out)


def vlog1p(x, out=None):
    """Element-wise :func:`log1p`."""
    return _apply(_loop_log1p, x, out=out)


def vlog2(x, out=None):
    """Element-wise :func:`log2`."""
    return _apply(_loop_log2, x, out=out)


def vlog10(x, out=None):
    """Element-wise :func:`log10`."""
    return _apply(_loop_log10, x, out=out)


def vpow(x, y, out=None):
    """Element-wise :func:`pow`."""
    return _apply(_loop_pow, x, y, out=out)


def vhypot(x, y, out=None):
    """Element-wise :func:`hypot`."""
    return _apply(_loop_hypot, x, y, out=out)


@_njit
def _interp_kernel(x, xp, fp, out):  # pragma: no cover - compiled by numba
    n = xp.shape[0]
    for i in range(x.shape[0]):
        v = x[i]
        if v <= xp[0]:
            out[i] = fp[0]
            continue
        if v >= xp[n - 1]:
            out[i] = fp[n - 1]
            continue
        lo, hi = 0, n - 1  # xp[lo] < v < xp[hi]: bisect to adjacent samples
        while hi - lo > 1:
            mid = (lo + hi) // 2
            if xp[mid] <= v:
                lo = mid
            else:
                hi = mid
        slope = (fp[hi] - fp[lo]) / (xp[hi] - xp[lo])
        out[i] = fp[lo] + slope * (v - xp[lo])


def interp(x, xp, fp) -> np.ndarray:
    """Piecewise-linear interpolation of (xp, fp) at x (xp increasing), clamped at the ends, like ``np.interp``:
    fp_j + (fp_{j+1} - fp_j) / (xp_{j+1} - xp_j) (x - xp_j), each operation rounded on its own (a C library's
    interpolation may be compiled into fused multiply-adds on some platforms)."""
    x = np.asarray(x, dtype=np.float64)
    out = np.empty(x.size)
    _interp_kernel(np.ascontiguousarray(x).reshape(-1), np.ascontiguousarray(xp, dtype=np.float64),
                   np.ascontiguousarray(fp, dtype=np.float64), out)
    return out.reshape(x.shape)


def geomspace(start: float, stop: float, num: int) -> np.ndarray:
    """``num`` points from ``start`` to ``stop`` (both > 0) evenly spaced in log, like ``np.geomspace``:
    start exp(k log(stop / start) / (num - 1)), the ends exactly ``start`` and ``stop`` (numpy's takes libm's
    logarithms and powers)."""
    start, stop, num = float(start), float(stop), int(num)
    if num == 1:
        return np.array([start])
    step = log(stop / start) / (num - 1)
    out = start * vexp(np.arange(num) * step)
    out[0], out[-1] = start, stop
    return out
