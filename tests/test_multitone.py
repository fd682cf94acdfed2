"""Multitone sensitivity and set-point references against independent oracles."""
from __future__ import annotations

import warnings

import control
import numpy as np
import pytest

import clegg
from clegg import systems
from clegg.simulation.multitone import combination_label, common_period, schroeder_phases, tone_table
from clegg.simulation.periodic import PeriodicRun, run_periodic

FS = 10e3


def _linear_loop(delay=1):
    """The stage plant with a linear PID (the stage controller's linear part, no reset)."""
    C = clegg.pid(16.41, 94.25, 529.2, 1679.0) * control.tf([1.0], [1 / 9420.0, 1.0])
    return clegg.Loop(systems.stage_plant(), C, FS, delay=delay), C


def _sampled_sensitivity(loop, C, freqs_hz):
    """Oracle: python-control's sensitivity of the sampled loop, ZOH plant and Tustin controller
    (the loop's discretization), ``1 / (1 + z^-delay C_d P_d)`` at ``z = e^{j w T}``."""
    T = 1 / loop.fs
    L = control.c2d(loop.plant, T, "zoh") * control.c2d(C, T, "tustin")
    if loop.delay:
        L = L * control.tf([1.0], [1.0, 0.0], T)
    S = control.feedback(control.tf([1.0], [1.0], T), L)
    return np.array([S(z) for z in np.exp(2j * np.pi * np.asarray(freqs_hz) * T)])


# ----------------------------------------------------------------------------- the common period
def test_common_period_is_the_smallest_grid_of_whole_cycles():
    assert common_period([10.0, 25.0], FS) == (2000, pytest.approx([2, 5]))
    N, n = common_period([30.0], FS)             # 3 cycles in 1000 samples: 333.3 samples per cycle
    assert (N, n.tolist()) == (1000, [3])
    N, n = common_period([10.0 * (1 + 1e-12), 30.0], FS)   # snapped within SNAP_RTOL
    assert (N, n.tolist()) == (1000, [1, 3])
    # every tone completes whole cycles in N samples: the sampled sum repeats exactly
    N, n = common_period([17.0, 41.0, 130.0], FS)
    table = tone_table(N, n, [1.0, 0.5, 0.25], [0.0, 1.0, 2.0])
    t = np.arange(2 * N) / FS
    r = sum(a * np.sin(2 * np.pi * f * t + p) for f, a, p in zip([17.0, 41.0, 130.0], [1.0, 0.5, 0.25],
                                                                   [0.0, 1.0, 2.0]))
    np.testing.assert_allclose(np.tile(table, 2), r, atol=1e-12)   # round-off of the phases only


def test_common_period_refuses_tones_without_one():
    with pytest.raises(ValueError, match=r"freqs_hz: .*no period of at most max_period_samples"):
        common_period([10.0 * np.sqrt(2)], FS)
    with pytest.raises(ValueError, match="no common period of at most max_period_samples = 1000"):
        common_period([10.0, 25.0], FS, max_period_samples=1000)
    with pytest.raises(ValueError, match="distinct"):
        common_period([10.0, 10.0], FS)
    with pytest.raises(ValueError, match="Nyquist"):
        common_period([10.0, 6e3], FS)


def test_schroeder_phases_and_labels():
    # equal amplitudes: -pi k (k - 1) / K (Schroeder 1970)
    np.testing.assert_allclose(schroeder_phases(np.ones(4)), [-np.pi * k * (k - 1) / 4 for k in range(1, 5)],
                               atol=1e-15)
    assert combination_label((2, -1)) == "2f1-f2"
    assert combination_label((-1, 0, 1)) == "f3-f1"
    assert combination_label((0, 3)) == "3f2"


