"""Loop analysis on the SIDF: crossover, phase and gain margins, SIDF sensitivity.

``L(jw) = C_DF(jw) P(jw)`` with ``C_DF`` the controller's SIDF; ``w`` in rad/s.
The open loop is evaluated on a grid at once (one batched matrix exponential for
all frequencies), and every crossing found on the grid is refined by a vectorised
root finder (Illinois false position in ``log w``, all crossings together), so a
call costs a few dozen batched evaluations instead of thousands of scalar ones.

Default grid: derived from the loop, not fixed: ``GRID_MARGIN_DECADES`` beyond the
lowest and highest nonzero pole or zero of the plant and the base-linear
controller, ``GRID_POINTS_PER_DECADE`` points per decade plus a fine local grid at
lightly damped roots (``clegg.lti.frequency_grid``), and extended so that it
contains the gain crossover when ``|L|`` only crosses 1 on an asymptote beyond the
break frequencies.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _validate as V
from ..controller import as_controller
from ..lti import abcd, break_frequencies, frequency_grid, plant_response
from ..results import TableResult
from ..timereg import df_validity
from ._loopargs import loop_analysis
from .describing import sidf

#: Crossings are refined until their bracket is narrower than this in ``log w``
#: (relative frequency error ~1e-13), or after ``ROOT_MAX_ITER`` batched evaluations.
ROOT_XTOL = 1e-13
ROOT_MAX_ITER = 100
#: ... or until ``|f|`` (``log|L|`` or a phase in rad) is at round-off level.
ROOT_FTOL = 4 * np.finfo(float).eps
#: A sign change of the distance to the nearest -180 deg line counts as a phase
#: crossover only if the distance is below this (rad) on both sides; larger jumps
#: are wraps of the angle, not crossings.
PHASE_WRAP_RAD = 1.0
#: At most this many decades are added to the derived grid to reach an asymptotic crossover.
MAX_EXTENSION_DECADES = 8.0
#: Rounds of local zooming (33 points each) around the grid maximum of ``|S|``.
MS_ZOOM_ROUNDS = 3


@dataclass(frozen=True)
class LoopMargins(TableResult):
    """Margins of the SIDF-based open loop ``L = C_DF P`` (treated as a transfer function).

    A phase crossover is a frequency where ``angle L = -180 deg`` (modulo 360). Its gain
    margin ``1/|L|`` is a gain-increase margin (> 1, > 0 dB) where ``|L| < 1`` there and a
    gain-reduction margin (< 1, < 0 dB) where ``|L| > 1``, as in ``control.stability_margins``:
    a loop with a PID-type controller on a double integrator has one below its crossover.
    The summary ``gm`` is the binding one, nearest 0 dB (``min |gm_db|``).

    Attributes
    ----------
    wc : float
        Crossover frequency in rad/s (the lowest frequency where ``|L| = 1``).
    fc_hz : float
        Same, in Hz.
    pm_deg : float
        Phase margin at ``wc`` in degrees, ``180 + angle L(j wc)`` (in [-180, 180)).
    gm : float
        The binding gain margin (absolute): of all phase crossovers, the one nearest 1
        (0 dB); ``inf`` if the loop has no phase crossover.
    gm_db : float
        Same in dB (negative for a gain-reduction margin).
    w_gm : float
        Its phase-crossover frequency in rad/s (``nan`` if none).
    crossovers : ndarray
        All gain crossovers (``|L| = 1``) found on the grid, rad/s, ascending.
    pms_deg : ndarray
        The phase margin at each of ``crossovers``, deg.
    omega, L, S : ndarray
        Frequency grid (rad/s), open loop and SIDF sensitivity ``1/(1+L)``.
    ms : float
        Peak of ``|S|`` (grid maximum refined between grid points).
    w_df_max : float
        Validity limit of the SIDF (rad/s), ``inf`` without time regularization.
    phase_crossovers : ndarray
        All phase crossovers found on the grid, rad/s, ascending.
    gms : ndarray
        The gain margin (absolute) at each of ``phase_crossovers``: ``> 1`` a gain-increase,
        ``< 1`` a gain-reduction margin.
    encirclements : int
        Counter-clockwise encirclements of ``-1`` by ``L`` over the whole Nyquist contour
        (negative frequencies and the detour around poles at ``s = 0`` included), counted from
        the phase crossovers with ``|L| > 1``; ``None`` where not counted (then
        ``nyquist_stable`` is ``None`` too): for measured data whose phase steps by more than
        ``PHASE_WRAP_RAD`` between two samples (a phase crossover may hide between them).
    rhp_poles : int
        Open-loop poles with positive real part (plant and the controller's linear dynamics);
        ``None`` for a measured plant (data show no poles: then ``nyquist_stable`` is ``None``).
    plant_data : str
        ``""`` for a parametric plant; for measured data (an FRD plant) a line naming the data's
        points, band and interpolation accuracy (``clegg.lti.MeasuredResponse.summary``).
    plant_rel_error : float
        Estimated relative error ``|d log P|`` of the plant's response at ``wc`` and ``w_gm``
        (the larger): 0 for a parametric plant; for measured
        data that of the interpolation between samples, so the margins are as accurate as the
        data's grid: phase margins to about ``pm_error_deg``, gain margins and crossovers to a
        few times this fraction (a phase error also moves a phase crossover).

    Notes
    -----
    ``nyquist_stable`` (``encirclements == rhp_poles``) is the Nyquist criterion applied to the
    SIDF as if it were a transfer function: a first-harmonic prediction, not a proof (the
    H_beta condition of ``clegg.hbeta`` is one).
    """

    wc: float
    fc_hz: float
    pm_deg: float
    gm: float
    gm_db: float
    w_gm: float
    crossovers: np.ndarray
    pms_deg: np.ndarray
    omega: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)
    S: np.ndarray = field(repr=False)
    ms: float = np.nan
    w_df_max: float = np.inf
    phase_crossovers: np.ndarray = field(default_factory=lambda: np.zeros(0))
    gms: np.ndarray = field(default_factory=lambda: np.zeros(0))
    encirclements: int = None
    rhp_poles: int = None
    plant_data: str = ""
    plant_rel_error: float = 0.0

    _headline = ("fc_hz", "pm_deg", "gm_db", "ms", "wc", "w_gm", "w_df_max", "encirclements", "rhp_poles")
    _columns = {"omega": "omega", "L": "L", "S": "S"}

    @property
    def gms_db(self):
        """``gms`` in dB (ndarray)."""
        return 20 * np.log10(self.gms)

    @property
    def pm_error_deg(self):
        """Estimated error of the phase margins from the plant's interpolation (deg): the phase
        error of a relative error ``plant_rel_error`` (0 for a parametric plant)."""
        return float(np.degrees(self.plant_rel_error))

    @property
    def gm_increase(self):
        """The smallest gain-increase margin (absolute, > 1); ``inf`` if there is none."""
        up = self.gms[self.gms > 1]
        return float(np.min(up)) if up.size else np.inf

    @property
    def gm_reduction(self):
        """The largest gain-reduction margin (absolute, < 1); ``0`` if there is none."""
        down = self.gms[self.gms < 1]
        return float(np.max(down)) if down.size else 0.0

    @property
    def nyquist_stable(self):
        """Whether the Nyquist criterion on the SIDF loop predicts a stable closed loop (``None``:
        not counted)."""
        if self.encirclements is None or self.rhp_poles is None:
            return None
        return self.encirclements == self.rhp_poles

    def plot(self, **kwargs):
        """``|L|``, its phase and ``|S_DF|`` (``clegg.plotting.plot_loop``: ``title``, ``hz=True`` for a
        frequency axis in Hz instead of rad/s); returns the figure."""
        from ..plotting import plot_loop
        return plot_loop(self, **kwargs)

    def to_dict(self):
        return {"wc": self.wc, "fc_hz": self.fc_hz, "pm_deg": self.pm_deg, "gm": self.gm,
                "gm_db": self.gm_db, "w_gm": self.w_gm, "crossovers": self.crossovers.tolist(),
                "pms_deg": self.pms_deg.tolist(), "phase_crossovers": self.phase_crossovers.tolist(),
                "gms": self.gms.tolist(), "gms_db": self.gms_db.tolist(), "encirclements": self.encirclements,
                "rhp_poles": self.rhp_poles, "nyquist_stable": self.nyquist_stable, "ms": self.ms,
                "w_df_max": self.w_df_max, "plant_data": self.plant_data, "plant_rel_error": self.plant_rel_error}


@loop_analysis
def open_loop(plant, controller, omega):
    """SIDF-based open loop ``L(j w) = C_DF(j w) P(j w)`` at ``omega`` (rad/s).

    Also ``open_loop(loop, omega)``: a ``clegg.Loop`` in place of ``plant, controller``.

    Parameters
    ----------
    plant : linear block or control.FrequencyResponseData
        The plant; measured data (an FRD, e.g. from ``clegg.load_frf``) are interpolated between
        their samples (``clegg.lti.MeasuredResponse``) and not extrapolated.
    controller : ResetController or ResetElement
    omega : array_like
        Frequencies in rad/s, finite and > 0 (within the data's band for measured data).

    Returns
    -------
    ndarray of complex, shape ``(len(omega),)``.

    Examples
    --------
    >>> import clegg, numpy as np
    >>> from clegg import systems
    >>> L = clegg.open_loop(systems.stage_plant(), systems.stage_controller(), [2 * np.pi * 150])
    >>> np.round(abs(L), 3)                          # 150 Hz is its crossover
    array([1.])
    """
    w = V.frequencies("omega", omega)
    P = plant_response(plant)
    return sidf(controller, w) * P.at(w)


@loop_analysis
def loop_grid(plant, controller):
    """Default analysis grid (rad/s) of a loop: from its poles, zeros and crossover.

    Also ``loop_grid(loop)``: a ``clegg.Loop`` in place of ``plant, controller``.

    ``frequency_grid`` over the nonzero poles and zeros of the plant and the
    base-linear controller; when ``|L|`` is still above 1 at the top (or below 1 at
    the bottom) and falls (rises) there on its asymptote, the grid is extended two
    decades past the asymptotic crossover (at most ``MAX_EXTENSION_DECADES``). For measured
    data (an FRD plant): the data's own frequencies.

    Parameters
    ----------
    plant : linear block or control.FrequencyResponseData
        The plant.
    controller : ResetController or ResetElement

    Returns
    -------
    ndarray
        Sorted frequencies in rad/s.

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> w = clegg.loop_grid(systems.stage_plant(), systems.stage_controller())
    >>> bool(w[0] < 2 * 3.1416 * 150 < w[-1]), w.size > 1000
    (True, True)
    """
    C = as_controller(controller)
    P = plant_response(plant)
    if P.measured:
        return np.array(P.omega)
    r = C.realization()
    roots = np.concatenate([break_frequencies(r.A, r.B, r.C, r.D), break_frequencies(*P.block.abcd())])
    w = frequency_grid(roots)
    lo, hi = w[0], w[-1]
    ends = np.array([lo, lo * 1.01, hi / 1.01, hi])
    lm = np.log(np.abs(open_loop(P, C, ends)))
    slope_lo = (lm[1] - lm[0]) / np.log(1.01)
    slope_hi = (lm[3] - lm[2]) / np.log(1.01)
    cap = MAX_EXTENSION_DECADES * np.log(10.0)
    changed = False
    if lm[0] < 0 and slope_lo < 0:       # |L| < 1 at the bottom, growing downwards
        lo = lo * np.exp(-min(-lm[0] / -slope_lo + np.log(100.0), cap))
        changed = True
    if lm[3] > 0 and slope_hi < 0:       # |L| > 1 at the top, falling
        hi = hi * np.exp(min(lm[3] / -slope_hi + np.log(100.0), cap))
        changed = True
    return frequency_grid(roots, lo, hi) if changed else w


def _refine(f, a, b, fa, fb):
    """Roots of ``f`` in the brackets ``[a, b]`` (arrays), all refined together.

    Illinois false position: superlinear, and the bracket always contains the root.
    ``f`` maps an array of points to an array of values.
    """
    a, b, fa, fb = (np.array(v, float) for v in (a, b, fa, fb))
    for _ in range(ROOT_MAX_ITER):
        act = (np.abs(b - a) > ROOT_XTOL * np.maximum(1.0, np.abs(b))) & (np.abs(fb) > ROOT_FTOL)
        if not np.any(act):
            break
        aa, bb, ffa, ffb = a[act], b[act], fa[act], fb[act]
        with np.errstate(divide="ignore", invalid="ignore"):
            c = bb - ffb * (bb - aa) / (ffb - ffa)
        lo, hi = np.minimum(aa, bb), np.maximum(aa, bb)
        bad = ~((c > lo) & (c < hi))
        c[bad] = 0.5 * (aa[bad] + bb[bad])
        fc = f(c)
        swap = np.sign(fc) != np.sign(ffb)           # root between c and the old b
        na = np.where(swap, bb, aa)
        nfa = np.where(swap, ffb, 0.5 * ffa)         # Illinois: halve the retained end
        a[act], fa[act], b[act], fb[act] = na, nfa, c, fc
    return b


def _peak(fun, w, i):
    """Maximum of ``fun`` (array -> array) near grid point ``i``, by local zooming in log w."""
    lo, hi = np.log(w[max(i - 1, 0)]), np.log(w[min(i + 1, w.size - 1)])
    best_x, best = np.log(w[i]), float(fun(w[i:i + 1])[0])
    for _ in range(MS_ZOOM_ROUNDS):
        x = np.linspace(lo, hi, 33)
        v = fun(np.exp(x))
        k = int(np.argmax(v))
        if v[k] > best:
            best, best_x = float(v[k]), x[k]
        step = x[1] - x[0]
        lo, hi = best_x - step, best_x + step
    return best


@loop_analysis
def loop_margins(plant, controller, omega=None, rho=None, *, loop=None):
    """Crossovers, phase margins, every phase crossover's gain margin and the Nyquist count of
    the SIDF-based open loop (see ``LoopMargins``).

    Also ``loop_margins(loop, omega=None, rho=None)``: a ``clegg.Loop`` in place of
    ``plant, controller``, whose hold is then the default ``rho``.

    Parameters
    ----------
    plant : linear block or control.FrequencyResponseData
        The plant. Measured data (an FRD, e.g. from ``clegg.load_frf``) are interpolated linearly
        in ``log w`` (log-magnitude and phase) between their samples and never extrapolated: the
        crossings are refined on that interpolation, so the margins are as accurate as the data's
        grid (``plant_rel_error``, ``pm_error_deg``), and ``rhp_poles`` is ``None``.
    controller : ResetController or ResetElement
    omega : array_like, optional
        Search grid in rad/s, any order, repeats dropped (default: ``loop_grid(plant, controller)``,
        derived from the loop's poles, zeros and crossover, or the data's frequencies for an FRD
        plant); each crossing found on it is refined to ~1e-13 relative.
    rho : float, optional
        Time-regularization hold in s; recorded as ``w_df_max = pi/rho``.

    Returns
    -------
    LoopMargins

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> m = clegg.loop_margins(systems.stage_plant(), systems.stage_controller())
    >>> round(m.fc_hz, 2), round(m.pm_deg, 2)
    (149.99, 40.05)
    """
    if loop is not None and rho is None and loop.rho > 0:
        rho = loop.rho
    C = as_controller(controller)
    P = plant_response(plant)
    w = loop_grid(P, C) if omega is None else np.unique(V.frequencies("omega", omega))  # sorted, no repeats
    L = open_loop(P, C, w)

    def ol(x):
        return open_loop(P, C, np.exp(x))

    lw = np.log(w)
    lm = np.log(np.abs(L))
    idx = np.flatnonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))
    if idx.size == 0:
        how = ("given" if omega is not None else "the plant's measured data" if P.measured else
               "derived from the loop's poles, zeros and asymptotes")
        raise ValueError(f"loop_margins: |L| does not cross 1 on the frequency grid {w[0]:g}..{w[-1]:g} rad/s "
                         f"({how}); " + ("widen omega" if omega is not None else
                                        "the data do not contain the loop's gain crossover" if P.measured else
                                        "the loop has no gain crossover"))
    cross = np.exp(_refine(lambda x: np.log(np.abs(ol(x))), lw[idx], lw[idx + 1], lm[idx], lm[idx + 1]))
    Lc = open_loop(P, C, cross)
    pms = np.mod(np.degrees(np.angle(Lc)), 360.0) - 180.0
    wc = float(cross[0])
    # phase crossovers: where the unwrapped phase crosses a -180 + 360 k line
    ph = np.unwrap(np.angle(L))
    k = np.round((ph + np.pi) / (2 * np.pi))  # nearest -180 + 360k line
    dist = ph - (-np.pi + 2 * np.pi * k)
    cand = np.flatnonzero((np.sign(dist[:-1]) != np.sign(dist[1:]))
                          & (np.abs(dist[:-1]) <= PHASE_WRAP_RAD) & (np.abs(dist[1:]) <= PHASE_WRAP_RAD))
    w_pc, gms = np.zeros(0), np.zeros(0)
    rising = np.zeros(0, bool)
    if cand.size:
        # angle(-L) is the distance to the nearest -180 + 360 k line, continuous within 1 rad of it
        x = _refine(lambda x: np.angle(-ol(x)), lw[cand], lw[cand + 1], dist[cand], dist[cand + 1])
        w_pc = np.exp(x)
        gms = 1.0 / np.abs(open_loop(P, C, w_pc))
        rising = dist[cand + 1] > dist[cand]
    if gms.size:
        j = int(np.argmin(np.abs(np.log(gms))))
        gm, w_gm = float(gms[j]), float(w_pc[j])
    else:
        gm, w_gm = np.inf, np.nan
    # data whose phase steps by more than PHASE_WRAP_RAD between samples may hide phase crossovers
    coarse = P.measured and omega is None and P.max_phase_step_deg > np.degrees(PHASE_WRAP_RAD)
    enc = None if coarse else _encirclements(L, lw, lm, gms, rising)
    rhp = None if P.measured else _rhp_poles(P.block, C)
    err = float(np.max(P.rel_error([wc] + ([w_gm] if np.isfinite(w_gm) else [])), initial=0.0))
    S = 1.0 / (1.0 + L)
    ms = _peak(lambda x: np.abs(1.0 / (1.0 + open_loop(P, C, x))), w, int(np.argmax(np.abs(S))))
    w_df = np.inf if rho is None else df_validity(rho)
    return LoopMargins(wc, wc / (2 * np.pi), float(pms[0]), gm,
                       float(20 * np.log10(gm)) if np.isfinite(gm) else np.inf, w_gm,
                       cross, pms, w, L, S, float(ms), w_df, w_pc, gms, enc, rhp,
                       P.summary() if P.measured else "", err)


#: An open-loop pole counts as unstable when its real part exceeds this fraction of its
#: magnitude (or of 1 rad/s): integrators, whose poles are at the origin up to round-off, do not.
RHP_RTOL = 1e-9


def _rhp_poles(P, C):
    """Open-loop poles in the open right half-plane: the plant's and the controller's linear
    dynamics (C_pre, R's flow, C_par, C_post; the shaping filter only triggers resets)."""
    mats = [abcd(P)[0]] + [b.abcd()[0] for b in (C.pre_block, C.parallel_block, C.post_block)] + [C.reset.A]
    lam = np.concatenate([np.linalg.eigvals(np.asarray(A, float)) if np.size(A) else np.zeros(0) for A in mats])
    return int(np.sum(lam.real > RHP_RTOL * np.maximum(np.abs(lam), 1.0)))


def _encirclements(L, lw, lm, gms, rising):
    """Counter-clockwise encirclements of -1 by ``L`` over the Nyquist contour.

    Each crossing of the real axis left of -1 counts +1 counter-clockwise (the phase rises
    through -180 deg) or -1 clockwise, twice (``L(-jw)`` is the mirror image of ``L(jw)``,
    run backwards: the same sense). Below the grid ``L ~ c / s^n`` (``n`` from the slope of
    ``|L|`` at the grid's low end): the detour around ``s = 0`` maps to an arc at infinity
    (``n >= 1``) from ``conj L`` to ``L`` turning by about ``-n pi``, whose crossings of the
    negative real axis count once each. A strictly proper loop adds nothing at infinity.
    """
    big = 1.0 / gms > 1.0
    count = 2 * int(np.sum(np.where(rising[big], 1, -1))) if np.any(big) else 0
    n = int(np.round(-(lm[1] - lm[0]) / (lw[1] - lw[0])))
    if n >= 1 or (n == 0 and lm[0] > 0):
        phi0 = float(np.angle(L[0]))
        sweep = 2 * phi0 + 2 * np.pi * np.round((-n * np.pi - 2 * phi0) / (2 * np.pi))
        a, b = sorted((-phi0, -phi0 + sweep))
        # odd multiples of pi strictly inside (a, b)
        inside = int(np.ceil((b - np.pi) / (2 * np.pi)) - np.floor((a - np.pi) / (2 * np.pi)) - 1)
        count += int(np.sign(sweep)) * max(inside, 0)
    return count
