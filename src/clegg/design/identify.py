"""Plant identification from experiment data: chirp excitation, H1 FRF estimate
with coherence, and a weighted least-squares transfer-function fit
(Sanathanan-Koerner iterations). Frequencies in Hz unless named ``omega``."""
from __future__ import annotations

import warnings
from dataclasses import dataclass

import control
import numpy as np
import scipy.signal

from .. import _validate as V
from ..results import Result, TableResult


class IdentificationWarning(UserWarning):
    """The data support the estimate poorly (low coherence, a large fit error)."""


#: A record starts at rest when ``|y|`` over its first ``REST_HEAD_SAMPLES`` samples has an RMS
#: below ``REST_LEVEL`` times that of the whole record; it ends at rest when ``u`` and ``y`` over
#: its last ``REST_TAIL_FRACTION`` do.
REST_TAIL_FRACTION = 0.05
REST_HEAD_SAMPLES = 16
REST_LEVEL = 0.05
#: ``method="auto"``: ``u`` is periodic when its normalized autocorrelation has a local maximum
#: of at least ``PERIODIC_CORRELATION`` at a lag (the period, in samples) that fits at least
#: twice in the record.
PERIODIC_CORRELATION = 0.99
#: ``method="auto"``: ``u`` is a sweep (chirp, stepped sine) when the median spectral flatness
#: of its short-time spectra (``SHORT_TIME_SEGMENTS`` Hann segments, each spectrum divided by
#: the mean one) is below ``SWEEP_FLATNESS``: a sweep has its power at one frequency at a time
#: (flatness near 0), random noise everywhere in its band at all times (flatness about
#: exp(-Euler gamma) = 0.56).
SWEEP_FLATNESS = 0.1
SHORT_TIME_SEGMENTS = 64
#: The whole-record DFT tapers (half-cosine) the first / last ``TAPER_FRACTION`` of a record
#: that does not start / end at rest.
TAPER_FRACTION = 0.05
#: The DFT estimates keep the frequencies the input excites: ``|U(f)|^2`` at least
#: ``EXCITED_LEVEL`` times its largest value within a factor ``EXCITED_SPAN`` in frequency,
#: and at least ``EXCITED_FLOOR`` times its largest value overall.
EXCITED_LEVEL = 0.01
EXCITED_SPAN = 1.2
EXCITED_FLOOR = 1e-8
#: ``"periodic"`` warns when the output still changes by more than this fraction of its RMS
#: from one period to the next.
PERIODIC_SETTLED = 0.1
#: Longest sweep or tail of ``chirp``, in samples (8e8 bytes per array).
MAX_CHIRP_SAMPLES = 1e8


def _rms(v):
    return float(np.sqrt(np.mean(v**2)))


def _starts_at_rest(y):
    return _rms(y[:REST_HEAD_SAMPLES]) <= REST_LEVEL * _rms(y)


def _ends_at_rest(u, y):
    n = max(int(REST_TAIL_FRACTION * u.size), REST_HEAD_SAMPLES)
    return _rms(u[-n:]) <= REST_LEVEL * _rms(u) and _rms(y[-n:]) <= REST_LEVEL * _rms(y)


