"""The fixed-point simulation kernel (``clegg.simulation.fixed``) against independent oracles: a
plain Python loop that calls the integer controller step (``fixed_step.controller_step_fixed``,
itself checked against exact integers in ``tests/test_fixed_step.py``) and updates the plant in
Python floats; a run sliced across kernel calls; the double loop as the words grow; overflows."""
import warnings

import numpy as np
import pytest

import clegg
from clegg import systems
from clegg.simulation import batch, fixed_step, step
from clegg.simulation import pack as K
from clegg.simulation.pack import Packed
from clegg.simulation.sinusoid import first_sample_of_period

FS = 10e3
Q = 5000e-6 / 2**9  # the paper's mass sensor: 9 bits over 5 mm


def mass(**kw):
    """The paper's mass loop with its 9-bit quantizer (or ``sensor``)."""
    kw.setdefault("sensor", clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    return clegg.Loop(systems.mass_plant(), systems.mass_controller(), FS, **kw)


def sine(n, f=10.0, amp=1e-3):
    t = np.arange(n) / FS
    return t, amp * np.sin(2 * np.pi * f * t)


def _double_ranges(loop, es):
    """Largest |x_i| of the double controller driven by the errors ``es`` (per state)."""
    a = batch.loop_arrays(loop)
    nc = a.Ka.shape[0]
    Wc = np.zeros(nc) if a.Wc is None else a.Wc
    x, ls, arm, kl, top = np.zeros(nc), 0.0, 0.0, K.NO_RESET_YET, np.zeros(nc)
    for k, e in enumerate(es):
        _, x, _, ls, arm, kl = step.controller_step(a.Ka.ravel(), a.Kb, a.Kc, a.Kd, a.Rm.ravel(), a.Rn, a.Tc, a.Td,
                                                    Wc, a.Wd, a.law, a.law_param, x, e, ls, arm, k, kl,
                                                    a.hold_samples)
        top = np.maximum(top, np.abs(x))
    return top


def formats(loop, runs, word, shrink=1.0, **kw):
    """A ``FixedPoint`` of ``word``-bit signals whose binary points leave one bit of headroom above
    the largest |e|, |u| and |x_i| of the double loop over ``runs`` (``(t, r)`` pairs);
    ``shrink > 1`` makes every range that much too small (so that the words overflow)."""
    emax = umax = 0.0
    xmax = None
    for t, r in runs:
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", clegg.ConvergenceWarning)
            res = clegg.simulate(loop, t, r)
        emax, umax = max(emax, np.max(np.abs(res.e_meas))), max(umax, np.max(np.abs(res.u)))
        x = _double_ranges(loop, res.e_meas)
        xmax = x if xmax is None else np.maximum(xmax, x)

    def fb(m):
        return word - 2 - int(np.floor(np.log2(m / shrink)))
    return clegg.FixedPoint(word, 0, input=(word, fb(emax)), output=(word, fb(umax)),
                            states=(word, [fb(m) for m in xmax]), **kw)


def python_run(loop, r, d=None):
    """The sampled loop by ``scalar.run_one``'s order, in a plain Python loop: the plant in Python
    floats (the sums left to right, as the kernels evaluate them), the controller by
    ``controller_step_fixed``. Returns ``(y, y_meas, u, resets, overflows, first overflow k)``."""
    a = batch.loop_arrays(loop)
    fc = a.fixed
    C, SH = fixed_step.step_arguments(fc)
    Pa, Pb, Pc = a.Pa, a.Pb, a.Pc
    npl, nc = a.orders
    xp = [0.0] * npl
    X = np.zeros(nc, np.int64)
    ls, arm, kl, u_prev = 0.0, 0.0, K.NO_RESET_YET, 0.0
    rng = np.uint64(a.seed)
    ys, yms, us, resets = [], [], [], []
    n_ov, first = 0, -1
    for k in range(r.size):
        y = Pc[0] * xp[0]
        for j in range(1, npl):
            y = y + Pc[j] * xp[j]
        ym = y
        if a.noise_kind != step.NOISE_NONE:
            rng, nv = step.noise(rng, a.noise_kind, a.noise_level)
            rng = np.uint64(rng)
            ym = ym + nv
        if a.q > 0:
            ym = a.q * np.floor(ym / a.q + 0.5)
        e = r[k] - ym
        u, _, X, reset, ls, arm, kl, ov = fixed_step.controller_step_fixed(
            C, SH, a.law, fc.delta, X, e, ls, arm, k, kl, a.hold_samples, fc.f_in, fc.f_out, fc.guard, fc.words,
            fc.rounding, fc.overflow)
        if ov and first < 0:
            first = k
        n_ov += ov
        ua = u_prev if a.delay == 1 else u
        u_prev = u
        if d is not None:
            ua = ua + d[k]
        new = []
        for i in range(npl):
            v = Pb[i] * ua
            for j in range(npl):
                v = v + Pa[i, j] * xp[j]
            new.append(v)
        xp = new
        ys.append(y)
        yms.append(ym)
        us.append(u)
        resets.append(bool(reset))
    return np.array(ys), np.array(yms), np.array(us), np.array(resets), n_ov, first


CASES = {
    "quantized": dict(),
    "time regularization": dict(time_regularization=clegg.TimeRegularization.from_crossover(150.0, 2.5)),
    "reset band": dict(reset_law=clegg.ResetBand(Q)),
    "noise, delay": dict(sensor=clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9),
                                             clegg.white_noise(Q / 5, seed=7)), delay=1),
}


