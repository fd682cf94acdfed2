import json
import re
from html.parser import HTMLParser

import numpy as np
import pytest

import clegg
from clegg.cli import main
from clegg.paper.amplitude import choose_amplitude, judge

# the paper's studies (claims 1-7, --quick) behind every test here: a long study, run by `make test`
pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def paper(tmp_path_factory):
    out = tmp_path_factory.mktemp("paper")
    assert main(["paper", "--out", str(out), "--quick", "--quiet"]) == 0
    claims = {c["id"]: c for c in json.loads((out / "claims.json").read_text())}
    return out, claims


def test_choose_amplitude_takes_the_middle_of_the_longest_best_run():
    """Synthetic verdicts over 7 amplitudes: counts 1 2 3 3 3 2 3 -> the longest run of the best
    count (3) is indices 2-4; its log-middle is index 3 (oracle: by hand)."""
    a = 1e-3 * 2.0 ** np.arange(7)
    holds = {"1a": np.ones(7, bool), "1b": np.array([0, 1, 1, 1, 1, 1, 1], bool),
             "1c": np.array([0, 0, 1, 1, 1, 0, 1], bool), "3": np.zeros(7, bool)}
    A, n, ids = choose_amplitude(a, holds)
    assert A == a[3] and n == 3 and ids == ["1a", "1b", "1c"]


def test_judge_reads_each_claim_at_its_frequency():
    """Two amplitudes on a grid with the claims' frequencies: the verdicts follow the thresholds
    (oracle: the numbers are constructed to sit on either side of each threshold)."""
    f = np.array([10.0, 63.0, 80.0, 300.0]) / (2 * np.pi)
    ideal = np.array([-95.0, -45.0, -38.0, -10.0])
    floor = np.array([-40.0, -76.0])
    s_q = np.array([[-40.5, -30.0, -26.0, -9.0], [-72.0, -44.0, -37.5, -9.0]])
    s_tr = s_q - np.array([[0.0, 4.0, 3.0, 0.0], [0.0, 8.0, 1.0, 0.0]])
    rpp_q = np.array([[800.0, 145.0, 78.0, 2.0], [1200.0, 10.0, 10.0, 2.0]])
    nums, holds = judge(f, s_q, s_tr, ideal, rpp_q, np.full(4, 10.0), floor, fc_hz=150.0)
    assert holds["1a"].tolist() == [True, False]   # -0.5 dB from the floor / 4 dB above it
    assert holds["1b"].tolist() == [True, False]   # 10 dB bump / 1 dB
    assert holds["1c"].tolist() == [False, True]   # 12 dB / 0.5 dB difference
    assert holds["2"].tolist() == [True, False]
    assert holds["3"].tolist() == [False, True]    # 4 dB / 8 dB largest reduction below f_c/3
    np.testing.assert_allclose(nums["3"], [4.0, 8.0])


VERDICT = re.compile(r"^(reproduced|reproduced under assumption: .+|not reproduced \(.+\))$")


def test_stage_crossover_is_150hz(paper):
    _, c = paper
    assert abs(c["0"]["values"]["fc_hz"] - 150) < 0.5 and abs(c["0"]["values"]["pm_deg"] - 40) < 0.5
    # the mass table's wc is not its SIDF crossover: said so, and the studies use the table's
    assert c["0m"]["holds"] is False and abs(c["0m"]["values"]["wc_sidf"] - 1075.5) < 0.5


def test_every_claim_has_a_verdict_of_the_three_forms(paper):
    _, c = paper
    for cid in ("0", "0m", "1a", "1b", "1c", "1d", "1e", "1-all", "2", "3", "3b", "3p", "4", "5",
                "6a", "6b", "6c", "6d", "6e", "7"):
        v = c[cid]["verdict"]
        assert VERDICT.match(v), (cid, v)
        assert v.startswith("reproduced") == bool(c[cid]["holds"]), cid
        assert ("under assumption" in v) == (bool(c[cid]["holds"]) and bool(c[cid]["assumption"])), cid
    # 1b (a bump at 63 rad/s) and 1c (no difference at 80 rad/s) need disjoint ranges of A
    assert c["1-all"]["holds"] is False


