"""Design tools: CgLp-PID from a bandwidth and phase margin.

The recipe of both of the paper's tables::

    wi = wc / wi_factor (default 10),   wf = wf_factor * wc (default 10),
    wd = wc / a,   wt = wc * a          (D lead, a = sqrt(wt/wd)),
    wr_alpha such that |SIDF of the CgLp| = 1 at wc,
    K such that |L(j wc)| = 1 on the SIDF-based open loop.

The phase lead needed at wc is split between D (through ``a``) and the CgLp
(through ``wr``); the split is an explicit input. All frequencies in rad/s except
those named ``_hz``. Method notes: ``docs/notes/design.md``.

Every design is checked on the SIDF loop it produces (achieved crossover, phase and
gain margins) and on the stability of its base-linear closed loop; a design that
misses its request raises ``DesignError`` (a ``ValueError`` carrying the result), or,
with ``on_miss="warn"``, is returned with ``met=False``, its ``problems`` and a
``DesignWarning``.
"""
from __future__ import annotations

import threading
import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg
import scipy.optimize

from .. import _validate as V
from ..analysis.describing import sidf
from ..analysis.margins import loop_margins
from ..analysis.stability import closed_loop_matrix
from ..controller import cglp_pid
from ..elements import cglp
from ..lti import INFINITE_ZERO, ORIGIN_RTOL, abcd, break_frequencies, freqresp, frequency_grid, plant_response
from ..results import Result

#: The achieved crossover (the lowest frequency where |L| = 1) must be within this
#: relative distance of the requested one. The recipe sets |L(j wc)| = 1 exactly, so a
#: miss means another, lower crossover (e.g. below a resonance), not round-off.
FC_RTOL = 1e-3
#: The achieved phase margin must be within this many degrees of ``pm_deg``.
PM_TOL_DEG = 0.5
#: The controller's frequencies (``wi`` .. ``wf``) may lie at most this many decades from
#: the plant's nonzero poles and zeros: a model says nothing that far from its own
#: dynamics, and the loop's time scales become too disparate for its checks.
MAX_DECADES_FROM_PLANT = 6.0
#: ``wr_alpha`` (unit CgLp gain at wc) is searched within this factor either side of ``wr``.
WR_ALPHA_SPAN = 1e3
#: ``wr`` (the CgLp's lead at wc) is searched from ``wc / WR_SPAN`` up to just below ``wf``.
WR_SPAN = 1e3
#: Relative tolerances of those root searches (frequencies to ~1e-12 of their scale: far below
#: any effect on the margins, which are checked afterwards to ``FC_RTOL`` and ``PM_TOL_DEG``).
ROOT_XTOL = 1e-12
WR_XTOL = 1e-10


class DesignError(ValueError):
    """A design that does not meet its request; ``.result`` holds what was achieved."""

    def __init__(self, message, result=None):
        super().__init__(message)
        self.result = result


class DesignWarning(UserWarning):
    """A design returned although it does not meet its request (``on_miss="warn"``)."""


def cglp_unity_gain_wr_alpha(wc, wr, wf, gamma):
    """``wr_alpha`` (rad/s) that makes the CgLp's SIDF gain exactly 1 at ``wc``."""
    def g(x):
        return np.log(abs(sidf(cglp(x, wr, wf, gamma), wc)[0]))
    lo, hi = wr / WR_ALPHA_SPAN, wr * WR_ALPHA_SPAN
    if g(lo) * g(hi) > 0:
        raise ValueError(f"no wr_alpha gives unit CgLp gain at wc = {wc:g} rad/s for wr = {wr:g}, "
                         f"wf = {wf:g}, gamma = {gamma:g}")
    return float(scipy.optimize.brentq(g, lo, hi, xtol=ROOT_XTOL * wr, rtol=1e-13))


def cglp_phase_deg(wc, wr, wf, gamma):
    """Phase lead (deg) of a unit-gain CgLp at ``wc`` for reset corner ``wr``."""
    wra = cglp_unity_gain_wr_alpha(wc, wr, wf, gamma)
    return float(np.degrees(np.angle(sidf(cglp(wra, wr, wf, gamma), wc)[0])))


def _a_for_phase(phi_deg):
    """``a`` of the D lead (s/(wc/a)+1)/(s/(wc a)+1) with phase ``phi_deg`` at wc."""
    if not 0 <= phi_deg < 90:
        raise ValueError(f"the D part would need {phi_deg:.2f} deg of lead at wc; allowed is [0, 90)")
    return float(np.tan(np.radians(phi_deg + 90.0) / 2.0))


