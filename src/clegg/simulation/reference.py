"""A slow, independent reference of the sampled-data loop, written with
python-control's discrete-time ``nlsys`` and ``input_output_response``.

It is the oracle the numba kernel is tested against and the baseline of the benchmarks, so it
shares none of the kernel's code or discretization (it imports nothing from
``clegg.simulation.batch``/``kernel`` nor ``clegg.discretize``):

* every block of the controller (``C_pre``, the reset element R, ``C_par``, ``C_post``) is
  discretized on its own with ``control.c2d(..., "tustin")`` and the plant with
  ``control.c2d(..., "zoh")``; the blocks run in series, so the reset trigger is literally the
  output of the discretized ``C_pre`` (the Tustin transform commutes with series connection,
  so this is the same controller as clegg's combined realisation, reached another way);
* the reset logic is plain Python (``docs/notes/sampled-data.md``, ``docs/notes/reset-laws.md``), written
  from the laws' statements in ``clegg.reset_law``: the zero crossing (sign change of the trigger
  against the last nonzero sign), the reset band, the hysteresis and the sector law (on the output
  of the discretized R block), and the integer hold ``Loop.hold_samples``;
* ``reset_coordinates="physical"`` resets the continuous-time states, recovered from each
  block's Tustin state as the trapezoidal mean ``x_k = ((I + Ad) xi_k + Bd in_k) / 2``
  (which is ``W^-1 (xi_k + (T/2) B in_k)``, ``W^-1 = (I + Ad)/2``, derived from c2d's matrices
  alone); R's states jump by ``A_rho``, every other block keeps its continuous state, and each
  Tustin state is recomputed from it with the block's new input;
* ``delay=1`` holds the controller output one more sample (``u_{-1} = 0``); the input disturbance
  ``d`` is added to the plant input.

Scope: quantizer without noise.
"""
from __future__ import annotations

import control
import numpy as np

from ..lti import abcd


class _Block:
    """One Tustin-discretized linear block: ``xi+ = Ad xi + Bd in``, ``out = Cd xi + Dd in``."""

    def __init__(self, sys, T):
        A, B, C, D = abcd(sys)
        self.n = A.shape[0]
        self.D0 = float(D[0, 0])
        if self.n:
            d = control.c2d(control.ss(A, B, C, D), T, "tustin")
            self.Ad, self.Bd, self.Cd, self.Dd = (np.asarray(m, float) for m in (d.A, d.B[:, 0], d.C[0], d.D))
            self.Dd = float(self.Dd[0, 0])
            self.Sd = np.eye(self.n) + self.Ad  # 2 W^-1

    def out(self, xi, inp):
        return (self.Cd @ xi + self.Dd * inp) if self.n else self.D0 * inp

    def step(self, xi, inp):
        return self.Ad @ xi + self.Bd * inp if self.n else xi

    def physical(self, xi, inp):
        """The continuous-time state at the sample (trapezoidal mean)."""
        return 0.5 * (self.Sd @ xi + self.Bd * inp)

    def tustin(self, x, inp):
        """The Tustin state whose continuous-time state is ``x`` with input ``inp``."""
        return np.linalg.solve(self.Sd, 2.0 * x - self.Bd * inp)


