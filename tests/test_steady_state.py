"""S_sigma's steady state (docs/notes/s-sigma.md): it is really reached, or the point says it is not.

Oracles: a long run through ``simulate`` (the trace path, not the kernel's per-period
statistics), and synthetic sequences for the detector itself."""
import warnings

import numpy as np
import pytest
from bad_input_cases import refuses

import clegg
from clegg import systems
from clegg.simulation.steady import assess

MASS_Q = clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9))
RHO_942 = 1 / (2 * 942 / (2 * np.pi))   # TR - 1 f_c with the table's 942 rad/s


def mass(**kw):
    return clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3, **kw)


def stage(**kw):
    return clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3, **kw)


def long_run_db(loop, f, A, t_ss, n_periods=200, which="meas"):
    """max |e| / A over n_periods after t_ss, from simulate()'s traces."""
    N = int(np.ceil((t_ss + n_periods / f) * loop.fs)) + 1
    t = np.arange(N) / loop.fs
    res = clegg.simulate(loop, t, A * np.sin(2 * np.pi * f * t))
    e = res.e_meas if which == "meas" else res.e_true
    return 20 * np.log10(np.max(np.abs(e[t >= t_ss])) / A)


def fixed_record_db(loop, freqs, A, n):
    """max |e_meas| / A over exactly n periods after the default transient, on the kernel's own
    sample path (its rotated sine), with no steady-state test."""
    from clegg.simulation import batch
    from clegg.simulation.pack import Packed
    from clegg.simulation.sinusoid import SigmaPoint, first_sample_of_period, plan
    pts = [SigmaPoint(loop, float(f), A) for f in freqs]
    prep, rec, fT, _, _ = plan(pts)
    pk = Packed([prep[id(loop)].arrays] * len(pts), amp=[A] * len(pts), fT=fT, rec_from=rec, capacity=n)
    batch.advance(pk, np.arange(len(pts)), first_sample_of_period(rec + n, fT))
    return 20 * np.log10(pk.stats[:, :n, 1].max(axis=1) / A)


def test_skipped_resets_need_a_subharmonic_steady_state():
    """147.38 Hz, TR - 1 f_c: resets are skipped on some periods (1.75 per period), so a
    3-period window gives 2.91 dB and looks converged; an independent simulator and a
    200-period run give 6.61 dB."""
    loop = mass(time_regularization=clegg.TimeRegularization(RHO_942))
    ps = clegg.pseudo_sensitivity(loop, [147.38], 1e-3)
    assert ps.converged[0], ps.reasons
    assert ps.s_meas_db[0] == pytest.approx(6.61, abs=0.1)
    assert 1.6 < ps.resets_per_period[0] < 1.9
    assert ps.s_meas_db[0] == pytest.approx(long_run_db(loop, 147.38, 1e-3, ps.t_ss[0]), abs=0.1)
    # the spread of per-period maxima is reported beside the maximum: here 2.7 .. 6.6 dB
    lo, med, hi = ps.s_meas_band_db[0]
    assert lo < med < hi <= ps.s_meas_db[0] + 1e-9 and hi - lo > 3


@pytest.mark.parametrize("make, A, freqs", [
    (mass, 1e-3, [3.0, 17.0, 52.0, 79.4, 118.0, 147.38, 230.0, 600.0]),
    (stage, 30e-6, [2.0, 14.0, 60.0, 142.5, 290.0, 700.0]),
])
@pytest.mark.parametrize("k", [0.0, 1.0, 2.5, 5.0])
def test_deterministic_loops_equal_a_200_period_run(make, A, freqs, k):
    """Ideal sensor: the default result equals a 200-period run to 0.1 dB (observed <= 0.07 dB
    over the paper's grids) and is converged."""
    tr = None if k == 0 else clegg.TimeRegularization.from_crossover(150.0, k)
    loop = make(time_regularization=tr)
    ps = clegg.pseudo_sensitivity(loop, freqs, A)
    assert ps.converged.all(), ps.reasons
    for f, t_ss, got in zip(freqs, ps.t_ss, ps.s_meas_db):
        assert got == pytest.approx(long_run_db(loop, f, A, t_ss), abs=0.1), f


