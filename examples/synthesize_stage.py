"""
Synthesize a CgLp-PID
=====================

Synthesize a CgLp-PID for the paper's stage (80 nm encoder) and for a two-mass stage (10 nm),
and compare the worst simulated S_sigma over the band with the hand design.

Writes ``results/synthesize_stage.json`` (numbers) and ``results/synthesize_stage.png``.
``--quick`` uses a small grid (a smoke run). Run from anywhere; the results folder is made in
the current directory.
"""
import argparse
import json
import time
from pathlib import Path

import control
import numpy as np

import clegg
from clegg import systems
from clegg.simulation.metrics import pseudo_sensitivity_batch

ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
ap.add_argument("--quick", action="store_true", help="a small grid")
ap.add_argument("--threads", type=int, default=None)
args = ap.parse_args()
out = Path("results")
out.mkdir(exist_ok=True)

if args.quick:
    grid = {"gamma": (0.0,), "cglp_share": (0.2, 0.5), "wi_factor": (4.0, 10.0), "k": (0.0,)}
    n_sim, refine = 2, False
else:
    grid = {"gamma": (-0.5, -0.25, 0.0), "cglp_share": (0.0, 0.1, 0.2, 0.35), "wi_factor": (1.5, 2.0, 3.0, 4.0, 6.0),
            "wf_factor": (10.0, 14.0, 20.0), "k": (0.0, 2.5)}
    n_sim, refine = 12, True
#: noise amplification bound: the peak of |S_DF| at most 2 (6 dB)
MS_MAX = 2.0
#: a smaller grid for the two-mass stage
GRID_2M = {"gamma": (-0.25, 0.0, 0.25), "cglp_share": (0.1, 0.2, 0.35), "wi_factor": (2.0, 3.0, 4.0, 6.0),
           "wf_factor": (10.0,), "k": (0.0, 2.5)}


def worst(ps):
    return float(np.inf if np.any(ps.diverged) else np.nanmax(ps.s_meas_db))


def run(name, plant, fc_hz, pm_deg, q, A, f, hand=None, space=None, require_certificate=True):
    sensor = clegg.Sensor(clegg.Quantizer(q=q))
    t = time.monotonic()
    res = clegg.synthesize(plant, fs=10e3, sensor=sensor, amplitude=A, freqs_hz=f, fc_hz=fc_hz, pm_deg=pm_deg,
                           n_simulate=n_sim, refine=refine, threads=args.threads, progress=True,
                           require_certificate=require_certificate, ms_max=MS_MAX, **(space or grid))
    secs = time.monotonic() - t
    row = {"plant": name, "q_m": q, "amplitude_m": A, "freqs_hz": list(map(float, f)), "fc_hz": fc_hz,
           "pm_deg": pm_deg, "seconds": secs, "counts": res.counts, "stage_seconds": res.seconds,
           "require_certificate": require_certificate,
           "certified_candidates": sum(c["certificate"] in ("hbeta", "theta_n") for c in res.candidates),
           "start_certificate": res.candidates[res.start]["certificate"], "improved": res.improved,
           "message": res.message, "chosen": res.chosen_params,
           "synthesized_db": res.objective_db, "start_db": res.start_objective_db,
           "chosen_certificate": None if res.chosen is None else res.candidates[res.chosen]["certificate"],
           "chosen_margins": None if res.chosen is None else {
               k: res.candidates[res.chosen][k] for k in ("fc_hz", "pm_deg", "gm_db", "ms")}}
    if hand is not None:   # the hand design, without and with TR (k = 2.5), on the same frequencies
        loops = [clegg.Loop(plant, hand, 10e3, sensor),
                 clegg.Loop(plant, hand, 10e3, sensor, clegg.TimeRegularization.from_crossover(fc_hz, 2.5))]
        ps = pseudo_sensitivity_batch([(lp, f, A, lab) for lp, lab in zip(loops, ("hand", "hand TR 2.5"))],
                                      threads=args.threads)
        m = clegg.loop_margins(plant, hand)
        row["hand"] = {"worst_db_k0": worst(ps[0]), "worst_db_k2.5": worst(ps[1]),
                       "certificate": clegg.hbeta(loops[0]).verdict, "fc_hz": m.fc_hz, "pm_deg": m.pm_deg,
                       "gm_db": m.gm_db, "ms": m.ms}
        best_hand = min(row["hand"]["worst_db_k0"], row["hand"]["worst_db_k2.5"])
        row["gain_over_hand_db"] = best_hand - res.objective_db
    return row, res


f = np.geomspace(5.0, 40.0, 4 if args.quick else 8)
rows = []
stage, rs = run("paper stage", systems.stage_plant(), 150.0, 40.0, 80e-9, 30e-6, f, systems.stage_controller())
rows.append(stage)
# a two-mass stage not in the paper: 1 kg, a 300 Hz resonance (damping 0.05), 10 nm encoder
wr = 2 * np.pi * 300.0
two_mass = control.tf([wr**2], [1.0, 2 * 0.05 * wr, wr**2, 0.0, 0.0])
if not args.quick:
    # a double integrator with a CgLp-PID has no H_beta or theta_N certificate (the paper's mass loop
    # has none either): the search runs without one, and the rows say "none"
    tm, rt = run("two-mass, 300 Hz resonance", two_mass, 60.0, 40.0, 10e-9, 30e-6, np.geomspace(2.0, 20.0, 8),
                 space=GRID_2M, require_certificate=False)
    rows.append(tm)
(out / "synthesize_stage.json").write_text(json.dumps(rows, indent=1, default=str))
rs.plot(title="stage, 80 nm: candidates").savefig(out / "synthesize_stage.png", dpi=120)
for r in rows:
    print(json.dumps(r, default=str))
