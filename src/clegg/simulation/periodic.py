"""Steady states of periodic references on the sample grid, with the error traces of whole
periods: the driver behind ``clegg.multitone_sensitivity``.

A *run* is one loop driven by a reference that repeats every ``period_samples`` samples:
either a table holding one period (any periodic reference, e.g. a sum of sines) or the
kernels' own sinusoid (the reference of ``clegg.pseudo_sensitivity``). All runs start in one
batched kernel call per plant/controller order and are extended, exactly as S_sigma points
are (``clegg.simulation.sinusoid``): the per-period maxima of ``|e|`` are judged by
``clegg.simulation.steady.assess`` with the same ``SteadyState`` options, the period of the
statistics being the run's ``f_stat_hz``.

Once a run's steady state is established it is advanced to the next multiple of
``period_samples`` and continued, in a second batch that records traces, for ``window``
samples (a whole number of reference periods). The continuation copies the run's state and
counts its samples from 0: the kernels read the sample index only to index the reference
(table row or sinusoid phase, both periodic in ``period_samples``) and in the hold test of
time regularization (``k - k_last``, shifted alike), so the traces are those of the one long
run (``tests/test_multitone.py`` compares them with ``clegg.simulate``).
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import batch
from .pack import (
    DIVERGED,
    J_K,
    J_K_LAST,
    J_STATUS,
    NO_RESET_YET,
    RUNNING,
    ST_E_MEAS,
    ST_E_TRUE,
    ST_RESETS,
    Packed,
    check_signal_scale,
)
from .sinusoid import SIGMA_DIVERGENCE_FACTOR, SigmaPoint, first_sample_of_period, plan, refuse_budget
from .steady import assess, first_target, next_target


@dataclass(frozen=True)
class PeriodicRun:
    """One loop driven by a reference of period ``period_samples`` samples.

    ``table``: one period of the reference (length ``period_samples``), or None for the kernels'
    sinusoid ``amplitude sin(2 pi f_stat_hz t)``. ``f_stat_hz``: frequency (Hz) of the period of
    the per-period statistics (the steady-state test). ``amplitude``: the reference's largest
    magnitude (its scale for the divergence bound). ``window_periods``: minimum record of the
    traces, in statistics periods (rounded up to whole ``period_samples`` and multiplied by the
    steady-state period found).
    """

    loop: object
    f_stat_hz: float
    amplitude: float
    period_samples: int
    table: np.ndarray | None = None
    window_periods: int = 8


def reference_window(run, n):
    """The reference on samples ``0 .. n-1`` of a run's recorded window (which starts at a
    multiple of ``period_samples``)."""
    if run.table is not None:
        return run.table[np.arange(n) % run.period_samples]
    cyc = np.arange(n) * (run.f_stat_hz / run.loop.fs)
    return run.amplitude * np.sin(2 * np.pi * (cyc - np.floor(cyc)))


def _tables(pk, rows, n_cols):
    """Give ``pk`` reference rows of at least ``n_cols`` samples (one period tiled)."""
    if not rows:
        return
    if pk.r_tab.shape[0] == len(rows) and pk.r_tab.shape[1] >= n_cols:
        return
    n = int(max(n_cols, 1))
    pk.r_tab = np.ascontiguousarray(np.vstack([t[np.arange(n) % t.size] for t in rows]))


def _pack(runs, idx, arrays, rec_from, fT, capacity, record_steps=0):
    rows, r_rows = [], []
    for i in idx:
        if runs[i].table is None:
            r_rows.append(-1)
        else:
            r_rows.append(len(rows))
            rows.append(np.asarray(runs[i].table, float))
    thresh = [SIGMA_DIVERGENCE_FACTOR * max(runs[i].amplitude, a.q, a.noise_level) for i, a in zip(idx, arrays)]
    amp = [runs[i].amplitude if runs[i].table is None else 0.0 for i in idx]
    pk = Packed(arrays, amp=amp, fT=fT, thresh=thresh, rec_from=rec_from, capacity=capacity, r_rows=r_rows,
                record_steps=record_steps)
    return pk, rows


def _overflows(o, n, first_k, fs):
    o["overflows"] = n
    o["first_overflow_s"] = first_k / fs if first_k >= 0 else np.nan


def run_periodic(runs, steady, *, threads=None, max_steps, progress=None):
    """Steady states and whole-period traces of ``runs`` (a list of ``PeriodicRun``).

    Returns a list of dicts, one per run: ``e_max_meas``, ``e_max_true`` (largest ``|e|`` over the
    judged steady state), ``resets_per_period`` (per statistics period), ``converged``,
    ``diverged``, ``reason``, ``n_periods``, ``period`` (steady-state period in statistics
    periods, 0 if none), ``t_ss`` (s), ``overflows`` and ``first_overflow_s`` (a fixed-point
    controller's overflows over the whole run and the time of the first, s; 0 and NaN in double
    precision or without any), and, where it did not diverge, ``r``, ``y``, ``y_meas`` (the
    window, ``window`` samples starting at sample ``k_window`` of the run).
    """
    opts = steady
    n = len(runs)
    out = [dict(e_max_meas=np.nan, e_max_true=np.nan, resets_per_period=np.nan, converged=False, diverged=False,
                reason="", n_periods=0, period=0, t_ss=np.nan, k_window=-1, window=0, r=None, y=None,
                y_meas=None, overflows=0, first_overflow_s=np.nan) for _ in range(n)]
    if n == 0:
        return out
    points = [SigmaPoint(r.loop, r.f_stat_hz, r.amplitude) for r in runs]
    prepared, rec_from, fT, _, k_worst = plan(points, opts)
    fs = np.array([r.loop.fs for r in runs])
    P = np.array([r.period_samples for r in runs], np.int64)
    win_worst = np.array([r.window_periods * opts.max_subharmonic * np.ceil(r.loop.fs / r.f_stat_hz / p) * p
                          for r, p in zip(runs, P)])
    worst = int(k_worst.sum() + P.sum() + win_worst.sum())
    if worst > max_steps:
        refuse_budget([r.f_stat_hz for r in runs], worst, max_steps, opts)
    top = {}
    for r in runs:
        top[id(r.loop)] = max(top.get(id(r.loop), 0.0), float(r.amplitude))
    for lid, amp in top.items():
        check_signal_scale(prepared[lid].arrays, SIGMA_DIVERGENCE_FACTOR, {"amplitude": amp})
    for i in range(n):
        out[i]["t_ss"] = float(rec_from[i] / (fT[i] * fs[i]))
    groups = {}
    for i, r in enumerate(runs):
        groups.setdefault(prepared[id(r.loop)].arrays.batch_key, []).append(i)
    packs = []
    for idx in groups.values():
        arrays = [prepared[id(runs[i].loop)].arrays for i in idx]
        pk, rows = _pack(runs, idx, arrays, rec_from[idx], fT[idx], opts.max_periods)
        packs.append((np.array(idx), pk, rows, arrays))
    ideal = np.array([prepared[id(r.loop)].arrays.ideal_sensor for r in runs])
    target = np.array([first_target(opts, bool(p)) for p in ideal], np.int64)
    start = np.zeros(n, np.int64)
    done = np.zeros(n, bool)

    def advance(pk, rows, idx, live, k_target):
        _tables(pk, rows, int(np.max(k_target)) + 1)
        batch.advance(pk, live, k_target, threads=threads, progress=progress)

    while not done.all():
        for idx, pk, rows, _ in packs:
            live = np.flatnonzero(~done[idx])
            if live.size:
                advance(pk, rows, idx, live,
                        first_sample_of_period(rec_from[idx][live] + target[idx][live], fT[idx][live]))
        for idx, pk, _, _ in packs:
            for j, i in enumerate(idx):
                if done[i]:
                    continue
                o = out[i]
                if pk.diverged[j]:
                    done[i] = o["diverged"] = True
                    o["reason"] = f"diverged at t = {pk.div_k[j] / fs[i]:.4g} s (|y| = {abs(pk.div_v[j]):.3g})"
                    continue
                m = int(target[i])
                capped = m >= opts.max_periods
                am = assess(pk.stats[j, :m, ST_E_MEAS], opts, periodic=bool(ideal[i]), start=int(start[i]),
                            capped=capped)
                at = assess(pk.stats[j, :m, ST_E_TRUE], opts, periodic=bool(ideal[i]), start=am.start,
                            capped=capped)
                start[i] = max(am.start, at.start)
                if am.diverging or at.diverging:
                    done[i] = o["diverged"] = True
                    o["reason"] = am.reason or at.reason
                    continue
                if not (am.done and at.done):
                    target[i] = next_target(m, opts, bool(ideal[i]))
                    continue
                done[i] = True
                o.update(e_max_meas=am.value, e_max_true=at.value, converged=am.converged and at.converged,
                         resets_per_period=float(np.mean(pk.stats[j, am.start:m, ST_RESETS])),
                         reason=am.reason or at.reason, n_periods=m - am.start, period=am.period)
    for idx, pk, _, _ in packs:
        for j, i in enumerate(idx):
            _overflows(out[i], int(pk.overflows[j]), int(pk.first_overflow[j]), fs[i])
    # to the next whole reference period, then the recorded window
    for idx, pk, rows, arrays in packs:
        live = np.array([j for j, i in enumerate(idx) if not out[i]["diverged"]], np.int64)
        if live.size == 0:
            continue
        k_end = -(-pk.k[live] // P[idx][live]) * P[idx][live]
        advance(pk, rows, idx, live, k_end)
        windows = []
        for j in live:
            i = idx[j]
            r = runs[i]
            stat_period = r.loop.fs / r.f_stat_hz          # samples per statistics period
            per = max(1, out[i]["period"])
            windows.append(int(np.ceil(r.window_periods * per * stat_period / P[i] - 1e-9)) * int(P[i]))
        windows = np.array(windows, np.int64)
        sub = [arrays[j] for j in live]
        pk2, rows2 = _pack(runs, idx[live], sub, rec_from[idx][live], fT[idx][live], 0,
                           record_steps=int(windows.max()))
        pk2.S[:] = pk.S[live]
        pk2.IS[:] = pk.IS[live]
        pk2.FS[:] = pk.FS[live]
        k0 = pk.k[live].copy()
        last = pk2.IS[:, J_K_LAST]
        pk2.IS[:, J_K_LAST] = np.where(last <= NO_RESET_YET, last, last - k0)
        pk2.IS[:, J_K] = 0
        pk2.IS[:, J_STATUS] = RUNNING
        rows_idx = np.arange(live.size)
        _tables(pk2, rows2, int(windows.max()) + 1)
        batch.advance(pk2, rows_idx, windows, threads=threads, progress=progress)
        for jj, j in enumerate(live):
            i = idx[j]
            o = out[i]
            first = int(pk.first_overflow[j])
            if first < 0 and pk2.first_overflow[jj] >= 0:      # pk2 counts its samples from k0
                first = int(k0[jj] + pk2.first_overflow[jj])
            _overflows(o, int(pk2.overflows[jj]), first, fs[i])
            if pk2.IS[jj, J_STATUS] == DIVERGED:
                o["diverged"] = True
                o["reason"] = f"diverged at t = {(k0[jj] + pk2.div_k[jj]) / fs[i]:.4g} s"
                continue
            w = int(windows[jj])
            o.update(k_window=int(k0[jj]), window=w, r=reference_window(runs[i], w),
                     y=pk2.trace[0, jj, :w].copy(), y_meas=pk2.trace[1, jj, :w].copy())
    return out
