"""Performance metrics: pseudo-sensitivity S_sigma, reset counts,
quantization floor, cumulative PSD of the error.

Method notes: ``docs/notes/s-sigma.md`` (S_sigma and its steady state) and
``docs/notes/quantization.md`` (the floor).
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np
import scipy.signal

from .. import _validate as V
from ..loop import Loop
from ..results import TableResult
from ..sensor import quantizer_step
from . import DEFAULT_MAX_BYTES, simulate
from .batch import trace_bytes
from .fixed import coefficient_report, warn_overflows
from .sinusoid import DEFAULT_MAX_STEPS, SigmaPoint, estimate_steps, s_sigma_points, warn_about
from .steady import SteadyState


@dataclass(frozen=True)
class PseudoSensitivity(TableResult):
    """``S_sigma(f) = max_{t >= t_ss} |e(t)| / A`` for ``r = A sin(2 pi f t)`` (paper eq. 5).

    The maximum is over the whole steady state, established per frequency by extending the run
    until the running maximum has stopped growing (and, for an ideal sensor, a periodic steady
    state of up to ``SteadyState.max_subharmonic`` input periods repeats); see
    ``clegg.SteadyState``.

    Attributes
    ----------
    freqs_hz : frequencies in Hz.
    amplitude : reference amplitude per frequency (plant output unit).
    s_meas, s_true : S_sigma on the measured error ``r - y_m`` and on the true error ``r - y`` (ratios).
    resets_per_period : mean number of resets per input period in steady state (2 is nominal).
    converged : the steady-state test passed (``reasons`` says why not, where not).
    diverged : the run diverged or its envelope grows (S_sigma is NaN there).
    floor_db : quantization floor ``20 log10(Q/A)`` per frequency (``-inf`` without quantizer).
    t_ss : transient skipped at each frequency, s.
    w_df_max : SIDF validity limit ``pi/rho`` in rad/s.
    settings : the loop's ``describe()`` with the amplitude and the ``SteadyState`` options used
        (and, for a fixed-point loop, ``coefficients``: its ``max_coefficient_error`` and
        ``zeroed_coefficients``).
    label : name of the result in plots and legends.
    s_meas_band, s_true_band : (n, 3) arrays, the 5 %, 50 % and 95 % quantiles of the per-period
        maxima of ``|e|`` / A over the steady state: the spread of a quantized loop's steady state.
    n_periods : steady-state periods each value rests on.
    period : detected steady-state period in input periods (0: none, e.g. quantized loops).
    reasons : why a point is not converged or diverged ("" where it is fine).
    overflows : overflows of a fixed-point controller (``Loop.arithmetic``) per point over its
        whole run (0 in double precision; ``FixedPointOverflowWarning`` where any).
    first_overflow_s : time of each point's first overflow, s (NaN: none).
    """

    freqs_hz: np.ndarray
    amplitude: np.ndarray
    s_meas: np.ndarray
    s_true: np.ndarray
    resets_per_period: np.ndarray
    converged: np.ndarray
    diverged: np.ndarray
    floor_db: np.ndarray
    t_ss: np.ndarray
    w_df_max: float = np.inf
    settings: dict = field(default_factory=dict, repr=False)
    label: str = ""
    s_meas_band: np.ndarray | None = field(default=None, repr=False)
    s_true_band: np.ndarray | None = field(default=None, repr=False)
    n_periods: np.ndarray | None = field(default=None, repr=False)
    period: np.ndarray | None = field(default=None, repr=False)
    reasons: tuple = field(default=(), repr=False)
    overflows: np.ndarray | None = field(default=None, repr=False)
    first_overflow_s: np.ndarray | None = field(default=None, repr=False)

    def __post_init__(self):
        f = np.asarray(self.freqs_hz, float)
        n = f.size
        object.__setattr__(self, "overflows", np.zeros(n, np.int64) if self.overflows is None
                           else np.asarray(self.overflows, np.int64).reshape(n))
        object.__setattr__(self, "first_overflow_s", np.full(n, np.nan) if self.first_overflow_s is None
                           else np.asarray(self.first_overflow_s, float).reshape(n))
        object.__setattr__(self, "amplitude", np.broadcast_to(np.asarray(self.amplitude, float), (n,)).copy())
        object.__setattr__(self, "floor_db", np.broadcast_to(np.asarray(self.floor_db, float), (n,)).copy())
        for name in ("s_meas_band", "s_true_band"):
            v = getattr(self, name)
            if v is None:
                base = self.s_meas if name == "s_meas_band" else self.s_true
                v = np.repeat(np.asarray(base, float)[:, None], 3, axis=1)
            object.__setattr__(self, name, np.asarray(v, float).reshape(n, 3))
        if self.n_periods is None:
            object.__setattr__(self, "n_periods", np.zeros(n, np.int64))
        if self.period is None:
            object.__setattr__(self, "period", np.zeros(n, np.int64))
        object.__setattr__(self, "reasons", tuple(self.reasons) or ("",) * n)

    @property
    def s_meas_db(self):
        with np.errstate(divide="ignore"):
            return 20 * np.log10(self.s_meas)

    @property
    def s_true_db(self):
        with np.errstate(divide="ignore"):
            return 20 * np.log10(self.s_true)

    @property
    def s_meas_band_db(self):
        """(n, 3): 5 %, median and 95 % of the per-period maxima of ``|e_meas| / A``, in dB."""
        with np.errstate(divide="ignore"):
            return 20 * np.log10(self.s_meas_band)

    @property
    def s_true_band_db(self):
        with np.errstate(divide="ignore"):
            return 20 * np.log10(self.s_true_band)

    @property
    def peak_db(self):
        """Peak of S_sigma (measured error) in dB over the frequencies that did not diverge;
        ``inf`` if any point diverged (an unstable setting has no finite peak)."""
        if np.any(self.diverged):
            return float("inf")
        return float(np.nanmax(self.s_meas_db))

    _headline = ("peak_db", "label", "w_df_max")

    def _summary_lines(self):
        n, conv, div = self.freqs_hz.size, int(np.sum(self.converged)), int(np.sum(self.diverged))
        lines = [f"steady state established at {conv} of {n} frequencies, diverged at {div}"]
        bad = int(np.sum(self.overflows > 0))
        if bad:
            lines.append(f"the fixed-point controller overflowed at {bad} of {n} frequencies")
        return lines

    def to_dict(self):
        return {"freqs_hz": self.freqs_hz.tolist(), "amplitude": self.amplitude.tolist(),
                "s_meas": self.s_meas.tolist(), "s_true": self.s_true.tolist(),
                "resets_per_period": self.resets_per_period.tolist(), "converged": self.converged.tolist(),
                "diverged": self.diverged.tolist(), "floor_db": self.floor_db.tolist(), "t_ss": self.t_ss.tolist(),
                "w_df_max": self.w_df_max, "settings": self.settings, "label": self.label,
                "s_meas_band": self.s_meas_band.tolist(), "s_true_band": self.s_true_band.tolist(),
                "n_periods": self.n_periods.tolist(), "period": self.period.tolist(), "reasons": list(self.reasons),
                "overflows": self.overflows.tolist(), "first_overflow_s": self.first_overflow_s.tolist()}

    def rows(self):
        b = self.s_meas_band_db
        return [{"freq_hz": f, "amplitude": a, "s_meas_db": sm, "s_true_db": st, "s_meas_p05_db": b[i, 0],
                 "s_meas_median_db": b[i, 1], "s_meas_p95_db": b[i, 2], "resets_per_period": rp,
                 "converged": bool(c), "diverged": bool(d), "n_periods": int(npd), "reason": why,
                 "floor_db": fl, "overflows": int(ov)}
                for i, (f, a, sm, st, rp, c, d, npd, why, fl, ov) in enumerate(zip(
                    self.freqs_hz, self.amplitude, self.s_meas_db, self.s_true_db, self.resets_per_period,
                    self.converged, self.diverged, self.n_periods, self.reasons, self.floor_db, self.overflows))]

    def plot(self, ax=None, **kwargs):
        """S_sigma in dB over frequency (Hz); returns the figure.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Axes to draw on; default a new figure.
        **kwargs
            ``title`` (str) and ``true_error`` (bool: plot ``s_true`` instead of ``s_meas``).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting import plot_pseudo_sensitivity
        return plot_pseudo_sensitivity([self], ax=ax, **kwargs)


