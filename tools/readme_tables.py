#!/usr/bin/env python3
"""The README's result tables, as Markdown, from the aggregate CSVs of the studies.

    python tools/readme_tables.py [--results docs/results] [--check README.md | --write README.md]

Five tables: the trajectory-aware one (section "Trajectory-aware tracking", from
``trajectory_aware_aggregate.csv``), the multi-user capacity and per-point ones (section "Many
users on one base station", from ``multi_user_capacity.csv`` and ``multi_user_aggregate.csv``) and
the several-BS one (section "Several base stations", from ``multi_bs_aggregate.csv``) and the LDMA
one (section "Many users on one base station", from ``ldma_aggregate.csv``,
``ldma_safeguard_aggregate.csv`` and ``ldma_genie_aggregate.csv``). ``--trajectory-aware``,
``--multi-user-aggregate``, ``--multi-user-capacity``, ``--multi-bs`` and ``--ldma`` (three files) take
other files, such as a finished study folder's ``aggregate.csv`` and ``capacity.csv``.

The cells, per row of the trajectory-aware table (``predictive`` in bold): ``gain_p05`` (``%.3f``)
of Algorithm 2 (``adaptive``), ``predictive``, ``genie`` and ``every_tti``;
``share_tracks_below_kappa_5pct`` in percent (``%.1f``) of the first two; their
``estimations_per_s`` (``%.3g``) and the ratio predictive / Algorithm 2 (``%.2f``); the
``mean_spectral_efficiency`` (``%.2f``) of all four. Rows in the CSV's order of (r0, speed).
Capacity: ``capacity``, written "K+" when it equals ``k_max_studied``. Per point, one row per
(scheme, r0, scheduler) and one column per K: ``share_users_ok`` (``%.0f`` %),
``mean_pilot_overhead`` (``%.1f`` %) and ``mean_sum_spectral_efficiency`` (``%.1f``).
Several BSs: one row per (scheme, spacing, speed), one cell per handover policy (a3 / sensing /
genie) of ``handovers_per_s`` (``%.2f``), ``ping_pong_rate`` (``%.0f`` %), ``interruption_share``
(``%.1f`` %), ``rlf_per_s`` (``%.2f``, a3 / sensing: genie has none), ``mean_spectral_efficiency``
and ``cell_edge_spectral_efficiency`` (``%.2f``).

With ``--check README.md`` the tables are not printed: the README's tables (found by the start of
their header lines) are compared with them line for line; every line that differs is printed and
the exit status is 1 (also when a table is missing; 0 when all are equal, 2 when a file is
missing). With ``--write FILE`` each of the tables found in FILE (the README, or a docs page that
holds one of them) is replaced by the generated one, the rest of the file untouched; exit status 1,
and nothing written, when FILE holds none of them.
"""

from __future__ import annotations

import argparse
import csv
import sys
from pathlib import Path

RESULTS = Path(__file__).resolve().parents[1] / "docs" / "results"
SCHEMES = ("adaptive", "predictive", "genie", "every_tti")
# each table: its name and the start of its header line in the README
TABLES = {"trajectory-aware": "| r0 [m] | speed [m/s] |",
          "multi-user capacity": "| scheme | r0 [m] | capacity",
          "multi-user per point": "| scheme, r0, scheduler |",
          "several-BS": "| scheme | spacing [m] | speed [m/s] |",
          "LDMA": "| scheme | users | r0 [m] | K = 2: FDMA / ZF / ZF+S |"}
POLICIES = ("a3", "sensing", "genie")
LDMA_K = ("2", "4", "8", "10")
LAYOUT_NAMES = {"azimuth": "spread", "same": "stacked"}


def read_rows(path: str | Path) -> list[dict[str, str]]:
    """The rows of a CSV file, as dictionaries of strings."""
    with open(path, newline="") as f:
        return list(csv.DictReader(f))


