"""Reset controllers: a reset element with linear parts around it (method notes: ``docs/notes/reset-elements.md``).

::

    e -> C_pre -> v -> [ R  (+)  C_par ] -> C_post -> u
                  v -> C_s -> s            (reset trigger)

``v`` (the output of ``C_pre``) drives ``R``; R resets when ``s = C_s v`` crosses
zero. The default ``C_s = 1`` makes ``v`` itself the trigger (eq. (1) of the paper);
a phase-lead ``C_s`` gives a "shaped reset".
"""
from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, fields

import control
import numpy as np

from . import _validate as V
from ._describe import describe_fields
from .elements import ResetElement, cglp
from .lti import LinearBlock, abcd, as_ss


@dataclass(frozen=True, eq=False)
class ControllerRealization:
    """State-space realisation of a reset controller.

    States are ordered ``[non-resetting; resetting]``. ``A_rho`` is the full
    ``n x n`` jump map (identity on the non-resetting states). The reset trigger
    is ``Ct x + Dt e``; R's input (the output of ``C_pre``) is ``Cv x + Dv e``
    (the same as the trigger unless the reset is shaped).

    Parameters
    ----------
    A, B, C, D : ndarray
        Closed state-space of the whole controller from the error ``e`` to the control
        ``u``: ``n x n``, ``n x 1``, ``1 x n``, ``1 x 1``.
    A_rho : ndarray
        Jump map ``x+ = A_rho x`` applied at a reset, ``n x n``.
    Ct, Dt : ndarray
        Reset trigger ``Ct x + Dt e`` (``1 x n``, ``1 x 1``); a reset happens when it
        crosses zero.
    n_reset : int
        Number of resetting states (the last ``n_reset`` of the state vector).
    Cv, Dv : ndarray, optional
        R's input ``Cv x + Dv e`` (``1 x n``, ``1 x 1``); ``ResetController.realization``
        always sets them.
    Cw, Dw : ndarray, optional
        R's output before any reset ``Cw x + Dw e`` (``1 x n``, ``1 x 1``; the sector reset law
        reads it); ``ResetController.realization`` always sets them.
    """

    A: np.ndarray
    B: np.ndarray
    C: np.ndarray
    D: np.ndarray
    A_rho: np.ndarray
    Ct: np.ndarray
    Dt: np.ndarray
    n_reset: int
    Cv: np.ndarray = None
    Dv: np.ndarray = None
    Cw: np.ndarray = None
    Dw: np.ndarray = None

    @property
    def nstates(self):
        return self.A.shape[0]

    @property
    def reset_mask(self):
        m = np.zeros(self.nstates, bool)
        m[self.nstates - self.n_reset:] = True
        return m

    @property
    def A_rho_r(self):
        """Jump map of the resetting states only (``n_r x n_r``)."""
        k = self.nstates - self.n_reset
        return self.A_rho[k:, k:]