def quantization_floor_db(q, amplitude):
    """``20 log10(Q/A)`` in dB (``-inf`` for ``q = 0``); ``amplitude`` a number or an array.

    Parameters
    ----------
    q : float
        Quantization step ``Q`` in the plant output's unit (e.g. m); 0 (no quantizer) or
        >= ``clegg.sensor.MIN_STEP``.
    amplitude : float or array_like
        Reference amplitude ``A``, same unit as ``q``, > 0.

    Returns
    -------
    float or ndarray
        The floor in dB, shaped like ``amplitude``.

    Examples
    --------
    >>> import clegg
    >>> round(clegg.quantization_floor_db(10e-9, 30e-6), 2)
    -69.54
    """
    q = quantizer_step(q)
    if np.ndim(amplitude) == 0 and not isinstance(amplitude, np.ndarray):
        a = V.real_scalar("amplitude", amplitude, positive=True)
        return -np.inf if q == 0 else float(20 * np.log10(q / a))
    a = V.array("amplitude", amplitude, positive=True, ndim=None, min_size=0)
    return np.full(a.shape, -np.inf) if q == 0 else 20 * np.log10(q / a)


def steady_options(steady=None):
    """``steady``, a ``SteadyState``, or the default ``SteadyState()`` for ``None``."""
    opts = SteadyState() if steady is None else steady
    if not isinstance(opts, SteadyState):
        raise TypeError(f"steady must be a clegg.SteadyState, got {type(opts).__name__}")
    return opts


