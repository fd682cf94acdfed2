"""``clegg paper``: regenerate the paper's studies (SPEC section 10, claims 1-7).

Each study is a small recipe: it builds loops from ``clegg.systems``, computes
with the library, and writes its figure (PNG, SVG), data (CSV) and settings (JSON).
``run_paper`` then writes ``index.html`` with the figures, parameter tables and
a claims table (what the paper says, what clegg measured, reproduced or not).
"""
from __future__ import annotations

from pathlib import Path

import numpy as np

from .. import systems
from ..fileio import write_csv, write_json
from ..describing import describing_response, loop_margins
from ..loop import Loop, TimeRegularization, rho_for
from ..metrics import error_cpsd, pseudo_sensitivity
from ..plotting import plot_cpsd, plot_pseudo_sensitivity, plot_time, save
from ..sensor import Quantizer, Sensor, uniform_noise
from ..simulation import simulate
from ..stability import hbeta
from ..tuning import tune_time_regularization
from .report import write_report

#: Reference amplitude for the mass system (the paper does not state it): 1 mm,
#: which puts the quantization floor at 20 log10(9.77 um / 1 mm) = -40.2 dB.
MASS_AMPLITUDE = 1e-3
K_GRID = (0.5, 0.75, 1.0, 1.5, 2.0, 2.5, 3.0, 4.0, 5.0)


def _write_csv(path, rows):
    write_csv(path, rows)


def _save_study(out, name, fig, rows, settings):
    save(fig, out / name)
    _write_csv(out / f"{name}.csv", rows)
    write_json(out / f"{name}.json", settings)
    return {"name": name, "png": f"{name}.png", "svg": f"{name}.svg", "csv": f"{name}.csv", "json": f"{name}.json"}


def _ps_rows(results):
    rows = []
    for r in results:
        for row in r.rows():
            rows.append({"case": r.label, **row})
    return rows


def mass_loops():
    plant, ctrl = systems.mass_plant(), systems.mass_controller()
    q = Quantizer(range=systems.MASS["range_m"], bits=systems.MASS["bits"])
    ideal = Loop(plant, ctrl, systems.MASS["fs"])
    quant = ideal.with_(sensor=Sensor(q))
    return ideal, quant


def _band_bump(f, s_q, s_ref, floor, f_max):
    """Largest excess of S_q over max(reference, floor) below f_max: (dB, Hz)."""
    base = np.maximum(s_ref, floor)
    ex = np.where(f < f_max, s_q - base, -np.inf)
    i = int(np.argmax(ex))
    return float(ex[i]), float(f[i])