def test_claims_follow_from_the_numbers(paper):
    out, c = paper
    assert c["1d"]["values"]["hi_diff_db"] < 1.0        # no difference at high frequencies
    assert c["4"]["values"]["peak_k1_db"] > c["4"]["values"]["peak_no_tr_db"] + 1  # TR - fc raises the peak
    assert c["3p"]["values"]["peak_change_db"] < 0.5
    summary = json.loads((out / "summary.json").read_text())
    A = summary["amplitude_m"]
    # the chosen A is a grid amplitude of the map, and the ranges table judges every claim there
    rows = list(csv_rows(out / "mass_amplitude_map.csv"))
    assert any(abs(float(r["amplitude"]) / A - 1) < 1e-12 for r in rows)
    assert {r["claim"] for r in summary["ranges"]} == {"1a", "1b", "1c", "2", "3"}
    for r in summary["ranges"]:
        held = c[r["claim"]]["holds"]
        assert (r[f"at A = {A * 1e3:.3g} mm"] == "holds") == held, r["claim"]
    # without quantization the low-frequency slope is steady (no bump): +40..+60 dB/decade below 10 Hz
    rows = list(csv_rows(out / "mass_s_sigma.csv"))
    ideal = np.array([float(r["s_meas_db"]) for r in rows if r["case"] == "no quantization"])
    f = np.array([float(r["freq_hz"]) for r in rows if r["case"] == "no quantization"])
    lo = f < 10
    slope = np.diff(ideal[lo]) / np.diff(np.log10(f[lo]))
    assert np.all(slope > 35)


def test_band_law_fit_is_reported_and_near_the_library_constants(paper):
    """The quick map is coarse (4 amplitudes, 12 frequencies), so the fitted constants only
    need to land within a factor 1.6 of the library's (fitted on the full map)."""
    out, _ = paper
    law = json.loads((out / "summary.json").read_text())["band_law"]
    assert law["n_edges"][0] >= 2 and law["n_edges"][1] >= 2
    assert 1 / 1.6 < law["c_low"] / clegg.analysis.bands.BAND_LOW_Q < 1.6
    assert 1 / 1.6 < law["c_high"] / clegg.analysis.bands.BAND_HIGH_Q < 1.6


def test_floors_equal_q_over_a(paper):
    out, c = paper
    fl = c["6a"]["values"]["floors_db"]
    assert abs(fl["10"] - 20 * np.log10(10e-9 / 30e-6)) < 1e-9 and abs(fl["80"] - 20 * np.log10(80e-9 / 30e-6)) < 1e-9
    rows = list(csv_rows(out / "stage_80nm.csv"))
    prof = [r for r in rows if r["case"] == "30 um, 1/f^2 above 5 Hz"]
    for r in prof:  # the profiled amplitude's floor is a curve: Q / A(f)
        assert float(r["floor_db"]) == pytest.approx(20 * np.log10(80e-9 / float(r["amplitude"])))
    assert float(prof[-1]["amplitude"]) == pytest.approx(30e-6 * (5.0 / float(prof[-1]["freq_hz"])) ** 2)


def csv_rows(path):
    import csv
    with open(path) as fh:
        yield from csv.DictReader(fh)


class _Collector(HTMLParser):
    def __init__(self):
        super().__init__()
        self.refs, self.stack, self.errors, self.anchors, self.ids = [], [], [], [], set()

    def handle_starttag(self, tag, attrs):
        if tag not in ("meta", "img", "br", "link"):
            self.stack.append(tag)
        for k, v in attrs:
            if k in ("src", "href"):
                (self.anchors if v.startswith("#") else self.refs).append(v)
            if k == "id":
                self.ids.add(v)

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
    for a in p.anchors:  # the contents and the claims' figure links lead somewhere
        assert a[1:] in p.ids, a
    assert len(p.anchors) >= 6 + 20
    assert "not reproduced (" in text and "reproduced under assumption" in text
    # figures on a grid of equal cells, each with a caption saying what to look at
    # figures on a grid, each at its own aspect (tall ones across the row), with a caption saying what to look at
    assert 'class="grid"' in text
    aspects = re.findall(r'<img src="[^"]+" style="aspect-ratio:([0-9.]+)/([0-9.]+)"', text)
    assert len(aspects) >= 13 and len({round(float(w) / float(h), 2) for w, h in aspects}) >= 3
    assert all((float(h) > float(w)) == bool(tall) for tall, w, h in
               re.findall(r'<figure id="[^"]+"( class="tall")?><img src="[^"]+" style="aspect-ratio:([0-9.]+)/([0-9.]+)"',
                          text))
    caps = re.findall(r"<figcaption><b>([^<]+)</b>: ([^<]*)<a ", text)
    assert len(caps) == len(re.findall("<figure id=", text)) >= 13
    assert all(len(cap.strip()) > 40 for _, cap in caps)


