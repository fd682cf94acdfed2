"""Build the loop and the study options from a validated study dict (``schema.validate``).

The schema has checked kinds and ranges; what remains are the library's own checks (e.g. a
design request that cannot be met), which are reported as ``StudyFileError`` naming the section.
"""
from __future__ import annotations

import control
import numpy as np

from ..analysis.margins import loop_margins
from ..controller import ResetController, cglp_pid
from ..elements import ResetElement
from ..loop import Loop
from ..reset_law import make_law
from ..sensor import Noise, Quantizer, Sensor
from .schema import StudyFileError, show_value

CGLP_KEYS = ("K", "wi", "wd", "wt", "wr_alpha", "wr", "wf", "gamma")
DESIGN_OPTIONS = ("cglp_share", "a", "wr", "wf", "wi_factor", "wf_factor", "order")


def _first_line(exc):
    s = str(exc)
    return s.splitlines()[0] if s else type(exc).__name__


def _plant(pl):
    if "frf" in pl:
        from ..frf import load_frf
        try:
            return load_frf(pl["frf"], name=pl.get("frf_name"))
        except (ValueError, TypeError) as exc:
            raise StudyFileError(f"plant.frf: {_first_line(exc)}") from None
    try:
        if "num" in pl:
            return control.tf(pl["num"], pl["den"])
        return control.ss(pl["A"], pl["B"], pl["C"], 0)
    except (ValueError, TypeError, np.linalg.LinAlgError) as exc:
        raise StudyFileError(f"plant: {_first_line(exc)}") from None


def _controller(c, plant):
    typ = c["type"]
    try:
        if typ == "cglp_pid":
            return cglp_pid(*(c[k] for k in CGLP_KEYS), order=c["order"])
        if typ == "design":
            from ..design.cglp_pid import design_cglp_pid
            opts = {k: c[k] for k in DESIGN_OPTIONS if k in c}
            return design_cglp_pid(plant, c["fc_hz"], c.get("pm_deg"), c.get("gamma", 0.0), **opts).controller
        return ResetController(ResetElement(c["A"], c["B"], c["C"], c["D"], c["A_rho"], "user"))
    except (ValueError, TypeError, np.linalg.LinAlgError) as exc:
        raise StudyFileError(f"controller: {_first_line(exc)}") from None


def _sensor(s):
    q = None
    if "q" in s:
        q = Quantizer(q=s["q"], mode=s.get("mode", "round"))
    elif "full_scale" in s:
        q = Quantizer(full_scale=s["full_scale"], bits=s["bits"], mode=s.get("mode", "round"))
    noise = Noise(s["noise"], s["noise_level"], s["seed"]) if "noise" in s else None
    return Sensor(q, noise)


def build(d):
    """Return ``(loop, study options)`` for a validated study dict.

    The options are ``amplitude``, ``freqs_hz`` (log-spaced, Hz), ``tr_k`` and, if given,
    ``max_steps``, ``tr_fc_hz`` and ``uncertainty`` (the Monte Carlo options, ``_uncertainty``);
    none without ``[study]`` (a plant of measured data: the frequency-domain analyses only).
    """
    plant = _plant(d["plant"])
    ctrl = _controller(d["controller"], plant)
    c = d["controller"]
    if "shaping_num" in c:
        try:
            ctrl = ctrl.with_shaping(control.tf(c["shaping_num"], c["shaping_den"]))
        except (ValueError, TypeError, ZeroDivisionError) as exc:
            raise StudyFileError(f"controller.shaping_num: {_first_line(exc)}") from None
    sim = d["simulation"]
    law = make_law(c.get("reset_law", "zero_crossing"), c.get("reset_delta"))
    if law.kind == "sector" and ctrl.is_shaped:
        raise StudyFileError("controller.reset_law: \"sector\" needs the trigger to be R's input; the controller has "
                             "a reset-shaping filter (shaping_num, shaping_den): use another law or no shaping")
    try:
        loop = Loop(plant, ctrl, sim["fs"], _sensor(d["sensor"]), reset_coordinates=sim["reset_coordinates"],
                    delay=sim["delay"], reset_law=law)
    except (ValueError, TypeError) as exc:
        raise StudyFileError(f"simulation: {_first_line(exc)}") from None
    if "study" not in d:
        return loop, {}
    st = d["study"]
    start, stop, n = st["freqs_hz"]
    _check_points(loop, st)
    opts = {"amplitude": float(st["amplitude"]), "freqs_hz": np.logspace(np.log10(start), np.log10(stop), n),
            "tr_k": [float(k) for k in st["tr_k"]]}
    if "max_steps" in st:
        opts["max_steps"] = st["max_steps"]
    if "tr_fc_hz" in st:
        opts["tr_fc_hz"] = float(st["tr_fc_hz"])
    if "uncertainty" in d:
        opts["uncertainty"] = _uncertainty(d["uncertainty"], loop)
    return loop, opts


