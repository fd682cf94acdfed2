import control
import numpy as np
import pytest
import scipy.optimize
from oracles import periodic_harmonics, triggered_harmonics

import clegg
from clegg import systems
from clegg.design.cglp_pid import cglp_unity_gain_wr_alpha

# A resonant plant on which a 600 Hz, 40 deg request is missed: the design lands at fc 289 Hz,
# PM 23.4 deg, GM -12.5 dB with a base-linear closed-loop pole at +53 rad/s, and must say so.
RESONANT = control.tf([9671145.0], [1.0, 175.93, 19344000.0, 0.0, 0.0])


def _oracle_loop(controller, plant, w):
    """SIDF loop L(jw) from the time-domain periodic orbit of the controller's realisation
    (reset instants at the zero crossings of its trigger) times python-control's P(jw):
    neither clegg.sidf nor loop_margins (its Fourier integral is exact on the orbit)."""
    r = controller.realization()
    h1 = triggered_harmonics(r.A, r.B, r.C, r.D, r.A_rho, r.Ct, r.Dt, w, (1,), scan=16)[1]
    return h1 * complex(plant(1j * w))


def _oracle_crossover(controller, plant, wc):
    """Lowest |L| = 1 crossing in [wc/10, 1.5 wc] by a scan and brentq on the oracle loop."""
    def f(x):
        return np.log(abs(_oracle_loop(controller, plant, x)))
    xs = np.geomspace(wc / 10, 1.5 * wc, 8)
    fx = np.array([f(x) for x in xs])
    i = np.flatnonzero(np.sign(fx[:-1]) != np.sign(fx[1:]))[0]
    w0 = scipy.optimize.brentq(f, xs[i], xs[i + 1], xtol=1e-13 * wc, rtol=1e-14)
    return w0, 180.0 + np.degrees(np.angle(_oracle_loop(controller, plant, w0)))


def test_reproduces_the_papers_stage_table():
    d = clegg.design_cglp_pid(systems.stage_plant(), 150.0, gamma=0.0, a=np.sqrt(1679 / 529.2), wr=812.1, wf=9420.0)
    p = d.params
    # Table II: K = 16.41, wr_alpha = 697.6 rad/s. The table is rounded and its wc is 942.5
    # rad/s: observed -0.49 % (K), +1.02 % (wr_alpha), -2.4e-5 (wi), -1.5e-4 (wd, wt),
    # PM 40.136 deg; the tolerances are about twice those.
    assert p["K"] == pytest.approx(16.41, rel=0.01)
    assert p["wr_alpha"] == pytest.approx(697.6, rel=0.02)
    assert p["wi"] == pytest.approx(94.25, rel=5e-5)
    assert p["wd"] == pytest.approx(529.2, rel=3e-4) and p["wt"] == pytest.approx(1679, rel=3e-4)
    assert d.fc_hz == pytest.approx(150.0, rel=1e-9)
    assert d.pm_deg == pytest.approx(40.0, abs=0.3)
    assert d.met and d.problems == ()


@pytest.mark.parametrize("plant", [control.tf([1.0], [1.0, 0.0, 0.0]),                 # pure mass
                                   control.tf([3.038e4], [1.0, 0.7413, 243.3]),        # mass-spring-damper, resonance
                                   control.tf([5.0], [2.0, 0.4, 800.0])])               # resonance at 3.2 Hz
@pytest.mark.parametrize("fc, pm, gamma, share", [(50.0, 40.0, 0.0, 0.5), (150.0, 45.0, 0.3, 0.3),
                                                  (20.0, 35.0, -0.2, 0.4)])
