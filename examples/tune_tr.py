"""
Choose the time-regularization hold
===================================

The k study of the paper's mass loop, nominal and robust to plant gain changes.
"""
from pathlib import Path

import numpy as np

import clegg
from clegg import systems

OUT = Path("results")       # the figure goes into results/ of the folder it runs in
OUT.mkdir(exist_ok=True)

if __name__ == "__main__":
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), fs=10e3,
                      sensor=clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    tu = clegg.tune_time_regularization(loop, k_grid=[0.5, 1, 1.5, 2, 2.5, 3, 4, 5],
                                        freqs_hz=np.logspace(np.log10(0.5), 3, 30), amplitude=1e-3,
                                        gains=[0.7, 0.85, 1.15, 1.3], progress=True)
    for row in tu.rows():
        print(row)
    print(tu.message)                       # the recommendation, or why time regularization does not help
    if tu.helps:
        print("recommended k:", tu.recommended_k, "-> rho =", clegg.rho_for(tu.fc_hz, tu.recommended_k), "s")
    for r in tu.robustness:
        print(r)
    tu.plot().savefig(OUT / "tune_tr.png")