@dataclass(frozen=True)
class DesignResult(Result):
    """A designed CgLp-PID and what it achieves on the SIDF-based loop.

    ``requested`` holds the inputs, ``params`` the controller parameters (rad/s),
    ``margins`` the achieved ``LoopMargins``; ``fc_hz`` / ``pm_deg`` the achieved
    crossover and phase margin; ``phase_split_deg`` the lead given by D and CgLp at wc;
    ``closed_loop_poles`` the poles (rad/s) of the base-linear closed loop; ``met``
    whether the request is met and ``problems`` what is not, one sentence each; ``bool(result)``
    is ``met``.

    Attributes
    ----------
    controller : ResetController
        The designed CgLp-PID.
    params : dict
        Its parameters ``K``, ``wi``, ``wd``, ``wt``, ``wr_alpha``, ``wr``, ``wf`` (rad/s),
        ``gamma`` and ``order`` (the arguments of ``clegg.cglp_pid``).
    requested : dict
        The request: ``fc_hz`` (Hz), ``pm_deg`` (deg), ``gamma``, the split and the factors.
    margins : LoopMargins
        Margins achieved by the SIDF-based loop.
    phase_split_deg : dict
        Phase lead at wc in deg given by ``"D"`` and by ``"CgLp"``.
    closed_loop_poles : ndarray of complex
        Poles of the base-linear closed loop, rad/s.
    problems : tuple of str
        What of the request is not met, one sentence each; empty when ``met``.
    notes : tuple of str
        How the design was made where that limits it: for measured plant data, that ``P(j wc)``
        and its phase are interpolated between the data's samples (with the estimated relative
        error) and that the base-linear closed loop's poles and the Nyquist count are not
        checked (``closed_loop_poles`` is ``None``: they need a model, ``clegg.fit_tf``).
    """

    controller: object
    params: dict
    requested: dict
    margins: object = field(repr=False)
    phase_split_deg: dict = field(default_factory=dict)
    closed_loop_poles: np.ndarray = field(default=None, repr=False)
    problems: tuple = ()
    notes: tuple = ()

    _headline = ("met", "fc_hz", "pm_deg", "params", "requested", "problems", "notes")

    @property
    def met(self):
        return not self.problems

    def __bool__(self):
        return self.met

    @property
    def fc_hz(self):
        return self.margins.fc_hz

    @property
    def pm_deg(self):
        return self.margins.pm_deg

    def to_dict(self):
        poles = np.asarray(self.closed_loop_poles if self.closed_loop_poles is not None else [], complex)
        return {"params": self.params, "requested": self.requested, "fc_hz": self.fc_hz, "pm_deg": self.pm_deg,
                "phase_split_deg": self.phase_split_deg, "margins": self.margins.to_dict(), "met": self.met,
                "problems": list(self.problems), "notes": list(self.notes),
                "closed_loop_poles_re": poles.real.tolist(),
                "closed_loop_poles_im": poles.imag.tolist()}

    def plot(self, **kwargs):
        kwargs.setdefault("title", f"designed CgLp-PID: fc = {self.fc_hz:.2f} Hz, PM = {self.pm_deg:.2f} deg")
        return self.margins.plot(**kwargs)


