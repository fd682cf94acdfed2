"""load_frf: a measured FRF from CSV, .mat and .npz, checked against the model it was written
from (python-control's frequency response at the same frequencies), in every unit it accepts;
and every malformed file refused naming the line or the variable."""
import numpy as np
import pytest
import scipy.io

import clegg
from clegg import systems

F_HZ = np.geomspace(1.0, 2000.0, 25)


def _model():
    # a lagged two-mass stage (not one of the paper's loops): a resonance at 300 Hz, a lag at 1 kHz
    import control
    wr, z = 2 * np.pi * 300.0, 0.02
    return control.tf([wr ** 2 * 2e3], [1, 0, 0]) * control.tf([1], [1 / wr ** 2, 2 * z / wr, 1]) \
        * control.tf([1], [1 / (2 * np.pi * 1e3), 1])


def _truth():
    return np.asarray(_model()(2j * np.pi * F_HZ)).ravel()


def _write_csv(path, header, cols, fmt=repr):
    lines = [header] + [", ".join(fmt(float(c[i])) for c in cols) for i in range(len(cols[0]))]
    path.write_text("\n".join(lines) + "\n")
    return path


# 1e-12 relative: each value is written with repr (round-trip exact), and dB/degree conversions
# add a few ulps of round-off; the phase is wrapped, which the complex value does not see
FORMS = {
    "re/im, Hz": ("freq_hz, re, im", lambda h: (F_HZ, h.real, h.imag)),
    "dB/deg, Hz, brackets": ("Frequency [Hz], Magnitude [dB], Phase [deg]",
                             lambda h: (F_HZ, 20 * np.log10(abs(h)), np.rad2deg(np.angle(h)))),
    "abs/rad, rad/s": ("omega_rad_s, mag, phase_rad", lambda h: (2 * np.pi * F_HZ, abs(h), np.angle(h))),
}


@pytest.mark.parametrize("form", FORMS)
def test_csv_equals_the_model(tmp_path, form):
    header, cols = FORMS[form]
    frd = clegg.load_frf(_write_csv(tmp_path / "stage.csv", "# measured on the stage\n" + header, cols(_truth())))
    np.testing.assert_allclose(frd.omega, 2 * np.pi * F_HZ, rtol=1e-13)
    np.testing.assert_allclose(np.asarray(frd.fresp).ravel(), _truth(), rtol=1e-12)
    assert frd.name == "stage"


@pytest.mark.parametrize("suffix", [".mat", ".npz"])
@pytest.mark.parametrize("form", ["complex", "dB/deg"])
def test_mat_and_npz_equal_the_model(tmp_path, suffix, form):
    h = _truth()
    data = ({"freq_hz": F_HZ, "frf": h} if form == "complex" else
            {"freq_hz": F_HZ, "mag_db": 20 * np.log10(abs(h)), "phase_deg": np.rad2deg(np.angle(h))})
    p = tmp_path / f"m{suffix}"
    if suffix == ".mat":
        scipy.io.savemat(p, {k: np.atleast_2d(v).T for k, v in data.items()})  # MATLAB's column vectors
    else:
        np.savez(p, **data)
    frd = clegg.load_frf(p, name="two-mass")
    np.testing.assert_allclose(np.asarray(frd.fresp).ravel(), h, rtol=1e-12)
    assert frd.name == "two-mass"


def test_a_loaded_frd_plots_and_evaluates_like_python_control(tmp_path):
    """The result is python-control's own FRD: bode_plot draws it, and evaluating it at one of its
    frequencies gives the file's value (the paper's stage model written densely)."""
    import control
    P = systems.stage_plant()
    h = np.asarray(P(2j * np.pi * F_HZ)).ravel()
    frd = clegg.load_frf(_write_csv(tmp_path / "p.csv", "freq_hz, re, im", (F_HZ, h.real, h.imag)))
    assert abs(frd.eval(2 * np.pi * F_HZ[7]) - h[7]) <= 1e-12 * abs(h[7])
    control.bode_plot(frd)


def _csv(tmp_path, text, name="bad.csv"):
    p = tmp_path / name
    p.write_text(text)
    return p


