import control
import numpy as np
import pytest

import clegg
from clegg import systems


def _experiment(noise_rel=0.01, seed=0):
    P = systems.stage_plant()
    fs = 1000.0
    t, u = clegg.chirp(fs, 100.0, 0.2, 50.0, tail=30.0)
    y = control.forced_response(P, t, u).outputs
    rng = np.random.default_rng(seed)
    return u, y + noise_rel * np.std(y) * rng.standard_normal(y.size), fs


def test_chirp_data_recover_the_stage_plant():
    u, y, fs = _experiment()
    est = clegg.frf_estimate(u, y, fs, method="fft")
    m = (est.freqs_hz > 0.3) & (est.freqs_hz < 40)
    fit = clegg.fit_tf(est.freqs_hz[m], est.frf[m], 0, 2)
    # 2 % in each coefficient (issue requirement); with 1 % output noise the fit lands within 0.1 %
    np.testing.assert_allclose(fit.num, [3.038e4], rtol=0.02)
    np.testing.assert_allclose(fit.den, [1.0, 0.7413, 243.3], rtol=0.02)
    assert fit.rel_error < 0.05


def test_auto_method_takes_the_whole_record_for_a_chirp_that_ends_at_rest():
    # A short sweep through the stage's 2.5 Hz resonance (zeta = 0.024): Welch's 2 s Hann
    # segments smear the peak (on the previous default the fit gave s^2 + 1.64 s + 247.8,
    # fit error 32 %); the default now sees a record that starts and ends at rest.
    P = systems.stage_plant()
    fs = 1000.0
    t, u = clegg.chirp(fs, 20.0, 0.5, 50.0, tail=10.0)
    y = control.forced_response(P, t, u).outputs
    y = y + 0.01 * np.std(y) * np.random.default_rng(0).standard_normal(y.size)
    est = clegg.frf_estimate(u, y, fs)
    assert est.method == "fft"
    m = (est.freqs_hz > 0.3) & (est.freqs_hz < 40)
    fit = clegg.fit_tf(est.freqs_hz[m], est.frf[m], 0, 2)
    # observed: 0.74142 (+1.6e-4) and 243.29991 (-4e-7), gain 30381.8 (+6e-5), fit error 0.8 %;
    # the tolerances are about twice the observed deviations
    assert fit.den[1] == pytest.approx(0.7413, rel=4e-4)
    assert fit.den[2] == pytest.approx(243.3, rel=1e-6)
    assert fit.num[0] == pytest.approx(3.038e4, rel=1.2e-4)
    assert fit.rel_error < 0.02
    # Welch on the same record: the smeared estimate, and the fit says so
    welch = clegg.frf_estimate(u, y, fs, method="welch")
    assert welch.method == "welch"
    mw = (welch.freqs_hz > 0.3) & (welch.freqs_hz < 40)
    with pytest.warns(clegg.IdentificationWarning, match="relative fit error 0.3"):
        bad = clegg.fit_tf(welch.freqs_hz[mw], welch.frf[mw], 0, 2)
    assert bad.den[1] > 1.5


def test_auto_method_keeps_welch_for_stationary_noise():
    rng = np.random.default_rng(3)
    fs = 1000.0
    t = np.arange(int(60 * fs)) / fs
    u = rng.standard_normal(t.size)
    y = control.forced_response(systems.stage_plant(), t, u).outputs
    assert clegg.frf_estimate(u, y, fs).method == "welch"
    # a sweep whose response has not decayed at the end is not a transient record either
    t, u = clegg.chirp(fs, 20.0, 0.5, 50.0, tail=0.0)
    y = control.forced_response(systems.stage_plant(), t, u).outputs
    assert clegg.frf_estimate(u, y, fs).method == "welch"


def test_welch_h1_with_noise_excitation():
    P = systems.stage_plant()
    fs = 1000.0
    rng = np.random.default_rng(4)
    t = np.arange(int(300 * fs)) / fs
    u = rng.standard_normal(t.size)
    y = control.forced_response(P, t, u).outputs
    y = y + 0.01 * np.std(y) * rng.standard_normal(y.size)
    est = clegg.frf_estimate(u, y, fs, nperseg=2**13)
    band = (est.freqs_hz > 8) & (est.freqs_hz < 20)
    m = band & (est.coherence > 0.95)
    assert m.sum() > 0.8 * band.sum()
    ref = np.abs(P(2j * np.pi * est.freqs_hz[m]))
    # Bendat & Piersol: the random error of |H1| has std sqrt((1 - coh)/(2 n coh)) with n = 72
    # averaged (50 % overlapping) segments; allow 4 std plus 1 % for the window's leakage bias
    coh = est.coherence[m]
    tol = 4 * np.sqrt((1 - coh) / (2 * 72 * coh)) + 0.01
    assert np.all(np.abs(np.abs(est.frf[m]) - ref) <= tol * ref)


def test_fit_exact_data_recovers_known_system():
    f = np.logspace(-1, 2, 200)
    G = control.tf([2.0, 30.0], [1.0, 4.0, 400.0, 50.0])
    fit = clegg.fit_tf(f, G(2j * np.pi * f), 1, 3)
    np.testing.assert_allclose(fit.num, [2.0, 30.0], rtol=1e-6)
    np.testing.assert_allclose(fit.den, [1.0, 4.0, 400.0, 50.0], rtol=1e-6)


def test_bad_identification_data():
    u, y, fs = _experiment()
    bad = y.copy()
    bad[10] = np.nan
    with pytest.raises(ValueError, match=r"y must be finite, got \[nan\] \(at index 10\)"):
        clegg.frf_estimate(u, bad, fs)
    with pytest.raises(ValueError, match="too short"):
        clegg.frf_estimate(u[:100], y[:100], fs)
    with pytest.raises(TypeError, match="fs"):
        clegg.frf_estimate(u, y, None)
    with pytest.raises(ValueError, match="same length"):
        clegg.frf_estimate(u, y[:-1], fs)
    rng = np.random.default_rng(1)
    with pytest.warns(clegg.IdentificationWarning, match="coherence"):
        clegg.frf_estimate(u, rng.standard_normal(u.size), fs, band_hz=(1, 40))
    with pytest.raises(ValueError, match="n_zeros"):
        clegg.fit_tf([1.0, 2.0, 3.0, 4.0], [1, 1, 1, 1], 3, 2)
    with pytest.raises(ValueError, match="f1_hz"):
        clegg.chirp(100.0, 1.0, 10.0, 80.0)
    with pytest.raises(ValueError, match="method"):
        clegg.frf_estimate(u, y, fs, method="h2")
    with pytest.raises(ValueError, match="max_rel_error"):
        clegg.fit_tf([1.0, 2.0, 3.0, 4.0], [1, 1, 1, 1], 0, 1, max_rel_error=0.0)