def design_cglp_pid(plant, fc_hz, pm_deg=None, gamma=0.0, *, cglp_share=None, a=None, wr=None,
                    wi_factor=10.0, wf_factor=None, wf=None, order="cglp-first", on_miss="raise"):
    """Design a CgLp-PID for crossover ``fc_hz`` and phase margin ``pm_deg`` (SIDF-based).

    Parameters
    ----------
    plant : linear block or control.FrequencyResponseData
        The plant; or its measured frequency response (an FRD, e.g. from ``clegg.load_frf``):
        ``P(j wc)`` and its phase (unwrapped from the data's lowest frequency, where ``|P|``'s
        slope gives the integrators) are then interpolated between the samples, ``fc_hz`` must
        lie within the data, the margins are checked on the data (``clegg.loop_margins``), and
        the base-linear closed loop and the Nyquist count are not (``notes`` says so).
    fc_hz : float
        Crossover (bandwidth) in Hz.
    pm_deg : float, optional
        Phase margin in degrees. Needed unless both ``a`` and ``wr`` are given
        (then the margin is what they give, and is reported).
    gamma : float
        Reset coefficient of the CgLp, in [-1, 1). With -1 the CgLp gives at most about 30 deg
        at wc (``cglp_max_lead_deg``: its SIDF gain stays above ``8/pi^2`` of the lead's).
    cglp_share : float, optional
        Share of the lead at wc given by the CgLp (the rest by D), in [0, 1]; default 0.5.
        Only without ``a`` and ``wr`` (each of them fixes the split: giving both is refused).
    a : float, optional
        D lead ratio (``wd = wc/a``, ``wt = wc a``); the CgLp supplies the rest of the lead.
    wr : float, optional
        CgLp reset corner (rad/s); D supplies the rest of the lead.
    wi_factor : float
        ``wi = wc / wi_factor``.
    wf_factor : float, optional
        ``wf = wf_factor * wc`` (default 10); or give ``wf`` itself (not both).
    wf : float, optional
        CgLp lead pole in rad/s, > 0, in place of ``wf_factor`` (not both).
    order : {"cglp-first", "pid-first"}
    on_miss : {"raise", "warn"}
        What to do with a design that misses its request. It misses when its SIDF
        loop first crosses 0 dB more than ``FC_RTOL`` (relative) away from ``fc_hz``,
        its phase margin is more than ``PM_TOL_DEG`` from ``pm_deg`` (or not positive
        at some crossover), its SIDF loop is unstable by the Nyquist criterion
        (``LoopMargins.nyquist_stable``), or its base-linear closed loop has a pole with
        real part >= 0. ``"raise"`` (default): raise
        ``DesignError`` (a ``ValueError``; ``.result`` holds the design); ``"warn"``:
        return it with ``met=False`` and ``problems``, and warn (``DesignWarning``).

    Returns
    -------
    DesignResult

    Raises
    ------
    ValueError
        For an impossible request (e.g. ``fc_hz`` more than ``MAX_DECADES_FROM_PLANT``
        decades from the plant's dynamics, more lead than D and CgLp can give, or a plant
        that needs lag), naming what in the plant stands in the way (a delay, an RHP zero,
        a resonance at fc) and changes of the request checked to work; and
        ``DesignError`` for a design that misses its request (``on_miss="raise"``).

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> d = clegg.design_cglp_pid(systems.stage_plant(), 150.0, 40.0)
    >>> d.met, round(d.fc_hz, 3), round(d.pm_deg, 3)
    (True, 150.0, 40.0)
    """
    P = plant_response(plant)
    fc = V.real_scalar("fc_hz", fc_hz, positive=True)
    g = V.real_scalar("gamma", gamma, low=-1.0, high=1.0)
    if g == 1.0:
        raise ValueError("gamma must be < 1 for a CgLp design (gamma = 1 gives no phase lead)")
    if cglp_share is not None and (a is not None or wr is not None):
        raise ValueError(f"cglp_share and {'a' if a is not None else 'wr'} both set the split of the phase lead "
                         f"between D and the CgLp; give one of them (got cglp_share={cglp_share!r}, "
                         f"{'a' if a is not None else 'wr'}={a if a is not None else wr!r})")
    if wf_factor is not None and wf is not None:
        raise ValueError(f"wf_factor and wf both set the CgLp lead pole wf; give one of them (got "
                         f"wf_factor={wf_factor!r}, wf={wf!r})")
    share = V.real_scalar("cglp_share", 0.5 if cglp_share is None else cglp_share, low=0.0, high=1.0)
    wi_factor = V.real_scalar("wi_factor", wi_factor, positive=True)
    wf_factor = V.real_scalar("wf_factor", 10.0 if wf_factor is None else wf_factor, positive=True)
    V.choice("on_miss", on_miss, {"raise", "warn"})
    V.choice("order", order, {"cglp-first", "pid-first"})
    wc = 2 * np.pi * fc
    wf = wf_factor * wc if wf is None else V.real_scalar("wf", wf, positive=True)
    wi = wc / wi_factor
    _check_reach(P, fc, wi, wf)
    if a is not None:
        a = V.real_scalar("a", a, low=1.0)
    if wr is not None:
        wr = V.real_scalar("wr", wr, positive=True)
    if pm_deg is None and (a is None or wr is None):
        raise ValueError("pm_deg is required unless both a and wr are given")
    if pm_deg is not None:
        pm_deg = V.real_scalar("pm_deg", pm_deg, low=0.0, high=180.0)
        if a is not None and wr is not None:
            raise ValueError("give pm_deg with at most one of a and wr (the other is solved for the margin)")

    # phase of everything but D and CgLp at wc, continuous in frequency from the plant's
    # low-frequency asymptote (not modulo 360 deg: a delay's lag grows without bound)
    phi_pi = -float(np.degrees(np.arctan(1.0 / wi_factor)))
    phi_p = float(_plant_phase_deg(P, [wc])[0])
    if pm_deg is not None:
        need = -180.0 + pm_deg - phi_p - phi_pi   # lead needed at wc
        lead = _Request(P, fc, pm_deg, g, share, a, wr, wi_factor, wf / wc, phi_p, phi_pi, need, order)
        lo, hi = lead.reach()
        if not lo <= need <= hi:
            raise ValueError(lead.refusal())
        if a is None and wr is None:
            phi_c = share * need
            phi_d = need - phi_c
        elif a is not None:
            phi_d = 2 * np.degrees(np.arctan(a)) - 90.0
            phi_c = need - phi_d
        else:
            phi_c = cglp_phase_deg(wc, wr, wf, g)
            phi_d = need - phi_c
        if a is None:
            a = _a_for_phase(phi_d)
        if wr is None:
            wr = _wr_for_phase(wc, wf, g, phi_c)
    wra = cglp_unity_gain_wr_alpha(wc, wr, wf, g)
    wd, wt = wc / a, wc * a
    unit = cglp_pid(1.0, wi, wd, wt, wra, wr, wf, g, order=order)
    K = float(1.0 / abs(sidf(unit, wc)[0] * P.at([wc])[0]))
    C = cglp_pid(K, wi, wd, wt, wra, wr, wf, g, order=order)
    m = loop_margins(P, C)
    params = {"K": K, "wc": wc, "wi": wi, "wd": wd, "wt": wt, "wr_alpha": wra, "wr": wr, "wf": wf, "gamma": g,
              "a": a, "order": order}
    split = {"D": float(2 * np.degrees(np.arctan(a)) - 90.0), "CgLp": cglp_phase_deg(wc, wr, wf, g)}
    req = {"fc_hz": fc, "pm_deg": pm_deg, "gamma": g, "cglp_share": share, "wi_factor": wi_factor,
           "wf_factor": wf_factor}
    poles = None if P.measured else np.linalg.eigvals(closed_loop_matrix(P.block, C)[0])
    notes = () if not P.measured else (
        f"plant from measured data: P(j wc) and its phase interpolated between the data's samples (estimated "
        f"relative error {float(P.rel_error([wc])[0]):.2g} at fc); {P.summary()}",
        "not checked: the base-linear closed loop's poles and the Nyquist count (they need a model of the plant: "
        "clegg.fit_tf)")
    result = DesignResult(C, params, req, m, split, poles, tuple(_misses(m, poles, fc, pm_deg)), notes)
    if not result.met:
        msg = (f"design_cglp_pid: the design for fc_hz = {fc:g} Hz" + (f", pm_deg = {pm_deg:g}" if pm_deg else "")
               + " misses its request: " + "; ".join(result.problems))
        obstacles = _obstacles(P, wc, near=True) if pm_deg is not None and not _searching() else []
        if obstacles:    # name what in the plant stands in the way, and a change that works
            msg += (". In the plant at fc: " + "; ".join(o[1] for o in obstacles) + ". "
                    + lead.remedy(obstacles, phase_note=False).rstrip("."))
        if on_miss == "raise":
            raise DesignError(msg + " (on_miss='warn' returns the design flagged instead)", result)
        warnings.warn(msg, DesignWarning, stacklevel=2)
    return result


