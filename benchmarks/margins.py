"""Side-by-side time of the SIDF loop margins, in one run on this machine.

    .venv/bin/python benchmarks/margins.py [--quick]

For the paper's mass and stage loops:
1. ``clegg.loop_margins`` (batched Theta over the grid, vectorised crossing refinement,
   grid derived from the loop): median of repeated calls;
2. the previous scalar method (``tests/margins_reference.py``: ``scipy.linalg.expm`` per
   frequency, ``brentq`` per crossing) on the previous fixed grid, 2000 points over
   1e-2 .. 1e6 rad/s (``--quick``: 200 points over 10^1.5 .. 10^4.7, same crossings);
3. python-control's ``stability_margins`` on the linear limit (gamma = 1), beside
   ``clegg.loop_margins`` on the same linear controller.
The script checks that 1 and 2 agree (crossover, margins) to 1e-9 relative and writes
``benchmarks/margins_last_run.json``.
"""
from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import control
import numpy as np

import clegg
from clegg import systems

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "tests"))
from margins_reference import reference_loop_margins  # noqa: E402


def best_of(fn, repeat):
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        out = fn()
        times.append(time.perf_counter() - t0)
    return float(np.median(times)), out


def main(quick=False):
    grid = np.logspace(1.5, 4.7, 200) if quick else np.logspace(-2, 6, 2000)
    loops = {"mass": (systems.mass_controller, systems.mass_plant()),
             "stage": (systems.stage_controller, systems.stage_plant())}
    rows = {}
    for name, (make, P) in loops.items():
        C = make()
        clegg.loop_margins(P, C)  # warm up imports and caches
        t_new, m = best_of(lambda: clegg.loop_margins(P, C), 20)
        t_old, ref = best_of(lambda: reference_loop_margins(C, P, grid), 1)
        new = np.array([m.wc, m.pm_deg, m.gm, m.w_gm])  # gm: the binding one, nearest 0 dB
        old = np.array(ref[:4], float)
        dev = float(np.max(np.abs(new - old) / np.abs(old)))
        if dev > 1e-9:
            raise SystemExit(f"{name}: loop_margins and the scalar method differ by {dev:.2e} relative")
        lin = make(gamma=1.0)
        t_lin, ml = best_of(lambda: clegg.loop_margins(P, lin), 20)
        L = lin.base_linear() * P
        t_pc, pc = best_of(lambda: control.stability_margins(L), 20)
        rows[name] = {"loop_margins_s": t_new, "scalar_method_s": t_old, "speedup": t_old / t_new,
                      "grid_points": int(m.omega.size), "max_rel_dev": dev,
                      "linear_loop_margins_s": t_lin, "python_control_stability_margins_s": t_pc,
                      "linear_wc_rel_dev": abs(ml.wc - pc[4]) / pc[4]}
        print(f"{name:6s} loop_margins {1e3 * t_new:7.1f} ms ({m.omega.size} grid points) | scalar method "
              f"{t_old:7.2f} s ({grid.size} points) | x{t_old / t_new:,.0f} | agree to {dev:.1e} | linear limit: "
              f"loop_margins {1e3 * t_lin:5.1f} ms, python-control stability_margins {1e3 * t_pc:5.1f} ms, "
              f"wc agree to {rows[name]['linear_wc_rel_dev']:.1e}")
    out = Path(__file__).with_name("margins_last_run.json")
    out.write_text(json.dumps({"quick": quick, "loops": rows}, indent=2))


if __name__ == "__main__":
    main(quick="--quick" in sys.argv[1:])
