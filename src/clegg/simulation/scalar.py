"""The batched scalar kernel: independent sampled-data reset loops, one loop per core at a
time, each advanced from its saved state up to its stop sample (``docs/notes/sampled-data.md``).

``run_batch`` takes the packed buffers of ``clegg.simulation.pack`` and two shape markers
``zp``, ``zc`` that select the specialisation: zero tuples of the plant and controller orders
(the fast path, every product unrolled by ``clegg.simulation.products``, compiled and cached
once per order pair) or zero arrays (the generic path: the same code with loops over views of
the packed buffers, compiled once for all orders, the oracle that tests compare the fast path
with, bit for bit; its states are updated in place in ``S`` through a work buffer per thread,
so that a sample allocates nothing). The arithmetic of one sample is
``clegg.simulation.step``'s contract.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange

from . import pack as K
from .products import buffer, dot, load, load_square, store
from .step import NOISE_NONE, controller_step_into, noise, plant_step, quantize, rng_from_int, sine_reference


@njit(cache=True)
def run_one(b, P, IP, S, IS, stats, trace, trace_reset, r_tab, d_tab, k_stop, work, zp, zc):
    """Advance loop ``b`` from sample ``IS[b, J_K]`` to ``k_stop`` (exclusive), or until it diverges.
    ``work``: a float buffer of ``len(zp) + len(zc)`` entries that no other thread uses."""
    npl = len(zp)
    nc = len(zc)
    row = P[b]
    st = S[b]
    # ---------------------------------------------------------------- parameters
    L = K.offsets(npl, nc)
    Pa = load_square(row, L.PA, zp)
    Pb = load(row, L.PB, zp)
    Pc = load(row, L.PC, zp)
    Ka = load_square(row, L.KA, zc)
    Kb = load(row, L.KB, zc)
    Kc = load(row, L.KC, zc)
    Rm = load_square(row, L.RM, zc)
    Rn = load(row, L.RN, zc)
    Tc = load(row, L.TC, zc)
    Wc = load(row, L.WC, zc)
    q = row[K.F_Q]
    level = row[K.F_NOISE]
    amp = row[K.F_AMP]
    fT = row[K.F_FT]
    thresh = row[K.F_THRESH]
    Kd = row[K.F_KD]
    Td = row[K.F_TD]
    Wd = row[K.F_WD]
    law_p = row[K.F_LAW_P]
    law = IP[b, K.I_LAW]
    kind = IP[b, K.I_NOISE_KIND]
    qmode = IP[b, K.I_QMODE]
    hold_samples = IP[b, K.I_HOLD]
    delay = IP[b, K.I_DELAY]
    rec0 = IP[b, K.I_REC_FROM]
    r_row = IP[b, K.I_R_ROW]
    d_row = IP[b, K.I_D_ROW]
    dec = IP[b, K.I_DECIMATE]
    # ---------------------------------------------------------------- state
    SS = L.SS
    xp = load(st, L.XP, zp)
    x = load(st, L.XC, zc)
    wp = buffer(work, 0, zp)        # work buffers of the state updates (views: updated in place)
    wc = buffer(work, npl, zc)
    last_sign = st[SS + K.S_LAST_SIGN]
    armed = st[SS + K.S_ARMED]
    u_prev = st[SS + K.S_U_PREV]
    sn = st[SS + K.S_SIN]
    cs = st[SS + K.S_COS]
    cur_e = st[SS + K.S_CUR_E]
    cur_em = st[SS + K.S_CUR_EM]
    k0 = IS[b, K.J_K]
    k_last = IS[b, K.J_K_LAST]
    rng = rng_from_int(IS[b, K.J_RNG])
    count = IS[b, K.J_RESETS]
    cur_p = IS[b, K.J_CUR_P]
    cur_res = IS[b, K.J_CUR_RES]
    record = trace.shape[2] > 0
    n_rec = stats.shape[1]
    cw = np.cos(2.0 * np.pi * fT)
    sw = np.sin(2.0 * np.pi * fT)
    k = k0
    diverged = False
    while k < k_stop:
        # 1-2: plant output, sensor, error
        y = dot(Pc, xp)
        ym = y
        if kind != NOISE_NONE:
            rng, nv = noise(rng, kind, level)
            ym = ym + nv
        ym = quantize(ym, q, qmode)
        if r_row >= 0:
            r = r_tab[r_row, k]
        else:
            r, sn, cs = sine_reference(k, fT, amp, sn, cs, cw, sw)
        e = r - ym
        # 3-4: controller
        u, x, reset, last_sign, armed, k_last = controller_step_into(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd, law,
                                                                     law_p, x, wc, e, last_sign, armed, k, k_last,
                                                                     hold_samples)
        if reset:
            count += 1
        # 5: held input, plant
        ua = u_prev if delay == 1 else u
        u_prev = u
        if d_row >= 0:
            ua = ua + d_tab[d_row, k]
        xp = plant_step(Pa, Pb, xp, ua, wp)
        if record:
            if dec == 1 or k % dec == 0:
                kk = k // dec
                trace[0, b, kk] = y
                trace[1, b, kk] = ym
                trace[2, b, kk] = u
            trace_reset[b, k] = reset
        if n_rec > 0:
            cur_p, cur_e, cur_em, cur_res = K.open_period(stats, b, K.period(k, fT, rec0), cur_p, cur_e, cur_em,
                                                          cur_res)
            cur_e, cur_em, cur_res = K.accumulate(cur_e, cur_em, cur_res, r - y, e, reset)
        if K.diverges(y, u, thresh):
            IS[b, K.J_DIV_K] = k
            st[SS + K.S_DIV_V] = y
            diverged = True
            k += 1
            break
        k += 1
    K.close_run(stats, b, k, fT, rec0, cur_p, cur_e, cur_em, cur_res, diverged)
    # ---------------------------------------------------------------- save the state
    store(st, L.XP, xp)
    store(st, L.XC, x)
    st[SS + K.S_LAST_SIGN] = last_sign
    st[SS + K.S_ARMED] = armed
    st[SS + K.S_U_PREV] = u_prev
    st[SS + K.S_SIN] = sn
    st[SS + K.S_COS] = cs
    st[SS + K.S_CUR_E] = cur_e
    st[SS + K.S_CUR_EM] = cur_em
    IS[b, K.J_K] = k
    IS[b, K.J_K_LAST] = k_last
    IS[b, K.J_RNG] = np.int64(rng)
    IS[b, K.J_RESETS] = count
    IS[b, K.J_CUR_P] = cur_p
    IS[b, K.J_CUR_RES] = cur_res
    if diverged:
        IS[b, K.J_STATUS] = K.DIVERGED


@njit(cache=True, parallel=True)
def run_batch(P, IP, S, IS, stats, trace, trace_reset, r_tab, d_tab, order, k_stop, n_chunks, zp, zc):
    """Advance the loops ``order`` (indices into the buffers) to their ``k_stop``, spread
    round-robin over ``n_chunks`` threads. Diverged loops are skipped."""
    nb = order.shape[0]
    work = np.empty((n_chunks, len(zp) + len(zc)))
    for c in prange(n_chunks):
        for m in range(c, nb, n_chunks):
            b = order[m]
            if IS[b, K.J_STATUS] != K.DIVERGED:
                run_one(b, P, IP, S, IS, stats, trace, trace_reset, r_tab, d_tab, k_stop[b], work[c], zp, zc)
