#!/usr/bin/env python3
"""The import contracts of nfsim (STYLE.md "Layers, imported one way only"), checked from the source.

    python tools/layers.py [PACKAGE_DIR]     # prints every violation, exit 1 if any

Rules, each a contract a test plants a violation of (tests/test_layers.py):

1. **Layers.** Every module belongs to a layer; a layer imports only the layers listed in
   :data:`ALLOWED` (the package root ``nfsim/__init__.py`` and the shared ``_validate``/``_numba_env``/``_kernel_cache``/``_fastinit``
   modules are open to all). Lazy imports inside functions count too.
2. **Heavy packages** (simpy, pandas, dask, rerun, matplotlib...) are imported only by the
   layers of :data:`HEAVY`.
3. **No cycles** between nfsim modules (a package's ``__init__`` counts as a module).
4. **No private names across modules**: no ``from x import _name`` of another module, no
   ``_name`` attribute (anywhere in an attribute chain, or by ``getattr(x, "_name")``) of a module,
   class or function imported from another nfsim module, of a call to one (``Plan(...)._x``), or
   of a name assigned from such a call (``plan = Plan(...); plan._x``). (The package's shared
   ``_validate`` and ``_numba_env`` modules are imported by name; their names are public.) An object
   reached otherwise (a function's argument) has no type here: that case stays with review.

Relative imports are resolved against the importing file's package, including module-less ones
(``from . import x``, ``from .. import study``); ``importlib.import_module("nfsim.x")`` and
``__import__`` with a constant name count as imports.
"""

from __future__ import annotations

import ast
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1] / "nfsim"

# layer -> the nfsim layers it may import
ALLOWED = {
    "physics": set(),
    "algorithms": {"physics"},
    "recording": set(),  # a sink for finished runs: reads their tables by column name
    "viewer": set(),  # `nfsim view`: checks a recording file and runs the Rerun viewer on it
    "sim": {"physics", "algorithms", "recording", "scenes"},
    "report": {"physics"},
    "scenes": {"physics"},  # ray-traced scenes: Sionna RT's paths in a BS's frame
    "study": {"physics", "algorithms", "sim", "recording", "scenes"},
    "cli": {"physics", "algorithms", "sim", "recording", "report", "study", "viewer", "scenes"},
}
SHARED = {"_validate", "_numba_env", "_kernel_cache", "_fastinit", "validation"}  # shared modules, open to every layer
# third-party package -> the layers that may import it
HEAVY = {
    "simpy": {"sim", "study", "cli"},
    "pandas": {"sim", "study", "report", "cli"},
    "pyarrow": {"study"},
    "dask": {"study"},
    "distributed": {"study"},
    "matplotlib": {"study"},
    "rerun": {"recording", "viewer"},
    "psutil": {"sim", "study"},
    "sionna": {"scenes"},
    "mitsuba": {"scenes"},
    "drjit": {"scenes"},
}


