"""clegg.synthesize: validation, invariants, feasibility rechecked independently, Pareto front by
brute force, reproducibility, and ``clegg design``.

Small problems: the paper's stage at 150 Hz / 40 deg with an 80 nm encoder and 30 um, two
frequencies (10 and 40 Hz), at most four designs per search (a design costs ~2 s, a simulated
candidate ~0.5 s).
"""
import math
import warnings

import numpy as np
import pytest

import clegg
from clegg import systems
from clegg.cli import main
from clegg.design.synthesis import PARAMS, START, _space

P = systems.stage_plant()
Q80 = clegg.Sensor(clegg.Quantizer(q=80e-9))
BASE = dict(fs=10e3, sensor=Q80, amplitude=30e-6, freqs_hz=[10.0, 40.0], fc_hz=150.0, pm_deg=40.0)


def _run(**kw):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", clegg.SynthesisWarning)
        return clegg.synthesize(P, **{**BASE, **kw})


@pytest.fixture(scope="module")
def certified():
    """Four designs (the start among them), a certificate required, two simulated besides the start."""
    return _run(gamma=(0.0,), cglp_share=(0.2, 0.5), wi_factor=(4.0, 10.0), wf_factor=(10.0,), k=(0.0,),
                n_simulate=2)


@pytest.fixture(scope="module")
def uncertified():
    """Two designs, no certificate required: the start is feasible."""
    return _run(gamma=(0.0,), cglp_share=(0.2, 0.5), wi_factor=(10.0,), wf_factor=(10.0,), k=(0.0,), n_simulate=1,
                require_certificate=False)


@pytest.mark.parametrize("kw, exc, text", [
    ({"fs": -1.0}, ValueError, "fs must be > 0"),
    ({"sensor": "80 nm"}, TypeError, "sensor must be a clegg.Sensor"),
    ({"amplitude": 0.0}, ValueError, "amplitude must be > 0"),
    ({"freqs_hz": [10.0, 6000.0]}, ValueError, "freqs_hz must be below the Nyquist frequency"),
    ({"pm_deg": 200.0}, ValueError, "pm_deg must be <= 180"),
    ({"gamma": (1.0,)}, ValueError, "gamma must be < 1"),
    ({"gamma": (0.0, 0.0)}, ValueError, "gamma must not repeat a value"),
    ({"cglp_share": (1.5,)}, ValueError, "cglp_share"),
    ({"wi_factor": ()}, ValueError, "wi_factor must not be empty"),
    ({"k": (0.0, 100.0)}, ValueError, "k: 100 give a hold"),
    ({"sampling": "random"}, ValueError, "sampling must be one of"),
    ({"certificate": "lyapunov"}, ValueError, "certificate must be one of"),
    ({"n_simulate": 0}, ValueError, "n_simulate must be >= 1"),
    ({"ms_max": 0.5}, ValueError, "ms_max must be >= 1"),
    ({"require_certificate": "yes"}, TypeError, "require_certificate"),
    ({"threads": 0}, ValueError, "threads must be >= 1"),
])
def test_bad_input_names_the_argument(kw, exc, text):
    with pytest.raises(exc, match=text):
        clegg.synthesize(P, **{**BASE, **kw})


def test_start_is_a_candidate_and_simulated(certified):
    s = certified.candidates[certified.start]
    assert certified.start == 0 and s["origin"] == "start"
    assert {p: s[p] for p in PARAMS} == START
    assert s["status"] == "simulated" and math.isfinite(s["objective_db"])
    assert certified.start_objective_db == s["objective_db"]
    # the start (design_cglp_pid's defaults) has no certificate on the stage: infeasible, yet compared against
    assert s["certificate"] == "none" and s["reason"].startswith("no stability certificate")


def test_objective_not_above_the_start_when_the_start_is_feasible(uncertified):
    r = uncertified
    assert r.candidates[r.start]["reason"] == ""
    assert r.objective_db <= r.start_objective_db
    assert r.improvement_db == pytest.approx(r.start_objective_db - r.objective_db, abs=0)


