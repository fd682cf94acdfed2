"""Loops -> the kernels' packed buffers, with named offsets.

Everything object-like is converted here, once, before a kernel runs (CONVENTIONS). A batch
of loops with the same plant order ``npl`` and controller order ``nc`` is held in

* ``P``  (n_loops x Offsets.n_float) float parameters: fixed scalars, then matrices row-major;
* ``IP`` (n_loops x N_IPARAM)        integer parameters;
* ``S``  (n_loops x Offsets.n_state) float state: plant and controller states and the scalars
                                     that carry a run across kernel calls;
* ``IS`` (n_loops x N_ISTATE)        integer state (sample index, last reset, noise generator);
* ``stats`` (n_loops x capacity x N_STATS) per-period maxima of |e_true|, |e_meas| and resets.

A run stopped after any sample and continued by another kernel call gives exactly the
numbers of one uninterrupted run: everything a sample needs is in ``S``/``IS``.
Nothing above ``clegg.simulation`` knows this layout.
"""
from __future__ import annotations

import dataclasses
from collections import namedtuple
from dataclasses import dataclass

import numpy as np
from numba import njit

from ..discretize import sampled_loop_matrices, tustin_controller, zoh
from ..lti import abcd
from ..sensor import NOISE_KINDS
from .fixed_step import COEFFICIENTS, fixed_coefficients
from .step import LAW_CODES, rng_state

# float parameters: fixed scalars first (F_LAW_P: the reset law's parameter, delta or eps; F_WD:
# the direct term of the reset element's output, read by the sector law)
F_Q, F_NOISE, F_AMP, F_FT, F_THRESH, F_KD, F_TD, F_LAW_P, F_WD = range(9)
N_FIXED = 9
# integer parameters (I_HOLD: the time-regularization hold in samples, ``Loop.hold_samples``;
# I_LAW: the reset law, ``step.LAW_*``)
I_NOISE_KIND, I_QMODE, I_HOLD, I_DELAY, I_SEED, I_REC_FROM, I_R_ROW, I_D_ROW, I_DECIMATE, I_LAW = range(10)
N_IPARAM = 10
# float state scalars (after the plant and controller states; S_LAST_SIGN and S_ARMED: the reset
# law's state, ``step.reset_decision``)
S_LAST_SIGN, S_U_PREV, S_SIN, S_COS, S_CUR_E, S_CUR_EM, S_DIV_V, S_ARMED = range(8)
N_SSCALAR = 8
# integer state
J_K, J_K_LAST, J_RNG, J_RESETS, J_CUR_P, J_CUR_RES, J_DIV_K, J_STATUS = range(8)
N_ISTATE = 8
# fixed-point batches (``Packed.fixed``): after the integer coefficients and their shifts
# (``fixed_offsets``), the formats in ``FP`` (G_W_*: the words of input, states, output, sums;
# G_DELTA: the law's parameter at the trigger sum's scale), and the integer state ``FS``: the
# overflows counted so far and the sample of the first (-1: none). The controller's integer
# state is held in ``S`` where the double kernels hold ``x`` (exact as float64: |X| < 2**31).
G_F_IN, G_F_OUT, G_GUARD, G_W_IN, G_W_X, G_W_U, G_W_ACC, G_ROUND, G_OVERFLOW, G_DELTA = range(10)
N_GFIXED = 10
H_OVERFLOWS, H_FIRST_OVERFLOW = range(2)
N_FSTATE = 2
#: ``IS[:, J_STATUS]``: still running / reached its stop sample / diverged.
RUNNING, DIVERGED = 0, 2
#: ``stats[b, p, :]``: the columns of the per-period statistics, and their number
ST_E_TRUE, ST_E_MEAS, ST_RESETS = 0, 1, 2
N_STATS = 3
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


#: The order-dependent offsets of the buffers (``offsets``): the start of each matrix block of a
#: row of ``P`` -- plant ``Pa``, ``Pb``, ``Pc``; controller ``Ka``, ``Kb``, ``Kc``; reset map
#: ``Rm``, ``Rn``; trigger ``Tc``; reset element's output ``Wc`` -- and the row's width ``n_float``;
#: the start of the plant and controller states and of the float state scalars (``S_*``) in a row
#: of ``S``, and its width.
Offsets = namedtuple("Offsets", ("PA", "PB", "PC", "KA", "KB", "KC", "RM", "RN", "TC", "WC", "n_float",
                                 "XP", "XC", "SS", "n_state"))


