#!/usr/bin/env python3
"""Estimations timed by the SINR against the gain's, cell by cell: ``scenarios/ldma_sinr.toml`` against the
zero-forcing rows of ``scenarios/ldma.toml`` (the same seed and points, so the same cells).

Reads the two studies' per-cell ``summary.csv``, pairs their cells by (point, scheme, trajectory) and
writes, per point and scheme, the cells both hold, each rule's mean sum SE, worst-UE SE, mean SINR,
pilot overhead and UL bursts, FDMA's sum SE on the same cells, and the paired difference of the sum
SE (SINR-timed minus gain-timed) with its standard error. ``--table`` prints the markdown table
docs/ldma.md carries (tests/test_readme_tables.py checks that the two agree).

    python tools/ldma_sinr.py --sinr out/ldma_sinr/summary.csv --ldma out/ldma/summary.csv \\
        --out docs/results/ldma_sinr_paired.csv
    python tools/ldma_sinr.py --table docs/results/ldma_sinr_paired.csv
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path

POINT = ("scheme", "r0", "cell.users", "cell.layout")
MEASURES = ("sum_spectral_efficiency", "worst_spectral_efficiency", "mean_sinr_db", "pilot_overhead", "n_bursts")
SHORT = {"sum_spectral_efficiency": "sum_se", "worst_spectral_efficiency": "worst_se", "mean_sinr_db": "mean_sinr_db",
         "pilot_overhead": "overhead", "n_bursts": "bursts"}


def _key(row: dict) -> tuple:
    return (row["scheme"], float(row["r0"]), int(row["cell.users"]), row["cell.layout"], int(row["trajectory_index"]))


def _mean(values: list[float]) -> float:
    return sum(values) / len(values)


def mean_and_stderr(diff: list[float]) -> tuple[float, float]:
    """The mean of paired differences and its standard error (NaN with one pair)."""
    m = _mean(diff)
    var = sum((d - m) ** 2 for d in diff) / (len(diff) - 1) if len(diff) > 1 else math.nan
    return m, (math.sqrt(var / len(diff)) if var == var else math.nan)


def paired(sinr_rows: list[dict], ldma_rows: list[dict]) -> list[dict]:
    """One row per point and scheme: the cells both studies hold, compared (module docstring)."""
    gain = {_key(r): r for r in ldma_rows if r["cell.access"] == "ldma" and r["cell.beamformer"] == "focused_zf"}
    fdma = {_key(r): r for r in ldma_rows if r["cell.access"] == "fdma"}
    points: dict = {}
    for r in sinr_rows:
        k = _key(r)
        if k in gain and k in fdma:
            points.setdefault(k[:4], []).append((r, gain[k], fdma[k]))
    out = []
    for (scheme, r0, users, layout), cells in sorted(points.items(), key=lambda kv: (kv[0][0], kv[0][3], kv[0][1], kv[0][2])):
        row = {"scheme": scheme, "r0": r0, "users": users, "layout": layout, "cells": len(cells),
               "fdma_sum_se": _mean([float(f["sum_spectral_efficiency"]) for _, _, f in cells])}
        for name in MEASURES:
            row[f"gain_{SHORT[name]}"] = _mean([float(g[name]) for _, g, _ in cells])
            row[f"sinr_{SHORT[name]}"] = _mean([float(s[name]) for s, _, _ in cells])
        diff = [float(s["sum_spectral_efficiency"]) - float(g["sum_spectral_efficiency"]) for s, g, _ in cells]
        row["diff_sum_se"], row["diff_sum_se_stderr"] = mean_and_stderr(diff)
        out.append(row)
    return out


def table(rows: list[dict], users: tuple[int, ...] = (2, 4, 8)) -> list[str]:
    """The markdown table of docs/ldma.md: per scheme, layout and r0, at each K the sum SE timed by the gain /
    by the SINR (the paired difference +- its standard error) and the pilot overhead of each."""
    by = {(r["scheme"], r["layout"], float(r["r0"]), int(r["users"])): r for r in rows}
    head = "| scheme | users | r0 [m] | " + " | ".join(
        f"K = {k}: sum SE gain / SINR (difference) | overhead gain / SINR" for k in users) + " |"
    lines = [head, "|" + "---|" * (3 + 2 * len(users))]
    for scheme in sorted({k[0] for k in by}):
        for layout in ("azimuth", "same"):
            for r0 in sorted({k[2] for k in by}):
                cells = []
                for k in users:
                    r = by.get((scheme, layout, r0, k))
                    if r is None:
                        cells += ["", ""]
                        continue
                    cells.append(f"{float(r['gain_sum_se']):.1f} / {float(r['sinr_sum_se']):.1f} "
                                 f"({float(r['diff_sum_se']):+.1f} +- {float(r['diff_sum_se_stderr']):.1f})")
                    cells.append(f"{100 * float(r['gain_overhead']):.0f} % / {100 * float(r['sinr_overhead']):.0f} %")
                if any(cells):
                    name = "spread" if layout == "azimuth" else "stacked"
                    lines.append(f"| {scheme} | {name} | {r0:g} | " + " | ".join(cells) + " |")
    return lines


def _read(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def pair_main(argv, *, doc: str, flag: str, help_: str, pairs, table_of) -> int:
    """The command line of a pairing tool: ``flag`` (the variant study's summary.csv), ``--ldma``, ``--out`` write
    ``pairs(variant rows, ldma rows)``; ``--table`` prints ``table_of`` a paired CSV."""
    p = argparse.ArgumentParser(description=doc, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument(flag, type=Path, help=help_)
    p.add_argument("--ldma", type=Path, help="scenarios/ldma.toml's summary.csv")
    p.add_argument("--out", type=Path, help="write the paired rows here (CSV)")
    p.add_argument("--table", type=Path, help="print the markdown table of this paired CSV")
    args = p.parse_args(argv)
    variant = getattr(args, flag.lstrip("-").replace("-", "_"))
    if args.table is not None:
        if not args.table.is_file():
            p.error(f"--table must be an existing paired CSV (got {str(args.table)!r})")
        print("\n".join(table_of(_read(args.table))))
        return 0
    if variant is None or args.ldma is None or args.out is None:
        p.error(f"{flag}, --ldma and --out are needed together (or --table alone)")
    for name, path in ((flag, variant), ("--ldma", args.ldma)):
        if not path.is_file():
            p.error(f"{name} must be an existing summary.csv (got {str(path)!r})")
    rows = pairs(_read(variant), _read(args.ldma))
    if not rows:
        p.error("the two studies share no cell (the same seed and points are needed)")
    tmp = args.out.with_suffix(args.out.suffix + ".tmp")
    with open(tmp, "w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=list(rows[0]))
        w.writeheader()
        w.writerows(rows)
    tmp.replace(args.out)
    print(f"{len(rows)} points, {sum(r['cells'] for r in rows)} paired cells -> {args.out}")
    return 0


def main(argv=None) -> int:
    return pair_main(argv, doc=__doc__, flag="--sinr", help_="scenarios/ldma_sinr.toml's summary.csv", pairs=paired,
                     table_of=table)


if __name__ == "__main__":
    sys.exit(main())
