"""Closed-loop higher-order describing functions and the frequency-domain pseudo-sensitivity.

The loop in Lur'e form: reference ``w = r``, performance output ``z = e``, reset input
``y`` (R's input, the output of ``C_pre``) and reset output ``u`` (R's output). For
``r = sin(w t)`` the steady-state error is written ``e(t) = sum_n Im(S_zn e^{j n w t})``
(odd ``n``; even harmonics vanish) and

    S_inf(w) = max over one period of |e(t)|       (the frequency-domain S_sigma)

Two methods give the harmonics ``S_zn`` (error) and ``S_yn`` (reset input):

``method="hosidf"`` (default): the closed-loop HOSIDF of van Eijk, Kostic and HosseinNia.
With the linear blocks ``C_pre``, ``C_par``, ``C_post`` and the plant ``P``::

    G_wz = 1/(1 + P C_post C_par C_pre)     G_uz = -P C_post G_wz
    G_wy = C_pre G_wz                       G_uy = C_pre G_uz
    S_y1 = G_wy / (1 - G_uy H_1)            S_z1 = G_wz + G_uz H_1 S_y1
    D_n  = H_n(w) S_y1(w) e^{j (n-1) angle S_y1(w)} / (1 - G_uy(n w) R_bl(n w))
    S_zn = G_uz(n w) D_n                    S_yn = G_uy(n w) D_n        (odd n >= 3)

``H_n`` are R's open-loop HOSIDFs at ``w`` (for a shaped reset, at the trigger phase
``angle C_s(jw)``), ``R_bl`` its base-linear response. It takes the reset instants from
the first harmonic of the trigger and lets R act on the higher harmonics through its
base-linear part. Checks of those assumptions make ``valid``: the trigger reconstructed
from all its harmonics crosses zero twice per period (``crossings``), its crossing lies
within ``MAX_RESET_SHIFT_DEG`` of the first harmonic's (``reset_shift_deg``; beyond that
the prediction drifts: on the paper's stage near crossover, 5 deg of shift gives 10 % on
S_z1 and 30 % on S_z5), and (``check_orbit``) the loop really resets twice per period,
which the exact orbit below decides.

``method="orbit"``: the exact two-reset periodic orbit of the closed loop. With
``x' = A x + B r``, jump map ``J``, the base-linear response ``x_bl = Im(X e^{jwt})``,
``E = e^{A pi/w}`` and ``M = (I + J E)^-1 (I - J)``, the orbit that resets at ``w t_1``
and ``w t_1 + pi`` has ``x(t_1+) - x_bl(t_1) = -M x_bl(t_1)``, and the trigger vanishing
at ``t_1`` gives ``w t_1 = -atan2(b, a)`` in closed form (``a sin + b cos`` is the trigger
before the jump). Its harmonics follow exactly from ``(A - j n w I)^-1``. ``valid`` where
the orbit's trigger crosses zero only at those two instants and the base-linear loop
is stable: there it is the steady state a simulation converges to (up to the truncation
of the series at ``n_harmonics``).

Frequencies are in Hz where named ``_hz``, otherwise rad/s. Every harmonic is evaluated
at ``n w`` itself, i.e. on the grid extended internally to ``n_max`` times the highest
frequency, so the highest frequencies keep all their harmonics.
"""
from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg

from . import _validate as V
from ._loopargs import loop_analysis
from .controller import as_controller
from .describing import MAX_CONDITION, element_harmonics, expm_scaled
from .loop import base_linear_closed_loop
from .lti import MODAL_CONDITION, LinearBlock, freqresp_modal
from .results import TableResult