def test_chosen_is_feasible_by_an_independent_recheck(certified):
    r = certified
    assert r.improved and bool(r) and r.chosen is not None and r.chosen != r.start
    row = r.candidates[r.chosen]
    m = clegg.loop_margins(P, r.controller)
    # the design meets fc and PM by construction (FC_RTOL = 1e-3, PM_TOL_DEG = 0.5); the row's numbers
    # are those margins (same computation, so equal to round-off)
    assert m.fc_hz == pytest.approx(150.0, rel=1e-3) and m.pm_deg == pytest.approx(40.0, abs=0.5)
    for key, val in (("fc_hz", m.fc_hz), ("pm_deg", m.pm_deg), ("gm_db", m.gm_db), ("ms", m.ms)):
        assert row[key] == pytest.approx(val, rel=1e-9), key
    assert abs(m.gm_db) >= r.request["gm_min_db"]
    assert row["certificate"] in ("hbeta", "theta_n")
    loop = r.loop
    if row["certificate"] == "hbeta":
        assert clegg.hbeta(loop.with_(time_regularization=None)).certified
    else:
        assert clegg.theta_n_test(P, r.controller).certified and loop.sampled_stability().stable
    # the objective is the worst simulated S_sigma of the chosen loop: rerun on its own
    # (pseudo_sensitivity_batch gives each case what pseudo_sensitivity gives it)
    ps = clegg.pseudo_sensitivity(loop, BASE["freqs_hz"], BASE["amplitude"])
    assert float(np.max(ps.s_meas_db)) == pytest.approx(r.objective_db, abs=1e-9)
    assert r.improvement_db >= r.min_improvement_db
    # every simulated candidate is better than or equal to the chosen one only if infeasible
    for c in r.candidates:
        if c["status"] == "simulated" and c["objective_db"] < r.objective_db:
            assert c["reason"] != ""


def test_rows_say_what_was_simulated_and_what_predicted(certified):
    for c in certified.candidates:
        assert c["status"] in ("infeasible", "predicted", "simulated")
        assert math.isnan(c["objective_db"]) == (c["status"] != "simulated")
        if c["status"] != "infeasible" or c["reason"].startswith("no stability"):
            assert math.isfinite(c["predicted_db"])
    assert certified.counts["simulated"] == sum(c["status"] == "simulated" for c in certified.candidates)
    assert certified.counts["simulated"] <= 1 + certified.request["n_simulate"]


def test_prediction_is_the_closed_loop_hosidf(certified):
    """``predicted_db`` and ``prediction_valid`` are closed_loop_hosidf's on the designed controller.
    On the stage the loop resets 6 times per period at 10 and 40 Hz (not the two-reset orbit), so
    the prediction is not valid there and serves as a ranking only: it is within 2 dB of the
    simulation on the simulated candidates (1.8 dB observed on the start at 40 Hz, 0.2 dB on the
    others)."""
    for c in certified.candidates:
        if c["status"] != "simulated" or c["reason"] == "design":
            continue
        d = clegg.design_cglp_pid(P, 150.0, 40.0, c["gamma"], cglp_share=c["cglp_share"],
                                  wi_factor=c["wi_factor"], wf_factor=c["wf_factor"])
        h = clegg.closed_loop_hosidf(P, d.controller, BASE["freqs_hz"])
        assert c["predicted_db"] == pytest.approx(float(np.max(h.s_inf_db)), abs=1e-9)
        assert c["prediction_valid"] == bool(np.all(h.valid))
        assert c["objective_db"] == pytest.approx(c["predicted_db"], abs=2.0)


