import control
import numpy as np
import pytest
import scipy.linalg
import scipy.optimize

import clegg
from clegg import systems
from clegg.describing import expm_scaled
from margins_reference import open_loop_scalar, reference_loop_margins

# A resonant plant with the controller design_cglp_pid gives for a 600 Hz request on it:
# three gain crossovers and a phase crossover between them.
RESONANT_PLANT = control.tf([9671145.0], [1.0, 175.93, 19344000.0, 0.0, 0.0])
RESONANT_CONTROLLER = clegg.cglp_pid(4678801.839278949, 376.99111843077515, 2331.1906818339007, 6096.55419795527,
                                     1300.5805219489887, 1684.0386343269342, 37699.11184307752, 0.0)
LOOPS = {
    "mass": (systems.mass_controller(), systems.mass_plant()),
    "stage": (systems.stage_controller(), systems.stage_plant()),
    "resonant": (RESONANT_CONTROLLER, RESONANT_PLANT),
    # a defective A (the second-order CgLp's critically damped lead)
    "cglp2": (clegg.ResetController(clegg.cglp2(600.0, 0.7, 700.0, 9000.0, 0.2),
                                    post=clegg.pid(6.0e5, 94.0, 530.0, 1680.0)), systems.mass_plant()),
}


@pytest.mark.parametrize("name", list(LOOPS))
def test_margins_equal_the_scalar_method(name):
    # The scalar method (scipy expm per frequency, python-control for the linear blocks,
    # brentq per crossing) on its own grid. Observed agreement 2e-16 .. 6e-13 relative
    # (brentq's xtol=1e-12 rad/s and the expm round-off); 1e-9 is the requirement.
    C, P = LOOPS[name]
    m = clegg.loop_margins(P, C)
    wc, pm, gm, w_gm, cross, pms = reference_loop_margins(C, P, np.logspace(1.5, 4.7, 200))
    assert m.wc == pytest.approx(wc, rel=1e-9)
    assert m.pm_deg == pytest.approx(pm, rel=1e-9)
    assert m.gm == pytest.approx(gm, rel=1e-9)
    assert m.w_gm == pytest.approx(w_gm, rel=1e-9)
    np.testing.assert_allclose(m.crossovers, cross, rtol=1e-9)
    np.testing.assert_allclose(m.pms_deg, pms, rtol=1e-9)


@pytest.mark.parametrize("name", ["stage", "resonant"])
def test_sensitivity_peak_is_refined_between_grid_points(name):
    C, P = LOOPS[name]
    m = clegg.loop_margins(P, C)
    i = int(np.argmax(np.abs(m.S)))
    # scalar bounded maximisation of |1/(1+L)| by the scalar method, around the grid peak
    res = scipy.optimize.minimize_scalar(lambda x: -abs(1 / (1 + open_loop_scalar(C, P, np.exp(x)))),
                                         bounds=(np.log(m.omega[i - 1]), np.log(m.omega[i + 1])),
                                         method="bounded", options={"xatol": 1e-10})
    # |S| is flat at its peak, so a 1e-10 location error is ~1e-16 in value; 1e-9 relative
    assert m.ms == pytest.approx(-res.fun, rel=1e-9)
    assert m.ms >= np.max(np.abs(m.S))


@pytest.mark.parametrize("el", [clegg.gfore(50.0, 0.3), clegg.gsore(30.0, 0.2, -0.5), clegg.gsore(50.0, 1.0, 0.0),
                                clegg.cglp(160.0, 172.0, 9420.0, 0.5), clegg.cglp2(150.0, 0.7, 170.0, 2000.0, 0.1),
                                clegg.pi_ci(2.0, 0.05, 0.4, 0.3), clegg.clegg_integrator()])
def test_batched_matrix_exponential_equals_scipy(el):
    # scipy.linalg.expm one matrix at a time is the oracle. The batched Pade-13 agrees to
    # 1e-15 .. 3e-12 relative to max(|E|, 1) (the worst: the defective CgLp2 at low w,
    # ||pi A / w|| ~ 1e6); 1e-10 leaves a margin for other BLAS builds.
    c = np.pi / np.logspace(-2, 6, 41)
    E = expm_scaled(el.A, c)
    for ck, Ek in zip(c, E):
        ref = scipy.linalg.expm(ck * el.A)
        assert np.max(np.abs(Ek - ref)) <= 1e-10 * max(np.max(np.abs(ref)), 1.0)


