"""Word lengths from simulated signal ranges (``clegg.choose_fixed_point``, ``clegg.signal_ranges``).

Oracles: a brute-force search for the fraction rule; ``ControllerStepper`` stepped sample by
sample for the state ranges; the exact scaling of a homogeneous loop (ideal sensor, zero
crossing: every product and sum of the double run scales by ``2**k`` exactly) for the shift of
the fractions; and the integer controller step of ``clegg.simulation.fixed_step`` fed the double
run's error for "the chosen format holds the run's signals".
"""
from __future__ import annotations

import math

import numpy as np
import pytest
from bad_input_cases import refuses

import clegg
from clegg import systems
from clegg.design.wordlength import frac_bits_for
from clegg.simulation.batch import loop_arrays
from clegg.simulation.fixed_step import controller_step_fixed, fixed_coefficients, step_arguments
from clegg.simulation.pack import NO_RESET_YET

A = 30e-6


def stage(**kw):
    return clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3, **kw)


def quantized_stage():
    return stage(sensor=clegg.Sensor(clegg.Quantizer(q=80e-9)))


@pytest.fixture(scope="module")
def run():
    """A 0.3 s double run of the 80 nm stage at 20 Hz (resets, quantized error)."""
    loop = quantized_stage()
    t = np.arange(3000) / loop.fs
    return loop, clegg.simulate(loop, t, A * np.sin(2 * np.pi * 20 * t))


# ----------------------------------------------------------------------------- the fraction rule

def brute_frac(m, w, h):
    """The largest f in a wide range with m 2**h <= (2**(w-1) - 1) 2**-f, by exhaustive search in
    exact rational arithmetic (Python integers and Fractions)."""
    from fractions import Fraction
    need = Fraction(m) * 2 ** h
    top = (1 << (w - 1)) - 1
    ok = [f for f in range(-200, 260) if need <= Fraction(top) / (Fraction(2) ** f)]
    return max(ok)


@pytest.mark.parametrize("w,h", [(2, 0), (8, 0), (8, 3), (16, 1), (24, 1), (32, 0), (32, 3)])
def test_frac_rule_is_the_brute_force_largest_fraction(w, h):
    rng = np.random.default_rng(w * 10 + h)
    ms = list(10.0 ** rng.uniform(-12, 6, 40))
    ms += [2.0 ** k for k in (-20, -1, 0, 1, 7)]                          # powers of two
    ms += [math.nextafter(2.0 ** k, 0.0) for k in (-5, 0, 3)]            # just below them
    ms += [(2 ** (w - 1) - 1) / 2 ** (w - 1), (2 ** (w - 1) + 1) / 2 ** (w - 1)]  # at the word's top
    for m in ms:
        f = frac_bits_for(m, w, h)
        assert f == brute_frac(m, w, h), (m, w, h)
        margin = math.log2(((1 << (w - 1)) - 1) * 2.0 ** -f / m)
        # margin >= h by the rule; < h + 1 because f + 1 fails (1e-12: log2 round-off)
        assert h - 1e-12 <= margin < h + 1, (m, margin)


def test_frac_rule_shifts_by_exactly_k_when_scaled_by_two_to_the_k():
    for m in (3.7e-9, 1.0, 0.75, 1234.5):
        f0 = frac_bits_for(m, 24, 1)
        for k in (-7, -1, 1, 5, 30):
            assert frac_bits_for(math.ldexp(m, k), 24, 1) == f0 - k


# ----------------------------------------------------------------------------- the ranges

def test_ranges_equal_the_stepper_stepped_sample_by_sample(run):
    loop, res = run
    rg = clegg.signal_ranges(loop, runs=[res])
    e = res.r - res.y_meas
    assert rg.e_max == float(np.max(np.abs(e)))
    assert rg.u_max == float(np.max(np.abs(res.u)))
    assert rg.u_mismatch == 0.0                      # the same controller_step: bit for bit
    # oracle: ControllerStepper one sample at a time; a reset's state Rn e + Rm x from the
    # discretized controller (numpy), compared to 1e-12 relative (the two sums' order may differ)
    a = loop_arrays(loop)
    st = clegg.ControllerStepper(loop)
    xmax = np.zeros(st.nstates)
    resets = 0
    for k, ek in enumerate(e):
        x0 = st.state.x
        st.step(ek)
        s = st.state
        if s.k_last == k:
            resets += 1
            xmax = np.maximum(xmax, np.abs(a.Rm @ x0 + a.Rn * ek))
        xmax = np.maximum(xmax, np.abs(s.x))
    assert resets > 5                                # the run exercises the reset path
    np.testing.assert_allclose(rg.x_max, xmax, rtol=1e-12, atol=0)
    assert rg.n_samples == e.size and len(rg.runs) == 1


