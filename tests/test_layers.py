"""The layering of src/clegg (docs/notes/developing.md, "Layers"), checked on the source.

The import graph is built with ``ast`` from every module of the package: module-level and
function-level imports, relative imports resolved, ``from pkg import submodule`` counted as an
import of the submodule. The test fails on an import cycle between modules, on an import from a
later layer into an earlier one, on an import between the two sibling products (``paper`` and
``studyfile``), and on a private name (``_x``) imported from another module.
"""
from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src"

#: The layers, first to last: a module may import modules of its own layer (without a cycle) and
#: of the layers before it, never of a later one. A layer is a list of module prefixes; the
#: top-level modules not named elsewhere are the model (and infrastructure) layer. Layers that
#: share a rank (a tuple of groups) are siblings: neither imports the other.
LAYERS = [
    ("model", None),
    ("analysis", ["clegg.analysis"]),
    ("simulation", ["clegg.simulation"]),
    ("scale", ["clegg.scale"]),
    ("design", ["clegg.design"]),
    ("export", ["clegg.export"]),
    (("paper", "studyfile"), (["clegg.paper"], ["clegg.studyfile"])),
    ("cli", ["clegg.cli"]),
    ("api", ["clegg"]),            # the package's __init__: what ``import clegg`` gives
]


def module_name(path):
    parts = list(path.relative_to(SRC).with_suffix("").parts)
    if parts[-1] == "__init__":
        parts = parts[:-1]
    return ".".join(parts)


def modules():
    return {module_name(p): p for p in sorted((SRC / "clegg").rglob("*.py"))}


def import_graph():
    """``{module: {(imported module, imported names...)}}`` over every import of the package."""
    mods = modules()
    edges, private = {}, []
    for mod, path in mods.items():
        tree = ast.parse(path.read_text(encoding="utf-8"), str(path))
        package = mod.split(".") if path.name == "__init__.py" else mod.split(".")[:-1]
        targets = edges.setdefault(mod, set())
        for node in ast.walk(tree):
            if isinstance(node, ast.Import):
                targets.update(a.name for a in node.names if a.name.split(".")[0] == "clegg")
            elif isinstance(node, ast.ImportFrom):
                if node.level:
                    base = package[:len(package) - node.level + 1] + ([node.module] if node.module else [])
                    base = ".".join(base)
                else:
                    base = node.module
                if base.split(".")[0] != "clegg":
                    continue
                for alias in node.names:
                    sub = f"{base}.{alias.name}"
                    if sub in mods:
                        targets.add(sub)
                        continue
                    targets.add(base)
                    if alias.name.startswith("_") and not alias.name.startswith("__"):
                        private.append(f"{mod} imports {alias.name} from {base}")
        targets.discard(mod)
    return mods, edges, private


def layer_of(mod):
    """(rank, group name) of a module: the longest matching prefix wins."""
    best = (0, "model", -1)
    for rank, (name, prefixes) in enumerate(LAYERS):
        if prefixes is None:
            continue
        groups = zip(name, prefixes) if isinstance(name, tuple) else [(name, prefixes)]
        for group, prefs in groups:
            for p in prefs:
                if (mod == p or mod.startswith(p + ".")) and len(p) > best[2]:
                    if p == "clegg" and mod != "clegg":
                        continue
                    best = (rank, group, len(p))
    return best[:2]


def test_the_graph_sees_every_kind_of_import():
    mods, edges, _ = import_graph()
    assert len(mods) > 40
    # module level, relative: the package imports the model
    assert "clegg.loop" in edges["clegg"]
    # function level: analysis.bands imports Loop inside a function
    assert "clegg.loop" in edges["clegg.analysis.bands"]
    # ``from . import _validate as V`` is an import of the module clegg._validate
    assert "clegg._validate" in edges["clegg.loop"]


def test_layer_of_places_the_modules():
    assert layer_of("clegg.loop") == (0, "model")
    assert layer_of("clegg.analysis.margins") == (1, "analysis")
    assert layer_of("clegg.simulation") == (2, "simulation")
    assert layer_of("clegg.studyfile.schema") == (6, "studyfile")
    assert layer_of("clegg.cli") == (7, "cli")
    assert layer_of("clegg") == (8, "api")


def test_no_import_from_a_later_layer():
    _, edges, _ = import_graph()
    bad = []
    for mod, targets in sorted(edges.items()):
        rank, group = layer_of(mod)
        for t in sorted(targets):
            trank, tgroup = layer_of(t)
            if trank > rank or (trank == rank and tgroup != group):
                bad.append(f"{mod} ({group}) imports {t} ({tgroup})")
    assert not bad, "imports against the layer order:\n" + "\n".join(bad)


def test_no_import_cycle():
    _, edges, _ = import_graph()
    state, stack, cycles = {}, [], []

    def visit(m):
        state[m] = "open"
        stack.append(m)
        for t in sorted(edges.get(m, ())):
            if state.get(t) == "open":
                cycles.append(" -> ".join(stack[stack.index(t):] + [t]))
            elif t not in state:
                visit(t)
        stack.pop()
        state[m] = "done"

    for m in sorted(edges):
        if m not in state:
            visit(m)
    assert not cycles, "import cycles:\n" + "\n".join(cycles)


def test_no_private_name_crosses_a_module():
    _, _, private = import_graph()
    assert not private, "\n".join(private)


@pytest.mark.parametrize("source, message", [
    ("from .b import f\n", "cycle"),
    ("def g():\n    from .b import f\n", "cycle"),
])
def test_a_cycle_is_found(tmp_path, monkeypatch, source, message):
    """The checks can fail: a two-module cycle (module level or inside a function) is reported."""
    pkg = tmp_path / "clegg"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "a.py").write_text(source)
    (pkg / "b.py").write_text("from .a import g\nfrom .a import _h\n")
    monkeypatch.setitem(globals(), "SRC", tmp_path)
    with pytest.raises(AssertionError, match=message):
        test_no_import_cycle()
    with pytest.raises(AssertionError, match="imports _h from clegg.a"):
        test_no_private_name_crosses_a_module()


def test_an_upward_import_is_found(tmp_path, monkeypatch):
    pkg = tmp_path / "clegg"
    (pkg / "analysis").mkdir(parents=True)
    (pkg / "__init__.py").write_text("")
    (pkg / "analysis" / "__init__.py").write_text("")
    (pkg / "loop.py").write_text("def f():\n    from .analysis import margins\n")
    (pkg / "analysis" / "margins.py").write_text("")
    monkeypatch.setitem(globals(), "SRC", tmp_path)
    with pytest.raises(AssertionError, match=r"clegg.loop \(model\) imports clegg.analysis.margins \(analysis\)"):
        test_no_import_from_a_later_layer()
