"""The S_sigma driver: sinusoidal references, the transient, steady-state detection and
chunked extension, for many independent (loop, frequency, amplitude) points at once.

Every point starts in one batched kernel call per plant/controller order; after each round
only the points whose steady state is not yet established are extended (by
``SteadyState.window`` periods or half their record, whichever is more), up to
``SteadyState.max_periods``. The per-period maxima of ``|e|`` recorded by the kernel decide
(``clegg.simulation.steady.assess``). Runs continue from their saved state, so an extended
point gives exactly the numbers of one long run.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass

import numpy as np

from .. import _validate as V
from ..discretize import sampled_settling_time
from ..progress import duration
from . import batch
from .batch import loop_arrays
from .pack import ST_E_MEAS, ST_E_TRUE, ST_RESETS, Packed, check_signal_scale, sampled_closed_loop
from .steady import SteadyState, assess, first_target, next_target

#: Default budget of loop-steps for one S_sigma computation (``max_steps``): about four
#: minutes of the batched kernel on two cores. The worst case (every point running to
#: ``SteadyState.max_periods``) is checked against it before anything runs.
DEFAULT_MAX_STEPS = 10_000_000_000
#: In S_sigma runs a loop whose output leaves ``SIGMA_DIVERGENCE_FACTOR`` times the largest of
#: the reference amplitude, the quantization step and the noise level has diverged (+80 dB:
#: no stable loop's transient or steady-state error comes near it).
SIGMA_DIVERGENCE_FACTOR = 1e4
#: Throughput assumed when a refusal message or a study estimates the time a run would take: the
#: batched lane kernel end to end on 2 cores (the 10^4-sample stage Monte Carlo study: 1.1e11
#: loop-steps in 855 s, 1.3e8/s; benchmarks/README.md), rounded down.
NOMINAL_STEPS_PER_SECOND = 1.2e8
#: The transient ``t_ss f`` (in input periods) is rounded up to whole periods after subtracting
#: this, so that a product that is an integer up to round-off is not rounded up one more.
PERIOD_ROUNDOFF = 1e-9


class DivergenceWarning(RuntimeWarning):
    """A simulation left every plausible bound or its envelope grows: its values are not valid."""


class ConvergenceWarning(RuntimeWarning):
    """A steady state was not established within the allowed periods: the value may be low."""


@dataclass(frozen=True)
class SigmaPoint:
    """One (loop, frequency in Hz, reference amplitude) point of an S_sigma computation."""

    loop: object
    freq_hz: float
    amplitude: float


def first_sample_of_period(p, fT):
    """Smallest sample index ``k`` with ``floor(fT k) >= p`` (the kernel's period count)."""
    p, fT = np.asarray(p, np.int64), np.asarray(fT, float)
    k = np.ceil(p / fT).astype(np.int64)
    for _ in range(3):  # floating-point edges: at most one step either way
        k = np.where(np.floor(fT * k) < p, k + 1, k)
        k = np.where((k > 0) & (np.floor(fT * (k - 1)) >= p), k - 1, k)
    return k


@dataclass
class _Loop:
    arrays: object
    settle: float      # n_tau slowest time constants of the sampled base-linear loop (s), nan if unstable
    rho_max: float     # largest |z| of the sampled base-linear loop


def _sampled_abs_poles(loop):
    z = np.abs(np.linalg.eigvals(sampled_closed_loop(loop_arrays(loop))))
    z.setflags(write=False)
    return z


def _prepare_loop(loop, opts):
    a = loop_arrays(loop)
    z = loop.cached("simulation.sampled_abs_poles", _sampled_abs_poles)
    r = float(np.max(z)) if z.size else 0.0
    if r >= 1.0:
        return _Loop(a, np.nan, r)
    return _Loop(a, sampled_settling_time(r, z.size, loop.T, opts.n_tau), r)


def plan(points, steady=None):
    """Transient and step counts of each point: ``(rec_from, k_first, k_worst)`` arrays and the
    per-loop preparation. ``k_first`` ends the first round, ``k_worst`` the longest possible run."""
    opts = steady or SteadyState()
    prepared = {}
    n = len(points)
    rec_from = np.zeros(n, np.int64)
    fT = np.zeros(n)
    for i, p in enumerate(points):
        lid = id(p.loop)
        if lid not in prepared:
            prepared[lid] = _prepare_loop(p.loop, opts)
        pl = prepared[lid]
        f = float(p.freq_hz)
        t_ss = opts.min_transient_periods / f
        if np.isfinite(pl.settle):
            t_ss = max(t_ss, pl.settle)
        rec_from[i] = int(math.ceil(t_ss * f - PERIOD_ROUNDOFF))
        fT[i] = f / p.loop.fs
    first = np.array([first_target(opts, prepared[id(p.loop)].arrays.ideal_sensor) for p in points], np.int64)
    k_first = first_sample_of_period(rec_from + first, fT)
    k_worst = first_sample_of_period(rec_from + opts.max_periods, fT)
    return prepared, rec_from, fT, k_first, k_worst


def run_time(steps):
    """``steps`` loop-steps as the time they take at ``NOMINAL_STEPS_PER_SECOND``, with the count:
    ``"about 4.2 min (3.0e10 loop-steps at 1.2e8/s)"``."""
    return f"about {duration(steps / NOMINAL_STEPS_PER_SECOND)} ({steps:.3g} loop-steps at {NOMINAL_STEPS_PER_SECOND:.2g}/s)"


def estimate_steps(points, steady=None):
    """``(first round, worst case)`` loop-steps an S_sigma computation of ``points`` needs."""
    _, _, _, k_first, k_worst = plan(points, steady)
    return int(k_first.sum()), int(k_worst.sum())


def refuse_budget(freqs_hz, worst, max_steps, opts, samples=None):
    """Raise the ``max_steps`` refusal, with the estimate and how to get under the budget
    (``samples``: the Monte Carlo samples the estimate counts, named as one of the ways)."""
    f = np.asarray(freqs_hz, float)
    lowest = float(f.min())
    raise ValueError(
        f"max_steps: this S_sigma computation may take {run_time(worst)} (every point running to "
        f"max_periods = {opts.max_periods} periods), more than max_steps = {max_steps:.3g} loop-steps allow; "
        "raise max_steps, lower SteadyState.max_periods, or "
        f"drop the lowest frequencies (lowest: {lowest:.3g} Hz, {len(f)} points)"
        + ("" if samples is None else f", or run fewer samples (n = {samples})"))


def s_sigma_points(points, *, steady=None, threads=None, max_steps=DEFAULT_MAX_STEPS, progress=None, generic=None,
                   lanes=None):
    """S_sigma of many independent points, batched, with steady-state detection.

    Parameters
    ----------
    points : sequence of SigmaPoint
    steady : SteadyState, optional
    threads : int, optional
        Kernel threads (default: all cores).
    max_steps : int
        Refuse (``ValueError``, with the estimate) when the worst case needs more loop-steps.
    progress : callable, optional
        Called with the number of loop-steps of each kernel call.
    generic : bool, optional
        ``True``: the generic (array) kernel, the oracle of the unrolled one; ``False``: the
        unrolled kernels; default: chosen per call (``batch.advance``). The same numbers.
    lanes : bool, optional
        Lane kernel or scalar kernel (``batch.advance``; default: chosen per call). The same
        numbers either way.

    Returns
    -------
    dict of per-point arrays: ``s_meas``, ``s_true`` (max |e| / A over the steady state),
    ``s_meas_band``, ``s_true_band`` (n x 3: 5 %, 50 %, 95 % quantiles of the per-period maxima
    / A), ``resets_per_period``, ``converged``, ``diverged``, ``reason`` (list of str),
    ``n_periods`` (steady-state periods the values rest on), ``period`` (detected steady-state
    period in input periods, 0 if none), ``t_ss`` (s, transient skipped), ``n_steps``,
    ``base_linear_stable``; when any point's loop has ``arithmetic``, also ``overflows`` and
    ``first_overflow_s`` (a fixed-point controller's overflows over the whole run and the time of
    the first, s; 0 and NaN for double-precision points), so that the tables of double-precision
    runs keep their columns.
    """
    opts = steady if steady is not None else SteadyState()
    if not isinstance(opts, SteadyState):
        raise TypeError(f"steady must be a clegg.SteadyState, got {type(opts).__name__}")
    threads = V.threads(threads)
    max_steps = V.real_scalar("max_steps", max_steps, positive=True)
    if lanes is not None:
        V.boolean("lanes", lanes)
    n = len(points)
    res = {k: np.full(n, np.nan) for k in ("s_meas", "s_true", "resets_per_period", "t_ss")}
    res["s_meas_band"] = np.full((n, 3), np.nan)
    res["s_true_band"] = np.full((n, 3), np.nan)
    res["converged"] = np.zeros(n, bool)
    res["diverged"] = np.zeros(n, bool)
    res["base_linear_stable"] = np.ones(n, bool)
    res["n_periods"] = np.zeros(n, np.int64)
    res["period"] = np.zeros(n, np.int64)
    res["n_steps"] = np.zeros(n, np.int64)
    res["reason"] = [""] * n
    if n == 0:
        return res
    prepared, rec_from, fT, k_first, k_worst = plan(points, opts)
    top = {}
    for p in points:
        top[id(p.loop)] = max(top.get(id(p.loop), 0.0), float(p.amplitude))
    for lid, amp in top.items():
        check_signal_scale(prepared[lid].arrays, SIGMA_DIVERGENCE_FACTOR, {"amplitude": amp})
    worst = int(k_worst.sum())
    if worst > max_steps:
        refuse_budget([p.freq_hz for p in points], worst, max_steps, opts)
    res["t_ss"] = rec_from / (fT * np.array([p.loop.fs for p in points]))
    groups = {}
    for i, p in enumerate(points):
        groups.setdefault(prepared[id(p.loop)].arrays.batch_key, []).append(i)
    runs = []
    for idx in groups.values():
        arrs = [prepared[id(points[i].loop)].arrays for i in idx]
        thresh = [SIGMA_DIVERGENCE_FACTOR * max(points[i].amplitude, a.q, a.noise_level) for i, a in zip(idx, arrs)]
        pk = Packed(arrs, amp=[points[i].amplitude for i in idx], fT=fT[idx], thresh=thresh,
                    rec_from=rec_from[idx], capacity=opts.max_periods)
        runs.append((np.array(idx), pk, arrs))
    for i, p in enumerate(points):
        if not np.isfinite(prepared[id(p.loop)].settle):
            res["base_linear_stable"][i] = False
    target = np.array([first_target(opts, prepared[id(p.loop)].arrays.ideal_sensor) for p in points], np.int64)
    start = np.zeros(n, np.int64)
    done = np.zeros(n, bool)
    while not done.all():
        for idx, pk, _ in runs:
            live = np.flatnonzero(~done[idx])
            if live.size:
                batch.advance(pk, live, first_sample_of_period(rec_from[idx][live] + target[idx][live], fT[idx][live]),
                              threads=threads, generic=generic, progress=progress, lanes=lanes)
        for idx, pk, _ in runs:
            for j, i in enumerate(idx):
                if done[i]:
                    continue
                if pk.diverged[j]:
                    done[i] = True
                    res["diverged"][i] = True
                    t_div = pk.div_k[j] / points[i].loop.fs
                    res["reason"][i] = f"diverged at t = {t_div:.4g} s (|y| = {abs(pk.div_v[j]):.3g})"
                    continue
                m = int(target[i])
                capped = m >= opts.max_periods
                periodic = arrs[j].ideal_sensor
                am = assess(pk.stats[j, :m, ST_E_MEAS], opts, periodic=periodic, start=int(start[i]), capped=capped)
                at = assess(pk.stats[j, :m, ST_E_TRUE], opts, periodic=periodic, start=am.start, capped=capped)
                start[i] = max(am.start, at.start)
                if am.diverging or at.diverging:
                    done[i] = True
                    res["diverged"][i] = True
                    res["reason"][i] = am.reason or at.reason
                    continue
                if not (am.done and at.done):
                    target[i] = next_target(m, opts, periodic)
                    continue
                done[i] = True
                A = points[i].amplitude
                res["s_meas"][i], res["s_true"][i] = am.value / A, at.value / A
                res["s_meas_band"][i] = np.asarray(am.band) / A
                res["s_true_band"][i] = np.asarray(at.band) / A
                res["resets_per_period"][i] = float(np.mean(pk.stats[j, am.start:m, ST_RESETS]))
                res["converged"][i] = am.converged and at.converged
                res["reason"][i] = am.reason or at.reason
                res["n_periods"][i] = m - am.start
                res["period"][i] = am.period
    for idx, pk, _ in runs:
        res["n_steps"][idx] = pk.k
    if any(pk.fixed for _, pk, _ in runs):
        res["overflows"] = np.zeros(n, np.int64)
        res["first_overflow_s"] = np.full(n, np.nan)
        for idx, pk, _ in runs:
            res["overflows"][idx] = pk.overflows
            fs = np.array([points[i].loop.fs for i in idx])
            res["first_overflow_s"][idx] = np.where(pk.first_overflow >= 0, pk.first_overflow / fs, np.nan)
    for i in np.flatnonzero(~res["base_linear_stable"]):
        note = (f"sampled base-linear loop unstable (largest |z| = {prepared[id(points[i].loop)].rho_max:.6g}): "
                "the transient length is unknown")
        res["reason"][i] = f"{res['reason'][i]}; {note}" if res["reason"][i] else note
    return res


def warn_about(res, freqs_hz, what="S_sigma", stacklevel=3):
    """One ``DivergenceWarning`` for diverged points and one ``ConvergenceWarning`` for points
    whose steady state was not established; returns nothing."""
    f = np.asarray(freqs_hz, float)
    div = np.flatnonzero(res["diverged"])
    if div.size:
        warnings.warn(f"{what}: {div.size} of {f.size} points diverged (e.g. f = {f[div[0]]:.4g} Hz: "
                      f"{res['reason'][div[0]]}); their values are NaN", DivergenceWarning, stacklevel=stacklevel)
    bad = np.flatnonzero(~res["converged"] & ~res["diverged"])
    if bad.size:
        warnings.warn(f"{what}: {bad.size} of {f.size} points without an established steady state (e.g. "
                      f"f = {f[bad[0]]:.4g} Hz: {res['reason'][bad[0]]}); their values may be too low",
                      ConvergenceWarning, stacklevel=stacklevel)
    unstable = np.flatnonzero(~res["base_linear_stable"])
    if unstable.size and not div.size:
        warnings.warn(f"{what}: {res['reason'][unstable[0]]}", DivergenceWarning, stacklevel=stacklevel)
