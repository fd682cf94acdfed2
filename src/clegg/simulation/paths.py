"""Which kernel runs a batch: the generic scalar kernel, the unrolled scalar kernel or the lane
kernel -- the same numbers bit for bit, at different speeds and compile costs. A batch of
fixed-point loops (``Loop.arithmetic``) has one path, the fixed-point kernel (``FIXED``).

* The generic scalar kernel (``scalar.run_batch`` with zero *arrays* as shape markers) is
  compiled once for every plant and controller order and kept in numba's disk cache.
* The unrolled scalar kernel (zero *tuples*: every product unrolled) runs a loop-step
  ``1 / GENERIC_COST`` of the generic one's time, but is compiled once per (plant states,
  controller states) pair, for seconds to minutes (``compile_notice.estimate_s``).
* The lane kernel (batches of many loops) runs a loop-step in ``LANES_COST`` of the unrolled
  scalar kernel's time; it is compiled per pair and per variant (noise, tables), about
  ``compile_notice.LANES_FACTOR`` times as long.

``choose`` takes the path of least expected time: for each candidate, the compile it still needs
(none when it is in this process or in numba's disk cache) plus the expected loop-steps at its
cost per step. The expected loop-steps of a call are its own plus those already run in this
process for the same orders (the rent-or-buy rule: a kernel is compiled once the time lost on the
slower path would have paid for its compile, so a series of short runs costs at most about twice
what knowing the total in advance would have). Times are counted in unrolled-scalar loop-steps
(``UNROLLED_STEPS_PER_S``), which makes the rule independent of the machine's speed and
load. ``compile_kernels(loop)`` compiles the unrolled kernels of a loop's orders on request.
"""
from __future__ import annotations

import threading

from .. import _validate as V

#: CPU time per loop-step of the generic scalar kernel, relative to the unrolled one: 2.2-2.5
#: (0.74-1.9e7 against 1.9-4.5e7 loop-steps per CPU-second for 8- down to 2-state plants with
#: 4-6-state controllers, AMD EPYC; ``benchmarks/compile_times.py --rates``). The figure of the
#: larger orders, whose compiles cost most.
GENERIC_COST = 2.5
#: ... of the lane kernel, relative to the unrolled scalar kernel, by the CPU's widest vectors:
#: 2.4-2.7x its loop-steps per CPU-second on the S_sigma sweeps on an AVX2 machine (AMD EPYC),
#: 2.9x with AVX-512 (``benchmarks/lanes.py``; the lower figure of each; 1.4-1.6x with Gaussian
#: sensor noise on both).
LANES_COST = {"avx512f": 1 / 2.9, "avx2": 1 / 2.4}
#: ... on a CPU with neither.
LANES_COST_OTHER = 1.0
#: ``auto``: ``choose`` weighs compiles against the work; ``fast``: the fastest path is always
#: taken, compiled when it is not (for long sessions such as ``clegg paper``).
POLICIES = ("auto", "fast")
#: Loop-steps per CPU-second of the unrolled scalar kernel on the machine whose compile times
#: ``compile_notice.estimate_s`` quotes (1.8-4.1e7; ``benchmarks/compile_times.py --rates``):
#: converts a compile into the loop-steps it costs, so that the rule holds whatever the machine's
#: speed. With it, the unrolled kernel pays from ~2.5e8 loop-steps of a 2 + 4-state loop (~6e8 for
#: 8 + 6), the lane kernel (AVX2) from ~2e9.
UNROLLED_STEPS_PER_S = 3e7

GENERIC, UNROLLED, LANES = "generic", "unrolled", "lanes"
#: The fixed-point kernel (``clegg.simulation.fixed``): the one path of a batch whose loops have
#: ``arithmetic=FixedPoint(...)``, compiled once for every order, never chosen for another batch.
FIXED = "fixed"

_lock = threading.Lock()
_ready = set()        # kernels run (so compiled) in this process: (path, npl, nc, variant)
_on_disk = {}         # the same keys -> whether numba's disk cache holds them (checked once)
_steps = {}           # loop-steps run in this process per (npl, nc) and per lane variant
_compiled = []        # keys compiled in this process, in order
_policy = ["auto"]
_lanes_cost = []


def compiled():
    """The kernel keys ``(path, npl, nc, variant)`` compiled in this process, in order."""
    return list(_compiled)


