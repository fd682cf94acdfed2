
import control
import numpy as np
import pytest
from bad_input_cases import STAGE_C, STAGE_P, refuses, stage

import clegg
from clegg import systems
from clegg.simulation.reference import reference_simulate

Q_MASS = 5000e-6 / 2**9


def mass_loop(**kw):
    kw.setdefault("sensor", clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    return clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3, **kw)


def test_quantizer_rounds_half_up():
    q = clegg.Quantizer(q=1.0)
    np.testing.assert_array_equal(q([0.5, -0.5, 2.5, -2.5, 0.49, 1.51]), [1, 0, 3, -2, 0, 2])
    assert clegg.Quantizer(full_scale=5000e-6, bits=9).q == pytest.approx(9.765625e-6)
    np.testing.assert_array_equal(clegg.quantize([0.3, -0.7], 0.0), [0.3, -0.7])


def test_linear_loop_s_sigma_equals_discrete_sensitivity():
    """A_rho = I: S_sigma equals |S| of the ZOH/Tustin loop from python-control."""
    C = systems.stage_controller(gamma=1.0)
    loop = clegg.Loop(systems.stage_plant(), C, 10e3)
    f = np.logspace(0, np.log10(200.0), 12)  # >= 50 samples per period
    ps = clegg.pseudo_sensitivity(loop, f, 30e-6)
    T = loop.T
    Pd = control.c2d(control.ss(systems.stage_plant()), T, "zoh")
    Cd = control.c2d(C.base_linear(), T, "tustin")
    S = control.feedback(1, Pd * Cd)
    ref_db = 20 * np.log10(np.abs(S(np.exp(1j * 2 * np.pi * f * T))))
    # 0.05 dB: the sampled maximum of a sinusoid with >= 50 samples/period is within
    # cos(pi/50) = -0.017 dB of its peak; the rest is the transient decay (< 1e-3 dB).
    np.testing.assert_allclose(ps.s_meas_db, ref_db, atol=0.05)
    assert np.all(ps.converged)
    assert np.all(ps.resets_per_period == 2)  # a linear error crosses zero twice per period


def test_kernel_matches_python_control_reference_sample_for_sample():
    loop = mass_loop(time_regularization=clegg.TimeRegularization(1e-3))
    t = np.arange(3000) / loop.fs
    r = 1e-3 * np.sin(2 * np.pi * 10 * t)
    res = clegg.simulate(loop, t, r)
    y, ym, u, rs = reference_simulate(loop, t, r)
    # 1e-9 relative to the signal scale: both are the same recursion in floating point,
    # so they agree to round-off unless a reset decision differs (which would be O(1)).
    assert np.max(np.abs(res.y - y)) <= 1e-9 * 1e-3
    assert np.max(np.abs(res.u - u)) <= 1e-9 * np.max(np.abs(u))
    np.testing.assert_array_equal(res.y_meas, ym)
    np.testing.assert_array_equal(np.isin(t, res.reset_times), rs)
    assert res.n_resets > 10


@pytest.mark.parametrize("el", [clegg.gfore(100.0, 0.0), clegg.cglp(160, 172, 9420, 0.5),
                                clegg.gsore(200.0, 0.5, -0.3), clegg.pi_ci(1.0, 0.01, 0.5)])
def test_open_loop_continuous_first_harmonic_equals_sidf(el):
    w, npp = 300.0, 4000
    per = 2 * np.pi / w
    h = per / npp
    # grid offset by h/2 so that the resets (at multiples of pi/w) fall mid-step:
    # the trapezoid rule is then second order across the jumps.
    t = (np.arange(6 * npp) + 0.5) * h
    o = clegg.simulate_open_loop(el, t, np.sin(w * t))
    tt, uu = t[-npp - 1:], o.u[-npp - 1:]
    H = 1j * (2 / per) * np.trapezoid(uu * np.exp(-1j * w * tt), tt)
    assert abs(H - clegg.sidf(el, w)[0]) <= 1e-4 * abs(H)
    np.testing.assert_allclose(np.diff(o.reset_times), np.pi / w, rtol=1e-8)


def test_sampled_converges_to_continuous_as_fs_grows():
    base = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3)
    errs = []
    for fs in (2e3, 1e4, 5e4, 2e5):
        lp = base.with_(fs=fs)
        t = np.arange(int(0.1 * fs)) / fs
        r = 30e-6 * np.sin(2 * np.pi * 20 * t)
        a, b = clegg.simulate(lp, t, r), clegg.simulate(lp, t, r, mode="continuous")
        errs.append(np.max(np.abs(a.e_true - b.e_true)) / 30e-6)
    assert all(e2 < e1 / 3 for e1, e2 in zip(errs, errs[1:])), errs
    assert errs[-1] < 1e-3


