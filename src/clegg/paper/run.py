"""``clegg paper``: regenerate the paper's studies (claims 1-7).

Each study is a small recipe in its own module (``controllers``, ``amplitude``, ``band_law``,
``mass``, ``k_study``, ``stage``, ``prediction``, ``multitone``, ``reset_laws``, ``fixed_point``): it builds loops from
``clegg.systems``, computes with the library and writes its figure (PNG, SVG), data (CSV), settings (JSON) and caption.
``run_paper`` runs them in order -- the amplitude map first, because it chooses the mass
system's reference amplitude, which the paper does not state -- and writes ``index.html``
with the claims table: for each claim the measured numbers, the assumption they depend on and
a verdict ("reproduced", "reproduced under assumption: X" or "not reproduced (reason)").
"""
from __future__ import annotations

import sys
import time
import warnings
from pathlib import Path

from ..fileio import write_json
from ..progress import Stages
from ..simulation import ConvergenceWarning, DivergenceWarning
from . import amplitude, band_law, controllers, fixed_point, k_study, mass, multitone, prediction, reset_laws, stage
from .report import write_report

#: How the report's mass-system amplitude is chosen (``amplitude.choose_amplitude``).
CRITERION = ("chosen where the most of claims 1a, 1b, 1c and 3 hold, in the middle (log A) of the longest "
             "run of such amplitudes of the map")


class _Progress:
    """Progress of ``clegg paper``: a tqdm bar on a terminal, one ``clegg: STUDY ...`` /
    ``clegg: STUDY: 2.1 s`` line per study in a log (no TTY), nothing when quiet. Warnings of a
    study are folded into one line per kind at its end (``fold``), written above the bar."""

    def __init__(self, steps, quiet, stream=None):
        from tqdm.auto import tqdm
        self.stream = stream or sys.stderr
        self.quiet = quiet
        self.tty = not quiet and hasattr(self.stream, "isatty") and self.stream.isatty()
        self.bar = tqdm(total=len(steps), desc="clegg paper", unit="study", leave=False, file=self.stream,
                        disable=not self.tty)
        self.stages = Stages(quiet or self.tty, stream=self.stream)
        self.steps = steps
        self.pending = {}  # (category, first line) -> count, in this study

    def line(self, text):
        if self.quiet:
            return
        if self.tty:
            self.bar.write(text, file=self.stream)
        else:
            print(text, file=self.stream, flush=True)

    def warn(self, message, category):
        first = str(message).splitlines()[0]
        key = (category.__name__, first if category not in FOLDED else "")
        if key not in self.pending:
            self.pending[key] = [0, first]
        self.pending[key][0] += 1

    def end_study(self, step):
        for (kind, _), (n, first) in self.pending.items():
            more = f" ({n} warnings like it in this study; all listed in the report)" if n > 1 else ""
            self.line(f"clegg: warning: {step}: {kind}: {first}{more}")
        self.pending = {}

    def close(self):
        self.bar.close()


#: Warning kinds folded into one line per study however their texts differ (one per point).
FOLDED = (ConvergenceWarning, DivergenceWarning)


def run_paper(out: Path, quick=False, threads=None, quiet=False):
    """Run every study of the paper into ``out``; returns the folder path.

    Warnings of the simulations (points whose steady state was not established, divergence)
    are folded into one line per study and kind on stderr and listed in full in the report
    (``summary.json``'s ``warnings``)."""
    from ..scale.executors import executor_for
    executor_for("run_paper", threads)  # the one rule of threads, before anything is written
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    steps = ["controllers: SIDF, margins, H_beta", "mass system: S_sigma over (f, Q/A)",
             "mass system at the report's A: S_sigma, periods, TR effects", "mass system: k study, two crossovers",
             "precision stage at 10 nm and 80 nm", "noise study",
             "frequency-domain prediction of S_sigma (closed-loop HOSIDF, exact orbit)",
             "sums of sines: mass and stage, two and three tones, with and without TR",
             "reset laws on the mass loop and the stage: zero crossing, TR, bands, hysteresis",
             "the stage's controller in fixed point: word lengths, with and without TR"]
    prog = _Progress(steps, quiet)
    timings, claims, studies = {}, [], []
    seen = []

    def keep(message, category, *args, **kwargs):
        seen.append(f"{category.__name__}: {message}")
        prog.warn(message, category)

    def timed(i, fn, *args):
        prog.bar.set_postfix_str(steps[i])
        t = time.perf_counter()
        with prog.stages(steps[i]):
            res = fn(*args)
        timings[steps[i]] = time.perf_counter() - t
        prog.end_study(steps[i])
        prog.bar.update()
        return res

    def mass_map():
        amap = amplitude.run_map(quant, ideal, mass.design_fc_hz(), quick, threads)
        st_law, law, law_rows = band_law.study_band_law(out, amap, quant)
        st, cl = amplitude.study_amplitude_map(out, amap, quant, law_rows)
        return st + st_law, cl, amap, law

    with warnings.catch_warnings():
        warnings.simplefilter("always", ConvergenceWarning)
        warnings.simplefilter("always", DivergenceWarning)
        warnings.showwarning = keep
        st, ctrl_rows, cl = timed(0, controllers.study_controllers, out, quick)
        studies += st
        claims += cl
        fc_sidf = ctrl_rows["mass"]["margins"]["fc_hz"]
        ideal, quant = mass.mass_loops()
        st, cl, amap, law = timed(1, mass_map)
        studies += st
        claims += cl
        A = amap.chosen
        for i, fn, args in ((2, mass.study_mass, (out, quick, threads, A, amap, CRITERION)),
                            (3, k_study.study_k, (out, quick, threads, quant, A, mass.design_fc_hz(), fc_sidf)),
                            (4, stage.study_stage, (out, quick, threads)),
                            (5, stage.study_noise, (out, quick, threads))):
            st, cl = timed(i, fn, *args)
            studies += st
            claims += cl
        st, predicted = timed(6, prediction.study_prediction, out, quick, threads, quant, A)
        studies += st
        st, multi = timed(7, multitone.study_multitone, out, quick, threads, quant, A)
        studies += st
        st, laws = timed(8, reset_laws.study_reset_laws, out, quick, threads, quant)
        studies += st
        st, fixed = timed(9, fixed_point.study_fixed_point, out, quick, threads)
        studies += st
    prog.close()
    summary = {"amplitude_m": A, "q_m": quant.sensor.q, "criterion": CRITERION, "ranges": amplitude.range_rows(amap),
               "band_law": law, "fc_design_hz": mass.design_fc_hz(), "fc_sidf_hz": fc_sidf, "timings_s": timings,
               "warnings": seen, "prediction": predicted,
               "multitone": multi, "reset_laws": laws, "fixed_point": fixed,
               "quick": quick}
    write_json(out / "claims.json", claims)
    write_json(out / "summary.json", summary)
    write_report(out, studies, claims, ctrl_rows, summary)
    return out