def _check_reach(P, fc, wi, wf):
    """Refuse a crossover too far from the plant's dynamics (before any computation); for measured
    data, a crossover outside the data."""
    P = plant_response(P)
    if P.measured:
        lo, hi = P.band
        if not lo <= 2 * np.pi * fc <= hi:
            raise ValueError(f"fc_hz = {fc:g} Hz lies outside the plant's measured data ({lo / (2 * np.pi):.4g} .. "
                             f"{hi / (2 * np.pi):.4g} Hz): the design needs P(j wc) from the data (fc_hz is in Hz)")
        return
    wn = np.abs(break_frequencies(*P.block.abcd()))
    wn = wn[wn > ORIGIN_RTOL * max(float(np.max(wn, initial=0.0)), 1.0)]
    if wn.size == 0:
        return
    lo, hi = float(np.min(wn)), float(np.max(wn))
    span = max(np.log10(wf / hi), np.log10(lo / wi))
    if span > MAX_DECADES_FROM_PLANT:
        side = "above" if wf / hi > lo / wi else "below"
        raise ValueError(f"fc_hz = {fc:g} Hz puts the controller (wi .. wf = {wi:.3g} .. {wf:.3g} rad/s) "
                         f"{span:.1f} decades {side} the plant's dynamics (poles and zeros at {lo:.3g} .. {hi:.3g} "
                         f"rad/s); at most {MAX_DECADES_FROM_PLANT:g} decades are supported. "
                         "fc_hz is in Hz: choose a crossover nearer the plant's dynamics")


def _misses(m, poles, fc, pm_deg):
    """What a design fails to achieve, one sentence per problem."""
    out = []
    if abs(m.fc_hz - fc) > FC_RTOL * fc:
        hz = ", ".join(f"{w / (2 * np.pi):.4g}" for w in m.crossovers)
        out.append(f"the SIDF loop first crosses 0 dB at {m.fc_hz:.4g} Hz, not at {fc:g} Hz (crossovers at {hz} Hz)")
    if pm_deg is not None and abs(m.pm_deg - pm_deg) > PM_TOL_DEG:
        out.append(f"phase margin {m.pm_deg:.2f} deg at {m.fc_hz:.4g} Hz, {pm_deg:g} deg requested")
    bad = m.pms_deg <= 0
    if np.any(bad):
        out.append("phase margin <= 0 at " + ", ".join(f"{w / (2 * np.pi):.4g} Hz ({p:.1f} deg)"
                                                      for w, p in zip(m.crossovers[bad], m.pms_deg[bad])))
    if m.nyquist_stable is not None and not m.nyquist_stable:
        gms = ", ".join(f"{20 * np.log10(g):.2f} dB at {w / (2 * np.pi):.4g} Hz" + (" (binding)" if w == m.w_gm else "")
                        for w, g in zip(m.phase_crossovers, m.gms))
        out.append(f"the SIDF loop is unstable by the Nyquist criterion ({-m.encirclements:+d} clockwise "
                   f"encirclements of -1, {m.rhp_poles} open-loop poles in the right half-plane); "
                   f"gain margins {gms}")
    unstable = poles[poles.real >= 0] if poles is not None else np.zeros(0)
    if unstable.size:
        out.append("base-linear closed loop unstable: poles at " +
                   ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in unstable[:4]) + " rad/s")
    return out


