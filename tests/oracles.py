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
