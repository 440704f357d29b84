"""Exact near-field channel, focusing vectors and the DMA's hybrid beamformer (chapter Secs. 2-3.1).

Every function here is pure and vectorised: positions broadcast against each other and the
element axis (length N, flat index i N_e + n) comes last. :class:`BurstChannel` is the fast path
of :func:`channel` for the simulator's pilot bursts (LoS plus one scatterer, one compiled pass).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from .._validate import (NfsimTypeError, NfsimValueError, as_float_array, check_choice, check_int, check_real, check_rng,
                         check_scalar, short_repr)
from .dma import DMA, check_dma
from .fmath import fma, hypot as _hypot, sincos as _sincos_sc, vcos
from .phasor import cis2pi, phasors, reduce_cycles

__all__ = [
    "element_distances",
    "fresnel_distances",
    "focusing_vector",
    "los_channel",
    "scatterer_channel",
    "channel",
    "microstrip_propagation",
    "lorentzian_weight",
    "analog_weights",
    "hybrid_beamformer",
    "beamforming_gain",
    "optimal_gain",
    "relative_gain",
    "BurstChannel",
]

# Rows of (points x elements) processed at once by the correlation: ~32 MB of complex128.
_CHUNK_ELEMENTS = 2**21


def _points(r, phi, *, r_name="r", phi_name="phi"):
    r = check_real(r_name, r, gt=0.0)
    phi = check_real(phi_name, phi)
    return np.broadcast_arrays(r, phi)


def _squared_distances(dma: DMA, r: np.ndarray, phi: np.ndarray) -> np.ndarray:
    """|p - e_{i,n}|^2 for p = [r cos phi, r sin phi, 0], shape (..., N)."""
    x = dma.strip_offsets  # (Nm,)
    h2 = dma.element_heights**2  # (Ne,)
    r = r[..., None, None]
    c = vcos(phi)[..., None, None]
    # (r cos phi - x)^2 + r^2 sin^2 phi + h^2 = r^2 - 2 r cos(phi) x + x^2 + h^2
    d2 = (r * r - 2.0 * r * c * x[:, None] + (x * x)[:, None]) + h2
    # at an element (z0 in the UE plane's span) the expansion can round to -1e-22: no NaN from sqrt
    np.maximum(d2, 0.0, out=d2)
    return d2.reshape(d2.shape[:-2] + (dma.n_total,))


def element_distances(dma: DMA, r, phi) -> np.ndarray:
    """Exact distances r_{i,n} from a UE at polar (r, phi) to every element, eq. (Dist_approx) first line.

    Returns an array of shape ``broadcast(r, phi).shape + (N,)`` in metres.
    """
    check_dma(dma)
    r, phi = _points(r, phi)
    return np.sqrt(_squared_distances(dma, r, phi))


def fresnel_distances(dma: DMA, r, phi) -> np.ndarray:
    """The Fresnel approximation of r_{i,n}, eq. (Dist_approx) second line with the NOTES.md erratum.

    r + i_x^2 d_m^2 sin^2(phi) / (2r) - cos(phi) i_x d_m + n^2 d_e^2 / (2r) + z0 n d_e / r + z0^2 / (2r).
    """
    check_dma(dma)
    r, phi = _points(r, phi)
    x = dma.strip_offsets[:, None]
    n_de = (np.arange(dma.n_elements) * dma.element_spacing)[None, :]
    z0 = dma.height
    rr = r[..., None, None]
    c = np.cos(phi)[..., None, None]
    d = (
        rr
        + x**2 * (1.0 - c**2) / (2 * rr)
        - c * x
        + n_de**2 / (2 * rr)
        + z0 * n_de / rr
        + z0**2 / (2 * rr)
    )
    return d.reshape(d.shape[:-2] + (dma.n_total,))


def focusing_vector(dma: DMA, r, phi, *, approximation: str = "exact") -> np.ndarray:
    """The focusing vector [a(r, phi)]_{i N_e + n} = exp(-j 2 pi r_{i,n} / lambda), Sec. 2.2.

    ``approximation="fresnel"`` uses the Fresnel distances instead of the exact ones.
    """
    check_dma(dma)
    dist = _distances(dma, r, phi, approximation)
    return phasors(dist / dma.wavelength)


def _distances(dma, r, phi, approximation):
    if check_choice("approximation", approximation, ("exact", "fresnel")) == "exact":
        return element_distances(dma, r, phi)
    return fresnel_distances(dma, r, phi)


def los_channel(dma: DMA, r, phi) -> np.ndarray:
    """LoS channel with per-element path loss, eq. (LoS_TX_to_UE_channel): lambda/(4 pi r_{i,n}) e^{-jk r_{i,n}}."""
    check_dma(dma)
    dist = element_distances(dma, r, phi)
    return dma.wavelength / (4 * np.pi * dist) * phasors(dist / dma.wavelength)


def scatterer_channel(dma: DMA, r, phi, scatterer_r, scatterer_phi, *, rng: np.random.Generator) -> np.ndarray:
    """One NLoS term h_NLoS,l of eq. (TX_to_UE_channel) for a point scatterer in the UE plane.

    [h_NLoS]_{iN_e+n} = g lambda / (4 pi r_{l,i,n}) e^{-jk r_{l,i,n}} with
    g = e^{-jw} e^{-jk d_l} lambda / (4 pi d_l), w ~ U(-pi, pi) drawn from ``rng`` (one draw per
    scatterer position in the broadcast shape), d_l the UE-scatterer distance.
    """
    check_dma(dma)
    rng = check_rng("rng", rng)
    r, phi, sr, sphi = np.broadcast_arrays(
        check_real("r", r, gt=0.0),
        check_real("phi", phi),
        check_real("scatterer_r", scatterer_r, gt=0.0),
        check_real("scatterer_phi", scatterer_phi),
    )
    d = np.hypot(r * np.cos(phi) - sr * np.cos(sphi), r * np.sin(phi) - sr * np.sin(sphi))
    if np.any(d <= 0):
        raise NfsimValueError("'scatterer_r' must place the scatterer away from the UE (got distance 0)")
    w = rng.uniform(-np.pi, np.pi, size=d.shape)
    k, lam = dma.wavenumber, dma.wavelength
    g = np.exp(-1j * w) * np.exp(-1j * k * d) * lam / (4 * np.pi * d)
    return g[..., None] * los_channel(dma, sr, sphi)


def channel(dma: DMA, r, phi, scatterers=(), *, rng: np.random.Generator | None = None) -> np.ndarray:
    """Full channel h = h_LoS + sum_l h_NLoS,l, eq. (TX_to_UE_channel), for one UE position.

    ``scatterers`` is a sequence of (r_l, phi_l) polar positions in the UE plane; ``rng`` draws
    their random reflection phases and is required when there are scatterers.
    """
    check_dma(dma)
    h = los_channel(dma, r, phi)
    for sr, sphi in _scatterer_pairs(scatterers):
        if rng is None:
            raise NfsimValueError("'rng' must be a numpy.random.Generator when scatterers are given (got None)")
        h = h + scatterer_channel(dma, r, phi, sr, sphi, rng=rng)
    return h


def _scatterer_pairs(scatterers) -> list:
    """The (r_l, phi_l) pairs of :func:`channel`, refused by name unless a sequence of number pairs."""
    if isinstance(scatterers, (str, bytes)):
        raise NfsimTypeError(f"'scatterers' must be a sequence of (r, phi) pairs (got {scatterers!r})")
    try:
        pairs = [tuple(item) for item in scatterers]
    except TypeError:
        raise NfsimTypeError(f"'scatterers' must be a sequence of (r, phi) pairs (got {scatterers!r})") from None
    for item in pairs:
        if len(item) != 2:
            raise NfsimValueError(f"'scatterers' must hold (r, phi) pairs (got {item!r})")
    return pairs


def microstrip_propagation(dma: DMA, *, lossy: bool = True) -> np.ndarray:
    """Diagonal of P_m, eq. (P_matrix): exp(-(alpha + j beta) rho_{i,n}); alpha = 0 when ``lossy=False``.

    P_m is diagonal, so its N entries are returned as a vector (``np.diag`` gives the matrix).
    """
    check_dma(dma)
    alpha = dma.attenuation if lossy else 0.0
    return np.exp(-(alpha + 1j * dma.microstrip_wavenumber) * dma.feed_distance)


def lorentzian_weight(theta, n_elements: int | None = None) -> np.ndarray:
    """A member of the Lorentzian-constrained set Q = {0.5 (j + e^{j theta}) / sqrt(N_e)}, eq. (Q_matrix).

    Without ``n_elements`` the 1/sqrt(N_e) transmit normalisation is left out (reception, Sec. 4.2).
    """
    theta = check_real("theta", theta)
    if n_elements is not None:
        n_elements = check_int("n_elements", n_elements, ge=1)
    q = 0.5 * (1j + np.exp(1j * theta))
    return q if n_elements is None else q / np.sqrt(n_elements)


def analog_weights(dma: DMA, r, phi) -> np.ndarray:
    """Optimal Lorentzian analog weights q_{i,n} = 0.5 (j + e^{j(angle a_{i,n} + beta rho_{i,n})}) / sqrt(N_e), Sec. 3.1."""
    check_dma(dma)
    a = focusing_vector(dma, r, phi)
    theta = np.angle(a) + dma.microstrip_wavenumber * dma.feed_distance
    return lorentzian_weight(theta, dma.n_elements)


def hybrid_beamformer(dma: DMA, r, phi, *, power: float = 1.0) -> np.ndarray:
    """The transmitted beamformer Qbar v = P_m Q v focused at (r, phi), eq. (Hybrid Analog and Digital Config).

    v = sqrt(P_b / N_m) 1 (the optimal digital weights), so for a lossless DMA the result equals
    0.5 sqrt(P_b / N) (a(r, phi) + j e^{-j beta rho}); losses taper it by exp(-alpha rho).
    """
    check_dma(dma)
    power = check_scalar("power", power, gt=0.0)
    q = analog_weights(dma, r, phi)
    v = np.sqrt(power / dma.n_microstrips)
    return microstrip_propagation(dma) * q * v


def beamforming_gain(dma: DMA, beamformer, r, phi) -> np.ndarray:
    """G = |a^H(r, phi) x|^2 for a transmitted vector x (Sec. 3.1), broadcasting over positions."""
    check_dma(dma)
    x = _complex_vector("beamformer", beamformer, dma.n_total)
    a = focusing_vector(dma, r, phi)
    return np.abs(np.sum(np.conj(a) * x, axis=-1)) ** 2


def _complex_vector(name: str, value, n: int) -> np.ndarray:
    """A finite real or complex array whose last axis has the N elements."""
    try:
        arr = np.asarray(value)
    except (TypeError, ValueError):  # ragged nesting
        raise NfsimTypeError(f"'{name}' must be a complex array with {n} elements on its last axis (got {value!r})") from None
    if arr.dtype.kind == "c":
        if not (np.isfinite(arr.real).all() and np.isfinite(arr.imag).all()):
            raise NfsimValueError(f"'{name}' must be finite (got a non-finite entry in an array with shape {arr.shape})")
    else:
        arr = check_real(name, as_float_array(name, value))
    if arr.ndim == 0 or arr.shape[-1] != n:
        raise NfsimValueError(f"'{name}' must have {n} elements on its last axis (got shape {arr.shape})")
    return arr


def optimal_gain(dma: DMA, *, power: float = 1.0) -> float:
    """G_opt = 0.25 (P_b / N) (sum_n e^{-alpha rho})^2; lossless: 0.25 P_b N_m N_e (Sec. 3.1)."""
    check_dma(dma)
    power = check_scalar("power", power, gt=0.0)
    total = float(np.sum(dma.amplitude_taper))
    return 0.25 * power / dma.n_total * (total * total)


def relative_gain(dma: DMA, r, phi, r_hat, phi_hat) -> np.ndarray:
    """Exact relative beamforming gain G_{r_hat,phi_hat} / G_opt = |a^H(r,phi) a(r_hat,phi_hat)|^2 / N^2 (Sec. 3.1).

    True positions (r, phi) and focus points (r_hat, phi_hat) broadcast against each other, so
    many UE positions can be tested against many beams in one call (e.g. ``r[:, None]`` against
    ``r_hat[None, :]``). With microstrip losses the correlation is tapered by exp(-alpha rho) and
    normalised by G_opt(alpha) (Sec. 3.2): |sum w a* a_hat|^2 / (sum w)^2. Values lie in [0, 1].
    """
    check_dma(dma)
    r, phi, r_hat, phi_hat = np.broadcast_arrays(
        check_real("r", r, gt=0.0),
        check_real("phi", phi),
        check_real("r_hat", r_hat, gt=0.0),
        check_real("phi_hat", phi_hat),
    )
    shape = r.shape
    flat = [np.ravel(v) for v in (r, phi, r_hat, phi_hat)]
    out = np.empty(flat[0].size)
    weights = dma.amplitude_taper if dma.attenuation > 0 else None
    norm = dma.n_total if weights is None else float(np.sum(weights))
    step = max(1, _CHUNK_ELEMENTS // dma.n_total)
    k = dma.wavenumber
    for start in range(0, out.size, step):
        sl = slice(start, start + step)
        # float64 distances of ~50 m differ with ~1e-14 m error: phases good to ~1e-11 rad.
        dtrue = np.sqrt(_squared_distances(dma, flat[0][sl], flat[1][sl]))
        dbeam = np.sqrt(_squared_distances(dma, flat[2][sl], flat[3][sl]))
        terms = np.exp(1j * (k * (dtrue - dbeam)))
        if weights is not None:
            terms *= weights
        out[sl] = np.abs(terms.sum(axis=-1)) ** 2
    return np.minimum(out / norm**2, 1.0).reshape(shape)


# --------------------------------------------------------------------------------------------------
# The burst channel of one simulated slot: h_LoS + one scatterer, in one compiled pass
# --------------------------------------------------------------------------------------------------
@numba.njit(cache=True, nogil=True, error_model="numpy")
def _burst_into(r, phi, sr, sphi, w, los_amp, x, h2, lam, out):  # pragma: no cover - compiled by numba
    """out = los_amp h_LoS(r, phi) + g h_LoS(sr, sphi), g = e^{-jw} e^{-jk d} lambda / (4 pi d), in one pass.

    Returns d, the UE-scatterer distance (the caller refuses d = 0: ``out`` is then not used).
    Per element and position: the exact distance (as :func:`los_channel`), the phasor
    polynomial of :func:`nfsim.physics.phasor.phasors` and lambda / (4 pi d). No fastmath.
    """
    sp, cp = _sincos_sc(phi)
    sq, cq = _sincos_sc(sphi)
    d = _hypot(r * cp - sr * cq, r * sp - sr * sq)
    c4 = lam / (4 * np.pi)
    a = c4 / d
    inv_lam = 1.0 / lam
    # e^{-jw} e^{-jk d}: w / (2 pi) is in [-1/2, 1/2] cycles, k d = 2 pi d / lambda
    gw_r, gw_i = cis2pi(w * (0.5 / np.pi))
    gd_r, gd_i = cis2pi(reduce_cycles(d * inv_lam))
    g_r = a * fma(gw_r, gd_r, -(gw_i * gd_i))  # (gw_r - j gw_i)(gd_r - j gd_i) = (gw_r gd_r - gw_i gd_i) - j (...)
    g_i = -a * fma(gw_r, gd_i, gw_i * gd_r)
    cu_amp = los_amp * c4
    ne = h2.shape[0]
    for i in range(x.shape[0]):
        xi = x[i]
        base = fma(r, r, fma(-2.0 * r * cp, xi, xi * xi))
        base_s = fma(sr, sr, fma(-2.0 * sr * cq, xi, xi * xi))
        for n in range(ne):
            du = math.sqrt(base + h2[n])
            ds = math.sqrt(base_s + h2[n])
            ru, iu = cis2pi(reduce_cycles(du * inv_lam))
            au = cu_amp / du
            rs, is_ = cis2pi(reduce_cycles(ds * inv_lam))
            as_ = c4 / ds
            # e^{-j 2 pi c} = re - j im; g (rs - j is) as_
            gr = as_ * fma(g_r, rs, g_i * is_)
            gi = as_ * fma(g_i, rs, -(g_r * is_))
            out[i * ne + n] = complex(fma(au, ru, gr), fma(-au, iu, gi))
    return d


class BurstChannel:
    """The UL channel of one pilot burst, h = a h_LoS(r, phi) + h_NLoS(scatterer): a plan for one array.

    The same as ``channel(dma, r, phi, [scatterer], rng=rng)`` (``los_amplitude`` None) or
    ``los_amplitude * los_channel(...) + scatterer_channel(...)``, with the same single draw from
    ``rng`` (the reflection phase w), fused in one compiled pass (fastmath; within ~1e-11 of
    :func:`channel`, tests/test_channel.py). The array is checked once, when the plan is built;
    each call checks its scalars cheaply.

    Examples
    --------
    >>> import numpy as np, nfsim
    >>> dma = nfsim.DMA()
    >>> burst = nfsim.BurstChannel(dma)
    >>> h = burst(10.0, 1.2, (10.5, 1.1), rng=np.random.default_rng(1))
    >>> ref = nfsim.channel(dma, 10.0, 1.2, [(10.5, 1.1)], rng=np.random.default_rng(1))
    >>> bool(np.max(np.abs(h - ref)) < 1e-10 * np.max(np.abs(ref)))
    True
    """

    def __init__(self, dma: DMA) -> None:
        self.dma = check_dma(dma)
        self._x, self._h2 = dma.strip_offsets, dma.element_heights**2

    def __call__(self, r: float, phi: float, scatterer: tuple[float, float], *, rng: np.random.Generator,
                 los_amplitude: float | None = None) -> np.ndarray:
        """The burst channel (N,) for the UE at polar (r, phi) and one scatterer at polar ``scatterer``.

        ``los_amplitude`` scales the LoS term (e.g. a blockage loss); None leaves it whole.
        """
        try:
            r, phi, sr, sphi = float(r), float(phi), float(scatterer[0]), float(scatterer[1])
            amp = 1.0 if los_amplitude is None else float(los_amplitude)
        except (TypeError, ValueError, IndexError):
            raise NfsimTypeError(f"'r', 'phi', 'scatterer' and 'los_amplitude' must be real numbers and a (r, phi) pair "
                                 f"(got {short_repr(r)}, {short_repr(phi)}, {short_repr(scatterer)}, "
                                 f"{short_repr(los_amplitude)})") from None
        # ranges up to 1e9 m (LinkConfig's bound): beyond, float64 squared distances lose the phase
        if not (0.0 < r <= 1e9 and 0.0 < sr <= 1e9 and math.isfinite(phi + sphi) and 0.0 <= amp < math.inf):
            raise NfsimValueError(f"'r' and 'scatterer' must be finite with ranges in (0, 1e9] m and 'los_amplitude' "
                                  f">= 0 (got r = {r!r}, phi = {phi!r}, scatterer = ({sr!r}, {sphi!r}), amplitude {amp!r})")
        check_rng("rng", rng)
        return self.trusted(r, phi, sr, sphi, rng, amp)

    def trusted(self, r: float, phi: float, sr: float, sphi: float, rng: np.random.Generator,
                amp: float = 1.0) -> np.ndarray:
        """:meth:`__call__` for floats within its bounds (the simulator's burst: a validated track and a
        scatterer drawn in front of the array), LoS amplitude ``amp``; still refuses a scatterer on the UE."""
        w = rng.uniform(-np.pi, np.pi)  # the draw of scatterer_channel (one draw, refused or not)
        out = np.empty(self.dma.n_total, dtype=np.complex128)
        d = _burst_into(r, phi, sr, sphi, w, amp, self._x, self._h2, self.dma.wavelength, out)
        if not d > 0:
            raise NfsimValueError("'scatterer_r' must place the scatterer away from the UE (got distance 0)")
        return out
