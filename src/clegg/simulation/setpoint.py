"""Realistic set-points: a jerk-limited (third-order) point-to-point move and a
constant-velocity scan as references, and the loop's tracking and settling on them.
Method note: ``docs/notes/multitone.md`` (its set-point section).
"""
from __future__ import annotations

import math
import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import _validate as V
from ..loop import Loop
from ..results import Result
from . import simulate

KINDS = ("point_to_point", "scan")
#: Jerk signs of the seven phases: jerk up, constant acceleration, jerk down, constant
#: velocity, and the mirror image.
_JERK_SIGNS = np.array([1.0, 0.0, -1.0, 0.0, -1.0, 0.0, 1.0])


@dataclass(frozen=True)
class SetPoint(Result):
    """A jerk-limited move of ``distance`` starting at rest at ``t_start`` and ending at rest.

    Seven phases (durations in s): jerk ``+j`` for ``Tj``, constant acceleration for ``Ta``,
    jerk ``-j`` for ``Tj``, constant velocity for ``Tv``, then the mirror image; the position is
    the exact cubic of each phase. ``point_to_point`` and ``scan`` build one.

    Attributes
    ----------
    kind : {"point_to_point", "scan"}
    distance : signed length of the move (plant output unit, e.g. m).
    v_max, a_max, j_max : the limits asked for (unit/s, unit/s^2, unit/s^3), > 0.
    v_peak, a_peak : the largest velocity and acceleration the move reaches (magnitudes).
    durations : the seven phase durations in s.
    t_start : start of the move in s.
    """

    kind: str
    distance: float
    v_max: float
    a_max: float
    j_max: float
    v_peak: float
    a_peak: float
    durations: np.ndarray
    t_start: float = 0.0

    @property
    def t_end(self):
        """End of the move in s (at rest at ``distance`` from then on)."""
        return float(self.t_start + np.sum(self.durations))

    @property
    def constant_velocity(self):
        """``(t_from, t_to)`` in s of the constant-velocity phase (empty when ``Tv = 0``)."""
        t0 = self.t_start + float(np.sum(self.durations[:3]))
        return t0, t0 + float(self.durations[3])

    _headline = ("kind", "distance", "v_peak", "a_peak", "t_end")

    def _summary_size(self):
        return f"move of {self.distance:g} in {self.t_end - self.t_start:.4g} s"

    def evaluate(self, t):
        """Position, velocity, acceleration and jerk at times ``t`` (s).

        Parameters
        ----------
        t : array_like
            Times in s.

        Returns
        -------
        p, v, a, j : ndarray
            Shaped like ``t`` (units of ``distance`` per s^0 .. s^3).
        """
        t = np.asarray(V.array("t", t, ndim=None, min_size=0, what="times in s"), float)
        sgn = 1.0 if self.distance >= 0 else -1.0
        jerk = _JERK_SIGNS * self.j_max
        edges = self.t_start + np.concatenate([[0.0], np.cumsum(self.durations)])
        p0 = np.zeros(8)
        v0 = np.zeros(8)
        a0 = np.zeros(8)
        for i, d in enumerate(self.durations):
            jj = jerk[i]
            p0[i + 1] = p0[i] + v0[i] * d + a0[i] * d ** 2 / 2 + jj * d ** 3 / 6
            v0[i + 1] = v0[i] + a0[i] * d + jj * d ** 2 / 2
            a0[i + 1] = a0[i] + jj * d
        seg = np.clip(np.searchsorted(edges, t, side="right") - 1, 0, 7)
        tau = t - edges[seg]
        jseg = np.concatenate([jerk, [0.0]])[seg]
        a0s, v0s, p0s = a0[seg], v0[seg], p0[seg]
        before = t < self.t_start
        after = seg == 7
        a0s = np.where(after, 0.0, a0s)
        v0s = np.where(after, 0.0, v0s)
        p0s = np.where(after, abs(self.distance), p0s)
        p = p0s + v0s * tau + a0s * tau ** 2 / 2 + jseg * tau ** 3 / 6
        v = v0s + a0s * tau + jseg * tau ** 2 / 2
        a = a0s + jseg * tau
        out = [np.where(before, 0.0, x) for x in (p, v, a, jseg)]
        out[0] = np.where(after, abs(self.distance), out[0])
        return tuple(sgn * x for x in out)

    def sample(self, fs, t_after=0.0):
        """The reference on the sample grid of ``fs`` (Hz), from 0 to ``t_after`` s after the move.

        Parameters
        ----------
        fs : float
            Sampling rate in Hz, > 0.
        t_after : float
            Time after the end of the move, s, >= 0.

        Returns
        -------
        t, r : ndarray
            Times in s (``k / fs``) and the position there.
        """
        fs = V.real_scalar("fs", fs, positive=True)
        t_after = V.real_scalar("t_after", t_after, nonnegative=True)
        t = np.arange(int(math.ceil((self.t_end + t_after) * fs)) + 1) / fs
        return t, self.evaluate(t)[0]