@pytest.mark.parametrize("loop, A, freqs", [
    (mass(sensor=MASS_Q), 1e-3, [4.3, 16.7, 30.0, 80.0]),
    (mass(sensor=MASS_Q, time_regularization=clegg.TimeRegularization.from_crossover(150.0, 2.5)), 1e-3,
     [4.3, 7.7, 16.7]),
    (stage(sensor=clegg.Sensor(clegg.Quantizer(q=80e-9))), 30e-6, [2.9, 7.0, 10.0]),
    (stage(sensor=clegg.Sensor(clegg.Quantizer(q=10e-9)), time_regularization=clegg.TimeRegularization.from_crossover(
        150.0, 1.0)), 30e-6, [1.7, 2.9]),
])
def test_quantized_loops_within_half_a_db_of_a_200_period_run(loop, A, freqs):
    """Quantized: the steady state is a distribution with rare excursions 0.5-2 dB above its
    95 % quantile, so the record is at least 200 periods.

    Against the same sample path (the kernel's sine, a fixed 200-period record): never below
    it, and where converged at most 0.5 dB above (a longer record sees more). Against simulate()
    with a numpy sine -- a reference differing by round-off, which a quantized loop turns into
    another sample path of the same distribution -- within 0.5 dB where converged."""
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", clegg.ConvergenceWarning)
        ps = clegg.pseudo_sensitivity(loop, freqs, A)
    same_path = fixed_record_db(loop, freqs, A, 200)
    for i, f in enumerate(freqs):
        assert ps.s_meas_db[i] >= same_path[i] - 1e-9, f
        assert ps.n_periods[i] >= 200
        if ps.converged[i]:
            assert ps.s_meas_db[i] <= same_path[i] + 0.5, f
            assert ps.s_meas_db[i] == pytest.approx(long_run_db(loop, f, A, ps.t_ss[i]), abs=0.5), f
        else:
            assert "still growing" in ps.reasons[i]


def test_unconverged_points_say_so_and_warn():
    loop = mass(sensor=MASS_Q)
    short = clegg.SteadyState(min_periods=20, min_periods_stochastic=20, window=4, max_periods=24)
    with pytest.warns(clegg.ConvergenceWarning, match="steady state"):
        ps = clegg.pseudo_sensitivity(loop, np.logspace(0.3, 1.5, 8), 1e-3, steady=short)
    assert not ps.converged.all()
    assert all(r for r, c in zip(ps.reasons, ps.converged) if not c)


def test_assess_synthetic_sequences():
    opts = clegg.SteadyState(min_periods=20, min_periods_stochastic=20, window=8, max_periods=400)
    rng = np.random.default_rng(0)
    # a period-4 steady state (TR skipping resets): converged, value = its maximum, period 4
    y = np.tile([1.0, 0.7, 2.0, 0.9], 20)
    a = assess(y, opts, periodic=True)
    assert a.converged and a.value == 2.0 and a.period == 4
    # a decaying transient on top of it: not converged until it has decayed below tol
    yd = y * (1 + 0.5 * np.exp(-np.arange(y.size) / 40.0))
    a = assess(yd, opts, periodic=True)
    assert not a.converged and not a.done and "no repeating steady state" in a.reason
    a = assess(np.concatenate([yd, np.tile(y, 30)]), opts, periodic=True)
    assert a.converged and a.value == pytest.approx(2.0, rel=1e-9)
    # a rare excursion late in a noisy record keeps the run going (running max still growing)
    z = 1 + 0.05 * rng.random(60)
    z[50] = 1.3
    a = assess(z, opts, periodic=False)
    assert not a.done and "still growing" in a.reason
    a = assess(np.concatenate([z, 1 + 0.05 * rng.random(60)]), opts, periodic=False)
    assert a.converged and a.value == pytest.approx(1.3)
    # an envelope that grows geometrically is a divergence, reported at once
    g = 1.2 ** np.arange(40)
    a = assess(g, opts, periodic=False)
    assert a.done and a.diverging and not a.converged
    # capped: a final answer, flagged
    a = assess(z, opts, periodic=False, capped=True)
    assert a.done and not a.converged


def test_an_unstable_sampled_loop_is_reported_not_returned_as_numbers():
    """The stage loop at fs = 400 Hz is unstable: before, S_sigma came back as 99.8 / 56.7 /
    49.8 / 46.2 dB with diverged=False."""
    loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 400.0)
    with pytest.warns(clegg.DivergenceWarning):
        ps = clegg.pseudo_sensitivity(loop, [13, 30, 66, 150], 30e-6)
    assert ps.diverged.all() and np.all(np.isnan(ps.s_meas))
    assert all("unstable" in r for r in ps.reasons)


