"""First-call time of the simulation for a new plant/controller state count, and the loop-steps
per second of the generic (array) and the unrolled scalar kernel side by side.

    python benchmarks/compile_times.py [--pairs 2x4,4x5,6x6,8x4,8x6] [--src DIR ...] [--rates]
                                       [--lanes]    # minutes; writes compile_times_last_run.json

numba compiles the unrolled kernels once per (plant states, controller states) pair and keeps
them in its disk cache; clegg runs the generic kernel (one compile for every order) for a pair
whose unrolled kernel is not compiled yet, unless the work pays for the compile
(``clegg.simulation.paths``). For each pair and each source tree (``--src``: the ``src``
folder of a clegg checkout, e.g. an older commit exported with ``git archive``; default this
tree) this script starts fresh interpreters with an empty ``NUMBA_CACHE_DIR`` and times in
them: ``import clegg`` and building the loop; the first and second ``clegg.simulate`` of 2,000
samples; in another fresh interpreter (an empty cache again) the first and second
``clegg.pseudo_sensitivity`` of 3 frequencies; and records the compile notices printed. The
generic kernel's own one compile is a separate figure: it is charged to the first pair of a
tree (later pairs share the cache of the first within ``--shared-cache``). With ``--rates``,
for every pair, the loop-steps per CPU-second of both scalar specialisations on one loop of
400,000 samples (one thread, best of 5). The plants are ``1/s^2`` times
``n/2 - 1`` lightly damped resonances, the controllers the paper's mass CgLp-PID (4 states)
with a first- or second-order reset-shaping filter (5, 6 states).
"""
from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

BUILD = r"""
import json, sys, time
t0 = time.perf_counter()
import control
import numpy as np
import clegg
from clegg import systems
npl, nc, what = int(sys.argv[1]), int(sys.argv[2]), sys.argv[3]
P = systems.mass_plant()
for i in range(npl // 2 - 1):
    w = 2e3 * (i + 1) * 2 * np.pi
    P = P * control.tf([w * w], [1.0, 0.04 * w, w * w])
shaping = {4: 1.0, 5: control.tf([1.0], [1 / 5e3, 1.0]),
           6: control.tf([1.0], [1 / 5e3 ** 2, 2 * 0.7 / 5e3, 1.0])}[nc]
C = clegg.cglp_pid(**{**systems.MASS["controller"], "shaping": shaping})
loop = clegg.Loop(P, C, 10e3)
assert loop.plant.nstates == npl and C.nstates == nc, (loop.plant.nstates, C.nstates)
import warnings
warnings.simplefilter("ignore")
from clegg import progress
progress.notices_on_stderr(True)
"""

FIRST_CALLS = BUILD + r"""
t = np.arange(2000) / loop.fs
r = 1e-6 * np.sin(2 * np.pi * 20 * t)
f = [50.0, 200.0, 800.0]
def call():
    if what == "simulate":
        clegg.simulate(loop, t, r)
    else:
        clegg.pseudo_sensitivity(loop, f, 1e-6)
t1 = time.perf_counter()
call()
t2 = time.perf_counter()
sys.stderr.write("== first call\n")
call()
t3 = time.perf_counter()
sys.stderr.write("== second call\n")
row = {"import_and_build_s": t1 - t0, "first_call_s": t2 - t1, "second_call_s": t3 - t2}
if len(sys.argv) > 4:  # the lane kernel: an S_sigma sweep of 32 frequencies
    f = np.linspace(20.0, 1000.0, 32)
    t4 = time.perf_counter()
    clegg.pseudo_sensitivity(loop, f, 1e-6, max_steps=10**12)
    t5 = time.perf_counter()
    sys.stderr.write("== lanes first call\n")
    clegg.pseudo_sensitivity(loop, f, 1e-6, max_steps=10**12)
    row.update(lanes_first_call_s=t5 - t4, lanes_second_call_s=time.perf_counter() - t5)
print(json.dumps(row))
"""

RATES = BUILD + r"""
from clegg.simulation import batch
a = batch.loop_arrays(loop)
N = 400_000
r = 1e-6 * np.sin(2 * np.pi * 20 * np.arange(N) / loop.fs)
row = {}
for name, generic in (("generic", True), ("unrolled", False)):
    batch.simulate_traces(a, r[:1000], None, 1.0, generic=generic)     # compile
    best = float("inf")
    for _ in range(5):
        t0 = time.process_time()
        batch.simulate_traces(a, r, None, 1.0, generic=generic)
        best = min(best, time.process_time() - t0)
    row[f"{name}_steps_per_s"] = N / best
print(json.dumps(row))
"""

NEXT = {"first call": "second_call", "second call": "lanes_first_call", "lanes first call": "lanes_second_call"}


def child(code, args, src, cache):
    env = {**os.environ, "NUMBA_CACHE_DIR": cache, "PYTHONPATH": str(src)}
    out = subprocess.run([sys.executable, "-c", code, *map(str, args)], env=env, capture_output=True, text=True,
                         check=True)
    row = json.loads(out.stdout.strip().splitlines()[-1])
    segments, name = {}, "first_call"
    for line in out.stderr.splitlines():
        if line.startswith("== "):
            name = NEXT[line[3:]]
        elif line.startswith("clegg: "):
            segments.setdefault(name, []).append(line)
    for name in ("first_call", "second_call", "lanes_first_call", "lanes_second_call"):
        row[f"notice_{name}"] = segments.get(name, [])
    return row


