"""Fast exact relative gain of a DL beam at many UE positions (the simulator's per-TTI path, Sec. 3.1).

The same quantity as :func:`nfsim.relative_gain`, |sum_n w_n e^{jk(r_n(p) - r_n(p_hat))}|^2 /
(sum w)^2 with the exact distances, organised for speed (docs/performance.md). Two plans, in the
style of scipy.signal's chirp-z plan (built once, applied many times):

- :class:`BeamGain`: one fixed focus p_hat. Its distances, the element constants and the weights
  are computed once; per position one fused float64 loop: squared distance as a*1 + b*x_n + c_n,
  sqrt, the phase reduced to [-1/2, 1/2] cycles, :func:`nfsim.physics.phasor.cis2pi` (no libm call,
  so LLVM vectorises the loop), weighted accumulation, normalisation and the clip to 1. Within
  ~1e-10 of the complex128 reference (tested). A ``"numpy"`` back-end (float64 phases, numpy's
  float32 sin/cos) is the second reference, within ~1e-6.
- :class:`MovingBeamGain`: a focus that moves with the position (one focus per TTI, e.g. a beam
  steered along a predicted track): the same loop with the focus distance computed per element
  and TTI as well (two square roots instead of one).

Positions passed to the ``gains`` methods are trusted: 1-D float64 arrays of equal length with
r > 0 (e.g. the samples of a validated track); ``__call__`` validates and broadcasts.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba
import numpy as np

from .._validate import NfsimValueError, check_choice, check_real, check_scalar
from .dma import DMA, check_dma
from llvmlite import ir
from numba.core import cgutils, types
from numba.extending import intrinsic

from .fmath import cos as _cos, fma
from .phasor import cis2pi, reduce_cycles

__all__ = ["BeamGain", "MovingBeamGain", "BACKENDS", "GainArrays", "gain_arrays", "gains_kernel", "watch_kernel", "bank_kernel",
           "bank_rsrp_kernel", "rsrp_kernel",
           "focus_cycles", "plane_beam"]

BACKENDS = ("numba", "numpy")
_TWO_PI = 2.0 * np.pi


# --------------------------------------------------------------------------------------------------
# The compiled gain loops. Every sum over the N elements runs in one fixed order, whatever the
# CPU's vector width: element i goes to lane i % 8 (sequentially within its lane), and the eight
# lanes are added as ((0 + 1) + (2 + 3)) + ((4 + 5) + (6 + 7)). Two layouts compute exactly that:
# for one or a few positions, the element loop writes the phasors to scratch arrays and a second
# loop sums them into eight named lanes; for many positions, the inner loop runs over a block of
# positions (each with its own eight lanes), so it vectorises without reassociating anything.
# No fastmath: every multiply-add is an explicit fma (docs/architecture.md).
# --------------------------------------------------------------------------------------------------
_LANES = 8
_F64, _I64, _I32 = ir.DoubleType(), ir.IntType(64), ir.IntType(32)
_V8 = ir.VectorType(_F64, _LANES)
_BLOCK = 128  # positions per block of the many-position layout (its accumulators stay in L1)
_FEW = 8  # fewer positions than this take the one-position layout (the same bits either way)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _lane_total(l0, l1, l2, l3, l4, l5, l6, l7):  # pragma: no cover - compiled
    """The eight lanes of a sum, added in the fixed order."""
    return ((l0 + l1) + (l2 + l3)) + ((l4 + l5) + (l6 + l7))


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _clipped(sr, si, norm):  # pragma: no cover - compiled
    """min(|s|^2 / norm, 1): the relative gain of a weighted phasor sum s."""
    g = (sr * sr + si * si) / norm
    return g if g < 1.0 else 1.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _bases(r, cos_phi, inv_lam2, xs, xx, out):  # pragma: no cover - compiled
    """Per strip j, (d / lambda)^2 - h_n^2 / lambda^2 = r^2 / lambda^2 - 2 r cos(phi) x_j / lambda^2 + x_j^2 / lambda^2."""
    ap = r * r * inv_lam2
    bp = -2.0 * r * cos_phi
    for j in range(xs.shape[0]):
        out[j] = fma(bp, xs[j], ap) + xx[j]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cycles(base, hh):  # pragma: no cover - compiled
    """d / lambda from a strip's base and an element's h_n^2 / lambda^2 (rounding at an element: no NaN)."""
    v = base + hh
    return math.sqrt(v if v > 0.0 else 0.0)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def focus_cycles(r, cos_phi, inv_lam2, xs, xx, hh, out):  # pragma: no cover - compiled by numba
    """out[j N_e + n] = d_{j,n} / lambda from the focus (r, phi): the same arithmetic as the gain loops'."""
    ne = hh.shape[0]
    base = np.empty(xs.shape[0])
    _bases(r, cos_phi, inv_lam2, xs, xx, base)
    for j in range(xs.shape[0]):
        bj = base[j]
        for n in range(ne):
            out[j * ne + n] = _cycles(bj, hh[n])


