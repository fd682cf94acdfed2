"""Measured frequency-response (FRD) plants in the frequency-domain analyses.

Two plants not in the paper: a lagged stage ``k e^{-s tau} / (s (s + a))`` (delay by a Pade
approximant of order 3) and a non-collocated two-mass system with a lightly damped 300 Hz
resonance. Each analysis on a dense FRD of the model (``control.frd(P, omega)``) is checked
against the same analysis on the model, at a tolerance derived from the grid.

The interpolation (``clegg.lti.MeasuredResponse``) is linear in ``x = log w`` of ``f = log P``:
between samples ``h`` apart its error is ``t (1 - t) h^2 |f''| / 2 <= h^2 |f''| / 8``. For
``GRID`` (2000 log points over 4 decades) ``h = 4.6e-3``; near the crossovers of both loops
``|f''| <= 0.5`` (poles and the delay a decade or more away; ``|f''| ~ a / w`` for ``1/(s + a)``),
so ``|d log P| <= 1.3e-6`` there, i.e. 7.6e-5 deg of phase: the margins below are checked to
1e-4 deg / 1e-5 relative, and, independently, against the result's own accuracy fields.
"""
import pickle
import warnings

import control
import numpy as np
import pytest

import clegg
from clegg.lti import MeasuredResponse, ModelResponse, plant_response

_s = control.tf("s")
_num, _den = control.pade(2e-4, 3)
LAGGED = 5e4 * control.tf(_num, _den) / (_s * (_s + 2 * np.pi * 20))
_M1, _M2, _WR, _ZETA = 1.0, 0.25, 2 * np.pi * 300, 0.03
_K = _WR**2 * _M1 * _M2 / (_M1 + _M2)
_C = 2 * _ZETA * np.sqrt(_K * _M1 * _M2 / (_M1 + _M2))
TWO_MASS = (_C * _s + _K) / (_s**2 * (_M1 * _M2 * _s**2 + (_M1 + _M2) * (_C * _s + _K)))
#: 2000 log-spaced points, 1 Hz .. 10 kHz (rad/s): h = ln(1e4) / 1999 = 4.6e-3
GRID = np.geomspace(2 * np.pi, 2 * np.pi * 1e4, 2000)
PLANTS = {"lagged": (LAGGED, 100.0), "two_mass": (TWO_MASS, 30.0)}


@pytest.fixture(scope="module", params=sorted(PLANTS))
def case(request):
    P, fc = PLANTS[request.param]
    C = clegg.design_cglp_pid(P, fc, 40.0).controller
    return request.param, P, C, control.frd(P, GRID)


def _exact(P, w):
    return np.asarray(P(1j * np.asarray(w)), complex)


# ----------------------------------------------------------------------------- the response
@pytest.mark.parametrize("name", sorted(PLANTS))
@pytest.mark.parametrize("n", [2000, 200, 60])
def test_the_error_estimate_follows_the_true_interpolation_error(name, n):
    # at the midpoints (t = 1/2, the worst place) the true |d log P| against rel_error: the
    # second differences estimate f'' to O(h |f'''|), so on a grid that resolves the curvature
    # the estimate is within a factor 3 either way (measured 0.36 .. 1.0 on the lagged stage at
    # every n, 0.93 .. 1.0 on the two-mass system at n = 2000); a lightly damped resonance on a
    # coarse grid is underestimated (1.5x at n = 200, 3.3x at n = 60: its peak is not sampled)
    P = PLANTS[name][0]
    w = np.geomspace(GRID[0], GRID[-1], n)
    R = plant_response(control.frd(P, w))
    mid = np.sqrt(w[1:] * w[:-1])
    true = np.abs(np.log(R.at(mid) / _exact(P, mid)))
    est = R.rel_error(mid)
    big = true > 1e-11                         # above the round-off of the samples' logarithms
    under = {("two_mass", 200): 2.0, ("two_mass", 60): 4.0}.get((name, n), 1.1)
    assert np.all(true[big] <= under * est[big])
    assert np.all(est[big] <= 3.0 * true[big])
    assert np.all(R.rel_error(w) == 0) and np.max(true) <= 1.1 * under * R.grid_error()


