"""The closed loop of the paper's Fig. 1: plant, reset controller, sensor, time
regularization and sampling rate."""
from __future__ import annotations

import contextvars
import pickle
from dataclasses import dataclass, field, fields, replace

import control
import numpy as np

from . import _validate as V
from ._describe import describe_fields
from .arithmetic import check_arithmetic
from .controller import ResetController, as_controller, linear_controller
from .discretize import COORDINATES, sampled_loop_matrices, sampled_settling_time, tustin_controller, zoh
from .elements import ResetElement
from .lti import MeasuredResponse, abcd, as_ss, is_measured, needs_model
from .reset_law import ZeroCrossing, check_law
from .results import Result
from .sensor import Quantizer, Sensor
from .timereg import TimeRegularization, TimeRegularizationWarning, hold_samples


def base_linear_closed_loop(plant, realization):
    """The continuous base-linear closed loop (``A_rho = I``) of a plant and a controller.

    The one builder of the closed-loop matrix (``docs/notes/stability.md``): ``Loop``, the H_beta and theta_N
    tests and the continuous simulation mode all use it. Unity negative feedback ``e = r - y``,
    input disturbance ``d`` added to the plant input::

        A_cl = [[A_p - B_p D_c C_p,  B_p C_c],      B_cl = [[B_p D_c, B_p],
                [-B_c C_p,           A_c    ]]              [B_c,     0  ]]

    Parameters
    ----------
    plant : linear block
        Strictly proper SISO plant ``(A_p, B_p, C_p, 0)`` (anything ``clegg.lti.as_ss`` accepts).
    realization : ControllerRealization
        ``ResetController.realization()``: states ordered ``[non-resetting; resetting]``.

    Returns
    -------
    A : ndarray, (n_p + n_c, n_p + n_c)
        States ``[x_p; x_nonreset; x_reset]``; eigenvalues in rad/s.
    B : ndarray, (n_p + n_c, 2)
        Inputs ``[r, d]``.
    """
    Ap, Bp, Cp, _ = abcd(as_ss(plant, "plant"))
    Ac, Bc, Cc, Dc = realization.A, realization.B, realization.C, realization.D
    A = np.block([[Ap - Bp @ Dc @ Cp, Bp @ Cc], [-Bc @ Cp, Ac]])
    B = np.block([[Bp @ Dc, Bp], [Bc, np.zeros_like(Bc)]])
    return A, B


#: ``Loop`` refuses a sampling rate below this (Hz): a rate in Hz below 1 is almost always a
#: sampling period passed as ``fs``.
MIN_FS_HZ = 1.0
_FS_HINT = "fs is a sampling rate in Hz; did you pass the sampling period 1/fs?"
#: True while ``Loop.with_`` copies a loop with its plant, controller and fs unchanged: the copy's
#: fs-against-crossover check (which depends on those three only) is the original's.
_SAME_BASE = contextvars.ContextVar("clegg_loop_same_base", default=False)


def _measured_crossover_above_hz(P, realization, f_hz):
    """``crossover_above_hz`` for measured plant data ``P`` (a ``MeasuredResponse``), read at the
    data's own frequencies at or above ``f_hz`` (none is checked beyond the data)."""
    w = P.omega[P.omega >= 2 * np.pi * f_hz]
    if w.size == 0:
        return None
    from .lti import freqresp
    gain = np.abs(P.at(w) * freqresp(*(np.asarray(getattr(realization, k), float) for k in "ABCD"), w))
    above = np.flatnonzero(gain >= 1.0)
    return float(w[above[-1]] / (2 * np.pi)) if above.size else None