def test_design_is_self_consistent(plant, fc, pm, gamma, share):
    d = clegg.design_cglp_pid(plant, fc, pm, gamma, cglp_share=share)
    assert d.met
    wc = 2 * np.pi * fc
    # independent evaluation: the designed controller's SIDF from its time-domain periodic
    # orbit, python-control's plant response and our own crossover search. Observed: the
    # crossover within 1e-15 relative and the PM within 8e-11 deg of the request (the recipe
    # is exact); the tolerances are the oracle's accuracy (~1e-10), not looser.
    w0, pm0 = _oracle_crossover(d.controller, plant, wc)
    assert w0 == pytest.approx(wc, rel=1e-9)
    assert pm0 == pytest.approx(pm, abs=1e-7)
    # the CgLp keeps unit gain at wc (its own periodic orbit; observed 4e-15)
    el = d.controller.reset
    assert abs(periodic_harmonics(el.A, el.B, el.C, el.D, el.A_rho, wc, (1,))[1]) == pytest.approx(1.0, rel=1e-10)
    # the base-linear closed loop is stable (python-control's feedback, not the design's check)
    cl = control.feedback(d.controller.base_linear() * plant, 1)
    assert np.max(control.poles(cl).real) < 0
    total = d.phase_split_deg["D"] + d.phase_split_deg["CgLp"]
    assert d.phase_split_deg["CgLp"] == pytest.approx(share * total, abs=1e-6)


def test_design_that_misses_its_request_raises_or_is_flagged():
    with pytest.raises(clegg.DesignError) as exc:
        clegg.design_cglp_pid(RESONANT, 600.0, 40.0)
    msg = str(exc.value)
    # the SIDF loop's phase crosses -180 deg at 167.3 Hz and 688 Hz, both with |L| > 1 (gain-reduction
    # margins); the 688 Hz one is the phase crossover above the crossover that a gain margin read only
    # there reports. Nyquist: two clockwise encirclements (python-control's count on the FRD below).
    for part in ("first crosses 0 dB at 289.2 Hz, not at 600 Hz", "phase margin 23.44 deg",
                 "unstable by the Nyquist criterion (+2 clockwise encirclements of -1, 0 open-loop poles",
                 "gain margins -7.75 dB at 167.3 Hz (binding), -12.52 dB at 688 Hz",
                 "base-linear closed loop unstable: poles at 53.08"):
        assert part in msg
    assert isinstance(exc.value, ValueError) and not exc.value.result.met
    with pytest.warns(clegg.DesignWarning, match="289.2 Hz"):
        d = clegg.design_cglp_pid(RESONANT, 600.0, 40.0, on_miss="warn")
    assert not d.met and len(d.problems) == 5
    # python-control agrees that the base-linear loop is unstable
    cl = control.feedback(d.controller.base_linear() * RESONANT, 1)
    assert np.max(control.poles(cl).real) == pytest.approx(53.08, abs=0.01)
    assert d.to_dict()["met"] is False
    # the phase crossovers and their margins equal python-control's on an FRD of the same SIDF loop
    # (its crossings interpolate the FRD: observed 4e-8 relative in frequency, 2.1e-4 dB)
    m = d.margins
    gm, _, _, w_pc, _, _ = control.stability_margins(control.frd(m.L, m.omega), returnall=True)
    np.testing.assert_allclose(m.phase_crossovers, w_pc, rtol=1e-6)
    np.testing.assert_allclose(m.gms_db, 20 * np.log10(gm), atol=2e-3)


def test_base_linear_instability_alone_is_caught():
    # 20 Hz, 35 deg with gamma = -0.2 and 80 % of the lead from the CgLp: the SIDF loop meets
    # crossover and margins, but the base-linear loop (CgLp as a low-pass) is unstable
    with pytest.raises(clegg.DesignError, match="base-linear closed loop unstable") as exc:
        clegg.design_cglp_pid(control.tf([1.0], [1.0, 0.0, 0.0]), 20.0, 35.0, -0.2, cglp_share=0.8)
    assert len(exc.value.result.problems) == 1


@pytest.mark.parametrize("fc_hz", [1e9, 1e-6])
def test_crossover_far_from_the_plant_fails_fast_about_fc_hz(fc_hz, monkeypatch):
    # refused before any describing-function work (the SIDF search over such a grid takes
    # tens of seconds): the SIDF is never evaluated
    def no_sidf(*args, **kwargs):
        raise AssertionError("the SIDF was evaluated")
    monkeypatch.setattr(clegg.design.cglp_pid, "sidf", no_sidf)
    with pytest.raises(ValueError, match=r"fc_hz = .* decades (above|below) the plant's dynamics") as exc:
        clegg.design_cglp_pid(systems.stage_plant(), fc_hz, 40.0)
    assert "omega" not in str(exc.value)