def _wr_lowest(wc, wf, gamma):
    """The lowest reset corner ``wr`` (rad/s, from ``wc / WR_SPAN``) at which some ``wr_alpha``
    gives the CgLp unit SIDF gain at ``wc``.

    For ``gamma > -1`` that is ``wc / WR_SPAN``. With ``gamma = -1`` the first-order reset
    element's SIDF gain never falls below ``8/pi^2`` (its state is flipped, not emptied, at each
    reset), so the lead's own gain at ``wc`` must stay below ``pi^2/8``: ``wr`` above about
    ``1.4 wc``. Raises ``ValueError`` when no ``wr < wf`` allows unit gain.
    """
    def h(x):   # log of the smallest gain within the wr_alpha search window
        return np.log(abs(sidf(cglp(x / WR_ALPHA_SPAN, x, wf, gamma), wc)[0]))
    lo, hi = wc / WR_SPAN, wf * (1 - 1e-6)
    if h(lo) < 0:
        return lo
    if not h(hi) < 0:
        raise ValueError(f"no CgLp with gamma = {gamma:g} and wf = {wf:g} rad/s has unit SIDF gain at wc = "
                         f"{wc:g} rad/s: its reset element's SIDF gain stays above 1/|lead(j wc)|; "
                         "raise gamma above -1 or wf_factor")
    return float(scipy.optimize.brentq(h, lo, hi, xtol=WR_XTOL * wc)) * (1 + 1e-6)


def cglp_max_lead_deg(wc, wf, gamma):
    """The most phase lead (deg) a unit-gain CgLp gives at ``wc``: at its lowest ``wr``.

    Parameters
    ----------
    wc, wf : float
        Crossover and the lead's pole, rad/s.
    gamma : float
        Reset coefficient in [-1, 1).

    Returns
    -------
    float
        Degrees; for ``wf = 10 wc``: 46.1 (gamma = 0), 81.9 (-0.9), 30.3 (-1, where the CgLp
        needs ``wr`` above about 1.4 wc to keep unit gain).
    """
    return cglp_phase_deg(wc, _wr_lowest(wc, wf, gamma), wf, gamma)


def _wr_for_phase(wc, wf, gamma, phi_deg):
    """Reset corner ``wr`` whose unit-gain CgLp gives ``phi_deg`` of lead at ``wc``."""
    if phi_deg < 0:
        raise ValueError(f"the CgLp would need {phi_deg:.2f} deg of lead; choose a smaller D share")
    # the lead (s/wr + 1)/(s/wf + 1) needs wr < wf; the CgLp's lead at wc falls as wr grows
    lo, hi = _wr_lowest(wc, wf, gamma), wf * (1 - 1e-6)   # wr < wf strictly
    f_lo = cglp_phase_deg(wc, lo, wf, gamma) - phi_deg
    if f_lo < 0:
        raise ValueError(f"a CgLp with gamma = {gamma:g} and wf = {wf:g} rad/s gives at most "
                         f"{f_lo + phi_deg:.1f} deg at wc, {phi_deg:.1f} deg requested")
    return float(scipy.optimize.brentq(lambda x: cglp_phase_deg(wc, x, wf, gamma) - phi_deg, lo, hi,
                                       xtol=WR_XTOL * wc))


def _plant_phase_deg(P, omega):
    """Phase of ``P(j omega)`` in degrees, continuous in frequency from its low-frequency
    asymptote ``-n 90`` deg (``n``: integrators), so a delay or an RHP zero shows its whole lag.
    For measured data (``P`` a ``MeasuredResponse``): the data's phase unwrapped from their lowest
    frequency, there put on the ``-n 90`` deg line nearest it (``n`` from the slope of ``|P|`` over
    the first two samples), interpolated linearly in ``log w``; NaN outside the data."""
    omega = np.atleast_1d(np.asarray(omega, float))
    P = plant_response(P)
    if P.measured:
        ph = np.unwrap(np.angle(P.response))
        n = np.round(-np.log(abs(P.response[1]) / abs(P.response[0])) / np.log(P.omega[1] / P.omega[0]))
        ph += 2 * np.pi * np.round((-n * np.pi / 2 - ph[0]) / (2 * np.pi))
        inside = P.covers(omega)
        x = np.log(np.clip(omega, *P.band))
        return np.where(inside, np.degrees(np.interp(x, np.log(P.omega), ph)), np.nan)
    A, B, C, D = P.block.abcd()
    roots = break_frequencies(A, B, C, D)
    w0 = frequency_grid(roots)
    grid = np.union1d(frequency_grid(roots, min(w0[0], omega.min() / 100), max(w0[-1], omega.max())), omega)
    H = freqresp(A, B, C, D, grid)
    ph = np.unwrap(np.angle(H))
    n = np.round(-np.log(abs(H[1]) / abs(H[0])) / np.log(grid[1] / grid[0]))
    ph += 2 * np.pi * np.round((-n * np.pi / 2 - ph[0]) / (2 * np.pi))
    return np.degrees(ph[np.searchsorted(grid, omega)])