def test_every_claim_links_its_figures(paper):
    """Each claim of the run has a row in CLAIM_FIGURES (the paper's figure, the report's ones)
    and every row is a claim of the run; every figure named exists in the report."""
    from clegg.paper.report import CLAIM_FIGURES
    out, claims = paper
    assert set(claims) == set(CLAIM_FIGURES)
    text = (out / "index.html").read_text()
    for cid, (where, figs) in CLAIM_FIGURES.items():
        assert where.startswith(("Fig", "Table")) and figs, cid
        for f in figs:
            assert re.search(f'<figure id="fig-{f}"[ >]', text), (cid, f)
    assert re.search(r'<div class="summary"><b>20 claims: \d+ reproduced', text)


def test_every_study_writes_figure_data_and_settings(paper):
    out, _ = paper
    for stem in ("sidf_mass", "sidf_stage", "loop_mass", "loop_stage", "mass_amplitude_map", "mass_band_law",
                 "mass_s_sigma", "mass_periods", "mass_tr_effects", "mass_k_study", "stage_10nm", "stage_80nm",
                 "stage_noise_cpsd", "prediction_stage", "prediction_mass", "multitone", "reset_laws", "fixed_point"):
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


def test_report_sets_the_frequency_domain_prediction_beside_simulation(paper):
    """S_inf from the frequency domain over the simulated S_sigma, ideal and quantized:
    it is valid somewhere on both loops, and under quantization the simulated S_sigma rises far
    (> 10 dB) above anything the prediction shows -- the degradation the paper is about."""
    import json
    out, _ = paper
    pred = json.loads((out / "summary.json").read_text())["prediction"]
    for key in ("stage", "mass"):
        assert pred[key]["orbit_valid_points"] > 0
        assert pred[key]["quantized_gap_db"] > 10



def test_report_has_the_multitone_study(paper):
    """Sums of sines on the mass and stage loops: a row per (case, tone set, tone) of TR's gain in
    the multitone run and alone, and the superposition defect. Alone, TR lowers the mass loop's
    10 Hz tone (inside its degraded band) by more than 1 dB (2.4-2.8 dB measured)."""
    out, _ = paper
    multi = json.loads((out / "summary.json").read_text())["multitone"]
    gains = multi["gains"]
    assert len(gains) == 2 * (2 + 3)
    mass10 = [g for g in gains if g["case"] == "mass" and g["freq_hz"] == 10.0]
    assert all(g["tr_gain_single_db"] > 1.0 for g in mass10)
    assert all(np.isfinite(g["defect_no_tr_db"]) for g in gains)
    assert "superposition defect" in multi["summary"]
    text = (out / "index.html").read_text()
    assert 'id="fig-multitone"' in text and 'id="multitone"' in text and 'href="#multitone"' in text


