"""tools/bench.py's report: the table prints every published key, paired rounds included."""

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT / "tools"))
import bench  # noqa: E402


def test_the_table_prints_the_published_bench_and_the_rounds_of_paired_measurements(capsys):
    results = json.loads((ROOT / "docs" / "results" / "bench.json").read_text())
    results["study_trajectories_per_s"]["rounds"] = [1.65, 1.5]  # a list value (it crashed the table once)
    bench.print_table(results)
    out = capsys.readouterr().out
    assert "study 2 / 1 workers (rounds)  " in out and "1.65, 1.5" in out
    assert out.count("PASS") + out.count("MISS") == len(results["targets_met"])
    assert f"{results['kernel_ns_per_element_tti']:.4g}" in out
