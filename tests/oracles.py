"""Independent oracles used by the tests.

``periodic_harmonics`` computes the harmonics of a reset element driven by
``sin(w t)`` from its *time-domain* periodic steady state: exact propagation of
the flow between the known reset instants (matrix exponential of the element
augmented with a sine/cosine oscillator), the periodic orbit from the jump
condition ``x(T/2+) = -x(0+)``, and the Fourier integrals over the half period
evaluated exactly on that orbit (``int_0^h e^{(M - j k w I) t} dt`` as a block of
one matrix exponential, Van Loan's construction). It does not use the Theta formula.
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


def _half_period_harmonics(M, z0, c, w, harmonics, t0=0.0):
    """``H_k = j (2 w / pi) int_0^h c^T e^{M tau} z0 e^{-j k w (t0 + tau)} dtau`` with ``h = pi/w``.

    The integral of ``e^{N tau}``, ``N = M - j k w I``, over ``[0, h]`` is the top-right block of
    ``expm([[N, I], [0, 0]] h)`` -- exact, also where ``N`` is singular (the oscillator's own mode
    at k = 1). With the half-wave antisymmetry of the orbit, the half period gives the full
    Fourier coefficient of every odd harmonic."""
    m = M.shape[0]
    h = np.pi / w
    # balance first (M = S Mb S^-1, so the integral is S Fb S^-1): realisations of whole
    # controllers reach ||M|| ~ 1e13 (the mass loop's gains), which expm would not survive
    _, (sc, _) = scipy.linalg.matrix_balance(M, permute=False, separate=True)
    Mb = M * sc[None, :] / sc[:, None]
    cb, zb = c * sc, z0 / sc
    out = {}
    for k in harmonics:
        V = np.zeros((2 * m, 2 * m), complex)
        V[:m, :m] = Mb - 1j * k * w * np.eye(m)
        V[:m, m:] = np.eye(m)
        F = scipy.linalg.expm(V * h)[:m, m:]
        out[k] = 1j * (2 * w / np.pi) * np.exp(-1j * k * w * t0) * (cb @ F @ zb)
    return out


def periodic_orbit(A, B, A_rho, w):
    """State just after the reset at t = 0 on the periodic orbit."""
    n = A.shape[0]
    h = np.pi / w
    Eh = scipy.linalg.expm(_augmented(A, B, w) * h)
    Phi = Eh[:n, :n]
    g = Eh[:n, n + 1]  # response to the oscillator started at s=0, c=1
    return np.linalg.solve(np.eye(n) + A_rho @ Phi, -A_rho @ g)


def periodic_harmonics(A, B, C, D, A_rho, w, harmonics=(1, 3, 5)):
    """Harmonic ratios H_n of the output, ``y_n(t) = Im(H_n exp(j n w t))``."""
    A, B, C, D, A_rho = (np.atleast_2d(np.asarray(m, float)) for m in (A, B, C, D, A_rho))
    B = B.reshape(-1, 1)
    x0 = periodic_orbit(A, B, A_rho, w)
    z0 = np.concatenate([x0, [0.0, 1.0]])
    c = np.concatenate([C[0], [D[0, 0], 0.0]])  # y = C x + D sin(w t)
    return _half_period_harmonics(_augmented(A, B, w), z0, c, w, harmonics)


def _orbit_samples(M, z0, h, n_uniform=4096, n_geometric=40):
    """States on ``[0, h)``: a uniform grid (powers of one step's exponential) and, towards the
    start where a trigger leaves zero, the times ``h / n_uniform * 2^-i``, i = 1 .. n_geometric,
    each from its own exponential (squaring up from the smallest would multiply its round-off by
    2^n_geometric and invent sign changes of a trigger that is ~1e-14 there)."""
    step = scipy.linalg.expm(M * (h / n_uniform))
    Z = np.empty((n_uniform, z0.size))
    z = z0.copy()
    for i in range(n_uniform):
        Z[i] = z
        z = step @ z
    dt = (h / n_uniform) * 2.0 ** -np.arange(n_geometric, 0, -1)
    near = scipy.linalg.expm(M[None] * dt[:, None, None]) @ z0
    return np.vstack([near, Z])


def triggered_harmonics(A, B, C, D, A_rho, Ct, Dt, w, harmonics=(1, 3, 5), scan=64):
    """Harmonic ratios of a realisation whose resets are triggered by ``v = Ct x + Dt e``.

    For a whole reset controller (``ControllerRealization``: linear parts before,
    beside and after R, and any filter on the trigger) driven by ``e = sin(w t)``.
    The reset instants are not assumed: the half-wave-antisymmetric periodic orbit
    ``x(t1 + pi/w +) = -x(t1 +)`` is built for a candidate reset instant ``t1``, and
    ``t1`` is the root of the trigger ``v(t1)`` on that orbit (scanned over half a
    period, refined by Brent's method). The orbit is then checked to have exactly one
    sign change of ``v`` per half period (else ``ValueError``), and the harmonics are
    the exact Fourier integrals over ``[t1, t1 + pi/w)`` as in ``periodic_harmonics``.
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
    found = []
    for t1 in roots:
        xp, osc = post_reset(t1)
        z1 = np.concatenate([xp, osc])
        Z = _orbit_samples(M, z1, h)
        v = Z[:, :n] @ Ct + Dt * Z[:, n]
        inner = v[np.abs(v) > 1e-9 * np.max(np.abs(v))]
        if inner.size and np.all(np.sign(inner) == np.sign(inner[0])):
            found.append((t1, z1))
    if len(found) != 1:
        raise ValueError(f"w = {w:g} rad/s: {len(found)} orbits with one trigger crossing per half period "
                         f"(candidates {roots}); the two-reset periodic orbit is not unique")
    t1, z1 = found[0]
    c = np.concatenate([C[0], [D[0, 0], 0.0]])
    return _half_period_harmonics(M, z1, c, w, harmonics, t0=t1)


# ---------------------------------------------------------------- H_beta oracles
# Built from python-control's interconnection and plain numpy/scipy, never from clegg's
# closed-loop builder, so that a bug there cannot hide in both sides of a comparison.

def closed_loop_ss(controller, plant):
    """The base-linear loop ``e = r - y``, ``u = C(e)``, ``y = P(u)`` interconnected by
    python-control; states ``[plant; controller]`` in the realisations' own order (the
    controller's ``[non-resetting; resetting]``). ``plant`` must be a ``control.StateSpace``
    (its realisation is what the certificate's coordinates refer to)."""
    import control
    real = controller.realization()
    P = control.ss(plant.A, plant.B, plant.C, plant.D, inputs="u", outputs="y", name="P")
    C = control.ss(real.A, real.B, real.C, real.D, inputs="e", outputs="u", name="C")
    s = control.summing_junction(["r", "-y"], "e", name="sum")
    sys = control.interconnect([P, C, s], inplist=["r"], outlist=["y"])
    labels = list(sys.state_labels)
    assert labels == [f"P_x[{i}]" for i in range(P.nstates)] + [f"C_x[{i}]" for i in range(C.nstates)], labels
    return sys, real.n_reset, real.A_rho_r


def _jacobi_min_eig(M):
    """Smallest eigenvalue of ``D M D`` with ``D = diag(M)^-1/2`` (Sylvester: same inertia as M,
    but free of the scaling that makes a raw eigenvalue test unreliable); -inf if diag(M) <= 0."""
    d = np.diag(M)
    if np.any(d <= 0):
        return -np.inf
    s = 1.0 / np.sqrt(d)
    return float(np.min(np.linalg.eigvalsh(s[:, None] * M * s[None, :])))


def verify_certificate(A, Cy, n_p, n_r, A_rho_r, P, beta):
    """Margins of an H_beta certificate ``(P, beta)`` in the coordinates of ``A`` (docs/notes/stability.md):
    ``P > 0``, ``A^T P + P A < 0``, ``P B_0 = C_0^T`` with ``C_0 = [beta C_p, 0, P_rho]`` and
    ``A_rho^T P_rho A_rho - P_rho <= 0`` (``P_rho = P[R, R]``).

    ``equality`` is the relative residual of the returned ``P``. The definiteness margins are those
    of ``P`` with its reset columns (and rows) replaced by the exact ``C_0^T``, so positive margins
    prove that an exact certificate exists (a solver meets the equality only to its tolerance).
    Definiteness on Jacobi-scaled matrices, positive = satisfied.
    """
    n = A.shape[0]
    R = slice(n - n_r, n)
    P = 0.5 * (P + P.T)
    want = np.vstack([Cy[:, :n_p].T @ beta.reshape(n_r, 1).T, np.zeros((n - n_p - n_r, n_r)), P[R, R]])
    equality = float(np.linalg.norm(P[:, R] - want) / np.linalg.norm(P[:, R]))
    Pe = P.copy()
    Pe[:, R] = want
    Pe[R, :] = want.T
    lyap = A.T @ Pe + Pe @ A
    Prr = Pe[R, R]
    stein = A_rho_r.T @ Prr @ A_rho_r - Prr
    return {"P": _jacobi_min_eig(Pe), "lyapunov": _jacobi_min_eig(-lyap), "equality": equality,
            "partial_reset": float(-np.max(np.linalg.eigvalsh(stein)) / np.linalg.norm(Prr, 2))}


def diagonal_spr_margins(A, Cy, n_r, omega):
    """Necessary condition for H_beta, one linear program per reset state (scipy's HiGHS).

    ``H_beta(s) = C_0 (sI - A)^-1 B_0`` strictly positive real implies ``Re H_ii(jw) > 0`` for every
    w and i. With ``X(s) = (sI - A)^-1 B_0``, ``H_ii = beta_i C_p X_i + sum_j P_rho[i, j] X_r[j, i]``,
    linear in ``beta_i`` and row i of ``P_rho``; ``P_rho[i, i] > 0`` is normalised to 1 (the
    conditions are homogeneous). Returns, per reset state, the largest achievable
    ``min_w Re H_ii(jw) / (sum of the coefficients' magnitudes)``, capped at 1: a negative value at
    any i proves that no certificate exists; for one reset state a positive value is the theta_N
    test (Hosseini & HosseinNia) on the grid.
    """
    import scipy.optimize
    n = A.shape[0]
    w = np.asarray(omega, float)
    B0 = np.zeros((n, n_r))
    B0[n - n_r:] = np.eye(n_r)
    X = np.linalg.solve(1j * w[:, None, None] * np.eye(n)[None] - A[None], np.broadcast_to(B0, (w.size, n, n_r)))
    g1 = np.einsum("j,wjr->wr", Cy[0], X)   # C_p X_i      (w, n_r)
    G2 = X[:, n - n_r:, :]                 # X_r[j, i]    (w, n_r, n_r)
    out = []
    for i in range(n_r):
        others = [j for j in range(n_r) if j != i]
        cols = [g1[:, i]] + [G2[:, j, i] for j in others]
        scale = np.abs(G2[:, i, i]) + sum(np.abs(c) for c in cols)
        # maximise t subject to Re(beta_i g1 + sum_j p_ij X_r[j,i] + X_r[i,i]) / scale >= t
        A_ub = np.column_stack([-c.real / scale for c in cols] + [np.ones(w.size)])
        b_ub = G2[:, i, i].real / scale
        c = np.zeros(A_ub.shape[1])
        c[-1] = -1.0
        res = scipy.optimize.linprog(c, A_ub=A_ub, b_ub=b_ub, bounds=[(None, None)] * len(cols) + [(None, 1.0)],
                                     method="highs")
        assert res.status == 0, res.message
        out.append(float(res.x[-1]))
    return np.array(out)


def theta_n_spread_deg(A, Cy, omega):
    """Spread (deg, on the circle) of theta_N = angle(Re G_1, Re G_2) for one reset state."""
    n = A.shape[0]
    b0 = np.zeros(n)
    b0[-1] = 1.0
    X = np.linalg.solve(1j * np.asarray(omega)[:, None, None] * np.eye(n)[None] - A[None],
                        np.broadcast_to(b0[:, None], (len(omega), n, 1)))[:, :, 0]
    th = np.sort(np.mod(np.degrees(np.arctan2((X[:, -1]).real, (X @ Cy[0]).real)), 360.0))
    return float(360.0 - np.max(np.diff(np.concatenate([th, [th[0] + 360.0]]))))


def fixed_ratio_certificate(A, Cy, n_p, A_rho_r, b):
    """An H_beta certificate with ``beta / p_rho = b`` fixed (one reset state, ``p_rho = 1``), or None.

    KYP for ``H_b = c_b (sI - A)^-1 B_0``, ``c_b = [b C_p, 0, 1]``: ``P B_0 = c_b^T``, ``P > 0``,
    ``A^T P + P A < 0``. Solved by Clarabel (cvxpy) in real modal coordinates ``x = M z`` whose columns
    are scaled so that ``|M^-1 B_0| = |c_b M|`` entry by entry (a closed-loop mode that ``B_0`` barely
    excites no longer needs a huge entry of ``P``), maximising the common margin ``t <= 1``; ``P`` is
    returned in the coordinates of ``A`` for ``verify_certificate``. Needs a diagonalisable ``A``."""
    import cvxpy as cp
    n = A.shape[0]
    b0 = np.zeros((n, 1))
    b0[-1] = 1.0
    c = b * np.concatenate([Cy[0, :n_p], np.zeros(n - n_p)]) + b0[:, 0]
    lam, V = np.linalg.eig(A)
    _, M = scipy.linalg.cdf2rdf(lam, V)
    Bt, Ct = np.linalg.solve(M, b0)[:, 0], c @ M
    d = np.sqrt(np.abs(Bt) / np.abs(Ct))
    d = np.where(np.isfinite(d) & (d > 0), d, 1.0)
    M = M * d[None, :]
    At = np.linalg.solve(M, A @ M) / np.max(np.abs(lam))
    Bt, Ct = np.linalg.solve(M, b0), (c @ M)[None]
    Pv, t = cp.Variable((n, n), symmetric=True), cp.Variable()
    cons = [Pv >> t * np.eye(n), At.T @ Pv + Pv @ At << -t * np.eye(n), Pv @ Bt == Ct.T, t <= 1.0]
    cp.Problem(cp.Maximize(t), cons).solve(solver="CLARABEL")
    if Pv.value is None:
        return None
    Mi = np.linalg.inv(M)
    P = Mi.T @ (0.5 * (Pv.value + Pv.value.T)) @ Mi
    return 0.5 * (P + P.T)
