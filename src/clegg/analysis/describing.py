"""Describing functions of reset elements and controllers (method notes: ``docs/notes/describing-functions.md``).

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

Under ``ResetBand(delta)`` a trigger ``A_t sin(w t)`` enters the band ``|v| < delta`` at
``w t = k pi - asin(delta / A_t)``: the resets move ahead by ``asin(delta / A_t)`` (the shaped
formula with that trigger phase), none when ``A_t <= delta`` (the base-linear response); under
``Hysteresis(delta)`` the resets stay at the zero crossings when ``A_t > delta`` and vanish
otherwise. Both depend on the amplitude.
"""
from __future__ import annotations

from dataclasses import dataclass

import control
import numpy as np

from .. import _validate as V
from ..controller import as_controller
from ..elements import ResetElement
from ..lti import MODAL_CONDITION, abcd, break_frequencies, freqresp, frequency_grid
from ..reset_law import Hysteresis, ResetBand, SectorReset, ZeroCrossing, check_law
from ..results import TableResult

#: Largest effective condition number ``(1 + ||T||) / sigma_min(I + T)`` of a matrix
#: ``I + T`` that is inverted (``Del_rho``, ``Lam``). It measures both a nearly singular
#: matrix and the cancellation in forming it (for one state, ``1 + gamma e^{-pi wr/w}``
#: with gamma -> -1 at high ``w``); beyond it a solve keeps fewer than ~4 significant
#: digits in double precision (``1e12 * eps ~ 2e-4``) and the value is refused.
MAX_CONDITION = 1e12

# Pade degree-13 coefficients and the 1-norm bound below which it is accurate to
# double precision without squaring (Higham, SIAM J. Matrix Anal. Appl. 26, 2005).
_PADE13 = (64764752532480000.0, 32382376266240000.0, 7771770303897600.0, 1187353796428800.0,
           129060195264000.0, 10559470521600.0, 670442572800.0, 33522128640.0, 1323241920.0,
           40840800.0, 960960.0, 16380.0, 182.0, 1.0)
_THETA13 = 5.371920351148152


def expm_scaled(A, c):
    """``expm(c_k A)`` for every scalar ``c_k``, shape ``(len(c), n, n)``.

    Scaling and squaring with the degree-13 Pade approximant, vectorised over ``c``
    (each ``c_k A`` gets its own number of squarings): the algorithm of
    ``scipy.linalg.expm`` for one matrix, applied to all scalings at once. Unlike an
    eigendecomposition it needs no diagonalisable ``A`` (the second-order CgLp's
    critically damped lead is defective).
    """
    A = np.asarray(A, float)
    c = np.asarray(c, float).ravel()
    n = A.shape[0]
    X = c[:, None, None] * A[None]
    X2 = X @ X
    X4 = X2 @ X2
    X6 = X4 @ X2
    # squarings from max(||X^4||^(1/4), ||X^6||^(1/6)) rather than ||X||, which over-scales
    # non-normal matrices (Al-Mohy and Higham, SIAM J. Matrix Anal. Appl. 31, 2009)
    with np.errstate(over="ignore", invalid="ignore"):
        eta = np.fmin(np.maximum(_norm1(X4) ** 0.25, _norm1(X6) ** (1 / 6)), _norm1(X))
    with np.errstate(divide="ignore"):
        s = np.maximum(0, np.ceil(np.log2(eta / _THETA13))).astype(int)
    f = (2.0 ** -s)[:, None, None]
    X, X2, X4, X6 = X * f, X2 * f**2, X4 * f**4, X6 * f**6
    b = _PADE13
    eye = np.eye(n)[None]
    U = X @ (X6 @ (b[13] * X6 + b[11] * X4 + b[9] * X2) + b[7] * X6 + b[5] * X4 + b[3] * X2 + b[1] * eye)
    Vp = X6 @ (b[12] * X6 + b[10] * X4 + b[8] * X2) + b[6] * X6 + b[4] * X4 + b[2] * X2 + b[0] * eye
    E = np.linalg.solve(Vp - U, Vp + U)
    order = np.argsort(-s, kind="stable")
    E, s = E[order], s[order]
    for j in range(int(s.max(initial=0))):
        k = int(np.searchsorted(-s, -j, side="left"))   # the first k need more than j squarings
        E[:k] = E[:k] @ E[:k]
    out = np.empty_like(E)
    out[order] = E
    return out


