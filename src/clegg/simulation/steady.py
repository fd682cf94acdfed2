"""Steady-state detection for S_sigma (SPEC section 8).

S_sigma is the maximum of ``|e|`` over the *whole* steady state. A deterministic loop can
settle on a period of several input periods (time regularization skips resets on some
periods), and a quantized loop never repeats exactly: its per-period maxima form a
distribution. So a run is extended, in chunks and only for the points that need it, until

* the running maximum of ``|e|`` has stopped growing: no per-period maximum in the last
  ``window`` periods exceeds the maximum before them by more than ``tol`` (relative), and
* for a deterministic loop (ideal sensor: no quantizer, no noise), a periodic steady state of
  ``m <= max_subharmonic`` input periods repeats,

or until ``max_periods`` periods have been recorded, in which case the point is reported with
``converged = False`` and the reason.
"""
from __future__ import annotations

from dataclasses import asdict, dataclass

from .. import _validate as V


@dataclass(frozen=True)
class SteadyState:
    """Options of the steady-state detection of S_sigma.

    Parameters
    ----------
    n_tau : float
        Transient skipped before recording: ``n_tau`` time constants of the slowest pole of the
        sampled base-linear closed loop ...
    min_transient_periods : int
        ... and at least this many input periods.
    min_periods : int
        Periods recorded before the first test, >= 2.
    window : int
        ``M``: the running maximum must not have grown over the last ``M`` periods, >= 1.
    max_periods : int
        Cap on the recorded periods per point; a point that has not converged by then is
        returned with ``converged = False``.
    tol : float
        Relative growth of the running maximum that counts as growth (0.01 = 0.09 dB).
    max_subharmonic : int
        Longest steady-state period, in input periods, looked for in deterministic loops (>= 1).
    periodic_tol : float
        Relative agreement (to the running maximum) of per-period maxima one steady-state period
        apart that counts as a repetition.
    """

    n_tau: float = 8.0
    min_transient_periods: int = 2
    min_periods: int = 8
    window: int = 16
    max_periods: int = 400
    tol: float = 0.01
    max_subharmonic: int = 8
    periodic_tol: float = 2e-3

    def __post_init__(self):
        V.real_scalar("n_tau", self.n_tau, nonnegative=True)
        V.integer("min_transient_periods", self.min_transient_periods, low=0)
        V.integer("min_periods", self.min_periods, low=2)
        V.integer("window", self.window, low=1)
        V.integer("max_periods", self.max_periods, low=self.min_periods)
        V.real_scalar("tol", self.tol, nonnegative=True)
        V.integer("max_subharmonic", self.max_subharmonic, low=1)
        V.real_scalar("periodic_tol", self.periodic_tol, nonnegative=True)

    def to_dict(self):
        return asdict(self)
