"""Loops and simulated runs shared by the stepper and C-export tests: the paper's two systems
and controllers with other reset elements (2-state GSORE and CgLp2, PI+CI partial reset, a
Clegg integrator in parallel with a proportional path, the PID before the CgLp so that the
trigger passes through a filter), with quantization, noise, TR on and off, both reset
coordinates."""
import warnings

import control
import numpy as np

import clegg
from clegg import systems

N = 12000           # 1.2 s at 10 kHz: several reference periods, hundreds of resets
LEAD = control.tf([1 / 529.2, 1], [1 / 1679.0, 1])
PI = control.tf([1, 94.25], [1, 0])


def _at_150_hz(C, P):
    """``C`` scaled so that its SIDF loop crosses over at 150 Hz (a stable loop to test with)."""
    wc = 2 * np.pi * 150
    g = abs(complex(np.ravel(clegg.sidf(C, wc))[0]) * complex(control.evalfr(P, 1j * wc)))
    return C.scaled(1 / g)


def controllers():
    P = systems.stage_plant()
    return {
        "gsore": _at_150_hz(clegg.ResetController(clegg.gsore(3000.0, 0.5, 0.5), post=PI * LEAD * LEAD), P),
        "cglp2": _at_150_hz(clegg.ResetController(clegg.cglp2(500.0, 0.7, 800.0, 9420.0, 0.2), post=PI * LEAD), P),
        "pi_ci": _at_150_hz(clegg.ResetController(clegg.pi_ci(1.0, 1 / 94.25, 0.4, 0.3), post=LEAD * LEAD), P),
        "ci_parallel": _at_150_hz(clegg.ResetController(clegg.clegg_integrator(0.0), parallel=1.0,
                                                        post=control.tf([94.25], [1.0]) * LEAD * LEAD), P),
        "pid_first": clegg.cglp_pid(**systems.STAGE["controller"], order="pid-first"),
    }


def paper_loop(system, coords="tustin", delay=0, tr=True, noise=True):
    """The mass loop (9-bit sensor over 5 mm) or the stage (80 nm encoder), white sensor noise
    of a fifth of the step, TR - 5/2 f_c with the paper's 150 Hz."""
    if system == "mass":
        plant, ctrl, qz = systems.mass_plant(), systems.mass_controller(), clegg.Quantizer(full_scale=5000e-6, bits=9)
    else:
        plant, ctrl, qz = systems.stage_plant(), systems.stage_controller(), clegg.Quantizer(q=80e-9)
    nz = clegg.white_noise(qz.q / 5, seed=7) if noise else None
    tr_ = clegg.TimeRegularization.from_crossover(150.0, 2.5) if tr else None
    return clegg.Loop(plant, ctrl, 10e3, clegg.Sensor(qz, nz), tr_, reset_coordinates=coords, delay=delay)


def other_loop(name, coords="tustin", tr=False, delay=0):
    """The stage with one of ``controllers()``, a 10 nm encoder."""
    tr_ = clegg.TimeRegularization(7e-4) if tr else None
    return clegg.Loop(systems.stage_plant(), controllers()[name], 10e3, clegg.Sensor(clegg.Quantizer(q=10e-9)),
                      tr_, reset_coordinates=coords, delay=delay)


def run(loop, f_hz=20.0, n=N):
    """A sampled run with a sinusoidal reference of the loop's scale; it must not diverge."""
    t = np.arange(n) / loop.fs
    amp = 1e-3 if loop.sensor.q > 1e-6 else 30e-6
    with warnings.catch_warnings():
        warnings.simplefilter("error", clegg.DivergenceWarning)
        res = clegg.simulate(loop, t, amp * np.sin(2 * np.pi * f_hz * t))
    assert res.n_resets > 10, "a test run must exercise the reset"
    return res
