"""Build the loop and the study options from a validated study dict."""
from __future__ import annotations

import control
import numpy as np

from ..controller import ResetController, cglp_pid
from ..elements import ResetElement
from ..loop import Loop
from ..sensor import Noise, Quantizer, Sensor
from .schema import CGLP_KEYS, StudyFileError, _list, _num


def build(d):
    """Return ``(loop, study options)`` for a validated study dict."""
    pl = d["plant"]
    try:
        if "num" in pl or "den" in pl:
            plant = control.tf(_list(pl, "num", "plant"), _list(pl, "den", "plant"))
        elif "A" in pl:
            plant = control.ss(pl["A"], pl["B"], pl["C"], 0)
        else:
            raise StudyFileError("plant: give num and den, or A, B and C")
    except StudyFileError:
        raise
    except Exception as exc:
        raise StudyFileError(f"plant: {exc}") from None
    c = d["controller"]
    typ = c.get("type", "cglp_pid")
    try:
        if typ == "cglp_pid":
            ctrl = cglp_pid(*(_num(c, k, "controller") for k in CGLP_KEYS), order=c.get("order", "cglp-first"))
        elif typ == "design":
            from ..design import design_cglp_pid
            opts = {}
            for k in ("cglp_share", "a", "wr", "wf", "wi_factor", "wf_factor"):
                if k in c:
                    opts[k] = _num(c, k, "controller", positive=k != "cglp_share", nonneg=True)
            if "order" in c:
                opts["order"] = c["order"]
            pm = _num(c, "pm_deg", "controller") if "pm_deg" in c else None
            ctrl = design_cglp_pid(plant, _num(c, "fc_hz", "controller", positive=True), pm,
                                   _num(c, "gamma", "controller", default=0.0),
                                   **opts).controller
        elif typ == "matrices":
            for k in ("A", "B", "C", "D", "A_rho"):
                if k not in c:
                    raise StudyFileError(f"controller.{k}: missing (required for type 'matrices')")
            ctrl = ResetController(ResetElement(c["A"], c["B"], c["C"], c["D"], c["A_rho"], "user"))
        else:
            raise StudyFileError(f"controller.type: must be 'cglp_pid', 'design' or 'matrices', got {typ!r}")
    except StudyFileError:
        raise
    except (ValueError, TypeError) as exc:
        raise StudyFileError(f"controller: {exc}") from None
    s = d.get("sensor", {})
    if not isinstance(s, dict):
        raise StudyFileError("sensor: must be a table")
    q = None
    if "q" in s:
        q = Quantizer(q=_num(s, "q", "sensor", nonneg=True))
    elif "range" in s or "bits" in s:
        q = Quantizer(range=_num(s, "range", "sensor", positive=True), bits=_num(s, "bits", "sensor", integer=True))
        if q.bits < 1:
            raise StudyFileError(f"sensor.bits: must be >= 1, got {q.bits}")
    noise = None
    if "noise" in s:
        if s["noise"] not in ("gaussian", "uniform"):
            raise StudyFileError(f"sensor.noise: must be 'gaussian' or 'uniform', got {s['noise']!r}")
        noise = Noise(s["noise"], _num(s, "noise_level", "sensor", nonneg=True),
                      _num(s, "seed", "sensor", nonneg=True, integer=True, default=0))
    sim = d["simulation"]
    fs = _num(sim, "fs", "simulation", positive=True)
    try:
        loop = Loop(plant, ctrl, fs, Sensor(q, noise), reset_coordinates=sim.get("reset_coordinates", "tustin"),
                    delay=sim.get("delay", 0))
    except (ValueError, TypeError) as exc:
        raise StudyFileError(f"simulation: {exc}") from None
    st = d["study"]
    A = _num(st, "amplitude", "study", positive=True)
    fr = _list(st, "freqs_hz", "study", 3)
    if not (0 < fr[0] < fr[1] < fs / 2) or not isinstance(fr[2], int) or fr[2] < 1:
        raise StudyFileError(f"study.freqs_hz: must be [start, stop, n] with 0 < start < stop < fs/2 = {fs / 2:g} "
                             f"and n an integer >= 1, got {fr}")
    ks = st.get("tr_k", [0])
    if not isinstance(ks, list) or not ks or any(isinstance(k, bool) or not isinstance(k, (int, float)) or k < 0
                                                 for k in ks):
        raise StudyFileError(f"study.tr_k: must be a non-empty list of numbers >= 0, got {ks!r}")
    fc = _num(st, "tr_fc_hz", "study", positive=True) if "tr_fc_hz" in st else None
    freqs = np.logspace(np.log10(fr[0]), np.log10(fr[1]), fr[2])
    return loop, {"amplitude": A, "freqs_hz": freqs, "tr_k": [float(k) for k in ks],
                  "tr_fc_hz": None if fc is None else float(fc)}
