#!/usr/bin/env python3
"""The table of docs/scenes.md from a street study's aggregate (``scenarios/street_canyon.toml``).

Per r0, speed and scheme: the runs, the mean and 5th-percentile gain (against the best focused beam
on the traced channel), the LoS share of the TTIs, the mean gain while the LoS is blocked, the share
of estimations locked on a reflection, the share of blockages reacquired (gain back at kappa) and the
mean time that took, and the spectral efficiency. tests/test_readme_tables.py checks that the page
carries the published aggregate's table.

    python tools/street_canyon.py docs/results/street_canyon_aggregate.csv
"""

from __future__ import annotations

import argparse
import csv
import math
import sys
from pathlib import Path


def _f(value: str, fmt: str, scale: float = 1.0) -> str:
    x = float(value) if value not in ("", None) else math.nan  # pandas writes NaN as an empty field
    return "-" if math.isnan(x) else format(x * scale, fmt)


def table(rows: list[dict]) -> list[str]:
    """The markdown lines of the table (module docstring), rows in the aggregate's order."""
    lines = ["| r0 [m] | speed [m/s] | scheme | runs | mean gain | p05 gain | LoS share | gain blocked | "
             "reflection locks | reacquired | reacquire [ms] | SE [bit/s/Hz] |",
             "|" + "---|" * 12]
    for r in rows:
        lines.append(f"| {float(r['r0']):g} | {float(r['speed']):g} | {r['scheme']} | {r['n_trajectories']} | "
                     f"{_f(r['mean_gain'], '.3f')} | {_f(r['gain_p05'], '.3f')} | {_f(r['los_fraction'], '.0%')} | "
                     f"{_f(r['mean_gain_blocked'], '.2f')} | {_f(r['reflection_lock_share'], '.0%')} | "
                     f"{_f(r['reacquired_share'], '.0%')} | {_f(r['mean_reacquire_s'], '.1f', 1e3)} | "
                     f"{_f(r['mean_spectral_efficiency'], '.2f')} |")
    return lines


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("aggregate", type=Path, help="the study's aggregate.csv")
    args = p.parse_args(argv)
    if not args.aggregate.is_file():
        p.error(f"aggregate must be an existing aggregate.csv (got {str(args.aggregate)!r})")
    with open(args.aggregate, newline="") as f:
        rows = list(csv.DictReader(f))
    missing = {"los_fraction", "reflection_lock_share"} - set(rows[0] if rows else ())
    if missing:
        p.error(f"aggregate must be a scene study's (no column {sorted(missing)[0]!r} in {str(args.aggregate)!r})")
    print("\n".join(table(rows)))
    return 0


if __name__ == "__main__":
    sys.exit(main())
