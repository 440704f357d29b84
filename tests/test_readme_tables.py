"""tools/readme_tables.py: the README's result tables are what the published CSVs give, and the check can fail."""

import csv
import shutil
import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import readme_tables  # noqa: E402

RESULTS = ROOT / "docs" / "results"
README = ROOT / "README.md"


def _edit(src: Path, dst: Path, match: dict, column: str, value: str) -> None:
    """Copy the CSV ``src`` to ``dst`` with ``column`` set to ``value`` in the one row matching ``match``."""
    with open(src, newline="") as f:
        rows = list(csv.DictReader(f))
    hits = [r for r in rows if all(r[k] == v for k, v in match.items())]
    assert len(hits) == 1
    hits[0][column] = value
    with open(dst, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)


@pytest.mark.parametrize("name", list(readme_tables.TABLES))
def test_the_published_csvs_give_the_readme_tables_line_for_line(name):
    paths = {"trajectory-aware": (RESULTS / "trajectory_aware_aggregate.csv", readme_tables.trajectory_aware_table),
             "multi-user capacity": (RESULTS / "multi_user_capacity.csv", readme_tables.capacity_table),
             "multi-user per point": (RESULTS / "multi_user_aggregate.csv", readme_tables.per_point_table),
             "several-BS": (RESULTS / "multi_bs_aggregate.csv", readme_tables.multi_bs_table)}
    _, have = readme_tables.readme_table(README.read_text(), readme_tables.TABLES[name])
    if name == "LDMA":  # three studies' aggregates
        want = readme_tables.ldma_table(*(readme_tables.read_rows(RESULTS / f"ldma{part}_aggregate.csv")
                                          for part in ("", "_safeguard", "_genie")))
    else:
        path, make = paths[name]
        want = make(readme_tables.read_rows(path))
    assert len(want) > 2
    for i, (a, b) in enumerate(zip(have, want)):
        assert a == b, f"line {i} of the {name} table"
    assert len(have) == len(want)


def test_check_passes_on_the_readme_and_printing_gives_the_four_tables(capsys):
    assert readme_tables.main(["--check", str(README)]) == 0
    assert "the 5 tables match" in capsys.readouterr().out
    assert readme_tables.main([]) == 0
    out = capsys.readouterr().out
    assert all(start in out for start in readme_tables.TABLES.values())
    assert "| predictive | 25 | 64+ | 64+ | 64+ |" in out


def test_a_changed_value_makes_check_fail_naming_the_readme_line(tmp_path, capsys):
    # the published files under a study folder's own names, one value changed in each
    for name in ("trajectory_aware_aggregate.csv", "multi_user_aggregate.csv", "multi_user_capacity.csv",
                 "multi_bs_aggregate.csv", "ldma_aggregate.csv", "ldma_safeguard_aggregate.csv",
                 "ldma_genie_aggregate.csv"):
        shutil.copy(RESULTS / name, tmp_path / name)
    _edit(RESULTS / "trajectory_aware_aggregate.csv", tmp_path / "aggregate.csv",
          {"scheme": "predictive", "r0": "25", "speed": "10"}, "gain_p05", "0.9")
    _edit(RESULTS / "multi_user_capacity.csv", tmp_path / "capacity.csv",
          {"scheme": "adaptive", "r0": "25", "cell.scheduler": "edf"}, "capacity", "32")
    lines = README.read_text().splitlines()
    # the README lines of the two edited rows, found by their first cells
    row_ta = next(i for i, line in enumerate(lines) if line.startswith("| 25 | 10 | ")) + 1
    row_cap = lines.index("| adaptive | 25 | 64+ | 64+ | 64+ |") + 1
    adaptive_p05 = lines[row_ta - 1].split(" | ")[2].split(" / ")[0]

    assert readme_tables.main(["--results", str(tmp_path), "--trajectory-aware", str(tmp_path / "aggregate.csv"),
                               "--check", str(README)]) == 1
    out = capsys.readouterr().out
    assert f"README.md:{row_ta}: trajectory-aware table differs" in out
    assert f"  CSV:    | 25 | 10 | {adaptive_p05} / **0.900** / 0.998 / 0.983 |" in out
    assert out.count("table differs") == 1

    assert readme_tables.main(["--results", str(tmp_path), "--multi-user-capacity", str(tmp_path / "capacity.csv"),
                               "--check", str(README)]) == 1
    out = capsys.readouterr().out
    assert f"README.md:{row_cap}: multi-user capacity table differs" in out
    assert "  CSV:    | adaptive | 25 | 64+ | 64+ | 32 |" in out
    assert out.count("table differs") == 1

    # the several-BS table: one policy's ping-pong rate in one row
    _edit(RESULTS / "multi_bs_aggregate.csv", tmp_path / "mbs.csv",
          {"scheme": "predictive", "multi_bs.spacing": "40", "speed": "10", "multi_bs.policy": "sensing"},
          "ping_pong_rate", "0.25")
    row_mbs = next(i for i, line in enumerate(lines) if line.startswith("| predictive | 40 | 10 | ")) + 1
    assert readme_tables.main(["--results", str(tmp_path), "--multi-bs", str(tmp_path / "mbs.csv"),
                               "--check", str(README)]) == 1
    out = capsys.readouterr().out
    assert f"README.md:{row_mbs}: several-BS table differs" in out
    assert out.count("table differs") == 1 and " / 25 % / " in out.split("CSV:")[1]

    # the LDMA table: the safeguard's sum SE at one point
    for part in ("", "_genie"):
        shutil.copy(RESULTS / f"ldma{part}_aggregate.csv", tmp_path / f"l{part}.csv")
    _edit(RESULTS / "ldma_safeguard_aggregate.csv", tmp_path / "l_safeguard.csv",
          {"scheme": "adaptive", "r0": "45", "cell.users": "8", "cell.layout": "same"},
          "mean_sum_spectral_efficiency", "99.04")
    row_ldma = next(i for i, line in enumerate(lines) if line.startswith("| adaptive | stacked | 45 | ")) + 1
    assert readme_tables.main(["--results", str(tmp_path), "--ldma", *(str(tmp_path / f"l{p}.csv") for p in
                                                                       ("", "_safeguard", "_genie")),
                               "--check", str(README)]) == 1
    out = capsys.readouterr().out
    assert f"README.md:{row_ldma}: LDMA table differs" in out
    assert out.count("table differs") == 1 and " / 99.0 | " in out.split("CSV:")[1]


