"""The integer controller step (``clegg.simulation.fixed_step``) against an independent oracle:
the same rules written with Python's unbounded integers and exact rationals, and the double
step as the word length grows."""
from fractions import Fraction

import numpy as np
import pytest

from clegg.arithmetic import FixedPoint
from clegg.simulation import fixed_step as F
from clegg.simulation.fixed_step import coefficient_frac_bits, fixed_coefficients
from clegg.simulation.pack import loop_arrays
from clegg.simulation.step import (
    LAW_BAND,
    LAW_HYSTERESIS,
    LAW_SECTOR,
    LAW_ZERO_CROSSING,
    controller_step,
    reset_decision,
)


def _fit(n, word, wrap):
    hi, lo = 2 ** (word - 1) - 1, -2 ** (word - 1)
    if lo <= n <= hi:
        return n, 0
    if wrap:
        r = n % (2 ** word)
        return (r - 2 ** word if r > hi else r), 1
    return (hi if n > hi else lo), 1


def _shift(p, sh, rnd_floor):
    """p 2**-sh, exactly, rounded (halves up) or floored: Python integers (no int64)."""
    q = Fraction(p, 2 ** sh) if sh >= 0 else Fraction(p * 2 ** -sh)
    return int(np.floor(q)) if rnd_floor else int(np.floor(q + Fraction(1, 2)))


def _mac(acc, c, x, sh, rnd_floor, acc_word, wrap):
    t, o1 = _fit(_shift(c * x, sh, rnd_floor), acc_word, wrap)
    s, o2 = _fit(acc + t, acc_word, wrap)
    return s, o1 + o2


def _oracle_step(fc, a, X, e, state, k, hold):
    """One controller sample by the written rules (``clegg.arithmetic``), in Python integers."""
    I, S = fc.ints, fc.shifts
    rf, wrap = fc.rounding == 1, fc.overflow == 1
    w_in, w_x, w_u, w_acc = fc.words
    t = Fraction(e) * Fraction(2) ** fc.f_in
    E, ov = _fit(int(np.floor(t)) if rf else int(np.floor(t + Fraction(1, 2))), w_in, wrap)

    def row(C, SC, i0, n, cd, scd):
        acc, o = _mac(0, int(cd), E, int(scd), rf, w_acc, wrap)
        for j in range(n):
            acc, o2 = _mac(acc, int(C[i0 + j]), X[j], int(SC[i0 + j]), rf, w_acc, wrap)
            o += o2
        return acc, o

    nc = len(X)
    V, o = row(I["Tc"], S["Tc"], 0, nc, I["Td"], S["Td"])
    ov += o
    ls, armed, k_last = state
    reset, ls, armed = reset_decision(float(V), 0.0, a.law, float(fc.delta), ls, armed, k, k_last, hold)
    if reset:
        new = []
        for i in range(nc):
            acc, o = row(I["Rm"].ravel(), S["Rm"].ravel(), i * nc, nc, I["Rn"][i], S["Rn"][i])
            xi, o2 = _fit(_shift(acc, fc.guard, rf), w_x, wrap)
            new.append(xi)
            ov += o + o2
        X = new
        k_last = k
    acc, o = row(I["Kc"], S["Kc"], 0, nc, I["Kd"], S["Kd"])
    U, o2 = _fit(_shift(acc, fc.guard, rf), w_u, wrap)
    ov += o + o2
    new = []
    for i in range(nc):
        acc, o = row(I["Ka"].ravel(), S["Ka"].ravel(), i * nc, nc, I["Kb"][i], S["Kb"][i])
        xi, o2 = _fit(_shift(acc, fc.guard, rf), w_x, wrap)
        new.append(xi)
        ov += o + o2
    return U, new, reset, (ls, armed, k_last), ov


@pytest.fixture(scope="module")
def mass_arrays():
    from clegg.paper.mass import mass_loops
    return loop_arrays(list(mass_loops())[0])


