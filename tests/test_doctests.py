"""The docstring examples run and show what they print; every public function has Returns and
Examples sections.

Each module of the package is one test: its docstring examples run with doctest in the module's
namespace (``...`` matches any text, runs of whitespace compare equal). The examples are kept
small (a few thousand samples, a handful of frequencies), so the whole set takes seconds.
"""
import doctest
import importlib
import inspect
import pkgutil
import re
import warnings
from pathlib import Path

import matplotlib
import pytest

import clegg

matplotlib.use("Agg")

MODULES = sorted(m.name for m in pkgutil.walk_packages(clegg.__path__, "clegg.") if not m.name.endswith("__main__"))
FLAGS = doctest.ELLIPSIS | doctest.NORMALIZE_WHITESPACE


@pytest.mark.parametrize("name", MODULES)
def test_docstring_examples(name, tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)            # examples that write files write them here
    module = importlib.import_module(name)
    finder = doctest.DocTestFinder(exclude_empty=True)
    runner = doctest.DocTestRunner(optionflags=FLAGS)
    report = []
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)     # the examples show the current API
        for test in finder.find(module, name, globs=vars(module).copy()):
            runner.run(test, out=report.append)
    res = runner.summarize(verbose=False)
    assert res.failed == 0, "".join(report)


def test_the_examples_are_found():
    found = sum(len(t.examples) for name in MODULES
                for t in doctest.DocTestFinder().find(importlib.import_module(name), name))
    assert found > 100


PUBLIC_FUNCTIONS = [n for n in clegg.__all__ if inspect.isfunction(getattr(clegg, n))]


@pytest.mark.parametrize("name", PUBLIC_FUNCTIONS)
def test_public_function_has_returns_and_examples(name):
    doc = inspect.getdoc(getattr(clegg, name)) or ""
    for section in ("Returns\n-------", "Examples\n--------"):
        assert section in doc, f"clegg.{name}: no {section.split()[0]} section"


def test_no_docstring_cites_a_document_outside_the_repository():
    """Docstrings point to the method notes in docs/notes, not to a specification kept elsewhere."""
    root = Path(clegg.__file__).parent
    cites = [f"{p.relative_to(root)}:{i}" for p in sorted(root.rglob("*.py"))
             for i, line in enumerate(p.read_text().splitlines(), 1) if re.search(r"\bSPEC\b", line)]
    assert not cites, cites
    notes = Path(__file__).parent.parent / "docs" / "notes"
    for p in sorted(root.rglob("*.py")):
        for ref in re.findall(r"docs/notes/([\w-]+)\.md", p.read_text()):
            assert (notes / f"{ref}.md").exists(), f"{p.name} points to a missing note docs/notes/{ref}.md"
