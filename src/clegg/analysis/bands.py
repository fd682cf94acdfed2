"""The quantization-degraded band of a reset loop.

Below crossover a reset loop with a quantized sensor resets on quantization steps near each
zero crossing of the error, and its S_sigma rises above both the ideal loop's and the
quantization floor ``Q/A``: the *degraded band* (the "bump" of the paper's Fig. 3).

``measured_degraded_band`` finds the band in simulated S_sigma curves: the frequencies where
the quantized S_sigma exceeds ``max(ideal S_sigma, Q/A)`` by more than ``excess_db``.

``degraded_band`` predicts it without simulating (the *band law*): the band lies where the
ideal error amplitude ``|S(j 2 pi f)| A(f)`` is between ``c_low Q`` and ``c_high Q``. Below
``c_low Q`` the error never leaves the few quantization levels around zero and the floor
dominates; above ``c_high Q`` the error crosses zero so steeply that the quantization steps
near a crossing last too short to add resets. Since ``|S|`` rises as ``f^n`` below crossover,
each edge moves as ``(Q/A)^(1/n)``: ``n = 3`` below the integrator corner of a PID on a mass,
``n = 2`` above it. The constants were measured with ``clegg paper`` on the paper's mass loop
(CgLp-PID, 9-bit sensor, Q/A from 2^-4 to 2^-15): see ``BAND_LOW_Q`` and ``BAND_HIGH_Q``.

The law is measured for a constant amplitude. An amplitude that falls about as fast as ``|S|``
rises keeps the ideal error at a few Q over a wide band, while the floor ``Q/A(f)`` rises with
it and the simulated excess stays small: there the law over-predicts the band (the paper's
stage at 10 nm with 30 um falling as 1/f^2 above 5 Hz: predicted 2.9-41 Hz, simulated 3.5-8 Hz).
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from .. import _validate as V
from ..lti import abcd, freqresp, plant_response
from ..reset_law import require_zero_crossing
from ..results import TableResult
from .margins import loop_margins, open_loop

#: Excess of the quantized S_sigma over ``max(ideal, floor)`` (dB) that marks a degraded
#: frequency: twice the 1.5 dB spread of per-period maxima of a quantized loop that is not
#: degraded, so that the spread alone does not mark it.
BAND_EXCESS_DB = 3.0
#: Lower edge of the band law: ``|S| A = BAND_LOW_Q * Q``. Measured on the paper's mass loop
#: over Q/A = 2^-4 .. 2^-15 (``clegg paper``): 0.09-0.17, geometric median 0.10.
BAND_LOW_Q = 0.10
#: Upper edge of the band law: ``|S| A = BAND_HIGH_Q * Q`` with the SIDF (or base-linear)
#: sensitivity. Measured on the paper's mass loop over Q/A = 2^-4 .. 2^-15: 3.0-10, geometric
#: median 5.8. The spread is the ideal loop's own excess over ``|S|`` near crossover (its
#: re-crossings raise S_sigma up to 7 dB above ``|S_DF|`` from 10 to 30 Hz), which a
#: sensitivity cannot know; the upper edge is predicted to within a factor ~1.4 in frequency.
BAND_HIGH_Q = 5.8
#: Degraded intervals separated by a gap narrower than this factor in frequency (about two
#: points of a 10-per-decade grid) are one band (``DegradedBand.band``).
BAND_MERGE_FACTOR = 1.5

_BASES = ("sidf", "linear")


@dataclass(frozen=True)
class DegradedBand(TableResult):
    """A degraded band, predicted (``kind="predicted"``) or measured (``"measured"``).

    Attributes
    ----------
    intervals : tuple of (f_lo, f_hi) in Hz, lowest first (empty: no degraded band); ``band``
        is the principal one (close intervals merged, the widest kept).
    bracketed : tuple of (bool, bool) per interval: the edge lies inside the frequency grid
        (``False``: the band runs off the grid there and the edge is the grid's end).
    freqs_hz : the frequency grid in Hz.
    level : per frequency, ``|S| A / Q`` (predicted) or the excess in dB (measured).
    kind : "predicted" or "measured".
    params : the constants and inputs used.
    """

    intervals: tuple
    bracketed: tuple
    freqs_hz: np.ndarray
    level: np.ndarray
    kind: str
    params: dict = field(default_factory=dict)

    _columns = {"freq_hz": "freqs_hz", "level": "level"}

    def plot(self, ax=None, title=None):
        """``level`` over frequency (Hz) with the band's intervals shaded; returns the figure.

        Parameters
        ----------
        ax : matplotlib Axes, optional
            Axes to draw on; default a new figure.
        title : str, optional
            Plot title.

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting import plot_degraded_band
        return plot_degraded_band(self, ax=ax, title=title)

    def main(self):
        """The band: intervals closer than ``BAND_MERGE_FACTOR`` merged, the widest (in log f)
        kept. Returns ``(f_lo, f_hi, lower bracketed, upper bracketed)`` or ``None``."""
        if not self.intervals:
            return None
        groups = [[0]]
        for i in range(1, len(self.intervals)):
            if self.intervals[i][0] / self.intervals[groups[-1][-1]][1] < BAND_MERGE_FACTOR:
                groups[-1].append(i)
            else:
                groups.append([i])
        g = max(groups, key=lambda g: np.log(self.intervals[g[-1]][1] / self.intervals[g[0]][0]))
        return (self.intervals[g[0]][0], self.intervals[g[-1]][1], self.bracketed[g[0]][0], self.bracketed[g[-1]][1])

    @property
    def band(self):
        """``(f_lo, f_hi)`` in Hz of the band (``main``), ``None`` without one."""
        m = self.main()
        return None if m is None else m[:2]

    @property
    def lower_hz(self):
        """Lower edge of the band in Hz (``None`` without one)."""
        m = self.main()
        return None if m is None else m[0]

    @property
    def upper_hz(self):
        """Upper edge of the band in Hz (``None`` without one)."""
        m = self.main()
        return None if m is None else m[1]

    def to_dict(self):
        return {"kind": self.kind, "band": self.band, "intervals": [list(map(float, i)) for i in self.intervals],
                "bracketed": [list(b) for b in self.bracketed], "freqs_hz": self.freqs_hz.tolist(),
                "level": self.level.tolist(), "params": self.params}

    def __str__(self):
        if not self.intervals:
            return "no degraded band"
        return ", ".join(f"{lo:.3g}-{hi:.3g} Hz" for lo, hi in self.intervals)


def _intervals(f, g):
    """Intervals of ``g >= 0`` over the sorted grid ``f`` (Hz), each edge interpolated linearly
    in ``log f`` between the grid points that bracket it; NaN counts as outside."""
    g = np.where(np.isfinite(g), g, -np.inf)
    inside = g >= 0
    lf = np.log(f)
    out, brk = [], []

    def edge(i, j):  # crossing between grid points i and j (one inside, one outside): (Hz, bracketed)
        a, b = g[i], g[j]
        if not (np.isfinite(a) and np.isfinite(b)):  # masked neighbour: the band ends at its last point
            return float(f[j] if inside[j] else f[i]), False
        return float(np.exp(lf[i] + (lf[j] - lf[i]) * (0.0 - a) / (b - a))), True

    i, n = 0, f.size
    while i < n:
        if not inside[i]:
            i += 1
            continue
        j = i
        while j + 1 < n and inside[j + 1]:
            j += 1
        lo, blo = edge(i - 1, i) if i > 0 else (float(f[0]), False)
        hi, bhi = edge(j, j + 1) if j + 1 < n else (float(f[-1]), False)
        out.append((lo, hi))
        brk.append((blo, bhi))
        i = j + 1
    return tuple(out), tuple(brk)


def _sorted_grid(name, freqs_hz):
    f = V.frequencies(name, freqs_hz)
    if np.any(np.diff(f) <= 0):
        raise ValueError(f"{name} must be strictly increasing, got {f[:5].tolist()}...")
    return f


def _sensitivity(sensitivity, f, basis):
    """``|S(j 2 pi f)|`` from a Loop, a callable f_hz -> S or an array on ``f``."""
    from ..loop import Loop
    if isinstance(sensitivity, Loop):
        w = 2 * np.pi * f
        if basis == "sidf":
            require_zero_crossing(sensitivity.reset_law, "degraded_band(basis='sidf')")
            L = open_loop(sensitivity.plant, sensitivity.controller, w)
        else:
            L = (freqresp(*abcd(sensitivity.controller.base_linear()), w)
                 * plant_response(sensitivity.plant).at(w))
        return np.abs(1.0 / (1.0 + L))
    if callable(sensitivity):
        try:
            s = np.abs(V.array("sensitivity", [sensitivity(float(x)) for x in f], complex_ok=True,
                               what="values S(f_hz) of the callable"))
        except (TypeError, ValueError) as exc:
            raise type(exc)(f"sensitivity: the callable must map a frequency in Hz to a number ({exc})") from None
    else:
        if isinstance(sensitivity, (str, bytes)) or not hasattr(sensitivity, "__len__"):
            raise TypeError("sensitivity must be a clegg.Loop, a callable f_hz -> S or an array of |S|, "
                            f"got {type(sensitivity).__name__}")
        s = np.abs(V.array("sensitivity", sensitivity, complex_ok=True, scalar=False, what="values of S or |S|"))
        if s.shape != f.shape:
            raise ValueError(f"sensitivity must have one value per frequency ({f.size}), got shape {s.shape}")
    if np.any(s <= 0):
        raise ValueError(f"sensitivity must be nonzero at every frequency, got 0 at {f[s <= 0][:3].tolist()} Hz")
    return s


def degraded_band(sensitivity, amplitude, q=None, freqs_hz=None, *, basis="sidf", c_low=BAND_LOW_Q,
                  c_high=BAND_HIGH_Q):
    """Predict the quantization-degraded band from the sensitivity, ``Q`` and ``A`` (band law).

    The band is where ``c_low Q <= |S(j 2 pi f)| A(f) <= c_high Q`` (see the module notes);
    nothing is simulated.

    Parameters
    ----------
    sensitivity : Loop, callable or array_like
        A ``clegg.Loop`` (its SIDF sensitivity ``1/(1 + C_DF P)``, or the base-linear one with
        ``basis="linear"``), a function of the frequency in Hz returning ``S`` (complex or
        magnitude), or ``|S|`` on ``freqs_hz``.
    amplitude : float, array_like or callable
        Reference amplitude (plant output unit): a number, one per frequency, or a function
        of the frequency in Hz.
    q : float, optional
        Quantization step (same unit), > 0; default: the loop's quantizer.
    freqs_hz : array_like, optional
        Strictly increasing grid in Hz (required unless ``sensitivity`` is a Loop; default then:
        2000 points from ``f_c / 10^4`` to ``min(fs/2, 10 f_c)``, ``f_c`` the SIDF crossover; for a
        loop on measured plant data, within the data's band, which a given grid must lie in too:
        ``|S|`` is then interpolated between the data's samples, see ``clegg.loop_margins``).
    basis : {"sidf", "linear"}
        Which sensitivity of a Loop: SIDF or base-linear (they agree below crossover).
    c_low, c_high : float
        The law's constants in units of Q (defaults: ``BAND_LOW_Q``, ``BAND_HIGH_Q``).

    Returns
    -------
    DegradedBand
        ``kind="predicted"``, ``level = |S| A / Q``.

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.mass_plant(), systems.mass_controller(), 10e3,
    ...                   clegg.Sensor(clegg.Quantizer(full_scale=5000e-6, bits=9)))
    >>> band = clegg.degraded_band(loop, 1e-3)
    >>> round(band.lower_hz, 1), round(band.upper_hz, 1)
    (6.2, 30.8)
    """
    from ..loop import Loop
    V.choice("basis", basis, set(_BASES))
    c_low = V.real_scalar("c_low", c_low, positive=True)
    c_high = V.real_scalar("c_high", c_high, positive=True)
    if c_high <= c_low:
        raise ValueError(f"c_high must be > c_low = {c_low:g}, got {c_high!r}")
    is_loop = isinstance(sensitivity, Loop)
    if is_loop and sensitivity.arithmetic is not None:
        raise ValueError(f"arithmetic: degraded_band predicts from the ideal (double-precision) controller's "
                         f"sensitivity and does not model the loop's {sensitivity.arithmetic}; pass "
                         "loop.with_(arithmetic=None) for the ideal controller's band, or use measured_degraded_band "
                         "on a simulated S_sigma of the fixed-point loop")
    if q is None:
        if not is_loop:
            raise ValueError("q: give the quantization step (only a Loop carries its own)")
        q = sensitivity.sensor.q
        if q == 0:
            raise ValueError("q: the loop has no quantizer; give q")
    q = V.real_scalar("q", q, positive=True)
    if freqs_hz is None:
        if not is_loop:
            raise ValueError("freqs_hz: give the frequency grid (only a Loop has a default)")
        fc = loop_margins(sensitivity.with_(time_regularization=None)).fc_hz
        lo, hi = np.array(plant_response(sensitivity.plant).band) / (2 * np.pi)
        f = np.logspace(np.log10(max(fc / 1e4, lo)), np.log10(min(sensitivity.fs / 2 * 0.999, 10 * fc, hi)), 2000)
    else:
        f = _sorted_grid("freqs_hz", freqs_hz)
    s = _sensitivity(sensitivity, f, basis)
    level = s * V.amplitudes(amplitude, f) / q
    lv = np.log(level)
    iv, brk = _intervals(f, np.minimum(lv - np.log(c_low), np.log(c_high) - lv))
    return DegradedBand(iv, brk, f, level, "predicted",
                        {"c_low": c_low, "c_high": c_high, "q": q, "basis": basis if is_loop else "given"})


def measured_degraded_band(freqs_hz, s_sigma_db, ideal_db, floor_db, *, excess_db=BAND_EXCESS_DB, below_hz=None):
    """The degraded band of simulated S_sigma curves.

    A frequency is degraded where the quantized S_sigma exceeds ``max(ideal S_sigma, floor)``
    by more than ``excess_db``; edges are interpolated in ``log f`` where the excess crosses
    ``excess_db``.

    Parameters
    ----------
    freqs_hz : array_like
        Strictly increasing frequencies in Hz.
    s_sigma_db, ideal_db : array_like
        S_sigma (dB) of the quantized loop and of the same loop with an ideal sensor, on
        ``freqs_hz`` (e.g. ``PseudoSensitivity.s_meas_db``); NaN (diverged) counts as not degraded.
    floor_db : float or array_like
        Quantization floor ``20 log10(Q/A)`` in dB (``PseudoSensitivity.floor_db``).
    excess_db : float
        Threshold in dB (default ``BAND_EXCESS_DB``).
    below_hz : float, optional
        Only frequencies below this (e.g. the crossover) count.

    Returns
    -------
    DegradedBand
        ``kind="measured"``, ``level`` the excess in dB.

    Examples
    --------
    >>> import numpy as np, clegg
    >>> f = np.array([1.0, 2.0, 4.0, 8.0])
    >>> b = clegg.measured_degraded_band(f, [-40, -34, -30, -20], [-90, -70, -50, -20], -40.0)
    >>> str(b)
    '1.41-6.5 Hz'
    """
    f = _sorted_grid("freqs_hz", freqs_hz)
    arrs = []
    for name, v in (("s_sigma_db", s_sigma_db), ("ideal_db", ideal_db), ("floor_db", floor_db)):
        a = V.array(name, v, ndim=None, finite=False, nan_ok=True, what="levels in dB")
        if a.shape not in ((), (1,), f.shape):
            raise ValueError(f"{name} must be a number or one value per frequency ({f.size}), got shape {a.shape}")
        if np.any(a == np.inf):
            at_inf = f[np.broadcast_to(a, f.shape) == np.inf][:3].tolist()
            raise ValueError(f"{name} must be finite, NaN or -inf dB, got +inf at {at_inf} Hz")
        arrs.append(np.broadcast_to(a, f.shape))
    s, ideal, floor = arrs
    excess_db = V.real_scalar("excess_db", excess_db, nonnegative=True)
    with np.errstate(invalid="ignore"):
        ex = s - np.maximum(ideal, floor)
    g = ex - excess_db
    if below_hz is not None:
        below_hz = V.real_scalar("below_hz", below_hz, positive=True)
        g = np.where(f < below_hz, g, -np.inf)
    iv, brk = _intervals(f, g)
    return DegradedBand(iv, brk, f, ex, "measured", {"excess_db": excess_db, "below_hz": below_hz})
