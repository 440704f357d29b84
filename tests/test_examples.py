"""The README's code and the docstring examples run (issue 11: the documentation's code must not rot)."""

import doctest
import importlib
import pkgutil
import re
from pathlib import Path

import pytest

import nfsim

ROOT = Path(__file__).resolve().parents[1]


def _readme_blocks():
    text = (ROOT / "README.md").read_text(encoding="utf-8")
    return re.findall(r"```python\n(.*?)```", text, flags=re.S)


def test_the_readme_has_python_examples():
    assert len(_readme_blocks()) >= 2


@pytest.mark.parametrize("index", range(len(_readme_blocks())))
def test_readme_python_block_runs(index, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)  # a block may write files (e.g. a recording)
    before = set(nfsim.scheme_names())
    try:
        exec(compile(_readme_blocks()[index], f"README.md block {index}", "exec"), {"__name__": "readme"})
    finally:
        for name in set(nfsim.scheme_names()) - before:  # a block that fails before it unregisters
            nfsim.unregister_scheme(name)


def _modules():
    for info in pkgutil.walk_packages(nfsim.__path__, "nfsim."):
        yield info.name


MODULES = sorted(_modules())


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples_run(name):
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE)
    for test in finder.find(module, name, globs={}):
        runner.run(test)
    result = runner.summarize(verbose=False)
    assert result.failed == 0, f"{result.failed} docstring example(s) failed in {name}"


def test_some_modules_have_examples():
    finder = doctest.DocTestFinder(exclude_empty=True)
    count = sum(len(t.examples) for name in MODULES for t in finder.find(importlib.import_module(name), name))
    assert count >= 10
