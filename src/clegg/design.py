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

from dataclasses import dataclass, field

import warnings

import numpy as np
import scipy.optimize

from . import _validate as V
from .controller import cglp_pid, pid
from .describing import sidf
from .elements import cglp
from .lti import ORIGIN_RTOL, abcd, as_ss, break_frequencies, freqresp
from .margins import loop_margins
from .results import Result
from .stability import closed_loop_matrix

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
    whether the request is met and ``problems`` what is not, one sentence each.
    """

    controller: object
    params: dict
    requested: dict
    margins: object = field(repr=False)
    phase_split_deg: dict = field(default_factory=dict)
    closed_loop_poles: np.ndarray = field(default=None, repr=False)
    problems: tuple = ()

    @property
    def met(self):
        return not self.problems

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
                "problems": list(self.problems), "closed_loop_poles_re": poles.real.tolist(),
                "closed_loop_poles_im": poles.imag.tolist()}

    def plot(self, **kwargs):
        kwargs.setdefault("title", f"designed CgLp-PID: fc = {self.fc_hz:.2f} Hz, PM = {self.pm_deg:.2f} deg")
        return self.margins.plot(**kwargs)


def design_cglp_pid(plant, fc_hz, pm_deg=None, gamma=0.0, *, cglp_share=None, a=None, wr=None,
                    wi_factor=10.0, wf_factor=None, wf=None, order="cglp-first", on_miss="raise"):
    """Design a CgLp-PID for crossover ``fc_hz`` and phase margin ``pm_deg`` (SIDF-based).

    Parameters
    ----------
    plant : linear block
    fc_hz : float
        Crossover (bandwidth) in Hz.
    pm_deg : float, optional
        Phase margin in degrees. Needed unless both ``a`` and ``wr`` are given
        (then the margin is what they give, and is reported).
    gamma : float
        Reset coefficient of the CgLp, in [-1, 1).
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
    order : {"cglp-first", "pid-first"}
    on_miss : {"raise", "warn"}
        What to do with a design that misses its request. It misses when its SIDF
        loop first crosses 0 dB more than ``FC_RTOL`` (relative) away from ``fc_hz``,
        its phase margin is more than ``PM_TOL_DEG`` from ``pm_deg`` (or not positive
        at some crossover), its gain margin is not above 0 dB, or its base-linear
        closed loop has a pole with real part >= 0. ``"raise"`` (default): raise
        ``DesignError`` (a ``ValueError``; ``.result`` holds the design); ``"warn"``:
        return it with ``met=False`` and ``problems``, and warn (``DesignWarning``).

    Returns
    -------
    DesignResult

    Raises
    ------
    ValueError
        For an impossible request (e.g. ``fc_hz`` more than ``MAX_DECADES_FROM_PLANT``
        decades from the plant's dynamics, more lead than D and CgLp can give), and
        ``DesignError`` for a design that misses its request (``on_miss="raise"``).

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> d = clegg.design_cglp_pid(systems.stage_plant(), 150.0, 40.0)
    >>> d.met, round(d.fc_hz, 3), round(d.pm_deg, 3)
    (True, 150.0, 40.0)
    """
    P = as_ss(plant, "plant")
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

    # phase of everything but D and CgLp at wc
    base = freqresp(*abcd(P), [wc])[0] * freqresp(*abcd(as_ss(pid(1.0, wi, 1.0, 1.0), "pid")), [wc])[0]
    phi_base = float(np.degrees(np.angle(base)))
    if pm_deg is not None:
        need = (-180.0 + pm_deg - phi_base) % 360.0  # lead needed at wc, defined modulo 360 deg
        if need > 270.0:
            raise ValueError(f"the plant and PI alone give {360.0 - need:.2f} deg more than pm_deg = {pm_deg:g} "
                             f"at {fc:g} Hz: no lead is needed; lower pm_deg or use a PI")
        if need >= 180.0:
            raise ValueError(f"{need:.1f} deg of lead would be needed at {fc:g} Hz, more than D and a CgLp "
                             "can give; lower fc_hz or pm_deg")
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
    K = float(1.0 / abs(sidf(unit, wc)[0] * freqresp(*abcd(P), [wc])[0]))
    C = cglp_pid(K, wi, wd, wt, wra, wr, wf, g, order=order)
    m = loop_margins(P, C)
    params = {"K": K, "wc": wc, "wi": wi, "wd": wd, "wt": wt, "wr_alpha": wra, "wr": wr, "wf": wf, "gamma": g,
              "a": a, "order": order}
    split = {"D": float(2 * np.degrees(np.arctan(a)) - 90.0), "CgLp": cglp_phase_deg(wc, wr, wf, g)}
    req = {"fc_hz": fc, "pm_deg": pm_deg, "gamma": g, "cglp_share": share, "wi_factor": wi_factor,
           "wf_factor": wf_factor}
    poles = np.linalg.eigvals(closed_loop_matrix(P, C)[0])
    result = DesignResult(C, params, req, m, split, poles, tuple(_misses(m, poles, fc, pm_deg)))
    if not result.met:
        msg = (f"design_cglp_pid: the design for fc_hz = {fc:g} Hz" + (f", pm_deg = {pm_deg:g}" if pm_deg else "")
               + " misses its request: " + "; ".join(result.problems))
        if on_miss == "raise":
            raise DesignError(msg + " (on_miss='warn' returns the design flagged instead)", result)
        warnings.warn(msg, DesignWarning, stacklevel=2)
    return result


def _check_reach(P, fc, wi, wf):
    """Refuse a crossover too far from the plant's dynamics (before any computation)."""
    wn = np.abs(break_frequencies(*abcd(P)))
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
    if not m.gm > 1.0:
        out.append(f"gain margin {m.gm_db:.2f} dB at {m.w_gm / (2 * np.pi):.4g} Hz (must be > 0 dB)")
    unstable = poles[poles.real >= 0]
    if unstable.size:
        out.append("base-linear closed loop unstable: poles at " +
                   ", ".join(f"{p.real:.4g}{p.imag:+.4g}j" for p in unstable[:4]) + " rad/s")
    return out


def _wr_for_phase(wc, wf, gamma, phi_deg):
    """Reset corner ``wr`` whose unit-gain CgLp gives ``phi_deg`` of lead at ``wc``."""
    if phi_deg <= 0:
        raise ValueError(f"the CgLp would need {phi_deg:.2f} deg of lead; choose a smaller D share")
    # the lead (s/wr + 1)/(s/wf + 1) needs wr < wf; the CgLp's lead at wc falls as wr grows
    lo, hi = wc / WR_SPAN, wf * (1 - 1e-6)   # wr < wf strictly
    f_lo = cglp_phase_deg(wc, lo, wf, gamma) - phi_deg
    if f_lo < 0:
        raise ValueError(f"a CgLp with gamma = {gamma:g} and wf = {wf:g} rad/s gives at most "
                         f"{f_lo + phi_deg:.1f} deg at wc, {phi_deg:.1f} deg requested: lower cglp_share or gamma")
    return float(scipy.optimize.brentq(lambda x: cglp_phase_deg(wc, x, wf, gamma) - phi_deg, lo, hi,
                                       xtol=WR_XTOL * wc))