def test_one_of_a_or_wr_fixed_solves_the_other():
    P = systems.stage_plant()
    d1 = clegg.design_cglp_pid(P, 150.0, 40.0, 0.0, wr=812.1)
    d2 = clegg.design_cglp_pid(P, 150.0, 40.0, 0.0, a=1.7812)
    for d in (d1, d2):
        assert d.pm_deg == pytest.approx(40.0, abs=0.01)


def test_unity_gain_rule():
    wra = cglp_unity_gain_wr_alpha(942.5, 812.1, 9420.0, 0.0)
    assert abs(clegg.sidf(clegg.cglp(wra, 812.1, 9420.0, 0.0), 942.5)[0]) == pytest.approx(1.0, rel=1e-12)


@pytest.mark.parametrize("kw, arg", [
    (dict(fc_hz=-1.0, pm_deg=40.0), "fc_hz"),
    (dict(fc_hz=100.0, pm_deg=200.0), "pm_deg"),
    (dict(fc_hz=100.0), "pm_deg is required"),
    (dict(fc_hz=100.0, pm_deg=40.0, gamma=1.0), "gamma"),
    (dict(fc_hz=100.0, pm_deg=40.0, cglp_share=1.5), "cglp_share"),
    (dict(fc_hz=100.0, pm_deg=40.0, a=2.0, wr=100.0), "at most one"),
    (dict(fc_hz=100.0, pm_deg=89.0, cglp_share=1.0), "at most"),
    (dict(fc_hz=100.0, pm_deg=40.0, on_miss="ignore"), "on_miss"),
])
def test_bad_design_requests(kw, arg):
    with pytest.raises(ValueError, match=arg):
        clegg.design_cglp_pid(systems.stage_plant(), **kw)


_s = control.tf("s")
_PADE = control.tf(*control.pade(2e-3, 3))            # a 2 ms delay, third-order Pade approximant
_W150 = 2 * np.pi * 150

# Each hard plant -> (request, what the refusal must name, the obstacle's phase cost at fc from
# its own formula, the remedy's parameter). The costs: the delay's lag of the Pade all-pass
# 2 (atan(w/z1) + ...) = 108.0 deg at 150 Hz (e^{-sT} itself: 360 f T = 108 deg), an RHP zero at
# 50 Hz atan(150/50) = 71.57 deg, a resonance at fc exactly 90 deg into its swing.
HARD_PLANTS = {
    "delayed mass": (_PADE / _s ** 2, 150.0, ["a delay of 2 ms", "costs 108.0 deg at 150 Hz", "lower fc_hz to at most"],
                     "fc"),
    "RHP zero": ((1 - _s / (2 * np.pi * 50)) / _s ** 2, 150.0,
                 ["an RHP zero at 50 Hz", f"costs {np.degrees(np.arctan(3.0)):.1f} deg at 150 Hz",
                  "lower fc_hz to at most"], "fc"),
    "resonance at fc": (_W150 ** 2 / (_s ** 2 * (_s ** 2 + 2 * 0.02 * _W150 * _s + _W150 ** 2)), 150.0,
                        ["a resonance at 150 Hz (zeta 0.02) at fc", "is 90.0 deg into the swing",
                         "lower fc_hz to at most"], "fc"),
}


@pytest.mark.slow
@pytest.mark.parametrize("name", list(HARD_PLANTS))
def test_hard_plant_refusal_names_the_obstacle_and_a_remedy_that_works(name):
    P, fc, parts, _ = HARD_PLANTS[name]
    with pytest.raises(ValueError) as exc:
        clegg.design_cglp_pid(P, fc, 40.0)
    msg = str(exc.value)
    for part in parts:
        assert part in msg, msg
    # "lower cglp_share or gamma" cannot help with a delay, an RHP zero or a resonance
    assert "lower cglp_share or gamma" not in msg and "modulo" not in msg
    # the remedy is real: designing at the crossover it names meets the request (the oracle is
    # the design's own checks plus python-control's closed loop of the base-linear design)
    import re
    f = float(re.search(r"lower fc_hz to at most ([0-9.e+]+) Hz", msg).group(1))
    d = clegg.design_cglp_pid(P, f, 40.0)
    assert d.met and d.fc_hz == pytest.approx(f, rel=1e-3)
    assert np.max(control.poles(control.feedback(d.controller.base_linear() * P, 1)).real) < 0