METHODS = ("hosidf", "orbit")
#: Samples per period of the reconstructed signals, per harmonic: the max of |e| is
#: located on this grid (zero-padded inverse FFT), then refined by Newton steps.
SAMPLES_PER_HARMONIC = 8
#: Newton steps refining the maximum of |e(theta)| and the trigger's crossing.
REFINE_STEPS = 3
#: ``method="hosidf"`` is marked valid only where the higher harmonics of the trigger move
#: its zero crossing by at most this much from the first harmonic's (the method's
#: assumption). Calibrated on the paper's loops against simulation: at 0.19-0.32 deg the
#: first three odd harmonics of e are within 1-3 %, at 1.3-1.8 deg within 1-17 %.
MAX_RESET_SHIFT_DEG = 0.15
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
        Zero crossings per period of the reset trigger: of its reconstruction from the
        harmonics (``"hosidf"``), of the orbit's trigger in the time domain (``"orbit"``).
    reset_shift_deg : ndarray
        Angle (deg of the input period) between the trigger's first-harmonic zero
        crossing and the crossing of the whole reconstructed trigger.
    valid : ndarray of bool
        Where the method's assumptions hold (see the module notes).
    sigma_2 : ndarray
        ``(sqrt(sum_n |S_zn|^2) - |S_z1|) / |S_z1|``: weight of the higher harmonics.
    method : {"hosidf", "orbit"}
    """

    freqs_hz: np.ndarray
    harmonics: np.ndarray
    s_z: np.ndarray = field(repr=False)
    s_y: np.ndarray = field(repr=False)
    s_inf: np.ndarray = field(repr=False)
    crossings: np.ndarray = field(repr=False)
    reset_shift_deg: np.ndarray = field(repr=False)
    valid: np.ndarray = field(repr=False)
    sigma_2: np.ndarray = field(repr=False)
    method: str = "hosidf"
    name: str = ""

    _columns = {"freq_hz": "freqs_hz", "s_inf": "s_inf", "s_inf_db": "s_inf_db", "s_z1": "s_z1",
                "crossings": "crossings", "reset_shift_deg": "reset_shift_deg", "valid": "valid", "sigma_2": "sigma_2"}

    @property
    def omega(self):
        """Input frequencies in rad/s."""
        return 2 * np.pi * self.freqs_hz

    @property
    def s_inf_db(self):
        return 20 * np.log10(self.s_inf)

    @property
    def s_z1(self):
        """First-harmonic closed-loop sensitivity ``S_z1`` (complex)."""
        return self.s_z[:, 0]

    def harmonic(self, n, of="z"):
        """``S_zn`` (``of="z"``) or ``S_yn`` (``of="y"``) for one ``n`` (complex array)."""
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
             "crossings": self.crossings.tolist(), "reset_shift_deg": self.reset_shift_deg.tolist(),
             "valid": self.valid.tolist(), "sigma_2": self.sigma_2.tolist()}
        for key, arr in (("s_z", self.s_z), ("s_y", self.s_y)):
            d[key + "_re"], d[key + "_im"] = arr.real.tolist(), arr.imag.tolist()
        return d

    def plot(self, pseudo_sensitivity=None, **kwargs):
        """S_inf and ``|S_z1|`` over frequency (Hz) with the points that are not valid marked;
        optionally beside one or more time-domain ``PseudoSensitivity`` results."""
        from .plotting import plot_closed_loop_hosidf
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


def _crossings_and_shift(T, ns, N):
    """Zero crossings per period of the trigger ``T`` (harmonics) and the shift (deg) of its
    crossing from the first harmonic's."""
    v = _synthesize(T, ns, N)
    sg = np.signbit(v)
    crossings = np.sum(sg[:, 1:] != sg[:, :-1], axis=1) + (sg[:, 0] != sg[:, -1])
    th0 = -np.angle(T[:, 0])
    th = th0.copy()
    for _ in range(REFINE_STEPS):
        val, d1, _ = _trig(T, ns, th)
        with np.errstate(divide="ignore", invalid="ignore"):
            dt = val / d1
        th = th - np.clip(np.nan_to_num(dt), -0.5, 0.5)
    shift = np.degrees(np.abs(np.angle(np.exp(1j * (th - th0)))))
    return crossings, shift


def _hosidf(c, P, w, ns):
    """``S_zn``, ``S_yn`` and the trigger harmonics by the closed-loop HOSIDF formulas."""
    pre, par, post, shaping, R = c.pre_block, c.parallel_block, c.post_block, c.shaping_block, c.reset
    ts = np.angle(_resp(shaping, w)) if c.is_shaped else None
    Hn = element_harmonics(R, w, ns, ts, modal=True).T     # (K, H): Theta once per frequency
    nw = w[:, None] * ns[None]                             # every harmonic at n w, none cut off
    p, cpre, cpar, cpost = (_resp(b, nw) for b in (P, pre, par, post))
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