def _norm1(X):
    return np.max(np.sum(np.abs(X), axis=1), axis=1)


def _check_conditioning(w, named):
    """Refuse ``I + T`` whose effective condition number exceeds ``MAX_CONDITION``."""
    for name, T in named:
        n = T.shape[-1]
        smin = np.linalg.svd(np.eye(n) + T, compute_uv=False)[:, -1]
        with np.errstate(divide="ignore"):
            kappa = (1.0 + np.linalg.norm(T, 2, axis=(1, 2))) / smin
        bad = ~(kappa <= MAX_CONDITION)
        if np.any(bad):
            shown = ", ".join(f"{x:g}" for x in w[bad][:3])
            raise ValueError(f"omega=[{shown}] rad/s: {name} is singular for this element "
                             f"(effective condition number {np.max(kappa[bad]):.3g} > {MAX_CONDITION:g}); "
                             "the describing function is not defined there")


def theta(element, omega):
    """``Theta(omega)`` of a reset element, shape ``(len(omega), n, n)``.

    Parameters
    ----------
    element : ResetElement
    omega : array_like
        Input frequencies in rad/s, > 0.

    Returns
    -------
    ndarray of float, shape ``(len(omega), n, n)``.

    Raises
    ------
    ValueError
        Where ``I + A_rho expm(pi A/omega)`` or ``(A/omega)^2 + I`` is singular
        (condition number above ``MAX_CONDITION``).

    Examples
    --------
    >>> import clegg, numpy as np
    >>> np.round(clegg.theta(clegg.clegg_integrator(), [1.0, 2.0]), 4)    # 4/pi for a CI
    array([[[1.2732]],
    <BLANKLINE>
           [[1.2732]]])
    """
    if not isinstance(element, ResetElement):
        raise TypeError(f"element must be a ResetElement, got {type(element).__name__}")
    w = V.frequencies("omega", omega)
    left, Lam = _reset_factors(element, w)
    eye = np.eye(element.nstates)
    right = np.swapaxes(np.linalg.solve(np.swapaxes(Lam, 1, 2),
                                        np.broadcast_to((eye - element.A_rho).T, Lam.shape)), 1, 2)
    return (2.0 / np.pi) * left @ right


def _reset_factors(element, w):
    """``Del inv(Del_rho)`` and ``(A/w)^2 + I`` on the grid ``w``, conditioning checked."""
    A, Arho = element.A, element.A_rho
    eye = np.eye(A.shape[0])
    E = expm_scaled(A, np.pi / w)
    AE = Arho @ E
    A2 = (A @ A)[None] / (w**2)[:, None, None]
    _check_conditioning(w, (("I + A_rho expm(pi A/omega)", AE), ("(A/omega)^2 + I", A2)))
    Del = eye + E
    Del_rho = eye + AE
    # Del * inv(Del_rho); order matters.
    left = np.swapaxes(np.linalg.solve(np.swapaxes(Del_rho, 1, 2), np.swapaxes(Del, 1, 2)), 1, 2)
    return left, A2 + eye