#: Poles or zeros with damping ratio below this are named as a resonance when ``fc`` lies where
#: their phase swings: more than ``SWING_EDGE_DEG`` from both its asymptotes (0 and 180 deg).
RESONANCE_ZETA = 0.3
SWING_EDGE_DEG = 10.0
#: A design that misses its request names a lightly damped resonance within this factor of fc.
NEAR_FACTOR = 2.0
#: An RHP zero whose mirror image ``-conj(z)`` is a pole within this relative distance is part of
#: an all-pass factor: a delay (e.g. ``control.pade``), named as such.
MIRROR_RTOL = 1e-6


def _poles_zeros(P):
    """Poles and finite zeros of ``P``; the zeros from the Rosenbrock pencil balanced first (a
    companion realisation with entries of 1e10 otherwise moves them by percents)."""
    A, B, C, D = abcd(P)
    n = A.shape[0]
    if n == 0:
        return np.zeros(0, complex), np.zeros(0, complex)
    R = np.block([[A, B], [C, D]])
    t = np.diag(scipy.linalg.matrix_balance(R, permute=False, separate=False)[1])
    E = np.zeros_like(R)
    E[:n, :n] = np.eye(n)                 # a diagonal similarity leaves E as it is
    z = scipy.linalg.eigvals(R * (t[None, :] / t[:, None]), E)
    return np.linalg.eigvals(A), z[np.isfinite(z) & (np.abs(z) < INFINITE_ZERO)]


def _swing_band(wn, zeta):
    """Frequencies (rad/s) where a second-order factor's phase is ``SWING_EDGE_DEG`` from 0 and
    from 180 deg."""
    t = np.tan(np.radians(SWING_EDGE_DEG))
    return wn * (-zeta + np.hypot(zeta, t)) / t, wn * (zeta + np.hypot(zeta, t)) / t


def _rhp_lag_deg(z, w):
    """Phase lag (deg, >= 0) at ``w`` of the factor ``(1 - s/z)`` of an RHP zero ``z``, from 0 at dc."""
    return float(np.degrees(np.arctan((w - z.imag) / z.real) + np.arctan(z.imag / z.real)))


def _obstacles(P, wc, near=False):
    """What in the plant costs phase at ``wc``: a delay (all-pass part), RHP zeros, a resonance
    whose phase swings at ``wc`` (``near``: or that lies within a factor ``NEAR_FACTOR`` of it);
    a list of ``(kind, sentence, swing band in rad/s or None)``; none for measured data (they show
    no poles or zeros)."""
    P = plant_response(P)
    if P.measured:
        return []
    poles, zeros = _poles_zeros(P.block)
    hz = 2 * np.pi
    out = []
    rhp = zeros[zeros.real > ORIGIN_RTOL * np.maximum(np.abs(zeros), 1.0)]
    mirrored = np.array([np.min(np.abs(poles + np.conj(z)), initial=np.inf) < MIRROR_RTOL * abs(z) for z in rhp],
                        bool)
    if np.any(mirrored):
        zs = rhp[mirrored]
        tau = float(np.sum(2 * (1 / zs).real))
        lag = sum(2 * _rhp_lag_deg(z, wc) for z in zs)
        zeros_ = f"{zs.size} RHP zeros" if zs.size > 1 else "an RHP zero"
        out.append(("delay", f"a delay of {1e3 * tau:.4g} ms (an all-pass factor, {zeros_} mirrored by "
                             f"{'poles' if zs.size > 1 else 'a pole'}) costs {lag:.1f} deg at {wc / hz:.4g} Hz", None))
    for z in rhp[~mirrored]:
        if z.imag < 0:
            continue
        pair = z.imag > 0
        lag = _rhp_lag_deg(z, wc) + (_rhp_lag_deg(np.conj(z), wc) if pair else 0.0)
        what = (f"a pair of RHP zeros at {abs(z) / hz:.4g} Hz" if pair else f"an RHP zero at {z.real / hz:.4g} Hz "
                f"({z.real:.4g} rad/s)")
        out.append(("RHP zero", f"{what} costs {lag:.1f} deg at {wc / hz:.4g} Hz", None))
    for kind, roots in (("resonance", poles), ("anti-resonance", zeros)):
        for r in roots[(roots.imag > 0) & (roots.real < 0)]:
            wn, zeta = abs(r), -r.real / abs(r)
            lo, hi = _swing_band(wn, zeta)
            if zeta >= RESONANCE_ZETA:
                continue
            article = "an" if kind[0] == "a" else "a"
            if lo < wc < hi:
                turn = float(np.degrees(np.arctan2(2 * zeta * wc / wn, 1 - (wc / wn) ** 2)))
                out.append((kind, f"{article} {kind} at {wn / hz:.4g} Hz (zeta {zeta:.3g}) at fc: its phase swings "
                                  f"by 180 deg between {lo / hz:.4g} and {hi / hz:.4g} Hz and is {turn:.1f} deg into "
                                  f"the swing at {wc / hz:.4g} Hz", (lo, hi)))
            elif near and wc / NEAR_FACTOR < wn < wc * NEAR_FACTOR:
                out.append((kind, f"{article} {kind} at {wn / hz:.4g} Hz (zeta {zeta:.3g}) near fc, where "
                                  f"|P| {'peaks' if kind == 'resonance' else 'dips'} by "
                                  f"{20 * np.log10(1 / (2 * zeta)):.1f} dB", (lo, hi)))
    return out


