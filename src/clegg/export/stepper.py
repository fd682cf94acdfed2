"""The sampled reset controller of a loop, one sample at a time (hardware in the loop, your own
plant models).

``ControllerStepper(loop).step(e)`` is steps 3-4 of the sampled loop's order-of-evaluation
contract (``clegg.simulation.step``): it calls the kernel's own ``controller_step`` with the
loop's discretized controller (``clegg.simulation.pack.loop_arrays``), so that fed with the
``e_meas`` trace of a ``clegg.simulate`` run it returns that run's ``u`` trace bit for bit.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numba import njit

from .. import _validate as V
from ..loop import Loop
from ..simulation.batch import loop_arrays
from ..simulation.cache import ensure_fresh
from ..simulation.pack import NO_RESET_YET, OVERFLOW_BOUND, SIGNAL_HEADROOM, loop_gain
from ..simulation.step import controller_step

# integer state: sample index of the next step, sample index of the last reset
_K, _K_LAST = 0, 1


@njit(cache=True)
def _advance(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd, law, law_p, hold_samples, x, law_state, ist, e, u):
    """Run ``controller_step`` over ``e`` into ``u``; the state (``x``, the law's state
    ``law_state = [last_sign, armed]``, ``ist``) is updated in place, so that a run continues
    where the previous one stopped."""
    k = ist[_K]
    k_last = ist[_K_LAST]
    ls = law_state[0]
    armed = law_state[1]
    xs = x.copy()
    for i in range(e.shape[0]):
        u[i], xs, _, ls, armed, k_last = controller_step(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd, law, law_p, xs, e[i],
                                                         ls, armed, k, k_last, hold_samples)
        k += 1
    x[:] = xs
    law_state[0] = ls
    law_state[1] = armed
    ist[_K] = k
    ist[_K_LAST] = k_last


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
    """

    x: np.ndarray
    last_sign: float
    armed: bool
    k: int
    k_last: int | None

    @property
    def samples_since_reset(self):
        """``k - k_last`` (``None`` before the first reset)."""
        return None if self.k_last is None else self.k - self.k_last


class ControllerStepper:
    """The discretized reset controller of a ``Loop``, stepped one sample at a time.

    Built from the loop's controller, ``fs``, time regularization (as the integer
    ``loop.hold_samples``), reset law and reset coordinates; the plant and sensor are not used. Each
    sample runs the kernel's ``clegg.simulation.step.controller_step`` (reset trigger on the
    last nonzero sign, hold, reset map, output, Tustin update), so the outputs equal those
    of ``clegg.simulate`` bit for bit when fed its ``e_meas`` trace.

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
    """

    def __init__(self, loop):
        if not isinstance(loop, Loop):
            raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
        a = loop_arrays(loop)
        self.loop = loop
        self._params = (a.Ka.ravel().copy(), a.Kb.copy(), a.Kc.copy(), float(a.Kd), a.Rm.ravel().copy(),
                        a.Rn.copy(), a.Tc.copy(), float(a.Td), a.Wc.copy(), float(a.Wd), int(a.law),
                        float(a.law_param), int(a.hold_samples))
        self._gain = loop_gain(a, controller_only=True)
        self._x = np.zeros(a.Ka.shape[0])
        self._law_state = np.zeros(2)  # [last_sign, armed]
        self._ist = np.zeros(2, np.int64)
        self._u1 = np.empty(1)
        self.reset_state()
        ensure_fresh((_advance,))    # it inlines controller_step: compiled from today's sources

    # ---------------------------------------------------------------- description
    @property
    def nstates(self):
        """Number of controller states."""
        return self._x.size

    @property
    def hold_samples(self):
        """Time-regularization hold in samples: a reset needs more samples than this since the last."""
        return self._params[-1]

    @property
    def delay(self):
        """Computational delay of the loop in samples (see the class notes: what to apply)."""
        return self.loop.delay

    @property
    def reset_coordinates(self):
        return self.loop.reset_coordinates

    @property
    def state(self):
        """A copy of the current state (``ControllerState``)."""
        k_last = int(self._ist[_K_LAST])
        return ControllerState(self._x.copy(), float(self._law_state[0]), bool(self._law_state[1]), int(self._ist[_K]),
                               None if k_last == NO_RESET_YET else k_last)

    # ---------------------------------------------------------------- stepping
    def reset_state(self):
        """Back to the initial state of a simulation: ``x = 0``, no sign seen, not armed, no reset
        yet, sample index 0."""
        self._x[:] = 0.0
        self._law_state[:] = 0.0
        self._ist[_K] = 0
        self._ist[_K_LAST] = NO_RESET_YET

    def step(self, e):
        """One sample: the controller output ``u_k`` for the measured error ``e_k``.

        Parameters
        ----------
        e : float
            Measured error ``r - y_meas`` at this sample (the plant output's unit).

        Returns
        -------
        float
            ``u_k`` (see the class notes for what to apply with a computational delay).
        """
        ev = self._inputs(np.array([V.real_scalar("e", e)]))
        _advance(*self._params, self._x, self._law_state, self._ist, ev, self._u1)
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
        _advance(*self._params, self._x, self._law_state, self._ist, ev, u)
        return u

    def _inputs(self, ev):
        """``ev`` after checking that its products with the controller's gains stay finite."""
        top = float(np.max(np.abs(ev))) if ev.size else 0.0
        if not top * self._gain * SIGNAL_HEADROOM <= OVERFLOW_BOUND:
            raise ValueError(f"e: magnitudes up to {top:.3g} are more than the controller's arithmetic carries (at "
                             f"most {OVERFLOW_BOUND / (self._gain * SIGNAL_HEADROOM):.3g}: |e| times its largest gain "
                             f"{self._gain:.3g} must stay far below {OVERFLOW_BOUND:g}); express e in a smaller unit")
        return ev

    def __repr__(self):
        return (f"ControllerStepper({self.loop.controller.name}, fs={self.loop.fs:g} Hz, "
                f"hold={self.hold_samples} samples, law={self.loop.reset_law.kind!r}, "
                f"coordinates={self.reset_coordinates!r}, delay={self.delay})")
