"""Multitone sensitivity: the steady-state error of a loop driven by a sum of sines, per tone,
at the harmonics and intermodulation products, and against each tone alone (the
superposition defect). Method note: ``docs/notes/multitone.md``.
"""
from __future__ import annotations

import itertools
import math
import warnings
from dataclasses import dataclass, field
from fractions import Fraction

import numpy as np

from .. import _validate as V
from ..loop import Loop
from ..results import TableResult
from .fixed import warn_overflows
from .metrics import steady_options
from .periodic import PeriodicRun, run_periodic
from .sinusoid import DEFAULT_MAX_STEPS, ConvergenceWarning, DivergenceWarning

#: Default longest common period of the tones, in samples (10 s at 10 kHz).
DEFAULT_MAX_PERIOD_SAMPLES = 100_000
#: A tone may lie this far (relative) from the common grid ``n fs / N`` and is snapped onto it.
SNAP_RTOL = 1e-9
#: Highest order ``sum |c_i|`` of the integer combinations ``sum c_i f_i`` that name a line.
MAX_PRODUCT_ORDER = 7
PHASES = ("schroeder", "zero")
#: ``MultitoneSensitivity.plot`` shows the lines down to this many dB below the largest.
PLOT_RANGE_DB = 100.0


def common_period(freqs_hz, fs, max_period_samples=DEFAULT_MAX_PERIOD_SAMPLES):
    """The common period of tones on the sample grid.

    ``N`` is the smallest number of samples in which every tone completes a whole number of
    cycles: tone ``k`` is ``n_k fs / N`` Hz, ``f0 = fs / N`` is the common fundamental and the
    sampled sum of the tones repeats every ``N`` samples exactly. A tone within ``SNAP_RTOL``
    (relative) of such a grid is snapped onto it.

    Parameters
    ----------
    freqs_hz : array_like
        Tone frequencies in Hz, distinct, below ``fs/2``.
    fs : float
        Sampling rate in Hz.
    max_period_samples : int
        Refuse tones whose common period is longer than this many samples.

    Returns
    -------
    N : int
        Common period in samples.
    harmonics : ndarray of int
        ``n_k``: tone ``k`` is the ``n_k``-th harmonic of ``f0 = fs / N``.

    Examples
    --------
    >>> from clegg.simulation.multitone import common_period
    >>> common_period([10.0, 25.0], 10e3)
    (2000, array([2, 5]))
    """
    fs = V.real_scalar("fs", fs, positive=True)
    f = V.frequencies_below_nyquist("freqs_hz", freqs_hz, fs)
    max_period_samples = V.integer("max_period_samples", max_period_samples, low=1)
    N = 1
    for x in f:
        c = Fraction(float(x) / fs).limit_denominator(max_period_samples)
        if abs(float(c) * fs - x) > SNAP_RTOL * x or c.denominator > max_period_samples:
            raise ValueError(f"freqs_hz: {float(x)!r} Hz has no period of at most max_period_samples = "
                             f"{max_period_samples} samples at fs = {fs:g} Hz (f / fs is not a fraction with such a "
                             "denominator); choose tones that are integer multiples of a common fundamental f0 with "
                             "fs / f0 an integer, or raise max_period_samples")
        N = N * c.denominator // math.gcd(N, c.denominator)
        if N > max_period_samples:
            raise ValueError(f"freqs_hz: the tones {f.tolist()} Hz have no common period of at most "
                             f"max_period_samples = {max_period_samples} samples at fs = {fs:g} Hz (it is longer "
                             f"than {N} samples); choose tones that are integer multiples of a common fundamental "
                             "f0 with fs / f0 an integer, or raise max_period_samples")
    n = np.array([int(round(float(x) * N / fs)) for x in f], np.int64)
    if np.unique(n).size != n.size:
        raise ValueError(f"freqs_hz must be distinct tones, got {f.tolist()} Hz")
    return N, n


