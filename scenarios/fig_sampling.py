"""Chapter Fig. "sampling": one grid of Algorithm 1 in the UE plane, with its decision regions.

The chapter's example: r_hat = 70 m, phi_hat = pi/2, delta = 80 %, c_hat = 30 m. The DMA is the
chapter's default (N_m = 10, N_e = 200, lambda = 1 cm, d = lambda/2, z0 = 1 m). The caption says
"the same parameters as in Figs. Dr limits - Dr and Dphi limits", which use the centred array
(z0 = -(N_e - 1) d_e / 2); for that array r_lim,80 = 49.5 m, so the whole circle (r >= 40 m) would
be a single radial level, while the chapter's figure and text show several arcs ("5 azimuth angles
on the first arc, 9 on the next"), which z0 = 1 m reproduces (r_lim,80 = 580 m, 5 levels).

Left: the default (covering) rule; right: the published steps 1, 5-6 and 14-15, whose decision
regions leave parts of the circle uncovered (hatched red, estimated on a fine raster). Each kept
sample is a dot; its decision region [r - Delta^-, r + Delta^+] x [phi - Delta, phi + Delta] is the
shaded annular sector around it; the dashed arcs are the radial levels r_s.

Run ``python scenarios/fig_sampling.py [--out DIR]`` (default ``out/``); it writes ``fig_sampling.png``
and ``fig_sampling.csv`` (the kept points and their regions, both rules).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402
from matplotlib.patches import Circle, Polygon  # noqa: E402

import nfsim  # noqa: E402

NAME = "fig_sampling"
R_HAT, PHI_HAT, DELTA, RADIUS = 70.0, np.pi / 2, 0.8, 30.0


def compute(dma: nfsim.DMA | None = None, *, r_hat=R_HAT, phi_hat=PHI_HAT, radius=RADIUS, delta=DELTA):
    """The grids of both rules: (covering, published)."""
    dma = nfsim.DMA() if dma is None else dma
    return (nfsim.polar_grid(dma, r_hat, phi_hat, radius, delta),
            nfsim.polar_grid(dma, r_hat, phi_hat, radius, delta, rule="published"))


def table(grids) -> pd.DataFrame:
    rows = []
    for rule, g in zip(("covering", "published"), grids):
        reg = g.point_regions
        for k, (r, p) in enumerate(g.points):
            rows.append({"rule": rule, "level": int(g.level_index[k]), "r_m": r, "phi_rad": p,
                         "r_lo_m": reg[k, 0], "r_hi_m": reg[k, 1], "phi_lo_rad": reg[k, 2], "phi_hi_rad": reg[k, 3]})
    return pd.DataFrame(rows)


def _sector(r_lo, r_hi, p_lo, p_hi, n=40):
    t = np.linspace(p_lo, p_hi, n)
    xs = np.r_[r_lo * np.cos(t), r_hi * np.cos(t[::-1])]
    ys = np.r_[r_lo * np.sin(t), r_hi * np.sin(t[::-1])]
    return np.c_[xs, ys]


def _panel(ax, g, title, clip_r):
    r_hat, phi_hat = g.centre
    cx, cy = r_hat * np.cos(phi_hat), r_hat * np.sin(phi_hat)
    colours = plt.cm.tab10(np.arange(g.S_r) % 10)
    reg = g.point_regions
    for k in range(g.n_points):
        s = g.level_index[k]
        r_lo, r_hi = reg[k, 0], min(reg[k, 1], clip_r)
        ax.add_patch(Polygon(_sector(r_lo, r_hi, reg[k, 2], reg[k, 3]), closed=True, facecolor=colours[s],
                             alpha=0.22, edgecolor=colours[s], lw=0.7))
    # uncovered part of the circle, on a raster
    xs = np.linspace(cx - g.radius, cx + g.radius, 500)
    ys = np.linspace(cy - g.radius, cy + g.radius, 500)
    X, Y = np.meshgrid(xs, ys)
    inside = (X - cx) ** 2 + (Y - cy) ** 2 <= g.radius**2
    R, P = np.hypot(X, Y), np.arctan2(Y, X)
    hole = inside & ~g.covers(R, P)
    frac = hole.sum() / inside.sum()
    if hole.any():
        ax.contourf(X, Y, hole.astype(float), levels=[0.5, 1.5], colors="none", hatches=["xxxx"])
        ax.contour(X, Y, hole.astype(float), levels=[0.5], colors="red", linewidths=0.8)
    for s, r in enumerate(g.ranges):
        t = np.linspace(0.9, np.pi - 0.9, 200)
        ax.plot(r * np.cos(t), r * np.sin(t), "--", color=colours[s], lw=0.8)
    for s in range(g.S_r):
        pts = g.points[g.level_index == s]
        ax.plot(pts[:, 0] * np.cos(pts[:, 1]), pts[:, 0] * np.sin(pts[:, 1]), "o", ms=4.5, color=colours[s],
                mec="k", mew=0.5, label=f"$r_{{{s + 1}}}$ = {g.ranges[s]:.1f} m: {pts.shape[0]} azimuths")
    ax.add_patch(Circle((cx, cy), g.radius, fill=False, lw=2.0, color="k"))
    ax.plot([cx], [cy], "k+", ms=10, mew=1.5)
    ax.set_aspect("equal")
    ax.set_xlim(cx - 1.12 * g.radius, cx + 1.12 * g.radius)
    ax.set_ylim(cy - 1.2 * g.radius, cy + 1.1 * g.radius)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.grid(True, alpha=0.25)
    ax.set_title(f"{title}\n$S_r$ = {g.S_r}, $S_\\phi$ = {g.S_phi}, kept {g.n_points} of {g.n_product}; "
                 f"uncovered {100 * frac:.1f} % of the circle", fontsize=10)
    ax.legend(loc="upper center", bbox_to_anchor=(0.5, -0.09), fontsize=8.5, ncol=3, frameon=False)


def plot(grids, path: Path, *, dpi: int = 120) -> Path:
    cover, pub = grids
    fig, axes = plt.subplots(1, 2, figsize=(13.5, 8.0), layout="constrained")
    clip_r = cover.centre[0] + 1.2 * cover.radius  # draw infinite upper edges up to here
    _panel(axes[0], cover, "Alg. 1, covering rule (default)", clip_r)
    _panel(axes[1], pub, "Alg. 1, steps 1, 5-6, 14-15 as published", clip_r)
    r_hat, phi_hat = cover.centre
    fig.suptitle(rf"Dynamic polar grid: $\hat r$ = {r_hat:g} m, $\hat\phi$ = {phi_hat / np.pi:g}$\pi$, "
                 rf"$\hat c$ = {cover.radius:g} m, $\delta$ = {cover.delta:g} (DMA $N_m$=10, $N_e$=200, $z_0$=1 m); "
                 "\nshaded: decision regions, dots: kept samples, dashed: radial levels, red (hatched or thin lines): "
                 "points of the circle outside every kept region", fontsize=10.5)
    path = Path(path)
    fig.savefig(path, dpi=dpi, bbox_inches="tight")  # keep the legends below the axes
    plt.close(fig)
    return path


def run(out: Path | str = "out", *, dpi: int = 120, **kw):
    """Write ``<out>/fig_sampling.{png,csv}``; return the default grid and the PNG path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    grids = compute(**kw)
    table(grids).to_csv(out / f"{NAME}.csv", index=False, float_format="%.10g")
    png = plot(grids, out / f"{NAME}.png", dpi=dpi)
    return grids[0], png


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out", help="output directory (default: out)")
    parser.add_argument("--dpi", type=int, default=120)
    args = parser.parse_args(argv)
    grid, png = run(args.out, dpi=args.dpi)
    print(f"{grid}\nlevel sizes {list(grid.level_sizes)}; wrote {png}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