def element_harmonics(element, omega, harmonics, trigger_phase=None, modal=False):
    """Harmonic ratios ``H_n`` of a reset element for several ``n`` at once.

    Theta (one batched matrix exponential per frequency) is computed once and
    serves every harmonic.

    Parameters
    ----------
    element : ResetElement
    omega : array_like
        Input frequencies in rad/s; the input is ``sin(omega t)``.
    harmonics : sequence of int
        Harmonic numbers >= 1 (even ones are exactly 0).
    trigger_phase : array_like, optional
        Phase ``theta_s`` (rad, per frequency) of the reset trigger relative to the
        input: R resets at the zero crossings of ``sin(omega t + theta_s)`` (a shaped
        reset, ``theta_s = angle C_s(j omega)``). ``None``: the input is the trigger.
    modal : bool
        Evaluate ``(A - j n w I)^-1`` for all ``n`` at once through one eigendecomposition
        of ``A`` (fast for many harmonics; relative error ~``cond(V) eps``). A nearly
        defective ``A`` (``cond(V) > clegg.lti.MODAL_CONDITION``) is solved harmonic by harmonic anyway.

    Returns
    -------
    ndarray of complex, shape ``(len(harmonics), len(omega))``.

    Notes
    -----
    With a shaped trigger, ``Lam = w^2 I + A^2``, ``zeta = (w cos(theta_s) I -
    A sin(theta_s)) inv(Lam) B`` and ``Theta_n = (-2 j w e^{j n theta_s} / pi) Del
    inv(Del_rho) (I - A_rho) zeta``::

        H_1 = R_bl(jw) + C inv(A - j w I) Theta_1,    H_n = C inv(A - j n w I) Theta_n

    (from the half-wave antisymmetric periodic orbit with resets at ``w t = -theta_s
    + k pi``; at ``theta_s = 0`` this is the unshaped formula).
    """
    if not isinstance(element, ResetElement):
        raise TypeError(f"element must be a ResetElement, got {type(element).__name__}")
    w = V.frequencies("omega", omega)
    ns = [V.integer("n", n, low=1) for n in np.atleast_1d(harmonics).tolist()]
    A, B, C, D = element.abcd()
    k = A.shape[0]
    eye = np.eye(k)
    out = np.zeros((len(ns), w.size), complex)
    if element.reset_states.size == 0:   # no state resets: the linear response, no harmonics
        for i, n in enumerate(ns):
            if n == 1:
                out[i] = freqresp(A, B, C, D, w)
        return out
    odd = [i for i, n in enumerate(ns) if n % 2 == 1]
    if not odd:
        return out
    Bv = np.broadcast_to(B, (w.size, k, 1))
    if modal:
        lam, Vec = np.linalg.eig(A)
        modal = np.linalg.cond(Vec) <= MODAL_CONDITION
    if modal:
        CV, Vinv = (C @ Vec)[0], np.linalg.inv(Vec)

        def resolvent(n, v):   # C (A - j n w I)^-1 v, all frequencies
            return np.sum(CV * (Vinv @ v)[..., 0] / (lam - 1j * n * w[:, None]), axis=1)
    else:
        def resolvent(n, v):
            return (C[None] @ np.linalg.solve(A[None] - 1j * n * w[:, None, None] * eye, v))[:, 0, 0]
    if trigger_phase is None:
        jThB = 1j * (theta(element, w) @ Bv)
        for i in odd:
            n = ns[i]
            if modal:
                v = -(Bv + jThB if n == 1 else jThB)
                out[i] = resolvent(n, v) + (D[0, 0] if n == 1 else 0.0)
            else:
                v = Bv + jThB if n == 1 else jThB
                M = 1j * n * w[:, None, None] * eye - A[None]
                out[i] = (C[None] @ np.linalg.solve(M, v))[:, 0, 0] + (D[0, 0] if n == 1 else 0.0)
        return out
    ts = np.broadcast_to(np.asarray(trigger_phase, float), w.shape)
    left, Lam_w = _reset_factors(element, w)
    kern = left @ (eye - element.A_rho)[None]
    lin = w[:, None, None] * np.cos(ts)[:, None, None] * eye - np.sin(ts)[:, None, None] * A[None]
    zeta = lin @ np.linalg.solve(Lam_w, Bv) / (w**2)[:, None, None]
    kz = kern @ zeta
    for i in odd:
        n = ns[i]
        Th = (-2j * w * np.exp(1j * n * ts) / np.pi)[:, None, None] * kz
        out[i] = resolvent(n, Th)
        if n == 1:
            out[i] += freqresp(A, B, C, D, w)
    return out


def _element_hn(element, w, n, trigger_phase=None):
    return element_harmonics(element, w, [n], trigger_phase)[0]


