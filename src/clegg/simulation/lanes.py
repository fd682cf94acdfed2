"""The lane kernel: ``LANES`` independent loops advanced one sample at a time together, as
structure-of-arrays lanes that LLVM vectorises (the batched fast path; docs/notes/sampled-data.md).

It computes exactly what ``clegg.simulation.scalar.run_batch`` computes -- the same states,
statistics, divergence records, bit for bit (fastmath off) -- from the same packed buffers, by
the same per-sample contract (``clegg.simulation.step``: its branch-free forms
``quantize_sel``, ``reset_test``, ``controller_update``, tested against the scalar ones, and
``affine`` for the reset map). What differs is the schedule:

* each thread owns ``LANES`` lanes; the loop in lane ``i`` keeps its parameters and state in
  row ``j`` of one flat buffer per kind (``W`` float, ``WI`` int) at ``W[j * LANES + i]``. Row
  offsets follow from the orders (tuple lengths, compile-time constants), so LLVM sees literal
  offsets and can prove the rows disjoint: the inner loops over the lanes vectorise;
* the lane bodies have no branches (selects, ``&``) and ``error_model='numpy'`` (no division
  check). Each sample is three vectorised passes over the lanes and one lane by lane: (A1)
  plant output, sensor, error, the statistics' maxima; (A2) the reset decision and count; (B)
  the reset map, lane by lane in the lanes that reset at that sample only (their bits in a
  mask that A2 builds: with 16 lanes some lane resets at many samples, and a vectorised pass
  over every lane cost as much as A, its loads of the reset matrices sunk under the reset
  condition into masked loads); (C) controller output and update, plant, divergence test;
* work that is not per sample is done between *segments* (runs of 1024-2047 samples unless a
  loop stops or the staged inputs run out): the exact sine at each lane's next multiple of
  ``SINE_RESYNC`` (written into the lane's state before that sample), a loop reaching its stop
  sample and the next loop taking its lane, and the inputs staged ``INPUT_BLOCK`` samples ahead
  per lane -- sensor noise (``log``/``cos``, which LLVM cannot vectorise) and reference and
  disturbance table entries (gathers, which kept the passes from vectorising). Each lane keeps
  its own sample index, so a loop may start or resume at any sample, and a loop stopped between
  segments is saved exactly as the scalar kernel saves it;
* lanes are persistent: the lane of a loop that ends takes the next loop of the thread's share
  of the batch at once, so lanes do not idle behind the longest loop; once the share is
  exhausted the busy lanes are gathered into the fewest groups of ``LANE_GROUP`` (the vector
  width) and only those are run, and when fewer than ``min_active`` lanes are busy the thread
  hands its loops back (the driver finishes them with the scalar kernel);
* the rare per-lane events inside a segment are handled between samples: the sine's
  re-synchronisation and a completed input period (its statistics are written to ``stats`` and
  the next period started), both at samples known ahead (``_first_event``), and a divergence,
  found by a reduction over the lanes (the segment ends there, and the loop is retired with the
  scalar kernel's record).

The lane kernel records no traces (single loops with traces go to the scalar kernel) and has
only the tuple-specialised (unrolled) form; the generic oracle is the scalar kernel's.
Specialisations: plant and controller orders, noise or not, tables or not, reset laws other than
the zero crossing or not; each compiles once
(about 15-30 s) and is cached by numba.
"""
from __future__ import annotations

import threading
from concurrent.futures import ThreadPoolExecutor

import numpy as np
from llvmlite import ir
from numba import njit
from numba.extending import intrinsic, overload

from . import pack as K
from .pack import accumulate, close_run, diverges, open_period, period
from .products import affine, compile_source, dot, dot_acc, is_tuple
from .step import (
    LAW_ZERO_CROSSING,
    NOISE_NONE,
    SINE_RESYNC,
    controller_update,
    noise,
    quantize_sel,
    reset_test,
    rng_from_int,
    sine_resync,
    sine_rotate,
)

