"""A slow, independent reference of the sampled-data loop, written with
python-control's discrete-time ``nlsys`` and ``input_output_response``.

It discretizes with ``control.c2d`` (ZOH plant, Tustin controller) instead of
clegg's own discretization, and reimplements the reset logic in plain Python.
It is the oracle the numba kernel is tested against and the baseline of the
benchmarks. Scope: reset triggered by the loop error (``pre = 1``), quantizer
without noise, time regularization, no delay.
"""
from __future__ import annotations

import control
import numpy as np


def reference_system(loop):
    """A discrete ``control.NonlinearIOSystem`` of ``loop`` with input r and
    outputs ``[y, y_meas, u, reset]``."""
    T = loop.T
    c = loop.controller
    if c.pre.nstates or float(np.asarray(c.pre.D)[0, 0]) != 1.0:
        raise ValueError("the reference needs the reset triggered by the loop error (pre = 1)")
    if loop.sensor.noise_level > 0:
        raise ValueError("the reference has no sensor noise")
    if loop.delay or loop.reset_coordinates != "tustin":
        raise ValueError("the reference covers delay=0 and Tustin reset coordinates")
    Pd = control.c2d(control.ss(loop.plant), T, "zoh")
    real = c.realization()
    Cd = control.c2d(control.ss(real.A, real.B, real.C, real.D), T, "tustin")
    Ap, Bp, Cp = (np.asarray(m) for m in (Pd.A, Pd.B, Pd.C))
    Ak, Bk, Ck, Dk = (np.asarray(m) for m in (Cd.A, Cd.B, Cd.C, Cd.D))
    J = real.A_rho
    npl, nc = Ap.shape[0], Ak.shape[0]
    q = loop.sensor.q
    hold = loop.hold_samples  # integer samples: the same rule as every sampled mode

    def step(t, x, r):
        xp, xi = x[:npl], x[npl:npl + nc]
        last_sign, k_last = x[npl + nc], x[npl + nc + 1]
        k = round(t / T)
        y = (Cp @ xp).item()
        ym = q * np.floor(y / q + 0.5) if q > 0 else y
        e = r - ym
        s = float(np.sign(e))
        reset = s != 0 and last_sign != 0 and s != last_sign and (k - k_last) > hold
        if s != 0:
            last_sign = s
        if reset:
            xi = J @ xi
            k_last = k
        u = (Ck @ xi).item() + Dk.item() * e
        return xp, xi, y, ym, u, e, reset, last_sign, k_last

    def updfcn(t, x, u, params):
        xp, xi, y, ym, uc, e, reset, last_sign, k_last = step(t, x, u[0])
        xi_n = Ak @ xi + Bk[:, 0] * e
        xp_n = Ap @ xp + Bp[:, 0] * uc
        return np.concatenate([xp_n, xi_n, [last_sign, k_last]])

    def outfcn(t, x, u, params):
        _, _, y, ym, uc, _, reset, _, _ = step(t, x, u[0])
        return np.array([y, ym, uc, float(reset)])

    return control.nlsys(updfcn, outfcn, inputs=1, outputs=4, states=npl + nc + 2, dt=T, name="reference")


def reference_simulate(loop, t, r):
    """Run the reference on the sample grid ``t`` with reference ``r``; returns (y, y_meas, u, reset)."""
    sys = reference_system(loop)
    x0 = np.zeros(sys.nstates)
    x0[-1] = -(2.0**62)  # no reset yet (sample index of the last reset)
    resp = control.input_output_response(sys, t, np.asarray(r, float)[None], x0)
    out = resp.outputs
    return out[0], out[1], out[2], out[3] > 0.5
