"""The ``clegg`` command line. Thin: parses arguments and calls the library.

Exit codes: 0 success, 1 a run failed (e.g. a diverging simulation, or a file that could not
be written: disk full, permissions, read-only file system), 2 a usage or input mistake (one line
on stderr, no traceback).
"""
from __future__ import annotations

import argparse
import math
import signal
import sys
import threading
import warnings
from pathlib import Path

from .progress import notices_on_stderr


class UsageError(Exception):
    """A mistake of the user's: reported as one line, exit code 2."""


class _Parser(argparse.ArgumentParser):
    """argparse, with its errors on one line (the usage is in ``--help``)."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {message} (see {self.prog} --help)\n")


def _cmd_paper(args):
    from .fileio import ensure_folder
    from .paper.run import run_paper
    from .simulation.paths import kernel_policy
    old = kernel_policy("fast")   # many long sweeps of two loops: their fastest kernels pay
    try:
        out = run_paper(ensure_folder(args.out, "--out"), quick=args.quick, threads=args.threads, quiet=args.quiet)
    finally:
        kernel_policy(old)
    import json

    from .paper.common import verdict_counts
    print(f"clegg paper: {verdict_counts(json.loads((out / 'claims.json').read_text()))}; report: {out / 'index.html'}")
    print(out)
    return 0


def _cmd_run(args):
    # a StudyFileError is a ValueError: main() reports it as one line, exit code 2
    from .studyfile.study_file import run_study
    out = args.out or f"results/{Path(args.study).stem}"
    if args.fail_on_spec:  # before anything runs
        from .studyfile.study_file import load
        if "spec_freqs_hz" not in load(args.study).get("uncertainty", {}):
            raise UsageError(f"--fail-on-spec: {args.study} has no spec mask to check (give uncertainty.spec_freqs_hz "
                             "and uncertainty.spec_max_db in its [uncertainty] section)")
    if args.scheduler is None:
        out, summary = run_study(args.study, out, resume=args.resume, threads=args.threads, workers=args.workers,
                                 quiet=args.quiet, out_flag="--out")
    else:
        from .scale.cluster import dask_executor
        from .studyfile.study_file import build, load
        loop, _ = build(load(args.study))  # a bad study file is reported before connecting
        with dask_executor(args.scheduler, loop) as ex:
            out, summary = run_study(args.study, out, resume=args.resume, quiet=args.quiet, out_flag="--out",
                                     executor=ex)
    m = summary["margins"]
    if not args.quiet:
        from .studyfile.run import summary_lines
        sidf = ("SIDF margins: not covered by the reset law" if m is None else
                f"f_c = {m['fc_hz']:.2f} Hz, PM = {m['pm_deg']:.2f} deg")
        stab = (f"theta_N on the measured data: {(summary['theta_n'] or {}).get('verdict', 'n/a')}"
                if "theta_n" in summary else f"H_beta: {(summary['hbeta'] or {}).get('verdict', 'n/a')}")
        print(f"{summary['name']}: {sidf}; {stab}")
        for line in summary_lines(summary):
            print(line)
    print(out.resolve())
    if summary["n_diverged"]:
        print(f"clegg: failed: {summary['n_diverged']} of {summary['n_points']} points diverged (S_sigma NaN, "
              f"diverged=True in s_sigma.csv; peaks exclude them)", file=sys.stderr)
        return 1
    if summary.get("monte_carlo_diverged_samples"):
        print(f"clegg: failed: {summary['monte_carlo_diverged_samples']} Monte Carlo samples diverged (counted as "
              "+inf in monte_carlo.csv; diverged=True in monte_carlo_samples.csv)", file=sys.stderr)
        return 1
    if args.fail_on_spec:
        over = {k: v["violation_fraction"] for k, v in summary["monte_carlo"].items() if v["violation_fraction"]}
        if over:
            print("clegg: failed: the spec mask is violated: " + "; ".join(
                f"{k}: {100 * v:.3g} % of the samples" for k, v in over.items()), file=sys.stderr)
            return 1
    return 0


def _cmd_check(args):
    from . import systems
    from .analysis.margins import loop_margins
    from .analysis.stability import hbeta
    if args.loop in ("mass", "stage"):  # the continuous-time loops of the paper
        target = (getattr(systems, f"{args.loop}_plant")(), getattr(systems, f"{args.loop}_controller")())
    else:  # a study's loop as it runs: its hold and its sampled base-linear loop are checked too
        from .studyfile.study_file import build, load, margins
        study = load(args.loop)
        loop, _ = build(study)
        margins(loop, study)
        target = (loop,)
    name = args.loop
    m = loop_margins(*target)
    if getattr(target[0], "measured_plant", False):  # measured plant data: theta_N on them, no H_beta LMI
        from .analysis.stability import theta_n_test
        hb = theta_n_test(*target)
    else:
        hb = hbeta(*target)
    gm = (f"gain margin {m.gm_db:.2f} dB at {m.w_gm:.2f} rad/s (of {m.gms.size} phase crossovers, the one nearest "
          "0 dB)" if m.gms.size else "no phase crossover (gain margin infinite)")
    print(f"{name}: SIDF crossover {m.wc:.2f} rad/s ({m.fc_hz:.2f} Hz), phase margin {m.pm_deg:.2f} deg, "
          f"{gm}, peak |S_DF| {20 * math.log10(m.ms):.2f} dB"
          + ("; UNSTABLE by the Nyquist criterion on the SIDF loop" if m.nyquist_stable is False else ""))
    print(hb)
    # exit 1 where the loop is known to be unstable; "not certified" alone is not a failure
    unstable = [what for what, bad in (("its SIDF loop by the Nyquist criterion", m.nyquist_stable is False),
                                       ("its sampled base-linear loop", getattr(hb, "sampled", None) is not None
                                        and not hb.sampled.stable)) if bad]
    if unstable:
        print(f"clegg: failed: {name} is unstable: {' and '.join(unstable)}", file=sys.stderr)
        return 1
    return 0


def _cmd_export(args):
    from .export import export_c
    from .scale.sweeps import apply_setting
    from .studyfile.study_file import build, load
    loop, opt = build(load(args.study))
    ks = sorted(set(opt.get("tr_k", [0.0])))   # none without [study] (measured plant data)
    if args.k is None and len(ks) > 1:
        raise UsageError(f"{args.study} studies tr_k = {[float(k) for k in ks]}: choose the one to export with "
                         "--k (0: no time regularization)")
    if args.k is not None and not (math.isfinite(args.k) and args.k >= 0):
        raise UsageError(f"--k must be a finite number >= 0 (0: no time regularization), got {args.k:g}")
    k = ks[0] if args.k is None else (0.0 if args.k == 0 else args.k)  # --k -0 is k = 0
    if k not in ks:  # the export is of a loop the study simulated, checked and reported
        raise UsageError(f"--k {k:g}: {args.study} studies tr_k = {[float(x) for x in ks]} only; export one of them, "
                         f"or add {k:g} to study.tr_k and run the study")
    # the hold the study simulated: rho = 1/(2 k f_c) with the study's f_c (study.tr_fc_hz, else the SIDF crossover)
    loop = apply_setting(loop, "k", k, opt.get("tr_fc_hz"))
    st = loop.sampled_stability()
    if not st.stable:
        if not args.allow_unstable:
            raise UsageError(f"{args.study}: the {st} (the plant is not stabilized at this rate); "
                             "export anyway with --allow-unstable")
        print(f"clegg: warning: exporting a controller whose {st}; the header says so", file=sys.stderr)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", RuntimeWarning)  # the instability: said above
        ex = export_c(loop, args.out, name=args.name, precision=args.precision)
    print(f"time regularization: k = {k:g}" + (f", rho = {loop.rho:.6g} s" if loop.rho else " (none)"))
    for line in ex.summary():
        print(line)
    return 0


class _Version(argparse.Action):
    """``--version``: the version is read (from the installed package's metadata) only when asked
    for, so that ``--help`` does not pay for it."""

    def __init__(self, option_strings, dest=argparse.SUPPRESS, default=argparse.SUPPRESS):
        super().__init__(option_strings, dest=dest, default=default, nargs=0,
                         help="show the program's version number and exit")

    def __call__(self, parser, namespace, values, option_string=None):
        from ._version import __version__
        print(f"clegg {__version__}")  # on stdout, as argparse's own version action
        parser.exit(0)


def _cmd_design(args):
    import numpy as np

    from .design.synthesis import synthesize
    from .studyfile.study_file import build, load
    study = load(args.study)
    if "synthesis" not in study:
        raise UsageError(f"{args.study} has no [synthesis] section (fc_hz, pm_deg, freqs_hz and the grids to search; "
                         "see docs/study-files.md)")
    loop, opt = build(study)
    if loop.reset_law.kind != "zero_crossing":
        raise UsageError(f"{args.study}: the synthesis searches CgLp-PIDs under the zero-crossing reset law, "
                         f"not {loop.reset_law}; remove controller.reset_law for clegg design")
    sy = study["synthesis"]
    start, stop, n = sy["freqs_hz"]
    res = synthesize(loop.plant, fs=loop.fs, sensor=loop.sensor, amplitude=opt["amplitude"],
                     freqs_hz=np.geomspace(start, stop, n), fc_hz=sy["fc_hz"], pm_deg=sy["pm_deg"],
                     gamma=sy["gamma"], cglp_share=sy["cglp_share"], wi_factor=sy["wi_factor"],
                     wf_factor=sy["wf_factor"], k=sy["tr_k"], reset_coordinates=loop.reset_coordinates,
                     delay=loop.delay, sampling=sy["sampling"], n_samples=sy["n_samples"],
                     seed=sy["seed"], gm_min_db=sy["gm_min_db"], ms_max=sy.get("ms_max"),
                     require_certificate=sy["certificate"] != "none",
                     certificate="any" if sy["certificate"] == "none" else sy["certificate"],
                     n_simulate=sy["n_simulate"], refine=bool(sy["refine"]),
                     min_improvement_db=sy["min_improvement_db"], threads=args.threads, progress=not args.quiet)
    c = res.counts
    print(f"{study.get('name', Path(args.study).stem)}: {c['total']} candidates, {c['predicted']} predicted, "
          f"{c['simulated']} simulated in {res.seconds['total']:.1f} s")
    print(f"start (design_cglp_pid defaults): worst S_sigma {res.start_objective_db:.2f} dB")
    if res.chosen is not None:
        row = res.candidates[res.chosen]
        print("chosen: " + ", ".join(f"{k} = {v:g}" for k, v in res.chosen_params.items())
              + f"; worst S_sigma {res.objective_db:.2f} dB ({res.improvement_db:+.2f} dB), certificate "
              f"{row['certificate']}, gain margin {row['gm_db']:.2f} dB, peak |S_DF| {row['ms']:.3f}")
    if args.out is not None:
        from .fileio import ensure_folder
        folder = ensure_folder(args.out, "--out")
        res.save(folder / "synthesis.npz")
        from .design.synthesis_report import report_loops, write_synthesis_report
        from .export.c99 import render
        ops = {}
        for key, lp in report_loops(res).items():
            if lp is not None:   # the cost of one step as `clegg export` counts it, no files written
                info = render(lp)[2]
                ops[key] = {"worst": info["ops"].to_dict(), "no_reset": info["ops_no_reset"].to_dict()}
        page = write_synthesis_report(res, folder, ops, threads=args.threads)
        if not args.quiet:
            print(f"report: {page}")
        print(folder.resolve())
    if not res.improved:
        print(f"clegg: failed: {res.message}", file=sys.stderr)
        return 1
    return 0


def _command(sub, name, func, help, description, examples):
    """A subcommand whose --help ends with usage examples."""
    sp = sub.add_parser(name, help=help, description=description,
                        epilog="examples:\n" + "\n".join(f"  {e}" for e in examples),
                        formatter_class=argparse.RawDescriptionHelpFormatter)
    sp.set_defaults(func=func)
    return sp


def build_parser():
    p = _Parser(
        prog="clegg", description="Reset control systems: describing functions, stability, simulation.",
        epilog="examples:\n  clegg paper --out results/paper\n  clegg paper --quick",
        formatter_class=argparse.RawDescriptionHelpFormatter)
    p.add_argument("--version", action=_Version)
    sub = p.add_subparsers(dest="cmd", metavar="COMMAND")

    pp = _command(sub, "paper", _cmd_paper, "reproduce the paper's figures into a folder",
                  "Reproduce the paper's figures, data and report into --out.",
                  ["clegg paper --out results/paper --quick"])
    pp.add_argument("--out", default="results/paper", help="output folder (default: results/paper)")
    pp.add_argument("--quick", action="store_true", help="coarser grids, for a fast check")
    pp.add_argument("--threads", type=int, default=None, metavar="N", help="kernel threads (default: all cores)")
    pp.add_argument("--quiet", action="store_true", help="no progress output")

    pr = _command(sub, "run", _cmd_run, "run a study file (TOML) on your own system",
                  "Run S_sigma, margins and H_beta for the loop described in STUDY.toml and, with an "
                  "[uncertainty] section, a Monte Carlo run over the spread it describes.",
                  ["clegg run examples/stage.toml --out results/stage",
                   "clegg run examples/stage_robust.toml --scheduler tcp://scheduler:8786 --resume"])
    pr.add_argument("study", help="study file (.toml, or a run's settings.json)")
    pr.add_argument("--out", default=None, help="output folder (default: results/STUDY)")
    pr.add_argument("--resume", action="store_true", help="keep finished points of an interrupted run")
    pr.add_argument("--threads", type=int, default=None, metavar="N",
                    help="kernel threads of a run in this process (default: all cores)")
    pr.add_argument("--workers", type=int, default=None, metavar="N",
                    help="run the chunks in N worker processes, one kernel thread each (default: this process)")
    pr.add_argument("--scheduler", default=None, metavar="ADDRESS",
                    help="run the chunks on the Dask cluster of this scheduler (e.g. tcp://host:8786; needs "
                         "clegg[dask] here and on the workers); results are written here as locally")
    pr.add_argument("--fail-on-spec", action="store_true",
                    help="exit with code 1 when any Monte Carlo sample violates the study's spec mask")
    pr.add_argument("--quiet", action="store_true", help="no progress output")

    pc = _command(sub, "check", _cmd_check, "SIDF margins and H_beta verdict of a loop",
                  "Print the SIDF-based margins and the H_beta verdict.",
                  ["clegg check stage", "clegg check examples/mass.toml"])
    pc.add_argument("loop", help="'mass', 'stage' or a study file")

    pe = _command(sub, "export", _cmd_export, "write the study's controller as C99 (NAME.h, NAME.c)",
                  "Write the sampled reset controller of STUDY.toml as C99 code that reproduces clegg's "
                  "simulation bit for bit (double precision), and print the cost of one step.",
                  ["clegg export examples/stage.toml --k 2.5 --out build/",
                   "clegg export examples/mass.toml --k 0 --out build/ --name mass_ctrl --precision single"])
    pe.add_argument("study", help="study file (.toml, or a run's settings.json)")
    pe.add_argument("--out", required=True, help="output folder (created if missing)")
    pe.add_argument("--k", type=float, default=None,
                    help="time regularization rho = 1/(2 k f_c) as in the study's tr_k (0: none; "
                         "default: the study's only tr_k)")
    pe.add_argument("--name", default="reset_ctrl", help="file and C identifier prefix (default: reset_ctrl)")
    pe.add_argument("--precision", choices=("double", "single"), default=None,
                    help="double (default, bit-identical with clegg) or single (float arithmetic); a loop with "
                         "fixed-point arithmetic is exported as integer C")
    pe.add_argument("--allow-unstable", action="store_true",
                    help="export even when the sampled closed loop with the study's plant is unstable at its fs "
                         "(refused otherwise); the header carries a warning")
    pd = _command(sub, "design", _cmd_design, "synthesize a CgLp-PID for the study's plant and sensor",
                  "Search the CgLp-PID's parameters of STUDY.toml's [synthesis] section for the smallest worst "
                  "simulated S_sigma (clegg.synthesize) and print the chosen parameters beside the starting "
                  "design's objective. Exit 1 when no certified candidate beats the start.",
                  ["clegg design examples/design_stage.toml", "clegg design examples/design_stage.toml --out "
                   "results/design"])
    pd.add_argument("study", help="study file (.toml) with a [synthesis] section")
    pd.add_argument("--out", default=None, help="folder for synthesis.npz (SynthesisResult.load) and the report page "
                         "(index.html, figures, candidates.csv)")
    pd.add_argument("--threads", type=int, default=None, metavar="N", help="kernel threads (default: all cores)")
    pd.add_argument("--quiet", action="store_true", help="no progress output")
    return p


def _counts(args):
    """Check ``--threads``/``--workers``/``--scheduler`` of ``clegg paper`` and ``clegg run`` by the
    library's one rule (``clegg.scale.executors.executor_for``), before anything runs."""
    if not any(hasattr(args, flag) for flag in ("threads", "workers", "scheduler")):
        return
    from .scale.executors import executor_for
    try:
        executor_for(f"clegg {args.cmd}", getattr(args, "threads", None), getattr(args, "workers", None),
                     getattr(args, "scheduler", None), flags=True)
    except (TypeError, ValueError) as exc:
        raise UsageError(str(exc)) from None


def _check_study_file(args):
    """Read and validate the command's study file before the numerical package is imported (a
    fraction of a second): a missing file or a typo is reported at once, not after the imports."""
    path = getattr(args, "study", None)
    if path is None and args.cmd == "check" and args.loop not in ("mass", "stage"):
        path = args.loop
    if path is not None:
        from .studyfile.schema import load
        load(path)


#: Warnings shown during a command whose results are then not to be trusted: the command exits 1.
_FAILED_BY = []


def _one_line_warning(message, category, filename, lineno, file=None, line=None):
    from .arithmetic import FixedPointOverflowWarning
    if isinstance(category, type) and issubclass(category, FixedPointOverflowWarning):
        _FAILED_BY.append(str(message).splitlines()[0])
    print(f"clegg: warning: {str(message).splitlines()[0]}", file=file or sys.stderr)


def _terminate(signum, frame):
    raise KeyboardInterrupt(signal.Signals(signum).name)


def main(argv=None):
    parser = build_parser()
    args = parser.parse_args(argv)
    if args.cmd is None:
        parser.print_help()
        return 2
    try:
        _counts(args)
    except UsageError as exc:
        print(f"clegg: error: {exc}", file=sys.stderr)
        return 2
    old_show, old_term = warnings.showwarning, None
    warnings.showwarning = _one_line_warning
    old_notices = notices_on_stderr(not getattr(args, "quiet", False))  # e.g. "compiling the simulation kernel ..."
    if threading.current_thread() is threading.main_thread():
        old_term = signal.signal(signal.SIGTERM, _terminate)  # stop as Ctrl-C does: finished points stay
    _FAILED_BY.clear()
    try:
        _check_study_file(args)
        rc = args.func(args)
        if rc == 0 and _FAILED_BY:   # a fixed-point controller overflowed in a reported result
            print(f"clegg: failed: {_FAILED_BY[0]}", file=sys.stderr)
            return 1
        return rc
    except (UsageError, ValueError, TypeError, FileNotFoundError) as exc:
        # one line per problem: a study file's problems are all reported at once
        for problem in getattr(exc, "problems", None) or [str(exc).splitlines()[0] if str(exc) else type(exc).__name__]:
            print(f"clegg: error: {problem}", file=sys.stderr)
        return 2
    except OSError as exc:  # a full disk, permissions, a read-only file system, ...: the run failed
        from .fileio import OutputWriteError
        if isinstance(exc, OutputWriteError):
            what = str(exc)
        else:
            what = (f"{exc.filename}: {exc.strerror}" if exc.filename and exc.strerror
                    else str(exc) or type(exc).__name__)
        print(f"clegg: failed: {what.splitlines()[0]}", file=sys.stderr)
        return 1
    except RuntimeError as exc:
        print(f"clegg: failed: {str(exc).splitlines()[0]}", file=sys.stderr)
        return 1
    except KeyboardInterrupt as exc:
        why = f" ({exc})" if str(exc) else ""
        print(f"clegg: interrupted{why}; finished points are kept (rerun with --resume)", file=sys.stderr)
        return 1
    finally:
        warnings.showwarning = old_show
        notices_on_stderr(old_notices)
        if old_term is not None:
            signal.signal(signal.SIGTERM, old_term)


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