def crossover_above_hz(plant, realization, f_hz):
    """The highest frequency in Hz at or above ``f_hz`` where the base-linear loop gain
    ``|P(jw) C(jw)|`` is at least 1, or None when it stays below 1 there.

    Checked on 64 log-spaced frequencies from ``f_hz`` to ``1e4 f_hz`` (a strictly proper loop
    gain falls below 1 for good above its last crossover); the base-linear controller, not the SIDF.
    Also None when the gain is still >= 1 at ``1e4 f_hz``: no sampling rate is at fault there but
    an absurd gain (e.g. 1e300), which the checks of the sampled matrices name.
    """
    Ap, Bp, Cp, _ = abcd(plant)
    Ac, Bc, Cc, Dc = (np.asarray(getattr(realization, k), float) for k in ("A", "B", "C", "D"))
    w = 2 * np.pi * np.geomspace(f_hz, 1e4 * f_hz, 64)

    def response(A, B, C, D):
        n = A.shape[0]
        if n == 0:
            return np.full(w.size, complex(np.asarray(D).ravel()[0]))
        M = 1j * w[:, None, None] * np.eye(n)[None] - A[None]
        x = np.linalg.solve(M, np.broadcast_to(B.astype(complex), (w.size, n, 1)))
        return (C[None] @ x).ravel() + np.asarray(D).ravel()[0]

    with np.errstate(all="ignore"):
        try:
            gain = np.abs(response(Ap, Bp, Cp, np.zeros((1, 1))) * response(Ac, Bc, Cc, Dc))
        except np.linalg.LinAlgError:
            return None
    above = np.flatnonzero(gain >= 1.0)
    if above.size == 0 or above[-1] == w.size - 1 or not np.all(np.isfinite(gain)):
        return None
    return float(w[above[-1]] / (2 * np.pi))


def sampled_closed_loop(plant, realization, T, delay=0):
    """The sampled base-linear closed loop, as the sampled-data simulation runs it
    (``docs/notes/sampled-data.md``).

    ZOH plant ``(Pa, Pb, C_p)``, the controller's Tustin realisation
    (``clegg.discretize.tustin_controller``: ``xi+ = Ad xi + Bd e``, ``u = Cd xi + Dd e``), ``A_rho = I``.
    At sample k: ``e_k = r_k - C_p x_p,k``; the plant receives ``u_k + d_k`` (``delay = 0``) or
    ``u_{k-1} + d_k`` (``delay = 1``, one sample of computational delay, ``u_{-1} = 0``)::

        delay 0:  [x_p; xi]+ = [[Pa - Pb Dd C_p, Pb Cd], [-Bd C_p, Ad]] [x_p; xi] + [[Pb Dd, Pb], [Bd, 0]] [r; d]
        delay 1:  [x_p; xi; u_prev]+ = [[Pa, 0, Pb], [-Bd C_p, Ad, 0], [-Dd C_p, Cd, 0]] [...]
                                       + [[0, Pb], [Bd, 0], [Dd, 0]] [r; d]

    The resets act on ``xi`` (in either coordinates of ``clegg.discretize``), so the base-linear
    loop is the same for both.

    Parameters
    ----------
    plant : linear block
        Strictly proper continuous-time SISO plant.
    realization : ControllerRealization
    T : float
        Sample time in s, > 0.
    delay : int
        Computational delay in samples, 0 or 1.

    Returns
    -------
    A : ndarray, (n, n)
        Discrete state matrix, states ``[x_p; xi]`` (``delay = 0``) or ``[x_p; xi; u_prev]``
        (``delay = 1``); eigenvalues in the z-plane (dimensionless).
    B : ndarray, (n, 2)
        Inputs ``[r_k, d_k]``.
    """
    T = V.real_scalar("T", T, positive=True)
    delay = V.integer("delay", delay, low=0, high=1)
    Ap, Bp, Cp, _ = abcd(as_ss(plant, "plant"))
    Pa, Pb = zoh(Ap, Bp, T)
    dc = tustin_controller(realization, T)
    return sampled_loop_matrices(Pa, Pb, Cp[0], dc.Ad, dc.Bd, dc.Cd, dc.Dd, delay)