def _g(text: str) -> str:
    return f"{float(text):g}"


def _table(header: list[str], rows: list[list[str]]) -> list[str]:
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    return lines + ["| " + " | ".join(row) + " |" for row in rows]


def trajectory_aware_table(rows: list[dict[str, str]]) -> list[str]:
    """The trajectory-aware table.

    Parameters
    ----------
    rows : list of dict
        The rows of a ``scenarios/trajectory_aware.toml`` aggregate: ``scheme``, ``r0``, ``speed``,
        ``gain_p05``, ``share_tracks_below_kappa_5pct``, ``estimations_per_s`` and
        ``mean_spectral_efficiency``, every scheme of ``SCHEMES`` at every (r0, speed).

    Returns
    -------
    list of str
        The Markdown lines: header, separator and one row per (r0, speed), in the rows' order.
    """
    by = {(r["scheme"], _g(r["r0"]), _g(r["speed"])): r for r in rows}
    points = list(dict.fromkeys((_g(r["r0"]), _g(r["speed"])) for r in rows))
    out = []
    for point in points:
        s = {scheme: by[(scheme, *point)] for scheme in SCHEMES}

        def cells(column, fmt, schemes=SCHEMES):
            return " / ".join(f"**{fmt(s[k][column])}**" if k == "predictive" else fmt(s[k][column])
                              for k in schemes)

        ratio = float(s["predictive"]["estimations_per_s"]) / float(s["adaptive"]["estimations_per_s"])
        out.append([*point,
                    cells("gain_p05", lambda v: f"{float(v):.3f}"),
                    cells("share_tracks_below_kappa_5pct", lambda v: f"{100 * float(v):.1f} %", SCHEMES[:2]),
                    cells("estimations_per_s", lambda v: f"{float(v):.3g}", SCHEMES[:2]) + f" ({ratio:.2f}x)",
                    cells("mean_spectral_efficiency", lambda v: f"{float(v):.2f}")])
    return _table(["r0 [m]", "speed [m/s]", "p05 gain: Alg. 2 / predictive / genie / every_tti",
                   "tracks > 5 % below kappa: Alg. 2 / predictive",
                   "estimations / s: Alg. 2 / predictive (ratio)",
                   "SE [bit/s/Hz]: Alg. 2 / predictive / genie / every_tti"], out)


def capacity_table(rows: list[dict[str, str]]) -> list[str]:
    """The multi-user capacity table.

    Parameters
    ----------
    rows : list of dict
        The rows of a multi-user ``capacity.csv``: ``scheme``, ``r0``, ``cell.scheduler``,
        ``capacity`` and ``k_max_studied``.

    Returns
    -------
    list of str
        The Markdown lines: one row per (scheme, r0) in the rows' order, one column per scheduler.
    """
    schedulers = list(dict.fromkeys(r["cell.scheduler"] for r in rows))
    keys = list(dict.fromkeys((r["scheme"], _g(r["r0"])) for r in rows))
    by = {(r["scheme"], _g(r["r0"]), r["cell.scheduler"]): r for r in rows}

    def cell(r):
        return r["capacity"] + ("+" if int(r["capacity"]) == int(r["k_max_studied"]) else "")

    return _table(["scheme", "r0 [m]", *(f"capacity, {s}" for s in schedulers)],
                  [[*key, *(cell(by[(*key, s)]) for s in schedulers)] for key in keys])


