"""
Reset laws under quantization
=============================

Reset laws on the paper's mass loop (9-bit sensor, Q = 9.77 um, 1 mm reference): the worst
S_sigma over the quantization-degraded band, the S_sigma peak and the resets per period, for the
zero crossing, time regularization (k = 2.5 at the paper's 150 Hz), reset bands, hysteresis, and
time regularization with a band.

    python examples/reset_laws.py [--quick]
"""
import sys
import warnings

import numpy as np

import clegg
from clegg import systems

quick = "--quick" in sys.argv
A = 1e-3
sensor = clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9))
loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), fs=10e3, sensor=sensor)
Q = loop.sensor.q
tr = clegg.TimeRegularization.from_crossover(150.0, k=2.5)
band = clegg.degraded_band(loop, A)            # from the SIDF of the zero-crossing loop
lo, hi = band.lower_hz, band.upper_hz
F_MID = 10.0                                   # Hz, inside the band: the quantization bump
f_band = np.union1d(np.geomspace(lo, hi, 4 if quick else 8), [F_MID])
f_peak = np.geomspace(80.0, 300.0, 4 if quick else 10)

cases = [
    ("zero crossing", loop),
    ("TR k = 2.5", loop.with_(time_regularization=tr)),
    ("band 0.5 Q", loop.with_(reset_law=clegg.ResetBand(0.5 * Q))),
    ("band 1 Q", loop.with_(reset_law=clegg.ResetBand(Q))),
    ("band 2 Q", loop.with_(reset_law=clegg.ResetBand(2 * Q))),
    ("hysteresis 1 Q", loop.with_(reset_law=clegg.Hysteresis(Q))),
    ("hysteresis 2 Q", loop.with_(reset_law=clegg.Hysteresis(2 * Q))),
    ("TR k = 2.5 + band 1 Q", loop.with_(time_regularization=tr, reset_law=clegg.ResetBand(Q))),
]

print(f"degraded band (SIDF, zero crossing): {lo:.3g}-{hi:.3g} Hz; S_sigma on the measured error, A = 1 mm")
print(f"{'law':22} {'worst in band':>18} {'at 10 Hz':>9} {'peak':>17} {'resets/period':>15} {'at 10 Hz':>8} "
      f"{'steady':>6}")
for name, lp in cases:
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", clegg.ConvergenceWarning)  # reported in the last column
        ps_band = clegg.pseudo_sensitivity(lp, f_band, A)
        ps_peak = clegg.pseudo_sensitivity(lp, f_peak, A)
    i, j = int(np.argmax(ps_band.s_meas_db)), int(np.argmax(ps_peak.s_meas_db))
    m = int(np.flatnonzero(f_band == F_MID)[0])
    rpp = ps_band.resets_per_period
    conv = bool(ps_band.converged.all() and ps_peak.converged.all())
    print(f"{name:22} {ps_band.s_meas_db[i]:6.1f} dB {f_band[i]:5.1f} Hz {ps_band.s_meas_db[m]:6.1f} dB "
          f"{ps_peak.s_meas_db[j]:5.1f} dB {f_peak[j]:4.0f} Hz {rpp.min():6.1f}-{rpp.max():<7.1f} {rpp[m]:8.1f} "
          f"{'yes' if conv else 'NO':>6}")