def test_report_has_the_reset_law_study(paper):
    """Both loops of the paper (the mass loop, the stage at 10 nm and 80 nm), every law of the
    study on each, with finite numbers and boolean steady-state flags; each loop's finding names
    the law with the lowest worst-in-band value among the laws settled at every point
    (recomputed here from the rows); where the error is far above the bands (2 Q against an
    error of about the reference amplitude at 300 Hz, S_sigma near 0 dB) every law resets at the
    error's two zero crossings or band entries per period (oracle: a sinusoid of amplitude
    E >> delta enters abs(v) < delta twice per period)."""
    from clegg.paper.reset_laws import finding, law_loops, study_loops
    out, _ = paper
    laws = json.loads((out / "summary.json").read_text())["reset_laws"]
    rows = laws["rows"]
    loops = study_loops()
    assert [i["loop"] for i in laws["loops"]] == [c.name for c in loops] and len(loops) == 3
    assert [c.loop.sensor.q for c in loops[1:]] == [10e-9, 80e-9]
    for c, info in zip(loops, laws["loops"]):
        mine = [r for r in rows if r["loop"] == c.name]
        assert [r["law"] for r in mine] == list(law_loops(c.loop, c.fc_hz)) and len(mine) == 8
        lo, hi = info["band_hz"]
        for r in mine:
            for k in ("worst_band_db", "at_mid_db", "peak_db", "resets_min", "resets_max", "resets_mid"):
                assert np.isfinite(r[k]), (c.name, r["law"], k)
            for k in ("converged", "worst_band_converged", "at_mid_converged", "peak_converged",
                      "band_points_converged"):
                assert isinstance(r[k], bool), (c.name, r["law"], k)
            assert r["converged"] == (not r["unconverged_hz"])
            assert lo <= r["worst_band_hz"] <= hi and 80 <= r["peak_hz"] <= 300
            assert lo <= r["mid_hz"] == c.f_mid_hz <= hi
        assert info["finding"] == finding(mine)
        settled = [r for r in mine if r["band_points_converged"] and r["peak_points_converged"]]
        best = min(settled, key=lambda r: r["worst_band_db"])
        if best["worst_band_db"] < mine[0]["worst_band_db"] - 0.05:
            assert info["finding"].startswith(best["law"]) and f"{best['worst_band_db']:.1f} dB" in info["finding"]
        else:
            assert info["finding"].startswith("no law")
    top = [r for r in csv_rows(out / "reset_laws.csv") if float(r["freq_hz"]) == 300.0]
    assert sorted({r["loop"] for r in top}) == sorted(c.name for c in loops) and len(top) == 24
    for r in top:
        assert abs(float(r["resets_per_period"]) - 2) < 0.1, (r["loop"], r["case"])
    for ext in ("png", "svg", "csv", "json"):
        assert (out / f"reset_laws.{ext}").stat().st_size > 0
    text = (out / "index.html").read_text()
    assert 'id="fig-reset_laws"' in text and 'id="reset-laws"' in text and 'href="#reset-laws"' in text
    for c in loops:
        assert f"<td>{c.name}</td>" in text


def test_reset_law_noise_figure_is_the_noise_study_per_law(paper, monkeypatch):
    """The noise figure of the reset-law study is the paper's noise study run per law: with the
    noise study's one seed, the stage at 10 nm gives the claim-7 rms of the zero crossing and of
    TR - 5/2 f_c (oracle: the noise study's own loops, built separately; the same simulation, so
    equal to rounding, rtol 1e-12). In the report's rows every law has a finite noise figure, the
    zero crossing's ratio is exactly 1, and a change is claimed only beyond its standard error."""
    from clegg.paper import reset_laws
    out, claims = paper
    rows = json.loads((out / "summary.json").read_text())["reset_laws"]["rows"]
    for r in rows:
        assert np.isfinite(r["noise_rms_m"]) and r["noise_diverged"] == 0, (r["loop"], r["law"])
        if r["law"] == "zero crossing":
            assert r["noise_ratio"] == 1.0 and r["noise_ratio_se"] == 0.0 and not r["noise_changed"]
        if r["noise_changed"]:
            assert abs(r["noise_ratio"] - 1) > max(2 * r["noise_ratio_se"], 0.01)
    monkeypatch.setitem(reset_laws.NOISE_SEEDS, True, (1,))
    stage10 = [c for c in reset_laws.study_loops() if c.loop.sensor.q == 10e-9][0]
    noise = reset_laws.noise_figures(stage10, quick=True)
    seven = claims["7"]["values"]
    np.testing.assert_allclose(noise["zero crossing"]["noise_rms_m"], seven["standard reset"], rtol=1e-12)
    np.testing.assert_allclose(noise[f"TR - {reset_laws.K_TR:g} f_c"]["noise_rms_m"], seven["TR - 5/2 fc"],
                               rtol=1e-12)


