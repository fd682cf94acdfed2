"""Closed-loop higher-order describing functions and the frequency-domain pseudo-sensitivity.

The loop in Lur'e form: reference ``w = r``, performance output ``z = e``, reset input
``y`` (R's input, the output of ``C_pre``) and reset output ``u`` (R's output). For
``r = sin(w t)`` the steady-state error is written ``e(t) = sum_n Im(S_zn e^{j n w t})``
(odd ``n``; even harmonics vanish) and

    S_inf(w) = max over one period of |e(t)|       (the frequency-domain S_sigma)

Two methods give the harmonics ``S_zn`` (error) and ``S_yn`` (reset input):

``method="hosidf"``: the closed-loop HOSIDF of van Eijk, Kostic and HosseinNia.
With the linear blocks ``C_pre``, ``C_par``, ``C_post`` and the plant ``P``::

    G_wz = 1/(1 + P C_post C_par C_pre)     G_uz = -P C_post G_wz
    G_wy = C_pre G_wz                       G_uy = C_pre G_uz
    S_y1 = G_wy / (1 - G_uy H_1)            S_z1 = G_wz + G_uz H_1 S_y1
    D_n  = H_n(w) S_y1(w) e^{j (n-1) angle S_y1(w)} / (1 - G_uy(n w) R_bl(n w))
    S_zn = G_uz(n w) D_n                    S_yn = G_uy(n w) D_n        (odd n >= 3)

``H_n`` are R's open-loop HOSIDFs at ``w`` (for a shaped reset, at the trigger phase
``angle C_s(jw)``), ``R_bl`` its base-linear response. It takes the reset instants from
the first harmonic of the trigger and lets R act on the higher harmonics through its
base-linear part. A HOSIDF point is ``valid`` when the exact orbit below is the loop's
and its S_inf lies within ``tol_db`` of the orbit's (``error_db``): no cheaper rule
predicted that error on the loops of ``docs/notes/closed-loop.md`` (the reset shift
does not: 4.4 deg gave 0.52 dB on one loop, 4.8 deg 0.05 dB on another).

``method="orbit"``: the exact two-reset periodic orbit of the closed loop. With
``x' = A x + B r``, jump map ``J``, the base-linear response ``x_bl = Im(X e^{jwt})``,
``E = e^{A pi/w}`` and ``M = (I + J E)^-1 (I - J)``, the orbit that resets at ``w t_1``
and ``w t_1 + pi`` has ``x(t_1+) - x_bl(t_1) = -M x_bl(t_1)``, and the trigger vanishing
at ``t_1`` gives ``w t_1 = -atan2(b, a)`` in closed form (``a sin + b cos`` is the trigger
before the jump). Its harmonics follow exactly from ``(A - j n w I)^-1``. ``valid`` where
the orbit's trigger crosses zero only at those two instants and the base-linear loop
is stable: there it is the steady state a simulation converges to (up to the truncation
of the series at ``n_harmonics``). With a ``Loop``'s time regularization (hold ``rho``),
crossings within ``rho`` after a reset are skipped as in the loop, and the orbit needs
``rho < pi/w``.

``method="auto"`` (default): per point the orbit where it is valid, the HOSIDF elsewhere
(``method_used``).

Frequencies are in Hz where named ``_hz``, otherwise rad/s. Every harmonic is evaluated
at ``n w`` itself, i.e. on the grid extended internally to ``n_max`` times the highest
frequency, so the highest frequencies keep all their harmonics.
"""
from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from .. import _validate as V
from ..controller import as_controller
from ..loop import base_linear_closed_loop
from ..lti import MODAL_CONDITION, freqresp_modal, needs_model, plant_response
from ..results import TableResult
from ._loopargs import loop_analysis
from .describing import MAX_CONDITION, element_harmonics, expm_scaled

METHODS = ("auto", "hosidf", "orbit")
#: Samples per period of the reconstructed signals, per harmonic: the max of |e| is
#: located on this grid (zero-padded inverse FFT), then refined by Newton steps.
SAMPLES_PER_HARMONIC = 8
#: Newton steps refining the maximum of |e(theta)| and the trigger's crossing.
REFINE_STEPS = 3
#: Default tolerance (dB) of ``valid`` for ``method="hosidf"``: its S_inf within this of the exact
#: two-reset orbit's. Measured on four loops not in the paper (``docs/notes/closed-loop.md``):
#: the orbit agrees with the continuous-mode simulation to 2.4e-3 dB or better wherever the loop
#: resets twice, so the orbit is the yardstick; the HOSIDF is 0.0-1.3 dB off it there.
TOL_DB = 0.2
#: Newton steps on the trigger's derivative that decide whether a dip of the reconstructed
#: trigger between samples of one sign reaches zero (a close pair of crossings, or a tangency).
DIP_STEPS = 6
#: A sample of the orbit's trigger counts towards a sign change only if its magnitude exceeds this
#: fraction of the largest one: at both resets the trigger is zero up to round-off.
TRIGGER_CLEARANCE = 1e-9