def _limits(v_max, a_max, j_max):
    return (V.real_scalar("v_max", v_max, positive=True), V.real_scalar("a_max", a_max, positive=True),
            V.real_scalar("j_max", j_max, positive=True))


def _durations(D, V_, A, J):
    """Phase durations of the time-optimal jerk-limited move of length ``D > 0``."""
    # peak velocity: v_max if the move is long enough, else the largest the distance allows
    def accel(v):                       # (Tj, Ta, a_peak) to reach v from rest
        if v * J <= A * A:
            tj = math.sqrt(v / J)
            return tj, 0.0, J * tj
        return A / J, v / A - A / J, A
    tj, ta, ap = accel(V_)
    d_acc = V_ * (2 * tj + ta)          # accelerating to V_ and back to rest
    if D >= d_acc:
        return V_, ap, [tj, ta, tj, (D - d_acc) / V_, tj, ta, tj]
    v = (D * math.sqrt(J) / 2) ** (2 / 3)          # no constant acceleration: D = 2 v sqrt(v / J)
    if v * J > A * A:                              # with it: D = v (A / J + v / A)
        v = A / 2 * (-A / J + math.sqrt((A / J) ** 2 + 4 * D / A))
    tj, ta, ap = accel(v)
    return v, ap, [tj, ta, tj, 0.0, tj, ta, tj]


def point_to_point(distance, v_max, a_max, j_max, *, t_start=0.0):
    """A third-order (jerk-limited) point-to-point move, time-optimal under the limits.

    Parameters
    ----------
    distance : float
        Signed length of the move (plant output unit, e.g. m), nonzero.
    v_max, a_max, j_max : float
        Velocity, acceleration and jerk limits (unit/s, unit/s^2, unit/s^3), > 0. A short move
        reaches lower peaks (``SetPoint.v_peak``, ``a_peak``).
    t_start : float
        Start of the move in s, >= 0 (at rest before).

    Returns
    -------
    SetPoint

    Examples
    --------
    >>> import clegg
    >>> sp = clegg.point_to_point(2e-3, v_max=0.05, a_max=2.0, j_max=400.0)
    >>> round(sp.t_end, 6)        # D / v + v / a + a / j with every limit reached
    0.07
    """
    D = V.real_scalar("distance", distance)
    if D == 0:
        raise ValueError("distance must be nonzero, got 0.0")
    v, a, j = _limits(v_max, a_max, j_max)
    t_start = V.real_scalar("t_start", t_start, nonnegative=True)
    vp, ap, dur = _durations(abs(D), v, a, j)
    return SetPoint("point_to_point", D, v, a, j, vp, ap, np.array(dur), t_start)


