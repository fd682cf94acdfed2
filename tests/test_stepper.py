"""ControllerStepper: the kernel's controller arithmetic one sample at a time. Oracle: the
batched kernel itself (clegg.simulate); fed a run's e_meas it must give that run's u bit for bit
(np.array_equal, no tolerance: both call clegg.simulation.step.controller_step in the same order)."""
import warnings

import numpy as np
import pytest
from bad_input_cases import refuses, stage
from export_cases import FIXED_LAWS, fixed_errors, fixed_loop, fixed_reference, other_loop, paper_loop, run

import clegg


@pytest.mark.parametrize("system", ["mass", "stage"])
@pytest.mark.parametrize("coords", ["tustin", "physical"])
@pytest.mark.parametrize("delay", [0, 1])
def test_stepper_reproduces_simulate_bit_for_bit(system, coords, delay):
    """Quantizer, noise and TR on the paper's loops, both reset coordinates, delay 0 and 1."""
    loop = paper_loop(system, coords, delay)
    res = run(loop)
    st = clegg.ControllerStepper(loop)
    assert st.hold_samples == loop.hold_samples == 13 and st.delay == delay
    np.testing.assert_array_equal(st.run(res.e_meas), res.u)
    # the last reset the stepper made is the simulation's last reset instant
    s = st.state
    assert s.k == res.t.size
    assert s.k_last == int(np.round(res.reset_times[-1] * loop.fs))
    # step by step, from a fresh state, gives the same numbers as run
    st.reset_state()
    assert st.state.k == 0 and st.state.k_last is None and st.state.last_sign == 0.0
    u = np.array([st.step(e) for e in res.e_meas[:800]])
    np.testing.assert_array_equal(u, res.u[:800])


def test_step_and_run_mix_and_state_is_a_copy():
    loop = other_loop("cglp2", "tustin", tr=True)
    res = run(loop)
    st = clegg.ControllerStepper(loop)
    a = st.run(res.e_meas[:5000])
    snap = st.state
    snap.x[:] = 1e9                      # a copy: changing it does not touch the stepper
    b = np.array([st.step(e) for e in res.e_meas[5000:5100]])
    c = st.run(res.e_meas[5100:])
    np.testing.assert_array_equal(np.concatenate([a, b, c]), res.u)
    assert st.nstates == 6 and st.state.samples_since_reset >= 1


def test_without_time_regularization_every_crossing_may_reset():
    loop = paper_loop("mass", tr=False)
    res = run(loop)
    st = clegg.ControllerStepper(loop)
    assert st.hold_samples == 0
    np.testing.assert_array_equal(st.run(res.e_meas), res.u)


def test_reset_rule_on_a_hand_made_error():
    """Oracle: the per-sample order of docs/notes/sampled-data.md worked by hand. A Clegg integrator
    at T = 1 s with Tustin: u = xi + e/2, xi+ = xi + e, reset xi = 0, trigger e. For e = +1, 0, -1,
    -1, +1 and no hold the zero sample neither triggers nor replaces the last sign, so the resets
    are at samples 2 (+ to - across the zero) and 4, and u = 0.5, 1, -0.5, -1.5, 0.5 (exact in
    binary)."""
    loop = clegg.Loop(clegg.systems.mass_plant(), clegg.clegg_integrator(), fs=1.0)
    st = clegg.ControllerStepper(loop)
    u, resets, signs = [], [], []
    for e in [1.0, 0.0, -1.0, -1.0, 1.0]:
        before = st.state.k_last
        u.append(st.step(e))
        resets.append(st.state.k_last != before)
        signs.append(st.state.last_sign)
    assert u == [0.5, 1.0, -0.5, -1.5, 0.5]
    assert resets == [False, False, True, False, True]
    assert signs == [1.0, 1.0, -1.0, -1.0, 1.0]
    np.testing.assert_array_equal(st.state.x, [1.0])