@dataclass(frozen=True)
class ClosedLoopHOSIDF(TableResult):
    """Closed-loop harmonics of a reset loop and its frequency-domain pseudo-sensitivity.

    Attributes
    ----------
    freqs_hz : ndarray
        Input frequencies in Hz (``omega = 2 pi freqs_hz`` in rad/s).
    harmonics : ndarray of int
        The odd harmonic numbers used, ``1, 3, ..., n_max``.
    s_z, s_y : ndarray of complex, shape ``(len(freqs_hz), len(harmonics))``
        ``S_zn`` (error) and ``S_yn`` (reset input) per unit reference amplitude: for
        ``r = sin(w t)``, ``e(t) = sum_n Im(S_zn e^{j n w t})``.
    s_inf : ndarray
        Predicted ``max_t |e(t)|`` per unit amplitude (ratio); ``s_inf_db`` in dB.
    crossings : ndarray of int
        Resets per period as far as the frequency domain can tell: the zero crossings of the
        two-reset orbit's trigger in the time domain (outside the hold, with time
        regularization) wherever that orbit could be computed, else ``series_crossings``. 2
        where the loop resets twice; more than 2 means it resets more often (the number is the
        two-reset orbit's, not the loop's own count: 6 and 6 on the stage at 10 Hz, 10 and 18
        on the shaped loop of the tests at 28.5 Hz).
    series_crossings : ndarray of int
        Zero crossings per period of the trigger reconstructed from the harmonics returned at
        that point (of the HOSIDF or the orbit), counted exactly (``series_crossings``).
        Where it differs from ``crossings`` (``crossings_disagree``) the series misses fast
        post-reset crossings, or shows crossings the loop does not have.
    reset_shift_deg : ndarray
        Angle (deg of the input period) between the trigger's first-harmonic zero crossing and
        the crossing of the whole reconstructed trigger.
    valid : ndarray of bool
        The point is the loop's steady state to within ``tol_db``: the two-reset orbit is
        the loop's (``crossings == 2``, stable base-linear loop, well-conditioned jump
        equations), and a HOSIDF point's ``S_inf`` is within ``tol_db`` of that orbit's
        (``|error_db| <= tol_db``). The orbit itself agrees with the continuous-mode
        simulation to 0.01 dB (2.4e-3 dB observed, ``docs/notes/closed-loop.md``).
    error_db : ndarray
        ``S_inf`` of the point minus the exact orbit's, in dB: 0 where the orbit is used,
        NaN where there is no valid orbit to compare with (or ``check_orbit=False``).
    method_used : ndarray of str
        Per point, ``"orbit"`` or ``"hosidf"``: which method gave its harmonics.
    sigma_2 : ndarray
        ``(sqrt(sum_n |S_zn|^2) - |S_z1|) / |S_z1|``: weight of the higher harmonics.
    method : {"auto", "hosidf", "orbit"}
        The method requested.
    tol_db : float
        Tolerance of ``valid`` for HOSIDF points, dB.
    ignored : tuple of str
        What of a ``Loop`` the prediction leaves out (quantization, noise, delay, sampling,
        time regularization beyond the half period); empty for ``(plant, controller)``.
    name : str
        Name of the controller.
    data_harmonics : ndarray of int
        Per point, the highest harmonic ``n`` whose frequency ``n f`` lies within the plant's
        measured data (``harmonics[-1]`` everywhere for a parametric plant). The harmonics
        above it are left out (``S_zn = S_yn = 0``: the data say nothing there, and nothing is
        extrapolated); ``truncated`` marks those points, and a warning names them.
    plant_rel_error : ndarray
        Per point, the largest estimated relative error ``|d log P|`` of the plant's response
        at the harmonics used: 0 for a parametric plant, for measured data that of their
        interpolation between samples (``clegg.lti.MeasuredResponse.rel_error``).
    """

    freqs_hz: np.ndarray
    harmonics: np.ndarray
    s_z: np.ndarray = field(repr=False)
    s_y: np.ndarray = field(repr=False)
    s_inf: np.ndarray = field(repr=False)
    crossings: np.ndarray = field(repr=False)
    series_crossings: np.ndarray = field(repr=False)
    reset_shift_deg: np.ndarray = field(repr=False)
    valid: np.ndarray = field(repr=False)
    error_db: np.ndarray = field(repr=False)
    method_used: np.ndarray = field(repr=False)
    sigma_2: np.ndarray = field(repr=False)
    method: str = "auto"
    tol_db: float = TOL_DB
    ignored: tuple = ()
    name: str = ""
    data_harmonics: np.ndarray = field(default=None, repr=False)
    plant_rel_error: np.ndarray = field(default=None, repr=False)

    def __post_init__(self):
        if self.data_harmonics is None:
            object.__setattr__(self, "data_harmonics", np.full(self.freqs_hz.shape, int(self.harmonics[-1])))
        if self.plant_rel_error is None:
            object.__setattr__(self, "plant_rel_error", np.zeros(self.freqs_hz.shape))

    @property
    def truncated(self):
        """Where harmonics were left out because the plant's measured data end below them (bool)."""
        return self.data_harmonics < self.harmonics[-1]

    _columns = {"freq_hz": "freqs_hz", "s_inf": "s_inf", "s_inf_db": "s_inf_db", "s_z1": "s_z1",
                "crossings": "crossings", "series_crossings": "series_crossings",
                "reset_shift_deg": "reset_shift_deg", "valid": "valid", "error_db": "error_db",
                "method_used": "method_used", "sigma_2": "sigma_2"}

    @property
    def omega(self):
        """Input frequencies in rad/s."""
        return 2 * np.pi * self.freqs_hz

    @property
    def s_inf_db(self):
        return 20 * np.log10(self.s_inf)

    @property
    def crossings_disagree(self):
        """Where the reconstructed trigger's crossings differ from ``crossings`` (bool array)."""
        return self.series_crossings != self.crossings

    @property
    def s_z1(self):
        """First-harmonic closed-loop sensitivity ``S_z1`` (complex)."""
        return self.s_z[:, 0]

    def harmonic(self, n, of="z"):
        """``S_zn`` (``of="z"``) or ``S_yn`` (``of="y"``) for one ``n`` (complex array).

        Parameters
        ----------
        n : int
            Harmonic number, >= 1 and at most ``harmonics[-1]``; even ``n`` give zeros.
        of : {"z", "y"}
            ``"z"``: the error's ``S_zn``; ``"y"``: the reset input's ``S_yn``.

        Returns
        -------
        ndarray of complex
            One value per ``freqs_hz``.
        """
        n = V.integer("n", n, low=1)
        V.choice("of", of, {"z", "y"})
        if n > self.harmonics[-1]:
            raise ValueError(f"n = {n} is above the highest harmonic computed ({self.harmonics[-1]})")
        if n % 2 == 0:
            return np.zeros(self.freqs_hz.shape, complex)
        return (self.s_z if of == "z" else self.s_y)[:, (n - 1) // 2]

    def to_dict(self):
        d = {"name": self.name, "method": self.method, "freqs_hz": self.freqs_hz.tolist(),
             "harmonics": self.harmonics.tolist(), "s_inf": self.s_inf.tolist(), "s_inf_db": self.s_inf_db.tolist(),
             "crossings": self.crossings.tolist(), "series_crossings": self.series_crossings.tolist(),
             "reset_shift_deg": self.reset_shift_deg.tolist(), "valid": self.valid.tolist(),
             "error_db": [None if np.isnan(x) else x for x in self.error_db.tolist()],
             "method_used": self.method_used.tolist(), "sigma_2": self.sigma_2.tolist(),
             "tol_db": self.tol_db, "ignored": list(self.ignored), "data_harmonics": self.data_harmonics.tolist(),
             "plant_rel_error": self.plant_rel_error.tolist()}
        for key, arr in (("s_z", self.s_z), ("s_y", self.s_y)):
            d[key + "_re"], d[key + "_im"] = arr.real.tolist(), arr.imag.tolist()
        return d

    def plot(self, pseudo_sensitivity=None, **kwargs):
        """S_inf and ``|S_z1|`` over frequency (Hz) with the points that are not valid marked;
        optionally beside one or more time-domain ``PseudoSensitivity`` results.

        Parameters
        ----------
        pseudo_sensitivity : PseudoSensitivity or list of them, optional
            Time-domain results to draw beside it (measured-error S_sigma).
        **kwargs
            ``ax`` (matplotlib Axes to draw on; default a new figure) and ``title`` (str).

        Returns
        -------
        matplotlib.figure.Figure
        """
        from ..plotting import plot_closed_loop_hosidf
        return plot_closed_loop_hosidf(self, pseudo_sensitivity, **kwargs)


# ----------------------------------------------------------------------------- helpers
def _resp(block, w):
    return freqresp_modal(*block.abcd(), w)


def _synthesize(S, ns, N):
    """``Im(sum_n S_n e^{j n theta_m})`` on ``N`` samples of one period (rows of ``S``).

    In single precision (3x faster than double here): it only locates the maximum, which
    is then refined in double precision, and the signs of the trigger between crossings.
    """
    X = np.zeros((S.shape[0], N // 2 + 1), np.complex64)
    X[:, ns] = -1j * S * (N / 2)
    return np.fft.irfft(X, N, axis=1)


def _trig(S, ns, th):
    """``v = Im(sum S_n e^{j n th})`` and its first two derivatives, one angle per row."""
    z = np.exp(1j * th)
    pw = np.empty(S.shape, complex)                          # z^n for n = 1, 3, 5, ...
    pw[:, 0] = z
    pw[:, 1:] = (z * z)[:, None]
    ph = S * np.cumprod(pw, axis=1)
    return (np.imag(np.sum(ph, axis=1)), np.real(np.sum(ph * ns, axis=1)), -np.imag(np.sum(ph * ns**2, axis=1)))


def _periodic_max(S, ns, N):
    """``max_theta |Im(sum_n S_n e^{j n theta})|`` per row: best of N samples, then Newton."""
    e = _synthesize(S, ns, N)
    m = np.argmax(np.abs(e), axis=1)
    th = 2 * np.pi * m / N
    best = np.abs(_trig(S, ns, th)[0])
    step = 2 * np.pi / N
    for _ in range(REFINE_STEPS):
        v, d1, d2 = _trig(S, ns, th)
        best = np.maximum(best, np.abs(v))
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = np.where(d2 != 0, -d1 / d2, 0.0)
        th = th + np.clip(np.nan_to_num(dt), -step, step)
    return np.maximum(best, np.abs(_trig(S, ns, th)[0]))


def series_crossings(T, ns):
    """Zero crossings per period of ``v(theta) = Im(sum_n T_n e^{j n theta})``, counted exactly.

    ``v`` is a trigonometric polynomial of degree ``n_max = ns[-1]``. It is sampled (double
    precision) on ``N >= SAMPLES_PER_HARMONIC * n_max`` points per period, each sign change is one
    crossing, and every local minimum of ``|v|`` between samples of one sign is followed by
    ``DIP_STEPS`` Newton steps on ``v'`` to the extremum nearby: where it reaches zero or the other
    sign, the dip holds two crossings closer than a sample (a tangency counts as two). A crossing
    is never lost to the grid; ``tests/test_closed_loop.py`` checks the count against the roots of
    the companion matrix of the polynomial.

    Parameters
    ----------
    T : ndarray of complex, shape ``(K, H)``
        Harmonics of the trigger, one row per input frequency.
    ns : ndarray of int
        The odd harmonic numbers ``1, 3, ..., n_max`` of the columns of ``T``.

    Returns
    -------
    ndarray of int, shape ``(K,)``
    """
    N = int(2 ** np.ceil(np.log2(SAMPLES_PER_HARMONIC * max(int(ns[-1]), 4))))
    X = np.zeros((T.shape[0], N // 2 + 1), complex)
    X[:, ns] = -1j * T * (N / 2)
    v = np.fft.irfft(X, N, axis=1)
    neg = np.signbit(v)
    count = np.sum(neg != np.roll(neg, -1, axis=1), axis=1)
    a = np.abs(v)
    step = 2 * np.pi / N
    # a zero within one step of sample k needs |v_k| <= |v'_k| step + M step^2 / 2 (Taylor, with
    # M = sum n^2 |T_n| >= |v''|): only those local minima of |v| are refined
    X[:, ns] *= 1j * ns
    slope = np.abs(np.fft.irfft(X, N, axis=1))
    reach = slope * step + 0.5 * step**2 * np.sum(ns**2 * np.abs(T), axis=1, keepdims=True)
    dip = ((a <= np.roll(a, 1, axis=1)) & (a < np.roll(a, -1, axis=1)) & (a <= reach)
           & (neg == np.roll(neg, 1, axis=1)) & (neg == np.roll(neg, -1, axis=1)))
    rows, cols = np.nonzero(dip)
    if rows.size:
        sgn = np.where(neg[rows, cols], -1.0, 1.0)
        th0 = 2 * np.pi * cols / N
        th = th0.copy()
        lowest = a[rows, cols]
        tiny = 1e-12 * np.max(a, axis=1)[rows]
        for _ in range(DIP_STEPS):
            val, d1, d2 = _trig(T[rows], ns, th)
            lowest = np.minimum(lowest, sgn * val)
            with np.errstate(divide="ignore", invalid="ignore"):
                dt = np.where(sgn * d2 > 0, -d1 / d2, -np.sign(sgn * d1) * step)
            th = np.clip(th + np.clip(np.nan_to_num(dt), -step, step), th0 - step, th0 + step)
        lowest = np.minimum(lowest, sgn * _trig(T[rows], ns, th)[0])
        hit = lowest <= tiny
        count = count + 2 * np.bincount(rows[hit], minlength=T.shape[0])
    return count


def _reset_shift(T, ns):
    """Angle (deg) between the trigger's first-harmonic zero crossing and the crossing of the
    whole series nearest to it (Newton from the first harmonic's)."""
    th0 = -np.angle(T[:, 0])
    th = th0.copy()
    for _ in range(REFINE_STEPS):
        val, d1, _ = _trig(T, ns, th)
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = val / d1
        th = th - np.clip(np.nan_to_num(dt), -0.5, 0.5)
    return np.degrees(np.abs(np.angle(np.exp(1j * (th - th0)))))


def _hosidf(c, P, w, ns):
    """``S_zn``, ``S_yn`` and the trigger harmonics by the closed-loop HOSIDF formulas."""
    pre, par, post, shaping, R = c.pre_block, c.parallel_block, c.post_block, c.shaping_block, c.reset
    ts = np.angle(_resp(shaping, w)) if c.is_shaped else None
    Hn = element_harmonics(R, w, ns, ts, modal=True).T     # (K, H): Theta once per frequency
    nw = w[:, None] * ns[None]                             # every harmonic at n w, none cut off
    # P is a plant response (clegg.lti.plant_response); a harmonic beyond measured data is NaN here
    # and left out below (its column set to 0)
    p = P.at(nw, outside="nan", modal=True)
    out = ~np.isfinite(p)
    p = np.where(out, 0.0, p)
    cpre, cpar, cpost = (_resp(b, nw) for b in (pre, par, post))
    g_wz = 1.0 / (1.0 + p * cpost * cpar * cpre)
    g_uz = -p * cpost * g_wz
    g_wy, g_uy = cpre * g_wz, cpre * g_uz
    rbl = freqresp_modal(*R.abcd(), nw[:, 1:])
    h1 = Hn[:, 0]
    s_y1 = g_wy[:, 0] / (1.0 - g_uy[:, 0] * h1)
    s_z1 = g_wz[:, 0] + g_uz[:, 0] * h1 * s_y1
    # R's input is |S_y1| sin(w t + angle S_y1): its n-th harmonic carries e^{j n angle S_y1}
    Dn = (Hn[:, 1:] * s_y1[:, None] * np.exp(1j * (ns[None, 1:] - 1) * np.angle(s_y1)[:, None])
          / (1.0 - g_uy[:, 1:] * rbl))
    s_z = np.concatenate([s_z1[:, None], g_uz[:, 1:] * Dn], axis=1)
    s_y = np.concatenate([s_y1[:, None], g_uy[:, 1:] * Dn], axis=1)
    trig = s_y * _resp(shaping, nw) if c.is_shaped else s_y
    for a in (s_z, s_y, trig):
        a[out] = 0.0
    return s_z, s_y, trig, np.ones(w.shape, bool)


def _closed_loop(c, P):
    """Closed loop ``x' = A x + B r`` (states ``[plant; controller]``), its jump map and the
    rows giving e, R's input and the trigger (each ``C x + D r``)."""
    Ap, Bp, Cp, Dp = P.abcd()
    if np.any(Dp != 0):
        raise ValueError("plant must be strictly proper (D = 0) for method='orbit'")
    r = c.realization()
    npl, nc = Ap.shape[0], r.nstates
    A, B = base_linear_closed_loop(P.ss(), r)
    B = B[:, :1]                                            # the reference input
    J = np.eye(npl + nc)
    J[npl:, npl:] = r.A_rho
    rows = {"e": (np.hstack([-Cp, np.zeros((1, nc))]), 1.0),
            "y": (np.hstack([-r.Dv @ Cp, r.Cv]), float(r.Dv[0, 0])),
            "t": (np.hstack([-r.Dt @ Cp, r.Ct]), float(r.Dt[0, 0]))}
    # balanced coordinates x = T x~ (the paper's mass loop spans gains 1 .. 6e5): the
    # outputs' harmonics do not change, the conditioning of I + J E becomes meaningful
    _, (t, _) = scipy.linalg.matrix_balance(A, permute=False, separate=True)
    t = np.asarray(t, float)
    A, B, J = A * t[None] / t[:, None], B / t[:, None], J * t[None] / t[:, None]
    rows = {k: (Cr * t[None], Dr) for k, (Cr, Dr) in rows.items()}
    return A, B, J, rows


def _orbit(c, P, w, ns, rho=0.0):
    """``S_zn``, ``S_yn``, the trigger harmonics of the exact two-reset periodic orbit, where it
    can be computed (stable base-linear loop, well-conditioned ``I + J E``, and with a hold
    ``rho`` (s) shorter than the half period) and the resets per period it implies."""
    A, B, J, rows = _closed_loop(c, P)
    n = A.shape[0]
    eye = np.eye(n)
    h = np.pi / w
    E = expm_scaled(A, h)                                   # one batched exponential, all w
    X = np.linalg.solve(1j * w[:, None, None] * eye - A[None], np.broadcast_to(B.astype(complex), (w.size, n, 1)))
    X = X[..., 0]                                           # base-linear x_bl = Im(X e^{jwt})
    finite = np.all(np.isfinite(E), axis=(1, 2))            # an unstable loop over a long half period
    E = np.where(finite[:, None, None], E, 0.0)
    IJE = eye + J @ E
    smin = np.linalg.svd(IJE, compute_uv=False)[:, -1]
    with np.errstate(divide="ignore"):
        ok = finite & ((1.0 + np.linalg.norm(J @ E, 2, axis=(1, 2))) / smin <= MAX_CONDITION)
    # the jump equations are solved where they are well-conditioned; elsewhere (singular, e.g. an
    # unstable base-linear loop) the point is not ok and its numbers are those of E = 0
    Mm = np.linalg.solve(np.where(ok[:, None, None], IJE, eye), np.broadcast_to(eye - J, E.shape))
    G = eye + E @ Mm
    Ct, Dt = rows["t"]
    a = (Ct @ G @ X.real[..., None])[:, 0, 0] + Dt
    b = (Ct @ G @ X.imag[..., None])[:, 0, 0]
    th1 = -np.arctan2(b, a)                                 # w t_1: the trigger vanishes there
    xbl1 = X.real * np.sin(th1)[:, None] + X.imag * np.cos(th1)[:, None]
    q = ((eye + E) @ (-(Mm @ xbl1[..., None])))[..., 0]     # (I + E) x_d(t_1+)
    lam, Vec = np.linalg.eig(A)
    Vq = np.linalg.solve(Vec, q.T.astype(complex)).T        # modal coordinates of q, (K, n)
    modal = np.linalg.cond(Vec) <= MODAL_CONDITION
    coef = (-2j * w / np.pi)[:, None] * np.exp(-1j * ns[None] * th1[:, None])   # (K, H)
    nw = w[:, None] * ns[None]
    out = {}
    for key, (Cr, Dr) in rows.items():
        if modal:
            CV = (Cr @ Vec)[0]
            hd = np.sum(CV * Vq[:, None, :] / (lam[None, None, :] - 1j * nw[..., None]), axis=2)
        else:
            hd = np.stack([(Cr[None] @ np.linalg.solve(A[None] - 1j * k * w[:, None, None] * eye,
                                                       q[..., None].astype(complex)))[:, 0, 0] for k in ns], axis=1)
        S = coef * hd
        S[:, 0] += (Cr @ X.T)[0] + Dr
        out[key] = S
    stable = np.max(np.linalg.eigvals(A).real) < 0
    extra = _orbit_extra_crossings(A, rows["t"], X, th1, -(Mm @ xbl1[..., None])[..., 0], w, lam, Vec, modal, rho)
    return out["e"], out["y"], out["t"], ok & stable & (rho < h), 2 + 2 * extra


#: The orbit's trigger is sampled on this grid of fractions of the half period between
#: resets: geometric near the reset (fast transients start there), then uniform.
_GEOM, _UNIF = np.geomspace(1e-7, 1e-2, 24, endpoint=False), np.linspace(1e-2, 1.0, 49)[:-1]
_ORBIT_GRID = np.concatenate([_GEOM, _UNIF])


def _orbit_extra_crossings(A, trig, X, th1, z, w, lam, Vec, modal, rho=0.0, chunk=256):
    """Chunked over frequencies (the work arrays stay small); see ``_orbit_crossings_chunk``."""
    out = np.empty(w.size, int)
    for i in range(0, w.size, chunk):
        sl = slice(i, i + chunk)
        out[sl] = _orbit_crossings_chunk(A, trig, X[sl], th1[sl], z[sl], w[sl], lam, Vec, modal, rho)
    return out


def _orbit_crossings_chunk(A, trig, X, th1, z, w, lam, Vec, modal, rho=0.0):
    """Sign changes of the orbit's trigger strictly between two resets and more than the hold
    ``rho`` (s) after the first (0 if it is a true orbit of the loop).

    ``s(tau) = Im((Ct X + Dt) e^{j(th1 + w tau)}) + Ct e^{A tau} z`` on ``_ORBIT_GRID``, in the
    time domain (a truncated Fourier series would smooth fast post-reset transients away). With
    time regularization, crossings at ``tau <= rho`` are skipped by the loop (paper eq. 7): the
    samples before ``rho`` are left out and ``s(rho)`` is put first.
    """
    Ct, Dt = trig
    h = np.pi / w
    tau = np.concatenate([np.full((w.size, 1), float(rho)), h[:, None] * _ORBIT_GRID[None]], axis=1)   # (K, 1 + G)
    first = np.imag(((Ct @ X.T)[0] + Dt)[:, None] * np.exp(1j * (th1[:, None] + w[:, None] * tau)))
    if modal:
        cv = (Ct @ Vec)[0]
        vz = np.linalg.solve(Vec, z.T.astype(complex)).T                  # (K, n)
        lh = lam[None] * h[:, None]                                        # (K, n)
        geo = np.exp(lh[:, None, :] * _GEOM[None, :, None])
        uni = np.repeat(np.exp(lh * (_UNIF[1] - _UNIF[0]))[:, None, :], _UNIF.size, axis=1)
        uni[:, 0] = np.exp(lh * _UNIF[0])
        uni = np.cumprod(uni, axis=1)                                      # e^{lam h u} on the uniform part
        hold = np.exp(lam[None] * float(rho))[:, None, :] * np.ones((w.size, 1, 1))
        dev = np.real(np.concatenate([hold, geo, uni], axis=1) @ (cv * vz)[..., None])[..., 0]
    else:
        dev = np.stack([(expm_scaled(A, tk) @ zk) @ Ct[0] for tk, zk in zip(tau, z)])
    s = first + dev
    # sign changes between samples clear of round-off (the trigger is ~0 at both resets)
    big = (np.abs(s) > TRIGGER_CLEARANCE * np.max(np.abs(s), axis=1, keepdims=True)) & (tau >= rho)
    cols = np.arange(s.shape[1])
    last = np.maximum.accumulate(np.where(big, cols[None], -1), axis=1)   # last clear sample so far
    neg = np.signbit(s)
    prev = np.take_along_axis(neg, np.maximum(last[:, :-1], 0), axis=1)
    change = big[:, 1:] & (last[:, :-1] >= 0) & (neg[:, 1:] != prev)
    return np.sum(change, axis=1)


class PredictionWarning(UserWarning):
    """A frequency-domain prediction of a ``Loop`` leaves out part of it (quantization, noise,
    delay, time regularization beyond what it models); the result lists them in ``ignored``."""


def _loop_effects(loop, f):
    """What of ``loop`` the prediction leaves out: ``(ignored, warned, rho)``. ``warned`` are the
    items that change the steady state (a warning), the rest is recorded only."""
    if loop is None:
        return (), (), 0.0
    warned = []
    s = loop.sensor
    if s.q > 0:
        warned.append(f"quantization (Q = {s.q:g}): the prediction is for an ideal sensor")
    if s.noise is not None:
        warned.append(f"sensor noise ({s.noise.kind}, level {s.noise.level:g}): the prediction is noise-free")
    if loop.delay:
        warned.append(f"computational delay of {loop.delay} sample ({loop.delay / loop.fs:g} s)")
    rho = loop.rho
    if rho > 0 and np.any(f >= 1.0 / (2.0 * rho)):
        warned.append(f"time regularization at f >= 1/(2 rho) = {1 / (2 * rho):.6g} Hz, where the hold blocks "
                      "resets of whole half periods (those points are not valid)")
    recorded = [f"sampling at fs = {loop.fs:g} Hz (ZOH, Tustin, {loop.reset_coordinates} reset coordinates): "
                "the prediction is for the continuous-time loop"]
    return tuple(warned + recorded), tuple(warned), rho


#: Highest harmonic ``closed_loop_hosidf`` computes (its arrays are frequencies x harmonics).
MAX_HARMONICS = 10_000


@loop_analysis
def closed_loop_hosidf(plant, controller, freqs_hz, n_harmonics=21, method="auto", check_orbit=True,
                       tol_db=TOL_DB, *, loop=None):
    """Closed-loop harmonics and the predicted pseudo-sensitivity ``S_inf`` of a reset loop.

    Also ``closed_loop_hosidf(loop, freqs_hz, ...)``: a ``clegg.Loop`` in place of
    ``plant, controller`` gives its continuous-time plant and controller and its time
    regularization; what it cannot model is listed in ``ignored`` (see Warns).

    Parameters
    ----------
    plant : linear block or control.FrequencyResponseData
        Strictly proper for the orbit (``method="auto"`` or ``"orbit"``, and ``"hosidf"`` with
        ``check_orbit``). Measured data (an FRD, e.g. from ``clegg.load_frf``) give the HOSIDF
        formulas only, with ``P(j n w)`` interpolated between the data's samples (linearly in
        ``log w``, ``plant_rel_error``); the orbit needs a model, so with ``method="auto"`` or
        ``"hosidf"`` nothing is checked (``valid`` False, recorded in ``ignored``) and
        ``method="orbit"`` is a ``TypeError``. Every ``freqs_hz`` must lie within the data;
        harmonics above the data's highest frequency are left out and flagged
        (``data_harmonics``, ``truncated``, a ``PredictionWarning``).
    controller : ResetController or ResetElement
        Any structure ``C_pre -> [R (+) C_par] -> C_post``, shaped reset included.
    freqs_hz : array_like
        Input frequencies in Hz (any grid: each harmonic ``n`` is evaluated at ``n f``).
    n_harmonics : int
        Highest harmonic number ``n_max`` (odd harmonics ``1, 3, ..., n_max``), 1 to
        ``MAX_HARMONICS`` (10 000).
    method : {"auto", "hosidf", "orbit"}
        ``"auto"`` (default): per point the most accurate answer available, the exact
        two-reset orbit where it is the loop's (``valid``), the HOSIDF formulas elsewhere
        (``method_used`` says which); ``"hosidf"``: the closed-loop HOSIDF formulas (van Eijk,
        Kostic, HosseinNia) everywhere; ``"orbit"``: the exact two-reset periodic orbit
        everywhere (see the module notes).
    check_orbit : bool
        ``False`` (only with ``method="hosidf"``) skips the orbit, about half the time: nothing
        is then checked and ``valid`` is False everywhere.
    tol_db : float
        Tolerance (dB, > 0) of ``valid`` for HOSIDF points: ``|S_inf - S_inf(orbit)| <= tol_db``.

    Returns
    -------
    ClosedLoopHOSIDF

    Warns
    -----
    PredictionWarning
        For a ``Loop`` with quantization, sensor noise, a computational delay, or time
        regularization with ``rho >= 1/(2 f)`` at some ``f`` (the hold then blocks resets of
        whole half periods: not valid there). Time regularization with a shorter hold is
        modelled exactly by the orbit (crossings inside the hold are skipped, as in the loop).
        Sampling at ``fs`` is recorded in ``ignored`` without a warning. For measured plant data
        whose band ends below some harmonic ``n f`` (those harmonics are left out).

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> cl = clegg.closed_loop_hosidf(systems.stage_plant(), systems.stage_controller(), [10.0, 150.0, 1200.0])
    >>> cl.crossings.tolist(), cl.valid.tolist(), cl.method_used.tolist()
    ([6, 2, 2], [False, True, True], ['hosidf', 'orbit', 'orbit'])
    """
    c = as_controller(controller)
    P = plant_response(plant)
    f = V.frequencies("freqs_hz", freqs_hz)
    n_max = V.integer("n_harmonics", n_harmonics, low=1, high=MAX_HARMONICS)
    V.choice("method", method, set(METHODS))
    check_orbit = V.boolean("check_orbit", check_orbit)
    if not check_orbit and method != "hosidf":
        raise ValueError("check_orbit=False is only for method='hosidf' (the orbit is its check), "
                         f"got method={method!r}")
    tol_db = V.real_scalar("tol_db", tol_db, positive=True)
    ignored, warned, rho = _loop_effects(loop, f)
    w = 2 * np.pi * f
    ns = np.arange(1, n_max + 1, 2)
    if P.measured:
        if method == "orbit":
            raise needs_model("plant", "method='orbit' (the exact periodic orbit of the closed loop)")
        lo, hi = P.band
        if not np.all(P.covers(w)):
            bad = f[~P.covers(w)]
            raise ValueError(f"freqs_hz: {', '.join(f'{x:.6g}' for x in bad[:4])} Hz lie outside the plant's measured "
                             f"data ({lo / (2 * np.pi):.6g} .. {hi / (2 * np.pi):.6g} Hz); measured data are not "
                             "extrapolated")
        if check_orbit:
            ignored = ignored + ("the exact orbit, the check of the HOSIDF: it needs a model of the plant "
                                 "(clegg.fit_tf); valid is False everywhere",)
            check_orbit = False
    nw = w[:, None] * ns[None]
    inside = P.covers(nw)
    data_n = np.where(inside.all(axis=1), n_max, ns[np.argmin(inside, axis=1) - 1])
    plant_err = np.max(np.where(inside, P.rel_error(nw), 0.0), axis=1)
    if np.any(data_n < n_max):
        cut = f[data_n < n_max]
        warned = warned + (f"harmonics above the plant's measured data ({P.band[1] / (2 * np.pi):.6g} Hz) at "
                           f"{', '.join(f'{x:.6g}' for x in cut[:4])}{' ...' if cut.size > 4 else ''} Hz "
                           f"({cut.size} points): left out there (data_harmonics)",)
        ignored = ignored + warned[-1:]
    N = int(2 ** np.ceil(np.log2(SAMPLES_PER_HARMONIC * max(n_max, 4))))
    K = f.size
    if check_orbit:
        o_z, o_y, o_t, o_ok, o_cross = _orbit(c, P.model(), w, ns, rho)
        o_valid = o_ok & (o_cross == 2)
        o_inf = _periodic_max(o_z, ns, N)
    if method == "orbit":
        use_orbit = np.ones(K, bool)
        s_z, s_y, trig, s_inf = o_z, o_y, o_t, o_inf
    else:
        from_orbit = method == "auto" and check_orbit       # measured plant data: no orbit
        use_orbit = o_valid if from_orbit else np.zeros(K, bool)
        s_z, s_y, trig, s_inf = ((o_z.copy(), o_y.copy(), o_t.copy(), o_inf.copy()) if from_orbit else
                                 (np.empty((K, ns.size), complex), np.empty((K, ns.size), complex),
                                  np.empty((K, ns.size), complex), np.empty(K)))
        hos = ~use_orbit                                     # HOSIDF formulas only where needed
        if hos.any():
            h_z, s_y[hos], trig[hos] = _hosidf(c, P, w[hos], ns)[:3]
            s_z[hos], s_inf[hos] = h_z, _periodic_max(h_z, ns, N)
    error_db = np.full(K, np.nan)
    if check_orbit:
        error_db = np.where(use_orbit, 0.0, 20 * np.log10(s_inf / o_inf))
        error_db[~o_valid] = np.nan
        valid = o_valid & (use_orbit | (np.abs(np.nan_to_num(error_db, nan=np.inf)) <= tol_db))
    else:
        valid = np.zeros(K, bool)
    series = series_crossings(trig, ns)
    crossings = np.where(o_ok, o_cross, series) if check_orbit else series
    shift = _reset_shift(trig, ns)
    s1 = np.abs(s_z[:, 0])
    sigma_2 = (np.sqrt(np.sum(np.abs(s_z) ** 2, axis=1)) - s1) / s1
    method_used = np.where(use_orbit, "orbit", "hosidf")
    if warned:
        warnings.warn(f"closed_loop_hosidf: not modelled: {'; '.join(warned)} (see result.ignored)",
                      PredictionWarning, stacklevel=3)
    return ClosedLoopHOSIDF(f, ns, s_z, s_y, s_inf, crossings, series, shift, valid, error_db, method_used,
                            sigma_2, method, tol_db, ignored, c.name, data_n, plant_err)
