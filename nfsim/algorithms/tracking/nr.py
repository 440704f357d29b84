"""The schemes ``nr`` and ``nr_near``: 5G NR beam management (P-1 SSB sweep, P-2 CSI-RS refinement, beam-failure recovery).

What a 5G NR base station does today, in the simulator's frame, power, noise and tracks, so that
every study can put it beside Algorithm 2 (the chapter's question (i)):

- **P-1, SSB beam sweep** (TS 38.213 Sec. 4.1; TS 38.331 ``ssb-PeriodicityServingCell``): every
  ``ssb_periodicity_ms`` the BS transmits ``ssb_beams`` (L) SSBs, 4 OFDM symbols each at the SSB
  subcarrier spacing, one analog reconfiguration of the DMA per beam, on a codebook of
  plane-wave beams (:func:`ssb_codebook`): a 2-D grid uniform in the direction cosines (u_x, u_z)
  over the field of view the UE plane presents (azimuth +-``coverage_half_azimuth_rad``, ranges
  ``coverage_min_range_m`` to ``coverage_max_range_m``). The UE measures each SSB's RSRP (its
  SSS, 127 REs, coherently averaged, at the link's DL SNR) and reports the best index after
  ``report_delay_ms``, layer-3 filtered by the BS (``filter_coefficient``); the filtered best
  becomes the anchor of P-2. The data beam is the latest P-2 choice; the SSB's own (wide) beam
  serves only while there is none (before the first P-2, after a recovery, with P-2 off).
- **P-2, CSI-RS refinement** (TS 38.214 Sec. 5.1.6.1.2, a resource set with ``repetition`` off):
  right after every SSB report and recovery, and every ``csi_rs_periodicity_slots`` slots (TS
  38.331 ``CSI-ResourcePeriodicityAndOffset``), up to ``csi_rs_resources`` 1-symbol CSI-RS beams
  on a grid tiling the anchor SSB's cell (:func:`refinement_split`); the
  UE reports the best after the report delay and the BS serves it. ``nr``: far-field (plane-wave)
  beams; ``nr_near``: beams *focused* on the UE-plane point of each of those directions, i.e. a
  polar (angle and range) refinement: what an NR vendor would add for the near field.
- **Beam-failure detection and recovery** (TS 38.213 Sec. 6, TS 38.321 Sec. 5.17):
  :class:`~nfsim.algorithms.tracking.protocol.BeamFailureDetection` on the serving beam (its
  periodic CSI-RS is the BFD-RS, so the indication period is max(2 ms, its period)); after
  ``beam_failure_instance_max_count`` instances within ``beam_failure_detection_timer`` periods the
  UE recovers by contention-free RACH on the best other SSB of its latest (filtered) measurement, taking
  ``recovery_time_ms`` (no DL data meanwhile: counted as overhead).

Why the SSB beams are wide. On the chapter's 10 x 200 array a full-aperture plane wave is 2/N_m =
0.2 wide in u_x but 2/N_e = 0.01 in u_z, while the UE plane spans u_z from -0.6 (2 m) to -0.003
(500 m): 64 beams from full-length strips leave their worst points 23 to 45 dB below G_opt
whatever the split (computed by :func:`ssb_codebook` with ``ssb_active_elements = N_e``). Real SSB codebooks are
wider than data beams; a DMA widens a beam by switching elements off (a Lorentzian weight is
zero at theta = -pi/2, :func:`nfsim.physics.aperture_mask`). By default (``ssb_active_elements =
0``) each SSB beam uses the middle n elements of the middle m strips with its first nulls one
step away (n = lambda / (d_e Delta u_z), m = lambda / (d_m Delta u_x), at most N_e and N_m).
The grid has an odd number of columns, so that one is centred on broadside (where the studies'
tracks run), and is otherwise the most square grid of at most L beams: 9 x 7 = 63 for L = 64
(``ssb-PositionsInBurst`` sends 63). With 8 x 8 broadside is a column border: the report flips
between two beams and P-2 sits half a step off (measured, 3 seeds of 0.5 s at 200 m: ``nr``
mean gain 0.73 with 8 x 8, 0.77 with 9 x 7). The split with the best far-field worst case (64 x
1, full-length single strips) resolves elevation finely but its 1 m strips are themselves in
their near field at short range, and the near-field refinement then starts from the wrong range
(``nr_near`` mean gain 0.006 at r0 = 5 m with 64 x 1, 0.69 with 8 x 8).
Data and CSI-RS beams always use the full aperture.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, fields

import numpy as np

from ..._fastinit import fast_init
from ..._validate import NfsimValueError, check_enumerated, check_int, check_scalar
from ...physics import DMA, array_centre_height, direction_cosines
from ...physics.far_field import plane_point_trusted
from ...physics.fmath import hypot as _hypot, pow as _pow, sin as _sin, vcos, vhypot, vsin
from .protocol import BeamFailureDetection, BeamSweep, Decision, FixedFocus, PlaneWave
from .registry import register_scheme

__all__ = ["NRParams", "NRPolicy", "Codebook", "ssb_codebook", "refinement_directions", "quantisation_gain",
           "refinement_split", "SSB_PERIODICITIES_MS", "SSB_BEAMS", "SSB_SUBCARRIER_SPACINGS_KHZ", "CSI_RS_PERIODICITIES_SLOTS",
           "BFI_MAX_COUNTS", "BFD_TIMERS", "FILTER_COEFFICIENTS", "ENUMERATED_NAMES"]

# the allowed values of each 3GPP field (the clause is in the NRParams docstring)
SSB_PERIODICITIES_MS = (5, 10, 20, 40, 80, 160)
SSB_BEAMS = (4, 8, 64)
SSB_SUBCARRIER_SPACINGS_KHZ = (120, 240)
CSI_RS_PERIODICITIES_SLOTS = (4, 5, 8, 10, 16, 20, 32, 40, 64, 80, 160, 320, 640)
BFI_MAX_COUNTS = (1, 2, 3, 4, 5, 6, 8, 10)
BFD_TIMERS = (1, 2, 3, 4, 5, 6, 8, 10)
FILTER_COEFFICIENTS = (0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 13, 15, 17, 19)
SSB_SYMBOLS = 4  # PSS, PBCH, SSS, PBCH (TS 38.211 Sec. 7.4.3.1)
_EDGE = 0.999  # the largest |(u_x, u_z)| a refinement direction may have
SSS_RESOURCE_ELEMENTS = 127  # the SSS sequence length (TS 38.211 Sec. 7.4.2.3): what SS-RSRP averages over


# the fields TS 38.331 defines as an ENUMERATED (or a CHOICE) of named values: (name prefix, ASN.1 field); each
# value may be given by its 3GPP name (fc4, ms20, n3, pbfd4, slots40, kHz120) or by its number alone
ENUMERATED_NAMES = {
    "ssb_periodicity_ms": ("ms", "ssb-PeriodicityServingCell"),
    "subcarrier_spacing_khz": ("kHz", "SubcarrierSpacing"),
    "csi_rs_periodicity_slots": ("slots", "CSI-ResourcePeriodicityAndOffset"),
    "beam_failure_instance_max_count": ("n", "beamFailureInstanceMaxCount"),
    "beam_failure_detection_timer": ("pbfd", "beamFailureDetectionTimer"),
    "filter_coefficient": ("fc", "FilterCoefficient"),
}


def _allowed(name: str, value, allowed: tuple, default: int | None = None) -> int:
    """One 3GPP-enumerated field of :class:`NRParams`, as its number (:func:`check_enumerated`)."""
    prefix, field = ENUMERATED_NAMES.get(name, (None, None))
    return check_enumerated(name, value, allowed, prefix=prefix, field=field, default=default)


@dataclass(frozen=True)
class NRParams:
    """The parameters of ``nr`` and ``nr_near`` (module docstring), named after their 3GPP fields.

    A field TS 38.331 defines as named values (:data:`ENUMERATED_NAMES`) takes its number or its
    3GPP name: ``filter_coefficient = 4`` or ``"fc4"``, ``ssb_periodicity_ms = 20`` or ``"ms20"``,
    ``csi_rs_periodicity_slots = "slots40"``, ``beam_failure_instance_max_count = "n3"``,
    ``beam_failure_detection_timer = "pbfd4"``, ``subcarrier_spacing_khz = "kHz120"``; the field
    holds the number.

    ssb_periodicity_ms : {5, 10, 20, 40, 80, 160}
        ``ssb-PeriodicityServingCell`` (TS 38.331 ServingCellConfigCommon); 20 ms, the value a UE
        assumes at initial access (TS 38.213 Sec. 4.1).
    ssb_beams : {4, 8, 64}
        L_max, SSBs per half frame (TS 38.213 Sec. 4.1); 64, the FR2 maximum (30 GHz is FR2; 4 and
        8 are the FR1 values, kept for smaller codebooks). The codebook sends rows x columns <= L
        of them (``ssb-PositionsInBurst``, TS 38.331): 63 = 9 x 7 for L = 64.
    subcarrier_spacing_khz : {120, 240}
        The SSB subcarrier spacing in FR2 (TS 38.213 Sec. 4.1 cases D and E); 120 kHz. Sets the OFDM
        symbol (1 ms / (14 * 2^mu)) and the slot (1 ms / 2^mu).
    ssb_rows, ssb_active_elements : int
        The codebook's elevation rows (columns: L // rows; 0: the most square grid with an odd
        number of columns, so that one column is centred on broadside: 9 x 7 for L = 64) and the elements per strip each SSB beam uses (0: sized to the row step, module
        docstring; N_e: full-length strips). The strips each beam uses are sized to the column
        step likewise (all N_m when the step is narrower than the array's beam).
    coverage_min_range_m, coverage_max_range_m, coverage_half_azimuth_rad : float
        The UE-plane region the SSB codebook covers (2 m, 500 m, pi/3: the azimuths of
        :class:`nfsim.sim.cell.CellConfig`'s 120-degree layout and beyond the study's 400 m).
    csi_rs_resources, csi_rs_rows : int
        The P-2 CSI-RS beams tiling the best SSB beam's cell (at most 32; at most 64,
        ``nrofResources`` of an NZP-CSI-RS-ResourceSet; 0 disables P-2) and their rows (columns:
        resources // rows; 0: :func:`refinement_split`, 10 x 3 = 30 here).
    csi_rs_periodicity_slots : {4, 5, 8, 10, 16, 20, 32, 40, 64, 80, 160, 320, 640}
        ``CSI-ResourcePeriodicityAndOffset`` (TS 38.331); 40 slots (5 ms at 120 kHz).
    csi_rs_resource_elements : int
        REs a CSI-RS beam's RSRP averages over (48: one port at density 1 over 48 RBs).
    report_delay_ms : float
        From the end of a sweep to the BS serving the reported beam (L1-RSRP report on PUCCH and
        the beam switch; 2 ms: "a few ms").
    ssb_hysteresis_db : float
        The BS moves P-2 to another SSB only if its filtered RSRP exceeds the refined SSB's by this
        much (a vendor choice, not a 3GPP field; 0 dB: the filtered best). Measured on seeds 0-3
        (disjoint from the studies' tracks), 0.5 s at 10 m/s: with the layer-3 filter a hysteresis
        adds nothing at 400 m (nr mean gain 0.803 with 0, 1 or 3 dB) and costs nr_near at 5 m
        (0.64 with 0 dB, 0.63 with 1 dB, 0.59 with 3 dB); the filter itself is what keeps the
        anchor at 400 m, where an SSB's SNR per RE is about -10 dB (0.65 and 4.5 recoveries per
        0.5 s unfiltered, 0.80 and none with fc4).
    filter_coefficient : {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 11, 13, 15, 17, 19}
        Layer-3 filtering of the SS-RSRP reports, F_n = (1 - a) F_{n-1} + a M_n with a = 2^(-k/4)
        (TS 38.331 ``FilterCoefficient`` ENUMERATED {fc0, ..., fc9, fc11, fc13, fc15, fc17, fc19},
        TS 38.331 Sec. 5.5.3.2); fc4 (a = 1/2), the
        default of ``quantityConfig``; fc0 uses each report alone. The anchor and the recovery
        candidate are chosen on the filtered values.
    beam_failure_instance_max_count : {1, 2, 3, 4, 5, 6, 8, 10}
        ``beamFailureInstanceMaxCount`` (TS 38.331 RadioLinkMonitoringConfig, TS 38.321 Sec. 5.17); 3.
    beam_failure_detection_timer : {1, 2, 3, 4, 5, 6, 8, 10}
        ``beamFailureDetectionTimer`` in Q_out,LR indication periods (pbfd1..pbfd10); 4.
    q_out_snr_db : float
        The SNR standing for Q_out,LR (TS 38.133 defines it as a 10 % hypothetical PDCCH BLER, not
        as an SNR): -8 dB, about where PDCCH at aggregation level 8 reaches 10 % BLER.
    recovery_time_ms : float
        Beam-failure recovery by contention-free RACH (preamble on the candidate SSB's occasion, the
        response within ``ra-ResponseWindow``): 5 ms.
    """

    ssb_periodicity_ms: int = 20
    ssb_beams: int = 64
    subcarrier_spacing_khz: int = 120
    ssb_rows: int = 0
    ssb_active_elements: int = 0
    coverage_min_range_m: float = 2.0
    coverage_max_range_m: float = 500.0
    coverage_half_azimuth_rad: float = math.pi / 3
    csi_rs_resources: int = 32
    csi_rs_rows: int = 0
    csi_rs_periodicity_slots: int = 40
    csi_rs_resource_elements: int = 48
    report_delay_ms: float = 2.0
    ssb_hysteresis_db: float = 0.0
    filter_coefficient: int = 4
    beam_failure_instance_max_count: int = 3
    beam_failure_detection_timer: int = 4
    q_out_snr_db: float = -8.0
    recovery_time_ms: float = 5.0

    def __post_init__(self) -> None:
        set_ = object.__setattr__
        defaults = {f.name: f.default for f in fields(self)}
        for name, allowed in (("ssb_periodicity_ms", SSB_PERIODICITIES_MS), ("ssb_beams", SSB_BEAMS),
                              ("subcarrier_spacing_khz", SSB_SUBCARRIER_SPACINGS_KHZ),
                              ("csi_rs_periodicity_slots", CSI_RS_PERIODICITIES_SLOTS),
                              ("beam_failure_instance_max_count", BFI_MAX_COUNTS),
                              ("beam_failure_detection_timer", BFD_TIMERS), ("filter_coefficient", FILTER_COEFFICIENTS)):
            set_(self, name, _allowed(name, getattr(self, name), allowed, defaults[name]))
        set_(self, "ssb_rows", check_int("ssb_rows", self.ssb_rows, ge=0, le=self.ssb_beams))
        set_(self, "ssb_active_elements", check_int("ssb_active_elements", self.ssb_active_elements, ge=0))
        lo = check_scalar("coverage_min_range_m", self.coverage_min_range_m, gt=0.0)
        hi = check_scalar("coverage_max_range_m", self.coverage_max_range_m, gt=0.0, le=1e6)
        if not hi > lo:
            raise NfsimValueError(f"'coverage_max_range_m' must be > coverage_min_range_m = {lo!r} (got {hi!r})")
        set_(self, "coverage_min_range_m", lo)
        set_(self, "coverage_max_range_m", hi)
        set_(self, "coverage_half_azimuth_rad",
             check_scalar("coverage_half_azimuth_rad", self.coverage_half_azimuth_rad, gt=0.0, lt=0.5 * math.pi))
        set_(self, "csi_rs_resources", check_int("csi_rs_resources", self.csi_rs_resources, ge=0, le=64))
        set_(self, "csi_rs_rows", check_int("csi_rs_rows", self.csi_rs_rows, ge=0, le=max(1, self.csi_rs_resources)))
        set_(self, "csi_rs_resource_elements", check_int("csi_rs_resource_elements", self.csi_rs_resource_elements,
                                                         ge=1, le=10**5))
        set_(self, "ssb_hysteresis_db", check_scalar("ssb_hysteresis_db", self.ssb_hysteresis_db, ge=0.0, le=60.0))
        for name in ("report_delay_ms", "recovery_time_ms"):
            set_(self, name, check_scalar(name, getattr(self, name), ge=0.0, le=1e4))
        set_(self, "q_out_snr_db", check_scalar("q_out_snr_db", self.q_out_snr_db, ge=-100.0, le=100.0))

    @property
    def symbol_time(self) -> float:
        """One OFDM symbol at the SSB subcarrier spacing [s] (normal CP, the slot's average)."""
        return self.slot_time / 14.0

    @property
    def slot_time(self) -> float:
        """One slot at the SSB subcarrier spacing [s]: 1 ms / 2^mu with 15 kHz * 2^mu the spacing."""
        return 1e-3 * 15.0 / self.subcarrier_spacing_khz


@dataclass(frozen=True)
class Codebook:
    """The SSB codebook: beam directions (``ux``, ``uz``, row-major: beam = row * cols + col; rows x cols <= L), the grid's
    steps ``dx``, ``dz``, its ``rows`` x ``cols``, the sub-aperture each beam uses (``active`` = (strips, elements))
    and ``worst_gain``, the smallest gain relative to G_opt that a UE in the field of view sees from
    its own cell's beam (far-field array factors at a cell corner)."""

    ux: np.ndarray
    uz: np.ndarray
    rows: int
    cols: int
    dx: float
    dz: float
    active: tuple
    worst_gain: float


def _line_gain(spacing_wl: float, du: float, weights: np.ndarray, norm: float) -> float:
    """|sum_n w_n e^{j 2 pi n s du}|^2 / norm^2: a uniform line's far-field power at offset du (s in wavelengths)."""
    n = np.arange(weights.size) - 0.5 * (weights.size - 1)
    phase = 2.0 * np.pi * spacing_wl * du * n
    re, im = float(np.sum(weights * vcos(phase))), float(np.sum(weights * vsin(phase)))
    return (re * re + im * im) / (norm * norm)


def _field_of_view(dma: DMA, p: NRParams) -> tuple[float, float, float]:
    """(x_max, uz_lo, uz_hi): |u_x| <= x_max and uz_lo <= u_z <= uz_hi over the covered UE-plane region."""
    zc = array_centre_height(dma)
    far = p.coverage_max_range_m
    x_max = _sin(p.coverage_half_azimuth_rad) * far / _hypot(far, zc)
    uz_lo = float(direction_cosines(dma, p.coverage_min_range_m, 0.5 * math.pi)[1])
    uz_hi = float(direction_cosines(dma, far, 0.5 * math.pi)[1])
    return x_max, uz_lo, uz_hi


def _sub_aperture(count: int, spacing: float, step: float, wavelength: float) -> int:
    """Elements of a line whose first null lies one codebook step away: n d step = lambda (at most ``count``)."""
    return int(min(count, max(1, round(wavelength / (spacing * step)))))


def _split_gain(dma: DMA, rows: int, cols: int, x_max: float, uz_extent: float, elements: int) -> tuple[float, tuple]:
    """Worst-case SSB gain (relative to G_opt) of a rows x cols split, and the (strips, elements) each beam uses."""
    dx, dz = 2 * x_max / cols, uz_extent / rows
    ne, nm = dma.n_elements, dma.n_microstrips
    strips = _sub_aperture(nm, dma.microstrip_spacing, dx, dma.wavelength)
    if elements == 0:
        elements = _sub_aperture(ne, dma.element_spacing, dz, dma.wavelength)
    elements = min(elements, ne)
    taper = dma.amplitude_taper[:ne]  # one strip's taper (every strip's is the same)
    on_z = np.zeros(ne)
    on_z[(ne - elements) // 2:(ne - elements) // 2 + elements] = 1.0
    gx = _line_gain(dma.microstrip_spacing / dma.wavelength, 0.5 * dx, np.ones(strips), nm)
    gz = _line_gain(dma.element_spacing / dma.wavelength, 0.5 * dz, taper * on_z, float(np.sum(taper)))
    return gx * gz, (strips, elements)


def ssb_codebook(dma: DMA, params: NRParams | None = None) -> Codebook:
    """The P-1 SSB codebook of the DMA (module docstring): L directions uniform in (u_x, u_z) over the field of view.

    Columns tile u_x in [-x_max, x_max], rows tile u_z over the covered ranges; each beam sits at
    its cell's centre. The worst-case gain is the product of the strips' and the elements' far-field
    array factors half a step off in each direction cosine (the separable far-field pattern of the
    planar array, the limit R -> inf of the exact gain; tests/test_nr.py checks it against
    :func:`nfsim.physics.far_field_gain` at a cell corner).
    """
    p = NRParams() if params is None else params
    x_max, uz_lo, uz_hi = _field_of_view(dma, p)
    extent = uz_hi - uz_lo
    if p.ssb_rows:
        rows, cols = p.ssb_rows, p.ssb_beams // p.ssb_rows
    else:  # an odd number of columns, so that one is centred on broadside; the most square such grid
        cols = max(c for c in range(1, p.ssb_beams + 1, 2) if c * c <= p.ssb_beams)
        rows = p.ssb_beams // cols
    gain, active = _split_gain(dma, rows, cols, x_max, extent, p.ssb_active_elements)
    if p.ssb_active_elements > dma.n_elements:
        raise NfsimValueError(f"'ssb_active_elements' must be <= n_elements = {dma.n_elements} "
                              f"(got {p.ssb_active_elements})")
    dx, dz = 2 * x_max / cols, extent / rows
    row, col = np.divmod(np.arange(rows * cols), cols)
    ux = -x_max + (col + 0.5) * dx
    uz = uz_lo + (row + 0.5) * dz
    norm = vhypot(ux, uz)
    ux, uz = ux * np.minimum(1.0, _EDGE / norm), uz * np.minimum(1.0, _EDGE / norm)  # see refinement_directions
    return Codebook(ux, uz, rows, cols, dx, dz, active, float(gain))


# (dma, params, near, beam times) -> {"ssb": the P-1 sweep, "csi": {SSB beam: its P-2 sweep}}: NRPolicy's sweeps
_SWEEPS: dict = {}


def refinement_directions(codebook: Codebook, beam: int, rows: int, cols: int) -> tuple[np.ndarray, np.ndarray]:
    """The P-2 CSI-RS directions: a rows x cols grid tiling SSB beam ``beam``'s cell (each at its sub-cell's centre)."""
    i, j = np.divmod(np.arange(rows * cols), cols)
    ux = codebook.ux[beam] + ((j + 0.5) / cols - 0.5) * codebook.dx
    uz = codebook.uz[beam] + ((i + 0.5) / rows - 0.5) * codebook.dz
    # a corner cell of the (u_x, u_z) box can reach past the unit circle (no direction there: a UE at
    # wide azimuth and short range is outside the covered azimuths anyway): pull those onto it
    norm = vhypot(ux, uz)
    scale = np.where(norm < _EDGE, 1.0, _EDGE / np.maximum(norm, _EDGE))
    return ux * scale, uz * scale


def _refined_gain(dma: DMA, codebook: Codebook, rows: int, cols: int) -> float:
    taper = dma.amplitude_taper[:dma.n_elements]
    gx = _line_gain(dma.microstrip_spacing / dma.wavelength, 0.5 * codebook.dx / cols, np.ones(dma.n_microstrips),
                    dma.n_microstrips)
    gz = _line_gain(dma.element_spacing / dma.wavelength, 0.5 * codebook.dz / rows, taper, float(np.sum(taper)))
    return gx * gz


def refinement_split(dma: DMA, params: NRParams | None = None, codebook: Codebook | None = None) -> tuple[int, int]:
    """(rows, cols) of the P-2 grid, rows x cols <= ``csi_rs_resources``: ``csi_rs_rows`` rows (cols = n // rows)
    or, if 0, an odd number of columns (one centred on the SSB beam, as the SSB codebook centres one on
    broadside) with the best worst-case gain (:func:`quantisation_gain`): 10 x 3 = 30 of 32 here; (1, 1)
    without P-2."""
    p = NRParams() if params is None else params
    n = p.csi_rs_resources
    if n == 0:
        return 1, 1
    cb = ssb_codebook(dma, p) if codebook is None else codebook
    if p.csi_rs_rows:
        return p.csi_rs_rows, n // p.csi_rs_rows
    cols = max(range(1, n + 1, 2), key=lambda c: _refined_gain(dma, cb, n // c, c))
    return n // cols, cols


def quantisation_gain(dma: DMA, params: NRParams | None = None) -> float:
    """The worst-case far-field gain after P-2 (relative to G_opt): full-aperture beams half a CSI-RS step off.

    A UE inside its SSB cell is at most dx / (2 cols) and dz / (2 rows) from a CSI-RS direction;
    the far-field array factors there bound what ``nr`` keeps of the genie's gain at r0 >> r_RD
    (before noise and motion). Without P-2 (``csi_rs_resources = 0``) it is the SSB step's bound
    for a full-aperture data beam.
    """
    p = NRParams() if params is None else params
    cb = ssb_codebook(dma, p)
    rows, cols = refinement_split(dma, p, cb)
    return _refined_gain(dma, cb, rows, cols)


@fast_init
@dataclass(frozen=True)
class NRState:
    """The NR BS's view: the next SSB occasion (TTI), the latest SSB report (best beam, RSRPs), the serving
    direction, whether it is a P-2 choice (``refined``) and whether a CSI-RS is triggered next (``trigger_csi``)."""

    next_ssb: int
    ssb_best: int
    ssb_rsrp: object
    ux: float
    uz: float
    refined: bool = False
    trigger_csi: bool = False

    def replace(self, **changes) -> "NRState":
        """``dataclasses.replace(self, **changes)`` for a policy's own field values (no __init__: 2.4 -> 0.8 us a copy).

        NRState has no checks to run, so the new state is the old fields, updated, in a new object;
        a name that is not a field is refused, as ``dataclasses.replace`` does.
        """
        if not changes.keys() <= self.__dict__.keys():
            raise TypeError(f"NRState has no field(s) {sorted(changes.keys() - self.__dict__.keys())}")
        new = object.__new__(NRState)
        new.__dict__.update(self.__dict__, **changes)
        return new


class NRPolicy:
    """``nr`` / ``nr_near``: P-1, P-2 and beam-failure recovery on the policy protocol (module docstring).

    Time, in TTIs: SSB occasions at P, 2P, ... (P = ssb_periodicity / tti, rounded) and periodic
    CSI-RS occasions every csi_rs_periodicity_slots slots likewise. Every SSB report and every
    recovery triggers a CSI-RS right after it (the P-1 -> P-2 sequence: an aperiodic CSI-RS), so
    P-2 follows P-1 whatever the two periods. A UE has one sweep or report under way at a time
    (the tracker is sequential), and the SSBs keep their grid: a CSI-RS is skipped when it and its
    report would not end before the next SSB occasion (with a 5 ms SSB period and a 2 ms report
    delay no CSI-RS fits: P-1 only), and an SSB occasion missed while a recovery runs passes to
    the next one. The data beam is the latest
    P-2 choice: an SSB report moves where P-2 searches next, and the BS serves the reported SSB's
    own (wide) beam only while it has no P-2 choice (before the first, after a recovery, or with
    P-2 off). The report delay counts from the TTI in which the sweep ends (rounded up to whole
    TTIs); meanwhile the previous beam serves (not overhead: data flows). Before the first SSB
    report the BS serves a plane wave towards the second exactly known position (initial access
    done), as the chapter's schemes start from two exact positions.
    """

    estimates = True

    def __init__(self, dma: DMA, tti: float, params: NRParams, *, near: bool, reconfiguration_time: float) -> None:
        self.dma, self.tti, self.params, self.near = dma, float(tti), params, bool(near)
        self.name = "nr_near" if near else "nr"
        self.codebook = ssb_codebook(dma, params)
        p = params
        self.ssb_ttis = max(1, round(p.ssb_periodicity_ms * 1e-3 / tti))
        self.csi_rows, self.csi_cols = refinement_split(dma, params, self.codebook)
        self.csi_ttis = max(1, round(p.csi_rs_periodicity_slots * p.slot_time / tti)) if p.csi_rs_resources else 0
        self.report_ttis = math.ceil(p.report_delay_ms * 1e-3 / tti - 1e-9)
        self.hysteresis = _pow(10.0, p.ssb_hysteresis_db / 10.0)
        self.filter_a = _pow(2.0, -p.filter_coefficient / 4.0)
        self.ssb_beam_time = SSB_SYMBOLS * p.symbol_time + reconfiguration_time
        self.csi_beam_time = p.symbol_time + reconfiguration_time
        # TTIs a CSI-RS sweep occupies (as the simulator rounds a burst's air time)
        self.csi_busy = max(1, math.ceil(self.csi_rows * self.csi_cols * self.csi_beam_time / tti - 1e-9))
        # Q_out,LR indications every max(2 ms, BFD-RS period): the serving beam's CSI-RS, or the SSB without P-2
        rs_period = p.csi_rs_periodicity_slots * p.slot_time if p.csi_rs_resources else p.ssb_periodicity_ms * 1e-3
        self.failure_detection = BeamFailureDetection(
            max(1, round(max(2e-3, rs_period) / tti)), p.q_out_snr_db,
            p.beam_failure_instance_max_count, p.beam_failure_detection_timer)
        # the sweeps are the same for every UE and occasion (P-1) or per SSB beam (P-2): built and checked once,
        # and shared by every policy of the same array, parameters and timing (a study's runs)
        key = (dma, params, self.near, self.ssb_beam_time, self.csi_beam_time)
        shared = _SWEEPS.get(key)
        if shared is None:
            if len(_SWEEPS) >= 16:
                _SWEEPS.clear()
            shared = _SWEEPS[key] = {"ssb": None, "csi": {}}
        self._shared = shared
        self._csi_sweeps = shared["csi"]
        self._zc = array_centre_height(dma)

    # -- schedule ---------------------------------------------------------------------------------
    @staticmethod
    def _next(after: int, period: int) -> int:
        """The first occasion (a positive multiple of period) at or after TTI ``after``."""
        return max(1, -(-after // period)) * period

    def _decision(self, state: NRState, k: int, served_from: int, delay: int, beam, report: dict) -> Decision:
        """The next sweep, after the new beam serves: a triggered CSI-RS at once, else the first occasion of either kind."""
        after = served_from + 1
        if state.next_ssb < after:  # its occasion passed while a sweep or a report was pending: the next one
            state = state.replace(next_ssb=self._next(after, self.ssb_ttis))
        due = state.next_ssb
        if self.csi_ttis and state.ssb_best >= 0:
            csi = after if state.trigger_csi else self._next(after, self.csi_ttis)
            # one sweep or report at a time: a CSI-RS goes only if it and its report end before the next SSB
            if csi + self.csi_busy + self.report_ttis <= due:
                due = csi
        return Decision(state, due - k, beam, report, delay_ttis=delay)

    def _beam(self, ux: float, uz: float):
        if self.near:  # a codebook's direction: checked when the codebook was built
            r, phi = plane_point_trusted(self._zc, ux, uz)
            return FixedFocus(r, phi)
        return PlaneWave(float(ux), float(uz))

    def _kind(self, state: NRState, now: int, trigger: str) -> str:
        if trigger == "outage":
            return "recovery"
        if state.ssb_best < 0 or not self.csi_ttis or now >= state.next_ssb:  # the SSB's occasion comes first
            return "ssb"
        return "csi_rs"

    # -- the policy protocol ------------------------------------------------------------------------
    def start(self, first, second) -> Decision:
        ux, uz = direction_cosines(self.dma, second.r, second.phi)
        state = NRState(self._next(second.tti + 1, self.ssb_ttis), -1, None, float(ux), float(uz))
        return Decision(state, state.next_ssb - second.tti, PlaneWave(float(ux), float(uz)))

    def plan(self, state: NRState, now: int, trigger: str) -> BeamSweep:
        kind = self._kind(state, now, trigger)
        cb, p = self.codebook, self.params
        if kind == "recovery":
            best = state.ssb_best
            ux, uz = (cb.ux[best], cb.uz[best]) if best >= 0 else (state.ux, state.uz)
            return BeamSweep("recovery", [ux], [uz], extra_time=p.recovery_time_ms * 1e-3)
        if kind == "ssb":
            sweep = self._shared["ssb"]
            if sweep is None:
                sweep = self._shared["ssb"] = BeamSweep("ssb", cb.ux, cb.uz, beam_time=self.ssb_beam_time,
                                                        resource_elements=SSS_RESOURCE_ELEMENTS, active=cb.active)
            return sweep
        return self._csi_sweep(state.ssb_best)

    def _csi_sweep(self, best: int) -> BeamSweep:
        """The P-2 sweep of SSB beam ``best``'s cell (:func:`refinement_directions`), built once per beam."""
        sweep = self._csi_sweeps.get(best)
        if sweep is None:
            ux, uz = refinement_directions(self.codebook, best, self.csi_rows, self.csi_cols)
            sweep = self._csi_sweeps[best] = BeamSweep(
                "csi_rs", ux, uz, beam_time=self.csi_beam_time, resource_elements=self.params.csi_rs_resource_elements,
                focused=self.near)
        return sweep

    def update(self, state: NRState, estimate, now: int) -> Decision:
        kind = self._kind(state, estimate.tti, estimate.trigger)
        cb = self.codebook
        k = estimate.tti
        p2 = bool(self.csi_ttis)
        if kind == "recovery":  # the candidate serves from the first TTI after the recovery's air time
            if state.ssb_best >= 0:  # the best other SSB of the latest (filtered) measurement, its wide beam
                others = np.array(state.ssb_rsrp, dtype=float)
                if others.size > 1:
                    others[state.ssb_best] = -np.inf  # the candidate list holds the other beams
                b = int(np.argmax(others))
                new = state.replace(ssb_best=b, ux=float(cb.ux[b]), uz=float(cb.uz[b]), refined=False, trigger_csi=p2)
                beam = PlaneWave(new.ux, new.uz, cb.active)
            else:  # no SSB measured yet: the initial direction again
                new, beam = state, PlaneWave(state.ux, state.uz)
            return self._decision(new, k, now + 1, 1, beam, {"nr_beam": float(new.ssb_best)})
        served_from = now + self.report_ttis
        b = int(estimate.beam)
        if kind == "ssb":
            rsrp = np.asarray(estimate.rsrp)
            if state.ssb_rsrp is not None:  # layer-3 filtering: F_n = (1 - a) F_{n-1} + a M_n
                rsrp = (1.0 - self.filter_a) * state.ssb_rsrp + self.filter_a * rsrp
            b = int(np.argmax(rsrp))
            if state.ssb_best >= 0 and rsrp[b] < rsrp[state.ssb_best] * self.hysteresis:
                b = state.ssb_best  # not better by the hysteresis: the anchor stays (no flip on noise)
            new = state.replace(next_ssb=self._next(k + 1, self.ssb_ttis), ssb_best=b, ssb_rsrp=rsrp,
                          trigger_csi=p2)
            if state.refined and p2:  # the data beam stays the latest P-2 choice; P-2 now searches SSB b's cell
                beam = self._beam(state.ux, state.uz)
            else:  # no P-2 choice: data on SSB b's own (wide) beam, the one the UE measured
                new = new.replace(ux=float(cb.ux[b]), uz=float(cb.uz[b]), refined=False)
                beam = PlaneWave(new.ux, new.uz, cb.active)
            return self._decision(new, k, served_from, self.report_ttis, beam, {"nr_beam": float(b)})
        sweep = self._csi_sweep(state.ssb_best)  # the directions the UE measured
        new = state.replace(ux=float(sweep.ux[b]), uz=float(sweep.uz[b]), refined=True, trigger_csi=False)
        return self._decision(new, k, served_from, self.report_ttis, self._beam(new.ux, new.uz),
                              {"nr_beam": float(state.ssb_best * 100 + b)})


def _nr(link, params: NRParams) -> NRPolicy:
    return NRPolicy(link.dma, link.tti, params, near=False, reconfiguration_time=link.reconfiguration_time)


def _nr_near(link, params: NRParams) -> NRPolicy:
    return NRPolicy(link.dma, link.tti, params, near=True, reconfiguration_time=link.reconfiguration_time)


register_scheme("nr", _nr, params=NRParams, style=("tab:brown", "-"),
                description="5G NR beam management: SSB sweep (P-1), far-field CSI-RS refinement (P-2), beam-failure recovery")
register_scheme("nr_near", _nr_near, params=NRParams, style=("tab:pink", "--"),
                description="5G NR with a near-field P-2: CSI-RS beams focused in angle and range around the best SSB")
