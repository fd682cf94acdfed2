"""One sample of the sampled-data reset loop: the single definition that every
driver follows -- the batched kernel (``clegg.simulation.scalar``), its generic oracle, the
per-sample controller stepper and the generated C code -- in the same order.

The contract, per sample ``k`` of one loop (all sums left to right, fastmath off, no fused
multiply-add; ``clegg.simulation.products`` evaluates them)::

    1  y   = Pc0 xp0 + Pc1 xp1 + ...                          plant output
    2  ym  = y + n_k            (n_k: ``noise``, only when the loop has noise)
       ym  = quantize(ym)       (only when Q > 0)
       e   = r_k - ym                                         measured error
    3  v   = Td e + Tc0 x0 + Tc1 x1 + ...                     reset trigger
       w   = Wd e + Wc0 x0 + Wc1 x1 + ...   (sector law only)  reset element's output
       the reset law (``reset_decision``) on v (and w); a reset when it says so and
             k - k_last > hold_samples (integers). The zero crossing (default): s = sign(v);
             a reset when s != 0, the last nonzero sign exists and differs from s; a zero
             sample neither triggers nor replaces the last nonzero sign
       x   = Rn e + Rm x         (row i: Rn_i e + Rm_i0 x0 + ...)       if reset
    4  u   = Kd e + Kc0 x0 + Kc1 x1 + ...                     controller output
       x   = Kb e + Ka x         (row i: Kb_i e + Ka_i0 x0 + ...)
    5  ua  = u (delay 0) or the previous sample's u (delay 1), plus d_k
       xp  = Pb ua + Pa xp       (row i: Pb_i ua + Pa_i0 xp0 + ...)

Steps 3-4 are the controller (``controller_step``); they depend only on ``e``, the controller
state ``x``, the law's state (last sign, arming) and the sample index of the last reset.

Every function here is an ordinary ``@njit`` function: with ``NUMBA_DISABLE_JIT=1`` the whole
kernel runs as plain Python (debugger, coverage).
"""
from __future__ import annotations

import numpy as np
from numba import njit, uint64

from .products import affine, affine_update, dot_acc, scratch, select
from .rng import splitmix, unit

#: Noise kinds, as stored in the kernels' integer parameters.
NOISE_NONE, NOISE_GAUSSIAN, NOISE_UNIFORM = 0, 1, 2
#: Quantizer modes: rounding ``Q floor(v/Q + 1/2)`` (the paper's) or truncation ``Q floor(v/Q)``.
QUANT_ROUND, QUANT_FLOOR = 0, 1
#: Reset laws, as stored in the kernels' integer parameters (``clegg.reset_law``; the law's one
#: float parameter, ``delta`` or ``eps``, beside it).
LAW_ZERO_CROSSING, LAW_BAND, LAW_HYSTERESIS, LAW_SECTOR = 0, 1, 2, 3
#: The law codes by ``kind`` of ``clegg.reset_law``.
LAW_CODES = {"zero_crossing": LAW_ZERO_CROSSING, "band": LAW_BAND, "hysteresis": LAW_HYSTERESIS,
             "sector": LAW_SECTOR}
#: The sinusoidal reference is advanced by rotation and re-synchronised with the exact sine
#: every ``SINE_RESYNC`` samples (a power of two), so that round-off cannot accumulate.
SINE_RESYNC = 1024


@njit(cache=True, inline="always")
def noise(rng, kind, level):
    """One sample of seeded sensor noise: ``(new rng state, value)``.

    Gaussian by Box-Muller from two splitmix64 draws (``level`` = sigma), or uniform on
    ``[-level, level]`` from one draw.
    """
    if kind == NOISE_GAUSSIAN:
        rng, b1 = splitmix(rng)
        rng, b2 = splitmix(rng)
        return rng, level * np.sqrt(-2.0 * np.log(unit(b1))) * np.cos(2.0 * np.pi * unit(b2))
    if kind == NOISE_UNIFORM:
        rng, b1 = splitmix(rng)
        return rng, level * (2.0 * unit(b1) - 1.0)
    return rng, 0.0


@njit(cache=True, inline="always")
def quantize(v, q, mode):
    """Quantizer of step ``q`` (``q = 0``: none), rounding or truncating by ``mode``."""
    if q > 0.0:
        if mode == QUANT_FLOOR:
            return q * np.floor(v / q)
        return q * np.floor(v / q + 0.5)
    return v


@njit(cache=True, inline="always", error_model="numpy")
def quantize_sel(v, q, mode):
    """``quantize`` without branches (the lane kernel): both modes and ``v`` itself are
    evaluated and one is selected, so the value is ``quantize``'s bit for bit (``v / q`` with
    ``q = 0`` is computed and discarded)."""
    t = v / q
    t = t if mode == QUANT_FLOOR else t + 0.5
    w = q * np.floor(t)
    return w if q > 0.0 else v


