import json
from pathlib import Path

import pytest

from clegg.cli import main

EXAMPLES = Path(__file__).parent.parent / "examples"
GOOD = (EXAMPLES / "stage.toml").read_text()


def test_examples_build():
    from clegg.studies.study_file import build, load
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
