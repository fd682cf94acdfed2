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


# ----------------------------------------------------------------------------- fixed point

#: Reset laws of the fixed-point cases (delta in the trigger's unit: the mass loop's trigger is e).
FIXED_LAWS = {"zero_crossing": lambda amp: clegg.ZeroCrossing(), "band": lambda amp: clegg.ResetBand(0.2 * amp),
              "hysteresis": lambda amp: clegg.Hysteresis(0.3 * amp), "sector": lambda amp: clegg.SectorReset(0.0)}
FIXED_AMP = 1e-4     # the error's sinusoid, m (the mass loop's scale)


def fixed_errors(n=20000, amp=FIXED_AMP, seed=5):
    """A long error sequence: a slow sinusoid (resets at its crossings), a faster one, white noise
    and a few spikes of 30 x the amplitude (they overflow the input word and kick the states)."""
    rng = np.random.default_rng(seed)
    k = np.arange(n)
    e = amp * (np.sin(2 * np.pi * 0.002 * k) + 0.3 * np.sin(2 * np.pi * 0.031 * k)) \
        + 0.05 * amp * rng.standard_normal(n)
    spikes = rng.choice(n, size=max(1, n // 2000), replace=False)
    e[spikes] += 30 * amp * rng.choice([-1.0, 1.0], size=spikes.size)
    return e


def fixed_loop(law="zero_crossing", rounding="round", overflow="saturate", coords="tustin", tr=True, delay=0,
               word=16, squeeze=4.0, accumulator_bits=None, guard_bits=None):
    """The mass loop with a ``FixedPoint`` of ``word``-bit words sized from a double-precision run
    on ``fixed_errors()``: the input and the output with one bit of headroom over their largest
    value without the spikes, the states ``squeeze`` x too small (they overflow), sums of
    ``word + 12`` bits (6 guard bits) unless given."""
    loop = paper_loop("mass", coords, delay=delay, tr=tr, noise=False).with_(reset_law=FIXED_LAWS[law](FIXED_AMP))
    es = fixed_errors()
    st = clegg.ControllerStepper(loop)
    u, xmax = 0.0, np.zeros(st.nstates)
    for chunk in np.array_split(np.clip(es, -1.5 * FIXED_AMP, 1.5 * FIXED_AMP), 200):
        u = max(u, float(np.max(np.abs(st.run(chunk)))))
        xmax = np.maximum(xmax, np.abs(st.state.x))
    xmax = np.where(xmax > 0, xmax / squeeze, 1.0)

    def frac(m):
        return int(word - 2 - np.floor(np.log2(m)))

    fp = clegg.FixedPoint(word, frac(1.5 * FIXED_AMP), states=(word, [frac(m) for m in xmax]),
                          output=(word, frac(u)),
                          accumulator_bits=word + 12 if accumulator_bits is None else accumulator_bits,
                          guard_bits=guard_bits, rounding=rounding, overflow=overflow)
    return loop.with_(arithmetic=fp)


def fixed_reference(loop, e):
    """A plain Python loop over ``controller_step_fixed`` (the one integer step) on the errors ``e``
    (floats), from the loop's freshly quantized coefficients: per sample ``U``, the state ``X``
    after it, whether it reset, and the overflows counted so far."""
    from clegg.simulation import fixed_step, pack
    a = pack.loop_arrays(loop)
    fc = fixed_step.fixed_coefficients(a, loop.arithmetic)
    C, SH = fixed_step.step_arguments(fc)
    X = np.zeros(a.Ka.shape[0], np.int64)
    ls, armed, k_last, total = 0.0, 0.0, pack.NO_RESET_YET, 0
    U, Xs, resets, ovs = [], [], [], []
    for k, ek in enumerate(e):
        _, Uk, X, r, ls, armed, k_last, ov = fixed_step.controller_step_fixed(
            C, SH, a.law, fc.delta, X, float(ek), ls, armed, k, k_last, a.hold_samples, fc.f_in, fc.f_out, fc.guard,
            fc.words, fc.rounding, fc.overflow)
        total += ov
        U.append(int(Uk))
        Xs.append(X.copy())
        resets.append(bool(r))
        ovs.append(total)
    return np.array(U, np.int64), np.array(Xs), np.array(resets), np.array(ovs), fc
