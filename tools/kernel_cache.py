#!/usr/bin/env python3
"""Build or check the kernels nfsim ships compiled (``nfsim/_kernels/<python>.xz``, see nfsim._kernel_cache).

    python tools/kernel_cache.py            # build: run the main commands with a fresh cache, pack it (~1 min)
    python tools/kernel_cache.py --check    # exit 1, naming the files, if the archive no longer fits the sources

**Build.** The commands of ``COMMANDS`` run in subprocesses with a fresh ``NUMBA_CACHE_DIR`` and numba's
target set to LLVM's ``haswell`` (``NUMBA_CPU_NAME=haswell``, ``NUMBA_CPU_FEATURES=""``: Haswell's own
features, whatever this host has beyond them). The folder numba wrote (an index ``.nbi`` and data ``.nbc``
files per kernel) is packed with a manifest: the target, the versions of numba, llvmlite and numpy, and
the SHA-256 of every source file the kernels are compiled from: each file that defines one, and each nfsim
module a kernel reads a name from (a callee, a constant, an intrinsic; followed through re-exports).

**Check.** Stale if any of those files changed, or if a shipped kernel now reads a name from a module
outside the manifest. tests/test_kernel_cache.py runs it: a change to a kernel's sources must come with
a rebuilt archive, or the first run of a fresh install compiles again.
"""

from __future__ import annotations

import argparse
import ast
import importlib
import importlib.util
import lzma
import os
import pickle
import subprocess
import sys
import tempfile
import types
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from nfsim import _kernel_cache as kc  # noqa: E402

# the README's main job, a cell, the beam analysis, a UE past two sites: what a new user runs first
COMMANDS = ([], ["compare", "--users", "8"], ["report"],
            ["simulate", "--sites", "2", "--speed", "20", "--handover", "a3"],
            ["simulate", "--sites", "2", "--speed", "20", "--handover", "sensing", "--scheme", "predictive"])


def build(out: Path | None = None) -> Path:
    """Run COMMANDS for the haswell target with a fresh cache and write the archive; returns its path."""
    with tempfile.TemporaryDirectory(prefix="nfsim-kernels-") as tmp:
        cache = Path(tmp) / "numba"
        env = {k: v for k, v in os.environ.items() if not k.startswith(("NUMBA_", "NFSIM_"))}
        env.update(NUMBA_CACHE_DIR=str(cache), NUMBA_CPU_NAME=kc.BUILD_TARGET[0],
                   NUMBA_CPU_FEATURES=kc.BUILD_TARGET[1], MPLBACKEND="Agg", CI="1",
                   PYTHONPATH=os.pathsep.join([str(ROOT), env.get("PYTHONPATH", "")]).rstrip(os.pathsep))
        for argv in COMMANDS:
            code = "import sys; from nfsim.cli import main; sys.exit(main(sys.argv[1:]))"
            subprocess.run([sys.executable, "-c", code, *argv], env=env, check=True, cwd=tmp,
                           stdout=subprocess.DEVNULL)
        files, magic = collect(cache)
    kernels = sorted(rel for rel in files if rel.endswith(".nbi"))
    sources = {rel: kc.file_hash(kc.ROOT / rel) for rel in sorted(dependencies(kernel_files(kernels)))}
    manifest = {"magic": magic, "versions": kc.versions(), "sources": sources, "kernels": len(kernels),
                "commands": [" ".join(["nfsim", *argv]) for argv in COMMANDS]}
    out = out or kc.archive_path()
    out.parent.mkdir(parents=True, exist_ok=True)
    tmp_out = out.with_name(out.name + ".tmp")
    with lzma.open(tmp_out, "wb", preset=9 | lzma.PRESET_EXTREME) as fh:
        pickle.dump({"manifest": manifest, "files": files}, fh, protocol=5)
    os.replace(tmp_out, out)
    return out


def collect(cache: Path) -> tuple[dict[str, bytes], tuple]:
    """The cache folder's files keyed by package-relative path, and the target their indices name."""
    from numba.core.caching import _CacheLocator

    folders = {}
    for folder in [kc.ROOT, *(p for p in kc.ROOT.rglob("*") if p.is_dir() and p.name != "__pycache__")]:
        rel = folder.relative_to(kc.ROOT).as_posix()
        folders[_CacheLocator.get_suitable_cache_subpath(str(folder / "x.py"))] = "" if rel == "." else rel
    files, magic = {}, set()
    for sub in sorted(cache.iterdir()):
        if sub.name not in folders:
            raise SystemExit(f"{sub.name}: a cache folder of no nfsim package folder (nfsim imported from elsewhere?)")
        for f in sorted(sub.iterdir()):
            rel = f"{folders[sub.name]}/{f.name}".lstrip("/")
            files[rel] = f.read_bytes()
            if f.suffix == ".nbi":
                magic |= {tuple(key[1]) for key in _overloads(files[rel])}
    if len(magic) != 1 or next(iter(magic))[1:] != kc.BUILD_TARGET:
        raise SystemExit(f"the cache holds targets {sorted(magic)}, expected one for {kc.BUILD_TARGET}")
    return files, next(iter(magic))