@njit(cache=True, inline="always")
def sine_reference(k, fT, amp, sn, cs, cw, sw):
    """``amp sin(2 pi fT k)`` by rotation: returns ``(r_k, sin, cos of sample k + 1)``.

    ``(sn, cs)`` are the sine and cosine of sample ``k``; ``(cw, sw)`` those of one sample's
    phase step. At every multiple of ``SINE_RESYNC`` they are recomputed from the exact phase.
    """
    if (k & (SINE_RESYNC - 1)) == 0:
        sn, cs = sine_resync(k, fT)
    return sine_rotate(amp, sn, cs, cw, sw)


@njit(cache=True, inline="always")
def sine_resync(k, fT):
    """Sine and cosine of sample ``k``'s phase ``2 pi fT k``, from its fractional cycle."""
    cyc = fT * k
    ph = 2.0 * np.pi * (cyc - np.floor(cyc))
    return np.sin(ph), np.cos(ph)


@njit(cache=True, inline="always")
def sine_rotate(amp, sn, cs, cw, sw):
    """``(amp sn, sin and cos one sample later)``: one rotation by the phase step."""
    return amp * sn, sn * cw + cs * sw, cs * cw - sn * sw


@njit(cache=True, inline="always")
def reset_decision(v, w, law, delta, last_sign, armed, k, k_last, hold_samples):
    """The reset law (``law``, parameter ``delta``) on the trigger ``v``, with the hold of time
    regularization: the one definition of every law (``clegg.reset_law``, ``docs/notes/reset-laws.md``).

    ``w`` is the reset element's output before the reset (read by ``LAW_SECTOR`` only),
    ``last_sign`` the law's sign state (the last nonzero sign of ``v``; for ``LAW_BAND`` the side
    ``v`` was last seen outside the band, 0 after an entry), ``armed`` the arming of
    ``LAW_HYSTERESIS`` (1.0 or 0.0). Returns ``(reset, last_sign, armed)`` after this sample. A
    wanted reset happens only when more than ``hold_samples`` samples have passed since the last
    reset (``k - k_last > hold_samples``, integers); a wanted reset inside the hold is skipped
    (its sign and band state are consumed), not postponed.

    * ``LAW_ZERO_CROSSING``: ``sign(v)`` nonzero and different from the last nonzero sign;
      ``v == 0`` changes nothing.
    * ``LAW_BAND``: ``last_sign != 0`` and ``last_sign * v < delta``; then ``last_sign`` is
      ``sign(v)`` if ``|v| > delta``, else 0 if the band was entered, else unchanged.
    * ``LAW_HYSTERESIS``: the zero crossing, and ``armed``; then ``armed`` is 1 if
      ``|v| > delta``, else 0 if a reset happened, else unchanged.
    * ``LAW_SECTOR``: ``v * w < -delta * (w * w)``.
    """
    allowed = (k - k_last) > hold_samples
    if law == LAW_BAND:
        hit = last_sign != 0.0 and last_sign * v < delta
        if abs(v) > delta:
            last_sign = 1.0 if v > 0.0 else -1.0
        elif hit:
            last_sign = 0.0
        return hit and allowed, last_sign, armed
    if law == LAW_SECTOR:
        return (v * w < -delta * (w * w)) and allowed, last_sign, armed
    s = 0.0
    if v > 0.0:
        s = 1.0
    elif v < 0.0:
        s = -1.0
    if s == 0.0:
        return False, last_sign, armed
    hit = last_sign != 0.0 and s != last_sign
    if law == LAW_HYSTERESIS:
        reset = hit and armed != 0.0 and allowed
        return reset, s, (1.0 if abs(v) > delta else (0.0 if reset else armed))
    return hit and allowed, s, armed


@njit(cache=True, inline="always")
def reset_decision_sel(v, w, law, delta, last_sign, armed, k, k_last, hold_samples):
    """``reset_decision`` without branches (the lane kernel): every law evaluated, the one of
    ``law`` selected; the same ``(reset, last_sign, armed)``."""
    allowed = (k - k_last) > hold_samples
    s = 1.0 if v > 0.0 else (-1.0 if v < 0.0 else 0.0)
    nz = s != 0.0
    seen = last_sign != 0.0
    zc = nz & seen & (s != last_sign)
    hy = zc & (armed != 0.0)
    bh = seen & (last_sign * v < delta)
    outside = abs(v) > delta
    sc = v * w < -delta * (w * w)
    is_b = law == LAW_BAND
    is_h = law == LAW_HYSTERESIS
    is_s = law == LAW_SECTOR
    hit = bh if is_b else (sc if is_s else (hy if is_h else zc))
    reset = hit & allowed
    ls_zc = s if nz else last_sign
    ls_b = s if outside else (0.0 if bh else last_sign)
    ls = ls_b if is_b else (last_sign if is_s else ls_zc)
    arm_h = 1.0 if outside else (0.0 if reset else armed)
    return reset, ls, (arm_h if is_h else armed)


