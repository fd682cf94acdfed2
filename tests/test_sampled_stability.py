"""The sampled base-linear closed loop (ZOH plant, Tustin controller, computational delay) and
its stability, against python-control and against the simulation kernel."""
import control
import numpy as np
import pytest
import scipy.optimize

import clegg
from clegg import systems

LOOPS = {"stage": (systems.stage_plant, systems.stage_controller),
         "mass": (systems.mass_plant, systems.mass_controller)}


def make(name, fs, delay=0, gamma=None):
    P, C = LOOPS[name]
    return clegg.Loop(P(), C(gamma), fs, delay=delay)


def python_control_poles(loop):
    """Poles of python-control's own interconnection: c2d (ZOH plant, Tustin base-linear
    controller), the delay as z^-1, unity negative feedback."""
    T = loop.T
    Pd = control.c2d(control.ss(loop.plant), T, "zoh")
    fwd = control.c2d(loop.controller.base_linear(), T, "tustin")
    if loop.delay:
        fwd = control.series(fwd, control.ss([[0.0]], [[1.0]], [[1.0]], [[0.0]], T))
    return control.feedback(control.series(fwd, Pd), 1).poles()


def matched_distance(a, b, scale=None):
    """Largest distance between two pole sets under the best one-to-one matching."""
    D = np.abs(a[:, None] - b[None, :])
    if scale is not None:
        D = D / scale[None, :]
    i, j = scipy.optimize.linear_sum_assignment(D)
    return float(np.max(D[i, j]))


@pytest.mark.parametrize("name", list(LOOPS))
@pytest.mark.parametrize("fs", [400.0, 2e3, 10e3, 100e3])
@pytest.mark.parametrize("delay", [0, 1])
def test_sampled_poles_equal_python_control(name, fs, delay):
    loop = make(name, fs, delay)
    z, zr = loop.sampled_poles(), python_control_poles(loop)
    assert z.size == zr.size == loop.plant.nstates + loop.controller.nstates + delay
    # Measured <= 6e-13: both are eigenvalues of similar matrices; 1e-9 leaves room for other BLAS
    # and for the near-double poles of the mass loop (sensitivity ~ sqrt(eps) only if they merged).
    assert matched_distance(z, zr) <= 1e-9
    st = loop.sampled_stability()
    assert st.max_abs_z == pytest.approx(np.max(np.abs(zr)), rel=1e-9)
    assert st.stable == bool(np.max(np.abs(zr)) < 1)


def test_stage_at_400_hz_is_unstable_and_at_10_khz_stable():
    """Issue: the paper's stage loop at fs = 400 Hz is unstable although the continuous loop is."""
    slow, fast = make("stage", 400.0), make("stage", 10e3)
    assert np.max(slow.base_linear_poles().real) < 0  # the continuous base-linear loop is stable
    assert not slow.sampled_stability().stable and slow.sampled_stability().max_abs_z > 1.5
    assert fast.sampled_stability().stable
    assert "UNSTABLE" in str(slow.sampled_stability())
    with pytest.raises(ValueError, match="UNSTABLE"):
        slow.settling_time(sampled=True)
    # the delay costs phase: at 2 kHz the loop is stable without it and unstable with it
    assert make("stage", 2e3).sampled_stability().stable
    assert not make("stage", 2e3, delay=1).sampled_stability().stable


@pytest.mark.parametrize("name", list(LOOPS))
@pytest.mark.parametrize("delay", [0, 1])
def test_sampled_poles_tend_to_the_continuous_ones(name, delay):
    """s = ln(z)/T tends to the continuous poles with an O(T) error: the ZOH acts as a delay of
    T/2 and the computational delay adds T, so with delay=1 the error is 3x larger (1.5 T vs 0.5 T).
    Measured ratios per decade of fs: 9.99-10.01; delay/no-delay 2.99-3.0."""
    cont = make(name, 1e4).base_linear_poles()
    errs = {}
    for fs in (1e5, 1e6, 1e7):
        for d in (0, 1):
            z = make(name, fs, d).sampled_poles()
            z = z[np.argsort(-np.abs(z))][:cont.size]  # drop the delay's extra pole near z = 0
            errs[fs, d] = matched_distance(np.log(z.astype(complex)) * fs, cont, np.abs(cont))
    for fs in (1e5, 1e6):
        assert errs[fs, delay] / errs[fs * 10, delay] == pytest.approx(10.0, rel=0.02)  # first order
    assert errs[1e7, delay] < 2e-4
    assert errs[1e6, 1] / errs[1e6, 0] == pytest.approx(3.0, rel=0.02)