def test_time_regularization_cannot_help_an_ideal_sensor():
    with pytest.warns(clegg.SynthesisWarning, match="no candidate beats the starting design"):
        r = clegg.synthesize(P, **{**BASE, "sensor": clegg.Sensor()}, gamma=(0.0,), cglp_share=(0.5,),
                             wi_factor=(10.0,), wf_factor=(10.0,), k=(0.0, 2.5), n_simulate=2,
                             require_certificate=False)
    assert not r.improved and not bool(r) and "no candidate beats" in r.message
    assert len(r.candidates) == 2 and all(c["status"] == "simulated" for c in r.candidates)
    assert abs(r.improvement_db) < r.min_improvement_db


def test_one_point_grid_says_not_improved():
    with pytest.warns(clegg.SynthesisWarning):
        r = clegg.synthesize(P, **BASE, gamma=(0.0,), cglp_share=(0.5,), wi_factor=(10.0,), wf_factor=(10.0,),
                             k=(0.0,), n_simulate=1, require_certificate=False)
    assert len(r.candidates) == 1 and r.chosen == r.start == 0
    assert r.improved is False and r.improvement_db == 0.0
    assert "no candidate beats the starting design by 0.5 dB" in r.message


def _dominated(a, b):
    return b[0] <= a[0] and b[1] <= a[1] and (b[0] < a[0] or b[1] < a[1])


def test_pareto_front_is_the_non_dominated_set(certified):
    pts = {i: (c["objective_db"], c["ms"]) for i, c in enumerate(certified.candidates)
           if c["status"] == "simulated" and c["reason"] == ""}
    brute = sorted(i for i, a in pts.items() if not any(_dominated(a, b) for j, b in pts.items() if j != i))
    assert sorted(certified.pareto) == brute and brute
    assert all(certified.candidates[i]["pareto"] == (i in brute) for i in range(len(certified.candidates)))


def test_latin_hypercube_is_reproducible_with_a_seed():
    args = ((-0.5, 0.5), (0.1, 0.6), (2.0, 10.0), (10.0,), (0.0, 2.5), "lhs", 8)
    a, b, c = _space(*args, 3), _space(*args, 3), _space(*args, 4)
    assert a == b and a != c and len(a) == 8
    for p in a:
        assert -0.5 <= p["gamma"] <= 0.5 and 0.1 <= p["cglp_share"] <= 0.6 and 2.0 <= p["wi_factor"] <= 10.0
        assert p["wf_factor"] == 10.0 and p["k"] in (0.0, 2.5)
    # stratified: each of the 8 strata of gamma holds one point
    strata = sorted(int((p["gamma"] + 0.5) / 1.0 * 8) for p in a)
    assert strata == list(range(8))


def test_reproducible_run(uncertified):
    again = _run(gamma=(0.0,), cglp_share=(0.2, 0.5), wi_factor=(10.0,), wf_factor=(10.0,), k=(0.0,), n_simulate=1,
                 require_certificate=False)
    assert again.chosen == uncertified.chosen and again.objective_db == uncertified.objective_db


def test_summary_table_plot_and_round_trip(uncertified, tmp_path):
    text = repr(uncertified)
    assert "SynthesisResult" in text and "start_objective_db" in text
    rows = uncertified.rows()
    assert len(rows) == len(uncertified.candidates) and set(PARAMS) <= set(rows[0])
    fig = uncertified.plot()
    assert fig.axes
    import matplotlib.pyplot as plt
    plt.close(fig)
    uncertified.save(tmp_path / "s.npz")
    back = clegg.SynthesisResult.load(tmp_path / "s.npz")
    assert back.to_dict().keys() == uncertified.to_dict().keys()
    assert back.objective_db == uncertified.objective_db and back.chosen_params == uncertified.chosen_params
    assert repr(back.loop) == repr(uncertified.loop)


DESIGN_TOML = """
name = "tiny synthesis"
[plant]
num = [3.038e4]
den = [1.0, 0.7413, 243.3]
[controller]
type = "design"
fc_hz = 150.0
pm_deg = 40.0
[sensor]
q = 80e-9
[simulation]
fs = 10000.0
[study]
amplitude = 30e-6
freqs_hz = [10.0, 40.0, 2]
[synthesis]
fc_hz = 150.0
pm_deg = 40.0
freqs_hz = [10.0, 40.0, 2]
gamma = [0.0]
cglp_share = [0.2]
wi_factor = [4.0]
tr_k = [0]
n_simulate = 1
"""