@dataclass(frozen=True, eq=False, init=False)
class ResetController:
    """A reset element with linear blocks before, in parallel with and after it.

    Immutable: the linear blocks are stored as read-only arrays (``pre_block``,
    ``parallel_block``, ``post_block``, each a ``clegg.lti.LinearBlock``); ``pre``,
    ``parallel`` and ``post`` give them as python-control ``StateSpace`` objects.
    Picklable as it is.

    Parameters
    ----------
    reset : ResetElement
        The reset element R.
    pre, parallel, post : linear block, optional
        python-control LTI objects, numbers, ``(num, den)`` pairs, ``(A, B, C, D)``
        or ``LinearBlock``. Defaults: ``pre = 1``, ``parallel = 0``, ``post = 1``.
    name : str, optional
    params : dict, optional
        Parameters of a factory (recorded in settings).
    shaping : linear block, optional
        Reset-shaping filter ``C_s``: R resets when ``C_s`` applied to R's input crosses
        zero. Default 1 (R's input is the trigger). Its states are part of the
        realisation (non-resetting) and it has no effect on the output.

    Examples
    --------
    >>> import clegg, control
    >>> C = clegg.ResetController(clegg.gfore(10.0, 0.0), post=control.tf([2.0], [1.0]))
    >>> C.realization().n_reset
    1
    """

    reset: ResetElement
    pre_block: LinearBlock
    parallel_block: LinearBlock
    post_block: LinearBlock
    name: str
    params: dict
    shaping_block: LinearBlock

    def __init__(self, reset, pre=1.0, parallel=0.0, post=1.0, name=None, params=None, shaping=1.0):
        if not isinstance(reset, ResetElement):
            raise TypeError(f"reset must be a ResetElement (e.g. clegg.gfore(...)), got {type(reset).__name__}")
        if name is not None and not isinstance(name, str):
            raise TypeError(f"name must be a string, got {name!r} ({type(name).__name__})")
        if params is not None and not isinstance(params, Mapping):
            raise TypeError(f"params must be a dict of the factory's parameters, got {params!r} "
                            f"({type(params).__name__})")
        fields = {"reset": reset, "pre_block": LinearBlock.of(pre, "pre"),
                  "parallel_block": LinearBlock.of(parallel, "parallel"), "post_block": LinearBlock.of(post, "post"),
                  "name": name or f"{reset.name} controller", "params": dict(params or {}),
                  "shaping_block": LinearBlock.of(shaping, "shaping")}
        for k, v in fields.items():
            object.__setattr__(self, k, v)

    @property
    def shaping(self) -> control.StateSpace:
        """``C_s`` (reset-shaping filter) as a ``control.StateSpace``."""
        return self.shaping_block.ss()

    @property
    def is_shaped(self) -> bool:
        """True unless ``C_s = 1`` (no states, unit gain): the trigger is shaped."""
        s = self.shaping_block
        return s.nstates > 0 or s.D[0, 0] != 1.0

    @property
    def pre(self) -> control.StateSpace:
        """``C_pre`` as a ``control.StateSpace``."""
        return self.pre_block.ss()

    @property
    def parallel(self) -> control.StateSpace:
        """``C_par`` as a ``control.StateSpace``."""
        return self.parallel_block.ss()

    @property
    def post(self) -> control.StateSpace:
        """``C_post`` as a ``control.StateSpace``."""
        return self.post_block.ss()

    # ---------------------------------------------------------------- realisation
    def realization(self) -> ControllerRealization:
        """Realisation with states ordered ``[non-resetting; resetting]``.

        Before the reordering the states are ``[pre; R; parallel; post; shaping]``;
        the trigger is ``Ct x + Dt e = C_s (R's input)``.
        """
        Ap, Bp, Cp, Dp = self.pre_block.abcd()
        Ar, Br, Cr, Dr = self.reset.abcd()
        Aq, Bq, Cq, Dq = self.parallel_block.abcd()
        Ao, Bo, Co, Do = self.post_block.abcd()
        As, Bs, Cs, Ds = self.shaping_block.abcd()
        n1, n2, n3, n4, n5 = Ap.shape[0], Ar.shape[0], Aq.shape[0], Ao.shape[0], As.shape[0]
        Z = np.zeros
        Dm = Dr + Dq  # direct term of the middle (R + C_par)
        A = np.block([
            [Ap, Z((n1, n2)), Z((n1, n3)), Z((n1, n4)), Z((n1, n5))],
            [Br @ Cp, Ar, Z((n2, n3)), Z((n2, n4)), Z((n2, n5))],
            [Bq @ Cp, Z((n3, n2)), Aq, Z((n3, n4)), Z((n3, n5))],
            [Bo @ Dm @ Cp, Bo @ Cr, Bo @ Cq, Ao, Z((n4, n5))],
            [Bs @ Cp, Z((n5, n2)), Z((n5, n3)), Z((n5, n4)), As],
        ])
        B = np.vstack([Bp, Br @ Dp, Bq @ Dp, Bo @ Dm @ Dp, Bs @ Dp])
        C = np.hstack([Do @ Dm @ Cp, Do @ Cr, Do @ Cq, Co, Z((1, n5))])
        D = Do @ Dm @ Dp
        if self.is_shaped:
            Ct = np.hstack([Ds @ Cp, Z((1, n2 + n3 + n4)), Cs])
            Dt = Ds @ Dp
        else:  # C_s = 1: R's input is the trigger
            Ct = np.hstack([Cp, Z((1, n2 + n3 + n4))])
            Dt = Dp.copy()
        n = n1 + n2 + n3 + n4 + n5
        J = np.eye(n)
        J[n1:n1 + n2, n1:n1 + n2] = self.reset.A_rho
        resets = np.zeros(n, bool)
        resets[n1:n1 + n2] = self.reset.reset_mask
        perm = np.concatenate([np.flatnonzero(~resets), np.flatnonzero(resets)])
        Cv = np.hstack([Cp, Z((1, n2 + n3 + n4 + n5))])
        Cw = np.hstack([Dr @ Cp, Cr, Z((1, n3 + n4 + n5))])  # R's output, Cr x_r + Dr (its input)
        return ControllerRealization(A[np.ix_(perm, perm)], B[perm], C[:, perm], D, J[np.ix_(perm, perm)],
                                     Ct[:, perm], Dt, int(resets.sum()), Cv[:, perm], Dp.copy(), Cw[:, perm],
                                     Dr @ Dp)

    def base_linear(self) -> control.StateSpace:
        """The base-linear controller (``A_rho = I``) as a ``control.StateSpace``."""
        r = self.realization()
        return control.ss(r.A, r.B, r.C, r.D)

    @property
    def nstates(self):
        return (self.pre_block.nstates + self.reset.nstates + self.parallel_block.nstates
                + self.post_block.nstates + self.shaping_block.nstates)

    def describe(self):
        """Plain data of every field (``clegg.Loop.describe``): the reset element, the linear
        blocks' matrices, the name and the factory parameters."""
        return describe_fields(self)

    #: Constructor argument of each field (the linear blocks are given as ``pre``, ``parallel``, ...).
    _INIT_ARGS = {"reset": "reset", "pre_block": "pre", "parallel_block": "parallel", "post_block": "post",
                  "name": "name", "params": "params", "shaping_block": "shaping"}

    def with_(self, **changes):
        """Copy with some fields (``reset``, ``pre_block``, ..., ``params``) changed and every other
        field kept."""
        kw = {f.name: getattr(self, f.name) for f in fields(self)}
        unknown = sorted(set(changes) - set(kw))
        if unknown:
            raise TypeError(f"ResetController.with_: unknown field {unknown[0]!r} (fields: {', '.join(kw)})")
        if "reset" in changes and "params" not in changes and isinstance(changes["reset"], ResetElement):
            # the factory parameters that came from the old reset element describe the new one
            old = self.reset.params
            if any(k in old for k in self.params):
                kw["params"] = {**{k: v for k, v in self.params.items() if k not in old}, **changes["reset"].params}
        kw.update(changes)
        return ResetController(**{self._INIT_ARGS[k]: v for k, v in kw.items()})

    def with_reset(self, reset):
        """Copy with another reset element (same linear parts).

        Parameters
        ----------
        reset : ResetElement
            The new reset element R.

        Returns
        -------
        ResetController
        """
        return self.with_(reset=reset)

    def with_shaping(self, shaping):
        """Copy with the reset-shaping filter ``C_s`` replaced (same R and linear parts).

        Parameters
        ----------
        shaping : linear block
            New ``C_s``, in any form ``ResetController(shaping=...)`` accepts.

        Returns
        -------
        ResetController
        """
        return self.with_(shaping_block=LinearBlock.of(shaping, "shaping"))

    def with_gamma(self, gamma):
        """Copy with the reset coefficient of R replaced by ``gamma`` (and ``params["gamma"]``, when
        the factory recorded one).

        Parameters
        ----------
        gamma : float
            New reset coefficient of R, in [-1, 1].

        Returns
        -------
        ResetController
        """
        reset = self.reset.with_gamma(gamma)
        params = dict(self.params, gamma=reset.params["gamma"]) if "gamma" in self.params else self.params
        return self.with_(reset=reset, params=params)

    def scaled(self, gain):
        """Copy with the output multiplied by ``gain``; ``params["K"]`` (a CgLp-PID's gain) is
        multiplied too, or, without a ``K``, ``params["gain"]`` records the factor.

        Parameters
        ----------
        gain : float
            Factor applied to the output (to ``post``), dimensionless.

        Returns
        -------
        ResetController
        """
        g = V.real_scalar("gain", gain)
        p = dict(self.params)
        if "K" in p:
            p["K"] = p["K"] * g
        else:
            p["gain"] = p.get("gain", 1.0) * g
        return self.with_(post_block=self.post_block.scaled(g), params=p)

    def __repr__(self):
        if self.realization().n_reset == 0 and self.shaping_block.nstates == 0 and self.shaping_block.D[0, 0] == 0:
            return f"ResetController({self.name}, linear: no reset, n={self.nstates})"
        shaped = ", shaped reset" if self.is_shaped else ""
        return f"ResetController({self.name}, reset={self.reset!r}, n={self.nstates}{shaped})"


