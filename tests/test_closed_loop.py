"""Closed-loop HOSIDF and frequency-domain S_sigma against the time domain (issue 13 items 2, 3).

The time-domain side is clegg's continuous mode (exact hybrid propagation, ideal sensor, no
time regularization); the steady state, its max |e| and its harmonics are computed here over
whole periods after a transient of 8 time constants of the slowest closed-loop pole.
"""
import control
import numpy as np
import pytest

import clegg
from clegg import systems

STAGE = (systems.stage_controller(), systems.stage_plant())
# a plant of our own (DC motor-like, integrator and a pole at 40 rad/s), a CgLp-PID designed
# for 100 Hz / 45 deg / gamma 0.2, and a phase-lead shaping filter around that crossover
MOTOR = control.tf([2e4], [1.0, 40.0, 0.0])
WC = 2 * np.pi * 100.0
SHAPED = (clegg.design_cglp_pid(MOTOR, 100.0, 45.0, 0.2).controller
          .with_shaping(control.tf([2 / WC, 1.0], [1 / (2 * WC), 1.0])), MOTOR)


def steady_state(controller, plant, f, mode="continuous", fs=None, periods=4, per_period=128):
    """(max |e| / A over whole steady-state periods, {n: S_zn} for n = 1, 3, 5, resets per period)."""
    loop = clegg.Loop(plant, controller, fs or 10e3)
    tau = 1.0 / np.min(-loop.base_linear_poles().real)
    settle = int(np.ceil(8 * tau * f))
    T = 1.0 / f
    if mode == "continuous":
        t = np.arange((settle + periods) * per_period + 1) * (T / per_period)
    else:
        t = np.arange(int(round((settle + periods) * T * fs)) + 1) / fs
    res = clegg.simulate(loop, t, np.sin(2 * np.pi * f * t), mode=mode)
    assert not res.diverged
    m = t >= settle * T - 1e-12
    tt, e = t[m], (res.r - res.y)[m]
    if mode == "continuous":
        weights = np.full(tt.size, T / per_period)
        weights[[0, -1]] *= 0.5                       # trapezoid over whole periods
    else:
        tt, e = tt[:-1], e[:-1]                      # rectangle rule on the sample grid
        weights = np.full(tt.size, 1.0 / fs)
    harm = {n: 1j * (2 / (periods * T)) * np.sum(weights * e * np.exp(-2j * np.pi * n * f * tt)) for n in (1, 3, 5)}
    return np.max(np.abs(e)), harm, np.sum(res.reset_times >= settle * T) / periods


def _check(cl, sim, n_tol=0.02, db_tol=0.3):
    smax, harm, _ = sim
    assert abs(cl.s_inf_db[0] - 20 * np.log10(smax)) <= db_tol
    for n in (1, 3, 5):
        assert abs(cl.harmonic(n)[0] - harm[n]) <= n_tol * abs(harm[n]), n


@pytest.mark.parametrize("loop, f", [(STAGE, 150.0), (STAGE, 1200.0), (SHAPED, 150.0), (SHAPED, 800.0)],
                         ids=["stage-150", "stage-1200", "shaped-150", "shaped-800"])
def test_prediction_where_valid_agrees_with_continuous_simulation(loop, f):
    C, P = loop
    sim = steady_state(C, P, f)
    assert sim[2] == 2                                   # two resets per period in the simulation
    orbit = clegg.closed_loop_hosidf(P, C, [f], 51, method="orbit")
    assert orbit.valid[0] and orbit.crossings[0] == 2
    # the exact orbit: observed 3e-4 .. 2e-3 dB on S_inf and 1e-6 .. 6e-3 relative on S_z1,
    # S_z3, S_z5 (largest for the tiny S_z5 at 1200 Hz: the simulation's 128 points per period
    # and the truncation at 51 harmonics); the HOSIDF where valid: 2e-4 .. 5e-4 dB, up to 7e-3.
    # The 0.3 dB / 2 % are asserted; tighter ones would test the simulation's grid.
    _check(orbit, sim)
    hos = clegg.closed_loop_hosidf(P, C, [f], 51)
    if hos.valid[0]:                                   # stage-1200 and shaped-800
        _check(hos, sim)


def test_hosidf_where_not_valid_documents_the_gap():
    # Stage at 150 Hz: two resets per period, but the third harmonic of e moves the reset
    # instant by 5.2 deg from the first harmonic's crossing, against which the formulas are
    # written. Measured: S_inf +0.29 dB, S_z1 10 %, S_z3 16 %, S_z5 27 % off the simulation.
    C, P = STAGE
    smax, harm, rpp = steady_state(C, P, 150.0)
    hos = clegg.closed_loop_hosidf(P, C, [150.0], 51)
    assert rpp == 2 and hos.crossings[0] == 2 and not hos.valid[0]
    assert hos.reset_shift_deg[0] == pytest.approx(5.2, abs=0.2)
    errs = [abs(hos.harmonic(n)[0] - harm[n]) / abs(harm[n]) for n in (1, 3, 5)]
    assert errs[0] > 0.05 and errs[1] > 0.1 and errs[2] > 0.2
    assert 0.2 < hos.s_inf_db[0] - 20 * np.log10(smax) < 0.4


