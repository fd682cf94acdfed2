"""Performance metrics (SPEC section 8): pseudo-sensitivity S_sigma, reset counts,
quantization floor, cumulative PSD of the error."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from . import _validate as V
from .loop import Loop
from .simulation import batch
from .simulation import divergence_threshold, simulate


@dataclass(frozen=True)
class PseudoSensitivity:
    """S_sigma(f) = max_{t >= t_ss} |e(t)| / A for ``r = A sin(2 pi f t)`` (paper eq. 5).

    Attributes
    ----------
    freqs_hz : frequencies in Hz.
    s_meas, s_true : S_sigma on the measured error ``r - y_m`` and on the true error ``r - y`` (ratios).
    resets_per_period : mean number of resets per input period in steady state (2 is nominal).
    converged : steady state reached (last two periods agree to ``rtol`` plus one quantization step).
    diverged : the run diverged (S_sigma is NaN there).
    floor_db : quantization floor ``20 log10(Q/A)`` (``-inf`` without quantizer).
    t_ss : transient skipped at each frequency, s.
    """

    freqs_hz: np.ndarray
    amplitude: float
    s_meas: np.ndarray
    s_true: np.ndarray
    resets_per_period: np.ndarray
    converged: np.ndarray
    diverged: np.ndarray
    floor_db: float
    t_ss: np.ndarray
    w_df_max: float = np.inf
    settings: dict = field(default_factory=dict, repr=False)
    label: str = ""

    @property
    def s_meas_db(self):
        return 20 * np.log10(self.s_meas)

    @property
    def s_true_db(self):
        return 20 * np.log10(self.s_true)

    @property
    def peak_db(self):
        """Peak of S_sigma (measured error) in dB."""
        return float(np.nanmax(self.s_meas_db))

    def to_dict(self):
        return {"freqs_hz": self.freqs_hz.tolist(), "amplitude": self.amplitude,
                "s_meas": self.s_meas.tolist(), "s_true": self.s_true.tolist(),
                "resets_per_period": self.resets_per_period.tolist(), "converged": self.converged.tolist(),
                "diverged": self.diverged.tolist(), "floor_db": self.floor_db, "t_ss": self.t_ss.tolist(),
                "w_df_max": self.w_df_max, "settings": self.settings, "label": self.label}

    def rows(self):
        return [{"freq_hz": f, "s_meas_db": sm, "s_true_db": st, "resets_per_period": rp,
                 "converged": bool(c), "diverged": bool(d)}
                for f, sm, st, rp, c, d in zip(self.freqs_hz, self.s_meas_db, self.s_true_db,
                                               self.resets_per_period, self.converged, self.diverged)]

    def plot(self, ax=None, **kwargs):
        from .plotting import plot_pseudo_sensitivity
        return plot_pseudo_sensitivity([self], ax=ax, **kwargs)


def quantization_floor_db(q, amplitude):
    """``20 log10(Q/A)`` in dB (``-inf`` for ``q = 0``)."""
    q = V.real_scalar("q", q, nonnegative=True)
    a = V.real_scalar("amplitude", amplitude, positive=True)
    return -np.inf if q == 0 else float(20 * np.log10(q / a))


@dataclass(frozen=True)
class SigmaPoint:
    """One (loop, frequency, amplitude) point of an S_sigma computation."""

    loop: Loop
    freq_hz: float
    amplitude: float


def s_sigma_points(points, *, n_periods=3, n_tau=8.0, min_transient_periods=2, rtol=0.02, jobs=None):
    """S_sigma for many independent points in as few kernel calls as possible.

    Returns a dict of arrays, one entry per point: s_meas, s_true, resets_per_period,
    converged, diverged, t_ss.
    """
    n = len(points)
    n_periods = V.integer("n_periods", n_periods, low=2)
    res = {k: np.full(n, np.nan) for k in ("s_meas", "s_true", "resets_per_period", "t_ss")}
    res["converged"] = np.zeros(n, bool)
    res["diverged"] = np.zeros(n, bool)
    res["n_steps"] = np.zeros(n, np.int64)
    settle_cache, arr_cache = {}, {}
    groups = {}
    meta = []
    for i, p in enumerate(points):
        lid = id(p.loop)
        if lid not in settle_cache:
            settle_cache[lid] = p.loop.settling_time(n_tau)
            arr_cache[lid] = batch.loop_arrays(p.loop)
        a = arr_cache[lid]
        f = p.freq_hz
        t_ss = max(settle_cache[lid], min_transient_periods / f)
        rec_from = int(math.ceil(t_ss * f))
        n_steps = int(math.ceil((rec_from + n_periods) * p.loop.fs / f)) + 1
        meta.append((rec_from, n_steps))
        res["n_steps"][i] = n_steps
        res["t_ss"][i] = rec_from / f
        groups.setdefault((a.Pa.shape[0], a.Ka.shape[0]), []).append(i)
    for idx in groups.values():
        arrs = [arr_cache[id(points[i].loop)] for i in idx]
        out = batch.run(arrs, [meta[i][1] for i in idx],
                        amp=[points[i].amplitude for i in idx],
                        fT=[points[i].freq_hz / points[i].loop.fs for i in idx],
                        rec_from=[meta[i][0] for i in idx], n_rec=n_periods,
                        thresh=[divergence_threshold([points[i].amplitude], q=a.q, noise=a.noise_level)
                                for i, a in zip(idx, arrs)], jobs=jobs)
        for j, i in enumerate(idx):
            A = points[i].amplitude
            q = arrs[j].q
            if out.div_k[j] >= 0:
                res["diverged"][i] = True
                continue
            pm, pt = out.pmax_em[j], out.pmax_e[j]
            res["s_meas"][i] = pm.max() / A
            res["s_true"][i] = pt.max() / A
            res["resets_per_period"][i] = out.pres[j].mean()
            ok = [abs(x[-1] - x[-2]) <= rtol * max(x[-1], x[-2]) + q for x in (pm, pt)]
            res["converged"][i] = all(ok)
    return res


def _check_freqs(loop, freqs_hz):
    f = V.frequencies("freqs_hz", freqs_hz)
    if np.any(f >= loop.fs / 2):
        raise ValueError(f"freqs_hz must be below the Nyquist frequency fs/2 = {loop.fs / 2:g} Hz, "
                         f"got {f[f >= loop.fs / 2][:3].tolist()}")
    return f


def pseudo_sensitivity(loop, freqs_hz, amplitude, *, n_periods=3, n_tau=8.0, min_transient_periods=2,
                       rtol=0.02, jobs=None, label=""):
    """Pseudo-sensitivity S_sigma of a loop on a frequency grid (sampled mode).

    Parameters
    ----------
    loop : Loop
    freqs_hz : array_like
        Reference frequencies in Hz, below ``fs/2``.
    amplitude : float
        Reference amplitude ``A`` (plant output unit), > 0.
    n_periods : int
        Steady-state periods recorded after the transient (>= 2; the last two are compared).
    n_tau : float
        Transient: ``n_tau`` time constants of the slowest base-linear closed-loop pole,
        and at least ``min_transient_periods`` input periods.
    rtol : float
        Relative tolerance of the steady-state check (plus one quantization step).
    jobs : int, optional
        Worker threads (default: all cores).

    Returns
    -------
    PseudoSensitivity
    """
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    f = _check_freqs(loop, freqs_hz)
    A = V.real_scalar("amplitude", amplitude, positive=True)
    res = s_sigma_points([SigmaPoint(loop, float(x), A) for x in f], n_periods=n_periods, n_tau=n_tau,
                         min_transient_periods=min_transient_periods, rtol=rtol, jobs=jobs)
    return PseudoSensitivity(f, A, res["s_meas"], res["s_true"], res["resets_per_period"], res["converged"],
                             res["diverged"], quantization_floor_db(loop.sensor.q, A), res["t_ss"],
                             loop.time_regularization.w_df_max if loop.time_regularization else np.inf,
                             {**loop.describe(), "amplitude": A, "n_periods": n_periods, "n_tau": n_tau,
                              "min_transient_periods": min_transient_periods, "rtol": rtol}, label)


@dataclass(frozen=True)
class CumulativePSD:
    """Welch PSD of the error and its cumulative integral over frequency.

    ``cpsd[-1]`` is the error variance (unit^2); ``rms = sqrt(cpsd[-1])``.
    """

    freqs_hz: np.ndarray
    psd: np.ndarray
    cpsd: np.ndarray
    which: str
    label: str = ""

    @property
    def rms(self):
        return float(np.sqrt(self.cpsd[-1]))

    def to_dict(self):
        return {"freqs_hz": self.freqs_hz.tolist(), "psd": self.psd.tolist(), "cpsd": self.cpsd.tolist(),
                "which": self.which, "label": self.label, "rms": self.rms}


def cumulative_psd(x, fs, nperseg=None):
    """Welch PSD (one-sided, unit^2/Hz) of ``x`` sampled at ``fs`` (Hz) and its cumulative integral."""
    x = np.asarray(x, float)
    fs = V.real_scalar("fs", fs, positive=True)
    if x.ndim != 1 or x.size < 16 or not np.all(np.isfinite(x)):
        raise ValueError(f"x must be a finite 1-D signal of at least 16 samples, got shape {x.shape}")
    nper = min(x.size, nperseg or 2 ** int(np.log2(max(16, x.size // 8))))
    f, p = scipy.signal.welch(x, fs=fs, nperseg=nper, detrend="constant")
    c = np.concatenate([[0.0], np.cumsum(0.5 * (p[1:] + p[:-1]) * np.diff(f))])
    return f, p, c


def error_cpsd(loop, duration, r=0.0, *, which="meas", settle=None, nperseg=None, label=""):
    """Cumulative PSD of the loop error under its sensor noise (the noise study).

    Parameters
    ----------
    loop : Loop
        Usually with ``Sensor(noise=...)``.
    duration : float
        Simulated time in s after the transient.
    r : float, array or callable
        Reference (default 0: regulation around the set point).
    which : {"meas", "true"}
        Measured error ``r - y_m`` or true error ``r - y``.
    settle : float, optional
        Transient to discard, s (default: ``loop.settling_time()``).
    """
    V.choice("which", which, {"meas", "true"})
    duration = V.real_scalar("duration", duration, positive=True)
    ts = loop.settling_time() if settle is None else V.real_scalar("settle", settle, nonnegative=True)
    n0 = int(math.ceil(ts * loop.fs))
    N = n0 + int(math.ceil(duration * loop.fs))
    t = np.arange(N) / loop.fs
    res = simulate(loop, t, r)
    if res.diverged:
        raise RuntimeError(f"error_cpsd: the loop diverged at t = {res.diverged_at:g} s")
    e = (res.e_meas if which == "meas" else res.e_true)[n0:]
    f, p, c = cumulative_psd(e, loop.fs, nperseg)
    return CumulativePSD(f, p, c, which, label)