def test_a_power_law_is_interpolated_exactly():
    # log P of 1/(m s^2) is linear in log w: the interpolation is exact (to round-off, 1e-13)
    m = 0.7
    w = np.geomspace(1.0, 1e4, 9)                   # one point per half decade
    R = MeasuredResponse.of(control.frd(1 / (m * _s**2), w))
    x = np.geomspace(1.0, 1e4, 1001)
    assert np.allclose(R.at(x), -1.0 / (m * x**2), rtol=1e-13, atol=0)
    assert R.grid_error() < 1e-12


def test_the_model_response_is_the_state_space_response():
    R = plant_response(LAGGED)
    assert isinstance(R, ModelResponse) and not R.measured
    assert np.allclose(R.at(GRID[:50]), _exact(LAGGED, GRID[:50]), rtol=1e-12)
    assert np.all(R.rel_error(GRID) == 0)


def test_measured_data_are_not_extrapolated():
    R = plant_response(control.frd(LAGGED, GRID))
    with pytest.raises(ValueError, match=r"omega: 1 frequencies outside the plant's measured data \(6.28319 .. "
                                         r"62831.9 rad/s = 1 .. 10000 Hz\), e.g. 100000 rad/s"):
        R.at([100.0, 1e5])
    v = R.at([1.0, 100.0, 1e5], outside="nan")
    assert np.isnan(v[0]) and np.isnan(v[2]) and np.isfinite(v[1])
    assert R.covers([2 * np.pi * 1.0, 2 * np.pi * 1e4]).all()    # the ends themselves are data


def test_measured_data_times_a_gain():
    R = plant_response(control.frd(LAGGED, GRID))
    assert np.array_equal((2.5 * R).response, 2.5 * R.response) and np.array_equal((R * 2.5).omega, R.omega)
    with pytest.raises(TypeError):
        R * "2"


def test_bad_measured_data_are_refused():
    with pytest.raises(ValueError, match="frequencies must increase strictly, got 1 rad/s after 2 rad/s"):
        MeasuredResponse([2.0, 1.0], [1.0, 1.0])
    with pytest.raises(ValueError, match=r"the response is 0 at \[2.0\] rad/s"):
        MeasuredResponse([1.0, 2.0], [1.0, 0.0])
    with pytest.raises(ValueError, match="the response has 3 values and omega 2"):
        MeasuredResponse([1.0, 2.0], [1.0, 1.0, 1.0])
    with pytest.raises(ValueError, match="at least 2 frequencies, got 1"):
        MeasuredResponse([1.0], [1.0])
    with pytest.raises(ValueError, match="plant omega"):
        MeasuredResponse([-1.0, 2.0], [1.0, 1.0])
    mimo = control.frd(np.ones((2, 1, 3)), [1.0, 2.0, 3.0])
    with pytest.raises(ValueError, match="plant must be SISO, got 2 outputs x 1 inputs"):
        clegg.loop_margins(mimo, clegg.systems.stage_controller())
    with pytest.raises(TypeError, match="plant must be a control.FrequencyResponseData, got list"):
        MeasuredResponse.of([1.0, 2.0])


# ----------------------------------------------------------------------------- analyses
def test_open_loop_and_loop_grid_on_measured_data(case):
    name, P, C, F = case
    # at the data's own frequencies nothing is interpolated: the model's values (1e-12: one
    # exp(log) round trip)
    assert np.allclose(clegg.open_loop(F, C, GRID[::7]), clegg.open_loop(P, C, GRID[::7]), rtol=1e-12, atol=0)
    assert np.array_equal(clegg.loop_grid(F, C), GRID)
    with pytest.raises(ValueError, match="outside the plant's measured data"):
        clegg.open_loop(F, C, [1.0])


