import subprocess
import sys

from nfsim.cli import main


def test_report_prints_the_table(capsys):
    assert main(["report"]) == 0
    out = capsys.readouterr().out
    assert "Rayleigh distance r_RD" in out and "198.41" in out
    assert "depth_minus_m" in out and "snr_db" in out


def test_bad_input_is_one_line_and_exit_2():
    proc = subprocess.run([sys.executable, "-m", "nfsim.cli", "report", "--kappa", "1.5"], capture_output=True, text=True)
    assert proc.returncode == 2
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and "'kappa' must be in the open interval (0, 1) (got 1.5)" in lines[0]
    assert "Traceback" not in proc.stderr


# -- bad input across the commands: one line naming the option and the value, exit 2, before any work ------------
import os  # noqa: E402

import pytest  # noqa: E402

import nfsim.sim.commands  # noqa: E402
import nfsim.sim.engine  # noqa: E402


def _error(capsys, argv) -> str:
    assert main(argv) == 2
    captured = capsys.readouterr()
    lines = captured.err.splitlines()
    assert len(lines) == 1 and lines[0].startswith("nfsim: error: ") and "Traceback" not in captured.err, captured.err
    assert captured.out == ""  # refused before anything ran
    return lines[0]


@pytest.fixture
def nothing_runs(monkeypatch):
    """Fail if a simulation starts: a refusal of the paths comes before any work."""
    def refuse(*args, **kwargs):
        raise AssertionError("the run started before the bad path was refused")

    monkeypatch.setattr(nfsim.sim.commands, "simulate", refuse)
    monkeypatch.setattr(nfsim.sim.commands, "simulate_cell", refuse)


@pytest.mark.parametrize("users", ["1", "3"])
def test_a_record_file_in_a_missing_folder_is_refused_before_the_run(capsys, tmp_path, nothing_runs, users):
    missing = tmp_path / "nonexistent" / "dir" / "x.rrd"
    line = _error(capsys, ["simulate", "--users", users, "--record", str(missing)])
    assert line == (f"nfsim: error: '--record' must be a file in an existing folder (got {str(missing)!r}: there is no "
                    f"folder {missing.parent})")


@pytest.mark.parametrize("make, rule, why", [
    (lambda d: d, "a file to write", "a folder"),
    (lambda d: d / "run.txt", "a file name ending in .rrd", "it does not end in .rrd"),
    (lambda d: d / "plain" / "run.rrd", "a file in a writable folder", "is a file, not a folder"),
    (lambda d: "", "a path", ""),
])
def test_every_bad_record_path_names_the_option(capsys, tmp_path, nothing_runs, make, rule, why):
    (tmp_path / "plain").write_text("x")
    line = _error(capsys, ["simulate", "--record", str(make(tmp_path))])
    assert line.startswith(f"nfsim: error: '--record' must be {rule} (got ") and why in line, line


def test_a_record_is_written_whole_after_the_summary(capsys, tmp_path):
    path = tmp_path / "run.rrd"
    assert main(["simulate", "--duration", "0.02", "--record", str(path)]) == 0
    out = capsys.readouterr().out
    assert "mean_gain" in out and out.rstrip().endswith(f"recording written to {path}")
    assert path.stat().st_size > 0 and sorted(p.name for p in tmp_path.iterdir()) == ["run.rrd"]  # no tmp left


def test_a_recording_that_fails_to_write_keeps_the_summary(capsys, tmp_path, monkeypatch):
    path = tmp_path / "run.rrd"
    path.write_bytes(b"old")

    def full_disk(self, run):
        raise OSError(28, "No space left on device")

    monkeypatch.setattr(nfsim.recording.RerunRecorder, "record", full_disk)
    assert main(["simulate", "--duration", "0.02", "--record", str(path)]) == 2
    captured = capsys.readouterr()
    assert "mean_gain" in captured.out  # what was computed is kept
    assert captured.err.strip() == (f"nfsim: error: '--record' must be a file nfsim can write (got {str(path)!r}: No "
                                    "space left on device); the summary above is the run's")
    assert path.read_bytes() == b"old"


@pytest.mark.parametrize("argv, message", [
    (["--speed", "1e9"], "'speed' must be <= 2.405e+04 m/s on this track at 'tti' = 0.0005 s (got 1000000000.0): its "
                         "24.05 m would last 2.4e-08 s, less than 3 TTIs"),
    (["--speed", "1e5", "--users", "2"], "'speed' must be <= 2.405e+04 m/s on this track at 'tti' = 0.0005 s (got "
                                         "100000.0): its 24.05 m would last 0.00024 s, less than 3 TTIs (the track of "
                                         "UE 0)"),
    (["--duration", "1e-4"], "'duration' must be >= 0.001 s, 3 TTIs of 0.0005 s (got 0.0001)"),
    (["--trajectory", "circle", "--speed", "1000"], "'speed' x 'track_duration' must be < 39.2 m from phi0 = 1.571 rad "
                                                    "at range 24.96 m, to keep the circle inside phi in (0, pi) (got "
                                                    "1000.0 m/s x 2.0 s: it reaches phi = 81.71 rad)"),
    (["--pilots", "3000000"], "'pilots' must be <= 2404843 (got 3000000): a burst of 3000000 pilots of 1e-06 s lasts "
                              "3 s, longer than the run's 2.405 s"),
    (["--elements", "100000"], "'r0' must be > 250.998 (got 25.0): no UE is nearer the array centre than the UE plane "
                               "is, 250.998 m away"),
])
def test_a_derived_quantity_is_refused_naming_the_option_given(capsys, argv, message):
    line = _error(capsys, ["simulate", *argv])
    assert line.startswith(f"nfsim: error: {message}"), line