@njit(cache=True, inline="always")
def offsets(npl, nc):
    """``Offsets`` for plant order ``npl`` and controller order ``nc``: the one definition of the
    buffer layout, read by ``Packed``, the scalar and the lane kernels. Inlined into the kernels,
    where the orders are compile-time constants (tuple lengths), so every offset is a literal."""
    PA = N_FIXED
    PB = PA + npl * npl
    PC = PB + npl
    KA = PC + npl
    KB = KA + nc * nc
    KC = KB + nc
    RM = KC + nc
    RN = RM + nc * nc
    TC = RN + nc
    WC = TC + nc
    SS = npl + nc
    return Offsets(PA, PB, PC, KA, KB, KC, RM, RN, TC, WC, WC + nc, 0, npl, SS, SS + N_SSCALAR)


#: Start of each coefficient block of a row of ``FP`` in ``fixed_step.COEFFICIENTS`` order
#: (``Ka Kb Kc Kd Rm Rn Tc Td Wc Wd``; ``Kd Td Wd`` one entry): ``C`` the integer coefficients,
#: ``S`` their products' shifts (the same blocks, ``n_coef`` later), ``G`` the formats (``G_*``).
FixedOffsets = namedtuple("FixedOffsets", ("KA", "KB", "KC", "KD", "RM", "RN", "TC", "TD", "WC", "WD", "n_coef",
                                           "G", "n_fixed"))


@njit(cache=True, inline="always")
def fixed_offsets(nc):
    """``FixedOffsets`` of a ``nc``-state controller: the one definition of ``FP``'s layout."""
    KA = 0
    KB = KA + nc * nc
    KC = KB + nc
    KD = KC + nc
    RM = KD + 1
    RN = RM + nc * nc
    TC = RN + nc
    TD = TC + nc
    WC = TD + 1
    WD = WC + nc
    n = WD + 1
    return FixedOffsets(KA, KB, KC, KD, RM, RN, TC, TD, WC, WD, n, 2 * n, 2 * n + N_GFIXED)


class Layout(Offsets):
    """``offsets(npl, nc)`` on the Python side (the same function, run uncompiled), with the orders."""

    __slots__ = ()

    def __new__(cls, npl, nc):
        return super().__new__(cls, *getattr(offsets, "py_func", offsets)(int(npl), int(nc)))

    def __getnewargs__(self):
        return self.npl, self.nc

    @property
    def npl(self):
        """Plant order."""
        return self.XC

    @property
    def nc(self):
        """Controller order."""
        return self.SS - self.XC


# ----------------------------------------------------------------------------- per-period statistics
# The one definition of the period bookkeeping and of the divergence test, inlined by the scalar
# kernel (``scalar.run_one``) and the lane kernel (``lanes``) alike. ``accumulate`` and
# ``diverges`` run at every sample and have no branches (selects), so the lane kernel calls them
# inside its vectorised passes (gating the accumulation on whether stats are recorded by a select
# too). ``open_period`` changes something only at the first sample of a period: the scalar kernel
# calls it at every sample, the lane kernel only at those samples (found ahead by
# ``lanes.next_period_start``) and where a loop enters a lane, outside the vectorised passes
# (its branch and its write to ``stats`` would stop vectorisation): the same numbers.

@njit(cache=True, inline="always")
def period(k, fT, rec0):
    """Period index of sample ``k`` in ``stats``: ``floor(fT k) - rec_from`` (``fT``: the input
    frequency in cycles per sample; negative before the recording starts)."""
    return int(np.floor(fT * k)) - rec0


@njit(cache=True, inline="always")
def flush_period(stats, b, p, cur_e, cur_em, cur_res):
    """Write the finished period ``p`` of loop ``b`` into ``stats`` (``ST_*`` columns); a
    period outside the buffer's capacity (before the recording, or beyond it) is dropped."""
    if 0 <= p < stats.shape[1]:
        stats[b, p, ST_E_TRUE] = cur_e
        stats[b, p, ST_E_MEAS] = cur_em
        stats[b, p, ST_RESETS] = cur_res


