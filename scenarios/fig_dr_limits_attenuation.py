"""Chapter Fig. "Dr limits with attenuation": Delta^{+-}_50 versus N_e for lossless and lossy microstrips.

For N_e from 200 to 10^4, alpha in {0 (lossless), 0.7381 (Duroid 5880), 0.8629 (RO 3003)} 1/m,
r = 28 m, phi = pi/4, kappa = 0.5 and z0 = -(N_e - 1) d_e / 2 for each N_e (the centred array):

* the closed form Delta^{+-}_50(r, alpha) of eq. (Dr) with a_kappa solved on the lossy
  correlation I(x, alpha) (``nfsim.depth_limits``), lines;
* the brute-force limits on the (lossy) array, where the exact tapered correlation first falls
  to kappa (``nfsim.depth_limits_exact``), markers, for every N_e of the table;
* w = 0.5 N_e d_e alpha (the attenuation exponent at the strip's midpoint; the chapter says
  attenuation matters once w > 3.1) and the relative difference lossy vs lossless.

The chapter says lossy and lossless limits are "identical for N_e <= 2000"; :func:`summary`
measures how far apart they are. The brute force dominates the run time (about 1000 exact
correlations of N = 10 N_e elements per point), so it runs on ``--workers`` processes (default
2); the result does not depend on the number of workers.

Run ``python scenarios/fig_dr_limits_attenuation.py [--out DIR] [--workers K]`` (default
``out/figures``); it writes ``fig_dr_limits_attenuation.{png,csv}`` and
``fig_dr_limits_attenuation_summary.csv``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from concurrent.futures import ProcessPoolExecutor
from pathlib import Path

import matplotlib

matplotlib.use("Agg")  # headless: scripts and tests never open a window
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
import pandas as pd  # noqa: E402

import nfsim  # noqa: E402
from nfsim._validate import NfsimValueError, check_fraction, check_int, check_real  # noqa: E402

NAME = "fig_dr_limits_attenuation"
KAPPA = 0.5
RANGE = 28.0
AZIMUTH = np.pi / 4
# Chapter Sec. 3.2, after [Balanis, Table 14.1]: strip width lambda/2, height lambda/20, 30 GHz.
ATTENUATIONS = {0.0: "lossless", 0.7381: "Duroid 5880", 0.8629: "RO 3003"}
W_THRESHOLD = 3.1  # the chapter's w beyond which attenuation becomes significant


def default_n_elements(n: int = 15) -> np.ndarray:
    """``n`` geometric values of N_e in [200, 10^4] (rounded), plus 2000, the chapter's boundary.

    The brute force costs about 3.5e-4 s per element per strip and point (1000 exact
    correlations of N = 10 N_e elements), i.e. 0.15 s x sum(N_e) per attenuation: 15 + 1 values
    keep the full run near 25 s on two free cores (25 + 1 values took 45-66 s on a shared machine).
    """
    return np.unique(np.r_[np.round(np.geomspace(200, 10_000, n)), 2000]).astype(int)


def _array(base: nfsim.DMA, n_elements: int, alpha: float) -> nfsim.DMA:
    """The base DMA with N_e elements per strip, centred (z0 = -(N_e - 1) d_e / 2), attenuation alpha."""
    return base.replace(n_elements=int(n_elements), attenuation=float(alpha)).centred()


def _exact(task):
    """One brute-force point (a module-level function so that worker processes can run it)."""
    base, n_elements, alpha, r, phi, kappa = task
    minus, plus = nfsim.depth_limits_exact(_array(base, n_elements, alpha), r, phi, kappa)
    return float(minus), float(plus)


def compute(
    n_elements=None,
    attenuations=tuple(ATTENUATIONS),
    *,
    r: float = RANGE,
    phi: float = AZIMUTH,
    kappa: float = KAPPA,
    base: nfsim.DMA | None = None,
    workers: int = 1,
) -> pd.DataFrame:
    """Closed-form and brute-force Delta^{+-}_kappa(r, alpha) for every (N_e, alpha), eq. (Dr), Sec. 3.2.

    Parameters
    ----------
    n_elements : array_like of int, optional
        N_e values (>= 2); default :func:`default_n_elements`.
    attenuations : sequence of float
        alpha values in 1/m (>= 0); must include 0, the lossless reference of the differences.
    r, phi : float
        The UE's polar range [m] and azimuth [rad] (defaults 28 m, pi/4).
    kappa : float
        The gain fraction (default 0.5).
    base : DMA, optional
        Everything but N_e, z0 and alpha (default: the chapter's DMA).
    workers : int
        Processes for the brute force (1: in this process). The numbers do not depend on it.

    Returns
    -------
    pandas.DataFrame
        One row per (N_e, alpha), sorted by alpha then N_e. ``depth_*_m`` are the closed forms,
        ``depth_*_exact_m`` the brute force; ``*_rel_diff_lossless`` = lossy / lossless - 1 for the
        closed form, ``*_exact_rel_diff_lossless`` the same for the brute force, and
        ``*_closed_rel_err`` = closed / brute force - 1. ``r_lim_m`` is r_lim,kappa(alpha).
    """
    base = nfsim.DMA() if base is None else base
    ne = np.atleast_1d(check_real("n_elements", default_n_elements() if n_elements is None else n_elements, ge=2)).ravel()
    if np.any(ne != np.round(ne)):
        raise NfsimValueError(f"'n_elements' must be integers (got {float(ne[ne != np.round(ne)][0])!r})")
    ne = ne.astype(int)
    alphas = np.atleast_1d(check_real("attenuations", attenuations, ge=0.0))
    if not np.any(alphas == 0.0):
        raise NfsimValueError(f"'attenuations' must include 0, the lossless reference (got {alphas.tolist()})")
    r = float(check_real("r", r, gt=0.0))
    phi = float(check_real("phi", phi, ge=0.0, le=np.pi))
    kappa = float(check_fraction("kappa", kappa))
    workers = check_int("workers", workers, ge=1)

    rows = []
    for alpha in alphas:
        for n in ne:
            dma = _array(base, n, alpha)
            minus, plus = nfsim.depth_limits(dma, r, kappa)
            rows.append({
                "n_elements": int(n),
                "alpha_per_m": float(alpha),
                "substrate": ATTENUATIONS.get(float(alpha), f"alpha={alpha:g}"),
                "strip_length_m": dma.strip_length,
                "height_m": dma.height,
                "w": 0.5 * n * dma.element_spacing * alpha,
                "r_lim_m": float(nfsim.focus_limit_range(dma, kappa)),
                "r_m": r,
                "phi_rad": phi,
                "depth_minus_m": float(minus),
                "depth_plus_m": float(plus),
            })
    df = pd.DataFrame(rows)

    # Brute force, largest arrays first so that the workers finish together.
    tasks = [(base, int(n), float(a), r, phi, kappa) for a, n in zip(df["alpha_per_m"], df["n_elements"])]
    order = np.argsort(-df["n_elements"].to_numpy(), kind="stable")
    if workers == 1:
        results = [_exact(tasks[i]) for i in order]
    else:
        with ProcessPoolExecutor(max_workers=workers) as pool:
            results = list(pool.map(_exact, [tasks[i] for i in order]))
    exact = np.empty((len(tasks), 2))
    exact[order] = results
    df["depth_minus_exact_m"], df["depth_plus_exact_m"] = exact[:, 0], exact[:, 1]

    lossless = df[df["alpha_per_m"] == 0.0].set_index("n_elements")
    for col, out in (("depth_minus_m", "minus_rel_diff_lossless"), ("depth_plus_m", "plus_rel_diff_lossless"),
                     ("depth_minus_exact_m", "minus_exact_rel_diff_lossless"),
                     ("depth_plus_exact_m", "plus_exact_rel_diff_lossless")):
        ref = lossless[col].reindex(df["n_elements"]).to_numpy()
        with np.errstate(invalid="ignore"):  # inf / inf where Delta^+ is infinite in both
            df[out] = df[col].to_numpy() / ref - 1.0
    with np.errstate(invalid="ignore"):
        df["minus_closed_rel_err"] = df["depth_minus_m"] / df["depth_minus_exact_m"] - 1.0
        df["plus_closed_rel_err"] = df["depth_plus_m"] / df["depth_plus_exact_m"] - 1.0
    return df.sort_values(["alpha_per_m", "n_elements"], kind="stable").reset_index(drop=True)


def summary(df: pd.DataFrame, n_max: int = 2000) -> pd.DataFrame:
    """Per alpha, the largest |relative difference| over N_e <= ``n_max``: lossy vs lossless, closed vs exact.

    ``closed_*`` compare the lossy closed form with the lossless one (the chapter's "identical for
    N_e <= 2000"), ``exact_*`` the same on the brute force, ``closed_vs_exact_*`` the closed form
    with the brute force of the same array. Delta^+ is compared where it is finite (``*_plus_*``)
    and, separately, only where r <= r_lim / 2 (``*_plus_*_tight``): close to r_lim, Delta^+ =
    r^2 / (r_lim - r) turns any small change of r_lim into a large one of Delta^+.
    """
    sel = df[df["n_elements"] <= n_max]
    tight = sel[sel["r_m"] <= 0.5 * sel["r_lim_m"]]

    def worst(table, col):
        def one(s):
            return float(np.nanmax(np.abs(s))) if s.notna().any() else np.nan

        return table.groupby("alpha_per_m")[col].apply(one)

    out = pd.DataFrame({
        "closed_minus_max_rel_diff": worst(sel, "minus_rel_diff_lossless"),
        "closed_plus_max_rel_diff": worst(sel, "plus_rel_diff_lossless"),
        "closed_plus_max_rel_diff_tight": worst(tight, "plus_rel_diff_lossless"),
        "exact_minus_max_rel_diff": worst(sel, "minus_exact_rel_diff_lossless"),
        "exact_plus_max_rel_diff": worst(sel, "plus_exact_rel_diff_lossless"),
        "exact_plus_max_rel_diff_tight": worst(tight, "plus_exact_rel_diff_lossless"),
        "closed_vs_exact_minus_max_rel_err": worst(sel, "minus_closed_rel_err"),
        "closed_vs_exact_plus_max_rel_err": worst(sel, "plus_closed_rel_err"),
        "closed_vs_exact_plus_max_rel_err_tight": worst(tight, "plus_closed_rel_err"),
    })
    out.insert(0, "n_elements_max", n_max)
    out.insert(1, "w_max", sel.groupby("alpha_per_m")["w"].max())
    return out.reset_index()


_STYLE = {0.0: ("-", "s"), 0.7381: ("--", "^"), 0.8629: (":", "o")}


def plot(df: pd.DataFrame, path: Path, *, kappa: float = KAPPA, dpi: int = 110) -> Path:
    """Two panels: (a) Delta^- on the left axis, Delta^+ on the right; (b) both on one axis (the chapter's inset)."""
    k = round(100 * kappa)
    fig, (ax, bx) = plt.subplots(1, 2, figsize=(13.0, 5.6), layout="constrained")
    ax2 = ax.twinx()
    c_minus, c_plus = "tab:blue", "tab:red"
    handles = []
    for i, (alpha, g) in enumerate(df.groupby("alpha_per_m", sort=True)):
        ls, mk = _STYLE.get(alpha, ("-.", "d"))
        name = g["substrate"].iloc[0] + ("" if alpha == 0 else rf", $\alpha$={alpha:g}/m")
        ne = g["n_elements"]
        plus = g["depth_plus_m"].where(np.isfinite(g["depth_plus_m"]))
        plus_x = g["depth_plus_exact_m"].where(np.isfinite(g["depth_plus_exact_m"]))
        mk_kw = dict(ls="none", marker=mk, ms=5, mfc="none", mew=1.0)
        for axis, minus_axis in ((ax, ax), (bx, bx)):
            plus_axis = ax2 if axis is ax else bx
            minus_axis.plot(ne, g["depth_minus_m"], ls, color=c_minus, lw=1.5)
            minus_axis.plot(ne, g["depth_minus_exact_m"], color=c_minus, **mk_kw)
            plus_axis.plot(ne, plus, ls, color=c_plus, lw=1.5)
            plus_axis.plot(ne, plus_x, color=c_plus, **mk_kw)
        handles.append(plt.Line2D([], [], color="k", ls=ls, marker=mk, mfc="none", label=name))
    handles += [
        plt.Line2D([], [], color="k", ls="-", label="closed form, eq. (Dr) (lines)"),
        plt.Line2D([], [], color="0.5", ls="none", marker="D", mfc="none",
                   label="brute force, exact (lossy) correlation (open markers)"),
        plt.Line2D([], [], color=c_minus, lw=3, label=rf"$\Delta^-_{{{k}}}$"),
        plt.Line2D([], [], color=c_plus, lw=3, label=rf"$\Delta^+_{{{k}}}$"),
    ]
    d_e = float(df["strip_length_m"].iloc[0] / (df["n_elements"].iloc[0] - 1))
    for axis in (ax, bx):
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel(r"elements per microstrip $N_e$")
        axis.grid(True, which="both", alpha=0.25)
        axis.axvline(2000, color="0.3", lw=0.9, ls="-.")
        for alpha in (a for a in df["alpha_per_m"].unique() if a > 0):
            # w = 0.5 N_e d_e alpha = 3.1: where the chapter expects the losses to start to matter
            n_w = W_THRESHOLD / (0.5 * d_e * alpha)
            axis.axvline(n_w, color="0.6", lw=0.8, ls=_STYLE.get(alpha, ("-.", ""))[0])
    ax.text(2000 * 1.04, 0.98, r"$N_e$=2000", transform=ax.get_xaxis_transform(), va="top", fontsize=8)
    bx.text(2000 * 1.04, 0.98, r"$N_e$=2000", transform=bx.get_xaxis_transform(), va="top", fontsize=8)
    handles.append(plt.Line2D([], [], color="0.6", lw=0.8, label=r"$w=0.5N_ed_e\alpha$ = 3.1 (grey verticals)"))
    ax.set_ylabel(r"$\Delta^-_{%d}(r)$ [m]" % k, color=c_minus)
    ax2.set_ylabel(r"$\Delta^+_{%d}(r)$ [m]" % k, color=c_plus)
    ax2.set_yscale("log")
    bx.set_ylabel(r"$\Delta^\pm_{%d}(r)$ [m] (common axis)" % k)
    r, phi = float(df["r_m"].iloc[0]), float(df["phi_rad"].iloc[0])
    ax.set_title(rf"(a) range limits, r = {r:g} m, $\phi$ = {phi / np.pi:.3g}$\pi$, $z_0=-(N_e-1)d_e/2$", fontsize=10)
    bx.set_title(r"(b) both limits on one axis: $\Delta^+\to\Delta^-$ as $N_e$ grows", fontsize=10)
    fig.legend(handles=handles, loc="outside lower center", ncol=4, fontsize=8, frameon=False)
    path = Path(path)
    fig.savefig(path, dpi=dpi)
    plt.close(fig)
    return path


def run(out: Path | str = "out/figures", *, dpi: int = 110, **grid) -> tuple[pd.DataFrame, Path, Path]:
    """Compute (``grid`` goes to :func:`compute`), write the CSV, the summary CSV and the PNG into ``out``."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    df = compute(**grid)
    csv = out / f"{NAME}.csv"
    df.to_csv(csv, index=False, float_format="%.10g")
    summary(df).to_csv(out / f"{NAME}_summary.csv", index=False, float_format="%.6g")
    png = plot(df, out / f"{NAME}.png", kappa=grid.get("kappa", KAPPA), dpi=dpi)
    return df, csv, png


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--out", default="out/figures", help="output directory (default: out/figures)")
    parser.add_argument("--dpi", type=int, default=110)
    parser.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1),
                        help="processes for the brute force (default: 2, or fewer CPUs)")
    args = parser.parse_args(argv)
    t0 = time.perf_counter()
    df, csv, png = run(args.out, dpi=args.dpi, workers=args.workers)
    print(f"wrote {csv} and {png} in {time.perf_counter() - t0:.1f} s ({args.workers} workers)")
    print(summary(df).set_index("alpha_per_m").T.to_string(float_format=lambda v: f"{v:.4g}"))
    return 0


if __name__ == "__main__":
    sys.exit(main())