@pytest.fixture(scope="module")
def sixteen_bit():
    """16-bit formats of the mass loop for the 10 Hz, 1 mm sine (one per case)."""
    t, r = sine(3000)
    return {name: formats(mass(**kw), [(t, r)], 16) for name, kw in CASES.items()}


@pytest.mark.parametrize("name", list(CASES))
def test_kernel_equals_a_python_loop_of_the_integer_step(name, sixteen_bit):
    """simulate() of a fixed-point loop == the Python loop, bit for bit (identical floats and
    integers: no tolerance), with resets; 16-bit words make every rounding matter. With a
    disturbance in one case (the input's step 5)."""
    lf = mass(**CASES[name], arithmetic=sixteen_bit[name])
    t, r = sine(3000)
    d = 0.02 * np.sin(2 * np.pi * 3.0 * t) if name == "quantized" else None
    res = clegg.simulate(lf, t, r, d)
    y, ym, u, resets, n_ov, first = python_run(lf, r, d)
    np.testing.assert_array_equal(res.y, y)
    np.testing.assert_array_equal(res.y_meas, ym)
    np.testing.assert_array_equal(res.u, u)
    np.testing.assert_array_equal(res.reset_times, t[resets])
    assert res.n_resets > 10 and res.overflows == n_ov == 0 and np.isnan(res.first_overflow_s)
    # the integer controller is not the double one (a loop silently run in double would be): with
    # 16 bits the quantized loop's resets move, so the traces differ by no small bound
    ref = clegg.simulate(mass(**CASES[name]), t, r, d)
    assert np.max(np.abs(res.u - ref.u)) > 0


@pytest.mark.parametrize("overflow", ["saturate", "wrap"])
def test_small_words_overflow_and_the_result_says_so(overflow):
    """Formats 8x too small for the signals overflow: the kernel counts exactly the overflows
    of the Python loop (the same first sample), simulate() warns and reports them."""
    t, r = sine(2000)
    lp = mass()
    lf = lp.with_(arithmetic=formats(lp, [(t, r)], 12, shrink=8.0, overflow=overflow))
    with pytest.warns(clegg.FixedPointOverflowWarning, match="overflowed"):
        res = clegg.simulate(lf, t, r)
    y, _, u, _, n_ov, first = python_run(lf, r)
    np.testing.assert_array_equal(res.u, u)
    assert res.overflows == n_ov > 0 and res.first_overflow_s == t[first]
    assert "overflows" in repr(res)


