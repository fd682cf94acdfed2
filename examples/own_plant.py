"""
Your own plant, end to end
==========================

Your own plant, end to end: design, certify, simulate, S_sigma, time regularization, Monte Carlo,
C code.

The plant is a two-mass stage (motor mass, flexible coupling, load; position measured on the
load) with its resonance at 300 Hz, read by a 10 nm encoder at 20 kHz. Replace ``make_plant``
and the numbers below with your own. Run it from the repository root:

    python examples/own_plant.py            # ~20 s on two cores (longer the first time: numba compiles)
    python examples/own_plant.py --quick    # smaller grids, for a smoke test

It writes into ``results/own_plant/``: ``step.png``, ``s_sigma.png``, ``tune_tr.png``,
``monte_carlo.png``, and the controller's C code in ``c/``.
"""
import math
import pathlib
import shutil
import subprocess
import sys

import matplotlib

matplotlib.use("Agg")  # files only, no window
import control  # noqa: E402
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

import clegg  # noqa: E402

QUICK = "--quick" in sys.argv[1:]
OUT = pathlib.Path("results/own_plant")

FS = 20e3           # sampling frequency, Hz
Q = 10e-9           # encoder resolution, m
M1, M2 = 0.5, 1.5   # motor and load mass, kg
F_RES_HZ = 300.0    # resonance, Hz
ZETA = 0.02         # damping ratio of the coupling


def make_plant(f_res_hz=F_RES_HZ, zeta=ZETA):
    """Force (N) -> load position (m) of a two-mass stage: k / (s^2 (m1 m2 s^2 + c (m1+m2) s + k (m1+m2)))."""
    mu = M1 * M2 / (M1 + M2)                      # the resonance is sqrt(k / mu)
    w = 2 * math.pi * f_res_hz                    # rad/s
    k, c = mu * w * w, 2 * zeta * mu * w          # spring N/m, damper N s/m
    return control.tf([k], [M1 * M2, c * (M1 + M2), k * (M1 + M2), 0.0, 0.0])


def sampled_plant(values):
    """The plant of one Monte Carlo sample: ``values`` holds the drawn ``params`` by name."""
    return make_plant(values["f_res_hz"], values["zeta"])