@intrinsic
def _one_sum(typingctx, re_arr, im_arr, w_arr):  # pragma: no cover - compiled by numba
    """(sum_i w_i re_i, sum_i w_i im_i) in the eight-lane order, from the scratch arrays of one position: lane
    i % 8 accumulates fma(w_i, x_i, lane) in i order, the lanes added by :func:`_lane_total`'s tree. Written in
    LLVM's <8 x double> operations, which act lane by lane on every target (two ymm, one zmm or four xmm
    registers): the loop vectorises although the sums are not reassociated."""
    sig = types.UniTuple(types.float64, 2)(re_arr, im_arr, w_arr)

    def codegen(context, builder, signature, args):
        arrs = [context.make_array(t)(context, builder, v) for t, v in zip(signature.args, args)]
        re_p, im_p, w_p = (a.data for a in arrs)
        n = builder.extract_value(arrs[0].shape, 0)
        n8 = builder.mul(builder.sdiv(n, ir.Constant(_I64, 8)), ir.Constant(_I64, 8))
        fma = cgutils.get_or_insert_function(builder.module, ir.FunctionType(_V8, [_V8, _V8, _V8]), "llvm.fma.v8f64")
        zero = ir.Constant(_V8, [0.0] * 8)
        acc_r = cgutils.alloca_once_value(builder, zero)
        acc_i = cgutils.alloca_once_value(builder, zero)

        def vload(ptr, i):
            return builder.load(builder.bitcast(builder.gep(ptr, [i]), _V8.as_pointer()), align=8)

        with cgutils.for_range_slice(builder, ir.Constant(_I64, 0), n8, ir.Constant(_I64, 8), intp=_I64) as (i, _):
            wv = vload(w_p, i)
            builder.store(builder.call(fma, [wv, vload(re_p, i), builder.load(acc_r)]), acc_r)
            builder.store(builder.call(fma, [wv, vload(im_p, i), builder.load(acc_i)]), acc_i)
        sfma = cgutils.get_or_insert_function(builder.module, ir.FunctionType(_F64, [_F64, _F64, _F64]), "llvm.fma.f64")
        with cgutils.for_range_slice(builder, n8, n, ir.Constant(_I64, 1), intp=_I64) as (i, _):
            lane = builder.trunc(builder.sub(i, n8), _I32)
            wi = builder.load(builder.gep(w_p, [i]))
            for acc, ptr in ((acc_r, re_p), (acc_i, im_p)):
                v = builder.load(acc)
                new = builder.call(sfma, [wi, builder.load(builder.gep(ptr, [i])), builder.extract_element(v, lane)])
                builder.store(builder.insert_element(v, new, lane), acc)

        def tree(acc):
            v = builder.load(acc)
            l = [builder.extract_element(v, ir.Constant(_I32, k)) for k in range(8)]
            a = builder.fadd(builder.fadd(l[0], l[1]), builder.fadd(l[2], l[3]))
            b = builder.fadd(builder.fadd(l[4], l[5]), builder.fadd(l[6], l[7]))
            return builder.fadd(a, b)
        return context.make_tuple(builder, signature.return_type, [tree(acc_r), tree(acc_i)])
    return sig, codegen


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _block_sums(acc, q):  # pragma: no cover - compiled
    """(sum re, sum im) of position q of a block: its eight lanes in rows 0-7 and 8-15 of ``acc``."""
    sr = _lane_total(acc[0, q], acc[1, q], acc[2, q], acc[3, q], acc[4, q], acc[5, q], acc[6, q], acc[7, q])
    si = _lane_total(acc[8, q], acc[9, q], acc[10, q], acc[11, q], acc[12, q], acc[13, q], acc[14, q], acc[15, q])
    return sr, si


