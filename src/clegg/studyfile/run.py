"""``clegg run``: margins, H_beta and the S_sigma sweep of a study file, into a folder."""
from __future__ import annotations

import contextlib
import warnings
from pathlib import Path

import numpy as np

from ..fileio import ensure_folder, remove_stale_temps
from ..progress import Stages
from ..scale.store import StoreMismatch
from ..simulation import DivergenceWarning
from .build import build, margins
from .plot import MAX_CURVES, curves_from_sweep, plot_study
from .save import save_run
from .schema import StudyFileError, load

#: Which study-file keys a part of a sweep's manifest comes from (for the resume message).
STUDY_KEYS = {"plant": "[plant]", "controller": "[controller]", "sensor": "[sensor]", "fs": "simulation.fs",
              "reset_coordinates": "simulation.reset_coordinates", "delay": "simulation.delay",
              "time_regularization": "study.tr_k", "grid": "study.tr_k", "fc_hz": "[controller]",
              "freqs_hz": "study.freqs_hz", "amplitude": "study.amplitude", "options": "the analysis options",
              "uncertainty": "[uncertainty]", "n": "uncertainty.n", "seed": "uncertainty.seed",
              "chunk": "uncertainty.chunk"}


def run_study(path, out, resume=False, threads=None, workers=None, quiet=False, out_flag="out", executor=None):
    """Run a study file into the folder ``out``; returns ``(out, summary dict)``.

    The study file is checked before the folder is made; ``out_flag`` is how messages name the
    folder (the command line says ``--out``). With an ``[uncertainty]`` section a Monte Carlo run
    of each ``tr_k`` follows the sweep (``clegg.studyfile.robust``). ``executor`` (e.g. a Dask
    cluster's) runs the chunks of both instead of this process (``threads`` kernel threads) or
    ``workers`` worker processes.
    """
    from ..scale.executors import executor_for, owned
    ex = executor_for("run_study", threads, workers, executor)  # one for the sweep and the Monte Carlo runs
    d = load(path)
    loop, opt = build(d)
    out = ensure_folder(out, out_flag)
    with owned(ex, executor):
        return out, _run(path, d, loop, opt, out, resume, quiet, out_flag, ex)


def _run(path, d, loop, opt, out, resume, quiet, out_flag, executor):
    from ..analysis.stability import hbeta
    from ..scale.sweeps import sweep
    stage = Stages(quiet)
    remove_stale_temps(out)
    covered = loop.reset_law.kind == "zero_crossing"  # the SIDF and H_beta assume the zero crossing
    m = None
    if covered:
        with stage("SIDF margins"):
            m = margins(loop, d)
    if loop.measured_plant:
        return _run_measured(path, d, loop, m, out, stage)
    if "uncertainty" in opt:  # the long part's work budget, before anything runs
        from .robust import check_budget
        with _study_errors(out, out_flag):
            check_budget(loop, opt, out, resume)
    hb = {"verdict": "not covered", "reason": f"H_beta assumes the zero-crossing reset law, not {loop.reset_law}"}
    if covered:
        with stage("H_beta LMI"):
            try:
                hb = hbeta(loop).to_dict() if loop.controller.realization().n_reset else None
            except ValueError as exc:
                hb = {"verdict": "undecided", "reason": str(exc)}
    n_pts = len(opt["tr_k"]) * len(opt["freqs_hz"])
    with _study_errors(out, out_flag), stage(f"S_sigma sweep, {n_pts} points"), warnings.catch_warnings():
        warnings.simplefilter("ignore", DivergenceWarning)  # counted in the summary, reported by the caller
        extra = {k: opt[k] for k in ("max_steps",) if k in opt}
        res = sweep(loop, {"k": opt["tr_k"]}, opt["freqs_hz"], opt["amplitude"], out=out / "sweep",
                    resume=resume, executor=executor, progress=not quiet, fc_hz=opt.get("tr_fc_hz"), **extra)
    name = d.get("name", Path(path).stem)
    curves = curves_from_sweep(res, opt["tr_k"], opt["freqs_hz"], opt["amplitude"])
    with stage("figure"):
        drawn = plot_study(curves, opt["tr_k"], f"S_sigma: {name}", out / "s_sigma")
    if len(curves) > MAX_CURVES:
        stage.note(f"s_sigma.png: {drawn}")
    summary = {"name": name, "margins": None if m is None else m.to_dict(), "hbeta": hb, **peaks(curves),
               "figure": drawn}
    save_run(out, d, res, summary, loop)
    if "uncertainty" in opt:  # after the nominal results are written: the long part, resumable
        from .robust import run_monte_carlo
        with _study_errors(out, out_flag), warnings.catch_warnings():
            warnings.simplefilter("ignore", DivergenceWarning)  # counted in the summary
            mc = run_monte_carlo(loop, opt, out, stage, resume=resume, executor=executor, progress=not quiet,
                                 nominal_curves=curves)[1]
        summary["monte_carlo"] = mc
        summary["monte_carlo_diverged_samples"] = sum(round(v["diverged_fraction"] * v["n"]) for v in mc.values())
        save_run(out, d, res, summary, loop)
    return summary