def per_point_table(rows: list[dict[str, str]]) -> list[str]:
    """The multi-user per-point table.

    Parameters
    ----------
    rows : list of dict
        The rows of a multi-user aggregate: ``scheme``, ``r0``, ``cell.scheduler``, ``n_users``,
        ``share_users_ok``, ``mean_pilot_overhead`` and ``mean_sum_spectral_efficiency``.

    Returns
    -------
    list of str
        The Markdown lines: one row per (scheme, r0, scheduler) in the rows' order, one column per K
        (ascending).
    """
    ks = sorted({int(r["n_users"]) for r in rows})
    keys = list(dict.fromkeys((r["scheme"], _g(r["r0"]), r["cell.scheduler"]) for r in rows))
    by = {(r["scheme"], _g(r["r0"]), r["cell.scheduler"], int(r["n_users"])): r for r in rows}

    def cell(r):
        return (f"{100 * float(r['share_users_ok']):.0f} % / {100 * float(r['mean_pilot_overhead']):.1f} % / "
                f"{float(r['mean_sum_spectral_efficiency']):.1f}")

    return _table(["scheme, r0, scheduler", *(f"K = {k}" for k in ks)],
                  [[f"{scheme}, {r0} m, {sched}", *(cell(by[(scheme, r0, sched, k)]) for k in ks)]
                   for scheme, r0, sched in keys])


def multi_bs_table(rows: list[dict[str, str]]) -> list[str]:
    """The several-BS table.

    Parameters
    ----------
    rows : list of dict
        The rows of a ``scenarios/multi_bs.toml`` aggregate: ``scheme``, ``multi_bs.spacing``, ``speed``,
        ``multi_bs.policy``, ``handovers_per_s``, ``ping_pong_rate``, ``interruption_share``,
        ``rlf_per_s``, ``mean_spectral_efficiency`` and ``cell_edge_spectral_efficiency``, every policy
        of ``POLICIES`` at every (scheme, spacing, speed).

    Returns
    -------
    list of str
        The Markdown lines: one row per (scheme, spacing, speed), the schemes in the rows' order and
        within one the points in theirs.
    """
    by = {(r["scheme"], _g(r["multi_bs.spacing"]), _g(r["speed"]), r["multi_bs.policy"]): r for r in rows}
    keys = list(dict.fromkeys((r["scheme"], _g(r["multi_bs.spacing"]), _g(r["speed"])) for r in rows))
    schemes = list(dict.fromkeys(k[0] for k in keys))
    keys.sort(key=lambda k: schemes.index(k[0]))  # stable: each scheme's points keep their order
    out = []
    for key in keys:
        s = {policy: by[(*key, policy)] for policy in POLICIES}

        def cells(column, fmt, policies=POLICIES):
            return " / ".join(fmt(float(s[p][column])) for p in policies)

        out.append([*key, cells("handovers_per_s", lambda v: f"{v:.2f}"),
                    cells("ping_pong_rate", lambda v: f"{100 * v:.0f} %"),
                    cells("interruption_share", lambda v: f"{100 * v:.1f} %"),
                    cells("rlf_per_s", lambda v: f"{v:.2f}", POLICIES[:2]),
                    cells("mean_spectral_efficiency", lambda v: f"{v:.2f}"),
                    cells("cell_edge_spectral_efficiency", lambda v: f"{v:.2f}")])
    return _table(["scheme", "spacing [m]", "speed [m/s]", "handovers / s: a3 / sensing / genie",
                   "ping-pong: a3 / sensing / genie", "interrupted: a3 / sensing / genie", "RLF / s: a3 / sensing",
                   "SE [bit/s/Hz]: a3 / sensing / genie", "cell-edge SE: a3 / sensing / genie"], out)


