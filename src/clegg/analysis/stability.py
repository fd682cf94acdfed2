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

from .. import _validate as V
from ..controller import as_controller
from ..loop import SampledStability, base_linear_closed_loop
from ..lti import abcd, as_ss, is_measured, plant_response
from ..results import Result, TableResult, ambiguous_truth
from ._loopargs import loop_analysis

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
        Diagonal of the similarity ``S`` (``x = S x_s``): balancing, then the scaling that gives the
        first certificate found a unit diagonal.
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
        """True only when the verdict is "certified" (False when "not certified" or "undecided")."""
        return self.verdict == "certified"

    _headline = ("verdict", "reason", "solver", "margins", "time_scale")

    def __bool__(self):
        ambiguous_truth(self, "result.certified (True only when certified) or result.verdict")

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
            out += f"; {'continuous-time certificate, ' if self.certified else ''}{self.sampled}"
        return out


def _loop_parts(plant, controller):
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


@loop_analysis(any_reset_law=True)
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
    A, Cp, npl, real = _loop_parts(plant, controller)
    return A, (npl, real.nstates - real.n_reset, real.n_reset)


def _keep_reset_scale(d, n_r):
    """``d`` divided by the geometric mean of its reset entries, which are then set to 1."""
    d = d / np.exp(np.mean(np.log(d[-n_r:])))
    d[-n_r:] = 1.0
    return d


def _jacobi(M, n_r):
    """Diagonal ``d`` with ``d_i d_j M_ij`` of unit diagonal (``M`` symmetric, positive diagonal),
    reset states kept at scale 1; ``None`` if ``diag(M)`` is not finite and positive."""
    dg = np.diag(M)
    if not np.all(np.isfinite(dg)) or np.any(dg <= 0):
        return None
    return _keep_reset_scale(1.0 / np.sqrt(dg), n_r)