def test_time_regularization_spaces_resets():
    rho = 2.2e-3
    loop = mass_loop(time_regularization=clegg.TimeRegularization(rho))
    t = np.arange(20000) / loop.fs
    res = clegg.simulate(loop, t, 1e-3 * np.sin(2 * np.pi * 8 * t))
    assert res.n_resets > 5
    assert np.min(np.diff(res.reset_times)) > rho


def test_long_hold_drops_resets_per_period():
    base = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3)
    f = np.array([200.0, 300.0])
    nominal = clegg.pseudo_sensitivity(base, f, 30e-6)
    # hold longer than half the period: at most one reset per period
    held = clegg.pseudo_sensitivity(base.with_(time_regularization=clegg.TimeRegularization(0.6 / f.min())), f, 30e-6)
    assert np.all(nominal.resets_per_period >= 2)
    assert np.all(held.resets_per_period <= 1)


def test_zero_samples_neither_trigger_nor_double_count():
    # plant whose output is identically zero, so e = r exactly
    plant = control.ss([[-1.0]], [[0.0]], [[1.0]], [[0.0]])
    loop = clegg.Loop(plant, clegg.clegg_integrator(), 1000.0)
    r = np.array([1, 0, 0, 1, 0, -1, 0, 0, -1, 0, 1, 0.0, 0, 0])
    t = np.arange(r.size) / 1000.0
    res = clegg.simulate(loop, t, r)
    np.testing.assert_allclose(res.reset_times * 1000, [5, 10])


def test_same_seed_same_numbers_whatever_the_batch_or_jobs():
    s = clegg.Sensor(clegg.Quantizer(q=1e-6), clegg.white_noise(2e-7, seed=7))
    loop = mass_loop(sensor=s)
    f = np.array([3.0, 20.0, 80.0, 300.0])
    a = clegg.pseudo_sensitivity(loop, f, 1e-3, threads=1)
    b = clegg.pseudo_sensitivity(loop, f, 1e-3, threads=2)
    c = [clegg.pseudo_sensitivity(loop, [x], 1e-3).s_meas[0] for x in f]
    np.testing.assert_array_equal(a.s_meas, b.s_meas)
    np.testing.assert_array_equal(a.s_meas, c)
    other = clegg.pseudo_sensitivity(mass_loop(sensor=clegg.Sensor(clegg.Quantizer(q=1e-6),
                                                                   clegg.white_noise(2e-7, seed=8))), f, 1e-3)
    assert not np.array_equal(a.s_meas, other.s_meas)


def test_noise_statistics():
    plant = control.ss([[-1.0]], [[0.0]], [[1.0]], [[0.0]])
    for noise, std in ((clegg.white_noise(0.5, 3), 0.5), (clegg.uniform_noise(0.5, 3), 0.5 / np.sqrt(3))):
        loop = clegg.Loop(plant, clegg.clegg_integrator(), 1000.0, clegg.Sensor(noise=noise))
        res = clegg.simulate(loop, np.arange(200000) / 1000.0, 0.0)
        n = res.y_meas
        # 200k samples: the standard error of the std estimate is ~0.2 %, of the mean ~0.002
        assert np.std(n) == pytest.approx(std, rel=0.01)
        assert abs(np.mean(n)) < 0.01
        if noise.kind == "uniform":
            assert np.max(np.abs(n)) <= 0.5


def test_quantization_floor_and_bump_on_mass_loop():
    f = np.array([0.5, 3.0])
    ideal = clegg.pseudo_sensitivity(mass_loop(sensor=None), f, 1e-3)
    quant = clegg.pseudo_sensitivity(mass_loop(), f, 1e-3)
    floor = 20 * np.log10(Q_MASS / 1e-3)
    assert quant.floor_db == pytest.approx(floor)
    # lowest frequency: the error is set by the quantizer, within 1 dB of the floor (at most Q/2 above)
    assert abs(quant.s_meas_db[0] - floor) < 1.0
    assert quant.s_meas_db[1] > ideal.s_meas_db[1] + 10
    assert quant.resets_per_period[1] > 4 * ideal.resets_per_period[1]