def test_sine_runs_cover_the_transient_and_match_their_own_simulation():
    loop = stage()
    rg = clegg.signal_ranges(loop, [40.0], A)
    assert rg.u_mismatch == 0.0
    assert rg.runs[0].startswith("sine 40 Hz") and rg.n_samples > 10 * 10e3 / 40
    # the same run simulated here, from rest: its largest |e| and |u| (the transient included)
    t = np.arange(rg.n_samples) / loop.fs
    res = clegg.simulate(loop, t, A * np.sin(2 * np.pi * 40.0 * t))
    assert rg.e_max == float(np.max(np.abs(res.r - res.y_meas))) and rg.u_max == float(np.max(np.abs(res.u)))
    k = rg.n_samples // 4
    assert rg.e_max > np.max(np.abs((res.r - res.y_meas)[-k:]))    # the transient's error is the largest


def test_fixed_point_loop_is_ranged_in_double(run):
    loop, res = run
    fp = clegg.FixedPoint(24, 30)
    a = clegg.signal_ranges(loop.with_(arithmetic=fp), runs=[res])
    b = clegg.signal_ranges(loop, runs=[res])
    assert a.fingerprint == b.fingerprint and np.array_equal(a.max_abs, b.max_abs)


# ----------------------------------------------------------------------------- the choice

def test_scaled_loop_gets_fractions_shifted_by_exactly_k():
    # an ideal sensor and the zero crossing: the loop is homogeneous, and scaling r by 2**k
    # scales every product and sum of the double run exactly (no rounding), so every signal's
    # range scales by 2**k bit for bit and every fraction moves by exactly -k
    loop = stage()
    ref = clegg.choose_fixed_point(loop, [30.0, 150.0], A, word_bits=20)
    for k in (-4, 3):
        ch = clegg.choose_fixed_point(loop, [30.0, 150.0], A * 2.0 ** k, word_bits=20)
        np.testing.assert_array_equal(ch.max_abs, ref.max_abs * 2.0 ** k)
        np.testing.assert_array_equal(ch.frac_bits, ref.frac_bits - k)


@pytest.mark.parametrize("w,h", [(16, 1), (24, 0), (32, 2)])
def test_margins_equal_the_headroom_within_one_bit(run, w, h):
    loop, res = run
    ch = clegg.choose_fixed_point(loop, runs=[res], word_bits=w, headroom_bits=h)
    assert np.all(ch.margin_bits >= h - 1e-12) and np.all(ch.margin_bits < h + 1)
    np.testing.assert_array_equal(ch.lsb, 2.0 ** -ch.frac_bits.astype(float))
    fp = ch.fixed_point
    assert fp.input == (w, int(ch.frac_bits[0])) and fp.output == (w, int(ch.frac_bits[1]))
    assert fp.states == (w, tuple(int(f) for f in ch.frac_bits[2:]))
    assert [r["signal"] for r in ch.rows()] == ["e", "u", "x[0]", "x[1]", "x[2]", "x[3]"]


def integer_controller(loop, fp, e):
    """The controller of ``loop`` in the integer arithmetic of ``fp`` fed the error sequence ``e``
    (open loop): ``(u, overflow count)``."""
    fc = fixed_coefficients(loop_arrays(loop), fp)
    C, SH = step_arguments(fc)
    a = loop_arrays(loop)
    X = np.zeros(a.Ka.shape[0], np.int64)
    ls, armed, k_last, total = 0.0, 0.0, NO_RESET_YET, 0
    u = np.empty(e.size)
    for k, ek in enumerate(e):
        u[k], _, X, _, ls, armed, k_last, ov = controller_step_fixed(
            C, SH, int(a.law), fc.delta, X, float(ek), ls, armed, k, k_last, int(a.hold_samples), fc.f_in, fc.f_out,
            fc.guard, fc.words, fc.rounding, fc.overflow)
        total += ov
    return u, total


@pytest.mark.parametrize("w", [16, 24, 32])
def test_chosen_format_holds_the_double_runs_signals(run, w):
    loop, res = run
    e = res.r - res.y_meas
    ch = clegg.choose_fixed_point(loop, runs=[res], word_bits=w, headroom_bits=1)
    u, ov = integer_controller(loop, ch.fixed_point, e)
    assert ov == 0
    # the integer controller's u follows the double one: within ~1e-3 of max|u| at 16 bits (the
    # states' resolution is 2**-14 of their range), tighter as the word grows
    err = np.max(np.abs(u - res.u)) / np.max(np.abs(res.u))
    assert err < {16: 3e-3, 24: 2e-5, 32: 1e-7}[w], err
    # the test can fail: two fractional bits more than the rule (no headroom left) overflow
    f = ch.frac_bits + 2
    tight = ch.fixed_point.with_(input=(w, int(f[0])), output=(w, int(f[1])), states=(w, tuple(map(int, f[2:]))))
    assert integer_controller(loop, tight, e)[1] > 0


def test_choice_from_given_ranges_equals_the_one_from_runs(run):
    loop, res = run
    rg = clegg.signal_ranges(loop, runs=[res])
    a = clegg.choose_fixed_point(loop, ranges=rg, word_bits=20)
    b = clegg.choose_fixed_point(loop, runs=[res], word_bits=20)
    assert a.fixed_point == b.fixed_point and a.ranges.fingerprint == rg.fingerprint


