import numpy as np
import pytest
from bad_input_cases import gain_uncertainty, refuses, tune_call

import clegg
import clegg.scale.executors  # the module is named in a table row below
from clegg import systems


@pytest.fixture(scope="module")
def tuning():
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    f = np.logspace(np.log10(0.5), 3, 16)
    return clegg.tune_time_regularization(loop, [1.0, 2.5, 5.0], f, 1e-3, gains=[0.7, 1.3])


def test_k1_raises_the_peak_on_the_mass_loop(tuning):
    assert tuning.peak_db[0] > tuning.peak_no_tr_db + 1.0
    assert tuning.recommended_k in (2.5, 5.0)
    assert tuning.peak_db[list(tuning.k).index(tuning.recommended_k)] <= tuning.peak_no_tr_db + tuning.peak_tol_db


def test_tuning_table_and_robustness(tuning):
    assert tuning.band_hz is not None and tuning.band_hz[1] < tuning.fc_hz
    assert np.all(np.isfinite(tuning.lf_improvement_db)) and np.all(tuning.lf_improvement_db > 0)
    np.testing.assert_allclose(tuning.rho, 1 / (2 * tuning.k * tuning.fc_hz))
    assert [r["plant_gain"] for r in tuning.robustness] == [1.0, 0.7, 1.3]
    assert len(tuning.table) == 3 * 4 * 16
    fig = tuning.plot()
    assert len(fig.axes) == 2


def test_recommendation_says_what_it_rests_on(tuning):
    """On the mass loop TR helps: the message names the k, its peak and its band improvement; the
    peaks and rises are taken on the refined grid, which holds the grid asked for."""
    i = list(tuning.k).index(tuning.recommended_k)
    assert tuning.helps and bool(tuning) and tuning.lf_improvement_db[i] >= tuning.min_improvement_db == 1.0
    assert tuning.message.startswith(f"k = {tuning.recommended_k:g} (rho = ")
    assert f"band improved by {tuning.lf_improvement_db[i]:.2f} dB" in tuning.message
    f = np.logspace(np.log10(0.5), 3, 16)
    assert np.isin(f, tuning.freqs_hz).all() and tuning.freqs_hz.size > f.size
    assert tuning.s_meas_db.shape == (1 + tuning.k.size, tuning.freqs_hz.size)
    np.testing.assert_array_equal(tuning.peak_db, np.nanmax(tuning.s_meas_db[1:], axis=1))
    np.testing.assert_array_equal(tuning.max_rise_db, np.nanmax(tuning.s_meas_db[1:] - tuning.s_meas_db[0], axis=1))
    # the refined no-TR curve is S_sigma there: recomputed at the frequency of k = 1's largest rise
    at = tuning.max_rise_hz[0]
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    again = clegg.pseudo_sensitivity(loop, [at], 1e-3).s_meas_db[0]
    assert again == tuning.s_meas_db[0][tuning.freqs_hz == at][0]      # same loop, same frequency: same run


def _two_mass_loop():
    """examples/own_plant.py's loop: a two-mass stage with its resonance at 300 Hz, a CgLp-PID at
    40 Hz, a 10 nm encoder at 20 kHz."""
    import sys
    from pathlib import Path
    sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "examples"))
    try:
        from own_plant import make_plant
    finally:
        sys.path.pop(0)
    plant = make_plant()
    d = clegg.design_cglp_pid(plant, fc_hz=40.0, pm_deg=40.0, gamma=0.0, cglp_share=0.5)
    return clegg.Loop(plant, d.controller, fs=20e3, sensor=clegg.Sensor(clegg.Quantizer(q=10e-9)))


@pytest.mark.slow
def test_two_mass_recommendation_does_not_depend_on_the_grid():
    """On a two-mass loop beside its 300 Hz resonance the answer on 24, 30 and 60 log points is the
    same: time regularization does not help (the k that keep the peak improve the degraded band by
    at most 0.2 dB). Without refinement the grid's luck moved the no-TR peak by 0.5 dB (4.81, 4.87,
    5.34 dB) and k = 5's largest rise by 2.8 dB (2.26, 4.98, 5.05 dB). Refined, the peaks agree within
    0.1 dB and the rises within 0.3 dB (observed 0.01 and 0.14 dB): S_sigma of a quantized loop is a
    maximum over a steady state that is not exactly periodic, so the refined points differ a little."""
    loop = _two_mass_loop()
    runs = [clegg.tune_time_regularization(loop, [1, 2.5, 5], np.logspace(np.log10(5), np.log10(500), n), 1e-6)
            for n in (24, 30, 60)]
    assert [r.recommended_k for r in runs] == [None, None, None]
    assert [r.helps for r in runs] == [False, False, False]
    for r in runs:
        assert r.message.startswith("time regularization does not help here") and not r
        assert np.nanmax(np.where(r.peak_db <= r.peak_no_tr_db + r.peak_tol_db, r.lf_improvement_db, -np.inf)) < 1.0
    peaks0 = [r.peak_no_tr_db for r in runs]
    assert max(peaks0) - min(peaks0) <= 0.1
    peaks = np.array([r.peak_db for r in runs])
    rises = np.array([r.max_rise_db for r in runs])
    assert np.all(np.ptp(peaks, axis=0) <= 0.1) and np.all(np.ptp(rises, axis=0) <= 0.3)
    # k = 5 raises S_sigma by about 5 dB near the resonance (beside its peak), and every run says so
    assert np.all(rises[:, 2] > 4.5) and np.all(np.abs(np.array([r.max_rise_hz[2] for r in runs]) - 395) < 15)


