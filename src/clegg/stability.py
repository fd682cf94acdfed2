"""Quadratic stability of reset control loops: the H_beta condition (method notes: ``docs/notes/stability.md``).

Closed loop with plant ``(A_p, B_p, C_p, 0)`` and controller ``(A_c, B_c, C_c, D_c)``,
states ``[x_p; x_nonreset; x_reset]``::

    A_cl = [[A_p - B_p D_c C_p, B_p C_c], [-B_c C_p, A_c]]

The loop is quadratically stable if there are ``P = P^T > 0``, ``beta`` (n_r x 1) and
``P_rho = P_rho^T > 0`` with ``A_cl^T P + P A_cl < 0``, ``P B_0 = C_0^T``
(``B_0 = [0; 0; I]``, ``C_0 = [beta C_p, 0, P_rho]``) and
``A_rho_r^T P_rho A_rho_r - P_rho <= 0``. This is the KYP form of "H_beta strictly
positive real"; ``theta_n_test`` is its frequency-domain form for one reset state.

Time regularization only removes resets, so a certificate stays valid with it.
"""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np
import scipy.linalg

from . import _validate as V
from ._loopargs import loop_analysis
from .controller import as_controller
from .loop import SampledStability, base_linear_closed_loop
from .lti import abcd, as_ss, freqresp
from .results import Result, TableResult

VERDICTS = ("certified", "not certified", "undecided")
TR_NOTE = ("time regularization only removes resets, so the certificate also holds with it "
           "(paper section IV-A.3)")
SHAPED_REASON = ("not supported for a shaped reset (trigger C_s * R's input): the H_beta condition here "
                 "takes the loop error as the trigger; no certificate is attempted")


@dataclass(frozen=True)
class HBetaResult(Result):
    """Outcome of the H_beta test.

    Attributes
    ----------
    verdict : {"certified", "not certified", "undecided"}
    reason : str
        Why: e.g. "LMI feasible and re-checked", "base-linear loop unstable",
        "LMI infeasible", "solver optimal but certificate fails the re-check".
    P, beta, P_rho : certificate in the solver's balanced, time-normalised coordinates
        ``x_s = diag(state_scale)^-1 x``, ``t_s = time_scale * t``; ``P_loop`` is ``P`` in the
        coordinates of ``closed_loop_matrix`` (``beta`` and ``P_rho`` are the same in both,
        the reset states keep scale 1).
    margins : dict
        Re-check of the returned certificate: ``min_eig_P``, ``max_eig_lyap`` (of
        ``A^T P + P A``), ``equality_residual``, ``max_eig_partial_reset``, each
        relative to ``||P||``.
    solver : str
        The solver whose answer the verdict rests on ("" when none answered).
    notes : tuple of str
    base_linear_poles : ndarray
        Continuous base-linear closed-loop poles (rad/s).
    state_scale : ndarray
        Diagonal of the balancing similarity ``S`` (``x = S x_s``).
    time_scale : float
        Time normalisation in rad/s (the largest pole magnitude): ``A_s = S^-1 A_cl S / time_scale``.
    sampled : SampledStability or None
        Stability of the sampled base-linear loop when ``hbeta`` was given a ``Loop``.
    """

    verdict: str
    reason: str
    P: np.ndarray | None = None
    beta: np.ndarray | None = None
    P_rho: np.ndarray | None = None
    margins: dict = field(default_factory=dict)
    solver: str = ""
    notes: tuple = ()
    base_linear_poles: np.ndarray | None = None
    state_scale: np.ndarray | None = None
    time_scale: float = 1.0
    sampled: SampledStability | None = None

    @property
    def certified(self):
        return self.verdict == "certified"

    @property
    def P_loop(self):
        """``P`` in the loop's own coordinates (those of ``closed_loop_matrix``): ``S^-1 P S^-1``."""
        if self.P is None:
            return None
        s = 1.0 / self.state_scale
        return s[:, None] * self.P * s[None, :]

    def to_dict(self):
        return {"verdict": self.verdict, "reason": self.reason, "margins": self.margins, "solver": self.solver,
                "notes": list(self.notes),
                "beta": None if self.beta is None else self.beta.ravel().tolist(),
                "sampled": None if self.sampled is None else self.sampled.to_dict()}

    def __str__(self):
        m = ", ".join(f"{k}={v:.3g}" for k, v in self.margins.items())
        out = f"H_beta: {self.verdict} ({self.reason}{'; ' + m if m else ''})"
        if self.sampled is not None and self.sampled.stable:
            out += f"; continuous-time certificate, {self.sampled}"
        return out