# ----------------------------------------------------------------------------- a linear loop
def test_linear_loop_gives_the_sampled_sensitivity_at_every_tone():
    """Oracle: python-control. The sampled linear loop maps a sampled sinusoid to
    ``S(e^{j w T})`` times it exactly, so the only difference is the transient left when the
    record starts: the steady-state test passes only once the per-period maxima repeat to
    ``repeating_tol`` (1e-6), which bounds it (3e-8 measured); 1e-6 relative is that bound."""
    loop, C = _linear_loop(delay=1)
    f, A = [10.0, 30.0, 170.0], [10e-6, 5e-6, 2e-6]
    m = clegg.multitone_sensitivity(loop, f, A)
    S = _sampled_sensitivity(loop, C, f)
    np.testing.assert_allclose(m.s_tone, S, rtol=1e-6)
    np.testing.assert_allclose(m.s_single, S, rtol=1e-6)
    # superposition holds: no defect (the two runs' transients differ, each below 1e-6 relative)
    assert np.all(np.abs(m.defect_db) < 1e-4)
    # no intermodulation: every other line is round-off (1e-16 of the signal measured)
    other = np.delete(np.abs(m.lines), m.harmonics)
    assert np.max(other) < 1e-10 * max(A)
    assert m.resets_per_period == 0 and m.converged and not m.diverged
    assert np.all(m.converged_single)


# ----------------------------------------------------------------------------- one tone of a reset loop
def test_one_tone_equals_the_single_sine_path_and_pseudo_sensitivity():
    """Oracle: ``pseudo_sensitivity`` (its kernels' sinusoid) at the same frequency. The one-tone
    table and the kernels' sinusoid differ by round-off (1e-16 relative), the steady-state
    record is the same (the common period is the tone's period, 100 samples), so the values
    agree far below any physical difference: 1e-9 relative."""
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), FS)
    m = clegg.multitone_sensitivity(loop, [100.0], 1e-3)
    ps = clegg.pseudo_sensitivity(loop, [100.0], 1e-3)
    np.testing.assert_allclose(m.s_tone, m.s_single, rtol=1e-9)
    np.testing.assert_allclose(m.e_max / m.r_max, ps.s_meas[0], rtol=1e-9)
    np.testing.assert_allclose(m.sigma_single, ps.s_meas, rtol=1e-9)
    assert m.resets_per_period == pytest.approx(ps.resets_per_period[0], rel=1e-12)
    assert abs(m.defect_db[0]) < 1e-6
    # a reset loop has harmonics: the third is the largest other line
    assert m.products(1)[0]["label"] == "3f1"


def test_one_tone_first_harmonic_is_the_exact_orbit():
    """Oracle: ``closed_loop_hosidf`` (the exact two-reset periodic orbit in continuous time),
    where the orbit is the loop's. The sampled loop differs by O(T) (ZOH and Tustin): 0.69 dB at
    10 kHz, 0.07 dB at 100 kHz (measured at 200 Hz); 0.15 dB at 100 kHz, and 1.5 degrees."""
    fs = 100e3
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), fs)
    f = [200.0, 250.0]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        cl = clegg.closed_loop_hosidf(loop, f, method="orbit")
    assert np.all(cl.valid)
    for k, fk in enumerate(f):
        m = clegg.multitone_sensitivity(loop, [fk], 1e-3)
        assert abs(m.s_tone_db[0] - 20 * np.log10(abs(cl.s_z1[k]))) < 0.15
        assert abs(np.angle(m.s_tone[0] / cl.s_z1[k], deg=True)) < 1.5
        assert m.resets_per_period == pytest.approx(2.0)