#: Loops per thread advanced together (a literal for LLVM: 16 vectorises, with 256-bit vectors
#: by default on AVX-512 machines too; 8 would be unrolled before the vectoriser runs; 32 ran
#: no faster on AVX2; at most 63, the lanes that reset at a sample being bits of an int64).
LANES = 16
#: Samples of sensor noise and table entries staged ahead per lane (scalar ``log``/``cos``
#: calls and gathers, outside the vectorised passes).
INPUT_BLOCK = 128
# the staged inputs of sample t of a segment, rows of the input block
_IN_NOISE, _IN_R, _IN_D = range(3)
#: When a thread's share of the batch is exhausted, its busy lanes are gathered at the bottom
#: and only the groups of ``LANE_GROUP`` lanes they fill are run (the vector width).
LANE_GROUP = 4
#: ... and it hands its loops back (to the scalar kernel) when fewer lanes than this are busy.
MIN_ACTIVE = 2

# integer rows after the packed IP and IS blocks
_NI = K.N_IPARAM                 # IS block starts here
H_B = K.N_IPARAM + K.N_ISTATE    # index of the lane's loop in the batch, -1 if idle
H_STOP, H_NEXT, H_DIV, H_RNG_END, H_RESYNC = range(H_B + 1, H_B + 6)
N_IROWS = H_B + 6
#: "Never" as a sample index.
NEVER = 1 << 62


@njit(cache=True, inline="always")
def float_rows(npl, nc):
    """Rows of the float lane buffer: ``(n_float, CW, SW, state, G_Y, G_E, G_SN, G_CS, n_rows)``.

    Rows ``0 .. n_float - 1`` hold the packed parameters (``pack.offsets`` order), ``CW``/``SW``
    the phase step of the sine, ``state ..`` the packed float state, ``G_Y`` and ``G_E`` the
    plant output (also the divergence record) and the error of the current sample, ``G_SN`` and
    ``G_CS`` the exact sine and cosine at the lane's next re-synchronisation (sample ``H_RESYNC``).
    """
    nf = K.offsets(npl, nc).n_float
    st = nf + 2
    g = st + K.offsets(npl, nc).n_state
    return nf, nf, nf + 1, st, g, g + 1, g + 2, g + 3, g + 4


# ----------------------------------------------------------------------------- lane vectors
# Plain-Python definitions (NUMBA_DISABLE_JIT=1); under the JIT the overloads replace them.

def load_lanes(buf, off, i, like):
    """``len(like)`` values of lane ``i`` from rows ``off/LANES ..``: ``buf[off + j LANES + i]``."""
    return tuple(float(buf[off + j * LANES + i]) for j in range(len(like)))


def load_lanes_square(buf, off, i, like):
    """Row-major ``n x n`` matrix of lane ``i`` (``n = len(like)``), flat, from ``buf[off + j LANES + i]``."""
    return tuple(float(buf[off + j * LANES + i]) for j in range(len(like) ** 2))


def store_lanes(buf, off, i, x):
    for j in range(len(x)):
        buf[off + j * LANES + i] = x[j]


@overload(load_lanes, inline="always")
def _ov_load_lanes(buf, off, i, like):
    if is_tuple(like):
        items = "".join(f"buf[off + {j * LANES} + i], " for j in range(len(like)))
        return compile_source(f"def impl(buf, off, i, like):\n    return ({items})\n")


@overload(load_lanes_square, inline="always")
def _ov_load_lanes_square(buf, off, i, like):
    if is_tuple(like):
        items = "".join(f"buf[off + {j * LANES} + i], " for j in range(len(like) ** 2))
        return compile_source(f"def impl(buf, off, i, like):\n    return ({items})\n")


@overload(store_lanes, inline="always")
def _ov_store_lanes(buf, off, i, x):
    if is_tuple(x):
        body = "".join(f"    buf[off + {j * LANES} + i] = x[{j}]\n" for j in range(len(x)))
        return compile_source("def impl(buf, off, i, x):\n" + (body or "    pass\n"))


def lowest_bit(m):
    """Index of the lowest set bit of the nonzero integer ``m``."""
    return (m & -m).bit_length() - 1


@intrinsic
def _cttz(typingctx, m):
    def codegen(context, builder, sig, args):
        return builder.cttz(args[0], ir.Constant(ir.IntType(1), 1))
    return m(m), codegen


@overload(lowest_bit, inline="always")
def _ov_lowest_bit(m):
    return lambda m: _cttz(m)


# ----------------------------------------------------------------------------- lane bookkeeping

