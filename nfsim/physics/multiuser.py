"""The exact multi-user downlink of one DMA: location-division multiple access (LDMA).

K <= N_m single-antenna users share one time-frequency resource. The DMA holds ONE set of
Lorentzian element weights q_{i,n} (eq. (Q_matrix)) and its N_m RF chains a digital precoder V
(N_m x K); the transmitted vector is x = P_m Q V s (Sec. 2.1, eq. (P_matrix), lossy microstrips
[P_m] = exp(-(alpha + j beta) rho) as in NOTES.md) and user k receives y_k = h_k^H x + n_k with
h_k = lambda / (4 pi r0_k) a(p_k): exact per-element phases, the path loss at the distance r0_k from
the array centre (Sec. 2.2, as the simulator's DL SNR). This is the model of Zhang, Shlezinger,
Guidi, Dardari, Imani and Eldar, "Beam Focusing for Near-Field Multiuser MIMO Communications",
IEEE Trans. Wireless Commun., 2022 (its system model), in the chapter's geometry.

Element weights are held as their *radiated phasors* x_{i,n} = e^{j(theta_{i,n} - beta rho_{i,n})}:
theta is the Lorentzian phase of q = 0.5 (j + e^{j theta}) / sqrt(N_e), and the feed's phase
e^{-j beta rho} is folded in, so that the beam focused at p has x_{i,n} = [a(p)]_{i N_e + n} (the
chapter's theta = angle(a) + beta rho, Sec. 3.1). The effective coefficient of element (i, n) is
then

    c_{i,n} = e^{-alpha rho_n} e^{-j beta rho_n} q_{i,n} = (e^{-alpha rho_n} / (2 sqrt(N_e))) (x_{i,n} + d_n),

with the Lorentzian model a parameter (:data:`LORENTZIAN_MODELS`):

- ``"chapter"`` (default): d_n = 0, the constant part j e^{-j beta rho} of eq. (Hybrid Analog and
  Digital Config) dropped as in the chapter ("it does not affect the beamforming gain"), so one
  user with v = sqrt(P / N_m) 1 gets exactly the single link's SNR, P PL(r0) G_opt(1 W) g / sigma^2;
- ``"exact"``: d_n = j e^{-j beta rho_n}, the Lorentzian weight in full. Its constant part radiates
  too: a weak, unfocused beam that adds to every user's channel (and that a zero-forcing precoder,
  which knows it, cancels like any other).

The effective channel is [H]_{k,i} = lambda / (4 pi r0_k) sum_n conj(a_{k,i,n}) c_{i,n} (K x N_m),
the link matrix S = H V (s_kj: stream j at user k), and SINR_k = |s_kk|^2 / (sum_{j != k} |s_kj|^2 +
sigma^2). The RF power is sum_k ||v_k||^2 = P_b (with v = sqrt(P_b / N_m) 1 and a focused beam
this is the single link's G_opt). A fully digital array (each of the N elements its own RF chain,
no microstrips: no taper, no Lorentzian factor) has h_k^H F for an N x K precoder F (the upper
bound of :func:`nfsim.algorithms.fully_digital_bound`).

Numbers are the same on every machine (docs/architecture.md): complex arithmetic is written as
real and imaginary float64 parts in compiled kernels without fastmath, every sum runs in index
order, and the phasors come from fdlibm's sincospi on the phase in half-turns (exact reduction,
0.77 ulp), so |a|^2 = 1 to ~1e-16 and one user reproduces the single link to ~1e-15.
"""

from __future__ import annotations

import math
import types
from dataclasses import dataclass, field

import numba
import numpy as np

from .._validate import NfsimTypeError, NfsimValueError, check_choice, check_real, check_scalar, short_repr
from .dma import DMA, check_dma
from .fmath import cos as _cos, hypot as _hypot, log2 as _log2, sincospi as _sincospi, vatan2
from .phasor import cis2pi, reduce_cycles

__all__ = [
    "LORENTZIAN_MODELS",
    "MultiuserBeamformer",
    "UserChannels",
    "complex_matmul_into",
    "row_sinr_into",
    "effective_rows_into",
    "designs_sinr_into",
    "element_coefficients",
    "effective_channel",
    "multiuser_sinr",
    "digital_sinr",
    "sinr_from_link",
    "single_link_snr",
    "sum_se",
    "fdma_sum_se",
    "time_shared_sum_se",
]

LORENTZIAN_MODELS = ("chapter", "exact")
# ranges beyond this lose the phase in float64 squared distances (BurstChannel's bound)
_MAX_RANGE = 1e9
# |x|^2 of an element phasor may differ from 1 by rounding only
_UNIT_TOL = 1e-9
# rows (positions) effective_rows_into evaluates side by side
_ROW_BLOCK = 64