def _errors(n=1500, amp=1e-4, seed=1):
    rng = np.random.default_rng(seed)
    return amp * np.sin(np.arange(n) * 2 * np.pi * 0.003) + 1e-2 * amp * rng.standard_normal(n)


def _double_run(a, es):
    nc = a.Ka.shape[0]
    x, ls, arm, kl, us, xs = np.zeros(nc), 0.0, 0.0, -(1 << 62), [], []
    Wc = np.zeros(nc) if a.Wc is None else a.Wc
    for k, e in enumerate(es):
        u, x, _, ls, arm, kl = controller_step(a.Ka.ravel(), a.Kb, a.Kc, a.Kd, a.Rm.ravel(), a.Rn, a.Tc, a.Td, Wc,
                                               a.Wd, a.law, a.law_param, x, e, ls, arm, k, kl, 0)
        us.append(u)
        xs.append(np.abs(x))
    return np.array(us), np.max(xs, axis=0)


def _formats(word, es, xmax, umax, **kw):
    """One format per signal with one bit of headroom above each signal's largest magnitude."""
    fx = [word - 2 - int(np.floor(np.log2(m))) for m in xmax]
    return FixedPoint(word, word - 2 - int(np.floor(np.log2(np.max(np.abs(es))))), states=(word, fx),
                      output=(word, word - 2 - int(np.floor(np.log2(umax)))), **kw)


def _fixed_run(fc, a, es, hold=0):
    C, SH = F.step_arguments(fc)
    X = np.zeros(a.Ka.shape[0], np.int64)
    ls, arm, kl, out, ov_total = 0.0, 0.0, -(1 << 62), [], 0
    for k, e in enumerate(es):
        u, U, X, r, ls, arm, kl, ov = F.controller_step_fixed(C, SH, a.law, fc.delta, X, e, ls, arm, k, kl, hold,
                                                              fc.f_in, fc.f_out, fc.guard, fc.words, fc.rounding,
                                                              fc.overflow)
        out.append((u, int(U), [int(v) for v in X], bool(r)))
        ov_total += ov
    return out, ov_total


@pytest.mark.parametrize("rounding", ["round", "floor"])
@pytest.mark.parametrize("overflow", ["saturate", "wrap"])
def test_integer_step_equals_the_exact_oracle(mass_arrays, rounding, overflow):
    """Sample for sample the same integers as the written rules in unbounded integers, exactly
    (integers: no tolerance), on a run with resets; with 12-bit words so that roundings matter
    and the state words overflow under a too-small state format (overflow paths exercised)."""
    a = mass_arrays
    es = _errors(400)
    us, xmax = _double_run(a, es)
    fp = _formats(12, es, xmax / 8, np.max(np.abs(us)), rounding=rounding, overflow=overflow)
    fc = fixed_coefficients(a, fp)
    got, ov = _fixed_run(fc, a, es)
    X, state, ov_oracle, n_reset = [0] * a.Ka.shape[0], (0.0, 0.0, -(1 << 62)), 0, 0
    for k, e in enumerate(es):
        U, X, r, state, o = _oracle_step(fc, a, X, e, state, k, 0)
        ov_oracle += o
        n_reset += r
        assert (got[k][1], got[k][2], got[k][3]) == (U, X, r), k
        assert got[k][0] == U * 2.0 ** -fc.f_out
    assert ov == ov_oracle and ov > 0 and n_reset > 0


def test_large_words_converge_to_double(mass_arrays):
    """The fixed-point output approaches the double one as the words grow: the error falls by
    about 2**-8 per 8 bits (at least 30x per 8 bits here; coefficient and signal roundings both
    scale with 2**-word), and 32-bit words are within 1e-7 of the output's range."""
    a = mass_arrays
    es = _errors(1500)
    us, xmax = _double_run(a, es)
    umax = np.max(np.abs(us))
    errs = []
    for word in (16, 24, 32):
        fc = fixed_coefficients(a, _formats(word, es, xmax, umax))
        got, ov = _fixed_run(fc, a, es)
        assert ov == 0
        errs.append(np.max(np.abs(np.array([g[0] for g in got]) - us)) / umax)
    assert errs[0] / errs[1] > 30 and errs[1] / errs[2] > 30, errs
    assert errs[2] < 1e-7, errs


