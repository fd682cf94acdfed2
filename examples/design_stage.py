"""
Design a CgLp-PID for the precision stage
=========================================

The paper's precision stage: its Table II controller from the design rule, and a fresh design with
half of the phase lead from the CgLp, compared.
"""
from pathlib import Path

import numpy as np

import clegg
from clegg import systems

OUT = Path("results")       # the figure goes into results/ of the folder it runs in
OUT.mkdir(exist_ok=True)

plant = systems.stage_plant()
# the paper's choices: a = sqrt(wt/wd), wr = 812.1 rad/s, wf = 9420 rad/s, gamma = 0
paper = clegg.design_cglp_pid(plant, fc_hz=150.0, gamma=0.0, a=np.sqrt(1679 / 529.2), wr=812.1, wf=9420.0)
print(f"paper's choices: K = {paper.params['K']:.2f} (table 16.41), "
      f"wr_alpha = {paper.params['wr_alpha']:.1f} rad/s (table 697.6), PM = {paper.pm_deg:.2f} deg")

# a fresh design: 150 Hz, 40 deg, half of the lead from the CgLp
d = clegg.design_cglp_pid(plant, fc_hz=150.0, pm_deg=40.0, gamma=0.0, cglp_share=0.5)
print(f"50/50 split: fc = {d.fc_hz:.2f} Hz, PM = {d.pm_deg:.2f} deg, lead D/CgLp = "
      f"{d.phase_split_deg['D']:.1f}/{d.phase_split_deg['CgLp']:.1f} deg")
print(clegg.hbeta(plant, d.controller))
d.plot().savefig(OUT / "design_stage.png")