def _module_name(root: Path, path: Path) -> str:
    parts = list(path.relative_to(root.parent).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def _layer(module: str) -> str | None:
    """The layer of an nfsim module (its first component under nfsim), None for the root and the shared modules."""
    parts = module.split(".")
    if len(parts) < 2 or parts[1] in SHARED:
        return None
    return parts[1]


class _Imports(ast.NodeVisitor):
    """Every import of a module: (target module, imported names, line), resolved to absolute names."""

    def __init__(self, module: str, is_package: bool) -> None:
        self.module, self.is_package = module, is_package
        self.found: list[tuple[str, list[str], int]] = []
        self.bound: dict[str, str] = {}  # local name -> the nfsim module or object it came from
        self.private_attrs: list[tuple[str, str, int]] = []

    def _base(self, level: int) -> list[str]:
        parts = self.module.split(".")
        if not self.is_package:
            parts = parts[:-1]
        return parts[: len(parts) - (level - 1)] if level > 1 else parts

    def visit_Import(self, node: ast.Import) -> None:
        for alias in node.names:
            self.found.append((alias.name, [], node.lineno))
            if alias.name.startswith("nfsim"):
                self.bound[(alias.asname or alias.name).split(".")[0]] = alias.name if alias.asname else "nfsim"
        self.generic_visit(node)

    def visit_ImportFrom(self, node: ast.ImportFrom) -> None:
        if node.level == 0:
            target = node.module or ""
        else:
            base = self._base(node.level)
            target = ".".join(base + ([node.module] if node.module else []))
        names = [a.name for a in node.names]
        if node.module is None and node.level > 0:
            # ``from . import x``: each name is a submodule (or a name of the package's __init__)
            for alias in node.names:
                self.found.append((f"{target}.{alias.name}", [], node.lineno))
                self.bound[alias.asname or alias.name] = f"{target}.{alias.name}"
        else:
            self.found.append((target, names, node.lineno))
            if target.startswith("nfsim"):
                for alias in node.names:
                    self.bound[alias.asname or alias.name] = f"{target}.{alias.name}"
        self.generic_visit(node)

    def _origin(self, node) -> str | None:
        """The imported nfsim name an expression is rooted in (through attributes and calls), or None."""
        while isinstance(node, (ast.Attribute, ast.Call, ast.Subscript)):
            node = node.func if isinstance(node, ast.Call) else node.value
        if isinstance(node, ast.Name):
            return self.bound.get(node.id)
        return None

    def visit_Assign(self, node: ast.Assign) -> None:
        # plan = Plan(...): the name now holds an object of an imported class
        if isinstance(node.value, ast.Call):
            origin = self._origin(node.value.func)
            if origin is not None:
                for target in node.targets:
                    if isinstance(target, ast.Name):
                        self.bound[target.id] = f"{origin}(...)"
        self.generic_visit(node)

    def visit_Attribute(self, node: ast.Attribute) -> None:
        if node.attr.startswith("_") and not node.attr.startswith("__"):
            origin = self._origin(node.value)
            if origin is not None:
                self.private_attrs.append((origin, node.attr, node.lineno))
        self.generic_visit(node)

    def visit_Call(self, node: ast.Call) -> None:
        func = node.func
        name = func.id if isinstance(func, ast.Name) else func.attr if isinstance(func, ast.Attribute) else ""
        first = node.args[0] if node.args else None
        constant = first.value if isinstance(first, ast.Constant) and isinstance(first.value, str) else None
        if name == "getattr" and len(node.args) >= 2 and isinstance(node.args[1], ast.Constant):
            attr = node.args[1].value
            origin = self._origin(first) if first is not None else None
            if isinstance(attr, str) and attr.startswith("_") and not attr.startswith("__") and origin is not None:
                self.private_attrs.append((origin, attr, node.lineno))
        if name in ("import_module", "__import__") and constant is not None:
            self.found.append((constant, [], node.lineno))
        self.generic_visit(node)


def _modules(root: Path) -> dict[str, Path]:
    return {_module_name(root, p): p for p in sorted(root.rglob("*.py"))}


def _resolve(target: str, modules: dict[str, Path]) -> str | None:
    """The nfsim module a dotted name lives in (``nfsim.physics.DMA`` -> ``nfsim.physics``)."""
    parts = target.split(".")
    while parts:
        name = ".".join(parts)
        if name in modules:
            return name
        parts.pop()
    return None


def check(root: Path = ROOT) -> list[str]:
    """Every violation of the contracts (module docstring) in the package at ``root``, one line each."""
    root = Path(root)
    modules = _modules(root)
    problems: list[str] = []
    graph: dict[str, set[str]] = {m: set() for m in modules}
    for module, path in modules.items():
        rel = path.relative_to(root.parent)
        visitor = _Imports(module, path.name == "__init__.py")
        visitor.visit(ast.parse(path.read_text(encoding="utf-8"), filename=str(path)))
        own = _layer(module)
        if own is not None and own not in ALLOWED:
            problems.append(f"{rel}: the module {module} is in no layer (known: {', '.join(ALLOWED)})")
        for target, names, line in visitor.found:
            top = target.split(".")[0]
            if top in HEAVY and own is not None and own not in HEAVY[top]:
                problems.append(f"{rel}:{line}: the {own} layer imports {top} (allowed in: "
                                f"{', '.join(sorted(HEAVY[top]))})")
            if top != "nfsim":
                continue
            resolved = {_resolve(target, modules)} | {_resolve(f"{target}.{n}", modules) for n in names}
            for dep in resolved - {None, module}:
                graph[module].add(dep)
            layer = _layer(target)
            if own is not None and layer is not None and layer != own and layer not in ALLOWED.get(own, set()):
                problems.append(f"{rel}:{line}: the {own} layer imports {target} (the {layer} layer)")
            for name in names:
                if name.startswith("_") and not name.startswith("__"):
                    problems.append(f"{rel}:{line}: imports the private name {name} from {target}")
        for source, attr, line in visitor.private_attrs:
            problems.append(f"{rel}:{line}: uses the private name {attr} of {source}")
    problems.extend(f"import cycle: {' -> '.join(c)}" for c in _cycles(graph))
    return problems


def _cycles(graph: dict[str, set[str]]) -> list[list[str]]:
    """One cycle per strongly connected component of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []
    counter = [0]
    sys.setrecursionlimit(max(sys.getrecursionlimit(), 10000))

    def visit(v: str) -> None:
        index[v] = low[v] = counter[0]
        counter[0] += 1
        stack.append(v)
        on.add(v)
        for w in sorted(graph.get(v, ())):
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp) + [sorted(comp)[0]])

    for v in sorted(graph):
        if v not in index:
            visit(v)
    return out


def main(argv=None) -> int:
    argv = sys.argv[1:] if argv is None else argv
    problems = check(Path(argv[0]) if argv else ROOT)
    for line in problems:
        print(line)
    print("no violations" if not problems else f"{len(problems)} violations")
    return 1 if problems else 0


if __name__ == "__main__":
    sys.exit(main())
