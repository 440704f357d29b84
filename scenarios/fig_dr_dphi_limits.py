"""Chapter Fig. "Dr and Dphi limits": the exact gain under the azimuth limit alone and under both limits.

For the centred default DMA at phi = pi/4 and BS-UE distances r0 from 3 m to past r_RD:

* azimuth mismatch only (Statement 2): |a^H(r, phi) a(r, phi + Delta_50(phi))|^2 / N^2, with the
  closed-form width of eq. (Dphi) and with the exact azimuth limit (``nfsim.angular_limits``,
  the chapter's remedy below eq. Dphi); predicted 0.5;
* both mismatches (Statement 3): |a^H(r, phi) a(r + Delta^+_50(r), phi + Delta_50(phi))|^2 / N^2,
  predicted 0.25 (half lost to each mismatch). Past r_lim,50 no finite Delta^+ exists: the curve
  continues with the beam focused at r_hat -> infinity (a planar beam, r_hat = 1e4 r_RD), which is
  r + Delta^+ with Delta^+ = infinity. The towards-the-array side r - Delta^-_50(r), which
  exists at every range, is drawn too.

At phi = pi/4 the closed-form width is about 6 % wider than the exact limit on the phi + side
(it uses sin(phi) as the slope of cos, NOTES.md), so its gain sits near 0.455 instead of 0.5:
that is what Statement 2 itself predicts for that width, L^2(zeta(Delta_50)), drawn as a thin
dotted line.

Run ``python scenarios/fig_dr_dphi_limits.py [--out DIR]`` (default ``out/figures``); it writes
``fig_dr_dphi_limits.{png,csv}``.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: scripts and tests never open a window
import matplotlib.pyplot as plt  # noqa: E402
import matplotlib.ticker  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import nfsim  # noqa: E402
from nfsim._validate import check_fraction, check_real  # noqa: E402

NAME = "fig_dr_dphi_limits"
KAPPA = 0.5
AZIMUTH = np.pi / 4
FAR_FACTOR = 1e4  # r_hat = FAR_FACTOR r_RD stands for r_hat -> infinity (curvature phase ~1e-5 rad)


def default_dma() -> nfsim.DMA:
    """The chapter's DMA with its centre in the UE plane: z0 = -(N_e - 1) d_e / 2."""
    return nfsim.DMA().centred()


def default_r0(n: int = 200, r0_max: float = 250.0) -> np.ndarray:
    """r0 from 3 m to ``r0_max`` (past r_RD = 198 m), geometric."""
    return np.geomspace(3.0, r0_max, n)


def compute(dma: nfsim.DMA | None = None, r0=None, phi: float = AZIMUTH, kappa: float = KAPPA) -> pd.DataFrame:
    """Exact relative gains at the azimuth limit and at the range and azimuth limits (Statements 2, 3).

    Parameters
    ----------
    dma : DMA, optional
        Default: the chapter's DMA, centred (:func:`default_dma`).
    r0 : array_like, optional
        Distances from the array centre [m]; default :func:`default_r0` (3 m .. 250 m).
    phi : float
        The UE azimuth [rad], in (0, pi) (default pi/4).
    kappa : float
        The gain fraction of every limit (default 0.5); the predictions are kappa and kappa^2.

    Returns
    -------
    pandas.DataFrame
        One row per r0. ``gain_angle_*``: azimuth mismatch only; ``gain_both_plus_*``: at
        (r + Delta^+, phi + Delta_phi), NaN from r_lim on; ``gain_both_far_*``: at (r_hat -> inf,
        phi + Delta_phi); ``gain_both_minus_*``: at (r - Delta^-, phi + Delta_phi). Suffix
        ``closed``: Delta_phi of eq. (Dphi); ``exact``: the exact azimuth limit Delta^+_phi.
        ``statement2_angle_closed`` is L^2(zeta(Delta_phi closed)), Statement 2's own prediction.
    """
    dma = default_dma() if dma is None else dma
    r0 = np.sort(np.atleast_1d(check_real("r0", default_r0() if r0 is None else r0)))
    phi = float(check_real("phi", phi, gt=0.0, lt=np.pi))
    kappa = float(check_fraction("kappa", kappa))
    r = dma.r_from_r0(r0)
    minus, plus = nfsim.depth_limits(dma, r, kappa)
    finite = np.isfinite(plus)
    width = float(nfsim.angular_width(dma, phi, kappa))
    ang_minus, ang_plus = (float(v) for v in nfsim.angular_limits(dma, phi, kappa))
    r_far = FAR_FACTOR * dma.rayleigh_distance

    def gain(r_hat, phi_hat):
        return nfsim.relative_gain(dma, r, phi, r_hat, phi_hat)

    data = {"r0_m": r0, "r_m": r, "phi_rad": phi, "depth_minus_m": minus, "depth_plus_m": plus,
            "dphi_closed_rad": width, "dphi_exact_minus_rad": ang_minus, "dphi_exact_plus_rad": ang_plus}
    for tag, phi_hat in (("closed", phi + width), ("exact", phi + ang_plus)):
        data[f"gain_angle_{tag}"] = gain(r, phi_hat)
        both_plus = np.full(r.shape, np.nan)
        if finite.any():
            both_plus[finite] = nfsim.relative_gain(dma, r[finite], phi, (r + plus)[finite], phi_hat)
        data[f"gain_both_plus_{tag}"] = both_plus
        data[f"gain_both_far_{tag}"] = gain(r_far, phi_hat)
        data[f"gain_both_minus_{tag}"] = gain(r - minus, phi_hat)
    data["gain_angle_exact_minus"] = gain(r, phi - ang_minus)  # the other azimuth side
    zeta = nfsim.azimuth_mismatch(dma, phi, width)
    data["statement2_angle_closed"] = float(nfsim.array_factor(zeta, dma.n_microstrips) ** 2)
    data["predicted_angle"] = kappa
    data["predicted_both"] = kappa**2
    data["r0_lim_m"] = float(dma.r0_from_r(nfsim.focus_limit_range(dma, kappa)))
    data["r0_rd_m"] = dma.rayleigh_distance
    return pd.DataFrame(data)


