"""Run packed batches through the kernel: in time slices (so that Ctrl-C is honoured within
about a second and progress can be reported), for any subset of the batch, resumable."""
from __future__ import annotations

import contextlib
import dataclasses

import numba
import numpy as np

from .. import _validate as V
from . import compile_notice, fixed, fixed_step, pack, paths, products, rng, scalar, step
from . import lanes as lanes_kernel
from .cache import call_rebuilding
from .pack import OVERFLOW_BOUND, LoopArrays, Packed, sampled_closed_loop  # noqa: F401 (re-exported)

#: Loop-steps per kernel call (all loops of the call together): about 0.2-0.5 s of work on one
#: core of this project's machines, the latency of Ctrl-C and of progress updates.
STEPS_PER_CALL = 10_000_000
#: Smallest slice a loop is advanced by in one call (keeps the per-call overhead negligible).
MIN_SLICE = 4096
#: Loop-steps of the fixed-point kernel per call are ``STEPS_PER_CALL`` divided by this: it runs
#: a loop-step in about 26x the unrolled kernel's time (1.2e6 against 3.1e7 loop-steps per
#: CPU-second on the mass loop), so that a call still takes about the same time.
FIXED_STEP_COST = 25
#: The compiled functions whose cache files are rebuilt when numba finds them damaged or compiled
#: from other sources (``cache.ensure_fresh``; the files of a function's whole module are deleted,
#: so one function of ``pack``, ``step`` and ``rng`` stands for theirs).
_DISPATCHERS = (scalar.run_batch, scalar.run_one, products._affine_arrays, products._dot_acc_arrays,
                products._store_array, lanes_kernel._run_share, lanes_kernel._segment, pack.offsets, step.noise,
                rng.splitmix, fixed.run_batch_fixed, fixed_step.controller_step_fixed)
_NO_TABLE = np.zeros((1, 1))
_ONE_INDEX = np.zeros(1, np.int64)


def _check_tables(packed, idx, target):
    """Refuse to run a loop past the end of its reference or disturbance table: the kernels read
    sample ``k``'s value at column ``k`` and check no bound (the scalar kernel would read past the
    row, the lane kernel would hold the last value)."""
    for col, tab, what in ((pack.I_R_ROW, packed.r_tab, "reference"), (pack.I_D_ROW, packed.d_tab, "disturbance")):
        rows = packed.IP[idx, col]
        short = (rows >= 0) & (target > tab.shape[1])
        if np.any(short):
            i = int(np.flatnonzero(short)[0])
            raise ValueError(f"k_target: loop {int(idx[i])} would run to sample {int(target[i])}, but its {what} "
                             f"table holds {tab.shape[1]} samples; give a table as long as the run")