def test_work_is_bounded_before_it_starts():
    import time
    loop = mass(sensor=MASS_Q)
    t0 = time.perf_counter()
    with pytest.raises(ValueError, match="max_steps.*1e-05 Hz|max_steps.*loop-steps"):
        clegg.pseudo_sensitivity(loop, [1e-5, 10.0], 1e-3)
    assert time.perf_counter() - t0 < 5.0  # refused from the estimate, nothing simulated
    with pytest.raises(ValueError, match="max_steps"):
        clegg.pseudo_sensitivity(loop, [10.0], 1e-3, max_steps=1000)


@pytest.mark.parametrize("threads", [-1, 0, 0.5, -2, True, "2"])
def test_threads_that_would_turn_work_off_are_refused(threads):
    with pytest.raises((TypeError, ValueError), match="threads"):
        clegg.pseudo_sensitivity(mass(), [10.0], 1e-3, threads=threads)


def test_amplitude_per_frequency():
    """An amplitude profile: S_sigma divides by the amplitude used at each frequency; the
    floor becomes a curve. Each point equals its own scalar-amplitude run exactly."""
    loop = stage(sensor=clegg.Sensor(clegg.Quantizer(q=80e-9)))
    f = np.array([2.0, 20.0, 80.0])

    def profile(fh):
        return 30e-6 / max(1.0, fh / 5.0) ** 2
    ps = clegg.pseudo_sensitivity(loop, f, profile)
    ps2 = clegg.pseudo_sensitivity(loop, f, [profile(x) for x in f])
    np.testing.assert_array_equal(ps.s_meas, ps2.s_meas)
    for i, x in enumerate(f):
        one = clegg.pseudo_sensitivity(loop, [x], profile(x))
        assert one.s_meas[0] == ps.s_meas[i]
    np.testing.assert_allclose(ps.floor_db, 20 * np.log10(80e-9 / np.array([profile(x) for x in f])))
    with pytest.raises(ValueError, match="amplitude"):
        clegg.pseudo_sensitivity(loop, f, [1e-6, 2e-6])
    with pytest.raises(ValueError, match="amplitude"):
        clegg.pseudo_sensitivity(loop, f, lambda fh: -1.0)


def test_truncating_quantizer_moves_the_true_error_floor_not_the_measured_curve():
    """A truncating encoder (mode="floor") reads y in [y_m, y_m + Q): the loop keeps the measured
    error near zero as with rounding, but the true error then reaches Q, not Q/2 (docs/notes/quantization.md)."""
    q, A = 80e-9, 30e-6
    f = [0.5, 1.0]  # low enough that the tracking error is small against Q
    rnd = clegg.pseudo_sensitivity(stage(sensor=clegg.Sensor(clegg.Quantizer(q=q))), f, A)
    trc = clegg.pseudo_sensitivity(stage(sensor=clegg.Sensor(clegg.Quantizer(q=q, mode="floor"))), f, A)
    floor = 20 * np.log10(q / A)
    # measured error: both near the floor Q/A, within 1.5 dB of each other
    np.testing.assert_allclose(trc.s_meas_db, rnd.s_meas_db, atol=1.5)
    # true error: rounding stays near Q/(2A) (floor - 6 dB), truncation near Q/A
    assert np.all(rnd.s_true_db < floor - 3) and np.all(rnd.s_true_db > floor - 8)
    assert np.all(trc.s_true_db > floor - 1.5) and np.all(trc.s_true_db < floor + 1.5)
    assert np.all(trc.s_true_db - rnd.s_true_db > 4)  # Q/A against Q/(2A): 6 dB, less the tracking error
    np.testing.assert_array_equal(clegg.quantize([0.3, 0.7, -0.3], 1.0, "floor"), [0.0, 0.0, -1.0])


# ---------------------------------------------------------------- bad inputs
BAD_INPUTS = [
    ("SteadyState max_periods 2**62", lambda: clegg.SteadyState(max_periods=2**62), ValueError,
     "max_periods must be <= 1000000"),
    ("SteadyState window above max_periods", lambda: clegg.SteadyState(window=401), ValueError,
     "window must be <= max_periods = 400"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_case(call, exc, match):
    refuses(call, exc, match)
