"""Say so before numba compiles a kernel specialisation, instead of pausing silently.

The unrolled kernels are compiled once per (plant states, controller states) pair (and, for the
lane kernel, per noise/table variant), the generic scalar kernel once for every pair; all are
kept in numba's disk cache (``NUMBA_CACHE_DIR``, by default ``__pycache__`` next to the kernel
files). A call that needs a kernel in neither this process nor that cache compiles for 10-30 s
(2-5x that on a loaded machine; ``clegg.simulation.paths`` decides which kernel a call takes).
Before such a call one line says which kernel and why::

    clegg: compiling the simulation kernel for a 6-state plant and a 5-state controller, once
    (~21 s): the run's ~2e+08 loop-steps pay for it

and a loop that runs on the generic kernel because its unrolled kernel is not compiled is named
once per process::

    clegg: running the generic simulation kernel for a 6-state plant and a 5-state controller:
    its unrolled kernel runs 2.5x faster per step but is not compiled; worth it from ~4e+08
    loop-steps (clegg.simulation.compile_kernels(loop) compiles it, ~21 s)

(each one line).

It always goes to the ``logging`` logger ``clegg.simulation`` at INFO (invisible unless the
application configures logging); it is also printed on stderr when clegg's progress output is
on: in the ``clegg`` command (unless ``--quiet``), in calls that show progress
(``progress=True``), and after ``clegg.progress.notices_on_stderr(True)``. When it is done, the
time the compile took is logged at INFO.

Whether a call will compile is read from the kernel's dispatcher: the signatures it holds in
this process, and the index of numba's disk cache for the argument types of the call (the key
numba itself loads with). Each (kernel, specialisation) is checked once per process; anything
unexpected in numba's internals makes the check say nothing rather than fail the call.
"""
from __future__ import annotations

import contextlib
import logging
import sys
import threading
import time

from ..progress import notices_on_stderr

logger = logging.getLogger("clegg.simulation")

#: Rough first-compile time of the unrolled scalar kernel: ``COMPILE_S_BASE +
#: SECONDS_PER_STATE_SQUARED * (plant states + controller states) ** 2`` s, from
#: ``benchmarks/compile_times.py`` on this project's 2-core machine, quiet (12-14 s for 2 + 4
#: states, 17-20 s for 4 + 5, 19-27 s for 6 + 6 and 8 + 4, 28 s for 8 + 6; figures in
#: benchmarks/README.md). A loaded machine takes 2-5 times as long.
COMPILE_S_BASE = 9.0
SECONDS_PER_STATE_SQUARED = 0.1
#: The generic scalar kernel's one compile (every order), s, measured the same way (12 s at load 3).
GENERIC_COMPILE_S = 12.0
#: The lane kernel's first compile, relative to the scalar kernel's (367 s against 116 s for 2 + 4
#: states, measured in one process at load 12).
LANES_FACTOR = 3.0

_KERNELS = {"scalar": "the simulation kernel", "lanes": "the lane simulation kernel",
            "fixed": "the fixed-point simulation kernel"}
_checked = set()
_lock = threading.Lock()


def estimate_s(npl, nc, kernel="scalar"):
    """The rough compile time quoted in the notice, s."""
    t = COMPILE_S_BASE + SECONDS_PER_STATE_SQUARED * (npl + nc) ** 2
    return t * (LANES_FACTOR if kernel == "lanes" else 1.0)


def will_compile(dispatcher, args):
    """True when calling the numba ``dispatcher`` with ``args`` compiles a new specialisation
    (in neither this process nor numba's disk cache); False when it does not or when that cannot
    be told (no JIT, an unexpected numba)."""
    try:
        sig = tuple(dispatcher.typeof_pyval(a) for a in args)
        if sig in dispatcher.overloads:
            return False
        cache = dispatcher._cache
        index_file = getattr(cache, "_cache_file", None)
        if index_file is None:  # caching off: every new signature compiles
            return True
        key = cache._index_key(sig, dispatcher.targetctx.codegen())
        return key not in index_file._load_index()
    except Exception:  # noqa: BLE001 -- a notice must never break the call it announces
        return False