def test_recorded_window_is_the_one_long_run():
    """Oracle: ``clegg.simulate`` of one uninterrupted run from rest to the end of the recorded
    window. The recorded window continues the run with its sample index counted from 0; the
    kernels read it only through the (periodic) reference and the hold test, so the traces are
    the same (bit for bit: every kernel path computes the same numbers)."""
    tr = clegg.TimeRegularization.from_crossover(150.0, 2.5)
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), FS, time_regularization=tr)
    N, n = common_period([50.0, 120.0], FS)
    table = tone_table(N, n, [1e-3, 0.5e-3], schroeder_phases([1e-3, 0.5e-3]))
    runs = [PeriodicRun(loop, FS / N, float(np.max(np.abs(table))), N, table, 2),
            PeriodicRun(loop, 120.0, 0.5e-3, N // int(np.gcd(12, N)), None, 2)]
    out = run_periodic(runs, clegg.SteadyState(), max_steps=1e10)
    for run, o in zip(runs, out):
        k0, w = o["k_window"], o["window"]
        assert k0 % run.period_samples == 0 and w % run.period_samples == 0
        t = np.arange(k0 + w) / FS
        r = np.tile(table, -(-(k0 + w) // N))[:k0 + w] if run.table is not None else \
            run.amplitude * np.sin(2 * np.pi * run.f_stat_hz * t)
        res = clegg.simulate(loop, t, r)
        if run.table is not None:
            np.testing.assert_array_equal(o["y_meas"], res.y_meas[k0:])
        else:  # the kernels' rotation sinusoid against np.sin: round-off of the reference only
            np.testing.assert_allclose(o["y_meas"], res.y_meas[k0:], rtol=0, atol=1e-12 * run.amplitude)
        np.testing.assert_allclose(o["r"], r[k0:], rtol=0, atol=1e-12 * run.amplitude)


# ----------------------------------------------------------------------------- two tones of a reset loop
def test_two_tones_of_a_reset_loop_show_the_superposition_defect():
    """A reset loop's error for r1 + r2 is not the sum of its errors: the tones' levels move by
    2.1 and -1.2 dB (measured) against each tone alone, and intermodulation products of both
    tones appear. The single-tone runs agree with the multitone one to 1e-6 dB when the loop
    is linear (above), so a defect of 0.5 dB is the reset's."""
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), FS)
    m = clegg.multitone_sensitivity(loop, [50.0, 120.0], [1e-3, 0.5e-3])
    assert np.all(np.abs(m.defect_db) > 0.5)
    mixed = [p for p in m.products(5) if p["combination"] is not None and all(c != 0 for c in p["combination"])]
    assert mixed and mixed[0]["level_db"] > -40
    assert m.resets_per_period > 2 * 12        # more than the nominal two per period of the faster tone
    # the table, the summary, the file
    rows = m.rows()
    assert [r["freq_hz"] for r in rows] == [50.0, 120.0] and "defect_db" in rows[0]
    assert "defect" in repr(m) and "2 tones" in repr(m)


def test_result_saves_plots_and_tabulates(tmp_path):
    loop, _ = _linear_loop()
    m = clegg.multitone_sensitivity(loop, [10.0, 30.0], 10e-6, label="lin")
    back = clegg.MultitoneSensitivity.load(m.save(tmp_path / "m.npz"))
    np.testing.assert_array_equal(back.s_tone, m.s_tone)
    assert back.label == "lin" and back.products(2) == m.products(2)
    pd = pytest.importorskip("pandas")
    assert isinstance(m.to_pandas(), pd.DataFrame) and len(m.to_pandas()) == 2
    import matplotlib
    matplotlib.use("Agg")
    fig = m.plot()
    ax = fig.axes[0]
    assert "Hz" in ax.get_xlabel() and "dB" in ax.get_ylabel()


def test_not_converged_is_flagged_and_warns():
    """A quantized loop needs ``min_periods_stochastic + window`` recorded periods; capped at
    fewer, the run is flagged and warns, as S_sigma's points are."""
    loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), FS, clegg.Sensor(clegg.Quantizer(q=80e-9)))
    steady = clegg.SteadyState(min_periods_stochastic=184, max_periods=184)
    with pytest.warns(clegg.ConvergenceWarning, match="multitone_sensitivity"):
        m = clegg.multitone_sensitivity(loop, [10.0, 30.0], 10e-6, steady=steady)
    assert not m.converged and "only 184" in m.reasons[0]
    assert np.isfinite(m.s_tone_db).all()


def test_a_diverging_loop_is_flagged_and_warns():
    """The linear loop with its controller's sign flipped is unstable: NaN values, ``diverged``,
    a ``DivergenceWarning`` for the multitone run and for each tone alone."""
    loop, C = _linear_loop()
    bad = clegg.Loop(loop.plant, -1 * C, FS)
    with pytest.warns(clegg.DivergenceWarning) as rec:
        m = clegg.multitone_sensitivity(bad, [10.0, 30.0], 10e-6)
    texts = [str(w.message) for w in rec]
    assert any("multitone run diverged" in t for t in texts) and any("single-tone run" in t for t in texts)
    assert m.diverged and not m.converged and np.all(m.diverged_single)
    assert np.isnan(m.s_tone_db).all() and np.isnan(m.peak_ratio_db)
    assert "diverged at t =" in repr(m) and "largest other line" not in repr(m)