def test_rho_for_and_bad_input():
    assert clegg.rho_for(150.0, 2.5) == pytest.approx(1 / 750)
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3)
    with pytest.raises(ValueError, match="k_grid"):
        clegg.tune_time_regularization(loop, [0.0], [10.0], 1e-3)
    with pytest.raises(TypeError, match="loop"):
        clegg.tune_time_regularization("loop", [1.0], [10.0], 1e-3)


# ---------------------------------------------------------------- bad inputs
BAD_INPUTS = [
    ("tune k_grid a number", tune_call(k_grid=2.5), TypeError, "k_grid must be a sequence of numbers > 0, got 2.5"),
    ("tune k_grid empty", tune_call(k_grid=[]), ValueError, "k_grid must not be empty"),
    ("tune k_grid = 0", tune_call(k_grid=[0.0]), ValueError, r"k_grid must be finite and > 0, got \[0.0\]"),
    ("tune gains an array", tune_call(gains=np.array([0.8, 1.2])), None, None),
    ("tune gains a number", tune_call(gains=0.8), TypeError, "gains must be a sequence of numbers > 0, got 0.8"),
    ("tune gains negative", tune_call(gains=[-1.0]), ValueError, r"gains must be finite and > 0, got \[-1.0\]"),
    ("tune peak_tol_db < 0", tune_call(peak_tol_db=-1.0), ValueError, "peak_tol_db must be >= 0"),
    ("tune band_excess_db 'x'", tune_call(band_excess_db="x"), TypeError, "band_excess_db must be a real number"),
    ("tune band_excess_db < 0", tune_call(band_excess_db=-3.0), ValueError, "band_excess_db must be >= 0"),
    ("tune min_improvement_db < 0", tune_call(min_improvement_db=-1.0), ValueError, "min_improvement_db must be >= 0"),
    ("tune min_improvement_db 'x'", tune_call(min_improvement_db="x"), TypeError,
     "min_improvement_db must be a real number"),
    ("tune amplitude an array", tune_call(amplitude=[1e-3]), TypeError, "amplitude must be a real number"),
    ("tune fc_hz = 0", tune_call(fc_hz=0.0), ValueError, "fc_hz must be > 0"),
    ("tune progress = 'x'", tune_call(progress="x"), TypeError, "progress must be True or False"),
    ("tune uncertainty a dict",
     tune_call(uncertainty={"gain": 1}),
     TypeError,
     "uncertainty must be a clegg.Uncertainty"),
    ("tune n = 0 with uncertainty",
     tune_call(uncertainty=gain_uncertainty(), n=0),
     ValueError,
     "n must be >= 1, got 0"),
    ("tune percentile = 120",
     tune_call(uncertainty=gain_uncertainty(), percentile=120),
     ValueError,
     "percentile must be <= 100"),
    ("tune n = 0 without uncertainty", tune_call(n=0), ValueError, "n must be >= 1, got 0"),
    ("tune percentile without uncertainty", tune_call(percentile=-5), ValueError, "percentile must be >= 0"),
    ("tune seed 'x' without uncertainty", tune_call(seed="x"), TypeError, "seed must be an integer"),
    ("tune threads with executor", tune_call(threads=2, executor=clegg.scale.executors.Executor()), ValueError,
     "give executor or threads, not both"),
    ("tune workers = 0", tune_call(workers=0), ValueError, "workers must be >= 1"),
    ("tune k_grid [True]", tune_call(k_grid=[True]), TypeError, "k_grid must be numbers > 0 .*booleans"),
    ("tune k_grid complex", tune_call(k_grid=np.array([2.5 + 1j])), TypeError, "k_grid .*complex"),
    ("tune k_grid duplicates", tune_call(k_grid=[2.5, 2.5]), ValueError,
     r"k_grid must not repeat a value, got \[2.5, 2.5\] \(2.5 more than once\)"),
    ("tune gains duplicates", tune_call(gains=[0.8, 1.2, 0.8]), ValueError, r"gains must not repeat a value.*0.8 more"),
    ("tune k whose hold is 0 samples", tune_call(k_grid=[2.5, 100.0], fc_hz=150.0), ValueError,
     r"k_grid: k = 100 give rho .*a hold of 0 samples.*k must be <= fs / \(2 fc_hz\) = 33.33"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_case(call, exc, match):
    refuses(call, exc, match)


def test_another_reset_law_needs_fc_hz_and_then_tunes():
    """The default fc_hz (the SIDF crossover) assumes the zero crossing: another law is refused
    naming fc_hz; with fc_hz given, the k study runs by simulation, which covers every law."""
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)), reset_law=clegg.ResetBand(5e-6))
    with pytest.raises(ValueError, match=r"fc_hz: its default.*ResetBand"):
        clegg.tune_time_regularization(loop, [2.5], [10.0, 100.0], 1e-3)
    tu = clegg.tune_time_regularization(loop, [2.5], [10.0, 100.0], 1e-3, fc_hz=100.0, refine=False)
    assert np.all(np.isfinite(tu.peak_db))