def pseudo_sensitivity(loop, freqs_hz, amplitude, *, steady=None, threads=None, label="",
                       max_steps=DEFAULT_MAX_STEPS, progress=False):
    """Pseudo-sensitivity S_sigma of a loop on a frequency grid (sampled mode).

    Parameters
    ----------
    loop : Loop
    freqs_hz : array_like
        Reference frequencies in Hz, below ``fs/2``.
    amplitude : float, array_like or callable
        Reference amplitude ``A`` (plant output unit), > 0: one number, one value per
        frequency, or a function of the frequency in Hz (e.g. a stroke-limited profile).
    steady : SteadyState, optional
        Transient and steady-state detection (defaults: ``clegg.SteadyState()``).
    threads : int, optional
        Kernel threads (default: all cores). The numbers do not depend on it.
    label : str
    max_steps : int
        Refuse with an estimate when the worst case needs more loop-steps than this.
    progress : bool
        Show a progress bar (loop-steps; the total is the worst case).

    Returns
    -------
    PseudoSensitivity
        Points that diverged are NaN with ``diverged``; points whose steady state was not
        established keep their value with ``converged = False``; both warn
        (``DivergenceWarning``, ``ConvergenceWarning``).

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3)
    >>> ps = clegg.pseudo_sensitivity(loop, [10.0, 100.0], 30e-6)
    >>> bool(ps.converged.all())
    True
    """
    return _run_cases([(loop, freqs_hz, amplitude, label)], steady, threads, max_steps, progress,
                      "pseudo_sensitivity", 4)[0]


