"""The batched fixed-point kernel: ``clegg.simulation.scalar``'s sample order with the
controller's steps 3-4 in integers (``fixed_step.controller_step_fixed``,
``docs/notes/fixed-point.md``).

Everything but the controller is the scalar kernel's, in its order: plant output, sensor noise
and quantizer, reference (sinusoid or table), the controller, computational delay, input
disturbance, plant update, traces (decimated), per-period statistics and the divergence test.
The controller's integer state ``X`` is kept in ``S`` where the double kernels keep ``x`` (as
float64, exact: ``|X| < 2**31``), its coefficients and formats in ``FP``
(``pack.fixed_offsets``), the overflows counted so far and the sample of the first in ``FS``:
a run stopped after any sample and continued by another call gives the numbers of one run.

The matrices are arrays (the shape markers ``zp``, ``zc`` are zero arrays): one compile serves
every plant and controller order. Fixed-point batches always run here (never the lane or the
unrolled kernels; ``clegg.simulation.batch``).
"""
from __future__ import annotations

import warnings

import numpy as np
from numba import njit, prange

from ..arithmetic import FixedPointOverflowWarning, FixedPointWarning
from . import pack as K
from .fixed_step import COEFFICIENTS, controller_step_fixed
from .products import buffer, dot, load, load_square, store
from .step import LAW_BAND, LAW_HYSTERESIS, NOISE_NONE, noise, plant_step, quantize, rng_from_int, sine_reference


def zeroed_coefficients(arrays):
    """Names (``"Ka[0, 1]"``) of the nonzero coefficients of a fixed-point loop's discretized
    controller (``LoopArrays.fixed``) whose integer is 0: the target drops those terms; and
    ``"reset law delta"`` when a nonzero band or hysteresis ``delta`` is 0 at the trigger's scale
    (the law is then the zero crossing)."""
    fc = arrays.fixed
    out = []
    for name in COEFFICIENTS:
        raw = getattr(arrays, name)
        if raw is None:
            continue
        c = np.asarray(raw, float)
        q = np.asarray(fc.ints[name])
        lost = (c != 0) & (q == 0) & ~np.asarray(fc.negligible[name])   # negligible terms vanish by design
        for idx in zip(*np.nonzero(lost)) if c.ndim else ([()] if lost else []):
            out.append(f"{name}[{', '.join(map(str, idx))}]" if idx else name)
    if arrays.law in (LAW_BAND, LAW_HYSTERESIS) and arrays.law_param > 0 and fc.delta == 0:
        out.append("reset law delta")
    return out


def coefficient_report(arrays):
    """``{"max_coefficient_error", "zeroed_coefficients"}`` of a fixed-point loop's controller
    (``{}`` in double precision): the largest ``|c_q - c| / |c|`` over the nonzero coefficients
    and the nonzero coefficients quantized to 0."""
    if arrays.fixed is None:
        return {}
    return {"max_coefficient_error": float(arrays.fixed.max_rel_error),
            "zeroed_coefficients": zeroed_coefficients(arrays)}


def warn_zeroed(arrays, stacklevel=3):
    """A ``FixedPointWarning`` when nonzero coefficients of a fixed-point controller round to 0."""
    if arrays.fixed is None:
        return
    z = zeroed_coefficients(arrays)
    if z:
        warnings.warn(f"arithmetic: {len(z)} nonzero coefficient(s) of the discretized controller round to 0 in "
                      f"their words ({', '.join(z[:4])}{', ...' if len(z) > 4 else ''}): the "
                      "target drops those terms; widen coefficient_bits or leave coefficient_frac_bits = None",
                      FixedPointWarning, stacklevel=stacklevel)


def warn_overflows(what, overflows, first_s, stacklevel=3):
    """One ``FixedPointOverflowWarning`` when any run of ``what`` overflowed: ``overflows`` and
    ``first_s`` (s, NaN if none) are per run (arrays or scalars)."""
    n = np.atleast_1d(np.asarray(overflows, np.int64))
    t = np.atleast_1d(np.asarray(first_s, float))
    bad = np.flatnonzero(n > 0)
    if bad.size == 0:
        return
    i = int(bad[0])
    runs = "" if n.size == 1 else f"{bad.size} of {n.size} runs: "
    warnings.warn(f"{what}: the fixed-point controller overflowed ({runs}{int(n[i])} overflows, the first at "
                  f"t = {t[i]:.6g} s): values were saturated or wrapped, so the results are those of a target with "
                  "overflows; widen the words or change the formats (FixedPoint)",
                  FixedPointOverflowWarning, stacklevel=stacklevel)


@njit(cache=True)
def _ints(row, a, n):
    out = np.empty(n, np.int64)
    for i in range(n):
        out[i] = row[a + i]
    return out