def test_loop_margins_on_dense_data_match_the_model(case):
    name, P, C, F = case
    m0, m = clegg.loop_margins(P, C), clegg.loop_margins(F, C)
    # the module's tolerance (see the module notes): |d log P| <= 1.3e-6 at the crossovers
    assert m.plant_rel_error <= 1.3e-6 and m.pm_error_deg <= 7.6e-5
    assert m.fc_hz == pytest.approx(m0.fc_hz, rel=1e-5)
    assert m.pm_deg == pytest.approx(m0.pm_deg, abs=1e-4)
    assert m.gm_db == pytest.approx(m0.gm_db, abs=1e-4)
    assert m.ms == pytest.approx(m0.ms, rel=1e-5)
    # a phase crossover moves by its phase error over the phase's slope: at the two-mass system's
    # resonance (268 Hz) |d log P| is 2e-4 and the crossover moves by 3.5e-5 relative; 2x the estimate
    R = plant_response(F)
    assert np.all(np.abs(np.log(m.phase_crossovers / m0.phase_crossovers))
                  <= 2 * R.rel_error(m0.phase_crossovers) + 1e-12)
    # and within the result's own accuracy: the phase margin to pm_error_deg, the gain margin and
    # the crossover to a few plant_rel_error (a phase error also moves the phase crossover)
    assert abs(m.pm_deg - m0.pm_deg) <= m.pm_error_deg
    assert abs(np.log(m.gm / m0.gm)) <= 20 * m.plant_rel_error
    assert m.encirclements == m0.encirclements and m.rhp_poles is None and m.nyquist_stable is None
    assert "2000 frequencies, 1 .. 1e+04 Hz" in m.plant_data and m0.plant_data == "" and m0.plant_rel_error == 0
    d = m.to_dict()
    assert d["plant_rel_error"] == m.plant_rel_error and d["plant_data"] == m.plant_data


@pytest.mark.parametrize("n", [200, 60])
def test_a_coarse_grid_flags_its_accuracy(n):
    P, fc = PLANTS["lagged"]
    C = clegg.design_cglp_pid(P, fc, 40.0).controller
    m0 = clegg.loop_margins(P, C)
    R = plant_response(control.frd(P, np.geomspace(GRID[0], GRID[-1], n)))
    m = clegg.loop_margins(R, C)
    dense = plant_response(control.frd(P, GRID))
    # the stated accuracy grows as h^2 (h 10x and 34x the dense grid's: 101x and 1148x; measured
    # 100.7x and 1122x, the curvature being resolved: 10 %)
    ratio = R.grid_error() / dense.grid_error()
    assert ratio == pytest.approx(((GRID.size - 1) / (n - 1)) ** 2, rel=0.1)
    assert m.plant_data.endswith(f"at most {R.grid_error():.2g} between samples")
    assert abs(m.pm_deg - m0.pm_deg) <= m.pm_error_deg and m.pm_error_deg > 1e-3


def test_a_resonance_between_samples_is_flagged_not_counted():
    # 60 points over 4 decades step over the 300 Hz resonance's phase swing: the Nyquist count is
    # not made (a phase crossover could hide between two samples)
    P, fc = PLANTS["two_mass"]
    C = clegg.design_cglp_pid(P, fc, 40.0).controller
    R = plant_response(control.frd(P, np.geomspace(GRID[0], GRID[-1], 60)))
    assert R.max_phase_step_deg > 57.3
    m = clegg.loop_margins(R, C)
    assert m.encirclements is None and m.nyquist_stable is None
    assert clegg.loop_margins(control.frd(P, GRID), C).encirclements == 0


def test_loop_margins_need_the_crossover_in_the_data(case):
    name, P, C, F = case
    low = control.frd(P, GRID[GRID < 2 * np.pi * 5])
    with pytest.raises(ValueError, match="the data do not contain the loop's gain crossover"):
        clegg.loop_margins(low, C)
    with pytest.raises(ValueError, match="outside the plant's measured data"):
        clegg.loop_margins(F, C, omega=np.geomspace(1.0, 1e3, 50))


def test_theta_n_on_measured_data(case):
    # theta_N from the frequency-domain composition (G_1 = P T_vu / (1 + P C), G_2 = T_vx - T_ex G_1)
    # against the state-space closed loop's (C_p (jwI - A_cl)^-1 B_0): two formulas, one value, to
    # round-off of the solves (1e-6 deg: measured 1e-8 deg at 10 kHz, where G_1 and G_2 have
    # fallen by 1e-8 and the two routes lose different digits)
    name, P, C, F = case
    r0 = clegg.theta_n_test(P, C, GRID)
    r = clegg.theta_n_test(F, C)
    assert np.allclose(r.theta_n_deg, r0.theta_n_deg, atol=1e-6, rtol=0)
    if r0.verdict == "certified":            # the lagged stage
        assert r.verdict == "undecided" and r.failed_condition == "model" and "clegg.fit_tf" in r.reason
        lo, hi = r.beta_range
        assert lo <= r0.beta <= hi
    else:                                    # the two-mass system: no beta on the grid
        assert r0.failed_condition == "frequency"
        assert r.verdict == "not certified" and r.failed_condition == "frequency"
    r2 = clegg.theta_n_test(F, C, GRID[::3])
    assert np.array_equal(r2.omega, GRID[::3])


