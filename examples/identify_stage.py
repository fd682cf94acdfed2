"""
Identify the stage from a chirp
===============================

A simulated chirp experiment on the precision stage with noisy measurements: the FRF estimate
and a second-order fit.
"""
from pathlib import Path

import control
import numpy as np

import clegg
from clegg import systems

OUT = Path("results")       # the figure goes into results/ of the folder it runs in
OUT.mkdir(exist_ok=True)

fs = 1000.0
t, u = clegg.chirp(fs, duration=100.0, f0_hz=0.2, f1_hz=50.0, tail=30.0)
y = control.forced_response(systems.stage_plant(), t, u).outputs
y = y + 0.01 * np.std(y) * np.random.default_rng(0).standard_normal(y.size)

est = clegg.frf_estimate(u, y, fs, method="fft")          # leakage-free for a sweep that ends at rest
band = (est.freqs_hz > 0.3) & (est.freqs_hz < 40)
fit = clegg.fit_tf(est.freqs_hz[band], est.frf[band], n_zeros=0, n_poles=2)
print("identified:", fit.tf, "relative fit error", round(fit.rel_error, 4))
est.plot(fit.tf).savefig(OUT / "identify_stage.png")