def _period(u):
    """``(period in samples, correlation)`` of a periodic ``u`` (at least two periods), else None."""
    n = u.size
    m = 1 << int(np.ceil(np.log2(2 * n)))
    r = np.fft.irfft(np.abs(np.fft.rfft(u, m)) ** 2, m)[:n // 2 + 2]
    tail = np.cumsum((u**2)[::-1])[::-1]                  # sum of u[i]^2 for i >= lag
    head = np.cumsum(u**2)                                 # sum of u[i]^2 for i <= lag
    lags = np.arange(1, n // 2 + 2)                        # periods up to n // 2, one lag beyond
    with np.errstate(divide="ignore", invalid="ignore"):
        rho = r[lags] / np.sqrt(tail[lags] * head[n - 1 - lags])
    rho = np.nan_to_num(rho)
    # local maxima (a smooth signal correlates with itself at small lags without being periodic)
    peak = np.zeros(rho.size, bool)
    peak[1:-1] = (rho[1:-1] >= rho[:-2]) & (rho[1:-1] > rho[2:])
    cand = np.flatnonzero(peak & (rho >= PERIODIC_CORRELATION) & (lags <= n // 2))
    if cand.size == 0:
        return None
    i = cand[0]
    return int(lags[i]), float(rho[i])


def _short_time_flatness(u, fs):
    """Median spectral flatness of ``u``'s short-time spectra, each divided by their mean."""
    L = max(2 ** int(np.log2(max(u.size // SHORT_TIME_SEGMENTS, 1))), 32)
    _, _, S = scipy.signal.spectrogram(u, fs=fs, window="hann", nperseg=L, noverlap=0, detrend=False)
    mean = S.mean(axis=1)
    band = mean >= 1e-3 * mean.max()
    power = S.sum(axis=0)
    active = power >= 0.1 * np.median(power)               # segments with the excitation on
    R = S[band][:, active] / mean[band, None]
    flat = np.exp(np.mean(np.log(R + 1e-12), axis=0)) / np.mean(R, axis=0)
    return float(np.median(flat))


def excitation_kind(u, fs):
    """What kind of excitation ``u`` is, as ``frf_estimate(method="auto")`` sees it.

    Parameters
    ----------
    u : array_like
        The input signal, finite, at least 256 samples.
    fs : float
        Sample rate in Hz.

    Returns
    -------
    kind : {"periodic", "sweep", "random"}
        ``"periodic"``: ``u`` repeats with a period that fits at least twice in the record
        (a multisine, periodic noise, a repeated chirp); ``"sweep"``: its short-time power is
        at one frequency at a time (a chirp, a stepped sine); ``"random"``: its short-time power
        is spread over its band at all times (noise).
    detail : str
        The measure behind the kind, in words.

    Examples
    --------
    >>> import numpy as np, clegg
    >>> t, u = clegg.chirp(1000.0, 4.0, 1.0, 100.0)
    >>> clegg.excitation_kind(u, 1000.0)[0]
    'sweep'
    >>> clegg.excitation_kind(np.random.default_rng(0).standard_normal(4000), 1000.0)[0]
    'random'
    >>> clegg.excitation_kind(np.tile(u[:1000], 4), 1000.0)[0]
    'periodic'
    """
    fs = V.real_scalar("fs", fs, positive=True)
    u = _signal("u", u)
    if u.size < 256:
        raise ValueError(f"u is too short to classify: {u.size} samples, need >= 256")
    _check_excites(u)
    per = _period(u)
    if per is not None:
        P, rho = per
        return "periodic", (f"u is periodic: period {P} samples ({P / fs:.6g} s, correlation {rho:.4f}), "
                            f"{u.size // P} whole periods")
    flat = _short_time_flatness(u, fs)
    if flat < SWEEP_FLATNESS:
        return "sweep", (f"u has its short-time power at one frequency at a time (spectral flatness "
                         f"{flat:.3f} < {SWEEP_FLATNESS:g})")
    return "random", (f"u has its short-time power spread over its band (spectral flatness "
                      f"{flat:.3f} >= {SWEEP_FLATNESS:g})")


def chirp(fs, duration, f0_hz, f1_hz, amplitude=1.0, method="logarithmic", tail=0.0):
    """Swept-sine excitation ``(t, u)`` sampled at ``fs`` (Hz) from ``f0_hz`` to ``f1_hz``.

    ``tail`` seconds of zero input follow the sweep, so that the response can decay (then
    ``frf_estimate``'s whole-record DFT is exact and needs no taper at the end).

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
                             f"{MAX_CHIRP_SAMPLES:.3g} a chirp may have; "
                             f"{name} must be <= {MAX_CHIRP_SAMPLES / fs:.3g} s")
    t = np.arange(int(round(duration * fs))) / fs
    u = V.real_scalar("amplitude", amplitude, positive=True) * scipy.signal.chirp(t, f0, t[-1], f1, method=method)
    n_tail = int(round(tail * fs))
    return np.arange(t.size + n_tail) / fs, np.concatenate([u, np.zeros(n_tail)])


@dataclass(frozen=True)
class FRFEstimate(TableResult):
    """Frequency-response estimate with the magnitude-squared coherence, on ``freqs_hz``.

    ``method`` is the estimator used (``"welch"``, ``"fft"`` or ``"periodic"``; what ``"auto"``
    chose), ``excitation`` what the input is (``"periodic"``, ``"sweep"`` or ``"random"``, see
    ``excitation_kind``) and ``method_reason`` why that estimator, in words.

    Attributes
    ----------
    freqs_hz : ndarray
        Frequencies in Hz.
    frf : ndarray of complex
        Estimated frequency response ``y/u``.
    coherence : ndarray
        Magnitude-squared coherence, in [0, 1].
    fs : float
        Sample rate of the signals in Hz.
    method : {"welch", "fft", "periodic"}
        Estimator used.
    excitation : str
        Kind of input: ``"periodic"``, ``"sweep"`` or ``"random"``.
    method_reason : str
        Why that estimator, in words.
    """

    freqs_hz: np.ndarray
    frf: np.ndarray
    coherence: np.ndarray
    fs: float
    method: str = "welch"
    excitation: str = ""
    method_reason: str = ""

    _columns = {"freq_hz": "freqs_hz", "frf": "frf", "coherence": "coherence"}

    def to_frd(self):
        """As a ``control.FrequencyResponseData`` (omega in rad/s)."""
        m = self.freqs_hz > 0
        return control.frd(self.frf[m], 2 * np.pi * self.freqs_hz[m])

    def plot(self, model=None, **kwargs):
        """Magnitude (dB), phase (deg) and coherence over frequency (Hz); returns the figure.

        Parameters
        ----------
        model : control.LTI, optional
            Model drawn over the estimate (e.g. ``fit_tf(...).tf``); it is evaluated at
            ``s = 2j pi freqs_hz``.
        **kwargs
            ``title`` (str).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting import plot_frf
        return plot_frf(self, model, **kwargs)


def _signal(name, x):
    return V.array(name, x, scalar=False, what="samples of a 1-D signal")


def _check_excites(u):
    """Refuse a constant ``u``, and one too small to square in floating point (its power
    underflows to 0: every spectral estimate would be 0/0)."""
    if np.ptp(u) == 0:
        raise ValueError("u is constant: it excites nothing")
    if not np.std(u) > 0:
        raise ValueError(f"u is too small for a spectral estimate: max |u| = {np.max(np.abs(u)):.3g}, whose "
                         "square underflows; scale u (and y) up")


def _excited(f, U2):
    """Mask of the frequencies ``U2 = |U(f)|^2`` excites (``EXCITED_LEVEL``, ``EXCITED_SPAN``)."""
    n = f.size
    lo = np.minimum(np.searchsorted(f, f / EXCITED_SPAN, "left"), np.maximum(np.arange(n) - 1, 0))
    hi = np.maximum(np.searchsorted(f, f * EXCITED_SPAN, "right") - 1, np.minimum(np.arange(n) + 1, n - 1))
    table = [U2]                                   # sparse table: table[j][i] = max U2[i : i + 2^j]
    while 2 ** len(table) <= n:
        prev, h = table[-1], 2 ** (len(table) - 1)
        table.append(np.maximum(prev[:-h], prev[h:]))
    j = np.floor(np.log2(hi - lo + 1)).astype(int)
    local = np.empty(n)
    for level in np.unique(j):
        i = j == level
        t = table[level]
        local[i] = np.maximum(t[lo[i]], t[hi[i] - 2 ** level + 1])
    return (U2 >= EXCITED_LEVEL * local) & (U2 >= EXCITED_FLOOR * U2.max()) & (U2 > 0)


def _taper(n, start, end):
    w = np.ones(n)
    nt = int(TAPER_FRACTION * n)
    ramp = 0.5 * (1 - np.cos(np.pi * np.arange(nt) / nt)) if nt > 1 else np.ones(0)
    if start:
        w[:nt] = ramp
    if end:
        w[n - nt:] = ramp[::-1]
    return w


def _periodic(u, y, fs, P):
    """DFT of the averaged settled periods: freqs, H, coherence (or None), words."""
    M = u.size // P
    yp = y[:M * P].reshape(M, P)
    change = np.sqrt(np.mean(np.diff(yp, axis=0) ** 2, axis=1))      # period to period, M - 1 values
    # the first period holds the start-up transient; later ones are used once the change from
    # one period to the next has come down to twice its smallest value (the noise)
    m0 = 1 + int(np.flatnonzero(change <= 2 * change.min())[0])
    m0 = min(m0, M - 1)
    U = np.fft.rfft(u[m0 * P:M * P].reshape(-1, P), axis=1)
    Y = np.fft.rfft(yp[m0:], axis=1)
    f = np.fft.rfftfreq(P, 1.0 / fs)
    Um, Ym = U.mean(axis=0), Y.mean(axis=0)
    keep = _excited(f, np.abs(Um) ** 2)
    H = Ym[keep] / Um[keep]
    coh = None
    if M - m0 >= 2:
        Suy = np.mean(np.conj(U[:, keep]) * Y[:, keep], axis=0)
        coh = np.abs(Suy) ** 2 / (np.mean(np.abs(U[:, keep]) ** 2, axis=0) * np.mean(np.abs(Y[:, keep]) ** 2, axis=0))
    residual = float(change[-1] / _rms(yp[-1]))
    used = f"period {M}" if m0 == M - 1 else f"periods {m0 + 1}-{M} averaged"
    words = (f"{used} of {M} (the first {m0} dropped: start-up transient; the last period of the output "
             f"differs from the one before by {100 * residual:.2g} % of its RMS), DFT at the "
             f"{int(keep.sum())} excited lines")
    return f[keep], H, coh, words, residual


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
        Band of interest in Hz, ``0 <= lo < hi``: warns (``IdentificationWarning``) when the
        coherence there falls below ``min_coherence``, or when no frequency of the estimate
        lies in it.
    min_coherence : float
        Coherence threshold for ``band_hz``, in [0, 1].
    method : {"auto", "welch", "fft", "periodic"}
        ``"welch"``: H1 = P_uy / P_uu averaged over Hann-windowed segments (stationary random
        noise); its segments smear lightly damped resonances narrower than their resolution.
        ``"fft"``: ratio of the whole record's DFTs, for a deterministic excitation (a chirp, a
        stepped sine, a transient); exact for a record that starts and ends at rest, and the
        first / last ``TAPER_FRACTION`` = 5 % of a record that does not are tapered
        (half-cosine, ``u`` and ``y`` alike) so that the jump where the record is cut does not
        ring through the resonances. ``"periodic"``: for a periodic ``u`` (a multisine,
        periodic noise; at least two periods): the DFT of one period of the averaged periods
        after the start-up transient (the first period, and more while the output still changes
        from one period to the next by more than twice the least such change), free of leakage.
        ``"auto"`` (default) decides from ``u`` (``excitation_kind``): ``"periodic"`` for a
        periodic input, ``"fft"`` for a sweep, and for random noise ``"fft"`` when the record
        starts and ends at rest (``REST_LEVEL``), else ``"welch"``. ``"fft"`` and ``"periodic"``
        keep only the frequencies the input excites (``|U|^2`` within ``EXCITED_LEVEL`` = 1 %
        of its largest value within a factor ``EXCITED_SPAN`` = 1.2 in frequency: the lines of
        a multisine, the steps of a stepped sine, the band of a chirp).
        ``FRFEstimate.method`` records the choice, ``excitation`` the kind of input and
        ``method_reason`` why. The coherence is Welch's (interpolated on ``freqs_hz``), except
        for ``"periodic"`` over at least two settled periods: the coherence of the periods'
        DFTs at the lines.

    Returns
    -------
    FRFEstimate

    Warns
    -----
    IdentificationWarning
        The coherence in ``band_hz`` falls below ``min_coherence`` (or ``band_hz`` holds no
        frequency of the estimate), or the last period of the
        output of a periodic record differs from the one before by more than ``PERIODIC_SETTLED``
        = 10 % of its RMS (a transient is left: record more periods).

    Examples
    --------
    >>> import control, numpy as np, clegg
    >>> t, u = clegg.chirp(1000.0, 20.0, 0.5, 50.0)
    >>> y = control.forced_response(control.tf([100.0], [1.0, 10.0, 100.0]), t, u).outputs
    >>> est = clegg.frf_estimate(u, y, 1000.0)
    >>> i = np.argmin(abs(est.freqs_hz - 1.0))
    >>> est.method, est.excitation, float(round(abs(est.frf[i]), 2))      # |P(j 2 pi)| = 1.147
    ('fft', 'sweep', 1.15)
    >>> print(est.method_reason)
    auto: u has its short-time power at one frequency at a time (...): a deterministic sweep,
    whole-record DFT (the last 5 % tapered: the record does not end at rest)
    """
    if fs is None:
        raise TypeError("fs (sample rate in Hz) is required")
    fs = V.real_scalar("fs", fs, positive=True)
    u, y = _signal("u", u), _signal("y", y)
    if u.size != y.size:
        raise ValueError(f"u and y must have the same length, got {u.size} and {y.size}")
    if u.size < 256:
        raise ValueError(f"u and y are too short for a spectral estimate: {u.size} samples, need >= 256")
    _check_excites(u)
    V.choice("method", method, {"auto", "welch", "fft", "periodic"})
    nper = 2 ** int(np.log2(u.size // 4)) if nperseg is None else nperseg
    nper = V.integer("nperseg", nper, low=16, high=u.size)
    min_coherence = V.real_scalar("min_coherence", min_coherence, low=0.0, high=1.0)
    if band_hz is not None:
        lo, hi = V.array("band_hz", band_hz, nonnegative=True, scalar=False, size=2,
                         what="a band (lo, hi) in Hz").tolist()
        if not lo < hi:
            raise ValueError(f"band_hz must be (lo, hi) in Hz with lo < hi, got {band_hz!r}")
    kind, detail = excitation_kind(u, fs)
    starts, ends = _starts_at_rest(y), _ends_at_rest(u, y)
    if method == "auto":
        if kind == "periodic":
            method, why = "periodic", "DFT of the averaged periods"
        elif kind == "sweep":
            method, why = "fft", "a deterministic sweep, whole-record DFT"
        elif starts and ends:
            method, why = "fft", "the record starts and ends at rest: whole-record DFT, exact for a transient"
        else:
            method, why = "welch", "stationary noise: Welch H1"
        reason = f"auto: {detail}: {why}"
    else:
        reason = f"method={method!r} given; {detail}"
    if method == "periodic" and kind != "periodic":
        raise ValueError(f"method='periodic' needs a periodic u (at least two whole periods), but {detail}")
    f, Puu = scipy.signal.welch(u, fs=fs, nperseg=nper)
    _, Puy = scipy.signal.csd(u, y, fs=fs, nperseg=nper)
    f_w, coh = scipy.signal.coherence(u, y, fs=fs, nperseg=nper)
    if method == "welch":
        reason += f" (half-overlapping segments of {nper} samples: resolution {fs / nper:.4g} Hz)"
        with np.errstate(divide="ignore", invalid="ignore"):
            H = Puy / Puu
    elif method == "fft":
        w = _taper(u.size, not starts, not ends)
        cut = [name for name, c in (("first", not starts), ("last", not ends)) if c]
        if cut:
            at_rest = {("first",): "start", ("last",): "end", ("first", "last"): "start or end"}[tuple(cut)]
            reason += (f" (the {' and '.join(cut)} {100 * TAPER_FRACTION:g} % tapered: the record does not "
                       f"{at_rest} at rest)")
        Uf, Yf = np.fft.rfft(w * u), np.fft.rfft(w * y)
        f = np.fft.rfftfreq(u.size, 1.0 / fs)
        keep = _excited(f, np.abs(Uf) ** 2)
        f, H = f[keep], Yf[keep] / Uf[keep]
        coh = np.interp(f, f_w, coh)
    else:
        P = _period(u)[0]
        f, H, coh_p, words, residual = _periodic(u, y, fs, P)
        reason += f"; {words}"
        coh = coh_p if coh_p is not None else np.interp(f, f_w, coh)
        if residual > PERIODIC_SETTLED:
            warnings.warn(f"the last period of the output differs from the one before by {100 * residual:.2g} % of "
                          f"its RMS (> {100 * PERIODIC_SETTLED:g} %): a transient is left in the estimate; record "
                          "more periods", IdentificationWarning, stacklevel=2)
    if band_hz is not None:
        m = (f >= lo) & (f <= hi)
        if not m.any():
            warnings.warn(f"band_hz = {lo:g}-{hi:g} Hz holds no frequency of the estimate ({f.size} frequencies, "
                          f"{f[0]:g}-{f[-1]:g} Hz): its coherence is not checked", IdentificationWarning, stacklevel=2)
        elif np.min(coh[m]) < min_coherence:
            warnings.warn(f"coherence falls to {np.min(coh[m]):.2f} in {lo:g}-{hi:g} Hz (< {min_coherence:g}): "
                          "the FRF is unreliable there", IdentificationWarning, stacklevel=2)
    return FRFEstimate(f, H, coh, fs, method, kind, reason)


#: The bands of ``fit_tf``'s report, as factors of ``fc_hz``: below ``fc / 3``, the crossover
#: band ``fc / 2 .. 2 fc``, the harmonics ``n fc / 1.2 .. 1.2 n fc`` (n = 3, 5: where the reset
#: controller's higher harmonics meet the plant) and above ``6 fc``.
FIT_BANDS = {"low": (0.0, 1.0 / 3.0), "crossover": (0.5, 2.0), "3fc": (3 / 1.2, 3 * 1.2), "5fc": (5 / 1.2, 5 * 1.2),
             "high": (6.0, np.inf)}


@dataclass(frozen=True)
class TFFit(Result):
    """Fitted model, its relative fit error on the data used and its error per band.

    Attributes
    ----------
    tf : control.TransferFunction
        The model ``num/den`` in s (rad/s).
    num, den : ndarray
        Coefficients in descending powers of s; ``den`` monic.
    rel_error : float
        Relative fit error ``||w (model - frf)|| / ||w frf||`` (weighted, over all the data).
    iterations : int
        Sanathanan-Koerner iterations done.
    freqs_hz : ndarray
        The data's frequencies, Hz.
    frf : ndarray of complex
        The data fitted.
    fc_hz : float
        The crossover the report is centred on, Hz (``nan`` when not given).
    band_errors : dict
        ``{band: {"lo_hz", "hi_hz", "points", "max_rel_error", "rms_rel_error"}}``: the pointwise
        relative error ``|P_fit - P_data| / |P_data|`` (unweighted) over the data in each band,
        its largest value and RMS (``nan`` for a band without data); a band holds the data with
        ``lo_hz <= f < hi_hz``. With ``fc_hz`` the bands
        are ``FIT_BANDS`` (``"low"``, ``"crossover"``, ``"3fc"``, ``"5fc"``, ``"high"``);
        without, the data's log-frequency range in thirds (``"low"``, ``"mid"``, ``"high"``).
    """

    tf: control.TransferFunction
    num: np.ndarray
    den: np.ndarray
    rel_error: float
    iterations: int
    freqs_hz: np.ndarray = None
    frf: np.ndarray = None
    fc_hz: float = np.nan
    band_errors: dict = None

    _headline = ("rel_error", "iterations", "fc_hz", "band_errors")

    @property
    def rel_errors(self):
        """Pointwise relative error ``|P_fit - P_data| / |P_data|`` on ``freqs_hz``."""
        return np.abs(self.tf(2j * np.pi * self.freqs_hz) - self.frf) / np.abs(self.frf)

    def plot(self, **kwargs):
        """Data and model (magnitude, phase) and the relative error per band, over frequency in Hz
        (``clegg.plotting.plot_tf_fit``: ``title``); returns the figure."""
        from ..plotting import plot_tf_fit
        return plot_tf_fit(self, **kwargs)


def _band_errors(f, err, fc):
    """``TFFit.band_errors`` of the pointwise relative errors ``err`` on ``f`` (Hz)."""
    if np.isfinite(fc):
        bands = {k: (a * fc, b * fc) for k, (a, b) in FIT_BANDS.items()}
    else:
        edges = np.geomspace(f[0], f[-1], 4)
        bands = {"low": (0.0, edges[1]), "mid": (edges[1], edges[2]), "high": (edges[2], np.inf)}
    out = {}
    for k, (lo, hi) in bands.items():
        m = (f >= lo) & (f < hi)
        e = err[m]
        out[k] = {"lo_hz": float(lo), "hi_hz": float(hi), "points": int(m.sum()),
                  "max_rel_error": float(np.max(e)) if e.size else np.nan,
                  "rms_rel_error": float(np.sqrt(np.mean(e**2))) if e.size else np.nan}
    return out


def fit_tf(freqs_hz, frf, n_zeros, n_poles, weights=None, n_iter=30, tol=1e-10, max_rel_error=0.1, *,
           fc_hz=None):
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
    n_iter : int
        Most Sanathanan-Koerner iterations, >= 1.
    tol : float
        Stop when the coefficients change by at most ``tol`` relative (2-norm), >= 0.
    fc_hz : float, optional
        The crossover (Hz) the model is for: the report (``band_errors``) then gives the error
        around it, at its harmonics ``3 fc`` and ``5 fc``, below and above, and the fit warns
        when the error in the crossover band or at a harmonic with data exceeds
        ``max_rel_error``. Default: the data's range in thirds.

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
    fc = np.nan if fc_hz is None else V.real_scalar("fc_hz", fc_hz, positive=True)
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
    for it in range(1, n_iter + 1):  # noqa: B007 (the iteration count is returned)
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
    bands = _band_errors(f, np.abs(model(2j * np.pi * f) - H) / np.abs(H), fc)
    if np.isfinite(fc):
        over = [f"{k} ({v['lo_hz']:.4g} .. {v['hi_hz']:.4g} Hz): {v['max_rel_error']:.3g}" for k, v in bands.items()
                if k in ("crossover", "3fc", "5fc") and v["points"] and not v["max_rel_error"] <= max_rel_error]
        if over:
            warnings.warn(f"fit_tf: the model is off the data by more than max_rel_error = {max_rel_error:g} where the "
                          f"loop needs it (fc_hz = {fc:g} Hz): largest relative error in {'; '.join(over)}",
                          IdentificationWarning, stacklevel=2)
    return TFFit(model, num, den, err, it, f, H, fc, bands)
