"""Sums of sines on the paper's loops: does time regularization's benefit for single sines survive
when two or three tones are tracked at once?

Not a claim of the paper (its conclusion names the superposition of references as future work):
the mass loop with its 9-bit sensor at the report's amplitude and the stage at 80 nm, each with
a two-tone (10 + 25 Hz, inside both degraded bands) and a three-tone (+150 Hz, at crossover)
reference of equal amplitudes ``A / K``, with and without TR - 2.5 f_c. Per tone: ``s_tone``
in the multitone run, the same tone alone, the superposition defect, and TR's gain in both.
"""
from __future__ import annotations

import numpy as np

from .. import systems
from ..loop import Loop
from ..plotting import with_prefix
from ..sensor import Quantizer, Sensor
from ..simulation.multitone import multitone_sensitivity
from ..timereg import TimeRegularization
from . import mass, stage
from .common import save_study

#: The tone sets (Hz): on a common fundamental of 5 Hz (2000 samples at 10 kHz).
TONES = {"two tones": (10.0, 25.0), "three tones": (10.0, 25.0, 150.0)}
#: TR - k f_c of the study.
K_TR = 2.5


def _cases(mass_loop, mass_amplitude):
    st = Loop(systems.stage_plant(), systems.stage_controller(), systems.STAGE["fs"], Sensor(Quantizer(q=80e-9)))
    return {"mass": (mass_loop, mass_amplitude, mass.design_fc_hz()),
            "stage 80 nm": (st, systems.STAGE["amplitude_m"], stage.design_fc_hz())}


def study_multitone(out, quick, threads, mass_loop, mass_amplitude):
    """Figure ``multitone``; returns ``(studies, values)`` with the per-tone table and a summary
    line (TR's gain per tone in the multitone runs against the single-tone runs)."""
    rows, results = [], {}
    for key, (loop, A, fc) in _cases(mass_loop, mass_amplitude).items():
        tr = loop.with_(time_regularization=TimeRegularization.from_crossover(fc, K_TR))
        for name, f in TONES.items():
            amps = np.full(len(f), A / len(f))
            for tr_name, lp in (("no TR", loop), (f"TR - {K_TR:g} f_c", tr)):
                m = multitone_sensitivity(lp, f, amps, threads=threads, window_periods=4 if quick else 8,
                                          label=f"{key}, {name}, {tr_name}")
                results[(key, name, tr_name)] = m
                top = m.products(1)
                for row in m.rows():
                    rows.append({"case": key, "tones": name, "tr": tr_name, **row, "peak_ratio_db": m.peak_ratio_db,
                                 "resets_per_common_period": m.resets_per_period, "converged": m.converged,
                                 "largest_product": top[0]["label"] if top else "",
                                 "largest_product_db": top[0]["level_db"] if top else np.nan})
    gains = []
    for key in _cases(mass_loop, mass_amplitude):
        for name in TONES:
            a, b = results[(key, name, "no TR")], results[(key, name, f"TR - {K_TR:g} f_c")]
            for k, fk in enumerate(a.freqs_hz):
                gains.append({"case": key, "tones": name, "freq_hz": float(fk),
                              "tr_gain_multi_db": float(a.s_tone_db[k] - b.s_tone_db[k]),
                              "tr_gain_single_db": float(a.s_single_db[k] - b.s_single_db[k]),
                              "defect_no_tr_db": float(a.defect_db[k]), "defect_tr_db": float(b.defect_db[k])})
    import matplotlib.pyplot as plt
    keys = list(_cases(mass_loop, mass_amplitude))
    fig, axes = plt.subplots(len(keys), len(TONES), figsize=(9, 6.5), squeeze=False, sharex=True)
    for i, key in enumerate(keys):
        for j, name in enumerate(TONES):
            ax = axes[i, j]
            for tr_name, mk in (("no TR", "o"), (f"TR - {K_TR:g} f_c", "s")):
                m = results[(key, name, tr_name)]
                ax.semilogx(m.freqs_hz, m.s_tone_db, mk + "-", label=f"{tr_name}: in the multitone")
                ax.semilogx(m.freqs_hz, m.s_single_db, mk + ":", mfc="none", label=f"{tr_name}: tone alone")
            ax.set_title(f"{key}: {name}", fontsize=10)
            ax.set_xlabel("tone frequency (Hz)")
            ax.set_ylabel("s_tone (dB)")
            ax.grid(True, which="both", alpha=0.3)
    axes[0, 0].legend(fontsize=7)
    fig.tight_layout()
    parts = []
    for key in keys:
        g = [x for x in gains if x["case"] == key and x["freq_hz"] < 100]
        parts.append(f"{key}: TR lowers the tones below 100 Hz by {min(x['tr_gain_multi_db'] for x in g):.1f} to "
                     f"{max(x['tr_gain_multi_db'] for x in g):.1f} dB in the multitone runs, "
                     f"{min(x['tr_gain_single_db'] for x in g):.1f} to {max(x['tr_gain_single_db'] for x in g):.1f} dB "
                     "alone; superposition defect "
                     f"{min(min(x['defect_no_tr_db'], x['defect_tr_db']) for x in gains if x['case'] == key):+.1f} to "
                     f"{max(max(x['defect_no_tr_db'], x['defect_tr_db']) for x in gains if x['case'] == key):+.1f} dB")
    summary = "; ".join(parts)
    settings = {"tones_hz": TONES, "k_tr": K_TR,
                "cases": {k: {"loop": lp.describe(), "amplitude": A, "fc_hz": fc}
                          for k, (lp, A, fc) in _cases(mass_loop, mass_amplitude).items()}}
    study = save_study(out, "multitone", fig, rows, settings,
                       "Sums of sines (future work of the paper): the error at each tone over whole common periods "
                       "(s_tone, filled, solid) against the same tone alone (hollow, dotted), without and with "
                       f"TR - {K_TR:g} f_c, for the mass loop (Q = {with_prefix(mass_loop.sensor.q)}) and the stage at "
                       "80 nm, tones of equal amplitude A/K. Look at whether TR's gain at 10 and 25 Hz (the degraded "
                       f"band) survives beside the other tones, and at the gap between the curves (the defect). {summary}.")
    return [study], {"summary": summary, "gains": gains}
