"""Loops -> the kernels' packed buffers, with named offsets.

Everything object-like is converted here, once, before a kernel runs (CONVENTIONS). A batch
of loops with the same plant order ``npl`` and controller order ``nc`` is held in

* ``P``  (n_loops x Layout.n_float)  float parameters: fixed scalars, then matrices row-major;
* ``IP`` (n_loops x N_IPARAM)        integer parameters;
* ``S``  (n_loops x Layout.n_state)  float state: plant and controller states and the scalars
                                     that carry a run across kernel calls;
* ``IS`` (n_loops x N_ISTATE)        integer state (sample index, last reset, noise generator);
* ``stats`` (n_loops x capacity x 3) per-period maxima of |e_true|, |e_meas| and resets.

A run stopped after any sample and continued by another kernel call gives exactly the
numbers of one uninterrupted run: everything a sample needs is in ``S``/``IS``.
Nothing above ``clegg.simulation`` knows this layout.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..discretize import sampled_loop_matrices, tustin_controller, zoh
from ..lti import abcd
from ..sensor import NOISE_KINDS
from .step import rng_state

# float parameters: fixed scalars first
F_Q, F_NOISE, F_AMP, F_FT, F_THRESH, F_KD, F_TD = range(7)
N_FIXED = 7
# integer parameters (I_HOLD: the time-regularization hold in samples, ``Loop.hold_samples``)
I_NOISE_KIND, I_QMODE, I_HOLD, I_DELAY, I_SEED, I_REC_FROM, I_R_ROW, I_D_ROW, I_DECIMATE = range(9)
N_IPARAM = 9
# float state scalars (after the plant and controller states)
S_LAST_SIGN, S_U_PREV, S_SIN, S_COS, S_CUR_E, S_CUR_EM, S_DIV_V = range(7)
N_SSCALAR = 7
# integer state
J_K, J_K_LAST, J_RNG, J_RESETS, J_CUR_P, J_CUR_RES, J_DIV_K, J_STATUS = range(8)
N_ISTATE = 8
#: ``IS[:, J_STATUS]``: still running / reached its stop sample / diverged.
RUNNING, DIVERGED = 0, 2
#: ``stats[b, p, :]``
ST_E_TRUE, ST_E_MEAS, ST_RESETS = 0, 1, 2
#: Magnitudes at or beyond this are overflow, not signal values: the kernels stop a loop whose
#: ``|u|`` reaches it, and it is the divergence threshold on ``|y|`` of a run given none.
OVERFLOW_BOUND = 1e300
#: Largest magnitude of an entry of a discretized plant or controller matrix: the sampled closed
#: loop multiplies up to three of them (``Kd Pb Pc``), which stays below ``OVERFLOW_BOUND``.
MAX_LOOP_GAIN = 1e100
#: ``IS[:, J_K_LAST]`` before the first reset: far enough in the past for any hold.
NO_RESET_YET = -(1 << 62)
#: ``IS[:, J_CUR_P]`` before the first sample: no period open (below any period index).
NO_PERIOD_YET = -(1 << 62)


@dataclass(frozen=True)
class Layout:
    """Offsets of the order-dependent blocks for plant order ``npl``, controller order ``nc``."""

    npl: int
    nc: int

    @property
    def PA(self):
        return N_FIXED

    @property
    def PB(self):
        return self.PA + self.npl * self.npl

    @property
    def PC(self):
        return self.PB + self.npl

    @property
    def KA(self):
        return self.PC + self.npl

    @property
    def KB(self):
        return self.KA + self.nc * self.nc

    @property
    def KC(self):
        return self.KB + self.nc

    @property
    def RM(self):
        return self.KC + self.nc

    @property
    def RN(self):
        return self.RM + self.nc * self.nc

    @property
    def TC(self):
        return self.RN + self.nc

    @property
    def n_float(self):
        return self.TC + self.nc

    # state
    @property
    def XP(self):
        return 0

    @property
    def XC(self):
        return self.npl

    @property
    def SS(self):
        """Offset of the float state scalars (``S_*``)."""
        return self.npl + self.nc

    @property
    def n_state(self):
        return self.SS + N_SSCALAR


@dataclass(frozen=True)
class LoopArrays:
    """One loop, discretized: everything the kernel needs (no Python objects)."""

    Pa: np.ndarray
    Pb: np.ndarray
    Pc: np.ndarray
    Ka: np.ndarray
    Kb: np.ndarray
    Kc: np.ndarray
    Kd: float
    Rm: np.ndarray
    Rn: np.ndarray
    Tc: np.ndarray
    Td: float
    q: float
    quant_mode: int
    noise_kind: int
    noise_level: float
    seed: int
    hold_samples: int
    delay: int
    coordinates: str

    @property
    def orders(self):
        return self.Pa.shape[0], self.Ka.shape[0]

    @property
    def deterministic(self):
        """No sensor noise: the run depends on nothing but the loop and the reference."""
        return self.noise_kind == 0

    @property
    def ideal_sensor(self):
        return self.noise_kind == 0 and self.q == 0.0


def loop_arrays(loop):
    """Discretize ``loop`` (exact ZOH plant, Tustin controller) into ``LoopArrays``.

    Raises ``ValueError`` when a discretized matrix is not finite (gains whose products with the
    sample time overflow floating point)."""
    T = loop.T
    Ap, Bp, Cp, _ = abcd(loop.plant)
    with np.errstate(over="ignore", invalid="ignore"):
        Pa, Pb = zoh(Ap, Bp, T)
        dc = tustin_controller(loop.controller.realization(), T, loop.reset_coordinates)
    for what, mats in (("plant", (Pa, Pb, Cp)), ("controller", (dc.Ad, dc.Bd, dc.Cd, dc.Dd, dc.Rm, dc.Rn, dc.Ctd,
                                                                 dc.Dtd))):
        top = max(float(np.max(np.abs(m), initial=0.0)) for m in mats)
        if not top <= MAX_LOOP_GAIN:
            raise ValueError(f"{what}: its matrices discretized at fs = {loop.fs:g} Hz reach {top:.3g}, more than "
                             f"{MAX_LOOP_GAIN:g} (products of the loop's signals and gains would overflow floating "
                             "point); rescale its units or gains (or narrow the distribution that drew them)")
    s = loop.sensor
    nz = s.noise
    qz = s.quantizer
    mode = "round" if qz is None else qz.mode
    return LoopArrays(Pa, Pb, Cp[0].copy(), dc.Ad, dc.Bd, dc.Cd, dc.Dd, dc.Rm, dc.Rn, dc.Ctd, dc.Dtd,
                      s.q, 1 if mode == "floor" else 0,
                      0 if s.noise_level == 0 else NOISE_KINDS[nz.kind],
                      s.noise_level, 0 if nz is None else nz.seed,
                      loop.hold_samples, loop.delay, loop.reset_coordinates)


#: Decades kept free between the largest value a run may legitimately reach (its divergence bound
#: times the loop's largest gain) and ``OVERFLOW_BOUND``, for controller states that exceed the
#: error by more than the largest matrix entry (integrators, slow poles).
SIGNAL_HEADROOM = 1e10


def loop_gain(a, controller_only=False):
    """Largest magnitude of the discretized loop's entries (at least 1): how much one step can
    amplify a signal."""
    mats = [a.Ka, a.Kb, a.Kc, a.Kd, a.Rm, a.Rn, a.Tc, a.Td]
    if not controller_only:
        mats += [a.Pa, a.Pb, a.Pc]
    return max([1.0] + [float(np.max(np.abs(m))) if np.size(m) else 0.0 for m in mats])


def check_signal_scale(a, factor, signals):
    """Refuse signals the loop's arithmetic cannot carry, naming them.

    ``signals`` maps argument names to their largest magnitude; ``factor`` is the run's divergence
    factor (its bound on ``|y|`` is ``factor`` times the largest signal). A signal ``s`` is refused
    when ``factor * s * loop_gain(a) * SIGNAL_HEADROOM`` exceeds ``OVERFLOW_BOUND`` (the products of
    the loop would overflow before the run could be called diverged); a quantization step ``q`` when
    ``factor * s / q`` exceeds ``OVERFLOW_BOUND`` (``v / q`` would overflow).
    """
    gain = loop_gain(a)
    limit = OVERFLOW_BOUND / (factor * gain * SIGNAL_HEADROOM)
    for name, v in signals.items():
        if not v <= limit:
            raise ValueError(f"{name}: magnitudes up to {v:.3g} are more than this loop's arithmetic carries (at most "
                             f"{limit:.3g}: its divergence bound {factor:g} x |{name}| times the largest gain of its "
                             f"discretized plant and controller, {gain:.3g}, must stay far below {OVERFLOW_BOUND:g}); "
                             "express the signals in a smaller unit or rescale the gains")
    scale = max(list(signals.values()) + [a.noise_level])
    if a.q > 0 and factor * scale / a.q > OVERFLOW_BOUND:
        big = max(signals, key=signals.get) if signals and max(signals.values()) >= a.noise_level else "noise level"
        raise ValueError(f"q = {a.q:g} is too small for signals up to {scale:.3g} ({big}): the quantizer's "
                         f"v / q would reach {factor * scale / a.q:.3g}, beyond {OVERFLOW_BOUND:g}; q must be >= "
                         f"{factor * scale / OVERFLOW_BOUND:.3g}")


def sampled_closed_loop(a):
    """State matrix of the sampled base-linear closed loop that the kernel simulates
    (resets off, no quantizer or noise): states ``[xp; x; u_prev]`` (``u_prev`` only with delay).

    Per sample: ``e = -Pc xp``, ``u = Kc x + Kd e``, ``x+ = Ka x + Kb e``,
    ``xp+ = Pa xp + Pb u`` (or ``Pb u_prev`` with one sample of delay).
    """
    return sampled_loop_matrices(a.Pa, a.Pb, a.Pc, a.Ka, a.Kb, a.Kc, a.Kd, a.delay)[0]


class Packed:
    """The packed buffers of one batch (same orders), ready for ``clegg.simulation.scalar``."""

    def __init__(self, arrays, *, amp=None, fT=None, thresh=None, rec_from=None, capacity=0,
                 r_rows=None, d_rows=None, record_steps=0, decimate=1):
        nb = len(arrays)
        if nb == 0:
            raise ValueError("empty batch")
        orders = {a.orders for a in arrays}
        if len(orders) != 1:
            raise ValueError(f"all loops of a batch need the same plant and controller orders, got {orders}")
        L = self.layout = Layout(*next(iter(orders)))
        self.n = nb
        P = np.zeros((nb, L.n_float))
        IP = np.zeros((nb, N_IPARAM), np.int64)
        S = np.zeros((nb, L.n_state))
        IS = np.zeros((nb, N_ISTATE), np.int64)
        def vec(x, default, dtype=float):
            return np.full(nb, default, dtype) if x is None else np.asarray(x, dtype).reshape(nb)

        def ivec(x, default):
            return vec(x, default, np.int64)
        P[:, F_AMP] = vec(amp, 0.0)
        P[:, F_FT] = vec(fT, 0.0)
        P[:, F_THRESH] = vec(thresh, OVERFLOW_BOUND)
        IP[:, I_REC_FROM] = ivec(rec_from, 0)
        IP[:, I_R_ROW] = ivec(r_rows, -1)
        IP[:, I_D_ROW] = ivec(d_rows, -1)
        IP[:, I_DECIMATE] = int(decimate)
        for b, a in enumerate(arrays):
            p = P[b]
            p[F_Q], p[F_NOISE], p[F_KD], p[F_TD] = a.q, a.noise_level, a.Kd, a.Td
            p[L.PA:L.PB] = a.Pa.ravel()
            p[L.PB:L.PC] = a.Pb
            p[L.PC:L.KA] = a.Pc
            p[L.KA:L.KB] = a.Ka.ravel()
            p[L.KB:L.KC] = a.Kb
            p[L.KC:L.RM] = a.Kc
            p[L.RM:L.RN] = a.Rm.ravel()
            p[L.RN:L.TC] = a.Rn
            p[L.TC:L.n_float] = a.Tc
            IP[b, I_NOISE_KIND], IP[b, I_QMODE], IP[b, I_HOLD], IP[b, I_DELAY] = (a.noise_kind, a.quant_mode,
                                                                                  a.hold_samples, a.delay)
            IP[b, I_SEED] = rng_state(a.seed)
        IS[:, J_K_LAST] = NO_RESET_YET
        IS[:, J_RNG] = IP[:, I_SEED]
        IS[:, J_CUR_P] = NO_PERIOD_YET
        IS[:, J_DIV_K] = -1
        S[:, L.SS + S_COS] = 1.0
        self.P, self.IP, self.S, self.IS = P, IP, S, IS
        self.stats = np.zeros((nb, int(capacity), 3))
        # traces of y, y_meas, u (trace[0..2, loop, sample // decimate], every decimate-th sample)
        # and reset flags (every sample); only the samples a loop has run are written
        self.trace = np.empty((3, nb, -(-int(record_steps) // int(decimate))))
        self.trace_reset = np.zeros((nb, int(record_steps)), np.bool_)
        self.r_tab = np.zeros((0, 0))   # reference rows (IP[:, I_R_ROW] >= 0), else the sinusoid
        self.d_tab = np.zeros((0, 0))   # input-disturbance rows (IP[:, I_D_ROW] >= 0)

    @property
    def k(self):
        """Next sample index of each loop."""
        return self.IS[:, J_K]

    @property
    def diverged(self):
        return self.IS[:, J_STATUS] == DIVERGED

    @property
    def div_k(self):
        return self.IS[:, J_DIV_K]

    @property
    def div_v(self):
        return self.S[:, self.layout.SS + S_DIV_V]

    @property
    def n_resets(self):
        return self.IS[:, J_RESETS]

    def likes(self, generic=False):
        """The shape markers that select the kernel specialisation: fixed-size tuples (fast,
        unrolled) or arrays (generic oracle)."""
        L = self.layout
        if generic:
            return np.zeros(L.npl), np.zeros(L.nc)
        return (0.0,) * L.npl, (0.0,) * L.nc
