"""Argument checks shared by the public functions.

Every check raises ``ValueError`` or ``TypeError`` whose message names the
argument, the offending value and what is allowed.
"""
from __future__ import annotations

import numbers

import numpy as np


def real_scalar(name, value, *, positive=False, nonnegative=False, finite=True,
                low=None, high=None):
    """Return ``value`` as a float after checking it is a real scalar in range."""
    if isinstance(value, bool) or not isinstance(value, (numbers.Real, np.floating, np.integer)):
        raise TypeError(f"{name} must be a real number, got {value!r} ({type(value).__name__})")
    v = float(value)
    if np.isnan(v) or (finite and not np.isfinite(v)):
        raise ValueError(f"{name} must be a finite number, got {value!r}")
    if positive and not v > 0:
        raise ValueError(f"{name} must be > 0, got {value!r}")
    if nonnegative and not v >= 0:
        raise ValueError(f"{name} must be >= 0, got {value!r}")
    if low is not None and v < low:
        raise ValueError(f"{name} must be >= {low}, got {value!r}")
    if high is not None and v > high:
        raise ValueError(f"{name} must be <= {high}, got {value!r}")
    return v


def gamma(value, name="gamma"):
    """Reset coefficient: a real number in [-1, 1]."""
    return real_scalar(name, value, low=-1.0, high=1.0)


def integer(name, value, *, low=None, high=None):
    if isinstance(value, bool) or not isinstance(value, (numbers.Integral, np.integer)):
        raise TypeError(f"{name} must be an integer, got {value!r} ({type(value).__name__})")
    v = int(value)
    if low is not None and v < low:
        raise ValueError(f"{name} must be >= {low}, got {value!r}")
    if high is not None and v > high:
        raise ValueError(f"{name} must be <= {high}, got {value!r}")
    return v


def count(name, value):
    """A thread or worker count: ``None`` (the default) or an integer >= 1 (never a bool, float or
    string)."""
    if value is None:
        return None
    return integer(name, value, low=1)


def threads(value):
    """Kernel threads in this process: ``None`` (all cores) or an integer >= 1."""
    return count("threads", value)


def workers(value):
    """Worker processes: ``None`` (none: run in this process) or an integer >= 1."""
    return count("workers", value)


def boolean(name, value):
    """A real ``bool`` (``0``/``1`` and strings are refused)."""
    if not isinstance(value, (bool, np.bool_)):
        raise TypeError(f"{name} must be True or False, got {value!r} ({type(value).__name__})")
    return bool(value)


def matrix(name, value, shape=None):
    """Return a finite 2-D float array; ``shape`` entries of ``None`` are free."""
    try:
        a = np.array(value, dtype=float)
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be a real matrix, got {value!r}") from exc
    if a.ndim == 0:
        a = a.reshape(1, 1)
    if a.ndim != 2:
        raise ValueError(f"{name} must be a 2-D matrix, got an array of shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must contain only finite numbers, got {a.tolist()}")
    if shape is not None:
        for want, got in zip(shape, a.shape):
            if want is not None and want != got:
                raise ValueError(f"{name} must have shape {tuple('n' if s is None else s for s in shape)}"
                                 f" consistent with the other matrices, got {a.shape}")
    return a


def frequencies(name, value, *, allow_zero=False):
    """Return a 1-D float array of positive, finite frequencies."""
    try:
        a = np.atleast_1d(np.asarray(value, dtype=float))
    except (TypeError, ValueError) as exc:
        raise TypeError(f"{name} must be real frequencies, got {value!r}") from exc
    if a.ndim != 1:
        raise ValueError(f"{name} must be a scalar or a 1-D array, got shape {a.shape}")
    if a.size == 0:
        raise ValueError(f"{name} must not be empty")
    bad = ~np.isfinite(a) | ((a < 0) if allow_zero else (a <= 0))
    if np.any(bad):
        need = ">= 0" if allow_zero else "> 0"
        raise ValueError(f"{name} must be finite and {need}, got {a[bad][:5].tolist()}")
    return a


def reals(name, value, *, what="numbers", **checks):
    """A list of floats from a sequence (list, tuple, 1-D array, generator) of real numbers, each
    checked as ``real_scalar(name, x, **checks)``; a single number or a string is refused."""
    if (isinstance(value, (str, bytes, dict)) or not hasattr(value, "__iter__")
            or isinstance(value, np.ndarray) and value.ndim != 1):
        raise TypeError(f"{name} must be a sequence of {what}, got {value!r}")
    return [real_scalar(name, x, **checks) for x in value]


def string(name, value):
    """A ``str``."""
    if not isinstance(value, str):
        raise TypeError(f"{name} must be a string, got {value!r} ({type(value).__name__})")
    return value


def choice(name, value, allowed):
    if value not in allowed:
        raise ValueError(f"{name} must be one of {sorted(allowed)}, got {value!r}")
    return value
