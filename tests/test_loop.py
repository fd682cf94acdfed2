"""clegg.Loop: the plant it accepts, its fields and its fingerprint."""
import numpy as np
import pytest
from bad_input_cases import STAGE_C, refuses, stage

import clegg
from clegg import systems

# ---------------------------------------------------------------- bad inputs
BAD_INPUTS = [
    ("plant (num, den) complex", lambda: clegg.Loop((np.array([3e4 + 1j]), [1.0, 0.7, 243.3]), STAGE_C(), 10e3), TypeError,
     "plant numerator must be real polynomial coefficients .*complex"),
    ("plant (num, den) [True]", lambda: clegg.Loop(([True], [1.0, 0.7, 243.3]), STAGE_C(), 10e3), TypeError,
     "plant numerator .*booleans"),
    ("plant (A, B, C, D) complex", lambda: clegg.Loop(([[-1.0 + 1j]], [[1.0]], [[1.0]], [[0.0]]), STAGE_C(), 10e3),
     TypeError, "plant A must be real numbers .*complex"),
    ("Loop.with_ unknown field", lambda: stage().with_(fss=1.0), TypeError,
     r"Loop.with_: unknown field 'fss' \(fields: plant, controller, fs, "),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_case(call, exc, match):
    refuses(call, exc, match)


def test_loop_fingerprint_names_the_quantizer_fields():
    # the description is the quantizer's own fields, under their names
    loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                      clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    assert loop.fingerprint_parts()["sensor"]["quantizer"] == {"q": 5000e-6 / 2**9, "full_scale": 5000e-6, "bits": 9,
                                                               "mode": "round"}


def test_loop_fingerprint_changes_with_the_full_scale():
    def loop(full_scale):
        return clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                          clegg.Sensor(clegg.Quantizer(full_scale=full_scale, bits=9)))
    assert loop(5000e-6).fingerprint() != loop(4000e-6).fingerprint()