# --------------------------------------------------------------------------------------------------
# Kernels: complex numbers as (re, im) float64 parts, sums in index order, no fastmath
# --------------------------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _phasors_into(r, phi, x, h2, two_inv_lam, out_re, out_im):  # pragma: no cover - compiled by numba
    """out[k, i, n] = exp(-j 2 pi r_{k,i,n} / lambda), r_{k,i,n} the exact distance (eq. (Dist_approx), first line).

    r^2 - 2 r cos(phi) x_i + x_i^2 + h_n^2 is |p - e_{i,n}|^2 for p = [r cos phi, r sin phi, 0]
    (the expansion of nfsim.physics.channel); the phase 2 r_{k,i,n} / lambda in half-turns goes to
    sincospi, whose reduction is exact, so only the distance's own rounding reaches the phase.
    """
    nm = x.shape[0]
    ne = h2.shape[0]
    for k in range(r.shape[0]):
        rk = r[k]
        m2rc = -2.0 * rk * _cos(phi[k])
        for i in range(nm):
            xi = x[i]
            base = rk * rk + m2rc * xi + xi * xi
            for n in range(ne):
                d2 = base + h2[n]
                d = math.sqrt(d2 if d2 > 0.0 else 0.0)
                s, c = _sincospi(d * two_inv_lam)
                out_re[k, i, n] = c
                out_im[k, i, n] = -s


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _coefficients(x_re, x_im, gain, d_re, d_im, c_re, c_im):  # pragma: no cover - compiled by numba
    """c_{i,n} = gain_n (x_{i,n} + d_n): the effective coefficient of each element (module docstring)."""
    for i in range(x_re.shape[0]):
        for n in range(x_re.shape[1]):
            g = gain[n]
            c_re[i, n] = g * (x_re[i, n] + d_re[n])
            c_im[i, n] = g * (x_im[i, n] + d_im[n])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _effective_into(a_re, a_im, amp, c_re, c_im, h_re, h_im):  # pragma: no cover - compiled by numba
    """[H]_{k,i} = amp_k sum_n conj(a_{k,i,n}) c_{i,n}, the sum over n in index order."""
    for k in range(a_re.shape[0]):
        for i in range(a_re.shape[1]):
            sr = 0.0
            si = 0.0
            for n in range(a_re.shape[2]):
                ar = a_re[k, i, n]
                ai = a_im[k, i, n]
                cr = c_re[i, n]
                ci = c_im[i, n]
                # conj(a) c = (ar cr + ai ci) + j (ar ci - ai cr)
                sr += ar * cr + ai * ci
                si += ar * ci - ai * cr
            h_re[k, i] = amp[k] * sr
            h_im[k, i] = amp[k] * si