@njit(cache=True, inline="always")
def open_period(stats, b, p, cur_p, cur_e, cur_em, cur_res):
    """At a sample of period ``p``: if the open period ``cur_p`` is another, write it and start
    ``p`` afresh. Returns the running ``(cur_p, cur_e, cur_em, cur_res)``."""
    if p != cur_p:
        flush_period(stats, b, cur_p, cur_e, cur_em, cur_res)
        return p, 0.0, 0.0, np.int64(0)
    return cur_p, cur_e, cur_em, cur_res


@njit(cache=True, inline="always")
def accumulate(cur_e, cur_em, cur_res, e_true, e_meas, reset):
    """One sample's contribution to the open period: the running maxima of ``|e_true|`` and
    ``|e_meas|`` (a NaN never replaces a maximum) and the reset count. Returns
    ``(cur_e, cur_em, cur_res)``."""
    a = abs(e_true)
    cur_e = a if a > cur_e else cur_e
    a = abs(e_meas)
    cur_em = a if a > cur_em else cur_em
    return cur_e, cur_em, cur_res + (1 if reset else 0)


@njit(cache=True, inline="always")
def close_run(stats, b, k, fT, rec0, cur_p, cur_e, cur_em, cur_res, diverged):
    """A kernel call's last act on loop ``b``, stopped before sample ``k``: the open period is
    complete (written) when the loop diverged or sample ``k`` starts another."""
    if stats.shape[1] > 0 and (diverged or period(k, fT, rec0) != cur_p):
        flush_period(stats, b, cur_p, cur_e, cur_em, cur_res)


@njit(cache=True, inline="always")
def diverges(y, u, thresh):
    """The divergence test of one sample: ``|y|`` not below the loop's threshold, or ``|u|`` not
    below ``OVERFLOW_BOUND`` (NaN included)."""
    return not ((abs(y) < thresh) & (abs(u) < OVERFLOW_BOUND))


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
    law: int = 0
    law_param: float = 0.0
    Wc: np.ndarray = None
    Wd: float = 0.0
    fixed: object = None

    @property
    def orders(self):
        return self.Pa.shape[0], self.Ka.shape[0]

    @property
    def batch_key(self):
        """What loops that share a batch have in common: the orders, and whether the controller
        runs in fixed point (``fixed``: its ``fixed_step.FixedCoefficients``, else ``None``)."""
        return self.Pa.shape[0], self.Ka.shape[0], self.fixed is not None

    @property
    def deterministic(self):
        """No sensor noise: the run depends on nothing but the loop and the reference."""
        return self.noise_kind == 0

    @property
    def ideal_sensor(self):
        return self.noise_kind == 0 and self.q == 0.0


def loop_arrays(loop):
    """Discretize ``loop`` (exact ZOH plant, Tustin controller) into ``LoopArrays``; with
    ``loop.arithmetic`` its controller quantized too (``LoopArrays.fixed``,
    ``fixed_step.fixed_coefficients``).

    Raises ``ValueError`` when a discretized matrix is not finite (gains whose products with the
    sample time overflow floating point), or when the controller does not fit the loop's
    fixed-point formats."""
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
    a = LoopArrays(Pa, Pb, Cp[0].copy(), dc.Ad, dc.Bd, dc.Cd, dc.Dd, dc.Rm, dc.Rn, dc.Ctd, dc.Dtd,
                   s.q, 1 if mode == "floor" else 0,
                   0 if s.noise_level == 0 else NOISE_KINDS[nz.kind],
                   s.noise_level, 0 if nz is None else nz.seed,
                   loop.hold_samples, loop.delay, loop.reset_coordinates,
                   LAW_CODES[loop.reset_law.kind], float(loop.reset_law.parameter), dc.Cwd, dc.Dwd)
    arithmetic = getattr(loop, "arithmetic", None)
    if arithmetic is None:
        return a
    return dataclasses.replace(a, fixed=fixed_coefficients(a, arithmetic))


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


