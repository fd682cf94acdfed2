"""Names with units: ``Quantizer.full_scale``, ``Noise.std`` / ``Noise.max_amplitude``, hold
lengths in samples (``hold_samples``), and the divergence constants named where they are used."""
import math

import numpy as np
import pytest

import clegg
from clegg import systems


def test_quantizer_full_scale():
    q = clegg.Quantizer(full_scale=5000e-6, bits=9)
    assert q.q == 5000e-6 / 2**9 and q.full_scale == 5000e-6 and q.bits == 9
    with pytest.raises(ValueError, match="full_scale"):
        clegg.Quantizer(full_scale=-1.0, bits=3)
    with pytest.raises(ValueError, match="either q, or full_scale and bits"):
        clegg.Quantizer(q=1e-6, full_scale=1.0, bits=3)
    # the positional order: q, full scale, bits, mode
    assert clegg.Quantizer(None, 1.0, 2, "floor") == clegg.Quantizer(full_scale=1.0, bits=2, mode="floor")


def test_loop_fingerprint_names_the_quantizer_fields():
    # the description is the quantizer's own fields, under their names
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    assert loop.fingerprint_parts()["sensor"]["quantizer"] == {"q": 5000e-6 / 2**9, "full_scale": 5000e-6, "bits": 9,
                                                               "mode": "round"}


def test_loop_fingerprint_changes_with_the_full_scale():
    def loop(full_scale):
        return clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                          clegg.Sensor(clegg.Quantizer(full_scale=full_scale, bits=9)))
    assert loop(5000e-6).fingerprint() != loop(4000e-6).fingerprint()


def test_noise_std_and_max_amplitude():
    g, u = clegg.white_noise(3e-9, seed=1), clegg.uniform_noise(700e-9, seed=1)
    assert (g.std, g.max_amplitude) == (3e-9, math.inf)
    # oracle: a uniform density on [-a, a] has variance a^2 / 3
    assert u.max_amplitude == 700e-9 and u.std == pytest.approx(700e-9 / math.sqrt(3), rel=1e-15)


def test_noise_std_matches_the_kernel_noise():
    """The simulated sensor noise has the standard deviation the accessor names (sample statistics of
    20000 samples: the relative standard error of a sample std is about 1/sqrt(2 N) = 0.5 %, so 3 %
    is six of them)."""
    P = systems.stage_plant()
    for noise in (clegg.white_noise(1e-6, seed=3), clegg.uniform_noise(1e-6, seed=3)):
        loop = clegg.Loop(P, systems.stage_controller(), 10e3, clegg.Sensor(noise=noise))
        t = np.arange(20000) / loop.fs
        res = clegg.simulate(loop, t, 0.0)
        n = res.y_meas - res.y
        assert np.std(n) == pytest.approx(noise.std, rel=0.03)
        assert np.max(np.abs(n)) <= noise.max_amplitude


def test_hold_in_samples(tmp_path):
    loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3,
                      time_regularization=clegg.TimeRegularization.from_crossover(150.0, k=2.5))
    st = clegg.ControllerStepper(loop)
    assert st.hold_samples == loop.hold_samples == 13
    assert clegg.export_c(loop, tmp_path).hold_samples == 13


def test_divergence_threshold_is_named():
    from clegg.simulation import DIVERGENCE_FACTOR, MIN_SIGNAL_SCALE, divergence_threshold
    assert divergence_threshold(np.array([0.0, -2.0]), q=0.5) == DIVERGENCE_FACTOR * 2.0
    assert divergence_threshold(np.zeros(3)) == DIVERGENCE_FACTOR * MIN_SIGNAL_SCALE