@numba.njit(cache=True, nogil=True, error_model="numpy")
def gains_kernel(r, phi, r_hat, phi_hat, beam, moving, inv_lam2, xs, xx, hh, w, norm, out):  # pragma: no cover
    """out[p] = min(|sum_i w_i e^{j 2 pi (d_i(p) / lambda - b_i)}|^2 / norm, 1), the eight-lane sums.

    ``moving`` False: b_i = ``beam[i]`` (a fixed focus's cycles, or minus a plane wave's phase
    :func:`nfsim.physics.far_field`); True: b_i = d_i(focus p) / lambda, the focus
    (r_hat[p], phi_hat[p]) of each position (``beam`` unused).
    """
    npts = r.shape[0]
    nm = xs.shape[0]
    ne = hh.shape[0]
    if npts < _FEW:
        re_ = np.empty(nm * ne)
        im_ = np.empty(nm * ne)
        base = np.empty(nm)
        bhat = np.empty(nm)
        for p in range(npts):
            _bases(r[p], _cos(phi[p]), inv_lam2, xs, xx, base)
            if moving:
                _bases(r_hat[p], _cos(phi_hat[p]), inv_lam2, xs, xx, bhat)
            for j in range(nm):
                bj = base[j]
                bh = bhat[j]
                for n in range(ne):
                    i = j * ne + n
                    b = _cycles(bh, hh[n]) if moving else beam[i]
                    re, im = cis2pi(reduce_cycles(_cycles(bj, hh[n]) - b))
                    re_[i] = re
                    im_[i] = im
            sr, si = _one_sum(re_, im_, w)
            out[p] = _clipped(sr, si, norm)
        return
    base = np.empty((nm, _BLOCK))
    bhat = np.empty((nm, _BLOCK))
    acc = np.empty((2 * _LANES, _BLOCK))
    col = np.empty(nm)
    for start in range(0, npts, _BLOCK):
        m = min(_BLOCK, npts - start)
        mp = (m + 3) // 4 * 4  # whole vectors: the padding repeats the last position
        for q in range(mp):
            src = start + min(q, m - 1)
            _bases(r[src], _cos(phi[src]), inv_lam2, xs, xx, col)
            for j in range(nm):
                base[j, q] = col[j]
            if moving:
                _bases(r_hat[src], _cos(phi_hat[src]), inv_lam2, xs, xx, col)
                for j in range(nm):
                    bhat[j, q] = col[j]
        for k in range(2 * _LANES):
            for q in range(mp):
                acc[k, q] = 0.0
        for j in range(nm):
            bj = base[j]
            bh = bhat[j]
            for n in range(ne):
                i = j * ne + n
                hn = hh[n]
                wi = w[i]
                bi = beam[i]
                ar = acc[i % _LANES]
                ai = acc[_LANES + i % _LANES]
                if moving:
                    for q in range(mp):
                        re, im = cis2pi(reduce_cycles(_cycles(bj[q], hn) - _cycles(bh[q], hn)))
                        ar[q] = fma(wi, re, ar[q])
                        ai[q] = fma(wi, im, ai[q])
                else:
                    for q in range(mp):
                        re, im = cis2pi(reduce_cycles(_cycles(bj[q], hn) - bi))
                        ar[q] = fma(wi, re, ar[q])
                        ai[q] = fma(wi, im, ai[q])
        for q in range(m):
            sr, si = _block_sums(acc, q)
            out[start + q] = _clipped(sr, si, norm)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def bank_kernel(r, phi, ux, uz, inv_lam2, xs, xx, hh, xl, zl, w, active, norm, out):  # pragma: no cover - compiled
    """out[b] = min(|sum_i w_i e^{j 2 pi (d_i / lambda + u_x,b x_i + u_z,b z_i)}|^2 / norm, 1): many plane waves, one UE.

    The same arithmetic and the same eight-lane sums as :func:`gains_kernel` with the beam
    -(u_x,b x_i + u_z,b z_i) (``x_i``, ``z_i`` in wavelengths): a beam of the bank and the same
    beam's :class:`nfsim.FarFieldGain` give the same bits. Only the ``active`` elements (ascending, every
    element with w_i > 0) are computed: an element that weighs 0 leaves its lane as it is (fma(0, x, l) = l,
    a lane never holding -0), so skipping it changes no bit; an SSB beam uses ~1/8 of the array.
    """
    nb = ux.shape[0]
    nm = xs.shape[0]
    ne = hh.shape[0]
    n = nm * ne
    na = active.shape[0]
    base = np.empty(nm)
    _bases(r, _cos(phi), inv_lam2, xs, xx, base)
    d = np.empty(n)
    for q in range(na):
        i = active[q]
        d[i] = _cycles(base[i // ne], hh[i % ne])
    if nb < _FEW:
        re_ = np.zeros(n)
        im_ = np.zeros(n)
        for b in range(nb):
            ub, vb = ux[b], uz[b]
            for q in range(na):
                i = active[q]
                re, im = cis2pi(reduce_cycles(d[i] - -fma(ub, xl[i], vb * zl[i])))
                re_[i] = re
                im_[i] = im
            sr, si = _one_sum(re_, im_, w)
            out[b] = _clipped(sr, si, norm)
        return
    acc = np.empty((2 * _LANES, _BLOCK))
    u = np.empty(_BLOCK)
    v = np.empty(_BLOCK)
    for start in range(0, nb, _BLOCK):
        m = min(_BLOCK, nb - start)
        mp = (m + _LANES - 1) // _LANES * _LANES  # whole vectors: the padding repeats the last beam
        for q in range(mp):
            u[q] = ux[start + min(q, m - 1)]
            v[q] = uz[start + min(q, m - 1)]
        for k in range(2 * _LANES):
            for q in range(mp):
                acc[k, q] = 0.0
        for a in range(na):
            i = active[a]
            di, xi, zi, wi = d[i], xl[i], zl[i], w[i]
            ar = acc[i % _LANES]
            ai = acc[_LANES + i % _LANES]
            for q in range(mp):
                re, im = cis2pi(reduce_cycles(di - -fma(u[q], xi, v[q] * zi)))
                ar[q] = fma(wi, re, ar[q])
                ai[q] = fma(wi, im, ai[q])
        for q in range(m):
            sr, si = _block_sums(acc, q)
            out[start + q] = _clipped(sr, si, norm)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def rsrp_kernel(gains, snr, loss, blocked, normals, scale, rsrp):  # pragma: no cover - compiled
    """Each beam's RSRP |sqrt(SNR g_b) + n_0b|^2 + n_1b^2 into ``rsrp`` (g_b times ``loss`` where ``blocked``, SNR the
    link budget ``snr``, n = ``normals`` (2, B) times ``scale``), each value rounded as numpy's element-wise
    expression rounds it; returns the first beam of the largest RSRP (numpy's argmax: the first NaN, if any)."""
    best = 0
    top = -math.inf
    for b in range(gains.shape[0]):
        g = gains[b] * loss if blocked else gains[b]
        a = math.sqrt(snr * g) + normals[0, b] * scale
        n1 = normals[1, b] * scale
        v = a * a + n1 * n1
        rsrp[b] = v
        if v != v:
            if top == top:  # the first NaN is numpy's argmax
                best, top = b, v
        elif top == top and v > top:
            best, top = b, v
    return best


@numba.njit(cache=True, nogil=True, error_model="numpy")
def bank_rsrp_kernel(r, phi, ux, uz, inv_lam2, xs, xx, hh, xl, zl, w, active, norm, snr, loss, blocked, normals, scale,
                     gains, rsrp):  # pragma: no cover - compiled
    """:func:`bank_kernel`'s gains into ``gains``, then :func:`rsrp_kernel`: an SSB or CSI-RS measurement in one call."""
    bank_kernel(r, phi, ux, uz, inv_lam2, xs, xx, hh, xl, zl, w, active, norm, gains)
    return rsrp_kernel(gains, snr, loss, blocked, normals, scale, rsrp)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def best_plane_kernel(r, phi, ux, uz, inv_lam2, xs, xx, hh, xl, zl, w, active, norm, out):  # pragma: no cover
    """out[k] = max over the beams b of :func:`bank_kernel`'s gain at the UE position (r[k], phi[k]), over the
    ``active`` elements only (those with w > 0): the UE's phasor w_i e^{j 2 pi d_i / lambda} of each element
    and position times each beam's e^{j 2 pi (u_x,b x_i + u_z,b z_i)} (once per call), summed in the eight
    lanes in order (explicit FMAs, no reassociation: the same bits on every target). Within rounding of the
    bank's gains (a product of two phasors for the phasor of a sum). The innermost loop runs over the beams
    (whole vectors: the padding repeats the last beam), each beam's lanes accumulating in element order."""
    nb = ux.shape[0]
    na = active.shape[0]
    nm = xs.shape[0]
    ne = hh.shape[0]
    nbp = (nb + _LANES - 1) // _LANES * _LANES
    br = np.empty((na, nbp))
    bi = np.empty((na, nbp))
    for q in range(na):
        i = active[q]
        for b in range(nbp):
            src = min(b, nb - 1)
            c, s = cis2pi(reduce_cycles(fma(ux[src], xl[i], uz[src] * zl[i])))
            br[q, b] = c
            bi[q, b] = s
    base = np.empty(nm)
    acc = np.empty((2 * _LANES, nbp))
    for k in range(r.shape[0]):
        _bases(r[k], _cos(phi[k]), inv_lam2, xs, xx, base)
        for t in range(2 * _LANES):
            for b in range(nbp):
                acc[t, b] = 0.0
        for q in range(na):
            i = active[q]
            c, s = cis2pi(reduce_cycles(_cycles(base[i // ne], hh[i % ne])))
            ar = w[i] * c
            ai = w[i] * s
            nai = -ai
            lr = acc[q % _LANES]
            li = acc[_LANES + q % _LANES]
            brq = br[q]
            biq = bi[q]
            # (ar + j ai)(br + j bi): real ar br - ai bi, imaginary ar bi + ai br
            for b in range(nbp):
                lr[b] = fma(ar, brq[b], fma(nai, biq[b], lr[b]))
                li[b] = fma(ar, biq[b], fma(ai, brq[b], li[b]))
        best = 0.0
        for b in range(nb):
            sr, si = _block_sums(acc, b)
            g = _clipped(sr, si, norm)
            if g > best:
                best = g
        out[k] = best


class GainArrays(NamedTuple):
    """The focus-independent arrays of one array's gain loops (read-only), from :func:`gain_arrays`."""

    inv_lam2: float  # 1 / lambda^2
    xs: np.ndarray  # x_j / lambda^2 per strip j
    xx: np.ndarray  # x_j^2 / lambda^2 per strip
    hh: np.ndarray  # h_n^2 / lambda^2 per element n of a strip
    w: np.ndarray  # the float64 weights (the microstrip taper; ones for a lossless array)
    norm: float  # (sum w)^2
    basis: np.ndarray  # the numpy back-end's (3, N) distance basis: [1, x, x^2 + h^2] / lambda^2
    w32: np.ndarray | None  # the numpy back-end's float32 weights (None: lossless)


_CONSTANTS: dict = {}
_LAST: tuple = (None, None)  # (the array of the latest call, its arrays), rebound as one object
_NO_BEAM = np.empty(0)


def gain_arrays(dma: DMA) -> GainArrays:
    """The :class:`GainArrays` of an array, built once per array (every beam of a run shares them)."""
    global _LAST
    last = _LAST  # one read: another thread may rebind it meanwhile
    if last[0] is dma:  # the usual call (every beam of a run): no hash, and no field-by-field equality with
        return last[1]  # an equal array of an earlier run (a study builds one per task)
    c = _CONSTANTS.get(dma)
    if c is None:
        inv_lam2 = 1.0 / (dma.wavelength * dma.wavelength)
        xj = np.ascontiguousarray(dma.strip_offsets, dtype=np.float64)
        hn = np.ascontiguousarray(dma.element_heights, dtype=np.float64)
        xs, xx, hh = xj * inv_lam2, xj * xj * inv_lam2, hn * hn * inv_lam2
        x = np.repeat(xj, dma.n_elements)
        h = np.tile(hn, dma.n_microstrips)
        # the numpy back-end: (d / lambda)^2 = [r^2, -2 r cos(phi), 1] . [1, x, x^2 + h^2] / lambda^2, one matmul
        basis = np.stack([np.full_like(x, inv_lam2), x * inv_lam2, (x * x + h * h) * inv_lam2])
        if dma.attenuation > 0:
            w64 = np.ascontiguousarray(dma.amplitude_taper, dtype=np.float64)
            total = float(np.sum(w64))
            norm, w32 = total * total, w64.astype(np.float32)
        else:
            w64, norm, w32 = np.ones(dma.n_total), float(dma.n_total * dma.n_total), None
        for a in (xs, xx, hh, w64, basis):
            a.setflags(write=False)
        c = GainArrays(inv_lam2, xs, xx, hh, w64, norm, basis, w32)
        if len(_CONSTANTS) > 64:
            _CONSTANTS.clear()
        _CONSTANTS[dma] = c
    _LAST = (dma, c)
    return c


@numba.njit(cache=True, nogil=True, error_model="numpy")
def watch_kernel(r, phi, a, e, r_hat, phi_hat, beam, moving, inv_lam2, xs, xx, hh, w, norm, gain, stamp, v,
                 threshold):  # pragma: no cover - compiled
    """A watcher's look at TTIs [a, e) of one beam (segment ``v``): the gains not yet stamped ``v`` (those
    of :func:`gains_kernel`, each position's value independent of the others), stamped; then the first
    TTI in [a, e) whose gain is below ``threshold`` (NaN is not), or -1.

    ``r``, ``phi``, ``gain`` and ``stamp`` are the whole track's arrays; ``r_hat``, ``phi_hat`` the foci
    of TTIs a..e-1 (``moving``; otherwise unused).
    """
    fresh = 0
    for k in range(a, e):
        if stamp[k] != v:
            fresh += 1
    if fresh == e - a:
        rs, ps = r[a:e], phi[a:e]
        if moving:
            gains_kernel(rs, ps, r_hat, phi_hat, beam, True, inv_lam2, xs, xx, hh, w, norm, gain[a:e])
        else:
            gains_kernel(rs, ps, rs, ps, beam, False, inv_lam2, xs, xx, hh, w, norm, gain[a:e])
        for k in range(a, e):
            stamp[k] = v
    elif fresh > 0:  # part of the span was evaluated with this beam (an earlier, shorter look)
        idx = np.empty(fresh, dtype=np.int64)
        rs, ps, rh, ph = np.empty(fresh), np.empty(fresh), np.empty(fresh), np.empty(fresh)
        j = 0
        for k in range(a, e):
            if stamp[k] != v:
                idx[j], rs[j], ps[j] = k, r[k], phi[k]
                if moving:
                    rh[j], ph[j] = r_hat[k - a], phi_hat[k - a]
                j += 1
        out = np.empty(fresh)
        if moving:
            gains_kernel(rs, ps, rh, ph, beam, True, inv_lam2, xs, xx, hh, w, norm, out)
        else:
            gains_kernel(rs, ps, rs, ps, beam, False, inv_lam2, xs, xx, hh, w, norm, out)
        for j in range(fresh):
            gain[idx[j]] = out[j]
            stamp[idx[j]] = v
    if threshold > -math.inf:
        for k in range(a, e):
            if gain[k] < threshold:
                return k
    return -1


@numba.njit(cache=True, nogil=True, error_model="numpy")
def plane_beam(ux, uz, xl, zl, out):  # pragma: no cover - compiled by numba
    """out[i] = -(u_x x_i + u_z z_i) (``x_i``, ``z_i`` in wavelengths): a plane wave's beam for :func:`gains_kernel`,
    by :func:`bank_kernel`'s arithmetic."""
    for i in range(xl.shape[0]):
        out[i] = -fma(ux, xl[i], uz * zl[i])


def _positions(r, phi) -> tuple[np.ndarray, np.ndarray]:
    """The trusted fast path's only check: two 1-D float64 arrays of one length (contiguous for the kernel)."""
    if not (isinstance(r, np.ndarray) and isinstance(phi, np.ndarray) and r.dtype == np.float64
            and phi.dtype == np.float64 and r.ndim == 1 and r.shape == phi.shape):
        raise NfsimValueError("'r' and 'phi' must be 1-D float64 arrays of one length for gains() "
                              f"(got {type(r).__name__} and {type(phi).__name__}); __call__ takes any real input")
    return np.ascontiguousarray(r), np.ascontiguousarray(phi)


class BeamGain:
    """Exact relative gain of the beam focused at (r_hat, phi_hat), evaluated at many positions.

    Parameters
    ----------
    dma : DMA
    r_hat, phi_hat : float
        The beam focus (polar, UE plane).
    block_elements : int
        Points x elements handled per block by the numpy back-end (~256 kB of float64 per temporary).
    backend : {"numba", "numpy"}
        The fused compiled loop (default) or the numpy reference.

    Examples
    --------
    >>> import numpy as np, nfsim
    >>> dma = nfsim.DMA()
    >>> beam = nfsim.BeamGain(dma, 25.0, 1.2)
    >>> r_track, phi_track = np.linspace(24.9, 25.1, 5), np.full(5, 1.2)
    >>> g = beam(r_track, phi_track)   # relative_gain(dma, r_track, phi_track, 25.0, 1.2), within 1e-10
    >>> bool(np.allclose(g, nfsim.relative_gain(dma, r_track, phi_track, 25.0, 1.2), atol=1e-10))
    True
    """

    def __init__(self, dma: DMA, r_hat: float, phi_hat: float, *, block_elements: int = 65536,
                 backend: str = "numba") -> None:
        check_dma(dma)
        backend = check_choice("backend", backend, BACKENDS)
        self._setup(dma, check_scalar("r_hat", r_hat, gt=0.0), check_scalar("phi_hat", phi_hat), backend,
                    block_elements)

    @classmethod
    def trusted(cls, dma: DMA, r_hat: float, phi_hat: float) -> "BeamGain":
        """The numba plan of a focus already checked (floats, r_hat > 0: a policy's beam), without the checks."""
        self = object.__new__(cls)
        self._setup(dma, r_hat, phi_hat, "numba", 65536)
        return self

    def _setup(self, dma: DMA, r_hat: float, phi_hat: float, backend: str, block_elements: int) -> None:
        self.backend, self.dma, self.focus = backend, dma, (r_hat, phi_hat)
        (self._inv_lam2, self._xs, self._xx, self._hh, self._w64, self._norm, self._basis,
         self._w) = gain_arrays(dma)
        # d_hat / lambda per element, by the gain loops' own arithmetic: at the focus the phase is exactly 0
        self._beam_cycles = np.empty(dma.n_total)
        focus_cycles(r_hat, _cos(phi_hat), self._inv_lam2, self._xs, self._xx, self._hh, self._beam_cycles)
        self._block = max(1, block_elements // dma.n_total)

    def gains(self, r: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """The fast path (numba): relative gains at trusted positions, 1-D float64 arrays r > 0 and phi."""
        r, phi = _positions(r, phi)
        out = np.empty(r.size)
        self.gains_into(r, phi, out)
        return out

    def gains_into(self, r: np.ndarray, phi: np.ndarray, out: np.ndarray) -> None:
        """:meth:`gains` written into ``out``: trusted 1-D C-contiguous float64 arrays of one length
        (e.g. slices of a track and of the simulator's gain cache; no copies, no checks)."""
        gains_kernel(r, phi, r, phi, self._beam_cycles, False, self._inv_lam2, self._xs, self._xx, self._hh,
                     self._w64, self._norm, out)

    def watch_into(self, r: np.ndarray, phi: np.ndarray, a: int, e: int, gain: np.ndarray, stamp: np.ndarray,
                   version: int, threshold: float) -> int:
        """A watcher's span [a, e) of a track (:func:`watch_kernel`): the gains not yet stamped ``version``
        written into ``gain`` and stamped, then the first TTI below ``threshold`` (-1 for none). Trusted
        inputs: the track's float64 arrays r, phi, gain and its int64 ``stamp``, 0 <= a < e <= their length."""
        return watch_kernel(r, phi, a, e, _NO_BEAM, _NO_BEAM, self._beam_cycles, False, self._inv_lam2, self._xs,
                            self._xx, self._hh, self._w64, self._norm, gain, stamp, version, threshold)

    def __call__(self, r, phi) -> np.ndarray:
        """Relative gains at the positions (r, phi) (validated, broadcast together), in [0, 1]."""
        r, phi = np.broadcast_arrays(check_real("r", r, gt=0.0), check_real("phi", phi))
        shape = r.shape
        r, phi = np.ascontiguousarray(r.ravel()), np.ascontiguousarray(phi.ravel())
        if self.backend == "numba":
            return self.gains(r, phi).reshape(shape)
        return self._numpy(r, phi).reshape(shape)

    def _numpy(self, r: np.ndarray, phi: np.ndarray) -> np.ndarray:
        """The numpy back-end: blocks of points in the L2 cache, float64 phases, float32 sin/cos."""
        out = np.empty(r.size)
        n, blk = self.dma.n_total, self._block
        cyc = np.empty((blk, n))
        tmp = np.empty((blk, n))
        ang = np.empty((blk, n), dtype=np.float32)
        trig = np.empty((blk, n), dtype=np.float32)
        coef = np.empty((blk, 3))
        for start in range(0, r.size, blk):
            m = min(blk, r.size - start)
            rb, pb = r[start:start + m], phi[start:start + m]
            coef[:m, 0] = rb * rb
            coef[:m, 1] = -2.0 * rb * np.cos(pb)
            coef[:m, 2] = 1.0
            c, t, a, g = cyc[:m], tmp[:m], ang[:m], trig[:m]
            np.matmul(coef[:m], self._basis, out=c)
            np.maximum(c, 0.0, out=c)
            np.sqrt(c, out=c)
            c -= self._beam_cycles          # (d - d_hat) / lambda, float64
            np.rint(c, out=t)
            c -= t                          # reduced to [-1/2, 1/2] cycles before leaving float64
            np.multiply(c, _TWO_PI, out=a, casting="same_kind")
            # numpy's pairwise float32 sum along the contiguous axis errs by ~log2(N) eps32, unlike a
            # sequential (BLAS) float32 dot product, whose error grows with N.
            np.cos(a, out=g)
            if self._w is not None:
                g *= self._w
            re = g.sum(axis=1).astype(np.float64)
            np.sin(a, out=g)
            if self._w is not None:
                g *= self._w
            im = g.sum(axis=1).astype(np.float64)
            out[start:start + m] = (re * re + im * im) / self._norm
        return np.minimum(out, 1.0)


class MovingBeamGain:
    """Exact relative gain of a beam whose focus moves: the focus (r_hat_k, phi_hat_k) serves position k.

    For a beam steered along a predicted track (refocused every TTI or every few): the same
    quantity as ``relative_gain(dma, r, phi, r_hat, phi_hat)`` element-wise, within ~1e-10
    (tests/test_kernel.py), at about twice the cost per element and TTI of a fixed-focus
    :class:`BeamGain` when the focus changes every TTI (a second square root per element;
    docs/performance.md), and close to its cost when it is held for a few TTIs at a time.

    Examples
    --------
    >>> import numpy as np, nfsim
    >>> dma = nfsim.DMA()
    >>> plan = nfsim.MovingBeamGain(dma)
    >>> r = np.linspace(10.0, 10.5, 4); phi = np.full(4, 1.0)
    >>> g = plan(r, phi, r + 0.01, phi)   # each position against its own focus, 1 cm behind
    >>> bool(np.allclose(g, nfsim.relative_gain(dma, r, phi, r + 0.01, phi), atol=1e-10))
    True
    """

    def __init__(self, dma: DMA) -> None:
        self.dma = check_dma(dma)
        self._inv_lam2, self._xs, self._xx, self._hh, self._w64, self._norm, _, _ = gain_arrays(dma)

    def gains(self, r: np.ndarray, phi: np.ndarray, r_hat: np.ndarray, phi_hat: np.ndarray) -> np.ndarray:
        """The fast path: 1-D float64 arrays of one length, trusted positions (r > 0); the foci are checked.

        The foci come from a policy's beam schedule: a NaN or a focus at r_hat <= 0 is refused here
        (the kernel's clip to 1 would otherwise hide it as a perfect gain).
        """
        r, phi = _positions(r, phi)
        r_hat, phi_hat = _positions(r_hat, phi_hat)
        if r_hat.shape != r.shape:
            raise NfsimValueError(f"'r_hat' must have one focus per position (got {r_hat.size} for {r.size})")
        if not (np.all(r_hat > 0.0) and np.isfinite(r_hat).all() and np.isfinite(phi_hat).all()):
            bad = np.flatnonzero(~((r_hat > 0.0) & np.isfinite(r_hat) & np.isfinite(phi_hat)))[0]
            raise NfsimValueError(f"'r_hat' and 'phi_hat' must be finite with r_hat > 0 (got ({float(r_hat[bad])!r}, "
                                  f"{float(phi_hat[bad])!r}) at position {bad})")
        out = np.empty(r.size)
        gains_kernel(r, phi, r_hat, phi_hat, _NO_BEAM, True, self._inv_lam2, self._xs, self._xx, self._hh,
                     self._w64, self._norm, out)
        return out

    def gains_into(self, r: np.ndarray, phi: np.ndarray, r_hat: np.ndarray, phi_hat: np.ndarray,
                   out: np.ndarray) -> None:
        """:meth:`gains` written into ``out``, without checks: trusted 1-D C-contiguous float64 arrays of
        one length and foci known to be finite with r_hat > 0 (e.g. those of a validated
        :class:`~nfsim.algorithms.tracking.protocol.LinearFocus`, whose foci are so by construction)."""
        gains_kernel(r, phi, r_hat, phi_hat, _NO_BEAM, True, self._inv_lam2, self._xs, self._xx, self._hh,
                     self._w64, self._norm, out)

    def watch_into(self, r: np.ndarray, phi: np.ndarray, a: int, e: int, r_hat: np.ndarray, phi_hat: np.ndarray,
                   gain: np.ndarray, stamp: np.ndarray, version: int, threshold: float) -> int:
        """:meth:`BeamGain.watch_into` of this moving beam, its foci ``r_hat``, ``phi_hat`` those of TTIs
        a..e-1 (C-contiguous float64, finite with r_hat > 0, as :meth:`gains_into` trusts them)."""
        return watch_kernel(r, phi, a, e, r_hat, phi_hat, _NO_BEAM, True, self._inv_lam2, self._xs, self._xx,
                            self._hh, self._w64, self._norm, gain, stamp, version, threshold)

    def __call__(self, r, phi, r_hat, phi_hat) -> np.ndarray:
        """Relative gains of each position against its own focus (validated, broadcast together), in [0, 1]."""
        arrays = (check_real("r", r, gt=0.0), check_real("phi", phi), check_real("r_hat", r_hat, gt=0.0),
                  check_real("phi_hat", phi_hat))
        try:
            r, phi, r_hat, phi_hat = np.broadcast_arrays(*arrays)
        except ValueError:
            raise NfsimValueError("'r', 'phi', 'r_hat' and 'phi_hat' must broadcast together (got shapes "
                                  f"{', '.join(str(np.shape(a)) for a in arrays)})") from None
        shape = r.shape
        flat = [np.ascontiguousarray(a.ravel()) for a in (r, phi, r_hat, phi_hat)]
        return self.gains(*flat).reshape(shape)
