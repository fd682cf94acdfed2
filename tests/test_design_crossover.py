"""The tuning rule's crossover is an explicit input of sweeps and of the k study (the paper's
mass table states wc = 942 rad/s where its SIDF loop crosses at 1075.5 rad/s)."""
import numpy as np
import pytest

import clegg
from clegg import systems
from clegg.plotting import unwrapped_phase_deg
from clegg.scale.sweeps import sweep

FC_TABLE = systems.MASS["wc"] / (2 * np.pi)


@pytest.fixture
def ideal():
    return clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3)


def test_mass_sidf_crossover_is_not_the_tables():
    m = clegg.loop_margins(systems.mass_plant(), systems.mass_controller())
    assert m.wc == pytest.approx(1075.5, abs=0.5) and systems.MASS["wc"] == 942.0


def test_sweep_k_uses_the_given_crossover(ideal):
    """rho of a k row is 1/(2 k fc_hz) with the given crossover, the SIDF one by default
    (oracle: the tuning rule, exact); the S_sigma rows equal a direct run with that hold."""
    f = [100.0]
    given = sweep(ideal, {"k": [2.5]}, f, 1e-3, fc_hz=FC_TABLE, progress=False)
    default = sweep(ideal, {"k": [2.5]}, f, 1e-3, progress=False)
    assert given.rows[0]["rho"] == clegg.rho_for(FC_TABLE, 2.5)
    assert default.rows[0]["rho"] == clegg.rho_for(clegg.loop_margins(ideal).fc_hz, 2.5)
    direct = clegg.pseudo_sensitivity(
        ideal.with_(time_regularization=clegg.TimeRegularization.from_crossover(FC_TABLE, 2.5)), f, 1e-3)
    np.testing.assert_array_equal(given.column("s_meas_db"), direct.s_meas_db)
    with pytest.raises(ValueError, match="fc_hz"):
        sweep(ideal, {"k": [2.5]}, f, 1e-3, fc_hz=-1.0, progress=False)


def test_sweep_resume_refuses_another_crossover(ideal, tmp_path):
    f = [100.0]
    sweep(ideal, {"k": [2.5]}, f, 1e-3, fc_hz=FC_TABLE, out=tmp_path, progress=False)
    with pytest.raises(ValueError, match="different sweep"):
        sweep(ideal, {"k": [2.5]}, f, 1e-3, fc_hz=171.2, out=tmp_path, progress=False)


def test_tune_time_regularization_takes_the_design_crossover(ideal):
    quant = ideal.with_(sensor=clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    tu = clegg.tune_time_regularization(quant, [2.5], [20.0, 150.0], 1e-3, fc_hz=FC_TABLE)
    assert tu.fc_hz == FC_TABLE
    assert tu.rho[0] == clegg.rho_for(FC_TABLE, 2.5)
    with pytest.raises(TypeError, match="fc_hz"):
        clegg.tune_time_regularization(quant, [2.5], [20.0], 1e-3, fc_hz="150")


def test_loop_phase_is_drawn_around_minus_180_at_crossover():
    """The mass loop's wrapped phase at crossover is +220 deg; drawn unwrapped it must read
    -180 + PM there (oracle: the margin computed by loop_margins; tolerance: the plot grid's
    linear interpolation, 0.5 deg) and stay continuous."""
    m = clegg.loop_margins(systems.mass_plant(), systems.mass_controller())
    ph = unwrapped_phase_deg(m.omega, m.L, m.wc)
    at = np.interp(np.log(m.wc), np.log(m.omega), ph)
    assert at == pytest.approx(m.pm_deg - 180.0, abs=0.5)
    assert np.max(np.abs(np.diff(ph))) < 90
