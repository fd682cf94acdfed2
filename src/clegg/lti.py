"""Linear blocks: conversion of user input to state space, and frequency responses.

Anything ``control.ss`` accepts is a linear block: python-control LTI objects,
scalars (static gains), ``(num, den)`` pairs and ``(A, B, C, D)`` tuples.
"""
from __future__ import annotations

import numbers
from dataclasses import dataclass

import control
import numpy as np
import scipy.linalg

from . import _validate as V


@dataclass(frozen=True, eq=False)
class LinearBlock:
    """A SISO continuous-time linear block stored as read-only ``(A, B, C, D)`` arrays.

    Immutable and picklable (python-control 0.10's ``StateSpace`` is neither);
    ``ss()`` gives the ``control.StateSpace`` view. Build one from any linear block
    with ``LinearBlock.of``.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray

    def __post_init__(self):
        A = V.array("LinearBlock A", self.A, ndim=None, min_size=0)
        n = A.shape[0] if A.ndim == 2 else 0
        A = A.reshape(n, n)
        mats = {"A": A, "B": V.array("LinearBlock B", self.B, ndim=None, min_size=0).reshape(n, 1),
                "C": V.array("LinearBlock C", self.C, ndim=None, min_size=0).reshape(1, n),
                "D": V.array("LinearBlock D", self.D, ndim=None).reshape(1, 1)}
        for k, v in mats.items():
            v.setflags(write=False)
            object.__setattr__(self, k, v)

    def __reduce__(self):
        # rebuild through the constructor, so that a loaded block is read-only again
        from dataclasses import fields
        return (LinearBlock, tuple(np.array(getattr(self, f.name)) for f in fields(self)))

    @classmethod
    def of(cls, block, name="block"):
        """``block`` (anything ``as_ss`` accepts, or a ``LinearBlock``) as a ``LinearBlock``."""
        if isinstance(block, LinearBlock):
            return block
        return cls(*abcd(as_ss(block, name)))

    @property
    def nstates(self):
        return self.A.shape[0]

    def abcd(self):
        return self.A, self.B, self.C, self.D

    def describe(self):
        """Plain data of every field (``clegg.Loop.describe``)."""
        from ._describe import describe_fields
        return describe_fields(self)

    def ss(self):
        """The block as a ``control.StateSpace`` (a new object on each call)."""
        return control.ss(self.A, self.B, self.C, self.D)

    def scaled(self, gain):
        """The block times ``gain`` (input matrices scaled, as python-control's ``gain * sys``)."""
        from dataclasses import replace
        return replace(self, B=gain * self.B, D=gain * self.D)

    def freqresp(self, omega):
        """``C (j w I - A)^-1 B + D`` at ``omega`` (rad/s)."""
        return freqresp(self.A, self.B, self.C, self.D, omega)


def as_ss(block, name="block"):
    """Return a continuous-time SISO ``control.StateSpace`` for ``block``.

    Parameters
    ----------
    block : control.LTI, float, (num, den) or (A, B, C, D)
        The linear block. A transfer function must be proper.
    name : str
        Argument name used in error messages.
    """
    if isinstance(block, bool):
        raise TypeError(f"{name} must be a linear block (LTI object, number or (num, den)), got {block!r}")
    if isinstance(block, LinearBlock):
        return block.ss()
    try:
        if isinstance(block, (numbers.Real, np.floating, np.integer)):
            if not np.isfinite(block):
                raise ValueError(f"{name} must be finite, got {block!r}")
            sys = control.ss([], [], [], [[float(block)]])
        elif isinstance(block, control.StateSpace):
            sys = block
        elif isinstance(block, control.TransferFunction):
            if block.ninputs != 1 or block.noutputs != 1:
                raise ValueError(f"{name} must be SISO, got {block.noutputs} outputs x {block.ninputs} inputs")
            sys = _tf_to_ss(block, name)
        elif isinstance(block, tuple) and len(block) == 2:
            num, den = (V.array(f"{name} {part}", x, min_size=0, what="real polynomial coefficients")
                        for part, x in zip(("numerator", "denominator"), block))
            sys = _tf_to_ss(control.tf(num, den), name)
        elif isinstance(block, tuple) and len(block) == 4:
            sys = control.ss(*(V.array(f"{name} {m}", x, ndim=None, min_size=0) for m, x in zip("ABCD", block)))
        elif isinstance(block, (control.FrequencyResponseData, MeasuredResponse)):
            raise needs_model(name)
        elif isinstance(block, control.LTI):
            sys = control.ss(block)
        else:
            raise TypeError(f"{name} must be a linear block (python-control LTI object, number, "
                            f"(num, den) or (A, B, C, D)), got {type(block).__name__}")
    except (ValueError, TypeError) as exc:
        if str(exc).startswith(name):
            raise
        raise ValueError(f"{name} is not a valid linear block: {exc}") from exc
    if sys.ninputs != 1 or sys.noutputs != 1:
        raise ValueError(f"{name} must be SISO, got {sys.noutputs} outputs x {sys.ninputs} inputs")
    if not sys.isctime():
        raise ValueError(f"{name} must be continuous time (dt=0), got dt={sys.dt}")
    for m in (sys.A, sys.B, sys.C, sys.D):
        if not np.all(np.isfinite(m)):
            raise ValueError(f"{name} has non-finite matrix entries")
    return sys


def _tf_to_ss(tf, name):
    num = np.trim_zeros(np.atleast_1d(np.asarray(tf.num[0][0], dtype=float)), "f")
    den = np.trim_zeros(np.atleast_1d(np.asarray(tf.den[0][0], dtype=float)), "f")
    if den.size == 0:
        raise ValueError(f"{name} has a zero denominator")
    if num.size > den.size:
        raise ValueError(f"{name} is improper (numerator degree {num.size - 1} > denominator "
                         f"degree {den.size - 1}); add a taming pole")
    return control.ss(tf)


def abcd(sys):
    """Return the (A, B, C, D) float arrays of a ``control.StateSpace`` or ``LinearBlock``."""
    if isinstance(sys, LinearBlock):
        return sys.abcd()
    if is_measured(sys):
        raise needs_model("plant")
    return (np.asarray(sys.A, float).reshape(sys.nstates, sys.nstates),
            np.asarray(sys.B, float).reshape(sys.nstates, 1),
            np.asarray(sys.C, float).reshape(1, sys.nstates),
            np.asarray(sys.D, float).reshape(1, 1))


def freqresp(A, B, C, D, omega):
    """Frequency response ``C (j w I - A)^-1 B + D`` of a SISO realisation.

    Parameters
    ----------
    omega : array_like
        Angular frequencies in rad/s.

    Returns
    -------
    ndarray of complex, same shape as ``omega``.
    """
    omega = np.atleast_1d(np.asarray(omega, dtype=float))
    n = A.shape[0]
    if n == 0:
        return np.full(omega.shape, complex(D[0, 0]))
    eye = np.eye(n)
    M = 1j * omega[:, None, None] * eye - A[None]
    x = np.linalg.solve(M, np.broadcast_to(B, (omega.size, n, 1)))
    return (C[None] @ x)[:, 0, 0] + D[0, 0]


#: Eigenvector bases better conditioned than this serve ``freqresp_modal``; worse
#: (repeated poles such as a double integrator) fall back to ``freqresp``.
MODAL_CONDITION = 1e8


def freqresp_modal(A, B, C, D, omega):
    """``freqresp`` for many frequencies at once through the modal form of ``A``.

    ``C (jwI - A)^-1 B = sum_i (C v_i)(u_i B) / (jw - lambda_i)``: O(n) per frequency
    instead of a solve. Relative error ~``cond(V) * eps``; a nearly defective ``A``
    (``cond(V) > MODAL_CONDITION``) is evaluated by ``freqresp`` instead. ``omega``
    (rad/s) may have any shape; the result has the same shape.
    """
    w = np.asarray(omega, dtype=float)
    n = A.shape[0]
    if n == 0:
        return np.full(w.shape, complex(D[0, 0]))
    lam, Vec = np.linalg.eig(A)
    if not np.linalg.cond(Vec) <= MODAL_CONDITION:
        return freqresp(A, B, C, D, w.ravel()).reshape(w.shape)
    left = (C @ Vec)[0]
    right = np.linalg.solve(Vec, B.astype(complex))[:, 0]
    res = left * right
    out = np.full(w.shape, complex(D[0, 0]))
    s = 1j * w
    for i in range(n):
        out = out + res[i] / (s - lam[i])
    return out


def series_abcd(first, second):
    """Realisation of ``second * first`` (signal passes ``first`` then ``second``)."""
    A1, B1, C1, D1 = first
    A2, B2, C2, D2 = second
    n1, n2 = A1.shape[0], A2.shape[0]
    A = np.block([[A1, np.zeros((n1, n2))], [B2 @ C1, A2]])
    B = np.vstack([B1, B2 @ D1])
    C = np.hstack([D2 @ C1, C2])
    D = D2 @ D1
    return A, B, C, D


def break_frequencies(A, B, C, D):
    """Poles and finite zeros of a SISO realisation, as complex roots.

    Zeros are the finite generalised eigenvalues of the Rosenbrock pencil
    ``([[A, B], [C, D]], [[I, 0], [0, 0]])``.
    """
    n = A.shape[0]
    if n == 0:
        return np.zeros(0, complex)
    poles = np.linalg.eigvals(A)
    R = np.block([[A, B], [C, D]])
    Ez = np.zeros_like(R)
    Ez[:n, :n] = np.eye(n)
    z = scipy.linalg.eigvals(R, Ez)
    zeros = z[np.isfinite(z) & (np.abs(z) < INFINITE_ZERO)]
    return np.concatenate([poles, zeros])


#: A root whose magnitude is below this fraction of the largest one (or of 1 rad/s) counts as a
#: root at the origin (an integrator), which has no break frequency.
ORIGIN_RTOL = 1e-12
#: Generalised eigenvalues of the Rosenbrock pencil above this magnitude are the infinite zeros
#: of a strictly proper system (LAPACK returns them as huge or inf), not finite zeros.
INFINITE_ZERO = 1e300

#: Density of the derived frequency grids: 200 points per decade (steps of 1.2 %),
#: plus a fine local grid around every lightly damped pole or zero (below).
GRID_POINTS_PER_DECADE = 200
#: Roots with damping ratio below this get a local grid of ``RESONANCE_POINTS``
#: points over ``wn (1 +- 6 zeta)``, so that a narrow resonance is never stepped over.
RESONANCE_DAMPING = 0.05
RESONANCE_POINTS = 61
#: Decades added on both sides of the lowest and highest break frequency.
GRID_MARGIN_DECADES = 2.0
#: Band used when a system has no nonzero pole or zero (e.g. a pure integrator), rad/s.
FALLBACK_BAND = (1e-2, 1e2)


def frequency_grid(roots, lo=None, hi=None):
    """A log-spaced grid in rad/s covering the break frequencies of ``roots``.

    Parameters
    ----------
    roots : array_like of complex
        Poles and zeros (e.g. from ``break_frequencies``); roots at the origin are ignored.
    lo, hi : float, optional
        Force the band's ends (rad/s); by default ``GRID_MARGIN_DECADES`` decades
        beyond the lowest and highest nonzero break frequency (``FALLBACK_BAND``
        if there is none).

    Returns
    -------
    ndarray, sorted, unique, rad/s.
    """
    r = np.asarray(roots, complex).ravel()
    wn = np.abs(r)
    tiny = ORIGIN_RTOL * max(float(np.max(wn, initial=0.0)), 1.0)
    keep = wn > tiny
    r, wn = r[keep], wn[keep]
    if wn.size:
        pad = 10.0 ** GRID_MARGIN_DECADES
        lo0, hi0 = float(np.min(wn)) / pad, float(np.max(wn)) * pad
    else:
        lo0, hi0 = FALLBACK_BAND
    lo = lo0 if lo is None else lo
    hi = hi0 if hi is None else hi
    n = max(int(np.ceil(GRID_POINTS_PER_DECADE * np.log10(hi / lo))) + 1, 2)
    parts = [np.geomspace(lo, hi, n)]
    zeta = np.abs(r.real) / np.maximum(wn, tiny)
    for w0, z in zip(wn[zeta < RESONANCE_DAMPING], zeta[zeta < RESONANCE_DAMPING]):
        half = 6.0 * max(z, 1e-6)
        local = w0 * (1.0 + np.linspace(-half, half, RESONANCE_POINTS))
        parts.append(local[(local >= lo) & (local <= hi) & (local > 0)])
    return np.unique(np.concatenate(parts))


# ----------------------------------------------------------------------------- plant responses
def needs_model(name="plant", what="this"):
    """The ``TypeError`` for measured frequency-response data where a parametric model is needed."""
    return TypeError(f"{name} is measured frequency-response data (a control.FrequencyResponseData, e.g. from "
                     f"clegg.load_frf): {what} needs a parametric model; fit one with "
                     "clegg.fit_tf(frd.omega / (2 * np.pi), frd.frdata.ravel(), n_zeros, n_poles, fc_hz=...) and "
                     "check its fit report (band_errors) around the crossover and its harmonics")


class ModelResponse:
    """The response of a parametric plant (a ``LinearBlock``): exact at every frequency.

    The common interface of plant responses (``plant_response``): ``at(omega)`` (rad/s),
    ``rel_error(omega)`` (the estimated relative error of ``at``), ``covers(omega)``, ``band``,
    ``model()`` and ``measured``.
    """

    measured = False
    band = (0.0, np.inf)

    def __init__(self, block):
        self.block = LinearBlock.of(block, "plant")

    def model(self, what="this"):
        """The ``LinearBlock``."""
        return self.block

    def at(self, omega, outside="raise", modal=False):
        """``P(j omega)`` (``omega`` in rad/s, any shape); ``modal``: by ``freqresp_modal``
        (``outside`` is that of ``MeasuredResponse.at``: a model covers every frequency)."""
        w = np.asarray(omega, float)
        if modal:
            return freqresp_modal(*self.block.abcd(), w)
        return freqresp(*self.block.abcd(), w.ravel()).reshape(w.shape)

    def covers(self, omega):
        return np.ones(np.shape(omega), bool)

    def rel_error(self, omega):
        return np.zeros(np.shape(omega))


@dataclass(frozen=True, eq=False)
class MeasuredResponse:
    """A plant known by its frequency response at ``omega`` (rad/s) only: measured data.

    Between the samples ``at`` interpolates ``log P`` (log-magnitude and unwrapped phase)
    linearly in ``log omega``: exact at the samples and for every power law ``c s^k`` (an
    integrator, a mass), with a relative error ``|d log P| ~ t (1 - t) h^2 |f''| / 2`` between
    samples ``h`` apart in ``log omega`` (``f = log P``, ``t`` the fraction of the step), which
    ``rel_error`` estimates from the data's second differences. The phase is unwrapped from
    sample to sample (``numpy.unwrap``): data whose phase steps by more than 180 deg between two
    samples (a resonance measured on too coarse a grid) are ambiguous there, and their second
    differences, so ``rel_error``, are large. Outside ``band`` there is no
    value (``at`` raises, or gives NaN with ``outside="nan"``): nothing is extrapolated.

    Build one with ``MeasuredResponse.of(frd)`` (or ``plant_response``).

    Attributes
    ----------
    omega : ndarray
        The data's frequencies in rad/s, strictly increasing, > 0.
    response : ndarray of complex
        ``P(j omega)``, finite and nonzero.
    name : str
        Name of the data (e.g. the file's stem).
    """

    omega: np.ndarray
    response: np.ndarray
    name: str = ""

    measured = True

    def __post_init__(self):
        w = V.frequencies("plant omega", self.omega)
        h = V.array("plant response", self.response, complex_ok=True, scalar=False,
                    what="frequency-response values")
        h = np.asarray(h, complex).ravel()
        if h.shape != w.shape:
            raise ValueError(f"plant: the response has {h.size} values and omega {w.size}: one per frequency")
        if w.size < 2:
            raise ValueError(f"plant: measured data need at least 2 frequencies, got {w.size}")
        if np.any(np.diff(w) <= 0):
            i = int(np.flatnonzero(np.diff(w) <= 0)[0])
            raise ValueError(f"plant: the data's frequencies must increase strictly, got {w[i + 1]:g} rad/s after "
                             f"{w[i]:g} rad/s")
        if np.any(h == 0):
            raise ValueError(f"plant: the response is 0 at {w[h == 0][:3].tolist()} rad/s; a measured plant "
                             "response must be nonzero (its logarithm is interpolated)")
        for k, v in (("omega", w), ("response", h)):
            v = np.array(v)
            v.setflags(write=False)
            object.__setattr__(self, k, v)
        object.__setattr__(self, "name", str(self.name))

    @classmethod
    def of(cls, data, name="plant"):
        """``data`` as a ``MeasuredResponse``.

        Parameters
        ----------
        data : control.FrequencyResponseData or MeasuredResponse
            SISO measured data (``omega`` in rad/s).
        name : str
            Argument name used in error messages.
        """
        if isinstance(data, MeasuredResponse):
            return data
        if not isinstance(data, control.FrequencyResponseData):
            raise TypeError(f"{name} must be a control.FrequencyResponseData, got {type(data).__name__}")
        if data.ninputs != 1 or data.noutputs != 1:
            raise ValueError(f"{name} must be SISO, got {data.noutputs} outputs x {data.ninputs} inputs")
        h = np.asarray(data.frdata if hasattr(data, "frdata") else data.fresp)   # fresp: older python-control
        return cls(np.asarray(data.omega, float), h.ravel(), getattr(data, "name", "") or "")

    def __reduce__(self):
        return (MeasuredResponse, (np.array(self.omega), np.array(self.response), self.name))

    def __mul__(self, gain):
        """The data times a real gain (``gain * P``, as for a model)."""
        if isinstance(gain, bool) or not isinstance(gain, (numbers.Real, np.floating, np.integer)):
            return NotImplemented
        return MeasuredResponse(self.omega, float(gain) * self.response, self.name)

    __rmul__ = __mul__

    def describe(self):
        """Plain data: the frequencies (rad/s) and the real and imaginary parts."""
        return {"omega": self.omega.tolist(), "re": self.response.real.tolist(),
                "im": self.response.imag.tolist(), "name": self.name}

    def frd(self):
        """The data as a ``control.FrequencyResponseData``."""
        return control.frd(np.array(self.response), np.array(self.omega), name=self.name or None)

    @property
    def band(self):
        """``(lowest, highest)`` frequency of the data, rad/s."""
        return float(self.omega[0]), float(self.omega[-1])

    def model(self, what="this"):
        """No model: a ``TypeError`` naming ``clegg.fit_tf``.

        Parameters
        ----------
        what : str
            What needs the model, for the message.
        """
        raise needs_model("plant", what)

    def _log(self):
        return np.log(np.abs(self.response)) + 1j * np.unwrap(np.angle(self.response))

    @property
    def max_phase_step_deg(self):
        """The largest phase step between two neighbouring samples, deg (unwrapped)."""
        return float(np.degrees(np.max(np.abs(np.diff(self._log().imag)))))

    def covers(self, omega):
        """Whether each frequency lies within the data's band (bool array).

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s.
        """
        w = np.asarray(omega, float)
        lo, hi = self.band
        # a frequency that is a sample up to round-off (e.g. 2 pi f of a grid in Hz) counts as inside
        return (w >= lo * (1 - 1e-12)) & (w <= hi * (1 + 1e-12))

    def _locate(self, omega, outside):
        w = np.asarray(omega, float)
        inside = self.covers(w)
        if outside == "raise" and not np.all(inside):
            bad = w[~inside]
            lo, hi = self.band
            raise ValueError(f"omega: {bad.size} frequencies outside the plant's measured data "
                             f"({lo:.6g} .. {hi:.6g} rad/s = {lo / (2 * np.pi):.6g} .. {hi / (2 * np.pi):.6g} Hz), "
                             f"e.g. {', '.join(f'{x:.6g}' for x in bad.ravel()[:3])} rad/s: measured data are not "
                             "extrapolated")
        x = np.log(np.clip(w, *self.band))
        lx = np.log(self.omega)
        i = np.clip(np.searchsorted(lx, x, side="right") - 1, 0, lx.size - 2)
        t = np.clip((x - lx[i]) / (lx[i + 1] - lx[i]), 0.0, 1.0)
        return inside, i, t

    def at(self, omega, outside="raise", modal=False):
        """``P(j omega)`` (rad/s, any shape), interpolated between the samples (see the class).

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s.
        outside : {"raise", "nan"}
            A frequency outside ``band``: a ``ValueError`` naming it, or NaN there.
        modal : bool
            Ignored (the interface of ``ModelResponse``).
        """
        inside, i, t = self._locate(omega, outside)
        f = self._log()
        out = np.exp((1 - t) * f[i] + t * f[i + 1])
        return np.where(inside, out, np.nan + 0j)

    def curvature(self):
        """``|d^2 log P / d (log w)^2|`` at each sample (second differences; 0 at both ends)."""
        f, x = self._log(), np.log(self.omega)
        c = np.zeros(x.size)
        if x.size >= 3:
            h0, h1 = np.diff(x)[:-1], np.diff(x)[1:]
            d2 = 2 * ((f[2:] - f[1:-1]) / h1 - (f[1:-1] - f[:-2]) / h0) / (h0 + h1)
            c[1:-1] = np.abs(d2)
            c[0], c[-1] = c[1], c[-2]
        return c

    def rel_error(self, omega):
        """Estimated relative error ``|d log P|`` of ``at``: 0 at the samples,
        ``t (1 - t) h^2 max(|f''|) / 2`` between two (``max`` over both ends); NaN outside ``band``.

        Parameters
        ----------
        omega : array_like
            Frequencies in rad/s.
        """
        inside, i, t = self._locate(omega, "nan")
        c = self.curvature()
        h = np.diff(np.log(self.omega))
        err = 0.5 * t * (1 - t) * h[i] ** 2 * np.maximum(c[i], c[i + 1])
        return np.where(inside, err, np.nan)

    def grid_error(self):
        """The largest estimated relative error of ``at`` between the samples (``h^2 |f''| / 8``)."""
        c = self.curvature()
        h = np.diff(np.log(self.omega))
        return float(np.max(h**2 * np.maximum(c[:-1], c[1:]) / 8.0))

    def summary(self):
        """One line: the data's points, band and interpolation accuracy."""
        lo, hi = self.band
        return (f"measured plant data{' ' + repr(self.name) if self.name else ''}: {self.omega.size} frequencies, "
                f"{lo / (2 * np.pi):.4g} .. {hi / (2 * np.pi):.4g} Hz; interpolated linearly in log w (log-magnitude "
                f"and phase), estimated relative error at most {self.grid_error():.2g} between samples")


def is_measured(plant):
    """Whether ``plant`` is measured frequency-response data (an FRD or a ``MeasuredResponse``)."""
    return isinstance(plant, (control.FrequencyResponseData, MeasuredResponse))


def plant_response(plant, name="plant"):
    """The plant's response, ``ModelResponse`` or ``MeasuredResponse``: what a frequency-domain
    analysis asks for (``at(omega)`` in rad/s, ``rel_error``, ``covers``, ``band``, ``model()``).

    Parameters
    ----------
    plant : linear block, control.FrequencyResponseData or MeasuredResponse
    name : str
        Argument name used in error messages.
    """
    if isinstance(plant, (ModelResponse, MeasuredResponse)):
        return plant
    if isinstance(plant, control.FrequencyResponseData):
        return MeasuredResponse.of(plant, name)
    return ModelResponse(LinearBlock.of(plant, name))
