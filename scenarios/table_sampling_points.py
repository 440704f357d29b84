"""Chapter Table "Number of sampling points versus r0": Algorithm 1 against a fixed high-resolution grid.

For each r0 in {5, 15, 25, 35, 45} m (the default DMA of the chapter, z0 = 1 m):

* the centre p_hat = [r, phi_hat] has the polar range r = sqrt(r0^2 - (z0 + (N_e - 1) d_e / 2)^2)
  (``dma.r_from_r0``): r0 is the distance from the array centre, as everywhere in the chapter, and
  the grid lives in the UE plane (NOTES.md writes p_hat = [r0, phi_hat]; with z0 = 1 m the two
  differ by 0.23 m at r0 = 5 m and 0.025 m at 45 m);
* phi_hat runs over ``n_phi`` midpoints of (0, pi), (k + 1/2) pi / n_phi (default 180: 1 degree);
* c_hat = c_50% = min{Delta^-_50(r), 2 r sin(Delta_50(phi_hat) / 2)} (``nfsim.coherence_distance``,
  the closed form of Alg. 2 step 13), delta = 0.99;
* Alg. 1 (``nfsim.polar_grid``, closed-form widths, covering rule) gives S_r, S_phi, their product
  and the points kept after steps 14-15; the published rule's kept points are reported beside;
* the "HR" grid uses one fixed range and azimuth resolution for the whole study, the finest any of
  its grids needs (NOTES.md): Dr_HR = the smallest Delta^{-+}_99 of any level of any grid of the
  study (Delta^-_99 at the nearest level, r(5 m) - c_50), Dphi_HR = min_phi Delta_99(phi) =
  Delta_99(pi/2); the grid (``nfsim.uniform_grid``) has levels 2 Dr_HR and azimuths 2 Dphi_HR
  apart on the same circle;
* S_r,UB is Statement 4 (``nfsim.radial_samples_bound``) at (r, kappa = 0.5, delta = 0.99).

Every column except r0, r, S_r,UB and the resolutions is the mean over phi_hat.

Run ``python scenarios/table_sampling_points.py [--out DIR] [--n-phi N]`` (default ``out/``); it prints
the table and writes ``table_sampling_points.csv``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
import pandas as pd

import nfsim

NAME = "table_sampling_points"
R0 = (5.0, 15.0, 25.0, 35.0, 45.0)
KAPPA, DELTA = 0.5, 0.99


def azimuth_grid(n_phi: int) -> np.ndarray:
    """The phi_hat averaged over: n_phi midpoints of (0, pi)."""
    return (np.arange(n_phi) + 0.5) * np.pi / n_phi


def compute(dma: nfsim.DMA | None = None, r0=R0, *, n_phi: int = 180, kappa: float = KAPPA,
            delta: float = DELTA) -> pd.DataFrame:
    """One row per r0; see the module docstring for how each column is computed."""
    dma = nfsim.DMA() if dma is None else dma
    r0 = np.asarray(r0, dtype=float)
    phis = azimuth_grid(n_phi)
    r = dma.r_from_r0(r0)
    radii = nfsim.coherence_distance(dma, r[:, None], phis[None, :], kappa)  # (n_r0, n_phi)

    grids = [[nfsim.polar_grid(dma, ri, p, c, delta) for p, c in zip(phis, row)] for ri, row in zip(r, radii)]
    # the finest resolution the study needs: the narrowest depth limit of any level of any grid,
    # and the narrowest beam width (broadside)
    dr_hr = min(float(np.min(nfsim.depth_limits(dma, g.ranges, delta)[0])) for row in grids for g in row)
    dphi_hr = float(nfsim.angular_width(dma, np.pi / 2, delta))

    rows = []
    for i, (r0_i, r_i) in enumerate(zip(r0, r)):
        dyn = grids[i]
        hr = [nfsim.uniform_grid(dma, r_i, p, c, dr_hr, dphi_hr, max_points=10**8) for p, c in zip(phis, radii[i])]
        pub = [nfsim.polar_grid(dma, r_i, p, c, delta, rule="published") for p, c in zip(phis, radii[i])]

        def mean(grids_, attr):
            return float(np.mean([getattr(g, attr) for g in grids_]))

        rows.append({
            "r0_m": r0_i,
            "r_m": float(r_i),
            "c50_m": float(radii[i].mean()),
            "S_r": mean(dyn, "S_r"),
            "S_r_HR": mean(hr, "S_r"),
            "S_r_UB": float(nfsim.radial_samples_bound(dma, r_i, kappa, delta)),
            "S_phi": mean(dyn, "S_phi"),
            "S_phi_HR": mean(hr, "S_phi"),
            "S_r_S_phi": mean(dyn, "n_product"),
            "S_r_HR_S_phi_HR": mean(hr, "n_product"),
            "points_kept": mean(dyn, "n_points"),
            "points_kept_HR": mean(hr, "n_points"),
            "points_kept_published": mean(pub, "n_points"),
            "S_r_min": min(g.S_r for g in dyn),
            "S_r_max": max(g.S_r for g in dyn),
            "range_resolution_HR_m": dr_hr,
            "azimuth_resolution_HR_rad": dphi_hr,
            "n_phi_hat": n_phi,
        })
    return pd.DataFrame(rows)


def format_table(df: pd.DataFrame) -> str:
    """The chapter's six columns plus the points kept, as aligned text."""
    cols = [("r0_m", "r0 (m)", "{:.0f}"), ("S_r", "S_r", "{:.2f}"), ("S_r_HR", "S_r^HR", "{:.1f}"),
            ("S_r_UB", "S_r,UB", "{:.2f}"), ("S_r_S_phi", "S_r S_phi", "{:.1f}"),
            ("S_r_HR_S_phi_HR", "S_r^HR S_phi^HR", "{:.0f}"), ("points_kept", "kept", "{:.1f}"),
            ("points_kept_published", "kept (published)", "{:.1f}")]
    cells = [[fmt.format(v) for v in df[c]] for c, _, fmt in cols]
    widths = [max(len(h), *(len(x) for x in col)) for (_, h, _), col in zip(cols, cells)]
    lines = ["  ".join(h.rjust(w) for (_, h, _), w in zip(cols, widths))]
    lines.append("  ".join("-" * w for w in widths))
    for row in zip(*cells):
        lines.append("  ".join(x.rjust(w) for x, w in zip(row, widths)))
    first = df.iloc[0]
    lines.append(f"HR resolution: Dr = {first['range_resolution_HR_m'] * 1e3:.3f} mm, "
                 f"Dphi = {first['azimuth_resolution_HR_rad'] * 1e3:.3f} mrad; means over {int(first['n_phi_hat'])} "
                 "phi_hat in (0, pi)")
    return "\n".join(lines)


def run(out: Path | str = "out", *, n_phi: int = 180, **kw) -> tuple[pd.DataFrame, Path, str]:
    """Compute, write ``<out>/table_sampling_points.csv``; return the table, the path and the text."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    df = compute(n_phi=n_phi, **kw)
    csv = out / f"{NAME}.csv"
    df.to_csv(csv, index=False, float_format="%.10g")
    return df, csv, format_table(df)


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out", help="output directory (default: out)")
    parser.add_argument("--n-phi", type=int, default=180, help="number of phi_hat averaged over (default 180)")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    df, csv, text = run(args.out, n_phi=args.n_phi)
    print(text)
    print(f"wrote {csv} in {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