@njit(cache=True)
def next_period_start(k, fT, rec0):
    """First sample after ``k`` whose ``period`` differs from sample ``k``'s (``NEVER`` if none):
    ``period`` does not decrease with ``k``, so it is the first whose period is larger."""
    p = period(k, fT, rec0)
    if not fT > 0.0:
        return NEVER
    est = (p + rec0 + 1) / fT
    if not est < 4e18:
        return NEVER
    j = max(k + 1, np.int64(np.ceil(est)))
    while j > k + 1 and period(j - 1, fT, rec0) != p:
        j -= 1
    while period(j, fT, rec0) == p:
        j += 1
    return j


@njit(cache=True)
def _idle(W, WI, i, npl, nc):
    """Lane ``i`` holds no loop: zero parameters and state, so that it computes zeros, never
    diverges (threshold ``pack.OVERFLOW_BOUND``) and never completes a period."""
    nrows = float_rows(npl, nc)[8]
    for j in range(nrows):
        W[j * LANES + i] = 0.0
    W[K.F_THRESH * LANES + i] = K.OVERFLOW_BOUND
    for j in range(N_IROWS):
        WI[j * LANES + i] = 0
    WI[K.I_R_ROW * LANES + i] = -1
    WI[K.I_D_ROW * LANES + i] = -1
    WI[H_B * LANES + i] = -1
    WI[H_NEXT * LANES + i] = NEVER
    WI[H_RESYNC * LANES + i] = -1


@njit(cache=True)
def _start_period(W, WI, i, stats, k, npl, nc):
    """What the scalar kernel does first at sample ``k`` of lane ``i``'s loop when ``k`` starts
    a period: write the completed one, start afresh. Then note where the next one starts."""
    if stats.shape[1] == 0:
        return
    SS = float_rows(npl, nc)[3] + K.offsets(npl, nc).SS
    fT = W[K.F_FT * LANES + i]
    rec0 = WI[K.I_REC_FROM * LANES + i]
    cur_p, cur_e, cur_em, cur_res = open_period(stats, WI[H_B * LANES + i], period(k, fT, rec0),
                                                WI[(_NI + K.J_CUR_P) * LANES + i], W[(SS + K.S_CUR_E) * LANES + i],
                                                W[(SS + K.S_CUR_EM) * LANES + i], WI[(_NI + K.J_CUR_RES) * LANES + i])
    WI[(_NI + K.J_CUR_P) * LANES + i] = cur_p
    W[(SS + K.S_CUR_E) * LANES + i] = cur_e
    W[(SS + K.S_CUR_EM) * LANES + i] = cur_em
    WI[(_NI + K.J_CUR_RES) * LANES + i] = cur_res
    WI[H_NEXT * LANES + i] = next_period_start(k, fT, rec0)


@njit(cache=True)
def _assign(W, WI, i, b, P, IP, S, IS, stats, k_stop, npl, nc):
    """Load loop ``b`` of the batch into lane ``i``."""
    nf, CW, SW, ST, _, _, _, _, _ = float_rows(npl, nc)
    for j in range(nf):
        W[j * LANES + i] = P[b, j]
    fT = P[b, K.F_FT]
    W[CW * LANES + i] = np.cos(2.0 * np.pi * fT)
    W[SW * LANES + i] = np.sin(2.0 * np.pi * fT)
    for j in range(S.shape[1]):
        W[(ST + j) * LANES + i] = S[b, j]
    for j in range(K.N_IPARAM):
        WI[j * LANES + i] = IP[b, j]
    for j in range(K.N_ISTATE):
        WI[(_NI + j) * LANES + i] = IS[b, j]
    WI[H_B * LANES + i] = b
    WI[H_STOP * LANES + i] = k_stop[b]
    WI[H_DIV * LANES + i] = 0
    WI[H_NEXT * LANES + i] = NEVER
    WI[H_RESYNC * LANES + i] = -1
    _start_period(W, WI, i, stats, IS[b, K.J_K], npl, nc)


@njit(cache=True)
def _compact(W, WI, npl, nc):
    """Move the busy lanes to the lowest lane indices; returns their number."""
    nrows = float_rows(npl, nc)[8]
    lo = 0
    hi = LANES - 1
    while True:
        while lo < LANES and WI[H_B * LANES + lo] >= 0:
            lo += 1
        while hi >= 0 and WI[H_B * LANES + hi] < 0:
            hi -= 1
        if lo >= hi:
            return lo
        for j in range(nrows):
            W[j * LANES + lo] = W[j * LANES + hi]
        for j in range(N_IROWS):
            WI[j * LANES + lo] = WI[j * LANES + hi]
        _idle(W, WI, hi, npl, nc)


