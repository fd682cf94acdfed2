"""Controller arithmetic: the controller as a fixed-point target (an FPGA) runs it.

``Loop(..., arithmetic=FixedPoint(...))`` runs the controller's sample -- trigger, reset law,
reset, output, state update -- in two's-complement integers; the plant, the sensor and the
reference stay as they are (``docs/notes/fixed-point.md``). Every signal class has a *format*:
a signed word of ``word_bits`` bits whose integer ``n`` stands for ``n 2**-frac_bits``.

* ``input``: the measured error ``e``, converted from the sensor side once per sample;
* ``states``: the controller's state ``x`` (one fraction for all states, or one per state: the
  states of a controller may differ in magnitude by many decades);
* ``output``: the control signal ``u`` handed to the plant (``u = U 2**-frac_bits``);
* ``coefficients``: every entry of the discretized controller (``Ka Kb Kc Kd Rm Rn Tc Td``, and
  ``Wc Wd`` for the sector law), quantized once when the loop is packed; by default each entry
  has its own binary point, the most fractional bits with which it fits the word (as a
  constant of an FPGA design has its own type);
* ``accumulator``: the sums ``Td e + Tc x``, ``Rn e + Rm x``, ``Kd e + Kc x``, ``Kb e + Ka x``,
  each in a word of ``accumulator_bits`` whose fraction is that of the sum's destination plus
  ``guard_bits`` (the trigger's destination is the input format).

The integer operations, in the contract's order (``clegg.simulation.fixed_step``):

1. ``E = convert(e)``: ``e 2**f_in`` rounded (``rounding``), then fitted to the input word.
2. Every product ``c x`` is exact (words of at most 32 bits give products below ``2**62``); it is
   shifted to its sum's fraction ``f_dest + guard_bits`` (a right shift rounds by ``rounding``)
   and fitted to the accumulator's word; the sum is accumulated left to right, fitted after
   each addition.
3. The reset law reads the trigger's sum ``V`` (and ``W`` for the sector law) as an integer; a
   band or hysteresis ``delta`` is compared at its scale (``round(delta 2**(f_in + guard_bits))``).
4. A reset or a state update casts each row's sum to its state's format, the output's sum to
   the output format: a right shift by ``guard_bits``, rounded, then fitted.

"Fitted" is the ``overflow`` behaviour: ``"saturate"`` clamps to the word's range,
``"wrap"`` keeps the low ``word_bits`` bits (two's complement). Either way every fitting that
changed a value counts as one overflow, which runs report.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as V

#: Rounding of a right shift or of the input conversion: ``"round"`` (to nearest, halves up:
#: ``floor(t + 1/2)``) or ``"floor"`` (truncation towards minus infinity, a plain arithmetic shift).
ROUNDINGS = ("round", "floor")
#: What happens to a value outside its word: clamped, or its low bits kept (two's complement).
OVERFLOWS = ("saturate", "wrap")
#: Widest word of a signal or a coefficient (the product of two is exact in int64).
MAX_WORD_BITS = 32
#: Widest accumulator: the sum of two fitted values, and a rounding offset, stay exact in int64.
MAX_ACCUMULATOR_BITS = 62
#: Range of a format's fraction bits (negative: a scaled integer of step ``2**-frac_bits > 1``).
FRAC_BITS_RANGE = (-64, 128)
#: Largest shift of a product to its sum (either way): beyond it the formats are inconsistent.
MAX_SHIFT = 62
#: Rounding and overflow codes, as the kernels store them.
ROUND, FLOOR = 0, 1
SATURATE, WRAP = 0, 1


def _frac(name, value):
    return V.integer(name, value, low=FRAC_BITS_RANGE[0], high=FRAC_BITS_RANGE[1])


def _word(name, value, high=MAX_WORD_BITS):
    return V.integer(name, value, low=2, high=high)


def _pair(name, value):
    if not (isinstance(value, (tuple, list)) and len(value) == 2):
        raise TypeError(f"{name} must be a (word_bits, frac_bits) pair, got {value!r}")
    return value


@dataclass(frozen=True)
class FixedPoint:
    """The controller in fixed-point arithmetic (``Loop(..., arithmetic=FixedPoint(...))``).

    One format ``(word_bits, frac_bits)`` for every signal, or one per signal class by keyword;
    ``docs/notes/fixed-point.md`` states the integer step exactly. A value of a ``w``-bit
    format with ``f`` fractional bits is an integer ``n`` in ``[-2**(w-1), 2**(w-1) - 1]``
    standing for ``n 2**-f`` (in the signal's unit: the error in the plant output's unit, ``u``
    in the plant input's unit).

    Parameters
    ----------
    word_bits : int
        Bits of every signal's and coefficient's word, sign included, 2 to 32.
    frac_bits : int
        Fractional bits of every signal (-64 to 128; may exceed ``word_bits``).
    input, output : (int, int), optional
        ``(word_bits, frac_bits)`` of the measured error and of the control signal.
    states : (int, int or sequence of int), optional
        ``(word_bits, frac_bits)`` of the controller states; ``frac_bits`` one integer or one per
        state (in the discretized controller's state order, ``clegg.discretize``).
    coefficient_bits : int, optional
        Word of every coefficient (default ``word_bits``).
    coefficient_frac_bits : int, optional
        One binary point for every coefficient; by default (``None``) each coefficient gets the
        most fractional bits with which it fits its word.
    accumulator_bits : int
        Word of every sum, up to 62 bits (default 62).
    guard_bits : int, optional
        Fractional bits of a sum beyond its destination's (default: half the width the
        accumulator adds to the widest signal word, ``(accumulator_bits - word) // 2``).
    rounding : {"round", "floor"}
        Rounding of every right shift and of the input conversion (``"round"``: to nearest,
        halves up; ``"floor"``: truncation, a plain arithmetic shift).
    overflow : {"saturate", "wrap"}
        Fitting of a value outside its word: clamp, or keep the low bits. Every fitting that
        changes a value counts as an overflow, which runs report.
    """

    word_bits: int = 32
    frac_bits: int = 16
    input: object = None
    states: object = None
    output: object = None
    coefficient_bits: int = None
    coefficient_frac_bits: int = None
    accumulator_bits: int = MAX_ACCUMULATOR_BITS
    guard_bits: int = None
    rounding: str = "round"
    overflow: str = "saturate"

    def __post_init__(self):
        set_ = object.__setattr__
        set_(self, "word_bits", _word("word_bits", self.word_bits))
        set_(self, "frac_bits", _frac("frac_bits", self.frac_bits))
        for name in ("input", "output"):
            v = (self.word_bits, self.frac_bits) if getattr(self, name) is None else _pair(name, getattr(self, name))
            set_(self, name, (_word(f"{name} word_bits", v[0]), _frac(f"{name} frac_bits", v[1])))
        v = (self.word_bits, self.frac_bits) if self.states is None else _pair("states", self.states)
        fr = v[1]
        if isinstance(fr, (list, tuple, np.ndarray)):
            fr = tuple(_frac(f"states frac_bits[{i}]", f) for i, f in enumerate(fr))
            if not fr:
                raise ValueError("states: frac_bits is an empty sequence; give one integer or one per state")
        else:
            fr = _frac("states frac_bits", fr)
        set_(self, "states", (_word("states word_bits", v[0]), fr))
        set_(self, "coefficient_bits", self.word_bits if self.coefficient_bits is None
             else _word("coefficient_bits", self.coefficient_bits))
        if self.coefficient_frac_bits is not None:
            set_(self, "coefficient_frac_bits", _frac("coefficient_frac_bits", self.coefficient_frac_bits))
        widest = max(self.input[0], self.output[0], self.states[0])
        set_(self, "accumulator_bits", V.integer("accumulator_bits", self.accumulator_bits, low=widest,
                                                 high=MAX_ACCUMULATOR_BITS))
        g = (self.accumulator_bits - widest) // 2 if self.guard_bits is None else self.guard_bits
        set_(self, "guard_bits", V.integer("guard_bits", g, low=0, high=self.accumulator_bits - 2))
        set_(self, "rounding", V.choice("rounding", self.rounding, ROUNDINGS))
        set_(self, "overflow", V.choice("overflow", self.overflow, OVERFLOWS))

    @property
    def rounding_code(self):
        return ROUND if self.rounding == "round" else FLOOR

    @property
    def overflow_code(self):
        return SATURATE if self.overflow == "saturate" else WRAP

    def state_frac_bits(self, nc):
        """Fractional bits of each controller state.

        Parameters
        ----------
        nc : int
            Number of states of the discretized controller.

        Returns
        -------
        ndarray of int64
            ``nc`` fractional bits, in the discretized controller's state order.
        """
        fr = self.states[1]
        if isinstance(fr, tuple):
            if len(fr) != nc:
                raise ValueError(f"FixedPoint: states frac_bits gives {len(fr)} values, but the controller has {nc} "
                                 "states; give one integer or one per state")
            return np.array(fr, np.int64)
        return np.full(nc, fr, np.int64)

    def with_(self, **changes):
        """A copy with some fields changed."""
        import dataclasses
        return dataclasses.replace(self, **changes)

    def describe(self):
        """Plain data (``Loop.describe``): every field."""
        st = self.states
        return {"arithmetic": "fixed point", "word_bits": self.word_bits, "frac_bits": self.frac_bits,
                "input": list(self.input), "output": list(self.output),
                "states": [st[0], list(st[1]) if isinstance(st[1], tuple) else st[1]],
                "coefficient_bits": self.coefficient_bits, "coefficient_frac_bits": self.coefficient_frac_bits,
                "accumulator_bits": self.accumulator_bits, "guard_bits": self.guard_bits,
                "rounding": self.rounding, "overflow": self.overflow}

    def __str__(self):
        st = self.states
        sf = ",".join(map(str, st[1])) if isinstance(st[1], tuple) else str(st[1])
        cf = "own binary points" if self.coefficient_frac_bits is None else f"{self.coefficient_frac_bits} fractional"
        return (f"fixed point: input {self.input[0]}/{self.input[1]}, states {st[0]}/{sf}, output "
                f"{self.output[0]}/{self.output[1]} (word/fractional bits); coefficients {self.coefficient_bits}-bit, "
                f"{cf}; sums {self.accumulator_bits}-bit, {self.guard_bits} guard bits; {self.rounding}, "
                f"{self.overflow}")


class FixedPointWarning(RuntimeWarning):
    """A fixed-point controller is not the designed one: a nonzero coefficient of the discretized
    controller rounds to 0 in its word (``FixedPoint.coefficient_bits``), or (the subclass
    ``FixedPointOverflowWarning``) a run overflowed."""


class FixedPointOverflowWarning(FixedPointWarning):
    """A fixed-point controller overflowed in a run: a value left its word and was saturated or
    wrapped (``FixedPoint.overflow``). The results are those of the target with those overflows;
    the run's ``overflows`` and ``first_overflow_s`` say how many and when."""


def check_arithmetic(value):
    """``value`` if it is ``None`` (double precision) or a ``FixedPoint``, else a ``TypeError``."""
    if value is None or isinstance(value, FixedPoint):
        return value
    raise TypeError(f"arithmetic must be None (double precision) or a clegg.FixedPoint, got {value!r} "
                    f"({type(value).__name__})")