def test_closed_loop_hosidf_on_dense_data_matches_the_model(case):
    name, P, C, F = case
    f = np.array([2.0, 10.0, 30.0, 100.0, 250.0])
    with warnings.catch_warnings():
        warnings.simplefilter("error")                # all 21 harmonics lie within the data
        cl = clegg.closed_loop_hosidf(F, C, f)
    cl0 = clegg.closed_loop_hosidf(P, C, f, method="hosidf", check_orbit=False)
    # S_inf is a smooth function of the P(j n w): its relative error is a few times the largest
    # |d log P| over the harmonics (plant_rel_error, 6.4e-4 at 100 Hz on the two-mass system, whose
    # third harmonic is near the resonance; on both plants measured 1.5 to 120 times below it); 10x that
    err = 10 * cl.plant_rel_error + 1e-10
    assert np.all(np.abs(cl.s_inf / cl0.s_inf - 1) <= err)
    assert np.all(np.abs(cl.s_z - cl0.s_z) <= err[:, None] * np.abs(cl0.s_z[:, :1]))
    assert not cl.valid.any() and np.isnan(cl.error_db).all() and (cl.method_used == "hosidf").all()
    assert any("needs a model of the plant" in x for x in cl.ignored)
    assert (cl.data_harmonics == 21).all() and not cl.truncated.any()
    assert (cl0.data_harmonics == 21).all() and (cl0.plant_rel_error == 0).all()


def test_harmonics_beyond_the_data_are_flagged_and_left_out(case):
    name, P, C, F = case
    f = np.array([100.0, 600.0, 2000.0])       # 10 kHz / 600 Hz = 16.7, / 2000 Hz = 5: n <= 15 and 5
    with pytest.warns(clegg.PredictionWarning, match=r"harmonics above the plant's measured data \(10000 Hz\) "
                                                     r"at 600, 2000 Hz \(2 points\)"):
        cl = clegg.closed_loop_hosidf(F, C, f)
    assert cl.data_harmonics.tolist() == [21, 15, 5] and cl.truncated.tolist() == [False, True, True]
    assert np.all(cl.s_z[1, 8:] == 0) and np.all(cl.s_z[2, 3:] == 0)
    # left out = the model's prediction with those harmonics only (same arithmetic, 1e-9 relative)
    for i, n in ((1, 15), (2, 5)):
        ref = clegg.closed_loop_hosidf(P, C, f[i:i + 1], n_harmonics=n, method="hosidf", check_orbit=False)
        assert cl.s_inf[i] == pytest.approx(ref.s_inf[0], rel=1e-9 + 10 * cl.plant_rel_error[i])


def test_closed_loop_hosidf_refuses_what_the_data_cannot_give(case):
    name, P, C, F = case
    with pytest.raises(ValueError, match=r"freqs_hz: 0.5 Hz lie outside the plant's measured data \(1 .. 10000 Hz\)"):
        clegg.closed_loop_hosidf(F, C, [0.5, 10.0])
    with pytest.raises(TypeError, match=r"method='orbit' .* needs a parametric model; fit one with clegg.fit_tf"):
        clegg.closed_loop_hosidf(F, C, [10.0], method="orbit")


def test_design_on_dense_data_matches_the_model(case):
    name, P, C, F = case
    fc = PLANTS[name][1]
    d0, d = clegg.design_cglp_pid(P, fc, 40.0), clegg.design_cglp_pid(F, fc, 40.0)
    # the design reads P(j wc) and its phase: |d log P| <= 1.3e-6 there, so the parameters agree
    # to about that (1e-5 relative)
    for k in ("K", "wd", "wt", "wr_alpha", "wr"):
        assert d.params[k] == pytest.approx(d0.params[k], rel=1e-5), k
    assert d.met and d.fc_hz == pytest.approx(fc, rel=1e-6) and d.pm_deg == pytest.approx(40.0, abs=1e-4)
    assert d.closed_loop_poles is None and d0.notes == ()
    assert "interpolated between the data's samples" in d.notes[0] and "clegg.fit_tf" in d.notes[1]
    assert d.to_dict()["notes"] == list(d.notes)
    with pytest.raises(ValueError, match=r"fc_hz = 20000 Hz lies outside the plant's measured data \(1 .. 1e\+04 Hz\)"):
        clegg.design_cglp_pid(F, 2e4, 40.0)