@numba.njit(cache=True, nogil=True, error_model="numpy")
def complex_matmul_into(a_re, a_im, b_re, b_im, o_re, o_im):  # pragma: no cover - compiled by numba
    """O = A B for complex A (p x q), B (q x s), the inner sum in index order."""
    for r in range(a_re.shape[0]):
        for c in range(b_re.shape[1]):
            sr = 0.0
            si = 0.0
            for t in range(a_re.shape[1]):
                ar = a_re[r, t]
                ai = a_im[r, t]
                br = b_re[t, c]
                bi = b_im[t, c]
                sr += ar * br - ai * bi
                si += ar * bi + ai * br
            o_re[r, c] = sr
            o_im[r, c] = si


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _digital_link_into(a_re, a_im, amp, f_re, f_im, o_re, o_im):  # pragma: no cover - compiled by numba
    """s_kj = amp_k sum_m conj(a_{k,m}) F_{m,j} for the N-element fully digital precoder F (N x K')."""
    for k in range(a_re.shape[0]):
        for j in range(f_re.shape[1]):
            sr = 0.0
            si = 0.0
            for m in range(a_re.shape[1]):
                ar = a_re[k, m]
                ai = a_im[k, m]
                fr = f_re[m, j]
                fi = f_im[m, j]
                sr += ar * fr + ai * fi
                si += ar * fi - ai * fr
            o_re[k, j] = amp[k] * sr
            o_im[k, j] = amp[k] * si


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _cross_into(a_re, a_im, b_re, b_im, w, o_re, o_im):  # pragma: no cover - compiled by numba
    """o_kj = sum_m w_m conj(a_{k,m}) b_{j,m}: a beam focused on b's point j seen from a's point k."""
    for k in range(a_re.shape[0]):
        for j in range(b_re.shape[0]):
            sr = 0.0
            si = 0.0
            for m in range(a_re.shape[1]):
                ar = a_re[k, m]
                ai = a_im[k, m]
                br = b_re[j, m]
                bi = b_im[j, m]
                sr += w[m] * (ar * br + ai * bi)
                si += w[m] * (ar * bi - ai * br)
            o_re[k, j] = sr
            o_im[k, j] = si


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sinr_into(s_re, s_im, noise, out):  # pragma: no cover - compiled by numba
    """SINR_k = |s_kk|^2 / (sum_{j != k} |s_kj|^2 + sigma^2), the interference summed over j in index order."""
    for k in range(s_re.shape[0]):
        interference = 0.0
        for j in range(s_re.shape[1]):
            if j != k:
                interference += s_re[k, j] * s_re[k, j] + s_im[k, j] * s_im[k, j]
        signal = s_re[k, k] * s_re[k, k] + s_im[k, k] * s_im[k, k]
        out[k] = signal / (interference + noise)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def effective_rows_into(r, phi, x, h2, inv_lam, lam, centre_offset, c_re, c_im, h_re, h_im):  # pragma: no cover
    """[H]_{m,i} = lambda / (4 pi r0_m) sum_n conj(a_{m,i,n}) c_{i,n} for many positions (r_m, phi_m) under one
    set of element coefficients c (:func:`element_coefficients`), without storing the phasors.

    a_{m,i,n} = exp(-j 2 pi d_{m,i,n} / lambda) with the exact distance of :func:`_phasors_into`, its phase
    reduced exactly and evaluated by :func:`nfsim.physics.phasor.cis2pi` (within 4e-12 of sincospi's; the
    same bits on every machine); r0_m = hypot(r_m, centre offset) by fdlibm's hypot. Each row's sum runs
    over n in index order; the innermost loop runs over a block of rows (independent sums, so it
    vectorises without reassociating any). The fast path of a simulated LDMA cell: one row per (TTI, user).
    """
    nm = x.shape[0]
    ne = h2.shape[0]
    rows = r.shape[0]
    four_pi = 4.0 * math.pi
    base = np.empty((nm, _ROW_BLOCK))
    amp = np.empty(_ROW_BLOCK)
    sr = np.empty(_ROW_BLOCK)
    si = np.empty(_ROW_BLOCK)
    for start in range(0, rows, _ROW_BLOCK):
        mb = min(_ROW_BLOCK, rows - start)
        for q in range(mb):
            rm = r[start + q]
            m2rc = -2.0 * rm * _cos(phi[start + q])
            amp[q] = lam / (four_pi * _hypot(rm, centre_offset))
            for i in range(nm):
                xi = x[i]
                base[i, q] = rm * rm + m2rc * xi + xi * xi
        for i in range(nm):
            bi = base[i]
            for q in range(mb):
                sr[q] = 0.0
                si[q] = 0.0
            for n in range(ne):
                hn = h2[n]
                cr = c_re[i, n]
                ci = c_im[i, n]
                for q in range(mb):
                    d2 = bi[q] + hn
                    d = math.sqrt(d2 if d2 > 0.0 else 0.0)
                    cs, sn = cis2pi(reduce_cycles(d * inv_lam))
                    # conj(a) c with a = cs - j sn: (cs cr - sn ci) + j (cs ci + sn cr)
                    sr[q] += cs * cr - sn * ci
                    si[q] += cs * ci + sn * cr
            for q in range(mb):
                h_re[start + q, i] = amp[q] * sr[q]
                h_im[start + q, i] = amp[q] * si[q]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def row_sinr_into(h_re, h_im, scale, v_re, v_im, cols, noise, out):  # pragma: no cover - compiled by numba
    """Row by row, the SINR of a receiver with effective channel ``scale[m] h[m]`` (1 x N_m) under precoder V.

    s_j = scale_m sum_i h_{m,i} V_{i,j} (the sum over i in index order, as :func:`complex_matmul_into`),
    out[m] = |s_c|^2 / (sum_{j != c} |s_j|^2 + sigma^2) with c = ``cols[m]``, the receiver's own stream
    (the interference in index order, as :func:`sinr_from_link`). One row per (TTI, user) of a run:
    many positions under one design, users that left the design's streams simply not among the rows.
    """
    n_streams = v_re.shape[1]
    row_re = np.empty((1, n_streams))
    row_im = np.empty((1, n_streams))
    s_re = np.empty(n_streams)
    s_im = np.empty(n_streams)
    for m in range(h_re.shape[0]):
        complex_matmul_into(h_re[m:m + 1], h_im[m:m + 1], v_re, v_im, row_re, row_im)
        for c in range(n_streams):
            s_re[c] = scale[m] * row_re[0, c]
            s_im[c] = scale[m] * row_im[0, c]
        own = cols[m]
        interference = 0.0
        for j in range(n_streams):
            if j != own:
                interference += s_re[j] * s_re[j] + s_im[j] * s_im[j]
        out[m] = (s_re[own] * s_re[own] + s_im[own] * s_im[own]) / (interference + noise)


@numba.njit(cache=True, nogil=True, error_model="numpy")
def designs_sinr_into(r, phi, offsets, x, h2, inv_lam, lam, centre_offset, c_re, c_im, v_re, v_im, cols, scale,
                      noise, out):  # pragma: no cover - compiled by numba
    """Rows ``offsets[d]:offsets[d + 1]`` under design d: :func:`effective_rows_into` with its coefficients
    ``c[d]``, then :func:`row_sinr_into` with its precoder ``v[d]`` (a design with fewer streams has zero
    columns: a zero stream adds exactly nothing to a sum). The SINRs of a simulated LDMA cell, every
    design of a run in one call."""
    nm = x.shape[0]
    for d in range(offsets.shape[0] - 1):
        a = offsets[d]
        b = offsets[d + 1]
        if b <= a:
            continue
        h_re = np.empty((b - a, nm))
        h_im = np.empty((b - a, nm))
        effective_rows_into(r[a:b], phi[a:b], x, h2, inv_lam, lam, centre_offset, c_re[d], c_im[d], h_re, h_im)
        row_sinr_into(h_re, h_im, scale[a:b], v_re[d], v_im[d], cols[a:b], noise, out[a:b])


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _log2_sum(values, weight):  # pragma: no cover - compiled by numba
    """weight sum_k log2(1 + values_k), in index order, by fdlibm's log2."""
    total = 0.0
    for k in range(values.shape[0]):
        total += _log2(1.0 + values[k])
    return weight * total


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _sum_sq(re, im):  # pragma: no cover - compiled by numba
    """sum |z|^2 over a 2-D complex array, row by row in index order."""
    total = 0.0
    for r in range(re.shape[0]):
        for c in range(re.shape[1]):
            total += re[r, c] * re[r, c] + im[r, c] * im[r, c]
    return total


