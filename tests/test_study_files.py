import json
from pathlib import Path

import pytest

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
        assert (tmp_path / f"{name}.png").is_file()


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
