#!/usr/bin/env python3
"""The table of docs/scenes.md from a street study's aggregate (``scenarios/street_canyon.toml``), beside the
same points in the chapter's channel (``scenarios/street_canyon_free.toml``).

Per r0, speed and scheme: the runs; the mean gain (in the street against the best focused beam on
the traced channel), the outage (the share of TTIs below kappa) and the spectral efficiency, each in
the street / in the LoS-plus-scatterer channel; then the street's own: the LoS share of the TTIs,
the mean gain while the LoS is blocked, the share of estimations locked on a reflection, the share of
blockages reacquired (gain back at kappa) and the mean time that took. tests/test_readme_tables.py
checks that the page carries the published aggregates' table.

    python tools/street_canyon.py docs/results/street_canyon_aggregate.csv docs/results/street_canyon_free_aggregate.csv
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


def _key(row: dict) -> tuple:
    return float(row["r0"]), float(row["speed"]), row["scheme"]


def table(rows: list[dict], free: list[dict]) -> list[str]:
    """The markdown lines of the table (module docstring), in the street aggregate's order."""
    other = {_key(r): r for r in free}
    lines = ["| r0 [m] | speed [m/s] | scheme | runs | mean gain street / free | outage street / free | "
             "SE street / free [bit/s/Hz] | LoS share | gain blocked | reflection locks | reacquired | "
             "reacquire [ms] |",
             "|" + "---|" * 12]
    for r in rows:
        f = other.get(_key(r))
        pair = (lambda col, fmt: f"{_f(r[col], fmt)} / {_f(f[col], fmt) if f is not None else '-'}")
        lines.append(f"| {float(r['r0']):g} | {float(r['speed']):g} | {r['scheme']} | {r['n_trajectories']} | "
                     f"{pair('mean_gain', '.3f')} | {pair('frac_below_kappa', '.1%')} | "
                     f"{pair('mean_spectral_efficiency', '.2f')} | {_f(r['los_fraction'], '.0%')} | "
                     f"{_f(r['mean_gain_blocked'], '.2f')} | {_f(r['reflection_lock_share'], '.0%')} | "
                     f"{_f(r['reacquired_share'], '.0%')} | {_f(r['mean_reacquire_s'], '.1f', 1e3)} |")
    return lines


def _read(path: Path) -> list[dict]:
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("aggregate", type=Path, help="the street study's aggregate.csv")
    p.add_argument("free", type=Path, help="the same points' aggregate.csv in the chapter's channel")
    args = p.parse_args(argv)
    for name in ("aggregate", "free"):
        path = getattr(args, name)
        if not path.is_file():
            p.error(f"{name} must be an existing aggregate.csv (got {str(path)!r})")
    rows = _read(args.aggregate)
    missing = {"los_fraction", "reflection_lock_share"} - set(rows[0] if rows else ())
    if missing:
        p.error(f"aggregate must be a scene study's (no column {sorted(missing)[0]!r} in {str(args.aggregate)!r})")
    print("\n".join(table(rows, _read(args.free))))
    return 0


if __name__ == "__main__":
    sys.exit(main())