@pytest.mark.parametrize("law", [LAW_ZERO_CROSSING, LAW_BAND, LAW_HYSTERESIS, LAW_SECTOR])
def test_integer_reset_decision_equals_the_float_one(law):
    """On integers small enough to be exact in float, the integer law is ``reset_decision``."""
    rng = np.random.default_rng(3)
    for _ in range(3000):
        V, W, D = (int(v) for v in rng.integers(-6, 7, 3))
        D = abs(D)
        ls, armed = float(rng.integers(-1, 2)), float(rng.integers(0, 2))
        k, kl, hold = int(rng.integers(0, 10)), int(rng.integers(-3, 10)), int(rng.integers(0, 3))
        want = reset_decision(float(V), float(W), law, 0.0 if law == LAW_SECTOR else float(D), ls, armed, k, kl, hold)
        got = F.reset_decision_fixed(np.int64(V), np.int64(W), law, np.int64(D), ls, armed, k, kl, hold)
        assert tuple(got) == tuple(want), (V, W, D, ls, armed, k, kl, hold)


def test_fit_and_shift():
    """Saturation, two's-complement wrap and rounding of the primitives, by hand."""
    assert F.fit(np.int64(130), 8, 0) == (127, 1)
    assert F.fit(np.int64(-129), 8, 0) == (-128, 1)
    assert F.fit(np.int64(130), 8, 1) == (130 - 256, 1)
    assert F.fit(np.int64(-129), 8, 1) == (127, 1)
    assert F.fit(np.int64(100), 8, 1) == (100, 0)
    assert F.shift(np.int64(5), 1, 0) == 3 and F.shift(np.int64(-5), 1, 0) == -2   # halves up
    assert F.shift(np.int64(5), 1, 1) == 2 and F.shift(np.int64(-5), 1, 1) == -3   # floor
    assert F.shift(np.int64(3), -2, 0) == 12
    assert F.shift_fit(np.int64(1 << 40), -30, 0, 62, 0) == ((1 << 61) - 1, 1)     # left shift beyond int64
    assert F.convert_input(0.3, 4, 8, 0, 0) == (5, 0)                              # 4.8 -> 5
    assert F.convert_input(0.3, 4, 8, 1, 0) == (4, 0)
    assert F.convert_input(100.0, 4, 8, 0, 0) == (127, 1)
    assert F.convert_input(float("nan"), 4, 8, 0, 0) == (0, 1)


def test_coefficient_binary_points():
    """Each coefficient gets the most fractional bits with which it fits: 1.0 in 8 bits is
    64/64 (6 fractional bits: 127/128 < 1), 3.0 is 96/32, -0.75 is -96/128."""
    assert coefficient_frac_bits([1.0, 3.0, -0.75, 0.0], 8).tolist() == [6, 5, 7, 0]


def test_bad_formats_are_refused():
    with pytest.raises(ValueError, match="word_bits"):
        FixedPoint(40, 16)
    with pytest.raises(ValueError, match="rounding"):
        FixedPoint(16, 8, rounding="nearest")
    with pytest.raises(TypeError, match="states"):
        FixedPoint(16, 8, states=16)
    with pytest.raises(ValueError, match="accumulator_bits"):
        FixedPoint(32, 8, accumulator_bits=64)
    with pytest.raises(ValueError, match="states frac_bits gives 2 values"):
        FixedPoint(16, 8, states=(16, [8, 8])).state_frac_bits(4)
    with pytest.raises(TypeError, match="arithmetic"):
        from clegg.paper.mass import mass_loops
        list(mass_loops())[0].with_(arithmetic="int32")