def test_divergence_is_reported():
    loop = clegg.Loop(systems.stage_plant(), systems.stage_controller().scaled(200.0), 10e3)
    t = np.arange(5000) / loop.fs
    with pytest.warns(clegg.DivergenceWarning, match="diverged"):
        res = clegg.simulate(loop, t, 30e-6 * np.sin(2 * np.pi * 10 * t))
    assert res.diverged and res.diverged_at > 0
    assert np.all(np.isnan(res.y[t >= res.diverged_at]))
    # S_sigma of an unstable loop: reported per point as diverged (NaN), with a warning that
    # names the unstable sampled base-linear loop -- never an exception that aborts a sweep
    with pytest.warns(clegg.DivergenceWarning, match="base-linear loop unstable"):
        ps = clegg.pseudo_sensitivity(loop, [10.0, 50.0], 30e-6)
    assert ps.diverged.all() and np.all(np.isnan(ps.s_meas)) and ps.peak_db == np.inf
    assert "unstable" in ps.reasons[0]


def test_error_cpsd_reaches_variance():
    s = clegg.Sensor(noise=clegg.uniform_noise(700e-9, seed=1))
    loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3, s)
    c = clegg.error_cpsd(loop, 2.0)
    res = clegg.simulate(loop, np.arange(int(loop.fs * (2.0 + loop.settling_time()) + 1)) / loop.fs, 0.0)
    e = res.e_meas[-int(2.0 * loop.fs):]
    # Parseval: the integral of the Welch PSD equals the variance to a few percent
    assert c.cpsd[-1] == pytest.approx(np.var(e), rel=0.05)
    assert np.all(np.diff(c.cpsd) >= 0)


@pytest.mark.parametrize("call, arg", [
    (lambda: clegg.Loop(systems.mass_plant(), systems.mass_controller(), 0.0), "fs"),
    (lambda: clegg.Quantizer(full_scale=1.0, bits=0), "bits"),
    (lambda: clegg.Quantizer(q=-1.0), "q"),
    (lambda: clegg.TimeRegularization(-1e-3), "rho"),
    (lambda: clegg.TimeRegularization.from_crossover(0.0), "fc_hz"),
    (lambda: clegg.pseudo_sensitivity(mass_loop(), [6000.0], 1e-3), "Nyquist"),
    (lambda: clegg.pseudo_sensitivity(mass_loop(), [10.0], 0.0), "amplitude"),
    (lambda: clegg.pseudo_sensitivity(mass_loop(), [-1.0], 1e-3), "freqs_hz"),
    (lambda: clegg.Loop(control.tf([1, 1], [1, 2]), systems.mass_controller(), 1e3), "strictly proper"),
    (lambda: clegg.Loop(systems.mass_plant(), systems.mass_controller(), 1e3, delay=2), "delay"),
    (lambda: clegg.Loop(systems.mass_plant(), systems.mass_controller(), 1e3, reset_coordinates="x"),
     "reset_coordinates"),
    (lambda: clegg.simulate(mass_loop(), np.arange(10) / 5e3, 0.0), "sample grid"),
    (lambda: clegg.simulate(mass_loop(), np.arange(10) / 1e4, 0.0, mode="continuous"), "quantizer"),
    (lambda: clegg.simulate(mass_loop(), np.arange(10) / 1e4, np.zeros(3)), "r must"),
    (lambda: clegg.white_noise(-1.0), "level"),
])
def test_bad_input(call, arg):
    with pytest.raises((ValueError, TypeError), match=arg):
        call()


def test_generated_kernel_for_other_orders_matches_reference():
    """Other orders than the paper's: a 3-state plant with a 6-state controller (CgLp2 behind a
    PID) against the python-control reference, through whichever kernel simulate chooses for
    them (the generic one unless their unrolled kernel is compiled; both give the same numbers
    bit for bit, test_kernel.py)."""
    plant = systems.stage_plant() * control.tf([1.0], [1 / 5000.0, 1.0])
    ctrl = clegg.ResetController(clegg.cglp2(700.0, 0.7, 800.0, 9000.0, 0.2), post=systems.stage_controller().post)
    loop = clegg.Loop(plant, ctrl, 10e3, clegg.Sensor(clegg.Quantizer(q=1e-7)),
                      time_regularization=clegg.TimeRegularization(5e-4))
    t = np.arange(4000) / loop.fs
    r = 30e-6 * np.sin(2 * np.pi * 20 * t)
    res = clegg.simulate(loop, t, r)
    y, ym, u, rs = reference_simulate(loop, t, r)
    assert loop.controller.realization().nstates == 6 and loop.plant.nstates == 3
    assert np.max(np.abs(res.y - y)) <= 1e-9 * 30e-6
    np.testing.assert_array_equal(np.isin(t, res.reset_times), rs)
    assert res.n_resets > 4