def study_mass(out, quick, jobs, claims):
    ideal, quant = mass_loops()
    fc = ideal.margins().fc_hz
    A = MASS_AMPLITUDE
    f = np.logspace(np.log10(0.5), np.log10(1000.0), 24 if quick else 60)
    r_ideal = pseudo_sensitivity(ideal, f, A, jobs=jobs, label="no quantization")
    r_q = pseudo_sensitivity(quant, f, A, jobs=jobs, label="9 bits over 5000 um")
    tr = quant.with_(time_regularization=TimeRegularization.from_crossover(fc, 2.5))
    r_tr = pseudo_sensitivity(tr, f, A, jobs=jobs, label="TR - 5/2 fc, 9 bits")
    studies = [_save_study(out, "mass_s_sigma", plot_pseudo_sensitivity(
        [r_ideal, r_q], title="Mass system: S_sigma with and without quantization"),
        _ps_rows([r_ideal, r_q]), {"loop": quant.describe(), "amplitude": A, "freqs_hz": f.tolist()})]
    floor_q = float(r_q.floor_db[0])
    bump, f_bump = _band_bump(f, r_q.s_meas_db, r_ideal.s_meas_db, floor_q, fc / 3)
    hi = f > fc
    hi_diff = float(np.max(np.abs(r_q.s_meas_db[hi] - r_ideal.s_meas_db[hi])))
    floor_err = float(abs(r_q.s_meas_db[0] - floor_q))
    claims.append({"id": 1, "claim": "mass system: quantization-induced bump breaks the slope at low-mid "
                   "frequencies (paper: around 63 rad/s = 10 Hz); floor Q/A at low and no difference at high "
                   "frequencies",
                   "measured": f"bump {bump:.1f} dB above max(ideal, floor) at {f_bump:.2f} Hz "
                   f"({2 * np.pi * f_bump:.0f} rad/s); lowest frequency {floor_err:.2f} dB from the floor "
                   f"{floor_q:.1f} dB; above f_c = {fc:.0f} Hz the curves differ by at most {hi_diff:.2f} dB",
                   "reproduced": bool(bump > 6 and hi_diff < 1.0 and floor_err < 1.5),
                   "values": {"bump_db": bump, "f_bump_hz": f_bump, "hi_diff_db": hi_diff, "floor_db": floor_q,
                              "floor_err_db": floor_err}})

    # claim 2: one steady-state period at 10, 63, 80 rad/s
    import matplotlib.pyplot as plt
    fig, axes = plt.subplots(3, 1, figsize=(7, 7), constrained_layout=True)
    rows = []
    for ax, w in zip(axes, (10.0, 63.0, 80.0)):
        fr = w / (2 * np.pi)
        n_per = int(round(ideal.fs / fr))
        t_ss = max(ideal.settling_time(), 3 / fr)
        N = int(np.ceil(t_ss * ideal.fs)) + n_per
        t = np.arange(N) / ideal.fs
        r = A * np.sin(2 * np.pi * fr * t)
        for lp, lab in ((ideal, "no quantization"), (quant, "quantized")):
            res = simulate(lp, t, r)
            sl = slice(N - n_per, N)
            ax.plot(t[sl] - t[sl][0], res.e_meas[sl] * 1e6, lw=0.9, label=f"{lab} ({np.sum(res.reset_times >= t[N - n_per])} resets)")
            rows += [{"omega": w, "case": lab, "t": tt - t[sl][0], "e_meas": ee} for tt, ee in zip(t[sl], res.e_meas[sl])]
        ax.set_title(f"{w:g} rad/s", fontsize=9)
        ax.set_ylabel("e [um]")
        ax.legend(fontsize=7)
        ax.grid(alpha=0.3)
    axes[-1].set_xlabel("t within the period [s]")
    studies.append(_save_study(out, "mass_periods", fig, rows, {"omegas": [10, 63, 80], "amplitude": A}))
    claims.append({"id": 2, "claim": "one steady-state period of the error at 10, 63, 80 rad/s: at 63 rad/s "
                   "quantization changes the response (excessive resetting), at 80 rad/s little difference",
                   "measured": "see figure mass_periods (reset counts in the legend)", "reproduced": None})

    # claim 3: TR - 5/2 fc lowers the bump without raising the peak
    gain = r_q.s_meas_db - r_tr.s_meas_db
    band = f < fc / 3
    i = int(np.argmax(np.where(band, gain, -np.inf)))
    dpeak = r_tr.peak_db - r_q.peak_db
    studies.append(_save_study(out, "mass_tr", plot_pseudo_sensitivity(
        [r_ideal, r_q, r_tr], title="Mass system: standard reset vs TR - 5/2 fc under quantization"),
        _ps_rows([r_ideal, r_q, r_tr]), {"loop": tr.describe(), "amplitude": A, "fc_hz": fc}))
    claims.append({"id": 3, "claim": "TR with k = 5/2 reduces the bump (paper: up to about 10 dB) without raising the peak",
                   "measured": f"largest reduction {gain[i]:.1f} dB at {f[i]:.2f} Hz; peak changes by {dpeak:+.2f} dB "
                   f"(rho = {tr.rho * 1e3:.3f} ms from f_c = {fc:.1f} Hz)",
                   "reproduced": bool(gain[i] > 3 and dpeak < 0.5),
                   "values": {"reduction_db": float(gain[i]), "f_hz": float(f[i]), "peak_change_db": float(dpeak)}})

    # claims 4-5: k study (the same tool users run on their own loop)
    f_k = np.logspace(np.log10(0.5), np.log10(1000.0), 16 if quick else 40)
    ks = K_GRID if not quick else (0.5, 1.0, 2.5, 5.0)
    tu = tune_time_regularization(quant, ks, f_k, A, peak_tol_db=0.5, jobs=jobs)
    studies.append(_save_study(out, "mass_k_study", tu.plot(title="Mass system: k study"), tu.rows(),
                               {**tu.to_dict(), "amplitude": A, "freqs_hz": f_k.tolist()}))
    k1 = float(tu.peak_db[list(ks).index(1.0)])
    claims.append({"id": 4, "claim": "too small a k (k = 1) raises the S_sigma peak (paper: jump near 150 Hz)",
                   "measured": f"peak {k1:.2f} dB at k = 1 vs {tu.peak_no_tr_db:.2f} dB without TR",
                   "reproduced": bool(k1 > tu.peak_no_tr_db + 1.0),
                   "values": {"peak_k1_db": k1, "peak_no_tr_db": tu.peak_no_tr_db}})
    kbest = tu.recommended_k
    claims.append({"id": 5, "claim": "low-frequency improvement grows with the hold; k = 5/2 is the shortest k "
                   "(longest hold) that keeps the peak",
                   "measured": f"smallest k with peak within 0.5 dB of no TR: {kbest}; mean improvement in the bump band "
                   + ", ".join(f"k={k:g}: {v:.1f} dB" for k, v in zip(ks, tu.lf_improvement_db)),
                   "reproduced": bool(kbest is not None and 1.0 < kbest <= 3.0),
                   "values": {"k_recommended": kbest}})
    return studies