#: Frequencies a study file may ask for before they are estimated without being made.
_FEW_POINTS = 100_000


def _check_points(loop, st):
    """Refuse a frequency grid whose sweep cannot fit the work budget, before its frequencies are
    made (O(1) in the number of points): every point needs at least half the first round of the
    cheapest one (the highest frequency; the transient is the same for all, rounded to whole
    periods, and the lower frequencies' periods are longer)."""
    from ..simulation.sinusoid import DEFAULT_MAX_STEPS, SigmaPoint, estimate_steps, run_time
    start, stop, n = st["freqs_hz"]
    max_steps = st.get("max_steps", DEFAULT_MAX_STEPS)
    n_pts = n * len(st["tr_k"])
    if n <= _FEW_POINTS:  # cheap to make: the sweep's own estimate (the worst case) decides
        return
    cheapest = estimate_steps([SigmaPoint(loop, float(stop), float(st["amplitude"]))])[0] / 2
    least = n_pts * cheapest
    if least > max_steps:
        raise StudyFileError(
            f"study.freqs_hz: {n} frequencies x {len(st['tr_k'])} tr_k take at least {run_time(least)}, more "
            f"than study.max_steps = {max_steps:.3g} loop-steps allow; use fewer points or raise max_steps, "
            f"got {show_value(st['freqs_hz'])}")


#: ``[uncertainty]`` keys that are distributions or noise options of ``clegg.Uncertainty``.
_UNCERTAIN = ("gain", "mass", "resonance_hz", "damping", "q", "noise_level", "noise_seed", "noise_kind")


def _uncertainty(u, loop):
    """The Monte Carlo options of an ``[uncertainty]`` section: ``uncertainty`` (checked against the
    loop's plant form and sensor), ``n``, ``seed``, ``chunk`` and ``spec`` (a SpecMask or None)."""
    from ..scale.robustness import SpecMask
    from ..scale.uncertainty import Nominal, Uncertainty
    try:
        unc = Uncertainty.from_dict({k: u[k] for k in _UNCERTAIN if k in u})
        Nominal.of(loop, unc)
    except (ValueError, TypeError) as exc:
        msg = _first_line(exc)
        raise StudyFileError(msg if msg.startswith("uncertainty.") else f"uncertainty: {msg}") from None
    spec = SpecMask(tuple(u["spec_freqs_hz"]), tuple(u["spec_max_db"])) if "spec_freqs_hz" in u else None
    return {"uncertainty": unc, "n": u["n"], "seed": u["seed"], "chunk": u["chunk"], "spec": spec}


def margins(loop, study=None):
    """SIDF margins of a study's loop. A loop without a crossover is a study-file mistake: the
    message names the controller's gain key (``controller.K`` for a CgLp-PID). A loop whose reset
    law is not the zero crossing is refused naming ``controller.reset_law`` (the SIDF assumes it)."""
    if loop.reset_law.kind != "zero_crossing":
        raise StudyFileError(f"controller.reset_law: the SIDF margins and H_beta assume the zero-crossing reset law, "
                             f"not {loop.reset_law}; `clegg run` simulates the loop (S_sigma)")
    try:
        return loop_margins(loop)
    except ValueError as exc:
        msg = _first_line(exc).replace("loop_margins: ", "").replace("; widen omega", "")
        c = (study or {}).get("controller", {})
        where = "controller.K" if c.get("type") == "cglp_pid" else "controller"
        got = f", got K = {c['K']:g}" if "K" in c else ""
        raise StudyFileError(f"{where}: {msg}: check the controller gain against the plant{got}") from None