def ldma_table(rows: list[dict[str, str]], safeguard: list[dict[str, str]], genie: list[dict[str, str]]) -> list[str]:
    """The LDMA table: mean sum SE of the cell by K, FDMA / one zero-forcing design (ZF) / zero forcing with
    the fewer-users safeguard (ZF+S), the worst UE's SE at K = 8 and, from exact positions (the genie's
    beams), ZF+S at K = 8: what tracking costs.

    Parameters
    ----------
    rows : list of dict
        ``scenarios/ldma.toml``'s aggregate: ``scheme``, ``r0``, ``cell.users``, ``cell.layout``,
        ``cell.access``, ``cell.beamformer``, ``mean_sum_spectral_efficiency``, ``mean_worst_spectral_efficiency``.
    safeguard : list of dict
        ``scenarios/ldma_safeguard.toml``'s: the same points, zero forcing with ``groups = "auto"``.
    genie : list of dict
        ``scenarios/ldma_genie.toml``'s: ``cell.access`` and ``cell.groups`` swept, scheme ``genie``.

    Returns
    -------
    list of str
        One row per (scheme, layout, r0), the schemes in the rows' order and within one the points in
        theirs; sum SE ``%.1f``, worst UE ``%.2f``.
    """
    def point(r):
        return (_g(r["r0"]), r["cell.users"], r["cell.layout"])

    fdma = {(r["scheme"], *point(r)): r for r in rows if r["cell.access"] == "fdma"}
    zf = {(r["scheme"], *point(r)): r for r in rows if r["cell.access"] == "ldma" and r["cell.beamformer"] == "focused_zf"}
    sg = {(r["scheme"], *point(r)): r for r in safeguard}
    exact = {point(r): r for r in genie if r["cell.access"] == "ldma" and r.get("cell.groups") == "auto"}
    keys = list(dict.fromkeys((r["scheme"], r["cell.layout"], _g(r["r0"])) for r in rows))
    schemes = list(dict.fromkeys(k[0] for k in keys))
    keys.sort(key=lambda k: schemes.index(k[0]))  # stable: each scheme's points keep their order
    out = []
    for scheme, layout, r0 in keys:
        def se(table, k, column="mean_sum_spectral_efficiency", fmt="{:.1f}", key=None):
            return fmt.format(float(table[key or (scheme, r0, k, layout)][column]))

        cells = [" / ".join(se(t, k) for t in (fdma, zf, sg)) for k in LDMA_K]
        worst = " / ".join(se(t, "8", "mean_worst_spectral_efficiency", "{:.2f}") for t in (fdma, sg))
        out.append([scheme, LAYOUT_NAMES.get(layout, layout), r0, *cells, worst, se(exact, "8", key=(r0, "8", layout))])
    return _table(["scheme", "users", "r0 [m]", *(f"K = {k}: FDMA / ZF / ZF+S" for k in LDMA_K),
                   "worst UE at K = 8: FDMA / ZF+S", "ZF+S at K = 8, exact positions"], out)


def readme_table(text: str, start: str) -> tuple[int, list[str]] | None:
    """The first Markdown table of ``text`` whose header line starts with ``start``.

    Parameters
    ----------
    text : str
        The README.
    start : str
        The start of the table's header line.

    Returns
    -------
    tuple of (int, list of str) or None
        The 1-based line number of the header and the table's lines (up to the first line that does
        not start with ``|``); None when there is no such table.
    """
    lines = text.splitlines()
    for i, line in enumerate(lines):
        if line.startswith(start):
            end = i
            while end < len(lines) and lines[end].startswith("|"):
                end += 1
            return i + 1, lines[i:end]
    return None


def check(readme: str | Path, tables: dict[str, list[str]]) -> list[str]:
    """The differences between the README's tables and ``tables``, as messages.

    Parameters
    ----------
    readme : str or Path
        The README file.
    tables : dict of str to list of str
        Generated tables by name (``TABLES``' keys).

    Returns
    -------
    list of str
        One message per missing table and per line that differs (README line number, the README's
        line and the CSVs'); empty when every table is equal.
    """
    text = Path(readme).read_text()
    problems = []
    for name, want in tables.items():
        found = readme_table(text, TABLES[name])
        if found is None:
            problems.append(f"{readme}: no {name} table (a header line starting {TABLES[name]!r})")
            continue
        first, have = found
        for i in range(max(len(have), len(want))):
            a = have[i] if i < len(have) else "(no line)"
            b = want[i] if i < len(want) else "(no line)"
            if a != b:
                problems.append(f"{readme}:{first + i}: {name} table differs\n  README: {a}\n  CSV:    {b}")
    return problems