def plot(df: pd.DataFrame, path: Path, *, kappa: float = KAPPA, dpi: int = 110) -> Path:
    """Draw the figure from the table of :func:`compute` and save it as a PNG."""
    k = round(100 * kappa)
    r0 = df["r0_m"].to_numpy()
    r0_lim, r0_rd = float(df["r0_lim_m"].iloc[0]), float(df["r0_rd_m"].iloc[0])
    phi = float(df["phi_rad"].iloc[0])
    fig, ax = plt.subplots(figsize=(8.6, 6.0), layout="constrained")
    c_ang, c_plus, c_minus = "tab:blue", "tab:red", "tab:orange"
    dphi = rf"\Delta_{{{k}}}(\phi)"
    styles = {"exact": ("-", r"exact $\Delta^+_\phi$"), "closed": ("--", rf"closed-form ${dphi}$, eq. (Dphi)")}
    for tag, (ls, name) in styles.items():
        ax.plot(r0, df[f"gain_angle_{tag}"], ls, color=c_ang, lw=1.8, label=rf"$(r,\ \phi+\Delta\phi)$, {name}")
    for tag, (ls, name) in styles.items():
        # r + Delta^+ where it is finite, the planar beam (Delta^+ = infinity) past r_lim
        plus = df[f"gain_both_plus_{tag}"].fillna(df[f"gain_both_far_{tag}"])
        ax.plot(r0, plus, ls, color=c_plus, lw=1.8,
                label=rf"$(r+\Delta^+_{{{k}}},\ \phi+\Delta\phi)$ [$\hat r\to\infty$ past $r_{{\rm lim}}$], {name}")
    for tag, (ls, name) in styles.items():
        ax.plot(r0, df[f"gain_both_minus_{tag}"], ls, color=c_minus, lw=1.4,
                label=rf"$(r-\Delta^-_{{{k}}},\ \phi+\Delta\phi)$, {name}")
    ax.axhline(float(df["statement2_angle_closed"].iloc[0]), color=c_ang, lw=0.8, ls=":",
               label=rf"Statement 2 for the closed-form width: $\mathcal{{L}}^2(\zeta({dphi}))$ = "
                     rf"{float(df['statement2_angle_closed'].iloc[0]):.3f}")
    ax.axhline(kappa, color="k", lw=0.9, label=rf"predicted {kappa:g} (azimuth only)")
    ax.axhline(kappa**2, color="k", lw=0.9, ls="-.", label=rf"predicted {kappa**2:g} (both)")
    for x, name, ls in ((r0_lim, rf"$r_{{0,\rm lim,{k}}}$", "--"), (r0_rd, r"$r_{\rm RD}$", "-.")):
        ax.axvline(x, color="0.3", ls=ls, lw=1.0)
        ax.text(x * 1.02, 0.56, f"{name} = {x:.1f} m", rotation=90, va="bottom", ha="left", fontsize=9)
    ax.set_xscale("log")
    ax.set_xlim(r0[0], r0[-1])
    ax.set_ylim(0.15, 0.75)
    ticks = [t for t in (3, 5, 10, 20, 50, 100, 200) if r0[0] <= t <= r0[-1]]
    ax.set_xticks(ticks, labels=[str(t) for t in ticks])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.grid(True, which="both", alpha=0.25)
    ax.set_xlabel(r"BS-UE distance $r_0$ [m]")
    ax.set_ylabel(r"relative gain $|\mathbf{a}^H(r,\phi)\mathbf{a}(\hat r,\hat\phi)|^2/N^2$")
    ax.set_title(rf"Gain at the azimuth and range limits, centred DMA $N_m$=10, $N_e$=200, "
                 rf"$\phi$ = {phi / np.pi:.3g}$\pi$, $\kappa$={kappa:g}", fontsize=10)
    fig.legend(loc="outside lower center", ncol=2, fontsize=8, frameon=False)
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def run(out: Path | str = "out/figures", *, dpi: int = 110, **grid) -> tuple[pd.DataFrame, Path, Path]:
    """Compute (``grid`` goes to :func:`compute`), write ``<out>/fig_dr_dphi_limits.{csv,png}``, return both paths."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    df = compute(**grid)
    csv = out / f"{NAME}.csv"
    df.to_csv(csv, index=False, float_format="%.10g")
    png = plot(df, out / f"{NAME}.png", kappa=grid.get("kappa", KAPPA), dpi=dpi)
    return df, csv, png


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/figures", help="output directory (default: out/figures)")
    parser.add_argument("--dpi", type=int, default=110)
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    df, csv, png = run(args.out, dpi=args.dpi)
    print(f"wrote {csv} and {png} in {time.perf_counter() - t0:.1f} s")
    for col in ("gain_angle_exact", "gain_angle_exact_minus", "gain_angle_closed", "gain_both_plus_exact",
                "gain_both_plus_closed", "gain_both_minus_exact", "gain_both_minus_closed"):
        print(f"{col:24s} {np.nanmin(df[col]):.4f} .. {np.nanmax(df[col]):.4f}")
    last = df.iloc[-1]
    print(f"at r0 = {last['r0_m']:.0f} m: planar beam + exact azimuth limit {last['gain_both_far_exact']:.4f} "
          f"vs azimuth only {last['gain_angle_exact']:.4f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
