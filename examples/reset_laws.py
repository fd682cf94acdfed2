"""
Reset laws under quantization
=============================

Reset laws on the paper's mass loop (9-bit sensor, Q = 9.77 um, 1 mm reference): the worst
S_sigma over the quantization-degraded band, S_sigma at 10 Hz, the peak (80-300 Hz) and the
resets per period, for the zero crossing, time regularization (TR - 2.5 f_c), reset bands,
hysteresis, and time regularization with a band (``clegg.paper.reset_laws``, the study of
``clegg paper``'s reset-law section).

    python examples/reset_laws.py [--quick]
"""
import sys
import warnings

import clegg
from clegg.paper import mass, reset_laws

quick = "--quick" in sys.argv
_, loop = mass.mass_loops()
with warnings.catch_warnings():
    warnings.simplefilter("ignore", clegg.ConvergenceWarning)  # reported in the last column
    curves, rows, band = reset_laws.compare_laws(loop, reset_laws.AMPLITUDE_M, quick)

print(f"degraded band (SIDF, zero crossing): {band.lower_hz:.3g}-{band.upper_hz:.3g} Hz; "
      f"S_sigma on the measured error, A = {reset_laws.AMPLITUDE_M * 1e3:g} mm")
print(f"{'law':24} {'worst in band':>18} {'at 10 Hz':>9} {'peak':>17} {'resets/period':>15} {'at 10 Hz':>8} "
      f"{'steady':>6}")
for r in rows:
    print(f"{r['law']:24} {r['worst_band_db']:6.1f} dB {r['worst_band_hz']:5.1f} Hz {r['at_10hz_db']:6.1f} dB "
          f"{r['peak_db']:5.1f} dB {r['peak_hz']:4.0f} Hz {r['resets_min']:6.1f}-{r['resets_max']:<7.1f} "
          f"{r['resets_10hz']:8.1f} {'yes' if r['converged'] else 'NO':>6}")
print(reset_laws.finding(rows))