def replace_tables(text: str, tables: dict[str, list[str]]) -> tuple[str, list[str]]:
    """``text`` with each of its tables replaced by the generated one of the same name.

    Parameters
    ----------
    text : str
        The README.
    tables : dict of str to list of str
        Generated tables by name (``TABLES``' keys).

    Returns
    -------
    tuple of (str, list of str)
        The new text (ending in a newline when ``text`` did) and the names of the tables not found.
    """
    lines = text.splitlines()
    missing = []
    for name, want in tables.items():
        found = readme_table("\n".join(lines), TABLES[name])
        if found is None:
            missing.append(name)
            continue
        first, have = found
        lines[first - 1:first - 1 + len(have)] = want
    return "\n".join(lines) + ("\n" if text.endswith("\n") else ""), missing


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--results", type=Path, default=RESULTS, help="folder of the published CSVs (docs/results)")
    p.add_argument("--trajectory-aware", type=Path, help="default: RESULTS/trajectory_aware_aggregate.csv")
    p.add_argument("--multi-user-aggregate", type=Path, help="default: RESULTS/multi_user_aggregate.csv")
    p.add_argument("--multi-user-capacity", type=Path, help="default: RESULTS/multi_user_capacity.csv")
    p.add_argument("--multi-bs", type=Path, help="default: RESULTS/multi_bs_aggregate.csv")
    p.add_argument("--ldma", type=Path, nargs=3, metavar=("LDMA", "SAFEGUARD", "GENIE"),
                   help="default: RESULTS/ldma_aggregate.csv, ldma_safeguard_aggregate.csv, ldma_genie_aggregate.csv")
    mode = p.add_mutually_exclusive_group()
    mode.add_argument("--check", type=Path, metavar="README", help="compare with this README's tables instead")
    mode.add_argument("--write", type=Path, metavar="FILE", help="replace the tables this file holds, in place")
    args = p.parse_args(argv)
    paths = {"trajectory-aware": args.trajectory_aware or args.results / "trajectory_aware_aggregate.csv",
             "multi-user capacity": args.multi_user_capacity or args.results / "multi_user_capacity.csv",
             "multi-user per point": args.multi_user_aggregate or args.results / "multi_user_aggregate.csv",
             "several-BS": args.multi_bs or args.results / "multi_bs_aggregate.csv"}
    ldma = args.ldma or [args.results / f"ldma{part}_aggregate.csv" for part in ("", "_safeguard", "_genie")]
    for path in [*paths.values(), *ldma, *([args.check] if args.check else []), *([args.write] if args.write else [])]:
        if not path.is_file():
            print(f"readme_tables: {path} does not exist", file=sys.stderr)
            return 2
    makers = {"trajectory-aware": trajectory_aware_table, "multi-user capacity": capacity_table,
              "multi-user per point": per_point_table, "several-BS": multi_bs_table}
    tables = {name: makers[name](read_rows(path)) for name, path in paths.items()}
    tables["LDMA"] = ldma_table(*(read_rows(path) for path in ldma))
    if args.write is not None:
        text, missing = replace_tables(args.write.read_text(), tables)
        if len(missing) == len(tables):
            print(f"{args.write}: none of the {len(tables)} tables found; nothing written")
            return 1
        args.write.write_text(text)
        print(f"{args.write}: {len(tables) - len(missing)} of the {len(tables)} tables written from the CSVs")
        return 0
    if args.check is None:
        print("\n\n".join("\n".join(lines) for lines in tables.values()))
        return 0
    problems = check(args.check, tables)
    for problem in problems:
        print(problem)
    if problems:
        return 1
    print(f"{args.check}: the {len(tables)} tables match the CSVs")
    return 0


if __name__ == "__main__":
    sys.exit(main())