def _orbit(c, P, w, ns):
    """``S_zn``, ``S_yn`` and the trigger harmonics of the exact two-reset periodic orbit."""
    A, B, J, rows = _closed_loop(c, P)
    n = A.shape[0]
    eye = np.eye(n)
    h = np.pi / w
    E = expm_scaled(A, h)                                   # one batched exponential, all w
    X = np.linalg.solve(1j * w[:, None, None] * eye - A[None], np.broadcast_to(B.astype(complex), (w.size, n, 1)))
    X = X[..., 0]                                           # base-linear x_bl = Im(X e^{jwt})
    IJE = eye + J @ E
    smin = np.linalg.svd(IJE, compute_uv=False)[:, -1]
    ok = (1.0 + np.linalg.norm(J @ E, 2, axis=(1, 2))) / smin <= MAX_CONDITION
    Mm = np.linalg.solve(IJE, np.broadcast_to(eye - J, E.shape))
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
    extra = _orbit_extra_crossings(A, rows["t"], X, th1, -(Mm @ xbl1[..., None])[..., 0], w, lam, Vec, modal)
    return out["e"], out["y"], out["t"], ok & stable, 2 + 2 * extra


#: The orbit's trigger is sampled on this grid of fractions of the half period between
#: resets: geometric near the reset (fast transients start there), then uniform.
_GEOM, _UNIF = np.geomspace(1e-7, 1e-2, 24, endpoint=False), np.linspace(1e-2, 1.0, 49)[:-1]
_ORBIT_GRID = np.concatenate([_GEOM, _UNIF])


def _orbit_extra_crossings(A, trig, X, th1, z, w, lam, Vec, modal, chunk=256):
    """Chunked over frequencies (the work arrays stay small); see ``_orbit_crossings_chunk``."""
    out = np.empty(w.size, int)
    for i in range(0, w.size, chunk):
        sl = slice(i, i + chunk)
        out[sl] = _orbit_crossings_chunk(A, trig, X[sl], th1[sl], z[sl], w[sl], lam, Vec, modal)
    return out


def _orbit_crossings_chunk(A, trig, X, th1, z, w, lam, Vec, modal):
    """Sign changes of the orbit's trigger strictly between two resets (0 if it is a true orbit).

    ``s(tau) = Im((Ct X + Dt) e^{j(th1 + w tau)}) + Ct e^{A tau} z`` on ``_ORBIT_GRID``, in the
    time domain (a truncated Fourier series would smooth fast post-reset transients away).
    """
    Ct, Dt = trig
    h = np.pi / w
    tau = h[:, None] * _ORBIT_GRID[None]                                  # (K, G)
    first = np.imag(((Ct @ X.T)[0] + Dt)[:, None] * np.exp(1j * (th1[:, None] + w[:, None] * tau)))
    if modal:
        cv = (Ct @ Vec)[0]
        vz = np.linalg.solve(Vec, z.T.astype(complex)).T                  # (K, n)
        lh = lam[None] * h[:, None]                                        # (K, n)
        geo = np.exp(lh[:, None, :] * _GEOM[None, :, None])
        uni = np.repeat(np.exp(lh * (_UNIF[1] - _UNIF[0]))[:, None, :], _UNIF.size, axis=1)
        uni[:, 0] = np.exp(lh * _UNIF[0])
        uni = np.cumprod(uni, axis=1)                                      # e^{lam h u} on the uniform part
        dev = np.real(np.concatenate([geo, uni], axis=1) @ (cv * vz)[..., None])[..., 0]
    else:
        dev = np.stack([(expm_scaled(A, tk) @ zk) @ Ct[0] for tk, zk in zip(tau, z)])
    s = first + dev
    # sign changes between samples clear of round-off (the trigger is ~0 at both resets)
    big = np.abs(s) > TRIGGER_CLEARANCE * np.max(np.abs(s), axis=1, keepdims=True)
    cols = np.arange(s.shape[1])
    last = np.maximum.accumulate(np.where(big, cols[None], -1), axis=1)   # last clear sample so far
    neg = np.signbit(s)
    prev = np.take_along_axis(neg, np.maximum(last[:, :-1], 0), axis=1)
    change = big[:, 1:] & (last[:, :-1] >= 0) & (neg[:, 1:] != prev)
    return np.sum(change, axis=1)