def test_subpackage_is_importable_beside_the_simulate_function():
    import importlib
    assert callable(clegg.simulate)
    assert callable(importlib.import_module("clegg.simulation.scalar").run_batch)


def test_resetting_the_physical_state_chatters_on_the_mass_loop():
    """docs/notes/sampled-data.md: at 10 kHz resetting the Tustin state converges, while resetting the
    continuous (physical) state with the trapezoidal update chatters. Measured: with the 9-bit
    quantizer at 5 Hz the error exceeds the 1 mm reference (~400x the Tustin-state error); with an
    ideal sensor at 10 Hz it is ~100x larger. 30x leaves margin on both."""
    t = np.arange(20000) / 1e4
    late = t > 1.0
    for sensor, f in ((clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)), 5.0), (None, 10.0)):
        r = 1e-3 * np.sin(2 * np.pi * f * t)
        tus = clegg.simulate(mass_loop(sensor=sensor), t, r)
        phy = clegg.simulate(mass_loop(sensor=sensor, reset_coordinates="physical"), t, r)
        assert np.max(np.abs(phy.e_true[late])) > 30 * np.max(np.abs(tus.e_true[late]))
        assert phy.reset_coordinates == "physical" and tus.reset_coordinates == "tustin"


@pytest.mark.parametrize("m", [1, 2, 3, 5, 6, 7])
def test_hold_of_exactly_m_samples_allows_a_reset_after_m_plus_1(m):
    """docs/notes/sampled-data.md (the hold in samples): rho = m T allows a reset after m + 1
    samples, never after m, whatever the round-off of rho * fs (3e-4 * 1e4 = 2.9999999999999996);
    the python-control reference uses the same integer."""
    rho = float(f"{m}e-4")  # 3e-4 and 6e-4 are just below m T in floating point
    assert clegg.hold_samples(rho, 10e3) == m
    assert clegg.hold_samples(rho * (1 + 1e-12), 10e3) == m
    assert clegg.hold_samples(rho * (1 - 1e-12), 10e3) == m
    assert clegg.hold_samples((m + 0.5) * 1e-4, 10e3) == m
    loop = mass_loop(time_regularization=clegg.TimeRegularization(rho))
    t = np.arange(6000) / loop.fs
    r = 1e-3 * np.sin(2 * np.pi * 10 * t)
    res = clegg.simulate(loop, t, r)
    k = np.flatnonzero(np.isin(t, res.reset_times))
    gaps = np.diff(k)
    assert gaps.min() == m + 1  # the quantized loop re-crosses at once: the hold is what limits it
    _, _, _, rs = reference_simulate(loop, t, r)
    np.testing.assert_array_equal(np.flatnonzero(rs), k)


def test_hold_samples_bad_input():
    with pytest.raises(ValueError, match="rho"):
        clegg.hold_samples(-1e-3, 1e4)
    with pytest.raises(ValueError, match="fs"):
        clegg.hold_samples(1e-3, 0.0)
    with pytest.raises(TypeError, match="delay"):
        clegg.Loop(systems.mass_plant(), systems.mass_controller(), 1e4, delay=True)


def test_decimated_traces_and_the_memory_budget():
    """decimate=N keeps every N-th sample of identical traces and the exact reset instants; a
    run above max_bytes is refused with the estimate before anything is allocated."""
    loop = mass_loop(time_regularization=clegg.TimeRegularization(7e-4))
    t = np.arange(20000) / loop.fs
    r = 1e-3 * np.sin(2 * np.pi * 10 * t)
    full = clegg.simulate(loop, t, r)
    dec = clegg.simulate(loop, t, r, decimate=7)
    np.testing.assert_array_equal(dec.y, full.y[::7])
    np.testing.assert_array_equal(dec.u, full.u[::7])
    np.testing.assert_array_equal(dec.e_meas, full.e_meas[::7])
    np.testing.assert_array_equal(dec.reset_times, full.reset_times)
    assert dec.decimate == 7 and dec.t.size == dec.y.size
    with pytest.raises(ValueError, match="max_bytes.*GB"):
        clegg.simulate(loop, np.arange(10**5) / loop.fs, 0.0, max_bytes=1e6)
    with pytest.raises(ValueError, match="decimate"):
        clegg.simulate(loop, t, r, decimate=0)