def first_calls(npl, nc, src, what, lanes=False, cache=None):
    """One fresh interpreter: the first and second call of ``what`` (an empty cache unless
    ``cache`` names one)."""
    args = [npl, nc, what] + (["lanes"] if lanes else [])
    if cache is not None:
        return child(FIRST_CALLS, args, src, cache)
    with tempfile.TemporaryDirectory(prefix="clegg-numba-cache-") as tmp:
        return child(FIRST_CALLS, args, src, tmp)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--pairs", default="2x4,4x5,6x6,8x4,8x6",
                    help="plant x controller state counts (controller 4, 5 or 6)")
    ap.add_argument("--src", action="append", default=None,
                    help="a clegg src folder to time (repeatable; default: this tree's)")
    ap.add_argument("--what", default="simulate,sigma", help="simulate, sigma or both")
    ap.add_argument("--rates", action="store_true", help="also the generic and unrolled loop-steps/s per pair")
    ap.add_argument("--rates-only", action="store_true", help="only those")
    ap.add_argument("--lanes", action="store_true",
                    help="also time the lane kernel's first S_sigma sweep (32 frequencies) for the first pair")
    ap.add_argument("--shared-cache", action="store_true",
                    help="one cache per tree for all pairs (after the first pair, kernels that serve every "
                         "order, such as the generic one, are cached)")
    ap.add_argument("--out", default=str(Path(__file__).with_name("compile_times_last_run.json")))
    args = ap.parse_args(argv)
    pairs = [tuple(int(x) for x in p.split("x")) for p in args.pairs.split(",")]
    srcs = args.src or [str(Path(__file__).resolve().parents[1] / "src")]
    whats = args.what.split(",")
    rows = []
    print(f"load average {os.getloadavg()[0]:.1f}")
    print(f"{'tree':>24s} {'call':>8s} {'plant':>5s} {'ctrl':>4s} {'import+build s':>14s} {'first call s':>12s} "
          f"{'second call ms':>14s}  notice")
    # the trees interleaved pair by pair, so that they see the same load
    shared = {src: tempfile.mkdtemp(prefix="clegg-numba-shared-") for src in srcs}
    for i, (npl, nc) in enumerate([] if args.rates_only else pairs):
        for what in whats:
            for src in srcs:
                r = first_calls(npl, nc, src, what, lanes=args.lanes and i == 0 and what == "sigma",
                                cache=shared[src] if args.shared_cache else None)
                r.update(src=src, call=what, plant_states=npl, controller_states=nc, load=os.getloadavg()[0])
                rows.append(r)
                second = (" (and before the second call: " + str(r["notice_second_call"]) + ")"
                          if r["notice_second_call"] else "")
                print(f"{src[-24:]:>24s} {what:>8s} {npl:5d} {nc:4d} {r['import_and_build_s']:14.2f} "
                      f"{r['first_call_s']:12.1f} {1e3 * r['second_call_s']:14.2f}  "
                      f"{' | '.join(r['notice_first_call']) or 'no notice'}{second}", flush=True)
                if "lanes_first_call_s" in r:
                    print(f"      lane kernel: first S_sigma sweep {r['lanes_first_call_s']:.1f} s, second "
                          f"{r['lanes_second_call_s']:.2f} s  {' | '.join(r['notice_lanes_first_call'])}",
                          flush=True)
    for d in shared.values():
        shutil.rmtree(d, ignore_errors=True)
    if len(srcs) == 2 and rows:
        print(f"first call, {srcs[0][-24:]} / {srcs[1][-24:]}:")
        by = {(r["src"], r["call"], r["plant_states"], r["controller_states"]): r["first_call_s"] for r in rows}
        for npl, nc in pairs:
            print(f"{npl:5d} {nc:4d}  " + "  ".join(
                f"{what} {by[(srcs[0], what, npl, nc)] / by[(srcs[1], what, npl, nc)]:5.1f}x" for what in whats))
    rates = []
    if args.rates or args.rates_only:
        print(f"{'plant':>5s} {'ctrl':>4s} {'generic steps/s':>16s} {'unrolled steps/s':>17s} {'ratio':>6s}")
        with tempfile.TemporaryDirectory(prefix="clegg-numba-cache-") as tmp:
            for npl, nc in pairs:
                r = child(RATES, [npl, nc, "rates"], srcs[-1], tmp)
                r.update(plant_states=npl, controller_states=nc, load=os.getloadavg()[0])
                rates.append(r)
                print(f"{npl:5d} {nc:4d} {r['generic_steps_per_s']:16.3g} {r['unrolled_steps_per_s']:17.3g} "
                      f"{r['unrolled_steps_per_s'] / r['generic_steps_per_s']:6.2f}", flush=True)
    result = {"date": time.strftime("%Y-%m-%d"), "python": sys.version.split()[0],
              "load_average": os.getloadavg(), "rows": rows, "rates": rates}
    Path(args.out).write_text(json.dumps(result, indent=2))


if __name__ == "__main__":
    main()
