"""User studies from a TOML (or JSON) file: ``clegg run STUDY.toml``.

::

    name = "my stage"
    [plant]                 # num/den, or A/B/C (strictly proper)
    num = [3.038e4]
    den = [1.0, 0.7413, 243.3]
    [controller]            # type "cglp_pid" (paper eq. 6), "design" or "matrices" (A, B, C, D, A_rho)
    type = "cglp_pid"
    K = 16.41
    wi = 94.25
    wd = 529.2
    wt = 1679.0
    wr_alpha = 697.6
    wr = 812.1
    wf = 9420.0
    gamma = 0.0
    # or: type = "design", fc_hz = 150.0, pm_deg = 40.0, gamma = 0.0, and optionally
    #     cglp_share, a, wr, wf, wi_factor, wf_factor, order (see clegg.design_cglp_pid)
    [sensor]                # q, or range + bits; optional noise
    q = 10e-9
    noise = "uniform"       # or "gaussian"
    noise_level = 700e-9
    seed = 1
    [simulation]
    fs = 10000.0
    reset_coordinates = "tustin"
    delay = 0
    [study]
    amplitude = 30e-6
    freqs_hz = [1.0, 1000.0, 40]   # start, stop, number of log-spaced points
    tr_k = [0, 2.5, 1.0]           # 0 = standard reset

Every problem is reported as one ``StudyFileError`` naming the key.
"""
from __future__ import annotations

import json
import tomllib
from pathlib import Path

import control
import numpy as np

from .. import __version__
from ..controller import ResetController, cglp_pid
from ..describing import df_validity
from ..elements import ResetElement
from ..loop import Loop
from ..sensor import Noise, Quantizer, Sensor

SECTIONS = {"name", "plant", "controller", "sensor", "simulation", "study"}
CGLP_KEYS = ("K", "wi", "wd", "wt", "wr_alpha", "wr", "wf", "gamma")


class StudyFileError(ValueError):
    """A study file problem: ``key: what is wrong``."""


def _num(d, key, where, *, positive=False, nonneg=False, default=None, integer=False):
    if key not in d:
        if default is not None:
            return default
        raise StudyFileError(f"{where}.{key}: missing (required)")
    v = d[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or (integer and not isinstance(v, int)):
        raise StudyFileError(f"{where}.{key}: must be a{'n integer' if integer else ' number'}, got {v!r}")
    if not np.isfinite(v) or (positive and v <= 0) or (nonneg and v < 0):
        raise StudyFileError(f"{where}.{key}: must be {'> 0' if positive else '>= 0' if nonneg else 'finite'}, got {v!r}")
    return v


def _list(d, key, where, n=None):
    v = d.get(key)
    if not isinstance(v, list) or not v or not all(isinstance(x, (int, float, list)) and not isinstance(x, bool)
                                                    for x in v):
        raise StudyFileError(f"{where}.{key}: must be a non-empty list of numbers, got {v!r}")
    if n is not None and len(v) != n:
        raise StudyFileError(f"{where}.{key}: must have {n} entries, got {len(v)}")
    return v


def load(path):
    """Read a study file (TOML or JSON) into a plain dict."""
    p = Path(path)
    if not p.is_file():
        raise StudyFileError(f"{path}: no such study file")
    try:
        if p.suffix == ".json":
            d = json.loads(p.read_text())
        else:
            d = tomllib.loads(p.read_text())
    except (tomllib.TOMLDecodeError, json.JSONDecodeError) as exc:
        raise StudyFileError(f"{path}: not valid {'JSON' if p.suffix == '.json' else 'TOML'}: {exc}") from None
    if isinstance(d, dict) and "study_file" in d:  # a run's settings.json
        d = d["study_file"]
    return validate(d)


def validate(d):
    if not isinstance(d, dict):
        raise StudyFileError("study: the file must hold a table of sections")
    unknown = set(d) - SECTIONS
    if unknown:
        raise StudyFileError(f"{sorted(unknown)[0]}: unknown section (allowed: {', '.join(sorted(SECTIONS))})")
    for sec in ("plant", "controller", "simulation", "study"):
        if not isinstance(d.get(sec), dict):
            raise StudyFileError(f"{sec}: missing section")
    build(d)  # every semantic check happens while building
    return d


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
    freqs = np.logspace(np.log10(fr[0]), np.log10(fr[1]), fr[2])
    return loop, {"amplitude": A, "freqs_hz": freqs, "tr_k": [float(k) for k in ks]}


def run_study(path, out, resume=False, jobs=None, quiet=False):
    """Run a study file into ``out``; returns ``(out, summary dict)``."""
    from ..plotting import plot_pseudo_sensitivity, save
    from ..metrics import PseudoSensitivity
    from ..stability import hbeta
    from ..sweeps import sweep
    d = load(path)
    loop, opt = build(d)
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    m = loop.margins()
    try:
        hb = hbeta(loop).to_dict() if loop.controller.realization().n_reset else None
    except ValueError as exc:
        hb = {"verdict": "undecided", "reason": str(exc)}
    res = sweep(loop, {"k": opt["tr_k"]}, opt["freqs_hz"], opt["amplitude"], out=out / "sweep", resume=resume,
                jobs=jobs, progress=not quiet)
    res.to_csv(out / "s_sigma.csv")
    curves = []
    for k in opt["tr_k"]:
        sel = res.select(k=k)
        lab = "standard reset" if k == 0 else f"TR - {k:g} fc"
        curves.append(PseudoSensitivity(opt["freqs_hz"], opt["amplitude"], 10 ** (sel.column("s_meas_db") / 20),
                                        10 ** (sel.column("s_true_db") / 20), sel.column("resets_per_period"),
                                        sel.column("converged"), sel.column("diverged"), sel.rows[0]["floor_db"],
                                        sel.column("t_ss"), df_validity(sel.rows[0]["rho"]),
                                        label=lab))
    save(plot_pseudo_sensitivity(curves, title=f"S_sigma: {d.get('name', Path(path).stem)}"), out / "s_sigma")
    summary = {"name": d.get("name", Path(path).stem), "margins": m.to_dict(), "hbeta": hb,
               "peaks_db": {c.label: c.peak_db for c in curves}}
    (out / "settings.json").write_text(json.dumps({"study_file": d, "clegg": __version__},
                                                  indent=2, default=float))
    (out / "summary.json").write_text(json.dumps(summary, indent=2, default=float))
    return out, summary
