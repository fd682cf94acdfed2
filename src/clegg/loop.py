"""The closed loop of the paper's Fig. 1: plant, reset controller, sensor, time
regularization and sampling rate."""
from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from . import _validate as V
from .controller import ResetController, as_controller
from .discretize import COORDINATES
from .lti import abcd, as_ss
from .sensor import Quantizer, Sensor


@dataclass(frozen=True)
class TimeRegularization:
    """Hold ``rho`` (s): a reset may happen only when more than ``rho`` has passed
    since the last one (paper eq. 7). Crossings inside the hold are skipped."""

    rho: float

    def __post_init__(self):
        object.__setattr__(self, "rho", V.real_scalar("rho", self.rho, nonnegative=True))

    @classmethod
    def from_crossover(cls, fc_hz, k=2.5):
        """Tuning rule ``rho = 1/(2 k f_c)`` (paper eq. 10), ``fc_hz`` in Hz."""
        return cls(rho_for(fc_hz, k))

    @property
    def w_df_max(self):
        """SIDF validity limit ``pi/rho`` in rad/s."""
        return np.inf if self.rho == 0 else np.pi / self.rho


#: Relative tolerance of the seconds -> samples conversion of the hold: ``rho * fs`` within
#: this of an integer m counts as exactly m (``3e-4 * 1e4`` is 2.9999999999999996 in floating point).
HOLD_ROUNDOFF = 1e-9


def hold_samples(rho, fs):
    """The time-regularization hold as an integer number of samples.

    A reset is allowed when ``n * T > rho`` for the ``n`` samples since the last reset, i.e.
    when ``n > hold_samples(rho, fs)`` (SPEC section 5). The conversion is done once, here:
    ``floor(rho * fs)``, except that a product within ``HOLD_ROUNDOFF`` (relative) of an integer
    ``m`` gives ``m`` -- so ``rho = m T`` allows a reset after ``m + 1`` samples, never after ``m``,
    whatever the round-off of ``rho`` and ``fs``.

    Parameters
    ----------
    rho : float
        Hold time in s, >= 0.
    fs : float
        Sampling rate in Hz, > 0.

    Returns
    -------
    int

    Examples
    --------
    >>> hold_samples(3e-4, 10e3), hold_samples(3.5e-4, 10e3), hold_samples(0.0, 10e3)
    (3, 3, 0)
    """
    rho = V.real_scalar("rho", rho, nonnegative=True)
    fs = V.real_scalar("fs", fs, positive=True)
    x = rho * fs
    m = round(x)
    if abs(x - m) <= HOLD_ROUNDOFF * max(1.0, x):
        return int(m)
    return int(np.floor(x))


def rho_for(fc_hz, k=2.5):
    """Hold time ``rho = 1/(2 k f_c)`` in s for crossover ``fc_hz`` (Hz) and safety factor ``k``."""
    fc = V.real_scalar("fc_hz", fc_hz, positive=True)
    k = V.real_scalar("k", k, positive=True)
    return 1.0 / (2.0 * k * fc)