@njit(cache=True)
def _retire(W, WI, i, S, IS, stats, npl, nc):
    """Lane ``i``'s loop has reached its stop sample or diverged: write it back, free the lane."""
    ST = float_rows(npl, nc)[3]
    GY = float_rows(npl, nc)[4]
    SS = ST + K.offsets(npl, nc).SS
    b = WI[H_B * LANES + i]
    k = WI[(_NI + K.J_K) * LANES + i]
    diverged = WI[H_DIV * LANES + i] != 0
    if diverged:
        WI[(_NI + K.J_DIV_K) * LANES + i] = k - 1
        WI[(_NI + K.J_STATUS) * LANES + i] = K.DIVERGED
        W[(SS + K.S_DIV_V) * LANES + i] = W[GY * LANES + i]
    close_run(stats, b, k, W[K.F_FT * LANES + i], WI[K.I_REC_FROM * LANES + i],
              WI[(_NI + K.J_CUR_P) * LANES + i], W[(SS + K.S_CUR_E) * LANES + i],
              W[(SS + K.S_CUR_EM) * LANES + i], WI[(_NI + K.J_CUR_RES) * LANES + i], diverged)
    for j in range(S.shape[1]):
        S[b, j] = W[(ST + j) * LANES + i]
    for j in range(K.N_ISTATE):
        IS[b, j] = WI[(_NI + j) * LANES + i]
    _idle(W, WI, i, npl, nc)


@njit(cache=True)
def _stage_inputs(W, WI, IB, r_tab, d_tab, n, zn, zt):
    """Sensor noise (``zn``) and table entries (``zt``) of the next ``n`` samples of every busy
    lane, into ``IB[(3 t + row) LANES + i]``; the noise generator state after them in row
    ``H_RNG_END``."""
    nr = r_tab.shape[1] - 1
    nd = d_tab.shape[1] - 1
    for i in range(LANES):
        if WI[H_B * LANES + i] < 0:
            continue
        kind = WI[K.I_NOISE_KIND * LANES + i]
        if len(zn) > 0 and kind != NOISE_NONE:
            level = W[K.F_NOISE * LANES + i]
            rng = rng_from_int(WI[(_NI + K.J_RNG) * LANES + i])
            for t in range(n):
                rng, nv = noise(rng, kind, level)
                IB[(3 * t + _IN_NOISE) * LANES + i] = nv
            WI[H_RNG_END * LANES + i] = np.int64(rng)
        if len(zt) > 0:
            k0 = WI[(_NI + K.J_K) * LANES + i]
            r_row = WI[K.I_R_ROW * LANES + i]
            d_row = WI[K.I_D_ROW * LANES + i]
            for t in range(n):
                k = min(k0 + t, nr)
                IB[(3 * t + _IN_R) * LANES + i] = r_tab[r_row, k] if r_row >= 0 else 0.0
                k = min(k0 + t, nd)
                IB[(3 * t + _IN_D) * LANES + i] = d_tab[d_row, k] if d_row >= 0 else 0.0


@njit(cache=True)
def _advance_noise(W, WI, steps, drawn):
    """Generator state of each noisy lane after ``steps`` of the ``drawn`` samples it drew ahead."""
    for i in range(LANES):
        kind = WI[K.I_NOISE_KIND * LANES + i]
        if WI[H_B * LANES + i] >= 0 and kind != NOISE_NONE:
            if steps == drawn:
                WI[(_NI + K.J_RNG) * LANES + i] = WI[H_RNG_END * LANES + i]
            else:
                level = W[K.F_NOISE * LANES + i]
                rng = rng_from_int(WI[(_NI + K.J_RNG) * LANES + i])
                for _ in range(steps):
                    rng, nv = noise(rng, kind, level)
                WI[(_NI + K.J_RNG) * LANES + i] = np.int64(rng)


