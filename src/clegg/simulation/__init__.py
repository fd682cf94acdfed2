"""Time-domain simulation of reset control loops.

``simulate(loop, t, r, mode="sampled")`` runs the realistic sampled-data loop
(numba kernel); ``mode="continuous"`` the exact hybrid reference mode.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from .. import _validate as V
from ..arithmetic import FixedPointOverflowWarning, FixedPointWarning
from ..controller import as_controller
from ..loop import Loop
from ..lti import abcd
from ..reset_law import check_law
from ..results import TableResult
from . import batch
from .batch import compile_kernels
from .continuous import propagate_hybrid
from .fixed import coefficient_report, warn_overflows
from .pack import OVERFLOW_BOUND, SIGNAL_HEADROOM, check_signal_scale
from .paths import kernel_policy
from .sinusoid import ConvergenceWarning, DivergenceWarning

MODES = ("sampled", "continuous")


@dataclass(frozen=True)
class SimulationResult(TableResult):
    """Time traces of one closed-loop run (lengths in the plant output's unit).

    ``e = r - y_meas`` is the measured error (what the controller and an
    experiment see); ``e_true = r - y``. After a divergence every trace is NaN
    from ``diverged_at`` (s) on. With ``decimate = N`` the traces (and ``t``, ``r``) hold every
    N-th sample; ``reset_times`` are always exact.

    It unpacks like python-control's SISO ``TimeResponseData``: ``t, y = res`` gives the time (s)
    and the plant output; ``to_timeresponse()`` gives every trace as a ``TimeResponseData``.

    Attributes
    ----------
    t : ndarray
        Time in s.
    r : ndarray
        Reference on ``t``.
    y : ndarray
        Plant output (true position) on ``t``.
    y_meas : ndarray
        Measured output ``q(y + n)`` (after sensor noise and quantizer) on ``t``.
    u : ndarray
        Control signal (controller output) on ``t``.
    reset_times : ndarray
        Instants of the resets in s.
    mode : {"sampled", "continuous"}
        Simulation mode used.
    reset_coordinates : {"tustin", "physical", "exact"}
        The loop's reset coordinates in sampled mode; ``"exact"`` in continuous mode.
    diverged : bool
        The run diverged (``DivergenceWarning`` was issued).
    diverged_at : float
        Time of the divergence in s; NaN if it did not diverge.
    diverged_value : float
        Plant output at the divergence (plant output unit); NaN if it did not diverge.
    settings : dict
        ``Loop.describe()`` of the simulated loop.
    decimate : int
        Decimation factor ``N`` of the traces (1: every sample).
    overflows : int
        Overflows of a fixed-point controller (``Loop.arithmetic``) in the run: fittings that
        changed a value (``clegg.arithmetic``); 0 in double precision.
    first_overflow_s : float
        Time of the first overflow in s; NaN if none.
    arithmetic : dict
        ``{"arithmetic": "double"}``, or the ``FixedPoint``'s fields with
        ``max_coefficient_error`` (largest relative error of a quantized nonzero coefficient) and
        ``zeroed_coefficients`` (nonzero coefficients quantized to 0).
    """

    t: np.ndarray
    r: np.ndarray
    y: np.ndarray
    y_meas: np.ndarray
    u: np.ndarray
    reset_times: np.ndarray
    mode: str
    reset_coordinates: str
    diverged: bool = False
    diverged_at: float = np.nan
    diverged_value: float = np.nan
    settings: dict = field(default_factory=dict, repr=False)
    decimate: int = 1
    overflows: int = 0
    first_overflow_s: float = np.nan
    arithmetic: dict = field(default_factory=lambda: {"arithmetic": "double"}, repr=False)

    @property
    def e_meas(self):
        return self.r - self.y_meas

    @property
    def e(self):
        """Measured error ``r - y_meas`` (the controller's input)."""
        return self.e_meas

    @property
    def e_true(self):
        return self.r - self.y

    @property
    def n_resets(self):
        return int(self.reset_times.size)

    _headline = ("n_resets", "diverged", "diverged_at", "mode", "reset_coordinates", "decimate")

    def _summary_lines(self):
        if self.arithmetic.get("arithmetic") != "fixed point":
            return []
        first = "" if not self.overflows else f", the first at t = {self.first_overflow_s:.6g} s"
        return [f"fixed-point controller: {self.overflows} overflows{first}"]

    def __iter__(self):
        """``t, y = res``, as python-control's ``TimeResponseData`` of a SISO system unpacks
        (``time``, ``outputs``): time in s and the plant output ``y``."""
        return iter((self.t, self.y))

    _columns = {"t": "t", "r": "r", "y": "y", "y_meas": "y_meas", "u": "u", "e_meas": "e_meas", "e_true": "e_true"}

    def to_timeresponse(self):
        """The run as python-control's ``TimeResponseData``.

        Returns
        -------
        control.TimeResponseData
            ``time = t`` (s); input ``r``; outputs ``y``, ``y_meas``, ``u``, ``e_meas`` (rows in that
            order, labelled so); no states. After a divergence the traces are NaN, as here.

        Examples
        --------
        >>> import numpy as np, clegg
        >>> from clegg import systems
        >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), fs=10e3)
        >>> t = np.arange(1000) / loop.fs
        >>> resp = clegg.simulate(loop, t, r=1e-6).to_timeresponse()
        >>> resp.output_labels, resp.outputs.shape
        (['y', 'y_meas', 'u', 'e_meas'], (4, 1000))
        """
        import control
        labels = ["y", "y_meas", "u", "e_meas"]
        loop_settings = self.settings.get("loop")
        controller = loop_settings.get("controller", "") if isinstance(loop_settings, dict) else ""
        return control.TimeResponseData(
            self.t, np.vstack([getattr(self, k) for k in labels]), inputs=self.r[None, :],
            output_labels=labels, input_labels=["r"], issiso=False, title=f"clegg {self.mode} simulation",
            sysname=str(controller) or "clegg loop",
            success=not self.diverged,
            message=f"diverged at t = {self.diverged_at:g} s" if self.diverged else None)

    def plot(self, **kwargs):
        from ..plotting import plot_time
        return plot_time(self, **kwargs)


def _signal(name, value, t):
    if value is None:
        return np.zeros(t.size)
    if callable(value):
        value = value(t)
        name = f"{name}(t)"
    a = V.array(name, value, ndim=None, min_size=0, what="real numbers (a number or one per sample of t)")
    if a.ndim == 0:
        a = np.full(t.size, float(a))
    if a.shape != t.shape:
        raise ValueError(f"{name} must be a scalar, a callable of t or an array of len(t)={t.size}, "
                         f"got shape {a.shape}")
    return a


def _time_grid(t):
    t = V.array("t", t, scalar=False, min_size=2, what="times in s")
    if np.any(np.diff(t) <= 0):
        i = int(np.flatnonzero(np.diff(t) <= 0)[0])
        raise ValueError(f"t must be an increasing 1-D time grid with at least 2 points, got t[{i}] = {float(t[i])!r} "
                         f"followed by {float(t[i + 1])!r}")
    return t


#: A run of ``simulate`` has diverged when ``|y|`` reaches ``DIVERGENCE_FACTOR`` times the largest
#: signal the loop is given (reference, disturbance, quantization step, noise level): 160 dB above
#: it, where no stable loop's transient comes (S_sigma runs use ``SIGMA_DIVERGENCE_FACTOR``).
DIVERGENCE_FACTOR = 1e8
#: Smallest signal scale of that bound (a run with a zero reference, no disturbance and an ideal
#: sensor still diverges above ``DIVERGENCE_FACTOR * MIN_SIGNAL_SCALE``).
MIN_SIGNAL_SCALE = 1e-12
#: The continuous mode bounds the norm of the whole state (plant and controller) rather than
#: ``|y|``; controller states exceed the output by the controller's gains (up to ~1e6 on the
#: paper's mass loop), so its bound is this factor wider.
STATE_NORM_FACTOR = 1e3


def divergence_threshold(*signals, q=0.0, noise=0.0):
    """Bound on ``|y|`` beyond which a run has diverged: ``DIVERGENCE_FACTOR`` times the largest of
    ``max |s|`` over ``signals``, ``q`` and ``noise`` (at least ``MIN_SIGNAL_SCALE``)."""
    scale = max([float(np.max(np.abs(s))) if np.size(s) else 0.0 for s in signals] + [q, noise, MIN_SIGNAL_SCALE])
    return DIVERGENCE_FACTOR * scale


#: In sampled mode ``t`` must be the sample grid: spacings equal to ``1/fs`` to this relative tolerance.
SAMPLE_GRID_RTOL = 1e-6

#: Default memory budget of one ``simulate`` call, bytes.
DEFAULT_MAX_BYTES = 4e9


def simulate(loop, t, r, d=None, mode="sampled", *, decimate=1, max_bytes=DEFAULT_MAX_BYTES):
    """Simulate the closed loop.

    Parameters
    ----------
    loop : Loop
    t : array_like
        Time grid in s. In sampled mode it must be the sample grid (spacing ``1/fs``);
        in continuous mode any uniform grid (zero crossings are located inside steps).
    r : array_like, float or callable
        Reference on ``t``.
    d : array_like, float or callable, optional
        Input disturbance (added to the plant input), on ``t``.
    mode : {"sampled", "continuous"}
        ``"continuous"`` refuses a loop with ``arithmetic`` (it has no controller samples to run
        in fixed point).
    decimate : int
        Keep every ``decimate``-th sample of the traces (sampled mode; reset instants stay exact),
        for long runs; 1 to ``len(t)``.
    max_bytes : float
        Refuse, with the estimate, a sampled run that would need more memory than this.

    Returns
    -------
    SimulationResult

    Examples
    --------
    >>> import numpy as np, clegg
    >>> from clegg import systems
    >>> loop = clegg.Loop(systems.stage_plant(), systems.stage_controller(), 10e3)
    >>> t = np.arange(5000) / loop.fs
    >>> res = clegg.simulate(loop, t, 30e-6 * np.sin(2 * np.pi * 10 * t))
    >>> res.n_resets, res.diverged
    (33, False)
    """
    if not isinstance(loop, Loop):
        raise TypeError(f"loop must be a clegg.Loop, got {type(loop).__name__}")
    V.choice("mode", mode, set(MODES))
    max_bytes = V.real_scalar("max_bytes", max_bytes, positive=True)
    t = _time_grid(t)
    decimate = V.integer("decimate", decimate, low=1, high=t.size)
    if mode == "sampled":
        need = batch.trace_bytes(t.size, decimate, d is not None)
        if need > max_bytes:
            raise ValueError(f"max_bytes: simulating {t.size:.3g} samples needs about {need / 1e9:.3g} GB (reference "
                             f"and reset flags at every sample, traces at every {decimate}-th), more than "
                             f"max_bytes = {max_bytes / 1e9:.3g} GB; use decimate=N, a shorter t, or raise max_bytes")
    elif loop.arithmetic is not None:
        raise ValueError(f"arithmetic: mode='continuous' simulates the ideal controller and cannot run "
                         f"{loop.arithmetic}; use mode='sampled' or a loop with arithmetic=None")
    elif decimate != 1:
        raise ValueError("decimate: continuous mode keeps every grid point; use a coarser t instead")
    r = _signal("r", r, t)
    d = _signal("d", d, t) if d is not None else None
    if mode == "sampled":
        return _simulate_sampled(loop, t, r, d, decimate)
    return _simulate_continuous(loop, t, r, d)


def _finish(loop, t, r, y, ym, u, reset_times, mode, div_k, div_v, decimate=1, overflows=0, first_k=-1):
    diverged = div_k >= 0
    first_s = float(t[first_k]) if first_k >= 0 else np.nan
    warn_overflows("simulate", overflows, first_s, stacklevel=5)
    arith = {"arithmetic": "double"}
    if loop.arithmetic is not None:
        arith = {**loop.arithmetic.describe(), **coefficient_report(batch.loop_arrays(loop))}
    at = np.nan
    if diverged:
        at = float(t[div_k])
        for a in (y, ym, u):
            a[-(-div_k // decimate):] = np.nan
        warnings.warn(f"simulation diverged at t = {at:.6g} s (|y| = {abs(div_v):.3g}); "
                      "traces are NaN from there on", DivergenceWarning, stacklevel=3)
    return SimulationResult(t[::decimate], r[::decimate], y, ym, u, reset_times, mode,
                            loop.reset_coordinates if mode == "sampled" else "exact",
                            bool(diverged), at, float(div_v) if diverged else np.nan, loop.describe(), decimate,
                            int(overflows), first_s, arith)


def _simulate_sampled(loop, t, r, d, decimate=1):
    T = loop.T
    if not np.all(np.abs(np.diff(t) - T) <= SAMPLE_GRID_RTOL * T):  # np.allclose(np.diff(t), T, rtol, atol=0)
        raise ValueError(f"t must be the sample grid of the loop (spacing 1/fs = {T:g} s) in sampled mode")
    a = batch.loop_arrays(loop)
    check_signal_scale(a, DIVERGENCE_FACTOR, {"r": float(np.max(np.abs(r))),
                                              **({} if d is None else {"d": float(np.max(np.abs(d)))})})
    thr = divergence_threshold(r, d if d is not None else [], q=loop.sensor.q, noise=loop.sensor.noise_level)
    y, ym, u, resets, div_k, div_v, n_ovf, first_k = batch.simulate_traces(a, r, d, thr, decimate=decimate)
    return _finish(loop, t, r, y, ym, u, t[np.flatnonzero(resets)], "sampled", div_k, div_v, decimate, n_ovf,
                   first_k)


def _simulate_continuous(loop, t, r, d):
    if not loop.sensor.is_ideal:
        raise ValueError("continuous mode simulates the ideal loop: the sensor must have no quantizer "
                         "and no noise (use mode='sampled')")
    if loop.delay:
        raise ValueError("continuous mode has no sampling, so no computational delay: use delay=0 or mode='sampled'")
    Ap, Bp, Cp, _ = abcd(loop.plant)
    real = loop.controller.realization()
    A, B = loop.closed_loop_matrices()
    npl = Ap.shape[0]
    Ct = np.concatenate([-real.Dt[0, 0] * Cp[0], real.Ct[0]])
    Dt = np.array([real.Dt[0, 0], 0.0])
    J = np.eye(A.shape[0])
    J[npl:, npl:] = real.A_rho
    w = np.column_stack([r, np.zeros_like(r) if d is None else d])
    thr = divergence_threshold(r, d if d is not None else [])
    gain = max(1.0, float(np.max(np.abs(A))), float(np.max(np.abs(B))))
    for name, x in (("r", r), ("d", d)):
        top = 0.0 if x is None else float(np.max(np.abs(x)))
        if not top * DIVERGENCE_FACTOR * STATE_NORM_FACTOR * gain * SIGNAL_HEADROOM <= OVERFLOW_BOUND:
            raise ValueError(f"{name}: magnitudes up to {top:.3g} are more than the continuous loop's arithmetic "
                             f"carries (its state bound {DIVERGENCE_FACTOR * STATE_NORM_FACTOR:g} x |{name}| times its "
                             f"largest matrix entry {gain:.3g} must stay far below {OVERFLOW_BOUND:g}); express the "
                             "signals in a smaller unit")
    Cw = np.concatenate([-real.Dw[0, 0] * Cp[0], real.Cw[0]])  # the reset element's output (sector law)
    Dw = np.array([real.Dw[0, 0], 0.0])
    Z, rt, div = propagate_hybrid(A, B, Ct, Dt, J, t, w, loop.rho, thresh=thr * STATE_NORM_FACTOR,
                                  law=loop.reset_law, Cw=Cw, Dw=Dw)
    y = Z[:, :npl] @ Cp[0]
    u = Z[:, npl:] @ real.C[0] + real.D[0, 0] * (r - y)
    div_k, div_v = (-1, 0.0) if div is None else (div[0], div[1])
    return _finish(loop, t, r, y, y.copy(), u, rt, "continuous", div_k, div_v)


@dataclass(frozen=True)
class OpenLoopResult(TableResult):
    """Response ``u`` of a reset element or controller to an input ``e`` (continuous mode).

    Attributes
    ----------
    t : ndarray
        Time in s.
    e : ndarray
        Input on ``t``.
    u : ndarray
        Output on ``t``.
    reset_times : ndarray
        Instants of the resets in s.
    """

    t: np.ndarray
    e: np.ndarray
    u: np.ndarray
    reset_times: np.ndarray

    _columns = {"t": "t", "e": "e", "u": "u"}

    def plot(self, ax=None, title=None):
        """``e`` and ``u`` over ``t`` (s), the reset instants marked; returns the figure.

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
        from ..plotting import plot_open_loop
        return plot_open_loop(self, ax=ax, title=title)


def simulate_open_loop(obj, t, e, rho=0.0, reset_law=None):
    """Drive a reset element or controller with ``e(t)`` in continuous time (exact mode).

    Parameters
    ----------
    obj : ResetElement or ResetController
    t : uniform time grid (s)
    e : array_like or callable
        Input on ``t`` (linear between grid points).
    rho : float
        Time-regularization hold in s.
    reset_law : ZeroCrossing, ResetBand, Hysteresis or SectorReset, optional
        When the element resets (``clegg.reset_law``; default the zero crossing); detected on the
        boundary of the law's set. ``SectorReset`` is refused for a reset-shaped controller.

    Returns
    -------
    OpenLoopResult
        ``u`` on ``t`` and the reset instants (s).

    Examples
    --------
    >>> import numpy as np, clegg
    >>> t = np.linspace(0.0, 2.0, 2001)
    >>> res = clegg.simulate_open_loop(clegg.clegg_integrator(), t, np.sin(2 * np.pi * t))
    >>> np.round(res.reset_times, 6)                 # the zero crossings of the input
    array([0.5, 1. , 1.5])
    """
    c = as_controller(obj, "obj")
    t = _time_grid(t)
    e = _signal("e", e, t)
    rho = V.real_scalar("rho", rho, nonnegative=True)
    law = check_law(reset_law)
    if law.kind == "sector" and c.is_shaped:
        raise ValueError(f"reset_law: {law!r} needs the trigger to be the reset element's input, but the controller "
                         "has a reset-shaping filter")
    real = c.realization()
    Z, rt, _ = propagate_hybrid(real.A, real.B, real.Ct[0], real.Dt[0], real.A_rho, t, e[:, None], rho, law=law,
                                Cw=real.Cw[0], Dw=real.Dw[0])
    u = Z @ real.C[0] + real.D[0, 0] * e
    return OpenLoopResult(t, e, u, rt)


__all__ = ["simulate", "simulate_open_loop", "compile_kernels", "kernel_policy", "SimulationResult", "OpenLoopResult",
           "DivergenceWarning", "ConvergenceWarning", "FixedPointWarning", "FixedPointOverflowWarning"]
