"""Which state the reset acts on in sampled mode (docs/notes/sampled-data.md): with
``reset_coordinates="physical"`` the continuous-time state ``x = W^-1 (xi + (T/2) B e)``,
``W = I - A T/2``, jumps exactly as ``A_rho x``; with ``"tustin"`` the Tustin state ``xi`` does."""
import control
import numpy as np
import pytest

import clegg
from clegg import systems
from clegg.discretize import tustin_controller

T = 1e-4
CONTROLLERS = {
    "mass CgLp-PID": systems.mass_controller(),
    "stage CgLp-PID, pid-first": clegg.cglp_pid(**systems.STAGE["controller"], order="pid-first"),
    "CgLp2 with pre and parallel": clegg.ResetController(
        clegg.cglp2(700.0, 0.7, 800.0, 9000.0, 0.3), pre=control.tf([1 / 200.0, 1.0], [1 / 2000.0, 1.0]),
        parallel=control.tf([0.05], [1 / 500.0, 1.0]), post=systems.stage_controller().post),
    "PI+CI": clegg.ResetController(clegg.pi_ci(2.0, 0.01, 0.6, -0.4)),
}


def continuous_state(real, xi, e):
    W = np.eye(real.nstates) - real.A * T / 2
    return np.linalg.solve(W, xi + (T / 2) * real.B[:, 0] * e)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_physical_reset_map_jumps_the_continuous_state_by_A_rho(name):
    real = CONTROLLERS[name].realization()
    dc = tustin_controller(real, T, "physical")
    rng = np.random.default_rng(3)
    for _ in range(5):
        xi, e = rng.standard_normal(real.nstates), rng.standard_normal()
        xi_plus = dc.Rm @ xi + dc.Rn * e
        x, x_plus = continuous_state(real, xi, e), continuous_state(real, xi_plus, e)
        # 1e-12 of |x|: a few products with the well-conditioned W in floating point
        np.testing.assert_allclose(x_plus, real.A_rho @ x, rtol=0, atol=1e-12 * np.max(np.abs(x)))
        # non-resetting states keep their continuous value exactly (rows of A_rho that are I)
        keep = ~real.reset_mask
        np.testing.assert_allclose(x_plus[keep], x[keep], rtol=0, atol=1e-12 * np.max(np.abs(x)))
    # the Tustin coordinates reset xi itself, which moves x differently as soon as W is not I
    dt = tustin_controller(real, T, "tustin")
    xi, e = rng.standard_normal(real.nstates), 1.0
    x_plus = continuous_state(real, dt.Rm @ xi + dt.Rn * e, e)
    assert np.max(np.abs(x_plus - real.A_rho @ continuous_state(real, xi, e))) > 1e-6


def test_continuous_state_is_the_trapezoidal_mean():
    """W^-1 = (I + Ad)/2, so x_k = ((I + Ad) xi_k + Bd e_k)/2: the identity the python-control
    reference uses to recover the continuous state from c2d's matrices alone."""
    real = CONTROLLERS["mass CgLp-PID"].realization()
    dc = tustin_controller(real, T)
    W = np.eye(real.nstates) - real.A * T / 2
    np.testing.assert_allclose(np.linalg.inv(W), (np.eye(real.nstates) + dc.Ad) / 2, rtol=0, atol=1e-13)


@pytest.mark.parametrize("element", [clegg.clegg_integrator(0.3), clegg.gfore(300.0, -0.5)])
def test_kernel_resets_the_continuous_state(element):
    """Observed through the kernel: with a one-state element and unit linear parts, u_k = x_k (C = 1,
    D = 0). Between resets the continuous state of a Tustin controller follows the trapezoidal rule
    (1 - a T/2) x_k = (1 + a T/2) x_{k-1} + b (T/2) (e_{k-1} + e_k); at a reset sample it is then
    multiplied by gamma. Checked at every sample of a closed-loop run, with a quantizer (so that
    resets come often) and the stage plant."""
    gamma = float(element.A_rho[0, 0])
    a, b = float(element.A[0, 0]), float(element.B[0, 0])
    loop = clegg.Loop(systems.stage_plant(), clegg.ResetController(element, post=1e-2), 10e3,
                      clegg.Sensor(clegg.Quantizer(q=1e-7)), reset_coordinates="physical")
    t = np.arange(3000) / loop.fs
    res = clegg.simulate(loop, t, 30e-6 * np.sin(2 * np.pi * 20 * t))
    x = res.u / 1e-2
    e = res.e_meas
    h = loop.T / 2
    flow = ((1 + a * h) * x[:-1] + b * h * (e[:-1] + e[1:])) / (1 - a * h)
    reset = np.isin(t[1:], res.reset_times)
    assert reset.sum() > 5  # measured 11
    want = np.where(reset, gamma * flow, flow)
    # round-off only: the kernel runs the same arithmetic in another order (1e-12 of the scale)
    np.testing.assert_allclose(x[1:], want, rtol=0, atol=1e-12 * np.max(np.abs(x)))
    # the Tustin coordinates break this identity at the reset samples (and only there)
    tus = clegg.simulate(loop.with_(reset_coordinates="tustin"), t, 30e-6 * np.sin(2 * np.pi * 20 * t))
    xt, et = tus.u / 1e-2, tus.e_meas
    flow_t = ((1 + a * h) * xt[:-1] + b * h * (et[:-1] + et[1:])) / (1 - a * h)
    rt = np.isin(t[1:], tus.reset_times)
    np.testing.assert_allclose(xt[1:][~rt], flow_t[~rt], rtol=0, atol=1e-12 * np.max(np.abs(xt)))
    assert np.max(np.abs(xt[1:][rt] - gamma * flow_t[rt])) > 1e-6 * np.max(np.abs(xt))
