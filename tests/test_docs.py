"""The documentation builds without a warning: method notes, study-file reference, API reference.

The build imports every documented object and parses every public docstring (numpydoc), so a
docstring that does not render, a broken cross-reference between the notes or a missing module
fails here. The build takes about a minute (one page per API object); it runs once for the module.
"""
import importlib.util
import json
import re
import shutil
import subprocess
import sys
import tomllib
from pathlib import Path

import pytest

ROOT = Path(__file__).parent.parent
DOCS = ROOT / "docs"


@pytest.fixture(scope="module")
def site(tmp_path_factory):
    """The site built once for this module: ``(sphinx run, html folder)``."""
    # not skipped when Sphinx is missing: the `test` extra installs the `docs` one, so CI builds them
    for module in ("sphinx", "numpydoc", "myst_parser", "furo", "sphinx_gallery"):
        assert importlib.util.find_spec(module), f"{module} is missing: pip install -e '.[test]' (docs extra)"
    html = tmp_path_factory.mktemp("docs") / "html"
    run = subprocess.run([sys.executable, "-m", "sphinx", "-W", "--keep-going", "-q", "-b", "html", str(DOCS),
                          str(html)], capture_output=True, text=True, cwd=ROOT)
    return run, html


def test_docs_build_without_warnings(site):
    run, html = site
    assert run.returncode == 0, run.stdout + run.stderr
    # one page per exported object, generated at build time and linked from the API reference
    api = (html / "api.html").read_text()
    import clegg
    missing = [n for n in clegg.__all__ if f'href="generated/clegg.{n}.html"' not in api
               or f'id="clegg.{n}"' not in (html / "generated" / f"clegg.{n}.html").read_text()]
    assert not missing, f"exported but without a page in the API reference: {missing}"
    keys = (html / "study-files.html").read_text()
    from clegg.studyfile.schema import KEYS, reference_table
    assert all(k.path in keys for k in KEYS)
    # the page includes the table the build generated from the schema, as the schema gives it now
    assert (DOCS / "generated" / "study_file_keys.md").read_text() == reference_table() + "\n"
    tutorial = (html / "tutorial.html").read_text()
    assert 'href="study-files.html"' in tutorial and 'href="notes/s-sigma.html"' in tutorial
    index = (html / "index.html").read_text()
    assert 'href="references.html"' in index
    assert index.index('href="getting-started.html"') < index.index('href="tutorial.html"')
    # the notes' display equations are MathJax math, not code blocks
    note = (html / "notes" / "describing-functions.html").read_text()
    assert 'class="math notranslate nohighlight"' in note and "mathjax" in note
    # the example gallery: a page per script of examples/, the quick ones run with their figures
    gallery = (html / "gallery" / "index.html").read_text()
    scripts = sorted(p.stem for p in (ROOT / "examples").glob("*.py"))
    assert all(f'href="{s}.html"' in gallery for s in scripts), scripts
    ran = (html / "gallery" / "design_stage.html").read_text()
    assert "sphx_glr_design_stage_001.png" in ran and (html / "_images" / "sphx_glr_design_stage_001.png").is_file()
    assert re.search(r"paper's choices: K = \d+\.\d\d \(table 16\.41\)", ran), "the script's output is missing"
    # MathJax ships with the site (offline reading): the page loads the local copy, which is there
    assert 'src="../_static/mathjax/tex-chtml.js"' in note and (html / "_static" / "mathjax" / "tex-chtml.js").is_file()


# measures the page after layout and writes the numbers into the DOM, which --dump-dom prints
PROBE = """<script>window.addEventListener('load', function () {
  var d = document.documentElement, out = {page_width: d.scrollWidth, view_width: d.clientWidth, tables: []};
  document.querySelectorAll('table').forEach(function (t) {
    var box = t.parentElement, cols = [];
    t.querySelectorAll('tr:first-child > *').forEach(function (x) { cols.push(x.getBoundingClientRect().width); });
    out.tables.push({width: t.getBoundingClientRect().width, box_width: box.clientWidth,
                     box_right: box.getBoundingClientRect().right, box_overflow: getComputedStyle(box).overflowX,
                     font_px: parseFloat(getComputedStyle(t).fontSize), cols: cols});
  });
  var p = document.createElement('pre'); p.id = 'clegg-probe'; p.textContent = JSON.stringify(out);
  document.body.appendChild(p);
});</script>"""


# waits for MathJax to typeset the page, then writes how many equations it rendered
MATH_PROBE = """<script>window.addEventListener('load', function () {
  function done(n) { var p = document.createElement('pre'); p.id = 'clegg-probe';
    p.textContent = JSON.stringify({rendered: n, source: document.querySelectorAll('.math').length});
    document.body.appendChild(p); }
  if (!(window.MathJax && MathJax.startup && MathJax.startup.promise)) { done(-1); return; }
  MathJax.startup.promise.then(function () { done(document.querySelectorAll('mjx-container').length); });
});</script>"""


def _measure(exe, page, width, profile, probe_js=PROBE):
    """Layout numbers of ``page`` (an html file of the site) in headless Chromium ``width`` px wide."""
    probe = page.with_name(page.stem + ".probe.html")      # beside the page: its CSS and JS resolve
    probe.write_text(page.read_text().replace("</body>", probe_js + "</body>"))
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={profile}",
           "--host-resolver-rules=MAP * ~NOTFOUND",          # offline: the MathJax CDN is not fetched
           f"--window-size={width},900", "--virtual-time-budget=5000", "--dump-dom", probe.as_uri()]
    run = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    dom = run.stdout
    assert '<pre id="clegg-probe">' in dom, f"{page.name}: no measurement\n{run.stderr[-2000:]}"
    return json.loads(dom.split('<pre id="clegg-probe">', 1)[1].split("</pre>", 1)[0])


@pytest.mark.browser
def test_pages_fit_a_1400_px_window_in_headless_chromium(site, tmp_path):
    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
    if exe is None:
        pytest.skip("no headless Chromium on this machine")
    run, html = site
    assert run.returncode == 0, run.stdout + run.stderr
    width = 1400
    measured = {}
    for name in ("index.html", "generated/clegg.pseudo_sensitivity.html", "study-files.html"):
        m = measured[name] = _measure(exe, html / name, width, tmp_path / "profile")
        # the page does not scroll sideways (the scrollbar, if any, takes a few px of the width)
        assert width - 40 <= m["view_width"] <= width and m["page_width"] <= m["view_width"], (name, m)
        for t in m["tables"]:
            # a table wider than its box scrolls inside the box, which stays inside the window
            assert t["box_right"] <= m["view_width"], (name, t)
            assert t["width"] <= t["box_width"] + 1 or t["box_overflow"] in ("auto", "scroll"), (name, t)
    # the measurement sees an overflow: the same page with a block wider than the window scrolls sideways
    wide = html / "wide.html"
    wide.write_text((html / "index.html").read_text().replace("</body>", '<div style="width:2400px">x</div></body>'))
    m_wide = _measure(exe, wide, width, tmp_path / "profile")
    assert m_wide["page_width"] > m_wide["view_width"], m_wide
    # the study-file key table: readable text and no squeezed column
    tables = measured["study-files.html"]["tables"]
    assert len(tables) >= 1, measured["study-files.html"]
    assert tables[0]["font_px"] >= 12 and min(tables[0]["cols"]) >= 50, tables[0]
    # equations render with the network cut off (every host unresolvable): MathJax is the site's own copy
    math = _measure(exe, html / "notes" / "describing-functions.html", width, tmp_path / "profile", MATH_PROBE)
    assert math["source"] > 0 and math["rendered"] >= math["source"], math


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