def _sine_batch(loops, f, n_periods, cap):
    arrs = [batch.loop_arrays(lp) for lp in loops]
    fT = np.array([f / lp.fs for lp in loops])
    pk = Packed(arrs, amp=[1e-3] * len(loops), fT=fT, rec_from=[3] * len(loops), capacity=cap)
    return pk, first_sample_of_period(np.full(len(loops), 3 + n_periods), fT)


def test_a_run_sliced_across_calls_equals_one_run(monkeypatch):
    """The integer state, the overflow count and the first overflow are saved state: a batch
    advanced in many small slices ends with the buffers of one uninterrupted call, bit for bit
    (with TR, noise, delay and overflows)."""
    t, r = sine(2000, 37.0)
    base = mass(time_regularization=clegg.TimeRegularization(7e-4),
                sensor=clegg.Sensor(clegg.Quantizer(q=1e-6), clegg.white_noise(2e-7, seed=3)))
    fp = formats(base, [(t, r)], 16)
    small = formats(base, [(t, r)], 12, shrink=8.0)
    loops = [base.with_(arithmetic=fp), base.with_(delay=1, arithmetic=fp), base.with_(arithmetic=small)]
    one, stop = _sine_batch(loops, 37.0, 30, 40)
    batch.advance(one, np.arange(3), stop)
    monkeypatch.setattr(batch, "STEPS_PER_CALL", 997)
    monkeypatch.setattr(batch, "MIN_SLICE", 131)
    many, _ = _sine_batch(loops, 37.0, 30, 40)
    batch.advance(many, np.arange(3), stop // 3)
    batch.advance(many, [1], stop[1] // 2)
    batch.advance(many, np.arange(3), stop)
    for name in ("S", "IS", "FS", "stats"):
        np.testing.assert_array_equal(getattr(one, name), getattr(many, name), err_msg=name)
    assert one.overflows[2] > 0 and one.first_overflow[2] >= 0 and one.overflows[0] == 0
    assert (one.n_resets > 0).all()


def test_thirty_two_bits_give_the_double_s_sigma():
    """32-bit formats chosen from the double loop's signal ranges give S_sigma within 0.05 dB of
    double precision (ideal sensor). Reason: each signal is resolved to about 2**-30 of its range
    and every coefficient to 2**-31 of its value, so u differs from double by ~1e-8 relative
    (measured on this loop), which moves the periodic steady state's maxima of |e| by far less
    than 0.05 dB (0.6 %). (With the 9-bit quantizer the steady state is not periodic and its
    true-error maxima move by tenths of a dB for any change of the controller's last bits.)"""
    lp = mass(sensor=clegg.Sensor())
    f = np.array([20.0, 150.0, 600.0])
    A = 1e-3
    runs = [sine(int(0.5 * FS), fi, A) for fi in f]
    lf = lp.with_(arithmetic=formats(lp, runs, 32))
    ref = clegg.pseudo_sensitivity(lp, f, A)
    got = clegg.pseudo_sensitivity(lf, f, A)
    assert (got.overflows == 0).all() and got.converged.all()
    # each coefficient in its own binary point: |n| > 2**30 - 1 in a 32-bit word, half a step off
    # at most (measured: 3.6e-10)
    assert 0 < got.settings["coefficients"]["max_coefficient_error"] < 2.0 ** -30
    np.testing.assert_allclose(got.s_meas_db, ref.s_meas_db, atol=0.05)
    np.testing.assert_allclose(got.s_true_db, ref.s_true_db, atol=0.05)


def test_small_words_in_s_sigma_are_reported():
    """S_sigma with words that overflow: the points carry their overflow counts and warn."""
    lp = mass()
    t, r = sine(2000, 50.0)
    lf = lp.with_(arithmetic=formats(lp, [(t, r)], 12, shrink=8.0))
    with pytest.warns(clegg.FixedPointOverflowWarning, match="pseudo_sensitivity"):
        ps = clegg.pseudo_sensitivity(lf, [50.0], 1e-3)
    assert ps.overflows[0] > 0 and np.isfinite(ps.first_overflow_s[0])
    assert ps.rows()[0]["overflows"] == ps.overflows[0]


def test_what_cannot_run_fixed_point_is_refused(sixteen_bit):
    lf = mass(arithmetic=sixteen_bit["quantized"])
    t, r = sine(100)
    with pytest.raises(ValueError, match="arithmetic"):
        clegg.simulate(lf.with_(sensor=clegg.Sensor()), t, r, mode="continuous")
    a, b = batch.loop_arrays(lf), batch.loop_arrays(mass())
    with pytest.raises(ValueError, match="fixed-point loops"):
        Packed([a, b])
    pk = Packed([a], amp=[1e-3], fT=[0.001])
    with pytest.raises(ValueError, match="lanes=True"):
        batch.advance(pk, [0], 10, lanes=True)
    with pytest.raises(ValueError, match="generic=False"):
        batch.advance(pk, [0], 10, generic=False)
    assert a.batch_key != b.batch_key and a.orders == b.orders


def test_a_coefficient_that_rounds_to_zero_warns():
    """A common binary point too coarse for the small coefficients drops them: said in a warning
    and in the result."""
    lp = mass()
    fp = clegg.FixedPoint(16, 0, input=(16, 20), output=(16, 6), states=(16, 20), coefficient_bits=32,
                          coefficient_frac_bits=-6)
    lf = lp.with_(arithmetic=fp)
    with pytest.warns(clegg.FixedPointWarning, match="round to 0"):
        a = batch.loop_arrays(lf)
    t, r = sine(50)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")
        res = clegg.simulate(lf, t, r)
    assert res.arithmetic["zeroed_coefficients"] and res.arithmetic["max_coefficient_error"] == 1.0
    assert a.fixed is not None


def test_the_double_path_has_no_fixed_buffers():
    a = batch.loop_arrays(mass())
    pk = Packed([a])
    assert not pk.fixed and pk.FP.shape == (1, 0) and pk.overflows.tolist() == [0]
    res = clegg.simulate(mass(), *sine(100))
    assert res.overflows == 0 and res.arithmetic == {"arithmetic": "double"}


def test_the_analyses_of_the_ideal_controller_refuse_a_fixed_point_loop(sixteen_bit):
    """Margins, H_beta, the HOSIDF and the degraded band are of the ideal controller: a loop with
    arithmetic is refused, naming it; with arithmetic=None the same call is the ideal one."""
    lf = mass(arithmetic=sixteen_bit["quantized"])
    for call in (lambda lp: clegg.loop_margins(lp), lambda lp: clegg.hbeta(lp),
                 lambda lp: clegg.degraded_band(lp, 1e-3)):
        with pytest.raises(ValueError, match="arithmetic"):
            call(lf)
    assert clegg.loop_margins(lf.with_(arithmetic=None)).fc_hz == clegg.loop_margins(mass()).fc_hz


@pytest.mark.filterwarnings("ignore:setpoint_performance:RuntimeWarning")   # the overflowing loop does not settle
def test_sweep_multitone_and_setpoint_rows_carry_the_overflows():
    """Every driver reports a fixed-point loop's overflows: a sweep's rows, Monte Carlo samples,
    the multitone result and the set-point result (formats 8x too small: overflows; each warns)."""
    lp = mass(sensor=clegg.Sensor())
    t, r = sine(2000, 50.0)
    lf = lp.with_(arithmetic=formats(lp, [(t, r)], 12, shrink=8.0))
    with pytest.warns(clegg.FixedPointOverflowWarning, match="sweep"):
        sw = clegg.sweep(lf, {"gamma": [0.0, 0.5]}, [50.0], 1e-3, progress=False)
    assert all(row["overflows"] > 0 for row in sw.rows)
    plain = clegg.sweep(lp, {"gamma": [0.0]}, [50.0], 1e-3, progress=False)
    assert "overflows" not in plain.rows[0]          # the double path's table is unchanged
    with pytest.warns(clegg.FixedPointOverflowWarning, match="multitone"):
        m = clegg.multitone_sensitivity(lf, [50.0, 120.0], [1e-3, 0.5e-3])
    assert m.overflows > 0 and (m.overflows_single > 0).all()
    unc = clegg.Uncertainty(gain=clegg.Distribution.uniform(0.8, 1.2))
    with pytest.warns(clegg.FixedPointOverflowWarning, match="monte_carlo"):
        mc = clegg.monte_carlo(lf, unc, [50.0], 1e-3, n=3, progress=False)
    assert (mc.samples.per_point["overflows"] > 0).all()
    sp = clegg.point_to_point(1e-3, v_max=0.05, a_max=2.0, j_max=500.0)     # formats of a 1 um sine: a 1 mm move
    lf = lp.with_(arithmetic=formats(lp, [sine(2000, 50.0, 1e-6)], 12))
    with pytest.warns(clegg.FixedPointOverflowWarning):
        perf = clegg.setpoint_performance(lf, sp, band=1e-5, t_after=0.05)
    assert perf.overflows > 0 and np.isfinite(perf.first_overflow_s)


def test_the_command_fails_when_a_reported_run_overflowed(monkeypatch, capsys):
    """The CLI's rule for results that may be wrong: an overflow warning shown during a command
    makes it exit 1 ("failed"), after its output."""
    from clegg import cli

    def fake_check(args):
        warnings.warn("simulate: the fixed-point controller overflowed", clegg.FixedPointOverflowWarning, stacklevel=2)
        print("result")
        return 0
    monkeypatch.setattr(cli, "_cmd_check", fake_check)
    assert cli.main(["check", "mass"]) == 1
    err = capsys.readouterr().err
    assert "clegg: failed: simulate: the fixed-point controller overflowed" in err


def test_compile_kernels_of_a_fixed_point_loop_compiles_its_kernel(sixteen_bit):
    from clegg.simulation import paths
    lf = mass(arithmetic=sixteen_bit["quantized"])
    done = clegg.simulation.compile_kernels(lf)
    assert done in ([], ["the fixed-point simulation kernel (every order)"])
    assert paths.is_ready((paths.FIXED, 0, 0, ()), None, None)


def test_the_compile_notice_names_the_fixed_point_kernel():
    from clegg.simulation import compile_notice
    text = compile_notice.message(2, 4, "fixed", "fixed")
    assert text.startswith("compiling the fixed-point simulation kernel") and "every plant and controller order" in text


@pytest.mark.filterwarnings("ignore::clegg.FixedPointOverflowWarning")   # formats of a 10 Hz sine: a few at 150 Hz
def test_a_batch_of_fixed_point_and_double_loops_runs_each_in_its_arithmetic(sixteen_bit):
    """pseudo_sensitivity_batch with a fixed-point and a double loop of the same orders: two
    kernel batches (LoopArrays.batch_key), each case equal to its own pseudo_sensitivity."""
    lp = mass()
    lf = lp.with_(arithmetic=sixteen_bit["quantized"])
    f = [20.0, 150.0]
    from clegg.simulation.metrics import pseudo_sensitivity_batch
    both = pseudo_sensitivity_batch([(lf, f, 1e-3, "fixed"), (lp, f, 1e-3, "double")])
    for got, loop in zip(both, (lf, lp)):
        alone = clegg.pseudo_sensitivity(loop, f, 1e-3)
        np.testing.assert_array_equal(got.s_meas, alone.s_meas)
        np.testing.assert_array_equal(got.s_true, alone.s_true)
    assert not np.array_equal(both[0].s_meas_band, both[1].s_meas_band)
