"""The controller's sample in fixed-point arithmetic: steps 3-4 of ``clegg.simulation.step``'s
contract in two's-complement integers (``clegg.arithmetic``, ``docs/notes/fixed-point.md``).

Integers are int64; a value of a ``word``-bit format lies in ``[-2**(word-1), 2**(word-1) - 1]``.
Signal and coefficient words have at most 32 bits (a product is exact, below ``2**62``), the
accumulator at most 62 (a sum of two fitted values, and a rounding offset, stays exact). Every
function returns, beside its value, how many fittings changed a value (the overflow count).

* ``fit(n, word, overflow)``: ``n`` in the word's range; saturated or wrapped (low bits kept)
  when outside it.
* ``shift(p, sh, rounding)``: ``p 2**-sh`` as an integer; ``sh > 0`` rounds (``ROUND``: to
  nearest, halves up, ``(p + 2**(sh-1)) >> sh``; ``FLOOR``: ``p >> sh``), ``sh <= 0`` is the
  exact ``p 2**-sh`` (fitted by the caller).
* ``mac(acc, c, x, sh, ...)``: ``acc + shift(c x, sh)``, the term fitted to the accumulator's
  word, the sum fitted again.

Every function is an ordinary ``@njit`` function (``NUMBA_DISABLE_JIT=1`` runs them as Python).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from ..arithmetic import FLOOR, FRAC_BITS_RANGE, MAX_SHIFT, WRAP
from .step import LAW_BAND, LAW_HYSTERESIS, LAW_SECTOR

#: Input conversions clamp ``e 2**f_in`` to this magnitude before converting to int64 (any
#: word's range lies well inside it; a clamped value always counts as an overflow).
_CLAMP = 2.0 ** 62


@njit(cache=True, inline="always")
def fit(n, word, overflow):
    """``(n fitted to a word-bit signed word, 1 if that changed it else 0)``."""
    hi = (np.int64(1) << (word - 1)) - 1
    lo = -hi - 1
    if lo <= n <= hi:
        return n, 0
    if overflow == WRAP:
        m = np.int64(1) << word
        r = n & (m - 1)            # low bits, in [0, 2**word)
        if r > hi:
            r -= m
        return r, 1
    return (hi if n > hi else lo), 1


@njit(cache=True, inline="always")
def shift(p, sh, rounding):
    """``p 2**-sh`` as an integer: right shifts (``sh > 0``) rounded by ``rounding``, left shifts
    exact (``|p| 2**-sh`` must stay below ``2**63``: the callers check it)."""
    if sh > 0:
        if rounding == FLOOR:
            return p >> sh
        return (p + (np.int64(1) << (sh - 1))) >> sh
    return p << (-sh)


@njit(cache=True, inline="always")
def shift_fit(p, sh, rounding, word, overflow):
    """``fit(shift(p, sh))``, with a left shift that would leave int64 counted as an overflow
    (saturated, or wrapped from the exact value's low bits)."""
    if sh < 0:
        lim = np.int64(1) << (62 + sh)       # |p| < 2**(62 + sh): p << -sh below 2**62
        if p >= lim or p < -lim:
            if overflow == WRAP:
                m = np.int64(1) << word
                r = (p << (-sh)) & (m - 1)   # the low word bits of the exact product
                hi = (np.int64(1) << (word - 1)) - 1
                return (r - m if r > hi else r), 1
            hi = (np.int64(1) << (word - 1)) - 1
            return (hi if p > 0 else -hi - 1), 1
    return fit(shift(p, sh, rounding), word, overflow)


@njit(cache=True, inline="always")
def convert_input(e, frac, word, rounding, overflow):
    """``(E, overflows)``: the measured error ``e`` (float) in the input format, ``e 2**frac``
    rounded by ``rounding`` (halves up, exactly: ``floor(t) + (t - floor(t) >= 1/2)``) and fitted;
    beyond ``2**62`` the value is clamped there first. An infinite ``e`` saturates, a NaN gives 0;
    both count as an overflow."""
    t = e * 2.0 ** frac
    if not np.isfinite(t):
        hi = (np.int64(1) << (word - 1)) - 1
        return (np.int64(0) if np.isnan(t) else (hi if t > 0 else -hi - 1)), 1
    n = np.floor(t)
    if rounding != FLOOR and t - n >= 0.5:    # exact: t + 0.5 would itself round
        n += 1.0
    ov = 0
    if n > _CLAMP:
        n, ov = _CLAMP, 1
    elif n < -_CLAMP:
        n, ov = -_CLAMP, 1
    r, o = fit(np.int64(n), word, overflow)
    return r, max(ov, o)


@njit(cache=True, inline="always")
def mac(acc, c, x, sh, rounding, acc_word, overflow):
    """``(acc + fit(shift(c x, sh)), overflows)`` fitted to the accumulator's word."""
    t, o1 = shift_fit(c * x, sh, rounding, acc_word, overflow)
    s, o2 = fit(acc + t, acc_word, overflow)
    return s, o1 + o2


@njit(cache=True)
def row_sum(C, SC, c0, X, Cd, SCd, E, rounding, acc_word, overflow):
    """``Cd E + C[c0] X0 + C[c0+1] X1 + ...`` in the accumulator, left to right (the contract's
    order), each product shifted by its own shift (``SCd``, ``SC[c0 + j]``): ``(sum, overflows)``."""
    acc, ov = mac(np.int64(0), Cd, E, SCd, rounding, acc_word, overflow)
    for j in range(X.shape[0]):
        acc, o = mac(acc, C[c0 + j], X[j], SC[c0 + j], rounding, acc_word, overflow)
        ov += o
    return acc, ov


@njit(cache=True)
def affine_fixed(M, SM, v, Sv, X, E, guard, rounding, acc_word, to_word, overflow):
    """``M X + v E`` row by row in the accumulator (``SM``, ``Sv``: the products' shifts), each
    row cast to its state's format (a right shift by ``guard``, rounded, fitted to ``to_word``):
    ``(new X, overflows)``."""
    n = X.shape[0]
    out = np.empty(n, np.int64)
    ov = 0
    for i in range(n):
        acc, o = row_sum(M, SM, i * n, X, v[i], Sv[i], E, rounding, acc_word, overflow)
        out[i], o2 = shift_fit(acc, guard, rounding, to_word, overflow)
        ov += o + o2
    return out, ov
@njit(cache=True, inline="always")
def reset_decision_fixed(V, W, law, D, last_sign, armed, k, k_last, hold_samples):
    """``clegg.simulation.step.reset_decision`` on the integer trigger ``V`` (and the reset
    element's integer output ``W``), with the law's parameter ``D`` at the accumulator's scale:
    the same rules, compared exactly in integers. ``last_sign`` and ``armed`` are the same float
    states (-1, 0, 1 and 0, 1). The sector law is the sign test (``eps = 0``) only."""
    allowed = (k - k_last) > hold_samples
    aV = V if V >= 0 else -V
    if law == LAW_BAND:
        # last_sign * V < D, with last_sign in {-1, 1}
        hit = (last_sign > 0.0 and V < D) or (last_sign < 0.0 and -V < D)
        if aV > D:
            last_sign = 1.0 if V > 0 else -1.0
        elif hit:
            last_sign = 0.0
        return hit and allowed, last_sign, armed
    if law == LAW_SECTOR:
        return ((V > 0 and W < 0) or (V < 0 and W > 0)) and allowed, last_sign, armed
    if V == 0:
        return False, last_sign, armed
    s = 1.0 if V > 0 else -1.0
    hit = last_sign != 0.0 and s != last_sign
    if law == LAW_HYSTERESIS:
        reset = hit and armed != 0.0 and allowed
        return reset, s, (1.0 if aV > D else (0.0 if reset else armed))
    return hit and allowed, s, armed


@njit(cache=True)
def controller_step_fixed(C, SH, law, D, X, e, last_sign, armed, k, k_last, hold_samples, f_in, f_out, guard,
                          words, rounding, overflow):
    """Steps 3-4 of the contract in fixed point: ``(u, U, X, reset, last_sign, armed, k_last,
    overflows)``.

    ``C`` and ``SH`` are the integer coefficients and their products' shifts
    (``FixedCoefficients``) as tuples in ``COEFFICIENTS`` order
    ``(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd)``, matrices flat row-major, ``Kd Td Wd`` int64
    scalars; ``X`` the integer state (int64 array), ``e`` the measured error (float), ``f_in`` /
    ``f_out`` the input's and the output's fractional bits, ``guard`` the sums' guard bits and
    ``words = (input, states, output, accumulator)`` word bits. ``u = U 2**-f_out`` is the control
    signal handed to the plant; ``X`` is a new array (the argument is not written).
    """
    Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd = C
    sKa, sKb, sKc, sKd, sRm, sRn, sTc, sTd, sWc, sWd = SH
    w_in, w_x, w_u, w_acc = words
    E, ov = convert_input(e, f_in, w_in, rounding, overflow)
    Vt, o = row_sum(Tc, sTc, 0, X, Td, sTd, E, rounding, w_acc, overflow)
    ov += o
    W = np.int64(0)
    if law == LAW_SECTOR:
        W, o = row_sum(Wc, sWc, 0, X, Wd, sWd, E, rounding, w_acc, overflow)
        ov += o
    reset, last_sign, armed = reset_decision_fixed(Vt, W, law, D, last_sign, armed, k, k_last, hold_samples)
    if reset:
        X, o = affine_fixed(Rm, sRm, Rn, sRn, X, E, guard, rounding, w_acc, w_x, overflow)
        ov += o
        k_last = k
    acc, o = row_sum(Kc, sKc, 0, X, Kd, sKd, E, rounding, w_acc, overflow)
    U, o2 = shift_fit(acc, guard, rounding, w_u, overflow)
    ov += o + o2
    X, o = affine_fixed(Ka, sKa, Kb, sKb, X, E, guard, rounding, w_acc, w_x, overflow)
    ov += o
    return U * 2.0 ** -f_out, U, X, reset, last_sign, armed, k_last, ov


def step_arguments(fc):
    """``(C, SH)`` tuples of ``controller_step_fixed`` from a ``FixedCoefficients``
    (flat int64 arrays; the scalar blocks as int64 scalars)."""
    def flat(d, n):
        v = np.asarray(d[n], np.int64)
        return np.int64(v) if v.ndim == 0 else np.ascontiguousarray(v.ravel())
    return tuple(flat(fc.ints, n) for n in COEFFICIENTS), tuple(flat(fc.shifts, n) for n in COEFFICIENTS)


# ----------------------------------------------------------------------------- a loop's coefficients

def coefficient_frac_bits(c, word):
    """The most fractional bits with which each coefficient of ``c`` fits a ``word``-bit word
    after rounding (0 for a zero coefficient): an int64 array of ``c``'s shape."""
    c = np.asarray(c, float)
    hi = float((1 << (word - 1)) - 1)
    out = np.zeros(c.shape, np.int64)
    for idx, v in np.ndenumerate(c):
        if v == 0.0:
            continue
        f = word - 2 - int(np.floor(np.log2(abs(v))))
        while f > FRAC_BITS_RANGE[0] and abs(round_to_integer(v * 2.0 ** f, "round")) > hi:
            f -= 1
        while f < FRAC_BITS_RANGE[1] and abs(round_to_integer(v * 2.0 ** (f + 1), "round")) <= hi:
            f += 1
        out[idx] = f
    return out


#: The discretized controller's coefficient blocks (``pack.LoopArrays`` names)
#: and whether each multiplies the input (``e``) or a state.
COEFFICIENTS = ("Ka", "Kb", "Kc", "Kd", "Rm", "Rn", "Tc", "Td", "Wc", "Wd")
INPUT_BLOCKS = ("Kb", "Kd", "Rn", "Td", "Wd")


@dataclass(frozen=True)
class FixedCoefficients:
    """The controller of one loop in integers, ready for the integer step.

    ``ints[name]`` are the coefficient blocks as int64 (``Ka``, ``Rm`` ``nc x nc``; ``Kb``,
    ``Kc``, ``Rn``, ``Tc``, ``Wc`` ``nc``; ``Kd``, ``Td``, ``Wd`` 0-d), ``shifts[name]`` the shift
    of each product to its sum's fraction (same shapes; positive: right, rounded), ``frac[name]``
    each coefficient's fractional bits. ``f_in``, ``f_out`` and ``f_x`` (per state) are the
    signals' fractional bits, ``words = (input, states, output, accumulator)`` their word bits,
    ``guard`` the sums' guard bits, ``delta`` the law's parameter at the trigger sum's scale.
    ``max_rel_error`` is the largest ``|c_q - c| / |c|`` over the nonzero coefficients but the
    negligible ones: ``negligible[name]`` marks the coefficients whose products would be shifted
    right by more than ``MAX_SHIFT`` bits (below one LSB of their sum whatever the operand), whose
    binary point is capped there.
    """

    ints: dict
    shifts: dict
    frac: dict
    f_in: int
    f_out: int
    f_x: np.ndarray
    words: tuple
    guard: int
    delta: int
    rounding: int
    overflow: int
    max_rel_error: float
    negligible: dict = None


def round_to_integer(t, rounding):
    """``t`` (floats) rounded to integers (floats): ``"round"`` to nearest with halves up, exactly
    (``floor(t) + (t - floor(t) >= 1/2)``; ``floor(t + 0.5)`` would round ``t + 0.5`` itself), or
    ``"floor"``."""
    n = np.floor(t)
    return n + ((t - n) >= 0.5) if rounding == "round" else n


def fixed_coefficients(arrays, fp):
    """Quantize the discretized controller ``arrays`` (``LoopArrays``) to ``fp``
    (``FixedPoint``): a ``FixedCoefficients``.

    Raises ``ValueError`` naming a coefficient that does not fit its word (with a given
    ``coefficient_frac_bits``), a product whose left shift to its sum exceeds ``MAX_SHIFT`` bits, and a
    ``SectorReset`` with ``eps > 0`` (its test ``v w < -eps w**2`` multiplies two sums; ``eps = 0``,
    the sign test, is exact).
    """
    if arrays.law == LAW_SECTOR and arrays.law_param > 0:
        raise ValueError(f"arithmetic: SectorReset(eps={arrays.law_param:g}) has no exact fixed-point test "
                         "(v w < -eps w**2 multiplies two sums); use eps = 0 or double precision")
    nc = arrays.Ka.shape[0]
    f_x = fp.state_frac_bits(nc)
    f_in, f_out, g = fp.input[1], fp.output[1], fp.guard_bits
    word_c = fp.coefficient_bits
    hi = (1 << (word_c - 1)) - 1
    # fraction of each row's sum: its destination's plus the guard bits
    dest = {"Ka": f_x, "Kb": f_x, "Rm": f_x, "Rn": f_x, "Kc": f_out, "Kd": f_out, "Tc": f_in, "Td": f_in,
            "Wc": f_in, "Wd": f_in}
    ints, shifts, frac, negligible = {}, {}, {}, {}
    rel = 0.0
    for name in COEFFICIENTS:
        raw = getattr(arrays, name)
        c = np.asarray(np.zeros(nc) if raw is None else raw, float)
        if fp.coefficient_frac_bits is None:
            fc = coefficient_frac_bits(c, word_c)
        else:
            fc = np.full(c.shape, fp.coefficient_frac_bits, np.int64)
        src = f_in if name in INPUT_BLOCKS else f_x            # fraction of what the coefficient multiplies
        d = dest[name]
        # the shift of each product to its sum is fc + base
        base = src[None, :] - (d[:, None] + g) if name in ("Ka", "Rm") else np.asarray(src - (d + g), np.int64)
        base = np.broadcast_to(np.asarray(base, np.int64), c.shape)
        # a product shifted right by more than MAX_SHIFT bits lies below one LSB of its sum for every
        # operand its word holds: the coefficient's binary point is capped there (its products then
        # vanish or nearly: round-off entries such as 1e-20 of a physical-coordinates reset map)
        cap = MAX_SHIFT - base
        capped = (fc > cap) & (c != 0)
        fc = np.where(fc > cap, cap, fc).astype(np.int64)
        n = round_to_integer(c * np.exp2(fc.astype(float)), fp.rounding)
        bad = np.abs(n) > hi
        if np.any(bad):
            i = int(np.flatnonzero(np.ravel(bad))[0])
            v = float(np.ravel(c)[i])
            raise ValueError(f"FixedPoint: the controller coefficient {name}[{i}] = {v:.6g} does not fit a "
                             f"{word_c}-bit word at coefficient_frac_bits = {fp.coefficient_frac_bits} (at most "
                             f"{hi * 2.0 ** -fp.coefficient_frac_bits:.6g}); leave coefficient_frac_bits = None (each "
                             "coefficient its own binary point) or widen coefficient_bits")
        ints[name] = n.astype(np.int64)
        frac[name] = fc
        negligible[name] = capped
        nz = (c != 0) & ~capped
        if np.any(nz):
            rel = max(rel, float(np.max(np.abs(n[nz] * np.exp2(-fc[nz].astype(float)) - c[nz]) / np.abs(c[nz]))))
        sh = np.asarray(fc + base, np.int64)
        # a zero integer multiplies to 0 whatever its shift: kept within the step's range, never refused
        sh = np.where(n == 0, np.clip(sh, -MAX_SHIFT, MAX_SHIFT), sh).astype(np.int64)
        if np.any(sh < -MAX_SHIFT):
            i = int(np.flatnonzero(np.ravel(sh < -MAX_SHIFT))[0])
            raise ValueError(f"FixedPoint: the product with {name}[{i}] would be shifted left by "
                             f"{-int(np.ravel(sh)[i])} bits to its sum (at most {MAX_SHIFT}): the signals' "
                             f"fractional bits are too far apart (input {f_in}, states {f_x.tolist()}, output {f_out})")
        shifts[name] = sh
    d = round_to_integer(arrays.law_param * 2.0 ** (f_in + g), "round")
    acc_hi = (1 << (fp.accumulator_bits - 1)) - 1
    delta = int(min(d, acc_hi))
    words = (fp.input[0], fp.states[0], fp.output[0], fp.accumulator_bits)
    return FixedCoefficients(ints, shifts, frac, f_in, f_out, f_x, words, g, delta, fp.rounding_code,
                             fp.overflow_code, rel, negligible)
