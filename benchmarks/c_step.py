"""Time per call of the exported C controller step, beside the 100 us budget of a 10 kHz loop.

    python benchmarks/c_step.py

For the paper's two CgLp-PID controllers (mass: 9-bit sensor, stage: 10 nm encoder; TR - 5/2 f_c
with f_c = 150 Hz), exported with clegg.export_c and compiled here with the flags that keep it
bit-identical (cc -std=c99 -O2 -ffp-contract=off -fno-fast-math), side by side in one run:

* C ``NAME_run`` over 1e6 samples in one ctypes call (so the call overhead, ~1 us, is spread
  over a million steps), double and single precision, on
  - the e_meas trace of a simulated run (resets as the loop makes them), and
  - the worst case: an error that changes sign at every sample with the hold passed, so that
    every step takes the reset branch (the export's TR removed for this one);
* the same steps through ``ControllerStepper.run`` (numba, the Python-side baseline), and
  per call through ``ControllerStepper.step`` and ctypes ``NAME_step`` (call overhead included).

The C output is checked equal to clegg's (np.array_equal) before it is timed. Writes
``benchmarks/c_step_last_run.json``.
"""
from __future__ import annotations

import json
import platform
import sys
import tempfile
import time
from pathlib import Path

import numpy as np

import clegg
from clegg import systems
from clegg.export.build import EXACT_FLAGS, CompiledController, compile_shared, find_compiler

N = 1_000_000
BUDGET_S = 100e-6        # one sample period at 10 kHz


def loops():
    tr = clegg.TimeRegularization.from_crossover(150.0, 2.5)
    return {
        "mass": clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
                           clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)), tr),
        "stage": clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3,
                            clegg.Sensor(clegg.Quantizer(q=10e-9)), tr),
    }


def best(fn, repeat=5):
    ts = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        fn()
        ts.append(time.perf_counter() - t0)
    return min(ts)


def measured_trace(loop):
    t = np.arange(N) / loop.fs
    amp = 1e-3 if loop.sensor.q > 1e-6 else 30e-6
    res = clegg.simulate(loop, t, amp * np.sin(2 * np.pi * 20.0 * t))
    return res.e_meas, res.u, res.n_resets


def compiled(loop, out, name, precision):
    ex = clegg.export_c(loop, out, name=name, precision=precision)
    return ex, CompiledController(ex, compile_shared(ex, flags=EXACT_FLAGS))


def cpu_name():
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def main():
    cc = find_compiler()
    out = Path(tempfile.mkdtemp(prefix="clegg_c_step_"))
    rows = []
    for sysname, loop in loops().items():
        e, u_sim, n_resets = measured_trace(loop)
        worst_loop = loop.with_(time_regularization=None)
        e_worst = np.where(np.arange(N) % 2 == 0, 1e-6, -1e-6)
        for precision in ("double", "single"):
            ex, c = compiled(loop, out, f"{sysname}_{precision[0]}", precision)
            exw, cw = compiled(worst_loop, out, f"{sysname}_{precision[0]}_worst", precision)
            c.init()
            u_c = c.run(e)
            if precision == "double" and not np.array_equal(u_c, u_sim):
                sys.exit(f"{sysname}: the C output differs from clegg's; not timing a wrong controller")
            ref = clegg.ControllerStepper(worst_loop)
            for k, x in enumerate(e_worst[:1000]):
                ref.step(x)
                if k > 0 and ref.state.k_last != k:
                    sys.exit(f"{sysname}: the worst-case trace does not reset at sample {k}")
            t_trace = best(lambda: c.run(e)) / N
            t_worst = best(lambda: cw.run(e_worst)) / N
            t_call = best(lambda: [c.step(x) for x in e[:100_000]], 3) / 100_000
            rows.append({"system": sysname, "precision": precision, "resets_in_trace": int(n_resets),
                         "ops_worst": ex.ops.to_dict(), "ops_no_reset": ex.ops_no_reset.to_dict(),
                         "c_run_trace_ns": t_trace * 1e9, "c_run_worst_ns": t_worst * 1e9,
                         "c_step_ctypes_call_ns": t_call * 1e9, "budget_fraction_worst": t_worst / BUDGET_S})
        st = clegg.ControllerStepper(loop)
        st.run(e[:1000])                       # compile
        t_numba = best(lambda: (st.reset_state(), st.run(e)), 3) / N
        t_py = best(lambda: [st.step(x) for x in e[:20_000]], 3) / 20_000
        rows.append({"system": sysname, "precision": "double (ControllerStepper)",
                     "stepper_run_ns": t_numba * 1e9, "stepper_step_call_ns": t_py * 1e9})
    print(f"machine: {cpu_name()}, compiler {cc}, flags {' '.join(EXACT_FLAGS)}")
    print(f"{'system':7s} {'precision':27s} {'ops (worst)':38s} {'ns/step':>9s} {'worst ns':>9s} "
          f"{'% of 100 us':>11s} {'per call ns':>12s}")
    for r in rows:
        if "c_run_trace_ns" in r:
            ops = "{multiplies} mul, {adds} add, {compares} cmp".format(**r["ops_worst"])
            print(f"{r['system']:7s} {r['precision']:27s} {ops:38s} {r['c_run_trace_ns']:9.1f} "
                  f"{r['c_run_worst_ns']:9.1f} {100 * r['budget_fraction_worst']:10.3f}% "
                  f"{r['c_step_ctypes_call_ns']:12.0f}")
        else:
            print(f"{r['system']:7s} {r['precision']:27s} {'':38s} {r['stepper_run_ns']:9.1f} {'':9s} "
                  f"{'':11s} {r['stepper_step_call_ns']:12.0f}")
    result = {"date": time.strftime("%Y-%m-%d"), "cpu": cpu_name(), "python": sys.version.split()[0], "compiler": cc,
              "flags": list(EXACT_FLAGS), "samples": N, "budget_s": BUDGET_S, "rows": rows}
    Path(__file__).with_name("c_step_last_run.json").write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