def test_singular_theta_is_refused_by_condition_number():
    # 1 + gamma e^{-pi wr/w} with gamma = -1 cancels to 3e-14 at w = 1e14 wr: a 1x1 matrix
    # whose determinant (3e-14) would pass a |det| < 1e-300 test
    el = clegg.gfore(1.0, -1.0)
    assert np.all(np.isfinite(clegg.theta(el, [1.0, 1e3])))
    with pytest.raises(ValueError, match=r"omega=\[1e\+14\].*singular.*condition number"):
        clegg.theta(el, [1e3, 1e14])


@pytest.mark.parametrize("K", [1e-6, 1e6])
def test_default_grid_reaches_a_crossover_beyond_the_break_frequencies(K):
    # A Clegg integrator times a static gain has no nonzero pole or zero; |L| =
    # K |4/pi - j| / w crosses 1 at w = 1.6195 K, six decades outside the fallback band.
    m = clegg.loop_margins(K, clegg.clegg_integrator())
    assert m.wc == pytest.approx(K * abs(4 / np.pi - 1j), rel=1e-12)
    assert m.pm_deg == pytest.approx(180 + np.degrees(np.angle(4 / np.pi - 1j)), abs=1e-9)
    assert m.omega[0] < m.wc < m.omega[-1]


def test_default_grid_follows_the_loop():
    C, P = LOOPS["stage"]
    w = clegg.loop_grid(P, C)
    # two decades beyond the lowest (stage resonance sqrt(243.3) = 15.6 rad/s) and highest
    # (wf = 9420 rad/s) break frequency
    assert w[0] == pytest.approx(np.sqrt(243.3) / 100, rel=1e-9)
    assert w[-1] == pytest.approx(9420.0 * 100, rel=1e-9)
    # a lightly damped resonance (zeta = 0.024) gets a local grid finer than zeta
    near = w[(w > 14) & (w < 17.5)]
    assert np.max(np.diff(near) / near[:-1]) < 0.024 / 4
    resp = clegg.describing_response(clegg.gfore(50.0, 0.0))
    assert resp.omega[0] == pytest.approx(0.5) and resp.omega[-1] == pytest.approx(5000.0)


def test_no_crossover_is_a_clear_error():
    with pytest.raises(ValueError, match="no gain crossover"):
        clegg.loop_margins(0.5, clegg.gfore(10.0, 0.0))
    with pytest.raises(ValueError, match="widen omega"):
        clegg.loop_margins(systems.stage_plant(), systems.stage_controller(), omega=[1.0, 2.0, 3.0])


def test_precision_stage_crossover_150hz_pm_40(stage_controller, stage_plant):
    m = clegg.loop_margins(stage_plant, stage_controller)
    # the paper's table is rounded to 4 digits: 0.1 Hz and 0.2 deg cover that rounding
    assert abs(m.fc_hz - 150.0) < 0.1
    assert abs(m.pm_deg - 40.0) < 0.2
    assert np.isfinite(m.ms) and m.ms > 1


def test_loop_margins_equal_python_control_for_linear_controller(stage_plant):
    C = clegg.cglp_pid(16.41, 94.25, 529.2, 1679.0, 697.6, 812.1, 9420.0, 1.0)
    m = clegg.loop_margins(stage_plant, C)
    gm, pm, sm, w_pc, w_gc, w_sm = control.stability_margins(C.base_linear() * stage_plant)
    assert m.wc == pytest.approx(w_gc, rel=1e-6)
    assert m.pm_deg == pytest.approx(pm, abs=1e-4)


def test_loop_margins_gain_margin_on_known_loop():
    # L = K * CI-free linear loop: 1/(s(s+1)(s+2)) scaled; phase crossover at sqrt(2), GM = 6/K
    el = clegg.gfore(1e6, 1.0)  # linear, flat up to 1e6 rad/s
    K = 2.0
    P = control.tf([K], [1, 3, 2, 0])
    m = clegg.loop_margins(P, el, omega=np.logspace(-2, 3, 3000))
    assert m.w_gm == pytest.approx(np.sqrt(2), rel=1e-4)
    assert m.gm == pytest.approx(6 / K, rel=1e-4)