def _scaling(A, n_r):
    """Diagonal similarity that balances A, with the reset states' scale kept at 1."""
    _, (sc, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    return _keep_reset_scale(np.asarray(sc, float), n_r)


#: Absolute bound (relative to ``||P||``) on the equality residual ``P B_0 - C_0^T`` and on the
#: partial-reset condition accepted by the re-check: the solver's feasibility tolerance is ~1e-8.
EQUALITY_TOL = 1e-7
#: Options per ``(solver, stage)``. The first solve (balanced coordinates) decides feasibility with
#: the solver's defaults (SCS's ``eps 1e-4`` detects the paper's infeasible loops there; tighter, it
#: stalls at "infeasible_inaccurate" on the feasible stage). The refined solve, in the coordinates of
#: the first P, asks SCS for ``1e-9``: its error is then ~1e-6 of the margins there (~1e-3 of ``||P||``).
SOLVER_SETTINGS = {("SCS", "refined"): {"eps_abs": 1e-9, "eps_rel": 1e-9, "max_iters": 50_000}}
#: The first solver answer is solved again in its own Jacobi-scaled coordinates (``P`` with a unit
#: diagonal) when its diagonal spreads over more than this factor.
REFINE_SPREAD = 2.0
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

    Notes
    -----
    The LMI asks for ``P >= I`` and ``A^T P + P A <= -I`` (minimising ``trace P``): margins of
    ``1/||P||`` relative to the certificate. It is solved first in balanced, time-normalised
    coordinates with the solver's defaults (this decides feasibility), then again, same solver, in
    the coordinates in which the ``P`` found has a unit diagonal, where SCS is asked for
    ``eps 1e-9`` (``SOLVER_SETTINGS``). There the margins are large: on the paper's stage
    ``8.7e-4`` (``A^T P + P A``) and ``2.0e-3`` (``P``) of ``||P||`` with either solver, against
    ``2e-6`` in the balanced coordinates, SCS's error of ~1e-9 and ``tol``. The certificate is
    moved onto the equality ``P B_0 = C_0^T`` exactly and re-checked in floating point on the
    returned matrices (``margins``); only a certificate that passes is "certified".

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
        return _hbeta(plant, controller, solver, tol, ())
    notes = (TR_NOTE,) if loop.rho > 0 else ()
    res = _hbeta(loop.plant, loop.controller, solver, tol, notes + (CONTINUOUS_NOTE,))
    st = loop.sampled_stability()
    res = replace(res, sampled=st, notes=res.notes + (str(st),))
    if not st.stable:
        res = replace(res, verdict="not certified",
                      reason=f"the {st}, so the loop as implemented is not stable between resets "
                             f"(continuous-time H_beta: {res.verdict}, {res.reason})")
    return res


def _hbeta(plant, controller, solver, tol, notes):
    import cvxpy as cp

    A, Cp, npl, real = _loop_parts(plant, controller)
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
    wn = float(np.max(np.abs(poles)))
    Arr = real.A_rho_r
    R = slice(n - n_r, n)
    sc0 = _scaling(A, n_r)
    tried, last = [], None

    def tried_notes():
        return notes + (("solvers tried: " + "; ".join(tried),) if len(tried) > 1 else ())

    def attempt(s, sc, stage):
        """One solve in the coordinates ``x = diag(sc) x_s``; None if the solver failed or returned
        no usable point, else the HBetaResult it supports."""
        label = s if stage == "first" else f"{s} again in the coordinates of its first P"
        As = A * sc[None, :] / sc[:, None] / wn
        Cps = Cp * sc[None, :npl]
        scales = {"state_scale": sc, "time_scale": wn, "base_linear_poles": poles}
        try:
            status, P, b = _solve_lmi(As, Cps, npl, n_nr, Arr, s, SOLVER_SETTINGS.get((s, stage), {}))
        except (cp.error.SolverError, ValueError) as exc:  # solver missing or crashed
            tried.append(f"{label}: {exc.__class__.__name__}")
            return None
        tried.append(f"{label}: {status}")
        if status == "infeasible":  # a similarity does not change feasibility
            return HBetaResult("not certified", "LMI infeasible", solver=s, **scales)
        if status not in ("optimal", "optimal_inaccurate") or P is None:
            return None
        P, b = _project(P, b, Cps, npl, n_nr)
        m = recheck(As, P, b, Cps, npl, n_nr, Arr)
        if (m["min_eig_P"] > tol and m["max_eig_lyap"] < -tol and m["equality_residual"] < EQUALITY_TOL
                and m["max_eig_partial_reset"] < EQUALITY_TOL):
            return HBetaResult("certified", "LMI feasible and the certificate passes the re-check", P, b, P[R, R],
                               m, s, **scales)
        return HBetaResult("undecided", f"{label} reported {status} but the certificate fails the re-check",
                           P, b, P[R, R], m, s, **scales)

    for s in dict.fromkeys([solver, "SCS"]):
        res = attempt(s, sc0, "first")
        if res is None:
            continue
        # Solve again in the coordinates in which the found P has a unit diagonal: there the LMI's
        # margins I are large relative to ||P|| (the paper's stage: 1/||P|| = 2.0e-6 -> 8.7e-4), so
        # the certificate keeps its margins whatever the solver's last digits.
        d = _jacobi(res.P, n_r) if res.P is not None else None
        if d is not None and d.max() / d.min() > REFINE_SPREAD:
            again = attempt(s, sc0 * d, "refined")
            if again is not None and (again.certified or not res.certified):
                res = again
        if res.verdict != "undecided":
            return replace(res, notes=tried_notes())
        last = res
    if last is not None:
        return replace(last, notes=tried_notes())
    return HBetaResult("undecided", "no solver returned a usable answer (" + "; ".join(tried) + ")",
                       notes=notes, state_scale=sc0, time_scale=wn, base_linear_poles=poles)


def _solve_lmi(As, Cps, npl, n_nr, Arr, solver, settings):
    """Solve the LMI in the given coordinates: ``(status, P, beta)``, ``P`` symmetrised
    (``None`` when the solver returned no point)."""
    import cvxpy as cp

    n = As.shape[0]
    n_r = n - npl - n_nr
    R = slice(n - n_r, n)
    Pv = cp.Variable((n, n), symmetric=True)
    beta = cp.Variable((n_r, 1))
    I = np.eye(n)
    cons = [Pv >> I, As.T @ Pv + Pv @ As << -I, Pv[:npl, R] == Cps.T @ beta.T]
    if n_nr:
        cons.append(Pv[npl:npl + n_nr, R] == 0)
    Prr = Pv[R, R]
    cons.append(Arr.T @ Prr @ Arr - Prr << 0)
    prob = cp.Problem(cp.Minimize(cp.trace(Pv)), cons)
    prob.solve(solver=solver, **settings)
    if Pv.value is None or beta.value is None:
        return prob.status, None, None
    return prob.status, 0.5 * (Pv.value + Pv.value.T), np.asarray(beta.value, float).reshape(n_r, 1)


def _project(P, beta, Cps, npl, n_nr):
    """``(P, beta)`` moved onto the equality ``P B_0 = C_0^T`` exactly: ``beta`` fitted to ``P``'s
    plant-reset block by least squares, that block set to ``C_p^T beta^T`` and the
    non-resetting-reset block to 0 (the nearest such ``P`` in the Frobenius norm for that ``beta``).
    A solver meets the equality only to its tolerance; the definiteness margins move by about
    that much, far less than the margins the LMI asks for."""
    n = P.shape[0]
    R = slice(n - (n - npl - n_nr), n)
    P = P.copy()
    bt = np.linalg.lstsq(Cps.T, P[:npl, R], rcond=None)[0]
    if not np.all(np.isfinite(bt)):
        return P, beta
    P[:npl, R] = Cps.T @ bt
    P[R, :npl] = P[:npl, R].T
    P[npl:npl + n_nr, R] = 0.0
    P[R, npl:npl + n_nr] = 0.0
    return P, bt.T.copy()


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
    ``= beta G_1 + p_rho G_2`` is strictly positive real for some ``beta`` and ``p_rho > 0``
    iff, with ``b = beta / p_rho``,

    * ``b Re G_1(jw) + Re G_2(jw) > 0`` at every frequency ``w >= 0``: every ``N(w)`` lies in one
      open half-plane whose normal ``(b, 1)`` has a positive second component (the spread of
      theta_N is below 180 deg); and
    * ``lim w^2 Re H_beta(jw) > 0`` as ``w -> inf``. H_beta has relative degree 1 for every
      ``beta`` (its first Markov parameter is ``C_0 B_0 = p_rho``), so the limit is
      ``-C_0 A_cl B_0 = p_rho (a b + c)`` with ``a = -C_p A_cl B_0``, ``c = -A_cl[r, r]``,
      computed from the realisation, not sampled. It is also necessary for the LMI:
      ``C_0 A_cl B_0 = B_0^T P A_cl B_0 = B_0^T (A_cl^T P + P A_cl) B_0 / 2 < 0``.

    The grid ``omega`` (and ``w = 0``, exactly) gives the interval of ``b`` that the first condition
    allows there; a ``b`` inside it is then checked at *every* frequency: the real zeros of
    ``Re H_beta(jw)`` are the negative real zeros ``mu = -w^2`` of the pencil
    ``[[A^2 - mu I, B_0], [C_b A, 0]]``, and ``Re H_beta`` is evaluated between them. Where the check
    finds ``Re H_beta(jw) <= 0`` those frequencies join the grid and ``b`` is chosen again (at most
    ``THETA_N_ROUNDS`` times). Only a ``b`` that passes the check is a certificate.

    Attributes
    ----------
    verdict : {"certified", "not certified", "undecided"}
        "undecided" when ``THETA_N_ROUNDS`` values of ``b`` all failed the exact check but the
        frequencies found did not rule out every ``b``.
    omega : ndarray
        The grid in rad/s.
    theta_n_deg : ndarray
        theta_N on the grid, deg.
    spread_deg : float
        Angular spread of theta_N on the grid, deg.
    beta : float
        The ``b = beta / p_rho`` the certificate is for: ``H_beta`` with this ``beta`` and
        ``p_rho = 1`` has ``Re H_beta(jw) > 0`` at every ``w >= 0``, checked exactly, and meets the
        high-frequency condition. ``nan`` unless the verdict is "certified".
    beta_range : tuple of float
        The interval of ``b`` that the grid, the frequencies added by the exact check and the
        high-frequency condition allow (a necessary condition; empty, ``lo >= hi``, or nan when
        no ``b`` is left). It contains ``beta`` when certified.
    reason : str
        The verdict's reason, naming the condition that fails and its numbers.
    failed_condition : {"", "frequency", "high frequency", "hurwitz", "shaped", "model"}
        "" when certified; "frequency": no ``b`` gives ``Re H_beta(jw) > 0`` at every frequency (on
        the grid, or at the frequencies the exact check found: ``crossing_omega``);
        "high frequency": some ``b`` does on the grid, but none of them gives
        ``lim w^2 Re H_beta(jw) > 0``; "hurwitz": the base-linear loop is not Hurwitz; "shaped": a
        shaped reset, not attempted; "model": measured plant data allow some ``b`` at their
        frequencies, and the rest of the test needs a model.
    hf_beta_range : tuple of float
        The interval of ``b`` with ``lim w^2 Re H_beta(jw) > 0`` (``(nan, nan)`` if there is none).
    hf_coefficients : tuple of float
        ``(a, c)``: ``lim w^2 Re H_beta(jw) = p_rho (a b + c)``.
    beta_tried : tuple of float
        The values of ``b`` checked exactly, in order (the last is ``beta`` when certified).
    crossing_omega : tuple of float
        Frequencies in rad/s (``0`` for DC) where the exact check found ``Re H_beta(jw)`` crossing
        or touching 0 for a ``b`` of ``beta_tried``; empty when the first ``b`` passes.
    """

    verdict: str
    omega: np.ndarray
    theta_n_deg: np.ndarray
    spread_deg: float
    beta_range: tuple
    reason: str = ""
    failed_condition: str = ""
    hf_beta_range: tuple = (np.nan, np.nan)
    hf_coefficients: tuple = (np.nan, np.nan)
    beta: float = np.nan
    beta_tried: tuple = ()
    crossing_omega: tuple = ()

    _columns = {"omega": "omega", "theta_n_deg": "theta_n_deg"}
    _headline = ("verdict", "reason", "beta", "spread_deg", "beta_range", "failed_condition")

    @property
    def certified(self):
        """True only when the verdict is "certified" (False when "not certified" or "undecided")."""
        return self.verdict == "certified"

    def __bool__(self):
        ambiguous_truth(self, "result.certified (True only when certified) or result.verdict")

    def plot(self, **kwargs):
        """theta_N over frequency (``clegg.plotting.plot_theta_n``: ``title``, ``hz=True`` for Hz
        instead of rad/s); returns the figure."""
        from ..plotting import plot_theta_n
        return plot_theta_n(self, **kwargs)

    def to_dict(self):
        return {"verdict": self.verdict, "spread_deg": self.spread_deg, "beta": self.beta,
                "beta_range": list(self.beta_range), "reason": self.reason, "failed_condition": self.failed_condition,
                "hf_beta_range": list(self.hf_beta_range), "hf_coefficients": list(self.hf_coefficients),
                "beta_tried": list(self.beta_tried), "crossing_omega": list(self.crossing_omega)}

    def __str__(self):
        return f"theta_N: {self.verdict} ({self.reason})"


#: At most this many values of ``b = beta / p_rho`` are checked exactly by ``theta_n_test``.
THETA_N_ROUNDS = 12
#: A zero ``mu = s^2`` with ``|Im mu| <= THETA_N_REAL |mu|`` is taken as a candidate real zero (two
#: nearly equal real zeros leave QZ as a complex pair about ``sqrt(eps)`` apart); candidates are then
#: decided by evaluating ``Re H_beta``, so a generous bound only costs evaluations.
THETA_N_REAL = 1e-6
#: ``Re H_beta(jw) = C_b y``, ``y = Re (jwI - A)^-1 B_0``, at most this fraction of ``||C_b||_1 ||y||_inf``
#: counts as 0 (the resolution of the exact check, balanced time-normalised coordinates): far above the
#: round-off of ``y``, ~1e-15 of ``||y||``, and far below the margins of certified loops.
THETA_N_FLOOR = 1e-9
#: Frequencies added between two consecutive zeros of ``Re H_beta`` where it is negative.
THETA_N_DIP_POINTS = 16


def _high_frequency_limit(A, Cp_full, B0):
    """``(a, c)`` with ``lim_{w -> inf} w^2 Re H_beta(jw) = p_rho (a b + c)``, ``b = beta / p_rho``.

    ``H_beta(s) = C_0 (sI - A)^-1 B_0 = sum_k C_0 A^k B_0 s^-(k+1)``, ``C_0 = [beta C_p, 0, p_rho]``.
    At ``s = jw`` the odd powers of ``1/(jw)`` are imaginary, so
    ``Re H_beta(jw) = -C_0 A B_0 / w^2 + C_0 A^3 B_0 / w^4 - ...`` and
    ``w^2 Re H_beta(jw) -> -C_0 A B_0 = -(beta C_p A B_0 + p_rho B_0^T A B_0)``. A coefficient
    below ``THETA_N_ZERO`` of the sum of its terms' magnitudes is round-off and set to 0.
    """
    ab = A @ B0[:, 0]
    a = -float(Cp_full[0] @ ab)
    c = -float(ab[-1])
    if abs(a) <= THETA_N_ZERO * float(np.abs(Cp_full[0]) @ np.abs(ab)):
        a = 0.0
    if abs(c) <= THETA_N_ZERO * float(np.max(np.abs(ab), initial=0.0)):
        c = 0.0
    return a, c


def _b_interval(g1, g2):
    """``(lo, hi, ok)``: ``b g1 + g2 > 0`` at every row iff ``ok`` and ``lo < b < hi``."""
    zero = np.abs(g1) <= THETA_N_ZERO * np.hypot(g1, g2)
    pos, neg = ~zero & (g1 > 0), ~zero & (g1 < 0)
    lo = float(np.max(-g2[pos] / g1[pos], initial=-np.inf))
    hi = float(np.min(-g2[neg] / g1[neg], initial=np.inf))
    return lo, hi, bool(np.all(g2[zero] > 0))


def _pick_b(lo, hi):
    """The ``b`` in ``(lo, hi)`` whose normal ``(b, 1)`` bisects the angles of the normals allowed:
    ``atan2(1, b)`` halfway between ``atan2(1, hi)`` and ``atan2(1, lo)``, so that every ``N(w)`` of the
    grid is as far from the boundary of the half-plane as the interval allows (finite also when
    ``lo`` or ``hi`` is infinite)."""
    phi = 0.5 * (np.arctan2(1.0, hi) + np.arctan2(1.0, lo))
    b = float(np.cos(phi) / np.sin(phi))
    return b if lo < b < hi else 0.5 * (lo + hi)


def _re_x(As, B0, nu):
    """``Re (j nu I - As)^-1 B_0 = -As (nu^2 I + As^2)^-1 B_0``, one row per ``nu``: real arithmetic,
    accurate also where the real part is far below ``|x|`` (high frequency, ~``nu^-2`` against ``nu^-1``)."""
    n = As.shape[0]
    M = nu[:, None, None] ** 2 * np.eye(n)[None] + (As @ As)[None]
    z = np.linalg.solve(M, np.broadcast_to(B0, (nu.size, n, 1)))[:, :, 0]
    return -z @ As.T


def _real_zeros_s2(As, c, B0):
    """Zeros ``mu = s^2`` of the numerator of ``Re H(j w) = c Re (jwI - As)^-1 B_0`` at ``mu = -w^2``.

    ``Re H(jw) = -c As (w^2 I + As^2)^-1 B_0 = c As (mu I - As^2)^-1 B_0``, the transfer function of the
    order-n system ``(As^2, B_0, c As)`` at ``mu``, so ``Re H(jw) = det(Z(mu)) / det(As^2 - mu I)`` with
    the Rosenbrock pencil ``Z(mu) = [[As^2 - mu I, B_0], [c As, 0]]``, and ``det(As^2 + w^2 I) =
    |det(jwI - As)|^2 > 0`` for a Hurwitz ``As``. The zeros are the finite generalized eigenvalues of
    ``Z`` (real QZ: a simple real zero stays exactly real, so a sign change of ``Re H`` cannot leave the
    axis through round-off); ``c As B_0 != 0`` (the high-frequency condition) leaves exactly one
    infinite eigenvalue, dropped. Returns complex ``mu``."""
    n = As.shape[0]
    M = np.zeros((n + 1, n + 1))
    M[:n, :n] = As @ As
    M[:n, n] = B0[:, 0]
    M[n, :n] = c @ As
    N = np.zeros_like(M)
    N[:n, :n] = np.eye(n)
    alpha, beta = scipy.linalg.eig(M, N, right=False, homogeneous_eigvals=True)
    keep = np.ones(n + 1, bool)
    keep[np.argmin(np.abs(beta) / np.maximum(np.abs(alpha), np.finfo(float).tiny))] = False
    with np.errstate(divide="ignore", invalid="ignore"):
        mu = alpha[keep] / beta[keep]
    return mu[np.isfinite(mu)]


def _exact_check(As, cs, B0, b):
    """Is ``Re H_b(j nu) > 0`` at every ``nu >= 0`` (time-normalised, ``H_b = (b cs + e_r)(sI - As)^-1 B_0``)?

    ``Re H_b`` keeps its sign between consecutive real zeros (``_real_zeros_s2``), so it is evaluated at
    ``nu = 0``, at each candidate zero, between consecutive ones (geometric midpoints), below the first
    and beyond the last. Returns ``(ok, bad, cuts, vanish)``: ``bad`` the candidate zeros (and 0) where
    ``Re H_b`` counts as 0 (at most ``THETA_N_FLOOR`` of ``||c||_1 ||y||_inf``); ``cuts`` the frequencies
    for the grid: the bad points and ``THETA_N_DIP_POINTS`` points across every interval where ``Re H_b``
    is negative; ``vanish`` the bad frequencies where ``Re G_1`` and ``Re G_2`` both count as 0 (no ``b``
    helps there)."""
    c = b * cs + B0[:, 0]
    mu = _real_zeros_s2(As, c, B0)
    cand = mu[(mu.real < 0) & (np.abs(mu.imag) <= THETA_N_REAL * np.abs(mu))]
    nu = np.unique(np.sqrt(-cand.real))
    if nu.size:
        between = np.concatenate([[0.1 * nu[0]], np.sqrt(nu[:-1] * nu[1:]), [10.0 * nu[-1]]])
        spans = np.column_stack([np.concatenate([[1e-3 * nu[0]], nu]), np.concatenate([nu, [1e3 * nu[-1]]])])
    else:
        between, spans = np.array([1.0]), np.array([[1e-3, 1e3]])
    points = np.concatenate([[0.0], nu])
    y = _re_x(As, B0, np.concatenate([points, between]))
    v, scale = y @ c, np.sum(np.abs(c)) * np.max(np.abs(y), axis=1)
    low = v <= THETA_N_FLOOR * scale
    bad_pt, bad_between = low[:points.size], low[points.size:]
    if not low.any():
        return True, np.array([]), np.array([]), np.array([])
    cuts = [points[bad_pt]] + [np.geomspace(lo, hi, THETA_N_DIP_POINTS + 2)[1:-1] for lo, hi in spans[bad_between]]
    yb = y[:points.size][bad_pt]
    ymax = np.max(np.abs(yb), axis=1)
    vanish = ((np.abs(yb @ cs) <= THETA_N_FLOOR * np.sum(np.abs(cs)) * ymax)
              & (np.abs(yb[:, -1]) <= THETA_N_FLOOR * ymax))
    return False, points[bad_pt], np.concatenate(cuts), points[bad_pt][vanish]


def _cut_rows(As, cs, B0, nu, b):
    """Constraint rows ``(g1, g2)`` (time-normalised: ``wn`` times those of the grid, same ``b``) at the
    frequencies ``nu`` the exact check added, ``g2`` lowered by ``THETA_N_FLOOR`` of the terms of
    ``Re H_b`` there: what the check counts as 0 is excluded, so each round excludes the ``b`` it tried."""
    y = _re_x(As, B0, nu)
    g1, g2 = y @ cs, y[:, -1]
    return g1, g2 - THETA_N_FLOOR * (abs(b) * np.sum(np.abs(cs)) + 1.0) * np.max(np.abs(y), axis=1)


def _fmt_omega(w, k=6):
    s = ", ".join(f"{x:.6g}" for x in w[:k])
    return s + (f", ... ({len(w)} in all)" if len(w) > k else "")


#: ``failed_condition`` of a ``theta_n_test`` on measured plant data that the data do not rule out.
MODEL_REASON = ("a certificate also needs the sign of Re H_beta between the samples and beyond the data, a Hurwitz "
                "base-linear loop and the high-frequency limit, which need a model of the plant: fit one with "
                "clegg.fit_tf and test it")


def _theta_n_measured(P, c, omega):
    """``theta_n_test`` on measured plant data ``P`` (a ``MeasuredResponse``): the grid condition only.

    ``G_1 = P T_vu / (1 + P C)`` and ``G_2 = T_vx - T_ex G_1`` with the controller's base-linear
    ``C = C_c (sI - A_c)^-1 B_c + D_c``, ``T_vu = C_c (sI - A_c)^-1 e_r``, ``T_ex = e_r^T (sI - A_c)^-1 B_c``
    and ``T_vx = e_r^T (sI - A_c)^-1 e_r`` (``e_r`` the reset state): the transfer functions from an
    input added to the reset state's derivative to the plant output and to the reset state, as
    ``C_p (sI - A_cl)^-1 B_0`` and ``e_r^T (sI - A_cl)^-1 B_0`` of the closed loop."""
    real = c.realization()
    if real.n_reset == 0:
        raise ValueError("controller has no resetting state: the H_beta test is for reset controllers "
                         "(check the base-linear loop's poles instead)")
    if real.n_reset != 1:
        raise ValueError(f"theta_n_test needs exactly one reset state, the controller has {real.n_reset}")
    w = np.array(P.omega) if omega is None else omega
    p = P.at(w)
    if c.is_shaped:
        return ThetaNResult("undecided", w, np.full(w.size, np.nan), np.nan, (np.nan, np.nan), SHAPED_REASON,
                            "shaped")
    Ac, Bc, Cc, Dc = (np.asarray(getattr(real, k), float) for k in ("A", "B", "C", "D"))
    n = Ac.shape[0]
    rhs = np.zeros((n, 2))
    rhs[:, 0] = Bc[:, 0]
    rhs[-1, 1] = 1.0
    X = np.linalg.solve(1j * w[:, None, None] * np.eye(n)[None] - Ac[None], np.broadcast_to(rhs, (w.size, n, 2)))
    ce = (Cc[None] @ X[:, :, :1])[:, 0, 0] + Dc[0, 0]
    t_vu = (Cc[None] @ X[:, :, 1:])[:, 0, 0]
    G1 = p * t_vu / (1.0 + p * ce)
    G2 = X[:, -1, 1] - X[:, -1, 0] * G1
    g1, g2 = G1.real, G2.real
    th = np.degrees(np.arctan2(g2, g1))
    srt = np.sort(np.mod(th, 360.0))
    spread = float(360.0 - np.diff(np.concatenate([srt, [srt[0] + 360.0]])).max())
    lo, hi, ok = _b_interval(g1, g2)
    where = (f"the plant's measured data ({w.size} frequencies, {w[0]:.4g} .. {w[-1]:.4g} rad/s"
             f"{'' if omega is None else ', interpolated'})")
    if not (ok and lo < hi):
        return ThetaNResult("not certified", w, th, spread, (lo, hi),
                            f"no beta makes Re H_beta(jw) > 0 at every frequency of {where} (theta_N spreads "
                            f"{spread:.1f} deg)", "frequency")
    return ThetaNResult("undecided", w, th, spread, (lo, hi),
                        f"beta/p_rho in ({lo:.4g}, {hi:.4g}) gives Re H_beta(jw) > 0 at every frequency of {where}; "
                        + MODEL_REASON, "model")


@loop_analysis
def theta_n_test(plant, controller, omega=None):
    """Frequency-domain H_beta test (one reset state), independent of the LMI.

    Also ``theta_n_test(loop, omega=None)``: a ``clegg.Loop`` in place of ``plant, controller``
    gives its continuous-time plant and controller.

    Parameters
    ----------
    plant : linear block or control.FrequencyResponseData
        Strictly proper SISO plant, or its measured frequency response (an FRD, e.g. from
        ``clegg.load_frf``): then only the grid condition is tested, at the data's frequencies
        (or at ``omega`` within them, interpolated), and the verdict is "not certified" (no
        ``b`` on the data) or "undecided" (``failed_condition`` "model": the rest needs a model).
    controller : ResetController or ResetElement
    omega : array_like, optional
        Grid in rad/s, finite and > 0 (default: 4000 points from 1e-6 to 1e4 times the fastest
        closed-loop pole magnitude; the data's frequencies for measured data).

    Returns
    -------
    ThetaNResult
        "certified" if a ``b = beta / p_rho`` (``beta``) allowed by the grid gives ``Re H_beta(jw) > 0``
        at every ``w >= 0``, checked exactly from the real zeros of ``Re H_beta`` (not sampled), and
        ``lim w^2 Re H_beta(jw) > 0`` (from the realisation's Markov parameters); ``failed_condition``
        and ``reason`` say which fails.

    Notes
    -----
    The grid decides which ``b`` may work, the exact check whether one does: frequencies where a
    ``b`` fails it (``Re H_beta`` dipping below 0 between grid points) are added to the grid and
    ``b`` is chosen again, at most ``THETA_N_ROUNDS`` times. The check runs on the balanced,
    time-normalised realisation and resolves ``Re H_beta`` to ``THETA_N_FLOOR`` of its terms.

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> res = clegg.theta_n_test(systems.stage_plant(), systems.stage_controller())
    >>> res.verdict, res.spread_deg < 180, res.beta_range[0] < res.beta < res.beta_range[1]
    ('certified', True, True)
    """
    if omega is not None:
        omega = V.frequencies("omega", omega)
    if is_measured(plant):
        return _theta_n_measured(plant_response(plant), as_controller(controller), omega)
    A, Cp, npl, real = _loop_parts(plant, controller)
    n = A.shape[0]
    if real.n_reset != 1:
        raise ValueError(f"theta_n_test needs exactly one reset state, the controller has {real.n_reset}")
    poles = np.linalg.eigvals(A)
    wn = np.max(np.abs(poles))
    lo, hi = THETA_N_DECADES
    w = np.logspace(np.log10(wn) - lo, np.log10(wn) + hi, THETA_N_POINTS) if omega is None else omega
    if as_controller(controller).is_shaped:
        return ThetaNResult("undecided", w, np.full(w.size, np.nan), np.nan, (np.nan, np.nan), SHAPED_REASON,
                            "shaped")
    if np.max(poles.real) >= 0:
        return ThetaNResult("not certified", w, np.full(w.size, np.nan), np.nan, (np.nan, np.nan),
                            "base-linear closed loop is not Hurwitz", "hurwitz")
    B0 = np.zeros((n, 1))
    B0[-1, 0] = 1.0
    Cp_full = np.hstack([Cp, np.zeros((1, n - npl))])
    # G_1 and G_2 share (jwI - A)^-1 B_0: one solve per frequency (what lti.freqresp computes)
    x = np.linalg.solve(1j * w[:, None, None] * np.eye(n)[None] - A[None], np.broadcast_to(B0, (w.size, n, 1)))
    g1 = (Cp_full[None] @ x)[:, 0, 0].real
    g2 = x[:, -1, 0].real
    th = np.degrees(np.arctan2(g2, g1))
    # spread of the angles (on the circle): 360 minus the largest gap
    s = np.sort(np.mod(th, 360.0))
    gaps = np.diff(np.concatenate([s, [s[0] + 360.0]]))
    spread = float(360.0 - gaps.max())
    # w -> inf: lim w^2 Re H_beta(jw) = p_rho (a b + c) > 0, from the realisation
    ha, hc = _high_frequency_limit(A, Cp_full, B0)
    if ha > 0:
        hf = (-hc / ha, np.inf)
    elif ha < 0:
        hf = (-np.inf, -hc / ha)
    else:
        hf = (-np.inf, np.inf) if hc > 0 else (np.nan, np.nan)
    limit = f"w^2 Re H_beta(jw) -> p_rho ({ha:.4g} beta/p_rho + {hc:.4g})"
    # the exact check works on the balanced, time-normalised realisation (zeros are invariant to it)
    sc = _scaling(A, 1)
    As = A * sc[None, :] / sc[:, None] / wn
    cs = Cp_full[0] * sc
    # admissible b = beta/p_rho on the grid and at w = 0 (exactly: the real formula at nu = 0)
    y0 = _re_x(As, B0, np.zeros(1))
    rows1, rows2 = [g1, y0 @ cs], [g2, y0[:, -1]]
    tried, crossings, vanish = [], [], np.array([])
    verdict, failed, beta = "not certified", "frequency", np.nan
    for _ in range(THETA_N_ROUNDS):
        glo, ghi, ok = _b_interval(np.concatenate(rows1), np.concatenate(rows2))
        grid_ok = ok and glo < ghi
        rng = (max(glo, hf[0]), min(ghi, hf[1])) if not np.isnan(hf[0]) else (np.nan, np.nan)
        if not (grid_ok and rng[0] < rng[1]):
            break
        b = _pick_b(*rng)
        tried.append(b)
        passed, bad, cuts, vanish = _exact_check(As, cs, B0, b)
        if passed:
            verdict, failed, beta = "certified", "", b
            break
        crossings.extend((bad * wn).tolist())
        if vanish.size:
            break
        c1, c2 = _cut_rows(As, cs, B0, cuts, b)
        rows1.append(c1)
        rows2.append(c2)
    else:
        verdict = "undecided"
    crossing = tuple(sorted(set(crossings)))
    at = f"w = {_fmt_omega(crossing)} rad/s"
    tried_text = ", ".join(f"{x:.6g}" for x in tried)
    if verdict == "certified":
        reason = (f"Re H_beta(jw) > 0 at every w >= 0 for beta/p_rho = {beta:.6g}, checked exactly (real zeros of "
                  f"Re H_beta), and {limit} > 0; the grid"
                  f"{' and the frequencies the check added' if len(tried) > 1 else ''} "
                  f"allow beta/p_rho in ({rng[0]:.4g}, {rng[1]:.4g})")
        if len(tried) > 1:
            reason += f" (beta/p_rho = {', '.join(f'{x:.6g}' for x in tried[:-1])} failed the check at {at})"
    elif verdict == "undecided":
        reason = (f"the exact check found Re H_beta(jw) <= 0 for each of the {len(tried)} values of beta/p_rho tried "
                  f"({tried_text}), at {at}, and the frequencies found leave beta/p_rho in "
                  f"({rng[0]:.4g}, {rng[1]:.4g}) undecided")
    elif vanish.size:
        reason = (f"Re G_1 and Re G_2 both vanish at w = {_fmt_omega(vanish * wn)} rad/s (N(w) = 0 there, to "
                  f"{THETA_N_FLOOR:.0e} of its terms), so Re H_beta(jw) = 0 there for every beta; the exact check of "
                  f"beta/p_rho = {tried_text} found Re H_beta(jw) <= 0 at {at}")
    elif tried:
        reason = ("no beta makes Re H_beta(jw) > 0 at every frequency: the grid allowed beta/p_rho in a range, "
                  f"but the exact check of beta/p_rho = {tried_text} found Re H_beta(jw) <= 0 at {at}, "
                  "and with those "
                  f"frequencies no beta/p_rho is left (theta_N spreads {spread:.1f} deg on the grid)")
    elif not grid_ok:
        reason = f"no beta makes Re H_beta(jw) > 0 on the grid (theta_N spreads {spread:.1f} deg)"
    else:
        failed = "high frequency"
        if ha == 0 and hc == 0:
            hf_text = ("w^2 Re H_beta(jw) -> 0 for every beta (C_p A_cl B_0 = 0 and A_cl[r, r] = 0), so H_beta is "
                       "not strictly positive real")
        elif ha == 0:
            hf_text = f"w^2 Re H_beta(jw) -> {hc:.4g} p_rho <= 0 for every beta"
        else:
            hf_text = f"{limit} > 0 needs beta/p_rho {'>' if ha > 0 else '<'} {-hc / ha:.4g}"
        reason = (f"Re H_beta(jw) > 0 on the grid for beta/p_rho in ({glo:.4g}, {ghi:.4g}) (theta_N spreads "
                  f"{spread:.1f} deg), but {hf_text}")
    return ThetaNResult(verdict, w, th, spread, rng, reason, failed, hf, (ha, hc), beta, tuple(tried), crossing)