def test_degraded_band_of_a_loop_on_measured_data():
    P, fc = PLANTS["lagged"]
    C = clegg.design_cglp_pid(P, fc, 40.0).controller
    sensor = clegg.Sensor(clegg.Quantizer(q=1e-6))
    wide = np.geomspace(2 * np.pi * 0.01, 2 * np.pi * 1e4, 3000)      # the same h as GRID
    loops = [clegg.Loop(p, C, 10e3, sensor) for p in (P, control.frd(P, wide))]
    for basis in ("sidf", "linear"):
        b0, b = (clegg.degraded_band(lp, 1e-3, basis=basis) for lp in loops)
        # the same default grid (the data cover fc/1e4 .. 10 fc) and |S| to the interpolation's
        # accuracy (1e-5): the band edges agree to 1e-4 relative
        assert b.lower_hz == pytest.approx(b0.lower_hz, rel=1e-4)
        assert b.upper_hz == pytest.approx(b0.upper_hz, rel=1e-4)
    # data from 1 Hz only: the band (from 0.59 Hz on the model) runs off the data, and says so
    short = clegg.degraded_band(clegg.Loop(control.frd(P, GRID), C, 10e3, sensor), 1e-3)
    assert short.lower_hz == pytest.approx(1.0) and short.bracketed[0] == (False, True)


# ----------------------------------------------------------------------------- the loop
def test_a_loop_takes_measured_data_for_the_frequency_domain():
    P, fc = PLANTS["lagged"]
    C = clegg.design_cglp_pid(P, fc, 40.0).controller
    F = control.frd(P, GRID)
    loop = clegg.Loop(F, C, 10e3)
    assert loop.measured_plant and isinstance(loop.plant, MeasuredResponse)
    assert "measured plant data" in repr(loop) and "2000 frequencies" in repr(loop)
    back = pickle.loads(pickle.dumps(loop))
    assert back.fingerprint() == loop.fingerprint() != clegg.Loop(P, C, 10e3).fingerprint()
    assert loop.describe()["plant"]["omega"] == GRID.tolist()
    assert clegg.loop_margins(loop).pm_deg == pytest.approx(clegg.loop_margins(P, C).pm_deg, abs=1e-4)
    assert clegg.theta_n_test(loop).failed_condition == "model"
    assert clegg.closed_loop_hosidf(loop, [50.0]).s_inf.shape == (1,)
    # the fs check reads the data: |P C| >= 1 above fs/2 = 90 Hz (the crossover is 100 Hz)
    with pytest.raises(ValueError, match="fs = 180 Hz is below twice the loop's crossover"):
        clegg.Loop(F, C, 180.0)


def test_what_needs_a_model_refuses_measured_data_naming_fit_tf(tmp_path):
    P, fc = PLANTS["lagged"]
    C = clegg.design_cglp_pid(P, fc, 40.0).controller
    loop = clegg.Loop(control.frd(P, GRID), C, 10e3)
    t = np.arange(200) / 10e3
    calls = {"sampled_stability": loop.sampled_stability, "closed_loop_matrices": loop.closed_loop_matrices,
             "settling_time": loop.settling_time, "hbeta": lambda: clegg.hbeta(loop),
             "simulate": lambda: clegg.simulate(loop, t, np.sin(t)),
             "pseudo_sensitivity": lambda: clegg.pseudo_sensitivity(loop, [10.0], 1e-3),
             "export_c": lambda: clegg.export_c(loop, tmp_path / "c"),
             "sweep": lambda: clegg.sweep(loop, {"k": [0.0, 2.0]}, [10.0], 1e-3, progress=False),
             "monte_carlo": lambda: clegg.monte_carlo(
                 loop, clegg.Uncertainty(gain=clegg.Distribution("uniform", (0.9, 1.1))), [10.0], 1e-3, n=2,
                 progress=False),
             "tune_time_regularization": lambda: clegg.tune_time_regularization(loop, [1.0, 2.0], [10.0], 1e-3),
             "hbeta(frd, C)": lambda: clegg.hbeta(control.frd(P, GRID), C)}
    for call in calls.values():
        with pytest.raises(TypeError, match=r"^plant is measured frequency-response data .* needs a parametric "
                                            r"model; fit one with clegg\.fit_tf"):
            call()


