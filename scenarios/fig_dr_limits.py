"""Chapter Fig. "Dr limits": the depth-of-focus limits Delta^{+-}_50(r) and the exact gain at them.

For the centred default DMA (N_m = 10, N_e = 200, d_e = d_m = lambda/2, lambda = 1 cm,
z0 = -(N_e - 1) d_e / 2) and BS-UE distances r0 from 3 m to past r_0,lim,50:

* right axis: the closed-form limits Delta^-_50(r) and Delta^+_50(r) of eq. (Dr) (Statement 1);
  Delta^+ is infinite from r_lim,50 on and is drawn only where finite;
* left axis: the exact correlation |a^H(r, phi) a(r -+ Delta^-+, phi)|^2 / N^2 at those limits,
  its mean over phi in [0, pi] (dashed) and its min..max band over phi (shaded). The chapter
  predicts 0.5 independent of phi.

Past r_lim no finite Delta^+ exists; the dotted curve shows the gain of the beam focused at
r_hat -> infinity (a planar beam, r_hat = 1e4 r_RD in practice). It crosses 0.5 at r_lim: that
is what "no finite Delta^+" means.

Run ``python scenarios/fig_dr_limits.py [--out DIR]`` (default ``out/figures``); it writes
``fig_dr_limits.png`` and ``fig_dr_limits.csv`` (columns carry their units).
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

NAME = "fig_dr_limits"
KAPPA = 0.5
# A planar beam: r_hat this many Rayleigh distances away leaves a residual curvature phase of
# k L^2 / (8 r_hat) ~ 1e-5 rad over the strip, i.e. it is the r_hat -> infinity limit.
FAR_FACTOR = 1e4


def default_dma() -> nfsim.DMA:
    """The chapter's DMA with its centre in the UE plane: z0 = -(N_e - 1) d_e / 2."""
    return nfsim.DMA().centred()


def default_r0(dma: nfsim.DMA, r0_max: float = 60.0, n: int = 200) -> np.ndarray:
    """r0 from 3 m to ``r0_max``, geometric, plus a dense linear grid over the inset range [3, r_FD]."""
    return np.unique(np.r_[np.geomspace(3.0, r0_max, n), np.linspace(3.0, dma.fresnel_distance, 41)])


def _band(gain: np.ndarray, prefix: str) -> dict:
    return {f"{prefix}_mean": gain.mean(axis=1), f"{prefix}_min": gain.min(axis=1), f"{prefix}_max": gain.max(axis=1)}


def compute(dma: nfsim.DMA | None = None, r0=None, phi=None, kappa: float = KAPPA) -> pd.DataFrame:
    """Closed-form Delta^{+-}_kappa(r) (eq. Dr) and the exact gain at r -+ Delta^{-+} over all azimuths.

    Parameters
    ----------
    dma : DMA, optional
        Default: the chapter's DMA, centred (:func:`default_dma`).
    r0 : array_like, optional
        Distances from the array centre [m]; default :func:`default_r0` (3 m .. 60 m).
    phi : array_like, optional
        Azimuths [rad] in [0, pi] over which mean, min and max are taken; default 181 points (1 deg).
    kappa : float
        The gain fraction of the limits (default 0.5).

    Returns
    -------
    pandas.DataFrame
        One row per r0. ``depth_plus_m`` is +inf from r_lim on, and ``gain_plus_*`` is NaN there.
        ``gain_far_*`` is the gain of the planar beam (r_hat -> infinity). The constant columns
        ``r0_fd_m``, ``r0_lim_m``, ``r0_rd_m`` are the plotted markers.
    """
    dma = default_dma() if dma is None else dma
    r0 = np.sort(np.atleast_1d(check_real("r0", default_r0(dma) if r0 is None else r0)))
    phi = np.atleast_1d(check_real("phi", np.linspace(0.0, np.pi, 181) if phi is None else phi, ge=0.0, le=np.pi))
    kappa = float(check_fraction("kappa", kappa))
    r = dma.r_from_r0(r0)
    minus, plus = nfsim.depth_limits(dma, r, kappa)
    finite = np.isfinite(plus)

    rr, pp = r[:, None], phi[None, :]
    gain_minus = nfsim.relative_gain(dma, rr, pp, (r - minus)[:, None], pp)
    gain_plus = np.full((r.size, phi.size), np.nan)
    if finite.any():
        gain_plus[finite] = nfsim.relative_gain(dma, rr[finite], pp, (r + plus)[finite, None], pp)
    gain_far = nfsim.relative_gain(dma, rr, pp, FAR_FACTOR * dma.rayleigh_distance, pp)

    r_lim = float(nfsim.focus_limit_range(dma, kappa))
    data = {
        "r0_m": r0,
        "r_m": r,
        "depth_minus_m": minus,
        "depth_plus_m": plus,
        **_band(gain_minus, "gain_minus"),
        **_band(gain_plus, "gain_plus"),  # rows past r_lim are all-NaN: their band is NaN too
        **_band(gain_far, "gain_far"),
        "r0_fd_m": dma.fresnel_distance,
        "r0_lim_m": float(dma.r0_from_r(r_lim)),
        "r0_rd_m": dma.rayleigh_distance,
    }
    with np.errstate(invalid="ignore"):
        return pd.DataFrame(data)


