"""The documentation builds without a warning: method notes, study-file reference, API reference.

The build imports every documented object and parses every public docstring (numpydoc), so a
docstring that does not render, a broken cross-reference between the notes or a missing module
fails here. About ten seconds.
"""
import importlib.util
import subprocess
import sys
import tomllib
from pathlib import Path

ROOT = Path(__file__).parent.parent
DOCS = ROOT / "docs"


def test_docs_build_without_warnings(tmp_path):
    # not skipped when Sphinx is missing: the `test` extra installs the `docs` one, so CI builds them
    for module in ("sphinx", "numpydoc", "myst_parser"):
        assert importlib.util.find_spec(module), f"{module} is missing: pip install -e '.[test]' (docs extra)"
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS),
                          str(tmp_path / "html")], capture_output=True, text=True, cwd=ROOT)
    assert run.returncode == 0, run.stdout + run.stderr
    api = (tmp_path / "html" / "api.html").read_text()
    import clegg
    missing = [n for n in clegg.__all__ if f'id="clegg.{n}"' not in api]
    assert not missing, f"exported but not in the API reference: {missing}"
    keys = (tmp_path / "html" / "study-files.html").read_text()
    from clegg.studyfile.schema import KEYS, reference_table
    assert all(k.path in keys for k in KEYS)
    # the page includes the table the build generated from the schema, as the schema gives it now
    assert (DOCS / "generated" / "study_file_keys.md").read_text() == reference_table() + "\n"
    tutorial = (tmp_path / "html" / "tutorial.html").read_text()
    assert 'href="study-files.html"' in tutorial and 'href="notes/s-sigma.html"' in tutorial


def test_the_study_file_table_is_in_one_place():
    """The key table lives in docs/study-files.md (generated); no page keeps a copy to go stale."""
    assert "```{include} generated/study_file_keys.md" in (DOCS / "study-files.md").read_text()
    pages = [ROOT / "README.md", *sorted(DOCS.rglob("*.md"))]
    copies = [p.relative_to(ROOT) for p in pages if "generated" not in p.parts
              and "| key | type | unit | allowed |" in p.read_text()]
    assert not copies, f"a copy of the study-file key table: {copies}"


def test_every_note_is_in_the_toctree():
    index = (DOCS / "index.md").read_text()
    notes = sorted(p.stem for p in (DOCS / "notes").glob("*.md"))
    assert notes and all(f"notes/{n}" in index for n in notes)
    pages = sorted(p.stem for p in DOCS.glob("*.md") if p.stem != "index")
    assert "tutorial" in pages and all(f"\n{p}\n" in index for p in pages)


def test_study_file_example_in_the_docs_is_valid():
    from clegg.studyfile.schema import validate
    text = (DOCS / "study-files.md").read_text()
    block = text.split("```toml\n", 1)[1].split("```", 1)[0]
    d = validate(tomllib.loads(block))
    assert d["simulation"]["fs"] == 10e3 and d["study"]["tr_k"] == [0, 2.5]