def advance(packed, idx, k_target, *, threads=None, generic=None, progress=None, lanes=None):
    """Advance loops ``idx`` of ``packed`` to sample ``k_target`` (one value or one per index).

    Loops that diverge stop there. ``progress(n)`` is called after each kernel call with the
    number of loop-steps it ran.

    ``generic``: ``None`` (default) chooses the kernel per call (``clegg.simulation.paths``: the
    generic scalar kernel for orders whose unrolled kernels are not compiled, unless the work
    pays for their compile); ``True`` runs the generic (array) scalar kernel, the oracle;
    ``False`` the unrolled kernels. ``lanes``: ``None`` (default) runs the lane kernel
    (``clegg.simulation.lanes``) while at least ``lanes.MIN_ACTIVE`` loops per thread are live
    (and no traces are recorded) and it is compiled or worth compiling, the scalar kernel for
    the rest; ``True`` / ``False`` force one or the other throughout. All give the same numbers
    bit for bit, so the choice may change from one kernel call to the next.

    A fixed-point batch (``packed.fixed``) always runs the fixed-point kernel
    (``clegg.simulation.fixed``): ``generic=False`` and ``lanes=True`` are refused for it.
    """
    threads = V.threads(threads)
    if generic is not None:
        generic = V.boolean("generic", generic)
    if lanes is not None:
        lanes = V.boolean("lanes", lanes)
    _check_fixed(packed, generic, lanes)
    if lanes is not None:
        if lanes and (generic or packed.trace.shape[2] > 0):
            raise ValueError("lanes: the lane kernel has no generic form and records no traces; "
                             "use lanes=None or False with generic=True or traces")
    idx = np.asarray(idx, np.int64).reshape(-1)
    if idx.size == 0:
        return
    target = np.broadcast_to(np.asarray(k_target, np.int64), idx.shape).copy()
    _check_tables(packed, idx, target)
    threads = int(threads or numba.get_num_threads())
    L = packed.layout
    order_key = _work_key(packed.fixed, (L.npl, L.nc))
    while True:
        k = packed.k[idx]
        live = (k < target) & ~packed.diverged[idx]
        if not live.any():
            return
        act, tgt = idx[live], target[live]
        before = int(packed.k[act].sum())
        steps = int(tgt.sum()) - before
        scalar_call = _choose_scalar(packed, act, tgt, threads, generic, steps + paths.steps_run(order_key))
        done, lane_call = 0, None
        if not packed.fixed and (lanes or (lanes is None and generic is not True and packed.trace.shape[2] == 0
                                           and act.size >= lanes_kernel.MIN_ACTIVE * min(act.size, threads))):
            lane_call = _lane_call(packed, act, tgt, threads, 1 if lanes else lanes_kernel.MIN_ACTIVE)
            if lanes is None:
                best, why = paths.choose({scalar_call.path: scalar_call.ready, paths.LANES: lane_call.ready},
                                         L.npl, L.nc, steps + paths.steps_run(lane_call.key))
                lane_call.why = why
            if lanes or best == paths.LANES:
                done = _run(lane_call, progress is not None)
        if done == 0:
            _run(scalar_call, progress is not None)
        ran = int(packed.k[act].sum()) - before
        paths.count(order_key, ran)
        if lane_call is not None:   # work the lane kernel could have done (rent-or-buy)
            paths.count(lane_call.key, ran)
        if progress is not None:
            progress(ran)


class _Call:
    """One prepared kernel call: its path, its kernel's key (``paths.is_ready``), the compiled
    entry and a representative argument list (for the compile check), and ``run()``."""

    def __init__(self, path, key, dispatcher, args, run, variant):
        self.path, self.key, self.dispatcher, self.args, self.run = path, key, dispatcher, args, run
        self.variant, self.why = variant, ""

    @property
    def ready(self):
        return paths.is_ready(self.key, self.dispatcher, self.args)


def _work_key(fixed, orders):
    """The key the work of a batch is counted under (``paths.count``): its orders, or the
    fixed-point kernel's own (whose work pays for no unrolled compile)."""
    return (paths.FIXED,) if fixed else orders


def _check_fixed(packed, generic, lanes):
    """Refuse a kernel that does not run fixed point for a fixed-point batch."""
    if packed.fixed and (generic is False or lanes):
        what = "generic=False (the unrolled kernels)" if generic is False else "lanes=True (the lane kernel)"
        raise ValueError(f"{what}: the loops have arithmetic=FixedPoint(...), which only the fixed-point kernel "
                         "runs; use generic=None and lanes=None")


def _fixed_call(packed, act, tgt, threads):
    zp, zc = packed.likes(True)
    key = (paths.FIXED, 0, 0, ())
    args = (packed.P, packed.IP, packed.S, packed.IS, packed.FP, packed.FS, packed.stats, packed.trace,
            packed.trace_reset, packed.r_tab, packed.d_tab, _ONE_INDEX, _ONE_INDEX, 1, zp, zc)
    return _Call(paths.FIXED, key, fixed.run_batch_fixed, args,
                 lambda: _call_fixed(packed, act, tgt, threads, zp, zc), ())


