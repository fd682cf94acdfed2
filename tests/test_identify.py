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
    with pytest.raises(ValueError, match="NaN"):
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
