"""Reset laws: when the reset element resets (``docs/notes/reset-laws.md``).

A law is a small frozen value given to ``Loop(..., reset_law=...)``. It decides, at each
sample, from the reset trigger ``v`` (the reset element's input, after ``C_pre`` and the
reset-shaping filter, in the unit of that signal), and for ``SectorReset`` from the reset
element's output before the reset ``w``, whether a reset is wanted; the time-regularization hold
(``clegg.TimeRegularization``) then allows it or skips it, for every law alike. The one
definition per law is ``clegg.simulation.step.reset_decision``; every mode follows it.

* ``ZeroCrossing()`` (the default): a sign change of ``v`` against its last nonzero sign.
* ``ResetBand(delta)``: ``v`` enters the band ``|v| < delta`` from the side it was last seen on
  outside it (``|v| > delta``), or jumps across it. ``ResetBand(0)`` is ``ZeroCrossing()``.
* ``Hysteresis(delta)``: the zero crossing, armed only once ``|v| > delta`` has been seen since
  the last reset (a debounce of a quantized trigger). ``Hysteresis(0)`` is ``ZeroCrossing()``.
* ``SectorReset(eps)``: a reset while ``v w < -eps w**2`` (input and output of the reset element
  leave the sector where they agree in sign).
"""
from __future__ import annotations

from dataclasses import dataclass
from typing import ClassVar

from . import _validate as V


@dataclass(frozen=True)
class _ParameterLaw:
    """What the laws with one float parameter (>= 0) share: its check, ``parameter``,
    ``describe`` and ``str``. A subclass declares the field and names it in ``_field``, with
    ``kind`` and the ``_label`` of its text."""

    _field: ClassVar[str]
    _label: ClassVar[str]

    def __post_init__(self):
        object.__setattr__(self, self._field, V.real_scalar(self._field, getattr(self, self._field),
                                                            nonnegative=True))

    @property
    def parameter(self):
        """The law's one float parameter (``delta`` or ``eps``, packed for the kernels)."""
        return getattr(self, self._field)

    def describe(self):
        """Plain data: kind and the parameter by name."""
        return {"law": self.kind, self._field: self.parameter}

    def __str__(self):
        return f"{self._label} {self._field} = {self.parameter:.4g}"


@dataclass(frozen=True)
class ZeroCrossing:
    """Reset at a sign change of the trigger ``v`` against its last nonzero sign (the paper's law).

    A sample with ``v == 0`` (common under quantization) neither triggers nor replaces the last
    nonzero sign. The default of ``clegg.Loop``.
    """

    kind: ClassVar[str] = "zero_crossing"

    @property
    def parameter(self):
        """The law's one float parameter (none: 0.0)."""
        return 0.0

    def describe(self):
        """Plain data: the law's kind (``clegg.Loop.describe``)."""
        return {"law": self.kind}

    def __str__(self):
        return "zero crossing"


@dataclass(frozen=True)
class ResetBand(_ParameterLaw):
    """Reset when the trigger ``v`` enters the band ``|v| < delta`` (a reset band).

    With ``a`` the side (+1 or -1) on which ``v`` was last seen outside the band (``|v| > delta``)
    since the last band entry (0: none): a reset is wanted at sample k when ``a != 0`` and
    ``a v_k < delta``; afterwards ``a = sign(v_k)`` if ``|v_k| > delta``, else 0 if the entry
    happened (reset or skipped by the hold), else unchanged. A sample on the edge ``|v| = delta``
    is outside neither side -- as a zero sample under ``ZeroCrossing`` -- so ``ResetBand(0)`` is
    ``ZeroCrossing()`` sample for sample.

    Parameters
    ----------
    delta : float
        Half-width of the band, >= 0, in the unit of the trigger ``v`` (the reset element's
        input: with the default controller structure the loop error, in the plant output's unit).
    """

    delta: float
    kind: ClassVar[str] = "band"
    _field: ClassVar[str] = "delta"
    _label: ClassVar[str] = "reset band"


@dataclass(frozen=True)
class Hysteresis(_ParameterLaw):
    """The zero crossing, armed only once ``|v| > delta`` has been seen since the last reset.

    At sample k a reset is wanted when ``v_k`` is nonzero, its sign differs from the last nonzero
    sign, and the law is armed. Afterwards the law is armed if ``|v_k| > delta`` (the sample of a
    reset counts), disarmed if a reset happened, else unchanged; it starts disarmed. A crossing
    skipped by the hold does not disarm it. ``Hysteresis(0)`` is ``ZeroCrossing()`` sample for
    sample.

    Parameters
    ----------
    delta : float
        Arming level, >= 0, in the unit of the trigger ``v`` (see ``ResetBand``).
    """

    delta: float
    kind: ClassVar[str] = "hysteresis"
    _field: ClassVar[str] = "delta"
    _label: ClassVar[str] = "hysteresis"