def _call_fixed(packed, act, tgt, threads, zp, zc):
    """One fixed-point kernel call: every loop advanced by at most one time slice."""
    k_stop, order, n_chunks = _slices(packed, act, tgt, threads, max(1, STEPS_PER_CALL // FIXED_STEP_COST))
    args = (packed.P, packed.IP, packed.S, packed.IS, packed.FP, packed.FS, packed.stats, packed.trace,
            packed.trace_reset, packed.r_tab, packed.d_tab, order, k_stop, n_chunks, zp, zc)
    with kernel_threads(n_chunks):
        call_rebuilding(fixed.run_batch_fixed, _DISPATCHERS, *args)


def _slices(packed, act, tgt, threads, steps_per_call=None):
    """``(k_stop, order, n_chunks)`` of one scalar or fixed-point call: every loop of ``act``
    advanced by at most one time slice (``steps_per_call`` loop-steps together, default
    ``STEPS_PER_CALL``), the longest first."""
    per_call = STEPS_PER_CALL if steps_per_call is None else steps_per_call
    slice_ = max(MIN_SLICE, per_call // act.size)
    k_stop = packed.k.copy()
    k_stop[act] = np.minimum(tgt, packed.k[act] + slice_)
    todo = k_stop[act] - packed.k[act]
    order = act[np.argsort(-todo, kind="stable")]
    return k_stop, order, int(min(act.size, threads))


def _scalar_call(packed, act, tgt, threads, generic):
    zp, zc = packed.likes(generic)
    L = packed.layout
    key = (paths.GENERIC, 0, 0, ()) if generic else (paths.UNROLLED, L.npl, L.nc, ())
    args = (packed.P, packed.IP, packed.S, packed.IS, packed.stats, packed.trace, packed.trace_reset, packed.r_tab,
            packed.d_tab, _ONE_INDEX, _ONE_INDEX, 1, zp, zc)
    return _Call(paths.GENERIC if generic else paths.UNROLLED, key, scalar.run_batch, args,
                 lambda: _call_scalar(packed, act, tgt, threads, zp, zc), (isinstance(zp, tuple),))


def _choose_scalar(packed, act, tgt, threads, generic, steps):
    """The scalar kernel call that ``generic`` forces, or (``None``) the one of least expected
    time for ``steps`` loop-steps (``paths.choose``). A fixed-point batch: the fixed-point kernel."""
    if packed.fixed:
        return _fixed_call(packed, act, tgt, threads)
    if generic is not None:
        return _scalar_call(packed, act, tgt, threads, generic)
    calls = {paths.GENERIC: _scalar_call(packed, act, tgt, threads, True),
             paths.UNROLLED: _scalar_call(packed, act, tgt, threads, False)}
    L = packed.layout
    best, why = paths.choose({p: c.ready for p, c in calls.items()}, L.npl, L.nc, steps)
    calls[best].why = why
    return calls[best]


def _run(call, progress=False):
    """Run a prepared call, announced if it compiles (``compile_notice``); returns what its
    ``run()`` returns."""
    if call.path == paths.LANES:      # its key holds the orders (its arguments end with five shape markers)
        L = (call.key[1], call.key[2])
    else:
        zp, zc = call.args[-2:]
        L = (len(zp), len(zc))
    kernel = {paths.LANES: "lanes", paths.FIXED: "fixed"}.get(call.path, "scalar")
    with compile_notice.notice(kernel, call.dispatcher, call.args, *L, call.variant, progress=progress,
                               will=not call.ready, path=call.path, why=call.why):
        out = call.run()
    paths.mark_ready(call.key)
    return out


def _call_scalar(packed, act, tgt, threads, zp, zc):
    """One scalar kernel call: every loop advanced by at most one time slice."""
    k_stop, order, n_chunks = _slices(packed, act, tgt, threads)
    args = (packed.P, packed.IP, packed.S, packed.IS, packed.stats, packed.trace, packed.trace_reset, packed.r_tab,
            packed.d_tab, order, k_stop, n_chunks, zp, zc)
    with kernel_threads(n_chunks):
        call_rebuilding(scalar.run_batch, _DISPATCHERS, *args)


def _lane_call(packed, act, tgt, threads, min_active):
    """The lane kernel call for loops ``act`` towards ``tgt``: every loop towards its target,
    longest first, until about ``STEPS_PER_CALL`` loop-steps are done (not sliced per loop: the
    lanes stay balanced). Its ``run()`` returns the loop-steps done (0: too few loops to keep
    ``min_active`` lanes busy)."""
    zp, zc = packed.likes(False)
    k_stop = packed.k.copy()
    k_stop[act] = tgt
    order = act[np.argsort(-(tgt - packed.k[act]), kind="stable")]
    n_threads = int(min(act.size, threads))
    ip = packed.IP[act]
    zn = (0.0,) if np.any(ip[:, pack.I_NOISE_KIND] != 0) else ()
    tables = bool(np.any(ip[:, pack.I_R_ROW] >= 0) or np.any(ip[:, pack.I_D_ROW] >= 0))
    zt = (0.0,) if tables else ()
    zl = (0.0,) if np.any(ip[:, pack.I_LAW] != step.LAW_ZERO_CROSSING) else ()
    r_tab, d_tab = packed.r_tab, packed.d_tab
    if not tables or r_tab.size == 0:
        r_tab = _NO_TABLE
    if not tables or d_tab.size == 0:
        d_tab = _NO_TABLE
    args = (packed.P, packed.IP, packed.S, packed.IS, packed.stats, r_tab, d_tab, order, k_stop, n_threads,
            max(1, STEPS_PER_CALL // n_threads), min_active, zp, zc, zn, zt, zl)
    # run_lanes is plain Python: the compiled entry is _run_share(thread, n_threads, <the rest>)
    share_args = (0, n_threads) + args[:9] + args[10:]
    L = packed.layout
    variant = (len(zn), len(zt), len(zl))
    return _Call(paths.LANES, (paths.LANES, L.npl, L.nc, variant), lanes_kernel._run_share, share_args,
                 lambda: call_rebuilding(lanes_kernel.run_lanes, _DISPATCHERS, *args), variant)


def _discretize(loop):
    a = pack.loop_arrays(loop)
    fixed.warn_zeroed(a, stacklevel=6)
    for f in dataclasses.fields(a):
        v = getattr(a, f.name)
        if isinstance(v, np.ndarray):
            v.setflags(write=False)
    return a


def loop_arrays(loop):
    """``clegg.simulation.pack.loop_arrays(loop)``, computed once per loop (``Loop.cached``):
    the exact ZOH plant and Tustin controller as the kernels run them. Its arrays are read-only
    (every caller shares them)."""
    return loop.cached("simulation.loop_arrays", _discretize)


@contextlib.contextmanager
def kernel_threads(n):
    """Run a parallel kernel call with a team of ``n`` threads (numba's setting is per calling
    thread; restored afterwards).

    A call that has fewer chunks than numba's thread count would otherwise still start the whole
    team and wait at its closing barrier for threads that have nothing to do; on a loaded machine
    that wait is a scheduler time slice (several ms) per call. The chunks, and so the numbers, do
    not depend on the team's size.
    """
    old = numba.get_num_threads()
    n = max(1, min(int(n), old))
    if n == old:
        yield
        return
    numba.set_num_threads(n)
    try:
        yield
    finally:
        numba.set_num_threads(old)


#: Bytes per sample that ``simulate_traces`` needs: reference (and disturbance) table and reset
#: flags at every sample, and three traces at every ``decimate``-th.
def trace_bytes(n_samples, decimate=1, disturbance=False):
    """Memory a sampled ``simulate`` of ``n_samples`` needs, in bytes (besides the caller's arrays)."""
    return int(n_samples * (8 + (8 if disturbance else 0) + 1) + 24 * -(-n_samples // decimate))


def simulate_traces(arrays, r, d=None, thresh=OVERFLOW_BOUND, *, generic=None, decimate=1):
    """Simulate one loop on the sample grid with reference table ``r`` (and disturbance ``d``).

    Returns ``(y, y_meas, u, reset flags, divergence index or -1, value of y there, overflows,
    sample of the first overflow or -1)``: the traces at every ``decimate``-th sample, the reset
    flags at every sample; trace samples from a divergence on are NaN (they were never computed);
    the overflows of a fixed-point controller (0 and -1 in double precision). ``generic``: as in
    ``advance`` (a fixed-point loop refuses ``False``).
    """
    N = r.size
    pk = Packed([arrays], thresh=[thresh], r_rows=[0], d_rows=[-1 if d is None else 0], record_steps=N,
                decimate=decimate)
    pk.r_tab = np.ascontiguousarray(r[None], dtype=float)
    if d is not None:
        pk.d_tab = np.ascontiguousarray(d[None], dtype=float)
    # advance(pk, [0], N, threads=1, generic=generic), without its batch bookkeeping: one loop
    # with traces always runs the scalar (or the fixed-point) kernel, in slices of STEPS_PER_CALL
    if generic is not None:
        generic = V.boolean("generic", generic)
    _check_fixed(pk, generic, None)
    act, tgt = np.zeros(1, np.int64), np.full(1, N, np.int64)
    order_key = _work_key(pk.fixed, arrays.orders)
    while pk.IS[0, pack.J_K] < N and pk.IS[0, pack.J_STATUS] != pack.DIVERGED:
        k0 = int(pk.IS[0, pack.J_K])
        _run(_choose_scalar(pk, act, tgt, 1, generic, N - k0 + paths.steps_run(order_key)))
        paths.count(order_key, int(pk.IS[0, pack.J_K]) - k0)
    div_k = int(pk.div_k[0])
    y, ym, u = pk.trace[0, 0], pk.trace[1, 0], pk.trace[2, 0]
    if div_k >= 0:
        for a in (y, ym, u):
            a[-(-div_k // decimate):] = np.nan
    return (y, ym, u, pk.trace_reset[0], div_k, float(pk.div_v[0]), int(pk.overflows[0]),
            int(pk.first_overflow[0]))


__all__ = ["advance", "simulate_traces", "Packed", "LoopArrays", "loop_arrays", "sampled_closed_loop",
           "STEPS_PER_CALL"]


def compile_kernels(loop, *, lanes=True):
    """Compile the unrolled simulation kernels for a loop's plant and controller orders now
    (once; numba keeps them in its disk cache for later processes).

    Without this, a loop whose orders have no compiled unrolled kernel runs on the generic
    kernel (the same numbers, about ``GENERIC_COST`` times the time per step), and the unrolled
    kernel is compiled by the first run long enough to pay for its compile.

    A loop with ``arithmetic`` (fixed point) runs the fixed-point kernel only: it is compiled
    instead (once for every order; ``lanes`` does not apply).

    Parameters
    ----------
    loop : Loop
    lanes : bool
        Also the lane kernel (batches of many loops: S_sigma sweeps, Monte Carlo runs) for the
        loop's sensor, for a sinusoidal reference and for reference tables.

    Returns
    -------
    list of str
        The kernels compiled by this call (empty when all were compiled already).

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3)
    >>> clegg.simulation.compile_kernels(loop, lanes=False)  # doctest: +SKIP
    ['the simulation kernel for a 2-state plant and a 4-state controller']
    """
    from ..loop import Loop
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    lanes = V.boolean("lanes", lanes)
    a = loop_arrays(loop)
    npl, nc = a.orders
    done = []
    before = len(paths.compiled())
    if a.fixed is not None:   # a fixed-point loop runs one kernel only, the same for every order
        advance(Packed([a], amp=[1.0], fT=[0.01], capacity=1), [0], 8, threads=1)
        return ["the fixed-point simulation kernel (every order)"] if len(paths.compiled()) > before else []
    pk = Packed([a], amp=[1.0], fT=[0.01], capacity=1)
    advance(pk, [0], 8, threads=1, generic=False, lanes=False)
    if lanes:
        for tables in (False, True):
            pk = Packed([a], amp=[1.0], fT=[0.01], capacity=1, r_rows=[0 if tables else -1])
            pk.r_tab = np.zeros((1, 8))
            advance(pk, [0], 8, threads=1, generic=False, lanes=True)
    for key in paths.compiled()[before:]:
        path, _, _, variant = key
        kind = "lane simulation kernel" if path == paths.LANES else "simulation kernel"
        what = f"the {kind} for a {npl}-state plant and a {nc}-state controller"
        if path == paths.LANES:
            what += f" ({'reference tables' if variant[1] else 'sine reference'}{', noise' if variant[0] else ''})"
        done.append(what)
    return done
