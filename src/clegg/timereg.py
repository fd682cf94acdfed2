"""Time regularization (paper eq. 7): the hold ``rho`` (s) after a reset, its tuning rule, its
conversion to samples and the SIDF validity limit it sets. The reset laws it composes with are
``clegg.reset_law``."""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from . import _validate as V
from ._describe import describe_fields


@dataclass(frozen=True)
class TimeRegularization:
    """Hold ``rho`` (s): a reset may happen only when more than ``rho`` has passed
    since the last one (paper eq. 7). Crossings inside the hold are skipped.

    Parameters
    ----------
    rho : float
        Hold time in s, >= 0 (0: no regularization).
    """

    rho: float

    def __post_init__(self):
        object.__setattr__(self, "rho", V.real_scalar("rho", self.rho, nonnegative=True))

    def describe(self):
        """Plain data of every field (``clegg.Loop.describe``)."""
        return describe_fields(self)

    @classmethod
    def from_crossover(cls, fc_hz, k=2.5):
        """Tuning rule ``rho = 1/(2 k f_c)`` (paper eq. 10), ``fc_hz`` in Hz.

        Parameters
        ----------
        fc_hz : float
            Design crossover in Hz, > 0.
        k : float
            Safety factor, > 0 (5/2 recommended).

        Returns
        -------
        TimeRegularization
        """
        return cls(rho_for(fc_hz, k))

    @property
    def w_df_max(self):
        """SIDF validity limit ``pi/rho`` in rad/s (``clegg.df_validity``)."""
        return df_validity(self.rho)


#: Relative tolerance of the seconds -> samples conversion of the hold: ``rho * fs`` within
#: this of an integer m counts as exactly m (``3e-4 * 1e4`` is 2.9999999999999996 in floating point).
HOLD_ROUNDOFF = 1e-9
#: Longest hold in samples, 2**53 (9.0e15 samples, 28 500 years at 10 kHz): every hold up to it is
#: an exact double and an int64 far below the sample counters of the kernels (their "no reset yet"
#: is 2**62 samples in the past), so ``k - k_last > hold`` never overflows.
MAX_HOLD_SAMPLES = 2**53


class TimeRegularizationWarning(UserWarning):
    """A time regularization that cannot act: its hold is shorter than one sample (0 samples), so
    the loop resets as without it."""


def hold_samples(rho, fs):
    """The time-regularization hold as an integer number of samples.

    A reset is allowed when ``n * T > rho`` for the ``n`` samples since the last reset, i.e. when
    ``n > hold_samples(rho, fs)`` (``docs/notes/sampled-data.md``, "The hold in samples"). The
    conversion is done once, here: ``floor(rho * fs)``, except that a product within
    ``HOLD_ROUNDOFF`` (relative) of an integer ``m`` gives ``m`` -- so ``rho = m T`` allows a reset
    after ``m + 1`` samples, never after ``m``, whatever the round-off of ``rho`` and ``fs``.

    Parameters
    ----------
    rho : float
        Hold time in s, >= 0.
    fs : float
        Sampling rate in Hz, > 0.

    Returns
    -------
    int
        At most ``MAX_HOLD_SAMPLES`` (2**53); a longer hold is refused (``ValueError`` naming
        ``rho`` and ``fs``).

    Examples
    --------
    >>> hold_samples(3e-4, 10e3), hold_samples(3.5e-4, 10e3), hold_samples(0.0, 10e3)
    (3, 3, 0)
    """
    rho = V.real_scalar("rho", rho, nonnegative=True)
    fs = V.real_scalar("fs", fs, positive=True)
    x = rho * fs
    if not x <= MAX_HOLD_SAMPLES:
        raise ValueError(f"rho = {rho:g} s at fs = {fs:g} Hz is a hold of {x:.3g} samples, more than the "
                         f"{MAX_HOLD_SAMPLES:.3g} (2**53) allowed; rho must be <= {MAX_HOLD_SAMPLES / fs:.3g} s")
    m = round(x)
    if abs(x - m) <= HOLD_ROUNDOFF * max(1.0, x):
        return int(m)
    return int(np.floor(x))


def rho_for(fc_hz, k=2.5):
    """Hold time ``rho = 1/(2 k f_c)`` in s for crossover ``fc_hz`` (Hz) and safety factor ``k``.

    Parameters
    ----------
    fc_hz : float
        Design crossover in Hz, > 0.
    k : float
        Safety factor, > 0 (5/2 recommended).

    Returns
    -------
    float
        ``rho`` in s.

    Examples
    --------
    >>> round(rho_for(150.0, 2.5) * 1e3, 4)       # ms
    1.3333
    """
    fc = V.real_scalar("fc_hz", fc_hz, positive=True)
    k = V.real_scalar("k", k, positive=True)
    with np.errstate(over="ignore"):
        rho = 1.0 / (2.0 * k * fc)
    if not (np.isfinite(rho) and rho > 0):
        raise ValueError(f"fc_hz = {fc_hz!r} Hz and k = {k!r} give rho = 1/(2 k fc_hz) = {rho!r} s, "
                         "beyond floating point: the product 2 k fc_hz must be a finite number > 0 whose "
                         "inverse is finite")
    return rho


def df_validity(rho):
    """Highest input frequency (rad/s) at which the SIDF holds under time regularization.

    ``w_DFmax = pi / rho`` (paper eq. 8): above it the hold time exceeds half a
    period and resets are missed. ``rho`` in s; ``rho = 0`` gives ``inf``.

    Parameters
    ----------
    rho : float
        Time-regularization hold in s, >= 0.

    Returns
    -------
    float
        ``pi / rho`` in rad/s.

    Examples
    --------
    >>> import clegg
    >>> round(clegg.df_validity(1e-3), 1), clegg.df_validity(0.0)
    (3141.6, inf)
    """
    rho = V.real_scalar("rho", rho, nonnegative=True)
    return np.inf if rho == 0 else np.pi / rho
