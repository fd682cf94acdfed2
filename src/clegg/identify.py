"""Plant identification from experiment data: chirp excitation, H1 FRF estimate
with coherence, and a weighted least-squares transfer-function fit
(Sanathanan-Koerner iterations). Frequencies in Hz unless named ``omega``."""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import control
import numpy as np
import scipy.signal

from . import _validate as V
from .results import Result, TableResult


class IdentificationWarning(UserWarning):
    """The data support the estimate poorly (low coherence, a large fit error)."""


#: ``method="auto"`` rule: a record is a transient (whole-record DFT) when it ends at
#: rest, i.e. the RMS of ``u`` and of ``y`` over the last ``REST_TAIL_FRACTION`` of the
#: record are both below ``REST_LEVEL`` times their RMS over the whole record, and it
#: starts at rest, ``|y|`` over the first ``REST_HEAD_SAMPLES`` below the same level.
REST_TAIL_FRACTION = 0.05
REST_HEAD_SAMPLES = 16
REST_LEVEL = 0.05
#: Longest sweep or tail of ``chirp``, in samples (8e8 bytes per array).
MAX_CHIRP_SAMPLES = 1e8


def _at_rest(u, y):
    n = max(int(REST_TAIL_FRACTION * u.size), REST_HEAD_SAMPLES)

    def rms(v):
        return float(np.sqrt(np.mean(v**2)))
    ends = rms(u[-n:]) <= REST_LEVEL * rms(u) and rms(y[-n:]) <= REST_LEVEL * rms(y)
    starts = rms(y[:REST_HEAD_SAMPLES]) <= REST_LEVEL * rms(y)
    return ends and starts


def chirp(fs, duration, f0_hz, f1_hz, amplitude=1.0, method="logarithmic", tail=0.0):
    """Swept-sine excitation ``(t, u)`` sampled at ``fs`` (Hz) from ``f0_hz`` to ``f1_hz``.

    ``tail`` seconds of zero input follow the sweep, so that the response can decay
    (needed by ``frf_estimate(..., method="fft")``).

    Parameters
    ----------
    fs : float
        Sampling rate in Hz.
    duration : float
        Length of the sweep in s.
    f0_hz, f1_hz : float
        Start and end frequencies in Hz, ``0 < f0_hz < f1_hz < fs/2``.
    amplitude : float
        Amplitude of the sweep, > 0.
    method : {"logarithmic", "linear", "quadratic", "hyperbolic"}
        Frequency law (``scipy.signal.chirp``).
    tail : float
        Seconds of zero input after the sweep.

    Returns
    -------
    t, u : ndarray
        Time grid in s and the input.

    Examples
    --------
    >>> import clegg
    >>> t, u = clegg.chirp(1000.0, 2.0, 1.0, 100.0, tail=0.5)
    >>> t.size, float(abs(u[-500:]).max())
    (2500, 0.0)
    """
    fs = V.real_scalar("fs", fs, positive=True)
    duration = V.real_scalar("duration", duration, positive=True)
    f0 = V.real_scalar("f0_hz", f0_hz, positive=True)
    f1 = V.real_scalar("f1_hz", f1_hz, positive=True)
    if not f0 < f1 < fs / 2:
        raise ValueError(f"need 0 < f0_hz < f1_hz < fs/2 = {fs / 2:g} Hz, got f0_hz={f0:g}, f1_hz={f1:g}")
    V.choice("method", method, {"logarithmic", "linear", "quadratic", "hyperbolic"})
    tail = V.real_scalar("tail", tail, nonnegative=True)
    for name, sec in (("duration", duration), ("tail", tail)):
        if sec * fs > MAX_CHIRP_SAMPLES:
            raise ValueError(f"{name} = {sec:g} s at fs = {fs:g} Hz is {sec * fs:.3g} samples, more than the "
                             f"{MAX_CHIRP_SAMPLES:.3g} a chirp may have; {name} must be <= {MAX_CHIRP_SAMPLES / fs:.3g} s")
    t = np.arange(int(round(duration * fs))) / fs
    u = V.real_scalar("amplitude", amplitude, positive=True) * scipy.signal.chirp(t, f0, t[-1], f1, method=method)
    n_tail = int(round(tail * fs))
    return np.arange(t.size + n_tail) / fs, np.concatenate([u, np.zeros(n_tail)])


