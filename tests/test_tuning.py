import numpy as np
import pytest
from bad_input_cases import gain_uncertainty, refuses, tune_call

import clegg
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
    ("tune amplitude an array", tune_call(amplitude=[1e-3]), TypeError, "amplitude must be a real number"),
    ("tune fc_hz = 0", tune_call(fc_hz=0.0), ValueError, "fc_hz must be > 0"),
    ("tune progress = 'x'", tune_call(progress="x"), TypeError, "progress must be True or False"),
    ("tune uncertainty a dict", tune_call(uncertainty={"gain": 1}), TypeError, "uncertainty must be a clegg.Uncertainty"),
    ("tune n = 0 with uncertainty", tune_call(uncertainty=gain_uncertainty(), n=0), ValueError, "n must be >= 1, got 0"),
    ("tune percentile = 120", tune_call(uncertainty=gain_uncertainty(), percentile=120), ValueError, "percentile must be <= 100"),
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
