"""numba kernel: a batch of independent sampled-data reset loops (SPEC section 7).

Pure functions over arrays; every Python object is turned into arrays by
``clegg.simulate.batch`` before the call. One call advances a whole batch
(frequencies x settings), in parallel over the machine's cores.
"""
from __future__ import annotations

import numpy as np
from numba import njit, prange, uint64

_GOLDEN = uint64(0x9E3779B97F4A7C15)
_M1 = uint64(0xBF58476D1CE4E5B9)
_M2 = uint64(0x94D049BB133111EB)


@njit(cache=True, inline="always")
def _splitmix(state):
    """One splitmix64 step: returns (new state, 64 random bits)."""
    state = state + _GOLDEN
    z = state
    z = (z ^ (z >> uint64(30))) * _M1
    z = (z ^ (z >> uint64(27))) * _M2
    return state, z ^ (z >> uint64(31))


@njit(cache=True, inline="always")
def _unit(bits):
    """Uniform float in (0, 1) from 64 random bits."""
    return ((bits >> uint64(11)) + 0.5) * (1.0 / 9007199254740992.0)


@njit(cache=True, inline="always")
def _affine(M, v, b, x, e, out):
    """``x <- M[b] x + v[b] e`` through the scratch vector ``out``."""
    n = x.shape[0]
    for i in range(n):
        acc = v[b, i] * e
        for j in range(n):
            acc += M[b, i, j] * x[j]
        out[i] = acc
    for i in range(n):
        x[i] = out[i]


@njit(cache=True)
def _run_one(b, Pa, Pb, Pc, Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, q, noise_kind, noise_level, seed,
             hold, delay, amp, fT, r_tab, d_tab, n_steps, thresh,
             rec_from, pmax_e, pmax_em, pres, tr_y, tr_ym, tr_u, tr_reset, div_k, div_v, n_resets):
    npl = Pa.shape[1]
    nc = Ka.shape[1]
    xp = np.zeros(npl)
    xpn = np.zeros(npl)
    xi = np.zeros(nc)
    xin = np.zeros(nc)
    rng = uint64(seed[b])
    last_sign = 0.0
    k_last = -(1 << 62)
    u_prev = 0.0
    record = tr_y.shape[0] > 0
    use_tab = r_tab.shape[0] > 0
    use_d = d_tab.shape[0] > 0
    n_rec = pmax_e.shape[1]
    count = 0
    qb = q[b]
    nk = noise_kind[b]
    nl = noise_level[b]
    for k in range(n_steps[b]):
        # 1. sample the plant output and the sensor
        y = 0.0
        for i in range(npl):
            y += Pc[b, i] * xp[i]
        ym = y
        if nk == 1:
            rng, bits1 = _splitmix(rng)
            rng, bits2 = _splitmix(rng)
            ym += nl * np.sqrt(-2.0 * np.log(_unit(bits1))) * np.cos(2.0 * np.pi * _unit(bits2))
        elif nk == 2:
            rng, bits1 = _splitmix(rng)
            ym += nl * (2.0 * _unit(bits1) - 1.0)
        if qb > 0.0:
            ym = qb * np.floor(ym / qb + 0.5)
        if use_tab:
            r = r_tab[b, k]
        else:
            r = amp[b] * np.sin(2.0 * np.pi * ((fT[b] * k) % 1.0))
        e = r - ym
        # 2. reset test on the trigger: sign change against the last nonzero sign
        v = Td[b] * e
        for i in range(nc):
            v += Tc[b, i] * xi[i]
        s = 0.0
        if v > 0.0:
            s = 1.0
        elif v < 0.0:
            s = -1.0
        reset = False
        if s != 0.0:
            if last_sign != 0.0 and s != last_sign and (k - k_last) > hold[b]:
                reset = True
            last_sign = s
        if reset:
            k_last = k
            count += 1
            _affine(Rm, Rn, b, xi, e, xin)
        # 3. controller output and state update
        u = Kd[b] * e
        for i in range(nc):
            u += Kc[b, i] * xi[i]
        _affine(Ka, Kb, b, xi, e, xin)
        ua = u_prev if delay[b] == 1 else u
        u_prev = u
        if use_d:
            ua += d_tab[b, k]
        # 4. plant, exact ZOH
        _affine(Pa, Pb, b, xp, ua, xpn)
        if record:
            tr_y[b, k] = y
            tr_ym[b, k] = ym
            tr_u[b, k] = u
            tr_reset[b, k] = reset
        if n_rec > 0:
            p = int(np.floor(fT[b] * k)) - rec_from[b]
            if 0 <= p < n_rec:
                a = abs(r - y)
                if a > pmax_e[b, p]:
                    pmax_e[b, p] = a
                a = abs(e)
                if a > pmax_em[b, p]:
                    pmax_em[b, p] = a
                if reset:
                    pres[b, p] += 1
        if not (abs(y) < thresh[b]) or not (abs(u) < 1e300):
            div_k[b] = k
            div_v[b] = y
            break
    n_resets[b] = count


@njit(cache=True, parallel=True)
def run_batch(Pa, Pb, Pc, Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, q, noise_kind, noise_level, seed,
              hold, delay, amp, fT, r_tab, d_tab, n_steps, thresh, rec_from,
              pmax_e, pmax_em, pres, tr_y, tr_ym, tr_u, tr_reset, div_k, div_v, n_resets,
              order, n_chunks):
    """Advance every loop of the batch; loops are dealt round-robin from ``order``
    (longest first) to ``n_chunks`` parallel workers."""
    nb = order.shape[0]
    for c in prange(n_chunks):
        for m in range(c, nb, n_chunks):
            _run_one(order[m], Pa, Pb, Pc, Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, q, noise_kind, noise_level,
                     seed, hold, delay, amp, fT, r_tab, d_tab, n_steps, thresh, rec_from,
                     pmax_e, pmax_em, pres, tr_y, tr_ym, tr_u, tr_reset, div_k, div_v, n_resets)
