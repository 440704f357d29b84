"""The layers import one way only: cli -> study -> sim -> algorithms -> physics (STYLE.md)."""

import ast
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1] / "nfsim"
RANK = {"physics": 0, "algorithms": 1, "sim": 2, "recording": 2, "study": 3, "report": 3, "cli": 4}
# third-party packages each belong to one layer and above
HEAVY = {"simpy": 2, "rerun": 2, "dask": 3, "distributed": 3, "matplotlib": 3}


def _layer(path: Path) -> str | None:
    rel = path.relative_to(ROOT).parts
    name = rel[0].removesuffix(".py")
    return name if name in RANK else None


def _imports(path: Path):
    tree = ast.parse(path.read_text())
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            for alias in node.names:
                yield alias.name, 0
        elif isinstance(node, ast.ImportFrom):
            yield node.module or "", node.level


def _target_layer(path: Path, module: str, level: int) -> str | None:
    if level == 0:
        parts = module.split(".")
        return parts[1] if parts[0] == "nfsim" and len(parts) > 1 else None
    base = path.relative_to(ROOT).parts[:-1]
    up = base[: len(base) - (level - 1)] if level > 1 else base
    parts = list(up) + (module.split(".") if module else [])
    return parts[0].removesuffix(".py") if parts else None


@pytest.mark.parametrize("path", sorted(ROOT.rglob("*.py")), ids=lambda p: str(p.relative_to(ROOT)))
def test_imports_point_down(path):
    own = _layer(path)
    if own is None:
        return
    for module, level in _imports(path):
        target = _target_layer(path, module, level)
        if target in RANK:
            assert RANK[target] <= RANK[own], f"{path.name} ({own}) imports {module} ({target})"
        top = module.split(".")[0]
        if level == 0 and top in HEAVY:
            assert RANK[own] >= HEAVY[top], f"{path.name} ({own}) imports {top}"