@dataclass(frozen=True)
class SampledStability(Result):
    """Stability of the sampled base-linear closed loop (``Loop.sampled_stability``).

    Attributes
    ----------
    stable : bool
        All discrete poles strictly inside the unit circle; also the result's truth value
        (``bool(result)``).
    max_abs_z : float
        Largest pole magnitude ``|z|`` (dimensionless).
    poles : ndarray
        Discrete poles (z-plane).
    fs : float
        Sampling rate in Hz.
    delay : int
        Computational delay in samples.
    """

    stable: bool
    max_abs_z: float
    poles: np.ndarray
    fs: float
    delay: int

    def to_dict(self):
        return {"stable": self.stable, "max_abs_z": self.max_abs_z, "fs": self.fs, "delay": self.delay,
                "poles": [[float(p.real), float(p.imag)] for p in self.poles]}

    def __bool__(self):
        """``stable``: ``if loop.sampled_stability():`` reads as "if the sampled loop is stable"."""
        return bool(self.stable)

    def __str__(self):
        return (f"sampled base-linear loop at fs = {self.fs:g} Hz (delay {self.delay}): "
                f"{'stable' if self.stable else 'UNSTABLE'}, max |z| = {self.max_abs_z:.6g}")


@dataclass(frozen=True, eq=False)
class Loop:
    """A sampled-data reset control loop.

    Parameters
    ----------
    plant : linear block or control.FrequencyResponseData
        Continuous-time SISO plant, strictly proper (python-control LTI or ``(num, den)``); or
        its measured frequency response (an FRD, e.g. from ``clegg.load_frf``, kept as a
        ``clegg.lti.MeasuredResponse``), for the frequency-domain analyses (``loop_margins``,
        ``open_loop``, ``theta_n_test``, ``closed_loop_hosidf``, ``degraded_band``): what needs a
        model (the closed-loop matrices, sampled stability, simulation, H_beta, C export) is then
        a ``TypeError`` naming ``clegg.fit_tf``. The fs check reads the data below their top.
    controller : ResetController, ResetElement or linear python-control controller
        A ``control.TransferFunction`` / ``StateSpace`` is the linear baseline
        (``clegg.linear_controller``): it never resets.
    fs : float
        Controller sampling rate in Hz (not the period). Refused below ``MIN_FS_HZ`` (1 Hz) and
        below twice the crossover (where the base-linear ``|P C|`` is still >= 1 above ``fs/2``),
        naming the sampling period as the likely mistake.
    sensor : Sensor, optional
        Quantizer and noise on the measured output (default: ideal sensor).
    time_regularization : TimeRegularization, optional
        Its hold at ``fs`` must be at most ``MAX_HOLD_SAMPLES`` samples (refused above, naming
        ``rho`` and ``fs``). A hold of 0 samples (``rho < 1/fs``) does nothing and warns
        (``TimeRegularizationWarning``), not refused: such a loop is well defined (it resets as
        without time regularization), and grids over ``k`` or ``fs`` legitimately cross that edge.
    reset_coordinates : {"tustin", "physical"}
        Which state the reset acts on in sampled mode (see ``clegg.discretize``).
    delay : int
        Computational delay in samples, 0 or 1.
    reset_law : ZeroCrossing, ResetBand, Hysteresis or SectorReset
        When the reset element resets (``clegg.reset_law``; default ``ZeroCrossing()``, the
        paper's law). Composes with ``time_regularization``: whatever the law, a reset needs more
        than ``hold_samples`` samples since the last one. ``SectorReset`` is refused for a
        reset-shaped controller.
    arithmetic : FixedPoint, optional
        The controller's arithmetic in sampled mode: ``None`` (the default) is double precision;
        a ``clegg.FixedPoint`` runs the controller's sample in integers (``clegg.arithmetic``,
        ``docs/notes/fixed-point.md``) while the plant, the sensor and the reference stay as
        they are.
    """

    plant: object
    controller: ResetController
    fs: float
    sensor: Sensor = field(default_factory=Sensor)
    time_regularization: TimeRegularization | None = None
    reset_coordinates: str = "tustin"
    delay: int = 0
    reset_law: object = field(default_factory=ZeroCrossing)
    arithmetic: object = None

    def __post_init__(self):
        if is_measured(self.plant):
            P = MeasuredResponse.of(self.plant, "plant")
        else:
            P = as_ss(self.plant, "plant")
            if P.nstates == 0 or np.any(np.asarray(P.D) != 0):
                raise ValueError("plant must be strictly proper (no direct feedthrough, D = 0): "
                                 "the sampled loop would otherwise be algebraic")
        object.__setattr__(self, "plant", P)
        c = self.controller
        if isinstance(c, (control.TransferFunction, control.StateSpace)):
            c = linear_controller(c)
        elif not isinstance(c, (ResetController, ResetElement)):
            raise TypeError("controller must be a ResetController, a ResetElement or a linear control.TransferFunction"
                            f" / control.StateSpace, got {type(c).__name__}")
        object.__setattr__(self, "controller", as_controller(c))
        object.__setattr__(self, "fs", V.real_scalar("fs", self.fs, positive=True))
        if self.fs < MIN_FS_HZ:
            raise ValueError(f"fs must be at least {MIN_FS_HZ:g} Hz, got fs = {self.fs:g}: {_FS_HINT}")
        above = _measured_crossover_above_hz if self.measured_plant else crossover_above_hz
        fc = None if _SAME_BASE.get() else above(P, self.controller.realization(), self.fs / 2)
        if fc is not None:
            raise ValueError(f"fs = {self.fs:g} Hz is below twice the loop's crossover: the base-linear loop gain "
                             f"|P C| is still >= 1 at {fc:.4g} Hz, above fs/2 = {self.fs / 2:g} Hz; {_FS_HINT} "
                             "(the sampled loop needs fs above twice its crossover frequency)")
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
        law = check_law(self.reset_law)
        if law.kind == "sector" and self.controller.is_shaped:
            raise ValueError(f"reset_law: {law!r} needs the trigger to be the reset element's input, but the "
                             "controller has a reset-shaping filter (its trigger is the shaped signal); use another "
                             "law or no shaping")
        object.__setattr__(self, "reset_law", law)
        object.__setattr__(self, "arithmetic", check_arithmetic(self.arithmetic))
        if tr is not None:
            try:
                hold = self.hold_samples
            except ValueError as exc:
                raise ValueError(f"time_regularization: {exc}") from None
            if hold == 0 and self.rho > 0:
                import warnings
                warnings.warn(f"time_regularization: rho = {self.rho:.4g} s is shorter than one sample (T = "
                              f"{self.T:.4g} s at fs = {self.fs:g} Hz): the hold is 0 samples and time regularization "
                              "does nothing (the loop resets as without it); a hold of one sample needs rho >= 1/fs, "
                              "i.e. k <= fs / (2 fc_hz) for TimeRegularization.from_crossover(fc_hz, k)",
                              TimeRegularizationWarning, stacklevel=4)

    def __repr__(self):
        real = self.controller.realization()
        s = self.sensor
        q = s.quantizer
        parts = ["ideal sensor"] if q is None and s.noise is None else []
        if q is not None:
            parts.append(f"quantizer q = {q.q:.4g} ({q.mode})")
        if s.noise is not None:
            parts.append(f"{s.noise.kind} noise, level {s.noise.level:.4g} (seed {s.noise.seed})")
        tr = ("none" if self.time_regularization is None else
              f"rho = {self.rho:.4g} s, a hold of {self.hold_samples} samples")
        resets = "linear: never resets" if real.n_reset == 0 and not self.controller.shaping_block.D[0, 0] \
            and self.controller.shaping_block.nstates == 0 else f"{real.n_reset} resetting"
        return "\n".join([
            f"Loop (fs = {self.fs:g} Hz, delay {self.delay} samples, reset coordinates {self.reset_coordinates!r})",
            f"  controller: {self.controller.name}, {real.nstates} states ({resets})",
            f"  plant: {self.plant.summary() if self.measured_plant else f'{self.plant.nstates} states'}",
            f"  sensor: {', '.join(parts)}",
            f"  time regularization: {tr}"]
            + ([] if isinstance(self.reset_law, ZeroCrossing) else [f"  reset law: {self.reset_law}"])
            + ([] if self.arithmetic is None else [f"  arithmetic: {self.arithmetic}"]))

    # ---------------------------------------------------------------- per-loop cache
    def _plant_token(self):
        """The plant's matrices as bytes: the one part of a loop that may be changed in place (a
        python-control ``StateSpace`` passed in is kept, not copied); every other field is immutable."""
        if self.measured_plant:
            return (self.plant.omega.tobytes(), self.plant.response.tobytes())
        return tuple((m.shape, m.tobytes()) for m in abcd(self.plant))

    def cached(self, key, build):
        """``build(self)``, computed once per loop and kept with it.

        For values that depend on nothing but this loop (its discretization, its description,
        its sampled base-linear poles): repeated calls with the same loop (simulations, S_sigma
        points, steppers) do not redo them. The cache belongs to this object (a copy made with
        ``with_`` or by pickling starts empty) and is dropped when the plant's matrices have been
        changed in place since the value was built. ``build`` must not return a value that a
        caller changes: return read-only arrays, or copy before handing out.

        Parameters
        ----------
        key : str
            Names the value (one ``key`` per ``build``).
        build : callable
            ``build(loop)`` computes it.
        """
        token = self._plant_token()
        store = self.__dict__.get("_derived")
        if store is None or store[0] != token:
            store = (token, {})
            object.__setattr__(self, "_derived", store)
        values = store[1]
        if key not in values:
            values[key] = build(self)
        return values[key]

    def __reduce__(self):
        # python-control state-space objects do not pickle: send the plant's matrices
        return (Loop, tuple(abcd(self.plant) if f.name == "plant" and not self.measured_plant else getattr(self, f.name)
                            for f in fields(self)))

    # ---------------------------------------------------------------- derived
    @property
    def measured_plant(self):
        """Whether the plant is measured frequency-response data (a ``clegg.lti.MeasuredResponse``)."""
        return isinstance(self.plant, MeasuredResponse)

    def _model(self, what):
        """The plant's state-space model, or a ``TypeError`` naming ``clegg.fit_tf`` for measured data."""
        if self.measured_plant:
            raise needs_model("plant", f"Loop.{what}")
        return self.plant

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
        """The hold in samples (``clegg.timereg.hold_samples``): a reset needs more samples than this
        since the last one. Every sampled mode uses this one integer."""
        return hold_samples(self.rho, self.fs)

    def with_(self, **changes):
        """Copy with some fields replaced (``dataclasses.replace``; an unknown name is refused)."""
        names = [f.name for f in fields(self) if f.init]
        unknown = [k for k in changes if k not in names]
        if unknown:
            raise TypeError(f"Loop.with_: unknown field {unknown[0]!r} (fields: {', '.join(names)})")
        same = all(k not in changes or changes[k] is getattr(self, k) for k in ("plant", "controller", "fs"))
        token = _SAME_BASE.set(same)  # the crossover check of fs holds for a copy with the same three
        try:
            return replace(self, **changes)
        finally:
            _SAME_BASE.reset(token)

    def closed_loop_matrices(self):
        """Continuous base-linear closed loop ``(A_cl, B_cl)`` for inputs ``[r, d]``.

        States ``[x_p; x_c]`` with the controller states ordered
        ``[non-resetting; resetting]``.
        """
        return base_linear_closed_loop(self._model("closed_loop_matrices"), self.controller.realization())

    def base_linear_poles(self):
        """Poles of the continuous base-linear closed loop (rad/s)."""
        return np.linalg.eigvals(self.closed_loop_matrices()[0])

    def sampled_closed_loop(self):
        """Sampled base-linear closed loop ``(A, B)`` at ``fs`` with this loop's delay, inputs
        ``[r_k, d_k]`` (``clegg.loop.sampled_closed_loop``)."""
        return sampled_closed_loop(self._model("sampled_closed_loop"), self.controller.realization(), self.T,
                                   self.delay)

    def sampled_poles(self):
        """Poles of the sampled base-linear closed loop (z-plane, dimensionless)."""
        return np.linalg.eigvals(self.sampled_closed_loop()[0])

    def sampled_stability(self):
        """Stability of the sampled base-linear closed loop: the loop the sampled simulation runs
        between resets, with the controller's Tustin realisation and the delay.

        Returns
        -------
        SampledStability
            ``stable`` when every discrete pole has ``|z| < 1``; ``max_abs_z`` the largest.

        Examples
        --------
        >>> from clegg import systems
        >>> stage = Loop(systems.stage_plant(), systems.stage_controller(), 400.0)
        >>> stage.sampled_stability().stable, stage.with_(fs=10e3).sampled_stability().stable
        (False, True)
        """
        z = self.sampled_poles()
        m = float(np.max(np.abs(z)))
        return SampledStability(bool(m < 1.0), m, z, self.fs, self.delay)

    def settling_time(self, n_tau=8.0, *, sampled=False):
        """``n_tau`` time constants of the slowest base-linear closed-loop pole, in s.

        Parameters
        ----------
        n_tau : float
            Number of time constants, > 0.
        sampled : bool
            False: continuous poles, ``tau = -1/Re(p)``. True: the sampled loop's discrete poles
            (``sampled_poles``), ``tau = -T / ln|z|`` -- what the sampled simulation settles with.

        Raises
        ------
        ValueError
            When that closed loop is not stable (no steady state exists).
        """
        n_tau = V.real_scalar("n_tau", n_tau, positive=True)
        if V.boolean("sampled", sampled):
            st = self.sampled_stability()
            if not st.stable:
                raise ValueError(f"the {st}; no steady state exists")
            return sampled_settling_time(st.max_abs_z, st.poles.size, self.T, n_tau)
        p = self.base_linear_poles()
        re = -np.real(p)
        if np.any(re <= 0):
            raise ValueError("the base-linear closed loop is not stable (poles "
                             f"{np.round(p[re <= 0], 4).tolist()} rad/s); no steady state exists")
        return float(n_tau / np.min(re))


    def fingerprint_parts(self):
        """The description of this loop: ``{field: its description}`` for every field of the loop.

        Each component describes all of its own dataclass fields (``describe()``): the plant's
        ``A, B, C, D``; the controller's reset element (matrices, name, parameters), its linear
        blocks (``pre``, ``parallel``, ``post``, ``shaping``), name and parameters; the sensor's
        quantizer (step, full scale, bits, mode) and noise (kind, level, seed); the
        time-regularization hold (s); ``fs``; the reset coordinates; the delay; the reset law. Floats are kept
        exactly (``tolist`` round-trips them). The parts are what a folder of results is keyed on
        (a folder of another loop names the parts that differ).
        """
        return describe_fields(self)

    def fingerprint(self):
        """Hash (16 hex digits) of ``fingerprint_parts()``: loops that differ in any field of any
        component differ in their fingerprint."""
        import hashlib
        import json
        return hashlib.sha256(json.dumps(self.fingerprint_parts(), sort_keys=True).encode()).hexdigest()[:16]

    def describe(self):
        """Plain-data settings of this loop (for JSON): ``fingerprint_parts()`` and derived values.

        Derived, read from the realization: ``controller.gamma`` (the diagonal of the resetting
        states' jump map, one number when they agree), ``controller.realization`` (every matrix
        ``A, B, C, D, A_rho``, the trigger ``Ct, Dt`` and ``n_reset``) and ``hold_samples``. So a
        copy made with ``with_gamma`` or ``scaled`` records what it is.
        """
        return pickle.loads(self.cached("loop.describe", Loop._describe_pickled))  # a copy the caller owns

    def _describe_pickled(self):
        return pickle.dumps(self._describe(), protocol=pickle.HIGHEST_PROTOCOL)

    def _describe(self):
        d = self.fingerprint_parts()
        real = self.controller.realization()
        g = np.diag(real.A_rho_r).tolist()
        mats = {k: np.asarray(getattr(real, k)).tolist() for k in ("A", "B", "C", "D", "A_rho", "Ct", "Dt")}
        d["controller"] = {**d["controller"], "gamma": g[0] if len(set(g)) == 1 else g,
                           "realization": {**mats, "n_reset": real.n_reset}}
        d["hold_samples"] = self.hold_samples
        return d
