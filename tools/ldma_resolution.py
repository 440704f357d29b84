#!/usr/bin/env python3
"""LDMA's resolution: how close in range and azimuth two users may be before one DMA cannot separate them.

User A at (r0, 90 degrees), user B at range r0 (1 + dr) and azimuth 90 degrees + dphi, both known
exactly; the ``focused_zf`` design (strip i focused on user i mod 2, zero forcing across the RF
chains). The separation loss of the pair is min_k SINR_k / SINR_k,alone in dB, where SINR_k,alone
is user k served alone by the same element weights, matched filtering on the strips focused on it,
at the power the design gave its stream: what is lost to the two beams' overlap (zero forcing's
cost), not to sharing the power or the aperture. Above -3 dB the pair counts as resolved.

    python tools/ldma_resolution.py [--out docs/results/ldma_resolution.csv] [--figure docs/figures/ldma_resolution.png]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import nfsim  # noqa: E402

R0 = (5.0, 15.0, 45.0)
DR = np.concatenate([[0.0], np.geomspace(0.002, 1.0, 28)])  # relative range offset of user B
DPHI_DEG = np.linspace(0.0, 8.0, 33)
P_DL = float(nfsim.dbm_to_watt(5.0))
NOISE = float(nfsim.dbm_to_watt(-94.0))


def separation_loss_db(dma, r0: float, dr: float, dphi: float) -> float:
    """min_k 10 log10(SINR_k / SINR_k,alone) of the pair (module docstring); -inf where they coincide."""
    if dr == 0.0 and dphi == 0.0:
        return -math.inf
    r = np.asarray(dma.r_from_r0(np.array([r0, r0 * (1.0 + dr)])), dtype=float)
    phi = np.array([0.5 * math.pi, 0.5 * math.pi + dphi])
    try:
        bf = nfsim.design_beamformer("focused_zf", dma, r, phi, power=P_DL, noise=NOISE)
    except ValueError:  # the effective channels are parallel to working precision: not separable
        return -math.inf
    sinr = nfsim.multiuser_sinr(dma, bf, r, phi, NOISE)
    return float(min(10 * math.log10(max(sinr[k], 1e-300) / nfsim.alone_on_its_strips(dma, bf, k, r, phi, NOISE))
                     for k in range(2)))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    p.add_argument("--out", default="docs/results/ldma_resolution.csv")
    p.add_argument("--figure", default="docs/figures/ldma_resolution.png")
    args = p.parse_args(argv)
    dma = nfsim.DMA()
    start = time.perf_counter()
    rows = []
    for r0 in R0:
        for dr in DR:
            for dphi_deg in DPHI_DEG:
                rows.append((r0, float(dr), float(dphi_deg), separation_loss_db(dma, r0, float(dr), math.radians(dphi_deg))))
    import pandas as pd

    table = pd.DataFrame(rows, columns=["r0_m", "range_offset", "azimuth_offset_deg", "separation_loss_db"])
    Path(args.out).parent.mkdir(parents=True, exist_ok=True)
    table.to_csv(args.out, index=False, float_format="%.6g")
    print(f"{len(rows)} pairs in {time.perf_counter() - start:.1f} s -> {args.out}")
    for r0 in R0:
        t = table[(table.r0_m == r0)]
        same = t[t.azimuth_offset_deg == 0.0]
        ok = same[same.separation_loss_db > -3.0]
        rng = float(ok.range_offset.min()) if len(ok) else math.nan
        side = t[t.range_offset == 0.0]
        ok = side[side.separation_loss_db > -3.0]
        ang = float(ok.azimuth_offset_deg.min()) if len(ok) else math.nan
        print(f"r0 = {r0:g} m: resolved at one azimuth from a range offset of {rng:.3g} r0, at one range from "
              f"{ang:.3g} degrees")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, len(R0), figsize=(13, 4), sharey=True, constrained_layout=True)
    for ax, r0 in zip(axes, R0):
        t = table[table.r0_m == r0]
        grid = t.pivot(index="range_offset", columns="azimuth_offset_deg", values="separation_loss_db")
        z = np.clip(grid.to_numpy(), -30, 0)
        x, y = grid.columns.to_numpy(), grid.index.to_numpy()
        y_plot = np.where(y == 0, DR[1] / 2, y)
        mesh = ax.pcolormesh(x, y_plot, z, shading="nearest", cmap="viridis", vmin=-30, vmax=0)
        ax.contour(x, y_plot, z, levels=[-3.0], colors="white", linewidths=1.5)
        ax.set_yscale("log")
        ax.set_title(f"r0 = {r0:g} m")
        ax.set_xlabel("azimuth offset of user B [deg]")
    axes[0].set_ylabel("range offset of user B [r0] (bottom row: 0)")
    fig.colorbar(mesh, ax=axes, label="separation loss min_k SINR_k / alone [dB] (white: -3 dB)")
    fig.suptitle("LDMA resolution of two users (focused_zf, exact positions, the default DMA)")
    Path(args.figure).parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.figure, dpi=110)
    print(f"-> {args.figure}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