def test_bad_arguments():
    loop = paper_loop("stage")
    with pytest.raises(TypeError, match="loop must be a clegg.Loop"):
        clegg.ControllerStepper(loop.controller)
    st = clegg.ControllerStepper(loop)
    with pytest.raises(TypeError, match="e must be a real number"):
        st.step("1")
    with pytest.raises(ValueError, match="e must be a finite number"):
        st.step(np.nan)
    with pytest.raises(ValueError, match="e must be a 1-D array"):
        st.run(np.zeros((2, 2)))
    with pytest.raises(ValueError, match="e must be finite"):
        st.run([0.0, np.inf])
    with pytest.raises(TypeError, match=r"e must be measured errors \(a 1-D array\), got strings"):
        st.run(["a"])
    assert st.state.k == 0           # nothing ran


# ---------------------------------------------------------------- fixed point
@pytest.mark.parametrize("law", list(FIXED_LAWS))
@pytest.mark.parametrize("rounding, overflow", [("round", "saturate"), ("floor", "wrap")])
def test_fixed_stepper_equals_a_python_loop_over_the_integer_step(law, rounding, overflow):
    """Oracle: a plain Python loop over clegg.simulation.fixed_step.controller_step_fixed on
    freshly quantized coefficients (export_cases.fixed_reference). Integers: equal, no tolerance,
    on 20 000 samples of sinusoids, noise and input-overflowing spikes with TR on, resets and
    overflows; u is U 2**-f_out exactly, the state and the overflow count after each chunk agree."""
    loop = fixed_loop(law, rounding, overflow)
    es = fixed_errors()
    U, X, resets, ovs, fc = fixed_reference(loop, es)
    assert resets.sum() > 20 and ovs[-1] > 0
    st = clegg.ControllerStepper(loop)
    assert st.hold_samples == loop.hold_samples > 0 and st.arithmetic is loop.arithmetic
    ends = [0, 1, 7000, 7001, 20000]
    u = []
    for a, b in zip(ends[:-1], ends[1:]):            # run, step and run mixed
        u.append(st.run(es[a:b]) if b - a > 1 else [st.step(es[a])])
        s = st.state
        np.testing.assert_array_equal(s.X, X[b - 1])
        assert s.overflows == st.overflows == ovs[b - 1] and s.k == b
        np.testing.assert_array_equal(s.x, X[b - 1] * 2.0 ** -fc.f_x)
    np.testing.assert_array_equal(np.concatenate(u), U * 2.0 ** -fc.f_out)
    assert s.k_last == int(np.flatnonzero(resets)[-1])


@pytest.mark.parametrize("law, rounding, overflow, delay", [("zero_crossing", "round", "saturate", 0),
                                                         ("band", "floor", "wrap", 1),
                                                         ("sector", "round", "wrap", 0),
                                                         ("hysteresis", "floor", "saturate", 1)])
def test_fixed_stepper_reproduces_simulate_bit_for_bit(law, rounding, overflow, delay):
    """Oracle: the fixed-point kernel (clegg.simulate of a loop with arithmetic): fed a run's
    e_meas the stepper gives its u exactly and counts the same overflows (9-bit quantizer,
    noise, TR, states 8 x too small, a reference that drives them into overflow)."""
    loop = fixed_loop(law, rounding, overflow, delay=delay, squeeze=8.0).with_(
        sensor=clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9), clegg.white_noise(2e-6, seed=3)))
    t = np.arange(12000) / loop.fs
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")      # the run reports its overflows in a warning too
        res = clegg.simulate(loop, t, 3e-3 * np.sin(2 * np.pi * 40 * t))
    if getattr(res, "overflows", None) is None:
        pytest.skip("clegg.simulate has no fixed-point kernel in this tree (its result counts no overflows)")
    st = clegg.ControllerStepper(loop)
    np.testing.assert_array_equal(st.run(res.e_meas), res.u)
    assert st.overflows == res.overflows > 0 and res.n_resets > 10


