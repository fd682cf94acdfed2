"""Edges of the fixed-point controller (``clegg.arithmetic``, ``clegg.simulation.fixed_step``):
exact rounding next to halves and beyond 2**52, a law parameter that vanishes at its scale,
zero coefficients whatever their formats."""
import warnings
from fractions import Fraction

import numpy as np
import pytest

import clegg
from clegg import systems
from clegg.arithmetic import ROUND, SATURATE, WRAP, FixedPointWarning
from clegg.simulation.batch import loop_arrays
from clegg.simulation.fixed_step import convert_input, fixed_coefficients


def _stage(**kw):
    return clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3, **kw)


def test_input_round_half_up_just_below_a_half():
    # e 2**f_in = 0.5 - 2**-54 (the largest double below 1/2): to nearest is 0; in double
    # t + 0.5 rounds to 1.0, so floor(t + 0.5) gives 1 (the exact oracle of test_fixed_step,
    # floor(Fraction(t) + 1/2), gives 0)
    t = 0.49999999999999994
    assert t < 0.5 and int(np.floor(Fraction(t) + Fraction(1, 2))) == 0
    assert int(convert_input(t, 0, 16, ROUND, SATURATE)[0]) == 0


def test_input_round_of_large_odd_integers_under_wrap():
    # t = 2**52 + 1 is an integer: round(t) = t, whose low 16 bits are 1; t + 0.5 rounds to even
    # (2**52 + 2), so the wrapped input is 2 (this matters under overflow="wrap" only)
    t = 2.0 ** 52 + 1.0
    assert int(convert_input(t, 0, 16, ROUND, WRAP)[0]) == 1


def test_band_delta_rounding_to_zero_is_said():
    # delta = 1e-12 at the trigger sum's scale 2**(8 + 23) is 0.002: round() gives 0, so the band
    # law compares last_sign V < 0, i.e. it becomes the zero-crossing law: warned when the loop is
    # packed, and named in the coefficient report
    from clegg.simulation.fixed import zeroed_coefficients
    loop = _stage(reset_law=clegg.ResetBand(1e-12), arithmetic=clegg.FixedPoint(16, 8))
    with pytest.warns(FixedPointWarning, match="reset law delta"):
        a = loop_arrays(loop)
    fc = fixed_coefficients(a, loop.arithmetic)
    assert a.law_param > 0 and fc.delta == 0
    assert "reset law delta" in zeroed_coefficients(a)
    with warnings.catch_warnings():
        warnings.simplefilter("error", FixedPointWarning)   # a delta that survives: no warning
        loop_arrays(loop.with_(reset_law=clegg.ResetBand(1e-6)))


def test_zero_coefficients_do_not_limit_the_formats():
    # the stage controller's trigger is e alone (Tc = 0); with the input at 60 fractional bits and
    # state 2 at 10 the (absent) products Tc[2] x2 would be shifted left by 65 bits: a zero
    # coefficient's product is 0 whatever its shift, the loop should be accepted
    # (a fix must also keep such a shift within [-62, 62] for the kernels' shift_fit)
    loop = _stage()
    a = loop_arrays(loop)
    assert not np.any(a.Tc)
    fp = clegg.FixedPoint(32, 60, output=(32, 10), states=(32, (40, 30, 10, 40)))
    fc = fixed_coefficients(a, fp)
    assert all(-62 <= int(s) <= 62 for v in fc.shifts.values() for s in np.ravel(v))
