"""
Reset laws under quantization
=============================

Reset laws on the paper's two loops: the mass loop (9-bit sensor, Q = 9.77 um, 1 mm reference)
and the precision stage (encoders of 10 nm and 80 nm, 30 um reference). Per loop and law: the
worst S_sigma over the quantization-degraded band, S_sigma at a frequency inside it, the peak
(80-300 Hz) and the resets per period, for the zero crossing, time regularization
(TR - 2.5 f_c), reset bands and hysteresis in units of the loop's Q, and time regularization with
a band; and the noise figure of the paper's noise study per law (the true error's rms under
uniform sensor noise, and its ratio to the zero crossing's) (``clegg.paper.reset_laws``, the study
of ``clegg paper``'s reset-law section).

    python examples/reset_laws.py [--quick]
"""
import sys
import warnings

import clegg
from clegg.paper import reset_laws
from clegg.plotting import with_prefix

quick = "--quick" in sys.argv
loops = reset_laws.study_loops()
with warnings.catch_warnings():
    warnings.simplefilter("ignore", clegg.ConvergenceWarning)  # reported in the last column
    curves, rows, bands = reset_laws.compare_laws(loops, quick)

for c in loops:
    band = bands[c.name]
    mine = [r for r in rows if r["loop"] == c.name]
    print(f"\n{c.name}, A = {c.amplitude_m * 1e6:g} um; degraded band (SIDF, zero crossing): "
          f"{band.lower_hz:.3g}-{band.upper_hz:.3g} Hz; S_sigma on the measured error")
    print(f"{'law':24} {'worst in band':>18} {f'at {c.f_mid_hz:g} Hz':>9} {'peak':>17} {'resets/period':>15} "
          f"{f'at {c.f_mid_hz:g} Hz':>8} {'steady':>6} {'noise rms':>9} {'ratio':>6}")
    for r in mine:
        print(f"{r['law']:24} {r['worst_band_db']:6.1f} dB {r['worst_band_hz']:5.1f} Hz {r['at_mid_db']:6.1f} dB "
              f"{r['peak_db']:5.1f} dB {r['peak_hz']:4.0f} Hz {r['resets_min']:6.1f}-{r['resets_max']:<7.1f} "
              f"{r['resets_mid']:8.1f} {'yes' if r['converged'] else 'NO':>6} {with_prefix(r['noise_rms_m']):>9} "
              f"{r['noise_ratio']:6.3f}")
    print(reset_laws.finding(mine))