#: What each flag of the lane kernel's variant ``(noise, tables, reset laws)`` adds to its notice.
LANE_VARIANT_NAMES = ("sensor noise", "reference tables", "reset laws other than the zero crossing")


def _lane_variant(variant):
    """What the lane kernel's ``(noise, tables, laws)`` variant adds to a notice: each variant is
    a compile of its own, so the second notice for the same orders says what differs."""
    if len(variant) != len(LANE_VARIANT_NAMES):
        return ""
    parts = [name for on, name in zip(variant, LANE_VARIANT_NAMES) if on]
    return f" with {' and '.join(parts)}" if parts else " without sensor noise"


def message(npl, nc, kernel="scalar", path=None, why="", variant=()):
    """The notice's text: the kernel compiled, for which loop, and why (``path``, ``why``: the
    choice of ``clegg.simulation.paths``; ``variant``: the lane kernel's noise/table variant)."""
    if path == "fixed" or kernel == "fixed":
        return (f"compiling the fixed-point simulation kernel (Loop.arithmetic), once for every plant and controller "
                f"order (~{GENERIC_COMPILE_S:.0f} s), for a {npl}-state plant and a {nc}-state controller")
    if path == "generic":
        return (f"compiling the generic simulation kernel, once for every plant and controller order "
                f"(~{GENERIC_COMPILE_S:.0f} s), for a {npl}-state plant and a {nc}-state controller: their unrolled "
                f"kernel (~{estimate_s(npl, nc):.0f} s to compile) is not compiled; "
                "clegg.simulation.compile_kernels(loop) compiles it")
    extra = _lane_variant(variant) if kernel == "lanes" else ""
    text = (f"compiling {_KERNELS[kernel]} for a {npl}-state plant and a {nc}-state controller{extra}, once "
            f"(~{estimate_s(npl, nc, kernel):.0f} s)")
    return f"{text}: {why}" if why else text


def running_generic(npl, nc, why):
    """The line said when a loop runs on the generic kernel, compiled already, because its
    unrolled kernel is not."""
    return (f"running the generic simulation kernel for a {npl}-state plant and a {nc}-state controller: {why} "
            f"(clegg.simulation.compile_kernels(loop) compiles it, ~{estimate_s(npl, nc):.0f} s)")


def _say(text, progress):
    logger.info(text)
    if progress or notices_on_stderr():
        print(f"clegg: {text}", file=sys.stderr, flush=True)


@contextlib.contextmanager
def notice(kernel, dispatcher, args, npl, nc, variant=(), *, progress=False, will=None, path=None, why=""):
    """Around one kernel call: announce it first if it will compile (once per process and
    specialisation), and log how long it took.

    Parameters
    ----------
    kernel : {"scalar", "lanes", "fixed"}
    dispatcher : numba dispatcher
        The compiled function that the call enters, with ``args`` its arguments.
    npl, nc : int
        Plant and controller state counts (the specialisation).
    variant : tuple
        Whatever else selects the specialisation (generic path, noise, tables).
    progress : bool
        The call shows progress: the notice goes to stderr as well.
    will : bool, optional
        Whether the call compiles, when the caller knows (default: ``will_compile``).
    path, why : str
        The path chosen (``"generic"``, ``"unrolled"``, ``"lanes"``) and why (``paths.choose``).
        A loop run on the generic kernel, compiled already, because its unrolled kernel is not
        is said once per process and orders when ``why`` is given.
    """
    marker = (kernel, id(dispatcher), npl, nc, variant)
    if marker in _checked:
        yield
        return
    with _lock:
        first = marker not in _checked
        _checked.add(marker)
    if first and will is None:
        will = will_compile(dispatcher, args)
    if not first or not will:
        if first and path == "generic" and why:
            _say(running_generic(npl, nc, why), progress)
        yield
        return
    what = "the generic simulation kernel" if path == "generic" else _KERNELS[kernel]
    if path == "fixed":
        what = _KERNELS["fixed"]
    _say(message(npl, nc, kernel, path, why, variant), progress)
    t0 = time.monotonic()
    yield
    logger.info("compiled %s for a %d-state plant and a %d-state controller in %.1f s", what, npl, nc,
                time.monotonic() - t0)