def schroeder_phases(amplitudes):
    """Schroeder's low-crest-factor phases (rad) for tones of these amplitudes:
    ``phi_k = -2 pi sum_{l < k} (k - l) p_l`` with power shares ``p_l = A_l^2 / sum A^2``
    (``-pi k (k - 1) / K`` for equal amplitudes); ``phi_1 = 0``."""
    a = np.asarray(amplitudes, float)
    p = a ** 2 / np.sum(a ** 2)
    k = np.arange(1, a.size + 1)
    return np.array([-2 * np.pi * np.sum((kk - k[:kk - 1]) * p[:kk - 1]) for kk in k])


def tone_table(N, harmonics, amplitudes, phases):
    """One period (``N`` samples) of ``sum A_k sin(2 pi n_k j / N + phi_k)``; the phase is taken
    from the integer ``n_k j mod N``, so every period is the same to the last bit."""
    j = np.arange(N, dtype=np.int64)
    r = np.zeros(N)
    for n, a, ph in zip(harmonics, amplitudes, phases):
        r += a * np.sin(2 * np.pi * ((int(n) * j) % N) / N + ph)
    return r


def _lines(x, N):
    """Complex Fourier coefficients of ``x`` (a whole number of periods of ``N`` samples) at
    ``j f0``, ``j = 0 .. N // 2``: ``x ~ sum_j Re(c_j e^{i 2 pi j k / N})`` on those lines."""
    L = x.size
    X = np.fft.rfft(x)[::L // N][:N // 2 + 1] * (2.0 / L)
    X[0] /= 2
    return X


def _combination(j, harmonics, max_order):
    """The integer combination ``c`` (lowest order ``sum |c|``) with ``sum c_k n_k = j``, or None."""
    K = len(harmonics)
    best = None
    for order in range(1, max_order + 1):
        for c in itertools.product(range(-order, order + 1), repeat=K):
            if sum(abs(v) for v in c) != order:
                continue
            if sum(v * n for v, n in zip(c, harmonics)) == j:
                if best is None or c > best:
                    best = c
        if best is not None:
            return best
    return None


def combination_label(c):
    """``(2, -1)`` -> ``"2f1-f2"``; positive terms first (``(-1, 0, 1)`` -> ``"f3-f1"``)."""
    terms = [(k, v) for k, v in enumerate(c, start=1) if v > 0] + [(k, v) for k, v in enumerate(c, start=1) if v < 0]
    out = ""
    for k, v in terms:
        sign = "-" if v < 0 else ("+" if out else "")
        out += f"{sign}{'' if abs(v) == 1 else abs(v)}f{k}"
    return out


def _db(x):
    with np.errstate(divide="ignore"):
        return 20 * np.log10(np.abs(x))


@dataclass(frozen=True)
class MultitoneSensitivity(TableResult):
    """Steady-state error of a loop for ``r = sum_k A_k sin(2 pi f_k t + phi_k)``.

    Everything is measured over whole common periods of the tones (``f0_hz = fs / N``) in the
    steady state, established as for S_sigma (``clegg.SteadyState``, the period being the common
    period). Fourier coefficients are those of the measured error ``e = r - y_m`` (``_true``:
    of ``r - y``), as complex ratios to the reference's coefficient at the same line.

    Attributes
    ----------
    freqs_hz : tone frequencies in Hz (on the common grid ``n_k f0_hz``).
    amplitudes : ``A_k`` (plant output unit).
    phases : ``phi_k`` in rad.
    harmonics : ``n_k``: tone ``k`` is ``n_k f0_hz``.
    f0_hz : common fundamental in Hz.
    period_samples : the common period ``N = fs / f0_hz`` in samples.
    s_tone, s_tone_true : complex, per tone: the error's Fourier coefficient at the tone over
        whole common periods divided by the reference's (``|S(e^{j w_k T})|`` for a linear loop).
    s_single : complex, per tone: the same ratio for that tone alone (``A_k sin(2 pi f_k t)``, the
        reference ``clegg.pseudo_sensitivity`` runs), measured over whole periods of the tone.
    sigma_single : per tone: S_sigma of that tone alone (``max |e| / A_k`` over its steady state).
    lines : complex coefficients of the measured error at ``j f0_hz``, ``j = 0 .. N // 2``
        (plant output unit; ``e ~ sum_j Re(lines[j] e^{i 2 pi j f0 t})``).
    e_max, e_max_true : ``max |e|`` over the steady state (plant output unit).
    r_max : ``max |r|``.
    e_rms : RMS of the measured error over the recorded whole periods.
    resets_per_period : mean resets per common period in steady state.
    converged, diverged : of the multitone run.
    converged_single, diverged_single : of each tone's run alone.
    n_periods, period : steady-state common periods the values rest on; detected steady-state
        period in common periods (0: none).
    window_periods : common periods the Fourier coefficients are taken over.
    reasons : why the multitone run (first entry) and each single-tone run are not converged.
    settings, label : the loop's ``describe()`` with the options; name in plots.
    overflows : overflows of a fixed-point controller (``Loop.arithmetic``) in the multitone run
        (0 in double precision; ``FixedPointOverflowWarning`` when it or a single-tone run has any).
    overflows_single : the same per single-tone run.
    """

    freqs_hz: np.ndarray
    amplitudes: np.ndarray
    phases: np.ndarray
    harmonics: np.ndarray
    f0_hz: float
    period_samples: int
    s_tone: np.ndarray
    s_tone_true: np.ndarray
    s_single: np.ndarray
    sigma_single: np.ndarray
    lines: np.ndarray = field(repr=False)
    e_max: float
    e_max_true: float
    r_max: float
    e_rms: float
    resets_per_period: float
    converged: bool
    diverged: bool
    converged_single: np.ndarray
    diverged_single: np.ndarray
    n_periods: int = 0
    period: int = 0
    window_periods: int = 0
    reasons: tuple = field(default=(), repr=False)
    settings: dict = field(default_factory=dict, repr=False)
    label: str = ""
    overflows: int = 0
    overflows_single: np.ndarray | None = field(default=None, repr=False)

    @property
    def s_tone_db(self):
        """``|s_tone|`` in dB, per tone."""
        return _db(self.s_tone)

    @property
    def s_single_db(self):
        return _db(self.s_single)

    @property
    def defect_db(self):
        """Superposition defect per tone in dB: ``20 log10 |s_tone / s_single|`` (0 for a linear loop)."""
        return self.s_tone_db - self.s_single_db

    @property
    def defect_deg(self):
        """Phase of ``s_tone / s_single`` in degrees."""
        return np.degrees(np.angle(self.s_tone / self.s_single))

    @property
    def peak_ratio_db(self):
        """``max |e| / max |r|`` over the steady state, in dB (measured error)."""
        return float(_db(self.e_max / self.r_max))

    @property
    def line_freqs_hz(self):
        return np.arange(self.lines.size) * self.f0_hz

    def products(self, n=5, max_order=MAX_PRODUCT_ORDER):
        """The ``n`` largest error lines other than the tones (harmonics, intermodulation
        products; DC excluded), largest first.

        Parameters
        ----------
        n : int
            How many lines.
        max_order : int
            Highest order ``sum |c_k|`` of the combinations searched for a line's name.

        Returns
        -------
        list of dict
            ``freq_hz``, ``combination`` (the integers ``c_k`` with ``sum c_k f_k = freq_hz`` of
            lowest order, or None), ``label`` (e.g. ``"2f1-f2"``), ``order``, ``amplitude``
            (``|c_j|``, plant output unit) and ``level_db`` (``20 log10(|c_j| / max A_k)``).
        """
        n = V.integer("n", n, low=0)
        max_order = V.integer("max_order", max_order, low=1, high=20)
        mag = np.abs(self.lines)
        cand = np.setdiff1d(np.arange(1, mag.size), self.harmonics)
        cand = cand[np.argsort(-mag[cand], kind="stable")][:n]
        ref = float(np.max(self.amplitudes))
        out = []
        for j in cand:
            c = _combination(int(j), [int(h) for h in self.harmonics], max_order)
            out.append({"freq_hz": float(j * self.f0_hz), "combination": c,
                        "label": "" if c is None else combination_label(c),
                        "order": None if c is None else int(sum(abs(v) for v in c)),
                        "amplitude": float(mag[j]), "level_db": float(_db(mag[j] / ref))})
        return out

    _headline = ("f0_hz", "peak_ratio_db", "resets_per_period", "converged", "diverged", "label")

    def _summary_size(self):
        return f"{self.freqs_hz.size} tones, {', '.join(f'{f:g}' for f in self.freqs_hz)} Hz"

    def _summary_lines(self):
        lines = [f"s_tone = {', '.join(f'{v:.2f}' for v in self.s_tone_db)} dB; defect = "
                 f"{', '.join(f'{v:+.2f}' for v in self.defect_db)} dB"]
        top = self.products(1) if np.isfinite(self.lines).all() else []
        if self.diverged:
            lines.append(f"diverged: {self.reasons[0] if self.reasons else ''}")
        if top:
            p = top[0]
            lines.append(f"largest other line: {p['label'] or '?'} at {p['freq_hz']:g} Hz, {p['level_db']:.1f} dB")
        return lines

    def rows(self):
        """One row per tone."""
        return [{"freq_hz": float(f), "harmonic": int(h), "amplitude": float(a), "phase_rad": float(ph),
                 "s_tone_db": float(sd), "s_tone_deg": float(np.degrees(np.angle(s))),
                 "s_single_db": float(ss), "defect_db": float(dd), "defect_deg": float(dg),
                 "sigma_single_db": float(_db(sg)), "converged_single": bool(c), "diverged_single": bool(d)}
                for f, h, a, ph, s, sd, ss, dd, dg, sg, c, d in zip(
                    self.freqs_hz, self.harmonics, self.amplitudes, self.phases, self.s_tone, self.s_tone_db,
                    self.s_single_db, self.defect_db, self.defect_deg, self.sigma_single, self.converged_single,
                    self.diverged_single)]

    def plot(self, ax=None, title=None, n_products=3):
        """The error's line spectrum over frequency (Hz), in dB of the largest tone amplitude:
        the multitone run's lines, each tone alone, and the largest other lines named.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Axes to draw on; default a new figure.
        title : str, optional
            Plot title.
        n_products : int
            How many harmonics / intermodulation products to name.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting import figure_axes
        fig, ax = figure_axes(ax, (7, 4))
        ref = float(np.max(self.amplitudes))
        f = self.line_freqs_hz[1:]
        lv = _db(self.lines[1:] / ref)
        top = float(np.nanmax(lv, initial=-PLOT_RANGE_DB))
        floor = top - PLOT_RANGE_DB
        keep = np.isfinite(lv) & (lv > floor)
        ax.vlines(f[keep], floor, lv[keep], lw=0.6, color="0.6", label="error lines (multitone)")
        ax.set_ylim(floor, top + 10)
        ax.plot(self.freqs_hz, _db(self.s_tone * self.amplitudes / ref), "o", label="tones (multitone)")
        ax.plot(self.freqs_hz, _db(self.s_single * self.amplitudes / ref), "x", ms=9, label="each tone alone")
        for p in self.products(n_products):
            ax.annotate(p["label"] or "?", (p["freq_hz"], p["level_db"]), fontsize=7, xytext=(2, 3),
                        textcoords="offset points")
        ax.set_xscale("log")
        ax.set_xlabel("frequency (Hz)")
        ax.set_ylabel("error line / max A_k (dB)")
        ax.set_title(title or self.label or "multitone error spectrum")
        ax.legend(fontsize=8)
        ax.grid(True, which="both", alpha=0.3)
        return fig


def _phases(phases, amplitudes):
    if isinstance(phases, str):
        V.choice("phases", phases, set(PHASES))
        return schroeder_phases(amplitudes) if phases == "schroeder" else np.zeros(amplitudes.size)
    ph = V.array("phases", phases, scalar=False, what="phases in rad (one per tone)")
    if ph.shape != amplitudes.shape:
        raise ValueError(f"phases must have one value per tone ({amplitudes.size}), got shape {ph.shape}")
    return ph


def _coefficient(x, m, P):
    """Complex Fourier coefficient of ``x`` (whole periods of ``P`` samples) at ``m`` cycles per period."""
    k = np.arange(x.size)
    return (2.0 / x.size) * np.sum(x * np.exp(-2j * np.pi * ((m * k) % P) / P))


def multitone_sensitivity(loop, freqs_hz, amplitudes, phases="schroeder", *, steady=None, window_periods=8,
                          max_period_samples=DEFAULT_MAX_PERIOD_SAMPLES, threads=None, max_steps=DEFAULT_MAX_STEPS,
                          label=""):
    """Steady-state error of a loop for a sum of sines (sampled mode), per tone and against
    each tone alone.

    ``r = sum_k A_k sin(2 pi f_k t + phi_k)`` on the sample grid. The tones must share a common
    period of at most ``max_period_samples`` samples (``common_period``: each ``f_k`` an integer
    multiple ``n_k`` of ``f0 = fs / N``, snapped onto it within ``SNAP_RTOL``); otherwise they are
    refused. The run's steady state is established as S_sigma's (``steady``), with the common
    period as the period of the per-period maxima; the Fourier coefficients are then taken over
    ``window_periods`` whole common periods (times the steady-state period detected, so a
    subharmonic orbit is covered whole). Each tone is also run alone (the kernels' sinusoid, as
    ``clegg.pseudo_sensitivity`` runs it), all runs in one batch.

    Parameters
    ----------
    loop : Loop
    freqs_hz : array_like
        Tone frequencies in Hz, distinct, below ``fs/2``.
    amplitudes : float or array_like
        ``A_k`` (plant output unit), > 0: one for all tones or one per tone.
    phases : {"schroeder", "zero"} or array_like
        ``phi_k`` in rad: Schroeder's low-crest-factor phases, zeros, or one per tone.
    steady : SteadyState, optional
        Transient and steady-state detection (defaults: ``clegg.SteadyState()``).
    window_periods : int
        Common periods (at least) the Fourier coefficients are taken over, >= 1.
    max_period_samples : int
        Longest common period accepted, in samples.
    threads : int, optional
        Kernel threads (default: all cores). The numbers do not depend on it.
    max_steps : int
        Refuse with an estimate when the worst case needs more loop-steps than this.
    label : str

    Returns
    -------
    MultitoneSensitivity
        A run that diverged gives NaN values with ``diverged``; one whose steady state was not
        established keeps its values with ``converged = False``; both warn
        (``DivergenceWarning``, ``ConvergenceWarning``).

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3)
    >>> m = clegg.multitone_sensitivity(loop, [10.0, 30.0], 10e-6)
    >>> m.f0_hz, m.period_samples, bool(m.converged)
    (10.0, 1000, True)
    """
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    opts = steady_options(steady)
    N, harm = common_period(freqs_hz, loop.fs, max_period_samples)
    f_in = np.asarray(freqs_hz, float).reshape(-1)
    A = V.amplitudes(amplitudes, f_in)
    ph = _phases(phases, A)
    window_periods = V.integer("window_periods", window_periods, low=1)
    V.string("label", label)
    threads = V.threads(threads)
    max_steps = V.real_scalar("max_steps", max_steps, positive=True)
    fs = loop.fs
    f = harm * fs / N
    f0 = fs / N
    table = tone_table(N, harm, A, ph)
    runs = [PeriodicRun(loop, f0, float(np.max(np.abs(table))), N, table, window_periods)]
    for n, a in zip(harm, A):
        g = math.gcd(int(n), N)
        runs.append(PeriodicRun(loop, float(n * fs / N), float(a), N // g, None, window_periods))
    res = run_periodic(runs, opts, threads=threads, max_steps=max_steps)
    m = res[0]
    nan_c = np.full(harm.size, np.nan + 0j)
    if m["y"] is not None:
        e = m["r"] - m["y_meas"]
        et = m["r"] - m["y"]
        Lr = _lines(m["r"], N)
        lines = _lines(e, N)
        s_tone = lines[harm] / Lr[harm]
        s_tone_true = _lines(et, N)[harm] / Lr[harm]
        e_rms = float(np.sqrt(np.mean(e ** 2)))
        wp = m["window"] // N
    else:
        lines, s_tone, s_tone_true, e_rms, wp = np.full(N // 2 + 1, np.nan + 0j), nan_c, nan_c.copy(), np.nan, 0
    s_single = nan_c.copy()
    sigma_single = np.full(harm.size, np.nan)
    for k, (n, a) in enumerate(zip(harm, A)):
        o = res[k + 1]
        if o["y"] is None:
            continue
        P = runs[k + 1].period_samples
        cyc = int(n) // math.gcd(int(n), N)
        s_single[k] = _coefficient(o["r"] - o["y_meas"], cyc, P) / _coefficient(o["r"], cyc, P)
        sigma_single[k] = o["e_max_meas"] / a
    diverged = bool(m["diverged"])
    if diverged:
        warnings.warn(f"multitone_sensitivity: the multitone run diverged ({m['reason']}); its values are NaN",
                      DivergenceWarning, stacklevel=2)
    elif not m["converged"]:
        warnings.warn(f"multitone_sensitivity: no established steady state ({m['reason']}); the values may be off",
                      ConvergenceWarning, stacklevel=2)
    single_div = np.array([bool(o["diverged"]) for o in res[1:]])
    single_conv = np.array([bool(o["converged"]) for o in res[1:]])
    if single_div.any():
        k = int(np.flatnonzero(single_div)[0])
        warnings.warn(f"multitone_sensitivity: the single-tone run at {f[k]:g} Hz diverged ({res[k + 1]['reason']})",
                      DivergenceWarning, stacklevel=2)
    bad = np.flatnonzero(~single_conv & ~single_div)
    if bad.size:
        k = int(bad[0])
        warnings.warn(f"multitone_sensitivity: {bad.size} single-tone runs without an established steady state "
                      f"(e.g. {f[k]:g} Hz: {res[k + 1]['reason']})", ConvergenceWarning, stacklevel=2)
    ov_single = np.array([int(o["overflows"]) for o in res[1:]], np.int64)
    warn_overflows("multitone_sensitivity", [int(o["overflows"]) for o in res],
                   [o["first_overflow_s"] for o in res], stacklevel=3)
    settings = {**loop.describe(), "freqs_hz": f.tolist(), "amplitudes": A.tolist(), "phases": ph.tolist(),
                "steady": opts.to_dict(), "window_periods": window_periods,
                "max_period_samples": int(max_period_samples)}
    return MultitoneSensitivity(
        f, A, ph, harm, float(f0), int(N), s_tone, s_tone_true, s_single, sigma_single, lines,
        float(m["e_max_meas"]), float(m["e_max_true"]), float(np.max(np.abs(table))), e_rms,
        float(m["resets_per_period"]), bool(m["converged"]) and not diverged, diverged, single_conv, single_div,
        int(m["n_periods"]), int(m["period"]), int(wp), tuple(o["reason"] for o in res), settings, label,
        int(m["overflows"]), ov_single)


__all__ = ["MultitoneSensitivity", "multitone_sensitivity", "common_period", "schroeder_phases"]