def test_fixed_counts_are_the_float_path():
    """step_counts / run_counts on E give the U of step / run on e = E 2**-f_in (the input
    conversion maps that e back to E exactly), also for E beyond the input word (fitted, counted)."""
    loop = fixed_loop("band", "round", "wrap")
    fc = clegg.ControllerStepper(loop).coefficients
    rng = np.random.default_rng(2)
    E = rng.integers(-(2**17), 2**17, 3000)          # the 16-bit input word overflows
    a, b = clegg.ControllerStepper(loop), clegg.ControllerStepper(loop)
    U = a.run_counts(E)
    u = b.run(E * 2.0 ** -fc.f_in)
    np.testing.assert_array_equal(U * 2.0 ** -fc.f_out, u)
    assert a.overflows == b.overflows > 0
    np.testing.assert_array_equal(a.state.X, b.state.X)
    assert a.step_counts(np.int32(5)) == int(round(b.step(5 * 2.0 ** -fc.f_in) * 2.0 ** fc.f_out))
    assert U.dtype == np.int64 and a.state.X.dtype == np.int64


def test_fixed_reset_state_and_double_fields():
    loop = fixed_loop("zero_crossing")
    st = clegg.ControllerStepper(loop)
    st.run(fixed_errors(3000))
    assert st.overflows > 0
    st.reset_state()
    s = st.state
    assert st.overflows == s.overflows == 0 and s.k == 0 and s.k_last is None and not s.X.any()
    assert "fixed point: input 16/" in repr(st)
    d = clegg.ControllerStepper(paper_loop("mass"))
    assert d.state.X is None and d.state.overflows is None and d.overflows is None and d.coefficients is None


def test_fixed_bad_arguments():
    st = clegg.ControllerStepper(fixed_loop("zero_crossing"))
    with pytest.raises(TypeError, match="E must be an integer"):
        st.step_counts(1.5)
    with pytest.raises(TypeError, match="E must be an integer"):
        st.step_counts(True)
    with pytest.raises(ValueError, match=r"E: 2147483648 is outside \[-2147483648, 2147483647\]"):
        st.step_counts(2**31)
    with pytest.raises(TypeError, match="E must be a 1-D array of integers"):
        st.run_counts([0.5, 1.0])
    with pytest.raises(TypeError, match="E must be a 1-D array of integers"):
        st.run_counts(np.zeros((2, 2), int))
    with pytest.raises(ValueError, match="run_counts: this loop's controller runs in double precision"):
        clegg.ControllerStepper(paper_loop("mass")).run_counts([1])
    assert st.state.k == 0


# ---------------------------------------------------------------- bad inputs
BAD_INPUTS = [
    ("stepper loop not a Loop", lambda: clegg.ControllerStepper("x"), TypeError, "loop must be a clegg.Loop"),
    ("stepper step nan", lambda: clegg.ControllerStepper(stage()).step(np.nan), ValueError, "e must be a finite"),
    ("stepper step a string", lambda: clegg.ControllerStepper(stage()).step("1"), TypeError, "e must be a real"),
    ("stepper step an array", lambda: clegg.ControllerStepper(stage()).step([1.0, 2.0]), TypeError,
     "e must be a real number"),
    ("stepper run 2-D", lambda: clegg.ControllerStepper(stage()).run(np.ones((2, 2))), ValueError,
     "e must be a 1-D array"),
    ("stepper run inf", lambda: clegg.ControllerStepper(stage()).run([1.0, np.inf]), ValueError, "e must be finite"),
    ("stepper run strings", lambda: clegg.ControllerStepper(stage()).run(["a"]), TypeError, r"e must be .*got strings"),
    ("stepper run complex", lambda: clegg.ControllerStepper(stage()).run(np.array([1e-6 + 1j])), TypeError,
     "e must be measured errors .*complex"),
    ("stepper run [True]", lambda: clegg.ControllerStepper(stage()).run([True]), TypeError, "e must be .*booleans"),
    ("stepper run empty", lambda: clegg.ControllerStepper(stage()).run([]), None, None),  # steps nothing
    ("stepper e = 1e305", lambda: clegg.ControllerStepper(stage()).step(1e305), ValueError,
     r"e: magnitudes up to 1e\+305 are more than the controller's arithmetic carries"),
    ("stepper run e = 1e305", lambda: clegg.ControllerStepper(stage()).run([0.0, 1e305]), ValueError,
     r"e: magnitudes up to 1e\+305"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_case(call, exc, match):
    refuses(call, exc, match)
