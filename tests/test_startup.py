"""What ``import clegg`` and the command line's ``--version``/``--help`` import: structural checks
(which modules end up in ``sys.modules`` of a fresh interpreter), not timings; the timings are in
``benchmarks/startup.py``."""
from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path

import pytest

import clegg

SRC = Path(__file__).resolve().parents[1] / "src"
HEAVY = ("numba", "cvxpy", "control", "dask", "distributed", "matplotlib", "scipy")


def loaded_after(code):
    """The heavy packages in ``sys.modules`` after running ``code`` in a fresh interpreter."""
    probe = code + f"\nimport json, sys\nprint(json.dumps([m for m in {HEAVY!r} if m in sys.modules]))"
    env = {**os.environ, "PYTHONPATH": os.pathsep.join([str(SRC), os.environ.get("PYTHONPATH", "")])}
    out = subprocess.run([sys.executable, "-c", probe], capture_output=True, text=True, env=env, timeout=300,
                         check=True)
    return json.loads(out.stdout.strip().splitlines()[-1])


@pytest.mark.parametrize("flag", ["--version", "--help"])
def test_the_cli_answers_version_and_help_without_the_numerical_package(flag):
    code = ("from clegg.cli import main\n"
            "try:\n"
            f"    main([{flag!r}])\n"
            "except SystemExit as exc:\n"
            "    assert exc.code in (0, None), exc.code\n")
    assert loaded_after(code) == []


def test_import_clegg_imports_no_numerical_dependency():
    assert loaded_after("import clegg") == []


def test_import_clegg_and_help_do_not_read_the_package_metadata():
    # importlib.metadata costs more than the rest of ``import clegg``; only __version__ needs it
    probe = "\nimport sys\nassert 'importlib.metadata' not in sys.modules, 'importlib.metadata imported'"
    loaded_after("import clegg" + probe)
    loaded_after("from clegg.cli import main\ntry:\n    main(['--help'])\nexcept SystemExit:\n    pass" + probe)


def test_a_name_imports_what_it_needs_only():
    # the model layer needs python-control, not the kernels' numba nor the LMI solver
    loaded = loaded_after("import clegg\nclegg.Loop")
    assert "control" in loaded and "numba" not in loaded and "cvxpy" not in loaded
    assert "numba" in loaded_after("import clegg\nclegg.simulate")


def test_every_public_name_resolves_to_its_module_object():
    import importlib
    assert len(clegg.__all__) == len(set(clegg.__all__))
    for name in clegg.__all__:
        module = importlib.import_module(f"clegg.{clegg._WHERE[name]}")
        assert getattr(clegg, name) is getattr(module, name), name
    assert set(clegg.__all__) == set(clegg._WHERE) - {"__version__"}
    from clegg._version import __version__
    assert clegg.__version__ == __version__
    assert set(clegg.__all__) <= set(dir(clegg))


def test_the_lazy_table_matches_the_type_checking_imports():
    """``_EXPORTS`` (what runs) and the ``TYPE_CHECKING`` imports (what type checkers and the layer
    test read) name the same modules and names."""
    tree = ast.parse((SRC / "clegg" / "__init__.py").read_text(encoding="utf-8"))
    block = next(n for n in tree.body if isinstance(n, ast.If) and getattr(n.test, "id", "") == "TYPE_CHECKING")
    static = {(node.module, a.name) for node in block.body for a in node.names}
    lazy = {(module, name) for module, names in clegg._EXPORTS.items() for name in names}
    assert static == lazy


def test_subpackages_and_unknown_names():
    assert clegg.systems.MASS["fs"] == 10e3
    with pytest.raises(AttributeError, match="no_such_name"):
        clegg.no_such_name  # noqa: B018
    assert not hasattr(clegg, "_no_such_private")


@pytest.mark.parametrize("argv", [["run", "no_such_study.toml"], ["check", "no_such_study.toml"],
                                  ["export", "no_such_study.toml", "--out", "build"]])
def test_a_bad_study_file_is_reported_before_the_numerical_package_is_imported(argv, tmp_path):
    # a typo in the path (or in the file) costs the user the TOML parse, not seconds of imports
    code = ("import sys\nfrom clegg.cli import main\nrc = main(sys.argv[1:])\n"
            f"heavy = sorted(set({sorted(HEAVY)!r}) & set(sys.modules))\nprint(rc, heavy)\n")
    run = subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, cwd=tmp_path,
                         env=dict(os.environ, PYTHONPATH=SRC))
    assert run.stdout.split("\n")[0] == "2 []", run.stdout + run.stderr
    assert run.stderr.strip() == "clegg: error: no_such_study.toml: no such study file"
    bad = tmp_path / "bad.toml"
    bad.write_text('name = "x"\n[plant]\nnum = [1.0]\nden = [1.0, 0.0, 0.0]\n[contrloler]\ntype = "cglp_pid"\n')
    run = subprocess.run([sys.executable, "-c", code, argv[0], str(bad), *argv[2:]], capture_output=True, text=True,
                         cwd=tmp_path, env=dict(os.environ, PYTHONPATH=SRC))
    assert run.stdout.split("\n")[0] == "2 []", run.stdout + run.stderr
    assert "contrloler" in run.stderr and run.stderr.count("\n") >= 1 and "Traceback" not in run.stderr