def _run_measured(path, d, loop, m, out, stage):
    """The frequency-domain part of a study on measured plant data: margins and theta_N, into
    ``settings.json`` and ``summary.json`` (no S_sigma: it simulates, and needs a model)."""
    from .._version import __version__
    from ..analysis.stability import theta_n_test
    from ..fileio import write_json
    with stage("theta_N on the data"):
        try:
            tn = theta_n_test(loop).to_dict() if loop.controller.realization().n_reset == 1 else None
        except ValueError as exc:
            tn = {"verdict": "undecided", "reason": str(exc)}
    summary = {"name": d.get("name", Path(path).stem), "margins": None if m is None else m.to_dict(), "hbeta": None,
               "theta_n": tn,
               "plant_data": loop.plant.summary(), **peaks([])}
    write_json(out / "settings.json", {"study_file": d, "loop": loop.describe(), "clegg": __version__})
    write_json(out / "summary.json", summary)
    return summary


@contextlib.contextmanager
def _study_errors(out, out_flag):
    """A result folder of another study, or a refused work budget, as a study-file mistake."""
    try:
        yield
    except StoreMismatch as exc:
        keys = ", ".join(dict.fromkeys(STUDY_KEYS.get(k, k) for k in exc.differ))
        raise StudyFileError(f"{out_flag} {str(out)!r} holds a run of a different study ({keys} changed): "
                             f"choose another {out_flag}, or run without --resume to replace it") from None
    except ValueError as exc:
        if not str(exc).startswith("max_steps:"):
            raise
        raise StudyFileError(f"study.{exc}") from None  # the budget is a study-file key


def peaks(curves):
    """S_sigma peaks per curve, with the diverged points counted: a peak is over the points that
    did not diverge, and says so (``peaks_exclude_diverged``); ``null`` when every point diverged."""
    peak, at, n_div = {}, {}, {}
    for c in curves:
        ok = ~np.asarray(c.diverged, bool)
        s = np.where(ok, np.asarray(c.s_meas_db, float), np.nan)
        j = int(np.nanargmax(s)) if np.isfinite(s).any() else None
        peak[c.label] = None if j is None else float(s[j])
        at[c.label] = None if j is None else float(np.asarray(c.freqs_hz)[j])
        n_div[c.label] = int((~ok).sum())
    total = sum(n_div.values())
    return {"peaks_db": peak, "peak_freqs_hz": at, "diverged_points": n_div,
            "n_points": sum(len(c.freqs_hz) for c in curves), "n_diverged": total, "peaks_exclude_diverged": total > 0}


def summary_lines(summary):
    """What ``clegg run`` prints at the end: the S_sigma peak of each setting and, with a Monte
    Carlo run, each setting's median peak and the fraction of samples violating the spec mask."""
    lines = []
    for label, p in summary["peaks_db"].items():
        n_div = summary["diverged_points"][label]
        where = "every point diverged" if p is None else f"{p:.2f} dB at {summary['peak_freqs_hz'][label]:.4g} Hz"
        lines.append(f"  S_sigma peak, {label}: {where}" + (f" ({n_div} points diverged)" if n_div and p is not None
                                                           else ""))
    for label, mc in (summary.get("monte_carlo") or {}).items():
        text = f"  Monte Carlo, {label}: {mc['n']} samples, median peak {mc.get('peak_p50_db', float('nan')):.2f} dB"
        if mc.get("spec") is not None:
            text += f", {100 * mc['violation_fraction']:.3g} % violate the spec mask"
        if mc["diverged_fraction"]:
            text += f", {100 * mc['diverged_fraction']:.3g} % diverged"
        lines.append(text)
    return lines
