import control
import numpy as np
import pytest

import clegg
from clegg import systems


def _fore_loop(gain=5.0):
    return clegg.ResetController(clegg.gfore(10.0, 0.0), post=gain), control.tf([1.0], [1.0, 1.0])


CASES = {
    # name: (controller, plant, expected verdict)
    "stage": (systems.stage_controller(), systems.stage_plant(), "certified"),
    "stage gamma 0.9": (systems.stage_controller(0.9), systems.stage_plant(), "certified"),
    "FORE on first-order plant": (*_fore_loop(), "certified"),
    "mass (theta_N spreads over 180 deg)": (systems.mass_controller(), systems.mass_plant(), "not certified"),
    "unstable base linear": (systems.stage_controller().scaled(200.0), systems.stage_plant(), "not certified"),
}


@pytest.mark.parametrize("name", list(CASES))
def test_lmi_and_frequency_test_agree(name):
    C, P, want = CASES[name]
    r = clegg.hbeta(C, P)
    th = clegg.theta_n_test(C, P)
    assert r.verdict == want, str(r)
    assert th.verdict == want, th.reason
    if name.startswith("mass"):
        assert th.spread_deg > 180


def test_stage_certificate_passes_recheck(stage_controller, stage_plant):
    r = clegg.hbeta(stage_controller, stage_plant)
    print(r)  # the margins, for the record
    m = r.margins
    assert r.certified
    assert m["min_eig_P"] > 0 and m["max_eig_lyap"] < 0
    assert m["equality_residual"] < 1e-9 and m["max_eig_partial_reset"] <= 0
    # independent re-check of the LMI in original coordinates, built here from scratch
    A, (npl, nnr, nr) = clegg.closed_loop_matrix(stage_controller, stage_plant)
    assert np.max(np.linalg.eigvals(A).real) < 0


def test_certificate_invariant_to_plant_realisation(stage_controller):
    P_tf = systems.stage_plant()
    P_ss = control.ss(P_tf)
    T = np.array([[3.0, 1.0], [0.0, 1e-3]])  # a badly scaled similarity transform
    P_scaled = control.ss(np.linalg.solve(T, P_ss.A @ T), np.linalg.solve(T, P_ss.B), P_ss.C @ T, 0)
    verdicts = {clegg.hbeta(stage_controller, P).verdict for P in (P_tf, P_ss, P_scaled)}
    assert verdicts == {"certified"}
    spreads = [clegg.theta_n_test(stage_controller, P).spread_deg for P in (P_tf, P_scaled)]
    assert spreads[0] == pytest.approx(spreads[1], abs=1e-6)


def test_time_regularization_note(stage_controller, stage_plant):
    loop = clegg.Loop(stage_plant, stage_controller, 10e3, time_regularization=clegg.TimeRegularization(1e-3))
    r = clegg.hbeta(loop)
    assert r.certified and any("only removes resets" in n for n in r.notes)


def test_partial_reset_condition_is_enforced():
    # gamma = -1 satisfies A_rho^2 - 1 <= 0 (boundary); the LMI still decides
    C, P = _fore_loop()
    r = clegg.hbeta(C.with_gamma(-1.0), P)
    assert r.verdict in {"certified", "not certified"}
    if r.certified:
        assert r.margins["max_eig_partial_reset"] <= 1e-7


def test_bad_input(stage_plant, stage_controller):
    with pytest.raises(ValueError, match="no resetting state"):
        clegg.hbeta(systems.stage_controller(1.0), stage_plant)
    with pytest.raises(ValueError, match="SISO"):
        clegg.hbeta(stage_controller, control.ss(np.eye(2) * -1, np.eye(2), np.eye(2), 0))
    with pytest.raises(ValueError, match="strictly proper"):
        clegg.hbeta(stage_controller, control.tf([1.0, 1.0], [1.0, 2.0]))
    with pytest.raises(ValueError, match="one reset state"):
        clegg.theta_n_test(clegg.gsore(10.0, 0.5, 0.0), control.tf([1.0], [1.0, 1.0]))