def _lin(block, w):
    return freqresp(*abcd(block), w)


def _check_law_amplitude(reset_law, amplitude):
    """``(law, amplitude)`` validated: a law with a describing function (``SectorReset`` has none),
    and ``amplitude`` (> 0, finite; ``None`` allowed only under the zero crossing)."""
    law = check_law(reset_law, "reset_law")
    if isinstance(law, SectorReset):
        raise ValueError(f"reset_law: {law!r} has no describing function in clegg (its reset instants depend on "
                         "the element's output, not only on the input's phase and amplitude); simulate instead "
                         "(clegg.simulate_open_loop, clegg.pseudo_sensitivity)")
    if amplitude is None:
        if not isinstance(law, ZeroCrossing):
            raise ValueError(f"amplitude is required for reset_law={law!r}: its describing function depends on the "
                             "input amplitude (> 0, in the unit of the input; delta is in the unit of the trigger)")
        return law, None
    return law, V.real_scalar("amplitude", amplitude, positive=True)


def _law_element_hn(element, w, n, ts, gain, law, amplitude):
    """``H_n`` of R under ``law`` with the input amplitude ``amplitude``: the trigger is
    ``amplitude * gain`` (per frequency) times ``sin(w t + ts)`` relative to R's input."""
    delta = getattr(law, "delta", 0.0)
    if isinstance(law, ZeroCrossing) or delta == 0.0:   # ResetBand(0), Hysteresis(0): the zero crossing
        return _element_hn(element, w, n, ts)
    trig = amplitude * np.broadcast_to(gain, w.shape)
    resets = trig > delta              # |v| > delta somewhere in the period: the law ever fires
    out = np.zeros(w.shape, complex)
    if n == 1 and not resets.all():    # never resets: the linear response
        out[~resets] = freqresp(*element.abcd(), w[~resets])
    if resets.any():
        t0 = np.zeros(w.shape) if ts is None else np.broadcast_to(np.asarray(ts, float), w.shape)
        if isinstance(law, ResetBand):  # the band is entered asin(delta / A_t) ahead of the zero crossing
            phase = t0[resets] + np.arcsin(delta / trig[resets])
            out[resets] = _element_hn(element, w[resets], n, phase)
        elif isinstance(law, Hysteresis):  # armed every half period: the zero crossings
            out[resets] = _element_hn(element, w[resets], n, None if ts is None else t0[resets])
        else:  # pragma: no cover - refused by _check_law_amplitude
            raise AssertionError(law)
    return out


def _harmonic(obj, w, n, law=None, amplitude=None):
    law = ZeroCrossing() if law is None else law
    if isinstance(obj, ResetElement):
        return _law_element_hn(obj, w, n, None, 1.0, law, amplitude)
    c = as_controller(obj, "obj")
    pre = _lin(c.pre_block, w)
    # a shaped trigger C_s v leads R's input v by angle C_s(jw)
    shaping = _lin(c.shaping_block, w) if c.is_shaped else None
    ts = None if shaping is None else np.angle(shaping)
    gain = np.abs(pre) * (1.0 if shaping is None else np.abs(shaping))   # trigger amplitude per input amplitude
    hr = _law_element_hn(c.reset, w, n, ts, gain, law, amplitude)
    if n == 1:
        return pre * (hr + _lin(c.parallel_block, w)) * _lin(c.post_block, w)
    # R's input is |pre| sin(w t + phi), phi = angle pre(jw): its n-th harmonic is shifted by n phi
    return np.abs(pre) * np.exp(1j * n * np.angle(pre)) * hr * _lin(c.post_block, n * w)


