"""The sampled reset controller of a loop, one sample at a time (hardware in the loop, your own
plant models).

``ControllerStepper(loop).step(e)`` is steps 3-4 of the sampled loop's order-of-evaluation
contract (``clegg.simulation.step``): it calls the kernel's own ``controller_step_into`` with the
loop's discretized controller (``clegg.simulation.pack.loop_arrays``), so that fed with the
``e_meas`` trace of a ``clegg.simulate`` run it returns that run's ``u`` trace bit for bit.
For a loop with ``arithmetic=FixedPoint(...)`` it calls the integer step
``clegg.simulation.fixed_step.controller_step_fixed`` instead, on the loop's quantized
coefficients, and keeps the integer state and the overflow count.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import _validate as V
from ..loop import Loop
from ..simulation.batch import loop_arrays
from ..simulation.cache import ensure_fresh
from ..simulation.fixed_step import controller_step_fixed, fixed_coefficients, step_arguments
from ..simulation.pack import NO_RESET_YET, OVERFLOW_BOUND, SIGNAL_HEADROOM, loop_gain
from ..simulation.step import controller_step_into

# integer state: sample index of the next step, sample index of the last reset, overflows counted
_K, _K_LAST, _OVERFLOWS = 0, 1, 2
#: Integer inputs of ``step_counts`` / ``run_counts``: what the exported C step's ``int32_t`` carries.
COUNTS_RANGE = (-(2**31), 2**31 - 1)


@njit(cache=True)
def _advance(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd, law, law_p, hold_samples, x, law_state, ist, e, u):
    """Run ``controller_step_into`` over ``e`` into ``u``; the state (``x``, the law's state
    ``law_state = [last_sign, armed]``, ``ist``) is updated in place, so that a run continues
    where the previous one stopped."""
    k = ist[_K]
    k_last = ist[_K_LAST]
    ls = law_state[0]
    armed = law_state[1]
    xs = x.copy()
    work = np.empty_like(xs)       # the state updates' work buffer, once per run
    for i in range(e.shape[0]):
        u[i], xs, _, ls, armed, k_last = controller_step_into(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd, law, law_p, xs,
                                                              work, e[i], ls, armed, k, k_last, hold_samples)
        k += 1
    x[:] = xs
    law_state[0] = ls
    law_state[1] = armed
    ist[_K] = k
    ist[_K_LAST] = k_last


@njit(cache=True)
def _advance_fixed(C, SH, law, D, hold_samples, f_in, f_out, guard, words, rounding, overflow, X, law_state, ist, e,
                   U, u):
    """Run ``controller_step_fixed`` over ``e`` into ``U`` (integer outputs) and ``u`` (their
    values); the integer state ``X``, the law's state and ``ist`` (with the overflow count) are
    updated in place."""
    k = ist[_K]
    k_last = ist[_K_LAST]
    ov = ist[_OVERFLOWS]
    ls = law_state[0]
    armed = law_state[1]
    xs = X.copy()
    for i in range(e.shape[0]):
        u[i], U[i], xs, _, ls, armed, k_last, o = controller_step_fixed(C, SH, law, D, xs, e[i], ls, armed, k, k_last,
                                                                        hold_samples, f_in, f_out, guard, words,
                                                                        rounding, overflow)
        ov += o
        k += 1
    X[:] = xs
    law_state[0] = ls
    law_state[1] = armed
    ist[_K] = k
    ist[_K_LAST] = k_last
    ist[_OVERFLOWS] = ov


def fixed_arrays(loop, a):
    """The ``FixedCoefficients`` of a fixed-point ``loop`` from its ``LoopArrays`` ``a``."""
    fc = getattr(a, "fixed", None)
    return fc if fc is not None else fixed_coefficients(a, loop.arithmetic)


@dataclass(frozen=True)
class ControllerState:
    """A snapshot of a ``ControllerStepper``.

    Attributes
    ----------
    x : ndarray
        Controller state in the loop's reset coordinates (the Tustin state ``xi`` by default).
    last_sign : float
        Last nonzero sign of the reset trigger (``0.0`` before the first nonzero sample); under
        ``ResetBand``, the side the trigger was last seen on outside the band (``0.0`` after an
        entry).
    armed : bool
        Whether ``Hysteresis`` is armed (``|v| > delta`` seen since the last reset); False for
        the other laws.
    k : int
        Samples stepped so far.
    k_last : int or None
        Sample index of the last reset (``None``: no reset yet).
    X : ndarray of int64 or None
        Fixed point: the integer state (``x = X 2**-f_x`` per state, ``f_x`` the states'
        fractional bits); ``None`` in double precision.
    overflows : int or None
        Fixed point: fittings that changed a value (saturated or wrapped) so far; ``None`` in
        double precision.
    """

    x: np.ndarray
    last_sign: float
    armed: bool
    k: int
    k_last: int | None
    X: np.ndarray | None = None
    overflows: int | None = None

    @property
    def samples_since_reset(self):
        """``k - k_last`` (``None`` before the first reset)."""
        return None if self.k_last is None else self.k - self.k_last


class ControllerStepper:
    """The discretized reset controller of a ``Loop``, stepped one sample at a time.

    Built from the loop's controller, ``fs``, time regularization (as the integer
    ``loop.hold_samples``), reset law, reset coordinates and arithmetic; the plant and sensor are
    not used. Each sample runs the kernel's ``clegg.simulation.step.controller_step_into`` (reset
    trigger on the last nonzero sign, hold, reset map, output, Tustin update), so the outputs
    equal those of ``clegg.simulate`` bit for bit when fed its ``e_meas`` trace.

    With ``loop.arithmetic = FixedPoint(...)`` each sample is the integer step
    ``clegg.simulation.fixed_step.controller_step_fixed`` instead (the one definition the
    kernels and ``export_c`` follow): ``e`` is converted to the input format, the state is
    integers (``state.X``), ``u = U 2**-f_out``, and every fitting that saturated or wrapped a
    value is counted (``overflows``). ``step_counts`` / ``run_counts`` take the input as integers
    ``E`` (``e = E 2**-f_in``) and return the integer outputs ``U``: what the exported C
    ``NAME_step`` takes and returns.

    Parameters
    ----------
    loop : Loop

    Notes
    -----
    ``step`` returns ``u_k``, the output computed from ``e_k`` at this sample. With
    ``loop.delay == 0`` apply it to the plant now; with ``loop.delay == 1`` (one sample of
    computational delay, as the loop was simulated) hold the value returned at the previous
    sample during this one (``0`` before the first) and apply ``u_k`` at the next sample.
    ``simulate()``'s ``u`` trace is ``u_k`` in both cases.

    Examples
    --------
    >>> import numpy as np, clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), fs=10e3)
    >>> ctrl = clegg.ControllerStepper(loop)
    >>> u0 = ctrl.step(1e-6)                    # error in m, u in the plant's input unit
    >>> u = ctrl.run(np.full(99, 1e-6))         # 99 more samples in one compiled call
    >>> ctrl.state.k
    100

    In fixed point (32-bit words; the error with 40 fractional bits, steps of ``2**-40`` m):

    >>> fx = clegg.ControllerStepper(loop.with_(arithmetic=clegg.FixedPoint(32, 40, output=(32, 30))))
    >>> U = fx.run_counts(np.full(100, 2**20))   # e = 2**20 2**-40 m, about 1e-6 m
    >>> fx.state.X.dtype, fx.overflows
    (dtype('int64'), 0)
    """

    def __init__(self, loop):
        if not isinstance(loop, Loop):
            raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
        a = loop_arrays(loop)
        self.loop = loop
        self._hold = int(a.hold_samples)
        nc = a.Ka.shape[0]
        self._fc = None
        if loop.arithmetic is None:
            self._params = (a.Ka.ravel().copy(), a.Kb.copy(), a.Kc.copy(), float(a.Kd), a.Rm.ravel().copy(),
                            a.Rn.copy(), a.Tc.copy(), float(a.Td), a.Wc.copy(), float(a.Wd), int(a.law),
                            float(a.law_param), self._hold)
            self._gain = loop_gain(a, controller_only=True)
            self._x = np.zeros(nc)
        else:
            fc = self._fc = fixed_arrays(loop, a)
            C, SH = step_arguments(fc)
            self._params = (C, SH, int(a.law), np.int64(fc.delta), self._hold, int(fc.f_in), int(fc.f_out),
                            int(fc.guard), tuple(int(w) for w in fc.words), int(fc.rounding), int(fc.overflow))
            self._x = np.zeros(nc, np.int64)
        self._law_state = np.zeros(2)  # [last_sign, armed]
        self._ist = np.zeros(3, np.int64)
        self._u1 = np.empty(1)
        self._U1 = np.empty(1, np.int64)
        self.reset_state()
        # they inline controller_step / call controller_step_fixed: compiled from today's sources
        ensure_fresh((_advance,) if self._fc is None else (_advance_fixed,))

    # ---------------------------------------------------------------- description
    @property
    def nstates(self):
        """Number of controller states."""
        return self._x.size

    @property
    def hold_samples(self):
        """Time-regularization hold in samples: a reset needs more samples than this since the last."""
        return self._hold

    @property
    def delay(self):
        """Computational delay of the loop in samples (see the class notes: what to apply)."""
        return self.loop.delay

    @property
    def reset_coordinates(self):
        return self.loop.reset_coordinates

    @property
    def arithmetic(self):
        """The loop's ``FixedPoint``, or ``None`` (double precision)."""
        return self.loop.arithmetic

    @property
    def coefficients(self):
        """Fixed point: the quantized controller (``clegg.simulation.fixed_step.FixedCoefficients``:
        integer coefficients, their products' shifts, the formats); ``None`` in double precision."""
        return self._fc

    @property
    def overflows(self):
        """Fixed point: fittings that saturated or wrapped a value since ``reset_state`` (``None``
        in double precision)."""
        return None if self._fc is None else int(self._ist[_OVERFLOWS])

    @property
    def state(self):
        """A copy of the current state (``ControllerState``)."""
        k_last = int(self._ist[_K_LAST])
        k_last = None if k_last == NO_RESET_YET else k_last
        if self._fc is None:
            return ControllerState(self._x.copy(), float(self._law_state[0]), bool(self._law_state[1]),
                                   int(self._ist[_K]), k_last)
        X = self._x.copy()
        return ControllerState(X * np.exp2(-self._fc.f_x.astype(float)), float(self._law_state[0]),
                               bool(self._law_state[1]), int(self._ist[_K]), k_last, X, int(self._ist[_OVERFLOWS]))

    # ---------------------------------------------------------------- stepping
    def reset_state(self):
        """Back to the initial state of a simulation: ``x = 0``, no sign seen, not armed, no reset
        yet, sample index 0 (and no overflow counted)."""
        self._x[:] = 0
        self._law_state[:] = 0.0
        self._ist[_K] = 0
        self._ist[_K_LAST] = NO_RESET_YET
        self._ist[_OVERFLOWS] = 0

    def step(self, e):
        """One sample: the controller output ``u_k`` for the measured error ``e_k``.

        Parameters
        ----------
        e : float
            Measured error ``r - y_meas`` at this sample (the plant output's unit).

        Returns
        -------
        float
            ``u_k`` (see the class notes for what to apply with a computational delay); in fixed
            point ``U_k 2**-f_out``.
        """
        ev = self._inputs(np.array([V.real_scalar("e", e)]))
        self._advance(ev, self._u1, self._U1)
        return float(self._u1[0])

    def run(self, e):
        """Step through a whole array of errors in one compiled call.

        Parameters
        ----------
        e : array_like
            1-D array of measured errors, one per sample, finite (an empty array steps nothing).

        Returns
        -------
        ndarray
            ``u`` for each sample; the state is left after the last one (``step`` and ``run``
            can be mixed).
        """
        ev = self._inputs(V.array("e", e, scalar=False, min_size=0, what="measured errors"))
        u = np.empty(ev.size)
        self._advance(ev, u, np.empty(ev.size, np.int64))
        return u

    def step_counts(self, E):
        """Fixed point: one sample on the integer input ``E`` (``e = E 2**-f_in``); returns the
        integer output ``U`` (``u = U 2**-f_out``), as the exported C ``NAME_step`` does.

        Parameters
        ----------
        E : int
            The measured error in the input format, in ``[-2**31, 2**31 - 1]`` (the C step's
            ``int32_t``); outside the input word it is saturated or wrapped like any other value
            (and counted).

        Returns
        -------
        int
        """
        self._counts_only("step_counts")
        if isinstance(E, (bool, np.bool_)) or not isinstance(E, (int, np.integer)):
            raise TypeError(f"E must be an integer (the error in the input format's counts), got {E!r} "
                            f"({type(E).__name__})")
        self._advance(self._count_errors(np.array([E], np.int64)), self._u1, self._U1)
        return int(self._U1[0])

    def run_counts(self, E):
        """Fixed point: ``step_counts`` over an array in one compiled call (``NAME_run`` of the
        exported C).

        Parameters
        ----------
        E : array_like of int
            1-D array of the errors in the input format, in ``[-2**31, 2**31 - 1]``.

        Returns
        -------
        ndarray of int64
            ``U`` for each sample (``u = U 2**-f_out``).
        """
        self._counts_only("run_counts")
        Ev = np.asarray(E)
        if Ev.ndim != 1 or Ev.dtype.kind not in "iu":
            raise TypeError(f"E must be a 1-D array of integers (the errors in the input format's counts), got "
                            f"{Ev.ndim}-D {Ev.dtype}")
        U = np.empty(Ev.size, np.int64)
        self._advance(self._count_errors(Ev.astype(np.int64)), np.empty(Ev.size), U)
        return U

    def _counts_only(self, what):
        if self._fc is None:
            raise ValueError(f"{what}: this loop's controller runs in double precision (loop.arithmetic is None); "
                             "integer inputs need Loop(..., arithmetic=clegg.FixedPoint(...))")

    def _count_errors(self, Ev):
        """The errors ``E 2**-f_in`` (exact floats that the input conversion maps back to ``E``)."""
        lo, hi = COUNTS_RANGE
        if Ev.size and (Ev.min() < lo or Ev.max() > hi):
            bad = Ev[(Ev < lo) | (Ev > hi)][0]
            raise ValueError(f"E: {int(bad)} is outside [{lo}, {hi}] (the int32_t of the C step)")
        return Ev.astype(float) * 2.0 ** -self._fc.f_in

    def _advance(self, ev, u, U):
        if self._fc is None:
            _advance(*self._params, self._x, self._law_state, self._ist, ev, u)
        else:
            _advance_fixed(*self._params, self._x, self._law_state, self._ist, ev, U, u)

    def _inputs(self, ev):
        """``ev`` after checking that its products with the controller's gains stay finite (in
        fixed point the input conversion saturates or wraps instead, and counts it)."""
        if self._fc is not None:
            return ev
        top = float(np.max(np.abs(ev))) if ev.size else 0.0
        if not top * self._gain * SIGNAL_HEADROOM <= OVERFLOW_BOUND:
            raise ValueError(f"e: magnitudes up to {top:.3g} are more than the controller's arithmetic carries (at "
                             f"most {OVERFLOW_BOUND / (self._gain * SIGNAL_HEADROOM):.3g}: |e| times its largest gain "
                             f"{self._gain:.3g} must stay far below {OVERFLOW_BOUND:g}); express e in a smaller unit")
        return ev

    def __repr__(self):
        ar = "" if self._fc is None else f", {self.loop.arithmetic}"
        return (f"ControllerStepper({self.loop.controller.name}, fs={self.loop.fs:g} Hz, "
                f"hold={self.hold_samples} samples, law={self.loop.reset_law.kind!r}, "
                f"coordinates={self.reset_coordinates!r}, delay={self.delay}{ar})")