def kernel_policy(policy=None):
    """Read or set how the simulation chooses its kernels; returns the setting before the call.

    Parameters
    ----------
    policy : {"auto", "fast"}, optional
        ``"auto"`` (default): a loop whose unrolled kernels are not compiled runs on the generic
        kernel unless the run is long enough to pay for their compile; ``"fast"``: the fastest
        kernel always, compiled first if need be (the choice of long sessions). The numbers are
        the same either way. ``None`` leaves the setting as it is.

    Returns
    -------
    str
        The setting before the call.
    """
    old = _policy[0]
    if policy is not None:
        _policy[0] = V.choice("policy", policy, set(POLICIES))
    return old


def lanes_cost():
    """``LANES_COST`` for this CPU (read from llvmlite once)."""
    if not _lanes_cost:
        cost = LANES_COST_OTHER
        try:
            import llvmlite.binding as ll
            features = ll.get_host_cpu_features()
            cost = next((c for f, c in LANES_COST.items() if features.get(f)), LANES_COST_OTHER)
        except Exception:  # noqa: BLE001 -- an unknown llvmlite: the conservative figure
            pass
        _lanes_cost.append(cost)
    return _lanes_cost[0]


def compile_steps(path, npl, nc):
    """The compile of ``path`` for a ``npl``-state plant and a ``nc``-state controller, in
    unrolled-scalar loop-steps."""
    from .compile_notice import GENERIC_COMPILE_S, estimate_s
    s = GENERIC_COMPILE_S if path in (GENERIC, FIXED) else estimate_s(npl, nc, "lanes" if path == LANES else "scalar")
    return s * UNROLLED_STEPS_PER_S


def step_cost(path):
    """CPU time of one loop-step on ``path``, in unrolled-scalar loop-steps."""
    if path == LANES:
        return lanes_cost()
    return {GENERIC: GENERIC_COST, FIXED: GENERIC_COST, UNROLLED: 1.0}[path]


def is_ready(key, dispatcher, args):
    """Whether the kernel ``key = (path, npl, nc, variant)`` runs without compiling: it ran in
    this process, or numba's disk cache holds it for ``args`` (read once per process)."""
    if key in _ready:
        return True
    known = _on_disk.get(key)
    if known is None:
        from .compile_notice import will_compile
        known = _on_disk[key] = not will_compile(dispatcher, args)
    return known


def mark_ready(key):
    """``key`` has run in this process (it is compiled); records whether this compiled it."""
    with _lock:
        if key not in _ready:
            _ready.add(key)
            if not _on_disk.get(key, False):
                _compiled.append(key)


def count(key, n):
    """Add ``n`` loop-steps to the work run in this process under ``key``."""
    with _lock:
        _steps[key] = _steps.get(key, 0) + int(n)


def steps_run(key):
    """Loop-steps run in this process under ``key``."""
    return _steps.get(key, 0)


def choose(candidates, npl, nc, steps):
    """The candidate path of least expected time for ``steps`` loop-steps.

    ``candidates`` maps each path to whether it is ready (compiled). Returns ``(path, why)``:
    ``why`` says, in a few words, why a compile is worth it or why the faster path is not taken
    (empty when the path is ready and the fastest)."""
    if _policy[0] == "fast":
        cost = {p: step_cost(p) for p in candidates}
    else:
        cost = {p: (0.0 if ready else compile_steps(p, npl, nc)) + steps * step_cost(p)
                for p, ready in candidates.items()}
    best = min(cost, key=lambda p: (cost[p], step_cost(p)))
    faster = [p for p in candidates if step_cost(p) < step_cost(best)]
    if not candidates[best]:
        why = f"the run's ~{steps:.2g} loop-steps pay for it"
        if best == GENERIC:
            why = "once for every plant and controller order"
    elif faster:
        p = min(faster, key=step_cost)
        why = (f"its {_NAMES[p]} runs {step_cost(best) / step_cost(p):.1f}x faster per step but is not compiled; "
               f"worth it from ~{_break_even(best, p, npl, nc):.2g} loop-steps")
    else:
        why = ""
    return best, why


def _break_even(slow, fast, npl, nc):
    return compile_steps(fast, npl, nc) / (step_cost(slow) - step_cost(fast))


_NAMES = {GENERIC: "generic kernel", UNROLLED: "unrolled kernel", LANES: "lane kernel", FIXED: "fixed-point kernel"}