@pytest.fixture(scope="module")
def design_out(tmp_path_factory):
    """``clegg design DESIGN_TOML --out DIR``: (exit code, stdout, DIR)."""
    import contextlib
    import io
    tmp = tmp_path_factory.mktemp("design")
    path = tmp / "d.toml"
    path.write_text(DESIGN_TOML)
    buf = io.StringIO()
    with contextlib.redirect_stdout(buf):
        rc = main(["design", str(path), "--quiet", "--threads", "1", "--out", str(tmp / "o")])
    return rc, buf.getvalue(), tmp / "o"


def test_cli_design_prints_the_choice(design_out):
    rc, out, folder = design_out
    assert rc == 0, out
    assert "start (design_cglp_pid defaults): worst S_sigma" in out
    assert "chosen: gamma = 0, cglp_share = 0.2, wi_factor = 4, wf_factor = 10, k = 0" in out
    assert (folder / "synthesis.npz").exists()


def test_cli_design_writes_the_report_page(design_out, tmp_path):
    """index.html sets both designs' numbers side by side; the figures and the tables exist; the
    page's C cost is what ``clegg export`` writes for each loop; its simulated S_sigma is the search's."""
    import csv
    import json

    from clegg.design.synthesis_report import report_loops
    rc, _, folder = design_out
    assert rc == 0
    res = clegg.SynthesisResult.load(folder / "synthesis.npz")
    page = (folder / "index.html").read_text()
    start, chosen = res.candidates[res.start], res.candidates[res.chosen]
    for row in (start, chosen):
        for v in (row["objective_db"], row["predicted_db"], row["gm_db"]):
            assert f"<td>{v:.2f}</td>" in page, v
        assert f"<td>{row['ms']:.3f}</td>" in page
    assert "<td>hbeta</td>" in page and "<td>none</td>" in page     # the chosen's certificate, the start's lack
    assert html_escape(res.message) in page
    for stem in ("pareto", "bode", "s_sigma"):
        for ext in ("png", "svg"):
            assert (folder / f"{stem}.{ext}").stat().st_size > 1000, (stem, ext)
        assert f'src="{stem}.png"' in page
    with open(folder / "candidates.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [r["status"] for r in rows] == [c["status"] for c in res.candidates]
    assert len(json.loads((folder / "candidates.json").read_text())) == len(res.candidates)
    designs = json.loads((folder / "designs.json").read_text())["designs"]
    # the page's run is the search's seeded simulation again, each point on its own: the same numbers
    assert max(designs["start"]["s_sigma_db"]) == pytest.approx(res.start_objective_db, abs=1e-9)
    assert max(designs["chosen"]["s_sigma_db"]) == pytest.approx(res.objective_db, abs=1e-9)
    assert all(r > 0 for d in designs.values() for r in d["resets_per_period"])
    for key, loop in report_loops(res).items():
        ex = clegg.export_c(loop, tmp_path / key)
        header = ex.header.read_text()
        worst = designs[key]["ops"]["worst"]
        assert f"worst case (a step that resets): {worst['multiplies']} multiplies, {worst['adds']} adds" in header
        assert f"{worst['multiplies']} mul, {worst['adds']} add, {worst['compares']} cmp" in page


def test_report_refuses_what_is_not_a_synthesis_result(tmp_path):
    from clegg.design.synthesis_report import write_synthesis_report
    with pytest.raises(TypeError, match="result must be a clegg.SynthesisResult, got dict"):
        write_synthesis_report({}, tmp_path)


def test_report_of_a_synthesis_without_a_feasible_candidate(tmp_path):
    """Every design over the |S_DF| peak bound: no chosen loop, no start controller; the page says
    so and shows the start's predicted numbers only."""
    from clegg.design.synthesis_report import write_synthesis_report
    r = _run(gamma=(0.0,), cglp_share=(0.2,), wi_factor=(4.0,), wf_factor=(10.0,), k=(0.0,), n_simulate=1,
             ms_max=1.01)
    assert r.chosen is None and r.start_controller is None
    with warnings.catch_warnings():
        warnings.simplefilter("error")      # nothing to plot is no reason for a warning
        page = write_synthesis_report(r, tmp_path).read_text()
    assert html_escape(r.message) in page and "NOT improved" in page
    assert f"<td>{r.candidates[r.start]['predicted_db']:.2f}</td>" in page
    assert "<th>chosen</th>" not in page and (tmp_path / "s_sigma.png").exists()


def html_escape(s):
    import html
    return html.escape(s)


@pytest.mark.browser
def test_report_page_fits_a_1400_px_window_in_headless_chromium(design_out, tmp_path):
    import json
    import shutil
    import subprocess
    exe = next((shutil.which(n) for n in ("chromium", "chromium-browser", "google-chrome") if shutil.which(n)), None)
    if exe is None:
        pytest.skip("no headless Chromium on this machine")
    _, _, folder = design_out
    probe_js = """<script>window.addEventListener('load', function () {
  var d = document.documentElement, out = {page_width: d.scrollWidth, view_width: d.clientWidth, tables: [],
      images: []};
  document.querySelectorAll('table').forEach(function (t) {
    var box = t.parentElement;
    out.tables.push({width: t.getBoundingClientRect().width, box_width: box.clientWidth,
                     box_right: box.getBoundingClientRect().right, box_overflow: getComputedStyle(box).overflowX});
  });
  document.querySelectorAll('img').forEach(function (i) { out.images.push(i.naturalWidth); });
  var p = document.createElement('pre'); p.id = 'clegg-probe'; p.textContent = JSON.stringify(out);
  document.body.appendChild(p);
});</script>"""

    def measure(page):
        probe = page.with_name(page.stem + ".probe.html")      # beside the page: its figures resolve
        probe.write_text(page.read_text().replace("</body>", probe_js + "</body>"))
        cmd = [exe, "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking",
               "--disable-component-update", "--disable-sync", "--no-first-run", f"--user-data-dir={tmp_path / 'p'}",
               "--host-resolver-rules=MAP * ~NOTFOUND", "--window-size=1400,900", "--virtual-time-budget=5000",
               "--dump-dom", probe.as_uri()]
        dom = subprocess.run(cmd, capture_output=True, text=True, timeout=120).stdout
        probe.unlink()
        assert '<pre id="clegg-probe">' in dom, dom[-2000:]
        return json.loads(dom.split('<pre id="clegg-probe">', 1)[1].split("</pre>", 1)[0])

    m = measure(folder / "index.html")
    # the page does not scroll sideways (the scrollbar, if any, takes a few px of the width)
    assert 1360 <= m["view_width"] <= 1400 and m["page_width"] <= m["view_width"], m
    assert len(m["tables"]) == 3 and len(m["images"]) == 3 and min(m["images"]) > 0, m   # every figure loaded
    for t in m["tables"]:   # a table wider than its box scrolls inside the box, which stays inside the window
        assert t["box_right"] <= m["view_width"] and (t["width"] <= t["box_width"] + 1
                                                      or t["box_overflow"] in ("auto", "scroll")), t
    # the measurement sees an overflow: the same page with a block wider than the window scrolls sideways
    wide = folder / "wide.html"
    wide.write_text((folder / "index.html").read_text().replace("</body>", '<div style="width:2400px">x</div></body>'))
    try:
        m_wide = measure(wide)
    finally:
        wide.unlink()
    assert m_wide["page_width"] > m_wide["view_width"], m_wide


@pytest.mark.parametrize("edit, text", [
    (lambda t: t[:t.index("[synthesis]")], "has no [synthesis] section"),
    (lambda t: t.replace("n_simulate = 1", "n_simulat = 1"), "synthesis.n_simulat"),
    (lambda t: t.replace("certificate", "x").replace("n_simulate = 1", 'certificate = "lmi"'),
     "synthesis.certificate"),
    (lambda t: t.replace("freqs_hz = [10.0, 40.0, 2]\ngamma", "freqs_hz = [10.0, 6000.0, 2]\ngamma"),
     "synthesis.freqs_hz: stop must be below fs/2"),
])
def test_cli_design_bad_input_one_line_exit_2(tmp_path, capsys, edit, text):
    path = tmp_path / "bad.toml"
    path.write_text(edit(DESIGN_TOML))
    assert main(["design", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and text in err, err


def test_example_study_file_has_a_valid_synthesis_section():
    from clegg.studyfile.schema import load
    sy = load("examples/design_stage.toml")["synthesis"]
    assert sy["fc_hz"] == 150.0 and sy["certificate"] == "any" and sy["tr_k"] == [0, 2.5]


def test_another_executor_gives_the_same_result(uncertified):
    """The per-task path (any concurrent.futures executor) against the in-process batch: each
    simulated point runs on its own in both, so the numbers are the same."""
    from concurrent.futures import ThreadPoolExecutor
    with ThreadPoolExecutor(1) as ex:
        again = _run(gamma=(0.0,), cglp_share=(0.2, 0.5), wi_factor=(10.0,), wf_factor=(10.0,), k=(0.0,),
                     n_simulate=1, require_certificate=False, executor=ex)
    assert [c["objective_db"] for c in again.candidates] == [c["objective_db"] for c in uncertified.candidates]
    with pytest.raises(ValueError, match="give executor or threads, not both"):
        clegg.synthesize(P, **BASE, executor=ThreadPoolExecutor(1), threads=1)


def test_refinement_moves_around_the_best(uncertified):
    r = _run(gamma=(0.0,), cglp_share=(0.2, 0.5), wi_factor=(10.0,), wf_factor=(10.0,), k=(0.0,), n_simulate=1,
             require_certificate=False, refine=True)
    best = uncertified.candidates[uncertified.chosen]
    new = [c for c in r.candidates if c["origin"] == "refine"]
    # one parameter has two grid values: half its step (0.15) either side of the best, clipped to [0, 1]
    assert sorted(c["cglp_share"] for c in new) == pytest.approx(
        sorted({min(max(best["cglp_share"] + d, 0.0), 1.0) for d in (-0.15, 0.15)} - {best["cglp_share"]}))
    assert r.objective_db <= uncertified.objective_db


def test_the_loop_options_reach_every_candidate():
    # delay and reset coordinates are the user's: each simulated objective is that of the loop with them
    r = _run(gamma=(0.0,), cglp_share=(0.2,), wi_factor=(4.0,), wf_factor=(10.0,), k=(0.0,), n_simulate=1,
             require_certificate=False, delay=1, reset_coordinates="physical")
    loop = r.loop
    assert (loop.delay, loop.reset_coordinates) == (1, "physical")
    ps = clegg.pseudo_sensitivity(loop, BASE["freqs_hz"], BASE["amplitude"])
    assert float(np.max(ps.s_meas_db)) == pytest.approx(r.objective_db, abs=1e-9)
    plain = clegg.pseudo_sensitivity(loop.with_(delay=0, reset_coordinates="tustin"), BASE["freqs_hz"],
                                     BASE["amplitude"])
    assert not np.array_equal(ps.s_meas_db, plain.s_meas_db)     # the options change the numbers
    with pytest.raises(ValueError, match="delay must be"):
        _run(delay=2)


def test_cli_design_refuses_another_reset_law(tmp_path, capsys):
    path = tmp_path / "law.toml"
    path.write_text(DESIGN_TOML.replace('pm_deg = 40.0\n[sensor]', 'pm_deg = 40.0\nreset_law = "band"\n'
                                                                    'reset_delta = 8e-8\n[sensor]'))
    assert main(["design", str(path), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "zero-crossing reset law" in err, err