def test_reset_law_table_marks_points_without_steady_state():
    """A value whose point has no established steady state is never a plain number in the table
    (synthetic rows: one settled law, one with an unsettled worst band point, one with an
    unsettled point elsewhere in the band)."""
    from clegg.paper.report import _law_rows
    base = {"loop": "mass", "law": "a", "worst_band_db": -16.46, "worst_band_hz": 30.8, "worst_band_converged": True,
            "band_points_converged": True, "band_points": 4, "band_points_unsettled": 0, "mid_hz": 10.0,
            "at_mid_db": -30.8, "at_mid_converged": True, "peak_db": 3.5, "peak_hz": 300.0, "peak_converged": True,
            "resets_min": 2.0, "resets_max": 330.7, "resets_mid": 151.8, "converged": True, "unconverged_hz": [],
            "noise_rms_m": 8.26e-5, "noise_ratio": 1.0, "noise_ratio_se": 0.0, "noise_diverged": 0}
    worst_bad = {**base, "law": "b", "worst_band_converged": False, "band_points_converged": False,
                 "noise_rms_m": 1.25e-4, "noise_ratio": 1.524, "noise_ratio_se": 0.018,
                 "band_points_unsettled": 1, "converged": False, "unconverged_hz": [30.8]}
    other_bad = {**base, "law": "c", "band_points_converged": False, "band_points_unsettled": 1,
                 "at_mid_converged": False, "converged": False, "unconverged_hz": [10.0]}
    a, b, c = _law_rows([{**base, "law": "zero crossing"}, worst_bad, other_bad])
    assert a["worst in band [dB]"] == "-16.5 at 30.8 Hz" and a["steady state"] == "yes"
    assert a["loop"] == "mass" and a["in band [dB]"] == "-30.8 at 10 Hz"
    # the noise figure with its unit; beside the zero crossing's, the paired ratio +- its standard error
    assert a["noise figure (true-error rms)"] == "82.6 um"
    assert b["noise figure (true-error rms)"] == "125 um (+52.4 +- 1.8 %)"
    assert "steady state" not in a["in band [dB]"] + a["peak [dB]"] + a["resets / period"]
    assert b["worst in band [dB]"].endswith("(no steady state)") and b["steady state"] == "no at 30.8 Hz"
    assert "1 of 4 band points without steady state" in c["worst in band [dB]"]
    assert c["in band [dB]"] == "-30.8 at 10 Hz (no steady state)" and "not all in steady state" in c["resets / period"]


def test_reset_law_finding_is_computed_from_the_rows():
    """Synthetic rows (oracle: by hand): the lowest settled law is named with its gain and its
    peak change; a lower value of an unsettled law is named beside it, never as the finding."""
    from clegg.paper.reset_laws import finding

    def row(law, band, peak, settled=True, mid=-30.0):
        return {"law": law, "worst_band_db": band, "peak_db": peak, "band_points_converged": settled,
                "peak_points_converged": True, "mid_hz": 10.0, "at_mid_db": mid, "at_mid_converged": True,
                "noise_ratio": 1.0, "noise_ratio_se": 0.0, "noise_changed": False}

    rows = [row("zero crossing", -16.5, 3.5), row("a", -19.0, 4.0), row("b", -21.0, 3.0, settled=False)]
    line = finding(rows)
    assert line.startswith("a gives the lowest worst S_sigma over the degraded band: -19.0 dB, 2.5 dB below")
    assert "at a peak of 4.0 dB (+0.5 dB against" in line and "b reads -21.0 dB, but not every one of its points" in line
    tie = finding(rows + [row("d", -18.97, 3.0)])
    assert tie.startswith("a (and d, within 0.05 dB) gives the lowest")
    assert finding(rows[:1] + [row("c", -10.0, 3.5)]).startswith("no law with a steady state everywhere lowers")
    # a settled law within 0.05 dB of a settled zero crossing is no gain
    assert finding(rows[:1] + [row("e", -16.53, 3.5)]).startswith("no law with a steady state everywhere lowers")
    # the in-band frequency: the lowest settled value there, by hand
    assert "; at 10 Hz none is 0.05 dB or more below the zero crossing's -30.0 dB;" in line
    assert line.endswith("; no law changes the noise figure (the true error's rms under sensor noise)")
    mid = finding(rows + [row("f", -10.0, 3.5, mid=-34.0), {**row("g", -10.0, 3.5, mid=-40.0), "at_mid_converged": False}])
    assert "; at 10 Hz f is lowest: -34.0 dB, 4.0 dB below the zero crossing;" in mid
    noisy = finding(rows + [{**row("h", -10.0, 3.5), "noise_ratio": 1.524, "noise_ratio_se": 0.018,
                             "noise_changed": True},
                            {**row("i", -10.0, 3.5), "noise_ratio": 0.95, "noise_ratio_se": 0.01,
                             "noise_changed": True}])
    assert noisy.endswith("against the zero crossing's: i -5.0 % (+- 1.0), h +52.4 % (+- 1.8)")
    assert finding([row("zero crossing", -16.5, 3.5, settled=False)]).startswith("no law has a steady state")