def test_bad_inputs_are_refused():
    loop, _ = _linear_loop()
    mt = clegg.multitone_sensitivity
    with pytest.raises(TypeError, match="loop must be a clegg.Loop"):
        mt("loop", [10.0], 1e-6)
    with pytest.raises(ValueError, match="amplitude"):
        mt(loop, [10.0, 30.0], [1e-6, -1e-6])
    with pytest.raises(ValueError, match=r"amplitude must have one value per frequency \(2\)"):
        mt(loop, [10.0, 30.0], [1e-6, 1e-6, 1e-6])
    with pytest.raises(ValueError, match=r"phases must have one value per tone \(2\)"):
        mt(loop, [10.0, 30.0], 1e-6, phases=[0.0])
    with pytest.raises(ValueError, match="phases must be one of"):
        mt(loop, [10.0, 30.0], 1e-6, phases="random")
    with pytest.raises(ValueError, match="no period of at most"):
        mt(loop, [10.0, 10 * np.pi], 1e-6)
    with pytest.raises(ValueError, match="window_periods"):
        mt(loop, [10.0], 1e-6, window_periods=0)
    with pytest.raises(ValueError, match="max_steps"):
        mt(loop, [10.0], 1e-6, max_steps=1000)
    with pytest.raises(ValueError, match="freqs_hz"):
        mt(loop, [], 1e-6)


# ----------------------------------------------------------------------------- set-points
@pytest.mark.parametrize("D, v, a, j", [
    (2e-3, 0.05, 2.0, 400.0),      # every limit reached
    (1e-3, 0.05, 2.0, 400.0),      # v_max not reached, a_max reached
    (1e-5, 0.05, 2.0, 400.0),      # neither: jerk phases only
    (-2e-4, 0.05, 2.0, 4000.0),    # negative direction
])
def test_point_to_point_profile_integrates_and_respects_its_limits(D, v, a, j):
    """Oracles: the analytic end distance, the limits, and the profile's own integrals
    (position = integral of velocity, velocity = of acceleration, acceleration = of jerk) by the
    trapezoidal rule on a grid of 2e5 points (its error ~ h^2 |third derivative| T: below 1e-8
    of the distance here)."""
    sp = clegg.point_to_point(D, v, a, j)
    t = np.linspace(0.0, sp.t_end * 1.2, 200_001)
    p, vel, acc, jerk = sp.evaluate(t)
    assert p[-1] == D and p[0] == 0.0 and vel[-1] == 0.0
    assert np.max(np.abs(vel)) <= v * (1 + 1e-12) and np.max(np.abs(acc)) <= a * (1 + 1e-12)
    assert np.max(np.abs(jerk)) <= j * (1 + 1e-12)
    h = t[1] - t[0]

    def integral(x):
        return np.concatenate([[0.0], np.cumsum((x[1:] + x[:-1]) * h / 2)])
    np.testing.assert_allclose(integral(vel), p, atol=1e-8 * abs(D))
    np.testing.assert_allclose(integral(acc), vel, atol=1e-6 * np.max(np.abs(vel)))
    np.testing.assert_allclose(integral(jerk), acc, atol=2 * j * h)   # jerk jumps: one step of error
    if abs(D) >= 2e-3:   # every limit reached: T = D / v + v / a + a / j (the textbook formula)
        assert sp.t_end == pytest.approx(abs(D) / v + v / a + a / j, rel=1e-12)
        assert sp.v_peak == v and sp.a_peak == a
    else:
        assert sp.v_peak < v


def test_scan_holds_its_velocity_over_its_length():
    sp = clegg.scan(-0.01, 1e-3, a_max=1.0, j_max=100.0, t_start=0.01)
    t0, t1 = sp.constant_velocity
    assert t1 - t0 == pytest.approx(0.1, rel=1e-12)
    tt = np.linspace(t0, t1, 101)
    p, vel, acc, _ = sp.evaluate(tt)
    np.testing.assert_allclose(vel, -0.01, rtol=1e-12)
    assert p[0] - p[-1] == pytest.approx(1e-3, rel=1e-9)
    assert sp.evaluate([0.0, 0.005])[0].tolist() == [0.0, 0.0]      # at rest before t_start