def plot(df: pd.DataFrame, path: Path, *, kappa: float = KAPPA, dpi: int = 110) -> Path:
    """Draw the figure from the table of :func:`compute` and save it as a PNG."""
    k = round(100 * kappa)
    r0 = df["r0_m"].to_numpy()
    r0_fd, r0_lim, r0_rd = (float(df[c].iloc[0]) for c in ("r0_fd_m", "r0_lim_m", "r0_rd_m"))
    fig, ax = plt.subplots(figsize=(8.6, 6.2), layout="constrained")
    ax2 = ax.twinx()
    c_minus, c_plus, c_far = "tab:blue", "tab:red", "0.35"

    def gain_curve(axis, prefix, colour, label, style="--"):
        axis.fill_between(r0, df[f"{prefix}_min"], df[f"{prefix}_max"], color=colour, alpha=0.25, lw=0)
        return axis.plot(r0, df[f"{prefix}_mean"], style, color=colour, lw=1.8, label=label)[0]

    spread = np.nanmax([(df[f"{p}_max"] - df[f"{p}_min"]).max() for p in ("gain_minus", "gain_plus")])
    band = rf"mean over $\phi\in[0,\pi]$; band min..max, width $\leq${spread:.1e}"
    handles = [
        gain_curve(ax, "gain_minus", c_minus, rf"gain at $r-\Delta^-_{{{k}}}(r)$ ({band})"),
        gain_curve(ax, "gain_plus", c_plus, rf"gain at $r+\Delta^+_{{{k}}}(r)$ (same)"),
    ]
    handles.append(ax.plot(r0, df["gain_far_mean"], ":", color=c_far, lw=1.6,
                           label=r"gain at $\hat r\to\infty$ (planar beam)")[0])
    handles.append(ax.axhline(kappa, color="k", lw=0.8, label=rf"$\kappa$ = {kappa:g}"))
    plus = df["depth_plus_m"].where(np.isfinite(df["depth_plus_m"]))
    handles.append(ax2.plot(r0, df["depth_minus_m"], "-", color=c_minus, lw=2.2,
                            label=rf"$\Delta^-_{{{k}}}(r)$ (right axis)")[0])
    handles.append(ax2.plot(r0, plus, "-", color=c_plus, lw=2.2,
                            label=rf"$\Delta^+_{{{k}}}(r)$, finite for $r<r_{{\rm lim}}$ (right axis)")[0])
    for x, name, ls in ((r0_fd, r"$r_{\rm FD}$", "-."), (r0_lim, rf"$r_{{0,\rm lim,{k}}}$", "--")):
        ax.axvline(x, color="k", ls=ls, lw=1.0)
        ax.text(x * 1.02, 0.02, f"{name} = {x:.1f} m", rotation=90, va="bottom", ha="left", fontsize=9)

    ax.set_xscale("log")
    ax.set_xlim(r0[0], r0[-1])
    ax.set_ylim(0.0, 1.05)
    ax.set_xlabel(r"BS-UE distance $r_0$ [m]")
    ax.set_ylabel(r"relative gain $|\mathbf{a}^H(r,\phi)\mathbf{a}(\hat r,\phi)|^2/N^2$")
    ax2.set_yscale("log")
    ax2.set_ylabel(r"range limits $\Delta^\pm_{%d}(r)$ [m]" % k)
    ticks = [t for t in (3, 5, 10, 20, 30, 50, 100, 200) if r0[0] <= t <= r0[-1]]
    ax.set_xticks(ticks, labels=[str(t) for t in ticks])
    ax.xaxis.set_minor_formatter(matplotlib.ticker.NullFormatter())
    ax.grid(True, which="both", alpha=0.25)
    ax.set_title(rf"Depth-of-focus limits, centred DMA $N_m$=10, $N_e$=200, $\kappa$={kappa:g} "
                 rf"($r_{{\rm RD}}$ = {r0_rd:.0f} m)", fontsize=10)
    fig.legend(handles=handles, loc="outside lower center", ncol=2, fontsize=8, frameon=False)

    # Inset: the gains below the Fresnel distance, where the Fresnel approximation is weakest.
    # (on the twin axes, so that it is drawn above every curve of the main plot)
    inset = ax2.inset_axes([0.29, 0.63, 0.33, 0.30])
    sel = df["r0_m"] <= r0_fd * (1 + 1e-9)
    for prefix, colour in (("gain_minus", c_minus), ("gain_plus", c_plus)):
        inset.fill_between(df.loc[sel, "r0_m"], df.loc[sel, f"{prefix}_min"], df.loc[sel, f"{prefix}_max"],
                           color=colour, alpha=0.25, lw=0)
        inset.plot(df.loc[sel, "r0_m"], df.loc[sel, f"{prefix}_mean"], "--", color=colour, lw=1.4)
    inset.axhline(kappa, color="k", lw=0.8)
    inset.set_xlim(float(df.loc[sel, "r0_m"].min()), r0_fd)
    inset.set_title(r"gains for $r_0\in[3, r_{\rm FD}]$ m", fontsize=8)
    inset.tick_params(labelsize=7)
    inset.grid(True, alpha=0.25)
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def run(out: Path | str = "out/figures", *, dpi: int = 110, **grid) -> tuple[pd.DataFrame, Path, Path]:
    """Compute (``grid`` goes to :func:`compute`), write ``<out>/fig_dr_limits.{csv,png}``, return both paths."""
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
    ok = df["gain_minus_mean"].notna()
    print(f"wrote {csv} and {png} in {time.perf_counter() - t0:.1f} s")
    print(f"gain at r - Delta^-: {df.loc[ok, 'gain_minus_min'].min():.4f} .. {df.loc[ok, 'gain_minus_max'].max():.4f}; "
          f"at r + Delta^+ (finite): {df['gain_plus_min'].min():.4f} .. {df['gain_plus_max'].max():.4f}; "
          f"widest phi band: {(df['gain_minus_max'] - df['gain_minus_min']).max():.2e} (minus), "
          f"{(df['gain_plus_max'] - df['gain_plus_min']).max():.2e} (plus)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
