"""Robust TR tuning: the k chosen over a spread of plants, recomputed here from its Monte Carlo
runs by the stated statistic, and the nominal choice beside it."""
import warnings

import numpy as np
import pytest

import clegg
from clegg import systems


@pytest.fixture(scope="module")
def tuned():
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", clegg.ConvergenceWarning)
        return clegg.tune_time_regularization(loop, [1.0, 2.5, 5.0], np.logspace(np.log10(2), 3, 12), 1e-3,
                                              fc_hz=150.0, n=6, seed=2,
                                              uncertainty=clegg.Uncertainty(gain=clegg.Distribution.uniform(0.6, 1.4)))


def test_robust_choice_follows_the_stated_statistic(tuned):
    rb = tuned.robust
    assert rb.nominal_k == tuned.recommended_k
    runs = rb.runs
    assert [r.label for r in runs] == ["no TR", "TR - 1 fc", "TR - 2.5 fc", "TR - 5 fc"]
    # every run draws the same samples (common random numbers across k)
    for r in runs[1:]:
        np.testing.assert_array_equal(r.samples.per_sample["gain"], runs[0].samples.per_sample["gain"])
    # recompute: 95th percentile over samples (inverted CDF) at each frequency, its peak, and the mean
    # reduction over the nominal study's degraded band
    p95 = [np.percentile(r.samples.per_point["s_meas_db"], 95, axis=0, method="inverted_cdf") for r in runs]
    f = runs[0].freqs_hz
    band = (f >= tuned.band_hz[0]) & (f <= tuned.band_hz[1])
    peaks = np.array([c.max() for c in p95])
    gains = np.array([np.mean((p95[0] - c)[band]) for c in p95[1:]])
    np.testing.assert_array_equal(rb.peak_pct_db, peaks[1:])
    assert rb.peak_pct_no_tr_db == peaks[0]
    np.testing.assert_allclose(rb.lf_improvement_pct_db, gains, rtol=1e-12)
    ok = peaks[1:] <= peaks[0] + tuned.peak_tol_db
    np.testing.assert_array_equal(rb.admissible, ok)
    assert not ok[0]  # k = 1 raises the peak (paper claim 4), over the spread too
    best = max(g for g, a in zip(gains, ok) if a)
    assert rb.recommended_k == min(k for k, g, a in zip(tuned.k, gains, ok) if a and g == best)
    assert ("agree" in rb.note) == (not rb.differ)
    d = tuned.to_dict()["robust"]
    assert d["recommended_k"] == rb.recommended_k and d["differ"] == rb.differ


def test_robust_tuning_arguments():
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3)
    unc = clegg.Uncertainty(gain=clegg.Distribution.uniform(0.9, 1.1))
    with pytest.raises(ValueError, match="n must be >= 1"):
        clegg.tune_time_regularization(loop, [2.5], [10.0], 1e-3, uncertainty=unc, n=0)
    with pytest.raises(ValueError, match="percentile must be <= 100"):
        clegg.tune_time_regularization(loop, [2.5], [10.0], 1e-3, uncertainty=unc, percentile=120)


@pytest.mark.parametrize("kwargs, match", [
    ({"seed": -1}, "seed must be >= 0"),
    ({"uncertainty": clegg.Uncertainty(resonance_hz=clegg.Distribution.uniform(10, 20))},
     r"resonance_hz: the plant 1/\(m s\^2\) has no resonance"),
    ({"uncertainty": "gain 10 %"}, "uncertainty must be a clegg.Uncertainty"),
])
def test_robust_tuning_arguments_are_checked_before_the_nominal_sweep(monkeypatch, kwargs, match):
    import clegg.design.tuning
    monkeypatch.setattr(clegg.design.tuning, "sweep", lambda *a, **k: pytest.fail("the nominal sweep ran"))
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3)
    kw = {"uncertainty": clegg.Uncertainty(gain=clegg.Distribution.uniform(0.9, 1.1)), **kwargs}
    with pytest.raises((ValueError, TypeError), match=match):
        clegg.tune_time_regularization(loop, [2.5], [10.0], 1e-3, fc_hz=150.0, **kw)