def pid(K, wi, wd, wt):
    """``K (1 + wi/s) (s/wd + 1)/(s/wt + 1)`` as a ``control.TransferFunction`` (rad/s).

    Parameters
    ----------
    K : float
        Gain.
    wi : float
        Integrator corner, rad/s, >= 0 (0: no integral action).
    wd, wt : float
        Lead zero and pole, rad/s, > 0.

    Returns
    -------
    control.TransferFunction

    Examples
    --------
    >>> import clegg
    >>> C = clegg.pid(2.0, 10.0, 100.0, 1000.0)
    >>> C.num[0][0], C.den[0][0]
    (array([ 0.02,  2.2 , 20.  ]), array([0.001, 1.   , 0.   ]))
    """
    K = V.real_scalar("K", K)
    wi = V.real_scalar("wi", wi, nonnegative=True)
    wd = V.real_scalar("wd", wd, positive=True)
    wt = V.real_scalar("wt", wt, positive=True)
    pi_part = control.tf([K, K * wi], [1.0, 0.0]) if wi > 0 else control.tf([K], [1.0])
    return pi_part * control.tf([1.0 / wd, 1.0], [1.0 / wt, 1.0])


CGLP_ORDERS = ("cglp-first", "pid-first")


def cglp_pid(K, wi, wd, wt, wr_alpha, wr, wf, gamma, order="cglp-first", shaping=1.0):
    """CgLp-PID of paper eq. (6) (all frequencies in rad/s).

    ``C(s) = K (1 + wi/s) (s/wd + 1)/(s/wt + 1) * CgLp(wr_alpha, wr, wf, gamma)``

    Parameters
    ----------
    K : float
        Gain of the PID part.
    wi : float
        PID integrator corner, rad/s, >= 0 (0: no integral action).
    wd, wt : float
        PID lead zero and pole, rad/s, > 0.
    wr_alpha : float
        Corner of the CgLp's resetting GFORE, rad/s, > 0.
    wr, wf : float
        Zero and pole of the CgLp's linear lead, rad/s, > 0.
    gamma : float
        Reset coefficient of the GFORE state, in [-1, 1].
    order : {"cglp-first", "pid-first"}
        ``"cglp-first"`` (default) puts the CgLp first so that its reset is
        triggered by the loop error; ``"pid-first"`` puts the PID in ``pre``.
    shaping : linear block
        Reset-shaping filter ``C_s`` on the CgLp's trigger (default 1).

    Returns
    -------
    ResetController
        Named "CgLp-PID", its parameters in ``params``.

    Examples
    --------
    >>> import clegg
    >>> C = clegg.cglp_pid(16.41, 94.25, 529.2, 1679, 697.6, 812.1, 9420, 0.0)
    >>> C.nstates
    4
    """
    V.choice("order", order, CGLP_ORDERS)
    R = cglp(wr_alpha, wr, wf, gamma)
    P = pid(K, wi, wd, wt)
    params = {"K": float(K), "wi": float(wi), "wd": float(wd), "wt": float(wt), **R.params, "order": order}
    if order == "cglp-first":
        return ResetController(R, pre=1.0, post=P, name="CgLp-PID", params=params, shaping=shaping)
    return ResetController(R, pre=P, post=1.0, name="CgLp-PID", params=params, shaping=shaping)


