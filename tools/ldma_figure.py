#!/usr/bin/env python3
"""The LDMA study's figure: a cell's mean sum SE against K, FDMA against LDMA, with tracking and from exact positions.

One panel per (layout, r0): FDMA, one zero-forcing design (ZF) and zero forcing with the fewer-users
safeguard (ZF+S) under Algorithm 2 (solid) and ``predictive`` (dashed), and ZF+S from exact
positions (the genie's beams, black): the gap to it is what tracking costs. From the aggregates of
``scenarios/ldma.toml``, ``scenarios/ldma_safeguard.toml`` and ``scenarios/ldma_genie.toml``.

    python tools/ldma_figure.py [--results docs/results] [--out docs/figures/ldma_sum_se.png]
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import pandas as pd

ROOT = Path(__file__).resolve().parents[1]
LAYOUTS = (("azimuth", "users spread over 120 degrees"), ("same", "users stacked at one azimuth"))
STYLE = {"adaptive": "-", "predictive": "--"}
COLOURS = {"FDMA": "0.55", "ZF": "tab:blue", "ZF+S": "tab:green"}


def curves(results: Path) -> dict:
    """{(layout, r0): [(label, scheme, K values, sum SE values)]} from the three aggregates."""
    main = pd.read_csv(results / "ldma_aggregate.csv")
    safe = pd.read_csv(results / "ldma_safeguard_aggregate.csv")
    genie = pd.read_csv(results / "ldma_genie_aggregate.csv")
    out: dict = {}
    for layout, _ in LAYOUTS:
        for r0 in sorted(main["r0"].unique()):
            lines = []
            at = (main["cell.layout"] == layout) & (main["r0"] == r0)
            for scheme in STYLE:
                mine = main[at & (main["scheme"] == scheme)]
                picks = {"FDMA": mine[mine["cell.access"] == "fdma"],
                         "ZF": mine[(mine["cell.access"] == "ldma") & (mine["cell.beamformer"] == "focused_zf")],
                         "ZF+S": safe[(safe["cell.layout"] == layout) & (safe["r0"] == r0) & (safe["scheme"] == scheme)]}
                for label, rows in picks.items():
                    rows = rows.sort_values("cell.users")
                    lines.append((label, scheme, rows["cell.users"].to_numpy(),
                                  rows["mean_sum_spectral_efficiency"].to_numpy()))
            g = genie[(genie["cell.layout"] == layout) & (genie["r0"] == r0) & (genie["cell.access"] == "ldma")
                      & (genie["cell.groups"] == "auto")].sort_values("cell.users")
            lines.append(("ZF+S", "genie", g["cell.users"].to_numpy(), g["mean_sum_spectral_efficiency"].to_numpy()))
            out[(layout, float(r0))] = lines
    return out


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--results", type=Path, default=ROOT / "docs" / "results")
    p.add_argument("--out", type=Path, default=ROOT / "docs" / "figures" / "ldma_sum_se.png")
    args = p.parse_args(argv)
    for name in ("ldma", "ldma_safeguard", "ldma_genie"):
        if not (args.results / f"{name}_aggregate.csv").is_file():
            print(f"ldma_figure: {args.results / f'{name}_aggregate.csv'} does not exist", file=sys.stderr)
            return 2
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    data = curves(args.results)
    r0s = sorted({r0 for _, r0 in data})
    fig, axes = plt.subplots(len(LAYOUTS), len(r0s), figsize=(13, 7.5), sharex=True, constrained_layout=True)
    for i, (layout, title) in enumerate(LAYOUTS):
        for j, r0 in enumerate(r0s):
            ax = axes[i][j]
            for label, scheme, k, se in data[(layout, r0)]:
                if scheme == "genie":
                    ax.plot(k, se, "k:", marker="s", ms=4, label="ZF+S, exact positions")
                else:
                    name = "Algorithm 2" if scheme == "adaptive" else scheme
                    ax.plot(k, se, STYLE[scheme], color=COLOURS[label], marker="o", ms=3, label=f"{label}, {name}")
            ax.set_title(f"r0 = {r0:g} m, {title}", fontsize=10)
            ax.set_xticks([1, 2, 4, 8, 10])
            ax.grid(alpha=0.3)
            if j == 0:
                ax.set_ylabel("mean sum SE [bit/s/Hz]")
            if i == len(LAYOUTS) - 1:
                ax.set_xlabel("users K")
    axes[0][0].legend(fontsize=8, loc="upper left")
    fig.suptitle("One DMA, K users: FDMA against LDMA (ZF: one zero-forcing design; ZF+S: with the fewer-users "
                 "safeguard)", fontsize=11)
    args.out.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(args.out, dpi=110)
    print(f"wrote {args.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