def test_more_than_two_resets_per_period_is_not_valid():
    # Stage at 10 Hz: the simulation resets six times per period. The exact orbit with two
    # resets would need its trigger to cross zero only at them; it crosses six times, so it
    # is marked not valid (and the HOSIDF, which sees only two crossings in its reconstructed
    # trigger, is not valid either, its reset instant being shifted by 5 deg). The gap: the
    # harmonics of e are 20 % off, S_inf only 0.1 dB.
    C, P = STAGE
    smax, harm, rpp = steady_state(C, P, 10.0, periods=2, per_period=2000)
    orbit = clegg.closed_loop_hosidf(P, C, [10.0], 51, method="orbit")
    hos = clegg.closed_loop_hosidf(P, C, [10.0], 51)
    assert rpp == 6 and orbit.crossings[0] == 6
    assert not orbit.valid[0] and not hos.valid[0] and hos.crossings[0] == 2
    assert abs(hos.harmonic(3)[0] - harm[3]) > 0.1 * abs(harm[3])
    # at 1 Hz the HOSIDF's reconstructed trigger crosses twice with a 0.08 deg shift, yet the
    # loop resets six times (fast post-reset crossings): only the orbit check sees it
    fast = clegg.closed_loop_hosidf(P, C, [1.0], 51, check_orbit=False)
    assert fast.valid[0] and fast.crossings[0] == 2
    assert not clegg.closed_loop_hosidf(P, C, [1.0], 51).valid[0]
    assert clegg.closed_loop_hosidf(P, C, [1.0], 51, method="orbit").crossings[0] == 6
    # the shaped loop at 50 Hz: 6 resets per period in the orbit's own trigger, same verdict
    Cs, Ps = SHAPED
    o = clegg.closed_loop_hosidf(Ps, Cs, [50.0], 51, method="orbit")
    assert o.crossings[0] == 6 and not o.valid[0]


def test_sampled_mode_converges_to_the_same_harmonics():
    # stage at 300 Hz: the sampled loop's harmonics approach the orbit's as fs grows; the
    # worst of S_z1, S_z3 observed 0.16, 0.033, 0.0089 at 20, 80, 320 kHz (about 1/fs)
    C, P = STAGE
    orbit = clegg.closed_loop_hosidf(P, C, [300.0], 51, method="orbit")
    errs = []
    for fs in (20e3, 80e3, 320e3):
        _, harm, rpp = steady_state(C, P, 300.0, mode="sampled", fs=fs, periods=6)
        assert rpp == 2
        errs.append(max(abs(harm[n] - orbit.harmonic(n)[0]) / abs(orbit.harmonic(n)[0]) for n in (1, 3)))
    assert errs[0] > 2 * errs[1] > 4 * errs[2]
    assert errs[2] < 0.02


def test_orbit_equals_the_hosidf_where_harmonics_vanish_and_the_linear_limit():
    # gamma = 1: no reset, both methods are the linear sensitivity 1/(1 + C P)
    C = systems.stage_controller(gamma=1.0)
    P = systems.stage_plant()
    f = np.geomspace(1.0, 3000.0, 50)
    S = 1 / (1 + (C.base_linear() * P)(2j * np.pi * f))
    for m in ("hosidf", "orbit"):
        cl = clegg.closed_loop_hosidf(P, C, f, 9, method=m)
        np.testing.assert_allclose(cl.s_z1, S, rtol=1e-9)
        np.testing.assert_allclose(cl.s_inf, np.abs(S), rtol=1e-9)
        assert np.all(np.abs(cl.s_z[:, 1:]) < 1e-12)


def test_top_frequencies_keep_their_harmonics():
    # every harmonic is evaluated at n f: the top of the grid is not cut to fewer harmonics
    C, P = STAGE
    f = np.linspace(100.0, 2000.0, 20)
    cl = clegg.closed_loop_hosidf(P, C, f, 21)
    single = clegg.closed_loop_hosidf(P, C, f[-1:], 21)
    np.testing.assert_allclose(cl.s_z[-1], single.s_z[0], rtol=1e-12)
    assert np.all(np.abs(cl.s_z[-1, 1:]) > 0)


def test_result_and_plot():
    import matplotlib.pyplot as plt
    C, P = STAGE
    cl = clegg.closed_loop_hosidf(P, C, np.geomspace(50, 2000, 30), 15, method="orbit")
    d = cl.to_dict()
    assert d["method"] == "orbit" and len(d["s_inf_db"]) == 30 and len(d["s_z_re"][0]) == 8
    np.testing.assert_allclose(cl.sigma_2, (np.sqrt(np.sum(np.abs(cl.s_z) ** 2, axis=1)) - np.abs(cl.s_z1))
                               / np.abs(cl.s_z1))
    assert np.all(cl.s_inf >= np.abs(cl.s_z1) * (1 - 1e-9) - np.sum(np.abs(cl.s_z[:, 1:]), axis=1))
    loop = clegg.Loop(P, C, 10e3)
    ps = clegg.pseudo_sensitivity(loop, [100.0, 300.0], 1e-3)
    fig = cl.plot(ps)
    assert fig.axes
    plt.close(fig)
    assert np.all(cl.harmonic(2) == 0)


@pytest.mark.parametrize("kw, arg", [(dict(freqs_hz=[-1.0]), "freqs_hz"), (dict(n_harmonics=0), "n_harmonics"),
                                     (dict(method="exact"), "method"), (dict(n_harmonics=2.5), "n_harmonics"),
                                     (dict(check_orbit=1), "check_orbit")])
def test_bad_arguments(kw, arg):
    args = dict(controller=STAGE[0], plant=STAGE[1], freqs_hz=[100.0])
    args.update(kw)
    with pytest.raises((ValueError, TypeError), match=arg):
        clegg.closed_loop_hosidf(**args)
