import json
from pathlib import Path

import pytest
from bad_input_cases import answers
from study_texts import study

from clegg.cli import main

EXAMPLES = Path(__file__).parent.parent / "examples"
GOOD = (EXAMPLES / "stage.toml").read_text()


def test_examples_build():
    from clegg.studyfile.study_file import build, load
    for f in EXAMPLES.glob("*.toml"):
        loop, opt = build(load(f))
        assert opt["amplitude"] > 0 and loop.fs == 10000.0


def test_run_round_trip_settings_json(tmp_path, capsys):
    small = GOOD.replace("freqs_hz = [1.0, 1000.0, 40]", "freqs_hz = [5.0, 300.0, 4]")
    f = tmp_path / "s.toml"
    f.write_text(small)
    assert main(["run", str(f), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    assert main(["run", str(tmp_path / "a" / "settings.json"), "--out", str(tmp_path / "b"), "--quiet"]) == 0
    a = (tmp_path / "a" / "s_sigma.csv").read_text()
    b = (tmp_path / "b" / "s_sigma.csv").read_text()
    assert a == b and len(a.splitlines()) == 1 + 3 * 4
    assert json.loads((tmp_path / "a" / "summary.json").read_text())["hbeta"]["verdict"] == "certified"


@pytest.mark.parametrize("edit, key", [
    (lambda s: s.replace("[plant]", "[plantt]"), "plantt"),
    (lambda s: s.replace("K = 16.41", 'K = "big"'), "controller.K"),
    (lambda s: s.replace("gamma = 0.0", "gamma = 1.5"), "gamma"),
    (lambda s: s.replace("q = 80e-9", "q = -1.0"), "sensor.q"),
    (lambda s: s.replace("fs = 10000.0", "fs = 0.0"), "simulation.fs"),
    (lambda s: s.replace("amplitude = 30e-6", "amplitude = -1.0"), "study.amplitude"),
    (lambda s: s.replace("freqs_hz = [1.0, 1000.0, 40]", "freqs_hz = [1.0, 9000.0, 40]"), "study.freqs_hz"),
    (lambda s: s.replace("tr_k = [0, 2.5, 1.0]", "tr_k = [-1]"), "study.tr_k"),
    (lambda s: s.replace("tr_k = [0, 2.5, 1.0]", "tr_k = [0, 2.5]\ntr_fc_hz = -150"), "study.tr_fc_hz"),
    (lambda s: s.replace("den = [1.0, 0.7413, 243.3]", "den = [1.0]"), "plant"),
    (lambda s: s.replace('type = "cglp_pid"', 'type = "lqr"'), "controller.type"),
    (lambda s: s + "\n[[[", "TOML"),
])
def test_broken_files_one_line_exit_2(tmp_path, capsys, edit, key):
    f = tmp_path / "bad.toml"
    f.write_text(edit(GOOD))
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and key in err, err


def test_every_problem_of_a_file_at_once(tmp_path, capsys):
    """A misspelt key, a value out of range in another section and a rule between keys: one run
    names all three, one line each (and the valid rest of the file raises nothing)."""
    bad = (GOOD.replace("K = 16.41", "KK = 16.41").replace("fs = 10000.0", "fs = 0.0")
           .replace("tr_k = [0, 2.5, 1.0]", "tr_k = [0, 2.5, 0]"))
    f = tmp_path / "bad.toml"
    f.write_text(bad)
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--quiet"]) == 2
    lines = capsys.readouterr().err.splitlines()
    assert len(lines) == 4, lines  # KK unknown, K missing, fs out of range, tr_k twice
    for want in ("controller.KK: unknown key (did you mean 'K'?", "controller.K: missing", "simulation.fs: must be",
                 "study.tr_k: 0 is given twice"):
        assert sum(want in ln for ln in lines) == 1, (want, lines)
    from clegg.studyfile.study_file import StudyFileError, load
    with pytest.raises(StudyFileError) as info:
        load(f)
    assert len(info.value.problems) == 4 and str(info.value).splitlines() == list(info.value.problems)


def test_tr_fc_hz_sets_the_crossover_of_rho(tmp_path):
    """study.tr_fc_hz: rho = 1/(2 k tr_fc_hz) in the run's table (oracle: the tuning rule)."""
    small = GOOD.replace("freqs_hz = [1.0, 1000.0, 40]", "freqs_hz = [100.0, 300.0, 2]").replace(
        "tr_k = [0, 2.5, 1.0]", "tr_k = [2.5]\ntr_fc_hz = 120.0")
    f = tmp_path / "s.toml"
    f.write_text(small)
    assert main(["run", str(f), "--out", str(tmp_path / "a"), "--quiet"]) == 0
    import csv
    rows = list(csv.DictReader((tmp_path / "a" / "s_sigma.csv").open()))
    assert rows and all(float(r["rho"]) == pytest.approx(1 / (2 * 2.5 * 120.0), rel=1e-12) for r in rows)


def test_missing_file_and_check(capsys, tmp_path):
    assert main(["run", str(tmp_path / "nope.toml")]) == 2
    assert "no such study file" in capsys.readouterr().err
    assert main(["check", "stage"]) == 0
    out = capsys.readouterr().out
    assert "149.99 Hz" in out and "certified" in out


def test_design_request_in_study_file(tmp_path, capsys):
    assert main(["check", str(EXAMPLES / "designed_stage.toml")]) == 0
    assert "150.00 Hz" in capsys.readouterr().out
    bad = (EXAMPLES / "designed_stage.toml").read_text().replace("pm_deg = 40.0", "pm_deg = 250.0")
    f = tmp_path / "bad.toml"
    f.write_text(bad)
    assert main(["check", str(f)]) == 2
    assert "pm_deg" in capsys.readouterr().err


@pytest.mark.slow  # three complete example studies (design, identification, TR tuning)
def test_example_scripts_run(tmp_path, monkeypatch):
    import runpy
    monkeypatch.chdir(tmp_path)
    for name in ("design_stage", "identify_stage", "tune_tr"):
        runpy.run_path(str(EXAMPLES / f"{name}.py"), run_name="__main__")
        assert (tmp_path / "results" / f"{name}.png").is_file()     # examples write into results/


def _strict_json(path):
    def refuse(name):
        raise AssertionError(f"{path.name} holds the non-JSON literal {name}")
    return json.loads(path.read_text(), parse_constant=refuse)


def test_diverged_points_fail_the_run_and_are_counted(tmp_path, capsys):
    # a plant 10x the nominal gain: the base-linear closed loop is unstable
    bad = GOOD.replace("num = [3.038e4]", "num = [3.038e6]").replace("freqs_hz = [1.0, 1000.0, 40]",
                                                                     "freqs_hz = [5.0, 50.0, 2]")
    f = tmp_path / "unstable.toml"
    f.write_text(bad)
    assert main(["run", str(f), "--out", str(tmp_path / "o"), "--quiet"]) == 1
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "6 of 6 points diverged" in err, err
    s = _strict_json(tmp_path / "o" / "summary.json")
    assert s["n_diverged"] == 6 and s["peaks_exclude_diverged"] and set(s["peaks_db"].values()) == {None}
    assert "diverged" in (tmp_path / "o" / "s_sigma.csv").read_text().splitlines()[0]


def test_many_settings_are_drawn_as_a_heat_map(tmp_path):
    import numpy as np

    from clegg.simulation.metrics import PseudoSensitivity
    from clegg.studyfile.plot import MAX_CURVES, plot_study
    f = np.array([1.0, 10.0, 100.0])
    ks = [0.5 * i for i in range(MAX_CURVES + 3)]
    curves = [PseudoSensitivity(f, 1.0, np.full(3, 0.1 + k), np.full(3, 0.1), np.full(3, 2.0), np.ones(3, bool),
                                np.zeros(3, bool), -np.inf, np.zeros(3)) for k in ks]
    assert "heat map of 11 settings" in plot_study(curves, ks, "t", tmp_path / "h")
    assert (tmp_path / "h.png").is_file()
    assert plot_study(curves[:2], ks[:2], "t", tmp_path / "c") == "2 curves"


def test_validation_is_idempotent():
    # a run's settings.json holds the validated study: validating it again changes nothing
    from clegg.studyfile.schema import validate
    from clegg.studyfile.study_file import load
    for f in EXAMPLES.glob("*.toml"):
        d = load(f)
        assert validate(d) == d, f.name


def test_shaped_reset_in_a_study_file(tmp_path):
    """[controller] shaping_num/shaping_den give the trigger filter C_s (shaped reset)."""
    import control
    import numpy as np

    from clegg.studyfile.study_file import build, load
    f = tmp_path / "shaped.toml"
    f.write_text(GOOD.replace("gamma = 0.0", "gamma = 0.0\nshaping_num = [0.01, 1.0]\nshaping_den = [0.001, 1.0]"))
    loop, _ = build(load(f))
    assert loop.controller.is_shaped
    r = loop.controller.realization()
    w = np.logspace(0, 4, 7)
    # the trigger is C_s times R's input (pre = 1 here: the loop error)
    np.testing.assert_allclose(control.ss(r.A, r.B, r.Ct, r.Dt)(1j * w),
                               control.tf([0.01, 1.0], [0.001, 1.0])(1j * w), rtol=1e-10)
    f.write_text(GOOD.replace("gamma = 0.0", "gamma = 0.0\nshaping_num = [0.01, 1.0]"))
    assert main(["check", str(f)]) == 2
    f.write_text(GOOD.replace("gamma = 0.0", "gamma = 0.0\nshaping_num = [1.0, 0.0, 1.0]\nshaping_den = [1.0, 1.0]"))
    assert main(["check", str(f)]) == 2


# ---------------------------------------------------------------- bad study files
# Each row is (id, how to make the file in a folder, exit code, substrings of the one stderr line);
# the file is a small valid study edited by the row, run by ``clegg run``.
STUDY = study()
SHORT = study(freqs="[50.0, 100.0, 1]")  # one frequency
UNC = """
[uncertainty]
n = 2
seed = 1
gain = {dist = "uniform", low = 0.8, high = 1.2}
"""
ROBUST = SHORT + UNC
MASS_ROBUST = study("mass", freqs="[50.0, 100.0, 1]") + UNC.replace(
    "gain =", 'resonance_hz = {dist = "normal", mean = 1.0, std = 0.1, relative = true}\ngain =')


def _write(tmp, text):
    p = tmp / "study.toml"
    p.write_text(text, encoding="utf-8")
    return p


def add(section, line, text=STUDY):
    """The study ``text`` with ``line`` added to ``[section]``."""
    return lambda tmp: _write(tmp, text.replace(f"[{section}]\n", f"[{section}]\n{line}\n", 1))


def add_short(section, line):
    return add(section, line, SHORT)


def sub(old, new):
    assert old in STUDY, old
    return lambda tmp: _write(tmp, STUDY.replace(old, new, 1))


def raw(data, name="bad.toml"):
    def make(tmp):
        p = tmp / name
        p.write_bytes(data)
        return p
    return make


def folder(tmp):
    (tmp / "adir.toml").mkdir()
    return tmp / "adir.toml"


def unc(line):
    """The robust study with ``line`` added to [uncertainty]."""
    return lambda tmp: _write(tmp, ROBUST.replace("[uncertainty]\n", f"[uncertainty]\n{line}\n", 1))


def unc_sub(old, new):
    assert old in ROBUST, old
    return lambda tmp: _write(tmp, ROBUST.replace(old, new, 1))


BAD_STUDY_FILES = [
    ("misspelt reset_coordinates", add("simulation", 'reset_coordinate = "physical"'), 2,
     ["simulation.reset_coordinate", "reset_coordinates"]),
    ("misspelt delay", add("simulation", "delai = 1"), 2, ["simulation.delai", "'delay'"]),
    ("misspelt tr_k", sub("tr_k = [0]", "tr_K = [0, 2.5]"), 2, ["study.tr_K", "'tr_k'"]),
    ("misspelt seed", add("sensor", "sead = 7"), 2, ["sensor.sead", "'seed'"]),
    ("unicode key", add("plant", "\"nüm\" = [1.0]"), 2, ["plant.nüm", "'num'"]),
    ("misspelt section", sub("[sensor]", "[sensr]"), 2, ["sensr", "'sensor'"]),
    ("delay = true", add("simulation", "delay = true"), 2, ["simulation.delay", "true"]),
    ("nested list in freqs_hz", sub("freqs_hz = [5.0, 50.0, 2]", "freqs_hz = [[5.0], 50.0, 2]"), 2,
     ["study.freqs_hz", "[[5.0], 50.0, 2]"]),
    ("A/C plant without B",
     sub("num = [3.038e4]\nden = [1.0, 0.7413, 243.3]", "A = [[0.0, 1.0], [-243.3, -0.7413]]\nC = [[3.038e4, 0.0]]"),
     2,
     ["plant.B", "missing"]),
    ("plant B of the wrong shape", sub("num = [3.038e4]\nden = [1.0, 0.7413, 243.3]",
                                       "A = [[0.0, 1.0], [-243.3, -0.7413]]\nB = [[0.0, 1.0]]\nC = [[3.038e4, 0.0]]"),
     2, ["plant.B", "2x1"]),
    ("binary file", raw(bytes(range(256)) * 4), 2, ["bad.toml", "not a text study file"]),
    ("NUL bytes", raw(b"name = 1\x00\n"), 2, ["bad.toml", "NUL"]),
    ("bits = 0", sub("q = 80e-9", "full_scale = 1e-3\nbits = 0"), 2, ["sensor.bits", ">= 1", "0"]),
    ("bits = 100", sub("q = 80e-9", "full_scale = 1e-3\nbits = 100"), 2, ["sensor.bits", "<= 64", "100"]),
    ("bits without full_scale", sub("q = 80e-9", "bits = 9"), 2, ["sensor.full_scale", "missing"]),
    ("q and bits", sub("q = 80e-9", "q = 1e-9\nfull_scale = 1e-3\nbits = 9"), 2, ["sensor.q", "not both"]),
    ("a folder", folder, 2, ["adir.toml", "is a folder"]),
    ("K = 1e300", sub("K = 16.41", "K = 1e300"), 2, ["controller.K", "1e+300"]),
    ("key of another controller type", add("controller", "fc_hz = 150.0"), 2,
     ["controller.fc_hz", "type 'design'"]),
    ("noise_level without noise", add("sensor", "noise_level = 1e-9"), 2, ["sensor.noise_level", "sensor.noise"]),
    ("noise kind", add("sensor", 'noise = "pink"\nnoise_level = 1e-9'), 2, ["sensor.noise", '"pink"']),
    ("integer as float", sub("freqs_hz = [5.0, 50.0, 2]", "freqs_hz = [5.0, 50.0, 2.0]"), 2, ["study.freqs_hz"]),
    ("freqs beyond Nyquist", sub("freqs_hz = [5.0, 50.0, 2]", "freqs_hz = [5.0, 6000.0, 2]"), 2,
     ["study.freqs_hz", "fs/2 = 5000"]),
    ("nan amplitude", sub("amplitude = 30e-6", "amplitude = nan"), 2, ["study.amplitude", "NaN"]),
    ("string gain", sub("K = 16.41", 'K = "big"'), 2, ["controller.K", '"big"']),
    ("improper plant", sub("num = [3.038e4]", "num = [1.0, 2.0, 3.0]"), 2, ["plant.num", "strictly proper"]),
    ("sensor not a table", lambda tmp: _write(tmp, "sensor = 3\n" + STUDY.replace("[sensor]\nq = 80e-9\n", "")), 2,
     ["sensor: must be a table", "3"]),
    ("missing section", sub("[simulation]\nfs = 10000.0\n", ""), 2, ["simulation: missing section"]),
    ("missing key", sub("wt = 1679.0\n", ""), 2, ["controller.wt: missing"]),
    ("work above the budget", add("study", "max_steps = 1000"), 2, ["study.max_steps", "raise max_steps"]),
    ("lowest frequency far too low for the budget", sub("freqs_hz = [5.0, 50.0, 2]", "freqs_hz = [1e-5, 50.0, 2]"),
     2, ["study.max_steps", "1e-05 Hz"]),
    ("uncertainty n = 0", unc_sub("n = 2", "n = 0"), 2, ["uncertainty.n", "0"]),
    ("uncertainty n = 2.5", unc_sub("n = 2", "n = 2.5"), 2, ["uncertainty.n", "2.5"]),
    ("uncertainty n a string", unc_sub("n = 2", 'n = "2"'), 2, ["uncertainty.n", '"2"']),
    ("uncertainty n missing", unc_sub("n = 2\n", ""), 2, ["uncertainty.n", "missing"]),
    ("uncertainty seed = -1", unc_sub("seed = 1", "seed = -1"), 2, ["uncertainty.seed", "-1"]),
    ("uncertainty seed = true", unc_sub("seed = 1", "seed = true"), 2, ["uncertainty.seed", "true"]),
    ("uncertainty chunk = 0", unc("chunk = 0"), 2, ["uncertainty.chunk", "0"]),
    ("uncertainty misspelt key", unc('gian = {dist = "fixed", value = 1.0}'), 2, ["uncertainty.gian", "'gain'"]),
    ("uncertainty misspelt noise_seed", unc('noise_sed = "fixed"'), 2, ["uncertainty.noise_sed", "'noise_seed'"]),
    ("uncertainty gain a number", unc_sub('gain = {dist = "uniform", low = 0.8, high = 1.2}', "gain = 1.1"), 2,
     ["uncertainty.gain", "1.1"]),
    ("uncertainty empty distribution", unc_sub('gain = {dist = "uniform", low = 0.8, high = 1.2}', "gain = {}"), 2,
     ["uncertainty.gain", "{}"]),
    ("uncertainty unknown dist", unc_sub('dist = "uniform"', 'dist = "beta"'), 2, ["uncertainty.gain", "beta"]),
    ("uncertainty distribution missing a parameter", unc_sub("low = 0.8, high = 1.2", "low = 0.8"), 2,
     ["uncertainty.gain.high", "missing"]),
    ("uncertainty distribution extra parameter", unc_sub("low = 0.8, high = 1.2", "low = 0.8, high = 1.2, std = 1"),
     2, ["uncertainty.gain", "'std'"]),
    ("uncertainty parameter a string", unc_sub("low = 0.8", 'low = "0.8"'), 2, ["uncertainty.gain.low", '"0.8"']),
    ("uncertainty relative a string", unc_sub("high = 1.2}", 'high = 1.2, relative = "yes"}'), 2,
     ["uncertainty.gain.relative", '"yes"']),
    ("uncertainty high < low", unc_sub("low = 0.8, high = 1.2", "low = 1.2, high = 0.8"), 2,
     ["uncertainty.gain", "high must be >= low"]),
    ("uncertainty negative std", unc('mass = {dist = "normal", mean = 1.0, std = -0.1, relative = true}'), 2,
     ["uncertainty.mass", "std must be >= 0"]),
    ("uncertainty gain <= 0", unc_sub("low = 0.8, high = 1.2", "low = -1.0, high = -0.5"), 2,
     ["uncertainty.gain", "gain > 0"]),
    ("uncertainty q < 0", unc('q = {dist = "uniform", low = -1e-9, high = -1e-10}'), 2, ["uncertainty.q", "q >= 0"]),
    ("uncertainty noise_seed unknown", unc('noise_seed = "random"'), 2, ["uncertainty.noise_seed", '"random"']),
    ("uncertainty noise_kind unknown", unc('noise_kind = "pink"'), 2, ["uncertainty.noise_kind", '"pink"']),
    ("uncertainty no distribution", unc_sub('gain = {dist = "uniform", low = 0.8, high = 1.2}\n', ""), 2,
     ["uncertainty", "no distribution"]),
    ("spec mask unsorted", unc("spec_freqs_hz = [100.0, 10.0]\nspec_max_db = [0.0, -20.0]"), 2,
     ["uncertainty.spec_freqs_hz", "increasing"]),
    ("spec mask mismatched", unc("spec_freqs_hz = [10.0, 100.0]\nspec_max_db = [0.0]"), 2,
     ["uncertainty.spec_max_db", "one bound per frequency"]),
    ("spec mask without bounds", unc("spec_freqs_hz = [10.0, 100.0]"), 2, ["uncertainty.spec_max_db", "missing"]),
    ("spec mask zero frequency", unc("spec_freqs_hz = [0.0, 100.0]\nspec_max_db = [0.0, 0.0]"), 2,
     ["uncertainty.spec_freqs_hz", "0"]),
    ("spec mask negative frequency", unc("spec_freqs_hz = [-10.0, 100.0]\nspec_max_db = [0.0, 0.0]"), 2,
     ["uncertainty.spec_freqs_hz", "-10"]),
    ("spec mask nan bound", unc("spec_freqs_hz = [10.0, 100.0]\nspec_max_db = [nan, 0.0]"), 2,
     ["uncertainty.spec_max_db", "NaN"]),
    ("spec mask a number", unc("spec_freqs_hz = 10.0\nspec_max_db = 0.0"), 2, ["uncertainty.spec_freqs_hz", "10"]),
    ("uncertainty not a table", lambda tmp: _write(tmp, "uncertainty = 3\n" + SHORT), 2, ["uncertainty", "3"]),
    ("uncertainty resonance of a mass plant", lambda tmp: _write(tmp, MASS_ROBUST), 2,
     ["uncertainty.resonance_hz", "no resonance"]),
    ("tr_fc_hz = 0", add_short("study", "tr_fc_hz = 0.0"), 2, ["study.tr_fc_hz", "0"]),
    ("tr_fc_hz a string", add_short("study", 'tr_fc_hz = "150"'), 2, ["study.tr_fc_hz", '"150"']),
    ("tr_fc_hz above fs/2", add_short("study", "tr_fc_hz = 1e6"), 2, ["study.tr_fc_hz", "fs/2"]),
    ("tr_fc_hz nan", add_short("study", "tr_fc_hz = nan"), 2, ["study.tr_fc_hz", "NaN"]),
    ("shaping_num alone", add_short("controller", "shaping_num = [1.0]"), 2, ["controller.shaping_den", "missing"]),
    ("shaping_den alone",
     add_short("controller", "shaping_den = [1.0, 1.0]"),
     2,
     ["controller.shaping_num", "missing"]),
    ("shaping improper", add_short("controller", "shaping_num = [1.0, 0.0, 0.0]\nshaping_den = [1.0, 1.0]"), 2,
     ["controller.shaping", "proper"]),
    ("shaping den of zeros", add_short("controller", "shaping_num = [1.0]\nshaping_den = [0.0, 0.0]"), 2,
     ["controller.shaping_den", "[0.0, 0.0]"]),
    ("shaping strings", add_short("controller", 'shaping_num = ["a"]\nshaping_den = [1.0]'), 2,
     ["controller.shaping_num", '"a"']),
    ("shaping empty",
     add_short("controller", "shaping_num = []\nshaping_den = [1.0]"),
     2,
     ["controller.shaping_num", "[]"]),
]


@pytest.mark.parametrize("make, code, needles", [c[1:] for c in BAD_STUDY_FILES],
                         ids=[c[0] for c in BAD_STUDY_FILES])
def test_bad_study_file_case(tmp_path, capsys, make, code, needles):
    answers(capsys, ["run", str(make(tmp_path)), "--out", str(tmp_path / "out"), "--quiet"], code, needles)


def test_byte_order_mark_is_accepted(tmp_path):
    from clegg.studyfile.study_file import load
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + STUDY.encode())
    assert load(p)["simulation"]["fs"] == 10000.0