def study_stage(out, quick, jobs, claims):
    plant, ctrl = systems.stage_plant(), systems.stage_controller()
    base = Loop(plant, ctrl, systems.STAGE["fs"])
    fc = base.margins().fc_hz
    A = systems.STAGE["amplitude_m"]
    f = np.logspace(0, np.log10(1000.0), 20 if quick else 50)
    ideal = pseudo_sensitivity(base, f, A, jobs=jobs, label="no quantization")
    studies, vals = [], {}
    for q in systems.STAGE["q_m"]:
        lq = base.with_(sensor=Sensor(Quantizer(q=q)))
        rs = [pseudo_sensitivity(lq, f, A, jobs=jobs, label="standard reset")]
        for k, lab in ((2.5, "TR - 5/2 fc"), (1.0, "TR - fc")):
            rs.append(pseudo_sensitivity(lq.with_(time_regularization=TimeRegularization.from_crossover(fc, k)),
                                         f, A, jobs=jobs, label=lab))
        nm = int(round(q * 1e9))
        studies.append(_save_study(out, f"stage_{nm}nm", plot_pseudo_sensitivity(
            [ideal] + rs, title=f"Precision stage, {nm} nm encoder, A = 30 um"), _ps_rows([ideal] + rs),
            {"loop": lq.describe(), "amplitude": A, "fc_hz": fc}))
        excess = rs[0].s_meas_db - np.maximum(ideal.s_meas_db, rs[0].floor_db)
        floor = float(rs[0].floor_db[0])
        band = f[(excess > 3) & (f < fc)]
        vals[nm] = {"floor_db": floor, "floor_expected_db": 20 * np.log10(q / A),
                    "bump_band_hz": [float(band.min()), float(band.max())] if band.size else None,
                    "tr25_gain_db": float(np.max((rs[0].s_meas_db - rs[1].s_meas_db)[f < fc])),
                    "tr1_gain_db": float(np.max((rs[0].s_meas_db - rs[2].s_meas_db)[f < fc])),
                    "peak_std_db": rs[0].peak_db, "peak_tr25_db": rs[1].peak_db, "peak_tr1_db": rs[2].peak_db}
    v10, v80 = vals[10], vals[80]
    txt = "; ".join(f"{nm} nm: floor {v['floor_db']:.1f} dB, bump band "
                    f"{'none' if v['bump_band_hz'] is None else '%.1f-%.1f Hz' % tuple(v['bump_band_hz'])}, "
                    f"TR-5/2 gain up to {v['tr25_gain_db']:.1f} dB, TR-1 gain up to {v['tr1_gain_db']:.1f} dB, "
                    f"peaks std/TR-5/2/TR-1 {v['peak_std_db']:.2f}/{v['peak_tr25_db']:.2f}/{v['peak_tr1_db']:.2f} dB"
                    for nm, v in vals.items())
    ok = (abs(v10["floor_db"] + 69.5) < 0.5 and abs(v80["floor_db"] + 51.5) < 0.5 and
          v80["tr25_gain_db"] > 1 and v80["tr1_gain_db"] > 1 and v80["peak_tr1_db"] > v80["peak_std_db"] + 0.5)
    band80 = v80["bump_band_hz"]
    if ok and (band80 is None or band80[1] < 30.0):
        ok = "partly"  # floors and TR effects as claimed, but the 80 nm bump is much narrower than measured
    claims.append({"id": 6, "claim": "stage at 10 nm and 80 nm: floors -69 and -51.5 dB for 30 um; bump 5-7.9 Hz "
                   "(10 nm) and 5-60 Hz (80 nm) in the experiment; TR - 5/2 fc and TR - fc both improve it, TR - fc "
                   "raises the peak", "measured": txt, "reproduced": ok if ok == "partly" else bool(ok), "values": vals})
    return studies, base, fc