# ----------------------------------------------------------------------------- files
def test_loop_margins_of_a_file_equal_those_of_the_frd(tmp_path):
    P, fc = PLANTS["two_mass"]
    C = clegg.design_cglp_pid(P, fc, 40.0).controller
    h = _exact(P, GRID)
    p = tmp_path / "two_mass.csv"
    rows = "\n".join(f"{w / (2 * np.pi):.17g}, {20 * np.log10(abs(x)):.17g}, {np.degrees(np.angle(x)):.17g}"
                     for w, x in zip(GRID, h))
    p.write_text("freq_hz, mag_db, phase_deg\n" + rows + "\n")
    m_file = clegg.loop_margins(clegg.load_frf(p), C)
    m_frd = clegg.loop_margins(control.frd(P, GRID), C)
    # 17 digits in dB and deg: the same data to ~1e-15 relative
    assert m_file.pm_deg == pytest.approx(m_frd.pm_deg, abs=1e-9)
    assert m_file.fc_hz == pytest.approx(m_frd.fc_hz, rel=1e-12)


# ----------------------------------------------------------------------------- fit_tf's report
def test_fit_tf_reports_its_error_per_band():
    # a 2-pole model of data with a third pole at 800 Hz: the overall error is small (the data's
    # magnitude is largest at low frequency), the error at fc and its harmonics is not
    f = np.geomspace(1, 2000, 300)
    s = 2j * np.pi * f
    H = 3e4 / (s**2 + 0.74 * s + 243) / (1 + s / (2 * np.pi * 800))
    with pytest.warns(clegg.IdentificationWarning, match=r"where the loop needs it \(fc_hz = 150 Hz\): largest "
                                                         r"relative error in crossover \(75 .. 300 Hz\)"):
        fit = clegg.fit_tf(f, H, 0, 2, fc_hz=150.0)
    assert fit.rel_error < 0.01
    assert list(fit.band_errors) == ["low", "crossover", "3fc", "5fc", "high"]
    # each band's numbers from the definition: |P_fit - P_data| / |P_data| over the data in it
    err = np.abs(fit.tf(s) - H) / np.abs(H)
    for name, (lo, hi) in {"crossover": (75.0, 300.0), "3fc": (375.0, 540.0), "high": (900.0, np.inf)}.items():
        b = fit.band_errors[name]
        m = (f >= lo) & (f < hi)
        assert (b["lo_hz"], b["hi_hz"], b["points"]) == (pytest.approx(lo), hi, int(m.sum()))
        assert b["max_rel_error"] == pytest.approx(err[m].max(), rel=1e-12)
        assert b["rms_rel_error"] == pytest.approx(np.sqrt(np.mean(err[m] ** 2)), rel=1e-12)
    assert fit.band_errors["crossover"]["max_rel_error"] > 0.1 > fit.band_errors["low"]["max_rel_error"] / 2
    assert np.allclose(fit.rel_errors, err, rtol=1e-12)
    fig = fit.plot()
    assert len(fig.axes) == 3
    import matplotlib.pyplot as plt
    plt.close(fig)


def test_fit_tf_band_report_of_an_exact_fit_and_without_fc():
    f = np.geomspace(0.5, 20.0, 40)
    s = 2j * np.pi * f
    fit = clegg.fit_tf(f, 3.0 / (s**2 + 2 * s + 100), 0, 2)
    assert list(fit.band_errors) == ["low", "mid", "high"] and np.isnan(fit.fc_hz)
    assert sum(b["points"] for b in fit.band_errors.values()) == f.size
    assert all(b["max_rel_error"] < 1e-10 for b in fit.band_errors.values())   # an exact model: round-off
    fit = clegg.fit_tf(f, 3.0 / (s**2 + 2 * s + 100), 0, 2, fc_hz=1.0)
    assert fit.band_errors["5fc"]["points"] > 0 and fit.band_errors["high"]["points"] > 0
    with pytest.raises(ValueError, match="fc_hz"):
        clegg.fit_tf(f, 3.0 / (s**2 + 2 * s + 100), 0, 2, fc_hz=-1.0)


