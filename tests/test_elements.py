import control
import numpy as np
import pytest
from bad_input_cases import refuses

import clegg


def test_element_matrices_match_spec():
    ci = clegg.clegg_integrator(0.3)
    assert ci.A_rho[0, 0] == 0.3 and ci.A[0, 0] == 0
    cg = clegg.cglp(160.0, 172.0, 9420.0, 0.5)
    np.testing.assert_array_equal(cg.A, [[-160, 0], [9420, -9420]])
    np.testing.assert_allclose(cg.C, [[9420 / 172, 1 - 9420 / 172]])
    np.testing.assert_array_equal(cg.A_rho, np.diag([0.5, 1.0]))
    assert cg.reset_states.tolist() == [0]
    so = clegg.gsore(10.0, 0.5, -0.2)
    np.testing.assert_array_equal(so.A, [[0, 1], [-100, -10]])
    np.testing.assert_array_equal(so.A_rho, -0.2 * np.eye(2))
    pc = clegg.pi_ci(2.0, 0.5, 0.25, 0.0)
    np.testing.assert_allclose(pc.C, [[4 * 0.75, 4 * 0.25]])
    assert pc.D[0, 0] == 2.0 and pc.reset_states.tolist() == [1]


def test_cglp_base_linear_is_lowpass_times_lead():
    cg = clegg.cglp(160.0, 172.0, 9420.0, 1.0)
    ref = control.tf([1], [1 / 160, 1]) * control.tf([1 / 172, 1], [1 / 9420, 1])
    w = np.logspace(0, 5, 40)
    np.testing.assert_allclose(cg.base_linear()(1j * w), ref(1j * w), rtol=1e-10)


def test_cglp2_base_linear():
    cg = clegg.cglp2(150.0, 0.7, 170.0, 2000.0, 0.0)
    s = control.tf("s")
    ref = (150**2 / (s**2 + 2 * 0.7 * 150 * s + 150**2)) * \
        ((s**2 / 170**2 + 2 * 0.7 * s / 170 + 1) / (s**2 / 2000**2 + 2 * s / 2000 + 1))
    w = np.logspace(0, 5, 40)
    np.testing.assert_allclose(cg.base_linear()(1j * w), ref(1j * w), rtol=1e-9)
    assert cg.reset_states.tolist() == [0, 1]


def test_controller_realization_orders_reset_states_last(mass_controller):
    r = mass_controller.realization()
    assert r.n_reset == 1
    assert r.reset_mask.tolist() == [False] * (r.nstates - 1) + [True]
    w = np.logspace(0, 4, 30)
    ref = (mass_controller.reset.base_linear() * mass_controller.post)(1j * w)
    np.testing.assert_allclose(mass_controller.base_linear()(1j * w), ref, rtol=1e-9)


@pytest.mark.parametrize("call, arg", [
    (lambda: clegg.gfore(10.0, 1.5), "gamma"),
    (lambda: clegg.gfore(-10.0, 0.0), "wr"),
    (lambda: clegg.gfore(float("nan"), 0.0), "wr"),
    (lambda: clegg.clegg_integrator(-1.01), "gamma"),
    (lambda: clegg.gsore(10.0, 0.0, 0.0), "beta_r"),
    (lambda: clegg.pi_ci(1.0, 1.0, 1.2), "p_r"),
    (lambda: clegg.cglp(0.0, 10.0, 100.0), "wr_alpha"),
    (lambda: clegg.cglp(10.0, 10.0, float("inf")), "wf"),
    (lambda: clegg.ResetElement([[1, 2]], [[1]], [[1]], [[0]], [[0]]), "A"),
    (lambda: clegg.ResetElement([[1]], [[1], [2]], [[1]], [[0]], [[0]]), "B"),
    (lambda: clegg.ResetElement([[-1]], [[1]], [[1]], [[0]], [[0, 0]]), "A_rho"),
    (lambda: clegg.ResetElement(np.diag([-1.0, -2.0]), [[1], [1]], [[1, 1]], [[0]], [[1, 0], [0.5, 0]]), "A_rho"),
    (lambda: clegg.sidf(clegg.gfore(1.0), [-1.0]), "omega"),
    (lambda: clegg.sidf(clegg.gfore(1.0), [np.nan]), "omega"),
    (lambda: clegg.hosidf(clegg.gfore(1.0), 1.0, 0), "n"),
    (lambda: clegg.ResetController(clegg.gfore(1.0), post=control.tf([1, 0], [1])), "post"),
    (lambda: clegg.ResetController(clegg.gfore(1.0), pre=([1, 0, 0], [1, 1])), "pre"),
    (lambda: clegg.cglp_pid(1, 1, 1, 1, 1, 1, 1, 0, order="middle"), "order"),
])
def test_bad_input_names_the_argument(call, arg):
    with pytest.raises((ValueError, TypeError), match=arg):
        call()


def test_type_errors():
    with pytest.raises(TypeError, match="gamma"):
        clegg.gfore(1.0, "half")
    with pytest.raises(TypeError, match="reset"):
        clegg.ResetController(control.tf([1], [1, 1]))
    with pytest.raises(TypeError, match="obj"):
        clegg.sidf("CI", 1.0)


def test_with_gamma_and_repr():
    el = clegg.cglp(160.0, 172.0, 9420.0, 0.0).with_gamma(0.5)
    assert el.A_rho[0, 0] == 0.5 and el.A_rho[1, 1] == 1.0
    assert "CgLp" in repr(el)
    with pytest.raises(ValueError, match="no resetting state"):
        clegg.gfore(1.0, 1.0).with_gamma(0.2)


# ---------------------------------------------------------------- bad inputs
BAD_INPUTS = [
    ("ResetElement A complex", lambda: clegg.ResetElement([[-1.0 + 1j]], [[1.0]], [[1.0]], [[0.0]], [[0.0]]),
     TypeError, r"A must be real numbers \(a matrix\) .*complex"),
    ("ResetElement A_rho [[True]]", lambda: clegg.ResetElement([[-1.0]], [[1.0]], [[1.0]], [[0.0]], [[True]]),
     TypeError, "A_rho must be .*booleans"),
]


@pytest.mark.parametrize("call, exc, match", [c[1:] for c in BAD_INPUTS], ids=[c[0] for c in BAD_INPUTS])
def test_bad_input_case(call, exc, match):
    refuses(call, exc, match)