def _loop_parts(controller, plant):
    C = as_controller(controller)
    P = as_ss(plant, "plant")
    Ap, Bp, Cp, Dp = abcd(P)
    if np.any(Dp != 0):
        raise ValueError("plant must be strictly proper (D = 0): with direct feedthrough the reset loop "
                         "is ill-posed for the H_beta test")
    real = C.realization()
    if real.n_reset == 0:
        raise ValueError("controller has no resetting state: the H_beta test is for reset controllers "
                         "(check the base-linear loop's poles instead)")
    A, _ = base_linear_closed_loop(P, real)
    return A, Cp, Ap.shape[0], real


@loop_analysis
def closed_loop_matrix(plant, controller):
    """``A_cl`` with states ``[plant; non-reset; reset]`` and the sizes ``(n_p, n_nr, n_r)``.

    Also ``closed_loop_matrix(loop)``: a ``clegg.Loop`` in place of ``plant, controller``.

    Parameters
    ----------
    plant : linear block
        The plant.
    controller : ResetController or ResetElement

    Returns
    -------
    A : ndarray
        The continuous base-linear closed loop (eigenvalues in rad/s).
    sizes : tuple of int
        ``(n_p, n_nr, n_r)``: plant, non-resetting and resetting controller states.

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> A, sizes = clegg.closed_loop_matrix(systems.stage_plant(), systems.stage_controller())
    >>> A.shape, sizes
    ((6, 6), (2, 3, 1))
    """
    A, Cp, npl, real = _loop_parts(controller, plant)
    return A, (npl, real.nstates - real.n_reset, real.n_reset)


