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

from . import _validate as V
from ._loopargs import loop_analysis
from .controller import as_controller
from .describing import df_validity, sidf
from .lti import abcd, as_ss, break_frequencies, freqresp, frequency_grid
from .results import TableResult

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
    """Margins of the SIDF-based open loop ``L = C_DF P``.

    Attributes
    ----------
    wc : float
        Crossover frequency in rad/s (the lowest frequency where ``|L| = 1``).
    fc_hz : float
        Same, in Hz.
    pm_deg : float
        Phase margin at ``wc`` in degrees, ``180 + angle L(j wc)``.
    gm : float
        Gain margin (absolute) at the lowest phase crossover above ``wc``; ``inf`` if none.
    gm_db : float
        Same in dB.
    w_gm : float
        Phase-crossover frequency in rad/s (``nan`` if none).
    crossovers : ndarray
        All gain crossovers found on the grid, rad/s; ``pms_deg`` the phase margin at each.
    omega, L, S : ndarray
        Frequency grid (rad/s), open loop and SIDF sensitivity ``1/(1+L)``.
    ms : float
        Peak of ``|S|`` (grid maximum refined between grid points).
    w_df_max : float
        Validity limit of the SIDF (rad/s), ``inf`` without time regularization.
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

    _columns = {"omega": "omega", "L": "L", "S": "S"}

    def plot(self, **kwargs):
        from .plotting import plot_loop
        return plot_loop(self, **kwargs)

    def to_dict(self):
        return {"wc": self.wc, "fc_hz": self.fc_hz, "pm_deg": self.pm_deg, "gm": self.gm,
                "gm_db": self.gm_db, "w_gm": self.w_gm, "crossovers": self.crossovers.tolist(),
                "pms_deg": self.pms_deg.tolist(), "ms": self.ms, "w_df_max": self.w_df_max}


@loop_analysis
def open_loop(plant, controller, omega):
    """SIDF-based open loop ``L(j w) = C_DF(j w) P(j w)`` at ``omega`` (rad/s).

    Also ``open_loop(loop, omega)``: a ``clegg.Loop`` in place of ``plant, controller``.

    Parameters
    ----------
    plant : linear block
        The plant.
    controller : ResetController or ResetElement
    omega : array_like
        Frequencies in rad/s, finite and > 0.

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
    P = as_ss(plant, "plant")
    return sidf(controller, w) * freqresp(*abcd(P), w)


@loop_analysis
def loop_grid(plant, controller):
    """Default analysis grid (rad/s) of a loop: from its poles, zeros and crossover.

    Also ``loop_grid(loop)``: a ``clegg.Loop`` in place of ``plant, controller``.

    ``frequency_grid`` over the nonzero poles and zeros of the plant and the
    base-linear controller; when ``|L|`` is still above 1 at the top (or below 1 at
    the bottom) and falls (rises) there on its asymptote, the grid is extended two
    decades past the asymptotic crossover (at most ``MAX_EXTENSION_DECADES``).

    Parameters
    ----------
    plant : linear block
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
    P = as_ss(plant, "plant")
    r = C.realization()
    roots = np.concatenate([break_frequencies(r.A, r.B, r.C, r.D), break_frequencies(*abcd(P))])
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
    """Crossover, phase and gain margin of the SIDF-based open loop.

    Also ``loop_margins(loop, omega=None, rho=None)``: a ``clegg.Loop`` in place of
    ``plant, controller``, whose hold is then the default ``rho``.

    Parameters
    ----------
    plant : linear block
        The plant.
    controller : ResetController or ResetElement
    omega : array_like, optional
        Search grid in rad/s (default: ``loop_grid(plant, controller)``, derived from
        the loop's poles, zeros and crossover); each crossing found on it is refined
        to ~1e-13 relative.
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
    P = as_ss(plant, "plant")
    w = loop_grid(P, C) if omega is None else np.sort(V.frequencies("omega", omega))
    L = open_loop(P, C, w)

    def ol(x):
        return open_loop(P, C, np.exp(x))

    lw = np.log(w)
    lm = np.log(np.abs(L))
    idx = np.flatnonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))
    if idx.size == 0:
        how = "given" if omega is not None else "derived from the loop's poles, zeros and asymptotes"
        raise ValueError(f"loop_margins: |L| does not cross 1 on the frequency grid {w[0]:g}..{w[-1]:g} rad/s "
                         f"({how}); " + ("widen omega" if omega is not None else
                                        "the loop has no gain crossover"))
    cross = np.exp(_refine(lambda x: np.log(np.abs(ol(x))), lw[idx], lw[idx + 1], lm[idx], lm[idx + 1]))
    Lc = open_loop(P, C, cross)
    pms = np.mod(np.degrees(np.angle(Lc)), 360.0) - 180.0
    wc = float(cross[0])
    # phase crossover above wc: where the unwrapped phase crosses a -180 + 360 k line
    ph = np.unwrap(np.angle(L))
    k = np.round((ph + np.pi) / (2 * np.pi))  # nearest -180 + 360k line
    dist = ph - (-np.pi + 2 * np.pi * k)
    cand = np.flatnonzero((np.sign(dist[:-1]) != np.sign(dist[1:])) & (w[:-1] >= wc)
                          & (np.abs(dist[:-1]) <= PHASE_WRAP_RAD) & (np.abs(dist[1:]) <= PHASE_WRAP_RAD))
    gm, w_gm = np.inf, np.nan
    if cand.size:
        i = cand[:1]
        rot = np.exp(-1j * (-np.pi + 2 * np.pi * k[i]))
        x = _refine(lambda x: np.angle(ol(x) * rot), lw[i], lw[i + 1],
                    np.angle(L[i] * rot), np.angle(L[i + 1] * rot))
        w_gm = float(np.exp(x[0]))
        gm = 1.0 / abs(open_loop(P, C, [w_gm])[0])
    S = 1.0 / (1.0 + L)
    ms = _peak(lambda x: np.abs(1.0 / (1.0 + open_loop(P, C, x))), w, int(np.argmax(np.abs(S))))
    w_df = np.inf if rho is None else df_validity(rho)
    return LoopMargins(wc, wc / (2 * np.pi), float(pms[0]), float(gm),
                       float(20 * np.log10(gm)) if np.isfinite(gm) else np.inf, float(w_gm),
                       cross, pms, w, L, S, float(ms), w_df)
