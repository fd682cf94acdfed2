"""Sensitivity and spectrum metrics of simulated loops: pseudo-sensitivity, quantization floor,
error spectra."""
import numpy as np
import pytest
from bad_input_cases import ps_at_call, ps_call, refuses, stage

import clegg

# ---------------------------------------------------------------- bad inputs
BAD_INPUTS = [
    ("ps threads = 0", ps_call(threads=0), ValueError, "threads must be >= 1, got 0"),
    ("ps threads = 1.0", ps_call(threads=1.0), TypeError, "threads must be an integer"),
    ("ps workers", ps_call(workers=2), TypeError, "workers"),
    ("ps freqs [True]", ps_at_call([True]), TypeError, "freqs_hz must be frequencies .*booleans"),
    ("ps freqs complex", ps_at_call(np.array([50.0 + 1j])), TypeError, "freqs_hz .*complex"),
    ("ps amplitude complex array", ps_at_call([50.0, 60.0], np.array([1e-6, 2e-6]) + 1j), TypeError,
     "amplitude must be amplitudes .*complex"),
    ("ps amplitude [True, 1e-6]", ps_at_call([50.0, 60.0], [True, 1e-6]), TypeError, "amplitude .*boolean entry True"),
    ("ps amplitude callable returning complex", ps_at_call([50.0], lambda f: 1e-6 + 1j), TypeError,
     r"amplitude: the callable must map a frequency in Hz to a number > 0 .*amplitude\(50\) must be a real"),
    ("ps label = 3", ps_call(label=3), TypeError, "label must be a string, got 3"),
    ("quantization_floor_db amplitude [None]", lambda: clegg.quantization_floor_db(1e-8, [30e-6, None]), TypeError,
     "amplitude .*entry None"),
    ("quantization_floor_db amplitude nan", lambda: clegg.quantization_floor_db(1e-8, [np.nan]), ValueError,
     "amplitude must be finite and > 0"),
    ("quantization_floor_db q subnormal", lambda: clegg.quantization_floor_db(5e-324, 1e-3), ValueError,
     "q must be 0 .* or >= 2.2"),
    ("cumulative_psd x [True]*16", lambda: clegg.cumulative_psd([True] * 16, 1e3), TypeError, "x must be .*booleans"),
    ("cumulative_psd x too short", lambda: clegg.cumulative_psd(np.ones(8), 1e3), ValueError,
     "x must have at least 16 entries, got 8"),
    ("cumulative_psd nperseg 0", lambda: clegg.cumulative_psd(np.ones(64), 1e3, nperseg=0), ValueError,
     "nperseg must be >= 2, got 0"),
    ("cumulative_psd nperseg 2.5", lambda: clegg.cumulative_psd(np.ones(64), 1e3, nperseg=2.5), TypeError,
     "nperseg must be an integer"),
    ("cumulative_psd nperseg above the record", lambda: clegg.cumulative_psd(np.ones(64), 1e3, nperseg=2**70),
     ValueError, "nperseg must be <= 64"),
    ("error_cpsd label = 3", lambda: clegg.error_cpsd(stage(), 0.05, label=3), TypeError, "label must be a string"),
    ("error_cpsd nperseg 1", lambda: clegg.error_cpsd(stage(), 0.05, nperseg=1), ValueError, "nperseg must be >= 2"),
    ("ps amplitude 1e300", ps_at_call([50.0], 1e300), ValueError, r"amplitude: magnitudes up to 1e\+300"),
    ("ps q too small for the amplitude", lambda: clegg.pseudo_sensitivity(
        stage().with_(sensor=clegg.Sensor(clegg.Quantizer(q=1e-306))), [50.0], 30e-6), ValueError,
     r"q = 1e-306 is too small for signals up to 3e-05 \(amplitude\)"),
    ("error_cpsd duration 1e300", lambda: clegg.error_cpsd(stage(), 1e300), ValueError,
     r"duration, settle: .* 1e\+300 s at fs = 10000 Hz are 1e\+304 samples"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_case(call, exc, match):
    refuses(call, exc, match)