def scan(velocity, length, a_max, j_max, *, t_start=0.0):
    """A constant-velocity scan: a jerk-limited ramp to ``velocity``, ``length`` at that
    velocity, and a jerk-limited stop.

    Parameters
    ----------
    velocity : float
        Scan velocity (unit/s), nonzero; its sign is the direction.
    length : float
        Distance covered at constant velocity (unit), > 0.
    a_max, j_max : float
        Acceleration and jerk limits of the ramps (unit/s^2, unit/s^3), > 0.
    t_start : float
        Start of the ramp in s, >= 0.

    Returns
    -------
    SetPoint
        ``kind = "scan"``; ``constant_velocity`` is the scan's window in s.

    Examples
    --------
    >>> import clegg
    >>> sp = clegg.scan(0.01, 1e-3, a_max=1.0, j_max=100.0)
    >>> t0, t1 = sp.constant_velocity
    >>> round(t1 - t0, 6)         # length / velocity
    0.1
    """
    vel = V.real_scalar("velocity", velocity)
    if vel == 0:
        raise ValueError("velocity must be nonzero, got 0.0")
    length = V.real_scalar("length", length, positive=True)
    _, a, j = _limits(abs(vel), a_max, j_max)
    t_start = V.real_scalar("t_start", t_start, nonnegative=True)
    tj, ta, ap = (math.sqrt(abs(vel) / j), 0.0, math.sqrt(abs(vel) * j)) if abs(vel) * j <= a * a \
        else (a / j, abs(vel) / a - a / j, a)
    D = length + abs(vel) * (2 * tj + ta)
    dur = np.array([tj, ta, tj, length / abs(vel), tj, ta, tj])
    return SetPoint("scan", math.copysign(D, vel), abs(vel), a, j, abs(vel), ap, dur, t_start)


