"""Word lengths of a fixed-point controller from the signals' simulated ranges.

``signal_ranges(loop, freqs_hz, amplitude)`` runs the loop in double precision (``clegg.simulate``)
and steps its discretized controller over each run's measured error with the kernel's own
``controller_step`` (as ``clegg.ControllerStepper`` does), recording the worst-case magnitude
of the error ``e``, of the control signal ``u`` and of every controller state (after the
state update and after each reset). ``choose_fixed_point`` turns them into a
``clegg.FixedPoint``: for a ``w``-bit signed word with ``h`` bits of headroom, a signal whose
largest magnitude is ``m`` gets the most fractional bits ``f`` with which ``m 2**h`` still fits
the word,

    f = max { f : m 2**h <= (2**(w-1) - 1) 2**-f },

so that its overflow margin ``log2(full scale / m)`` lies in ``[h, h + 1)`` bits and its
resolution (LSB) is ``2**-f`` in the signal's unit. Scaling every signal by ``2**k`` shifts
every fraction by exactly ``-k``.
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np
from numba import njit

from .. import _validate as V
from ..arithmetic import FRAC_BITS_RANGE, MAX_ACCUMULATOR_BITS, MAX_WORD_BITS, OVERFLOWS, ROUNDINGS, FixedPoint
from ..loop import Loop
from ..results import Result
from ..simulation import SimulationResult, simulate
from ..simulation.batch import loop_arrays
from ..simulation.fixed_step import fixed_coefficients
from ..simulation.pack import NO_RESET_YET
from ..simulation.sinusoid import SigmaPoint, plan
from ..simulation.step import controller_step

#: ``u`` of the stepped controller must equal the run's ``u`` to this relative tolerance (of
#: ``max |u|``): both are the same ``controller_step`` on the same ``e``, so they agree bit for
#: bit; a larger difference means the run is not of this loop.
U_MATCH_RTOL = 1e-12


class WordLengthWarning(UserWarning):
    """A chosen format rests on a signal the runs never excited (its range is zero)."""


@njit(cache=True)
def _trace_ranges(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd, law, law_p, hold_samples, e, u, xmax):
    """Step ``controller_step`` over ``e`` from the initial state (``x = 0``, no sign seen, no reset
    yet), writing ``u`` and the largest ``|x_i|`` over every updated state and every post-reset
    state into ``xmax`` (the post-reset state ``Rn e + Rm x`` is recomputed here for the range
    only)."""
    n = xmax.shape[0]
    xs = np.zeros(n)
    ls = 0.0
    armed = 0.0
    k_last = NO_RESET_YET
    for k in range(e.shape[0]):
        x0 = xs.copy()     # controller_step updates an array state in place
        u[k], xs, reset, ls, armed, k_last = controller_step(Ka, Kb, Kc, Kd, Rm, Rn, Tc, Td, Wc, Wd, law, law_p, x0,
                                                             e[k], ls, armed, k, k_last, hold_samples)
        for i in range(n):
            if reset:
                acc = Rn[i] * e[k]
                for j in range(n):
                    acc += Rm[i * n + j] * x0[j]
                if abs(acc) > xmax[i]:
                    xmax[i] = abs(acc)
            if abs(xs[i]) > xmax[i]:
                xmax[i] = abs(xs[i])


def _controller_arguments(loop):
    a = loop_arrays(loop)
    return (a.Ka.ravel().copy(), a.Kb.copy(), a.Kc.copy(), float(a.Kd), a.Rm.ravel().copy(), a.Rn.copy(),
            a.Tc.copy(), float(a.Td), a.Wc.copy(), float(a.Wd), int(a.law), float(a.law_param),
            int(a.hold_samples)), a.Ka.shape[0]


def _double(loop):
    return loop if loop.arithmetic is None else loop.with_(arithmetic=None)


@dataclass(frozen=True)
class SignalRanges(Result):
    """Worst-case magnitudes of a loop's controller signals over double-precision runs.

    Attributes
    ----------
    e_max : float
        Largest ``|e|`` of the measured error ``r - y_meas`` (the plant output's unit).
    u_max : float
        Largest ``|u|`` of the control signal (the plant input's unit).
    x_max : ndarray
        Largest ``|x_i|`` of each controller state, after every update and every reset (the
        discretized controller's state in the loop's reset coordinates, ``clegg.discretize``).
    runs : tuple of str
        What was simulated, one entry per run.
    n_samples : int
        Samples over all runs.
    u_mismatch : float
        Largest ``|u_stepped - u_run| / max|u_run|`` over the runs: the controller stepped
        over each run's measured error reproduces its ``u`` (0 when bit for bit).
    fingerprint : str
        ``Loop.fingerprint()`` of the loop in double precision.
    reset_coordinates : str
        The loop's reset coordinates (the states' coordinates).
    settings : dict
        ``Loop.describe()`` of the loop in double precision.
    """

    e_max: float
    u_max: float
    x_max: np.ndarray
    runs: tuple
    n_samples: int
    u_mismatch: float
    fingerprint: str
    reset_coordinates: str
    settings: dict = field(default_factory=dict, repr=False)

    _headline = ("e_max", "u_max", "n_samples", "u_mismatch")

    @property
    def names(self):
        """Signal names: ``("e", "u", "x[0]", ...)``."""
        return ("e", "u") + tuple(f"x[{i}]" for i in range(self.x_max.size))

    @property
    def units(self):
        """Each signal's unit, in ``names`` order."""
        return ("plant output", "plant input") + (f"state ({self.reset_coordinates})",) * self.x_max.size

    @property
    def max_abs(self):
        """Largest magnitude of each signal, in ``names`` order (ndarray)."""
        return np.concatenate([[self.e_max, self.u_max], self.x_max])

    def rows(self):
        """One row per signal: ``signal``, ``unit``, ``max_abs``."""
        return [{"signal": n, "unit": u, "max_abs": float(m)} for n, u, m in zip(self.names, self.units, self.max_abs)]


def _sine_runs(loop, freqs_hz, amplitude):
    """Double runs ``r = A sin(2 pi f t)`` from rest, each as long as the first round of the
    S_sigma run of the same point (its transient and first steady-state window)."""
    f = V.frequencies_below_nyquist("freqs_hz", freqs_hz, loop.fs)
    A = V.amplitudes(amplitude, f)
    _, _, _, k_first, _ = plan([SigmaPoint(loop, float(x), float(a)) for x, a in zip(f, A)])
    out = []
    for x, a, n in zip(f, A, k_first):
        t = np.arange(int(n)) / loop.fs
        with warnings.catch_warnings():
            warnings.simplefilter("ignore")       # a divergence is refused below, by name
            res = simulate(loop, t, a * np.sin(2 * np.pi * x * t))
        out.append((res, f"sine {x:.6g} Hz, amplitude {a:.6g}, {int(n)} samples"))
    return out


def signal_ranges(loop, freqs_hz=None, amplitude=None, *, runs=None):
    """Worst-case magnitudes of the controller's signals over double-precision runs of ``loop``.

    Either sinusoidal references (``freqs_hz`` and ``amplitude``: one run per frequency, from
    rest, as long as the first round of ``pseudo_sensitivity`` at that point, so the transient
    is included) or runs of ``clegg.simulate`` of this loop (``runs``). The controller states
    are stepped over each run's measured error with the kernel's ``controller_step`` (the
    controller of ``clegg.ControllerStepper``); its ``u`` must reproduce the run's.

    Parameters
    ----------
    loop : Loop
        The loop; a fixed-point loop is run in double precision (its ``arithmetic`` dropped).
    freqs_hz : array_like, optional
        Reference frequencies in Hz, below ``fs / 2``.
    amplitude : float, array_like or callable, optional
        Reference amplitude (plant output unit), as for ``pseudo_sensitivity``.
    runs : sequence of SimulationResult, optional
        Sampled-mode runs of ``loop`` (in double precision) with ``decimate = 1``, none diverged.

    Returns
    -------
    SignalRanges

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3)
    >>> rg = clegg.signal_ranges(loop, [50.0], 30e-6)
    >>> rg.names
    ('e', 'u', 'x[0]', 'x[1]', 'x[2]', 'x[3]')
    >>> rg.runs, rg.u_mismatch                  # the controller reproduces the run's u bit for bit
    (('sine 50 Hz, amplitude 3e-05, 7400 samples',), 0.0)
    >>> print(f"{rg.e_max * 1e6:.2f} um")       # the largest error, in the transient
    9.84 um
    """
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    base = _double(loop)
    if runs is None:
        if freqs_hz is None or amplitude is None:
            raise ValueError("signal_ranges: give freqs_hz and amplitude (sinusoidal references) or runs "
                             "(clegg.simulate results of the loop)")
        items = _sine_runs(base, freqs_hz, amplitude)
    else:
        if freqs_hz is not None or amplitude is not None:
            raise ValueError("signal_ranges: give either runs or freqs_hz and amplitude, not both")
        if not isinstance(runs, (list, tuple)) or not runs:
            raise TypeError(f"runs must be a non-empty list of clegg.SimulationResult, got {runs!r}")
        items = []
        desc = base.describe()
        for i, r in enumerate(runs):
            if not isinstance(r, SimulationResult):
                raise TypeError(f"runs[{i}] must be a clegg.SimulationResult, got {type(r).__name__}")
            if r.mode != "sampled" or r.decimate != 1:
                raise ValueError(f"runs[{i}]: a sampled-mode run with decimate = 1 is needed (every sample of e), "
                                 f"got mode={r.mode!r}, decimate={r.decimate}")
            if r.settings != desc:
                raise ValueError(f"runs[{i}] is not a double-precision run of this loop (its settings differ from "
                                 "loop.describe() without arithmetic)")
            items.append((r, f"run {i}: {r.t.size} samples"))
    args, nc = _controller_arguments(base)
    xmax = np.zeros(nc)
    e_max = u_max = mismatch = 0.0
    n = 0
    for res, what in items:
        if res.diverged:
            raise ValueError(f"runs: the double-precision run ({what}) diverged at t = {res.diverged_at:.6g} s; its "
                             "signals give no range")
        e = np.ascontiguousarray(res.r - res.y_meas, float)
        u = np.empty(e.size)
        _trace_ranges(*args, e, u, xmax)
        top = float(np.max(np.abs(res.u))) if res.u.size else 0.0
        if top > 0:
            mismatch = max(mismatch, float(np.max(np.abs(u - res.u))) / top)
        e_max = max(e_max, float(np.max(np.abs(e))) if e.size else 0.0)
        u_max = max(u_max, top)
        n += e.size
    if mismatch > U_MATCH_RTOL:
        raise ValueError(f"runs: the controller stepped over the runs' measured error does not reproduce their u "
                         f"(relative difference {mismatch:.3g}): they are not runs of this loop")
    return SignalRanges(e_max, u_max, xmax, tuple(w for _, w in items), n, mismatch, base.fingerprint(),
                        base.reset_coordinates, base.describe())


def frac_bits_for(max_abs, word_bits, headroom_bits):
    """The most fractional bits with which ``max_abs 2**headroom_bits`` fits a signed
    ``word_bits``-bit word: ``max {f : m 2**h <= (2**(w-1) - 1) 2**-f}`` (an int).

    Parameters
    ----------
    max_abs : float
        Largest magnitude of the signal, > 0 (its unit).
    word_bits : int
        Word, sign included, 2 to 32.
    headroom_bits : int
        Bits kept free above ``max_abs``, 0 to ``word_bits - 2``.

    Returns
    -------
    int

    Examples
    --------
    >>> from clegg.design.wordlength import frac_bits_for
    >>> frac_bits_for(1.0, 16, 1)        # 2 <= (2**15 - 1) 2**-13 = 3.9999
    13
    """
    m = V.real_scalar("max_abs", max_abs, positive=True)
    w = V.integer("word_bits", word_bits, low=2, high=MAX_WORD_BITS)
    h = V.integer("headroom_bits", headroom_bits, low=0, high=w - 2)
    top = float((1 << (w - 1)) - 1)
    need = math.ldexp(m, h)
    f = w - 1 - h - (math.frexp(m)[1])          # m < 2**frexp exponent: a first guess within one bit
    while need > math.ldexp(top, -f):
        f -= 1
    while need <= math.ldexp(top, -(f + 1)):
        f += 1
    return f


@dataclass(frozen=True)
class WordLengthChoice(Result):
    """A fixed-point format chosen from simulated signal ranges (``choose_fixed_point``).

    Attributes
    ----------
    fixed_point : FixedPoint
        The format: ``Loop(..., arithmetic=choice.fixed_point)``.
    word_bits : int
        Word of every signal, sign included.
    headroom_bits : int
        Bits kept free above each signal's largest magnitude.
    signals, units : tuple of str
        Signal names (``"e"``, ``"u"``, ``"x[i]"``) and their units.
    max_abs : ndarray
        Largest magnitude of each signal in the double runs (its unit).
    frac_bits : ndarray
        Fractional bits of each signal (int).
    lsb : ndarray
        Resolution ``2**-frac_bits`` of each signal (its unit).
    full_scale : ndarray
        Largest representable magnitude ``(2**(w-1) - 1) 2**-frac_bits`` (its unit).
    margin_bits : ndarray
        Overflow margin ``log2(full_scale / max_abs)`` in bits, in ``[headroom_bits,
        headroom_bits + 1)`` (``inf`` for an unexcited signal).
    unexcited : tuple of str
        Signals whose range is zero: they get the input's fraction (a ``WordLengthWarning``).
    coefficient_max_rel_error : float
        Largest relative error of a quantized nonzero controller coefficient.
    ranges : SignalRanges
        The ranges the choice rests on.
    """

    fixed_point: FixedPoint
    word_bits: int
    headroom_bits: int
    signals: tuple
    units: tuple
    max_abs: np.ndarray
    frac_bits: np.ndarray
    lsb: np.ndarray
    full_scale: np.ndarray
    margin_bits: np.ndarray
    unexcited: tuple
    coefficient_max_rel_error: float
    ranges: SignalRanges

    _headline = ("word_bits", "headroom_bits", "unexcited", "coefficient_max_rel_error")

    def rows(self):
        """One row per signal: ``signal``, ``unit``, ``max_abs``, ``frac_bits``, ``lsb``,
        ``full_scale``, ``margin_bits``."""
        return [{"signal": s, "unit": u, "max_abs": float(m), "frac_bits": int(f), "lsb": float(q),
                 "full_scale": float(fs), "margin_bits": float(mb)}
                for s, u, m, f, q, fs, mb in zip(self.signals, self.units, self.max_abs, self.frac_bits, self.lsb,
                                                  self.full_scale, self.margin_bits)]


def choose_fixed_point(loop, freqs_hz=None, amplitude=None, *, runs=None, ranges=None, word_bits=32, headroom_bits=1,
                       rounding="round", overflow="saturate", accumulator_bits=MAX_ACCUMULATOR_BITS, guard_bits=None):
    """A ``FixedPoint`` for ``loop`` from its signals' worst-case magnitudes in double runs.

    Every signal (the error ``e``, the control signal ``u``, each controller state) gets a
    ``word_bits`` word with the most fractional bits with which its largest magnitude times
    ``2**headroom_bits`` fits (``frac_bits_for``); coefficients take ``word_bits`` words, each
    its own binary point. The ranges come from ``signal_ranges(loop, freqs_hz, amplitude,
    runs=runs)``, or are given (``ranges``).

    Parameters
    ----------
    loop : Loop
    freqs_hz, amplitude, runs
        The double-precision runs, as for ``signal_ranges``; give these or ``ranges``.
    ranges : SignalRanges, optional
        Ranges of this loop from ``signal_ranges`` (one set of runs for several word lengths).
    word_bits : int
        Word of every signal and coefficient, sign included, 2 to 32.
    headroom_bits : int
        Bits kept free above each signal's largest magnitude, 0 to ``word_bits - 2``.
    rounding, overflow : str
        As for ``FixedPoint`` (``"round"`` or ``"floor"``; ``"saturate"`` or ``"wrap"``).
    accumulator_bits : int
        Word of every sum, ``word_bits`` to 62.
    guard_bits : int, optional
        As for ``FixedPoint`` (default: half the accumulator's extra width).

    Returns
    -------
    WordLengthChoice

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3)
    >>> ch = clegg.choose_fixed_point(loop, [50.0], 30e-6, word_bits=24)
    >>> ch.fixed_point.input                                # (word bits, fractional bits) of e
    (24, 38)
    >>> bool(all(1 <= m < 2 for m in ch.margin_bits))       # headroom_bits = 1
    True
    """
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    w = V.integer("word_bits", word_bits, low=2, high=MAX_WORD_BITS)
    h = V.integer("headroom_bits", headroom_bits, low=0, high=w - 2)
    V.choice("rounding", rounding, ROUNDINGS)
    V.choice("overflow", overflow, OVERFLOWS)
    V.integer("accumulator_bits", accumulator_bits, low=w, high=MAX_ACCUMULATOR_BITS)
    base = _double(loop)
    if ranges is None:
        ranges = signal_ranges(base, freqs_hz, amplitude, runs=runs)
    else:
        if not isinstance(ranges, SignalRanges):
            raise TypeError(f"ranges must be a clegg.SignalRanges (from signal_ranges), got {type(ranges).__name__}")
        if freqs_hz is not None or amplitude is not None or runs is not None:
            raise ValueError("choose_fixed_point: give ranges or the runs (freqs_hz and amplitude, or runs), not both")
        if ranges.fingerprint != base.fingerprint():
            raise ValueError("ranges are of another loop (their fingerprint differs from the loop's without "
                             "arithmetic); compute them with signal_ranges(loop, ...)")
    m = ranges.max_abs
    if not m[0] > 0:
        raise ValueError("the runs never excite the loop (the error e is zero throughout): no range to choose "
                         "formats from; give a nonzero reference")
    fr = np.zeros(m.size, np.int64)
    for i, (name, v) in enumerate(zip(ranges.names, m)):
        if v > 0:
            fr[i] = frac_bits_for(v, w, h)
            if not FRAC_BITS_RANGE[0] <= fr[i] <= FRAC_BITS_RANGE[1]:
                raise ValueError(f"{name}: a largest magnitude of {v:.3g} needs {int(fr[i])} fractional bits in a "
                                 f"{w}-bit word, outside {FRAC_BITS_RANGE}; express the signals in another unit")
    unexcited = tuple(n for n, v in zip(ranges.names, m) if not v > 0)
    fr[m <= 0] = fr[0]
    if unexcited:
        warnings.warn(f"choose_fixed_point: {', '.join(unexcited)} stayed zero in every run; given the input's "
                      f"{int(fr[0])} fractional bits", WordLengthWarning, stacklevel=2)
    fp = FixedPoint(w, int(fr[0]), input=(w, int(fr[0])), output=(w, int(fr[1])),
                    states=(w, tuple(int(x) for x in fr[2:])), accumulator_bits=accumulator_bits,
                    guard_bits=guard_bits, rounding=rounding, overflow=overflow)
    fc = fixed_coefficients(loop_arrays(base), fp)   # refuses formats whose products cannot be aligned
    lsb = np.exp2(-fr.astype(float))
    full = float((1 << (w - 1)) - 1) * lsb
    with np.errstate(divide="ignore"):
        margin = np.where(m > 0, np.log2(full / np.where(m > 0, m, 1.0)), np.inf)
    return WordLengthChoice(fp, w, h, ranges.names, ranges.units, m.copy(), fr, lsb, full, margin, unexcited,
                            float(fc.max_rel_error), ranges)
