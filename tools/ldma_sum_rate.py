#!/usr/bin/env python3
"""The sum-rate design against zero forcing and FDMA, cell by cell: ``scenarios/ldma_sum_rate.toml`` against the
``focused_zf``, ``focused_mf`` and FDMA rows of ``scenarios/ldma.toml`` (the same seed and points, so the same cells).

Reads the two studies' per-cell ``summary.csv``, pairs their cells by (point, scheme, trajectory) and
writes, per point and scheme, the cells all four hold, each design's mean sum SE and worst-UE SE, the
sum-rate design's cost (designs and design seconds per cell), and the paired difference of the sum SE
(sum rate minus zero forcing) with its standard error. ``--table`` prints the markdown table
docs/ldma.md carries (tests/test_readme_tables.py checks that the two agree).

    python tools/ldma_sum_rate.py --sum-rate out/ldma_sum_rate/summary.csv --ldma out/ldma/summary.csv \\
        --out docs/results/ldma_sum_rate_paired.csv
    python tools/ldma_sum_rate.py --table docs/results/ldma_sum_rate_paired.csv
"""

from __future__ import annotations

import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent))
from ldma_sinr import _key, _mean, mean_and_stderr, pair_main  # noqa: E402 - the pairing of the two LDMA tools is one

DESIGNS = ("fdma", "zf", "mf", "sum_rate")


def paired(sum_rate_rows: list[dict], ldma_rows: list[dict]) -> list[dict]:
    """One row per point and scheme: the cells every design holds, compared (module docstring)."""
    by = {
        "zf": {_key(r): r for r in ldma_rows if r["cell.access"] == "ldma" and r["cell.beamformer"] == "focused_zf"},
        "mf": {_key(r): r for r in ldma_rows if r["cell.access"] == "ldma" and r["cell.beamformer"] == "focused_mf"},
        "fdma": {_key(r): r for r in ldma_rows if r["cell.access"] == "fdma"},
    }
    points: dict = {}
    for r in sum_rate_rows:
        k = _key(r)
        if all(k in by[d] for d in ("zf", "mf", "fdma")):
            points.setdefault(k[:4], []).append({"sum_rate": r, **{d: by[d][k] for d in ("zf", "mf", "fdma")}})
    out = []
    for (scheme, r0, users, layout), cells in sorted(points.items(), key=lambda kv: (kv[0][0], kv[0][3], kv[0][1], kv[0][2])):
        row = {"scheme": scheme, "r0": r0, "users": users, "layout": layout, "cells": len(cells)}
        for d in DESIGNS:
            row[f"{d}_sum_se"] = _mean([float(c[d]["sum_spectral_efficiency"]) for c in cells])
            row[f"{d}_worst_se"] = _mean([float(c[d]["worst_spectral_efficiency"]) for c in cells])
        row["sum_rate_designs"] = _mean([float(c["sum_rate"]["n_designs"]) for c in cells])
        row["sum_rate_design_s"] = _mean([float(c["sum_rate"]["design_time_s"]) for c in cells])
        diff = [float(c["sum_rate"]["sum_spectral_efficiency"]) - float(c["zf"]["sum_spectral_efficiency"]) for c in cells]
        row["diff_sum_se"], row["diff_sum_se_stderr"] = mean_and_stderr(diff)
        out.append(row)
    return out


def table(rows: list[dict], users: tuple[int, ...] = (2, 4, 8, 10)) -> list[str]:
    """The markdown table of docs/ldma.md: per scheme, layout and r0, at each K FDMA's sum SE, zero forcing's and
    the sum-rate design's (the paired difference +- its standard error)."""
    by = {(r["scheme"], r["layout"], float(r["r0"]), int(r["users"])): r for r in rows}
    head = "| scheme | users | r0 [m] | " + " | ".join(f"K = {k}: FDMA / ZF / sum rate (difference)" for k in users) + " |"
    lines = [head, "|" + "---|" * (3 + len(users))]
    for scheme in sorted({k[0] for k in by}):
        for layout in ("azimuth", "same"):
            for r0 in sorted({k[2] for k in by}):
                cells = []
                for k in users:
                    r = by.get((scheme, layout, r0, k))
                    cells.append("" if r is None else
                                 f"{float(r['fdma_sum_se']):.1f} / {float(r['zf_sum_se']):.1f} / "
                                 f"{float(r['sum_rate_sum_se']):.1f} ({float(r['diff_sum_se']):+.1f} +- "
                                 f"{float(r['diff_sum_se_stderr']):.1f})")
                if any(cells):
                    name = "spread" if layout == "azimuth" else "stacked"
                    lines.append(f"| {scheme} | {name} | {r0:g} | " + " | ".join(cells) + " |")
    return lines


def main(argv=None) -> int:
    return pair_main(argv, doc=__doc__, flag="--sum-rate", help_="scenarios/ldma_sum_rate.toml's summary.csv",
                     pairs=paired, table_of=table)


if __name__ == "__main__":
    sys.exit(main())
