"""The paper's two controllers: SIDF Bode plots, SIDF loop margins and H_beta verdicts, and
the table claims (stage: 150 Hz, 40 deg; mass: wc = 942 rad/s)."""
from __future__ import annotations

import numpy as np

from .. import systems
from ..analysis.describing import describing_response
from ..analysis.margins import loop_margins
from ..analysis.stability import hbeta
from ..fileio import write_json
from .common import claim, save_study


def study_controllers(out, quick):
    """SIDF Bode of both controllers, their SIDF loop margins and H_beta verdicts; returns
    (studies, per-system rows, claims)."""
    w = np.logspace(0, 5, 200 if quick else 800)
    rows, studies = {}, []
    for key, plant, ctrl in (("mass", systems.mass_plant(), systems.mass_controller()),
                             ("stage", systems.stage_plant(), systems.stage_controller())):
        resp = describing_response(ctrl, w, harmonics=(3, 5))
        m = loop_margins(plant, ctrl)
        hb = hbeta(plant, ctrl)
        rows[key] = {"controller": ctrl.params, "margins": m.to_dict(), "hbeta": hb.to_dict()}
        settings = {"controller": ctrl.params, "plant": {"num": list(map(float, plant.num[0][0])),
                                                         "den": list(map(float, plant.den[0][0]))}}
        studies.append(save_study(out, f"sidf_{key}", resp.plot(title=f"SIDF of the {key} CgLp-PID"),
                                  [{"omega": float(x), "sidf_db": float(20 * np.log10(abs(h1))),
                                    "sidf_deg": float(np.degrees(np.angle(h1))),
                                    "base_linear_db": float(20 * np.log10(abs(bl))),
                                    "h3_db": float(20 * np.log10(abs(h3))), "h5_db": float(20 * np.log10(abs(h5)))}
                                   for x, h1, bl, h3, h5 in zip(resp.omega, resp.sidf, resp.base_linear,
                                                                resp.hosidf[3], resp.hosidf[5])], settings,
                                  f"The {key} CgLp-PID's SIDF against its base-linear system: look at the phase "
                                  "lead the reset adds around crossover at unchanged gain, and at the higher "
                                  "harmonics (dotted) the SIDF leaves out."))
        studies.append(save_study(out, f"loop_{key}", m.plot(title=f"SIDF open loop, {key} system"),
                                  [{"omega": float(x), "L_db": float(20 * np.log10(abs(L))),
                                    "L_deg": float(np.degrees(np.angle(L))), "S_db": float(20 * np.log10(abs(S)))}
                                   for x, L, S in zip(m.omega, m.L, m.S)], {**settings, **rows[key]},
                                  f"The {key} loop on the SIDF: |L|, its phase (unwrapped around -180 deg) and "
                                  f"|S_DF|; the red dashed line is the SIDF crossover ({m.wc:.1f} rad/s), where the "
                                  "phase's distance above -180 deg is the phase margin."))
    write_json(out / "controllers.json", rows)
    st, ms = rows["stage"]["margins"], rows["mass"]["margins"]
    wc = systems.MASS["wc"]
    claims = [claim("0", "precision stage CgLp-PID: 150 Hz bandwidth, 40 deg phase margin (Table II)",
                    f"SIDF crossover {st['fc_hz']:.2f} Hz, PM {st['pm_deg']:.2f} deg; H_beta: stage "
                    f"{rows['stage']['hbeta']['verdict']}, mass {rows['mass']['hbeta']['verdict']}",
                    abs(st["fc_hz"] - 150) < 0.5 and abs(st["pm_deg"] - 40) < 0.5,
                    reason="the SIDF loop does not cross at 150 Hz with 40 deg",
                    values={"fc_hz": st["fc_hz"], "pm_deg": st["pm_deg"]}),
              claim("0m", f"mass CgLp-PID crosses over at wc = {wc:g} rad/s (Table I)",
                    f"with the table's K the SIDF loop crosses at {ms['wc']:.1f} rad/s ({ms['fc_hz']:.1f} Hz), "
                    f"PM {ms['pm_deg']:.1f} deg; the studies use the stated {wc:g} rad/s "
                    f"({wc / (2 * np.pi):.1f} Hz) as f_c in rho = 1/(2 k f_c)",
                    abs(ms["wc"] / wc - 1) < 0.02,
                    reason=f"the SIDF crossover is {100 * (ms['wc'] / wc - 1):.0f} % above the table's wc",
                    values={"wc_sidf": ms["wc"], "fc_sidf_hz": ms["fc_hz"], "wc_table": wc})]
    return studies, rows, claims