@njit(cache=True)
def run_one_fixed(b, P, IP, S, IS, FP, FS, stats, trace, trace_reset, r_tab, d_tab, k_stop, work, zp, zc):
    """Advance loop ``b`` from sample ``IS[b, J_K]`` to ``k_stop`` (exclusive), or until it diverges."""
    npl = zp.shape[0]
    nc = zc.shape[0]
    row = P[b]
    st = S[b]
    L = K.offsets(npl, nc)
    Pa = load_square(row, L.PA, zp)
    Pb = load(row, L.PB, zp)
    Pc = load(row, L.PC, zp)
    # ---------------------------------------------------------------- the integer controller
    F = K.fixed_offsets(nc)
    fr = FP[b]
    n = F.n_coef
    C = (_ints(fr, F.KA, nc * nc), _ints(fr, F.KB, nc), _ints(fr, F.KC, nc), fr[F.KD],
         _ints(fr, F.RM, nc * nc), _ints(fr, F.RN, nc), _ints(fr, F.TC, nc), fr[F.TD],
         _ints(fr, F.WC, nc), fr[F.WD])
    SH = (_ints(fr, n + F.KA, nc * nc), _ints(fr, n + F.KB, nc), _ints(fr, n + F.KC, nc), fr[n + F.KD],
          _ints(fr, n + F.RM, nc * nc), _ints(fr, n + F.RN, nc), _ints(fr, n + F.TC, nc), fr[n + F.TD],
          _ints(fr, n + F.WC, nc), fr[n + F.WD])
    G = F.G
    f_in = fr[G + K.G_F_IN]
    f_out = fr[G + K.G_F_OUT]
    guard = fr[G + K.G_GUARD]
    words = (fr[G + K.G_W_IN], fr[G + K.G_W_X], fr[G + K.G_W_U], fr[G + K.G_W_ACC])
    rounding = fr[G + K.G_ROUND]
    overflow = fr[G + K.G_OVERFLOW]
    D = fr[G + K.G_DELTA]
    # ---------------------------------------------------------------- the rest, as scalar.run_one
    q = row[K.F_Q]
    level = row[K.F_NOISE]
    amp = row[K.F_AMP]
    fT = row[K.F_FT]
    thresh = row[K.F_THRESH]
    law = IP[b, K.I_LAW]
    kind = IP[b, K.I_NOISE_KIND]
    qmode = IP[b, K.I_QMODE]
    hold_samples = IP[b, K.I_HOLD]
    delay = IP[b, K.I_DELAY]
    rec0 = IP[b, K.I_REC_FROM]
    r_row = IP[b, K.I_R_ROW]
    d_row = IP[b, K.I_D_ROW]
    dec = IP[b, K.I_DECIMATE]
    SS = L.SS
    xp = load(st, L.XP, zp)          # a view of the state row: the plant step updates it in place
    wp = buffer(work, 0, zp)         # the plant step's work buffer (the caller's: a view keeps no reference)
    X = np.empty(nc, np.int64)
    for i in range(nc):
        X[i] = np.int64(st[L.XC + i])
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
    n_ovf = FS[b, K.H_OVERFLOWS]
    first_ovf = FS[b, K.H_FIRST_OVERFLOW]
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
        # 3-4: controller, in integers
        u, _, X, reset, last_sign, armed, k_last, ov = controller_step_fixed(
            C, SH, law, D, X, e, last_sign, armed, k, k_last, hold_samples, f_in, f_out, guard, words, rounding,
            overflow)
        if ov > 0:
            if first_ovf < 0:
                first_ovf = k
            n_ovf += ov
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
    store(st, L.XP, xp)              # (the view already is the state row: kept for the layout's sake)
    for i in range(nc):
        st[L.XC + i] = float(X[i])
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
    FS[b, K.H_OVERFLOWS] = n_ovf
    FS[b, K.H_FIRST_OVERFLOW] = first_ovf
    if diverged:
        IS[b, K.J_STATUS] = K.DIVERGED


@njit(cache=True, parallel=True)
def run_batch_fixed(P, IP, S, IS, FP, FS, stats, trace, trace_reset, r_tab, d_tab, order, k_stop, n_chunks, zp, zc):
    """Advance the loops ``order`` (indices into the buffers) to their ``k_stop``, spread
    round-robin over ``n_chunks`` threads. Diverged loops are skipped."""
    nb = order.shape[0]
    work = np.empty((n_chunks, zp.shape[0]))     # one plant work buffer per thread
    for c in prange(n_chunks):
        for m in range(c, nb, n_chunks):
            b = order[m]
            if IS[b, K.J_STATUS] != K.DIVERGED:
                run_one_fixed(b, P, IP, S, IS, FP, FS, stats, trace, trace_reset, r_tab, d_tab, k_stop[b], work[c],
                              zp, zc)
