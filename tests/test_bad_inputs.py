"""Bad inputs, one row per case: what a user may get wrong, and the one line clegg answers.

Each row is ``(id, how to make the input, expected exit code, substrings of the stderr line)``;
adding a case is adding a row. The study-file rows run ``clegg run`` on a small valid study
edited by the row.
"""

import os
from pathlib import Path

import pytest
from study_texts import study

from clegg.cli import main

BASE = study()


def add(section, line):
    """The base file with ``line`` added to ``[section]``."""
    return lambda tmp: _write(tmp, BASE.replace(f"[{section}]\n", f"[{section}]\n{line}\n", 1))


def sub(old, new):
    assert old in BASE, old
    return lambda tmp: _write(tmp, BASE.replace(old, new, 1))


def raw(data, name="bad.toml"):
    def make(tmp):
        p = tmp / name
        p.write_bytes(data)
        return p
    return make


def _write(tmp, text):
    p = tmp / "study.toml"
    p.write_text(text, encoding="utf-8")
    return p


def folder(tmp):
    (tmp / "adir.toml").mkdir()
    return tmp / "adir.toml"


STUDY_FILES = [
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
    ("A/C plant without B", sub("num = [3.038e4]\nden = [1.0, 0.7413, 243.3]",
                                "A = [[0.0, 1.0], [-243.3, -0.7413]]\nC = [[3.038e4, 0.0]]"), 2, ["plant.B", "missing"]),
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
    ("sensor not a table", lambda tmp: _write(tmp, "sensor = 3\n" + BASE.replace("[sensor]\nq = 80e-9\n", "")), 2,
     ["sensor: must be a table", "3"]),
    ("missing section", sub("[simulation]\nfs = 10000.0\n", ""), 2, ["simulation: missing section"]),
    ("missing key", sub("wt = 1679.0\n", ""), 2, ["controller.wt: missing"]),
    ("work above the budget", add("study", "max_steps = 1000"), 2, ["study.max_steps", "raise max_steps"]),
    ("lowest frequency far too low for the budget", sub("freqs_hz = [5.0, 50.0, 2]", "freqs_hz = [1e-5, 50.0, 2]"),
     2, ["study.max_steps", "1e-05 Hz"]),
]


@pytest.mark.parametrize("make, code, needles", [c[1:] for c in STUDY_FILES], ids=[c[0] for c in STUDY_FILES])
def test_study_file_case(tmp_path, capsys, make, code, needles):
    path = make(tmp_path)
    assert main(["run", str(path), "--out", str(tmp_path / "out"), "--quiet"]) == code
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    for n in needles:
        assert n in err, (n, err)


def test_byte_order_mark_is_accepted(tmp_path):
    from clegg.studyfile.study_file import load
    p = tmp_path / "bom.toml"
    p.write_bytes(b"\xef\xbb\xbf" + BASE.encode())
    assert load(p)["simulation"]["fs"] == 10000.0


def _a_file(tmp):
    (tmp / "taken").write_text("not a folder")
    return tmp / "taken"


def _unwritable(tmp):
    if os.geteuid() == 0:  # root writes through permission bits: use a file system that refuses
        return Path("/sys/clegg-unwritable")
    d = tmp / "ro"
    d.mkdir()
    d.chmod(0o500)
    return d / "out"


OUT_FOLDERS = [
    ("--out an existing file", _a_file, ["--out", "taken", "is a file, not a folder"]),
    ("--out below a file", lambda tmp: _a_file(tmp) / "sub", ["--out", "taken/sub", "is a file"]),
    ("--out unwritable", _unwritable, ["--out", "cannot write there"]),
]


@pytest.mark.parametrize("make, needles", [c[1:] for c in OUT_FOLDERS], ids=[c[0] for c in OUT_FOLDERS])
def test_output_folder_case(tmp_path, capsys, make, needles):
    study = add("study", "")(tmp_path)
    out = make(tmp_path)
    if out.is_absolute() and str(out).startswith("/sys") and not Path("/sys").is_dir():
        pytest.skip("no read-only file system to write to")
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1, err
    for n in needles:
        assert n in err, (n, err)


def test_resume_into_a_run_of_another_study_names_the_change_and_the_flag(tmp_path, capsys):
    study = _write(tmp_path, BASE)
    out = tmp_path / "out"
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 0
    study.write_text(BASE.replace("K = 16.41", "K = 16.0"))
    assert main(["run", str(study), "--out", str(out), "--quiet", "--resume"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "[controller] changed" in err and "without --resume" in err, err
    assert "resume=False" not in err
    assert main(["run", str(study), "--out", str(out), "--quiet"]) == 0  # without --resume: replaced


# ---------------------------------------------------------------- Python API: sweep
def _loop():
    import clegg
    from clegg import systems
    return clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3)


API = [
    ("block = -1", dict(block=-1), ValueError, "block must be >= 1"),
    ("block = 0", dict(block=0), ValueError, "block must be >= 1"),
    ("block = 2.5", dict(block=2.5), TypeError, "block must be an integer"),
    ("threads = 'x'", dict(threads="x"), TypeError, "threads must be an integer"),
    ("threads = 0", dict(threads=0), ValueError, "threads must be >= 1"),
    ("workers = 0", dict(workers=0), ValueError, "workers must be >= 1"),
    ("workers = 2.0", dict(workers=2.0), TypeError, "workers must be an integer"),
    ("threads with workers", dict(threads=2, workers=2), ValueError, "threads=2 is for a run in this process"),
    ("resume = 'yes'", dict(resume="yes"), TypeError, "resume must be True or False"),
    ("bad value in the last setting", dict(grid={"q": [0.0, -1.0]}), ValueError, "q must be >= 0"),
    ("empty generator", dict(grid={"q": (x for x in [])}), ValueError, r"grid\['q'\] must be a non-empty"),
    ("string as values", dict(grid={"q": "0.1"}), ValueError, r"grid\['q'\] must be a non-empty"),
]


@pytest.mark.parametrize("kwargs, exc, match", [c[1:] for c in API], ids=[c[0] for c in API])
def test_sweep_argument_case(kwargs, exc, match):
    from clegg.scale.sweeps import sweep
    kwargs = {"grid": {"q": [0.0]}, "progress": False, **kwargs}
    with pytest.raises(exc, match=match):
        sweep(_loop(), freqs_hz=[5.0], amplitude=1e-3, **kwargs)


def test_sweep_generator_grid_values_are_read_once():
    from clegg.scale.sweeps import sweep
    res = sweep(_loop(), {"q": (q for q in [0.0, 1e-5])}, [5.0], 1e-3, progress=False)
    assert len(res) == 2 and res.grid == {"q": [0.0, 1e-5]}
