"""tools/ab.py, the paired A/B timing: two versions alternate in two processes and must give the same runs."""

import sys
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import ab  # noqa: E402


def test_the_same_version_on_both_sides_gives_identical_runs_and_ratios_near_one(tmp_path):
    script = tmp_path / "worker.py"
    script.write_text(ab.WORKER)
    workers = [ab.Worker(ROOT, script) for _ in range(2)]
    try:
        r = ab.compare(*workers, "every_tti_r0_45m", pairs=2, seeds=[0], duration=0.02)
    finally:
        for w in workers:
            w.close()
    assert r["pairs"] == 2 and r["slots"] > 5
    assert 0 < r["ratio_q1"] <= r["ratio_median"] <= r["ratio_q3"] < 10
    assert r["before_us_min"] > 0 and r["after_us_min"] > 0


def test_bad_arguments_are_refused_by_name(capsys):
    with pytest.raises(SystemExit):
        ab.main(["--before", str(ROOT), "--case", "no_such_case"])
    assert "--case must be one of" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        ab.main(["--before", str(ROOT), "--case", "adaptive_r0_5m", "--pairs", "1"])
    assert "--pairs must be >= 2" in capsys.readouterr().err


def test_versions_whose_runs_differ_are_refused():
    class Fake:
        def __init__(self, digest):
            self.digest = digest

        def measure(self, label, seeds, duration):
            return {"seconds": 1.0, "slots": 10, "hash": self.digest}

    with pytest.raises(SystemExit, match="differ"):
        ab.compare(Fake("a"), Fake("b"), "adaptive_r0_5m", pairs=2, seeds=[0], duration=0.1)
    r = ab.compare(Fake("a"), Fake("a"), "adaptive_r0_5m", pairs=4, seeds=[0], duration=0.1)
    assert r["ratio_median"] == 1.0 and r["before_us_min"] == 1e5


def test_a_case_is_a_label_or_a_scheme_at_a_range(capsys):
    with pytest.raises(SystemExit):
        ab.main(["--before", str(ROOT), "--case", "nosuch:25"])
    assert "SCHEME:R0" in capsys.readouterr().err
    with pytest.raises(SystemExit):
        ab.main(["--before", str(ROOT), "--case", "adaptive:-1"])
    assert "(got 'adaptive:-1')" in capsys.readouterr().err