def pseudo_sensitivity_batch(cases, *, steady=None, threads=None, max_steps=DEFAULT_MAX_STEPS, progress=False,
                             what="pseudo_sensitivity"):
    """``pseudo_sensitivity`` of several loops at once: all their points in one batched run.

    Each result is the one ``pseudo_sensitivity(loop, freqs_hz, amplitude, label=label)`` gives
    (every point runs on its own; batching only keeps more kernel lanes busy while the few
    points that need long records are extended). Warnings are issued per case, as
    ``pseudo_sensitivity`` does; ``max_steps`` bounds the worst case of all cases together.

    Parameters
    ----------
    cases : sequence of (Loop, freqs_hz, amplitude, label)
        ``freqs_hz`` in Hz, ``amplitude`` as for ``pseudo_sensitivity``.
    steady, threads, max_steps, progress
        As for ``pseudo_sensitivity``.
    what : str
        Name that starts the warnings.

    Returns
    -------
    list of PseudoSensitivity
        One per case, in order.
    """
    V.string("what", what)
    return _run_cases(cases, steady, threads, max_steps, progress, what, 4)


def _coefficients(loop):
    """``{"coefficients": ...}`` of a fixed-point loop (``fixed.coefficient_report``), else ``{}``."""
    if loop.arithmetic is None:
        return {}
    from .batch import loop_arrays
    return {"coefficients": coefficient_report(loop_arrays(loop))}


def _run_cases(cases, steady, threads, max_steps, progress, what, stacklevel):
    if not isinstance(cases, (list, tuple)):
        raise TypeError(f"cases must be a list of (loop, freqs_hz, amplitude, label), got {type(cases).__name__}")
    opts = steady_options(steady)
    V.boolean("progress", progress)
    threads = V.threads(threads)
    prepared, pts = [], []
    for i, case in enumerate(cases):
        if not isinstance(case, (list, tuple)) or len(case) != 4:
            raise TypeError(f"cases[{i}] must be a (loop, freqs_hz, amplitude, label) tuple, got {case!r}")
        loop, freqs_hz, amplitude, label = case
        if not isinstance(loop, Loop):
            raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
        f = V.frequencies_below_nyquist("freqs_hz", freqs_hz, loop.fs)
        A = V.amplitudes(amplitude, f)
        V.string("label", label)
        prepared.append((loop, f, A, label, len(pts)))
        pts += [SigmaPoint(loop, float(x), float(a)) for x, a in zip(f, A)]
    bar = None
    if progress:
        from tqdm.auto import tqdm
        bar = tqdm(total=estimate_steps(pts, opts)[1], unit="step", unit_scale=True, desc="S_sigma", leave=False)
    try:
        res = s_sigma_points(pts, steady=opts, threads=threads, max_steps=max_steps,
                             progress=None if bar is None else bar.update)
    finally:
        if bar is not None:
            bar.close()
    out = []
    for loop, f, A, label, o in prepared:
        sl = slice(o, o + f.size)
        r = {k: v[sl] for k, v in res.items()}
        warn_about(r, f, what, stacklevel=stacklevel)
        ov, first = r.get("overflows", np.zeros(f.size, np.int64)), r.get("first_overflow_s", np.full(f.size, np.nan))
        warn_overflows(what, ov, first, stacklevel=stacklevel)
        out.append(PseudoSensitivity(
            f, A, r["s_meas"], r["s_true"], r["resets_per_period"], r["converged"], r["diverged"],
            quantization_floor_db(loop.sensor.q, A), r["t_ss"],
            loop.time_regularization.w_df_max if loop.time_regularization else np.inf,
            {**loop.describe(), "amplitude": A.tolist(), "steady": opts.to_dict(), **_coefficients(loop)}, label,
            r["s_meas_band"], r["s_true_band"], r["n_periods"], r["period"], tuple(r["reason"]), ov, first))
    return out