def _scaling(A, n_r):
    """Diagonal similarity that balances A, with the reset states' scale kept at 1."""
    _, (sc, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    sc = np.asarray(sc, float)
    sc = sc / np.exp(np.mean(np.log(sc[-n_r:])))
    sc[-n_r:] = 1.0
    return sc


#: Absolute bound (relative to ``||P||``) on the equality residual ``P B_0 - C_0^T`` and on the
#: partial-reset condition accepted by the re-check: the solver's feasibility tolerance is ~1e-8.
EQUALITY_TOL = 1e-7
#: theta_N's default grid: from ``10^-THETA_N_DECADES[0]`` to ``10^THETA_N_DECADES[1]`` times the
#: largest closed-loop pole magnitude, ``THETA_N_POINTS`` points.
THETA_N_DECADES = (6, 4)
THETA_N_POINTS = 4000
#: A frequency where ``|Re G_1|`` is below this fraction of ``|N(w)|`` constrains only ``Re G_2 > 0``.
THETA_N_ZERO = 1e-12

CONTINUOUS_NOTE = ("H_beta is a continuous-time certificate: it says nothing about the sampled "
                   "implementation, whose base-linear stability is reported beside it")


@loop_analysis
def hbeta(plant, controller, *, solver="CLARABEL", tol=1e-9, loop=None):
    """H_beta quadratic-stability test of a reset loop, with a re-checked certificate.

    Also ``hbeta(loop, solver=..., tol=...)``: a ``clegg.Loop`` in place of ``plant, controller``
    supplies its own plant and controller, adds the time-regularization note and the stability
    of its *sampled* base-linear loop (``Loop.sampled_stability``: ZOH plant, Tustin controller,
    delay): H_beta is a continuous-time certificate, so a loop whose sampled base-linear loop is
    unstable is "not certified" whatever the LMI says.

    Parameters
    ----------
    plant : linear block
        Strictly proper SISO plant.
    controller : ResetController or ResetElement
    solver : str
        cvxpy solver tried first ("CLARABEL"); "SCS" is the fallback (also for a solver cvxpy knows but
        that is not installed). A name cvxpy does not know raises ``ValueError``.
    tol : float
        Relative margin the re-check demands of each condition, > 0.

    Returns
    -------
    HBetaResult
        ``verdict`` "certified", "not certified" or "undecided" with the reason; ``solver`` the
        solver whose answer was used; ``sampled`` the sampled base-linear stability (Loop only).

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> clegg.hbeta(systems.stage_plant(), systems.stage_controller()).verdict
    'certified'
    >>> clegg.hbeta(clegg.Loop(systems.stage_plant(), systems.stage_controller(), 400.0)).verdict
    'not certified'
    """
    if not isinstance(solver, str):
        raise TypeError(f"solver must be a cvxpy solver name (str), got {solver!r}")
    import cvxpy as cp
    if solver.upper() not in cp.settings.SOLVERS:  # a known but missing solver falls back to SCS, noted
        raise ValueError(f"solver must be a cvxpy solver name (e.g. CLARABEL, SCS; installed: "
                         f"{', '.join(cp.installed_solvers())}), got {solver!r}")
    tol = V.real_scalar("tol", tol, positive=True)
    if loop is None:
        return _hbeta(controller, plant, solver, tol, ())
    notes = (TR_NOTE,) if loop.rho > 0 else ()
    res = _hbeta(loop.controller, loop.plant, solver, tol, notes + (CONTINUOUS_NOTE,))
    st = loop.sampled_stability()
    res = replace(res, sampled=st, notes=res.notes + (str(st),))
    if not st.stable:
        res = replace(res, verdict="not certified",
                      reason=f"the {st}, so the loop as implemented is not stable between resets "
                             f"(continuous-time H_beta: {res.verdict}, {res.reason})")
    return res


def _hbeta(controller, plant, solver, tol, notes):
    import cvxpy as cp

    A, Cp, npl, real = _loop_parts(controller, plant)
    n = A.shape[0]
    n_r = real.n_reset
    n_nr = real.nstates - n_r
    poles = np.linalg.eigvals(A)
    if as_controller(controller).is_shaped:
        return HBetaResult("undecided", SHAPED_REASON, notes=tuple(notes), base_linear_poles=poles)
    if np.max(poles.real) >= 0:
        return HBetaResult("not certified", "base-linear closed loop is not Hurwitz (max Re pole "
                           f"{np.max(poles.real):.4g} rad/s); H_beta requires a stable base-linear loop",
                           notes=notes, base_linear_poles=poles)
    sc = _scaling(A, n_r)
    wn = float(np.max(np.abs(poles)))
    As = np.diag(1 / sc) @ A @ np.diag(sc) / wn
    Cps = Cp * sc[None, :npl]
    Arr = real.A_rho_r
    R = slice(n - n_r, n)

    Pv = cp.Variable((n, n), symmetric=True)
    beta = cp.Variable((n_r, 1))
    I = np.eye(n)
    cons = [Pv >> I, As.T @ Pv + Pv @ As << -I,
            Pv[:npl, R] == Cps.T @ beta.T]
    if n_nr:
        cons.append(Pv[npl:npl + n_nr, R] == 0)
    Prr = Pv[R, R]
    cons.append(Arr.T @ Prr @ Arr - Prr << 0)
    prob = cp.Problem(cp.Minimize(cp.trace(Pv)), cons)
    tried, last = [], None
    scales = {"state_scale": sc, "time_scale": wn, "base_linear_poles": poles}

    def tried_notes():
        return notes + (("solvers tried: " + "; ".join(tried),) if len(tried) > 1 else ())

    for s in dict.fromkeys([solver, "SCS"]):
        try:
            prob.solve(solver=s)
        except (cp.error.SolverError, ValueError) as exc:  # solver missing or crashed
            tried.append(f"{s}: {exc.__class__.__name__}")
            continue
        tried.append(f"{s}: {prob.status}")
        if prob.status in ("infeasible", "infeasible_inaccurate"):
            if prob.status == "infeasible":
                return HBetaResult("not certified", "LMI infeasible", solver=s, notes=tried_notes(), **scales)
            continue
        if prob.status in ("optimal", "optimal_inaccurate") and Pv.value is not None:
            P = 0.5 * (Pv.value + Pv.value.T)
            b = np.asarray(beta.value).reshape(n_r, 1)
            m = recheck(As, P, b, Cps, npl, n_nr, Arr)
            ok = (m["min_eig_P"] > tol and m["max_eig_lyap"] < -tol and m["equality_residual"] < EQUALITY_TOL
                  and m["max_eig_partial_reset"] < EQUALITY_TOL)
            if ok:
                return HBetaResult("certified", "LMI feasible and the certificate passes the re-check", P, b,
                                   P[R, R], m, s, tried_notes(), **scales)
            last = (s, prob.status, P, b, m)
            continue
    if last is not None:
        s, status, P, b, m = last
        return HBetaResult("undecided", f"{s} reported {status} but the certificate fails the re-check",
                           P, b, P[R, R], m, s, tried_notes(), **scales)
    return HBetaResult("undecided", "no solver returned a usable answer (" + "; ".join(tried) + ")",
                       notes=notes, **scales)


def recheck(A, P, beta, Cp, npl, n_nr, A_rho_r):
    """Margins of a candidate certificate, each relative to ``||P||_2``."""
    n = A.shape[0]
    n_r = n - npl - n_nr
    nP = np.linalg.norm(P, 2)
    lyap = A.T @ P + P @ A
    C0 = np.hstack([beta @ Cp, np.zeros((n_r, n_nr)), P[n - n_r:, n - n_r:]])
    B0 = np.vstack([np.zeros((npl + n_nr, n_r)), np.eye(n_r)])
    Prr = P[n - n_r:, n - n_r:]
    return {"min_eig_P": float(np.min(np.linalg.eigvalsh(P)) / nP),
            "max_eig_lyap": float(np.max(np.linalg.eigvalsh(0.5 * (lyap + lyap.T))) / nP),
            "equality_residual": float(np.linalg.norm(P @ B0 - C0.T) / nP),
            "max_eig_partial_reset": float(np.max(np.linalg.eigvalsh(A_rho_r.T @ Prr @ A_rho_r - Prr)) / nP)}


@dataclass(frozen=True)
class ThetaNResult(TableResult):
    """Frequency-domain H_beta test for one reset state.

    ``N(w) = (Re G_1, Re G_2)`` with ``G_1 = C_p (jwI - A_cl)^-1 B_0`` and
    ``G_2 = B_0^T (jwI - A_cl)^-1 B_0``; ``theta_n_deg`` its angle. H_beta
    ``= beta G_1 + p_rho G_2`` is SPR for some ``beta`` and ``p_rho > 0`` iff every
    ``N(w)`` lies in one open half-plane whose normal has a positive second
    component, i.e. the spread of theta_N is below 180 deg and contains no
    direction that forbids ``p_rho > 0``. ``beta_range`` is the interval of
    admissible ``beta / p_rho``.
    """

    verdict: str
    omega: np.ndarray
    theta_n_deg: np.ndarray
    spread_deg: float
    beta_range: tuple
    reason: str = ""

    _columns = {"omega": "omega", "theta_n_deg": "theta_n_deg"}

    def plot(self, **kwargs):
        from .plotting import plot_theta_n
        return plot_theta_n(self, **kwargs)

    def to_dict(self):
        return {"verdict": self.verdict, "spread_deg": self.spread_deg, "beta_range": list(self.beta_range),
                "reason": self.reason}


@loop_analysis
def theta_n_test(plant, controller, omega=None):
    """Frequency-domain H_beta test (one reset state), independent of the LMI.

    Also ``theta_n_test(loop, omega=None)``: a ``clegg.Loop`` in place of ``plant, controller``
    gives its continuous-time plant and controller.

    Parameters
    ----------
    plant : linear block
        Strictly proper SISO plant.
    controller : ResetController or ResetElement
    omega : array_like, optional
        Grid in rad/s, finite and > 0 (default: 4000 points from 1e-6 to 1e4 times the fastest
        closed-loop pole magnitude).

    Returns
    -------
    ThetaNResult

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> res = clegg.theta_n_test(systems.stage_plant(), systems.stage_controller())
    >>> res.verdict, res.spread_deg < 180
    ('certified', True)
    """
    if omega is not None:
        omega = V.frequencies("omega", omega)
    A, Cp, npl, real = _loop_parts(controller, plant)
    n = A.shape[0]
    if real.n_reset != 1:
        raise ValueError(f"theta_n_test needs exactly one reset state, the controller has {real.n_reset}")
    poles = np.linalg.eigvals(A)
    wn = np.max(np.abs(poles))
    lo, hi = THETA_N_DECADES
    w = np.logspace(np.log10(wn) - lo, np.log10(wn) + hi, THETA_N_POINTS) if omega is None else omega
    if as_controller(controller).is_shaped:
        return ThetaNResult("undecided", w, np.full(w.size, np.nan), np.nan, (np.nan, np.nan), SHAPED_REASON)
    if np.max(poles.real) >= 0:
        return ThetaNResult("not certified", w, np.full(w.size, np.nan), np.nan, (np.nan, np.nan),
                            "base-linear closed loop is not Hurwitz")
    B0 = np.zeros((n, 1))
    B0[-1, 0] = 1.0
    Cp_full = np.hstack([Cp, np.zeros((1, n - npl))])
    g1 = freqresp(A, B0, Cp_full, np.zeros((1, 1)), w).real
    g2 = freqresp(A, B0, B0.T, np.zeros((1, 1)), w).real
    th = np.degrees(np.arctan2(g2, g1))
    # admissible b = beta/p_rho: b g1 + g2 > 0 at every frequency
    lo, hi = -np.inf, np.inf
    ok = True
    for a, c in zip(g1, g2):
        scale = np.hypot(a, c)
        if abs(a) <= THETA_N_ZERO * scale:
            ok &= c > 0
        elif a > 0:
            lo = max(lo, -c / a)
        else:
            hi = min(hi, -c / a)
    # spread of the angles (on the circle): 360 minus the largest gap
    s = np.sort(np.mod(th, 360.0))
    gaps = np.diff(np.concatenate([s, [s[0] + 360.0]]))
    spread = float(360.0 - gaps.max())
    feasible = ok and lo < hi
    reason = (f"beta/p_rho in ({lo:.4g}, {hi:.4g})" if feasible else
              f"no beta makes H_beta positive real (theta_N spreads {spread:.1f} deg)")
    return ThetaNResult("certified" if feasible else "not certified", w, th, spread, (lo, hi), reason)
