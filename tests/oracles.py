"""Independent oracles used by the tests.

``periodic_harmonics`` computes the harmonics of a reset element driven by
``sin(w t)`` from its *time-domain* periodic steady state: exact propagation of
the flow between the known reset instants (matrix exponential of the element
augmented with a sine/cosine oscillator), the periodic orbit from the jump
condition ``x(T/2+) = -x(0+)``, and Fourier integrals by composite
Gauss-Legendre quadrature on panels graded towards the reset instant. It does
not use the Theta formula.
"""
from __future__ import annotations

import numpy as np
import scipy.linalg


def _augmented(A, B, w):
    n = A.shape[0]
    M = np.zeros((n + 2, n + 2))
    M[:n, :n] = A
    M[:n, n] = B[:, 0]
    M[n, n + 1] = w       # s' = w c
    M[n + 1, n] = -w      # c' = -w s
    return M


def periodic_orbit(A, B, A_rho, w):
    """State just after the reset at t = 0 on the periodic orbit."""
    n = A.shape[0]
    h = np.pi / w
    Eh = scipy.linalg.expm(_augmented(A, B, w) * h)
    Phi = Eh[:n, :n]
    g = Eh[:n, n + 1]  # response to the oscillator started at s=0, c=1
    return np.linalg.solve(np.eye(n) + A_rho @ Phi, -A_rho @ g)


def periodic_harmonics(A, B, C, D, A_rho, w, harmonics=(1, 3, 5), panels=80, order=20):
    """Harmonic ratios H_n of the output, ``y_n(t) = Im(H_n exp(j n w t))``."""
    A, B, C, D, A_rho = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D, A_rho))
    B = B.reshape(-1, 1)
    n = A.shape[0]
    h = np.pi / w
    x0 = periodic_orbit(A, B, A_rho, w)
    z0 = np.concatenate([x0, [0.0, 1.0]])
    M = _augmented(A, B, w)
    lam = max(np.max(np.abs(np.linalg.eigvals(A))), w)
    t_first = min(h, 1e-4 / lam)
    edges = np.concatenate([[0.0], np.geomspace(t_first, h, panels)])
    xg, wg = np.polynomial.legendre.leggauss(order)
    a, b = edges[:-1, None], edges[1:, None]
    t = (0.5 * (b - a) * xg[None] + 0.5 * (a + b)).ravel()
    wt = (0.5 * (b - a) * wg[None]).ravel()
    Z = scipy.linalg.expm(M[None] * t[:, None, None]) @ z0
    y = Z[:, :n] @ C[0] + D[0, 0] * Z[:, n]
    out = {}
    for k in harmonics:
        c = (2 * w / np.pi) * np.sum(wt * y * np.exp(-1j * k * w * t))
        out[k] = 1j * c
    return out


def triggered_harmonics(A, B, C, D, A_rho, Ct, Dt, w, harmonics=(1, 3, 5), panels=80, order=20,
                        scan=64):
    """Harmonic ratios of a realisation whose resets are triggered by ``v = Ct x + Dt e``.

    For a whole reset controller (``ControllerRealization``: linear parts before,
    beside and after R, and any filter on the trigger) driven by ``e = sin(w t)``.
    The reset instants are not assumed: the half-wave-antisymmetric periodic orbit
    ``x(t1 + pi/w +) = -x(t1 +)`` is built for a candidate reset instant ``t1``, and
    ``t1`` is the root of the trigger ``v(t1)`` on that orbit (scanned over half a
    period, refined by Brent's method). The orbit is then checked to have exactly one
    sign change of ``v`` per half period (else ``ValueError``), and the harmonics are
    Fourier integrals over ``[t1, t1 + pi/w)`` as in ``periodic_harmonics``.
    """
    import scipy.optimize

    A, B, C, D, A_rho = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D, A_rho))
    B = B.reshape(-1, 1)
    Ct = np.asarray(Ct, float).ravel()
    Dt = float(np.asarray(Dt, float).ravel()[0])
    n = A.shape[0]
    h = np.pi / w
    M = _augmented(A, B, w)
    Eh = scipy.linalg.expm(M * h)
    Phi, G = Eh[:n, :n], Eh[:n, n:]
    K = np.linalg.solve(np.eye(n) + A_rho @ Phi, -A_rho @ G)   # x(t1+) = K [s1; c1]

    def post_reset(t1):
        osc = np.array([np.sin(w * t1), np.cos(w * t1)])
        return K @ osc, osc

    def trigger_before(t1):
        xp, osc = post_reset(t1)
        x_minus = -(Phi @ xp + G @ osc)            # x(t1-) = -x(t1 + h -)
        return Ct @ x_minus + Dt * osc[0]

    grid = np.linspace(0.0, h, scan + 1)
    f = np.array([trigger_before(t) for t in grid])
    roots = [scipy.optimize.brentq(trigger_before, grid[i], grid[i + 1], xtol=1e-15 * h, rtol=1e-15)
             for i in np.flatnonzero(np.sign(f[:-1]) * np.sign(f[1:]) < 0)]
    roots += [grid[i] for i in np.flatnonzero(f == 0)]
    # t1 and t1 + h are the same pair of reset instants: keep one of each, in [0, h)
    uniq = []
    for r in sorted(np.mod(roots, h)):
        r = 0.0 if h - r < 1e-9 * h else r
        if not any(abs(r - u) < 1e-9 * h for u in uniq):
            uniq.append(r)
    roots = uniq
    lam = max(np.max(np.abs(np.linalg.eigvals(A))), w)
    t_first = min(h, 1e-4 / lam)
    edges = np.concatenate([[0.0], np.geomspace(t_first, h, panels)])
    xg, wg = np.polynomial.legendre.leggauss(order)
    a, b = edges[:-1, None], edges[1:, None]
    tau = (0.5 * (b - a) * xg[None] + 0.5 * (a + b)).ravel()
    wt = (0.5 * (b - a) * wg[None]).ravel()
    Etau = scipy.linalg.expm(M[None] * tau[:, None, None])
    found = []
    for t1 in roots:
        xp, osc = post_reset(t1)
        Z = Etau @ np.concatenate([xp, osc])
        v = Z[:, :n] @ Ct + Dt * Z[:, n]
        inner = v[np.abs(v) > 1e-9 * np.max(np.abs(v))]
        if inner.size and np.all(np.sign(inner) == np.sign(inner[0])):
            found.append((t1, Z))
    if len(found) != 1:
        raise ValueError(f"w = {w:g} rad/s: {len(found)} orbits with one trigger crossing per half period "
                         f"(candidates {roots}); the two-reset periodic orbit is not unique")
    t1, Z = found[0]
    y = Z[:, :n] @ C[0] + D[0, 0] * Z[:, n]
    t = t1 + tau
    return {k: 1j * (2 * w / np.pi) * np.sum(wt * y * np.exp(-1j * k * w * t)) for k in harmonics}
