"""The ``[uncertainty]`` part of ``clegg run``: a Monte Carlo run for each ``tr_k`` of the study,
into ``OUT/monte_carlo/k_<k>/`` (resumable), with the percentile-band figure and two tables."""
from __future__ import annotations

from ..analysis.margins import loop_margins
from ..fileio import write_csv
from ..scale.robustness import estimate_mc_steps, monte_carlo, remaining_samples
from ..scale.sweeps import apply_setting
from ..simulation.sinusoid import DEFAULT_MAX_STEPS, run_time
from .plot import k_label
from .schema import StudyFileError


def _tr_fc(loop, opt):
    return opt.get("tr_fc_hz") or (loop_margins(loop.with_(arithmetic=None)).fc_hz if any(opt["tr_k"]) else None)


def check_budget(loop, opt, out, resume):
    """Refuse, before anything runs, a study whose Monte Carlo runs exceed the work budget
    (``study.max_steps``): each ``tr_k``'s worst case, estimated from its first samples (O(1) in
    ``uncertainty.n``), less the samples its folder already holds with ``resume``."""
    mo = opt["uncertainty"]
    f, A = opt["freqs_hz"], opt["amplitude"]
    fc = _tr_fc(loop, opt)
    max_steps = opt.get("max_steps", DEFAULT_MAX_STEPS)
    for k in opt["tr_k"]:
        lk = apply_setting(loop, "k", k, fc)
        todo = remaining_samples(lk, mo["uncertainty"], f, A, n=mo["n"], seed=mo["seed"], chunk=mo["chunk"],
                                 out=out / "monte_carlo" / f"k_{k:g}", resume=resume)
        if not todo:
            continue
        worst = estimate_mc_steps(lk, mo["uncertainty"], f, A, todo, mo["seed"])[1]
        if worst > max_steps:
            raise StudyFileError(
                f"uncertainty.n: the Monte Carlo run of {k_label(k)} may take {run_time(worst)} "
                f"({todo} samples x {len(f)} frequencies, every point running to its longest steady-state extension), "
                f"more than study.max_steps = {max_steps:.3g} loop-steps allow; "
                "lower uncertainty.n or raise study.max_steps "
                f"(got n = {mo['n']})")


def run_monte_carlo(loop, opt, out, stage, *, resume, executor, progress, nominal_curves=()):
    """Run the study's Monte Carlo (``opt["uncertainty"]``) for each ``tr_k``; returns
    ``(results, summary dict)`` and writes ``monte_carlo.csv`` (percentiles per frequency),
    ``monte_carlo_samples.csv`` (every sample, tidy), ``monte_carlo.png``/``.svg``."""
    mo = opt["uncertainty"]
    f, A = opt["freqs_hz"], opt["amplitude"]
    fc = _tr_fc(loop, opt)
    extra = {k: opt[k] for k in ("max_steps",) if k in opt}
    first, worst = (x * len(opt["tr_k"]) for x in estimate_mc_steps(loop, mo["uncertainty"], f, A, mo["n"], mo["seed"]))
    stage.note(f"Monte Carlo: {mo['n']} samples x {len(f)} frequencies x {len(opt['tr_k'])} settings: "
               f"{run_time(first)} in the first round, at most {run_time(worst)} if every point needs the longest "
               "steady-state extension")
    results = []
    for k in opt["tr_k"]:
        with stage(f"Monte Carlo, {k_label(k)}"):
            results.append(monte_carlo(apply_setting(loop, "k", k, fc), mo["uncertainty"], f, A, n=mo["n"],
                                       seed=mo["seed"], spec=mo["spec"], chunk=mo["chunk"],
                                       out=out / "monte_carlo" / f"k_{k:g}", resume=resume, executor=executor,
                                       progress=progress, label=k_label(k), **extra))
    table = [{"k": k, **r} for k, res in zip(opt["tr_k"], results) for r in res.rows()]
    write_csv(out / "monte_carlo.csv", table)
    write_csv(out / "monte_carlo_samples.csv", [{"k": k, **r} for k, res in zip(opt["tr_k"], results)
                                                for r in res.samples.rows()])
    from ..plotting import plot_monte_carlo, save
    with stage("Monte Carlo figure"):
        save(plot_monte_carlo(results, nominal=[c for c in nominal_curves if c.label in {r.label for r in results}]),
             out / "monte_carlo")
    return results, {r.label: r.summary() for r in results}
