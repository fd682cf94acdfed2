"""Continuous-time reference mode: the hybrid system of a reset controller (flow, jump at a
zero crossing of the trigger) with an LTI plant, propagated exactly between events. Method
notes: ``docs/notes/sampled-data.md`` ("The continuous-time reference mode").

Flow ``z' = A z + B w(t)`` with the input ``w`` linear between grid points (exact
for piecewise-linear inputs), trigger ``v = Ct z + Dt w``, jump ``z+ = J z`` at a
sign change of ``v`` (against the last nonzero sign), located inside the step by
Brent's method to ``xtol`` (s) on the exactly propagated trajectory. With time
regularization, a crossing less than ``rho`` after the last reset is skipped.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg
import scipy.optimize

#: The grid must be uniform to this relative tolerance (one exponential serves every step).
GRID_RTOL = 1e-9
#: Default tolerance of a located zero crossing, as a fraction of the step.
CROSSING_XTOL = 1e-9


def _augment(A, B):
    n, m = A.shape[0], B.shape[1]
    M = np.zeros((n + 2 * m, n + 2 * m))
    M[:n, :n] = A
    M[:n, n:n + m] = B
    M[n:n + m, n + m:] = np.eye(m)
    return M


def propagate_hybrid(A, B, Ct, Dt, J, t, w, rho=0.0, thresh=np.inf, xtol=None):
    """Exact propagation of a linear flow with zero-crossing resets.

    Parameters
    ----------
    A, B : flow matrices (n x n, n x m); Ct (n,), Dt (m,) trigger; J (n x n) jump map.
    t : uniform time grid (s); w : inputs on the grid, shape (len(t), m).
    rho : hold time in s.
    thresh : state-norm bound beyond which the run is declared diverging.

    Returns
    -------
    Z : states on the grid (after any jump at that instant), shape (len(t), n)
    reset_times : array of reset instants (s)
    div : (index, norm) of the first grid point over ``thresh``, or None
    """
    n = A.shape[0]
    N = t.size
    h = float(t[1] - t[0])
    if not np.allclose(np.diff(t), h, rtol=GRID_RTOL, atol=0):
        raise ValueError("t must be a uniform time grid in continuous mode")
    xtol = h * CROSSING_XTOL if xtol is None else xtol
    M = _augment(A, B)
    Eh = scipy.linalg.expm(M * h)
    Z = np.full((N, n), np.nan)
    z = np.zeros(n)
    Z[0] = z
    resets = []
    last_sign = 0.0
    t_last = -np.inf

    def trig(zz, ww):
        return float(Ct @ zz + Dt @ ww)

    s0 = np.sign(trig(z, w[0]))
    if s0 != 0:
        last_sign = s0
    for k in range(N - 1):
        slope = (w[k + 1] - w[k]) / h
        tau0 = 0.0
        z0 = z
        w0 = w[k]
        while True:
            rem = h - tau0
            E = Eh if tau0 == 0.0 else scipy.linalg.expm(M * rem)
            z_end = (E @ np.concatenate([z0, w0, slope]))[:n]
            s_end = np.sign(trig(z_end, w[k + 1]))
            if s_end == 0 or last_sign == 0 or s_end == last_sign:
                if s_end != 0:
                    last_sign = s_end
                z = z_end
                break

            def f(tau, z0=z0, w0=w0, slope=slope):
                zz = (scipy.linalg.expm(M * tau) @ np.concatenate([z0, w0, slope]))[:n]
                return trig(zz, w0 + slope * tau)

            f0 = f(0.0)
            if np.sign(f0) == s_end:  # sign changed at the segment start (exactly zero before)
                tc = 0.0
            else:
                tc = scipy.optimize.brentq(f, 0.0, rem, xtol=xtol, rtol=4 * np.finfo(float).eps)
            tcross = t[k] + tau0 + tc
            zc = (scipy.linalg.expm(M * tc) @ np.concatenate([z0, w0, slope]))[:n]
            wc = w0 + slope * tc
            last_sign = s_end
            if tcross - t_last > rho:
                zc = J @ zc
                resets.append(tcross)
                t_last = tcross
            tau0 = tau0 + tc
            z0, w0 = zc, wc
        Z[k + 1] = z
        nz = np.linalg.norm(z)
        if not np.isfinite(nz) or nz > thresh:
            return Z, np.array(resets), (k + 1, nz)
    return Z, np.array(resets), None