def reference_system(loop):
    """A discrete ``control.NonlinearIOSystem`` of ``loop`` with inputs ``[r, d]`` and
    outputs ``[y, y_meas, u, reset]`` (``u`` the controller output at the sample)."""
    T = loop.T
    c = loop.controller
    if loop.sensor.noise_level > 0:
        raise ValueError("the reference has no sensor noise")
    if loop.arithmetic is not None:
        raise ValueError("arithmetic: the reference runs the controller in double precision; use "
                         "loop.with_(arithmetic=None)")
    if c.is_shaped:
        raise ValueError("the reference has no reset-shaping filter (its trigger is C_pre's output)")
    Pd = control.c2d(control.ss(loop.plant), T, "zoh")
    Ap, Bp, Cp = (np.asarray(m, float) for m in (Pd.A, Pd.B[:, 0], Pd.C[0]))
    pre, R, par, post = (_Block(b, T) for b in (c.pre, c.reset.base_linear(), c.parallel, c.post))
    J = np.asarray(c.reset.A_rho, float)
    physical = loop.reset_coordinates == "physical"
    delay = loop.delay
    npl = Ap.shape[0]
    sizes = [npl, pre.n, R.n, par.n, post.n]
    cuts = np.cumsum(sizes)
    n_lin = int(cuts[-1])
    q = loop.sensor.q
    half = 0.0 if loop.sensor.quantizer is not None and loop.sensor.quantizer.mode == "floor" else 0.5
    hold_samples = loop.hold_samples  # integers: the same rule as every sampled mode
    law = loop.reset_law

    def wanted(v, xr, last_sign, armed):
        """The law's wish to reset at this sample and its state afterwards (before the hold):
        ``(wish, new last_sign, new armed, disarm on a reset)``."""
        s = float(np.sign(v)) if np.isfinite(v) else 0.0
        if law.kind == "sector":
            w = float(R.out(xr, v))  # R's output before the reset
            return v * w < -law.eps * w * w, last_sign, armed, False
        if law.kind == "band":
            d = law.delta
            entered = last_sign != 0 and (v < d if last_sign > 0 else -v < d)
            side = s if abs(v) > d else (0.0 if entered else last_sign)
            return entered, side, armed, False
        crossing = s != 0 and last_sign != 0 and s != last_sign
        new_sign = s if s != 0 else last_sign
        if law.kind == "hysteresis":
            return crossing and armed > 0, new_sign, 1.0 if abs(v) > law.delta else armed, True
        return crossing, new_sign, armed, False

    def step(t, x, inp):
        xp, xpre, xr, xq, xo = np.split(x[:n_lin], cuts[:-1])
        u_prev, last_sign, armed, k_last = x[n_lin:]
        r = inp[0]
        k = round(t / T)
        y = float(Cp @ xp)
        ym = q * np.floor(y / q + half) if q > 0 else y
        e = r - ym
        v = pre.out(xpre, e)  # the reset trigger: C_pre's output
        wish, last_sign, new_armed, disarm = wanted(v, xr, last_sign, armed)
        reset = bool(wish) and (k - k_last) > hold_samples
        if disarm and reset and not abs(v) > law.delta:
            new_armed = 0.0
        armed = new_armed
        if reset:
            k_last = k
            if physical:
                w_old = R.out(xr, v) + par.out(xq, v)
                x_o = post.physical(xo, w_old) if post.n else None
                xr = R.tustin(J @ R.physical(xr, v), v)
                if post.n:
                    xo = post.tustin(x_o, R.out(xr, v) + par.out(xq, v))
            else:
                xr = J @ xr
        w = R.out(xr, v) + par.out(xq, v)
        u = post.out(xo, w)
        nxt = np.concatenate([pre.step(xpre, e), R.step(xr, v), par.step(xq, v), post.step(xo, w)])
        ua = (u_prev if delay else u) + inp[1]
        xp_n = Ap @ xp + Bp * ua
        return xp_n, nxt, y, ym, u, reset, last_sign, armed, k_last

    memo = {}

    def once(t, x, inp):
        # python-control evaluates the output and the update at the same (t, x, input): one step
        key = (t, x.tobytes(), np.asarray(inp, float).tobytes())
        if key not in memo:
            memo.clear()
            memo[key] = step(t, x, inp)
        return memo[key]

    def updfcn(t, x, inp, params):
        xp_n, nxt, _, _, u, _, last_sign, armed, k_last = once(t, x, inp)
        return np.concatenate([xp_n, nxt, [u, last_sign, armed, k_last]])

    def outfcn(t, x, inp, params):
        _, _, y, ym, u, reset, _, _, _ = once(t, x, inp)
        return np.array([y, ym, u, float(reset)])

    return control.nlsys(updfcn, outfcn, inputs=2, outputs=4, states=n_lin + 4, dt=T, name="reference")


def reference_simulate(loop, t, r, d=None):
    """Run the reference on the sample grid ``t`` with reference ``r`` and input disturbance ``d``
    (arrays on ``t``; ``d`` default 0); returns ``(y, y_meas, u, reset)``."""
    sys = reference_system(loop)
    x0 = np.zeros(sys.nstates)
    x0[-1] = -(2.0**62)  # no reset yet (sample index of the last reset)
    r = np.asarray(r, float)
    d = np.zeros_like(r) if d is None else np.asarray(d, float)
    resp = control.input_output_response(sys, t, np.vstack([r, d]), x0)
    out = resp.outputs
    return out[0], out[1], out[2], out[3] > 0.5