def test_report_has_the_fixed_point_study(paper):
    """The stage's controller in fixed point: a row per (resolution, TR, word) and for double
    precision, each with finite values; formats chosen with one bit of headroom do not overflow
    (their ranges come from double runs of the same points). From 24 bits on S_sigma at the band
    point is double's within 1 dB: the integer controller's u is double's within ~1e-7 of its
    range at 32 bits (tests/test_wordlength.py), but in the quantized band a perturbation that
    small can move the loop to another of its quasi-periodic orbits (TR alone moves the 10 Hz
    point by about 0.5 dB), so 1 dB, the study's own threshold. At 12 bits the error's LSB (about
    60 nm for a range of 46 um with one bit of headroom) is near the 80 nm encoder's step, and
    S_sigma at 10 Hz rises by more than 3 dB (13 dB measured): the runs read the arithmetic. The
    finding is recomputed from the rows."""
    from clegg.paper import fixed_point as fx
    out, _ = paper
    v = json.loads((out / "summary.json").read_text())["fixed_point"]
    rows = v["rows"]
    words = list(fx.QUICK_WORDS)
    assert v["words"] == words and v["resolutions_nm"] == list(fx.QUICK_RESOLUTIONS_NM)
    assert [(r["nm"], r["tr"], r["word"]) for r in rows] == [
        (nm, tr, w) for nm in fx.QUICK_RESOLUTIONS_NM for tr in ("no TR", f"TR - {fx.K_TR:g} f_c")
        for w in ["double"] + words]
    for r in rows:
        assert np.isfinite(r["worst_band_db"]) and np.isfinite(r["peak_db"]) and r["overflows"] == 0, r
        if r["word"] == "double":
            assert r["change_db"] == 0.0 and r["frac_bits"] is None
            continue
        assert len(r["frac_bits"]) == 6                        # e, u and the four states
        if r["word"] >= 24 and r["change_points"]:
            assert abs(r["change_db"]) < 1.0 and abs(r["peak_vs_double_db"]) < 1.0, r
        if r["word"] == 12:
            assert r["change_db"] > 3.0, r
    assert v["finding"] == fx.finding(rows)
    text = (out / "index.html").read_text()
    assert 'id="fig-fixed_point"' in text and 'id="fixed-point"' in text and 'href="#fixed-point"' in text
    import html
    assert html.escape(v["finding"][1:]) in text


def _fx_rows(spec, f=(10.0, 20.0)):
    """Rows at 80 nm from ``(word, S no TR per band point, S TR per band point, band no TR)``: every
    point in steady state, the peak 3.7 dB, the worst and the largest change against double
    taken over the two band points."""
    rows = []
    for tr, i in (("no TR", 1), ("TR - 2.5 f_c", 2)):
        base = next(s[i] for s in spec if s[0] == "double")
        for s in spec:
            d = [a - b for a, b in zip(s[i], base)]
            j = max(range(len(d)), key=lambda k: abs(d[k]))
            rows.append({"nm": 80, "tr": tr, "word": s[0], "worst_band_db": max(s[i]),
                         "worst_band_hz": f[s[i].index(max(s[i]))], "worst_band_vs_double_db": max(s[i]) - max(base),
                         "band_points_converged": True, "change_db": d[j], "change_hz": f[j], "change_points": len(f),
                         "peak_db": 3.7, "peak_hz": 150.0, "peak_vs_double_db": 0.0, "peak_converged": True,
                         "band_hz": s[3] if tr == "no TR" else None, "overflows": 0, "converged": True,
                         "band_freqs_hz": list(f), "band_s_db": list(s[i]), "band_converged": [True] * len(f),
                         "frac_bits": None})
    return rows