@dataclass(frozen=True)
class SectorReset(_ParameterLaw):
    """Reset while the reset element's input ``v`` and its output before the reset ``w`` leave
    the sector where they agree in sign: ``v w < -eps w**2``; flow otherwise.

    ``w`` is read from the controller's realization (R's output row). Under a partial reset
    (``|gamma| > 0``) the state may stay outside the sector after a reset, and the sampled law
    resets again at the next sample the hold allows. Refused for a reset-shaped controller (its
    trigger is not R's input).

    Parameters
    ----------
    eps : float
        Sector margin, >= 0, in the unit of ``v / w`` (0: reset as soon as the signs disagree).
    """

    eps: float = 0.0
    kind: ClassVar[str] = "sector"
    _field: ClassVar[str] = "eps"
    _label: ClassVar[str] = "sector reset"


#: The reset laws, by ``kind`` (study files, sweeps).
LAWS = {c.kind: c for c in (ZeroCrossing, ResetBand, Hysteresis, SectorReset)}


def law_spec(law):
    """A law as text: ``"zero_crossing"``, ``"band:DELTA"``, ``"hysteresis:DELTA"`` or
    ``"sector:EPS"`` (the parameter as ``repr`` of the float, exact); ``make_law`` reads it back.

    >>> law_spec(ResetBand(1e-5)), law_spec(ZeroCrossing())
    ('band:1e-05', 'zero_crossing')
    """
    law = check_law(law, "law")
    return law.kind if law.kind == "zero_crossing" else f"{law.kind}:{law.parameter!r}"


def make_law(kind, parameter=None, name="reset_law"):
    """The law of ``kind`` (a ``LAWS`` key, or a ``law_spec`` text ``"kind:parameter"``) with its
    parameter (``delta`` or ``eps``, >= 0; required for ``"band"`` and ``"hysteresis"``, 0 by
    default for ``"sector"``, refused for ``"zero_crossing"``). Errors name ``name``.

    >>> make_law("band", 2e-6), make_law("hysteresis:1e-05")
    (ResetBand(delta=2e-06), Hysteresis(delta=1e-05))
    """
    if not isinstance(kind, str):
        raise TypeError(f"{name} must be a string naming a reset law ({', '.join(LAWS)}), got {kind!r}")
    text = kind
    if ":" in kind:
        if parameter is not None:
            raise ValueError(f"{name}: {text!r} has its parameter after ':'; do not give it twice")
        kind, _, value = kind.partition(":")
        try:
            parameter = float(value)
        except ValueError:
            raise ValueError(f"{name}: the parameter of {text!r} must be a number, got {value!r}") from None
    if kind not in LAWS:
        raise ValueError(f"{name} must be one of {', '.join(LAWS)} (optionally 'kind:parameter'), got {text!r}")
    if kind == "zero_crossing":
        if parameter is not None:
            raise ValueError(f"{name}: the zero-crossing law has no parameter, got {text!r} with {parameter!r}")
        return ZeroCrossing()
    if parameter is None:
        if kind == "sector":
            return SectorReset()
        raise ValueError(f"{name}: the {kind!r} law needs its parameter delta (>= 0, the trigger's unit), "
                         f"e.g. '{kind}:1e-06'; got {text!r}")
    try:
        return LAWS[kind](parameter)
    except (TypeError, ValueError) as exc:
        raise type(exc)(f"{name}: {exc}") from None


def check_law(value, name="reset_law"):
    """``value`` if it is a reset law (``None``: ``ZeroCrossing()``); ``TypeError`` naming ``name`` otherwise."""
    if value is None:
        return ZeroCrossing()
    if not isinstance(value, tuple(LAWS.values())):
        raise TypeError(f"{name} must be a reset law (clegg.ZeroCrossing(), clegg.ResetBand(delta), "
                        f"clegg.Hysteresis(delta) or clegg.SectorReset(eps)), got {value!r} ({type(value).__name__})")
    return value


def require_zero_crossing(law, what):
    """Refuse an analysis ``what`` that assumes the zero-crossing law for another ``law``."""
    if not isinstance(law, ZeroCrossing):
        raise ValueError(f"{what} assumes the zero-crossing reset law; the loop's reset_law is {law!r}, which it "
                         "does not cover: simulate the loop (clegg.simulate, clegg.pseudo_sensitivity) instead")