def linear_controller(sys, name="linear controller"):
    """A linear (LTI) controller as a ``ResetController`` that never resets: the linear baseline
    of a reset design.

    Its one element is ``sys`` with ``A_rho = I`` (no resetting state) and its reset trigger is
    ``C_s = 0``, identically zero, so the per-sample reset law (a reset needs a nonzero trigger)
    never fires: simulations count no resets and the loop is the linear sampled loop.

    Parameters
    ----------
    sys : control.TransferFunction or control.StateSpace
        Continuous-time SISO controller with at least one state (frequencies in rad/s).
    name : str
        Its name in results and plots.

    Returns
    -------
    ResetController

    Examples
    --------
    >>> import clegg
    >>> C = clegg.linear_controller(clegg.pid(2.0, 10.0, 100.0, 1000.0))
    >>> C.name, C.realization().n_reset
    ('linear controller', 0)
    """
    A, B, C, D = abcd(as_ss(sys, "controller"))
    if A.shape[0] == 0:
        raise ValueError("controller: a static gain (no states) is not accepted as a linear controller; give it a "
                         "roll-off, e.g. K * control.tf([1], [1 / wf, 1]) with wf far above the crossover (rad/s)")
    el = ResetElement(A, B, C, D, np.eye(A.shape[0]), name=name)
    return ResetController(el, name=name, shaping=0.0)


def as_controller(obj, name="controller"):
    """Accept a ResetController, or a bare ResetElement (wrapped with unit linear parts).

    A python-control LTI object is refused here (it is most often a plant passed in the
    controller's place); ``Loop`` accepts one as its linear baseline (``linear_controller``).

    Parameters
    ----------
    obj : ResetController or ResetElement
    name : str
        Argument name used in the error message.

    Returns
    -------
    ResetController
        ``obj`` itself, or ``ResetController(obj)``.

    Raises
    ------
    TypeError
        For anything else.

    Examples
    --------
    >>> import clegg
    >>> clegg.as_controller(clegg.gfore(10.0)).realization().n_reset
    1
    """
    if isinstance(obj, ResetController):
        return obj
    if isinstance(obj, ResetElement):
        return ResetController(obj, name=obj.name)
    raise TypeError(f"{name} must be a ResetController or ResetElement, got {type(obj).__name__}")