def test_a_readme_without_the_tables_fails_the_check(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("# nfsim\n")
    assert readme_tables.main(["--check", str(readme)]) == 1
    assert capsys.readouterr().out.count(": no ") == 5
    assert readme_tables.main(["--check", str(tmp_path / "missing.md")]) == 2


def test_write_replaces_the_tables_and_nothing_else(tmp_path, capsys):
    readme = tmp_path / "README.md"
    text = README.read_text()
    first, have = readme_tables.readme_table(text, readme_tables.TABLES["trajectory-aware"])
    stale = text.splitlines()
    stale[first + 1] = "| 5 | 10 | stale |"
    readme.write_text("\n".join(stale) + "\n")
    assert readme_tables.main(["--check", str(readme)]) == 1
    capsys.readouterr()
    assert readme_tables.main(["--write", str(readme)]) == 0
    assert readme.read_text() == text
    assert readme_tables.main(["--check", str(readme)]) == 0


def test_write_refuses_a_readme_without_the_tables_and_leaves_it(tmp_path, capsys):
    readme = tmp_path / "README.md"
    readme.write_text("# nfsim\n")
    assert readme_tables.main(["--write", str(readme)]) == 1
    assert "nothing written" in capsys.readouterr().out
    assert readme.read_text() == "# nfsim\n"


def test_the_sinr_timed_table_of_docs_ldma_is_the_published_pairs_and_pairs_only_shared_cells():
    import ldma_sinr

    rows = readme_tables.read_rows(RESULTS / "ldma_sinr_paired.csv")
    want = ldma_sinr.table(rows)
    text = (ROOT / "docs" / "ldma.md").read_text().splitlines()
    start = text.index(want[0])
    assert text[start:start + len(want)] == want and len(want) > 2
    # planted: two cells of one point in both studies, one cell only in the SINR study (left out)
    base = {"scheme": "adaptive", "r0": "15", "cell.users": "2", "cell.layout": "azimuth", "worst_spectral_efficiency": "1",
            "mean_sinr_db": "20", "pilot_overhead": "0.1", "n_bursts": "10"}
    ldma = [dict(base, **{"cell.access": a, "cell.beamformer": "focused_zf", "trajectory_index": str(j),
                          "sum_spectral_efficiency": str(se)})
            for a, j, se in (("ldma", 0, 10.0), ("ldma", 1, 12.0), ("fdma", 0, 5.0), ("fdma", 1, 7.0))]
    sinr = [dict(base, trajectory_index=str(j), sum_spectral_efficiency=str(se)) for j, se in ((0, 11.0), (1, 15.0), (2, 99.0))]
    (row,) = ldma_sinr.paired(sinr, ldma)
    assert row["cells"] == 2 and row["gain_sum_se"] == 11.0 and row["sinr_sum_se"] == 13.0 and row["fdma_sum_se"] == 6.0
    assert row["diff_sum_se"] == 2.0 and row["diff_sum_se_stderr"] == pytest.approx(1.0)  # differences 1 and 3


def test_the_sum_rate_pairs_take_only_cells_every_design_holds_and_difference_against_zero_forcing():
    import ldma_sum_rate

    base = {"scheme": "adaptive", "r0": "45", "cell.users": "8", "cell.layout": "same", "worst_spectral_efficiency": "1"}
    ldma = [dict(base, **{"cell.access": a, "cell.beamformer": b, "trajectory_index": str(j), "sum_spectral_efficiency": str(se)})
            for a, b, j, se in (("ldma", "focused_zf", 0, 1.0), ("ldma", "focused_zf", 1, 2.0),
                                ("ldma", "focused_mf", 0, 3.0), ("ldma", "focused_mf", 1, 4.0),
                                ("fdma", "focused_zf", 0, 10.0), ("fdma", "focused_zf", 1, 10.0),
                                ("ldma", "focused_zf", 2, 5.0))]  # cell 2: no MF, no FDMA row
    sr = [dict(base, trajectory_index=str(j), sum_spectral_efficiency=str(se), n_designs="10", design_time_s="0.5")
          for j, se in ((0, 16.0), (1, 19.0), (2, 99.0))]
    (row,) = ldma_sum_rate.paired(sr, ldma)
    assert row["cells"] == 2 and row["zf_sum_se"] == 1.5 and row["mf_sum_se"] == 3.5 and row["fdma_sum_se"] == 10.0
    assert row["sum_rate_sum_se"] == 17.5 and row["diff_sum_se"] == 16.0  # differences 15 and 17
    assert row["diff_sum_se_stderr"] == pytest.approx(1.0)
    (line,) = ldma_sum_rate.table([row])[2:]
    assert line == "| adaptive | stacked | 45 |  |  | 10.0 / 1.5 / 17.5 (+16.0 +- 1.0) |  |"


def test_the_sum_rate_table_of_docs_ldma_is_the_published_pairs():
    import ldma_sum_rate

    rows = readme_tables.read_rows(RESULTS / "ldma_sum_rate_paired.csv")
    want = ldma_sum_rate.table(rows)
    text = (ROOT / "docs" / "ldma.md").read_text().splitlines()
    start = text.index(want[0])
    assert text[start:start + len(want)] == want and len(want) == 14


def test_the_street_table_pairs_each_point_with_the_chapters_channel_and_shows_missing_values_as_dashes():
    import street_canyon

    street = [{"r0": "28.0", "speed": "10.0", "scheme": "adaptive", "n_trajectories": "20", "mean_gain": "0.9",
               "frac_below_kappa": "0.05", "mean_spectral_efficiency": "11.5", "los_fraction": "0.75",
               "mean_gain_blocked": "0.5", "reflection_lock_share": "0.4", "reacquired_share": "1.0",
               "mean_reacquire_s": "0.0015"},
              {"r0": "5.0", "speed": "3.0", "scheme": "genie", "n_trajectories": "20", "mean_gain": "1.0",
               "frac_below_kappa": "0.0", "mean_spectral_efficiency": "17.0", "los_fraction": "1.0",
               "mean_gain_blocked": "", "reflection_lock_share": "", "reacquired_share": "", "mean_reacquire_s": ""}]
    free = [{"r0": "28", "speed": "10", "scheme": "adaptive", "mean_gain": "0.95", "frac_below_kappa": "0.01",
             "mean_spectral_efficiency": "12.0"}]
    lines = street_canyon.table(street, free)
    assert lines[2] == ("| 28 | 10 | adaptive | 20 | 0.900 / 0.950 | 5.0% / 1.0% | 11.50 / 12.00 | 75% | 0.50 | 40% | "
                        "100% | 1.5 |")
    assert lines[3] == "| 5 | 3 | genie | 20 | 1.000 / - | 0.0% / - | 17.00 / - | 100% | - | - | - | - |"


def test_the_street_table_of_docs_scenes_is_the_published_aggregates():
    import street_canyon

    want = street_canyon.table(readme_tables.read_rows(RESULTS / "street_canyon_aggregate.csv"),
                               readme_tables.read_rows(RESULTS / "street_canyon_free_aggregate.csv"))
    text = (ROOT / "docs" / "scenes.md").read_text().splitlines()
    start = text.index(want[0])
    assert text[start:start + len(want)] == want and len(want) == 26