#: Highest harmonic ``closed_loop_hosidf`` computes (its arrays are frequencies x harmonics).
MAX_HARMONICS = 10_000


@loop_analysis
def closed_loop_hosidf(plant, controller=None, freqs_hz=None, n_harmonics=21, method="hosidf", check_orbit=True):
    """Closed-loop harmonics and the predicted pseudo-sensitivity ``S_inf`` of a reset loop.

    Parameters
    ----------
    plant : linear block or Loop
        Strictly proper for ``method="orbit"``; or a ``Loop`` (then
        ``closed_loop_hosidf(loop, freqs_hz, ...)``: its continuous-time plant and controller).
    controller : ResetController or ResetElement
        Any structure ``C_pre -> [R (+) C_par] -> C_post``, shaped reset included. Not with a
        ``Loop``. ``closed_loop_hosidf(controller, plant, freqs_hz)`` (the order of earlier
        releases) still works, with a ``DeprecationWarning``.
    freqs_hz : array_like
        Input frequencies in Hz (any grid: each harmonic ``n`` is evaluated at ``n f``).
    n_harmonics : int
        Highest harmonic number ``n_max`` (odd harmonics ``1, 3, ..., n_max``), 1 to
        ``MAX_HARMONICS`` (10 000).
    method : {"hosidf", "orbit"}
        ``"hosidf"``: the closed-loop HOSIDF formulas (van Eijk, Kostic, HosseinNia);
        ``"orbit"``: the exact two-reset periodic orbit (see the module notes).
    check_orbit : bool
        With ``method="hosidf"``, also require for ``valid`` that the exact two-reset orbit
        is consistent (its trigger crosses zero only at its two resets). The reconstructed
        trigger of the HOSIDF misses fast post-reset crossings (the stage at 1 Hz: two
        predicted, six in the loop); ``False`` skips this check (about half the time) and
        leaves only the two tests on the reconstructed trigger.

    Returns
    -------
    ClosedLoopHOSIDF

    Examples
    --------
    >>> import clegg
    >>> from clegg import systems
    >>> cl = clegg.closed_loop_hosidf(systems.stage_plant(), systems.stage_controller(), [150.0, 1200.0])
    >>> cl.crossings.tolist(), cl.valid.tolist()
    ([2, 2], [False, True])
    """
    if freqs_hz is None:
        raise TypeError("closed_loop_hosidf: freqs_hz (Hz) is required")
    c = as_controller(controller)
    P = LinearBlock.of(plant, "plant")
    f = V.frequencies("freqs_hz", freqs_hz)
    n_max = V.integer("n_harmonics", n_harmonics, low=1, high=MAX_HARMONICS)
    V.choice("method", method, set(METHODS))
    w = 2 * np.pi * f
    ns = np.arange(1, n_max + 1, 2)
    N = int(2 ** np.ceil(np.log2(SAMPLES_PER_HARMONIC * max(n_max, 4))))
    if method == "hosidf":
        s_z, s_y, trig, ok = _hosidf(c, P, w, ns)
        crossings, shift = _crossings_and_shift(trig, ns, N)
        valid = ok & (crossings == 2) & (shift <= MAX_RESET_SHIFT_DEG)
        if V.boolean("check_orbit", check_orbit):
            valid &= _orbit(c, P, w, ns[:1])[4] == 2
    else:
        s_z, s_y, trig, ok, crossings = _orbit(c, P, w, ns)
        _, shift = _crossings_and_shift(trig, ns, N)
        valid = ok & (crossings == 2)
    s_inf = _periodic_max(s_z, ns, N)
    s1 = np.abs(s_z[:, 0])
    sigma_2 = (np.sqrt(np.sum(np.abs(s_z) ** 2, axis=1)) - s1) / s1
    return ClosedLoopHOSIDF(f, ns, s_z, s_y, s_inf, crossings, shift, valid, sigma_2, method, c.name)
