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