@njit(cache=True)
def _period_ends(WI, W, stats, t, npl, nc):
    """Inside a segment, after its sample ``k0 + t``: the lanes whose next sample starts a
    period write the completed one and start afresh, as the scalar kernel does at the start of
    that sample. (At a segment's end this is left to the next event pass, so that a loop
    stopped there is saved exactly as the scalar kernel saves it.)"""
    for i in range(LANES):
        k1 = WI[(_NI + K.J_K) * LANES + i] + t + 1
        if WI[H_B * LANES + i] >= 0 and k1 == WI[H_NEXT * LANES + i]:
            _start_period(W, WI, i, stats, k1, npl, nc)


@njit(cache=True)
def _first_event(WI, nl, row, before, t0):
    """The first sample ``t >= t0`` of a segment at which sample ``k + t + before`` of some lane
    ``i < nl`` (``k`` its first sample) is the one in its integer row ``row`` (``NEVER`` if none)."""
    first = NEVER
    for i in range(nl):
        t = WI[row * LANES + i] - before - WI[(_NI + K.J_K) * LANES + i]
        if t0 <= t < first:
            first = t
    return first


# ----------------------------------------------------------------------------- the lane loop

@njit(cache=True, error_model="numpy")
def _segment(W, WI, IB, stats, n, nl, zp, zc, zn, zt, zl):
    """Advance lanes ``0 .. nl - 1`` by ``n`` samples (none reaches its stop inside, nor a
    second multiple of ``SINE_RESYNC``), or up to the first sample at which a lane diverges.
    Returns ``(samples done, whether a lane diverged)``.

    Each sample runs in passes over the lanes, vectorised loops but B: (A1) output, sensor,
    error, the statistics' maxima; (A2) the reset decision, the reset count; (B) the reset map
    in the lanes that reset; (C) controller output and update, plant, divergence test. Before
    a sample, the lanes that re-synchronise their sine there take the exact values; after it,
    the lanes whose next sample starts a period write the completed one (``_period_ends``).
    """
    npl = len(zp)
    nc = len(zc)
    _, CW, SW, ST, GY, GE, GSN, GCS, _ = float_rows(npl, nc)
    L = K.offsets(npl, nc)      # row j of the packed buffers is row j of the lane buffer
    PA = L.PA * LANES
    PB = L.PB * LANES
    PC = L.PC * LANES
    KA = L.KA * LANES
    KB = L.KB * LANES
    KC = L.KC * LANES
    RM = L.RM * LANES
    RN = L.RN * LANES
    TC = L.TC * LANES
    WC = L.WC * LANES
    XP = (ST + L.XP) * LANES
    XC = (ST + L.XC) * LANES
    SS = ST + L.SS
    rec = stats.shape[1] > 0
    # the samples of the segment at which some lane re-synchronises its sine (before the
    # sample) or completes a period (after it): events, found ahead lane by lane
    t_sync = _first_event(WI, nl, H_RESYNC, 0, 0)
    t_period = _first_event(WI, nl, H_NEXT, 1, 0)
    for t in range(n):
        if t == t_sync:
            for i in range(nl):
                if WI[(_NI + K.J_K) * LANES + i] + t == WI[H_RESYNC * LANES + i]:
                    W[(SS + K.S_SIN) * LANES + i] = W[GSN * LANES + i]
                    W[(SS + K.S_COS) * LANES + i] = W[GCS * LANES + i]
            t_sync = _first_event(WI, nl, H_RESYNC, 0, t + 1)
        r_mask = 0
        n_div = 0
        # ---------------------------------------------------- A1: steps 1-2, the error
        for i in range(nl):
            Pc = load_lanes(W, PC, i, zp)
            xp = load_lanes(W, XP, i, zp)
            q = W[K.F_Q * LANES + i]
            qmode = WI[K.I_QMODE * LANES + i]
            sn = W[(SS + K.S_SIN) * LANES + i]
            cs = W[(SS + K.S_COS) * LANES + i]
            y = dot(Pc, xp)
            ym = y
            if len(zn) > 0:
                nv = IB[(3 * t + _IN_NOISE) * LANES + i]
                ym = (ym + nv) if WI[K.I_NOISE_KIND * LANES + i] != NOISE_NONE else ym
            ym = quantize_sel(ym, q, qmode)
            r, sn1, cs1 = sine_rotate(W[K.F_AMP * LANES + i], sn, cs, W[CW * LANES + i], W[SW * LANES + i])
            if len(zt) > 0:
                r_row = WI[K.I_R_ROW * LANES + i]
                tab = r_row >= 0
                rt = IB[(3 * t + _IN_R) * LANES + i]
                r = rt if tab else r
                sn1 = sn if tab else sn1
                cs1 = cs if tab else cs1
            e = r - ym
            # per-period statistics (the period itself is started by _period_ends before its first
            # sample): the scalar kernel's accumulate, selected where stats are recorded; its
            # maxima here, its reset count in A2
            cur_e = W[(SS + K.S_CUR_E) * LANES + i]
            cur_em = W[(SS + K.S_CUR_EM) * LANES + i]
            ce, cem, _ = accumulate(cur_e, cur_em, 0, r - y, e, False)
            W[(SS + K.S_CUR_E) * LANES + i] = ce if rec else cur_e
            W[(SS + K.S_CUR_EM) * LANES + i] = cem if rec else cur_em
            W[GY * LANES + i] = y
            W[GE * LANES + i] = e
            W[(SS + K.S_SIN) * LANES + i] = sn1
            W[(SS + K.S_COS) * LANES + i] = cs1
        # ---------------------------------------------------- A2: step 3, the reset decision
        for i in range(nl):
            Tc = load_lanes(W, TC, i, zc)
            x = load_lanes(W, XC, i, zc)
            e = W[GE * LANES + i]
            k = WI[(_NI + K.J_K) * LANES + i] + t
            if len(zl) > 0:  # some lane has another reset law than the zero crossing: each lane's own
                w = dot_acc(W[K.F_WD * LANES + i] * e, load_lanes(W, WC, i, zc), x)
                reset, last_sign, armed, k_last = reset_test(Tc, W[K.F_TD * LANES + i], w, WI[K.I_LAW * LANES + i],
                                                             W[K.F_LAW_P * LANES + i], x, e,
                                                             W[(SS + K.S_LAST_SIGN) * LANES + i],
                                                             W[(SS + K.S_ARMED) * LANES + i], k,
                                                             WI[(_NI + K.J_K_LAST) * LANES + i],
                                                             WI[K.I_HOLD * LANES + i])
                W[(SS + K.S_ARMED) * LANES + i] = armed
            else:  # every lane's law is the zero crossing (a constant: the other laws' selects fold away)
                reset, last_sign, armed, k_last = reset_test(Tc, W[K.F_TD * LANES + i], 0.0, LAW_ZERO_CROSSING, 0.0,
                                                             x, e, W[(SS + K.S_LAST_SIGN) * LANES + i], 0.0, k,
                                                             WI[(_NI + K.J_K_LAST) * LANES + i],
                                                             WI[K.I_HOLD * LANES + i])
            one = 1 if reset else 0
            cur_res = WI[(_NI + K.J_CUR_RES) * LANES + i]
            WI[(_NI + K.J_CUR_RES) * LANES + i] = cur_res + one if rec else cur_res
            W[(SS + K.S_LAST_SIGN) * LANES + i] = last_sign
            WI[(_NI + K.J_K_LAST) * LANES + i] = k_last
            WI[(_NI + K.J_RESETS) * LANES + i] += one
            r_mask |= one << i
        # ---------------------------------------------------- B: the reset map
        # lane by lane, only in the lanes that reset (the bits of r_mask)
        while r_mask != 0:
            i = lowest_bit(r_mask)
            r_mask &= r_mask - 1
            Rm = load_lanes_square(W, RM, i, zc)
            Rn = load_lanes(W, RN, i, zc)
            x = load_lanes(W, XC, i, zc)
            store_lanes(W, XC, i, affine(Rm, Rn, x, W[GE * LANES + i]))
        # ---------------------------------------------------- C: steps 4-5
        for i in range(nl):
            Pa = load_lanes_square(W, PA, i, zp)
            Pb = load_lanes(W, PB, i, zp)
            Ka = load_lanes_square(W, KA, i, zc)
            Kb = load_lanes(W, KB, i, zc)
            Kc = load_lanes(W, KC, i, zc)
            xp = load_lanes(W, XP, i, zp)
            x = load_lanes(W, XC, i, zc)
            e = W[GE * LANES + i]
            u, x = controller_update(Ka, Kb, Kc, W[K.F_KD * LANES + i], x, e)
            u_prev = W[(SS + K.S_U_PREV) * LANES + i]
            ua = u_prev if WI[K.I_DELAY * LANES + i] == 1 else u
            if len(zt) > 0:
                d_row = WI[K.I_D_ROW * LANES + i]
                dt = IB[(3 * t + _IN_D) * LANES + i]
                ua = (ua + dt) if d_row >= 0 else ua
            xp = affine(Pa, Pb, xp, ua)
            n_div += 1 if diverges(W[GY * LANES + i], u, W[K.F_THRESH * LANES + i]) else 0
            store_lanes(W, XP, i, xp)
            store_lanes(W, XC, i, x)
            W[(SS + K.S_U_PREV) * LANES + i] = u
        if n_div > 0:
            return t + 1, True
        if t == t_period and t + 1 < n:
            _period_ends(WI, W, stats, t, npl, nc)
            t_period = _first_event(WI, nl, H_NEXT, 1, t + 1)
    return n, False