def _parts(z: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The real and imaginary parts of a complex array as contiguous float64 copies (no arithmetic)."""
    z = np.asarray(z)
    return np.ascontiguousarray(z.real, dtype=np.float64), np.ascontiguousarray(z.imag, dtype=np.float64)


def _join(re: np.ndarray, im: np.ndarray) -> np.ndarray:
    """A complex128 array from its parts, assigned (no arithmetic)."""
    out = np.empty(re.shape, dtype=np.complex128)
    out.real = re
    out.imag = im
    return out


# --------------------------------------------------------------------------------------------------
# Validation
# --------------------------------------------------------------------------------------------------
def _users(r, phi, r_name: str = "r", phi_name: str = "phi") -> tuple[np.ndarray, np.ndarray]:
    """Polar positions of K users in front of the array: r in (0, 1e9] m, phi in (0, pi), one entry each."""
    r = check_real(r_name, r, gt=0.0, le=_MAX_RANGE)
    phi = check_real(phi_name, phi, gt=0.0, lt=math.pi)
    if r.ndim > 1 or phi.ndim > 1:
        raise NfsimValueError(f"'{r_name}' and '{phi_name}' must be one-dimensional, one entry per user "
                              f"(got shapes {r.shape} and {phi.shape})")
    r, phi = np.atleast_1d(r), np.atleast_1d(phi)
    if r.shape != phi.shape or r.size == 0:
        raise NfsimValueError(f"'{r_name}' and '{phi_name}' must hold one entry per user each, at least one "
                              f"(got {r.size} and {phi.size})")
    # copies: a plan makes its arrays read-only, never the caller's
    return np.array(r, dtype=np.float64, order="C"), np.array(phi, dtype=np.float64, order="C")


def _complex_matrix(name: str, value, shape: tuple | None = None, *, rows: int | None = None) -> np.ndarray:
    """A finite complex128 2-D array (optionally of a given shape, or a given number of rows)."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):
        raise NfsimTypeError(f"'{name}' must be a complex 2-D array (got {short_repr(value)})") from None
    if arr.dtype.kind not in "iufc":
        raise NfsimTypeError(f"'{name}' must be a complex 2-D array (got dtype {arr.dtype})")
    arr = arr.astype(np.complex128)
    if arr.ndim != 2 or (shape is not None and arr.shape != shape) or (rows is not None and arr.shape[0] != rows):
        want = f"shape {shape}" if shape is not None else (f"{rows} rows" if rows is not None else "2 dimensions")
        raise NfsimValueError(f"'{name}' must have {want} (got shape {arr.shape})")
    if not (np.isfinite(arr.real).all() and np.isfinite(arr.imag).all()):
        raise NfsimValueError(f"'{name}' must be finite (got a non-finite entry in an array with shape {arr.shape})")
    return arr


def _noise(noise) -> float:
    return check_scalar("noise", noise, gt=0.0)


# --------------------------------------------------------------------------------------------------
# The configuration of the transmitter
# --------------------------------------------------------------------------------------------------
@dataclass(frozen=True, eq=False)
class MultiuserBeamformer:
    """One set of DMA element weights and a digital precoder: x = P_m Q V s (module docstring).

    Parameters
    ----------
    element_phasors : complex array, shape (N_m, N_e)
        x_{i,n} = e^{j(theta_{i,n} - beta rho_{i,n})}, unit modulus: the radiated phase of element
        (i, n)'s tunable part (theta the Lorentzian phase, the feed's phase folded in).
    precoder : complex array, shape (N_m, K)
        V, column k the RF chains' weights for user k's stream; ``power`` is sum |V|^2.
    lorentzian : {"chapter", "exact"}
        The Lorentzian model the weights were designed for (:data:`LORENTZIAN_MODELS`); the SINR
        functions use it unless told otherwise.
    info : mapping, optional
        What the design reports (name, iterations, estimated sum SE...), read-only.

    The arrays are copied and made read-only; two instances compare equal only if they are the same.
    """

    element_phasors: np.ndarray
    precoder: np.ndarray
    lorentzian: str = "chapter"
    info: types.MappingProxyType = field(default_factory=dict)

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        x = _complex_matrix("element_phasors", self.element_phasors)
        xr, xi = _parts(x)
        if not np.all(np.abs(xr * xr + xi * xi - 1.0) <= _UNIT_TOL):
            bad = np.flatnonzero(~(np.abs(xr * xr + xi * xi - 1.0) <= _UNIT_TOL))[0]
            raise NfsimValueError(f"'element_phasors' must have unit modulus (got |x|^2 = "
                                  f"{float((xr * xr + xi * xi).flat[bad])!r} at flat index {int(bad)})")
        v = _complex_matrix("precoder", self.precoder, rows=x.shape[0])
        if v.shape[1] < 1:
            raise NfsimValueError(f"'precoder' must have at least one column (got shape {v.shape})")
        x.setflags(write=False)
        v.setflags(write=False)
        set_(self, "element_phasors", x)
        set_(self, "precoder", v)
        set_(self, "lorentzian", check_choice("lorentzian", self.lorentzian, LORENTZIAN_MODELS))
        if not isinstance(self.info, (dict, types.MappingProxyType)):
            raise NfsimTypeError(f"'info' must be a mapping (got {type(self.info).__name__})")
        set_(self, "info", types.MappingProxyType(dict(self.info)))

    @property
    def n_users(self) -> int:
        """K, the number of streams (columns of the precoder)."""
        return int(self.precoder.shape[1])

    @property
    def power(self) -> float:
        """sum_k ||v_k||^2, the RF power [W] (summed in index order)."""
        return float(_sum_sq(*_parts(self.precoder)))

    def lorentzian_phases(self, dma: DMA) -> np.ndarray:
        """theta_{i,n} in [0, 2 pi): the Lorentzian phases of q = 0.5 (j + e^{j theta}) / sqrt(N_e), shape (N_m, N_e).

        theta = angle(x) + beta rho (the chapter's focusing rule read backwards), by fdlibm's atan2
        and beta rho reduced in cycles.
        """
        check_dma(dma)
        xr, xi = _parts(self.element_phasors)
        _check_shape(dma, self)
        rho = np.arange(dma.n_elements) * dma.element_spacing
        cycles = rho * math.sqrt(dma.relative_permittivity) / dma.wavelength
        cycles = cycles - np.rint(cycles)  # exact: beta rho / (2 pi) reduced to [-1/2, 1/2]
        theta = vatan2(xi, xr) + 2.0 * math.pi * cycles[None, :]
        return np.mod(theta, 2.0 * math.pi)


def _check_shape(dma: DMA, bf: MultiuserBeamformer) -> None:
    want = (dma.n_microstrips, dma.n_elements)
    if bf.element_phasors.shape != want:
        raise NfsimValueError(f"'element_phasors' must have shape {want} for this DMA (got {bf.element_phasors.shape})")


def _element_terms(dma: DMA, lorentzian: str) -> tuple:
    """(taper, element gain, offset re, offset im) of the Lorentzian model, per element of a strip (read-only)."""
    key = (dma, lorentzian)
    terms = _TERMS.get(key)
    if terms is None:
        ne = dma.n_elements
        taper = np.ascontiguousarray(dma.amplitude_taper[:ne])
        gain = taper * (0.5 / math.sqrt(ne))
        d_re, d_im = np.zeros(ne), np.zeros(ne)
        if lorentzian == "exact":
            # j e^{-j beta rho} = sin(beta rho) + j cos(beta rho); beta rho / pi = 2 sqrt(eps_r) rho / lambda
            half_turns = (np.arange(ne) * dma.element_spacing) * (2.0 * math.sqrt(dma.relative_permittivity)
                                                                 / dma.wavelength)
            for n in range(ne):
                d_re[n], d_im[n] = _sincospi(float(half_turns[n]))
        for arr in (taper, gain, d_re, d_im):
            arr.setflags(write=False)
        if len(_TERMS) > 16:
            _TERMS.clear()
        terms = _TERMS[key] = (taper, gain, d_re, d_im)
    return terms


_TERMS: dict = {}
# per DMA, the phasors of recent positions (r, phi) -> (re, im), each (N_m, N_e): ~32 kB a position
_PHASOR_ROWS: dict = {}
_MEMO_ROWS = 64


def element_coefficients(dma: DMA, beamformer: "MultiuserBeamformer") -> tuple[np.ndarray, np.ndarray]:
    """(re, im) of c_{i,n} = e^{-alpha rho_n} / (2 sqrt(N_e)) (x_{i,n} + d_n), shape (N_m, N_e), of a design
    under its own Lorentzian model (module docstring): what :func:`effective_rows_into` takes."""
    check_dma(dma)
    if not isinstance(beamformer, MultiuserBeamformer):
        raise NfsimTypeError(f"'beamformer' must be an nfsim.MultiuserBeamformer (got {type(beamformer).__name__})")
    _check_shape(dma, beamformer)
    _, gain, d_re, d_im = _element_terms(dma, beamformer.lorentzian)
    x_re, x_im = _parts(beamformer.element_phasors)
    c_re, c_im = np.empty_like(x_re), np.empty_like(x_im)
    _coefficients(x_re, x_im, gain, d_re, d_im, c_re, c_im)
    return c_re, c_im


# --------------------------------------------------------------------------------------------------
# The channels of K users: a plan, built once per set of positions
# --------------------------------------------------------------------------------------------------
class UserChannels:
    """The downlink channels of K users at polar positions (r_k, phi_k): a plan for one array.

    Computes once the exact focusing phasors a_{k,i,n} = exp(-j 2 pi r_{k,i,n} / lambda), the
    path-loss amplitudes lambda / (4 pi r0_k) (r0_k from the array centre, as the simulator's DL
    SNR) and the element coefficients of the Lorentzian model; then evaluates effective channels,
    link matrices and SINRs of any number of beamformers. The arrays below are the documented fast
    path for designs (:mod:`nfsim.algorithms.beamformers`) and are read-only.

    Parameters
    ----------
    dma : DMA
    r, phi : array_like, shape (K,)
        Polar ranges [m] and azimuths [rad] in (0, pi) (in front of the array).
    lorentzian : {"chapter", "exact"}
        The Lorentzian model of the effective channels (module docstring).

    Attributes
    ----------
    phasor_re, phasor_im : ndarray, shape (K, N_m, N_e)
        Real and imaginary parts of a_{k,i,n}.
    amplitude : ndarray, shape (K,)
        lambda / (4 pi r0_k).
    element_gain : ndarray, shape (N_e,)
        e^{-alpha rho_n} / (2 sqrt(N_e)): the modulus factor of the element coefficient.
    offset_re, offset_im : ndarray, shape (N_e,)
        d_n: zero for ``"chapter"``, j e^{-j beta rho_n} for ``"exact"``.
    taper : ndarray, shape (N_e,)
        e^{-alpha rho_n}.
    """

    def __init__(self, dma: DMA, r, phi, *, lorentzian: str = "chapter") -> None:
        self.dma = check_dma(dma)
        self.r, self.phi = _users(r, phi)
        self.lorentzian = check_choice("lorentzian", lorentzian, LORENTZIAN_MODELS)
        k, nm, ne = self.r.size, dma.n_microstrips, dma.n_elements
        # r0 = hypot(r, z0 + (N_e - 1) d_e / 2), as DMA.r0_from_r (fdlibm's hypot, one user at a time)
        self.r0 = np.array([_hypot(float(rk), dma.centre_offset) for rk in self.r])
        self.amplitude = dma.wavelength / (4 * np.pi * self.r0)  # sqrt of nfsim.physics.link.path_loss
        self.phasor_re = np.empty((k, nm, ne))
        self.phasor_im = np.empty((k, nm, ne))
        # a user's phasors depend on its position only: those of recent positions are copied, not recomputed
        # (an LDMA cell redesigns at every estimate of any user; the others' foci have not moved)
        memo = _PHASOR_ROWS.setdefault(dma, {})
        keys = [(float(self.r[j]), float(self.phi[j])) for j in range(k)]
        rows = [memo.get(key) for key in keys]
        todo = [j for j in range(k) if rows[j] is None]
        if todo:
            idx = np.asarray(todo)
            re, im = np.empty((idx.size, nm, ne)), np.empty((idx.size, nm, ne))
            _phasors_into(np.ascontiguousarray(self.r[idx]), np.ascontiguousarray(self.phi[idx]),
                          np.ascontiguousarray(dma.strip_offsets),
                          np.ascontiguousarray(dma.element_heights * dma.element_heights), 2.0 / dma.wavelength,
                          re, im)
            if len(memo) + idx.size > _MEMO_ROWS:
                memo.clear()
            for a, j in enumerate(todo):
                rows[j] = memo[keys[j]] = (re[a], im[a])
        for j, (row_re, row_im) in enumerate(rows):
            self.phasor_re[j] = row_re
            self.phasor_im[j] = row_im
        self.taper, self.element_gain, self.offset_re, self.offset_im = _element_terms(dma, self.lorentzian)
        for arr in (self.r, self.phi, self.r0, self.amplitude, self.phasor_re, self.phasor_im):
            arr.setflags(write=False)

    @property
    def n_users(self) -> int:
        """K."""
        return int(self.r.size)

    def phasors(self) -> np.ndarray:
        """a_{k,i,n} as complex128, shape (K, N_m, N_e) (a copy)."""
        return _join(self.phasor_re, self.phasor_im)

    # -- effective channels ------------------------------------------------------------------------------
    def effective_parts(self, x_re: np.ndarray, x_im: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """The effective channel's (re, im) parts, shape (K, N_m), for element phasors given by parts.

        The fast path of :meth:`effective_channel` for designs that iterate: contiguous float64
        arrays of shape (N_m, N_e) are trusted (no unit-modulus check).
        """
        nm, ne = self.dma.n_microstrips, self.dma.n_elements
        c_re = np.empty((nm, ne))
        c_im = np.empty((nm, ne))
        _coefficients(x_re, x_im, self.element_gain, self.offset_re, self.offset_im, c_re, c_im)
        h_re = np.empty((self.n_users, nm))
        h_im = np.empty((self.n_users, nm))
        _effective_into(self.phasor_re, self.phasor_im, self.amplitude, c_re, c_im, h_re, h_im)
        return h_re, h_im

    def effective_channel(self, beamformer) -> np.ndarray:
        """[H]_{k,i} = lambda / (4 pi r0_k) sum_n conj(a_{k,i,n}) c_{i,n}, complex (K, N_m).

        ``beamformer`` is a :class:`MultiuserBeamformer` or its element phasors (N_m, N_e).
        """
        if isinstance(beamformer, MultiuserBeamformer):
            _check_shape(self.dma, beamformer)
            x = beamformer.element_phasors
        else:
            x = _complex_matrix("element_phasors", beamformer, (self.dma.n_microstrips, self.dma.n_elements))
        return _join(*self.effective_parts(*_parts(x)))

    def link_matrix(self, beamformer: MultiuserBeamformer) -> np.ndarray:
        """S = H V, complex (K, K'): s_kj is stream j's amplitude at user k (K' the precoder's columns)."""
        if not isinstance(beamformer, MultiuserBeamformer):
            raise NfsimTypeError(f"'beamformer' must be an nfsim.MultiuserBeamformer (got {type(beamformer).__name__})")
        _check_shape(self.dma, beamformer)
        h_re, h_im = self.effective_parts(*_parts(beamformer.element_phasors))
        v_re, v_im = _parts(beamformer.precoder)
        s_re = np.empty((self.n_users, v_re.shape[1]))
        s_im = np.empty_like(s_re)
        complex_matmul_into(h_re, h_im, v_re, v_im, s_re, s_im)
        return _join(s_re, s_im)

    def sinr(self, beamformer: MultiuserBeamformer, noise: float) -> np.ndarray:
        """SINR_k = |s_kk|^2 / (sum_{j != k} |s_kj|^2 + sigma^2), shape (K,); user k receives stream k."""
        noise = _noise(noise)
        if not isinstance(beamformer, MultiuserBeamformer):
            raise NfsimTypeError(f"'beamformer' must be an nfsim.MultiuserBeamformer (got {type(beamformer).__name__})")
        if beamformer.n_users != self.n_users:
            raise NfsimValueError(f"'beamformer' must carry one stream per user ({self.n_users}) "
                                  f"(got {beamformer.n_users})")
        return sinr_from_link(self.link_matrix(beamformer), noise)

    # -- the fully digital array -----------------------------------------------------------------------
    def digital_link_matrix(self, precoder) -> np.ndarray:
        """s_kj = h_k^H f_j for an N x K' fully digital precoder F (each element its own RF chain), complex (K, K').

        h_k = lambda / (4 pi r0_k) a(p_k), no microstrip (no taper, no Lorentzian factor).
        """
        f = _complex_matrix("precoder", precoder, rows=self.dma.n_total)
        f_re, f_im = _parts(f)
        k = self.n_users
        s_re = np.empty((k, f.shape[1]))
        s_im = np.empty_like(s_re)
        _digital_link_into(self.phasor_re.reshape(k, -1), self.phasor_im.reshape(k, -1), self.amplitude,
                           f_re, f_im, s_re, s_im)
        return _join(s_re, s_im)

    def digital_sinr(self, precoder, noise: float) -> np.ndarray:
        """The SINRs of a fully digital precoder F (N x K), shape (K,)."""
        noise = _noise(noise)
        s = self.digital_link_matrix(precoder)
        if s.shape[1] != self.n_users:
            raise NfsimValueError(f"'precoder' must carry one stream per user ({self.n_users}) (got {s.shape[1]})")
        return sinr_from_link(s, noise)

    # -- correlations between users -------------------------------------------------------------------
    def cross_correlation(self, other: "UserChannels", *, tapered: bool = True) -> np.ndarray:
        """o_kj = sum_m w_m conj(a_m(p_k)) a_m(q_j): a beam focused on ``other``'s point j seen at this plan's point k.

        w is the microstrip taper (``tapered=True``) or 1. |o_kj|^2 / (sum w)^2 is
        :func:`nfsim.relative_gain` of (p_k, q_j). Complex (K, K_other).
        """
        if not isinstance(other, UserChannels) or other.dma != self.dma:
            raise NfsimTypeError("'other' must be an nfsim.UserChannels of the same DMA "
                                 f"(got {type(other).__name__})")
        k, ko = self.n_users, other.n_users
        w = np.tile(self.taper if tapered else np.ones(self.dma.n_elements), self.dma.n_microstrips)
        o_re = np.empty((k, ko))
        o_im = np.empty((k, ko))
        _cross_into(self.phasor_re.reshape(k, -1), self.phasor_im.reshape(k, -1), other.phasor_re.reshape(ko, -1),
                    other.phasor_im.reshape(ko, -1), w, o_re, o_im)
        return _join(o_re, o_im)


# --------------------------------------------------------------------------------------------------
# One-shot functions
# --------------------------------------------------------------------------------------------------
def effective_channel(dma: DMA, beamformer, r, phi, *, lorentzian: str | None = None) -> np.ndarray:
    """The effective channel [H]_{k,i} (K x N_m) of users at (r_k, phi_k) (module docstring; Zhang et al. 2022).

    ``lorentzian`` None takes the beamformer's model (``"chapter"`` for bare element phasors).
    """
    model = lorentzian if lorentzian is not None else getattr(beamformer, "lorentzian", "chapter")
    return UserChannels(dma, r, phi, lorentzian=model).effective_channel(beamformer)


def multiuser_sinr(dma: DMA, beamformer: MultiuserBeamformer, r, phi, noise: float, *,
                   lorentzian: str | None = None) -> np.ndarray:
    """SINR_k of every user at its (true) position (r_k, phi_k), shape (K,) [linear].

    SINR_k = |h_k^H P_m Q v_k|^2 / (sum_{j != k} |h_k^H P_m Q v_j|^2 + sigma^2), ``noise`` = sigma^2 [W].
    ``lorentzian`` None evaluates with the model the beamformer was designed for.
    """
    if not isinstance(beamformer, MultiuserBeamformer):
        raise NfsimTypeError(f"'beamformer' must be an nfsim.MultiuserBeamformer (got {type(beamformer).__name__})")
    model = beamformer.lorentzian if lorentzian is None else lorentzian
    return UserChannels(dma, r, phi, lorentzian=model).sinr(beamformer, noise)


def digital_sinr(dma: DMA, precoder, r, phi, noise: float) -> np.ndarray:
    """SINR_k of a fully digital N x K precoder F (each element its own RF chain), shape (K,) [linear]."""
    return UserChannels(dma, r, phi).digital_sinr(precoder, noise)


def sinr_from_link(link, noise: float) -> np.ndarray:
    """SINR_k = |s_kk|^2 / (sum_{j != k} |s_kj|^2 + sigma^2) from a K x K link matrix S (stream j at user k)."""
    s = _complex_matrix("link", link)
    if s.shape[0] != s.shape[1]:
        raise NfsimValueError(f"'link' must be square, one stream per user (got shape {s.shape})")
    noise = _noise(noise)
    out = np.empty(s.shape[0])
    _sinr_into(*_parts(s), noise, out)
    return out


def single_link_snr(dma: DMA, r, phi, r_hat, phi_hat, *, power: float, noise: float) -> np.ndarray:
    """The single link's DL SNR of each user alone with a beam focused at its estimate, shape (K,) [linear].

    SNR_k = P_b PL(r0_k) G_opt(1 W) g_k / sigma^2 (Sec. 5; nfsim.sim.results, "DL SNR") with
    PL = (lambda / (4 pi r0_k))^2, G_opt(1 W) = 0.25 (sum w)^2 / N and g_k =
    |sum w a^H(p_k) a(p_hat_k)|^2 / (sum w)^2, i.e. P_b PL 0.25 |sum w conj(a) a_hat|^2 / (N sigma^2).
    """
    power = check_scalar("power", power, gt=0.0)
    noise = _noise(noise)
    true = UserChannels(dma, r, phi)
    est = UserChannels(dma, r_hat, phi_hat) if r_hat is not None else true
    if est.n_users != true.n_users:
        raise NfsimValueError(f"'r_hat' and 'phi_hat' must hold one entry per user ({true.n_users}) "
                              f"(got {est.n_users})")
    corr = true.cross_correlation(est)
    c_re, c_im = _parts(np.diagonal(corr))
    amp = true.amplitude
    return (power * (amp * amp) * 0.25 * (c_re * c_re + c_im * c_im)) / (dma.n_total * noise)


def _rates(name: str, values) -> np.ndarray:
    arr = check_real(name, values, ge=0.0)
    if arr.ndim > 1 or arr.size == 0:
        raise NfsimValueError(f"'{name}' must be one-dimensional with one entry per user, at least one "
                              f"(got shape {arr.shape})")
    return np.ascontiguousarray(np.atleast_1d(arr), dtype=np.float64)


def sum_se(sinr) -> float:
    """Sum spectral efficiency sum_k log2(1 + SINR_k) [bit/s/Hz] of users sharing the whole band."""
    s = _rates("sinr", sinr)
    return float(_log2_sum(s, 1.0))


def fdma_sum_se(snr) -> float:
    """FDMA's sum spectral efficiency sum_k (1/K) log2(1 + SNR_k) [bit/s/Hz].

    nfsim's cell (nfsim/sim/cell.py): each of K users gets 1/K of the band and of the power with its
    own beam, so its SNR is the single link's (:func:`single_link_snr`) and its rate is 1/K of it.
    """
    s = _rates("snr", snr)
    return float(_log2_sum(s, 1.0 / s.size))


def time_shared_sum_se(groups) -> float:
    """Sum SE when G groups of users take 1/G of the band (or air time) each: (1/G) sum_g sum_{k in g} log2(1 + SINR_k).

    Each group's SINRs are those of its own LDMA design on its share (power and noise scale
    together, so a share keeps the full band's SINRs). One group is LDMA, K groups of one are FDMA.
    """
    if isinstance(groups, (str, bytes)) or not hasattr(groups, "__len__") or len(groups) == 0:
        raise NfsimValueError(f"'groups' must be a non-empty sequence of SINR arrays (got {short_repr(groups)})")
    total = 0.0
    for g, sinr in enumerate(groups):
        total += _log2_sum(_rates(f"groups[{g}]", sinr), 1.0)
    return float(total / len(groups))