def test_plant_with_phase_to_spare_is_told_it_needs_lag():
    # a first-order lag at 1 kHz has -0.57 deg at 10 Hz, the PI -5.71: the loop already has
    # 173.7 deg of phase margin, 133.7 deg more than 40 deg asks for: it needs lag, not the
    # 360 - 133.7 = 226.3 deg of lead that wrapping the excess would suggest
    P = 1 / (_s / 6283.0 + 1)
    with pytest.raises(ValueError) as exc:
        clegg.design_cglp_pid(P, 10.0, 40.0)
    msg = str(exc.value)
    assert "-133.7 deg of lead" in msg and "133.7 deg of phase to spare" in msg
    assert "phase margin would be 173.7 deg" in msg and "needs lag, not lead" in msg
    assert "226" not in msg


def test_lead_is_counted_from_the_continuous_phase():
    # a 2 ms delay on a mass at 150 Hz: the plant's phase is -180 - 108 = -288 deg, not +72 deg
    from clegg.design.cglp_pid import _plant_phase_deg
    ph = _plant_phase_deg(clegg.lti.as_ss(_PADE / _s ** 2), [_W150])[0]
    pade_lag = np.degrees(np.angle(complex(_PADE(1j * _W150))))        # wrapped: -108 deg
    assert ph == pytest.approx(-180.0 + pade_lag, abs=1e-9) and ph < -270


def test_gamma_minus_one_designs_where_a_unit_gain_cglp_exists():
    # With gamma = -1 the reset element's SIDF gain never falls below 8/pi^2 (its state is
    # flipped, not emptied): unit CgLp gain at wc needs |lead(j wc)| <= pi^2/8, so the lead is at
    # most atan(wc/wr) - atan(wc/wf) with (1 + (wc/wr)^2)/(1 + 0.01) = (pi^2/8)^2: 30.53 deg for
    # wf = 10 wc, at wr = 1.3643 wc. clegg's (wr_alpha searched down to wr/1e3, not 0) is 30.50
    # at wr = 1.3643 wc; 0.1 deg and 1e-4 cover the window's end.
    from clegg.design.cglp_pid import cglp_max_lead_deg
    wc = _W150
    x = np.sqrt((np.pi ** 2 / 8) ** 2 * 1.01 - 1)
    bound = np.degrees(np.arctan(x) - np.arctan(0.1))
    assert cglp_max_lead_deg(wc, 10 * wc, -1.0) == pytest.approx(bound, abs=0.1)
    assert cglp_max_lead_deg(wc, 10 * wc, -1.0) < bound
    assert clegg.design.cglp_pid._wr_lowest(wc, 10 * wc, -1.0) == pytest.approx(wc / x, rel=1e-4)
    # a share within that bound designs and meets its request; the SIDF crossover and margin from
    # the controller's time-domain periodic orbit (not clegg.sidf) agree to the oracle's 1e-9
    plant = systems.stage_plant()
    d = clegg.design_cglp_pid(plant, 150.0, 40.0, -1.0, cglp_share=0.2)
    assert d.met and d.phase_split_deg["CgLp"] < bound
    w0, pm0 = _oracle_crossover(d.controller, plant, wc)
    assert w0 == pytest.approx(wc, rel=1e-9) and pm0 == pytest.approx(40.0, abs=1e-6)
    # a share beyond it is refused, naming the CgLp's limit with gamma = -1 and a share that works
    with pytest.raises(ValueError, match=r"CgLp \(at most 30.5 deg with gamma = -1.*the CgLp's share, 41.1 deg, "
                                         r"is more than it gives.*Remedy: cglp_share = 0.33 \(checked"):
        clegg.design_cglp_pid(plant, 150.0, 40.0, -1.0, cglp_share=0.9)