def test_compare_names_the_speed_too(capsys):
    assert "'speed' must be <= " in _error(capsys, ["compare", "--speed", "1e9"])


def test_option_sets_a_scheme_parameter_that_is_a_link_field(capsys):
    assert main(["simulate", "--scheme", "fixed", "--duration", "0.05", "--option", "t_fix=0.01"]) == 0
    out = capsys.readouterr().out
    assert "(dr_fix = " in out and "t_fix =" not in out  # t_fix given, the other two derived
    line = _error(capsys, ["simulate", "--option", "kappa=0.3"])
    assert line == ("nfsim: error: unknown 'adaptive' parameter 'kappa' in --option (known: gamma, max_radius_fraction, "
                    "outage_growth, radius_margin, speed_margin, speed_threshold); --kappa is an option of its own")


@pytest.mark.parametrize("block, message", [
    ("-1,0.1", "nfsim: error: 'blockages start' must be >= 0 (got -1.0)"),
])
def test_a_negative_block_start_reaches_its_check(capsys, block, message):
    assert _error(capsys, ["simulate", "--duration", "0.05", "--block", block]) == message


def test_a_block_beyond_the_run_or_of_a_huge_length_is_no_traceback(capsys):
    assert main(["simulate", "--duration", "0.05", "--block", "0.01,1e308", "--block", "1e308,1"]) == 0
    captured = capsys.readouterr()
    assert "mean_gain" in captured.out
    assert captured.err.strip() == ("nfsim: warning: --block 1e+308,1 starts after the run's end at 0.0505 s (times "
                                    "are in seconds): it forced no blockage")


def test_report_names_delta_and_the_array_that_hides_its_distances(capsys):
    assert _error(capsys, ["report", "--delta", "1"]) == "nfsim: error: 'delta' must be in the open interval (0, 1) (got 1.0)"
    line = _error(capsys, ["report", "--elements", "100000000"])
    assert line.startswith("nfsim: error: 'height' + ('elements' - 1) x element spacing / 2, the array centre's distance "
                           "from the UE plane, must be < 45 m, the report's farthest r0 (got 250001 m: "), line
    assert main(["report", "--height", "30"]) == 0  # the distances beyond the array centre, the others said left out
    out = capsys.readouterr().out
    assert "(r0 = 5, 15, 25 m left out: the array centre is 30.5 m from the UE plane, and no UE is nearer)" in out


SMALL = """
[study]
name = "small"
trajectories = 1
batch = 1
[link]
duration = 0.02
"""


def test_run_refuses_its_paths_before_any_work(capsys, tmp_path, monkeypatch):
    import nfsim.study.runner

    monkeypatch.setattr(nfsim.study.runner, "run_study", lambda *a, **k: pytest.fail("the study started"))
    scenario = tmp_path / "s.toml"
    scenario.write_text(SMALL)
    (tmp_path / "plain").write_text("x")
    assert _error(capsys, ["run", str(scenario), "--out", ""]) == "nfsim: error: '--out' must be a path (got '')"
    out = tmp_path / "plain" / "out"
    assert _error(capsys, ["run", str(scenario), "--out", str(out)]) == (
        f"nfsim: error: '--out' must be a folder nfsim can create (got {str(out)!r}: {tmp_path / 'plain'} is a file, "
        "not a folder)")
    assert _error(capsys, ["run", str(tmp_path), "--out", str(tmp_path / "o")]) == (
        f"nfsim: error: {tmp_path}: a folder, not a scenario file (give a .toml file, e.g. scenarios/paper_r0.toml)")
    fifo = tmp_path / "fifo.toml"  # reading it would block for ever
    os.mkfifo(fifo)
    assert _error(capsys, ["run", str(fifo), "--out", str(tmp_path / "o")]) == (
        f"nfsim: error: {fifo}: not a regular file (give a .toml file, e.g. scenarios/paper_r0.toml)")
    assert not (tmp_path / "o").exists()


def test_figures_refuses_what_is_no_study_folder(capsys, tmp_path):
    (tmp_path / "plain").write_text("x")
    assert _error(capsys, ["figures", str(tmp_path / "plain")]) == (
        f"nfsim: error: 'folder' must be a folder (got {str(tmp_path / 'plain')!r}: a file)")
    (tmp_path / "study.json").write_text("[1, 2]")  # another tool's JSON
    (tmp_path / "aggregate.csv").write_text("scheme,r0\nadaptive,5\n")
    assert _error(capsys, ["figures", str(tmp_path)]) == (
        f"nfsim: error: {tmp_path}/study.json is not an nfsim study manifest (no 'name' of type str): give the --out "
        "folder of `nfsim run`")
    (tmp_path / "study.json").write_text('{"name": "x", "figure": "r0", "schemes": ["adaptive"], "swept": ["r0"]}')
    assert _error(capsys, ["figures", str(tmp_path)]) == (
        f"nfsim: error: {tmp_path}/aggregate.csv is not this study's aggregate (no 'n_trajectories' column): re-run "
        "`nfsim run` on this folder to rewrite it")