@njit(cache=True, inline="always")
def controller_step(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd, law, delta, x, e, last_sign, armed, k, k_last,
                    hold_samples):
    """Steps 3-4 of the contract: trigger, reset law, reset, output, state update.

    Returns ``(u, x, reset, last_sign, armed, k_last)``; ``x`` is a tuple (fast path) or an array
    (the per-sample stepper; updated in place and returned), matrices likewise, flat row-major.
    The reset element's output ``Wd e + Wc x`` is computed only for ``LAW_SECTOR``, the one law
    that reads it.
    """
    return controller_step_into(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd, law, delta, x, scratch(x), e, last_sign,
                                armed, k, k_last, hold_samples)


@njit(cache=True, inline="always")
def controller_step_into(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd, law, delta, x, work, e, last_sign, armed, k, k_last,
                         hold_samples):
    """``controller_step`` with the work buffer ``work`` of the state updates, allocated once by
    the caller (``products.scratch`` for an array, ``products.buffer`` for a view): an array or
    a view ``x`` (the generic kernel) is updated in place (``products.affine_update``), so that
    no sample allocates; a tuple is a value. The same sums either way."""
    v = dot_acc(Td * e, Tc, x)
    w = dot_acc(Wd * e, Wc, x) if law == LAW_SECTOR else 0.0
    reset, last_sign, armed = reset_decision(v, w, law, delta, last_sign, armed, k, k_last, hold_samples)
    if reset:
        x = affine_update(Rm, Rn, x, e, work)
        k_last = k
    u = dot_acc(Kd * e, Kc, x)
    x = affine_update(Ka, Kb, x, e, work)
    return u, x, reset, last_sign, armed, k_last


@njit(cache=True, inline="always")
def reset_test(Tc, Td, w, law, delta, x, e, last_sign, armed, k, k_last, hold_samples):
    """Step 3's decision without branches (the lane kernel): ``(reset, last_sign, armed, k_last)``;
    ``w`` is the reset element's output ``Wd e + Wc x`` (read by ``LAW_SECTOR`` only: the lane
    kernel computes it only in batches that have a sector law)."""
    v = dot_acc(Td * e, Tc, x)
    reset, last_sign, armed = reset_decision_sel(v, w, law, delta, last_sign, armed, k, k_last, hold_samples)
    return reset, last_sign, armed, (k if reset else k_last)


@njit(cache=True, inline="always")
def reset_map(Rm, Rn, x, e, reset):
    """Step 3's reset without branches: ``Rn e + Rm x`` evaluated and selected where ``reset``."""
    return select(reset, affine(Rm, Rn, x, e), x)


@njit(cache=True, inline="always")
def controller_update(Ka, Kb, Kc, Kd, x, e):
    """Step 4: ``(u, next x)``."""
    return dot_acc(Kd * e, Kc, x), affine(Ka, Kb, x, e)


@njit(cache=True, inline="always")
def controller_step_sel(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd, law, delta, x, e, last_sign, armed, k, k_last,
                        hold_samples):
    """``controller_step`` without branches, from the pieces the lane kernel runs in turn
    (``reset_test``, ``reset_map``, ``controller_update``): the same sums, the same results
    bit for bit."""
    w = dot_acc(Wd * e, Wc, x)
    reset, last_sign, armed, k_last = reset_test(Tc, Td, w, law, delta, x, e, last_sign, armed, k, k_last,
                                                 hold_samples)
    x = reset_map(Rm, Rn, x, e, reset)
    u, x = controller_update(Ka, Kb, Kc, Kd, x, e)
    return u, x, reset, last_sign, armed, k_last


@njit(cache=True, inline="always")
def plant_step(Pa, Pb, xp, ua, work):
    """Step 5: exact ZOH update of the plant state under the held input ``ua`` (a view or an
    array ``xp`` in place, through the work buffer ``work``: ``products.affine_update``)."""
    return affine_update(Pa, Pb, xp, ua, work)


def rng_state(seed):
    """The splitmix64 state of a seed, as stored in the int64 state array (two's complement)."""
    return int(np.array(seed, dtype=np.uint64).view(np.int64))


@njit(cache=True, inline="always")
def rng_from_int(v):
    return uint64(v)