def test_setpoint_error_of_a_linear_loop_is_python_controls():
    """Oracle: python-control's ``forced_response`` of the sampled sensitivity (ZOH plant, Tustin
    controller) to the sampled reference. Both are exact linear recursions; they differ by
    round-off, ~1e-13 of the reference: 1e-9 of the move's distance."""
    loop, C = _linear_loop(delay=1)
    sp = clegg.point_to_point(100e-6, v_max=5e-3, a_max=0.5, j_max=200.0)
    perf = clegg.setpoint_performance(loop, sp, band=20e-9, t_after=0.3)
    T = 1 / loop.fs
    L = control.c2d(loop.plant, T, "zoh") * control.c2d(C, T, "tustin") * control.tf([1.0], [1.0, 0.0], T)
    S = control.feedback(control.tf([1.0], [1.0], T), L)
    t, r = sp.sample(loop.fs, 0.3)
    e = control.forced_response(S, T=t, U=r).outputs
    np.testing.assert_allclose(perf.e, e, rtol=0, atol=1e-9 * 100e-6)
    move = (t >= sp.t_start) & (t <= sp.t_end)
    assert perf.e_max_move == pytest.approx(np.max(np.abs(e[move])), rel=1e-6)
    assert perf.e_rms_move == pytest.approx(np.sqrt(np.mean(e[move] ** 2)), rel=1e-6)
    out = np.flatnonzero((t > sp.t_end) & (np.abs(e) > 20e-9))
    assert perf.settled and perf.settling_time == pytest.approx(t[out[-1] + 1] - sp.t_end, abs=1e-12)
    assert perf.resets_move == perf.resets_after == 0 and np.isnan(perf.n_q)


def test_setpoint_with_a_quantized_reset_loop():
    """A quantized reset loop settles to within 2 Q after the move and resets on the way."""
    loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), FS, clegg.Sensor(clegg.Quantizer(q=10e-9)))
    perf = clegg.setpoint_performance(loop, clegg.scan(5e-3, 100e-6, 0.5, 200.0), n_q=2)
    assert perf.settled and perf.band == pytest.approx(20e-9) and perf.settling_time > 0
    assert perf.resets_move + perf.resets_after > 0
    assert perf.e_max_cv <= perf.e_max_move and np.isfinite(perf.e_rms_cv)
    with pytest.warns(RuntimeWarning, match="still outside the band"):
        short = clegg.setpoint_performance(loop, clegg.point_to_point(100e-6, 5e-3, 0.5, 200.0), n_q=0.01,
                                           t_after=0.01)
    assert not short.settled and np.isnan(short.settling_time)


def test_setpoint_bad_inputs():
    loop, _ = _linear_loop()
    sp = clegg.point_to_point(1e-4, 5e-3, 0.5, 200.0)
    with pytest.raises(ValueError, match="distance must be nonzero"):
        clegg.point_to_point(0.0, 1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="v_max"):
        clegg.point_to_point(1e-3, -1.0, 1.0, 1.0)
    with pytest.raises(ValueError, match="j_max"):
        clegg.point_to_point(1e-3, 1.0, 1.0, 0.0)
    with pytest.raises(ValueError, match="velocity must be nonzero"):
        clegg.scan(0.0, 1e-3, 1.0, 1.0)
    with pytest.raises(ValueError, match="length"):
        clegg.scan(1e-3, -1e-3, 1.0, 1.0)
    with pytest.raises(ValueError, match="band: the loop's sensor has no quantizer"):
        clegg.setpoint_performance(loop, sp)
    with pytest.raises(TypeError, match="setpoint must be a clegg.SetPoint"):
        clegg.setpoint_performance(loop, (np.zeros(3), np.zeros(3)), band=1e-9)
    with pytest.raises(ValueError, match="which must be one of"):
        clegg.setpoint_performance(loop, sp, band=1e-9, which="both")


def test_setpoint_results_save_and_load(tmp_path):
    loop, _ = _linear_loop()
    perf = clegg.setpoint_performance(loop, clegg.scan(5e-3, 50e-6, 0.5, 200.0), band=20e-9, t_after=0.1)
    back = clegg.SetpointPerformance.load(perf.save(tmp_path / "p.json"))
    np.testing.assert_array_equal(back.setpoint.durations, perf.setpoint.durations)
    np.testing.assert_array_equal(back.e, perf.e)
    assert back.settling_time == perf.settling_time and back.setpoint.kind == "scan"
    import matplotlib
    matplotlib.use("Agg")
    assert "time (s)" in perf.plot().axes[0].get_xlabel()
