"""Continuous-time reference mode: the hybrid system of a reset controller (flow, jump by its
reset law: at a zero crossing of the trigger by default) with an LTI plant, propagated exactly
between events. Method
notes: ``docs/notes/sampled-data.md`` ("The continuous-time reference mode").

Flow ``z' = A z + B w(t)`` with the input ``w`` linear between grid points (exact
for piecewise-linear inputs), trigger ``v = Ct z + Dt w``, jump ``z+ = J z`` at a
sign change of ``v`` (against the last nonzero sign), located inside the step by
Brent's method to ``xtol`` (s) on the exactly propagated trajectory. With time
regularization, a crossing less than ``rho`` after the last reset is skipped. The other reset
laws (``clegg.reset_law``) are detected on the boundaries of their sets (``propagate_hybrid``).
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


#: Events (resets, arming) located inside one step at most; more means the grid is far too coarse
#: for the signal (or a law that keeps firing at one instant).
MAX_EVENTS_PER_STEP = 64


def _law_kind(law):
    """The law's kind as the continuous mode runs it: ``ResetBand(0)`` and ``Hysteresis(0)`` are
    the zero crossing (the same law, sample for sample in the sampled modes)."""
    if law is None:
        return "zero_crossing", 0.0
    p = float(law.parameter)
    if law.kind in ("band", "hysteresis") and p == 0.0:
        return "zero_crossing", 0.0
    return law.kind, p


def propagate_hybrid(A, B, Ct, Dt, J, t, w, rho=0.0, thresh=np.inf, xtol=None, law=None, Cw=None, Dw=None):
    """Exact propagation of a linear flow with resets by a reset law.

    The law's jump set is detected on its boundary inside each step (``docs/notes/reset-laws.md``):
    the zero crossing at a sign change of the trigger ``v`` against its last nonzero sign;
    ``ResetBand(delta)`` when ``v`` enters ``|v| <= delta`` from the side it was last seen on outside
    it (``|v| = delta`` reached from outside), re-armed where ``|v|`` exceeds ``delta``;
    ``Hysteresis(delta)`` at a zero crossing after ``|v| = delta`` was reached since the last reset;
    ``SectorReset(eps)`` where ``g = v w + eps w**2`` (``w`` the reset element's output) turns
    negative. Each event is located by Brent's method to ``xtol``; an event less than ``rho`` after
    the last reset does not reset. A double crossing inside one step is not seen.

    Parameters
    ----------
    A, B : flow matrices (n x n, n x m); Ct (n,), Dt (m,) trigger; J (n x n) jump map.
    t : uniform time grid (s); w : inputs on the grid, shape (len(t), m).
    rho : hold time in s.
    thresh : state-norm bound beyond which the run is declared diverging.
    law : reset law (``clegg.reset_law``; None: the zero crossing).
    Cw (n,), Dw (m,) : the reset element's output ``Cw z + Dw w`` (the sector law only).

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
    kind, p = _law_kind(law)
    if kind == "sector" and (Cw is None or Dw is None):
        raise ValueError("the sector reset law needs the reset element's output row (Cw, Dw)")
    xtol = h * CROSSING_XTOL if xtol is None else xtol
    M = _augment(A, B)
    Eh = scipy.linalg.expm(M * h)
    Z = np.full((N, n), np.nan)
    z = np.zeros(n)
    Z[0] = z
    resets = []
    t_last = -np.inf
    # the law's state: last sign (band: side outside), arming; for the sector law, whether the
    # state is outside the sector since a reset (no new event until the flow is back in the sector)
    st = {"sign": 0.0, "armed": False, "outside": False}

    def trig(zz, ww):
        return float(Ct @ zz + Dt @ ww)

    def sector_g(zz, ww):
        v = trig(zz, ww)
        r_out = float(Cw @ zz + Dw @ ww)
        return v * r_out + p * r_out * r_out

    v0 = trig(z, w[0])
    if kind == "sector":
        st["outside"] = sector_g(z, w[0]) < 0
    if kind == "band":
        st["sign"] = float(np.sign(v0)) if abs(v0) > p else 0.0
    else:
        st["sign"] = float(np.sign(v0))
        st["armed"] = kind == "hysteresis" and abs(v0) > p

    def candidates(z_end, w_end):
        """The events the law's state allows whose condition holds at the segment's end:
        ``[(value function of (z, w), predicate on its value that says it happened, what)]``."""
        v_end = trig(z_end, w_end)
        s_end = float(np.sign(v_end))
        out = []
        if kind == "sector":
            if sector_g(z_end, w_end) < 0:
                out.append((sector_g, lambda g: g < 0, "reset"))
            return out
        if kind == "band":
            a = st["sign"]
            if a != 0 and a * v_end - p < 0:
                out.append((lambda zz, ww: a * trig(zz, ww) - p, lambda g: g < 0, "entry"))
            if a == 0 and abs(v_end) > p:
                out.append((lambda zz, ww: abs(trig(zz, ww)) - p, lambda g: g > 0, "arm"))
            return out
        if st["sign"] != 0 and s_end != 0 and s_end != st["sign"]:
            out.append((trig, lambda g: np.sign(g) == s_end, ("crossing", s_end)))
        if kind == "hysteresis" and not st["armed"] and abs(v_end) > p:
            out.append((lambda zz, ww: abs(trig(zz, ww)) - p, lambda g: g > 0, "arm"))
        return out

    def jump(zc, tc_abs):
        nonlocal t_last
        if tc_abs - t_last > rho:
            resets.append(tc_abs)
            t_last = tc_abs
            return J @ zc, True
        return zc, False

    for k in range(N - 1):
        slope = (w[k + 1] - w[k]) / h
        tau0 = 0.0
        z0 = z
        w0 = w[k]
        for _ in range(MAX_EVENTS_PER_STEP):
            rem = h - tau0
            E = Eh if tau0 == 0.0 else scipy.linalg.expm(M * rem)
            z_end = (E @ np.concatenate([z0, w0, slope]))[:n]
            if kind == "sector":
                if st["outside"] and sector_g(z_end, w[k + 1]) >= 0:
                    st["outside"] = False  # back in the sector by the step's end
                    z = z_end
                    break
                cands = [] if st["outside"] else candidates(z_end, w[k + 1])
            else:
                cands = candidates(z_end, w[k + 1])
            if not cands:
                if kind in ("zero_crossing", "hysteresis"):
                    s_end = float(np.sign(trig(z_end, w[k + 1])))
                    if s_end != 0:
                        st["sign"] = s_end
                z = z_end
                break
            first = None
            for fun, happened, what in cands:
                def f(tau, z0=z0, w0=w0, slope=slope, fun=fun):
                    zz = (scipy.linalg.expm(M * tau) @ np.concatenate([z0, w0, slope]))[:n]
                    return fun(zz, w0 + slope * tau)

                if happened(f(0.0)):  # already at the segment start (exactly on the edge before)
                    tc = 0.0
                else:
                    tc = scipy.optimize.brentq(f, 0.0, rem, xtol=xtol, rtol=4 * np.finfo(float).eps)
                if first is None or tc < first[0]:
                    first = (tc, what)
            tc, what = first
            zc = (scipy.linalg.expm(M * tc) @ np.concatenate([z0, w0, slope]))[:n]
            wc = w0 + slope * tc
            tabs = t[k] + tau0 + tc
            if what == "arm":
                if kind == "band":
                    st["sign"] = float(np.sign(trig(zc, wc))) or st["sign"]
                else:
                    st["armed"] = True
                    st["sign"] = float(np.sign(trig(zc, wc))) or st["sign"]
            elif what == "entry":
                zc, _ = jump(zc, tabs)
                st["sign"] = 0.0
            elif what == "reset":
                zc, _ = jump(zc, tabs)
                st["outside"] = True
            else:  # a zero crossing
                if kind != "hysteresis" or st["armed"]:
                    zc, done = jump(zc, tabs)
                    if done and kind == "hysteresis":
                        st["armed"] = False
                st["sign"] = what[1]
            tau0 = tau0 + tc
            z0, w0 = zc, wc
        else:
            raise ValueError(f"continuous mode: more than {MAX_EVENTS_PER_STEP} reset-law events inside the step at "
                             f"t = {t[k]:.6g} s; use a finer time grid")
        Z[k + 1] = z
        nz = np.linalg.norm(z)
        if not np.isfinite(nz) or nz > thresh:
            return Z, np.array(resets), (k + 1, nz)
    return Z, np.array(resets), None