def pack_fixed(row, FO, fc):
    """Write a ``fixed_step.FixedCoefficients`` into a row of ``FP`` (layout ``FO``)."""
    starts = (FO.KA, FO.KB, FO.KC, FO.KD, FO.RM, FO.RN, FO.TC, FO.TD, FO.WC, FO.WD, FO.n_coef)
    for j, name in enumerate(COEFFICIENTS):
        a, z = starts[j], starts[j + 1]
        row[a:z] = np.ravel(fc.ints[name])
        row[FO.n_coef + a:FO.n_coef + z] = np.ravel(fc.shifts[name])
    g = row[FO.G:FO.n_fixed]
    g[G_F_IN], g[G_F_OUT], g[G_GUARD] = fc.f_in, fc.f_out, fc.guard
    g[G_W_IN], g[G_W_X], g[G_W_U], g[G_W_ACC] = fc.words
    g[G_ROUND], g[G_OVERFLOW], g[G_DELTA] = fc.rounding, fc.overflow, fc.delta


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
        kinds = {a.fixed is not None for a in arrays}
        if len(kinds) != 1:
            raise ValueError("a batch holds either fixed-point loops (Loop.arithmetic) or double-precision loops, "
                             "not both (group them by LoopArrays.batch_key)")
        L = self.layout = Layout(*next(iter(orders)))
        #: the controllers run in fixed point (``clegg.simulation.fixed``)
        self.fixed = kinds == {True}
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
            p[F_LAW_P], p[F_WD] = a.law_param, a.Wd
            p[L.PA:L.PB] = a.Pa.ravel()
            p[L.PB:L.PC] = a.Pb
            p[L.PC:L.KA] = a.Pc
            p[L.KA:L.KB] = a.Ka.ravel()
            p[L.KB:L.KC] = a.Kb
            p[L.KC:L.RM] = a.Kc
            p[L.RM:L.RN] = a.Rm.ravel()
            p[L.RN:L.TC] = a.Rn
            p[L.TC:L.WC] = a.Tc
            p[L.WC:L.n_float] = 0.0 if a.Wc is None else a.Wc
            IP[b, I_NOISE_KIND], IP[b, I_QMODE], IP[b, I_HOLD], IP[b, I_DELAY] = (a.noise_kind, a.quant_mode,
                                                                                  a.hold_samples, a.delay)
            IP[b, I_SEED] = rng_state(a.seed)
            IP[b, I_LAW] = a.law
        FO = self.fixed_layout = FixedOffsets(*getattr(fixed_offsets, "py_func", fixed_offsets)(L.nc))
        FP = np.zeros((nb, FO.n_fixed if self.fixed else 0), np.int64)
        FS = np.zeros((nb, N_FSTATE if self.fixed else 0), np.int64)
        if self.fixed:
            for b, a in enumerate(arrays):
                pack_fixed(FP[b], FO, a.fixed)
            FS[:, H_FIRST_OVERFLOW] = -1
        self.FP, self.FS = FP, FS
        IS[:, J_K_LAST] = NO_RESET_YET
        IS[:, J_RNG] = IP[:, I_SEED]
        IS[:, J_CUR_P] = NO_PERIOD_YET
        IS[:, J_DIV_K] = -1
        S[:, L.SS + S_COS] = 1.0
        self.P, self.IP, self.S, self.IS = P, IP, S, IS
        self.stats = np.zeros((nb, int(capacity), N_STATS))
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

    @property
    def overflows(self):
        """Overflows (fittings that changed a value) of each loop so far; zeros in double precision."""
        return self.FS[:, H_OVERFLOWS] if self.fixed else np.zeros(self.n, np.int64)

    @property
    def first_overflow(self):
        """Sample index of each loop's first overflow, -1 if none."""
        return self.FS[:, H_FIRST_OVERFLOW] if self.fixed else np.full(self.n, -1, np.int64)

    def likes(self, generic=False):
        """The shape markers that select the kernel specialisation: fixed-size tuples (fast,
        unrolled) or arrays (generic oracle)."""
        L = self.layout
        if generic:
            return np.zeros(L.npl), np.zeros(L.nc)
        return (0.0,) * L.npl, (0.0,) * L.nc