_LAW_PARAMETERS = """    reset_law : ZeroCrossing, ResetBand or Hysteresis, optional
        The reset law (``clegg.reset_law``; default the zero crossing). ``ResetBand(delta)``
        resets where the trigger ``A_t sin(w t)`` enters ``|v| < delta``, ``asin(delta / A_t)``
        ahead of its zero crossing, and never when ``A_t <= delta``; ``Hysteresis(delta)`` at the
        zero crossings when ``A_t > delta`` and never otherwise (never resetting, the element is
        its base-linear system). ``ResetBand(0)`` and ``Hysteresis(0)`` give the zero crossing's
        value exactly. ``SectorReset`` has no describing function and is refused.
    amplitude : float, optional
        Amplitude of the input sinusoid, > 0, in the unit of ``obj``'s input (for an element its
        trigger, for a controller its input ``e``; the trigger is then ``amplitude |C_pre(jw)|``,
        times ``|C_s(jw)|`` when shaped), the unit of ``delta``. Required for ``ResetBand`` and
        ``Hysteresis``; the zero crossing's describing function does not depend on it."""


def sidf(obj, omega, reset_law=None, amplitude=None):
    """Sinusoidal-input describing function (first harmonic), complex array.

    Parameters
    ----------
    obj : ResetElement or ResetController
    omega : array_like
        Input frequencies in rad/s.
{law}

    Returns
    -------
    ndarray of complex, shape ``(len(omega),)``
        The output's first harmonic per unit input amplitude.

    Examples
    --------
    >>> import clegg, numpy as np
    >>> np.round(clegg.sidf(clegg.clegg_integrator(), 1.0), 4)
    array([1.2732-1.j])

    A reset band of half the amplitude resets 30 deg (``asin(1/2)``) ahead of the zero crossing:

    >>> np.round(clegg.sidf(clegg.clegg_integrator(), 1.0, clegg.ResetBand(0.5), amplitude=1.0), 4)
    array([0.9549-0.4487j])
    """
    w = V.frequencies("omega", omega)
    law, amplitude = _check_law_amplitude(reset_law, amplitude)
    return _harmonic(obj, w, 1, law, amplitude)


sidf.__doc__ = sidf.__doc__.replace("{law}", _LAW_PARAMETERS)


def hosidf(obj, omega, n, reset_law=None, amplitude=None):
    """Higher-order sinusoidal-input describing function ``H_n`` (complex array).

    Parameters
    ----------
    obj : ResetElement or ResetController
    omega : array_like
        Input frequencies in rad/s (``Theta`` is evaluated there, the linear
        post-filter at ``n * omega``).
    n : int
        Harmonic number, >= 1. Even harmonics are exactly zero.
{law}

    Returns
    -------
    ndarray of complex, shape ``(len(omega),)``
        ``H_n``: the n-th harmonic of the output per unit input amplitude.

    Examples
    --------
    >>> import clegg, numpy as np
    >>> ci = clegg.clegg_integrator()
    >>> np.round(clegg.hosidf(ci, 1.0, 3), 4), clegg.hosidf(ci, 1.0, 2)
    (array([0.4244+0.j]), array([0.+0.j]))
    """
    n = V.integer("n", n, low=1)
    w = V.frequencies("omega", omega)
    law, amplitude = _check_law_amplitude(reset_law, amplitude)
    if n % 2 == 0:
        return np.zeros(w.shape, complex)
    return _harmonic(obj, w, n, law, amplitude)


hosidf.__doc__ = hosidf.__doc__.replace("{law}", _LAW_PARAMETERS)


def sidf_frd(obj, omega, n=1):
    """The (HO)SIDF as a ``control.FrequencyResponseData`` for python-control users.

    Parameters
    ----------
    obj : ResetElement or ResetController
    omega : array_like
        Frequencies in rad/s.
    n : int
        Harmonic number (1: the SIDF).

    Returns
    -------
    control.FrequencyResponseData
        ``H_n`` on ``omega``, named ``"SIDF of <name>"`` (``"H<n> of <name>"`` for ``n > 1``) after
        the element's or controller's ``name``, so python-control's plots (``control.bode_plot``)
        label it.

    Examples
    --------
    >>> import clegg
    >>> frd = clegg.sidf_frd(clegg.clegg_integrator(), [1.0, 10.0])
    >>> frd.omega, frd.name
    (array([ 1., 10.]), 'SIDF of CI')
    """
    w = V.frequencies("omega", omega)
    n = V.integer("n", n, low=1)
    label = str(getattr(obj, "name", "") or type(obj).__name__)
    return control.frd(hosidf(obj, w, n), w, name=f"{'SIDF' if n == 1 else f'H{n}'} of {label}")


