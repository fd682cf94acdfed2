"""Describing functions of reset elements and controllers (SPEC section 3).

All frequencies ``omega`` are angular frequencies in rad/s.

For an element ``(A, B, C, D, A_rho)`` driven by ``sin(omega t)`` (reset at its
zero crossings)::

    Theta(w) = (2/pi) (I + e^{pi A/w}) (I + A_rho e^{pi A/w})^-1 (I - A_rho) ((A/w)^2 + I)^-1
    H_1(w)   = C (j w I - A)^-1 (I + j Theta(w)) B + D                 (SIDF)
    H_n(w)   = C (j n w I - A)^-1 (j Theta(w)) B     for odd n >= 3    (HOSIDF)
    H_n(w)   = 0                                      for even n

``H_n`` is the complex ratio of the n-th harmonic of the output to the input
amplitude: the output's n-th harmonic is ``Im(H_n e^{j n w t})``.

For a controller ``e -> C_pre -> [R (+) C_par] -> C_post``, R's input is
``|C_pre(jw)| sin(w t + phi)`` with ``phi = angle C_pre(jw)``, so R's n-th harmonic
carries ``|C_pre(jw)| e^{j n phi}`` (not ``C_pre(jw)``) before ``C_post(j n w)``.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import control
import numpy as np
import scipy.linalg
import scipy.optimize

from . import _validate as V
from .controller import ResetController, as_controller
from .elements import ResetElement
from .lti import abcd, as_ss, freqresp


def theta(element, omega):
    """``Theta(omega)`` of a reset element, shape ``(len(omega), n, n)``.

    Parameters
    ----------
    element : ResetElement
    omega : array_like
        Input frequencies in rad/s, > 0.
    """
    if not isinstance(element, ResetElement):
        raise TypeError(f"element must be a ResetElement, got {type(element).__name__}")
    w = V.frequencies("omega", omega)
    A, Arho = element.A, element.A_rho
    n = A.shape[0]
    eye = np.eye(n)
    E = scipy.linalg.expm(np.pi * A[None] / w[:, None, None])
    Del = eye + E
    Del_rho = eye + Arho @ E
    Lam = (A @ A)[None] / (w**2)[:, None, None] + eye
    for name, M in (("I + A_rho expm(pi A/omega)", Del_rho), ("(A/omega)^2 + I", Lam)):
        bad = np.abs(np.linalg.det(M)) < 1e-300
        if np.any(bad):
            raise ValueError(f"omega={w[bad][:3].tolist()} rad/s: {name} is singular for this element; "
                             "the describing function is not defined there")
    # Del * inv(Del_rho) * (I - A_rho) * inv(Lam); order matters.
    left = np.swapaxes(np.linalg.solve(np.swapaxes(Del_rho, 1, 2), np.swapaxes(Del, 1, 2)), 1, 2)
    right = np.swapaxes(np.linalg.solve(np.swapaxes(Lam, 1, 2),
                                        np.broadcast_to((eye - Arho).T, Lam.shape)), 1, 2)
    return (2.0 / np.pi) * left @ right


def _element_hn(element, w, n):
    A, B, C, D = element.abcd()
    k = A.shape[0]
    Th = theta(element, w)
    Bv = np.broadcast_to(B, (w.size, k, 1))
    if n == 1:
        v = Bv + 1j * (Th @ Bv)
    else:
        v = 1j * (Th @ Bv)
    M = 1j * n * w[:, None, None] * np.eye(k) - A[None]
    out = (C[None] @ np.linalg.solve(M, v))[:, 0, 0]
    if n == 1:
        out = out + D[0, 0]
    return out


def _lin(block, w):
    return freqresp(*abcd(block), w)


def _harmonic(obj, w, n):
    if isinstance(obj, ResetElement):
        return _element_hn(obj, w, n)
    c = as_controller(obj, "obj")
    hr = _element_hn(c.reset, w, n)
    pre = _lin(c.pre, w)
    if n == 1:
        return pre * (hr + _lin(c.parallel, w)) * _lin(c.post, w)
    # R's input is |pre| sin(w t + phi), phi = angle pre(jw): its n-th harmonic is shifted by n phi
    return np.abs(pre) * np.exp(1j * n * np.angle(pre)) * hr * _lin(c.post, n * w)


def sidf(obj, omega):
    """Sinusoidal-input describing function (first harmonic), complex array.

    Parameters
    ----------
    obj : ResetElement or ResetController
    omega : array_like
        Input frequencies in rad/s.

    Returns
    -------
    ndarray of complex, shape ``(len(omega),)``.

    Examples
    --------
    >>> import clegg, numpy as np
    >>> np.round(clegg.sidf(clegg.clegg_integrator(), 1.0), 4)
    array([1.2732-1.j])
    """
    w = V.frequencies("omega", omega)
    return _harmonic(obj, w, 1)


def hosidf(obj, omega, n):
    """Higher-order sinusoidal-input describing function ``H_n`` (complex array).

    Parameters
    ----------
    obj : ResetElement or ResetController
    omega : array_like
        Input frequencies in rad/s (``Theta`` is evaluated there, the linear
        post-filter at ``n * omega``).
    n : int
        Harmonic number, >= 1. Even harmonics are exactly zero.
    """
    n = V.integer("n", n, low=1)
    w = V.frequencies("omega", omega)
    if n % 2 == 0:
        return np.zeros(w.shape, complex)
    return _harmonic(obj, w, n)


def sidf_frd(obj, omega, n=1):
    """The (HO)SIDF as a ``control.FrequencyResponseData`` for python-control users."""
    w = V.frequencies("omega", omega)
    return control.frd(hosidf(obj, w, n), w)


def df_validity(rho):
    """Highest input frequency (rad/s) at which the SIDF holds under time regularization.

    ``w_DFmax = pi / rho`` (paper eq. 8): above it the hold time exceeds half a
    period and resets are missed. ``rho`` in s; ``rho = 0`` gives ``inf``.
    """
    rho = V.real_scalar("rho", rho, nonnegative=True)
    return np.inf if rho == 0 else np.pi / rho


@dataclass(frozen=True)
class LoopMargins:
    """Margins of the SIDF-based open loop ``L = C_DF P``.

    Attributes
    ----------
    wc : float
        Crossover frequency in rad/s (the lowest frequency where ``|L| = 1``).
    fc_hz : float
        Same, in Hz.
    pm_deg : float
        Phase margin at ``wc`` in degrees, ``180 + angle L(j wc)``.
    gm : float
        Gain margin (absolute) at the lowest phase crossover above ``wc``; ``inf`` if none.
    w_gm : float
        Phase-crossover frequency in rad/s (``nan`` if none).
    crossovers : ndarray
        All gain crossovers found on the grid, rad/s; ``pms_deg`` the phase margin at each.
    omega, L, S : ndarray
        Frequency grid (rad/s), open loop and SIDF sensitivity ``1/(1+L)``.
    ms : float
        Peak of ``|S|``.
    w_df_max : float
        Validity limit of the SIDF (rad/s), ``inf`` without time regularization.
    """

    wc: float
    fc_hz: float
    pm_deg: float
    gm: float
    gm_db: float
    w_gm: float
    crossovers: np.ndarray
    pms_deg: np.ndarray
    omega: np.ndarray = field(repr=False)
    L: np.ndarray = field(repr=False)
    S: np.ndarray = field(repr=False)
    ms: float = np.nan
    w_df_max: float = np.inf

    def plot(self, **kwargs):
        from .plotting import plot_loop
        return plot_loop(self, **kwargs)

    def to_dict(self):
        return {"wc": self.wc, "fc_hz": self.fc_hz, "pm_deg": self.pm_deg, "gm": self.gm,
                "gm_db": self.gm_db, "w_gm": self.w_gm, "crossovers": self.crossovers.tolist(),
                "pms_deg": self.pms_deg.tolist(), "ms": self.ms, "w_df_max": self.w_df_max}


def open_loop(controller, plant, omega):
    """SIDF-based open loop ``L(j w) = C_DF(j w) P(j w)`` at ``omega`` (rad/s)."""
    w = V.frequencies("omega", omega)
    P = as_ss(plant, "plant")
    return sidf(controller, w) * _lin(P, w)


def loop_margins(controller, plant, omega=None, rho=None):
    """Crossover, phase and gain margin of the SIDF-based open loop.

    Parameters
    ----------
    controller : ResetController or ResetElement
    plant : linear block
    omega : array_like, optional
        Search grid in rad/s (default: 2000 points over 1e-2 .. 1e6 rad/s); each
        crossing is refined with a root finder.
    rho : float, optional
        Time-regularization hold in s; recorded as ``w_df_max = pi/rho``.
    """
    C = as_controller(controller)
    P = as_ss(plant, "plant")
    w = np.logspace(-2, 6, 2000) if omega is None else V.frequencies("omega", omega)
    w = np.sort(w)
    L = open_loop(C, P, w)

    def logmag(x):
        return np.log(np.abs(open_loop(C, P, [x])[0]))

    lm = np.log(np.abs(L))
    idx = np.flatnonzero(np.sign(lm[:-1]) != np.sign(lm[1:]))
    cross = np.array([scipy.optimize.brentq(logmag, w[i], w[i + 1], xtol=1e-12, rtol=1e-14) for i in idx])
    if cross.size == 0:
        raise ValueError("loop_margins: |L| does not cross 1 on the frequency grid "
                         f"{w[0]:g}..{w[-1]:g} rad/s; widen omega")
    Lc = open_loop(C, P, cross)
    pms = np.mod(np.degrees(np.angle(Lc)), 360.0) - 180.0
    wc = float(cross[0])
    # phase crossover above wc: where Im L changes sign with Re L < 0
    ph = np.unwrap(np.angle(L))
    k = np.round((ph + np.pi) / (2 * np.pi))  # nearest -180 + 360k line
    dist = ph - (-np.pi + 2 * np.pi * k)
    gm, w_gm = np.inf, np.nan
    for i in np.flatnonzero((np.sign(dist[:-1]) != np.sign(dist[1:])) & (w[:-1] >= wc)):
        if abs(dist[i]) > 1.0 or abs(dist[i + 1]) > 1.0:
            continue  # a wrap, not a crossing

        def imag_rot(x, kk=k[i]):
            v = open_loop(C, P, [x])[0]
            return np.angle(v * np.exp(-1j * (-np.pi + 2 * np.pi * kk)))
        wp = scipy.optimize.brentq(imag_rot, w[i], w[i + 1], xtol=1e-12)
        gm, w_gm = 1.0 / abs(open_loop(C, P, [wp])[0]), wp
        break
    S = 1.0 / (1.0 + L)
    w_df = np.inf if rho is None else df_validity(rho)
    return LoopMargins(wc, wc / (2 * np.pi), float(pms[0]), float(gm),
                       float(20 * np.log10(gm)) if np.isfinite(gm) else np.inf, float(w_gm),
                       cross, pms, w, L, S, float(np.max(np.abs(S))), w_df)


@dataclass(frozen=True)
class DescribingResponse:
    """SIDF, base-linear response and HOSIDFs of an element or controller on a grid.

    ``omega`` in rad/s; ``hosidf`` maps harmonic number to its complex response.
    """

    omega: np.ndarray
    sidf: np.ndarray
    base_linear: np.ndarray
    hosidf: dict
    name: str = ""

    def plot(self, **kwargs):
        from .plotting import plot_describing
        return plot_describing(self, **kwargs)

    def to_dict(self):
        d = {"omega": self.omega.tolist(), "sidf_re": self.sidf.real.tolist(), "sidf_im": self.sidf.imag.tolist(),
             "bl_re": self.base_linear.real.tolist(), "bl_im": self.base_linear.imag.tolist(), "name": self.name}
        for n, h in self.hosidf.items():
            d[f"h{n}_re"], d[f"h{n}_im"] = h.real.tolist(), h.imag.tolist()
        return d


def describing_response(obj, omega=None, harmonics=(3, 5)):
    """Describing functions of ``obj`` and its base-linear system on ``omega`` (rad/s).

    Default grid: 600 points over 1e-1 .. 1e5 rad/s.
    """
    w = np.logspace(-1, 5, 600) if omega is None else V.frequencies("omega", omega)
    hs = {int(n): hosidf(obj, w, n) for n in harmonics}
    if isinstance(obj, ResetElement):
        bl = freqresp(*obj.abcd(), w)
        name = obj.name
    else:
        c = as_controller(obj, "obj")
        bl = _lin(c.base_linear(), w)
        name = c.name
    return DescribingResponse(w, sidf(obj, w), bl, hs, name)
