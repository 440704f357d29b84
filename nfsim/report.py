"""A short analysis report of a DMA: the numbers a researcher asks first (chapter Secs. 2-3)."""

from __future__ import annotations

import numpy as np
import pandas as pd

from . import physics as ph
from ._validate import NfsimValueError, check_real, check_scalar

__all__ = ["dma_summary", "range_table", "format_report", "REPORT_DISTANCES"]

REPORT_DISTANCES = (5.0, 15.0, 25.0, 35.0, 45.0)  # r0 [m] of the report's table


def dma_summary(dma: ph.DMA, kappa: float = 0.5, delta: float = 0.99) -> pd.DataFrame:
    """Scalar properties of the array: sizes, region boundaries, a_kappa, r_lim, eta (Secs. 2-4)."""
    kappa = check_scalar("kappa", kappa, gt=0.0, lt=1.0)
    delta = check_scalar("delta", delta, gt=0.0, lt=1.0)  # a_delta is a_kappa at delta: named before it is asked
    rows = [
        ("elements N = Nm x Ne", f"{dma.n_total} = {dma.n_microstrips} x {dma.n_elements}", ""),
        ("aperture D (diagonal)", f"{dma.aperture:.4f}", "m"),
        ("Fresnel distance r_FD", f"{dma.fresnel_distance:.3f}", "m"),
        ("Rayleigh distance r_RD", f"{dma.rayleigh_distance:.2f}", "m"),
        ("Fresnel-approx. range r_appr", f"{dma.approx_range:.3f}", "m"),
        ("  as distance r_0,appr", f"{dma.approx_distance:.3f}", "m"),
        ("microstrip wavenumber beta", f"{dma.microstrip_wavenumber:.2f}", "rad/m"),
        ("attenuation alpha", f"{dma.attenuation:g}", "1/m"),
        (f"a_kappa (kappa={kappa:g})", f"{float(ph.a_kappa(dma, kappa)):.5f}", ""),
        (f"a_delta (delta={delta:g})", f"{float(ph.a_kappa(dma, delta)):.5f}", ""),
        ("r_lim,kappa (Delta+ infinite beyond)", f"{float(ph.focus_limit_range(dma, kappa)):.2f}", "m"),
        ("zeta_kappa", f"{float(ph.zeta_kappa(dma, kappa)):.5f}", ""),
        ("eta_{kappa,delta}", f"{float(ph.sampling_ratio(dma, kappa, delta)):.3f}", ""),
    ]
    return pd.DataFrame(rows, columns=["quantity", "value", "unit"])


def range_table(dma: ph.DMA, r0=REPORT_DISTANCES, *, phi: float = np.pi / 2, kappa: float = 0.5,
                delta: float = 0.99, speed: float = 10.0, tx_power_dbm: float = 5.0,
                noise_dbm: float = -94.0) -> pd.DataFrame:
    """Per-distance beam analysis: depth of focus, beam width, c_kappa, T_c, S_r,UB and SNR."""
    r0 = check_real("r0", r0, gt=abs(dma.centre_offset))
    r = dma.r_from_r0(r0)
    minus, plus = ph.depth_limits(dma, r, kappa)
    am, ap = ph.angular_limits(dma, phi, kappa)
    return pd.DataFrame(
        {
            "r0_m": r0,
            "r_m": r,
            "depth_minus_m": minus,
            "depth_plus_m": plus,
            "width_closed_rad": np.broadcast_to(ph.angular_width(dma, phi, kappa), r.shape),
            "width_exact_minus_rad": np.broadcast_to(am, r.shape),
            "width_exact_plus_rad": np.broadcast_to(ap, r.shape),
            "c_kappa_m": ph.coherence_distance(dma, r, phi, kappa),
            "t_c_ms": 1e3 * ph.beam_coherence_time(dma, r, phi, speed, kappa),
            "s_r_ub": ph.radial_samples_bound(dma, r, kappa, delta),
            "snr_db": ph.snr_db(dma, r0, tx_power_dbm=tx_power_dbm, noise_dbm=noise_dbm),
        }
    )


def format_report(dma: ph.DMA, *, phi: float = np.pi / 2, kappa: float = 0.5, delta: float = 0.99,
                  speed: float = 10.0) -> str:
    """The text of ``nfsim report``: the array summary and the per-distance table.

    The table's distances are :data:`REPORT_DISTANCES` beyond the array centre's distance from the
    UE plane, |z0 + (N_e - 1) d_e / 2| (no UE is nearer); those within it are left out, and said so.
    """
    offset = abs(dma.centre_offset)
    distances = tuple(r for r in REPORT_DISTANCES if r > offset)
    if not distances:
        raise NfsimValueError(
            f"'height' + ('elements' - 1) x element spacing / 2, the array centre's distance from the UE plane, must be "
            f"< {REPORT_DISTANCES[-1]:g} m, the report's farthest r0 (got {offset:.6g} m: height {dma.height:g} m, "
            f"elements {dma.n_elements}, element spacing {dma.element_spacing:g} m)")
    head = dma_summary(dma, kappa, delta).to_string(index=False)
    table = range_table(dma, distances, phi=phi, kappa=kappa, delta=delta, speed=speed)
    body = table.to_string(index=False, float_format=lambda v: f"{v:.4g}")
    left_out = [r for r in REPORT_DISTANCES if r not in distances]
    note = ""
    if left_out:
        note = (f"(r0 = {', '.join(f'{r:g}' for r in left_out)} m left out: the array centre is {offset:.4g} m from the "
                "UE plane, and no UE is nearer)\n")
    return (
        f"{dma}\n\n{head}\n\nBeam analysis at phi = {phi:.4f} rad, kappa = {kappa:g}, delta = {delta:g}, "
        f"u = {speed:g} m/s\n{body}\n{note}"
    )
