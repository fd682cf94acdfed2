import numpy as np
import pytest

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