@dataclass(frozen=True)
class DescribingResponse(TableResult):
    """SIDF, base-linear response and HOSIDFs of an element or controller on a grid.

    ``omega`` in rad/s; ``hosidf`` maps harmonic number to its complex response.

    Attributes
    ----------
    omega : ndarray
        Frequency grid in rad/s.
    sidf : ndarray of complex
        Sinusoidal-input describing function on ``omega``.
    base_linear : ndarray of complex
        Frequency response of the base-linear system (``A_rho = I``) on ``omega``.
    hosidf : dict of int to ndarray of complex
        Higher-order SIDF per odd harmonic number ``n`` (e.g. ``{3: ..., 5: ...}``).
    name : str
        Name of the element or controller.
    """

    omega: np.ndarray
    sidf: np.ndarray
    base_linear: np.ndarray
    hosidf: dict
    name: str = ""

    _columns = {"omega": "omega", "sidf": "sidf", "base_linear": "base_linear"}

    def _column_arrays(self):
        """``omega`` (rad/s), ``sidf``, ``base_linear`` and ``h3``, ``h5``, ... (complex)."""
        return {**super()._column_arrays(), **{f"h{n}": np.asarray(h) for n, h in self.hosidf.items()}}

    def plot(self, **kwargs):
        """Bode plot of the SIDF, base linear and HOSIDF (``clegg.plotting.plot_describing``:
        ``title``, ``hz=True`` for a frequency axis in Hz instead of rad/s); returns the figure."""
        from ..plotting import plot_describing
        return plot_describing(self, **kwargs)

    def to_dict(self):
        d = {"omega": self.omega.tolist(), "sidf_re": self.sidf.real.tolist(), "sidf_im": self.sidf.imag.tolist(),
             "bl_re": self.base_linear.real.tolist(), "bl_im": self.base_linear.imag.tolist(), "name": self.name}
        for n, h in self.hosidf.items():
            d[f"h{n}_re"], d[f"h{n}_im"] = h.real.tolist(), h.imag.tolist()
        return d


def describing_response(obj, omega=None, harmonics=(3, 5)):
    """Describing functions of ``obj`` and its base-linear system on ``omega`` (rad/s).

    Parameters
    ----------
    obj : ResetElement or ResetController
    omega : array_like, optional
        Grid in rad/s. Default: derived from the poles and zeros of ``obj``'s
        base-linear system (``clegg.lti.frequency_grid``: two decades beyond the
        lowest and highest break frequency).
    harmonics : sequence of int
        Odd harmonics to compute beside the SIDF.

    Returns
    -------
    DescribingResponse

    Examples
    --------
    >>> import clegg
    >>> resp = clegg.describing_response(clegg.cglp(160, 172, 9420, 0.5), [100.0, 1000.0])
    >>> sorted(resp.hosidf), resp.sidf.shape
    ([3, 5], (2,))
    """
    if omega is None:
        r = obj if isinstance(obj, ResetElement) else as_controller(obj, "obj").realization()
        omega = frequency_grid(break_frequencies(r.A, r.B, r.C, r.D))
    w = V.frequencies("omega", omega)
    if isinstance(harmonics, (str, bytes)) or not hasattr(harmonics, "__iter__"):
        raise TypeError(f"harmonics must be a sequence of integers >= 1, got {harmonics!r}")
    hs = {n: hosidf(obj, w, n) for n in (V.integer("harmonics", h, low=1) for h in harmonics)}
    if isinstance(obj, ResetElement):
        bl = freqresp(*obj.abcd(), w)
        name = obj.name
    else:
        c = as_controller(obj, "obj")
        bl = _lin(c.base_linear(), w)
        name = c.name
    return DescribingResponse(w, sidf(obj, w), bl, hs, name)