def study_noise(out, quick, jobs, claims, base, fc):
    noise = uniform_noise(systems.STAGE["noise_max_m"], seed=1)
    lq = base.with_(sensor=Sensor(Quantizer(q=10e-9), noise))
    dur = 1.0 if quick else 4.0
    res = []
    for k, lab in ((0, "standard reset"), (2.5, "TR - 5/2 fc"), (1.0, "TR - fc")):
        lp = lq if k == 0 else lq.with_(time_regularization=TimeRegularization(rho_for(fc, k)))
        res.append(error_cpsd(lp, dur, which="true", label=lab))
    rows = [{"case": r.label, "freq_hz": fh, "psd": p, "cpsd": c} for r in res for fh, p, c in
            zip(r.freqs_hz, r.psd, r.cpsd)]
    st = _save_study(out, "stage_noise_cpsd", plot_cpsd(res, title="Stage, white sensor noise (max 700 nm): "
                                                        "cumulative PSD of the true error"), rows,
                     {"loop": lq.describe(), "duration_s": dur})
    rms = {r.label: r.rms for r in res}
    claims.append({"id": 7, "claim": "with white sensor noise, TR improves noise attenuation (lower cumulative PSD of the error)",
                   "measured": ", ".join(f"{k}: rms {v * 1e9:.1f} nm" for k, v in rms.items()),
                   "reproduced": bool(rms["TR - 5/2 fc"] < rms["standard reset"]), "values": rms})
    return [st]


def study_controllers(out, quick, claims):
    """SIDF Bode of both controllers, their SIDF loop margins and H_beta verdicts."""
    w = np.logspace(0, 5, 200 if quick else 800)
    rows, studies = {}, []
    for key, plant, ctrl in (("mass", systems.mass_plant(), systems.mass_controller()),
                             ("stage", systems.stage_plant(), systems.stage_controller())):
        resp = describing_response(ctrl, w, harmonics=(3, 5))
        m = loop_margins(ctrl, plant)
        hb = hbeta(ctrl, plant)
        rows[key] = {"controller": ctrl.params, "margins": m.to_dict(), "hbeta": hb.to_dict()}
        settings = {"controller": ctrl.params, "plant": {"num": list(map(float, plant.num[0][0])),
                                                         "den": list(map(float, plant.den[0][0]))}}
        studies.append(_save_study(out, f"sidf_{key}", resp.plot(title=f"SIDF of the {key} CgLp-PID"),
                                   [{"omega": float(x), "sidf_db": float(20 * np.log10(abs(h1))),
                                     "sidf_deg": float(np.degrees(np.angle(h1))),
                                     "base_linear_db": float(20 * np.log10(abs(bl))),
                                     "h3_db": float(20 * np.log10(abs(h3))), "h5_db": float(20 * np.log10(abs(h5)))}
                                    for x, h1, bl, h3, h5 in zip(resp.omega, resp.sidf, resp.base_linear,
                                                                 resp.hosidf[3], resp.hosidf[5])], settings))
        studies.append(_save_study(out, f"loop_{key}", m.plot(title=f"SIDF open loop, {key} system"),
                                   [{"omega": float(x), "L_db": float(20 * np.log10(abs(L))),
                                     "L_deg": float(np.degrees(np.angle(L))), "S_db": float(20 * np.log10(abs(S)))}
                                    for x, L, S in zip(m.omega, m.L, m.S)], {**settings, **rows[key]}))
    write_json(out / "controllers.json", rows)
    st = rows["stage"]["margins"]
    claims.append({"id": 0, "claim": "precision stage CgLp-PID: 150 Hz bandwidth, 40 deg phase margin (Table II)",
                   "measured": f"SIDF crossover {st['fc_hz']:.2f} Hz, PM {st['pm_deg']:.2f} deg; H_beta: stage "
                   f"{rows['stage']['hbeta']['verdict']}, mass {rows['mass']['hbeta']['verdict']}",
                   "reproduced": bool(abs(st["fc_hz"] - 150) < 0.5 and abs(st["pm_deg"] - 40) < 0.5),
                   "values": {"fc_hz": st["fc_hz"], "pm_deg": st["pm_deg"]}})
    return studies, rows


def run_paper(out: Path, quick=False, jobs=None, quiet=False):
    """Run every study of the paper into ``out``; returns the folder path."""
    out = Path(out).resolve()
    out.mkdir(parents=True, exist_ok=True)
    from tqdm.auto import tqdm
    claims = []
    bar = tqdm(total=5, desc="clegg paper", unit="study", disable=True if quiet else None, leave=False)

    def step(msg):
        bar.set_postfix_str(msg)

    step("controllers: SIDF, margins, H_beta")
    studies, ctrl_rows = study_controllers(out, quick, claims)
    bar.update()
    step("mass system: S_sigma, periods, TR, k study")
    studies += study_mass(out, quick, jobs, claims)
    bar.update()
    step("precision stage at 10 nm and 80 nm")
    st, base, fc = study_stage(out, quick, jobs, claims)
    studies += st
    bar.update()
    step("noise study")
    studies += study_noise(out, quick, jobs, claims, base, fc)
    bar.update()
    claims.sort(key=lambda c: c["id"])
    write_json(out / "claims.json", claims)
    write_report(out, studies, claims, ctrl_rows, quick)
    bar.update()
    bar.close()
    return out