# ----------------------------------------------------------------------------- study files
_STUDY = """name = "measured"
[plant]
frf = "{frf}"
[controller]
type = "design"
fc_hz = 100.0
pm_deg = 40.0
[simulation]
fs = 10000.0
"""


def _csv(path, P):
    h = _exact(P, GRID)
    path.write_text("freq_hz, re, im\n" + "\n".join(f"{w / (2 * np.pi):.17g}, {x.real:.17g}, {x.imag:.17g}"
                                                    for w, x in zip(GRID, h)) + "\n")
    return path


def test_a_study_file_on_measured_data_runs_the_frequency_domain_analyses(tmp_path):
    import json

    from clegg.studyfile.study_file import run_study
    _csv(tmp_path / "lagged.csv", LAGGED)
    study = tmp_path / "s.toml"
    study.write_text(_STUDY.format(frf="lagged.csv"))       # relative to the study file
    out, summary = run_study(study, tmp_path / "out", quiet=True)
    m0 = clegg.loop_margins(LAGGED, clegg.design_cglp_pid(LAGGED, 100.0, 40.0).controller)
    assert summary["margins"]["fc_hz"] == pytest.approx(100.0, rel=1e-6)
    assert summary["margins"]["pm_deg"] == pytest.approx(m0.pm_deg, abs=1e-4)
    assert summary["theta_n"]["failed_condition"] == "model" and summary["hbeta"] is None
    assert "2000 frequencies" in summary["plant_data"] and summary["n_points"] == 0
    saved = json.loads((out / "summary.json").read_text())
    assert saved["margins"]["pm_deg"] == summary["margins"]["pm_deg"]
    assert (out / "settings.json").exists() and not (out / "s_sigma.csv").exists()


def test_a_study_file_on_measured_data_refuses_simulation(tmp_path):
    from clegg.studyfile.schema import StudyFileError, load
    _csv(tmp_path / "lagged.csv", LAGGED)
    study = tmp_path / "s.toml"
    cases = {
        "[study]\namplitude = 1e-3\nfreqs_hz = [1, 100, 3]\n":
            r"^plant\.frf: \[study\] simulates the loop, which needs a model of the plant, and plant\.frf is "
            r"measured data: fit one \(clegg\.fit_tf\)",
        "[study]\namplitude = 1e-3\nfreqs_hz = [1, 100, 3]\n[uncertainty]\nn = 4\ngain = {dist = \"uniform\", "
        "low = 0.9, high = 1.1}\n": r"^plant\.frf: \[study\] and \[uncertainty\] simulate the loop",
    }
    for extra, msg in cases.items():
        study.write_text(_STUDY.format(frf="lagged.csv") + extra)
        with pytest.raises(StudyFileError, match=msg) as info:
            load(study)
        assert len(info.value.problems) == 1
    study.write_text(_STUDY.format(frf="lagged.csv").replace("[controller]", "num = [1]\nden = [1, 0, 0]\n"
                                                                               "[controller]"))
    with pytest.raises(StudyFileError, match=r"plant\.frf: give measured data \(frf\) or a model .*not both"):
        load(study)
    study.write_text(_STUDY.format(frf="lagged.csv").replace('frf = "lagged.csv"', 'num = [1]\nden = [1, 0, 0]\n'
                                                                                      'frf_name = "x"'))
    with pytest.raises(StudyFileError, match=r"plant\.frf_name: needs plant\.frf"):
        load(study)
    from clegg.studyfile.study_file import build
    study.write_text(_STUDY.format(frf="missing.csv"))
    with pytest.raises(StudyFileError, match=r"^plant\.frf: path: no such file .*missing\.csv"):
        build(load(study))


def test_the_command_line_checks_a_study_on_measured_data(tmp_path, capsys):
    from clegg.cli import main
    _csv(tmp_path / "lagged.csv", LAGGED)
    study = tmp_path / "s.toml"
    study.write_text(_STUDY.format(frf="lagged.csv"))
    assert main(["check", str(study)]) == 0
    out = capsys.readouterr().out
    assert "SIDF crossover 628.32 rad/s (100.00 Hz), phase margin 40.00 deg" in out
    assert "theta_N: undecided (beta/p_rho in" in out and "clegg.fit_tf" in out
    # export simulates the controller against the plant: one line naming fit_tf, exit code 2
    assert main(["export", str(study), "--out", str(tmp_path / "c")]) == 2
    assert "clegg.fit_tf" in capsys.readouterr().err