@pytest.mark.parametrize("delay", [0, 1])
def test_kernel_runs_the_sampled_closed_loop(delay):
    """With A_rho = I (gamma = 1) the kernel is the linear recursion of sampled_closed_loop: the
    traces equal python-control's forced response of (A, B) with inputs [r, d], to round-off."""
    loop = make("stage", 10e3, delay, gamma=1.0)
    t = np.arange(2000) / loop.fs
    r = 30e-6 * np.sin(2 * np.pi * 40 * t)
    d = 0.02 * np.sin(2 * np.pi * 7 * t + 0.3)
    res = clegg.simulate(loop, t, r, d)
    A, B = loop.sampled_closed_loop()
    npl = loop.plant.nstates
    C = np.zeros((1, A.shape[0]))
    C[0, :npl] = np.asarray(loop.plant.C)[0]  # y = C_p x_p (the plant realisation the loop uses)
    sysd = control.ss(A, B, C, np.zeros((1, 2)), loop.T)
    y = control.forced_response(sysd, t, np.vstack([r, d])).outputs
    # 1e-9 of the signal scale: two evaluations of one linear recursion agree to round-off
    assert np.max(np.abs(res.y - y)) <= 1e-9 * np.max(np.abs(y))


def test_unstable_sampled_loop_grows_at_the_rate_of_its_largest_pole():
    """Kernel at fs = 400 Hz (stage, gamma = 1): |y| grows by max|z| per sample."""
    loop = make("stage", 400.0, gamma=1.0)
    st = loop.sampled_stability()
    t = np.arange(60) / loop.fs
    with pytest.warns(clegg.DivergenceWarning):
        res = clegg.simulate(loop, t, 30e-6)
    y = res.y[np.isfinite(res.y)]
    # envelope growth over the last 20 finite samples (the other modes have died out by
    # then): a log-linear fit of the running peak, within 2 % of ln max|z| per sample
    env = np.maximum.accumulate(np.abs(y))[-20:]
    rate = np.polyfit(np.arange(env.size), np.log(env), 1)[0]
    assert rate == pytest.approx(np.log(st.max_abs_z), rel=0.02)


def test_sampled_settling_time():
    loop = make("stage", 10e3)
    z = loop.sampled_poles()
    m = np.max(np.abs(z))
    assert loop.settling_time(5.0, sampled=True) == pytest.approx(5.0 * loop.T / -np.log(m), rel=1e-12)
    # as fs grows the sampled settling time tends to the continuous one (O(T), see above)
    fine = make("stage", 1e6)
    assert fine.settling_time(sampled=True) == pytest.approx(fine.settling_time(), rel=1e-3)
    with pytest.raises(TypeError, match="sampled"):
        loop.settling_time(sampled=1)
    with pytest.raises(ValueError, match="n_tau"):
        loop.settling_time(0.0)


def test_hbeta_on_a_sampled_loop_reports_the_sampled_stability():
    slow, fast = make("stage", 400.0), make("stage", 10e3)
    r_slow, r_fast = clegg.hbeta(slow), clegg.hbeta(fast)
    # the continuous-time certificate exists for both (same plant and controller) ...
    assert clegg.hbeta(slow.plant, slow.controller).certified
    # ... but at 400 Hz the implemented loop is not certified, and the result says why
    assert r_slow.verdict == "not certified"
    assert "UNSTABLE" in r_slow.reason and "continuous-time H_beta: certified" in r_slow.reason
    assert r_slow.sampled.max_abs_z == pytest.approx(slow.sampled_stability().max_abs_z)
    assert r_fast.certified and r_fast.sampled.stable
    for r in (r_slow, r_fast):
        assert any("continuous-time certificate" in n for n in r.notes)
        assert r.to_dict()["sampled"]["fs"] == r.sampled.fs
    assert "continuous-time certificate" in str(r_fast) and "stable" in str(r_fast)
    # the (plant, controller) form has no sampling rate and reports none
    assert clegg.hbeta(fast.plant, fast.controller).sampled is None


def test_sampled_closed_loop_bad_input():
    real = systems.stage_controller().realization()
    with pytest.raises(ValueError, match="T"):
        clegg.loop.sampled_closed_loop(systems.stage_plant(), real, 0.0)
    with pytest.raises(ValueError, match="delay"):
        clegg.loop.sampled_closed_loop(systems.stage_plant(), real, 1e-4, delay=2)
    with pytest.raises(TypeError, match="plant and controller must not be given with a clegg.Loop"):
        clegg.hbeta(make("stage", 1e4), systems.stage_plant())