def main():
    OUT.mkdir(parents=True, exist_ok=True)
    plant = make_plant()

    # 1. design: 40 Hz crossover (well below the resonance: its peak must stay under 0 dB), 40 deg
    d = clegg.design_cglp_pid(plant, fc_hz=40.0, pm_deg=40.0, gamma=0.0, cglp_share=0.5)
    C = d.controller
    print(f"design: fc = {d.fc_hz:.1f} Hz, PM = {d.pm_deg:.1f} deg, K = {d.params['K']:.4g}")

    # 2. certify: H_beta (an LMI) and the theta_N frequency test
    hb = clegg.hbeta(plant, C)
    th = clegg.theta_n_test(plant, C)
    print(f"H_beta: {hb.verdict} ({hb.reason}); theta_N: {th.verdict}")
    if hb.verdict != "certified":
        print("  no certificate: try a smaller cglp_share (less lead from the CgLp), a gamma closer to 1 or "
              "a lower fc_hz and certify again. Both tests are sufficient conditions only (the paper's mass "
              "loop fails them too): the simulations below then show a stable run, not a proof")

    # 3. the loop as it runs: 20 kHz, 10 nm encoder
    sensor = clegg.Sensor(clegg.Quantizer(q=Q))
    loop = clegg.Loop(plant, C, fs=FS, sensor=sensor)

    # 4. step response: 1 um step
    t = np.arange(int(0.05 * FS)) / FS
    res = clegg.simulate(loop, t, np.where(t >= 0.005, 1e-6, 0.0))
    fig, (ax1, ax2) = plt.subplots(2, 1, sharex=True, figsize=(6, 5))
    ax1.plot(res.t * 1e3, res.r * 1e6, label="r")
    ax1.plot(res.t * 1e3, res.y * 1e6, label="y")
    ax1.set_ylabel("position (um)")
    ax1.legend()
    ax2.plot(res.t * 1e3, res.u)
    ax2.set_ylabel("force u (N)")
    ax2.set_xlabel("t (ms)")
    fig.suptitle(f"1 um step: {res.n_resets} resets")
    fig.savefig(OUT / "step.png", dpi=100)
    plt.close(fig)

    # 5. S_sigma with and without time regularization (k = 2.5: rho = 1 / (2 k fc))
    freqs = np.logspace(np.log10(5), np.log10(500), 4 if QUICK else 7)   # Hz (a lower f runs longer)
    amp = 1e-6                                                  # m
    rho = clegg.rho_for(d.fc_hz, 2.5)
    loop_tr = loop.with_(time_regularization=clegg.TimeRegularization(rho))
    ps = clegg.pseudo_sensitivity(loop, freqs, amp)
    ps_tr = clegg.pseudo_sensitivity(loop_tr, freqs, amp)
    fig, ax = plt.subplots(figsize=(6, 4))
    ax.semilogx(freqs, ps.s_meas_db, "o-", label="no TR")
    ax.semilogx(freqs, ps_tr.s_meas_db, "s-", label=f"TR, rho = {rho * 1e3:.2f} ms")
    ax.set_xlabel("f (Hz)")
    ax.set_ylabel("S_sigma (dB)")
    ax.legend()
    fig.savefig(OUT / "s_sigma.png", dpi=100)
    plt.close(fig)

    # 6. choose k: the longest hold whose S_sigma peak stays within 0.5 dB of the loop without TR
    tu = clegg.tune_time_regularization(loop, [1, 2.5, 5] if QUICK else [1, 1.5, 2.5, 4, 6], freqs, amp,
                                        gains=[0.8, 1.2])
    print(f"time regularization: {tu.message}")
    tu.plot().savefig(OUT / "tune_tr.png", dpi=100)
    k = tu.recommended_k if tu.recommended_k is not None else 2.5
    loop_tr = loop.with_(time_regularization=clegg.TimeRegularization(clegg.rho_for(tu.fc_hz, k)))

    # 7. Monte Carlo over the plant's own parameters: plant= builds each sample's plant from the
    #    drawn values of params= (names of your own); gain= still multiplies it
    D = clegg.Distribution
    unc = clegg.Uncertainty(plant=sampled_plant, params={"f_res_hz": D.normal(F_RES_HZ, 15.0),
                                                         "zeta": D.uniform(0.01, 0.04)},
                            gain=D.uniform(0.9, 1.1))
    mc = clegg.monte_carlo(loop_tr, unc, freqs, amp, n=4 if QUICK else 16, seed=0, progress=False)
    sm = mc.summary()
    print(f"Monte Carlo: {sm['n']} samples, S_sigma peak {sm['peak_p5_db']:.1f} / {sm['peak_p50_db']:.1f} / "
          f"{sm['peak_p95_db']:.1f} dB (5/50/95 %), diverged {sm['diverged_fraction']:.0%}")
    mc.plot().savefig(OUT / "monte_carlo.png", dpi=100)

    # 8. C code of the sampled controller, compiled if there is a C compiler
    ex = clegg.export_c(loop_tr, OUT / "c", name="stage_ctrl")
    print(f"C code: {ex.header} and {ex.source}")
    cc = shutil.which("cc")
    if cc is None:
        print("no C compiler (cc) found: the C code was not compiled")
    else:
        obj = OUT / "c" / "stage_ctrl.o"
        subprocess.run([cc, "-std=c99", "-O2", "-ffp-contract=off", "-fno-fast-math", "-Wall", "-Werror",
                        "-c", str(ex.source), "-o", str(obj)], check=True)
        print(f"compiled: {obj}")
    plt.close("all")


if __name__ == "__main__":
    main()
