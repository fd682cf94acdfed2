import json
import re
from html.parser import HTMLParser
from pathlib import Path

import numpy as np
import pytest

from clegg.cli import main

# the paper's studies (claims 1-7, --quick) behind every test here: a long study, run by `make test`
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert main(["paper", "--out", str(out), "--quick", "--quiet"]) == 0
    claims = {c["id"]: c for c in json.loads((out / "claims.json").read_text())}
    return out, claims


def test_stage_crossover_is_150hz(paper):
    _, c = paper
    assert abs(c[0]["values"]["fc_hz"] - 150) < 0.5 and abs(c[0]["values"]["pm_deg"] - 40) < 0.5


def test_bump_exists_under_quantization_and_tr_lowers_it(paper):
    out, c = paper
    assert c[1]["values"]["bump_db"] > 6          # bump under quantization
    assert c[1]["values"]["hi_diff_db"] < 1.0     # no difference at high frequencies
    assert c[3]["values"]["reduction_db"] > 3     # TR - 5/2 fc lowers it
    assert c[3]["values"]["peak_change_db"] < 0.5
    rows = list(csv_rows(out / "mass_s_sigma.csv"))
    ideal = np.array([float(r["s_meas_db"]) for r in rows if r["case"] == "no quantization"])
    f = np.array([float(r["freq_hz"]) for r in rows if r["case"] == "no quantization"])
    # without quantization the low-frequency slope is steady (no bump): +40..+60 dB/decade below 10 Hz
    lo = f < 10
    slope = np.diff(ideal[lo]) / np.diff(np.log10(f[lo]))
    assert np.all(slope > 35)


def test_tr_fc_raises_the_peak(paper):
    _, c = paper
    assert c[4]["values"]["peak_k1_db"] > c[4]["values"]["peak_no_tr_db"] + 1


def test_floors_equal_q_over_a(paper):
    _, c = paper
    for nm, v in c[6]["values"].items():
        assert abs(v["floor_db"] - v["floor_expected_db"]) < 0.5
    assert abs(c[1]["values"]["floor_db"] - 20 * np.log10(5000e-6 / 2**9 / 1e-3)) < 0.5


def csv_rows(path):
    import csv
    with open(path) as fh:
        yield from csv.DictReader(fh)


class _Collector(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.stack, self.errors = [], [], []

    def handle_starttag(self, tag, attrs):
        if tag not in ("meta", "img", "br", "link"):
            self.stack.append(tag)
        for k, v in attrs:
            if k in ("src", "href"):
                self.refs.append(v)

    def handle_endtag(self, tag):
        if not self.stack or self.stack.pop() != tag:
            self.errors.append(tag)


def test_report_is_well_formed_and_references_existing_files(paper):
    out, _ = paper
    text = (out / "index.html").read_text()
    assert text.startswith("<!DOCTYPE html>")
    p = _Collector()
    p.feed(text)
    assert not p.errors and not p.stack
    assert len(p.refs) > 10
    for ref in p.refs:
        assert (out / ref).is_file(), ref
    assert "NOT reproduced" in text or "reproduced" in text


def test_every_study_writes_figure_data_and_settings(paper):
    out, _ = paper
    for stem in ("sidf_mass", "sidf_stage", "loop_mass", "loop_stage", "mass_s_sigma", "mass_periods", "mass_tr",
                 "mass_k_study", "stage_10nm", "stage_80nm", "stage_noise_cpsd"):
        for ext in ("png", "svg", "csv", "json"):
            assert (out / f"{stem}.{ext}").stat().st_size > 0


@pytest.mark.browser
def test_report_renders_in_headless_chromium(paper, tmp_path):
    import shutil
    import subprocess
    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
    if exe is None:
        pytest.skip("no headless Chromium on this machine")
    out, _ = paper
    shot = tmp_path / "report.png"
    cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
           "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={tmp_path / 'prof'}",
           f"--screenshot={shot}", "--window-size=1200,2000", (out / "index.html").as_uri()]
    subprocess.run(cmd, check=True, timeout=120, capture_output=True)
    assert shot.stat().st_size > 20_000  # a rendered page with figures, not a blank one
    from PIL import Image  # matplotlib depends on pillow
    im = Image.open(shot).convert("L")
    assert im.getextrema()[0] < 100  # some dark pixels: text and plots rendered