@njit(cache=True, nogil=True)
def _run_share(c, n_chunks, P, IP, S, IS, stats, r_tab, d_tab, order, k_stop, budget, min_active, zp, zc, zn, zt,
               zl):
    """Thread ``c``'s share of the batch, ``order[c::n_chunks]``, through its ``LANES`` lanes.

    Between segments (the event pass) the lanes whose loop has reached its stop or diverged
    are written back, the busy lanes are gathered at the bottom, and free lanes take the next
    loops of the share up to a width of as many lanes as the remaining work fills while its
    longest loop runs (run in groups of ``LANE_GROUP``). The call returns, every loop written
    back where it is (resumable, exactly as the scalar kernel would have saved it there), when
    all loops have reached their stop, when about ``budget`` loop-steps are done, or when the
    share is exhausted and fewer than ``min_active`` lanes are busy (the caller finishes those
    loops with the scalar kernel). Returns the loop-steps done.
    """
    npl = len(zp)
    nc = len(zc)
    _, _, _, ST, GY, _, GSN, GCS, nrows = float_rows(npl, nc)
    SS = ST + K.offsets(npl, nc).SS
    W = np.zeros(nrows * LANES)
    WI = np.zeros(N_IROWS * LANES, np.int64)
    staged = len(zn) > 0 or len(zt) > 0
    IB = np.zeros((3 * INPUT_BLOCK if staged else 1) * LANES)
    for i in range(LANES):
        _idle(W, WI, i, npl, nc)
    m = np.int64(c)
    stride = np.int64(n_chunks)
    nb = order.shape[0]
    queued = 0          # loop-steps of the share's loops not started yet (longest first)
    for j in range(m, nb, stride):
        if IS[order[j], K.J_STATUS] != K.DIVERGED:
            queued += max(0, k_stop[order[j]] - IS[order[j], K.J_K])
    done_steps = 0
    while True:
        # ------------------------------------------------ event pass: retire, refill
        stop_all = done_steps >= budget
        for i in range(LANES):
            if WI[H_B * LANES + i] >= 0 and (stop_all or WI[(_NI + K.J_K) * LANES + i] >= WI[H_STOP * LANES + i]
                                             or WI[H_DIV * LANES + i] != 0):
                _retire(W, WI, i, S, IS, stats, npl, nc)
        busy = _compact(W, WI, npl, nc)
        # width: as many lanes as the remaining work fills while its longest loop runs (a loop
        # advances one sample per pass, and a pass over 16 lanes costs ~3x one over 4: when a
        # few long loops dominate, narrower passes finish sooner)
        todo = queued
        longest = 0
        for i in range(busy):
            left = WI[H_STOP * LANES + i] - WI[(_NI + K.J_K) * LANES + i]
            todo += left
            longest = max(longest, left)
        if m < nb:
            longest = max(longest, k_stop[order[m]] - IS[order[m], K.J_K])
        width = LANES
        if longest > 0:
            width = min(LANES, max(LANE_GROUP, -(-todo // (longest * LANE_GROUP)) * LANE_GROUP))
        while busy < width and m < nb and not stop_all:
            bb = order[m]
            m += stride
            if IS[bb, K.J_STATUS] == K.DIVERGED:
                continue
            queued -= max(0, k_stop[bb] - IS[bb, K.J_K])
            if IS[bb, K.J_K] >= k_stop[bb]:
                close_run(stats, bb, IS[bb, K.J_K], P[bb, K.F_FT], IP[bb, K.I_REC_FROM], IS[bb, K.J_CUR_P],
                          S[bb, SS - ST + K.S_CUR_E], S[bb, SS - ST + K.S_CUR_EM], IS[bb, K.J_CUR_RES], False)
                continue
            _assign(W, WI, busy, bb, P, IP, S, IS, stats, k_stop, npl, nc)
            busy += 1
        if busy == 0:
            return done_steps
        if m >= nb and busy < min_active:
            for i in range(busy):
                _retire(W, WI, i, S, IS, stats, npl, nc)
            return done_steps
        nl = min(LANES, -(-busy // LANE_GROUP) * LANE_GROUP)
        # ------------------------------------------------ per-lane work at the segment start
        n = NEVER
        for i in range(LANES):
            if WI[H_B * LANES + i] >= 0:
                k = WI[(_NI + K.J_K) * LANES + i]
                if k == WI[H_NEXT * LANES + i]:
                    _start_period(W, WI, i, stats, k, npl, nc)
                # the next re-synchronisation of the sine, at a multiple of SINE_RESYNC: its
                # exact values replace the lane's sine before that sample (_segment); the
                # segment ends before the one after it
                kr = (k + SINE_RESYNC - 1) & ~np.int64(SINE_RESYNC - 1)
                if WI[K.I_R_ROW * LANES + i] < 0 and kr != WI[H_RESYNC * LANES + i]:
                    sn, cs = sine_resync(kr, W[K.F_FT * LANES + i])
                    W[GSN * LANES + i] = sn
                    W[GCS * LANES + i] = cs
                    WI[H_RESYNC * LANES + i] = kr
                n = min(n, min(WI[H_STOP * LANES + i], kr + SINE_RESYNC) - k)
        if staged:
            n = min(n, INPUT_BLOCK)
            _stage_inputs(W, WI, IB, r_tab, d_tab, n, zn, zt)
        done, div = _segment(W, WI, IB, stats, n, nl, zp, zc, zn, zt, zl)
        if len(zn) > 0:
            _advance_noise(W, WI, done, n)
        for i in range(LANES):
            if WI[H_B * LANES + i] >= 0:
                WI[(_NI + K.J_K) * LANES + i] += done
                if div and diverges(W[GY * LANES + i], W[(SS + K.S_U_PREV) * LANES + i], W[K.F_THRESH * LANES + i]):
                    WI[H_DIV * LANES + i] = 1
                done_steps += done


_pool = None
_pool_lock = threading.Lock()


def _threads(n):
    """A process-wide pool of at least ``n`` worker threads (the kernels release the GIL)."""
    global _pool
    with _pool_lock:
        if _pool is None or _pool._max_workers < n:
            old, _pool = _pool, ThreadPoolExecutor(max_workers=n, thread_name_prefix="clegg-lanes")
            if old is not None:
                old.shutdown(wait=False)
        return _pool


def run_lanes(P, IP, S, IS, stats, r_tab, d_tab, order, k_stop, n_threads, budget, min_active, zp, zc, zn, zt, zl):
    """Advance the loops ``order`` towards their ``k_stop`` as ``scalar.run_batch`` does (same
    buffers, same results), ``LANES`` loops at a time per thread on ``n_threads`` threads, each
    thread taking ``order[c::n_threads]`` and stopping after about ``budget`` loop-steps, or
    when its share is exhausted and fewer than ``min_active`` lanes are busy (its loops are then
    written back where they are, resumable). Returns the loop-steps done.

    ``zn``: a 1-tuple when some loop has sensor noise, else empty; ``zt``: a 1-tuple when some
    loop reads a reference or disturbance table (both tables then at least 1 x 1), else empty.
    ``zl``: a 1-tuple when some loop has a reset law other than the zero crossing, else empty (the
    zero-crossing lanes then run without the other laws' state and selects). All select the
    specialisation, as ``zp``, ``zc`` do. Diverged loops are skipped.
    """
    args = (P, IP, S, IS, stats, r_tab, d_tab, order, k_stop, budget, min_active, zp, zc, zn, zt, zl)
    if n_threads == 1:
        return _run_share(0, 1, *args)
    futures = [_threads(n_threads - 1).submit(_run_share, c, n_threads, *args) for c in range(1, n_threads)]
    done = _run_share(0, n_threads, *args)
    return done + sum(f.result() for f in futures)