# ---------------------------------------------------------------- bad inputs
BAD_INPUTS = [
    ("simulate t complex", lambda: clegg.simulate(stage(), np.arange(10) / 1e4 + 0j, 1e-6), TypeError,
     "t must be times in s .*complex"),
    ("simulate t [True, ...]", lambda: clegg.simulate(stage(), [True] + [k / 1e4 for k in range(1, 10)], 1e-6),
     TypeError, "t must be .*boolean entry True"),
    ("simulate t decreasing", lambda: clegg.simulate(stage(), [0.0, 2e-4, 1e-4], 1e-6), ValueError,
     r"t must be an increasing .*t\[1\] = 0.0002 followed by 0.0001"),
    ("simulate r complex array", lambda: clegg.simulate(stage(), np.arange(10) / 1e4, np.full(10, 1e-6) + 1j),
     TypeError, "r must be real numbers .*complex"),
    ("simulate r bool array", lambda: clegg.simulate(stage(), np.arange(10) / 1e4, np.ones(10, bool)), TypeError,
     "r must be .*booleans"),
    ("simulate r callable returning complex", lambda: clegg.simulate(stage(), np.arange(10) / 1e4, lambda t: t + 1j),
     TypeError, r"r\(t\) must be real numbers .*complex"),
    ("simulate d None entries", lambda: clegg.simulate(stage(), np.arange(3) / 1e4, 1e-6, d=[0.0, None, 0.0]),
     TypeError, "d must be .*entry None"),
    ("simulate r nan", lambda: clegg.simulate(stage(), np.arange(3) / 1e4, [0.0, np.nan, 0.0]), ValueError,
     r"r must be finite, got \[nan\] \(at index 1\)"),
    ("simulate decimate 2**70", lambda: clegg.simulate(stage(), np.arange(10) / 1e4, 1e-6, decimate=2**70),
     ValueError, "decimate must be <= 10"),
    ("simulate_open_loop e complex",
     lambda: clegg.simulate_open_loop(clegg.clegg_integrator(), np.linspace(0, 1, 11), np.ones(11) + 1j),
     TypeError,
     "e must be .*complex"),
    ("simulate r = 1e300", lambda: clegg.simulate(stage(), np.arange(10) / 1e4, 1e300), ValueError,
     r"r: magnitudes up to 1e\+300 are more than this loop's arithmetic carries"),
    ("simulate d = 1e300", lambda: clegg.simulate(stage(), np.arange(10) / 1e4, 0.0, d=1e300), ValueError,
     r"d: magnitudes up to 1e\+300"),
    ("simulate continuous r = 1e300", lambda: clegg.simulate(stage(), np.arange(10) / 1e4, 1e300, mode="continuous"),
     ValueError, r"r: magnitudes up to 1e\+300 are more than the continuous loop's arithmetic carries"),
    ("simulate q too small for r", lambda: clegg.simulate(stage().with_(sensor=clegg.Sensor(clegg.Quantizer(q=1e-299))),
                                                          np.arange(10) / 1e4, 1.0), ValueError,
     r"q = 1e-299 is too small for signals up to 1 \(r\)"),
    ("controller scaled 1e300",
     lambda: clegg.simulate(clegg.Loop(STAGE_P(), STAGE_C().scaled(1e300), 10e3), np.arange(10) / 1e4, 1e-6),
     ValueError,
     r"controller: its matrices discretized at fs = 10000 Hz reach 3.9.e\+302, more than 1e\+100"),
    ("plant gain 1e300", lambda: clegg.ControllerStepper(clegg.Loop(([1e300], [1.0, 0.7413, 243.3]), STAGE_C(), 10e3)),
     ValueError, r"plant: its matrices discretized .* reach 1e\+300"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_case(call, exc, match):
    refuses(call, exc, match)


def test_divergence_threshold_is_named():
    from clegg.simulation import DIVERGENCE_FACTOR, MIN_SIGNAL_SCALE, divergence_threshold
    assert divergence_threshold(np.array([0.0, -2.0]), q=0.5) == DIVERGENCE_FACTOR * 2.0
    assert divergence_threshold(np.zeros(3)) == DIVERGENCE_FACTOR * MIN_SIGNAL_SCALE