def test_results_round_trip(run, tmp_path):
    loop, res = run
    ch = clegg.choose_fixed_point(loop, runs=[res], word_bits=20)
    back = clegg.WordLengthChoice.load(ch.save(tmp_path / "c.json"))
    assert back.fixed_point == ch.fixed_point and np.array_equal(back.frac_bits, ch.frac_bits)


# ----------------------------------------------------------------------------- bad input

def _other_run():
    loop = stage()
    t = np.arange(200) / loop.fs
    return clegg.simulate(loop, t, A)


CASES = [
    ("loop", lambda: clegg.choose_fixed_point("stage", [10.0], A), TypeError, "loop must be a clegg.Loop"),
    ("word", lambda: clegg.choose_fixed_point(stage(), [10.0], A, word_bits=33), ValueError, "word_bits must be <= 32"),
    ("word type", lambda: clegg.choose_fixed_point(stage(), [10.0], A, word_bits=16.0), TypeError,
     "word_bits must be an integer"),
    ("headroom", lambda: clegg.choose_fixed_point(stage(), [10.0], A, word_bits=8, headroom_bits=7), ValueError,
     "headroom_bits must be <= 6"),
    ("headroom neg", lambda: clegg.choose_fixed_point(stage(), [10.0], A, headroom_bits=-1), ValueError,
     "headroom_bits must be >= 0"),
    ("rounding", lambda: clegg.choose_fixed_point(stage(), [10.0], A, rounding="up"), ValueError, "rounding"),
    ("overflow", lambda: clegg.choose_fixed_point(stage(), [10.0], A, overflow="clip"), ValueError, "overflow"),
    ("accumulator", lambda: clegg.choose_fixed_point(stage(), [10.0], A, word_bits=32, accumulator_bits=30),
     ValueError, "accumulator_bits must be >= 32"),
    ("nothing", lambda: clegg.signal_ranges(stage()), ValueError, "give freqs_hz and amplitude"),
    ("both", lambda: clegg.signal_ranges(stage(), [10.0], A, runs=[_other_run()]), ValueError, "not both"),
    ("nyquist", lambda: clegg.signal_ranges(stage(), [6000.0], A), ValueError, "freqs_hz must be below"),
    ("amplitude", lambda: clegg.signal_ranges(stage(), [10.0], -1.0), ValueError, "amplitude must be > 0"),
    ("runs type", lambda: clegg.signal_ranges(stage(), runs=[1.0]), TypeError, "runs\\[0\\] must be"),
    ("runs empty", lambda: clegg.signal_ranges(stage(), runs=[]), TypeError, "non-empty list"),
    ("other loop", lambda: clegg.signal_ranges(quantized_stage(), runs=[_other_run()]), ValueError,
     "not a double-precision run of this loop"),
    ("ranges type", lambda: clegg.choose_fixed_point(stage(), ranges={"e": 1.0}), TypeError,
     "ranges must be a clegg.SignalRanges"),
    ("ranges other", lambda: clegg.choose_fixed_point(quantized_stage(),
                                                      ranges=clegg.signal_ranges(stage(), runs=[_other_run()])),
     ValueError, "ranges are of another loop"),
    ("ranges and runs", lambda: clegg.choose_fixed_point(stage(), [10.0], A,
                                                         ranges=clegg.signal_ranges(stage(), runs=[_other_run()])),
     ValueError, "not both"),
    ("zero", lambda: clegg.choose_fixed_point(stage(), runs=[clegg.simulate(stage(), np.arange(50) / 10e3, 0.0)]),
     ValueError, "never excite"),
    ("frac", lambda: frac_bits_for(0.0, 16, 1), ValueError, "max_abs must be > 0"),
]


@pytest.mark.parametrize("call,exc,match", [c[1:] for c in CASES], ids=[c[0] for c in CASES])
def test_bad_input(call, exc, match):
    refuses(call, exc, match)


@pytest.mark.parametrize("w", [16, 32])
def test_chosen_format_does_not_overflow_in_the_closed_loop(run, w):
    """The fixed-point loop simulated closed (the kernel reading ``Loop.arithmetic``) on the same
    reference: no overflow with one bit of headroom (its signals differ from the double run's by
    the controller's rounding, far less than a factor of 2); two fractional bits more overflow."""
    loop, res = run
    ch = clegg.choose_fixed_point(loop, runs=[res], word_bits=w, headroom_bits=1)
    fx = clegg.simulate(loop.with_(arithmetic=ch.fixed_point), res.t, res.r)
    assert fx.overflows == 0 and np.isnan(fx.first_overflow_s)
    assert np.max(np.abs(fx.u)) <= ch.full_scale[1]
    f = ch.frac_bits + 2
    tight = ch.fixed_point.with_(input=(w, int(f[0])), output=(w, int(f[1])), states=(w, tuple(map(int, f[2:]))))
    with pytest.warns(clegg.FixedPointOverflowWarning):
        over = clegg.simulate(loop.with_(arithmetic=tight), res.t, res.r)
    assert over.overflows > 0 and over.first_overflow_s >= 0