@dataclass(frozen=True)
class CumulativePSD(TableResult):
    """Welch PSD of the error and its cumulative integral over frequency.

    ``cpsd[-1]`` is the error variance (unit^2); ``rms = sqrt(cpsd[-1])``.

    Attributes
    ----------
    freqs_hz : ndarray
        Frequencies in Hz.
    psd : ndarray
        One-sided Welch PSD of the error, unit^2/Hz.
    cpsd : ndarray
        Trapezoidal integral of ``psd`` from 0 Hz, unit^2.
    which : {"meas", "true"}
        Error analysed: measured ``r - y_meas`` or true ``r - y``.
    label : str
        Name of the result in plots and legends.
    """

    freqs_hz: np.ndarray
    psd: np.ndarray
    cpsd: np.ndarray
    which: str
    label: str = ""

    _columns = {"freq_hz": "freqs_hz", "psd": "psd", "cpsd": "cpsd"}

    @property
    def rms(self):
        return float(np.sqrt(self.cpsd[-1]))

    def plot(self, ax=None, **kwargs):
        """The cumulative PSD over frequency (Hz); returns the figure.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Axes to draw on; default a new figure.
        **kwargs
            ``title`` (str).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting import plot_cpsd
        return plot_cpsd([self], ax=ax, **kwargs)

    def to_dict(self):
        return {"freqs_hz": self.freqs_hz.tolist(), "psd": self.psd.tolist(), "cpsd": self.cpsd.tolist(),
                "which": self.which, "label": self.label, "rms": self.rms}


def cumulative_psd(x, fs, nperseg=None):
    """Welch PSD (one-sided, unit^2/Hz) of ``x`` sampled at ``fs`` (Hz) and its cumulative integral.

    Parameters
    ----------
    x : array_like
        Samples of the signal, at least 16; the mean is removed per segment.
    fs : float
        Sample rate in Hz, > 0.
    nperseg : int, optional
        Welch segment length in samples, 2 to ``len(x)``. Default: the largest power of two
        <= ``max(16, len(x) // 8)``, at most ``len(x)``.

    Returns
    -------
    freqs_hz, psd, cpsd : ndarray
        Frequencies in Hz, the PSD and its trapezoidal integral from 0 Hz (``cpsd[-1]`` is the
        variance, unit^2).

    Examples
    --------
    >>> import numpy as np, clegg
    >>> x = np.random.default_rng(0).normal(0.0, 2.0, 2**14)
    >>> f, p, c = clegg.cumulative_psd(x, 1000.0)
    >>> round(float(np.sqrt(c[-1])), 1)               # the RMS: sigma = 2
    2.0
    """
    x = V.array("x", x, scalar=False, min_size=16, what="samples of a signal")
    fs = V.real_scalar("fs", fs, positive=True)
    if nperseg is not None:
        nperseg = V.integer("nperseg", nperseg, low=2, high=x.size)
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
    nperseg : int, optional
        Welch segment length in samples.
    label : str

    Returns
    -------
    CumulativePSD

    Raises
    ------
    RuntimeError
        When the loop diverged.

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3,
    ...                   clegg.Sensor(noise=clegg.uniform_noise(700e-9, seed=1)))
    >>> c = clegg.error_cpsd(loop, 1.0)
    >>> c.which, bool(0 < c.rms < 1e-6)
    ('meas', True)
    """
    V.choice("which", which, {"meas", "true"})
    V.string("label", label)
    if nperseg is not None:
        V.integer("nperseg", nperseg, low=2)
    duration = V.real_scalar("duration", duration, positive=True)
    ts = loop.settling_time() if settle is None else V.real_scalar("settle", settle, nonnegative=True)
    n0 = int(math.ceil(ts * loop.fs))
    N = n0 + int(math.ceil(duration * loop.fs))
    if trace_bytes(N) > DEFAULT_MAX_BYTES:
        raise ValueError(f"duration, settle: {ts:g} s of transient and {duration:g} s at fs = {loop.fs:g} Hz are "
                         f"{N:.3g} samples, about {trace_bytes(N) / 1e9:.3g} GB to simulate, more than "
                         f"{DEFAULT_MAX_BYTES / 1e9:g} GB; shorten them")
    t = np.arange(N) / loop.fs
    res = simulate(loop, t, r)
    if res.diverged:
        raise RuntimeError(f"error_cpsd: the loop diverged at t = {res.diverged_at:g} s")
    e = (res.e_meas if which == "meas" else res.e_true)[n0:]
    f, p, c = cumulative_psd(e, loop.fs, nperseg)
    return CumulativePSD(f, p, c, which, label)