BAD = [
    ("no header", "10, 1, 0\n20, 1, 0\n", "line 1: a header naming the columns"),
    ("unknown column", "freq_hz, gain, phase_deg\n10, 1, 0\n20, 1, 0\n", "unknown column 'gain'"),
    ("no frequency", "re, im\n1, 0\n1, 0\n", "no frequency column"),
    ("re without im", "freq_hz, re\n10, 1\n20, 1\n", "a real column needs an imag column"),
    ("magnitude without phase", "freq_hz, mag_db\n10, 1\n20, 1\n", "a magnitude column needs a phase column"),
    ("two ways", "freq_hz, re, im, mag, phase_deg\n10, 1, 0, 1, 0\n20, 1, 0, 1, 0\n", "give the response one way"),
    ("two frequency columns", "freq_hz, omega_rad_s, re, im\n1, 6, 1, 0\n2, 12, 1, 0\n", "two frequency columns"),
    ("not a number", "freq_hz, re, im\n10, 1, 0\n20, one, 0\n", "line 3: 're' must be a number, got 'one'"),
    ("short row", "freq_hz, re, im\n10, 1, 0\n20, 1\n", "line 3: 2 fields, the header has 3"),
    ("decreasing", "freq_hz, re, im\n20, 1, 0\n10, 1, 0\n", "line 3: frequencies must increase"),
    ("repeated", "freq_hz, re, im\n10, 1, 0\n10, 1, 0\n", "line 3: frequencies must increase"),
    ("zero frequency", "freq_hz, re, im\n0, 1, 0\n10, 1, 0\n", "line 2: the frequency must be a finite number > 0"),
    ("nan response", "freq_hz, re, im\n10, nan, 0\n20, 1, 0\n", "line 2: the response must be finite"),
    ("one row", "freq_hz, re, im\n10, 1, 0\n", "needs at least 2 frequencies"),
    ("header only", "freq_hz, re, im\n", "a header and no data rows"),
    ("empty", "# nothing\n", "no data"),
]


@pytest.mark.parametrize("text, match", [b[1:] for b in BAD], ids=[b[0] for b in BAD])
def test_malformed_csv_is_refused_naming_the_line(tmp_path, text, match):
    with pytest.raises(ValueError, match=match.replace("(", r"\(").replace(")", r"\)")):
        clegg.load_frf(_csv(tmp_path, text))


def test_bad_paths_and_arrays(tmp_path):
    with pytest.raises(ValueError, match="no such file"):
        clegg.load_frf(tmp_path / "missing.csv")
    with pytest.raises(ValueError, match="suffix '.txt'; allowed: .csv, .mat, .npz"):
        clegg.load_frf(_csv(tmp_path, "freq_hz, re, im\n", "f.txt"))
    with pytest.raises(TypeError, match="path must be a str or pathlib.Path"):
        clegg.load_frf(3)
    with pytest.raises(ValueError, match="not a numpy .npz file"):
        clegg.load_frf(_csv(tmp_path, "garbage", "g.npz"))
    with pytest.raises(ValueError, match="not a MATLAB .mat file"):
        clegg.load_frf(_csv(tmp_path, "garbage", "g.mat"))
    p = tmp_path / "len.npz"
    np.savez(p, freq_hz=F_HZ, frf=np.ones(3))
    with pytest.raises(ValueError, match="the response has 3 values and the frequency 25"):
        clegg.load_frf(p)
    np.savez(p, freq_hz=np.ones((3, 3)), frf=np.ones(3))
    with pytest.raises(ValueError, match="variable 'freq_hz' must be a vector of numbers, got shape \\(3, 3\\)"):
        clegg.load_frf(p)
    np.savez(p, freq_hz=F_HZ + 0j, frf=np.ones(25))
    with pytest.raises(ValueError, match="variable 'freq_hz' must be real"):
        clegg.load_frf(p)
    np.savez(p, f=F_HZ, frf=np.ones(25))
    with pytest.raises(ValueError, match="unknown variable 'f'"):
        clegg.load_frf(p)


def test_an_frd_plant_is_refused_pointing_to_fit_tf(tmp_path):
    """What needs a model says so for measured data, and names the way to a model (the
    frequency-domain analyses take the data: tests/test_frd_plants.py)."""
    h = _truth()
    frd = clegg.load_frf(_write_csv(tmp_path / "m.csv", "freq_hz, re, im", (F_HZ, h.real, h.imag)))
    C = systems.stage_controller()
    for call in (lambda: clegg.hbeta(frd, C), lambda: clegg.closed_loop_matrix(frd, C),
                 lambda: clegg.lti.LinearBlock.of(frd, "plant")):
        with pytest.raises(TypeError, match=r"plant is measured frequency-response data \(a "
                                            r"control.FrequencyResponseData.*clegg.fit_tf"):
            call()
