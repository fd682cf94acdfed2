"""Sphinx configuration of clegg's documentation: method notes (Markdown) and the API reference
(autodoc + numpydoc). Built by ``make docs``; the test suite builds it with warnings as errors."""
from __future__ import annotations

import os
import sys
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE.parent / "src"))
os.environ.setdefault("MPLBACKEND", "Agg")

project = "clegg"
author = "the clegg developers"
copyright = "the clegg developers, BSD-3-Clause"

extensions = [
    "sphinx.ext.autodoc",
    "sphinx.ext.autosummary",
    "sphinx.ext.mathjax",
    "sphinx-mathjax-offline",      # MathJax 3 copied into _static: equations render without a network
    "numpydoc",
    "myst_parser",
    "sphinx_gallery.gen_gallery",
]
source_suffix = {".rst": "restructuredtext", ".md": "markdown"}
root_doc = "index"
exclude_patterns = ["_build", "generated/README.md", "gallery/*.ipynb", "gallery/*.py"]
templates_path = ["_templates"]
myst_enable_extensions = ["dollarmath", "colon_fence"]
myst_heading_anchors = 3

autodoc_member_order = "bysource"
autodoc_typehints = "none"
autodoc_default_options = {"members": True, "undoc-members": False, "show-inheritance": False}
# one page per object listed in api.rst, written into generated/ (git-ignored) at build time
autosummary_generate = True
autosummary_imported_members = False
numpydoc_show_class_members = False
numpydoc_class_members_toctree = False
numpydoc_xref_param_type = False

# the example gallery: one page per script of examples/; the quick ones (a few seconds) run at
# build time and show their output and figures, the others are shown as code (they run for
# minutes: their figures are what they write into results/ when you run them)
sphinx_gallery_conf = {
    "examples_dirs": "../examples",
    "gallery_dirs": "gallery",
    "filename_pattern": r"[\\/](design_stage|identify_stage)\.py$",
    "download_all_examples": False,
    "show_memory": False,
    "show_signature": False,
    "min_reported_time": 1e9,
    "capture_repr": (),
    "matplotlib_animations": False,
}

html_theme = "furo"
html_static_path = []
html_title = "clegg"


def _generate(app):
    """Pages generated from the code: the study-file reference from ``clegg.studyfile.schema``."""
    from clegg.studyfile.schema import reference_table

    out = HERE / "generated"
    out.mkdir(exist_ok=True)
    text = reference_table() + "\n"
    target = out / "study_file_keys.md"
    if not target.exists() or target.read_text() != text:
        target.write_text(text)


def setup(app):
    app.connect("builder-inited", _generate)