@dataclass(frozen=True)
class SetpointPerformance(Result):
    """Tracking and settling of a loop on a set-point (``setpoint_performance``).

    Attributes
    ----------
    e_max_move, e_rms_move : largest and RMS ``|e|`` during the move (plant output unit).
    e_max_cv, e_rms_cv : the same over the constant-velocity phase (NaN when it has none).
    settling_time : s from the end of the move until ``|e|`` stays within ``band``; NaN if it
        does not within the record (``settled = False``, with a warning).
    settled : whether it did.
    band : ``n_q Q`` (or the band given), plant output unit.
    n_q : the ``N`` of ``N Q`` (NaN when a band was given).
    resets_move, resets_after : resets during the move and after it.
    which : ``"meas"`` (``e = r - y_m``, what the controller sees) or ``"true"`` (``r - y``).
    diverged : the simulation diverged (every value NaN).
    t, e : the time grid (s) and the error analysed.
    setpoint : the ``SetPoint``.
    settings : the loop's ``describe()``.
    label : name in plots.
    overflows, first_overflow_s : overflows of a fixed-point controller (``Loop.arithmetic``) in
        the run and the time of the first (s); 0 and NaN in double precision or without any
        (``simulate`` warns with ``FixedPointOverflowWarning``).
    """

    e_max_move: float
    e_rms_move: float
    e_max_cv: float
    e_rms_cv: float
    settling_time: float
    settled: bool
    band: float
    n_q: float
    resets_move: int
    resets_after: int
    which: str
    diverged: bool
    t: np.ndarray = field(repr=False)
    e: np.ndarray = field(repr=False)
    setpoint: SetPoint = field(repr=False)
    settings: dict = field(default_factory=dict, repr=False)
    label: str = ""
    overflows: int = 0
    first_overflow_s: float = np.nan

    _headline = ("e_max_move", "e_rms_move", "settling_time", "settled", "band", "resets_move", "resets_after")

    def plot(self, ax=None, title=None):
        """The error over time (s), with the band and the end of the move; returns the figure.

        Parameters
        ----------
        ax : matplotlib Axes, optional
        title : str, optional

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting import figure_axes
        fig, ax = figure_axes(ax, (7, 3.5))
        ax.plot(self.t, self.e, lw=0.8, label=f"e ({self.which})")
        for s in (1, -1):
            ax.axhline(s * self.band, color="0.4", ls=":", lw=0.8, label="band" if s == 1 else None)
        ax.axvline(self.setpoint.t_end, color="k", ls="--", lw=0.8, label="end of move")
        ax.set_xlabel("time (s)")
        ax.set_ylabel("tracking error")
        ax.set_title(title or self.label or f"{self.setpoint.kind} error")
        ax.legend(fontsize=8)
        return fig


def setpoint_performance(loop, setpoint, *, n_q=2.0, band=None, t_after=None, which="meas", label=""):
    """Tracking error during a set-point and settling after it (sampled mode).

    Parameters
    ----------
    loop : Loop
    setpoint : SetPoint
        From ``point_to_point`` or ``scan``.
    n_q : float
        Settling band ``N Q`` in quantization steps ``Q`` of the loop's sensor, > 0.
    band : float, optional
        Settling band in the plant output unit, > 0, in place of ``n_q Q`` (needed when the
        sensor has no quantizer).
    t_after : float, optional
        Record after the move, s (default: twice ``loop.settling_time()``).
    which : {"meas", "true"}
        Measured error ``r - y_m`` or true error ``r - y``.
    label : str

    Returns
    -------
    SetpointPerformance

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3,
    ...                   clegg.Sensor(clegg.Quantizer(q=10e-9)))
    >>> sp = clegg.point_to_point(100e-6, v_max=5e-3, a_max=0.5, j_max=200.0)
    >>> perf = clegg.setpoint_performance(loop, sp, n_q=2)
    >>> perf.settled, perf.band
    (True, 2e-08)
    """
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    if not isinstance(setpoint, SetPoint):
        raise TypeError(f"setpoint must be a clegg.SetPoint (point_to_point or scan), got {type(setpoint).__name__}")
    V.choice("which", which, {"meas", "true"})
    V.string("label", label)
    if band is None:
        n_q = V.real_scalar("n_q", n_q, positive=True)
        if loop.sensor.q == 0:
            raise ValueError("band: the loop's sensor has no quantizer (Q = 0), so n_q Q is no band; give "
                             "band= in the plant output unit")
        band = n_q * loop.sensor.q
    else:
        band = V.real_scalar("band", band, positive=True)
        n_q = np.nan
    t_after = 2 * loop.settling_time() if t_after is None else V.real_scalar("t_after", t_after, positive=True)
    t, r = setpoint.sample(loop.fs, t_after)
    res = simulate(loop, t, r)
    e = res.e_meas if which == "meas" else res.e_true
    move = (t >= setpoint.t_start) & (t <= setpoint.t_end)
    c0, c1 = setpoint.constant_velocity
    cv = (t >= c0) & (t <= c1)
    after = t > setpoint.t_end
    rt = res.reset_times
    n_move = int(np.sum((rt >= setpoint.t_start) & (rt <= setpoint.t_end)))
    n_after = int(np.sum(rt > setpoint.t_end))
    ea = np.abs(e)
    if res.diverged:
        nan = np.nan
        return SetpointPerformance(nan, nan, nan, nan, nan, False, float(band), float(n_q), n_move, n_after, which,
                                   True, t, e, setpoint, loop.describe(), label, res.overflows, res.first_overflow_s)
    out_idx = np.flatnonzero(after & (ea > band))
    if out_idx.size == 0:
        settle, settled = 0.0, True
    elif out_idx[-1] == t.size - 1:
        settle, settled = np.nan, False
        warnings.warn(f"setpoint_performance: |e| is still outside the band {band:.3g} at the end of the record "
                      f"({t_after:.3g} s after the move); settling_time is NaN (raise t_after)", RuntimeWarning,
                      stacklevel=2)
    else:
        settle, settled = float(t[out_idx[-1] + 1] - setpoint.t_end), True

    def stats(mask):
        if not mask.any():
            return np.nan, np.nan
        return float(np.max(ea[mask])), float(np.sqrt(np.mean(e[mask] ** 2)))
    mx, rms = stats(move)
    cmx, crms = stats(cv)
    return SetpointPerformance(mx, rms, cmx, crms, settle, settled, float(band), float(n_q), n_move, n_after, which,
                               False, t, e, setpoint, loop.describe(), label, res.overflows, res.first_overflow_s)


__all__ = ["SetPoint", "SetpointPerformance", "point_to_point", "scan", "setpoint_performance"]
