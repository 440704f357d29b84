"""No number changes: a few dozen varied runs hash to the values recorded in tests/data/fingerprints.json.

The file was written by ``tools/fingerprint.py --write`` on the machine-independent numerics (every
recorded number from IEEE operations in a fixed order and nfsim's own elementary functions:
docs/architecture.md), so it holds on every CPU; tests/test_portability.py checks that under other
compilation targets, libms and numpy dispatch. Every per-TTI, per-slot, request and summary value
of each run is compared bit for bit (SimPy's event count and the wall time aside). A real bug fix
that changes numbers must re-record the file in its own commit, naming what changed.
"""

import importlib.util
import json
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REFERENCE = json.loads((ROOT / "tests" / "data" / "fingerprints.json").read_text())


def _tool():
    spec = importlib.util.spec_from_file_location("nfsim_fingerprint", ROOT / "tools" / "fingerprint.py")
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module


TOOL = _tool()


@pytest.mark.parametrize("name", sorted(REFERENCE))
def test_run_tables_are_bit_identical_to_the_recorded_ones(name):
    current = TOOL.compute([name], reference=REFERENCE)
    assert TOOL.diff({name: REFERENCE[name]}, current) == []


def test_the_check_can_fail():
    # a planted one-ulp change in one gain is seen
    import numpy as np

    import nfsim

    fields, seed = TOOL.CASES["adaptive_25m"]
    run = nfsim.simulate(nfsim.LinkConfig.from_dict(dict(fields)), seed=seed)
    gain = run.tti_columns["gain"].copy()
    gain[7] = np.nextafter(gain[7], 2.0)
    assert TOOL.column_hash(gain) != REFERENCE["adaptive_25m"]["tti"]["gain"]
    assert TOOL.column_hash(run.tti_columns["gain"]) == REFERENCE["adaptive_25m"]["tti"]["gain"]
