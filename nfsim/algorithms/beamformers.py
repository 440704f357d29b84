"""Beamformers for location-division multiple access (LDMA): one set of DMA weights and a digital precoder.

K <= N_m users are served on one time-frequency resource by one set of Lorentzian element weights
and a precoder V across the N_m RF chains (the model: :mod:`nfsim.physics.multiuser`). The base
station knows only ESTIMATED positions p_hat_k: every design computes weights and precoder from
the effective channel at the estimates; the SINRs are then evaluated wherever the users truly
are (:func:`nfsim.multiuser_sinr`).

A registry in the style of the tracking schemes' (:mod:`nfsim.algorithms.tracking.registry`):
:func:`register_beamformer` maps a name to a design ``design(dma, r_hat, phi_hat, power, noise,
options) -> MultiuserBeamformer`` and its options (a frozen dataclass), :func:`get_beamformer`
returns the :class:`BeamformerSpec` (call it to design: it validates the inputs and the options
once), :func:`beamformer_names` lists them. Registered here:

- ``focused_zf``: strip i focused on user i mod K (the chapter's weights, Sec. 3.1, per strip),
  zero-forcing across the RF chains on the estimated effective channel, scaled to the power;
- ``focused_mf``: the same weights, matched filtering (MRT);
- ``sum_rate``: alternating optimisation after Zhang et al. (IEEE TWC 2022): WMMSE for
  the precoder, an exact Lorentzian update of each element's phase, from ``focused_zf``.

Beside them, not a DMA design: :func:`fully_digital_bound` (each of the N elements its own RF
chain, same power: an upper bound of every DMA design) and :func:`choose_access`, the "fewer
users" safeguard (serve the users in time-shared groups, down to FDMA, when that gives more sum
SE). With K = 1 every registered beamformer gives the chapter's single link: the estimated
effective channel is the same on every strip, the precoder is v = sqrt(P / N_m) 1, and the SINR is
the single link's SNR (tests/test_ldma.py, to ~1e-15).

Numbers are the same on every machine (docs/architecture.md): complex arithmetic is real and
imaginary float64 parts in compiled kernels without fastmath, sums in index order, K x K systems
solved by Gaussian elimination with partial pivoting in a kernel, no BLAS/LAPACK.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, fields
from typing import Callable

import numba
import numpy as np

from .._validate import (NfsimTypeError, NfsimValueError, check_choice, check_int, check_keys, check_real,
                         check_scalar, short_repr)
from ..physics.dma import DMA, check_dma
from ..physics.fmath import log2 as _log2
from ..physics.multiuser import (LORENTZIAN_MODELS, MultiuserBeamformer, UserChannels, complex_matmul_into,
                                 time_shared_sum_se)

__all__ = [
    "FocusedOptions",
    "SumRateOptions",
    "DigitalOptions",
    "BeamformerSpec",
    "register_beamformer",
    "unregister_beamformer",
    "get_beamformer",
    "beamformer_names",
    "design_beamformer",
    "DigitalDesign",
    "fully_digital_bound",
    "AccessChoice",
    "choose_access",
    "alone_on_its_strips",
]


# --------------------------------------------------------------------------------------------------
# Small complex linear algebra in parts: A = (re, im), sums in index order, no fastmath
# --------------------------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _gram_into(g_re, g_im, m_re, m_im):  # pragma: no cover - compiled by numba
    """M = G G^H (K x K) for G (K x L): M_kj = sum_l g_kl conj(g_jl)."""
    k = g_re.shape[0]
    for a in range(k):
        for b in range(k):
            sr = 0.0
            si = 0.0
            for t in range(g_re.shape[1]):
                xr = g_re[a, t]
                xi = g_im[a, t]
                yr = g_re[b, t]
                yi = g_im[b, t]
                sr += xr * yr + xi * yi
                si += xi * yr - xr * yi
            m_re[a, b] = sr
            m_im[a, b] = si


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _hermitian_times_into(g_re, g_im, y_re, y_im, o_re, o_im):  # pragma: no cover - compiled by numba
    """O = G^H Y (L x K') for G (K x L), Y (K x K'): O_lj = sum_k conj(g_kl) y_kj."""
    for el in range(g_re.shape[1]):
        for j in range(y_re.shape[1]):
            sr = 0.0
            si = 0.0
            for k in range(g_re.shape[0]):
                gr = g_re[k, el]
                gi = g_im[k, el]
                yr = y_re[k, j]
                yi = y_im[k, j]
                sr += gr * yr + gi * yi
                si += gr * yi - gi * yr
            o_re[el, j] = sr
            o_im[el, j] = si


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _solve_inplace(a_re, a_im, b_re, b_im):  # pragma: no cover - compiled by numba
    """Solve A X = B in place (X in B) by Gaussian elimination with partial pivoting; False if A is singular.

    The pivot is the first entry of largest |a|^2 in its column (rows in index order), so the
    elimination order, and every rounding, is fixed.
    """
    n = a_re.shape[0]
    m = b_re.shape[1]
    for col in range(n):
        p = col
        best = a_re[col, col] * a_re[col, col] + a_im[col, col] * a_im[col, col]
        for row in range(col + 1, n):
            mag = a_re[row, col] * a_re[row, col] + a_im[row, col] * a_im[row, col]
            if mag > best:
                best = mag
                p = row
        if not best > 0.0:
            return False
        if p != col:
            for c in range(n):
                t = a_re[col, c]
                a_re[col, c] = a_re[p, c]
                a_re[p, c] = t
                t = a_im[col, c]
                a_im[col, c] = a_im[p, c]
                a_im[p, c] = t
            for c in range(m):
                t = b_re[col, c]
                b_re[col, c] = b_re[p, c]
                b_re[p, c] = t
                t = b_im[col, c]
                b_im[col, c] = b_im[p, c]
                b_im[p, c] = t
        pr = a_re[col, col]
        pi = a_im[col, col]
        inv_r = pr / best  # 1 / pivot = conj(pivot) / |pivot|^2
        inv_i = -pi / best
        for row in range(col + 1, n):
            fr = a_re[row, col] * inv_r - a_im[row, col] * inv_i
            fi = a_re[row, col] * inv_i + a_im[row, col] * inv_r
            a_re[row, col] = 0.0
            a_im[row, col] = 0.0
            for c in range(col + 1, n):
                a_re[row, c] -= fr * a_re[col, c] - fi * a_im[col, c]
                a_im[row, c] -= fr * a_im[col, c] + fi * a_re[col, c]
            for c in range(m):
                b_re[row, c] -= fr * b_re[col, c] - fi * b_im[col, c]
                b_im[row, c] -= fr * b_im[col, c] + fi * b_re[col, c]
    for row in range(n - 1, -1, -1):
        pr = a_re[row, row]
        pi = a_im[row, row]
        den = pr * pr + pi * pi
        for c in range(m):
            sr = b_re[row, c]
            si = b_im[row, c]
            for t in range(row + 1, n):
                sr -= a_re[row, t] * b_re[t, c] - a_im[row, t] * b_im[t, c]
                si -= a_re[row, t] * b_im[t, c] + a_im[row, t] * b_re[t, c]
            b_re[row, c] = (sr * pr + si * pi) / den
            b_im[row, c] = (si * pr - sr * pi) / den
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sum_sq(re, im):  # pragma: no cover - compiled by numba
    total = 0.0
    for r in range(re.shape[0]):
        for c in range(re.shape[1]):
            total += re[r, c] * re[r, c] + im[r, c] * im[r, c]
    return total


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _r_factor_into(g_re, g_im, r_re, r_im):  # pragma: no cover - compiled by numba
    """R (K x K, upper triangular) of G^H = Q R for G (K x L): modified Gram-Schmidt, each column orthogonalised twice.

    ||G^H Y||_F = ||R Y||_F for any Y: the precoder's power from K x K numbers, accurate even where
    tr(Y^H G G^H Y) would cancel (ill-conditioned channels, Y large). ("Twice is enough": Giraud,
    Langou, Rozloznik 2005.)
    """
    k = g_re.shape[0]
    el = g_re.shape[1]
    q_re = np.empty((k, el))  # q_j as rows
    q_im = np.empty((k, el))
    for a in range(k):
        for b in range(k):
            r_re[a, b] = 0.0
            r_im[a, b] = 0.0
    for j in range(k):
        for t in range(el):  # column j of G^H is conj(g_j)
            q_re[j, t] = g_re[j, t]
            q_im[j, t] = -g_im[j, t]
        for _ in range(2):
            for i in range(j):
                cr = 0.0
                ci = 0.0
                for t in range(el):  # c = q_i^H q_j
                    cr += q_re[i, t] * q_re[j, t] + q_im[i, t] * q_im[j, t]
                    ci += q_re[i, t] * q_im[j, t] - q_im[i, t] * q_re[j, t]
                r_re[i, j] += cr
                r_im[i, j] += ci
                for t in range(el):
                    q_re[j, t] -= cr * q_re[i, t] - ci * q_im[i, t]
                    q_im[j, t] -= cr * q_im[i, t] + ci * q_re[i, t]
        nrm = 0.0
        for t in range(el):
            nrm += q_re[j, t] * q_re[j, t] + q_im[j, t] * q_im[j, t]
        nrm = math.sqrt(nrm)
        r_re[j, j] = nrm
        for t in range(el):
            if nrm > 0.0:
                q_re[j, t] /= nrm
                q_im[j, t] /= nrm
            else:
                q_re[j, t] = 0.0
                q_im[j, t] = 0.0


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _r_power(r_re, r_im, y_re, y_im):  # pragma: no cover - compiled by numba
    """||R Y||_F^2 = ||G^H Y||_F^2, the power of the precoder V = G^H Y (R upper triangular)."""
    k = r_re.shape[0]
    total = 0.0
    for j in range(y_re.shape[1]):
        for a in range(k):
            tr = 0.0
            ti = 0.0
            for b in range(a, k):
                tr += r_re[a, b] * y_re[b, j] - r_im[a, b] * y_im[b, j]
                ti += r_re[a, b] * y_im[b, j] + r_im[a, b] * y_re[b, j]
            total += tr * tr + ti * ti
    return total


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sum_rate(s_re, s_im, noise):  # pragma: no cover - compiled by numba
    """sum_k log2(1 + SINR_k) from the link matrix S, in index order."""
    total = 0.0
    for k in range(s_re.shape[0]):
        interference = 0.0
        for j in range(s_re.shape[1]):
            if j != k:
                interference += s_re[k, j] * s_re[k, j] + s_im[k, j] * s_im[k, j]
        signal = s_re[k, k] * s_re[k, k] + s_im[k, k] * s_im[k, k]
        total += _log2(1.0 + signal / (interference + noise))
    return total


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _receivers(s_re, s_im, noise, u_re, u_im, w):  # pragma: no cover - compiled by numba
    """WMMSE's receive step: MMSE receivers u_k = s_kk / T_k and weights w_k = 1 / e_k = T_k / I_k = 1 + SINR_k.

    T_k = sum_j |s_kj|^2 + sigma^2, I_k = T_k - |s_kk|^2 (Shi, Razaviyayn, Luo, Hong, "An iteratively weighted
    MMSE approach to distributed sum-utility maximization for a MIMO interfering broadcast channel", IEEE TSP 2011).
    """
    for k in range(s_re.shape[0]):
        interference = 0.0
        for j in range(s_re.shape[1]):
            if j != k:
                interference += s_re[k, j] * s_re[k, j] + s_im[k, j] * s_im[k, j]
        interference += noise
        signal = s_re[k, k] * s_re[k, k] + s_im[k, k] * s_im[k, k]
        total = signal + interference
        u_re[k] = s_re[k, k] / total
        u_im[k] = s_im[k, k] / total
        w[k] = total / interference


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _y_at(mu, m_re, m_im, f_re, f_im, dk, e_re, e_im, a_re, a_im, y_re, y_im):  # pragma: no cover - compiled by numba
    """Y(mu) = D (D M D + mu I)^{-1} diag(e) into y; returns (solved, ||R Y||^2), R the factor of G^H (f).

    This is (A M + mu I)^{-1} diag(u w) with A = diag(w |u|^2) = D^2 and e = D^{-1} u w, written in
    the Hermitian form (a user with u = 0 has D = e = 0 and gets a zero column).
    """
    k = m_re.shape[0]
    for a in range(k):
        for b in range(k):
            a_re[a, b] = dk[a] * m_re[a, b] * dk[b]
            a_im[a, b] = dk[a] * m_im[a, b] * dk[b]
            y_re[a, b] = 0.0
            y_im[a, b] = 0.0
        a_re[a, a] += mu
        y_re[a, a] = e_re[a]
        y_im[a, a] = e_im[a]
    if not _solve_inplace(a_re, a_im, y_re, y_im):
        return False, 0.0
    for a in range(k):
        for b in range(k):
            y_re[a, b] *= dk[a]
            y_im[a, b] *= dk[a]
    return True, _r_power(f_re, f_im, y_re, y_im)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _wmmse_gram(m_re, m_im, f_re, f_im, u_re, u_im, w, power, y_re, y_im):  # pragma: no cover - compiled by numba
    """WMMSE's transmit step in the K-dimensional span of G^H: V = G^H Y, Y = (A M + mu I)^{-1} diag(u w).

    mu >= 0 is the multiplier of the power constraint ||G^H Y||^2 = ||R Y||^2 <= P (Shi et al. 2011;
    R = f, :func:`_r_factor_into`):
    mu = 0 if that already meets the power, otherwise found by bisection on [0, mu_max],
    mu_max = sqrt(sum_k |u_k w_k|^2 M_kk / P) (there the power is at most P), ending on the
    feasible side. Returns False when every receiver is zero (nothing to precode).
    """
    k = m_re.shape[0]
    dk = np.empty(k)
    e_re = np.empty(k)
    e_im = np.empty(k)
    bound = 0.0
    all_positive = True
    for a in range(k):
        u2 = u_re[a] * u_re[a] + u_im[a] * u_im[a]
        dk[a] = math.sqrt(w[a] * u2)
        mag = math.sqrt(u2)
        if mag > 0.0:
            f = math.sqrt(w[a]) / mag
            e_re[a] = f * u_re[a]
            e_im[a] = f * u_im[a]
        else:
            e_re[a] = 0.0
            e_im[a] = 0.0
            all_positive = False
        bound += (w[a] * w[a] * u2) * m_re[a, a]
    if not bound > 0.0:
        return False
    a_re = np.empty((k, k))
    a_im = np.empty((k, k))
    t_re = np.empty((k, k))
    t_im = np.empty((k, k))
    if all_positive:
        ok, p = _y_at(0.0, m_re, m_im, f_re, f_im, dk, e_re, e_im, a_re, a_im, t_re, t_im)
        if ok and p <= power:
            y_re[:, :] = t_re
            y_im[:, :] = t_im
            return True
    lo = 0.0
    hi = math.sqrt(bound / power)
    for _ in range(64):  # the bound is feasible in exact arithmetic; rounding may need a step up
        ok, p = _y_at(hi, m_re, m_im, f_re, f_im, dk, e_re, e_im, a_re, a_im, t_re, t_im)
        if ok and p <= power:
            break
        lo = hi
        hi = hi + hi
    y_re[:, :] = t_re
    y_im[:, :] = t_im
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if not (lo < mid < hi) or hi - lo <= 1e-14 * hi:
            break
        ok, p = _y_at(mid, m_re, m_im, f_re, f_im, dk, e_re, e_im, a_re, a_im, t_re, t_im)
        if ok and p <= power:
            hi = mid
            y_re[:, :] = t_re
            y_im[:, :] = t_im
        else:
            lo = mid
    return True


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _element_sweep(a_re, a_im, amp, gain, d_re, d_im, x_re, x_im, v_re, v_im, s_re, s_im, u_re, u_im,
                   w):  # pragma: no cover - compiled by numba
    """One Gauss-Seidel sweep of exact Lorentzian updates over every element (strips, then elements, in index order).

    With WMMSE's receivers u and weights w fixed, the weighted MSE sum_k w_k E|conj(u_k) y_k - s_k|^2
    is, in one element's coefficient c = gain_n (x + d_n), F(c) = A |c|^2 + 2 Re(c E) + const with
    A = sum_k w_k |u_k|^2 |t_k|^2 ||V_i||^2, t_k = amp_k conj(a_{k,i,n}),
    E = sum_k w_k (|u_k|^2 (t_k R_k - |t_k|^2 ||V_i||^2 conj(c)) - conj(u_k) t_k V_ik),
    R_k = sum_j conj(s_kj) V_ij. Over the unit circle |x| = 1 its minimum is exactly
    x = -(A gain_n d_n + conj(E)) / |A gain_n d_n + conj(E)| (unchanged if that is 0): each update
    can only lower F. R and, per strip, the link matrix S = H V (in s) are kept up to date.
    """
    kk = a_re.shape[0]
    nm = a_re.shape[1]
    ne = a_re.shape[2]
    nv = v_re.shape[1]
    alpha = np.empty(kk)
    cu_re = np.empty(kk)  # w_k conj(u_k)
    cu_im = np.empty(kk)
    r_re = np.empty(kk)
    r_im = np.empty(kk)
    dz_re = np.empty(kk)
    dz_im = np.empty(kk)
    for k in range(kk):
        alpha[k] = w[k] * (u_re[k] * u_re[k] + u_im[k] * u_im[k])
        cu_re[k] = w[k] * u_re[k]
        cu_im[k] = -w[k] * u_im[k]
    for i in range(nm):
        nu = 0.0
        for j in range(nv):
            nu += v_re[i, j] * v_re[i, j] + v_im[i, j] * v_im[i, j]
        for k in range(kk):
            sr = 0.0
            si = 0.0
            for j in range(nv):  # conj(s_kj) V_ij
                sr += s_re[k, j] * v_re[i, j] + s_im[k, j] * v_im[i, j]
                si += s_re[k, j] * v_im[i, j] - s_im[k, j] * v_re[i, j]
            r_re[k] = sr
            r_im[k] = si
            dz_re[k] = 0.0
            dz_im[k] = 0.0
        for n in range(ne):
            g = gain[n]
            co_re = g * (x_re[i, n] + d_re[n])
            co_im = g * (x_im[i, n] + d_im[n])
            big_a = 0.0
            er = 0.0
            ei = 0.0
            for k in range(kk):
                tr = amp[k] * a_re[k, i, n]  # t_k = amp_k conj(a)
                ti = -amp[k] * a_im[k, i, n]
                t2 = tr * tr + ti * ti
                big_a += alpha[k] * t2 * nu
                # t_k R_k - |t_k|^2 nu conj(c)
                pr = (tr * r_re[k] - ti * r_im[k]) - t2 * nu * co_re
                pi = (tr * r_im[k] + ti * r_re[k]) + t2 * nu * co_im
                # w_k conj(u_k) t_k V_ik
                qr0 = cu_re[k] * tr - cu_im[k] * ti
                qi0 = cu_re[k] * ti + cu_im[k] * tr
                qr = qr0 * v_re[i, k] - qi0 * v_im[i, k]
                qi = qr0 * v_im[i, k] + qi0 * v_re[i, k]
                er += alpha[k] * pr - qr
                ei += alpha[k] * pi - qi
            zr = big_a * g * d_re[n] + er
            zi = big_a * g * d_im[n] - ei
            mag = math.sqrt(zr * zr + zi * zi)
            if not mag > 0.0:
                continue
            xr = -zr / mag
            xi = -zi / mag
            x_re[i, n] = xr
            x_im[i, n] = xi
            dcr = g * (xr + d_re[n]) - co_re
            dci = g * (xi + d_im[n]) - co_im
            for k in range(kk):
                tr = amp[k] * a_re[k, i, n]
                ti = -amp[k] * a_im[k, i, n]
                # t_k dc
                pr = tr * dcr - ti * dci
                pi = tr * dci + ti * dcr
                dz_re[k] += pr
                dz_im[k] += pi
                r_re[k] += pr * nu  # R_k += conj(t_k dc) ||V_i||^2
                r_im[k] -= pi * nu
        for k in range(kk):
            for j in range(nv):  # s_kj += dz_k V_ij
                s_re[k, j] += dz_re[k] * v_re[i, j] - dz_im[k] * v_im[i, j]
                s_im[k, j] += dz_re[k] * v_im[i, j] + dz_im[k] * v_re[i, j]


# --------------------------------------------------------------------------------------------------
# Helpers on (re, im) pairs
# --------------------------------------------------------------------------------------------------
def _join(re: np.ndarray, im: np.ndarray) -> np.ndarray:
    out = np.empty(re.shape, dtype=np.complex128)
    out.real = re
    out.imag = im
    return out


def _matmul(a, b):
    o_re = np.empty((a[0].shape[0], b[0].shape[1]))
    o_im = np.empty_like(o_re)
    complex_matmul_into(a[0], a[1], b[0], b[1], o_re, o_im)
    return o_re, o_im


def _gram(g):
    k = g[0].shape[0]
    m_re = np.empty((k, k))
    m_im = np.empty((k, k))
    _gram_into(g[0], g[1], m_re, m_im)
    return m_re, m_im


def _hermitian_times(g, y):
    o_re = np.empty((g[0].shape[1], y[0].shape[1]))
    o_im = np.empty_like(o_re)
    _hermitian_times_into(g[0], g[1], y[0], y[1], o_re, o_im)
    return o_re, o_im


def _to_power(v, power: float):
    """V scaled so that sum |V|^2 = P (one real factor, sqrt by IEEE)."""
    p = _sum_sq(v[0], v[1])
    f = math.sqrt(power / p)
    return v[0] * f, v[1] * f


def _zero_forcing_y(m, what: str):
    """Y = M^{-1} for the Gram matrix M of the estimated channels; refused in one line when singular."""
    k = m[0].shape[0]
    a_re, a_im = m[0].copy(), m[1].copy()
    y_re, y_im = np.eye(k), np.zeros((k, k))
    if not _solve_inplace(a_re, a_im, y_re, y_im):
        raise NfsimValueError(f"'r_hat' and 'phi_hat' must give linearly independent {what} channels for "
                              f"zero-forcing (got a singular {k} x {k} Gram matrix)")
    return y_re, y_im


def _receive_step(s, noise: float):
    k = s[0].shape[0]
    u_re, u_im, w = np.empty(k), np.empty(k), np.empty(k)
    _receivers(s[0], s[1], noise, u_re, u_im, w)
    return u_re, u_im, w


def _r_factor(g):
    k = g[0].shape[0]
    r_re = np.empty((k, k))
    r_im = np.empty((k, k))
    _r_factor_into(g[0], g[1], r_re, r_im)
    return r_re, r_im


def _wmmse_y(m, rf, u_re, u_im, w, power: float):
    """WMMSE's precoder step in Gram form; None when every receiver is zero (nothing to precode)."""
    k = m[0].shape[0]
    y_re, y_im = np.empty((k, k)), np.empty((k, k))
    if not _wmmse_gram(m[0], m[1], rf[0], rf[1], u_re, u_im, w, power, y_re, y_im):
        return None
    return y_re, y_im


# --------------------------------------------------------------------------------------------------
# Options and validation
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class FocusedOptions:
    """Options of the focused designs: the Lorentzian model designed for, ``"chapter"`` or ``"exact"``."""

    lorentzian: str = "chapter"

    def __post_init__(self) -> None:
        check_choice("lorentzian", self.lorentzian, LORENTZIAN_MODELS)


@dataclass(frozen=True)
class SumRateOptions:
    """Options of ``sum_rate``.

    lorentzian : the Lorentzian model designed for; max_iterations : the cap on outer iterations
    (>= 0; 0 returns the start, ``focused_zf``); tolerance : stop when an iteration raises the
    estimated sum SE by at most this fraction of it (> 0); update_elements : False keeps the
    focused weights and optimises the precoder alone (WMMSE on ``focused_zf``'s weights: the
    baseline that shows what the element updates add).
    """

    lorentzian: str = "chapter"
    max_iterations: int = 1000
    tolerance: float = 1e-6
    update_elements: bool = True

    def __post_init__(self) -> None:
        check_choice("lorentzian", self.lorentzian, LORENTZIAN_MODELS)
        if not isinstance(self.update_elements, (bool, np.bool_)):
            raise NfsimTypeError(f"'update_elements' must be true or false (got {short_repr(self.update_elements)})")
        object.__setattr__(self, "max_iterations", check_int("max_iterations", self.max_iterations, ge=0, le=100000))
        object.__setattr__(self, "tolerance", check_scalar("tolerance", self.tolerance, gt=0.0, lt=1.0))


@dataclass(frozen=True)
class DigitalOptions:
    """Options of :func:`fully_digital_bound`: method ``"wmmse"`` or ``"zf"``; WMMSE's cap and tolerance per start."""

    method: str = "wmmse"
    max_iterations: int = 2000
    tolerance: float = 1e-9

    def __post_init__(self) -> None:
        check_choice("method", self.method, ("wmmse", "zf"))
        object.__setattr__(self, "max_iterations", check_int("max_iterations", self.max_iterations, ge=0, le=100000))
        object.__setattr__(self, "tolerance", check_scalar("tolerance", self.tolerance, gt=0.0, lt=1.0))


def _make_options(cls: type, values, what: str):
    """An options instance from None (the defaults), an instance, or a mapping (unknown keys refused by name)."""
    if values is None:
        return cls()
    if isinstance(values, cls):
        return values
    if not isinstance(values, dict):
        raise NfsimTypeError(f"'options' of {what} must be a {cls.__name__} or a mapping (got {short_repr(values)})")
    check_keys(f"{what} option", values, {f.name for f in fields(cls)})
    try:
        return cls(**values)
    except (NfsimValueError, NfsimTypeError):
        raise
    except (ValueError, TypeError) as exc:
        text = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise NfsimValueError(f"{what} options: {text}") from None


def _estimates(r_hat, phi_hat) -> tuple[np.ndarray, np.ndarray]:
    """Estimated positions of K users in front of the array: r_hat in (0, 1e9] m, phi_hat in (0, pi), one entry each.

    The rules of :class:`nfsim.UserChannels`, with the estimates' own names in the messages.
    """
    r_hat = check_real("r_hat", r_hat, gt=0.0, le=1e9)
    phi_hat = check_real("phi_hat", phi_hat, gt=0.0, lt=math.pi)
    if r_hat.ndim > 1 or phi_hat.ndim > 1:
        raise NfsimValueError(f"'r_hat' and 'phi_hat' must be one-dimensional, one entry per user "
                              f"(got shapes {r_hat.shape} and {phi_hat.shape})")
    r_hat, phi_hat = np.atleast_1d(r_hat), np.atleast_1d(phi_hat)
    if r_hat.shape != phi_hat.shape or r_hat.size == 0:
        raise NfsimValueError(f"'r_hat' and 'phi_hat' must hold one entry per user each, at least one "
                              f"(got {r_hat.size} and {phi_hat.size})")
    return np.ascontiguousarray(r_hat, dtype=np.float64), np.ascontiguousarray(phi_hat, dtype=np.float64)


def _link_inputs(dma, r_hat, phi_hat, power, noise):
    """(r_hat, phi_hat, power, noise) validated: users in front of the array, P > 0, sigma^2 > 0."""
    check_dma(dma)
    r_hat, phi_hat = _estimates(r_hat, phi_hat)
    return r_hat, phi_hat, check_scalar("power", power, gt=0.0), check_scalar("noise", noise, gt=0.0)


def _design_inputs(dma, r_hat, phi_hat, power, noise):
    """:func:`_link_inputs` and K <= N_m: one RF chain per stream."""
    r_hat, phi_hat, power, noise = _link_inputs(dma, r_hat, phi_hat, power, noise)
    if r_hat.size > dma.n_microstrips:
        raise NfsimValueError(f"'r_hat' must hold at most n_microstrips = {dma.n_microstrips} users, one RF chain "
                              f"per stream (got {r_hat.size})")
    return r_hat, phi_hat, power, noise


# --------------------------------------------------------------------------------------------------
# The registry
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class BeamformerSpec:
    """One registered beamformer: ``design(dma, r_hat, phi_hat, power, noise, options) -> MultiuserBeamformer``.

    Call the spec to design: ``spec(dma, r_hat, phi_hat, power, noise, options=None)`` validates
    the inputs (K <= N_m users in front of the array, power and noise > 0) and the options
    (None: the defaults; a mapping: by field name) before the design runs.
    """

    name: str
    design: Callable
    options: type = FocusedOptions
    description: str = ""

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.isidentifier():
            raise NfsimValueError(f"'name' must be a beamformer name made of letters, digits and _ "
                                  f"(got {short_repr(self.name)})")
        if not callable(self.design):
            raise NfsimTypeError(f"'design' must be a callable design(dma, r_hat, phi_hat, power, noise, options) "
                                 f"(got {short_repr(self.design)})")
        if not isinstance(self.options, type):
            raise NfsimTypeError(f"'options' must be a dataclass type (got {short_repr(self.options)})")

    def make_options(self, values=None):
        """The beamformer's options from None, an instance or a mapping (unknown names refused)."""
        return _make_options(self.options, values, f"'{self.name}'")

    def __call__(self, dma: DMA, r_hat, phi_hat, power: float, noise: float, options=None) -> MultiuserBeamformer:
        r_hat, phi_hat, power, noise = _design_inputs(dma, r_hat, phi_hat, power, noise)
        opts = self.make_options(options)
        bf = self.design(dma, r_hat, phi_hat, power, noise, opts)
        if not isinstance(bf, MultiuserBeamformer) or bf.n_users != r_hat.size:
            raise NfsimTypeError(f"beamformer {self.name!r} must return an nfsim.MultiuserBeamformer with "
                                 f"{r_hat.size} streams (got {short_repr(bf)})")
        return bf


_REGISTRY: dict[str, BeamformerSpec] = {}


def register_beamformer(name: str, design: Callable, *, options: type = FocusedOptions, description: str = "",
                        replace: bool = False) -> BeamformerSpec:
    """Register a beamformer under ``name``; refuses a name already taken unless ``replace``."""
    spec = BeamformerSpec(name, design, options, description)
    if name in _REGISTRY and not replace:
        raise NfsimValueError(f"'name' must be a beamformer name not yet registered (got {name!r})")
    _REGISTRY[name] = spec
    return spec


def unregister_beamformer(name: str) -> None:
    """Remove a registered beamformer (e.g. a test's toy design)."""
    _REGISTRY.pop(name, None)


def get_beamformer(name) -> BeamformerSpec:
    """The registered beamformer ``name``; an unknown name is refused naming the registered ones."""
    spec = _REGISTRY.get(name) if isinstance(name, str) else None
    if spec is None:
        check_choice("beamformer", name, beamformer_names())
    return spec


def beamformer_names() -> tuple[str, ...]:
    """The registered beamformer names, in registration order."""
    return tuple(_REGISTRY)


def design_beamformer(name: str, dma: DMA, r_hat, phi_hat, *, power: float, noise: float,
                      options=None) -> MultiuserBeamformer:
    """Design with the registered beamformer ``name`` from the estimated positions (r_hat_k, phi_hat_k)."""
    return get_beamformer(name)(dma, r_hat, phi_hat, power, noise, options)


# --------------------------------------------------------------------------------------------------
# The designs
# --------------------------------------------------------------------------------------------------
def _focused_parts(plan: UserChannels):
    """Element phasors with strip i focused on user i mod K: x_{i,n} = [a(p_hat_{i mod K})]_{i N_e + n} (Sec. 3.1)."""
    nm = plan.dma.n_microstrips
    users = np.arange(nm) % plan.n_users
    strips = np.arange(nm)
    x_re = np.ascontiguousarray(plan.phasor_re[users, strips, :])
    x_im = np.ascontiguousarray(plan.phasor_im[users, strips, :])
    return x_re, x_im


def alone_on_its_strips(dma: DMA, beamformer: MultiuserBeamformer, k: int, r, phi, noise: float) -> float:
    """User k's SINR (= SNR) served alone by the same element weights: matched filtering on the strips a focused
    design gave it (strip i to user i mod K), at the power of its stream.

    What user k would have without the other users' beams, the aperture and power it was given kept:
    SINR_k over this is what the beams' overlap costs the design (the LDMA resolution, docs/ldma.md).
    ``r``, ``phi``: every user's position (user k's is used).
    """
    if not isinstance(beamformer, MultiuserBeamformer):
        raise NfsimTypeError(f"'beamformer' must be an nfsim.MultiuserBeamformer (got {type(beamformer).__name__})")
    k = check_int("k", k, ge=0, le=beamformer.n_users - 1)
    strips = np.arange(dma.n_microstrips) % beamformer.n_users == k
    v = np.zeros((dma.n_microstrips, 1), dtype=complex)
    v[strips, 0] = 1.0
    v *= np.sqrt(np.sum(np.abs(beamformer.precoder[:, k]) ** 2) / strips.sum())
    one = MultiuserBeamformer(beamformer.element_phasors, v, beamformer.lorentzian)
    r, phi = np.atleast_1d(np.asarray(r, dtype=float)), np.atleast_1d(np.asarray(phi, dtype=float))
    return float(UserChannels(dma, r[k:k + 1], phi[k:k + 1], lorentzian=beamformer.lorentzian).sinr(one, noise)[0])


def _finish(x, v, lorentzian: str, info: dict) -> MultiuserBeamformer:
    return MultiuserBeamformer(_join(*x), _join(*v), lorentzian, info)


def _estimated_sum_se(h, v, noise: float) -> float:
    return float(_sum_rate(*_matmul(h, v), noise))


def _focused_zf(dma, r_hat, phi_hat, power, noise, options: FocusedOptions) -> MultiuserBeamformer:
    """Strip i focused on user i mod K; V = H^H (H H^H)^{-1} scaled to sum |V|^2 = P (H: the estimated channel)."""
    plan = UserChannels(dma, r_hat, phi_hat, lorentzian=options.lorentzian)
    x = _focused_parts(plan)
    h = plan.effective_parts(*x)
    v = _to_power(_hermitian_times(h, _zero_forcing_y(_gram(h), "effective")), power)
    return _finish(x, v, options.lorentzian, {"name": "focused_zf", "estimated_sum_se": _estimated_sum_se(h, v, noise)})


def _focused_mf(dma, r_hat, phi_hat, power, noise, options: FocusedOptions) -> MultiuserBeamformer:
    """Strip i focused on user i mod K; V = H^H (matched filter, MRT), scaled to sum |V|^2 = P."""
    plan = UserChannels(dma, r_hat, phi_hat, lorentzian=options.lorentzian)
    x = _focused_parts(plan)
    h = plan.effective_parts(*x)
    k = plan.n_users
    v = _to_power(_hermitian_times(h, (np.eye(k), np.zeros((k, k)))), power)
    return _finish(x, v, options.lorentzian, {"name": "focused_mf", "estimated_sum_se": _estimated_sum_se(h, v, noise)})


def _sum_rate_design(dma, r_hat, phi_hat, power, noise, options: SumRateOptions) -> MultiuserBeamformer:
    """Sum-rate design with the Lorentzian constraint: alternating WMMSE precoder and exact element updates.

    After Zhang et al. (IEEE TWC 2022: alternating optimisation of the digital precoder and the
    Lorentzian-constrained weights), on the weighted-MSE form of the sum rate (Shi et al., IEEE TSP
    2011). From ``focused_zf``, each iteration (all on the estimated effective channel):

    1. receivers and weights (u, w) from the current link; the precoder's WMMSE update
       (:func:`_wmmse_gram`, mu by bisection), scaled to the full power;
    2. (u, w) again; one Gauss-Seidel sweep of exact Lorentzian updates over every element
       (:func:`_element_sweep`: closed form per element, strips and elements in index order).

    Each half-step is kept only if the estimated sum SE does not fall (WMMSE's block updates
    cannot lower it in exact arithmetic; the check catches rounding), so the design never loses
    to its start. It stops when an iteration gains at most ``tolerance`` of the sum SE, or after
    ``max_iterations``; ``info`` has ``iterations``, ``stop`` ("tolerance", "cap" or "stalled"),
    ``history`` (the estimated sum SE after each iteration, start first) and ``estimated_sum_se``.

    Convergence (measured, default DMA, exact positions, 1200 seeded placements at r0 = 5-45 m,
    K = 1-10): the sum SE rises fast where zero-forcing is ill-conditioned (the precoder's step, in
    the first ~10-100 iterations: e.g. 0.0 -> 42 bit/s/Hz at 45 m, K = 10) and then slowly, by the
    element updates (5 m, K = 10: 79.5 at the start, 85.4 after 100 iterations, 93.5 after 1000,
    98.1 after 3000, still rising). So at K >= 4 the default cap (1000) ends ~70 % of the designs,
    the tolerance the rest: a local, slowly converging ascent, not an optimum.

    Cost: one iteration is O(K N) (the element sweep and the effective channel) plus the
    precoder's K x K bisection: 0.32 ms at K = 8 on the default DMA (median), i.e. ~0.3 s per design
    (0.19-0.48 s, 10th-90th percentile, at the cap of 1000), measured once while another job used
    both cores of the machine: noisy, an order of magnitude only. ``focused_zf`` takes ~0.5 ms.
    """
    plan = UserChannels(dma, r_hat, phi_hat, lorentzian=options.lorentzian)
    x = _focused_parts(plan)
    h = plan.effective_parts(*x)
    v = _to_power(_hermitian_times(h, _zero_forcing_y(_gram(h), "effective")), power)
    s = _matmul(h, v)
    rate = float(_sum_rate(*s, noise))
    history = [rate]
    stop = "cap"
    a_re, a_im, amp = plan.phasor_re, plan.phasor_im, plan.amplitude
    gain, d_re, d_im = plan.element_gain, plan.offset_re, plan.offset_im
    iterations = 0
    start_wall = time.perf_counter()
    for _ in range(options.max_iterations):
        start = rate
        # 1. the precoder
        u_re, u_im, w = _receive_step(s, noise)
        y = _wmmse_y(_gram(h), _r_factor(h), u_re, u_im, w, power)
        if y is not None:
            v1 = _to_power(_hermitian_times(h, y), power)
            s1 = _matmul(h, v1)
            rate1 = float(_sum_rate(*s1, noise))
            if rate1 >= rate:
                v, s, rate = v1, s1, rate1
        # 2. the element phases
        if options.update_elements:
            u_re, u_im, w = _receive_step(s, noise)
            x1 = (x[0].copy(), x[1].copy())
            s_work = (s[0].copy(), s[1].copy())
            _element_sweep(a_re, a_im, amp, gain, d_re, d_im, x1[0], x1[1], v[0], v[1], s_work[0], s_work[1],
                           u_re, u_im, w)
            h1 = plan.effective_parts(*x1)  # recomputed from the weights, not the sweep's running sums
            s1 = _matmul(h1, v)
            rate1 = float(_sum_rate(*s1, noise))
            if rate1 >= rate:
                x, h, s, rate = x1, h1, s1, rate1
        iterations += 1
        history.append(rate)
        if rate - start <= options.tolerance * abs(start):
            stop = "tolerance" if rate > start else "stalled"
            break
    info = {"name": "sum_rate", "estimated_sum_se": rate, "iterations": iterations, "stop": stop,
            "history": tuple(history), "start_sum_se": history[0], "wall_time_s": time.perf_counter() - start_wall}
    return _finish(x, v, options.lorentzian, info)


register_beamformer("focused_zf", _focused_zf, options=FocusedOptions,
                    description="strip i focused on user i mod K, zero-forcing across the RF chains")
register_beamformer("focused_mf", _focused_mf, options=FocusedOptions,
                    description="strip i focused on user i mod K, matched filtering (MRT) across the RF chains")
register_beamformer("sum_rate", _sum_rate_design, options=SumRateOptions,
                    description="alternating WMMSE precoder and exact Lorentzian element updates from focused_zf")


# --------------------------------------------------------------------------------------------------
# The fully digital bound
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class DigitalDesign:
    """A fully digital precoder F (N x K, column k user k's), sum |F|^2 = P, and what its design reports."""

    precoder: np.ndarray
    info: dict

    def sinr(self, dma: DMA, r, phi, noise: float) -> np.ndarray:
        """SINR_k at the (true) positions (:meth:`nfsim.UserChannels.digital_sinr`)."""
        return UserChannels(dma, r, phi).digital_sinr(self.precoder, noise)


def _digital_wmmse(m, rf, y, noise: float, power: float, opts: "DigitalOptions"):
    """WMMSE iterations on Y (F = G^H Y) from a start scaled to P, each kept only if the sum SE does not fall."""
    s = _matmul(m, y)
    rate = float(_sum_rate(*s, noise))
    history = [rate]
    stop = "cap"
    for _ in range(opts.max_iterations):
        start = rate
        u_re, u_im, w = _receive_step(s, noise)
        y1 = _wmmse_y(m, rf, u_re, u_im, w, power)
        if y1 is not None:
            f = math.sqrt(power / _r_power(rf[0], rf[1], y1[0], y1[1]))
            y1 = (y1[0] * f, y1[1] * f)
            s1 = _matmul(m, y1)
            rate1 = float(_sum_rate(*s1, noise))
            if rate1 >= rate:
                y, s, rate = y1, s1, rate1
        history.append(rate)
        if rate - start <= opts.tolerance * abs(start):
            stop = "tolerance" if rate > start else "stalled"
            break
    return y, rate, tuple(history), stop


def _water_filled_zf(m, rf, subset, noise: float, power: float):
    """Zero-forcing on the users of ``subset`` with water-filled powers: (Y (K x K), sum SE), or None if singular.

    User k of the subset gets the unit-norm zero-forcing direction G^H [M_S^{-1}]_{:,k} sqrt(g_k),
    g_k = 1 / [M_S^{-1}]_kk its gain, and the power p_k = (mu - sigma^2 / g_k)^+ with sum p_k = P
    (water-filling over parallel channels); the other users get nothing.
    """
    k = m[0].shape[0]
    n = len(subset)
    idx = np.asarray(subset)
    a_re = np.ascontiguousarray(m[0][np.ix_(idx, idx)])
    a_im = np.ascontiguousarray(m[1][np.ix_(idx, idx)])
    inv_re, inv_im = np.eye(n), np.zeros((n, n))
    if not _solve_inplace(a_re, a_im, inv_re, inv_im):
        return None
    gains = [1.0 / inv_re[j, j] if inv_re[j, j] > 0.0 else 0.0 for j in range(n)]
    order = sorted(range(n), key=lambda j: (-gains[j], j))
    level = 0.0
    active = 0
    for count in range(n, 0, -1):  # the largest set of strongest channels with a positive water level
        floor = 0.0
        for j in order[:count]:
            floor += noise / gains[j] if gains[j] > 0.0 else math.inf
        level = (power + floor) / count
        if gains[order[count - 1]] > 0.0 and level > noise / gains[order[count - 1]]:
            active = count
            break
    if active == 0:
        return None
    y_re, y_im = np.zeros((k, k)), np.zeros((k, k))
    total = 0.0
    for j in order[:active]:
        p = level - noise / gains[j]
        f = math.sqrt(gains[j] * p)
        col = int(idx[j])
        for t in range(n):
            y_re[idx[t], col] = inv_re[t, j] * f
            y_im[idx[t], col] = inv_im[t, j] * f
        total += _log2(1.0 + gains[j] * p / noise)
    scale = math.sqrt(power / _r_power(rf[0], rf[1], y_re, y_im))  # rounding only: the powers sum to P
    return (y_re * scale, y_im * scale), total


def _greedy_water_filled_zf(m, rf, noise: float, power: float):
    """Users added one at a time, each time the one that raises the water-filled zero-forcing sum SE most,
    while it rises (Dimic and Sidiropoulos, IEEE TSP 2005): near the sum-rate optimum where a user is
    best left out, which WMMSE reaches only slowly. Returns Y or None."""
    k = m[0].shape[0]
    chosen: list[int] = []
    best = None
    while len(chosen) < k:
        round_best = None
        for cand in range(k):
            if cand in chosen:
                continue
            found = _water_filled_zf(m, rf, sorted(chosen + [cand]), noise, power)
            if found is not None and (round_best is None or found[1] > round_best[1]):
                round_best = (found[0], found[1], cand)
        if round_best is None or (best is not None and round_best[1] <= best[1]):
            break
        best = round_best
        chosen.append(round_best[2])
    return None if best is None else best[0]


def fully_digital_bound(dma: DMA, r_hat, phi_hat, power: float, noise: float, options=None) -> DigitalDesign:
    """The fully digital array's precoder: each of the N elements its own RF chain, the same total power P.

    Not a DMA design: no microstrips (no taper, no Lorentzian factor 0.5 / sqrt(N_e)), channel
    h_k = lambda / (4 pi r0_k) a(p_k) of eq. (LoS_TX_to_UE_channel) with the simulator's path loss.
    Any DMA transmit vector P_m Q V s is one of its precoders with at most the power P (|c_{i,n}|^2 <=
    e^{-2 alpha rho} / N_e), so its optimum bounds every DMA design's sum rate.

    ``method="zf"``: zero-forcing scaled to P. ``"wmmse"`` (default): WMMSE (Shi et al., IEEE TSP
    2011) run from three starts, zero-forcing, the regularised (MMSE) precoder
    (G G^H + K sigma^2 / P I)^{-1} and greedy user selection with water-filled zero-forcing
    (Dimic and Sidiropoulos 2005), the best end kept: WMMSE finds a stationary point, the starts end
    in different ones, and where two users (nearly) coincide it takes tens of thousands of
    iterations to switch one off, which the greedy start does at once. Everything
    lives in the K-dimensional span of the channels (F = G^H Y: the push-through identity keeps every
    solve K x K); each iteration is kept only if the sum SE does not fall; ``max_iterations`` and
    ``tolerance`` apply to each start. The inputs are validated as a beamformer's, but K may exceed N_m.
    The bound as computed, not a proven optimum.
    """
    r_hat, phi_hat, power, noise = _link_inputs(dma, r_hat, phi_hat, power, noise)
    opts = _make_options(DigitalOptions, options, "'fully_digital_bound'")
    plan = UserChannels(dma, r_hat, phi_hat)
    k = plan.n_users
    if k > dma.n_total:
        raise NfsimValueError(f"'r_hat' must hold at most N = {dma.n_total} users (got {k})")
    # rows g_k = amp_k conj(a_k): user k receives g_k x
    amp = plan.amplitude[:, None]
    g = (plan.phasor_re.reshape(k, -1) * amp, -(plan.phasor_im.reshape(k, -1) * amp))
    m = _gram(g)
    rf = _r_factor(g)
    starts = [("zf", _zero_forcing_y(m, "fully digital"))]
    if opts.method == "wmmse":
        a_re, a_im = m[0].copy(), m[1].copy()
        a_re[np.diag_indices(k)] += k * noise / power
        y_mmse = (np.eye(k), np.zeros((k, k)))
        if _solve_inplace(a_re, a_im, y_mmse[0], y_mmse[1]):
            starts.append(("mmse", y_mmse))
        y_greedy = _greedy_water_filled_zf(m, rf, noise, power)
        if y_greedy is not None:
            starts.append(("greedy_zf", y_greedy))
    best = None
    ends = {}
    for name, y in starts:
        f = math.sqrt(power / _r_power(rf[0], rf[1], y[0], y[1]))
        y = (y[0] * f, y[1] * f)
        if opts.method == "wmmse":
            y, rate, history, stop = _digital_wmmse(m, rf, y, noise, power, opts)
        else:
            rate, stop = float(_sum_rate(*_matmul(m, y), noise)), "zf"
            history = (rate,)
        ends[name] = rate
        if best is None or rate > best[1]:
            best = (y, rate, history, stop, name)
    y, rate, history, stop, start = best
    precoder = _to_power(_hermitian_times(g, y), power)
    info = {"name": f"fully_digital_{opts.method}", "estimated_sum_se": rate, "iterations": len(history) - 1,
            "stop": stop, "history": history, "start": start, "ends": ends}
    return DigitalDesign(_join(*precoder), info)


# --------------------------------------------------------------------------------------------------
# The "fewer users" safeguard
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class AccessChoice:
    """How to serve K users: in ``len(groups)`` time-shared groups, each an LDMA design on 1/G of the band.

    mode : "ldma" (one group), "groups" or "fdma" (K groups of one: the single links);
    groups : the users of each group (indices into the given positions); beamformers : one per group;
    sum_se : the estimated sum SE of the choice (at the estimates); candidates : (G, estimated sum SE)
    for every G tried.
    """

    mode: str
    groups: tuple
    beamformers: tuple
    sum_se: float
    candidates: tuple

    def sum_se_at(self, dma: DMA, r, phi, noise: float) -> float:
        """The choice's sum SE with the users at (r_k, phi_k) (true positions): (1/G) sum_g sum_k log2(1 + SINR_k)."""
        plan = UserChannels(dma, r, phi)
        if plan.n_users != sum(len(g) for g in self.groups):
            raise NfsimValueError(f"'r' must hold one entry per user of the choice "
                                  f"({sum(len(g) for g in self.groups)}) (got {plan.n_users})")
        sinrs = []
        for members, bf in zip(self.groups, self.beamformers):
            idx = np.asarray(members)
            sinrs.append(UserChannels(dma, plan.r[idx], plan.phi[idx], lorentzian=bf.lorentzian).sinr(bf, noise))
        return time_shared_sum_se(sinrs)


def _groups(corr: np.ndarray, snr: np.ndarray, n_groups: int) -> tuple:
    """G groups of sizes as equal as possible, built greedily: users in decreasing SNR, each into the group
    (with room) whose members it correlates least with (max relative gain; ties: the lower group)."""
    k = snr.size
    sizes = [k // n_groups + (1 if g < k % n_groups else 0) for g in range(n_groups)]
    groups: list[list[int]] = [[] for _ in range(n_groups)]
    order = sorted(range(k), key=lambda u: (-snr[u], u))
    for u in order:
        best, best_cost = None, None
        for g in range(n_groups):
            if len(groups[g]) >= sizes[g]:
                continue
            cost = max((corr[u, j] for j in groups[g]), default=-1.0)
            if best is None or cost < best_cost:
                best, best_cost = g, cost
        groups[best].append(u)
    return tuple(tuple(sorted(g)) for g in groups)


def choose_access(dma: DMA, r_hat, phi_hat, power: float, noise: float, *, beamformer: str = "focused_zf",
                  options=None, max_groups: int | None = None, counts=None) -> AccessChoice:
    """The "fewer users" safeguard: serve the K users in G time-shared groups when that gives more sum SE.

    For G = 1 (every user at once, LDMA), 2, ..., K (one user per group: FDMA, each user alone on
    1/K of the band with its own beam: nfsim's cell), the users are split into G groups of equal
    size (greedily, each user into the group it is least correlated with: the single link's
    relative gain between estimated positions), each group gets 1/G of the band (power and noise
    scale together, so its SINRs are its own LDMA design's) and the estimated sum SE is
    (1/G) sum_g sum_{k in g} log2(1 + SINR_k) (:func:`nfsim.time_shared_sum_se`). The G with the
    largest estimated sum SE is chosen (the fewest groups on a tie). Everything is computed at the
    estimates, as the base station would; :meth:`AccessChoice.sum_se_at` evaluates the choice at
    the true positions. ``max_groups`` caps G (default K); K may exceed N_m here (G >= K / N_m).
    ``counts``: the G to try instead of 1..max_groups (each within them). A G whose design fails (zero
    forcing on users whose estimated channels are parallel) is skipped; G = K never fails.
    """
    spec = get_beamformer(beamformer)
    r_hat, phi_hat, power, noise = _link_inputs(dma, r_hat, phi_hat, power, noise)
    plan = UserChannels(dma, r_hat, phi_hat)
    k = plan.n_users
    max_groups = k if max_groups is None else check_int("max_groups", max_groups, ge=1, le=k)
    corr_c = plan.cross_correlation(plan)
    corr = corr_c.real * corr_c.real + corr_c.imag * corr_c.imag  # relative gains times (sum w)^2: same order
    amp = plan.amplitude
    snr = amp * amp  # the single link's SNR is proportional to PL(r0_hat) at an exact focus
    if counts is None:
        counts = range(1, max_groups + 1)
    else:
        counts = sorted({check_int("counts", g, ge=1, le=max_groups) for g in counts})
        if not counts:
            raise NfsimValueError("'counts' must hold at least one number of groups (got none)")
    candidates, best = [], None
    for n_groups in counts:
        if -(-k // n_groups) > dma.n_microstrips:  # a group would exceed N_m users
            continue
        groups = _groups(corr, snr, n_groups)
        bfs, sinrs = [], []
        try:
            for members in groups:
                idx = np.asarray(members)
                bf = spec(dma, plan.r[idx], plan.phi[idx], power, noise, options)
                bfs.append(bf)
                sinrs.append(UserChannels(dma, plan.r[idx], plan.phi[idx], lorentzian=bf.lorentzian).sinr(bf, noise))
        except NfsimValueError:
            if n_groups == k:
                raise
            continue
        value = time_shared_sum_se(sinrs)
        candidates.append((n_groups, value))
        if best is None or value > best[0]:
            best = (value, groups, tuple(bfs))
    if best is None:
        raise NfsimValueError(f"'max_groups' must allow groups of at most n_microstrips = {dma.n_microstrips} users "
                              f"for {k} users (got {max_groups})")
    value, groups, bfs = best
    mode = "ldma" if len(groups) == 1 else ("fdma" if len(groups) == k else "groups")
    return AccessChoice(mode, groups, bfs, value, tuple(candidates))