def _overloads(blob: bytes) -> dict:
    import io

    stream = io.BytesIO(blob)
    pickle.load(stream)
    return pickle.loads(stream.read())[1]


def kernel_files(indices) -> set[str]:
    """Package-relative source files of numba index names (``physics/fmath.sin-478.py311.nbi``)."""
    out = set()
    for rel in indices:
        folder, name = rel.rsplit("/", 1) if "/" in rel else ("", rel)
        out.add(f"{folder}/{name.split('.')[0]}.py".lstrip("/"))
    return out


def dependencies(files: set[str]) -> set[str]:
    """``files`` and every nfsim source file their numba kernels read a global name from."""
    from numba.core.dispatcher import Dispatcher

    out = set(files)
    for rel in sorted(files):
        modname = _module_name(rel)
        module = importlib.import_module(modname)
        names = set()
        for obj in vars(module).values():
            if isinstance(obj, Dispatcher) and obj.py_func.__module__ == modname:
                names |= _code_names(obj.py_func.__code__)
        for name in names:
            origin = _origin(modname, name, set())
            if origin is not None:
                out.add(origin)
    return out


def _module_name(rel: str) -> str:
    parts = rel[:-3].split("/")
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(["nfsim", *parts])


def _rel_of(modname: str) -> str | None:
    spec = importlib.util.find_spec(modname)
    if spec is None or spec.origin is None:
        return None
    path = Path(spec.origin).resolve()
    return path.relative_to(kc.ROOT).as_posix() if path.is_relative_to(kc.ROOT) else None


def _code_names(code: types.CodeType) -> set[str]:
    names = set(code.co_names)
    for const in code.co_consts:
        if isinstance(const, types.CodeType):
            names |= _code_names(const)
    return names


def _origin(modname: str, name: str, seen: set) -> str | None:
    """The nfsim file where ``name``, as module ``modname`` sees it, is defined (followed through
    ``from x import name``, a submodule's own file); None outside nfsim."""
    if (modname, name) in seen or not modname.startswith("nfsim"):
        return None
    seen.add((modname, name))
    rel = _rel_of(modname)
    if rel is None:
        return None
    tree = ast.parse((kc.ROOT / rel).read_text())
    package = modname if rel.endswith("__init__.py") else modname.rpartition(".")[0]
    for node in ast.walk(tree):
        if isinstance(node, ast.ImportFrom):
            for alias in node.names:
                if (alias.asname or alias.name) != name:
                    continue
                source = importlib.util.resolve_name("." * node.level + (node.module or ""), package) \
                    if node.level else node.module
                if not source.startswith("nfsim"):
                    return None
                sub = f"{source}.{alias.name}"
                if importlib.util.find_spec(source) and _is_module(sub):
                    return _rel_of(sub)
                return _origin(source, alias.name, seen) or _rel_of(source)
        elif isinstance(node, ast.Import):
            for alias in node.names:
                if (alias.asname or alias.name.split(".")[0]) == name:
                    return _rel_of(alias.name) if alias.name.startswith("nfsim") else None
    return rel


def _is_module(modname: str) -> bool:
    try:
        return importlib.util.find_spec(modname) is not None
    except (ImportError, ValueError):
        return False


def check(path: Path | None = None) -> list[str]:
    """Why the archive no longer fits the sources (empty: it fits)."""
    path = path or kc.archive_path()
    if not path.is_file():
        return [f"{path.relative_to(ROOT)} is missing"]
    manifest = kc.load_archive(path)["manifest"]
    problems = [f"{rel} changed" for rel in kc.stale_sources(manifest)]
    kernels = {rel for rel in manifest["sources"]}
    wanted = dependencies({rel for rel in kernels if _defines_kernels(rel)})
    problems += [f"{rel}: a shipped kernel now reads a name from it" for rel in sorted(wanted - kernels)]
    return problems


def _defines_kernels(rel: str) -> bool:
    from numba.core.dispatcher import Dispatcher

    modname = _module_name(rel)
    module = importlib.import_module(modname)
    return any(isinstance(o, Dispatcher) and o.py_func.__module__ == modname for o in vars(module).values())


def main(argv=None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    p.add_argument("--check", action="store_true", help="exit 1 if the archive no longer fits the sources")
    args = p.parse_args(argv)
    if args.check:
        problems = check()
        for line in problems:
            print(f"stale: {line}")
        if problems:
            print("rebuild it: python tools/kernel_cache.py")
            return 1
        print(f"{kc.archive_path().relative_to(ROOT)} fits the sources")
        return 0
    out = build()
    manifest = kc.load_archive(out)["manifest"]
    print(f"wrote {out.relative_to(ROOT)}: {out.stat().st_size / 1e6:.2f} MB, {manifest['kernels']} kernels, "
          f"{len(manifest['sources'])} source files, target {manifest['magic'][1]}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