class _Request:
    """The lead a request needs at ``wc`` against what D and the CgLp can give, and what to say
    when it is out of reach."""

    def __init__(self, P, fc, pm_deg, gamma, share, a, wr, wi_factor, wf_ratio, phi_p, phi_pi, need, order):
        self.order = order
        self.P, self.fc, self.pm, self.gamma, self.share, self.a, self.wr = P, fc, pm_deg, gamma, share, a, wr
        self.wi_factor, self.wf_ratio, self.phi_p, self.phi_pi, self.need = wi_factor, wf_ratio, phi_p, phi_pi, need
        self.wc = 2 * np.pi * fc
        self.cmax = cglp_max_lead_deg(self.wc, wf_ratio * self.wc, gamma)

    def reach(self):
        """``(lo, hi)``: the lead (deg) D and the CgLp give together at wc in this request's split.
        D gives less than 90 deg; ``hi`` is the limit, reached only as ``a`` grows without bound."""
        if self.a is not None:
            d = 2 * np.degrees(np.arctan(self.a)) - 90.0
            return d, d + self.cmax
        if self.wr is not None:
            c = cglp_phase_deg(self.wc, self.wr, self.wf_ratio * self.wc, self.gamma)
            return c, c + 90.0
        if self.share == 0:
            return 0.0, 90.0
        if self.share == 1:
            return 0.0, self.cmax
        return 0.0, min(self.cmax / self.share, 90.0 / (1 - self.share))

    def _split(self):
        g = f"gamma = {self.gamma:g}, wf = {self.wf_ratio:g} wc"
        if self.a is not None:
            return f"D (a = {self.a:g}) and the CgLp (at most {self.cmax:.1f} deg with {g})"
        if self.wr is not None:
            return f"the CgLp (wr = {self.wr:g} rad/s) and D (below 90 deg)"
        return (f"D (below 90 deg) and the CgLp (at most {self.cmax:.1f} deg with {g}) with "
                f"cglp_share = {self.share:g}")

    def _feasible_fc(self, bands=()):
        """The nearest crossovers (Hz) below and above fc at which the same request's lead is in
        reach, outside the resonances' swing ``bands`` (rad/s); None where there is none within
        three decades below and one above (on a grid of 200 points per decade)."""
        lo, hi = self.reach()
        f = self.fc * np.logspace(-3, 1, 801)
        need = -180.0 + self.pm - _plant_phase_deg(self.P, 2 * np.pi * f) - self.phi_pi
        ok = (need >= lo) & (need <= hi)
        for b0, b1 in bands:
            ok &= ~((2 * np.pi * f > b0) & (2 * np.pi * f < b1))
        below, above = f[(f < self.fc) & ok], f[(f > self.fc) & ok]
        return (float(below[-1]) if below.size else None), (float(above[0]) if above.size else None)

    def meets(self, **change):
        """Whether the request with ``change`` (fc, pm, share) gives a design that meets it."""
        if _searching():            # a remedy is only looked for by the outermost request
            return False
        fc, pm, share = change.get("fc", self.fc), change.get("pm", self.pm), change.get("share", self.share)
        a = change.get("a", self.a)
        _SEARCH.active = True
        try:
            with warnings.catch_warnings():
                warnings.simplefilter("ignore", DesignWarning)
                split = {"a": a, "wr": self.wr} if a is not None or self.wr is not None else {"cglp_share": share}
                return design_cglp_pid(self.P, fc, pm, self.gamma, **split,
                                       wi_factor=self.wi_factor, wf_factor=self.wf_ratio, order=self.order,
                                       on_miss="warn").met
        except ValueError:
            return False
        finally:
            _SEARCH.active = False

    def _highest_fc_below(self, start):
        """The highest crossover (Hz) at or below ``start`` whose design meets the request: ``start``
        itself, else halving until one does (``REMEDY_HALVINGS`` times at most), then bisecting
        (``REMEDY_BISECTIONS`` times, in log f) towards the last that does not; None if none does."""
        bad, f = None, start
        for _ in range(REMEDY_HALVINGS + 1):
            if self.meets(fc=f):
                break
            bad, f = f, f / 2
        else:
            return None
        if bad is None:
            return f
        for _ in range(REMEDY_BISECTIONS):
            mid = np.sqrt(f * bad)
            if self.meets(fc=mid):
                f = mid
            else:
                bad = mid
        return f

    def refusal(self):
        lo, hi = self.reach()
        need, fc = self.need, self.fc
        head = (f"design_cglp_pid: at fc_hz = {fc:g} Hz the plant gives {self.phi_p:.1f} deg and the PI "
                f"{self.phi_pi:.1f} deg; a phase margin of {self.pm:g} deg needs {-180 + self.pm:.1f} deg, so "
                f"{need:.1f} deg of lead")
        checked = " (checked: that design meets its request)"
        if need < lo:
            below, above = self._feasible_fc()
            spare = 180.0 + self.phi_p + self.phi_pi + lo
            least = f" (at least {lo:.1f} deg here)" if lo > 0 else ""
            msg = (head + f": the plant already has {lo - need:.1f} deg of phase to spare (with the PI alone the "
                   f"phase margin would be {180.0 + self.phi_p + self.phi_pi:.1f} deg), and {self._split()} add "
                   f"only lead{least}. The loop needs lag, not lead. Remedy: ")
            remedies = []
            if spare < 180.0 and self.meets(pm=min(spare + 0.5, 180.0)):
                remedies.append(f"request pm_deg >= {spare:.1f} (what the plant{', D' if lo > 0 else ''} and the PI "
                                "give)" + checked)
            if above is not None and self.meets(fc=above):
                remedies.append(f"a crossover where the plant lags more, fc_hz >= {above:.4g} Hz" + checked)
            remedies.append("add the lag outside this design (a CgLp-PID adds only lead)")
            return msg + "; or ".join(remedies) + "."
        obstacles = _obstacles(self.P, self.wc)
        msg = head + f", more than {self._split()} can give ({hi:.1f} deg). "
        if obstacles:
            msg += "The obstacle: " + "; ".join(o[1] for o in obstacles) + ". "
        elif self.a is None and self.wr is None and need < 90.0 + self.cmax:
            part = (f"the CgLp's share, {self.share * need:.1f} deg, is more than it gives"
                    if self.share * need > self.cmax else
                    f"D's share, {(1 - self.share) * need:.1f} deg, is not below 90 deg")
            msg += f"The obstacle: the split: {part}. "
        elif self.a is not None and need - lo > self.cmax and need - self.cmax < 90.0:
            msg += (f"The obstacle: the split: with a = {self.a:g} D gives {lo:.1f} deg, and the CgLp would need "
                    f"{need - lo:.1f} deg. ")
        elif self.wr is not None and need - lo >= 90.0 and need - 90.0 < self.cmax:
            msg += (f"The obstacle: the split: with wr = {self.wr:g} rad/s the CgLp gives {lo:.1f} deg, and D "
                    f"would need {need - lo:.1f} deg (below 90 deg): a lower wr gives more. ")
        else:
            msg += f"The obstacle: the plant's own phase lag at {fc:g} Hz. "
        return msg + self.remedy(obstacles)

    def remedy(self, obstacles, phase_note=True):
        """``"Remedy: ..."``: changes of the request whose designs meet it (each one checked);
        ``phase_note``: say where the lead alone would allow a higher crossover."""
        lo, hi = self.reach()
        need, fc = self.need, self.fc
        checked = " (checked: that design meets its request)"
        below, above = self._feasible_fc([o[2] for o in obstacles if o[2] is not None])
        below = min(below, fc / 1.5) if below is not None and below >= fc else below
        remedies = []
        if below is not None:
            f = self._highest_fc_below(below)
            if f is not None:
                remedies.append(f"lower fc_hz to at most {f:.3g} Hz" + checked
                                + (f"; the lead alone would allow {below:.3g} Hz, the base-linear loop and the "
                                   "margins do not" if phase_note and f < 0.99 * below else ""))
        if above is not None and self.meets(fc=above):
            remedies.append(f"raise fc_hz to {above:.4g} Hz" + checked)
        pm_max = min(self.pm, self.pm - (need - hi))
        if pm_max > 1 and self.meets(pm=pm_max - 1):
            remedies.append(f"lower pm_deg to {pm_max - 1:.1f}" + checked)
        if self.a is None and self.wr is None and 0 < need < 90.0 + self.cmax and not lo <= need <= hi:
            s_lo, s_hi = max(0.0, 1.0 - 90.0 / need), min(1.0, self.cmax / need)
            if s_hi - s_lo > 0.01 and self.meets(share=0.5 * (s_lo + s_hi)):
                remedies.append(f"cglp_share = {0.5 * (s_lo + s_hi):.2f}" + checked)
        if self.a is not None and not lo <= need <= hi and lo < need < 90.0 + self.cmax:
            a_new = float(np.tan(np.radians(max(need - self.cmax + 1.0, 0.0) + 90.0) / 2.0))
            if self.meets(a=a_new):
                remedies.append(f"a = {a_new:.3g}" + checked)
        if not remedies:
            remedies.append(f"no crossover from {fc:g} Hz down to {fc / 2 ** REMEDY_HALVINGS:.3g} Hz gives a design "
                            "that meets the request: this plant needs more than a CgLp-PID"
                            + (" (e.g. a notch for the resonance)" if any(o[0] == "resonance" for o in obstacles)
                               else ""))
        return "Remedy: " + "; or ".join(remedies) + "."


#: A refusal's remedy is checked by designing at it: ``fc_hz`` is halved at most this many times
#: from the highest crossover the phase allows, then bisected this many times (to 2 % in f).
REMEDY_HALVINGS = 10
REMEDY_BISECTIONS = 5
_SEARCH = threading.local()


def _searching():
    return getattr(_SEARCH, "active", False)