@dataclass(frozen=True, eq=False)
class Loop:
    """A sampled-data reset control loop.

    Parameters
    ----------
    plant : linear block
        Continuous-time SISO plant, strictly proper (python-control LTI or ``(num, den)``).
    controller : ResetController or ResetElement
    fs : float
        Controller sampling rate in Hz.
    sensor : Sensor, optional
        Quantizer and noise on the measured output (default: ideal sensor).
    time_regularization : TimeRegularization, optional
    reset_coordinates : {"tustin", "physical"}
        Which state the reset acts on in sampled mode (see ``clegg.discretize``).
    delay : int
        Computational delay in samples, 0 or 1.
    """

    plant: object
    controller: ResetController
    fs: float
    sensor: Sensor = field(default_factory=Sensor)
    time_regularization: TimeRegularization | None = None
    reset_coordinates: str = "tustin"
    delay: int = 0

    def __post_init__(self):
        P = as_ss(self.plant, "plant")
        if P.nstates == 0 or np.any(np.asarray(P.D) != 0):
            raise ValueError("plant must be strictly proper (no direct feedthrough, D = 0): "
                             "the sampled loop would otherwise be algebraic")
        object.__setattr__(self, "plant", P)
        object.__setattr__(self, "controller", as_controller(self.controller))
        object.__setattr__(self, "fs", V.real_scalar("fs", self.fs, positive=True))
        s = self.sensor if self.sensor is not None else Sensor()
        if isinstance(s, Quantizer):
            s = Sensor(quantizer=s)
        if not isinstance(s, Sensor):
            raise TypeError(f"sensor must be a clegg.Sensor, got {type(s).__name__}")
        object.__setattr__(self, "sensor", s)
        tr = self.time_regularization
        if tr is not None and not isinstance(tr, TimeRegularization):
            raise TypeError(f"time_regularization must be a clegg.TimeRegularization, got {type(tr).__name__}")
        V.choice("reset_coordinates", self.reset_coordinates, set(COORDINATES))
        object.__setattr__(self, "delay", V.integer("delay", self.delay, low=0, high=1))

    def __reduce__(self):
        # python-control state-space objects do not pickle: send the plant's matrices
        return (Loop, (abcd(self.plant), self.controller, self.fs, self.sensor, self.time_regularization,
                       self.reset_coordinates, self.delay))

    # ---------------------------------------------------------------- derived
    @property
    def T(self):
        """Sample time in s."""
        return 1.0 / self.fs

    @property
    def rho(self):
        """Hold time in s (0 without time regularization)."""
        return 0.0 if self.time_regularization is None else self.time_regularization.rho

    @property
    def hold_samples(self):
        """The hold in samples (``clegg.loop.hold_samples``): a reset needs more samples than this
        since the last one. Every sampled mode uses this one integer."""
        return hold_samples(self.rho, self.fs)

    def with_(self, **changes):
        """Copy with some fields replaced (``dataclasses.replace``)."""
        return replace(self, **changes)

    def closed_loop_matrices(self):
        """Continuous base-linear closed loop ``(A_cl, B_cl)`` for inputs ``[r, d]``.

        States ``[x_p; x_c]`` with the controller states ordered
        ``[non-resetting; resetting]``.
        """
        Ap, Bp, Cp, _ = abcd(self.plant)
        real = self.controller.realization()
        Ac, Bc, Cc, Dc = real.A, real.B, real.C, real.D
        A = np.block([[Ap - Bp @ Dc @ Cp, Bp @ Cc], [-Bc @ Cp, Ac]])
        B = np.block([[Bp @ Dc, Bp], [Bc, np.zeros_like(Bc)]])
        return A, B

    def base_linear_poles(self):
        """Poles of the continuous base-linear closed loop (rad/s)."""
        return np.linalg.eigvals(self.closed_loop_matrices()[0])

    def settling_time(self, n_tau=8.0):
        """``n_tau`` time constants of the slowest base-linear closed-loop pole, in s."""
        p = self.base_linear_poles()
        re = -np.real(p)
        if np.any(re <= 0):
            raise ValueError("the base-linear closed loop is not stable (poles "
                             f"{np.round(p[re <= 0], 4).tolist()} rad/s); no steady state exists")
        return float(n_tau / np.min(re))

    def margins(self, **kwargs):
        """SIDF-based loop margins (``clegg.loop_margins``), with the TR validity limit."""
        from .describing import loop_margins
        return loop_margins(self.controller, self.plant, rho=self.rho if self.rho > 0 else None, **kwargs)

    def fingerprint_parts(self):
        """Everything that determines a simulation of this loop, as named parts of plain data.

        Taken from the realization, not from how the loop was built: the plant's ``A, B, C, D``;
        every matrix of the controller realization (``A, B, C, D, A_rho`` and the trigger
        ``Ct, Dt``); the sensor (quantizer step, range and bits, noise kind, level and seed); the
        time-regularization hold (s, and in samples); ``fs``; the reset coordinates; the delay.
        Floats are kept exactly (``tolist`` round-trips them).
        """
        Ap, Bp, Cp, Dp = abcd(self.plant)
        real = self.controller.realization()
        qz, nz = self.sensor.quantizer, self.sensor.noise
        mats = {k: np.asarray(getattr(real, k)).tolist() for k in ("A", "B", "C", "D", "A_rho", "Ct", "Dt")}
        return {
            "plant": {"A": Ap.tolist(), "B": Bp.tolist(), "C": Cp.tolist(), "D": np.asarray(Dp).tolist()},
            "controller": {**mats, "n_reset": real.n_reset},
            "sensor": {"q": self.sensor.q, "range": None if qz is None else qz.range,
                       "bits": None if qz is None else qz.bits,
                       "noise": None if nz is None else {"kind": nz.kind, "level": nz.level, "seed": nz.seed}},
            "time_regularization": {"rho": self.rho, "hold_samples": self.hold_samples},
            "fs": self.fs,
            "reset_coordinates": self.reset_coordinates,
            "delay": self.delay,
        }

    def fingerprint(self):
        """Hash (16 hex digits) of ``fingerprint_parts()``: equal for loops that simulate identically."""
        import hashlib
        import json
        return hashlib.sha256(json.dumps(self.fingerprint_parts(), sort_keys=True).encode()).hexdigest()[:16]

    def describe(self):
        """Plain-data settings of this loop (for JSON), read from the realization.

        ``controller.gamma`` is the diagonal of the resetting states' jump map, ``controller.reset``
        the reset element's own parameters, ``controller.realization`` every matrix; so a copy
        made with ``with_gamma`` or ``scaled`` records what it is, not the factory's arguments.
        """
        parts = self.fingerprint_parts()
        real = self.controller.realization()
        g = np.diag(real.A_rho_r).tolist()
        R = self.controller.reset
        noise = parts["sensor"]["noise"]
        return {"plant": {k: parts["plant"][k] for k in ("A", "B", "C")},
                "controller": {"name": self.controller.name, "gamma": g[0] if len(set(g)) == 1 else g,
                               "reset": {"name": R.name, **R.params}, "realization": parts["controller"]},
                "fs": self.fs, "q": self.sensor.q, "noise": noise,
                "rho": self.rho, "hold_samples": self.hold_samples,
                "reset_coordinates": self.reset_coordinates, "delay": self.delay}