@dataclass(frozen=True)
class FRFEstimate(TableResult):
    """Frequency-response estimate with the magnitude-squared coherence, on ``freqs_hz``.

    ``method`` is the estimator used (``"welch"`` or ``"fft"``; what ``"auto"`` chose).
    """

    freqs_hz: np.ndarray
    frf: np.ndarray
    coherence: np.ndarray
    fs: float
    method: str = "welch"

    _columns = {"freq_hz": "freqs_hz", "frf": "frf", "coherence": "coherence"}

    def to_frd(self):
        """As a ``control.FrequencyResponseData`` (omega in rad/s)."""
        m = self.freqs_hz > 0
        return control.frd(self.frf[m], 2 * np.pi * self.freqs_hz[m])

    def plot(self, model=None, **kwargs):
        from .plotting import plot_frf
        return plot_frf(self, model, **kwargs)


def _signal(name, x):
    return V.array(name, x, scalar=False, what="samples of a 1-D signal")


def frf_estimate(u, y, fs, nperseg=None, band_hz=None, min_coherence=0.8, method="auto"):
    """Frequency-response estimate from input ``u`` and output ``y``.

    Parameters
    ----------
    u, y : array_like
        Equally long, finite signals sampled at ``fs``.
    fs : float
        Sample rate in Hz.
    nperseg : int, optional
        Welch segment length (default: a quarter of the record, as a power of 2).
    band_hz : (lo, hi), optional
        Band of interest: warns (``IdentificationWarning``) when the coherence there
        falls below ``min_coherence``.
    method : {"auto", "welch", "fft"}
        ``"welch"``: H1 = P_uy / P_uu averaged over Hann-windowed segments (stationary
        noise or repeated excitation). ``"fft"``: ratio of the whole record's DFTs, free
        of leakage when the record starts and ends at rest (a chirp with a decay tail);
        the right choice for lightly damped resonances, which Welch's windowed segments
        smear. ``"auto"`` (default): ``"fft"`` for a transient record, one that starts
        at rest (``|y|`` over the first ``REST_HEAD_SAMPLES`` samples below ``REST_LEVEL``
        = 5 % of its RMS) and ends at rest (``u`` and ``y`` over the last
        ``REST_TAIL_FRACTION`` = 5 % of the record below 5 % of their RMS), else
        ``"welch"``. The choice is recorded in ``FRFEstimate.method``. The coherence is
        Welch's in every case.

    Returns
    -------
    FRFEstimate

    Examples
    --------
    >>> import control, numpy as np, clegg
    >>> t, u = clegg.chirp(1000.0, 20.0, 0.5, 50.0, tail=10.0)
    >>> y = control.forced_response(control.tf([100.0], [1.0, 10.0, 100.0]), t, u).outputs
    >>> est = clegg.frf_estimate(u, y, 1000.0)
    >>> i = np.argmin(abs(est.freqs_hz - 1.0))
    >>> est.method, float(round(abs(est.frf[i]), 2))      # |P(j 2 pi)| = 1.147
    ('fft', 1.15)
    """
    if fs is None:
        raise TypeError("fs (sample rate in Hz) is required")
    fs = V.real_scalar("fs", fs, positive=True)
    u, y = _signal("u", u), _signal("y", y)
    if u.size != y.size:
        raise ValueError(f"u and y must have the same length, got {u.size} and {y.size}")
    if u.size < 256:
        raise ValueError(f"u and y are too short for a spectral estimate: {u.size} samples, need >= 256")
    if np.std(u) == 0:
        raise ValueError("u is constant: it excites nothing")
    nper = nperseg or 2 ** int(np.log2(u.size // 4))
    nper = V.integer("nperseg", nper, low=16, high=u.size)
    f, Puu = scipy.signal.welch(u, fs=fs, nperseg=nper)
    _, Puy = scipy.signal.csd(u, y, fs=fs, nperseg=nper)
    f_w, coh = scipy.signal.coherence(u, y, fs=fs, nperseg=nper)
    V.choice("method", method, {"auto", "welch", "fft"})
    if method == "auto":
        method = "fft" if _at_rest(u, y) else "welch"
    with np.errstate(divide="ignore", invalid="ignore"):
        if method == "welch":
            H = Puy / Puu
        else:
            f = np.fft.rfftfreq(u.size, 1.0 / fs)
            H = np.fft.rfft(y) / np.fft.rfft(u)
            coh = np.interp(f, f_w, coh)
    if band_hz is not None:
        lo, hi = band_hz
        m = (f >= lo) & (f <= hi)
        if m.any() and np.min(coh[m]) < min_coherence:
            warnings.warn(f"coherence falls to {np.min(coh[m]):.2f} in {lo:g}-{hi:g} Hz (< {min_coherence:g}): "
                          "the FRF is unreliable there", IdentificationWarning, stacklevel=2)
    return FRFEstimate(f, H, coh, fs, method)


@dataclass(frozen=True)
class TFFit(Result):
    """Fitted model and its relative fit error on the data used."""

    tf: control.TransferFunction
    num: np.ndarray
    den: np.ndarray
    rel_error: float
    iterations: int


def fit_tf(freqs_hz, frf, n_zeros, n_poles, weights=None, n_iter=30, tol=1e-10, max_rel_error=0.1):
    """Fit ``b(s)/a(s)`` (``a`` monic) to FRF data by Sanathanan-Koerner iterations.

    Parameters
    ----------
    freqs_hz : array_like
        Frequencies in Hz (> 0) of the data.
    frf : array_like of complex
        Measured frequency response.
    n_zeros, n_poles : int
        Degrees of numerator and denominator (``n_zeros <= n_poles``).
    weights : array_like, optional
        Per-point weights (e.g. coherence); default 1.
    max_rel_error : float
        Above this relative fit error ``||w (model - frf)|| / ||w frf||`` the fit warns
        (``IdentificationWarning``): the model does not describe the data (wrong
        orders, a smeared estimate, a band without excitation). Default 0.1.

    Returns
    -------
    TFFit

    Examples
    --------
    >>> import numpy as np, clegg
    >>> f = np.linspace(0.5, 20.0, 40)
    >>> s = 2j * np.pi * f
    >>> fit = clegg.fit_tf(f, 3.0 / (s**2 + 2 * s + 100), 0, 2)
    >>> np.round(fit.num, 6), np.round(fit.den, 6)
    (array([3.]), array([  1.,   2., 100.]))
    """
    f = V.frequencies("freqs_hz", freqs_hz)
    H = V.array("frf", frf, complex_ok=True, scalar=False, what="frequency-response values")
    if H.shape != f.shape:
        raise ValueError(f"frf must match freqs_hz in shape, got {H.shape} and {f.shape}")
    nz = V.integer("n_zeros", n_zeros, low=0)
    npo = V.integer("n_poles", n_poles, low=1)
    if nz > npo:
        raise ValueError(f"n_zeros ({nz}) must be <= n_poles ({npo}) for a proper model")
    if f.size < nz + npo + 1:
        raise ValueError(f"n_zeros = {nz} and n_poles = {npo} need at least n_zeros + n_poles + 1 = {nz + npo + 1} "
                         f"frequency points, got {f.size} in freqs_hz")
    max_rel_error = V.real_scalar("max_rel_error", max_rel_error, positive=True)
    n_iter = V.integer("n_iter", n_iter, low=1)
    tol = V.real_scalar("tol", tol, nonnegative=True)
    w = np.ones(f.size) if weights is None else V.array("weights", weights, nonnegative=True, scalar=False,
                                                         what="weights (one per frequency)")
    if w.shape != f.shape:
        raise ValueError(f"weights must have one value per frequency ({f.size}), got shape {w.shape}")
    if not np.any(w > 0):
        raise ValueError(f"weights must not all be 0, got {w[:5].tolist()}")
    # frequency scaling for conditioning: s = wn * p
    wn = float(np.exp(np.mean(np.log(2 * np.pi * f))))
    p = 1j * 2 * np.pi * f / wn
    Vn = np.vander(p, nz + 1, increasing=True)           # b0 .. b_nz
    Vd = np.vander(p, npo, increasing=True)              # a0 .. a_{n-1}; a_n = 1
    d_prev = np.ones(f.size, complex)
    coef_prev = None
    for it in range(1, n_iter + 1):
        s = w / np.abs(d_prev)
        # b(p) - H a(p) = H p^n
        M = np.hstack([Vn, -H[:, None] * Vd]) * s[:, None]
        rhs = H * p**npo * s
        Mr = np.vstack([M.real, M.imag])
        rr = np.concatenate([rhs.real, rhs.imag])
        coef, *_ = np.linalg.lstsq(Mr, rr, rcond=None)
        b, a = coef[:nz + 1], np.concatenate([coef[nz + 1:], [1.0]])
        d_prev = np.polyval(a[::-1], p)
        if coef_prev is not None and np.linalg.norm(coef - coef_prev) <= tol * np.linalg.norm(coef):
            break
        coef_prev = coef
    # unscale: s = wn p  =>  p^k = s^k / wn^k
    b_s = b / wn ** np.arange(nz + 1)
    a_s = a / wn ** np.arange(npo + 1)
    num, den = b_s[::-1] / a_s[-1], a_s[::-1] / a_s[-1]
    model = control.tf(num, den)
    err = float(np.linalg.norm(w * (model(2j * np.pi * f) - H)) / np.linalg.norm(w * H))
    if not err <= max_rel_error:
        warnings.warn(f"fit_tf: relative fit error {err:.3f} > max_rel_error = {max_rel_error:g}: the "
                      f"{nz}-zero/{npo}-pole model does not describe the data (check the orders, the band "
                      "and the FRF estimate)", IdentificationWarning, stacklevel=2)
    return TFFit(model, num, den, err, it)