def test_fixed_point_finding_is_computed_from_the_rows():
    """Synthetic rows (oracle: by hand): the shortest word from which on every row is within
    1 dB of double at every band point is named with the largest change there; shorter words are
    named with theirs; TR's gain is the largest pointwise gain; a band nearer the experiment's
    5-60 Hz or a TR gain 1 dB above double's counts as a move towards the experiment; the
    overflows are summed."""
    from clegg.paper.fixed_point import finding, holding_words, tr_gains
    still = _fx_rows([("double", [-42.6, -30.0], [-43.1, -30.0], None), (12, [-30.0, -28.0], [-30.0, -28.0], None),
                      (16, [-42.5, -30.0], [-43.0, -30.0], None), (32, [-42.6, -30.3], [-43.3, -30.0], None)])
    g = tr_gains(still)
    assert g[(80, "double")] == pytest.approx(0.5) and g[(80, 12)] == 0.0 and g[(80, 32)] == pytest.approx(0.7)
    assert holding_words(still, 80) == [16, 32]
    line = finding(still)
    assert line.startswith("at 80 nm, words of 16 bits and more stay within 1 dB of double precision (S_sigma in the "
                           "band -0.30 dB at most, 32 bits, no TR, 20 Hz; peak +0.00 dB) and change TR's gain "
                           "(0.50 dB in double) by +0.20 dB at most (32 bits); shorter words move S_sigma in the band by "
                           "up to +13.10 dB (12 bits, TR - 2.5 f_c, 10 Hz), TR's gain to 0.00 dB at 12 bits; "
                           "band edges not measured (quick mode); 0 overflows in all the fixed-point runs; so fixed "
                           "point moves neither the degraded band nor TR's gain towards the experiment's (5-60 Hz")
    moved = _fx_rows([("double", [-42.6, -30.0], [-43.1, -30.0], [3.0, 15.0]),
                      (12, [-38.0, -30.0], [-41.0, -30.0], [3.0, 45.0]),
                      (32, [-42.6, -30.0], [-43.1, -30.0], [3.0, 15.0])])
    moved[1]["overflows"] = 7
    line = finding(moved)
    assert "words of 32 bits and more stay within 1 dB" in line
    assert "shorter words move S_sigma in the band by up to +4.60 dB (12 bits, no TR, 10 Hz), TR's gain to 3.00 dB " \
           "at 12 bits" in line
    assert "the degraded band (no TR) is 3-15 Hz in double, 3-45 Hz at 12 bits, 3-15 Hz at 32 bits; 7 overflows" in line
    assert line.endswith("so fixed point moves the results towards the experiment's: the band closer to the "
                         "experiment's 5-60 Hz at 12 bits; TR's gain 1 dB or more above double's at 12 bits")
    assert finding([r for r in moved if r["word"] != 32]).startswith(
        "at 80 nm, no word length of the study stays within 1 dB of double precision; shorter words")
    unsettled = [dict(r, change_points=0, change_db=float("nan")) if r["word"] == 32 else r for r in still]
    assert holding_words(unsettled, 80) == []                 # a word with no comparable point does not hold
    # as read back from summary.json (NaN written as null): the same finding
    from clegg.fileio import dumps_json
    assert finding(json.loads(dumps_json(unsettled))) == finding(unsettled)


def test_fixed_point_table_has_a_row_per_word():
    """The table's rows from summary.json's data (NaN as null): one per word, double first."""
    from clegg.fileio import dumps_json
    from clegg.paper.report import _fixed_point_rows
    rows = _fx_rows([("double", [-42.6, -30.0], [-43.1, -30.0], [3.0, 15.0]),
                     (16, [-42.5, -30.0], [-43.0, -30.0], None)])
    fx = {"rows": rows, "tr_gain_db": [{"nm": 80, "word": "double", "gain_db": 0.5},
                                       {"nm": 80, "word": 16, "gain_db": 0.5}],
          "resolutions_nm": [80], "words": [16]}
    a, b = _fixed_point_rows(json.loads(dumps_json(fx)))
    assert a["word [bits]"] == "double" and a["band, no TR [Hz]"] == "3-15" and b["band, no TR [Hz]"] == "-"
    assert a["no TR: largest change [dB]"] == "-" and b["no TR: largest change [dB]"] == "+0.10 at 10 Hz"
    assert b["TR gain [dB]"] == "0.50" and b["overflows (no TR / TR)"] == "0 / 0"
    assert a["no TR: worst in band [dB]"] == "-30.00 at 20 Hz"
