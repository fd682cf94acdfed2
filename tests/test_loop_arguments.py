"""One argument shape for the analyses of a loop: ``(plant, controller, ...)`` or ``(loop, ...)``;
the order of earlier releases, ``(controller, plant, ...)``, still gives the same numbers, with a
DeprecationWarning."""
import warnings

import numpy as np
import pytest

import clegg
from clegg import systems

P, C = systems.stage_plant(), systems.stage_controller()
LOOP = clegg.Loop(P, C, 10e3)
W = np.geomspace(10.0, 1e5, 50)
F = [150.0, 1200.0]

# name -> (call with (plant, controller), call with a Loop, the same with the old order, the result's numbers)
CASES = {
    "open_loop": (lambda: clegg.open_loop(P, C, W), lambda: clegg.open_loop(LOOP, W),
                  lambda: clegg.open_loop(C, P, W), lambda r: r),
    "loop_grid": (lambda: clegg.loop_grid(P, C), lambda: clegg.loop_grid(LOOP), lambda: clegg.loop_grid(C, P),
                  lambda r: r),
    "loop_margins": (lambda: clegg.loop_margins(P, C), lambda: clegg.loop_margins(LOOP),
                     lambda: clegg.loop_margins(C, P), lambda r: [r.wc, r.pm_deg, r.gm, r.ms]),
    "closed_loop_matrix": (lambda: clegg.closed_loop_matrix(P, C), lambda: clegg.closed_loop_matrix(LOOP),
                           lambda: clegg.closed_loop_matrix(C, P), lambda r: r[0]),
    "theta_n_test": (lambda: clegg.theta_n_test(P, C, W), lambda: clegg.theta_n_test(LOOP, W),
                     lambda: clegg.theta_n_test(C, P, W), lambda r: [r.spread_deg]),
    "closed_loop_hosidf": (lambda: clegg.closed_loop_hosidf(P, C, F, 9), lambda: clegg.closed_loop_hosidf(LOOP, F, 9),
                           lambda: clegg.closed_loop_hosidf(C, P, F, 9), lambda r: r.s_inf),
    "hbeta": (lambda: clegg.hbeta(P, C), None, lambda: clegg.hbeta(C, P), lambda r: [r.verdict == "certified"]),
}


@pytest.mark.parametrize("name", sorted(CASES))
def test_plant_first_loop_and_deprecated_order_agree(name):
    new, with_loop, old, numbers = CASES[name]
    with warnings.catch_warnings():
        warnings.simplefilter("error", DeprecationWarning)  # the new shapes never warn
        ref = np.asarray(numbers(new()), complex)
        if with_loop is not None:
            np.testing.assert_array_equal(np.asarray(numbers(with_loop()), complex), ref)
    with pytest.warns(DeprecationWarning, match=rf"{name}\(controller, plant\) is deprecated: the plant goes first"):
        got = old()
    np.testing.assert_array_equal(np.asarray(numbers(got), complex), ref)  # same arithmetic: bit for bit


def test_loop_margins_of_a_loop_records_its_hold():
    tr = clegg.Loop(P, C, 10e3, time_regularization=clegg.TimeRegularization(1e-3))
    assert clegg.loop_margins(tr).w_df_max == pytest.approx(np.pi / 1e-3)
    assert clegg.loop_margins(tr).wc == clegg.loop_margins(P, C).wc
    assert clegg.loop_margins(LOOP).w_df_max == np.inf


def test_hbeta_of_a_loop_adds_the_sampled_check():
    assert clegg.hbeta(LOOP).sampled is not None
    assert clegg.hbeta(P, C).sampled is None


@pytest.mark.parametrize("call, match", [
    (lambda: clegg.loop_margins(C), r"loop_margins: plant is required: .* got only a ResetController"),
    (lambda: clegg.loop_margins(P), r"loop_margins: controller is required: .* got only TransferFunction"),
    (lambda: clegg.hbeta(LOOP, P), r"hbeta: plant and controller must not be given with a clegg.Loop"),
    (lambda: clegg.loop_margins(LOOP, C), r"plant and controller must not be given .* ResetController beside it"),
    (lambda: clegg.loop_margins(P, LOOP), r"a clegg.Loop goes first, alone"),
    (lambda: clegg.theta_n_test(LOOP, W, W), r"plant and controller must not be given"),
    (lambda: clegg.open_loop(LOOP), r"open_loop: omega \(rad/s\) is required"),
    (lambda: clegg.closed_loop_hosidf(P, C), r"closed_loop_hosidf: freqs_hz \(Hz\) is required"),
])
def test_wrong_shapes_say_what_is_expected(call, match):
    with pytest.raises(TypeError, match=match):
        call()
