"""The import contracts (STYLE.md "Layers, imported one way only") hold, and the check can fail.

tools/layers.py checks the source: layers import only the layers below them, heavy packages
stay in their layers, no import cycles, no private name crosses a module. Each contract is
planted broken in a temporary copy of the package and must be refused.
"""

import importlib.util
import shutil
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
spec = importlib.util.spec_from_file_location("nfsim_layers", ROOT / "tools" / "layers.py")
layers = importlib.util.module_from_spec(spec)
spec.loader.exec_module(layers)


def test_the_package_keeps_every_contract():
    assert layers.check(ROOT / "nfsim") == []


@pytest.fixture
def copy(tmp_path):
    target = tmp_path / "nfsim"
    shutil.copytree(ROOT / "nfsim", target, ignore=shutil.ignore_patterns("__pycache__"))
    return target


def _plant(root: Path, module: str, line: str) -> None:
    path = root / module
    path.write_text(path.read_text() + "\n" + line + "\n")


PLANTED = {
    "physics imports study": ("physics/dma.py", "from ..study import scenario", "the physics layer imports"),
    "module-less relative import upwards": ("physics/link.py", "from .. import study", "the physics layer imports nfsim.study"),
    "physics imports sim lazily": ("physics/depth.py", "def _f():\n    from ..sim import simulate", "the physics layer imports"),
    "algorithms imports sim": ("algorithms/sweep.py", "from ..sim.config import LinkConfig", "the algorithms layer imports"),
    "recording imports sim": ("recording.py", "from .sim import results", "the recording layer imports"),
    "sim imports study": ("sim/engine.py", "from ..study import run_study", "the sim layer imports"),
    "physics imports pandas": ("physics/link.py", "import pandas as pd", "the physics layer imports pandas"),
    "algorithms imports simpy": ("algorithms/codebook.py", "import simpy", "the algorithms layer imports simpy"),
    "sim imports rerun": ("sim/results.py", "import rerun", "the sim layer imports rerun"),
    "a cycle": ("physics/closed_forms.py", "from .depth import a_kappa", "import cycle"),
    "a private name": ("algorithms/codebook.py", "from .grid.levels import _dynamic_ranges", "private name _dynamic_ranges"),
    "a private attribute": ("sim/ue.py", "from ..physics import beam_gain\nbeam_gain._constants", "private name _constants"),
    "a private class method": ("sim/ue.py", "BeamGain._numpy", "private name _numpy"),
    "an absolute import upwards": ("algorithms/grid/levels.py", "import nfsim.study.scenario", "the algorithms layer imports"),
    "a private attribute of a chain": ("sim/ue.py", "import nfsim\nnfsim.physics.beam_gain._constants", "private name _constants"),
    "a private attribute of a new object": ("sim/ue.py", "BeamGain(None, 1.0, 1.0)._beam_cycles", "private name _beam_cycles"),
    "a private attribute of an object in a name": ("sim/ue.py", "def _f():\n    b = BeamGain(None, 1.0, 1.0)\n    return b._w64",
                                                   "private name _w64"),
    "a private attribute by getattr": ("sim/ue.py", "getattr(BeamGain, '_numpy')", "private name _numpy"),
    "importlib upwards": ("physics/link.py", "import importlib\nimportlib.import_module('nfsim.study')",
                          "the physics layer imports nfsim.study"),
    "__import__ of pandas": ("physics/link.py", "__import__('pandas')", "the physics layer imports pandas"),
}


@pytest.mark.parametrize("case", sorted(PLANTED))
def test_a_planted_violation_is_refused(copy, case):
    module, line, message = PLANTED[case]
    _plant(copy, module, line)
    problems = layers.check(copy)
    assert any(message in p for p in problems), problems


def test_a_module_outside_every_layer_is_refused(copy):
    (copy / "extras.py").write_text("import numpy\n")
    assert any("in no layer" in p for p in layers.check(copy))
